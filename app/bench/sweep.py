"""Sweep throughput on Dask: the same 8 points (the default rig steered to mid-view, then
hovering for `hover_s`) on a LocalCluster of 1 worker and of 2 (one core each), through the
`--scheduler` path. Each cluster's workers are warmed up first (imports, the twin's kernels),
so the rates are those of a long sweep; the goal for 2 workers is ≥ 1.8× one."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from dask.distributed import Client

from app.sweep.cluster import local_cluster, run_sweep
from app.sweep.design import SweepSpec, points
from app.sweep.point import run_point
from app.sweep.store import SweepStore

POINTS = 8


def _design(hover_s: float, tag: int) -> SweepSpec:
    steps = [
        {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30},
        {"action": "hover", "duration_s": hover_s},
    ]
    gains = [0.5 + 0.1 * k for k in range(POINTS)]
    return SweepSpec.model_validate(
        {"campaign": {"steps": steps}, "grid": {"control.kp_per_mm": gains}, "seed": tag}
    )


def _points_per_minute(workers: int, hover_s: float) -> float:
    with (
        local_cluster(workers) as cluster,
        Client(cluster) as client,
        tempfile.TemporaryDirectory() as directory,
    ):
        warm_up = points(_design(0.1, 999))[:workers]
        client.gather([client.submit(run_point, p, pure=False) for p in warm_up])
        outcome = run_sweep(
            points(_design(hover_s, workers)),
            SweepStore(Path(directory)),
            scheduler=cluster.scheduler_address,
            security=cluster.security,
        )
    if outcome.failed:
        raise AssertionError(f"{outcome.failed} points of the bench's sweep failed")
    return 60.0 * outcome.ran / outcome.wall_s


def sweep_benchmarks(hover_s: float) -> dict[str, Any]:
    one = _points_per_minute(1, hover_s)
    two = _points_per_minute(2, hover_s)
    return {
        "sweep_points_per_minute_1_worker": one,
        "sweep_points_per_minute_2_workers": two,
        "sweep_speedup_2_vs_1_workers": two / one,
        "sweep_point_hover_s": hover_s,
    }
