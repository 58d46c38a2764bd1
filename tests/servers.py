"""`helixlab serve` as a process on a free loopback port, for the tests that need a real server
(kill -9, SIGTERM, the browser panel). Started as a user starts it — the supervisor, the rig's
process and the API's — and stopped by its PID. `supervised=False` serves the rig and the API
in one process (`--no-supervisor`), for tests of that mode."""

import contextlib
import os
import re
import signal
import socket
import ssl
import subprocess
import tempfile
import time
from pathlib import Path

import httpx
import pytest

from tests.console import HELIXLAB

# Runs on the wall clock: serves a rig (SCHED_RR; the thesis rig at 143 fps takes a core or
# more), is watched by a supervisor, or streams to a simulated card against its deadlines. Two
# at once on this 2-core machine starve each other's heartbeat, and CPU work beside them makes
# them late: `make test-split` runs these one at a time at normal priority, and the rest beside
# them at nice 19 (README, "The tests"); under pytest-xdist they share one worker.
REALTIME = pytest.mark.realtime


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(
    data_dir: Path,
    port: int,
    *,
    virtual_time: bool = True,
    config: Path | None = None,
    supervised: bool = True,
    tls: tuple[Path, Path] | None = None,
    helixlab: Path = HELIXLAB,
    cwd: Path | None = None,
    env: dict[str, str] | None = None,
) -> subprocess.Popen:
    """The server, once its API answers for the rig (AssertionError with its log otherwise).
    Its stderr goes to a file, `server.log_path`, not a pipe: a pipe nobody reads would block a
    chatty server.
    Supervised, the process returned is the supervisor's; `rig_pid(it)` and `api_pid(it)` are
    its children's, and it is returned once the supervisor is armed (the rig's loop runs and
    its heartbeat is watched). `tls`: a certificate and its key, served over HTTPS (and waited
    for so). `helixlab`, `cwd`: another installation's console script, run from elsewhere;
    `env`: variables set for the server alone (as a service unit sets them)."""
    arguments = ["serve", "--data-dir", str(data_dir), "--port", str(port)]
    if tls is not None:
        arguments += ["--tls-cert", str(tls[0]), "--tls-key", str(tls[1])]
    if virtual_time:
        arguments.append("--virtual-time")
    if not supervised:
        arguments.append("--no-supervisor")
    if config is not None:
        arguments += ["--config", str(config)]
    with tempfile.NamedTemporaryFile(prefix="helixlab-serve-", suffix=".log", delete=False) as log:
        server = subprocess.Popen(
            [str(helixlab), *arguments], stdout=log, stderr=log, cwd=cwd,
            env=None if env is None else os.environ | env,
        )  # fmt: skip
    server.log_path = Path(log.name)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            if tls is None:
                state = httpx.get(f"http://127.0.0.1:{port}/api/v1/state", timeout=1.0)
            else:
                trusted = ssl.create_default_context(cafile=str(tls[0]))
                url = f"https://127.0.0.1:{port}/api/v1/state"
                state = httpx.get(url, timeout=1.0, verify=trusted)
            # With tokens the state is not ours to read (401): answering is all that is seen.
            connected = state.status_code != 200 or state.json()["rig_connected"]
            if connected and (not supervised or "supervisor: armed" in server.log_path.read_text()):
                return server  # supervised: up once the rig's loop runs and is watched
        except httpx.TransportError:
            pass
        if server.poll() is not None:
            raise AssertionError(server.log_path.read_text())
        time.sleep(0.05)
    server.kill()
    raise AssertionError(f"the server did not come up: {server.log_path.read_text()}")


def _announced(supervisor: subprocess.Popen, name: str) -> int:
    found = re.findall(rf"{name} process pid (\d+)", supervisor.log_path.read_text())
    assert found, supervisor.log_path.read_text()
    return int(found[-1])


def rig_pid(supervisor: subprocess.Popen) -> int:
    """The rig's process, as the supervisor announced it."""
    return _announced(supervisor, "rig")


def children(pid: int) -> list[int]:
    """A process's children, whichever of its threads started them (Linux)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(child) for child in (task / "children").read_text().split()]
    return found


def api_pid(supervisor: subprocess.Popen) -> int:
    """The API's process the supervisor started last."""
    return _announced(supervisor, "API")


def stop_server(server: subprocess.Popen) -> int:
    """SIGTERM, then SIGKILL if it has not exited within 30 s; the exit status."""
    if server.poll() is None:
        server.send_signal(signal.SIGTERM)
        try:
            return server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
    return server.wait(timeout=30)


def kill_9(server: subprocess.Popen) -> None:
    """As a power cut would: every process of the server at once, no shutdown of any kind (all
    stopped first, so that none sees another die and starts making safe)."""
    pids = [server.pid]
    if "supervisor:" in server.log_path.read_text():
        pids += [rig_pid(server), api_pid(server)]
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGSTOP)
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    server.wait(timeout=30)
