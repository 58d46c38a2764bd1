"""Radiation force functions against `osaft` (an independent implementation of Hasegawa &
Yosioka's surface-stress formulation; ours is the far-field momentum flux) and their limits."""

import math

import numpy as np
import osaft
import pytest

from simulators.twin.materials import ElasticSolid, fluid, solid
from simulators.twin.scattering import (
    contrast_factor,
    gorkov_coefficients,
    radiation_force_standing,
    radiation_force_travelling,
    scattering_coefficients,
    series_length,
    wavenumber_1_m,
)

WATER = fluid("water")
FREQUENCY_HZ = 1.0e6
P0_PA = 1.0e5
POSITION_RAD = 0.3  # k·h, the sphere's distance from the antinode
KA_GRID = np.geomspace(0.02, 4.0, 15)


def _osaft_y(model, solid_or_density, ka: float, wave: str) -> float:
    """Y from osaft's force in newtons, with our energy-density normalisation."""
    k = wavenumber_1_m(WATER, FREQUENCY_HZ)
    radius = ka / k
    common = dict(
        f=FREQUENCY_HZ,
        R_0=radius,
        rho_f=WATER.density_kg_m3,
        c_f=WATER.sound_speed_m_s,
        p_0=P0_PA,
        N_max=series_length(ka),
    )
    if isinstance(solid_or_density, ElasticSolid):
        common.update(
            rho_s=solid_or_density.density_kg_m3,
            E_s=solid_or_density.youngs_modulus_pa,
            nu_s=solid_or_density.poisson_ratio,
        )
    else:
        common.update(rho_s=solid_or_density)
    energy = P0_PA**2 / (4 * WATER.density_kg_m3 * WATER.sound_speed_m_s**2)
    if wave == "standing":
        arf = model.ARF(wave_type=osaft.WaveType.STANDING, position=POSITION_RAD, **common)
        return arf.compute_arf() / (math.pi * radius**2 * energy * math.sin(2 * POSITION_RAD))
    arf = model.ARF(wave_type=osaft.WaveType.TRAVELLING, **common)
    return arf.compute_arf() / (math.pi * radius**2 * 2 * energy)


@pytest.mark.parametrize("material", ["nickel", "nylon"])
@pytest.mark.parametrize("ka", KA_GRID)
def test_radiation_force_functions_match_osaft(material, ka):
    s = scattering_coefficients(ka, solid(material), WATER)
    assert radiation_force_standing(s, ka) == pytest.approx(
        _osaft_y(osaft.hasegawa1969, solid(material), ka, "standing"), rel=1e-6
    )
    assert radiation_force_travelling(s, ka) == pytest.approx(
        _osaft_y(osaft.hasegawa1969, solid(material), ka, "travelling"), rel=1e-6
    )


@pytest.mark.parametrize("material", ["nickel", "nylon", "ndfeb", "resin"])
def test_lossless_sphere_conserves_energy(material):
    # An elastic sphere absorbs nothing: |1 + 2 s_n| = 1 in every order (unitarity).
    s = scattering_coefficients(2.5, solid(material), fluid("glycerol"))
    np.testing.assert_allclose(np.abs(1 + 2 * s), 1.0, atol=1e-12)


@pytest.mark.parametrize("material", ["nickel", "nylon"])
@pytest.mark.parametrize("ka", [1e-3, 3e-3, 1e-2])
def test_small_spheres_reach_the_gorkov_limit(material, ka):
    """Y_st → 4 ka Φ (Gor'kov/Bruus) and Y_p → (4/9)(ka)⁴ (f1² + f1 f2 + ¾ f2²), with
    relative corrections of order (ka)²."""
    s = scattering_coefficients(ka, solid(material), WATER)
    f1, f2 = gorkov_coefficients(solid(material), WATER)
    gorkov_st = 4 * ka * contrast_factor(solid(material), WATER)
    gorkov_p = 4 / 9 * ka**4 * (f1**2 + f1 * f2 + 0.75 * f2**2)
    assert radiation_force_standing(s, ka) == pytest.approx(gorkov_st, rel=10 * ka**2)
    assert radiation_force_travelling(s, ka) == pytest.approx(gorkov_p, rel=10 * ka**2)


@pytest.mark.parametrize("density", [1100.0, 8900.0])
@pytest.mark.parametrize("ka", [0.05, 0.5, 2.0])
def test_stiff_elastic_sphere_tends_to_kings_rigid_sphere(density, ka):
    """Wave speeds 1000× nickel's make the sphere rigid: King's (1934) theory (osaft)."""
    rigid = ElasticSolid("rigid", density, 5639e3, 2970e3)
    s = scattering_coefficients(ka, rigid, WATER)
    assert radiation_force_standing(s, ka) == pytest.approx(
        _osaft_y(osaft.king1934, density, ka, "standing"), rel=1e-5
    )
    assert radiation_force_travelling(s, ka) == pytest.approx(
        _osaft_y(osaft.king1934, density, ka, "travelling"), rel=1e-5
    )


def test_kings_small_rigid_sphere_factor():
    # King: F = 4π a³ k E sin(2kh) (5ρ̃ − 2)/(3(2ρ̃ + 1)) for a small rigid sphere.
    density_ratio, ka = 3.0, 2e-3
    rigid = ElasticSolid("rigid", density_ratio * 1000.0, 5639e3, 2970e3)
    y = radiation_force_standing(scattering_coefficients(ka, rigid, WATER), ka)
    king = 4 * ka * (5 * density_ratio - 2) / (3 * (2 * density_ratio + 1))
    assert y == pytest.approx(king, rel=1e-5)


def test_series_is_converged():
    ka = 4.0
    s = scattering_coefficients(ka, solid("nickel"), WATER)
    longer = scattering_coefficients(ka, solid("nickel"), WATER, n_max=len(s) + 10)
    assert radiation_force_standing(longer, ka) == pytest.approx(
        radiation_force_standing(s, ka), rel=1e-14
    )
    assert abs(s[-1]) < 1e-15
