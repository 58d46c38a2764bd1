"""`helixlab serve` as three processes, as a user starts it (supervised, on the wall clock): the
rig's process owns the loop and listens on no TCP port, ahead of the API's in the scheduler;
the API's can die mid-experiment and come back without the run, the campaign or the lock
noticing; the E-STOP reaches the rig in one message, past a blocked engine, and from a shell
with the API stopped; nothing a client does trips the supervisor; clients see the display's
rate whatever the camera's, while the recording keeps every frame."""

import contextlib
import csv
import getpass
import json
import os
import signal
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from simulators.output_boxes import OutputBoxes
from tests.console import HELIXLAB
from tests.polling import wait_for
from tests.servers import REALTIME, api_pid, free_port, rig_pid, start_server, stop_server

pytestmark = REALTIME  # supervised servers on the wall clock

THESIS_RIG = Path(__file__).parents[2] / "presets" / "rigs" / "thesis-rig.toml"
LISTEN = "0A"  # a TCP socket's state in /proc/net/tcp


def listening_ports(pid: int) -> set[int]:
    """The TCP ports process `pid` listens on (Linux: its socket inodes in /proc/net/tcp*)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        target = os.readlink(f"/proc/{pid}/fd/{fd}")
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == LISTEN and fields[9] in inodes:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def scheduling(pid: int) -> set[tuple[int, int]]:
    """(policy, nice) of each of process `pid`'s threads (0: normal, 2: SCHED_RR)."""
    found = set()
    for task in os.listdir(f"/proc/{pid}/task"):
        fields = Path(f"/proc/{pid}/task/{task}/stat").read_text().rsplit(")", 1)[1].split()
        found.add((int(fields[38]), int(fields[16])))
    return found


def ahead(rig: set[tuple[int, int]], api: set[tuple[int, int]]) -> bool:
    """Every thread of the rig is scheduled before every thread of the API."""
    if all(policy == os.SCHED_RR for policy, _ in rig):
        return all(policy == os.SCHED_OTHER for policy, _ in api)
    return max(nice for _, nice in rig) < min(nice for _, nice in api)


def api(port: int) -> httpx.Client:
    return httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=15)


def locked(client: httpx.Client) -> dict[str, str]:
    reply = client.post("/lock", json={"holder": "test"})
    assert reply.status_code == 200, reply.text
    return {"X-Helixlab-Lock": reply.json()["key"]}


def test_the_rig_and_the_api_are_processes_of_their_own(tmp_path):
    port = free_port()
    server = start_server(tmp_path / "data", port, virtual_time=False)
    try:
        rig, web = rig_pid(server), api_pid(server)
        assert len({server.pid, rig, web}) == 3
        with api(port) as client:
            state = client.get("/state").json()
        assert state["processes"]["rig"]["pid"] == rig
        assert state["processes"]["api"]["pid"] == web
        assert listening_ports(rig) == set()  # the rig is reached over its Unix socket only
        assert listening_ports(web) == {port}
        assert ahead(scheduling(rig), scheduling(web)), (scheduling(rig), scheduling(web))
        # the heartbeat's limit, stated and why: the camera's ten buffers at 30 fps
        supervision = state["supervision"]
        assert supervision["supervised"]
        assert supervision["heartbeat_limit_ms"] == pytest.approx(1e4 / 30)
        assert "the camera's buffers 333 ms" in supervision["heartbeat_limit_reason"]
        assert "heartbeat limit 333 ms" in server.log_path.read_text()
    finally:
        assert stop_server(server) == 0
    log = server.log_path.read_text()
    assert "verdict: the rig stopped in order; the longest heartbeat gap" in log
    assert "(limit 333 ms)" in log


def test_the_api_process_never_loads_the_twin_or_an_instrument():
    probe = (
        "import sys, app.api_process.__main__, app.api_process.app;"
        "print(' '.join(sorted(sys.modules)))"
    )
    loaded = subprocess.run(
        [str(HELIXLAB.parent / "python"), "-c", probe], capture_output=True, text=True, check=True
    ).stdout.split()
    forbidden = (
        "simulators",
        "numba",
        "nidaqmx",
        "pyvisa",
        "pypylon",
        "app.rig",
        "app.loop.engine",
    )
    assert [m for m in loaded if m.split(".")[0] in forbidden or m in forbidden] == []
    assert "app.api_process.routes" in loaded  # the probe did load the API


def test_killing_the_api_leaves_the_run_the_campaign_and_the_lock_as_they_were(tmp_path):
    port = free_port()
    data = tmp_path / "data"
    server = start_server(data, port, virtual_time=False)
    campaign = {
        "name": "outlives the API",
        "steps": [
            {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 60},
            {
                "action": "acoustic",
                "duration_s": 8,
                "frequency_hz": 3.5e6,
                "amplitude_vpp": 0.1,
                "burst": {"cycles": 5, "rate_hz": 5000},
            },  # the thesis' burst: within the power
        ],
    }
    try:
        with api(port) as client:
            lock = locked(client)
            campaign_id = client.post("/campaigns", json=campaign, headers=lock).json()["id"]
            wait_for(lambda: client.get("/state").json()["mode"] == "ACOUSTIC", timeout_s=90)
            before = client.get("/state", headers=lock).json()
        assert before["active_run"]
        assert before["active_campaign"] == campaign_id
        killed_api = api_pid(server)
        os.kill(killed_api, signal.SIGKILL)
        killed_at = time.monotonic()
        with api(port) as client:
            wait_for(lambda: api_pid(server) != killed_api, timeout_s=10)
            after = wait_for(lambda: _answer(client, lock), timeout_s=30)
            back_s = time.monotonic() - killed_at
            assert after["mode"] == "ACOUSTIC"
            assert (after["active_run"], after["active_campaign"]) == (
                before["active_run"],
                campaign_id,
            )
            assert after["lock"]["holder"] == "test"
            assert after["lock"]["yours"]  # the key taken before still is the lock's
            # and it still controls: refused for the campaign, not for want of the lock
            assert client.post("/start", headers=lock).status_code == 409
            done = wait_for(
                lambda: (
                    (c := client.get(f"/campaigns/{campaign_id}").json())["status"]
                    not in ("queued", "running")
                    and c
                ),
                timeout_s=60,
            )
            run_id = before["active_run"]
            wait_for(lambda: client.get(f"/runs/{run_id}").json()["status"] != "running")
    finally:
        stop_server(server)
    assert back_s < 10, f"the API answered again {back_s:.1f} s after kill -9"
    assert done["status"] == "completed", done
    assert [r["outcome"] for r in done["results"]] == ["reached", "done"]
    frames = recorded_frames(data / "runs" / run_id)
    around = [f for f in frames if before["frame"] <= f <= after["frame"]]
    assert around == list(range(around[0], around[-1] + 1))  # not a frame missing meanwhile
    assert around[0] - before["frame"] < 10
    assert after["frame"] - around[-1] < 10


def recorded_frames(run_dir: Path) -> list[int]:
    with (run_dir / "telemetry.csv").open(newline="") as table:
        return [int(row["frame"]) for row in csv.DictReader(table)]


def _answer(client: httpx.Client, lock: dict[str, str]) -> dict | None:
    try:
        return client.get("/state", headers=lock).json()
    except httpx.TransportError:
        return None


def test_e_stop_from_a_shell_reaches_the_rig_with_the_api_stopped(tmp_path):
    """The server run as the service unit runs it (its runtime directory its own, not the
    shell's); the E-STOP from the operator's shell finds it by the data root."""
    port = free_port()
    data = tmp_path / "data"
    service_run = tmp_path / "run-helixlab"
    service_run.mkdir(mode=0o700)
    runtime = {"HELIXLAB_RUNTIME_DIR": str(service_run)}
    server = start_server(data, port, virtual_time=False, env=runtime)
    try:
        with api(port) as client:
            client.post("/start", headers=locked(client)).raise_for_status()
        web = api_pid(server)
        os.kill(web, signal.SIGSTOP)  # the API hangs: no HTTP, no panel
        try:
            done = subprocess.run(
                [str(HELIXLAB), "estop", "--data-dir", str(data)],
                capture_output=True, text=True, timeout=60,
            )  # fmt: skip
        finally:
            os.kill(web, signal.SIGCONT)
        assert done.returncode == 0, done.stdout + done.stderr
        reply = json.loads(done.stdout)
        assert reply["mode"] == "FAULT"
        assert not reply["outputs_off_from_outside"]  # the engine acknowledged
        with api(port) as client:
            state = wait_for(lambda: _answer(client, {}), timeout_s=30)
        assert state["fault"] == f"emergency stop by {getpass.getuser()} from a shell"
    finally:
        stop_server(server)
    nobody = subprocess.run(
        [str(HELIXLAB), "estop", "--data-dir", str(tmp_path / "no-rig")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert nobody.returncode == 1
    assert "no rig answers" in nobody.stdout
    assert "Traceback" not in nobody.stdout + nobody.stderr


def test_e_stop_from_another_users_shell_is_one_line_not_a_traceback(tmp_path):
    """`nobody` can read neither the data root nor the runtime directory: said, exit 1."""
    import argparse
    import traceback

    from app.cli.estop import run

    data = tmp_path / "data"
    data.mkdir(mode=0o700)
    (data / ".rig-socket").write_text(str(tmp_path / "rig.sock"))
    read_end, write_end = os.pipe()
    child = os.fork()
    if child == 0:  # as `nobody`, in a fork: nothing to exec from wherever the clone is
        code = 2
        with os.fdopen(write_end, "w") as out, contextlib.redirect_stdout(out):
            try:
                os.setgid(65534)
                os.setuid(65534)
                os.environ.pop("HELIXLAB_RUNTIME_DIR", None)
                os.environ.pop("XDG_RUNTIME_DIR", None)
                code = run(argparse.Namespace(data_dir=data))
            except BaseException:
                out.write(traceback.format_exc())
        os._exit(code)
    os.close(write_end)
    _, status = os.waitpid(child, 0)
    with os.fdopen(read_end) as said:
        out = said.read()
    assert os.waitstatus_to_exitcode(status) == 1, out
    assert "no rig answers" in out
    assert "Traceback" not in out


@pytest.fixture
def instruments():
    boxes = OutputBoxes()
    yield boxes
    boxes.close()


def test_an_e_stop_switches_the_outputs_off_past_an_engine_that_does_not_answer(
    tmp_path, instruments
):
    """The engine blocks for good in ACOUSTIC (the supervisor, given 3 s, has not yet seen it,
    nor has the coil output's dead-man, given 5 s): the E-STOP's message reaches the rig, the
    engine does not acknowledge within two frames, and the rig switches the outputs off from
    outside it."""
    config = tmp_path / "rig.toml"
    config.write_text(
        instruments.rig_toml(extra_coils="engine_deadman_ms = 5000\n")
        + "[engine]\nstall_after_acoustic_s = 0.3\n[supervisor]\nengine_timeout_s = 3.0\n"
    )
    port = free_port()
    server = start_server(tmp_path / "data", port, virtual_time=False, config=config)
    try:
        with api(port) as client:
            lock = locked(client)
            client.post("/record", headers=lock).raise_for_status()
            client.post("/start", headers=lock).raise_for_status()
            client.post("/acoustic/on", headers=lock).raise_for_status()
            run_id = wait_for(lambda: client.get("/state").json()["active_run"])
            assert instruments.generator.output.output_on
            time.sleep(0.6)  # the engine is blocked now
            with ThreadPoolExecutor(1) as background:
                asked_at = time.monotonic()
                reply = background.submit(lambda: client.post("/estop").json())
                wait_for(lambda: instruments.off, timeout_s=10, interval_s=0.002)
                off_s = time.monotonic() - asked_at
                reply = reply.result()  # answered without the engine, after 1 s
        assert reply["outputs_off_from_outside"], reply
        assert off_s < 0.5  # two frames, then the coils' 50 ms ramp and their buffer
        assert server.wait(timeout=30) == 1  # then the supervisor saw the engine stuck
    finally:
        stop_server(server)
    events = [
        json.loads(line)
        for line in (tmp_path / "data" / "runs" / run_id / "events.jsonl").read_text().splitlines()
    ]
    outside = [e for e in events if e["kind"] == "outputs_off"]
    assert "did not acknowledge within two frames" in outside[0]["reason"]
    assert events[-1]["kind"] == "supervisor"


def test_an_operators_session_on_the_thesis_rig_never_trips_the_supervisor(tmp_path):
    """143 fps, its limit 100 ms: the docs, the schema three times, a recorded ACOUSTIC run and
    its report, a campaign queued and aborted — the supervisor never steps in."""
    port = free_port()
    server = start_server(tmp_path / "data", port, virtual_time=False, config=THESIS_RIG)
    base = f"http://127.0.0.1:{port}"
    try:
        assert "swagger-ui" in httpx.get(f"{base}/docs", timeout=30).text
        for _ in range(3):
            assert httpx.get(f"{base}/openapi.json", timeout=30).status_code == 200
        with api(port) as client:
            lock = locked(client)
            client.post("/start", headers=lock).raise_for_status()
            client.post("/record", headers=lock).raise_for_status()
            run_id = wait_for(lambda: client.get("/state").json()["active_run"])
            client.post("/acoustic/on", headers=lock).raise_for_status()
            time.sleep(2.0)
            client.post("/stop", headers=lock).raise_for_status()
            wait_for(lambda: client.get(f"/runs/{run_id}").json()["status"] != "running")
            assert client.get(f"/runs/{run_id}/report", timeout=120).status_code == 200
            queued = {"steps": [{"action": "hover", "duration_s": 60}]}
            campaign_id = client.post("/campaigns", json=queued, headers=lock).json()["id"]
            wait_for(lambda: client.get("/state").json()["active_campaign"] == campaign_id)
            client.post(f"/campaigns/{campaign_id}/abort", headers=lock).raise_for_status()
            assert client.get("/state").json()["supervision"]["heartbeat_limit_ms"] == 100
    finally:
        assert stop_server(server) == 0
    log = server.log_path.read_text()
    assert "killed by the supervisor" not in log
    assert "verdict: the rig stopped in order" in log


def test_clients_see_the_display_rate_and_the_recording_keeps_every_frame(tmp_path):
    """The display at 5 fps, the camera at 30: video and (by default) telemetry come at 5 a
    second; a client that asks for more telemetry gets every frame; the run has them all."""
    config = tmp_path / "rig.toml"
    config.write_text("[server]\ndisplay_fps = 5\n")
    port = free_port()
    data = tmp_path / "data"
    server = start_server(data, port, virtual_time=False, config=config)
    try:
        with api(port) as client:
            lock = locked(client)
            client.post("/record", headers=lock).raise_for_status()
            run_id = wait_for(lambda: client.get("/state").json()["active_run"])
            video, telemetry, every = _count_for(port, 4.0)
            client.post("/stop", headers=lock).raise_for_status()
            wait_for(lambda: client.get(f"/runs/{run_id}").json()["status"] != "running")
            state = client.get("/state").json()
    finally:
        stop_server(server)
    assert 10 <= len(video) <= 5 * 4 + 2
    assert (video[-1] - video[0]) / (len(video) - 1) > 4  # about 6 frames apart
    assert 10 <= len(telemetry) <= 5 * 4 + 2
    assert len(every) >= 25 * 4  # 30 a second, asked for with max_fps
    assert state["video"]["jpegs_encoded"] <= state["video"]["frames_shown"]  # one per frame
    header = json.loads((data / "runs" / run_id / "run.json").read_text())
    rows = recorded_frames(data / "runs" / run_id)
    assert rows == list(range(rows[0], rows[0] + len(rows)))
    assert header["video_frames"] == header["frames"] == len(rows)


def _count_for(port: int, seconds: float) -> tuple[list[int], list[int], list[int]]:
    """Frame numbers received over `seconds` by a video client, a default telemetry client
    and one asking for 1000 a second."""
    import asyncio
    import struct

    from websockets.asyncio.client import connect

    base = f"ws://127.0.0.1:{port}/api/v1/ws"

    async def collect(path: str, numbers: list[int]) -> None:
        async with connect(f"{base}/{path}", max_size=None) as ws:
            while True:
                message = await ws.recv()
                if isinstance(message, bytes):
                    numbers.append(struct.unpack(">Q", message[:8])[0])
                elif json.loads(message)["type"] == "telemetry":
                    numbers.append(json.loads(message)["frame"])

    async def main() -> tuple[list[int], list[int], list[int]]:
        lists: tuple[list[int], list[int], list[int]] = ([], [], [])
        tasks = [
            asyncio.create_task(collect(path, numbers))
            for path, numbers in zip(
                ("video", "telemetry", "telemetry?max_fps=1000"), lists, strict=True
            )
        ]
        await asyncio.sleep(seconds)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        return lists

    return asyncio.run(main())


def test_a_hung_api_is_killed_and_started_again_while_the_rig_goes_on(tmp_path):
    """SIGSTOP of the API (as a wedged event loop would be): its port still accepts, nothing
    answers; the supervisor's ping finds it within its bound and starts a new one."""
    from app.supervisor.api_ping import HUNG_AFTER_S, PING_EVERY_S

    port = free_port()
    server = start_server(tmp_path / "data", port)
    try:
        hung, rig = api_pid(server), rig_pid(server)
        time.sleep(3 * PING_EVERY_S)  # answering: the supervisor's ping has heard it since
        os.kill(hung, signal.SIGSTOP)
        bound_s = HUNG_AFTER_S + 2 * PING_EVERY_S + 10.0  # and a new API's start
        wait_for(lambda: api_pid(server) != hung, timeout_s=bound_s)
        with api(port) as client:
            state = wait_for(lambda: _answer(client, {}), timeout_s=30)
        assert state["rig_connected"]
        assert rig_pid(server) == rig
        assert "the API has not answered for" in server.log_path.read_text()
        wait_for(lambda: not Path(f"/proc/{hung}").exists(), timeout_s=10)  # killed, reaped
    finally:
        stop_server(server)


def test_connections_without_a_request_are_closed_and_do_not_hold_up_the_api(tmp_path):
    """The audit's 4,200 slow connections, each a request's first header lines and no more:
    the API still answers, each is closed by the server once its headers are late, and the
    log stays small (no traceback per connection)."""
    import resource
    import socket

    from app.api_process.connections import HEADER_TIMEOUT_S

    slow_count = 4_200
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY and hard < slow_count + 1_000:
        pytest.skip(f"this machine allows {hard} open files; the case needs {slow_count + 1000}")
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, slow_count + 1_000), hard))
    port = free_port()
    server = start_server(tmp_path / "data", port)
    held: list[socket.socket] = []
    try:
        for _ in range(slow_count):
            sock = socket.create_connection(("127.0.0.1", port), timeout=10)
            sock.sendall(b"GET /api/v1/state HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # never ends
            held.append(sock)
        with api(port) as client:
            assert client.get("/state").status_code == 200
        opened_at = time.monotonic()
        for sock in held:  # closed by the server: the read ends
            sock.settimeout(max(1.0, HEADER_TIMEOUT_S + 10.0 - (time.monotonic() - opened_at)))
            assert sock.recv(1) == b""
        assert server.log_path.stat().st_size < 1_000_000
    finally:
        for sock in held:
            sock.close()
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))
        stop_server(server)
