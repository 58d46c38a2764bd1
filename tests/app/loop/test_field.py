"""Field synthesis against the thesis' closed forms, and its signs against the twin."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.loop.field import (
    AxisTrim,
    FieldCommand,
    FieldSynthesis,
    propels_up,
    rotation_frequency_hz,
)
from drivers.base import PhaseContinuousSines
from simulators.twin.coils import CoilCurrents
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion

VOLTS_PER_TESLA = (400.0, 500.0, 600.0)
SYNTHESIS = FieldSynthesis(VOLTS_PER_TESLA)
TIMES_S = np.linspace(0.0, 0.4, 97)


def field_t(synthesis: FieldSynthesis, command: FieldCommand) -> np.ndarray:
    """B(t) (n, 3) that the set-points make, volts back to tesla axis by axis."""
    sines = PhaseContinuousSines()
    sines.update(synthesis.waveform(command), 0.0)
    return sines.sample(TIMES_S).T / np.array(synthesis.volts_per_tesla)


tilts = st.floats(-0.6, 0.6)


@given(tilt_y=tilts, tilt_z=tilts, frequency_hz=st.sampled_from([-10.0, -2.0, 3.0, 18.0]))
def test_the_field_is_the_thesis_drive_plus_control(tilt_y, tilt_z, frequency_hz):
    command = FieldCommand(5e-3, frequency_hz, tilt_y, tilt_z)
    b = field_t(SYNTHESIS, command)
    wt = 2 * math.pi * frequency_hz * TIMES_S
    a_c, b_c = -tilt_z, -tilt_y
    expected = 5e-3 * np.column_stack(
        [a_c * np.cos(wt) + b_c * np.sin(wt), np.sin(wt), np.cos(wt)]
    )  # eqs. 5.6 and 3.9
    np.testing.assert_allclose(b, expected, atol=1e-12)
    # it rotates in the plane normal to ê_B ∝ [1, −b_c, −a_c] = [1, tilt_y, tilt_z]
    np.testing.assert_allclose(b @ np.array(command.axis), 0.0, atol=1e-12)


def test_without_tilt_the_field_turns_about_x_at_constant_strength():
    b = field_t(SYNTHESIS, FieldCommand(5e-3, 10.0))
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 5e-3, rtol=1e-12)
    spin = np.cross(b[:-1], b[1:])[:, 0]
    assert np.all(spin < 0)  # B = B0 [0, sin ωt, cos ωt] with ω > 0 turns about −x


def test_swapping_the_drive_profiles_reverses_the_sense():
    swapped = dataclasses.replace(SYNTHESIS, drive_profiles=("cosine", "sine"))
    b = field_t(swapped, FieldCommand(5e-3, 10.0))
    assert np.all(np.cross(b[:-1], b[1:])[:, 0] > 0)


def test_gain_and_offset_per_axis():
    trimmed = dataclasses.replace(
        SYNTHESIS, trims=(AxisTrim(), AxisTrim(gain=0.9), AxisTrim(offset_t=0.5e-3))
    )
    b = field_t(trimmed, FieldCommand(5e-3, 10.0))
    wt = 2 * math.pi * 10.0 * TIMES_S
    np.testing.assert_allclose(b[:, 1], 0.9 * 5e-3 * np.sin(wt), atol=1e-12)
    np.testing.assert_allclose(b[:, 2], 5e-3 * np.cos(wt) + 0.5e-3, atol=1e-12)


@pytest.mark.parametrize("handedness", ["right", "left"])
@pytest.mark.parametrize(("direction", "head_first"), [("pusher", True), ("puller", False)])
@pytest.mark.parametrize("head_down", [False, True])
def test_pusher_swims_head_first_on_the_twin(handedness, direction, head_first, head_down):
    """The sign of ω for each mode, measured: a swimmer head up or head down, no gravity, no
    walls; the mode says which end leads, the head's side which way that is."""
    swimmer = printed_swimmer()
    helix = dataclasses.replace(swimmer.helix, handedness=handedness)
    swimmer = dataclasses.replace(swimmer, helix=helix)
    turned = axis_angle_quaternion(np.array([0.0, 1.0, 0.0]), math.pi if head_down else 0.0)
    twin = Twin(
        TwinConfig(swimmer=swimmer, fluid=fluid("glycerol"), gravity=False), orientation=turned
    )
    frequency_hz = rotation_frequency_hz(5.0, direction, handedness, head_down)
    gains = twin.config.coils.centre_gains_t_per_a
    waveform = SYNTHESIS.waveform(FieldCommand(5e-3, frequency_hz))
    amplitudes_a = [
        a.amplitude_v / v / g for a, v, g in zip(waveform.axes, VOLTS_PER_TESLA, gains, strict=True)
    ]
    twin.set_coil_currents(
        CoilCurrents(
            amplitude_a=tuple(amplitudes_a),
            frequency_hz=(frequency_hz,) * 3,
            phase_rad=tuple(a.phase_rad for a in waveform.axes),
        )
    )
    start_m = twin.state.position_m[0]
    twin.advance(1.0)
    assert twin.state.axis[0] == pytest.approx(-1.0 if head_down else 1.0, abs=0.01)
    rose = twin.state.position_m[0] > start_m
    assert rose == (head_first != head_down) == propels_up(direction, head_down)
