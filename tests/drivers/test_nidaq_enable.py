"""The amplifiers' Enable line through the real nidaqmx package over gRPC, against the simulated
device: high only while the coil output streams, low when it stops or fails; held by the card's
watchdog timer where it has one (PCIe-6738), the line alone where it has none (PCI-6259); an
engine that falls silent past the output's dead-man has its field ramped off and Enable
dropped by the output itself."""

import functools
import time

import nidaqmx
import numpy as np
import pytest
from nidaqmx.system.watchdog import WatchdogTask

from drivers.base import AxisSine, CoilWaveform, InstrumentError
from drivers.nidaq import NidaqCoilOutput, grpc_session
from simulators.amplifier_ready import AmplifierReady
from simulators.daqmx_grpc.device import PCI_6259, PCIE_6738, DeviceFault, SimulatedDaqmx
from simulators.daqmx_grpc.server import DaqmxServer
from tests.daqmx_models import CARD_WITH_AO_SAFE_STATES
from tests.polling import wait_for
from tests.servers import REALTIME

pytestmark = REALTIME  # the card's watchdog on the wall clock

LINE = "Dev1/port0/line0"


def coil_output(address: str, deadman_s: float = 0.25):
    options, close = grpc_session(address)
    output = NidaqCoilOutput(
        "Dev1",
        grpc_options=options,
        chunk_s=0.04,  # slack: the device and this client share one process here
        lead_s=0.08,
        task_factory=functools.partial(nidaqmx.Task, grpc_options=options),
        watchdog_factory=functools.partial(WatchdogTask, grpc_options=options),
        enable_line="port0/line0",
        deadman_s=deadman_s,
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


ROTATING = CoilWaveform(AxisSine(), AxisSine(3.0, 10.0), AxisSine(3.0, 10.0, 1.5707963))


@pytest.mark.parametrize(
    ("model", "held_v"), [(PCIE_6738, "last sample"), (CARD_WITH_AO_SAFE_STATES, "0 V")]
)
def test_the_card_is_asked_to_zero_its_set_points_itself_and_says_if_it_can(model, held_v):
    """At start the driver tries AO idle output 0 V and AO expiration states 0 V and reports
    each; a stream frozen past the watchdog (the sample clock stopped) leaves the set-points
    at their last sample on a PCIe-6738, at 0 V on a card whose watchdog covers them, and
    Enable low on both."""
    daqmx = SimulatedDaqmx({"Dev1": model})
    server = DaqmxServer(daqmx).start()
    output, close = coil_output(server.address)
    try:
        output.start()
        up = output.bring_up()
        if held_v == "0 V":
            assert (up.idle_output, up.watchdog_expiry_output) == ("0 V", "0 V")
        else:
            for said in (up.idle_output, up.watchdog_expiry_output):
                assert said.startswith("not supported")
                assert "-200452" in said
        output.apply(ROTATING)
        wait_for(lambda: abs(daqmx.output("Dev1/ao2")) > 1.0, timeout_s=5)
        daqmx.inject(DeviceFault.TIMEOUT)  # the stream can no longer prove anything
        wait_for(lambda: not daqmx.line(LINE), timeout_s=5)
        left_v = [daqmx.output(f"Dev1/ao{k}") for k in range(3)]
        if held_v == "0 V":
            assert left_v == [0.0, 0.0, 0.0]
        else:
            assert max(abs(v) for v in left_v) > 1.0  # the amplifiers are disabled, not zeroed
    finally:
        daqmx.clear_fault(DeviceFault.TIMEOUT)
        output.stop()
        close()
        server.stop()


def test_an_engine_that_falls_silent_has_its_field_ramped_off_and_enable_dropped(daqmx, server):
    """The streamer lives, the engine does not (a frozen rig with no supervisor): the stream
    goes on, but it is no longer proof that anyone steers."""
    output, close = coil_output(server.address, deadman_s=0.3)
    try:
        output.start()
        output.apply(ROTATING)
        wait_for(lambda: abs(daqmx.output("Dev1/ao1")) > 0.1, timeout_s=5)
        for _ in range(20):  # an engine stepping at 20 fps that changes nothing: kept alive
            time.sleep(0.05)
            output.keepalive()
        assert daqmx.line(LINE)
        assert abs(daqmx.output("Dev1/ao1")) > 0.0
        silent_from = daqmx.clock.now_s()
        wait_for(lambda: not daqmx.line(LINE), timeout_s=5, interval_s=0.002)
        dropped_after_s = daqmx.clock.now_s() - silent_from
        assert [daqmx.output(f"Dev1/ao{k}") for k in range(3)] == [0.0, 0.0, 0.0]
        times, volts = daqmx.played("Dev1/ao1")
        last_full_s = times[np.abs(volts) > 2.9][-1]
        zero_from_s = times[np.abs(volts) > 1e-9][-1]
        assert zero_from_s - last_full_s > output.ramp_s / 2  # ramped down over ramp_s, not cut
        # the dead-man, the ramp and the stream's lead, in the card's time (not its watchdog's)
        assert 0.3 < dropped_after_s < 0.3 + output.ramp_s + output.update_latency_s + 0.1

        def refused() -> str | None:  # the fault is made visible once the outputs are safe
            try:
                output.apply(ROTATING)
            except InstrumentError as error:
                return str(error)
            return None

        assert "dead-man" in wait_for(refused, timeout_s=2)
    finally:
        output.stop()
        close()


READY = {"x": "port0/line3", "y": "port0/line4", "z": "port0/line5"}


def ready_output(address: str):
    options, close = grpc_session(address)
    output = NidaqCoilOutput(
        "Dev1",
        grpc_options=options,
        chunk_s=0.04,
        lead_s=0.08,
        task_factory=functools.partial(nidaqmx.Task, grpc_options=options),
        watchdog_factory=functools.partial(WatchdogTask, grpc_options=options),
        enable_line="port0/line0",
        ready_lines=READY,
        ready_settle_s=0.02,
        deadman_s=60.0,  # driven by hand
    )
    return output, close


def amplifiers(daqmx) -> dict[str, AmplifierReady]:
    return {
        axis: AmplifierReady(daqmx, f"Dev1/{line}", "Dev1/port0/line0")
        for axis, line in READY.items()
    }


def test_an_amplifier_trip_names_its_amplifier_is_counted_once_and_stays(daqmx, server):
    """Each ADS 50/5 on a line of its own, active-low: the healthy two hold their lines low
    beside the tripped one, and its trip is not hidden."""
    ads = amplifiers(daqmx)
    output, close = ready_output(server.address)
    try:
        output.start()
        output.check()
        ads["y"].trip()  # over-temperature, say
        for _ in range(2):  # latched: read again, still a trip, counted once
            with pytest.raises(InstrumentError, match=r"y \(Dev1/port0/line4\) amplifier is high"):
                output.check()
        assert output.ready_lines.trips == {"x": 0, "y": 1, "z": 0}
    finally:
        output.stop()
        close()


def test_a_pulled_ready_cable_refuses_the_start_and_leaves_nothing_driven(daqmx, server):
    ads = amplifiers(daqmx)
    daqmx.release_input("Dev1/port0/line5")  # z's cable pulled: the pull-up reads high
    output, close = ready_output(server.address)
    try:
        with pytest.raises(InstrumentError, match=r"not ready: .*z \(Dev1/port0/line5\)"):
            output.start()
        assert {name: [c.physical for c in t.channels] for name, t in daqmx.tasks.items()} == {}
        assert [daqmx.output(f"Dev1/ao{k}") for k in range(3)] == [0.0, 0.0, 0.0]
        assert not daqmx.line(LINE)  # Enable was raised to read Ready, and dropped again
        assert not ads["z"].tripped
    finally:
        close()
