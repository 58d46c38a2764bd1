"""Digital lines and the watchdog timer, through the real nidaqmx package over gRPC: what the
amplifiers' Enable line needs. A watchdog that is reset in time holds off; one that is not
drives its lines to their expiration states and locks them until the expiration is cleared;
a device without one (the PCI-6259) says so with NI's code, as a watchdog without analog
outputs (the PCIe-6738's) does for AO expiration states."""

import contextlib
import time

import nidaqmx
import numpy as np
import pytest
from nidaqmx.constants import AcquisitionType, Level, WatchdogAOExpirState
from nidaqmx.error_codes import DAQmxErrors
from nidaqmx.errors import DaqError
from nidaqmx.system.watchdog import AOExpirationState, DOExpirationState, WatchdogTask

from drivers.nidaq import grpc_session
from simulators.daqmx_grpc.device import PCI_6259, SimulatedDaqmx
from simulators.daqmx_grpc.server import DaqmxServer
from tests.daqmx_models import CARD_WITH_AO_SAFE_STATES
from tests.servers import REALTIME

pytestmark = REALTIME  # a watchdog timer's 100 ms on the wall clock

LINE = "Dev1/port0/line0"


@pytest.fixture
def grpc_options(server):
    options, close = grpc_session(server.address)
    yield options
    close()


def enable_task(new_task):
    task = new_task()
    task.do_channels.add_do_chan(LINE)
    return task


@contextlib.contextmanager
def guarded_line(new_task, grpc_options, timeout_s: float):
    """The line high, and a started watchdog timer that drops it low on expiry."""
    enable = enable_task(new_task)
    enable.write(True)
    watchdog = WatchdogTask("Dev1", timeout=timeout_s, grpc_options=grpc_options)
    try:
        watchdog.cfg_watchdog_do_expir_states([DOExpirationState(LINE, Level.LOW)])
        watchdog.start()
        yield enable, watchdog
    finally:
        watchdog.close()


def test_a_line_is_written_on_demand_and_holds(daqmx, new_task):
    task = enable_task(new_task)
    task.write(True)
    assert daqmx.line(LINE)
    task.write(False)
    assert not daqmx.line(LINE)
    task.write(True)
    task.close()
    assert daqmx.line(LINE)  # closing a task leaves the line as it was


def test_a_watchdog_reset_in_time_holds_off_and_one_left_alone_drops_the_line(
    daqmx, new_task, grpc_options
):
    with guarded_line(new_task, grpc_options, 0.1) as (enable, watchdog):
        for _ in range(10):  # 0.3 s, reset every 30 ms
            time.sleep(0.03)
            watchdog.reset_timer()
            assert daqmx.line(LINE)
        time.sleep(0.15)  # the program hangs
        assert not daqmx.line(LINE)
        with pytest.raises(DaqError) as refused:
            enable.write(True)
        assert refused.value.error_code == -200678
        with pytest.raises(DaqError) as late:
            watchdog.reset_timer()  # too late: it has expired
        assert late.value.error_code == -200644
        watchdog.clear_expiration()
        enable.write(True)
        assert daqmx.line(LINE)


def test_a_device_reset_ends_the_watchdog_and_drops_the_lines(daqmx, new_task, grpc_options):
    enable = enable_task(new_task)
    enable.write(True)
    watchdog = WatchdogTask("Dev1", timeout=0.05, grpc_options=grpc_options)
    watchdog.cfg_watchdog_do_expir_states([DOExpirationState(LINE, Level.LOW)])
    watchdog.start()
    nidaqmx.system.Device("Dev1", grpc_options=grpc_options).reset_device()
    assert not daqmx.line(LINE)
    time.sleep(0.1)
    enable.write(True)  # no expired watchdog locks the line any more
    assert daqmx.line(LINE)


def test_a_device_reset_tri_states_the_lines_to_what_the_wiring_pulls(
    daqmx, new_task, grpc_options
):
    """X Series lines come out of a reset as inputs: an external pull-up reads high, the
    card's own pull-downs low, whatever the card drove before."""
    pulled_up, pulled_down = "Dev1/port0/line3", "Dev1/port0/line4"
    daqmx.pulls[pulled_up] = True
    task = new_task()
    task.do_channels.add_do_chan(pulled_up)
    task.do_channels.add_do_chan(pulled_down)
    task.write([False, True])
    assert (daqmx.line(pulled_up), daqmx.line(pulled_down)) == (False, True)
    nidaqmx.system.Device("Dev1", grpc_options=grpc_options).reset_device()
    assert (daqmx.line(pulled_up), daqmx.line(pulled_down)) == (True, False)


def test_an_expiry_is_dated_on_the_cards_clock_not_when_it_is_looked_at(
    daqmx, new_task, grpc_options
):
    with guarded_line(new_task, grpc_options, 0.1) as (_, watchdog):
        watchdog.reset_timer()
        reset_s = daqmx.clock.now_s()
        time.sleep(0.4)  # nobody looks meanwhile
        expired_at_s = daqmx.watchdog_expired_at_s("Dev1")
        assert expired_at_s == pytest.approx(reset_s + 0.1, abs=0.02)
        assert not daqmx.line(LINE)


def test_an_m_series_card_has_no_watchdog():
    server = DaqmxServer(SimulatedDaqmx({"Dev1": PCI_6259})).start()
    options, close = grpc_session(server.address)
    try:
        with pytest.raises(DaqError) as refused:
            WatchdogTask("Dev1", timeout=0.1, grpc_options=options)
        assert refused.value.error_code == -200662
    finally:
        close()
        server.stop()


def test_ao_expiration_states_are_refused_where_the_watchdog_covers_only_lines(grpc_options):
    """The PCIe-6738's watchdog drives DIO lines only (as on X Series cards): NI's -200452."""
    watchdog = WatchdogTask("Dev1", timeout=0.1, grpc_options=grpc_options)
    try:
        with pytest.raises(DaqError) as refused:
            watchdog.cfg_watchdog_ao_expir_states(
                [AOExpirationState("Dev1/ao0", 0.0, WatchdogAOExpirState.VOLTAGE)]
            )
        assert refused.value.error_code == DAQmxErrors.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT
    finally:
        watchdog.close()


def test_on_expiry_an_ao_generation_ends_at_the_cards_expiry_and_goes_to_its_state():
    """A card whose watchdog covers its analog outputs: no sample after the timer ran out, the
    channel at its expiration state, and the task's writes refused until it is cleared."""
    daqmx = SimulatedDaqmx({"Dev1": CARD_WITH_AO_SAFE_STATES})
    server = DaqmxServer(daqmx).start()
    options, close = grpc_session(server.address)
    try:
        with nidaqmx.Task(grpc_options=options) as task:
            task.ao_channels.add_ao_voltage_chan("Dev1/ao0")
            task.timing.cfg_samp_clk_timing(10_000.0, sample_mode=AcquisitionType.CONTINUOUS)
            task.write(np.full(1000, 4.0).tolist())
            watchdog = WatchdogTask("Dev1", timeout=0.1, grpc_options=options)
            watchdog.cfg_watchdog_ao_expir_states(
                [AOExpirationState("Dev1/ao0", -1.5, WatchdogAOExpirState.VOLTAGE)]
            )
            task.start()
            watchdog.start()
            time.sleep(0.3)  # nobody resets it
            expired_at_s = daqmx.watchdog_expired_at_s("Dev1")
            assert expired_at_s is not None
            assert daqmx.output("Dev1/ao0") == -1.5
            times, volts = daqmx.played("Dev1/ao0")
            assert np.all(volts[times > expired_at_s] == -1.5)
            assert np.any(volts[times <= expired_at_s] == 4.0)
            with pytest.raises(DaqError) as refused:
                task.write(np.full(100, 4.0).tolist())
            assert refused.value.error_code == DAQmxErrors.WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED
            watchdog.close()
    finally:
        close()
        server.stop()
