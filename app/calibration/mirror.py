"""The mirror's alignment from the runs themselves: both views see x, the direct one and the one
in the 45° mirror, and they should agree. A mean disagreement is the mirrored region registered
off by that much (or the mirror shifted); a spread well above the vision's own noise (a few µm)
is a mirror not at 45°, whose x error then changes with depth (z). Either is a warning; the
frames are still used while they agree within the vision's `max_x_disagreement_mm`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

WARN_MEAN_MM = 0.05  # 1.5 px of the simulated camera: ten times the vision's x noise
WARN_SPREAD_MM = 0.05


@dataclass
class MirrorCheck:
    """The disagreement's running mean and spread (Welford's, so a run of hours is one pass)."""

    frames: int = 0
    mean_mm: float = 0.0
    _sum_squares_mm2: float = 0.0

    def add(self, disagreement_mm: float | None) -> None:
        """One frame's x seen directly minus x seen in the mirror (None: a view saw nothing)."""
        if disagreement_mm is None or not math.isfinite(disagreement_mm):
            return
        self.frames += 1
        delta = disagreement_mm - self.mean_mm
        self.mean_mm += delta / self.frames
        self._sum_squares_mm2 += delta * (disagreement_mm - self.mean_mm)

    @property
    def spread_mm(self) -> float | None:
        """The standard deviation (None below two frames)."""
        if self.frames < 2:
            return None
        return math.sqrt(self._sum_squares_mm2 / (self.frames - 1))

    def report(self) -> dict[str, Any]:
        """Mean and spread, and why the mirror looks misaligned (None: it does not, or no frame
        had both views)."""
        spread = self.spread_mm
        warnings = []
        if self.frames and abs(self.mean_mm) > WARN_MEAN_MM:
            warnings.append(
                f"the views disagree on x by {self.mean_mm:+.3f} mm on average (more than "
                f"{WARN_MEAN_MM} mm): re-register roi_xz (helixlab calibrate scale) or check "
                "the mirror's position"
            )
        if spread is not None and spread > WARN_SPREAD_MM:
            warnings.append(
                f"their disagreement spreads by {spread:.3f} mm (more than {WARN_SPREAD_MM} "
                "mm): the mirror may not be at 45°"
            )
        return {
            "frames_with_both_views": self.frames,
            "mean_x_disagreement_mm": self.mean_mm if self.frames else None,
            "spread_x_disagreement_mm": spread,
            "warning": "; ".join(warnings) or None,
        }
