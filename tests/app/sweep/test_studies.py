"""The two studies shipped under presets/campaigns/, run as a researcher runs them
(`helixlab sweep`, 2 local workers), against what the thesis reports and what Stokes flow
says. Their tables and plots are left under .artifacts/sweeps/."""

import json
import shutil
from pathlib import Path

import numpy as np

from app.cli import main
from app.sweep.store import read_table
from tests.artifacts import ARTIFACTS

CAMPAIGNS = Path(__file__).resolve().parents[3] / "presets" / "campaigns"


def sweep(name, tmp_path, capsys):
    out = ARTIFACTS / "sweeps" / name
    shutil.rmtree(out, ignore_errors=True)
    code = main(["sweep", str(CAMPAIGNS / f"{name}.toml"), "--out", str(out)])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, summary["errors"]
    assert summary["failed"] == 0
    assert all(Path(p).is_file() for p in summary["plots"])
    return read_table(out / "sweep.parquet")


def mean_by(rows, x, y, step):
    values = {}
    for row in rows:
        if row["step"] == step:
            values.setdefault(row[x], []).append(row[y])
    xs = sorted(values)
    return np.array(xs), np.array([np.mean(values[v]) for v in xs])


def test_the_path_radius_falls_as_the_steering_gain_rises(tmp_path, capsys):
    """The thesis' gain study (Chapter 3): with a higher K_p the swimmer, carried round by the
    swirl, keeps closer to the axis on its way up."""
    rows = sweep("gain-study", tmp_path, capsys)
    assert {r["outcome"] for r in rows} == {"reached"}
    gains, radius_mm = mean_by(rows, "control.kp_per_mm", "mean_lateral_error_mm", 0)
    assert list(gains) == [0.25, 0.5, 1.0, 2.0]
    assert np.all(np.diff(radius_mm) < 0), radius_mm
    assert radius_mm[0] > 2 * radius_mm[-1]  # not a flat line: K_p matters


def test_the_hover_drift_goes_as_one_over_the_viscosity(tmp_path, capsys):
    """At a fixed rotation rate the propulsion per turn does not depend on the viscosity and
    the sinking speed goes as its inverse: drift = a + b/μ, b < 0 (Stokes flow)."""
    rows = sweep("hover-viscosity", tmp_path, capsys)
    viscosity, drift_mm_s = mean_by(rows, "fluid.viscosity_pa_s", "mean_axial_velocity_mm_s", 1)
    assert list(viscosity) == [0.9, 0.95, 1.0, 1.05, 1.1]
    assert drift_mm_s[0] < 0 < drift_mm_s[-1]  # thinner: it sinks; thicker: it rises
    design = np.column_stack([np.ones_like(viscosity), 1.0 / viscosity])
    (a, b), *_ = np.linalg.lstsq(design, drift_mm_s, rcond=None)
    assert b < 0
    residual = drift_mm_s - design @ [a, b]
    assert np.abs(residual).max() < 0.03 * np.ptp(drift_mm_s)
    assert abs(drift_mm_s[2]) < 0.01  # the preset hovers the fluid it was found for
