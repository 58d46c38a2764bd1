"""The unmodified NI-DAQmx coil driver, through the real nidaqmx package and its gRPC
interpreter, against the simulated NI-DAQmx device: what reaches the device's outputs is the
waveform asked for, phase-continuous across chunks; stop ramps to 0 V and leaves no task; a
device fault is an InstrumentError carrying the DAQmx code; another process cannot take the
reserved channels."""

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from nidaqmx.error_codes import DAQmxErrors

from drivers.base import AxisSine, CoilWaveform, InstrumentError
from drivers.nidaq import NidaqCoilOutput, grpc_task_factory
from simulators.daqmx_grpc.device import DeviceFault
from tests.polling import wait_for

RATE_HZ = 20_000.0
CHANNELS = ("Dev1/ao0", "Dev1/ao1", "Dev1/ao2")


def rotating(amplitude_v: float, frequency_hz: float = 10.0) -> CoilWaveform:
    """y = A sin, z = A cos: the drive field's two axes."""
    return CoilWaveform(
        AxisSine(),
        AxisSine(amplitude_v, frequency_hz, 0.0),
        AxisSine(amplitude_v, frequency_hz, np.pi / 2),
    )


@pytest.fixture
def coils(server):
    factory, close_channel = grpc_task_factory(server.address)
    output = NidaqCoilOutput("Dev1", rate_hz=RATE_HZ, task_factory=factory)
    output.start()
    yield output
    output.stop()
    close_channel()


def test_the_rotating_field_reaches_the_outputs_whole_and_phase_continuous(coils, daqmx):
    coils.apply(rotating(2.0))
    time.sleep(0.4)
    coils.apply(rotating(3.0))
    time.sleep(0.4)
    coils.stop()
    times, y = daqmx.played("Dev1/ao1")
    _, z = daqmx.played("Dev1/ao2")
    _, x = daqmx.played("Dev1/ao0")
    end = np.argmax(times > times[-1] - 0.1)  # before the ramp down and the on-demand zero
    times, x, y, z = times[:end], x[:end], y[:end], z[:end]
    assert len(y) > 0.6 * RATE_HZ
    np.testing.assert_allclose(np.diff(times), 1.0 / RATE_HZ, rtol=1e-6)  # one clock, no gaps
    radius_v = np.hypot(y, z)  # a rotating field: constant magnitude, the amplitude in volts
    started = np.argmax(radius_v > 1.9)  # switched on at a chunk boundary
    changed = np.argmax(radius_v > 2.5)
    np.testing.assert_allclose(radius_v[started : changed - 1], 2.0, atol=1e-9)
    np.testing.assert_allclose(radius_v[changed + 1 :], 3.0, atol=1e-9)
    np.testing.assert_array_equal(x, 0.0)
    # within a waveform, no step across chunks beyond the sine's own slope
    slope_v_per_sample = 2 * np.pi * 10.0 * 2.0 / RATE_HZ
    assert np.max(np.abs(np.diff(y[started:changed]))) <= 1.01 * slope_v_per_sample
    # the field's angle turns at 10 Hz in one straight line, through every chunk and the change
    turning = np.unwrap(np.arctan2(y, z))[started:]  # y = A sin, z = A cos
    fit = np.polyfit(times[started:], turning, 1)
    assert fit[0] / (2 * np.pi) == pytest.approx(10.0, rel=1e-9)
    assert np.max(np.abs(np.polyval(fit, times[started:]) - turning)) < 1e-6


def test_stop_ramps_to_zero_volts_and_leaves_no_task(server, daqmx):
    factory, close_channel = grpc_task_factory(server.address)
    coils = NidaqCoilOutput("Dev1", rate_hz=RATE_HZ, task_factory=factory)
    coils.start()
    coils.apply(rotating(4.0))
    time.sleep(0.3)
    coils.stop()
    close_channel()
    assert [daqmx.output(c) for c in CHANNELS] == [0.0, 0.0, 0.0]
    assert daqmx.tasks == {}
    assert daqmx.reserved == {}
    _, y = daqmx.played("Dev1/ao1")
    _, z = daqmx.played("Dev1/ao2")
    radius_v = np.hypot(y, z)
    tail = radius_v[np.argmax(radius_v > 3.9) :]
    ramp = tail[np.argmax(tail < 3.99) :]  # the ramp down: never up again, then zero
    assert np.all(np.diff(ramp) <= 1e-12)
    assert ramp[-1] == 0.0


@pytest.mark.parametrize(
    ("fault", "code"),
    [
        (DeviceFault.UNDERFLOW, DAQmxErrors.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES),
        (DeviceFault.TIMEOUT, DAQmxErrors.SAMPLES_CAN_NOT_YET_BE_WRITTEN),
        (DeviceFault.REMOVED, DAQmxErrors.DEVICE_REMOVED),
    ],
)
def test_a_device_fault_stops_the_output_with_its_daqmx_code(coils, daqmx, fault, code):
    coils.apply(rotating(2.0))
    time.sleep(0.1)
    daqmx.inject(fault)

    def refused():
        try:
            coils.apply(rotating(2.0))
        except InstrumentError as error:
            return error
        return None

    error = wait_for(refused, timeout_s=10.0)
    assert f"Status Code: {code.value}" in str(error)
    assert error.__cause__.error_code == code.value
    assert [daqmx.output(c) for c in CHANNELS] == [0.0, 0.0, 0.0]


def test_another_process_cannot_take_the_reserved_channels(server):
    """A second process's task on a channel the running coil task holds is refused -50103.
    The coil task streams 0.25 s chunks here: the other process's start-up (a Python and
    nidaqmx) must not starve the streamer into an underflow that would free the channels."""
    factory, close_channel = grpc_task_factory(server.address)
    coils = NidaqCoilOutput("Dev1", rate_hz=RATE_HZ, chunk_s=0.25, task_factory=factory)
    coils.start()
    script = textwrap.dedent(
        f"""
        import nidaqmx
        from drivers.nidaq import grpc_task_factory
        factory, close = grpc_task_factory({server.address!r})
        task = factory()
        task.ao_channels.add_ao_voltage_chan("Dev1/ao1")
        try:
            task.write(1.0, auto_start=True)
        except nidaqmx.errors.DaqError as error:
            print(error.error_code)
        task.close()
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    try:
        coils.check()  # still streaming: the channels were held throughout
    finally:
        coils.stop()
        close_channel()
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(DAQmxErrors.PAL_RESOURCE_RESERVED.value)
