"""A run's report, written: report.json, the PNGs and report.html in one directory (by default
`report/` in the run's own directory)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.report import html, plots
from app.report.analysis import analyse
from app.report.table import load_run

Progress = Callable[[int, int, str], None]


def no_progress(done: int, total: int, label: str) -> None:
    """No progress shown."""


def default_out(source: Path) -> Path:
    return (source if source.is_dir() else source.parent / source.stem) / "report"


def write_run_report(
    source: Path, out: Path | None = None, progress: Progress = no_progress
) -> dict[str, Any]:
    """Analyse the run at `source` (a run's directory or a table) and write its report; the
    report's numbers (report.json's content) are returned. ValueError: not a run."""
    out = out or default_out(source)
    progress(0, 1, "reading")
    table = load_run(source)
    progress(0, 1, "analysing")
    report = analyse(table)
    made = plots.figures(table, report)
    total = len(made) + 2
    out.mkdir(parents=True, exist_ok=True)
    pictures = []
    for k, (name, figure) in enumerate(made.items()):
        progress(k + 1, total, name)
        plots.save(figure(), out / name)
        pictures.append(out / name)
    report["files"] = [p.name for p in pictures] + ["report.json", "report.html"]
    progress(total - 1, total, "report.html")
    title = f"Run {report['run_id'] or table.source.name}"
    missing = report["not_computed"] + [
        f"window {w['index']}: {m}" for w in report["acoustic_windows"] for m in w["not_computed"]
    ]
    _replace(out / "report.html", html.page(title, _sections(report), missing, report, pictures))
    _replace(out / "report.json", json.dumps(report, indent=2, default=str))  # last: it's done
    progress(total, total, "done")
    return report


def _replace(path: Path, text: str) -> None:
    """`path` holds `text` whole or keeps what it held: a report cut short (a full disk, a
    kill) never leaves half a page to be served."""
    temporary = path.with_name(path.name + ".tmp")
    try:
        temporary.write_text(text)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _sections(report: dict[str, Any]) -> list[str]:
    modes = report.get("time_in_mode_s") or {}
    mirror = report.get("mirror") or {}
    error = report.get("position_error_rms_mm") or {}
    summary = [
        ["source", report["source"]],
        ["kind", report["kind"]],
        ["outcome", report.get("outcome")],
        ["frames", report["frames"]],
        ["duration (s)", report["duration_s"]],
        ["tracked (fraction of frames)", report["found_fraction"]],
        ["tracked while steering (fraction)", report.get("found_fraction_steering")],
        *[[f"time in {mode} (s)", seconds] for mode, seconds in modes.items()],
        ["helical path radius (mm)", report.get("helical_path_radius_mm")],
        ["position error RMS, |e| (mm)", error.get("norm")],
        ["views' x disagreement, mean (mm)", mirror.get("mean_x_disagreement_mm")],
        ["views' x disagreement, spread (mm)", mirror.get("spread_x_disagreement_mm")],
        ["mirror", mirror.get("warning") or ("aligned" if mirror else None)],
    ]
    sections = ["<h2>Summary</h2>" + html.table(summary, ["", "value"])]
    windows = report.get("acoustic_windows") or []
    if windows:
        rows = [
            [
                w["index"], w["on_s"], w["duration_s"],
                (w["acoustic"] or {}).get("amplitude_vpp"), w["pressure_kpa"],
                _v(w["before"]), _v(w["during"]), _v(w["after"]),
                _pm(w["delta_v_mm_s"], w["delta_v_ci95_mm_s"], 1e3),
                w["settling_time_s"],
                _pm(w["force_measured_n"], w["force_measured_ci95_n"], 1e9),
                None if w["force_predicted_n"] is None else w["force_predicted_n"] * 1e9,
                w["force_ratio"],
            ]
            for w in windows
        ]  # fmt: skip
        head = [
            "window", "on (s)", "length (s)", "generator (Vpp)", "pressure (kPa)",
            "v before (µm/s)", "v during (µm/s)", "v after (µm/s)", "Δv ± 95 % (µm/s)",
            "settling (s)", "F measured ± 95 % (nN)", "F predicted (nN)", "measured / predicted",
        ]  # fmt: skip
        sections.append("<h2>ACOUSTIC windows</h2>" + html.table(rows, head))
    return sections


def _v(fit: dict[str, Any] | None) -> str | None:
    return None if fit is None else _pm(fit["mean_mm_s"], fit["ci95_mm_s"], 1e3)


def _pm(value: float | None, half_width: float | None, scale: float) -> str | None:
    if value is None:
        return None
    if half_width is None:
        return f"{value * scale:.4g}"
    return f"{value * scale:.4g} ± {half_width * scale:.2g}"
