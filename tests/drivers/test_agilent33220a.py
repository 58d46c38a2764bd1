"""The real 33220A driver over pyvisa-py and TCP against the simulated instrument."""

import pytest

from drivers.agilent33220a import Agilent33220A, scpi_number
from drivers.base import (
    BurstSettings,
    GeneratorSettings,
    InstrumentDisconnectedError,
    InstrumentError,
    InstrumentTimeoutError,
)
from simulators.agilent33220a import Agilent33220A as SimulatedGenerator
from simulators.scpi_server import ScpiServer

V384_BURST = GeneratorSettings(3.5e6, 0.2, 0.0, BurstSettings(cycles=5, rate_hz=5e3), True)


@pytest.fixture
def sim():
    instrument = SimulatedGenerator()
    with ScpiServer(instrument, port=0) as server:
        yield instrument, server


@pytest.fixture
def driver(sim):
    _, server = sim
    generator = Agilent33220A(server.visa_resource, timeout_s=0.5)
    generator.open()
    yield generator
    generator.close()


def test_open_checks_identity_and_sets_a_safe_known_state(sim, driver):
    instrument, _ = sim
    assert driver.identity.startswith("Agilent Technologies,33220A,")
    out = instrument.output
    assert (out.output_on, out.function) == (False, "SIN")
    assert instrument.execute("OUTP:LOAD?;:VOLT:UNIT?;:BURS:MODE?") == (
        "+5.000000000000000E+01;VPP;TRIG"
    )


def test_a_different_instrument_is_refused(sim):
    instrument, server = sim
    instrument.identity = "RIGOL TECHNOLOGIES,DG1022,DG1D123,00.02"
    with pytest.raises(InstrumentError, match="DG1022"):
        Agilent33220A(server.visa_resource).open()


def test_keysight_branding_is_accepted(sim):
    instrument, server = sim
    instrument.identity = "Keysight Technologies,33220A,MY53000001,2.07-2.06-22-2"
    Agilent33220A(server.visa_resource).open()


def test_apply_configures_reads_back_and_switches_on(sim, driver):
    instrument, _ = sim
    assert driver.apply(V384_BURST) == V384_BURST
    out = instrument.output
    assert out.output_on
    assert out.burst_on
    assert out.vpp_into(50.0) == pytest.approx(0.2)  # what the RF amplifier's input sees
    assert (out.burst_cycles, out.burst_period_s) == (5, pytest.approx(200e-6))
    assert driver.read_settings() == V384_BURST


def test_output_only_changes_touch_only_the_output(sim, driver):
    instrument, _ = sim
    driver.apply(V384_BURST)
    off = GeneratorSettings(3.5e6, 0.2, 0.0, BurstSettings(5, 5e3), output_on=False)
    assert driver.apply(off) == off
    assert not instrument.output.output_on
    assert instrument.output.burst_on


def test_small_values_keep_their_precision(driver):
    small = GeneratorSettings(frequency_hz=1234.5678912, amplitude_vpp=0.0123456789)
    got = driver.apply(small)
    assert got.frequency_hz == small.frequency_hz
    assert got.amplitude_vpp == pytest.approx(0.0123456789, rel=1e-12)
    assert scpi_number(1.25e-5) == "1.25e-05"  # not '%f' (0.000013)


def test_continuous_after_burst_and_back(sim, driver):
    driver.apply(V384_BURST)
    continuous = GeneratorSettings(1e6, 1.0, 0.5, None, True)
    assert driver.apply(continuous) == continuous
    assert driver.apply(V384_BURST) == V384_BURST


def test_refusals_carry_the_instruments_message_and_leave_the_output_off(sim, driver):
    instrument, _ = sim
    driver.apply(V384_BURST)
    with pytest.raises(InstrumentError, match=r"VOLT 12.0.*-222,\"Data out of range\""):
        driver.apply(GeneratorSettings(3.5e6, 12.0, output_on=True))
    assert not instrument.output.output_on


def test_a_burst_that_cannot_fit_is_refused_before_anything_is_sent(sim, driver):
    instrument, _ = sim
    before = instrument.execute("FREQ?;:BURS:NCYC?")
    with pytest.raises(ValueError, match="do not fit"):
        driver.apply(GeneratorSettings(3.5e6, 0.2, burst=BurstSettings(5000, 5e3)))
    assert instrument.execute("FREQ?;:BURS:NCYC?") == before


def test_errors_injected_in_the_instrument_surface_on_the_next_setting(sim, driver):
    instrument, _ = sim
    instrument.push_error(-310, "System error")
    with pytest.raises(InstrumentError, match="-310"):
        driver.output_off()


def test_a_silent_instrument_times_out(sim, driver):
    _, server = sim
    server.freeze()
    with pytest.raises(InstrumentTimeoutError, match="did not answer"):
        driver.read_settings()


def test_reconnects_after_the_instrument_comes_back(sim, driver):
    _, server = sim
    server.disconnect()
    with pytest.raises(InstrumentError):
        driver.read_settings()
    server.restore()
    assert driver.apply(V384_BURST) == V384_BURST


def test_an_unreachable_address_says_so():
    with pytest.raises(InstrumentDisconnectedError, match="cannot reach"):
        Agilent33220A("TCPIP0::127.0.0.1::9::SOCKET", timeout_s=0.3).open()
