"""`helixlab serve` as a process on a free loopback port, for the tests that need a real server
(kill -9, SIGTERM, the browser panel). Started as a user starts it; stopped by its PID.

Without a supervisor unless asked (`supervised=True`): most tests are about the server
itself, and one process fewer starts faster on two cores."""

import re
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import httpx

from tests.console import HELIXLAB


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
    supervised: bool = False,
) -> subprocess.Popen:
    """The server, once it answers (AssertionError with its log otherwise). Its stderr goes to a
    file, `server.log_path`, not a pipe: a pipe nobody reads would block a chatty server.
    Supervised, the process returned is the supervisor's; `server_pid(it)` is the server's."""
    arguments = ["serve", "--data-dir", str(data_dir), "--port", str(port)]
    if virtual_time:
        arguments.append("--virtual-time")
    if not supervised:
        arguments.append("--no-supervisor")
    if config is not None:
        arguments += ["--config", str(config)]
    with tempfile.NamedTemporaryFile(prefix="helixlab-serve-", suffix=".log", delete=False) as log:
        server = subprocess.Popen([str(HELIXLAB), *arguments], stdout=log, stderr=log)
    server.log_path = Path(log.name)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            httpx.get(f"http://127.0.0.1:{port}/", timeout=1.0)
            return server
        except httpx.TransportError:
            if server.poll() is not None:
                raise AssertionError(server.log_path.read_text()) from None
            time.sleep(0.2)
    server.kill()
    raise AssertionError("the server did not come up")


def server_pid(supervisor: subprocess.Popen) -> int:
    """The supervised server's PID, as the supervisor announced it."""
    found = re.search(r"server pid (\d+)", supervisor.log_path.read_text())
    assert found, supervisor.log_path.read_text()
    return int(found.group(1))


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
    """As an OOM kill or a power cut would: no shutdown of any kind."""
    server.send_signal(signal.SIGKILL)
    server.wait(timeout=30)
