"""The control law: its parts against closed forms, its steering sign against the twin."""

import dataclasses
import math

import numpy as np
import pytest

from app.config import ControlConfig, RigConfig
from app.loop.control import (
    SineTarget,
    SteeringController,
    newest_slope_weights,
    rotation_rate_hz,
    steering_sign,
)
from app.loop.field import FieldCommand, rotation_frequency_hz
from app.rig import field_synthesis, start_orientation, twin_config
from simulators.coil_output import AmplifierModel, SimulatedCoilOutput
from simulators.twin.twin import Twin

PERIOD_S = 1 / 30


def controller(**settings) -> SteeringController:
    return SteeringController(ControlConfig(**settings), PERIOD_S, sign=1.0)


def test_proportional_tilts_against_the_error():
    law = controller(kp_per_mm=1.0, threshold_mm=0.0, max_tilt_deg=45.0)
    assert law.update((0.2, -0.1), 0.0) == pytest.approx((-0.2, 0.1))
    puller = SteeringController(ControlConfig(threshold_mm=0.0), PERIOD_S, sign=-1.0)
    assert puller.update((0.05, 0.0), 0.0) == pytest.approx((0.05, 0.0))


def test_deadband_and_maximum_tilt():
    law = controller(kp_per_mm=1.0, threshold_mm=0.1, max_tilt_deg=10.0)
    assert law.update((0.06, 0.07), 0.0) == (0.0, 0.0)  # |e| = 0.092 mm
    tilt = law.update((3.0, 4.0), 0.0)
    assert math.hypot(*tilt) == pytest.approx(math.tan(math.radians(10.0)))
    assert tilt[1] / tilt[0] == pytest.approx(4.0 / 3.0)  # the direction kept


def test_integral_is_the_trapezoid_rule():
    law = controller(type="PI", kp_per_mm=0, ki_per_mm_s=1, threshold_mm=0, max_tilt_deg=80)
    errors = [0.0, 0.1, 0.2, 0.3]  # a ramp: the trapezoid rule is exact
    for e in errors:
        tilt = law.update((e, 0.0), 0.0)
    assert -tilt[0] == pytest.approx(0.5 * 0.3 * 3 * PERIOD_S)


def test_anti_windup_lets_the_output_turn_at_once():
    law = controller(type="PI", kp_per_mm=1, ki_per_mm_s=5, threshold_mm=0, max_tilt_deg=10)
    for _ in range(300):  # 10 s far away: saturated all along
        law.update((5.0, 0.0), 0.0)
    tilt = law.update((-0.5, 0.0), 0.0)  # overshoot: the tilt reverses without unwinding
    assert tilt[0] > 0


def test_derivative_is_savitzky_golay_exact_on_a_parabola():
    law = controller(type="PD", kp_per_mm=0, kd_s_per_mm=1, threshold_mm=0, max_tilt_deg=89)
    times = np.arange(10) * PERIOD_S
    for t in times:
        tilt = law.update((0.3 * t + 2.0 * t * t, 0.0), 0.0)
    assert -tilt[0] == pytest.approx(0.3 + 4.0 * times[-1], rel=1e-9)


@pytest.mark.parametrize("period_s", [1 / 30, 1 / 143])
def test_the_derivative_weights_are_scipys_savitzky_golay(period_s):
    from scipy.signal import savgol_coeffs

    scipys = savgol_coeffs(10, 2, deriv=1, delta=period_s, pos=9, use="dot")
    assert newest_slope_weights(10, 2, period_s) == pytest.approx(scipys, rel=1e-9, abs=1e-9)


def test_the_error_is_averaged_over_one_rotation():
    """At 3 Hz and 30 fps, ten frames: a ripple at the rotation rate cancels."""
    law = controller(kp_per_mm=1.0, threshold_mm=0.0, max_tilt_deg=45.0)
    for k in range(30):
        tilt = law.update((0.2 + 0.1 * math.sin(2 * math.pi * 3.0 * k * PERIOD_S), 0.0), 3.0)
    assert tilt[0] == pytest.approx(-0.2, abs=1e-12)


def test_rotation_rate_between_the_presets():
    presets = (0.5, 2.0, 5.0)  # down, hover, up
    assert rotation_rate_hz(0.0, 2.0, presets) == 2.0
    assert rotation_rate_hz(-0.25, 2.0, presets) == pytest.approx(3.5)  # below: rise
    assert rotation_rate_hz(-3.0, 2.0, presets) == 5.0
    assert rotation_rate_hz(3.0, 2.0, presets) == 0.5


def test_sine_reference():
    ref = SineTarget((9.0, 0.0, 0.0), (0.0, 0.0, 0.2), period_s=30.0, start_s=1.0)
    assert ref.at(1.0 + 7.5) == pytest.approx((9.0, 0.0, 0.2))


@pytest.mark.parametrize("direction", ["pusher", "puller"])
@pytest.mark.parametrize("head_down", [False, True])
def test_the_steering_tilt_moves_the_twin_toward_the_target(direction, head_down):
    """Open loop on the twin (no walls): the law's tilt for a +y error moves the swimmer −y,
    whichever end leads and whichever way the head points."""
    config = RigConfig.model_validate(
        {"drive": {"direction": direction}, "swimmer": {"head_down": head_down}}
    )
    twin = Twin(
        dataclasses.replace(twin_config(config), channel=None),
        orientation=start_orientation(config),
    )
    x, y, z = config.coils.axes
    amplifiers = (
        AmplifierModel(x.amplifier_a_per_v),
        AmplifierModel(y.amplifier_a_per_v),
        AmplifierModel(z.amplifier_a_per_v),
    )
    output = SimulatedCoilOutput(twin, amplifiers)
    output.start()
    sign = steering_sign(direction, head_down)
    law = SteeringController(ControlConfig(threshold_mm=0.0), PERIOD_S, sign)
    rate_hz = config.drive.f_hover_hz
    tilt_y, tilt_z = law.update((0.1, 0.0), rate_hz)
    frequency_hz = rotation_frequency_hz(rate_hz, direction, "right", head_down)
    output.apply(field_synthesis(config).waveform(FieldCommand(5e-3, frequency_hz, 0.0, 0.0)))
    twin.advance(1.0)
    tilted = FieldCommand(5e-3, frequency_hz, tilt_y, tilt_z)
    output.apply(field_synthesis(config).waveform(tilted))
    twin.advance(1.0)  # past the swing of the turn
    start_m = twin.state.position_m
    twin.advance(2.0)
    moved_mm = (twin.state.position_m - start_m) * 1e3
    assert moved_mm[1] < -0.05
    assert abs(moved_mm[2]) < 0.2 * abs(moved_mm[1])
