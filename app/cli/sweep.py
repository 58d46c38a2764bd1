"""`helixlab sweep FILE`: run a campaign at every point of a design of rig parameters (a grid
or a seeded random design), each point a virtual-time campaign on the simulated rig in a Dask
task, on a LocalCluster of this machine (`--workers`) or an existing cluster (`--scheduler
tcp://HOST:PORT`). Results go to OUT (default: FILE's name beside it, `.sweep`):
sweep.parquet and sweep.csv (one row per point and campaign step), points/ (each finished
point; a sweep run again skips them), the file's plots, and with `report = true` each point's
campaign report in reports/. Prints a summary as JSON.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.output import ProgressBar, note, print_json
from app.presets import resolved
from app.sweep.design import load_sweep, points
from app.sweep.plots import plot
from app.sweep.store import SweepStore, read_table


def register(commands: Any) -> None:
    p = commands.add_parser(
        "sweep",
        help="run a campaign over a design of rig parameters on Dask",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", type=Path, help="the sweep, .toml or .json, or a preset's name")
    p.add_argument("--out", type=Path, help="the results' directory (default: FILE.sweep)")
    p.add_argument("--workers", type=int, default=2, help="local workers, one core each (2)")
    p.add_argument("--scheduler", help="an existing Dask cluster's scheduler, tls://HOST:PORT")
    for name, (_, what) in TLS_FILES.items():
        p.add_argument(f"--{name}", type=Path, help=f"{what} (default: Dask's configuration)")
    p.add_argument(
        "--dashboard",
        metavar="ADDRESS",
        help="serve the local cluster's dashboard there, e.g. 127.0.0.1:8787 (it has no login: "
        "anyone on this machine can read it; default: none)",
    )
    p.set_defaults(handler=run)


TLS_FILES = {  # flag: (Dask's Security field, what it is)
    "tls-ca-file": ("tls_ca_file", "with --scheduler: the cluster's certificate authority"),
    "tls-cert": ("tls_client_cert", "with --scheduler: this client's certificate"),
    "tls-key": ("tls_client_key", "with --scheduler: this client's key"),
}


def run(args: argparse.Namespace) -> int:
    from app.sweep.cluster import Progress, client_security, run_sweep  # Dask: only here

    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    given = {
        TLS_FILES[n][0]: str(v) for n in TLS_FILES if (v := getattr(args, n.replace("-", "_")))
    }
    if given and args.scheduler is None:
        raise ValueError("--tls-ca-file, --tls-cert and --tls-key are for --scheduler")
    security = client_security(**given) if given else None
    file = resolved(args.file, "campaigns")
    spec = load_sweep(file)
    design = points(spec)
    # beside the file; a preset's (in the package) in the working directory
    out = args.out or (
        file.with_suffix(".sweep") if file == args.file else Path(f"{args.file}.sweep")
    )
    store = SweepStore(out)
    bar = ProgressBar(len(design), spec.name)

    def progress(state: Progress) -> None:
        if state.done == 0 and state.dashboard:
            note(f"Dask's dashboard: {state.dashboard}")
        eta = "" if state.eta_s is None else f", ETA {state.eta_s:.0f} s"
        bar.total = state.to_run
        bar.update(state.done, f"{spec.name}: {state.points_per_minute:.1f} points/min{eta}")

    note(f"{len(design)} points, results in {out}")
    try:
        outcome = run_sweep(
            design,
            store,
            scheduler=args.scheduler,
            security=security,
            workers=args.workers,
            dashboard=args.dashboard,
            progress=progress,
        )
    finally:
        bar.close()
    rows = read_table(store.parquet_path)
    plots = [str(plot(p, rows, out)) for p in spec.plots]
    print_json(
        {
            "sweep": spec.name,
            "points": len(design),
            "ran": outcome.ran,
            "skipped": outcome.skipped,
            "failed": outcome.failed,
            "wall_s": outcome.wall_s,
            "dashboard": outcome.dashboard,
            "table": str(store.parquet_path),
            "csv": str(store.csv_path),
            "plots": plots,
            "reports": str(out / "reports") if spec.report else None,
            "errors": {r.point_id: r.error for r in outcome.results.values() if r.error},
        }
    )
    return 0 if outcome.failed == 0 else 1
