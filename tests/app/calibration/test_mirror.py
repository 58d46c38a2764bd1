"""The mirror's alignment: the running statistics against numpy's, the twin seen through a
mirrored region registered 3 px off (the x it reads is then 3 px low, a known offset), and
`helixlab calibrate mirror` on a recorded table."""

import csv
import json

import numpy as np
import pytest

from app.calibration.mirror import WARN_MEAN_MM, MirrorCheck
from app.config import RigConfig
from app.loop.commands import Start
from app.loop.engine import Engine
from app.records.recording import TELEMETRY_COLUMNS
from app.rig import assemble
from tests.console import helixlab


def test_the_running_mean_and_spread_are_those_of_the_frames_with_both_views():
    rng = np.random.default_rng(5)
    values = rng.normal(0.02, 0.01, 500)
    check = MirrorCheck()
    for k, value in enumerate(values):
        check.add(None if k % 7 == 0 else float(value))  # a view that saw nothing: not counted
    kept = [v for k, v in enumerate(values) if k % 7]
    report = check.report()
    assert report["frames_with_both_views"] == len(kept)
    assert report["mean_x_disagreement_mm"] == pytest.approx(np.mean(kept), abs=1e-12)
    assert report["spread_x_disagreement_mm"] == pytest.approx(np.std(kept, ddof=1), rel=1e-9)
    assert report["warning"] is None
    assert MirrorCheck().report()["mean_x_disagreement_mm"] is None


@pytest.mark.parametrize("offset_px", [0, 3])
def test_a_mirrored_view_registered_off_is_reported_and_an_aligned_one_is_not(offset_px):
    truth = RigConfig()
    x, y, w, h = truth.camera.roi_xz
    camera = truth.camera.model_copy(update={"roi_xz": (x + offset_px, y, w - offset_px, h)})
    with assemble(truth) as rig:
        rig.config = truth.model_copy(update={"camera": camera})  # what the vision believes
        engine = Engine(rig)
        engine.submit(Start())
        check = MirrorCheck()
        for _ in range(60):
            check.add(engine.step().estimate.x_disagreement_mm)
    report = check.report()
    assert report["frames_with_both_views"] >= 55
    expected_mm = offset_px * truth.camera.mm_per_px
    assert report["mean_x_disagreement_mm"] == pytest.approx(expected_mm, abs=0.01)
    assert (report["warning"] is not None) == (expected_mm > WARN_MEAN_MM)


def test_the_command_reads_a_run_and_says_what_it_cannot(tmp_path):
    rng = np.random.default_rng(1)
    with (tmp_path / "telemetry.csv").open("w", newline="") as out:
        table = csv.writer(out)
        table.writerow(TELEMETRY_COLUMNS)
        for frame in range(300):
            row = dict.fromkeys(TELEMETRY_COLUMNS, "")
            row.update(frame=frame, x_disagreement_mm=f"{rng.normal(0.08, 0.004):.6f}")
            table.writerow(row.values())
    done = helixlab("calibrate", "mirror", str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["mean_x_disagreement_mm"] == pytest.approx(0.08, abs=0.002)
    assert report["spread_x_disagreement_mm"] == pytest.approx(0.004, rel=0.2)
    assert "re-register roi_xz" in done.stderr
    older = tmp_path / "older.csv"
    older.write_text("frame,time_s,x_mm\n0,0.0,1.0\n")
    refused = helixlab("calibrate", "mirror", str(older))
    assert refused.returncode == 2
    assert "no x_disagreement_mm column" in refused.stderr
    missing = helixlab("calibrate", "mirror", str(tmp_path / "none.csv"))
    assert missing.returncode == 2
    assert "cannot read" in missing.stderr
