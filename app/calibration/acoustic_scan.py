"""The transducer's best carrier frequency from the rig: the swimmer's axial velocity change
Δv (ACOUSTIC minus the START just before it) at each scanned frequency, at one drive. The thesis
scanned 2–5 MHz and chose 3.5 MHz, where the V384 pushed most.

The proposal is the frequency of the largest push (Δv > 0: away from the transducer), with
its Δv and 95 % interval, and the frequencies the data cannot tell from it: those whose
interval reaches the best's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

STEP_HZ = 0.5e6  # the default scan's spacing across the transducer's band


def default_frequencies_hz(band_hz: tuple[float, float]) -> list[float]:
    """The band from edge to edge in `STEP_HZ` steps (2.0, 2.5, …, 5.0 MHz for the V384)."""
    low, high = band_hz
    count = int((high - low) // STEP_HZ)
    return [low + k * STEP_HZ for k in range(count + 1)]


def best_frequency(points: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """From each frequency's {frequency_hz, delta_v_mm_s, delta_v_ci95_mm_s} (Δv None where it
    could not be measured). ValueError when none was measured or none pushed measurably."""
    measured = [p for p in points if p["delta_v_mm_s"] is not None]
    if not measured:
        raise ValueError("no frequency's Δv could be measured: is the swimmer in view?")
    best = max(measured, key=lambda p: p["delta_v_mm_s"])
    if best["delta_v_mm_s"] <= best["delta_v_ci95_mm_s"]:
        raise ValueError(
            f"no frequency pushed measurably: at most {best['delta_v_mm_s']:.3g} ± "
            f"{best['delta_v_ci95_mm_s']:.3g} mm/s; drive harder or check the transducer"
        )
    floor = best["delta_v_mm_s"] - best["delta_v_ci95_mm_s"]
    alike = [
        p["frequency_hz"] for p in measured if p["delta_v_mm_s"] + p["delta_v_ci95_mm_s"] >= floor
    ]
    return {
        "frequency_hz": best["frequency_hz"],
        "delta_v_mm_s": best["delta_v_mm_s"],
        "delta_v_ci95_mm_s": best["delta_v_ci95_mm_s"],
        "frequency_interval_hz": [min(alike), max(alike)],
    }
