"""`helixlab serve` as a process: killed with -9 mid-run it loses only the last moments; the next
start marks the run interrupted. SIGTERM closes the run properly."""

import asyncio
import base64
import contextlib
import csv
import json
import os
import signal
import socket
import stat
import subprocess
import time
from datetime import UTC, datetime

import cv2
import httpx
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from app.client import Client, ClientError
from tests.console import HELIXLAB, helixlab
from tests.polling import wait_for
from tests.servers import REALTIME, free_port, kill_9, start_server, stop_server

pytestmark = REALTIME  # served on the wall clock or watched by a supervisor


def recording_run(api: httpx.Client) -> str:
    key = api.post("/lock", json={}).json()["key"]
    target = {"target_mm": [9.0, 0.0, 0.0], "timeout_s": 30}
    api.post("/initialize", json=target, headers={"X-Helixlab-Lock": key}).raise_for_status()
    return wait_for(lambda: api.get("/state").json()["active_run"])


@pytest.fixture
def port():
    return free_port()


def test_kill_9_mid_run_then_restart_marks_it_interrupted_and_keeps_its_files(tmp_path, port):
    server = start_server(tmp_path, port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
            run_id = recording_run(api)
            run_dir = tmp_path / "runs" / run_id
            wait_for(lambda: len(list((run_dir / "video").glob("*.avi"))) >= 3)
    finally:
        kill_9(server)
    restarted_at = datetime.now(UTC).isoformat()
    server = start_server(tmp_path, port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
            run = api.get(f"/runs/{run_id}").json()
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    assert run["status"] == "interrupted"
    assert run["header"]["outcome"] == "interrupted"
    conventions = run["header"]["conventions"]  # how its positions came from pixels
    assert (conventions["x_origin_mm"], conventions["y_sign"], conventions["z_sign"]) == (
        -0.5,
        1,
        -1,
    )
    rows = list(csv.reader((run_dir / "telemetry.csv").open()))
    complete = [r for r in rows[1:] if len(r) == len(rows[0])]
    # the catalog and the header count what was kept, and end when it was written
    assert run["frames"] == run["header"]["frames"] == len(complete)
    assert run["started_at"] < run["ended_at"] == run["header"]["ended_at"] < restarted_at
    assert len(complete) >= len(rows) - 2  # at most the row being written is cut
    frames = [int(r[0]) for r in complete]
    assert frames == list(range(frames[0], frames[0] + len(frames)))  # none missing
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    assert all("frame" in e for e in events)
    segments = sorted((run_dir / "video").glob("*.avi"))
    for segment in segments[:-1]:  # every closed segment plays back whole
        capture = cv2.VideoCapture(str(segment))
        count = 0
        while capture.read()[0]:
            count += 1
        assert count == 60
    assert (len(segments) - 1) * 60 <= len(complete)
    # this user's alone: the data root and the run, its video, its table, the catalog
    kept = [tmp_path, *tmp_path.rglob("*")]
    loose = {str(p): oct(stat.S_IMODE(p.lstat().st_mode)) for p in kept if not p.is_symlink()}
    assert {p: m for p, m in loose.items() if int(m, 8) & 0o077} == {}


def stalled_client(port: int) -> socket.socket:
    """A video WebSocket whose client never reads: the server's sends back up."""
    client = socket.create_connection(("127.0.0.1", port))
    client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    request = (
        f"GET /api/v1/ws/video HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
    )
    client.sendall(request.encode())
    return client


@pytest.mark.parametrize("supervised", [True, False], ids=["supervised", "one-process"])
def test_sigterm_in_acoustic_with_a_stalled_client_switches_off_first_and_exits(
    tmp_path, port, supervised
):
    server = start_server(tmp_path, port, supervised=supervised)
    with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
        run_id = recording_run(api)
        wait_for(lambda: api.get("/state").json()["mode"] == "START")
        lock = {"X-Helixlab-Lock": api.post("/lock", json={"force": True}).json()["key"]}
        api.post("/acoustic/on", headers=lock).raise_for_status()
        with stalled_client(port):
            time.sleep(2.0)  # long enough for its buffers to fill
            server.send_signal(signal.SIGTERM)
            # uvicorn shuts down, then re-raises the signal for the exit status
            assert server.wait(timeout=5) in (0, -signal.SIGTERM)  # the bound
    header = json.loads((tmp_path / "runs" / run_id / "run.json").read_text())
    assert header["outcome"] == "completed"
    assert header["frames"] > 0
    events = (tmp_path / "runs" / run_id / "events.jsonl").read_text().splitlines()
    last = json.loads(events[-1])
    assert (last["kind"], last["previous"], last["mode"]) == ("mode", "ACOUSTIC", "IDLE")
    assert last["reason"] == "signal SIGTERM: outputs off first"  # IDLE: all outputs off


def test_an_orderly_stop_closes_a_panels_open_sockets_and_logs_no_error(tmp_path, port):
    """A panel's two sockets, open when the server is stopped: uvicorn's shutdown closes them
    (1012, service restart), and their handlers end with them rather than being cancelled
    once the clients' grace is over, an ERROR and a traceback in the journal."""
    server = start_server(tmp_path, port, virtual_time=False)
    base = f"ws://127.0.0.1:{port}/api/v1/ws"

    async def close_codes() -> list[int | None]:
        async with connect(f"{base}/telemetry") as telemetry, connect(f"{base}/video") as video:
            await telemetry.recv()
            await video.recv()  # both flowing
            server.send_signal(signal.SIGTERM)
            for ws in (telemetry, video):
                with contextlib.suppress(ConnectionClosed):
                    while True:
                        await asyncio.wait_for(ws.recv(), timeout=10)
            return [telemetry.close_code, video.close_code]

    assert asyncio.run(close_codes()) == [1012, 1012]
    assert server.wait(timeout=30) == 0
    errors = [line for line in server.log_path.read_text().splitlines() if "ERROR" in line]
    assert errors == []


def test_serving_beyond_loopback_needs_tokens(tmp_path):
    done = subprocess.run(
        [str(HELIXLAB), "serve", "--host", "0.0.0.0", "--data-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "without access tokens" in done.stderr


def test_campaign_submit_waits_and_its_run_downloads_and_plays_back(tmp_path, port):
    campaign = tmp_path / "short.toml"
    campaign.write_text(
        'name = "short"\n'
        '[[steps]]\naction = "initialize"\ntarget_mm = [9.0, 0.0, 0.0]\ntimeout_s = 30\n'
        '[[steps]]\naction = "hover"\nduration_s = 2.5\n'
    )
    server = start_server(tmp_path / "data", port)
    try:
        url = f"http://127.0.0.1:{port}"
        done = subprocess.run(
            [str(HELIXLAB), "campaign", "submit", str(campaign), "--server", url, "--wait"],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        record = json.loads(done.stdout)
        assert record["status"] == "completed"
        assert [r["outcome"] for r in record["results"]] == ["reached", "done"]
        (run_id,) = record["runs"]
        with Client(url) as lab:
            wait_for(lambda: lab.state()["active_run"] is None)  # the campaign's stop closed it
            video = lab.download(run_id, "video/segment-00000.avi", tmp_path / "first.avi")
            with pytest.raises(ClientError) as missing:
                lab.download(run_id, "../../catalog.sqlite", tmp_path / "no")
            assert missing.value.status_code == 404
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    capture = cv2.VideoCapture(str(video))
    ok, image = capture.read()
    assert ok
    assert image.shape[:2] == (740, 576)
    unreachable = subprocess.run(
        [str(HELIXLAB), "campaign", "submit", str(campaign), "--server", url],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert unreachable.returncode == 2
    assert "cannot reach" in unreachable.stderr


def test_after_a_crash_queued_campaigns_wait_for_an_operator(tmp_path, port):
    hover = {"steps": [{"action": "hover", "duration_s": 600}]}
    loud = {"steps": [{"action": "acoustic", "duration_s": 60, "frequency_hz": 3.5e6,
                       "amplitude_vpp": 0.1}]}  # fmt: skip
    server = start_server(tmp_path, port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
            lock = {"X-Helixlab-Lock": api.post("/lock").json()["key"]}
            first = api.post("/campaigns", json=hover, headers=lock).json()["id"]
            second = api.post("/campaigns", json=loud, headers=lock).json()["id"]
            wait_for(lambda: api.get("/state").json()["active_campaign"] == first)
    finally:
        kill_9(server)
    server = start_server(tmp_path, port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
            time.sleep(2.0)  # the finding: within 2 s the second campaign was in ACOUSTIC
            state = api.get("/state").json()
            statuses = {c["id"]: c["status"] for c in api.get("/campaigns").json()["campaigns"]}
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    assert state["mode"] == "IDLE"
    assert state["active_campaign"] is None
    assert statuses == {first: "interrupted", second: "paused"}


def test_the_served_api_answers_to_its_names_only(tmp_path):
    """DNS rebinding against `helixlab serve` as it starts: another name is 421, whatever its
    Origin says; loopback's names and the configured `[server] hosts` answer."""
    config = tmp_path / "rig.toml"
    config.write_text('[server]\nhosts = ["rig.lab.example"]\n')
    port = free_port()
    server = start_server(tmp_path / "data", port, config=config)
    try:
        url = f"http://127.0.0.1:{port}/api/v1"
        rebound = {"Host": f"rebind.example:{port}", "Origin": f"http://rebind.example:{port}"}
        assert httpx.post(f"{url}/lock", json={"force": True}, headers=rebound).status_code == 421
        for name in (f"localhost:{port}", f"rig.lab.example:{port}", "rig.lab.example"):
            assert httpx.get(f"{url}/state", headers={"Host": name}).status_code == 200
    finally:
        stop_server(server)


def test_a_second_serve_is_refused_before_it_touches_the_running_one(tmp_path, port):
    """Same data directory: refused in one line naming the running one, before its priority,
    the catalog or an instrument; the running rig goes on (same rig process, frames counting,
    its run still recording)."""
    server = start_server(tmp_path, port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
            run_id = recording_run(api)
            rig_pid = api.get("/state").json()["processes"]["rig"]["pid"]
            frame = api.get("/state").json()["frame"]
            second = helixlab("serve", "--data-dir", str(tmp_path), "--port", str(free_port()))
            assert second.returncode == 2
            (said,) = [line for line in second.stderr.splitlines() if "in use" in line]
            assert f"the data directory {tmp_path.resolve()} is in use" in said
            assert f"pid {server.pid}" in said
            state = api.get("/state").json()
            assert state["processes"]["rig"]["pid"] == rig_pid
            wait_for(lambda: api.get("/state").json()["frame"] > frame + 10)
            assert api.get(f"/runs/{run_id}").json()["status"] == "running"
    finally:
        stop_server(server)


def test_an_instrument_held_by_another_serve_is_refused_by_name(tmp_path):
    from app.supervisor.claims import claim, instrument_lock

    what = "the DAQ device Dev1 (127.0.0.1:9)"
    held = claim(what, instrument_lock(what), "pid 1, the other rig")
    try:
        config = tmp_path / "rig.toml"
        config.write_text('[coils]\nbackend = "daqmx-grpc"\ngrpc_address = "127.0.0.1:9"\n')
        refused = helixlab("serve", "--config", str(config), "--data-dir", str(tmp_path / "d"))
        assert refused.returncode == 2
        assert f"{what} is in use by another helixlab serve (pid 1, the other rig)" in (
            refused.stderr
        )
    finally:
        held.release()
