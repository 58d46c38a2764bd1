"""The clock, injected into the simulated camera: it decides how simulated time meets real time.

`WallClock` makes each simulated frame wait for its due time on the wall clock, so the
simulated rig runs at the camera's frame rate as the real one does. Virtual time is no pacing
at all (`pace=None`): lockstep with the simulated camera, as fast as the CPU allows. A served
rig in virtual time uses `IdlePace`: as fast as it can while something happens, at the
camera's rate while idle. A real camera paces itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class WallClock:
    """pace(due_s): sleep until `due_s` of simulated time has passed on the wall clock since
    the first call, and say how late that already was (s; 0 when it waited). A frame that is
    already late is not waited for."""

    def __init__(self) -> None:
        self._origin: float | None = None

    def __call__(self, due_s: float) -> float:
        now = time.monotonic()
        if self._origin is None:
            self._origin = now - due_s
        delay = self._origin + due_s - now
        if delay > 0:
            time.sleep(delay)
            return 0.0
        return -delay


class IdlePace:
    """pace(due_s) for a served rig in virtual time: no wait while the rig works; while `idle()`
    (nothing to steer, record or wait for) each frame waits its frame period on the wall clock,
    so an idle simulated server does not spin a core. The frames are the same either way
    (virtual time stays deterministic), and never late."""

    def __init__(self, idle: Callable[[], bool]) -> None:
        self._idle = idle
        self._last_due_s: float | None = None

    def __call__(self, due_s: float) -> float:
        if self._last_due_s is not None and self._idle():
            time.sleep(max(0.0, due_s - self._last_due_s))
        self._last_due_s = due_s
        return 0.0
