"""`helixlab report RUN [--out DIR]`: a run's report, from its directory (recorded by the
server or by `campaign run --record`), its telemetry.csv, or a CSV from `helixlab track`:
report.json (every number, and what could not be computed and why), PNG plots and one
self-contained report.html, in DIR (default: `report/` beside the table). For each ACOUSTIC
window: the axial velocity before, during and after with 95 % intervals from the run's own
scatter, Δv, the settling time, and the axial force Δv implies, beside the twin's prediction.

`helixlab report --campaign ID_OR_DIR`: every run of a campaign (an id in the data root, or a
data directory from `campaign run --record`, its newest campaign), and across its ACOUSTIC
windows Δv and force against the swept value, with a power law fitted (a radiation force goes
as V²) and its residuals. Prints a JSON summary; progress on a terminal.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.output import ProgressBar, print_json
from app.cli.serve import data_root
from app.report.campaign_report import find_campaign, write_campaign_report
from app.report.run_report import default_out, write_run_report


def register(commands: Any) -> None:
    p = commands.add_parser(
        "report",
        help="a run's or a campaign's report: numbers, plots, force estimate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run", type=Path, nargs="?", help="a run's directory or a table (CSV)")
    p.add_argument("--campaign", metavar="ID_OR_DIR", help="a campaign instead of one run")
    p.add_argument("--data-dir", type=Path, help="where campaign ids are looked up (as serve)")
    p.add_argument("--out", type=Path, help="the report's directory")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if (args.run is None) == (args.campaign is None):
        raise ValueError("give a run, or --campaign ID_OR_DIR (one of them)")
    bar = ProgressBar(0, "report")

    def progress(done: int, total: int, label: str) -> None:
        bar.total = total
        bar.update(done, label)

    try:
        if args.campaign is not None:
            record, runs = find_campaign(args.campaign, data_root(args.data_dir))
            out = args.out or Path(f"report-{record['id']}")
            report = write_campaign_report(record, runs, out, progress)
            summary = {key: report[key] for key in ("campaign_id", "swept", "runs", "fit")}
        else:
            out = args.out or default_out(args.run)
            report = write_run_report(args.run, out, progress)
            summary = {
                "run_id": report["run_id"],
                "acoustic_windows": [_window(w) for w in report["acoustic_windows"]],
            }
    finally:
        bar.close()
    print_json(
        {"out": str(out), **summary, "html": str(out / "report.html"),
         "not_computed": report["not_computed"]}
    )  # fmt: skip
    return 0


def _window(window: dict[str, Any]) -> dict[str, Any]:
    keys = ("on_s", "delta_v_mm_s", "delta_v_ci95_mm_s", "force_measured_n", "force_predicted_n")
    return {key: window[key] for key in keys}
