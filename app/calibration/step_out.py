"""The coil constants checked from the rig: the rate at which the swimmer steps out of the field.

Below step-out the magnet follows the rotating field with a lag; the largest torque the field
can give, m·B, balances the rotational drag at the step-out rate: m·B = 2π f_so / M_ΩΩ, M_ΩΩ the
swimmer's rotational mobility about its axis (the twin's resistance matrix for the configured
swimmer and fluid). Comparing that m·B with the configured moment times the field the coil
constants promise tells whether the constants (or the moment, or the fluid) are what the
configuration says.

How step-out is seen by the camera alone: below it, the propulsion speed grows in proportion to
the rate (a fixed advance per turn); above it, the swimmer slips and the speed falls. The speed
is taken from a rising and a sinking measurement at the same rate (pusher then puller with the
head up, the other way round with it down), u = (v₊ − v₋) / 2, so that sinking under gravity,
(v₊ + v₋) / 2, cancels out of it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

# A rate that keeps this fraction of the lowest rate's advance per turn is followed. A dipole
# slipping just above step-out keeps f − √(f² − f_so²) of f, which is 0.85 f at 1.011 f_so:
# the rate found is that much high, and a swimmer lagging near step-out is not taken for slipped.
SYNCHRONOUS = 0.85
WARN_ABOVE = 0.10  # the measured and configured m·B differ by more than this: say so


@dataclass
class StepOutSearch:
    """Which rate to measure next: up through `rates_hz` (ascending, the lowest one below
    step-out) until the swimmer slips, then halving the interval between the last rate it
    followed and the first it did not, down to `resolution_hz`."""

    rates_hz: Sequence[float]
    resolution_hz: float
    advance_mm_per_turn: float | None = None  # at the lowest rate
    followed_hz: float | None = None
    slipped_hz: float | None = None
    points: list[tuple[float, float]] = field(default_factory=list)  # (rate, propulsion mm/s)

    def __post_init__(self) -> None:
        if not self.rates_hz or any(r <= 0 for r in self.rates_hz):
            raise ValueError(f"needs positive rates, got {list(self.rates_hz)}")
        self.rates_hz = sorted(self.rates_hz)

    def next_rate(self) -> float | None:
        """The rate to measure, or None when the search is done."""
        if self.slipped_hz is None:
            remaining = [r for r in self.rates_hz if r > (self.followed_hz or 0.0)]
            return remaining[0] if remaining else None
        low = self.followed_hz or 0.0
        if self.slipped_hz - low <= self.resolution_hz:
            return None
        return 0.5 * (low + self.slipped_hz)

    def record(self, rate_hz: float, propulsion_mm_s: float) -> None:
        """The propulsion speed measured at `rate_hz`. ValueError when the lowest rate does not
        propel the swimmer: it is not in the field, or that rate is already above step-out."""
        self.points.append((rate_hz, propulsion_mm_s))
        if self.advance_mm_per_turn is None:
            if not propulsion_mm_s > 0:
                raise ValueError(
                    f"the swimmer does not advance at {rate_hz:g} Hz ({propulsion_mm_s:.3g} "
                    "mm/s): start below step-out, with the swimmer in view"
                )
            self.advance_mm_per_turn = propulsion_mm_s / rate_hz
            self.followed_hz = rate_hz
            return
        if propulsion_mm_s >= SYNCHRONOUS * self.advance_mm_per_turn * rate_hz:
            self.followed_hz = max(self.followed_hz or 0.0, rate_hz)
        else:
            self.slipped_hz = min(self.slipped_hz or math.inf, rate_hz)

    def step_out_hz(self) -> tuple[float, float]:
        """The step-out rate's interval: (last rate followed, first rate slipped)."""
        if self.slipped_hz is None or self.followed_hz is None:
            highest = max(self.rates_hz)
            raise ValueError(
                f"the swimmer followed the field up to {highest:g} Hz: lower the field or "
                "measure at higher rates"
            )
        return self.followed_hz, self.slipped_hz


def moment_field_a_m2_t(step_out_hz: float, rotational_mobility_rad_s_n_m: float) -> float:
    """m·B (A·m²·T, i.e. N·m) from the step-out rate and the rotational mobility about the axis."""
    return 2.0 * math.pi * step_out_hz / rotational_mobility_rad_s_n_m


def step_out_rate_hz(moment_field_n_m: float, rotational_mobility_rad_s_n_m: float) -> float:
    """The inverse: where the configured m·B predicts step-out."""
    return moment_field_n_m * rotational_mobility_rad_s_n_m / (2.0 * math.pi)


def coil_check(
    step_out_hz: tuple[float, float],
    rotational_mobility_rad_s_n_m: float,
    moment_am2: float,
    field_t: float,
) -> dict[str, object]:
    """The measured m·B with its uncertainty (the step-out interval's half-width), the configured
    one, their ratio, and a warning when they differ by more than WARN_ABOVE."""
    low, high = step_out_hz
    measured = moment_field_a_m2_t(0.5 * (low + high), rotational_mobility_rad_s_n_m)
    spread = moment_field_a_m2_t(0.5 * (high - low), rotational_mobility_rad_s_n_m)
    configured = moment_am2 * field_t
    ratio = measured / configured
    report: dict[str, object] = {
        "step_out_hz": 0.5 * (low + high),
        "step_out_interval_hz": [low, high],
        "predicted_step_out_hz": step_out_rate_hz(configured, rotational_mobility_rad_s_n_m),
        "moment_field_measured_n_m": measured,
        "moment_field_uncertainty_n_m": spread,
        "moment_field_configured_n_m": configured,
        "ratio": ratio,
        "warning": None,
    }
    if abs(ratio - 1.0) > WARN_ABOVE:
        report["warning"] = (
            f"m·B measured {measured:.3g} N·m is {ratio:.2f}× the configured {configured:.3g} "
            f"N·m: check the coil constants (turns, radius, amplifier A/V), the magnet's moment "
            "and the fluid's viscosity"
        )
    return report
