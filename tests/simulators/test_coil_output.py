"""The simulated coil output: what the twin receives for a commanded waveform."""

import math

import nidaqmx.errors
import numpy as np
import pytest
from nidaqmx.error_codes import DAQmxErrors

from drivers.base import AxisSine, CoilWaveform, InstrumentError
from simulators.coil_output import AmplifierModel, CoilFault, SimulatedCoilOutput
from simulators.twin.coils import CoilSet
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig

B0_T, F_HZ, TAU_S = 5e-3, 10.0, 0.5e-3
AMPLIFIER = AmplifierModel(gain_a_per_v=0.5, current_limit_a=5.0, time_constant_s=TAU_S)


def make_rig(amplifier: AmplifierModel = AMPLIFIER, **config):
    config.setdefault("coils", CoilSet(uniform=True))  # fields independent of the drift
    twin = Twin(
        TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), gravity=False, **config)
    )
    output = SimulatedCoilOutput(twin, (amplifier,) * 3)
    output.start()
    return twin, output


@pytest.fixture
def rig():
    return make_rig()


def rotating_volts(twin: Twin, field_t: float = B0_T) -> CoilWaveform:
    """Set-point volts for B = B0 [0, sin ωt, cos ωt] at the coils' centre."""
    tesla_per_volt = twin.config.coils.centre_gains_t_per_a * AMPLIFIER.gain_a_per_v
    return CoilWaveform(
        y=AxisSine(field_t / tesla_per_volt[1], F_HZ, 0.0),
        z=AxisSine(field_t / tesla_per_volt[2], F_HZ, 0.5 * math.pi),
    )


def centre_field(twin: Twin, times) -> np.ndarray:
    coils = twin.config.coils
    return np.array(
        [coils.field_t(np.array(coils.centre_m), twin.coil_currents.at(t)) for t in times]
    )


def test_a_commanded_field_reaches_the_centre_with_the_amplifiers_lag():
    twin, output = make_rig(coils=CoilSet())  # the Biot–Savart map
    output.apply(rotating_volts(twin))
    on_s = output.update_latency_s
    twin.advance(on_s + 0.01)
    times = on_s + 0.01 + np.linspace(0.0, 0.1, 9)
    field = centre_field(twin, times)
    omega = 2 * math.pi * F_HZ
    lag = math.atan(omega * TAU_S)
    magnitude = B0_T / math.hypot(1.0, omega * TAU_S)
    expected = magnitude * np.column_stack(
        [0 * times, np.sin(omega * (times - on_s) - lag), np.cos(omega * (times - on_s) - lag)]
    )
    np.testing.assert_allclose(field, expected, atol=1e-12)


def test_nothing_changes_before_the_reported_latency(rig):
    twin, output = rig
    output.apply(rotating_volts(twin))
    assert output.update_latency_s == pytest.approx(0.032)  # lead 30 ms + chunk 2 ms
    trajectory = twin.record(0.05)
    # The sample at the switch instant still shows the field before it.
    before = trajectory.time_s <= output.update_latency_s + 1e-12
    assert np.all(trajectory.field_t[before] == 0.0)
    assert np.all(np.linalg.norm(trajectory.field_t[~before], axis=1) > 0.9 * B0_T)


def test_updates_keep_the_field_turning_smoothly(rig):
    twin, output = rig
    output.apply(rotating_volts(twin, 0.4 * B0_T))
    twin.advance(0.137)
    output.apply(rotating_volts(twin, 0.8 * B0_T))  # stronger, same rotation
    trajectory = twin.record(0.1)  # across the switch, one latency from now
    field, times = trajectory.field_t, trajectory.time_s
    angle = np.unwrap(np.arctan2(field[:, 1], field[:, 2]))
    # B = |B| [0, sin θ, cos θ] with θ = ωt + θ0 − lag: atan2(B_y, B_z) = θ, one straight line.
    drift = angle - 2 * math.pi * F_HZ * times
    assert np.ptp(drift) < 1e-9
    magnitude = np.linalg.norm(field, axis=1)
    assert magnitude[0] == pytest.approx(0.4 * B0_T, rel=1e-3)
    assert magnitude[-1] == pytest.approx(0.8 * B0_T, rel=1e-3)


def test_stop_ramps_the_currents_to_zero(rig):
    twin, output = rig
    output.apply(CoilWaveform(x=AxisSine(offset_v=4.0)))
    twin.advance(0.1)
    output.stop()
    trajectory = twin.record(0.2)
    bx = trajectory.field_t[:, 0]
    assert bx[0] > 0
    assert bx[-1] == 0.0
    assert np.all(np.diff(bx) <= 0)  # down, never up
    assert len(np.unique(bx)) == 6  # full, four steps, zero


def test_a_waveform_applied_during_a_ramp_supersedes_it_and_keeps_the_phase(rig):
    twin, output = rig
    output.apply(rotating_volts(twin, 0.8 * B0_T))
    twin.advance(0.1)
    output.zero()  # a 50 ms ramp, queued behind the latency
    twin.advance(0.01)
    output.apply(rotating_volts(twin, 0.8 * B0_T))  # back on before the ramp has played out
    trajectory = twin.record(0.2)
    field, times = trajectory.field_t, trajectory.time_s
    late = times > 0.11 + output.update_latency_s
    magnitude = np.linalg.norm(field[late], axis=1)
    np.testing.assert_allclose(magnitude, 0.8 * B0_T, rtol=1e-3)  # no ramp step after it
    angle = np.unwrap(np.arctan2(field[:, 1], field[:, 2]))
    assert np.ptp(angle - 2 * math.pi * F_HZ * times) < 1e-9  # one carrier throughout


def test_out_of_range_volts_are_refused(rig):
    twin, output = rig
    with pytest.raises(ValueError, match=r"exceeds the DAQ's ±10\.0 V"):
        output.apply(CoilWaveform(z=AxisSine(9.0, 10.0, 0.0, 1.5)))
    twin.advance(0.1)
    assert np.all(centre_field(twin, [0.1]) == 0.0)


def test_a_sample_rate_beyond_the_device_is_refused_with_the_daqmx_error(rig):
    twin, _ = rig
    output = SimulatedCoilOutput(twin, rate_hz=1e6)
    with pytest.raises(InstrumentError, match="SampClkRate") as caught:
        output.start()
    assert isinstance(caught.value.__cause__, nidaqmx.errors.DaqError)
    assert caught.value.__cause__.error_code == DAQmxErrors.INVALID_ATTRIBUTE_VALUE


def test_the_amplifier_clips_at_its_current_limit():
    twin, output = make_rig(AmplifierModel(gain_a_per_v=0.8, current_limit_a=5.0))
    output.apply(CoilWaveform(x=AxisSine(5.0, 0.0, 0.0, 3.0)))  # 8 V peak → 6.4 A > 5 A
    twin.advance(0.05)
    assert output.clipped
    current = twin.coil_currents
    assert abs(current.amplitude_a[0]) + abs(current.offset_a[0]) == pytest.approx(5.0)


@pytest.mark.parametrize(
    ("fault", "error_type", "code"),
    [
        (
            CoilFault.UNDERFLOW,
            nidaqmx.errors.DaqWriteError,
            DAQmxErrors.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES,
        ),
        (CoilFault.DISCONNECT, nidaqmx.errors.DaqError, DAQmxErrors.DEVICE_REMOVED),
        (
            CoilFault.TIMEOUT,
            nidaqmx.errors.DaqWriteError,
            DAQmxErrors.SAMPLES_CAN_NOT_YET_BE_WRITTEN,
        ),
    ],
)
def test_faults_zero_the_outputs_and_fail_like_the_device(rig, fault, error_type, code):
    twin, output = rig
    output.apply(rotating_volts(twin))
    twin.advance(0.1)
    output.inject(fault)
    assert twin.coil_currents.amplitude_a == (0.0, 0.0, 0.0)
    with pytest.raises(InstrumentError, match="set to 0 V") as caught:
        output.apply(rotating_volts(twin))
    assert isinstance(caught.value.__cause__, error_type)
    assert caught.value.__cause__.error_code == code
