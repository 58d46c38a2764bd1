"""NI's documented analog-output patterns, written as any nidaqmx program writes them, run
unmodified against the simulated device over gRPC: on-demand writes, finite and continuous
generation with and without regeneration, the output stream's attributes, idle behaviour (and
its absence), device reset per series, and the driver's own errors with their codes."""

import time

import numpy as np
import pytest
from nidaqmx.constants import AcquisitionType, AOIdleOutputBehavior, RegenerationMode
from nidaqmx.error_codes import DAQmxErrors
from nidaqmx.errors import DaqError, DaqWriteError, RpcError
from nidaqmx.stream_writers import AnalogMultiChannelWriter

from drivers.nidaq import grpc_task_factory
from simulators.daqmx_grpc.device import PCI_6259, PCIE_6738, DeviceFault, SimulatedDaqmx
from simulators.daqmx_grpc.server import DaqmxServer
from tests.daqmx_models import CARD_WITH_AO_SAFE_STATES
from tests.servers import REALTIME

pytestmark = REALTIME  # a card's generation on the wall clock

RATE_HZ = 10_000.0


def test_an_on_demand_write_sets_the_outputs_at_once(new_task, daqmx):
    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao0:2", min_val=-10.0, max_val=10.0)
    task.write([1.5, -2.0, 3.25], auto_start=True)
    assert [daqmx.output(f"Dev1/ao{k}") for k in range(3)] == [1.5, -2.0, 3.25]
    with pytest.raises(DaqError) as beyond:
        task.write([11.0, 0.0, 0.0])
    assert beyond.value.error_code == DAQmxErrors.INVALID_AO_DATA_WRITE
    assert daqmx.output("Dev1/ao0") == 1.5  # nothing was written
    single = new_task()
    single.ao_channels.add_ao_voltage_chan("Dev1/ao9")
    single.write(0.5, auto_start=True)  # one channel, one value
    assert daqmx.output("Dev1/ao9") == 0.5


def test_finite_regenerated_generation_plays_its_samples_once_and_is_done(new_task, daqmx):
    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao3")
    samples = np.sin(2 * np.pi * 50.0 * np.arange(500) / RATE_HZ)
    task.timing.cfg_samp_clk_timing(RATE_HZ, sample_mode=AcquisitionType.FINITE, samps_per_chan=500)
    assert task.write(samples.tolist()) == 500
    task.start()
    task.wait_until_done(timeout=5.0)
    assert task.is_task_done()
    assert task.out_stream.total_samp_per_chan_generated == 500
    times, values = daqmx.played("Dev1/ao3")
    np.testing.assert_allclose(values, samples)
    np.testing.assert_allclose(np.diff(times), 1.0 / RATE_HZ)
    task.stop()


def test_continuous_regeneration_loops_the_buffer(new_task, daqmx):
    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao0")
    ramp = np.linspace(-1.0, 1.0, 100)
    task.timing.cfg_samp_clk_timing(RATE_HZ, sample_mode=AcquisitionType.CONTINUOUS)
    assert task.out_stream.regen_mode == RegenerationMode.ALLOW_REGENERATION
    task.write(ramp.tolist(), auto_start=True)
    time.sleep(0.1)
    generated = task.out_stream.total_samp_per_chan_generated
    task.stop()
    assert generated > 300  # three loops at least
    _, values = daqmx.played("Dev1/ao0")
    np.testing.assert_allclose(values[:300], np.tile(ramp, 3))


def test_a_stream_without_regeneration_runs_while_fed_and_underflows_when_not(new_task, daqmx):
    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao0:1")
    task.timing.cfg_samp_clk_timing(
        RATE_HZ, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=1000
    )
    task.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
    writer = AnalogMultiChannelWriter(task.out_stream, auto_start=False)
    chunk = 500
    sent = [np.vstack([np.full(chunk, 0.1 * k), np.full(chunk, -0.1 * k)]) for k in range(8)]
    writer.write_many_sample(sent[0])
    writer.write_many_sample(sent[1])
    assert task.out_stream.space_avail == 0
    task.start()
    for block in sent[2:]:  # each write waits for room, as the buffer plays
        writer.write_many_sample(block, timeout=2.0)
    # nothing more written: the host buffer, then the card's FIFO (which it filled), run dry
    queued = 1000 + task.out_stream.output_onbrd_buf_size
    time.sleep(queued / RATE_HZ + 0.3)
    with pytest.raises(DaqWriteError) as dry:
        writer.write_many_sample(sent[0], timeout=2.0)
    assert dry.value.error_code == DAQmxErrors.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES
    task.stop()
    _, ao1 = daqmx.played("Dev1/ao1")
    np.testing.assert_allclose(ao1[: 8 * chunk], np.concatenate([b[1] for b in sent]))
    assert daqmx.output("Dev1/ao1") == pytest.approx(-0.7)  # it holds the last value


def test_a_write_that_finds_no_room_times_out(new_task, daqmx):
    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao0")
    task.timing.cfg_samp_clk_timing(
        RATE_HZ, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=1000
    )
    task.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
    task.write(np.zeros(1000).tolist())
    task.start()
    daqmx.inject(DeviceFault.TIMEOUT)  # the sample clock stops: no room ever frees
    with pytest.raises(DaqWriteError) as late:
        task.write(np.zeros(500).tolist(), timeout=0.2)
    assert late.value.error_code == DAQmxErrors.SAMPLES_CAN_NOT_YET_BE_WRITTEN
    assert late.value.samps_per_chan_written == 0


def test_a_pcie_6738_has_no_idle_output_behaviour_and_holds_its_last_sample(new_task, daqmx):
    task = new_task()
    channel = task.ao_channels.add_ao_voltage_chan("Dev1/ao5")
    with pytest.raises(DaqError) as refused:
        channel.ao_idle_output_behavior = AOIdleOutputBehavior.ZERO_VOLTS
    assert refused.value.error_code == DAQmxErrors.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT
    task.timing.cfg_samp_clk_timing(RATE_HZ, sample_mode=AcquisitionType.FINITE, samps_per_chan=10)
    task.write([2.5] * 10, auto_start=True)
    task.wait_until_done(timeout=2.0)
    task.stop()
    assert daqmx.output("Dev1/ao5") == 2.5


def test_idle_output_behaviour_chooses_zero_or_the_last_value_where_the_card_has_it():
    daqmx = SimulatedDaqmx({"Dev1": CARD_WITH_AO_SAFE_STATES})
    server = DaqmxServer(daqmx).start()
    factory, close = grpc_task_factory(server.address)
    try:
        for behaviour, expected in (
            (AOIdleOutputBehavior.ZERO_VOLTS, 0.0),
            (AOIdleOutputBehavior.MAINTAIN_EXISTING_VALUE, 2.5),
        ):
            with factory() as task:
                channel = task.ao_channels.add_ao_voltage_chan("Dev1/ao5")
                channel.ao_idle_output_behavior = behaviour
                assert channel.ao_idle_output_behavior == behaviour
                task.timing.cfg_samp_clk_timing(
                    RATE_HZ, sample_mode=AcquisitionType.FINITE, samps_per_chan=10
                )
                task.write([2.5] * 10, auto_start=True)
                task.wait_until_done(timeout=2.0)
                task.stop()
                assert daqmx.output("Dev1/ao5") == expected
    finally:
        close()
        server.stop()


def test_a_stuck_channel_holds_its_value_whatever_is_written(new_task, daqmx):
    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao0:1")
    daqmx.inject(DeviceFault.STUCK, channel="Dev1/ao1", value_v=1.25)
    task.write([3.0, -3.0], auto_start=True)
    assert [daqmx.output("Dev1/ao0"), daqmx.output("Dev1/ao1")] == [3.0, 1.25]
    nidaqmx_device(task).reset_device()  # a reset clears it
    task.write([3.0, -3.0], auto_start=True)
    assert daqmx.output("Dev1/ao1") == -3.0


def nidaqmx_device(task):
    import nidaqmx

    return nidaqmx.system.Device("Dev1", grpc_options=task._grpc_options)


def test_a_reserved_channel_cannot_be_taken_by_a_second_task(new_task):
    first, second = new_task(), new_task()
    for task in (first, second):
        task.ao_channels.add_ao_voltage_chan("Dev1/ao7")
    first.start()
    with pytest.raises(DaqError) as taken:
        second.start()
    assert taken.value.error_code == DAQmxErrors.PAL_RESOURCE_RESERVED
    first.stop()
    second.start()  # free again
    second.stop()


@pytest.mark.parametrize(("model", "after_reset_v"), [(PCIE_6738, 4.0), (PCI_6259, 0.0)])
def test_resetting_the_device_stops_its_tasks_and_leaves_its_outputs_as_its_series_does(
    model, after_reset_v
):
    """NI-DAQmx Help, "Initialized States for Terminals and Output Channels": an M Series
    card's AO channels go to 0 V; an AO Series card's keep the voltage last set."""
    daqmx = SimulatedDaqmx({"Dev1": model})
    server = DaqmxServer(daqmx).start()
    factory, close = grpc_task_factory(server.address)
    try:
        with factory() as task:
            task.ao_channels.add_ao_voltage_chan("Dev1/ao0")
            task.timing.cfg_samp_clk_timing(RATE_HZ, sample_mode=AcquisitionType.CONTINUOUS)
            task.write(np.full(100, 4.0).tolist(), auto_start=True)
            time.sleep(0.05)
            assert daqmx.output("Dev1/ao0") == 4.0
            device = nidaqmx_device(task)
            assert device.product_type == model.product
            device.reset_device()
            assert daqmx.output("Dev1/ao0") == after_reset_v
            assert task.is_task_done()
    finally:
        close()
        server.stop()


def test_the_drivers_errors_carry_their_codes(new_task):
    task = new_task()
    with pytest.raises(DaqError) as no_channel:
        task.ao_channels.add_ao_voltage_chan("Dev1/ao32")  # a PCIe-6738 has ao0:31
    assert no_channel.value.error_code == DAQmxErrors.PHYSICAL_CHAN_DOES_NOT_EXIST
    with pytest.raises(DaqError) as no_device:
        task.ao_channels.add_ao_voltage_chan("Dev9/ao0")
    assert no_device.value.error_code == DAQmxErrors.INVALID_DEVICE_ID
    with pytest.raises(DaqError) as out_of_range:
        task.ao_channels.add_ao_voltage_chan("Dev1/ao0", min_val=-20.0, max_val=20.0)
    assert out_of_range.value.error_code == DAQmxErrors.INVALID_ATTRIBUTE_VALUE
    task.close()
    with pytest.raises(DaqError) as gone:
        task.start()
    assert gone.value.error_code == DAQmxErrors.INVALID_TASK


def test_an_rpc_it_does_not_implement_says_so(new_task):
    task = new_task()
    with pytest.raises(RpcError) as unsupported:
        task.ai_channels.add_ai_voltage_chan("Dev1/ai0")
    assert "not supported" in str(unsupported.value)


def test_the_driver_version_and_the_devices_are_the_simulated_ones(new_task):
    import nidaqmx

    task = new_task()
    system = nidaqmx.system.System(grpc_options=task._grpc_options)
    assert system.driver_version == (25, 3, 0)
    assert [d.name for d in system.devices] == ["Dev1"]
    (device,) = system.devices
    assert device.ao_max_rate == 1.0e6
    assert [c.name for c in device.ao_physical_chans][:2] == ["Dev1/ao0", "Dev1/ao1"]


def test_nis_non_regenerating_example_streams_a_second_at_a_time_without_underflow(new_task, daqmx):
    """The pattern of NI's `cont_gen_voltage_wfm_int_clk_non_regen.py`: a second of a 17 Hz
    sine written before the start (which sizes the buffer) and then again each time the write
    returns. At 10 kS/s a second is more than the FIFO and the buffer's free space: each write
    streams in as they drain (one that waited for all its room at once never found it)."""
    rate_hz, seconds = 10_000.0, 3
    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao0")
    task.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
    task.timing.cfg_samp_clk_timing(rate_hz, sample_mode=AcquisitionType.CONTINUOUS)
    t = np.arange(int(rate_hz)) / rate_hz
    for k in range(seconds + 1):
        task.write((np.sin(2 * np.pi * 17.0 * (t + k))).tolist())
        if k == 0:
            task.start()
    assert task.out_stream.total_samp_per_chan_generated >= (seconds - 1) * rate_hz
    task.stop()
    times, played = daqmx.played("Dev1/ao0")
    whole = played[: seconds * int(rate_hz)]
    expected = np.sin(2 * np.pi * 17.0 * np.arange(whole.size) / rate_hz)
    np.testing.assert_allclose(whole, expected, atol=1e-12)
    np.testing.assert_allclose(np.diff(times[: whole.size]), 1 / rate_hz, rtol=1e-9)


def test_a_waveform_write_as_nidaqmxs_current_examples_do(new_task, daqmx):
    """`task.write(AnalogWaveform)` answered UNIMPLEMENTED; one waveform per channel."""
    from nitypes.waveform import AnalogWaveform

    task = new_task()
    task.ao_channels.add_ao_voltage_chan("Dev1/ao0:1")
    task.write(
        [
            AnalogWaveform.from_array_1d(np.array([0.5, 1.0])),
            AnalogWaveform.from_array_1d(np.array([-0.5, -1.0])),
        ],
        auto_start=True,
    )
    assert (daqmx.output("Dev1/ao0"), daqmx.output("Dev1/ao1")) == (1.0, -1.0)
