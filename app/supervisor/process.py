"""The supervisor's process: start the rig's process and the API's as children, read the rig's
heartbeat, start the API again whenever it dies, and when the rig dies or hangs, kill it and
make the outputs safe through connections of its own.

A stop signal (SIGTERM, SIGINT, SIGHUP) is passed on to both children; the rig switches its
outputs off and exits; if it has not exited within `STOP_TIMEOUT_S`, it is killed like a hung
one. Each child runs in a session of its own (a terminal's Ctrl-C reaches the supervisor once,
not them), and on Linux it is sent SIGTERM if the supervisor itself dies. The verdict — how
the rig ended, and the longest gap between its heartbeats against the limit — is logged.
"""

from __future__ import annotations

import ctypes
import logging
import os
import select
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

from app import journal
from app.config import RigConfig
from app.records.catalog import Catalog
from app.records.recovery import recover_runs
from app.supervisor.api_ping import ApiPing
from app.supervisor.heartbeat import FD_VARIABLE, MESSAGE, HeartbeatMonitor
from app.supervisor.priority import raise_priority
from app.supervisor.safe_outputs import make_outputs_safe, preload
from app.supervisor.watch import WATCH_FD_VARIABLE, Words

STOP_TIMEOUT_S = 4.5  # then killed: with making safe, a stop signal ends both within 5 s
API_STOP_TIMEOUT_S = 3.0  # its clients get 2 s
API_RESTART_S = (0.2, 0.5, 1.0, 2.0, 5.0)  # after quick deaths in a row, each wait longer
API_STEADY_S = 10.0  # an API that ran this long is started again at once when it dies
POLL_S = 0.01
READ_BYTES = 4096 * MESSAGE.size  # whole messages only (each write is one, atomic)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
PR_SET_PDEATHSIG = 1


log = logging.getLogger("helixlab.supervisor")


def say(message: str) -> None:
    log.info(message)


def _start(name: str, command: Sequence[str], **options: object) -> subprocess.Popen[bytes]:
    child: subprocess.Popen[bytes] = subprocess.Popen(
        list(command),
        start_new_session=True,
        preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        **options,  # type: ignore[call-overload]
    )
    say(f"{name} process pid {child.pid}")
    return child


class ApiChild:
    """The API's process, started again whenever it dies (the rig and the experiment go on)."""

    def __init__(self, command: Sequence[str], ping: ApiPing | None = None) -> None:
        self.command = list(command)
        self.process = _start("API", self.command)
        self.started_s = time.monotonic()
        self.quick_deaths = 0
        self.restart_at_s: float | None = None
        self.ping = ping

    def keep_running(self, now_s: float) -> None:
        if self.restart_at_s is None:
            code = self.process.poll()
            hung_s = None if self.ping is None else self.ping.hung_for_s(now_s)
            if code is None and hung_s is not None:
                say(f"the API has not answered for {hung_s:.1f} s: killed")
                self.process.kill()  # works on a stopped process too
                code = self.process.wait()
            if code is None:
                return
            quick = now_s - self.started_s < API_STEADY_S
            self.quick_deaths = self.quick_deaths + 1 if quick else 0
            wait_s = API_RESTART_S[min(self.quick_deaths, len(API_RESTART_S)) - 1] if quick else 0.0
            say(f"{_ending(code, 'the API process')}; starting it again in {wait_s:g} s")
            self.restart_at_s = now_s + wait_s
        if now_s >= self.restart_at_s:
            self.process = _start("API", self.command)
            self.started_s, self.restart_at_s = now_s, None
            if self.ping is not None:
                self.ping.restarted()

    def stop(self) -> None:
        if self.ping is not None:
            self.ping.stop()
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=API_STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def supervise(
    rig_command: Sequence[str],
    api_command: Sequence[str],
    config: RigConfig,
    data_root: Path,
    *,
    virtual_time: bool = False,
    api_address: tuple[str, int, bool] | None = None,
) -> int:
    """Run the rig (and the API beside it) until the rig ends; 0 when it stopped in order, 1
    when it had to be made safe. Stop signals are only noted (and passed on) until the end: a
    second Ctrl-C cannot interrupt the making safe. On the wall clock the supervisor asks for
    the rig's scheduling too: it must read the heartbeat as promptly as the rig sends it."""
    journal.configure("supervisor")
    preload(config)
    if not virtual_time:
        s = config.supervisor
        say(raise_priority(s.rig_nice, s.rig_realtime_priority))
    received: list[int] = []

    def on_signal(number: int, frame: FrameType | None) -> None:
        received.append(number)

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    monitor = HeartbeatMonitor(config.supervisor.engine_timeout_s, STOP_TIMEOUT_S)
    read_end, write_end = os.pipe()
    listened, said = os.pipe()  # the supervisor's words to the rig (`app.supervisor.watch`)
    try:
        rig = _start(
            "rig",
            rig_command,
            pass_fds=(write_end, listened),
            env={**os.environ, FD_VARIABLE: str(write_end), WATCH_FD_VARIABLE: str(listened)},
        )
        os.close(write_end)
        os.close(listened)
        say("outputs are made safe if the rig's process dies or hangs")
        ping = None if api_address is None else ApiPing(*api_address)
        api = ApiChild(api_command, ping)
        try:
            cause = _watch(rig, api, read_end, monitor, received, Words(said))
            code = rig.returncode
            if cause is None and _orderly(code, monitor, received):
                _verdict("the rig stopped in order", monitor)
                return 0  # the rig switched its outputs off before it exited
            if cause is None and not monitor.armed:  # it may have opened outputs already
                cause = f"the rig ended before it was up ({_ending(code)})"
            cause = cause or _ending(code)
            made_safe = _make_safe(config, data_root, cause)  # first: it is what matters now
            _verdict(cause, monitor)
            return made_safe
        finally:
            api.stop()
    finally:
        os.close(read_end)
        os.close(said)
        for number, handler in previous.items():
            signal.signal(number, handler)


def _limit(monitor: HeartbeatMonitor) -> str:
    return "none" if monitor.timeout_s is None else f"{monitor.timeout_s * 1e3:.0f} ms"


def _verdict(verdict: str, monitor: HeartbeatMonitor) -> None:
    say(
        f"verdict: {verdict}; the longest heartbeat gap {monitor.longest_gap_s * 1e3:.0f} ms "
        f"(limit {_limit(monitor)})"
    )


def _watch(
    rig: subprocess.Popen[bytes],
    api: ApiChild,
    beats: int,
    monitor: HeartbeatMonitor,
    received: list[int],
    words: Words,
) -> str | None:
    """Until the rig exits (None) or must be killed (why; it is killed and reaped). The rig is
    told, every tenth of a second, that it is watched."""
    forwarded = False
    watching = [beats]
    while True:
        words.say(time.monotonic())
        ready, _, _ = select.select(watching, [], [], POLL_S)
        if ready:
            data = os.read(beats, READ_BYTES)
            if data:
                armed = monitor.armed
                monitor.receive(data, time.monotonic())
                if monitor.armed and not armed:
                    say(f"armed: the rig is up; heartbeat limit {_limit(monitor)}")
                _log_long_gaps(monitor)
            else:
                watching = []  # the write end closed: the rig is exiting or dead
        if received and not forwarded:
            rig.send_signal(received[0])
            api.process.send_signal(signal.SIGTERM)
            monitor.begin_stop(time.monotonic())
            forwarded = True
        if rig.poll() is not None:
            return None
        cause = monitor.judge(time.monotonic())
        if cause is not None:
            rig.kill()  # works on a stopped process too
            rig.wait()
            return f"{cause}: killed by the supervisor"
        if not forwarded:
            api.keep_running(time.monotonic())


def _log_long_gaps(monitor: HeartbeatMonitor) -> None:
    """A gap over half the limit is said when it ends: the margin was thin then."""
    if monitor.long_gaps and monitor.timeout_s is not None:
        longest_s = max(monitor.long_gaps)
        monitor.long_gaps.clear()
        say(
            f"a heartbeat gap of {longest_s * 1e3:.0f} ms, over half the limit "
            f"({monitor.timeout_s * 1e3:.0f} ms)"
        )


def _orderly(code: int, monitor: HeartbeatMonitor, received: list[int]) -> bool:
    """Exited by itself, or stopped in order by the signal passed on (its exit status 0, or
    that signal's when a stopping process re-raises it)."""
    stopped = monitor.stopping_since_s is not None
    return code == 0 or (stopped and bool(received) and code == -received[0])


def _ending(code: int, who: str = "the rig's process") -> str:
    if code < 0:
        return f"{who} was killed by {signal.Signals(-code).name}"
    return f"{who} exited with code {code}"


def _make_safe(config: RigConfig, data_root: Path, cause: str) -> int:
    started = time.monotonic()
    did = make_outputs_safe(config)
    took_ms = round((time.monotonic() - started) * 1e3)
    say(f"{cause}; made safe in {took_ms} ms: " + "; ".join(did))
    try:
        catalog = Catalog(data_root / "catalog.sqlite")
        try:
            runs = recover_runs(catalog, "supervisor", cause=cause, did=did, took_ms=took_ms)
        finally:
            catalog.close()
    except (OSError, sqlite3.Error) as error:  # a full disk: the next start recovers them
        say(f"could not mark the run interrupted: {error}")
        return 1
    if runs:
        say(f"marked interrupted: {', '.join(runs)}")
    return 1


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the supervisor dies (Linux's PR_SET_PDEATHSIG)."""
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
