"""Reports of runs that cannot give every number: one with no ACOUSTIC window, one cut short by
a crash in the middle of one (the server's own recovery marks it interrupted), one with the
swimmer untracked for a while, and a tracked video's table (positions only). Each report says
what it could not compute and why; none crashes or makes a number up."""

import csv
import json
import shutil

import pytest

from app.campaigns.runner import CampaignRunner
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.loop.engine import Engine
from app.records.recorded_campaign import recorded_campaign
from app.records.recovery import mark_interrupted, recorded_extent
from app.report.run_report import write_run_report
from app.rig import assemble
from tests.artifacts import ARTIFACTS
from tests.console import helixlab

HOLD = {"action": "initialize", "target_mm": [8.0, 0.0, 0.0], "timeout_s": 30}
PUSH = {"action": "acoustic", "duration_s": 4, "frequency_hz": 3.5e6, "amplitude_vpp": 0.14}
RIG = {"transducer": {"wave": "travelling"}, "limits": {"transducer_power_max_mw": 200_000}}


def record(root, steps):
    """The run a campaign of `steps` records (`campaign run --record`'s path)."""
    config = RigConfig.model_validate(RIG)
    campaign = Campaign.model_validate({"steps": steps})
    with assemble(config) as rig:
        engine = Engine(rig)
        with recorded_campaign(root, config, engine, campaign) as finish:
            finish(CampaignRunner(engine).run(campaign))
    (run,) = (root / "runs").iterdir()
    return run


@pytest.fixture(scope="module")
def pushed(tmp_path_factory):
    hover = {"action": "hover", "duration_s": 4}
    return record(tmp_path_factory.mktemp("pushed"), [HOLD, hover, PUSH, hover])


def report_of(run, name):
    return write_run_report(run, ARTIFACTS / "reports" / name)


def test_a_run_without_acoustic_says_so(tmp_path):
    run = record(tmp_path, [HOLD, {"action": "hover", "duration_s": 3}])
    report = report_of(run, "no-acoustic")
    assert report["acoustic_windows"] == []
    assert "Δv and force: the run has no ACOUSTIC window" in report["not_computed"]
    assert report["found_fraction"] == 1.0
    assert set(report["time_in_mode_s"]) == {"START"}  # a run opens when the target is reached


def test_a_run_cut_short_in_acoustic_reports_what_it_holds(pushed, tmp_path):
    run = shutil.copytree(pushed, tmp_path / pushed.name)
    lines = (run / "telemetry.csv").read_text().splitlines(keepends=True)
    modes = [row["mode"] for row in csv.DictReader(lines)]
    cut = modes.index("ACOUSTIC") + 75  # 2.5 s into the window, mid-line: a kill -9
    (run / "telemetry.csv").write_text("".join(lines[: cut + 1]) + lines[cut + 1][:17])
    frames, _, ended_at = recorded_extent(run)
    mark_interrupted(run, frames, ended_at)  # as the server's recovery does
    report = report_of(run, "interrupted")
    assert report["outcome"] == "interrupted"
    assert report["frames"] == frames == cut
    (window,) = report["acoustic_windows"]
    assert not window["ended"]
    assert window["after"] is None
    assert "velocity after: the run ended in ACOUSTIC" in window["not_computed"]
    assert window["delta_v_mm_s"] > 0  # what it had, it used: 2.5 s of the push
    assert any("interrupted" in note for note in report["not_computed"])


def test_tracking_gaps_leave_out_what_they_hide(pushed, tmp_path):
    run = shutil.copytree(pushed, tmp_path / pushed.name)
    path = run / "telemetry.csv"
    rows = list(csv.DictReader(path.open()))
    on = [r["mode"] for r in rows].index("ACOUSTIC")
    for row in rows[on - 120 : on]:  # the 4 s before ACOUSTIC: nobody seen
        row.update(found="0", x_mm="", y_mm="", z_mm="")
    with path.open("w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    report = report_of(run, "gaps")
    (window,) = report["acoustic_windows"]
    assert window["before"] is None
    assert window["delta_v_mm_s"] is None
    assert window["force_measured_n"] is None
    assert window["during"] is not None  # the push itself was seen
    assert any(n.startswith("velocity before: only 0 of") for n in window["not_computed"])
    assert "Δv: needs the velocity before and during" in window["not_computed"]
    assert report["found_fraction"] < 1.0


def test_a_tracked_videos_table_gives_its_positional_part(pushed, tmp_path):
    telemetry = list(csv.DictReader((pushed / "telemetry.csv").open()))
    track = tmp_path / "track.csv"
    with track.open("w", newline="") as out:  # the columns `helixlab track` writes
        out.write("# conventions: {}\n")
        writer = csv.writer(out)
        names = ["frame", "time_s", "x_mm", "y_mm", "z_mm", "found", "x_disagreement_mm"]
        writer.writerow(names)
        writer.writerows([row[n] for n in names] for row in telemetry)
    done = helixlab("report", str(track), "--out", str(ARTIFACTS / "reports" / "track"))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["acoustic_windows"] == []
    assert any("a track has positions only" in n for n in summary["not_computed"])
    made = json.loads((ARTIFACTS / "reports" / "track" / "report.json").read_text())
    assert made["kind"] == "track"
    assert made["mirror"]["frames_with_both_views"] == len(telemetry)
    assert {"positions.png", "trajectory.png", "velocity.png"} <= set(made["files"])
    assert "field.png" not in made["files"]


def test_the_command_reports_a_campaign_recorded_by_campaign_run(tmp_path):
    steps = "\n".join(
        ["[[steps]]", 'action = "initialize"', "target_mm = [8.0, 0.0, 0.0]",
         "[[steps]]", 'action = "hover"', "duration_s = 3",
         "[[steps]]", 'action = "acoustic"', "duration_s = 3", "frequency_hz = 3.5e6",
         "amplitude_vpp = 0.1", "burst = { cycles = 5, rate_hz = 5000 }",
         "[[steps]]", 'action = "hover"', "duration_s = 3"]
    )  # fmt: skip
    (tmp_path / "push.toml").write_text(steps + "\n")
    data = tmp_path / "data"
    ran = helixlab("campaign", "run", str(tmp_path / "push.toml"), "--sim", "--virtual-time",
                   "--record", str(data))  # fmt: skip
    assert ran.returncode == 0, ran.stderr
    done = helixlab("report", "--campaign", str(data), "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert len(summary["runs"]) == 1
    assert summary["fit"] is None  # one window, one amplitude: no law from that
    assert any("power law" in n for n in summary["not_computed"])
    points = json.loads((tmp_path / "out" / "report.json").read_text())["points"]
    assert [p["value"] for p in points] == [0.1]
    refused = helixlab("report", "--campaign", str(tmp_path / "nothing"))
    assert refused.returncode == 2
    assert "no catalog" in refused.stderr
