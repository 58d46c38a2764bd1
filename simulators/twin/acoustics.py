"""The transducer's acoustic field and the time-averaged radiation force on one sphere.

The transducer face is at x = 0 and its wave travels along +x. Standing wave:
p = p_a cos(kx) cos(ωt), a pressure antinode at x = 0, p_a the standing-wave amplitude;
travelling wave: amplitude p_a. The local amplitude decays by viscous attenuation,
p_a e^{−α x} with α = 2μω²/(3ρ0c0³), for x > 0 (at and behind the face it is p_a).

Acoustic periods (µs) are far shorter than the swimmer's (0.1 s), so only the time-averaged
force matters; in burst mode it is the continuous force times the duty cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

from simulators.twin.materials import ElasticSolid, Fluid
from simulators.twin.scattering import (
    radiation_force_standing,
    radiation_force_travelling,
    scattering_coefficients,
    wavenumber_1_m,
)

Wave = Literal["standing", "travelling"]


@dataclass(frozen=True)
class Burst:
    """`cycles` periods of the carrier, repeated `rate_hz` times per second."""

    cycles: int
    rate_hz: float

    def __post_init__(self) -> None:
        if self.cycles < 1 or not self.rate_hz > 0:
            raise ValueError(f"burst needs cycles ≥ 1 and a positive rate, got {self!r}")

    def duty(self, frequency_hz: float) -> float:
        """cycles × burst rate / frequency (the thesis' eqs. 5.7–5.9, corrected)."""
        duty = self.cycles * self.rate_hz / frequency_hz
        if duty > 1.0:
            raise ValueError(
                f"burst of {self.cycles} cycles at {self.rate_hz} Hz does not fit a "
                f"{frequency_hz} Hz carrier (duty {duty:.3g} > 1)"
            )
        return duty


@dataclass(frozen=True)
class AcousticField:
    frequency_hz: float
    pressure_amplitude_pa: float
    wave: Wave = "standing"
    burst: Burst | None = None

    def __post_init__(self) -> None:
        if not self.frequency_hz > 0 or self.pressure_amplitude_pa < 0:
            raise ValueError(f"acoustic field needs f > 0 and p_a ≥ 0, got {self!r}")
        if self.wave not in ("standing", "travelling"):
            raise ValueError(f"wave must be 'standing' or 'travelling', got {self.wave!r}")
        _ = self.duty  # a burst that does not fit the carrier is refused here

    @property
    def duty(self) -> float:
        return 1.0 if self.burst is None else self.burst.duty(self.frequency_hz)

    def energy_density_j_m3(self, fluid: Fluid) -> float:
        """E_ac = p_a²/(4ρ0c0²) for the standing wave, p_a²/(2ρ0c0²) for the travelling one."""
        per_energy = 4.0 if self.wave == "standing" else 2.0
        return self.pressure_amplitude_pa**2 / (
            per_energy * fluid.density_kg_m3 * fluid.sound_speed_m_s**2
        )


def attenuation_np_m(fluid: Fluid, frequency_hz: float) -> float:
    """Viscous amplitude attenuation α = 2μω² / (3ρ0c0³), in nepers per metre."""
    omega = 2.0 * math.pi * frequency_hz
    return (
        2.0
        * fluid.viscosity_pa_s
        * omega**2
        / (3.0 * fluid.density_kg_m3 * fluid.sound_speed_m_s**3)
    )


@lru_cache(maxsize=512)
def radiation_force_function(
    sphere_radius_m: float, frequency_hz: float, solid: ElasticSolid, fluid: Fluid, wave: Wave
) -> float:
    """Y_st or Y_p for one sphere size and frequency; computed once and cached."""
    ka = wavenumber_1_m(fluid, frequency_hz) * sphere_radius_m
    s = scattering_coefficients(ka, solid, fluid)
    if wave == "standing":
        return radiation_force_standing(s, ka)
    return radiation_force_travelling(s, ka)


def sphere_force_scale_n(
    sphere_radius_m: float, solid: ElasticSolid, fluid: Fluid, field: AcousticField
) -> float:
    """π a² E Y × duty: the mean force on one sphere where the position factor is one.

    The full force is this times e^{−2α x⁺}, and times sin(2kx) in the standing wave.
    """
    y = radiation_force_function(sphere_radius_m, field.frequency_hz, solid, fluid, field.wave)
    return math.pi * sphere_radius_m**2 * field.energy_density_j_m3(fluid) * y * field.duty
