"""Where a target may be: inside the channel and in the camera's view. The engine checks every
target it is given; the rig checks a campaign's targets when it is queued, so a campaign that
would steer at a target out of reach is refused before it waits its turn."""

from __future__ import annotations

import math
from collections.abc import Sequence

from app.config import RigConfig


def check_target(config: RigConfig, target_mm: Sequence[float]) -> None:
    """ValueError saying where the target is and where it could be."""
    x_mm, y_mm, z_mm = target_mm
    radius_mm = 0.5 * config.channel.diameter_mm
    if not math.hypot(y_mm, z_mm) < radius_mm:
        raise ValueError(
            f"target ({y_mm:.3g}, {z_mm:.3g}) mm is not inside the {2 * radius_mm:.3g} mm channel"
        )
    low_mm = config.camera.x_origin_mm
    high_mm = low_mm + config.camera.roi_xy[2] * config.camera.mm_per_px
    if not low_mm < x_mm < high_mm:
        raise ValueError(
            f"target x {x_mm:.4g} mm is outside the view, {low_mm:.4g}–{high_mm:.4g} mm"
        )
