"""The hover rate from the rig: the swimmer's axial velocity measured at several rotation
rates, a straight line through v(f), and where it crosses zero (the glycerine's viscosity
moves it ~8 % per °C, so it is found on the day). Also the rates that give ∓v for descending
and ascending presets."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def hover_fit(points: Sequence[tuple[float, float]], speed_mm_s: float) -> dict[str, float]:
    """From (rate (Hz), axial velocity (mm/s)) points: f_hover (v = 0), f_down (v = −speed),
    f_up (v = +speed), the slope, and the points' scatter about the line. ValueError when
    the line cannot say (fewer than two points, or a velocity that does not change with the
    rate) or its zero lies outside the rates measured."""
    if len(points) < 2:
        raise ValueError(f"needs the velocity at two rates or more, has {len(points)}")
    rates, velocities = np.array(points, dtype=float).T
    slope, offset = np.polyfit(rates, velocities, 1)
    scatter = float(np.std(velocities - (slope * rates + offset), ddof=min(2, len(points) - 1)))
    if abs(slope) * np.ptp(rates) <= 3 * scatter or slope == 0:
        raise ValueError(
            f"the velocity hardly changes with the rate ({slope:.3g} mm/s per Hz, scatter "
            f"{scatter:.3g} mm/s): is the swimmer in the field and in view?"
        )
    f_hover = -offset / slope
    if not rates.min() <= f_hover <= rates.max():
        raise ValueError(
            f"v = 0 at {f_hover:.3g} Hz, outside the rates measured ({rates.min():.3g}–"
            f"{rates.max():.3g} Hz): measure around it"
        )
    return {
        "f_hover_hz": float(f_hover),
        "f_down_hz": float((-speed_mm_s - offset) / slope),
        "f_up_hz": float((speed_mm_s - offset) / slope),
        "slope_mm_s_per_hz": float(slope),
        "scatter_mm_s": scatter,
    }
