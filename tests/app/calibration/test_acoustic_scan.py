"""The transducer's best frequency, found on the twin: a band-pass transducer whose response is
known (half its centre's pressure at its band's edges), pushing a swimmer whose mobility and
radiation force are computed here independently of the scan."""

import math

import numpy as np
import pytest

from app.calibration.acoustic_scan import best_frequency, default_frequencies_hz
from app.campaigns.runner import CampaignRunner
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.loop.engine import Engine
from app.loop.modes import Mode
from app.rig import assemble, twin_config
from simulators.twin.acoustics import AcousticField
from simulators.twin.twin import Twin
from tests.scenarios.test_closed_loop import ACOUSTIC_RIG, hover_rate_hz

GAIN = 10 ** (55 / 20)  # the RF amplifier's, in voltage


def v384_response(frequency_hz: float) -> float:
    """Pressure per volt over the centre's: 3.5 MHz, −6 dB at 2 and 5 MHz, Gaussian each side."""
    return math.exp(-math.log(2) * ((frequency_hz - 3.5e6) / 1.5e6) ** 2)


def test_the_default_scan_spans_the_v384s_band_in_half_megahertz_steps():
    assert default_frequencies_hz((2e6, 5e6)) == [2e6, 2.5e6, 3e6, 3.5e6, 4e6, 4.5e6, 5e6]


def test_the_best_is_the_largest_push_with_the_frequencies_it_cannot_be_told_from():
    points = [
        {"frequency_hz": 3.0e6, "delta_v_mm_s": 0.20, "delta_v_ci95_mm_s": 0.02},
        {"frequency_hz": 3.5e6, "delta_v_mm_s": 0.25, "delta_v_ci95_mm_s": 0.02},
        {"frequency_hz": 4.0e6, "delta_v_mm_s": 0.22, "delta_v_ci95_mm_s": 0.02},
        {"frequency_hz": 4.5e6, "delta_v_mm_s": None, "delta_v_ci95_mm_s": None},
    ]
    best = best_frequency(points)
    assert best["frequency_hz"] == 3.5e6
    assert best["frequency_interval_hz"] == [3.5e6, 4.0e6]  # 0.22 + 0.02 reaches 0.25 − 0.02
    with pytest.raises(ValueError, match="no frequency pushed measurably"):
        best_frequency([{"frequency_hz": 3e6, "delta_v_mm_s": 0.01, "delta_v_ci95_mm_s": 0.02}])
    with pytest.raises(ValueError, match="could be measured"):
        best_frequency(points[3:])


@pytest.fixture(scope="module")
def acoustic_config() -> RigConfig:
    """A travelling wave in a thinner fluid, hovering at the twin's own rate."""
    f_hover = hover_rate_hz(RigConfig.model_validate(ACOUSTIC_RIG))
    return RigConfig.model_validate(
        ACOUSTIC_RIG | {"drive": {"f_hover_hz": f_hover, "f_up_hz": f_hover + 5}}
    )


@pytest.fixture(scope="module")
def scanned(acoustic_config):
    config = acoustic_config
    steps = [
        {"action": "initialize", "target_mm": [8.0, 0.0, 0.0], "timeout_s": 30},
        {"action": "scan_acoustic", "amplitude_vpp": 0.03, "settle_s": 0.5, "measure_s": 2.5},
    ]
    with assemble(config) as rig:
        engine = Engine(rig)
        results = CampaignRunner(engine).run(Campaign.model_validate({"steps": steps}))
        pose = rig.twin.state
        settings_after = engine.config.acoustic
        mode_after = engine.mode
    return config, results, pose, settings_after, mode_after


def test_the_scan_proposes_the_frequency_the_twin_pushes_hardest_at(scanned):
    config, results, pose, settings_after, mode_after = scanned
    assert [r.outcome for r in results] == ["reached", "done"]
    scan = results[1].detail
    points = scan["points"]
    frequencies = [p["frequency_hz"] for p in points]
    assert frequencies == default_frequencies_hz((2e6, 5e6))
    predicted = {}
    probe = Twin(twin_config(config), position_m=pose.position_m, orientation=pose.orientation)
    still, _ = probe.velocities()
    for f in frequencies:
        pressure_pa = 0.03 * GAIN * 3.25e3 * v384_response(f)
        probe.set_acoustic(AcousticField(f, pressure_pa, "travelling"))
        predicted[f] = (probe.velocities()[0] - still)[0] * 1e3
    for point in points:
        expected = predicted[point["frequency_hz"]]
        assert point["delta_v_mm_s"] == pytest.approx(expected, rel=0.2, abs=0.01)
    proposal = scan["proposal"]
    assert proposal["frequency_hz"] == max(predicted, key=predicted.get)
    low, high = proposal["frequency_interval_hz"]
    assert low <= proposal["frequency_hz"] <= high
    assert proposal["delta_v_ci95_mm_s"] < 0.1 * proposal["delta_v_mm_s"]
    # the settings in force are put back; the campaign's end stops the rig
    assert settings_after == config.acoustic
    assert mode_after == Mode.IDLE


def test_a_frequency_beyond_the_power_limit_refuses_the_scan_before_anything_moves():
    # 5 cycles at 5 kHz: the duty, and the mean power with it, grows as the frequency falls
    steps = [{"action": "scan_acoustic", "frequencies_hz": [3.5e6, 2.0e6], "amplitude_vpp": 0.14}]
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        results = CampaignRunner(engine).run(Campaign.model_validate({"steps": steps}))
        frames = engine.frame
    assert results[0].outcome == "refused"
    assert "scan_acoustic at 2e+06 Hz: transducer mean power" in results[0].detail["reason"]
    assert frames <= 1  # nothing ran
    np.testing.assert_equal(rig.simulated_generator.output.output_on, False)


def test_a_push_that_takes_the_swimmer_out_of_view_ends_the_scan_in_a_fault(acoustic_config):
    """0.09 Vpp at the chain's 3.0 MHz resonance: 4 mm/s, out of the view within the window."""
    steps = [
        {"action": "initialize", "target_mm": [8.0, 0.0, 0.0], "timeout_s": 30},
        {"action": "scan_acoustic", "frequencies_hz": [3.0e6], "amplitude_vpp": 0.09},
    ]
    with assemble(acoustic_config) as rig:
        engine = Engine(rig)
        results = CampaignRunner(engine).run(Campaign.model_validate({"steps": steps}))
        assert not rig.simulated_generator.output.output_on
        assert engine.config.acoustic == acoustic_config.acoustic  # put back, in FAULT too
    assert results[1].outcome == "fault"
    assert "lost tracking" in results[1].detail["fault"]
