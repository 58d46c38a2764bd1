"""The report against the twin's own truth: a virtual-time campaign with ACOUSTIC windows at
three drive amplitudes (a travelling wave, continuous, so that the push is plain), recorded as
`campaign run --record` records it. The reported Δv must hold the twin's own (its centre of
mass, in the table) within the reported interval; the force measured from Δv the force the
twin applied (evaluated at its every state) within 5 %; the sweep's fit the V² law."""

import json

import numpy as np
import pytest

from app.campaigns.runner import CampaignRunner
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.loop.engine import Engine
from app.loop.telemetry import Snapshot
from app.records.recorded_campaign import recorded_campaign
from app.report.campaign_report import find_campaign, write_campaign_report
from app.report.table import load_run
from app.rig import assemble
from tests.artifacts import ARTIFACTS

AMPLITUDES_VPP = [0.1, 0.14, 0.2]
SWEEP = {
    "name": "force sweep",
    "sweep": {"parameter": "amplitude_vpp", "values": AMPLITUDES_VPP},
    "steps": [
        {"action": "initialize", "target_mm": [8.0, 0.0, 0.0], "timeout_s": 30},
        {"action": "hover", "duration_s": 4},
        {"action": "acoustic", "duration_s": 4, "frequency_hz": 3.5e6, "amplitude_vpp": 0.1},
        {"action": "hover", "duration_s": 4},
    ],
}
RIG = {  # a plain push: a travelling wave, continuous, the power limit a test rig's
    "transducer": {"wave": "travelling"},
    "limits": {"transducer_power_max_mw": 200_000},
}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The campaign recorded in a data root, with the twin's applied force at every frame."""
    root = tmp_path_factory.mktemp("data")
    config = RigConfig.model_validate(RIG)
    campaign = Campaign.model_validate(SWEEP)
    applied: dict[int, float] = {}
    with assemble(config) as rig:
        engine = Engine(rig)
        twin = rig.twin

        def push(message) -> None:
            if isinstance(message, Snapshot) and twin.acoustic is not None:
                state = twin.state
                force, _ = twin.acoustic_load(twin.acoustic).force_torque(
                    state.position_m, state.rotation
                )
                applied[message.frame] = float(force[0])

        engine.subscribe(push)
        with recorded_campaign(root, config, engine, campaign) as finish:
            results = CampaignRunner(engine).run(campaign)
            finish(results)
    assert all(r.outcome in ("reached", "done") for r in results)
    return root, applied


def mean_truth_velocity_mm_s(table, start_s: float, end_s: float) -> float:
    """The centre of mass's velocity over [start, end]: the least-squares line through its
    every frame (it does not wobble, as the silhouette's centroid does)."""
    inside = (table.time_s >= start_s - 1e-9) & (table.time_s <= end_s + 1e-9)
    return float(np.polyfit(table.time_s[inside], table.truth_com_mm[inside, 0], 1)[0])


def test_delta_v_force_and_the_v2_law_against_the_twins_truth(recorded):
    root, applied = recorded
    record, runs = find_campaign(str(root), root)
    out = ARTIFACTS / "reports" / "acoustic-sweep"
    report = write_campaign_report(record, runs, out)
    assert report["not_computed"] == []
    (run,) = runs
    table = load_run(run)
    run_report = json.loads((out / run.name / "report.json").read_text())
    windows = run_report["acoustic_windows"]
    assert len(windows) == 3
    for window in windows:
        assert window["not_computed"] == []
        truth = {
            phase: mean_truth_velocity_mm_s(table, window[phase]["from_s"], window[phase]["to_s"])
            for phase in ("before", "during")
        }
        # within its interval widened to ~99.9 % (×1.7): three 95 % intervals all hold the
        # truth only 86 % of the time, whichever noise the camera draws
        assert window["delta_v_mm_s"] == pytest.approx(
            truth["during"] - truth["before"], abs=1.7 * window["delta_v_ci95_mm_s"]
        )
        during = (table.time_s >= window["during"]["from_s"]) & (
            table.time_s <= window["during"]["to_s"]
        )
        pushed = np.mean([applied[f] for f in table.frame[during]])
        assert window["force_measured_n"] == pytest.approx(pushed, rel=0.05)
        assert window["force_ratio"] == pytest.approx(1.0, abs=0.1)  # the twin's prediction
    fit = report["fit"]
    assert fit["exponent"] == pytest.approx(2.0, abs=0.1)
    assert [p["value"] for p in report["points"]] == AMPLITUDES_VPP
    for name in ("force.png", "delta_v.png", "report.html", f"{run.name}/velocity.png"):
        assert (out / name).stat().st_size > 10_000
