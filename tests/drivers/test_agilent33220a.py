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
from tests.servers import REALTIME

pytestmark = REALTIME  # the driver's reply timeouts on the wall clock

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


def test_values_go_to_the_instruments_resolution_never_above_what_was_asked(sim, driver):
    """The instrument keeps 1 µHz and 4 digits of volts: a read-back to 1e-6 of the value
    asked failed on anything finer. Volts are cut toward zero, so the limits still hold."""
    instrument, _ = sim
    fine = GeneratorSettings(1234.5678912, 0.0123456789, offset_v=-0.0987654, output_on=True)
    got = driver.apply(fine)
    assert got == GeneratorSettings(1234.567891, 0.01234, offset_v=-0.09876, output_on=True)
    assert instrument.output.vpp_into(50.0) == pytest.approx(0.01234, rel=1e-12)
    assert driver.read_settings() == got  # the once-a-second check compares like for like
    assert driver.apply(GeneratorSettings(3.5e6, 0.1, output_on=True)).amplitude_vpp == 0.1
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


# --- the known state: everything that decides the output ---------------------------------

BEHIND_OUR_BACK = [
    ("OUTP:LOAD INF", "OUTP:LOAD"),
    ("VOLT:UNIT VRMS", "VOLT:UNIT"),
    ("FUNC SQU", "FUNC"),
    ("BURS:MODE GAT", "BURS:MODE"),
    ("AM:STAT ON", "AM:STAT"),
    ("FM:STAT ON", "FM:STAT"),
    ("SWE:STAT ON", "SWE:STAT"),
    ("FUNC PULS;:PWM:STAT ON", "PWM:STAT"),
]


@pytest.mark.parametrize(("command", "named"), BEHIND_OUR_BACK, ids=[c for c, _ in BEHIND_OUR_BACK])
def test_a_setting_changed_behind_helixlabs_back_is_an_error_with_the_output_off(
    sim, driver, command, named
):
    """Set from the front panel or another program, each of these changed what reaches the RF
    amplifier while the read-back (frequency, amplitude, offset, burst, output) still passed."""
    instrument, _ = sim
    driver.apply(V384_BURST)
    instrument.execute(command)
    assert instrument.output.output_on
    with pytest.raises(InstrumentError, match=f"behind helixlab's back: .*{named}"):
        driver.read_settings()
    assert not instrument.output.output_on


def test_the_audits_worst_case_is_caught_and_apply_restores_the_known_state(sim, driver):
    """A gated square wave in Vrms into a high-Z setting: about 5 Vpp into the amplifier's
    50 Ω while 0.1 Vpp sine was asked, 51× (the audit's case)."""
    instrument, _ = sim
    asked = GeneratorSettings(3.5e6, 0.1, output_on=True)
    driver.apply(asked)
    instrument.execute("OUTP:LOAD INF;:VOLT:UNIT VRMS;:FUNC SQU;:BURS:MODE GAT;:BURS:STAT ON")
    instrument.execute("VOLT 5;:OUTP ON")  # 5 Vrms of a square wave, said into high Z
    assert instrument.output.vpp_into(50.0) == pytest.approx(5.0)  # 50× the 0.1 Vpp asked
    with pytest.raises(InstrumentError, match="behind helixlab's back"):
        driver.read_settings()
    assert driver.apply(asked) == asked
    out = instrument.output
    assert (out.function, out.burst_on, out.burst_mode, out.modulation) == (
        "SIN",
        False,
        "TRIG",
        "",
    )
    assert out.vpp_into(50.0) == pytest.approx(0.1)
    assert instrument.execute("OUTP:LOAD?;:VOLT:UNIT?") == "+5.000000000000000E+01;VPP"


def test_open_sets_every_setting_of_the_known_state(sim):
    instrument, server = sim
    instrument.execute("FUNC PULS;:PWM:STAT ON;:OUTP:LOAD INF;:VOLT:UNIT DBM")
    generator = Agilent33220A(server.visa_resource, timeout_s=0.5)
    generator.open()
    try:
        assert instrument.execute("FUNC?;:PWM:STAT?;:AM:STAT?;:SWE:STAT?;:VOLT:UNIT?") == (
            "SIN;0;0;0;VPP"
        )
        assert generator.read_settings().output_on is False
    finally:
        generator.close()


# --- the transport -------------------------------------------------------------------------


def test_the_supervisors_silenced_open_switches_the_output_off_and_sets_nothing_else(sim):
    """Making safe must not wait for the known state's nine settings: the coils are next."""
    instrument, server = sim
    instrument.execute("FUNC SQU;:OUTP ON")
    generator = Agilent33220A(server.visa_resource, timeout_s=0.5)
    generator.open_silenced()
    try:
        assert not generator.output_is_on()
        assert (instrument.output.output_on, instrument.output.function) == (False, "SQU")
    finally:
        generator.close()


@pytest.mark.parametrize(
    "resource",
    ["USB0::0x0957::0x0407::MY44000001::INSTR", "TCPIP0::127.0.0.1::inst0::INSTR"],
    ids=["USB, no such device", "VXI-11, refused"],
)
def test_every_transport_failure_at_open_is_an_instrument_error(resource):
    """pyvisa-py says these with a ValueError (USB) and a ConnectionRefusedError (VXI-11's
    portmapper): they escaped as tracebacks, and stopped the supervisor's making safe."""
    with pytest.raises(InstrumentDisconnectedError, match="cannot reach the 33220A"):
        Agilent33220A(resource, timeout_s=0.3).open()
