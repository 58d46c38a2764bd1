"""Disk trouble is a fault: a disk that fills during a run ends it in FAULT with an event that
says why, the catalog consistent with the files; SIGTERM still exits promptly; the next start
on the full disk is read-only and says so (and refuses to record or queue, with 507)."""

import json
import os
import signal
import subprocess
import time

import httpx
import pytest

from tests.polling import wait_for
from tests.servers import REALTIME, free_port, start_server, stop_server

pytestmark = REALTIME  # a supervised server, its heartbeat on the wall clock


def state(port: int) -> dict:
    return httpx.get(f"http://127.0.0.1:{port}/api/v1/state", timeout=10).json()


def locked(api: httpx.Client) -> dict:
    return {"X-Helixlab-Lock": api.post("/lock", json={}).json()["key"]}


@pytest.fixture
def small_disk(tmp_path):
    """A 48 MB file system of its own (tmpfs), so that filling it harms nothing else."""
    mount_point = tmp_path / "disk"
    mount_point.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=48m", "tmpfs", str(mount_point)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"mounting a small tmpfs needs root (CAP_SYS_ADMIN): {mounted.stderr}")
    yield mount_point
    subprocess.run(["umount", "-l", str(mount_point)], check=False)


def fill(directory) -> None:
    """Everything that is left, taken."""
    with (directory / "filler").open("ab") as filler:
        try:
            while True:
                filler.write(b"\0" * 65536)
                filler.flush()
        except OSError:
            pass


@pytest.mark.parametrize(
    "min_free_disk_mb",
    [
        2.0,  # seen coming: the free space under the minimum
        0.0,  # not watched: a write fails (ENOSPC)
    ],
)
def test_a_disk_that_fills_during_a_run_ends_it_in_fault_and_the_next_start_is_read_only(
    tmp_path, small_disk, min_free_disk_mb
):
    config = tmp_path / "rig.toml"
    config.write_text(f"[server]\nmin_free_disk_mb = {min_free_disk_mb}\n")
    port = free_port()
    server = start_server(small_disk, port, config=config)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
            lock = locked(api)
            api.post("/record", headers=lock).raise_for_status()
            api.post("/start", headers=lock).raise_for_status()
            run_id = wait_for(lambda: state(port)["active_run"])
            # the run's own video fills the disk
            faulted = wait_for(lambda: (s := state(port))["mode"] == "FAULT" and s, timeout_s=120)
        assert "data disk full" in faulted["fault"]
        assert faulted["read_only"]
        assert faulted["active_run"] is None
        stopped_at = time.monotonic()
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=10)
        assert time.monotonic() - stopped_at < 5.0
    finally:
        stop_server(server)
    run_dir = small_disk / "runs" / run_id
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    assert [e["kind"] for e in events].count("disk_full") == 1
    header = json.loads((run_dir / "run.json").read_text())
    assert header["outcome"] == "fault"
    assert "data disk full" in header["outcome_reason"]
    rows = (run_dir / "telemetry.csv").read_text().splitlines()
    assert header["frames"] == len(rows) - 1  # every frame counted was kept

    fill(small_disk)
    server = start_server(small_disk, port, config=config)
    try:
        assert "READ-ONLY" in server.log_path.read_text()
        assert "data disk" in state(port)["read_only"]
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
            run = api.get(f"/runs/{run_id}").json()  # what was recorded is still there
            lock = locked(api)
            refused = api.post("/record", headers=lock)
            campaign = {"steps": [{"action": "hover", "duration_s": 1}]}
            queued = api.post("/campaigns", json=campaign, headers=lock)
    finally:
        stop_server(server)
    assert run["status"] == "fault"
    assert run["frames"] == header["frames"]
    assert refused.status_code == 507
    assert "make room and restart" in refused.json()["detail"]
    assert queued.status_code == 507
    os.remove(small_disk / "filler")
