"""A sweep's points as Dask tasks: on a `LocalCluster` of this machine's cores by default, or on
an existing cluster given its scheduler's address (its workers must have helixlab installed;
the points travel as plain data, the rows come back, files are written here only).

Every connection of a local cluster is TLS with credentials made for the run: no other user
of this machine can reach its scheduler, nanny or workers, let alone run code there (the audit
did, as `nobody`, when they took plain TCP). An existing cluster is reached with the security
given (`--tls-*`) or Dask's own configuration (`distributed.comm.tls`). Dask's dashboard, which
has no login, is served only when asked for.

Each point is one task, keyed by its id, so a cluster shared by two sweeps runs a point once.
A worker that dies takes its running points back to the scheduler, which runs them elsewhere
(Dask gives up on a point after `distributed.scheduler.allowed-failures` deaths, and that is
recorded as the point's error). Finished points are saved as they arrive; the table follows.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import dask
from dask.distributed import Client, LocalCluster, as_completed
from distributed.security import Security

from app.sweep.design import Point
from app.sweep.point import PointResult, failed, run_point
from app.sweep.store import SweepStore


@dataclass(frozen=True)
class Progress:
    done: int  # points finished in this run (skipped ones not counted)
    to_run: int
    skipped: int  # finished in an earlier run
    failed: int
    elapsed_s: float
    dashboard: str | None  # the cluster's dashboard, where Dask shows the tasks too

    @property
    def points_per_minute(self) -> float:
        return 60.0 * self.done / self.elapsed_s if self.elapsed_s > 0 else 0.0

    @property
    def eta_s(self) -> float | None:
        rate = self.done / self.elapsed_s if self.elapsed_s > 0 else 0.0
        return (self.to_run - self.done) / rate if rate > 0 else None


@dataclass(frozen=True)
class SweepOutcome:
    results: dict[str, PointResult]  # by point id, every point of the design that has one
    ran: int
    skipped: int
    failed: int
    wall_s: float
    dashboard: str | None


def run_sweep(
    design: list[Point],
    store: SweepStore,
    *,
    scheduler: str | None = None,
    security: Security | None = None,
    workers: int = 2,
    dashboard: str | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> SweepOutcome:
    """Run the design's unfinished points, on the cluster of `scheduler` (reached with
    `security`; None: Dask's configuration) or a local one of `workers`; `dashboard`: where
    the local cluster serves Dask's dashboard (None: nowhere)."""
    finished = store.finished()
    results = {p.point_id: finished[p.point_id] for p in design if p.point_id in finished}
    todo = list({p.point_id: p for p in design if p.point_id not in results}.values())
    skipped = len({p.point_id for p in design}) - len(todo)
    if not todo:  # nothing to run: no cluster
        store.write_table(design, results)
        return SweepOutcome(results, 0, skipped, 0, 0.0, None)
    started = time.perf_counter()
    failures = 0
    with contextlib.ExitStack() as stack:
        client = _connect(stack, scheduler, security, workers, dashboard)
        link = client.dashboard_link if (scheduler is not None or dashboard) else None
        by_key = {f"helixlab-point-{p.point_id}": p for p in todo}
        futures = [client.submit(run_point, p, key=key, pure=False) for key, p in by_key.items()]
        report = _reporter(progress, len(todo), skipped, started, link)
        report(0, 0)
        for done, future in enumerate(as_completed(futures), start=1):
            point = by_key[future.key]
            try:
                result: PointResult = future.result()
            except Exception as error:  # the task itself was lost (its workers kept dying)
                result = failed(point, error)
            failures += result.error is not None
            store.save(point, result)
            results[point.point_id] = result
            store.write_table(design, results, force=False)
            report(done, failures)
    store.write_table(design, results)
    return SweepOutcome(results, len(todo), skipped, failures, time.perf_counter() - started, link)


def _connect(
    stack: contextlib.ExitStack[bool | None],
    scheduler: str | None,
    security: Security | None,
    workers: int,
    dashboard: str | None,
) -> Client:
    if scheduler is not None:
        client: Client = stack.enter_context(Client(scheduler, security=security))
    else:
        client = stack.enter_context(Client(stack.enter_context(local_cluster(workers, dashboard))))
    return client


def client_security(**files: str) -> Security:
    """TLS to an existing cluster with the files given (Security's tls_ca_file, tls_client_cert,
    tls_client_key), the rest from Dask's configuration; never in the clear."""
    return Security(require_encryption=True, **files)


def local_cluster(workers: int, dashboard: str | None = None) -> LocalCluster:
    """Workers of one thread each (a point is one core's work), every port on 127.0.0.1, every
    connection TLS with a certificate authority made now and held in memory (a client needs
    `cluster.security`). Without a dashboard the scheduler's HTTP server, which it always
    has, serves its health route only (on a free port), not its pages of the cluster."""
    routes = None if dashboard else ["distributed.http.health"]
    with dask.config.set({"distributed.scheduler.http.routes": routes} if routes else {}):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            protocol="tls",
            security=Security.temporary(),
            dashboard_address=dashboard or "127.0.0.1:0",
            scheduler_kwargs={"dashboard": dashboard is not None},
        )


def _reporter(
    progress: Callable[[Progress], None] | None,
    to_run: int,
    skipped: int,
    started: float,
    dashboard: str | None,
) -> Callable[[int, int], None]:
    def report(done: int, failures: int) -> None:
        if progress is not None:
            elapsed_s = time.perf_counter() - started
            progress(Progress(done, to_run, skipped, failures, elapsed_s, dashboard))

    return report
