"""Observables on synthetic tracks whose answers are known."""

import math

import numpy as np
import pytest

from simulators.twin.observables import mason_number, path_radius_m, turns_about_x, wobble_angle_rad
from simulators.twin.presets import PRINTED_HELIX
from simulators.twin.twin import axis_angle_quaternion


def test_path_radius_of_a_noisy_drifting_circle():
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 3 * 2 * math.pi, 900)
    track = np.column_stack([0.2e-3 + 0.4e-3 * np.cos(t), -0.1e-3 + 0.4e-3 * np.sin(t)])
    track += rng.normal(scale=5e-6, size=track.shape)
    assert path_radius_m(track) == pytest.approx(0.4e-3, rel=0.01)
    # A quarter-turn arc is enough to see the circle.
    assert path_radius_m(track[:100]) == pytest.approx(0.4e-3, rel=0.05)


def test_a_straight_drift_has_no_path_radius_and_a_point_has_zero():
    line = np.column_stack([np.linspace(0, 1e-3, 50), np.linspace(0, 2e-3, 50)])
    assert math.isnan(path_radius_m(line))
    assert path_radius_m(np.zeros((10, 2))) == 0.0


def test_turns_about_x_counts_signed_turns():
    t = np.linspace(0.0, -2.5 * 2 * math.pi, 400)
    vectors = np.column_stack([np.zeros_like(t), np.cos(t), np.sin(t)])
    assert turns_about_x(vectors) == pytest.approx(-2.5)


def test_wobble_is_the_tilt_of_the_axis_as_a_line():
    tilts = [0.0, 0.2, math.pi - 0.2]
    q = np.array([axis_angle_quaternion(np.array([0.0, 1.0, 0.0]), a) for a in tilts])
    np.testing.assert_allclose(wobble_angle_rad(q), [0.0, 0.2, 0.2], atol=1e-12)


def test_mason_number_of_the_lab_operating_point():
    # μ = 1 Pa·s, Λ = √(1² + (0.8π)²) mm, ω = 2π·10 Hz, |m| = 6e-4 A·m², B0 = 5 mT.
    contour = math.sqrt(1.0 + (0.8 * math.pi) ** 2) * 1e-3
    expected = 1.0 * contour**3 * 2 * math.pi * 10 / (6e-4 * 5e-3)
    assert mason_number(PRINTED_HELIX, 1.0, -10.0, 6e-4, 5e-3) == pytest.approx(expected)
    assert expected == pytest.approx(0.414, abs=0.001)
