"""The experiment's numbers while it runs, for the panel and `/ws/telemetry`: in START and
ACOUSTIC the axial velocity of the last seconds with its 95 % interval, and in ACOUSTIC the
Δv since it was switched on, the force that implies and the twin's prediction.

The estimators are the report's (`app.report.velocity.window_velocity`, `app.report.force`), on
the frames so far: the velocity before is START's up to `BEFORE_S` before the switch, the
velocity during is ACOUSTIC's since it, each without its first block of turns (the field's rate
changed there, as the report leaves out). The report, made after the window, also finds where
the velocity settled; live, the whole window counts. The prediction averages the force over at
most `PREDICTED_POSITIONS` of the window's positions, evenly spread.

Frames are taken on the engine's thread (a tuple appended) and the numbers computed once a
second on a thread of their own, never the engine's.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
from collections import deque
from typing import Any

import numpy as np

from app.config import RigConfig
from app.loop.engine import Engine
from app.loop.modes import Mode
from app.loop.telemetry import Message, Snapshot
from app.report import force
from app.report.velocity import Velocity, block_s, window_velocity

WINDOW_S = 4.0  # "the last seconds": eight blocks of half a second
BEFORE_S = 10.0  # START before ACOUSTIC on, at most, for the velocity before
KEPT_S = 130.0  # frames kept: an ACOUSTIC window's Δv counts its last two minutes at most
PERIOD_S = 1.0
PREDICTED_POSITIONS = 500
HOVERING = (Mode.START.value, Mode.ACOUSTIC.value)
log = logging.getLogger(__name__)


def _velocity(
    time_s: np.ndarray, x_mm: np.ndarray, rotation_hz: np.ndarray, start: int, stop: int
) -> Velocity | str:
    rates = rotation_hz[start:stop]
    rate_hz = float(np.median(rates)) if len(rates) else 0.0  # none yet: a mode just begun
    return window_velocity(time_s[start:stop], x_mm[start:stop], rate_hz)


def _stretch_start(mode: np.ndarray, end: int) -> int:
    """The first frame of the run of one mode that ends at `end` (exclusive)."""
    start = end
    while start > 0 and mode[start - 1] == mode[end - 1]:
        start -= 1
    return start


def _skip_block(time_s: np.ndarray, rotation_hz: np.ndarray, start: int, stop: int) -> int:
    """The frame one block of turns after `start` (the report's skip after a change of mode)."""
    if start >= stop:
        return start
    length_s = block_s(float(np.median(rotation_hz[start:stop])))
    return min(stop, int(np.searchsorted(time_s, time_s[start] + length_s)))


def _as_json(value: Velocity | str) -> dict[str, Any]:
    if isinstance(value, Velocity):
        return value.as_json()
    return {"mean_mm_s": None, "ci95_mm_s": None, "why_not": value}


def numbers(frames: list[tuple[float, float, float, str]], config: RigConfig) -> dict[str, Any]:
    """The live numbers from (time_s, x_mm or NaN, |rotation| Hz, mode) per frame, oldest
    first; an empty dict outside START and ACOUSTIC."""
    if not frames or frames[-1][3] not in HOVERING:
        return {}
    time_s = np.array([f[0] for f in frames])
    x_mm = np.array([f[1] for f in frames])
    rotation_hz = np.array([f[2] for f in frames])
    mode = np.array([f[3] for f in frames])
    end = len(frames)
    on = _stretch_start(mode, end)
    first = _skip_block(time_s, rotation_hz, on, end)
    recent = max(first, int(np.searchsorted(time_s, time_s[-1] - WINDOW_S)))
    out: dict[str, Any] = {
        "mode": str(mode[-1]),
        "time_s": float(time_s[-1]),
        "window_s": WINDOW_S,
        "velocity": _as_json(_velocity(time_s, x_mm, rotation_hz, recent, end)),
        "acoustic": None,
    }
    if mode[-1] == Mode.ACOUSTIC.value:
        out["acoustic"] = _acoustic(time_s, x_mm, rotation_hz, mode, on, first, config)
    return out


def _acoustic(
    time_s: np.ndarray,
    x_mm: np.ndarray,
    rotation_hz: np.ndarray,
    mode: np.ndarray,
    on: int,
    first: int,
    config: RigConfig,
) -> dict[str, Any]:
    end = len(time_s)
    before: Velocity | str = "no START before it"
    if on > 0 and mode[on - 1] == Mode.START.value:
        start = _stretch_start(mode, on)
        start = max(
            _skip_block(time_s, rotation_hz, start, on),
            int(np.searchsorted(time_s, time_s[on] - BEFORE_S)),
        )
        before = _velocity(time_s, x_mm, rotation_hz, start, on)
    during = _velocity(time_s, x_mm, rotation_hz, first, end)
    out: dict[str, Any] = {
        "since_s": float(time_s[-1] - time_s[on]),
        "before": _as_json(before),
        "during": _as_json(during),
        "delta_v_mm_s": None,
        "delta_v_ci95_mm_s": None,
        "force_measured_n": None,
        "force_measured_ci95_n": None,
        "force_predicted_n": None,
    }
    if isinstance(before, Velocity) and isinstance(during, Velocity):
        delta_mm_s = during.mean_mm_s - before.mean_mm_s
        ci95_mm_s = math.hypot(during.ci95_mm_s, before.ci95_mm_s)
        resistance_n_s_m = force.axial_resistance_n_s_m(config)
        out.update(
            delta_v_mm_s=delta_mm_s,
            delta_v_ci95_mm_s=ci95_mm_s,
            force_measured_n=delta_mm_s * 1e-3 * resistance_n_s_m,
            force_measured_ci95_n=ci95_mm_s * 1e-3 * resistance_n_s_m,
        )
    seen = x_mm[on:end][np.isfinite(x_mm[on:end])]
    if len(seen):
        step = max(1, math.ceil(len(seen) / PREDICTED_POSITIONS))
        # a swimmer its own rendering does not find has no prediction; the rest stands
        with contextlib.suppress(ValueError):
            predicted_n = force.predicted_force_n(config, config.acoustic, seen[::step])
            out["force_predicted_n"] = predicted_n
    return out


class LiveNumbers:
    """Subscribed to the engine; `latest` is the last second's numbers ({} outside START and
    ACOUSTIC)."""

    def __init__(self, engine: Engine) -> None:
        self._engine = engine
        self._frames: deque[tuple[float, float, float, str]] = deque(
            maxlen=max(1, round(KEPT_S * engine.config.camera.fps))
        )
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.latest: dict[str, Any] = {}
        engine.subscribe(self._receive)
        self._thread = threading.Thread(target=self._run, name="live-numbers", daemon=True)
        self._thread.start()

    def _receive(self, message: Message) -> None:
        """On the engine's thread: one tuple kept."""
        if not isinstance(message, Snapshot):
            return
        e = message.estimate
        x_mm = math.nan if e is None or e.x_mm is None else e.x_mm
        rotation_hz = abs(message.field_command.frequency_hz)
        with self._lock:
            self._frames.append((message.time_s, x_mm, rotation_hz, message.mode.value))

    def _run(self) -> None:
        while not self._stop.wait(PERIOD_S):
            with self._lock:
                frames = list(self._frames)
            try:
                self.latest = numbers(frames, self._engine.config)
            except Exception as error:  # a bug here must not end the numbers for good
                log.exception("the live numbers failed")
                self.latest = {"error": repr(error)}

    def close(self) -> None:
        self._stop.set()
        self._engine.unsubscribe(self._receive)
        self._thread.join(timeout=2.0)
