"""The acoustic field model: burst duty, energy densities, attenuation."""

import math

import pytest

from simulators.twin.acoustics import AcousticField, Burst, attenuation_np_m, sphere_force_scale_n
from simulators.twin.materials import fluid, solid


def test_burst_duty_is_cycles_times_rate_over_frequency():
    # The V384 setting of the thesis: 5 cycles at 5 kHz on 3.5 MHz.
    assert AcousticField(3.5e6, 1e5, burst=Burst(5, 5e3)).duty == pytest.approx(5 * 5e3 / 3.5e6)
    assert AcousticField(3.5e6, 1e5).duty == 1.0


def test_a_burst_longer_than_its_period_is_refused():
    with pytest.raises(ValueError, match="duty"):
        AcousticField(1e3, 1e5, burst=Burst(5, 500.0))


def test_energy_densities_of_standing_and_travelling_waves():
    water = fluid("water")
    standing = AcousticField(1e6, 2e5, "standing").energy_density_j_m3(water)
    travelling = AcousticField(1e6, 2e5, "travelling").energy_density_j_m3(water)
    assert standing == pytest.approx(2e5**2 / (4 * 1000 * 1480**2))
    assert travelling == pytest.approx(2 * standing)


def test_glycerol_attenuation_at_the_v384_frequency():
    # α = 2μω²/(3ρ0c0³): ≈ 36 Np/m in pure glycerol at 3.5 MHz, so 17 % of amplitude over 5 mm.
    alpha = attenuation_np_m(fluid("glycerol"), 3.5e6)
    omega = 2 * math.pi * 3.5e6
    assert alpha == pytest.approx(2 * 1.0 * omega**2 / (3 * 1260 * 1920**3))
    assert 1 - math.exp(-alpha * 5e-3) == pytest.approx(0.165, abs=0.01)


def test_force_scale_is_linear_in_duty_and_quadratic_in_pressure():
    nickel, water = solid("nickel"), fluid("water")
    base = sphere_force_scale_n(40e-6, nickel, water, AcousticField(1e6, 1e5))
    louder = sphere_force_scale_n(40e-6, nickel, water, AcousticField(1e6, 2e5))
    bursts = sphere_force_scale_n(
        40e-6, nickel, water, AcousticField(1e6, 1e5, burst=Burst(10, 1e4))
    )
    assert louder == pytest.approx(4 * base)
    assert bursts == pytest.approx(0.1 * base)
