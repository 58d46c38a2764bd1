"""Generator output → RF amplifier → transducer → pressure, through the simulated 33220A."""

import pytest

from simulators.agilent33220a import Agilent33220A
from simulators.transducer import AcousticChain

CHAIN = AcousticChain(rf_gain_db=55.0, rf_max_output_vpp=400.0, pressure_pa_per_v=3.25e3)


def generator(*commands: str) -> Agilent33220A:
    g = Agilent33220A()
    for command in commands:
        g.execute(command)
    assert g.execute("SYST:ERR?") == '+0,"No error"'
    return g


def test_burst_of_the_v384_setting():
    g = generator("FREQ 3.5 MHZ;:VOLT 0.2", "BURS:NCYC 5;INT:PER 200 US;:BURS:STAT ON", "OUTP ON")
    field = CHAIN.field(g.output)
    gain = 10 ** (55 / 20)  # ≈ 562 in voltage
    assert CHAIN.transducer_vpp(g.output) == pytest.approx(0.2 * gain)
    assert field.pressure_amplitude_pa == pytest.approx(3.25e3 * 0.2 * gain)
    assert field.frequency_hz == 3.5e6
    assert field.duty == pytest.approx(5 * 5e3 / 3.5e6)


def test_the_load_setting_changes_the_display_not_the_drive():
    shown_50 = CHAIN.field(generator("VOLT 0.2", "OUTP ON").output)
    shown_inf = CHAIN.field(generator("OUTP:LOAD INF", "VOLT 0.2", "OUTP ON").output)
    # Same 0.2 V typed, but with the load set to INF the generator makes half the voltage.
    assert shown_inf.pressure_amplitude_pa == pytest.approx(0.5 * shown_50.pressure_amplitude_pa)


def test_the_amplifier_saturates():
    g = generator("VOLT 2", "OUTP ON")
    assert CHAIN.transducer_vpp(g.output) == 400.0


@pytest.mark.parametrize(
    "commands",
    [
        ("VOLT 0.2",),  # output off
        ("FUNC SQU", "OUTP ON"),
        ("BURS:STAT ON", "TRIG:SOUR EXT", "OUTP ON"),
        ("BURS:STAT ON", "BURS:MODE GAT", "OUTP ON"),
    ],
)
def test_what_the_model_does_not_drive_is_silence(commands):
    assert CHAIN.field(generator(*commands).output) is None


def test_the_v384s_response_peaks_at_its_centre_and_is_half_at_its_bands_edges():
    banded = AcousticChain(pressure_pa_per_v=3.25e3, centre_hz=3.5e6, band_hz=(2.0e6, 5.0e6))
    at = {f: banded.field_at(0.1, f, None).pressure_amplitude_pa for f in (2e6, 3.5e6, 5e6)}
    assert at[3.5e6] == pytest.approx(3.25e3 * 0.1 * 10 ** (55 / 20))  # the hydrophone's
    assert at[2e6] == pytest.approx(0.5 * at[3.5e6])  # −6 dB
    assert at[5e6] == pytest.approx(0.5 * at[3.5e6])
    scan = [banded.response(f) for f in (2.5e6, 3.0e6, 3.4e6, 3.5e6, 3.6e6, 4.0e6, 4.5e6)]
    assert max(scan) == scan[3] == 1.0
    assert CHAIN.response(2e6) == 1.0  # no band given: flat
