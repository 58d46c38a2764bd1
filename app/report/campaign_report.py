"""A campaign's report: across its runs, each ACOUSTIC window's Δv and force against the value
the campaign swept, with a power law fitted to the force (a radiation force goes as p², so as
V² in the drive amplitude) and its residuals.

The k-th ACOUSTIC window of the campaign's runs (in time order) is the k-th `acoustic` step that
ran to its end; its swept value is that step's. Each run also gets its own report.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from app.records.catalog import Catalog
from app.report import html, plots
from app.report.run_report import Progress, no_progress, write_run_report

Z95 = 1.96  # a window's 95 % half-width over its standard error


def find_campaign(source: str, data_root: Path) -> tuple[dict[str, Any], list[Path]]:
    """The campaign (by id in `data_root`'s catalog, or the newest in the data root `source`)
    and its runs' directories, oldest first. ValueError when there is none."""
    path = Path(source)
    root = path if (path / "catalog.sqlite").is_file() else data_root
    if not (root / "catalog.sqlite").is_file():
        raise ValueError(f"no catalog in {root}: give a data directory or a campaign id")
    catalog = Catalog(root / "catalog.sqlite")  # not immutable: a live server's WAL is read
    if root == path:
        found = catalog.campaigns()
        if not found:
            raise ValueError(f"{root} holds no campaign")
        record: dict[str, Any] | None = max(found, key=lambda c: c["submitted_at"])
    else:
        record = catalog.campaign(source)
    if record is None:
        raise ValueError(f"no campaign {source} in {root}")
    runs = []
    for run_id in catalog.campaign_runs(record["id"]):
        row = catalog.run(run_id)
        recorded = Path(row["directory"]) if row is not None else root / "runs" / run_id
        runs.append(recorded if recorded.is_dir() else root / "runs" / run_id)  # moved with it
    return record, runs


def write_campaign_report(
    record: dict[str, Any], runs: list[Path], out: Path, progress: Progress = no_progress
) -> dict[str, Any]:
    """Each run's report in `out/RUN_ID/`, and the sweep's in `out`: report.json (returned),
    force.png, delta_v.png and report.html."""
    out.mkdir(parents=True, exist_ok=True)
    missing: list[str] = []
    windows: list[dict[str, Any]] = []
    for k, run in enumerate(runs):
        progress(k, len(runs) + 1, f"run {run.name}")
        try:
            windows += write_run_report(run, out / run.name)["acoustic_windows"]
        except ValueError as error:
            missing.append(f"run {run.name}: {error}")
    sweep = (record["spec"].get("sweep") or {}).get("parameter")
    steps = [r for r in record["results"] if r["action"] == "acoustic" and r["outcome"] == "done"]
    if len(steps) != len(windows):
        missing.append(
            f"{len(windows)} ACOUSTIC windows in the runs but {len(steps)} acoustic steps done: "
            "the first of each are paired"
        )
    points = [_point(w, s, sweep) for w, s in zip(windows, steps, strict=False)]
    report: dict[str, Any] = {
        "campaign_id": record["id"],
        "name": record["name"],
        "status": record["status"],
        "swept": sweep or "amplitude_vpp",
        "runs": [r.name for r in runs],
        "points": points,
        "fit": _power_law(points, missing),
        "not_computed": missing,
    }
    progress(len(runs), len(runs) + 1, "plots")
    pictures = []
    if points:
        for name, figure in (
            ("force.png", _force_figure(report)),
            ("delta_v.png", _dv_figure(report)),
        ):
            plots.save(figure, out / name)
            pictures.append(out / name)
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str))
    rows = [[p["value"], p["delta_v_mm_s"], p["force_measured_n"], p["force_predicted_n"],
             p["residual"]] for p in points]  # fmt: skip
    head = [report["swept"], "Δv (mm/s)", "F measured (N)", "F predicted (N)", "fit residual"]
    fit = report["fit"] or {}
    sections = [
        "<h2>Sweep</h2>" + html.table(rows, head),
        "<h2>Fit</h2>" + html.table([[k, v] for k, v in fit.items()], ["", "value"]),
    ]
    title = f"Campaign {record['name']} ({record['id']})"
    (out / "report.html").write_text(html.page(title, sections, missing, report, pictures))
    progress(len(runs) + 1, len(runs) + 1, "done")
    return report


def _point(window: dict[str, Any], step: dict[str, Any], sweep: str | None) -> dict[str, Any]:
    acoustic = window["acoustic"] or {}
    value = step["sweep_value"] if sweep else acoustic.get("amplitude_vpp")
    return {
        "value": value,
        "on_s": window["on_s"],
        "delta_v_mm_s": window["delta_v_mm_s"],
        "delta_v_ci95_mm_s": window["delta_v_ci95_mm_s"],
        "force_measured_n": window["force_measured_n"],
        "force_measured_ci95_n": window["force_measured_ci95_n"],
        "force_predicted_n": window["force_predicted_n"],
        "residual": None,
    }


def _power_law(points: list[dict[str, Any]], missing: list[str]) -> dict[str, Any] | None:
    """F = a · value^n by weighted least squares on the logarithms (weights from each force's
    interval); the exponent with its 95 % interval, and each point's relative residual."""
    usable = [p for p in points if p["force_measured_n"] and isinstance(p["value"], int | float)]
    if len(usable) < 3 or len({p["value"] for p in usable}) < 2:
        missing.append("power law: needs forces at three windows and two swept values or more")
        return None
    if any(p["force_measured_n"] <= 0 or p["value"] <= 0 for p in usable):
        missing.append("power law: a force or a swept value is not positive")
        return None
    x = np.log([p["value"] for p in usable])
    y = np.log([p["force_measured_n"] for p in usable])
    sigma = np.array(
        [max(p["force_measured_ci95_n"] or 0.0, 1e-3 * p["force_measured_n"]) / Z95
         / p["force_measured_n"] for p in usable]
    )  # fmt: skip
    design = np.column_stack([x, np.ones_like(x)])
    weights = 1.0 / sigma
    solution, *_ = np.linalg.lstsq(design * weights[:, None], y * weights, rcond=None)
    exponent, log_a = solution
    residuals = y - design @ solution
    dof = len(usable) - 2
    scale = float(np.sum((residuals / sigma) ** 2) / dof) if dof > 0 else 1.0
    covariance = np.linalg.inv((design * weights[:, None] ** 2).T @ design) * max(scale, 1.0)
    for p, r in zip(usable, residuals, strict=True):
        p["residual"] = float(math.expm1(r))  # measured / fitted − 1
    return {
        "law": "force_n = a · value^exponent",
        "exponent": float(exponent),
        "exponent_ci95": float(Z95 * math.sqrt(covariance[0, 0])),
        "a": float(math.exp(log_a)),
        "points": len(usable),
        "reduced_chi2": scale,
    }


def _force_figure(report: dict[str, Any]) -> Figure:
    figure, (ax, res) = plt.subplots(2, 1, sharex=True, figsize=(7, 6), height_ratios=(3, 1))
    points = [p for p in report["points"] if p["force_measured_n"] is not None]
    values = np.array([p["value"] for p in points], float)
    forces = np.array([p["force_measured_n"] for p in points]) * 1e9
    errors = np.array([p["force_measured_ci95_n"] or 0.0 for p in points]) * 1e9
    ax.errorbar(values, forces, yerr=errors, fmt="o", color="#1f2937", label="measured (95 %)")
    predicted = [
        (p["value"], p["force_predicted_n"]) for p in report["points"] if p["force_predicted_n"]
    ]
    if predicted:
        v, f = np.array(predicted, float).T
        ax.plot(v, f * 1e9, "s", mfc="none", color="#2563eb", label="twin's prediction")
    fit = report["fit"]
    if fit is not None:
        grid = np.linspace(values.min(), values.max(), 50)
        label = f"fit: exponent {fit['exponent']:.3f} ± {fit['exponent_ci95']:.2g}"
        ax.plot(grid, fit["a"] * grid ** fit["exponent"] * 1e9, color="#ea580c", label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        res.plot(values, [100 * (p["residual"] or 0.0) for p in points], "o", color="#1f2937")
        res.axhline(0, color="#9ca3af", lw=1)
    res.set_ylabel("residual (%)")
    res.set_xlabel(report["swept"])
    ax.set_ylabel("axial force (nN)")
    ax.legend(fontsize=8)
    ax.set_title("Acoustic force against the swept value")
    return figure


def _dv_figure(report: dict[str, Any]) -> Figure:
    figure, ax = plt.subplots(figsize=(7, 4))
    points = [p for p in report["points"] if p["delta_v_mm_s"] is not None]
    ax.errorbar([p["value"] for p in points], [p["delta_v_mm_s"] * 1e3 for p in points],
                yerr=[(p["delta_v_ci95_mm_s"] or 0.0) * 1e3 for p in points], fmt="o",
                color="#1f2937")  # fmt: skip
    ax.set_xlabel(report["swept"])
    ax.set_ylabel("Δv (µm/s)")
    ax.set_title("Change of axial velocity with ACOUSTIC on (95 %)")
    return figure
