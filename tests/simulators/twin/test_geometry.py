"""Helix and swimmer geometry against direct numerical integration of the centreline."""

import math

import numpy as np
import pytest

from simulators.twin.geometry import Head, Helix, Swimmer
from simulators.twin.materials import solid
from simulators.twin.presets import PRINTED_HEAD, PRINTED_HELIX


def _dense(helix: Helix, n: int = 200_001):
    phase = np.linspace(0.0, helix.phase_span_rad, n)
    return phase, helix.centreline_m(phase)


@pytest.mark.parametrize("turns", [1.0, 3.0, 2.35])
def test_arc_length_and_centroid_match_numerical_integration(turns):
    helix = Helix(pitch_m=1e-3, amplitude_m=0.4e-3, filament_diameter_m=0.2e-3, turns=turns)
    _, points = _dense(helix)
    segments = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert segments.sum() == pytest.approx(helix.arc_length_m, rel=1e-9)
    midpoints = 0.5 * (points[1:] + points[:-1])
    centroid = (midpoints * segments[:, None]).sum(axis=0) / segments.sum()
    np.testing.assert_allclose(centroid, helix.centroid_m, atol=1e-12)


def test_contour_per_turn_is_the_thesis_lambda():
    helix = PRINTED_HELIX
    pitch_angle = math.atan(math.pi * helix.diameter_m / helix.pitch_m)
    assert helix.contour_per_turn_m == pytest.approx(helix.pitch_m / math.cos(pitch_angle))


def test_tangent_is_the_unit_derivative():
    helix = Helix(1e-3, 0.5e-3, 0.1e-3, 2.0, "left")
    phase = np.linspace(0.0, helix.phase_span_rad, 7)
    step = 1e-6
    numeric = (helix.centreline_m(phase + step) - helix.centreline_m(phase - step)) / (2 * step)
    numeric /= np.linalg.norm(numeric, axis=1)[:, None]
    np.testing.assert_allclose(helix.tangent(phase), numeric, atol=1e-9)


def test_handedness_is_a_mirror_image():
    right = Helix(1e-3, 0.4e-3, 0.2e-3, 2.0, "right")
    left = Helix(1e-3, 0.4e-3, 0.2e-3, 2.0, "left")
    phase = np.linspace(0.0, right.phase_span_rad, 50)
    np.testing.assert_allclose(left.centreline_m(phase), right.centreline_m(phase) * [1, 1, -1])
    # A right-handed helix turns counter-clockwise about +x as it advances along +x.
    t = right.tangent(np.array([0.0]))[0]
    assert np.cross(right.radial_direction(0.0), t)[0] > 0


def test_volume_is_tube_cross_section_times_arc_length():
    helix = PRINTED_HELIX
    assert helix.volume_m3 == pytest.approx(math.pi * 0.1e-3**2 * helix.arc_length_m)


def _swimmer(head: Head | None, angle: float = 0.0) -> Swimmer:
    return Swimmer(PRINTED_HELIX, head, solid("resin"), solid("ndfeb"), 6e-4, angle)


def test_centre_of_mass_sits_between_tail_and_heavy_head():
    swimmer = _swimmer(PRINTED_HEAD)
    tail_mass = 1180.0 * PRINTED_HELIX.volume_m3
    head_mass = 7500.0 * PRINTED_HEAD.volume_m3
    expected_x = (tail_mass * 2.0e-3 + head_mass * (4.0e-3 + 0.75e-3)) / (tail_mass + head_mass)
    assert swimmer.centre_of_mass_m[0] == pytest.approx(expected_x)
    assert swimmer.mass_kg == pytest.approx(tail_mass + head_mass)
    # Buoyancy acts at the centre of volume, below the centre of mass: bottom-heavy upside down.
    assert swimmer.centre_of_volume_m[0] < swimmer.centre_of_mass_m[0]


@pytest.mark.parametrize("angle_deg", [0.0, 90.0, 217.0])
def test_moment_is_perpendicular_to_the_axis_at_the_given_angle(angle_deg):
    swimmer = _swimmer(None, math.radians(angle_deg))
    m = swimmer.moment_body_am2
    assert m[0] == 0.0
    assert np.linalg.norm(m) == pytest.approx(6e-4)
    radial = PRINTED_HELIX.radial_direction(0.5 * PRINTED_HELIX.phase_span_rad)
    cos_angle = m @ radial / 6e-4
    sin_angle = np.cross(radial, m)[0] / 6e-4
    assert math.degrees(math.atan2(sin_angle, cos_angle)) % 360 == pytest.approx(angle_deg)


def test_bad_geometry_is_refused():
    with pytest.raises(ValueError, match="pitch_m"):
        Helix(0.0, 1e-3, 1e-4, 2)
    with pytest.raises(ValueError, match="handedness"):
        Helix(1e-3, 1e-3, 1e-4, 2, "ambi")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="head"):
        Head(0.0, 1e-3)
