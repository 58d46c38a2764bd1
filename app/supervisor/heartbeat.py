"""The heartbeat between the rig process and its supervisor: fixed 16-byte messages on a pipe.

The rig's coil-streaming path beats after every successful write; each beat carries how many
steps the engine has run, so a coil stream that keeps playing while the engine thread is stuck
is seen too. The rig says hello once it is up, with how long a silence it may take
(`HeartbeatLimit`: what its instruments ride through), and says it is stopping before an
orderly shutdown. Writes never block the rig: a beat that finds the pipe full is dropped (the
supervisor is behind, not the rig).
"""

from __future__ import annotations

import contextlib
import math
import os
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum

FD_VARIABLE = "HELIXLAB_HEARTBEAT_FD"  # the pipe's write end, in the server's environment
MESSAGE = struct.Struct("<qq")  # kind, value
MIN_BEAT_INTERVAL_S = 0.005  # beats closer than this are not sent (virtual time beats fast)
MIN_HEARTBEAT_LIMIT_S = 0.1  # a loaded PC's scheduling hiccups are not hangs
MAX_HEARTBEAT_LIMIT_S = 0.5  # with making safe (under 200 ms), outputs safe within 1 s


class Kind(IntEnum):
    BEAT = 1  # value: the engine's step count
    HELLO = 2  # value: the heartbeat limit (µs)
    STOPPING = 3  # an orderly shutdown has begun


@dataclass(frozen=True)
class HeartbeatLimit:
    """How long the rig may be silent before it is taken for hung: as long as its instruments
    ride through a gap on their own — the coil output plays the samples it holds ahead, the
    camera keeps frames for a late reader — so that a gap they absorb is never a trip. Beyond
    both, the field no longer follows the loop and frames are lost: the rig is not in control.
    Never under `MIN_HEARTBEAT_LIMIT_S`, nor over `MAX_HEARTBEAT_LIMIT_S`."""

    limit_s: float
    coil_buffer_s: float  # what the coil output holds ahead of the card's output
    camera_buffer_s: float  # the camera's buffered frames, in time

    @classmethod
    def of(cls, coil_buffer_s: float, camera_buffer_frames: int, fps: float) -> HeartbeatLimit:
        camera_s = camera_buffer_frames / fps
        absorbed_s = max(coil_buffer_s, camera_s)
        limit_s = min(max(absorbed_s, MIN_HEARTBEAT_LIMIT_S), MAX_HEARTBEAT_LIMIT_S)
        return cls(limit_s, coil_buffer_s, camera_s)

    @property
    def reason(self) -> str:
        rides = (
            f"the coil output holds {self.coil_buffer_s * 1e3:.0f} ms ahead, the camera's "
            f"buffers {self.camera_buffer_s * 1e3:.0f} ms"
        )
        absorbed_s = max(self.coil_buffer_s, self.camera_buffer_s)
        if absorbed_s < MIN_HEARTBEAT_LIMIT_S:
            return f"{rides}; never under {MIN_HEARTBEAT_LIMIT_S * 1e3:.0f} ms"
        if absorbed_s > MAX_HEARTBEAT_LIMIT_S:
            return f"{rides}; never over {MAX_HEARTBEAT_LIMIT_S * 1e3:.0f} ms (safe within 1 s)"
        return f"{rides}: the longer"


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

    def hello(self, limit_s: float) -> None:
        self._send(Kind.HELLO, round(limit_s * 1e6))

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
    it: a beat older than the heartbeat limit the hello gave, or an engine step count that has
    not moved for `engine_timeout_s` (armed from the first step, so the first step may
    compile), is a hang. After STOPPING, only the exit is awaited, for `stop_timeout_s`. The
    longest gap between beats while armed is kept for the verdict, and each over half the
    limit for the log.
    """

    def __init__(self, engine_timeout_s: float, stop_timeout_s: float) -> None:
        self.engine_timeout_s = engine_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.timeout_s: float | None = None  # set by the hello
        self.last_beat_s = -math.inf
        self.steps = 0
        self.steps_moved_s = -math.inf
        self.stopping_since_s: float | None = None
        self.longest_gap_s = 0.0
        self.long_gaps: list[float] = []  # gaps over half the limit, until taken (to be logged)

    @property
    def armed(self) -> bool:
        return self.timeout_s is not None

    def receive(self, data: bytes, now_s: float) -> None:
        for kind, value in MESSAGE.iter_unpack(data[: len(data) // MESSAGE.size * MESSAGE.size]):
            if kind == Kind.HELLO:
                limit_s = value * 1e-6
                self.timeout_s = min(max(limit_s, MIN_HEARTBEAT_LIMIT_S), MAX_HEARTBEAT_LIMIT_S)
                self.last_beat_s = now_s
            elif kind == Kind.BEAT:
                if self.timeout_s is not None and self.stopping_since_s is None:
                    gap_s = now_s - self.last_beat_s
                    self.longest_gap_s = max(self.longest_gap_s, gap_s)
                    if gap_s > 0.5 * self.timeout_s:
                        self.long_gaps.append(gap_s)
                self.last_beat_s = now_s
                if value != self.steps:
                    self.steps, self.steps_moved_s = value, now_s
            elif kind == Kind.STOPPING:
                self.begin_stop(now_s)

    def begin_stop(self, now_s: float) -> None:
        if self.stopping_since_s is None:
            self.stopping_since_s = now_s

    def judge(self, now_s: float) -> str | None:
        """Why the rig must be killed now, or None."""
        if self.stopping_since_s is not None:
            if now_s - self.stopping_since_s > self.stop_timeout_s:
                return f"the rig did not stop within {self.stop_timeout_s:g} s"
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
