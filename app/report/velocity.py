"""Axial velocity from positions: a window's mean with a confidence interval taken from the
scatter, and a smoothed trace for the plots.

The silhouette's centroid wobbles with the helix's turn. A window is cut into blocks of whole
turns of the field (at least `MIN_BLOCK_S`); x averaged over a block has no wobble left, and
the window's velocity is the slope of a straight line through the blocks' means. The interval
is Student's t on that slope's standard error from the means' scatter about the line: what the
run itself shows of its noise, not an assumed one. (The mean of per-block slopes was tried
first: the wobble biased each slope, by more than the interval on the twin.) The smoothed trace
is the centred difference over one block, (x(t + T/2) − x(t − T/2)) / T, which the wobble
cancels out of too; a step in velocity becomes a ramp T wide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import stdtrit  # Student's t quantile: scipy.stats takes 0.9 s to import

FloatArray = NDArray[np.float64]
MIN_BLOCK_S = 0.5
MIN_BLOCKS = 4  # two degrees of freedom for the scatter at least
MIN_COVERED = 0.8  # a block's mean needs this fraction of its frames tracked
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Velocity:
    mean_mm_s: float
    ci95_mm_s: float  # half-width of the 95 % interval
    blocks: int
    block_s: float
    start_s: float
    end_s: float

    def as_json(self) -> dict[str, float | int]:
        return {
            "mean_mm_s": self.mean_mm_s,
            "ci95_mm_s": self.ci95_mm_s,
            "blocks": self.blocks,
            "block_s": self.block_s,
            "from_s": self.start_s,
            "to_s": self.end_s,
        }


def block_s(rotation_hz: float) -> float:
    """Whole turns, at least MIN_BLOCK_S long (MIN_BLOCK_S itself with no rotation)."""
    if not rotation_hz > 0:
        return MIN_BLOCK_S
    period_s = 1.0 / rotation_hz
    return math.ceil(MIN_BLOCK_S / period_s) * period_s


def window_velocity(time_s: FloatArray, x_mm: FloatArray, rotation_hz: float) -> Velocity | str:
    """The mean axial velocity over these frames (x NaN where not found), or why it cannot be
    said (too short, too few frames tracked)."""
    length_s = block_s(rotation_hz)
    if len(time_s) < 2:
        return "no frames"
    start_s, end_s = float(time_s[0]), float(time_s[-1])
    count = int((end_s - start_s) // length_s)
    if count < MIN_BLOCKS:
        return f"{end_s - start_s:.2f} s: shorter than {MIN_BLOCKS} blocks of {length_s:.2f} s"
    times, means = [], []
    for k in range(count):
        inside = (time_s >= start_s + k * length_s) & (time_s < start_s + (k + 1) * length_s)
        seen = inside & np.isfinite(x_mm)
        if inside.any() and seen.sum() >= MIN_COVERED * inside.sum():
            times.append(float(time_s[seen].mean()))
            means.append(float(x_mm[seen].mean()))
    if len(means) < MIN_BLOCKS:
        return f"only {len(means)} of {count} blocks had the swimmer tracked"
    t, x = np.array(times), np.array(means)
    slope, offset = np.polyfit(t, x, 1)
    residual = x - (slope * t + offset)
    dof = len(x) - 2
    standard_error = math.sqrt(
        float(residual @ residual) / dof / float(np.sum((t - t.mean()) ** 2))
    )
    half_width = float(stdtrit(dof, 0.5 + CONFIDENCE / 2)) * standard_error
    return Velocity(float(slope), half_width, len(x), length_s, start_s, end_s)


def smoothed_velocity(time_s: FloatArray, x_mm: FloatArray, rotation_hz: float) -> FloatArray:
    """(x(t + T/2) − x(t − T/2)) / T, T = `block_s(rotation_hz)`, x interpolated between
    tracked frames; NaN where the frame, or either end, is not tracked."""
    length_s = block_s(rotation_hz)
    seen = np.isfinite(x_mm)
    out = np.full(len(x_mm), np.nan)
    if seen.sum() < 2:
        return out
    t, x = time_s[seen], x_mm[seen]
    early, late = time_s - 0.5 * length_s, time_s + 0.5 * length_s
    inside = seen & (early >= t[0]) & (late <= t[-1])
    # an end in a gap longer than two frames is not interpolated across
    gap_s = 2.5 * float(np.median(np.diff(t))) if len(t) > 2 else math.inf
    for end in (early, late):
        nearest = np.abs(t[np.clip(np.searchsorted(t, end), 0, len(t) - 1)] - end)
        inside &= nearest <= gap_s
    out[inside] = (np.interp(late[inside], t, x) - np.interp(early[inside], t, x)) / length_s
    return out
