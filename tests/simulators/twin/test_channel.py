"""Channel flows against their definitions, and the wall's contact rules."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simulators.twin.channel import Channel, contact_force_torque, flow_at, push_inside
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion
from simulators.twin.vectors import rotation_matrix


def test_swirl_is_a_rigid_rotation_about_the_channel_axis():
    gamma = 0.7
    rng = np.random.default_rng(0)
    for point in rng.uniform(-1e-3, 1e-3, size=(5, 3)):
        ux, uy, uz, wx, wy, wz = flow_at(*point, gamma, 0.0, 1.5e-3)
        np.testing.assert_allclose([ux, uy, uz], np.cross([gamma, 0, 0], point), atol=1e-18)
        assert (wx, wy, wz) == (gamma, 0.0, 0.0)


def test_poiseuille_profile_and_its_rotation_rate_is_half_the_vorticity():
    u_max, radius = 2e-3, 1.5e-3
    point = np.array([0.01, 0.4e-3, -0.7e-3])
    ux, uy, uz, wx, wy, wz = flow_at(*point, 0.0, u_max, radius)
    assert ux == pytest.approx(u_max * (1 - (0.4**2 + 0.7**2) / 1.5**2))
    assert (uy, uz) == (0.0, 0.0)
    h = 1e-9

    def u(p):
        return np.array(flow_at(*p, 0.0, u_max, radius)[:3])

    grad = np.array(
        [(u(point + h * e) - u(point - h * e)) / (2 * h) for e in np.eye(3)]
    )  # grad[j, i] = ∂u_i/∂x_j
    curl = np.array([grad[1, 2] - grad[2, 1], grad[2, 0] - grad[0, 2], grad[0, 1] - grad[1, 0]])
    np.testing.assert_allclose([wx, wy, wz], 0.5 * curl, rtol=1e-6, atol=1e-12)
    assert flow_at(0.0, 2e-3, 0.0, 0.0, u_max, radius)[0] == 0.0  # no flow outside the wall


def test_wall_spring_pushes_a_sample_back_and_exerts_its_torque():
    radius, stiffness = 1.0e-3, 50.0
    points = np.array([[0.5e-3, 0.95e-3, 0.0], [0.0, 0.0, 0.0]])
    radii = np.array([0.1e-3, 0.1e-3])
    fx, fy, fz, tx, ty, tz = contact_force_torque(
        np.array([0.01, 0.0, 0.0]), np.eye(3), points, radii, radius, 0.0, stiffness
    )
    depth = 0.95e-3 + 0.1e-3 - radius
    np.testing.assert_allclose([fx, fy, fz], [0.0, -stiffness * depth, 0.0])
    np.testing.assert_allclose([tx, ty, tz], np.cross(points[0], [0.0, -stiffness * depth, 0.0]))
    inside = contact_force_torque(
        np.array([0.01, 0, 0]), np.eye(3), points * 0.5, radii, radius, 0.0, stiffness
    )
    assert inside == (0.0,) * 6


def test_floor_spring_pushes_up():
    fx, *_ = contact_force_torque(
        np.array([0.05e-3, 0, 0]), np.eye(3), np.zeros((1, 3)), np.array([0.1e-3]), 1e-3, 0.0, 10.0
    )
    assert fx == pytest.approx(10.0 * 0.05e-3)


def _outline():
    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")))
    state = twin.state
    points, radii = twin.outline_m(state)
    return (points - state.position_m) @ state.rotation, radii  # back to body offsets


@given(
    axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1),
    angle=st.floats(0, 2 * math.pi),
    offset=st.tuples(st.floats(-1e-2, 6e-2), st.floats(-8e-3, 8e-3), st.floats(-8e-3, 8e-3)),
)
def test_push_inside_always_ends_with_every_sample_inside(axis, angle, offset):
    body, radii = _outline()
    radius = 5e-3  # wide enough for any orientation of the 5.5 mm swimmer
    rotation = rotation_matrix(axis_angle_quaternion(np.array(axis), angle))
    position = np.array(offset, dtype=float)
    assert push_inside(position, rotation, body, radii, radius, 0.0)
    lab = position + body @ rotation.T
    assert np.all(np.hypot(lab[:, 1], lab[:, 2]) + radii <= radius)
    assert np.all(lab[:, 0] - radii >= 0.0)


def test_push_inside_reports_a_body_that_cannot_fit():
    body, radii = _outline()
    lying = rotation_matrix(axis_angle_quaternion(np.array([0.0, 0.0, 1.0]), 0.5 * math.pi))
    assert not push_inside(np.array([0.02, 0.0, 0.0]), lying, body, radii, 1.5e-3, 0.0)


def test_a_swimmer_wider_than_the_channel_is_refused():
    narrow = Channel(radius_m=0.35e-3)  # the head alone is 0.8 mm wide
    config = TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=narrow)
    with pytest.raises(ValueError, match="does not fit"):
        Twin(config)
