"""Chain of spheres: construction rules, the compiled evaluation, and the thesis' trends."""

import math

import numpy as np
import pytest

from simulators.twin.acoustics import AcousticField, attenuation_np_m, radiation_force_function
from simulators.twin.chain import (
    MIN_HELIX_SPHERES,
    acoustic_load,
    default_sphere_count,
    head_chain,
    helix_chain,
)
from simulators.twin.geometry import Head, Helix
from simulators.twin.materials import fluid, solid
from simulators.twin.presets import ACOUSTIC_HELIX
from simulators.twin.scattering import wavenumber_1_m

NICKEL, WATER = solid("nickel"), fluid("water")


def _force(helix: Helix, field: AcousticField, n_spheres=None, tilt_deg=0.0, medium=WATER):
    """Force and torque with the helix along x spanning [−N·P, 0] (the CLI's default pose)."""
    chain = helix_chain(helix, NICKEL, n_spheres)
    load = acoustic_load([chain], medium, field, helix.centroid_m)
    t = math.radians(tilt_deg)
    rotation = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    midpoint = np.array([0.5 * helix.axial_length_m, 0, 0])
    com = np.array([-0.5 * helix.axial_length_m, 0, 0]) + rotation @ (helix.centroid_m - midpoint)
    return load.force_torque(com, rotation)


def test_spheres_hold_the_filament_volume_in_equal_arc_cells():
    chain = helix_chain(ACOUSTIC_HELIX, NICKEL)
    assert chain.count * 4 / 3 * math.pi * chain.radius_m**3 == pytest.approx(
        ACOUSTIC_HELIX.volume_m3
    )
    gaps = np.linalg.norm(np.diff(chain.centres_m, axis=0), axis=1)
    np.testing.assert_allclose(gaps, gaps[0], rtol=1e-12)
    # First and last centres half a cell from the ends.
    half_cell_rad = 0.5 * ACOUSTIC_HELIX.phase_span_rad / chain.count
    np.testing.assert_allclose(
        chain.centres_m[[0, -1]],
        ACOUSTIC_HELIX.centreline_m(
            np.array([half_cell_rad, ACOUSTIC_HELIX.phase_span_rad - half_cell_rad])
        ),
    )


def test_default_count_is_one_per_filament_diameter_and_at_least_21():
    assert default_sphere_count(ACOUSTIC_HELIX) == round(ACOUSTIC_HELIX.arc_length_m / 80e-6) == 61
    stubby = Helix(pitch_m=1e-3, amplitude_m=0.1e-3, filament_diameter_m=0.3e-3, turns=1.0)
    assert default_sphere_count(stubby) == MIN_HELIX_SPHERES


def test_head_chain_keeps_the_head_volume():
    head = Head(0.8e-3, 1.5e-3)
    chain = head_chain(head, np.array([4.75e-3, 0, 0]), solid("ndfeb"))
    assert chain.count == 2
    assert chain.count * 4 / 3 * math.pi * chain.radius_m**3 == pytest.approx(head.volume_m3)
    np.testing.assert_allclose(chain.centres_m.mean(axis=0), [4.75e-3, 0, 0])


@pytest.mark.parametrize("wave", ["standing", "travelling"])
def test_compiled_sum_matches_a_direct_sum_over_spheres(wave):
    glycerol = fluid("glycerol")
    field = AcousticField(3.5e6, 2e5, wave)
    chain = helix_chain(ACOUSTIC_HELIX, NICKEL, 33)
    load = acoustic_load([chain], glycerol, field, ACOUSTIC_HELIX.centroid_m)
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    position = np.array([1.3e-3, 2e-4, -1e-4])
    force, torque = load.force_torque(position, q)

    k, alpha = wavenumber_1_m(glycerol, 3.5e6), attenuation_np_m(glycerol, 3.5e6)
    y = radiation_force_function(chain.radius_m, 3.5e6, NICKEL, glycerol, wave)
    energy = field.energy_density_j_m3(glycerol)
    levers = (chain.centres_m - ACOUSTIC_HELIX.centroid_m) @ q.T
    x = position[0] + levers[:, 0]
    per_sphere = math.pi * chain.radius_m**2 * energy * y * np.exp(-2 * alpha * np.maximum(x, 0))
    if wave == "standing":
        per_sphere = per_sphere * np.sin(2 * k * x)
    forces = np.outer(per_sphere, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(force, forces.sum(axis=0), rtol=1e-12)
    np.testing.assert_allclose(torque, np.cross(levers, forces).sum(axis=0), rtol=1e-10, atol=1e-25)


def test_a_uniform_force_field_exerts_no_torque_about_the_centre_of_mass():
    # Travelling wave in a nearly inviscid fluid: every sphere feels the same push.
    thin = fluid("water").with_viscosity(1e-12)
    force, torque = _force(
        ACOUSTIC_HELIX, AcousticField(1e6, 1e5, "travelling"), tilt_deg=35, medium=thin
    )
    lever = ACOUSTIC_HELIX.arc_length_m
    assert force[0] > 0
    assert np.linalg.norm(torque) < 1e-12 * force[0] * lever


def test_force_scales_with_filament_diameter_squared():
    # Gor'kov regime (ka ≈ 0.06 at 0.3 MHz): each sphere's force ∝ a³ ∝ d² at fixed N_sph.
    field = AcousticField(0.3e6, 1e5, "standing")
    thin = Helix(370e-6, 250e-6, 40e-6, 3.0)
    thick = Helix(370e-6, 250e-6, 80e-6, 3.0)
    ratio = _force(thick, field, 61)[0][0] / _force(thin, field, 61)[0][0]
    assert ratio == pytest.approx(4.0, rel=0.01)


def test_force_grows_linearly_with_helix_diameter():
    field = AcousticField(0.3e6, 1e5, "standing")
    diameters = np.linspace(300e-6, 700e-6, 9)
    forces = np.array(
        [_force(Helix(370e-6, 0.5 * d, 80e-6, 3.0), field, 61)[0][0] for d in diameters]
    )
    slope, intercept = np.polyfit(diameters, forces, 1)
    residual = forces - (slope * diameters + intercept)
    assert np.abs(residual).max() < 0.01 * np.abs(forces).max()
    assert abs(slope * diameters[-1]) > 2 * abs(intercept)  # mostly proportional, not an offset


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0])
def test_force_and_torque_converge_in_the_number_of_spheres(tilt_deg):
    """Where each sphere is small against the wavelength (ka ≈ 0.06 here). At ka ≈ 1 the
    answer keeps a dependence on N_sph, because equal-volume spheres shrink as N_sph grows."""
    field = AcousticField(0.3e6, 1e5, "standing")
    default_f, default_t = _force(ACOUSTIC_HELIX, field, None, tilt_deg)
    fine_f, fine_t = _force(ACOUSTIC_HELIX, field, 400, tilt_deg)
    assert np.linalg.norm(default_f - fine_f) < 0.01 * np.linalg.norm(fine_f)
    assert np.linalg.norm(default_t - fine_t) < 0.01 * np.linalg.norm(fine_t)
    # Torques need the helix's lateral shape: five spheres are far off (the thesis' ~20).
    _, coarse_t = _force(ACOUSTIC_HELIX, field, 5, tilt_deg)
    assert np.linalg.norm(coarse_t - fine_t) > 0.5 * np.linalg.norm(fine_t)
