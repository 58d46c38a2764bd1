"""Scheduling priority: the loop gets the CPU first.

On Linux a thread's nice value and scheduling policy are its own, and threads inherit them
from the thread that starts them; so each process sets its priority first thing, before any
import starts a thread (numpy's BLAS, OpenCV's pool), and every thread it makes runs with it.

The rig (and the supervisor) ask for SCHED_RR at `[supervisor] rig_realtime_priority`, else
`rig_nice`; each needs CAP_SYS_NICE or an RLIMIT that allows it (the README's systemd unit
grants them); without, the rig stays where it was started. Real time is the default because
nice is not enough here: a nice −10 process woke up to 173 ms late while Chromium loaded the
panel on this 2-core machine, a SCHED_RR one never over 40 ms.

The API process goes back to the normal scheduler. Under a real-time supervisor (and so a
real-time rig) it keeps nice 0: the rig is ahead of it anyway, and the web competes fairly
with a browser on the same machine (at nice 10 the panel's video fell to 4 fps beside one
Chromium). Otherwise it lowers itself to `api_nice`, which needs no privilege. Each process
says what it got, in words, at start.
"""

from __future__ import annotations

import os


def raise_priority(nice: int, realtime_priority: int) -> str:
    """This thread and those it starts: SCHED_RR at `realtime_priority` (> 0) if allowed, else
    `nice` if allowed; what it got."""
    refused = []
    if realtime_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(realtime_priority))
            return f"SCHED_RR priority {realtime_priority}"
        except OSError as error:
            refused.append(f"SCHED_RR {realtime_priority} refused ({error.strerror})")
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as error:
        got = os.getpriority(os.PRIO_PROCESS, 0)
        refused.append(f"nice {nice} refused ({error.strerror}: it needs CAP_SYS_NICE)")
        return f"nice {got}; " + "; ".join(refused)
    return "; ".join([f"nice {nice}", *refused])


def lower_priority(nice: int) -> str:
    """This thread and those it starts behind the rig: under the normal scheduler, at nice 0
    if the process was started real-time (the rig then is too), else at `nice` at least —
    always allowed; what it got."""
    realtime_parent = os.sched_getscheduler(0) in (os.SCHED_RR, os.SCHED_FIFO)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    got = max(os.getpriority(os.PRIO_PROCESS, 0), 0 if realtime_parent else nice)
    os.setpriority(os.PRIO_PROCESS, 0, got)
    return f"nice {got}" + (" (the rig is real-time)" if realtime_parent else "")
