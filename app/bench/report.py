"""How long a report of a 10-minute run takes (goal ≤ 10 s): a run's directory as the recorder
writes it, 30 fps for 10 minutes, hovering with ten ACOUSTIC windows of 10 s, made up of the
shapes a real run has (the helix's wobble, vision noise, a push in each window), then
`write_run_report` on it as `helixlab report` calls it."""

from __future__ import annotations

import csv
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from app.config import RigConfig
from app.records.recording import TELEMETRY_COLUMNS, run_header
from app.report.run_report import write_run_report

FPS = 30.0


def _write_run(directory: Path, minutes: float) -> None:
    rng = np.random.default_rng(0)
    frames = round(minutes * 60 * FPS)
    t = np.arange(frames) / FPS
    acoustic = (t % 60 >= 40) & (t % 60 < 50)
    velocity_mm_s = np.where(acoustic, 0.05, 0.0)
    x = 9.0 + np.cumsum(velocity_mm_s) / FPS + 0.004 * np.sin(2 * np.pi * 2 * t)
    x += rng.normal(0, 0.003, frames)
    y = 0.012 * np.sin(2 * np.pi * 2 * t) + rng.normal(0, 0.002, frames)
    z = 0.012 * np.cos(2 * np.pi * 2 * t) + rng.normal(0, 0.002, frames)
    with (directory / "telemetry.csv").open("w", newline="") as out:
        table = csv.DictWriter(out, TELEMETRY_COLUMNS)
        table.writeheader()
        for k in range(frames):
            table.writerow(
                dict.fromkeys(TELEMETRY_COLUMNS, "")
                | {"frame": k, "time_s": f"{t[k]:.6g}", "found": 1,
                   "mode": "ACOUSTIC" if acoustic[k] else "START",
                   "x_mm": f"{x[k]:.6g}", "y_mm": f"{y[k]:.6g}", "z_mm": f"{z[k]:.6g}",
                   "target_x_mm": 9, "target_y_mm": 0, "target_z_mm": 0,
                   "error_x_mm": f"{x[k] - 9:.6g}", "error_y_mm": f"{y[k]:.6g}",
                   "error_z_mm": f"{z[k]:.6g}", "field_mt": 5, "frequency_hz": -1.97,
                   "x_disagreement_mm": f"{rng.normal(0, 0.01):.6g}"}
            )  # fmt: skip
    header = {"id": "bench", "fps": FPS, "outcome": "completed", **run_header(RigConfig())}
    (directory / "run.json").write_text(json.dumps(header))
    (directory / "events.jsonl").write_text("")


def report_benchmarks(minutes: float = 10.0) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="helixlab-bench-report-") as scratch:
        run = Path(scratch) / "run"
        run.mkdir()
        _write_run(run, minutes)
        started = time.perf_counter()
        write_run_report(run)
        elapsed_s = time.perf_counter() - started
    return {f"report_s_{minutes:g}_min_run": elapsed_s}
