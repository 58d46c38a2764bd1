"""Sweeps on real Dask clusters (LocalCluster on 127.0.0.1, TLS with the run's own credentials,
no dashboard unless asked): nobody without the credentials can submit a task; the same table
on 1 worker and on an existing cluster of 2, a failed point recorded without stopping the
others, a restarted sweep running only what is not finished, and a killed worker's points run
again."""

import asyncio
import json
import logging
import os
import signal

import httpx
import psutil
import pytest
from dask.distributed import Client
from distributed.comm.core import CommClosedError
from distributed.core import rpc
from distributed.security import Security

from app.sweep.cluster import local_cluster, run_sweep
from app.sweep.design import SweepSpec, points
from app.sweep.point import run_point
from app.sweep.store import SweepStore, read_table

SHORT = {
    "steps": [
        {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 10},
        {"action": "hover", "duration_s": 1},
    ]
}


def design(campaign=SHORT, **grid):
    spec = SweepSpec.model_validate({"campaign": campaign, "grid": grid, "seed": 5})
    return points(spec)


@pytest.fixture(scope="module")
def small():
    """Four points that run and one whose fluid the rig does not know (it fails in its task)."""
    return design(**{"control.kp_per_mm": [0.5, 1.0], "camera.noise_grey": [2.0, 4.0]}) + [
        p for p in design(**{"fluid.name": ["honey"]})
    ]


@pytest.fixture(scope="module")
def one_worker(small, tmp_path_factory):
    store = SweepStore(tmp_path_factory.mktemp("one") / "out")
    pages = []

    def look_at_the_dashboard(state):
        if state.done == 0:
            pages.append(httpx.get(state.dashboard, timeout=10.0))

    outcome = run_sweep(
        small, store, workers=1, dashboard="127.0.0.1:0", progress=look_at_the_dashboard
    )
    return store, outcome, pages


def test_two_workers_make_the_table_one_worker_makes(small, one_worker, tmp_path):
    store, outcome, _ = one_worker
    assert (outcome.ran, outcome.skipped, outcome.failed) == (5, 0, 1)
    rows = read_table(store.parquet_path)
    assert len(rows) == 4 * 2 + 1  # a row per point and step; the failed point's one row
    assert [r["point"] for r in rows] == [0, 0, 1, 1, 2, 2, 3, 3, 0]  # the design's order
    good = [r for r in rows if r["error"] is None]
    assert {r["outcome"] for r in good} <= {"reached", "done"}
    assert all(r["frames"] > 0 for r in good)
    two = SweepStore(tmp_path / "two")
    with local_cluster(2) as cluster:  # an existing cluster, reached by its scheduler's address
        run_sweep(small, two, scheduler=cluster.scheduler_address, security=cluster.security)
    assert read_table(two.parquet_path) == rows
    assert two.csv_path.read_text() == store.csv_path.read_text()


def test_a_failed_point_is_recorded_with_its_error(one_worker):
    store, _, _ = one_worker
    (failed,) = [r for r in read_table(store.parquet_path) if r["error"] is not None]
    assert failed["outcome"] == "error"
    assert failed["fluid.name"] == "honey"
    assert "honey" in failed["error"]


def test_the_dashboard_serves_while_the_sweep_runs(one_worker):
    _, outcome, pages = one_worker
    assert outcome.dashboard.startswith("http://127.0.0.1:")
    (page,) = pages
    assert page.status_code == 200
    assert "Dask" in page.text


def test_a_restarted_sweep_runs_only_what_did_not_finish(small, one_worker, tmp_path):
    store, _, _ = one_worker
    rows = read_table(store.parquet_path)
    copy = SweepStore(tmp_path / "again")
    for path in store.points_directory.glob("*.json"):
        (copy.points_directory / path.name).write_bytes(path.read_bytes())
    (copy.points_directory / f"{small[2].point_id}.json").unlink()  # as if killed before it ended
    seen = []
    outcome = run_sweep(small, copy, workers=1, dashboard=None, progress=seen.append)
    # the lost point and the failed one run again; the other three are not recomputed
    assert (outcome.ran, outcome.skipped) == (2, 3)
    assert [s.done for s in seen] == [0, 1, 2]
    assert seen[-1].eta_s == 0
    assert read_table(copy.parquet_path) == rows
    again = run_sweep(small, copy, workers=1, dashboard=None)
    assert (again.ran, again.skipped, again.failed) == (1, 4, 1)  # a failure is tried again


def test_an_edited_sweep_reuses_its_points_in_their_new_places(one_worker, tmp_path):
    store, _, _ = one_worker
    before = {r["point_id"]: r for r in read_table(store.parquet_path) if r["step"] == 0}
    reordered = design(**{"camera.noise_grey": [4.0, 2.0], "control.kp_per_mm": [1.0, 0.5]})
    copy = SweepStore(tmp_path / "edited")
    for path in store.points_directory.glob("*.json"):
        (copy.points_directory / path.name).write_bytes(path.read_bytes())
    outcome = run_sweep(reordered, copy, workers=1, dashboard=None)
    assert (outcome.ran, outcome.skipped) == (0, 4)  # nothing to run: not even a cluster
    rows = [r for r in read_table(copy.parquet_path) if r["step"] == 0]
    assert [r["point_id"] for r in rows] == [p.point_id for p in reordered]
    assert [r["point"] for r in rows] == [0, 1, 2, 3]  # their places in the edited sweep
    for row in rows:
        assert (
            row["mean_axial_velocity_mm_s"] == before[row["point_id"]]["mean_axial_velocity_mm_s"]
        )
        assert row["camera.noise_grey"] == before[row["point_id"]]["camera.noise_grey"]


def test_a_killed_workers_points_are_run_again(tmp_path):
    longer = {"steps": [*SHORT["steps"][:1], {"action": "hover", "duration_s": 20}]}
    sweep = design(longer, **{"control.kp_per_mm": [0.5, 0.75, 1.0, 1.25]})
    killed = []

    def kill_a_worker(state):
        if state.done == 1 and not killed:  # both workers are busy: one has just taken a point
            workers = [
                p for p in psutil.Process().children() if "spawn_main" in " ".join(p.cmdline())
            ]
            killed.append(workers[0].pid)
            os.kill(workers[0].pid, signal.SIGKILL)

    store = SweepStore(tmp_path / "out")
    said = []
    nanny = logging.getLogger("distributed.nanny")  # the worker's keeper, in this process
    handler = logging.Handler()
    handler.emit = lambda record: said.append(record.getMessage())
    nanny.addHandler(handler)
    try:
        outcome = run_sweep(sweep, store, workers=2, dashboard=None, progress=kill_a_worker)
    finally:
        nanny.removeHandler(handler)
    assert killed
    assert any("Restarting worker" in line for line in said), said
    assert (outcome.ran, outcome.failed) == (4, 0)
    rows = read_table(store.parquet_path)
    assert rows == [row for point in sweep for row in run_point(point).rows]


def test_a_sweep_that_asks_for_reports_gets_each_points_campaign_report(tmp_path):
    pushed = {
        "steps": [
            *SHORT["steps"],
            {
                "action": "acoustic",
                "duration_s": 2,
                "frequency_hz": 3.5e6,
                "amplitude_vpp": 0.1,
                "burst": {"cycles": 5, "rate_hz": 5000},  # the thesis' burst: within 125 mW
            },
        ]
    }
    spec = SweepSpec.model_validate({"campaign": pushed, "report": True, "seed": 5})
    (point,) = points(spec)
    assert point.point_id not in {p.point_id for p in design(pushed)}  # not the unreported one
    result = run_point(point)  # as a worker runs it
    assert result.error is None
    assert [r["outcome"] for r in result.rows] == ["reached", "done", "done"]
    store = SweepStore(tmp_path / "out")
    store.save(point, result)
    report = store.directory / "reports" / point.point_id
    assert (report / "report.html").is_file()
    summary = json.loads((report / "report.json").read_text())
    (run,) = [p for p in report.iterdir() if p.is_dir()]
    assert len(json.loads((run / "report.json").read_text())["acoustic_windows"]) == 1
    assert len(summary["points"]) == 1  # the window, paired with the acoustic step
    assert store.finished()[point.point_id].rows == result.rows


async def _identity(address: str, security: Security) -> object:
    server = rpc(address, connection_args=security.get_connection_args("client"), timeout=5)
    try:
        return await server.identity()
    finally:
        await server.close_rpc()


def test_without_the_clusters_credentials_no_client_can_submit_a_task():
    """The audit's uid `nobody` ran code as root in the scheduler and both workers over plain
    TCP; a client with TLS but its own certificate authority is no better off."""
    with local_cluster(1) as cluster:
        scheduler = cluster.scheduler_address
        assert scheduler.startswith("tls://127.0.0.1:")
        with Client(cluster) as ours:  # the sweep's own client, with the credentials
            assert ours.submit(sum, [1, 2], pure=False).result(timeout=30) == 3
            listeners = [*ours.scheduler_info()["workers"]]
            listeners += [w["nanny"] for w in ours.scheduler_info()["workers"].values()]
        strangers = [
            (scheduler.replace("tls://", "tcp://"), Security()),
            (scheduler, Security.temporary()),
        ]
        for address, security in strangers:
            with pytest.raises((CommClosedError, OSError)):
                Client(address, security=security, timeout="5s")
        for address in [scheduler, *listeners]:
            plain = address.replace("tls://", "tcp://")
            with pytest.raises((CommClosedError, OSError)):
                asyncio.run(_identity(plain, Security()))
            with pytest.raises((CommClosedError, OSError)):
                asyncio.run(_identity(address, Security.temporary()))
        dashboard = cluster.dashboard_link.rsplit("/", 1)[0]
        assert httpx.get(f"{dashboard}/health", timeout=5).status_code == 200
        assert httpx.get(f"{dashboard}/json/identity.json", timeout=5).status_code == 404
