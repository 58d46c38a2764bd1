"""The hover rate found on the rig: `hover_fit` against exact lines, and the campaign action on
the twin, whose glycerine is made 8 % thinner or thicker (a degree or so either way): the rate
found keeps the swimmer within 0.1 mm for 10 s, where the preset drifts out of it."""

import pytest

from app.calibration.hover import hover_fit
from app.campaigns.runner import CampaignRunner
from app.campaigns.spec import Campaign
from app.config import FluidConfig, RigConfig
from app.loop.engine import Engine
from app.rig import assemble

GLYCEROL_PA_S = 1.0  # the twin's, at its reference temperature


def test_the_fit_finds_where_the_line_crosses_zero():
    points = [(f, 0.4 * (f - 2.0)) for f in (1.5, 1.8, 2.1, 2.4)]  # 0.4 mm/s per Hz
    proposal = hover_fit(points, speed_mm_s=0.2)
    assert proposal["f_hover_hz"] == pytest.approx(2.0)
    assert (proposal["f_down_hz"], proposal["f_up_hz"]) == pytest.approx((1.5, 2.5))
    assert proposal["slope_mm_s_per_hz"] == pytest.approx(0.4)


@pytest.mark.parametrize(
    ("points", "message"),
    [
        ([(2.0, 0.1)], "two rates or more"),
        ([(1.5, 0.01), (2.0, -0.01), (2.5, 0.01)], "hardly changes"),
        ([(1.0, 0.1), (1.5, 0.3)], "outside the rates measured"),
    ],
)
def test_a_fit_that_cannot_say_says_why(points, message):
    with pytest.raises(ValueError, match=message):
        hover_fit(points, speed_mm_s=0.2)


def drift_mm(runner: CampaignRunner, f_hover_hz: float) -> float:
    """How far the swimmer drifts along the channel in 10 s of hover at this rate."""
    results = runner.run(
        Campaign.model_validate(
            {
                "steps": [
                    {"action": "set_coils", "f_hover_hz": f_hover_hz},
                    {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30},
                    {"action": "hover", "duration_s": 10},
                ]
            }
        )
    )
    assert [r.outcome for r in results] == ["done", "reached", "done"]
    return abs(results[-1].mean_axial_velocity_mm_s) * 10.0


@pytest.mark.parametrize("viscosity_factor", [0.92, 1.08])
def test_the_rate_found_hovers_where_the_preset_drifts(viscosity_factor):
    config = RigConfig(fluid=FluidConfig(viscosity_pa_s=GLYCEROL_PA_S * viscosity_factor))
    with assemble(config) as rig:
        runner = CampaignRunner(Engine(rig))
        found = runner.run(
            Campaign.model_validate(
                {
                    "steps": [
                        {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30},
                        {"action": "calibrate_hover"},
                    ]
                }
            )
        )[-1]
        assert found.outcome == "done", found.detail
        proposal = found.detail["proposal"]
        assert runner.engine.config.drive.f_hover_hz == 1.97  # only proposed: presets as they were
        assert proposal["f_down_hz"] < proposal["f_hover_hz"] < proposal["f_up_hz"]
        assert drift_mm(runner, proposal["f_hover_hz"]) <= 0.1
        assert drift_mm(runner, config.drive.f_hover_hz) > 0.1  # the preset, a fluid ago


def test_rates_that_miss_the_hover_say_so_and_leave_the_presets():
    with assemble(RigConfig()) as rig:
        runner = CampaignRunner(Engine(rig))
        missed = runner.run(
            Campaign.model_validate(
                {
                    "steps": [
                        {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30},
                        {"action": "calibrate_hover", "rates_hz": [3.0, 3.5], "measure_s": 1},
                    ]
                }
            )
        )[-1]
        assert missed.outcome == "failed"
        assert "outside the rates measured" in missed.detail["reason"]
        assert [rate for rate, _ in missed.detail["points"]] == [3.0, 3.5]
        assert all(v > 0 for _, v in missed.detail["points"])  # rising at both
        assert runner.engine.config.drive.f_hover_hz == 1.97
