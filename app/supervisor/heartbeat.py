"""The heartbeat between the server and its supervisor: fixed 16-byte messages on a pipe.

The server's coil-streaming path beats after every successful write; each beat carries how
many steps the engine has run, so a coil stream that keeps playing while the engine thread is
stuck is seen too. The server says hello (with its coil update latency) once the rig is up,
and says it is stopping before an orderly shutdown. Writes never block the server: a beat
that finds the pipe full is dropped (the supervisor is behind, not the server).
"""

from __future__ import annotations

import contextlib
import math
import os
import struct
import time
from collections.abc import Callable
from enum import IntEnum

FD_VARIABLE = "HELIXLAB_HEARTBEAT_FD"  # the pipe's write end, in the server's environment
MESSAGE = struct.Struct("<qq")  # kind, value
MIN_BEAT_INTERVAL_S = 0.005  # beats closer than this are not sent (virtual time beats fast)
MIN_HEARTBEAT_TIMEOUT_S = 0.1


class Kind(IntEnum):
    BEAT = 1  # value: the engine's step count
    HELLO = 2  # value: the coil output's update latency (µs)
    STOPPING = 3  # an orderly shutdown has begun


def heartbeat_timeout_s(update_latency_s: float) -> float:
    """How old the last beat may be: five coil updates, and never under 100 ms."""
    return max(5.0 * update_latency_s, MIN_HEARTBEAT_TIMEOUT_S)


class HeartbeatSender:
    """The server's end. `beat` is called on the coil-streaming thread; cheap and non-blocking."""

    def __init__(self, fd: int, clock: Callable[[], float] = time.monotonic) -> None:
        os.set_blocking(fd, False)
        self._fd = fd
        self._clock = clock
        self._last_s = -math.inf
        self.engine_steps: Callable[[], int] = lambda: 0
        self._stopping = False

    @classmethod
    def from_environment(cls) -> HeartbeatSender | None:
        """The sender to the supervisor that started this process, if one did."""
        fd = os.environ.get(FD_VARIABLE)
        return None if not fd else cls(int(fd))

    def hello(self, update_latency_s: float) -> None:
        self._send(Kind.HELLO, round(update_latency_s * 1e6))

    def beat(self) -> None:
        now_s = self._clock()
        if self._stopping or now_s - self._last_s < MIN_BEAT_INTERVAL_S:
            return
        self._last_s = now_s
        self._send(Kind.BEAT, self.engine_steps())

    def stopping(self) -> None:
        """From now on the supervisor only waits for the exit (bounded), beats or none."""
        self._stopping = True
        self._send(Kind.STOPPING, 0)

    def _send(self, kind: Kind, value: int) -> None:
        # Full: the supervisor is behind, and has older beats to read. Broken: it is gone,
        # and the server carries on as if it had been started without one.
        with contextlib.suppress(BlockingIOError, BrokenPipeError):
            os.write(self._fd, MESSAGE.pack(kind, value))


class HeartbeatMonitor:
    """The supervisor's judgement of the beats it reads, on its own monotonic clock.

    Nothing is armed before the hello (the rig is being assembled; outputs are zero). After
    it: a beat older than the heartbeat timeout, or an engine step count that has not moved
    for `engine_timeout_s` (armed from the first step, so the first step may compile), is a
    hang. After STOPPING, only the exit is awaited, for `stop_timeout_s`.
    """

    def __init__(self, engine_timeout_s: float, stop_timeout_s: float) -> None:
        self.engine_timeout_s = engine_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.timeout_s: float | None = None  # set by the hello
        self.last_beat_s = -math.inf
        self.steps = 0
        self.steps_moved_s = -math.inf
        self.stopping_since_s: float | None = None

    @property
    def armed(self) -> bool:
        return self.timeout_s is not None

    def receive(self, data: bytes, now_s: float) -> None:
        for kind, value in MESSAGE.iter_unpack(data[: len(data) // MESSAGE.size * MESSAGE.size]):
            if kind == Kind.HELLO:
                self.timeout_s = heartbeat_timeout_s(value * 1e-6)
                self.last_beat_s = now_s
            elif kind == Kind.BEAT:
                self.last_beat_s = now_s
                if value != self.steps:
                    self.steps, self.steps_moved_s = value, now_s
            elif kind == Kind.STOPPING:
                self.begin_stop(now_s)

    def begin_stop(self, now_s: float) -> None:
        if self.stopping_since_s is None:
            self.stopping_since_s = now_s

    def judge(self, now_s: float) -> str | None:
        """Why the server must be killed now, or None."""
        if self.stopping_since_s is not None:
            if now_s - self.stopping_since_s > self.stop_timeout_s:
                return f"the server did not stop within {self.stop_timeout_s:g} s"
            return None
        if self.timeout_s is None:
            return None
        silent_s = now_s - self.last_beat_s
        if silent_s > self.timeout_s:
            return (
                f"no heartbeat from the coil output for {silent_s * 1e3:.0f} ms "
                f"(limit {self.timeout_s * 1e3:.0f} ms)"
            )
        stuck_s = now_s - self.steps_moved_s
        if self.steps > 0 and stuck_s > self.engine_timeout_s:
            return (
                f"the engine has not stepped for {stuck_s * 1e3:.0f} ms "
                f"(limit {self.engine_timeout_s * 1e3:.0f} ms)"
            )
        return None
