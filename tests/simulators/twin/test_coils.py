"""Coil field map against Biot–Savart by direct quadrature and the Helmholtz closed forms."""

import math

import numpy as np
import pytest
from scipy import special

from simulators.twin.coils import (
    MU0_H_M,
    CoilCurrents,
    CoilSet,
    HelmholtzPair,
    elliptic_ke,
    loop_field,
    rotating_field_currents,
)


@pytest.mark.parametrize("m", [0.0, 1e-8, 0.1, 0.5, 0.9, 0.999, 1 - 1e-9])
def test_elliptic_integrals_match_scipy(m):
    k, e = elliptic_ke(m)
    assert k == pytest.approx(special.ellipk(m), rel=1e-14)
    assert e == pytest.approx(special.ellipe(m), rel=1e-14)


def _biot_savart(radius: float, rho: float, z: float, n: int = 4096) -> tuple[float, float]:
    """Field per ampere of a loop at (ρ, 0, z) by the trapezoid rule (spectral for a circle)."""
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    wire = np.stack([radius * np.cos(phi), radius * np.sin(phi), np.zeros(n)], axis=1)
    dl = np.stack([-np.sin(phi), np.cos(phi), np.zeros(n)], axis=1) * radius * 2 * math.pi / n
    r = np.array([rho, 0.0, z]) - wire
    b = (
        MU0_H_M
        / (4 * math.pi)
        * np.sum(np.cross(dl, r) / np.linalg.norm(r, axis=1)[:, None] ** 3, axis=0)
    )
    return b[0], b[2]


@pytest.mark.parametrize(
    ("rho", "z"), [(0.0, 0.0), (0.0, 0.02), (0.01, 0.0), (0.03, -0.015), (0.06, 0.01)]
)
def test_loop_field_matches_direct_biot_savart(rho, z):
    radius = 0.04
    np.testing.assert_allclose(
        loop_field(radius, rho, z), _biot_savart(radius, rho, z), rtol=1e-10, atol=1e-16
    )


def test_loop_on_axis_closed_form():
    radius, z = 0.05, 0.03
    assert loop_field(radius, 0.0, z)[1] == pytest.approx(
        MU0_H_M * radius**2 / (2 * (radius**2 + z**2) ** 1.5)
    )


def test_helmholtz_centre_value():
    pair = HelmholtzPair(radius_m=0.05, turns=100)
    coils = CoilSet(pairs=(pair, pair, pair), centre_m=(0.0, 0.0, 0.0))
    g = coils.field_per_ampere(np.zeros(3))
    np.testing.assert_allclose(np.diag(g), (4 / 5) ** 1.5 * MU0_H_M * 100 / 0.05, rtol=1e-14)
    assert np.abs(g - np.diag(np.diag(g))).max() < 1e-18


def test_helmholtz_axial_falloff_is_fourth_order():
    pair = HelmholtzPair(radius_m=0.05, turns=1)
    coils = CoilSet(pairs=(pair, pair, pair), centre_m=(0.0, 0.0, 0.0))
    centre = coils.field_per_ampere(np.zeros(3))[0, 0]
    at = coils.field_per_ampere(np.array([0.2 * 0.05, 0.0, 0.0]))[0, 0]
    # The reference's figure: about −0.18 % at 0.2 R; leading term −(144/125)(z/R)⁴.
    assert at / centre - 1 == pytest.approx(-0.0018, abs=0.0001)
    assert at / centre - 1 == pytest.approx(-144 / 125 * 0.2**4, rel=0.05)


def test_off_centre_field_of_the_three_pairs_is_their_superposition():
    coils = CoilSet()
    point = np.array(coils.centre_m) + np.array([0.004, -0.003, 0.002])
    g = coils.field_per_ampere(point)
    for k, pair in enumerate(coils.pairs):
        offset = np.roll(point - coils.centre_m, -k)  # pair axis first
        rho = math.hypot(offset[1], offset[2])
        b_rho = b_ax = 0.0
        for side in (-0.5, 0.5):
            br, bz = _biot_savart(pair.radius_m, rho, offset[0] - side * pair.radius_m)
            b_rho, b_ax = b_rho + br, b_ax + bz
        expected = np.roll(
            pair.turns * np.array([b_ax, b_rho * offset[1] / rho, b_rho * offset[2] / rho]), k
        )
        np.testing.assert_allclose(g[:, k], expected, rtol=1e-9, atol=1e-14)


def test_uniform_option_is_the_centre_value_everywhere():
    coils = CoilSet(uniform=True)
    far = coils.field_per_ampere(np.array([0.08, 0.02, -0.01]))
    np.testing.assert_allclose(far, np.diag(coils.centre_gains_t_per_a))


def test_rotating_field_currents_make_the_thesis_drive_field():
    coils = CoilSet()
    currents = rotating_field_currents(coils, 5e-3, 10.0)
    for t in np.linspace(0.0, 0.1, 7):
        b = coils.field_t(np.array(coils.centre_m), currents.at(t))
        w = 2 * math.pi * 10.0 * t
        np.testing.assert_allclose(b, 5e-3 * np.array([0.0, math.sin(w), math.cos(w)]), atol=1e-15)


def test_currents_waveform():
    currents = CoilCurrents(
        (1.0, 2.0, 0.0), (5.0, 5.0, 0.0), (0.0, 0.5 * math.pi, 0.0), (0.1, 0.0, -0.2)
    )
    np.testing.assert_allclose(
        currents.at(0.05),
        [1.0 * math.sin(math.pi / 2) + 0.1, 2.0 * math.cos(math.pi / 2), -0.2],
        atol=1e-12,
    )
