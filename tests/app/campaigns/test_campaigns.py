"""Campaigns: the format's validation and expansion, and runs on the simulated rig."""

import json

import pytest

from app.campaigns.runner import CampaignRunner
from app.campaigns.spec import Campaign, load_campaign
from app.config import RigConfig
from app.loop.engine import Engine
from app.loop.modes import Mode
from app.rig import assemble
from tests.console import helixlab

HOVER_THEN_PUSH = [
    {"action": "initialize", "target_mm": [9.0, 0.1, 0.0], "timeout_s": 20},
    {"action": "hover", "duration_s": 0.5},
    {"action": "acoustic", "duration_s": 0.5, "frequency_hz": 3.5e6, "amplitude_vpp": 0.1,
     "burst": {"cycles": 5, "rate_hz": 5000}},
]  # fmt: skip


def test_sweeps_and_repeats_expand_in_order():
    campaign = Campaign.model_validate(
        {"steps": HOVER_THEN_PUSH, "repeats": 2,
         "sweep": {"parameter": "amplitude_vpp", "values": [0.05, 0.08]}}
    )  # fmt: skip
    planned = campaign.expanded()
    assert len(planned) == 2 * 2 * 3
    pushes = [p for p in planned if p.step.action == "acoustic"]
    assert [(p.step.amplitude_vpp, p.repeat) for p in pushes] == [
        (0.05, 0), (0.05, 1), (0.08, 0), (0.08, 1)
    ]  # fmt: skip
    assert planned[0].step == Campaign.model_validate({"steps": HOVER_THEN_PUSH}).steps[0]


@pytest.mark.parametrize(
    ("campaign", "message"),
    [
        ({"steps": [{"action": "jump"}]}, "does not match any of the expected tags"),
        ({"steps": [{"action": "hover", "duration_s": -1}]}, "greater than or equal to 0"),
        ({"steps": [{"action": "hover", "duration_s": 1, "speed": 2}]}, "Extra inputs"),
        ({"steps": HOVER_THEN_PUSH, "sweep": {"parameter": "gain", "values": [1]}},
         "not a field of any step"),
        ({"steps": HOVER_THEN_PUSH, "sweep": {"parameter": "amplitude_vpp", "values": [-1]}},
         "greater than 0"),
        ({"steps": []}, "at least 1 item"),
    ],
)  # fmt: skip
def test_a_bad_campaign_is_refused_naming_the_problem(tmp_path, campaign, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(campaign))
    with pytest.raises(ValueError, match=message):
        load_campaign(path)


def test_toml_and_json_are_the_same_campaign(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps({"name": "n", "steps": HOVER_THEN_PUSH[:2]}))
    (tmp_path / "c.toml").write_text(
        'name = "n"\n[[steps]]\naction = "initialize"\ntarget_mm = [9.0, 0.1, 0.0]\n'
        'timeout_s = 20\n[[steps]]\naction = "hover"\nduration_s = 0.5\n'
    )
    assert load_campaign(tmp_path / "c.json") == load_campaign(tmp_path / "c.toml")


def run_steps(steps):
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        results = CampaignRunner(engine).run(Campaign.model_validate({"steps": steps}))
        return results, engine


def test_a_campaign_runs_and_each_step_is_judged():
    results, engine = run_steps([*HOVER_THEN_PUSH, {"action": "stop"}])
    assert [r.outcome for r in results] == ["reached", "done", "done", "done"]
    initialize, hover, push, _ = results
    assert initialize.final_error_mm <= 0.1 * 3**0.5
    assert hover.frames == push.frames == 15
    assert hover.duration_s == pytest.approx(0.5)
    assert abs(hover.mean_axial_velocity_mm_s) < 0.2
    assert engine.mode == Mode.IDLE
    assert not engine.rig.simulated_generator.output.output_on


def test_a_refused_step_skips_the_rest_and_the_rig_stops():
    too_loud = {**HOVER_THEN_PUSH[2], "amplitude_vpp": 0.3}  # 169 Vpp: 510 mW > 125 mW
    results, engine = run_steps([HOVER_THEN_PUSH[1], too_loud, HOVER_THEN_PUSH[1]])
    assert [r.outcome for r in results] == ["done", "refused", "skipped"]
    assert "transducer mean power" in results[1].detail["reason"]
    assert engine.mode == Mode.IDLE


def test_an_unreachable_target_times_out():
    results, _ = run_steps([{"action": "initialize", "target_mm": [17.5, 0, 0], "timeout_s": 1}])
    assert results[0].outcome == "timeout"


def test_cli_runs_in_virtual_time_deterministically(tmp_path):
    path = tmp_path / "short.json"
    path.write_text(json.dumps({"steps": HOVER_THEN_PUSH[:2]}))
    args = ["campaign", "run", str(path), "--sim", "--virtual-time", "--seed", "5", "--json"]
    first, second = helixlab(*args), helixlab(*args)
    assert first.returncode == 0, first.stderr
    assert first.stdout == second.stdout
    report = json.loads(first.stdout)
    assert report["seed"] == 5
    assert [s["outcome"] for s in report["steps"]] == ["reached", "done"]


def test_cli_needs_sim(tmp_path):
    path = tmp_path / "short.json"
    path.write_text(json.dumps({"steps": HOVER_THEN_PUSH[:1]}))
    result = helixlab("campaign", "run", str(path))
    assert result.returncode == 2
    assert "--sim" in result.stderr


def test_a_follow_step_steers_along_its_path_and_its_speed_can_be_swept():
    path = [{"position_mm": [8.0, 0.0, 0.0]}, {"position_mm": [9.0, 0.0, 0.2]}]
    campaign = Campaign.model_validate(
        {
            "steps": [{"action": "follow", "waypoints": path, "timeout_s": 30}, {"action": "stop"}],
            "sweep": {"parameter": "speed_mm_s", "values": [0.25, 0.5]},
        }
    )
    assert campaign.targets_mm() == [(8.0, 0.0, 0.0), (9.0, 0.0, 0.2)]  # checked when queued
    with assemble(RigConfig()) as rig:
        results = CampaignRunner(Engine(rig)).run(campaign)
    slow, _, fast, _ = results
    assert (slow.outcome, fast.outcome) == ("reached", "reached")
    assert slow.final_error_mm <= 0.1 * 3**0.5
    leg_mm = (1.0**2 + 0.2**2) ** 0.5
    assert slow.duration_s > leg_mm / 0.25  # the reference took its time along the leg
    assert fast.duration_s > leg_mm / 0.5  # (and back to the first waypoint before it)
    waypoint = {"position_mm": [8, 0, 0], "dwell_s": -1}
    bad = {"steps": [{"action": "follow", "waypoints": [waypoint]}]}
    with pytest.raises(ValueError, match="dwell_s"):
        Campaign.model_validate(bad)
