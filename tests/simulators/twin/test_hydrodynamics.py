"""Resistance matrices against exact resistive-force results and Stokes' closed forms."""

import math

import numpy as np
import pytest
from scipy import integrate

from simulators.twin.geometry import Helix, Swimmer
from simulators.twin.hydrodynamics import (
    drag_coefficients,
    ellipsoid_drag,
    shift_resistance,
    swimmer_resistance,
    tail_quadrature,
    tail_resistance,
)
from simulators.twin.materials import solid
from simulators.twin.presets import PRINTED_HEAD, PRINTED_HELIX

MU = 1.0  # Pa·s
HELICES = [
    PRINTED_HELIX,
    Helix(370e-6, 250e-6, 80e-6, 3.0, "left"),
    Helix(0.86e-3, 0.55e-3, 56e-6, 4.0),
    Helix(1.36e-3, 0.5e-3, 56e-6, 2.7),
]


def _tail(helix: Helix, nodes: int = 16, about=None) -> np.ndarray:
    about = helix.centroid_m if about is None else about
    return tail_resistance(
        tail_quadrature(helix, nodes), drag_coefficients(helix, MU, "gray-hancock"), about
    )


@pytest.mark.parametrize("helix", HELICES)
def test_resistance_is_symmetric_positive_definite(helix):
    r = _tail(helix)
    np.testing.assert_allclose(r, r.T, rtol=0, atol=1e-12 * np.abs(r).max())
    assert np.linalg.eigvalsh(r).min() > 0


@pytest.mark.parametrize("helix", HELICES)
def test_quadrature_is_converged(helix):
    coarse, fine = _tail(helix, 16), _tail(helix, 48)
    scale = np.sqrt(np.outer(np.diag(fine), np.diag(fine)))
    assert np.abs(coarse - fine).max() / scale.max() < 1e-10
    # …and it is not converged with too few nodes, so the check has teeth.
    assert np.abs(_tail(helix, 3) - fine).max() / scale.max() > 1e-6


@pytest.mark.parametrize("helix", HELICES)
def test_axial_entries_match_exact_rft_along_a_helix(helix):
    """Along a helix the tangent makes a constant angle with the axis, so the axial entries
    integrate in closed form: with cψ = λ/Λ, sψ = 2πA/Λ and the reference on the axis,
    R_xx = L(c_t cψ² + c_n sψ²), R_xΩx = χ(c_t − c_n) A sψ cψ L,
    R_ΩxΩx = A² L (c_n cψ² + c_t sψ²)."""
    c = drag_coefficients(helix, MU, "gray-hancock")
    cos_psi = helix.pitch_m / helix.contour_per_turn_m
    sin_psi = 2 * math.pi * helix.amplitude_m / helix.contour_per_turn_m
    length, a = helix.arc_length_m, helix.amplitude_m
    r = _tail(helix, about=np.array([0.3e-3, 0.0, 0.0]))
    assert r[0, 0] == pytest.approx(length * (c.tangential * cos_psi**2 + c.normal * sin_psi**2))
    assert r[0, 3] == pytest.approx(
        helix.chirality * (c.tangential - c.normal) * a * sin_psi * cos_psi * length
    )
    assert r[3, 3] == pytest.approx(
        a**2 * length * (c.normal * cos_psi**2 + c.tangential * sin_psi**2)
    )


def test_vanishing_amplitude_gives_a_straight_rod():
    helix = Helix(pitch_m=1e-3, amplitude_m=1e-10, filament_diameter_m=0.2e-3, turns=4.0)
    c = drag_coefficients(helix, MU, "gray-hancock")
    r = _tail(helix)
    length = helix.arc_length_m
    assert r[1, 1] == pytest.approx(c.normal * length, rel=1e-9)
    assert r[2, 2] == pytest.approx(c.normal * length, rel=1e-9)
    assert r[4, 4] == pytest.approx(c.normal * length**3 / 12, rel=1e-9)


def test_gray_hancock_coefficients():
    helix = PRINTED_HELIX
    c = drag_coefficients(helix, 2.0, "gray-hancock")
    assert c.tangential == pytest.approx(2 * math.pi * 2.0 / (math.log(2 * 1e-3 / 0.1e-3) - 0.5))
    assert c.normal == 2 * c.tangential
    lighthill = drag_coefficients(helix, 2.0, "lighthill")
    assert 1.3 < lighthill.normal / lighthill.tangential < 2.0
    with pytest.raises(ValueError, match="drag model"):
        drag_coefficients(helix, 2.0, "stokeslet")  # type: ignore[arg-type]


def test_sphere_drag_is_stokes():
    a = 0.3e-3
    drag = ellipsoid_drag((a, a, a), MU)
    np.testing.assert_allclose(drag.translational, 6 * math.pi * MU * a, rtol=1e-10)
    np.testing.assert_allclose(drag.rotational, 8 * math.pi * MU * a**3, rtol=1e-10)


@pytest.mark.parametrize("aspect", [1.2, 1.875, 5.0])
def test_prolate_spheroid_drag_matches_chwang_and_wu(aspect):
    a = 0.75e-3
    b = a / aspect
    e = math.sqrt(1 - (b / a) ** 2)
    log_e = math.log((1 + e) / (1 - e))
    axial = 6 * math.pi * MU * a * (8 / 3) * e**3 / (-2 * e + (1 + e**2) * log_e)
    transverse = 6 * math.pi * MU * a * (16 / 3) * e**3 / (2 * e + (3 * e**2 - 1) * log_e)
    spin = 8 * math.pi * MU * a**3 * (4 / 3) * e**3 * (1 - e**2) / (2 * e - (1 - e**2) * log_e)
    tumble = 8 * math.pi * MU * a**3 * (4 / 3) * e**3 * (2 - e**2) / (-2 * e + (1 + e**2) * log_e)
    drag = ellipsoid_drag((a, b, b), MU)
    np.testing.assert_allclose(drag.translational, [axial, transverse, transverse], rtol=1e-8)
    np.testing.assert_allclose(drag.rotational, [spin, tumble, tumble], rtol=1e-8)


def test_a_triaxial_ellipsoids_drag_is_jefferys_integrals_done_numerically():
    """No closed form to compare with here: Jeffery's integrals by adaptive quadrature, over
    the semi-axes in units of the largest (χ0 scales as 1/length, α_i as 1/length³)."""
    semi_axes_m = (0.9e-3, 0.4e-3, 0.15e-3)
    scale_m = max(semi_axes_m)
    unit_a2 = (np.array(semi_axes_m) / scale_m) ** 2

    def integral(power_of: int | None) -> float:
        def f(lam: float) -> float:
            delta = math.sqrt(np.prod(unit_a2 + lam))
            return 1.0 / (delta if power_of is None else (unit_a2[power_of] + lam) * delta)

        return integrate.quad(f, 0.0, np.inf, epsabs=0.0, epsrel=1e-12, limit=200)[0]

    chi0 = integral(None) / scale_m
    alpha = np.array([integral(i) for i in range(3)]) / scale_m**3
    a2 = unit_a2 * scale_m**2
    drag = ellipsoid_drag(semi_axes_m, MU)
    translational = 16 * math.pi * MU / (chi0 + a2 * alpha)
    np.testing.assert_allclose(drag.translational, translational, rtol=1e-9)
    j, k = [1, 2, 0], [2, 0, 1]
    rotational = 16 * math.pi * MU * (a2[j] + a2[k]) / (3 * (a2[j] * alpha[j] + a2[k] * alpha[k]))
    np.testing.assert_allclose(drag.rotational, rotational, rtol=1e-9)


def test_shifting_the_reference_point_matches_integrating_about_it():
    helix = HELICES[1]
    p, q = np.array([0.1e-3, 0.2e-3, -0.3e-3]), np.array([-0.4e-3, 0.05e-3, 0.1e-3])
    np.testing.assert_allclose(
        shift_resistance(_tail(helix, about=p), p - q),
        _tail(helix, about=q),
        rtol=1e-10,
        atol=1e-22,
    )


def test_head_adds_drag_and_keeps_the_matrix_spd():
    tail_only = Swimmer(PRINTED_HELIX, None, solid("resin"), solid("ndfeb"), 6e-4)
    with_head = Swimmer(PRINTED_HELIX, PRINTED_HEAD, solid("resin"), solid("ndfeb"), 6e-4)
    r_head = swimmer_resistance(with_head, MU)
    # Same reference point for both: the headed swimmer's centre of mass.
    r_tail = shift_resistance(
        swimmer_resistance(tail_only, MU),
        tail_only.centre_of_mass_m - with_head.centre_of_mass_m,
    )
    assert np.linalg.eigvalsh(r_head).min() > 0
    assert np.linalg.eigvalsh(r_head - r_tail).min() > -1e-12 * np.abs(r_head).max()
