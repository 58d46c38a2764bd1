"""The control law: lateral steering by tilting the rotation axis, axial position by frequency.

Lateral (thesis ch. 3, orientation-free): per lateral axis, u = K_p e + K_i ∫e dt + K_d de/dt
with e = position − reference in mm, averaged over the last rotation of the field; the
integral by the trapezoid rule, the derivative by a Savitzky–Golay filter over the last 10
samples (quadratic, evaluated at the newest). The rotation axis is tilted by −s·u, s = +1
when the swimmer swims along the axis ê_B (pusher, head up) and −1 against it (puller): it
then moves toward the reference. Inside the deadband (|e| below the threshold) steering
stops. The tilt's magnitude is limited to tan(max tilt); while it is limited, the integral
only moves in the direction that unwinds it (anti-windup).

Why the rotation average: the thesis updated once per rotation; helixlab updates every frame,
and on the twin a frame-rate loop fed the raw error drove the swimmer's wobble at the rotation
rate into a limit cycle (±0.3 rad, sinking 0.5 mm/s with K_p = 1 and a 0.02 mm deadband). The
average over one rotation is a comb filter at that rate and its harmonics; the loop is stable
to K_p ≈ 2 per mm at hover (2 Hz), and still acts at every frame.

Axial: u_x = clip(k_x (x_ref − x), −1, 1) moves the rotation rate from the hover preset toward
the rising preset (u_x > 0) or the sinking one (u_x < 0), linearly.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from app.config import ControlConfig
from app.loop.field import Direction, propels_up

DERIVATIVE_SAMPLES = 10
DERIVATIVE_ORDER = 2
MAX_AVERAGE_S = 2.0  # the rotation average spans at most this (a rotation at ≥ 0.5 Hz)


def newest_slope_weights(samples: int, order: int, period_s: float) -> np.ndarray:
    """Savitzky–Golay weights w: w @ (the last `samples` values, oldest first) is the slope at
    the newest of the least-squares polynomial of `order` through them, per second. (What
    scipy.signal.savgol_coeffs(..., deriv=1, pos=samples - 1, use="dot") gives; scipy.signal,
    with the scipy.stats it imports, took 0.75 s of the rig's imports.)"""
    t_s = (np.arange(samples) - (samples - 1)) * period_s  # the newest at t = 0
    weights: np.ndarray = np.linalg.pinv(np.vander(t_s, order + 1, increasing=True))[1]
    return weights


class Reference(Protocol):
    """Where the swimmer should be (x, y, z in mm) at a time."""

    def at(self, time_s: float) -> tuple[float, float, float]: ...


@dataclass(frozen=True)
class FixedTarget:
    position_mm: tuple[float, float, float]

    def at(self, time_s: float) -> tuple[float, float, float]:
        return self.position_mm


@dataclass(frozen=True)
class SineTarget:
    """centre + amplitude · sin(2π (t − start) / period), per axis."""

    centre_mm: tuple[float, float, float]
    amplitude_mm: tuple[float, float, float]
    period_s: float
    start_s: float = 0.0

    def at(self, time_s: float) -> tuple[float, float, float]:
        s = math.sin(2.0 * math.pi * (time_s - self.start_s) / self.period_s)
        x, y, z = (c + a * s for c, a in zip(self.centre_mm, self.amplitude_mm, strict=True))
        return (x, y, z)


def steering_sign(direction: Direction, head_down: bool = False) -> float:
    """+1 when the swimmer swims along the rotation axis ê_B (up the channel: a pusher head up,
    a puller head down), −1 when against it."""
    return 1.0 if propels_up(direction, head_down) else -1.0


def rotation_rate_hz(
    axial_error_mm: float, gain_per_mm: float, presets_hz: tuple[float, float, float]
) -> float:
    """Rotation rate for x − x_ref = `axial_error_mm`, from the (down, hover, up) presets."""
    down, hover, up = presets_hz
    u = max(-1.0, min(1.0, -gain_per_mm * axial_error_mm))
    return hover + u * (up - hover) if u >= 0 else hover - u * (down - hover)


class SteeringController:
    """Lateral PID on (e_y, e_z) in mm, sampled at a fixed period; returns the axis tilt."""

    def __init__(self, settings: ControlConfig, period_s: float, sign: float) -> None:
        self.settings = settings
        self.period_s = period_s
        self.sign = sign
        n = DERIVATIVE_SAMPLES
        self._derivative = newest_slope_weights(n, DERIVATIVE_ORDER, period_s)
        self.reset()

    def reset(self) -> None:
        self._integral = np.zeros(2)
        self._previous: np.ndarray | None = None
        self._history: deque[np.ndarray] = deque(maxlen=DERIVATIVE_SAMPLES)
        self._raw: deque[np.ndarray] = deque(maxlen=max(1, round(MAX_AVERAGE_S / self.period_s)))

    def _rotation_mean(self, error_mm: tuple[float, float], rotation_hz: float) -> np.ndarray:
        """The error averaged over the last rotation of the field (the last frame at 0 Hz)."""
        self._raw.append(np.asarray(error_mm, dtype=float))
        count = 1
        if rotation_hz != 0.0:
            count = max(1, min(len(self._raw), round(1.0 / (abs(rotation_hz) * self.period_s))))
        result: np.ndarray = np.mean(list(self._raw)[-count:], axis=0)
        return result

    def update(self, error_mm: tuple[float, float], rotation_hz: float) -> tuple[float, float]:
        s = self.settings
        e = self._rotation_mean(error_mm, rotation_hz)
        self._history.append(e)
        step = np.zeros(2)
        if s.uses_integral and self._previous is not None:
            step = 0.5 * (e + self._previous) * self.period_s
        self._previous = e
        if math.hypot(*e) < s.threshold_mm:
            return (0.0, 0.0)
        u = s.kp_per_mm * e
        if s.uses_derivative and len(self._history) == DERIVATIVE_SAMPLES:
            u = u + s.kd_s_per_mm * (self._derivative @ np.array(self._history))
        limit = math.tan(math.radians(s.max_tilt_deg))
        if s.uses_integral:
            held = np.hypot(*(u + s.ki_per_mm_s * self._integral))
            stepped = np.hypot(*(u + s.ki_per_mm_s * (self._integral + step)))
            if stepped <= limit or stepped < held:  # anti-windup: integrate only while it helps
                self._integral = self._integral + step
            u = u + s.ki_per_mm_s * self._integral
        magnitude = float(np.hypot(*u))
        if magnitude > limit:
            u = u * (limit / magnitude)
        tilt = -self.sign * u
        return (float(tilt[0]), float(tilt[1]))
