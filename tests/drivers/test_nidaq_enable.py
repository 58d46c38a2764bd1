"""The amplifiers' Enable line through the real nidaqmx package over gRPC, against the simulated
device: high only while the coil output streams, low when it stops or fails; held by the card's
watchdog timer where it has one (PCIe-6738), the line alone where it has none (PCI-6259)."""

import functools
import time

import nidaqmx
import pytest
from nidaqmx.system.watchdog import WatchdogTask

from drivers.base import InstrumentError
from drivers.nidaq import NidaqCoilOutput, grpc_session
from simulators.daqmx_grpc.device import PCI_6259, PCIE_6738, DeviceFault, SimulatedDaqmx
from simulators.daqmx_grpc.server import DaqmxServer
from tests.polling import wait_for
from tests.servers import REALTIME

pytestmark = REALTIME  # the card's watchdog on the wall clock

LINE = "Dev1/port0/line0"


def coil_output(address: str):
    options, close = grpc_session(address)
    output = NidaqCoilOutput(
        "Dev1",
        chunk_s=0.04,  # slack: the device and this client share one process here
        lead_s=0.08,
        task_factory=functools.partial(nidaqmx.Task, grpc_options=options),
        watchdog_factory=functools.partial(WatchdogTask, grpc_options=options),
        enable_line="port0/line0",
    )
    return output, close


@pytest.mark.parametrize(("model", "watchdog"), [(PCIE_6738, True), (PCI_6259, False)])
def test_enable_is_high_while_streaming_and_low_after(model, watchdog):
    daqmx = SimulatedDaqmx({"Dev1": model})
    server = DaqmxServer(daqmx).start()
    output, close = coil_output(server.address)
    try:
        assert not daqmx.line(LINE)
        output.start()
        assert daqmx.line(LINE)
        assert output.enable_line.watchdog is watchdog
        time.sleep(1.0)  # the watchdog (0.5 s) is kept alive by the stream
        assert daqmx.line(LINE)
        output.stop()
        assert not daqmx.line(LINE)
    finally:
        close()
        server.stop()


def test_a_failing_device_drops_enable(daqmx, server):
    output, close = coil_output(server.address)
    try:
        output.start()
        daqmx.inject(DeviceFault.UNDERFLOW)
        wait_for(lambda: not daqmx.line(LINE), timeout_s=5)
        with pytest.raises(InstrumentError):
            output.apply(output.waveform)
    finally:
        output.stop()
        close()


def test_a_stream_that_paused_past_the_watchdog_is_a_fault_when_it_resumes(daqmx, server):
    """The reset thread ended for good at the first gap and nothing noticed: the amplifiers
    stayed disabled while the stream resumed and the engine steered on."""
    output, close = coil_output(server.address)
    try:
        output.start()
        output.check()
        daqmx.inject(DeviceFault.TIMEOUT)  # the sample clock stops: no room, no writes
        wait_for(lambda: not daqmx.line(LINE), timeout_s=5)  # the timer expired
        daqmx.clear_fault(DeviceFault.TIMEOUT)  # the stream runs again

        def check_error() -> InstrumentError | None:
            try:
                output.check()
            except InstrumentError as error:
                return error
            return None

        assert "watchdog timer on Dev1/port0/line0" in str(wait_for(check_error, timeout_s=5))
    finally:
        output.stop()
        close()


def ready_output(address: str):
    options, close = grpc_session(address)
    output = NidaqCoilOutput(
        "Dev1",
        chunk_s=0.04,
        lead_s=0.08,
        task_factory=functools.partial(nidaqmx.Task, grpc_options=options),
        ready_line="port0/line1",
    )
    return output, close


def test_an_amplifier_trip_on_the_ready_line_is_a_fault(daqmx, server):
    """The ADS 50/5 latches Ready low on over-current or over-temperature and stops driving:
    unread, the engine steered on with no current in the coils."""
    daqmx.drive_input("Dev1/port0/line1", True)
    output, close = ready_output(server.address)
    try:
        output.start()
        output.check()
        daqmx.drive_input("Dev1/port0/line1", False)  # the trip
        with pytest.raises(InstrumentError, match=r"Ready output \(Dev1/port0/line1\) is low"):
            output.check()
    finally:
        output.stop()
        close()


def test_tripped_amplifiers_refuse_the_start_and_leave_no_task(daqmx, server):
    output, close = ready_output(server.address)  # nothing drives Ready: the pull-down, low
    try:
        with pytest.raises(InstrumentError, match="Ready output"):
            output.start()
        assert daqmx.tasks == {}
        assert [daqmx.output(f"Dev1/ao{k}") for k in range(3)] == [0.0, 0.0, 0.0]
    finally:
        close()
