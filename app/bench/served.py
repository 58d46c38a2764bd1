"""The served system, as the benchmarks measure it: `helixlab serve` started as a user starts it
(the supervisor, the rig's process and the API's, on the wall clock) on a free loopback port,
its processes found by what the supervisor announced, its engine's rate read from outside."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

START_TIMEOUT_S = 180.0


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def wait_until(predicate: Callable[[], object], timeout_s: float, interval_s: float = 0.05) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError("timed out")
        time.sleep(interval_s)


@dataclass
class Served:
    supervisor: subprocess.Popen[bytes]
    port: int
    data_dir: Path
    log_path: Path

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}/api/v1"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def pid(self, name: str) -> int:
        """The last `rig` or `API` process the supervisor announced."""
        found = re.findall(rf"{name} process pid (\d+)", self.log())
        if not found:
            raise RuntimeError(self.log())
        return int(found[-1])

    def answers(self) -> bool:
        try:
            return httpx.get(f"{self.base}/state", timeout=1.0).status_code == 200
        except httpx.TransportError:
            return False

    def state(self) -> dict[str, object]:
        reply = httpx.get(f"{self.base}/state", timeout=10.0)
        reply.raise_for_status()
        state: dict[str, object] = reply.json()
        return state

    def frame(self) -> int:
        frame = self.state()["frame"]
        if not isinstance(frame, int):
            raise RuntimeError(f"GET /state gave frame {frame!r}")
        return frame

    def stop(self) -> str:
        """SIGTERM to the supervisor, as a service manager sends; its whole log."""
        if self.supervisor.poll() is None:
            self.supervisor.send_signal(signal.SIGTERM)
            try:
                self.supervisor.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.supervisor.kill()
                self.supervisor.wait()
        return self.log()


def start(directory: Path, config: Path | None = None, *, port: int | None = None) -> Served:
    """`helixlab serve` on the wall clock, supervised, answering; recorded in `directory`."""
    port = port or free_port()
    log_path = directory / "serve.log"
    command = [sys.executable, "-m", "app.cli", "serve", "--port", str(port)]
    command += ["--data-dir", str(directory / "data")]
    if config is not None:
        command += ["--config", str(config)]
    with log_path.open("ab") as log:
        supervisor = subprocess.Popen(command, stdout=log, stderr=log)
    served = Served(supervisor, port, directory / "data", log_path)
    try:
        wait_until(lambda: served.answers() or supervisor.poll() is not None, START_TIMEOUT_S)
    except RuntimeError:
        served.stop()
        raise
    if supervisor.poll() is not None:
        raise RuntimeError(f"helixlab serve ended at start:\n{served.log()}")
    return served


@contextmanager
def serving(config: Path | None = None) -> Iterator[Served]:
    """The served system in a scratch directory, past its start-up (whose late frames the wall
    clock lets catch up), stopped at the end."""
    with tempfile.TemporaryDirectory(prefix="helixlab-bench-served-") as scratch:
        served = start(Path(scratch), config)
        try:
            time.sleep(2.0)
            yield served
        finally:
            served.stop()


def frame_rate(served: Served, seconds: float) -> float:
    """The engine's frames per second over `seconds`, read from outside (`GET /state`)."""
    first_frame, first_s = served.frame(), time.perf_counter()
    time.sleep(seconds)
    return (served.frame() - first_frame) / (time.perf_counter() - first_s)


def resident_mb(pid: int) -> float:
    """A process's resident memory (Linux)."""
    pages = int(Path(f"/proc/{pid}/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6
