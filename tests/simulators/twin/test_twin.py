"""The integrated twin against the physics it must reproduce: propulsion from the mobility
matrix, step-out and wobble against the Mason number, the Einstein relation, buoyancy,
walls; and the integrator's own properties: stability, convergence order, reproducibility."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from simulators.twin.acoustics import AcousticField
from simulators.twin.channel import Channel
from simulators.twin.coils import CoilCurrents, CoilSet, rotating_field_currents
from simulators.twin.geometry import Swimmer
from simulators.twin.integrator import advance
from simulators.twin.materials import fluid, solid
from simulators.twin.observables import mason_number, path_radius_m, summarize, turns_about_x
from simulators.twin.presets import PRINTED_HEAD, PRINTED_HELIX
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion

BOLTZMANN_J_K = 1.380649e-23
UNIFORM = CoilSet(uniform=True)


def _swimmer(head=PRINTED_HEAD, moment_angle_deg=0.0) -> Swimmer:
    return Swimmer(
        PRINTED_HELIX, head, solid("resin"), solid("ndfeb"), 6e-4, math.radians(moment_angle_deg)
    )


def _config(swimmer=None, viscosity=1.0, **kw) -> TwinConfig:
    kw.setdefault("coils", UNIFORM)
    kw.setdefault("gravity", False)
    kw.setdefault("temperature_k", 0.0)
    return TwinConfig(
        swimmer=swimmer or _swimmer(), fluid=fluid("glycerol").with_viscosity(viscosity), **kw
    )


def _spin(config: TwinConfig, field_t: float, frequency_hz: float, rotations: float, **twin_kw):
    twin = Twin(config, **twin_kw)
    twin.set_coil_currents(rotating_field_currents(config.coils, field_t, frequency_hz))
    trajectory = twin.record(rotations / abs(frequency_hz))
    return twin, trajectory, summarize(trajectory, config.swimmer.moment_body_am2, frequency_hz)


@pytest.mark.parametrize("head", [None, PRINTED_HEAD])
def test_advance_per_turn_is_the_mobility_ratio(head):
    """Rotated about its axis by an axial torque, the swimmer advances 2π M_UxTx / M_ΩxTx per
    turn (the field turns about −x for f > 0)."""
    twin, _, summary = _spin(_config(_swimmer(head)), 5e-3, 10.0, 30)
    m = twin.mobility
    expected = -2 * math.pi * m[0, 3] / m[3, 3]
    assert summary.advance_per_rotation_m == pytest.approx(expected, rel=0.005)
    assert not summary.stepped_out


def test_reversing_the_field_reverses_the_swimmer():
    _, _, forward = _spin(_config(), 5e-3, 10.0, 20)
    _, _, backward = _spin(_config(), 5e-3, -10.0, 20)
    assert backward.advance_per_rotation_m == pytest.approx(
        -forward.advance_per_rotation_m, rel=1e-3
    )


def test_above_the_step_out_mason_number_the_swimmer_spins_slower_than_the_field():
    config = _config(_swimmer(None))
    results = {}
    for field_t in (5e-3, 1e-3, 0.4e-3):
        _, _, summary = _spin(config, field_t, 10.0, 30)
        ma = mason_number(PRINTED_HELIX, 1.0, 10.0, 6e-4, field_t)
        results[ma] = summary
    low, mid, high = sorted(results)
    assert not results[low].stepped_out
    assert not results[mid].stepped_out
    assert results[high].stepped_out
    assert abs(results[high].spin_turns) < 0.8 * abs(results[high].field_turns)
    assert abs(results[high].advance_per_rotation_m) < 0.8 * abs(
        results[low].advance_per_rotation_m
    )


def test_wobble_grows_as_the_mason_number_falls():
    # Moment 90° from the radial line at mid-length: the helix's asymmetry tilts it at low Ma.
    config = _config(_swimmer(None, 90.0))
    wobble = [
        _spin(config, b, 10.0, 20)[2].wobble_deg for b in (1e-3, 5e-3, 20e-3)
    ]  # Ma 2.1, 0.4, 0.1
    assert wobble[0] < wobble[1] < wobble[2]
    assert wobble[2] > 2 * wobble[0]


def test_low_mason_numbers_are_stable_with_sub_steps_and_diverge_without():
    config = _config(_swimmer(None, 90.0), viscosity=0.1, time_step_s=1e-3)  # 100 steps per turn
    assert mason_number(PRINTED_HELIX, 0.1, 10.0, 6e-4, 20e-3) == pytest.approx(0.0104, rel=0.01)
    twin, _, summary = _spin(config, 20e-3, 10.0, 20)
    assert np.isfinite(twin.state.position_m).all()
    assert not summary.stepped_out
    # The same model with plain RK4 at 100 steps per rotation blows up.
    raw = Twin(config)
    raw.set_coil_currents(rotating_field_currents(config.coils, 20e-3, 10.0))
    y, _ = advance(
        raw._model, raw._y, 0.0, 1e-3, 1000, 1, raw._waveform, np.zeros((6, 6)), np.zeros((0, 6)),
        0, np.zeros(0), np.zeros((0, 7)), np.zeros((0, 6)), np.zeros((0, 3)),
    )  # fmt: skip
    assert not np.isfinite(y).all() or np.abs(y[:3] - raw.state.position_m).max() > 1.0


def test_integrator_converges_with_fourth_order():
    def final(step_s):
        twin = Twin(_config(time_step_s=step_s))
        twin.set_coil_currents(rotating_field_currents(UNIFORM, 5e-3, 10.0))
        twin.advance(0.3)
        s = twin.state
        return np.concatenate([s.position_m / PRINTED_HELIX.pitch_m, s.orientation])

    reference = final(0.0625e-3)
    errors = [np.abs(final(h) - reference).max() for h in (2e-3, 1e-3, 0.5e-3)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.5) & (orders < 4.5)), orders


def test_same_seed_same_run_other_seed_other_run():
    config = _config(temperature_k=293.15)

    def run(seed):
        twin = Twin(config, seed=seed)
        twin.set_coil_currents(rotating_field_currents(UNIFORM, 5e-3, 10.0))
        return twin.record(0.2).position_m

    np.testing.assert_array_equal(run(7), run(7))
    assert np.abs(run(7) - run(8)).max() > 0
    quiet = _config()
    runs = [Twin(quiet, seed=s).record(0.05).position_m for s in (1, 2)]
    np.testing.assert_array_equal(*runs)


def test_brownian_steps_obey_the_einstein_relation():
    """With no loads, ⟨|Δr|²⟩ = 2 kT tr(M_UU) h and ⟨|Δθ|²⟩ = 2 kT tr(M_ΩΩ) h per step."""
    temperature = 300.0
    twin = Twin(_config(temperature_k=temperature), seed=11)
    trajectory = twin.record(40.0)  # 20 000 steps
    h = np.diff(trajectory.time_s)[0]
    kt = BOLTZMANN_J_K * temperature
    steps = np.diff(trajectory.position_m, axis=0)
    msd = np.mean(np.sum(steps**2, axis=1))
    assert msd == pytest.approx(2 * kt * np.trace(twin.mobility[:3, :3]) * h, rel=0.05)
    q = trajectory.orientation
    turn = 2 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0, 1))
    assert np.mean(turn**2) == pytest.approx(2 * kt * np.trace(twin.mobility[3:, 3:]) * h, rel=0.05)


def test_a_bottom_heavy_swimmer_turns_head_down():
    config = _config(gravity=True)
    sideways = axis_angle_quaternion(np.array([0.0, 0.0, 1.0]), 0.5 * math.pi)
    twin = Twin(config, orientation=sideways)
    twin.advance(20.0)
    assert twin.state.axis[0] < -0.99


def test_sinks_to_the_floor_and_rests_on_it():
    config = _config(gravity=True, channel=Channel(radius_m=1.5e-3))
    twin = Twin(config, position_m=np.array([3e-3, 0.0, 0.0]))
    trajectory = twin.record(10.0, every=10)
    assert trajectory.position_m[-1, 0] == pytest.approx(trajectory.position_m[-20, 0], abs=1e-7)
    points, radii = twin.outline_m()
    assert (points[:, 0] - radii).min() == pytest.approx(0.0, abs=2e-6)


@given(
    axis=st.sampled_from([1, 2]),
    frequency_hz=st.sampled_from([-15.0, -5.0, 5.0, 15.0]),
    radius_mm=st.floats(0.9, 3.0),
    start_y_mm=st.floats(-0.3, 0.3),
    swirl=st.sampled_from([0.0, 3.0]),
)
def test_no_part_of_the_swimmer_ever_leaves_the_channel(
    axis, frequency_hz, radius_mm, start_y_mm, swirl
):
    """A field rotating about a lateral axis drives the swimmer head-on into the wall."""
    radius = radius_mm * 1e-3
    config = _config(channel=Channel(radius_m=radius, swirl_rad_s=swirl), gravity=True)
    twin = Twin(config, position_m=np.array([8e-3, start_y_mm * 1e-3, 0.0]))
    other = 3 - axis
    gains = UNIFORM.centre_gains_t_per_a
    amplitude, phase = [0.0] * 3, [0.0] * 3
    amplitude[0], amplitude[other] = 5e-3 / gains[0], 5e-3 / gains[other]
    phase[other] = 0.5 * math.pi
    twin.set_coil_currents(CoilCurrents(tuple(amplitude), (frequency_hz,) * 3, tuple(phase)))  # type: ignore[arg-type]
    trajectory = twin.record(1.5, every=5)
    for r, q in zip(trajectory.position_m, trajectory.orientation, strict=True):
        state = type(twin.state)(0.0, r, q)
        points, radii = twin.outline_m(state)
        assert np.all(np.hypot(points[:, 1], points[:, 2]) + radii <= radius * (1 + 1e-9))
        assert np.all(points[:, 0] - radii >= -1e-12)


def test_poiseuille_flow_carries_the_swimmer_at_about_the_local_speed():
    u_max = 1e-3
    twin = Twin(_config(channel=Channel(radius_m=1.5e-3, poiseuille_max_m_s=u_max)))
    trajectory = twin.record(1.0)
    speed = (trajectory.position_m[-1, 0] - trajectory.position_m[0, 0]) / 1.0
    assert 0.85 * u_max < speed < u_max


def test_swirl_makes_the_swimmer_trace_a_helix_about_the_axis():
    gamma = 2 * math.pi * 10.0 / 20  # the thesis' Γ = π/10 against a field rate of 2π
    paths = {}
    for swirl in (0.0, gamma):
        config = _config(channel=Channel(radius_m=1.5e-3, floor_x_m=-1.0, swirl_rad_s=swirl))
        twin = Twin(config, position_m=np.array([0.025, 0.4e-3, 0.0]))
        twin.set_coil_currents(rotating_field_currents(UNIFORM, 5e-3, -10.0))
        trajectory = twin.record(8.0, every=5)
        lateral = trajectory.position_m[:, 1:]
        orbit = turns_about_x(np.column_stack([np.zeros(len(lateral)), lateral]))
        paths[swirl] = (orbit, path_radius_m(lateral[len(lateral) // 2 :]))
    assert paths[gamma][0] == pytest.approx(gamma * 8.0 / (2 * math.pi), rel=0.01)
    assert paths[gamma][1] == pytest.approx(0.4e-3, rel=0.1)
    assert abs(paths[0.0][0]) < 0.01
    assert paths[0.0][1] < 0.2 * paths[gamma][1]


def test_acoustic_load_enters_through_the_mobility():
    config = _config()
    twin = Twin(
        config,
        position_m=np.array([3.1e-3, 0.1e-3, 0.0]),
        orientation=axis_angle_quaternion(np.array([0, 0, 1.0]), 0.3),
    )
    u0, w0 = twin.velocities()
    field = AcousticField(3.5e6, 650e3, "standing")
    twin.set_acoustic(field)
    u1, w1 = twin.velocities()
    force, torque = twin.acoustic_load(field).force_torque(
        twin.state.position_m, twin.state.rotation
    )
    rot = twin.state.rotation
    expected = twin.mobility @ np.concatenate([rot.T @ force, rot.T @ torque])
    np.testing.assert_allclose(
        np.concatenate([u1 - u0, w1 - w0]),
        np.concatenate([rot @ expected[:3], rot @ expected[3:]]),
        rtol=1e-9,
        atol=1e-15,
    )
    assert np.linalg.norm(force) > 0


def test_frame_by_frame_advance_matches_one_long_advance():
    def run(pieces):
        twin = Twin(_config())
        twin.set_coil_currents(rotating_field_currents(UNIFORM, 5e-3, 10.0))
        for _ in range(pieces):
            twin.advance(1.0 / pieces)
        return twin.state

    one, frames = run(1), run(30)
    assert frames.time_s == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(frames.position_m, one.position_m, atol=1e-6)


def test_bad_durations_are_refused():
    twin = Twin(_config())
    with pytest.raises(ValueError, match="advance"):
        twin.advance(-1.0)
    with pytest.raises(ValueError, match="zero duration"):
        twin.record(0.0)


def test_scheduled_inputs_switch_exactly_when_asked():
    twin = Twin(_config())
    currents = rotating_field_currents(UNIFORM, 5e-3, 10.0)
    twin.set_coil_currents(currents, at_s=0.0537)
    trajectory = twin.record(0.1, every=5)
    assert np.isclose(trajectory.time_s, 0.0537, rtol=0, atol=1e-15).any()  # the switch
    before = trajectory.time_s <= 0.0537 + 1e-15  # that sample still has the old input
    assert np.all(trajectory.field_t[before] == 0.0)
    assert np.all(np.linalg.norm(trajectory.field_t[~before], axis=1) == pytest.approx(5e-3))
    assert np.all(np.diff(trajectory.time_s) > 0)
    assert twin.state.time_s == pytest.approx(0.1, abs=1e-15)
