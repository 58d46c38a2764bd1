"""How fast the outputs go safe when the server goes: `helixlab serve` (supervised, wall clock)
driving the output boxes of this process in ACOUSTIC, then killed with -9 (the supervisor makes
them safe) or sent SIGTERM (the server does). Times run from the signal to both outputs safe
(the generator's output off and 0 V on every coil channel), polled every millisecond; the
worst of the repeats is reported."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from simulators.output_boxes import OutputBoxes


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _wait(predicate: Callable[[], object], timeout_s: float, interval_s: float = 0.05) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError("timed out")
        time.sleep(interval_s)


def _answers(base: str) -> bool:
    try:
        return httpx.get(f"{base}/state", timeout=1.0).status_code == 200
    except httpx.TransportError:
        return False


def _in_acoustic(boxes: OutputBoxes, directory: Path) -> tuple[subprocess.Popen[bytes], Path]:
    """The supervisor, with its server hovering and the transducer on; its log file."""
    config, log_path = directory / "rig.toml", directory / "serve.log"
    config.write_text(boxes.rig_toml())
    port = _free_port()
    base = f"http://127.0.0.1:{port}/api/v1"
    command = [sys.executable, "-m", "app.cli", "serve", "--port", str(port)]
    command += ["--config", str(config), "--data-dir", str(directory / "data")]
    with log_path.open("ab") as log:
        supervisor = subprocess.Popen(command, stdout=log, stderr=log)
    _wait(lambda: _answers(base), timeout_s=120)
    with httpx.Client(base_url=base, timeout=10) as api:
        lock = {"X-Helixlab-Lock": api.post("/lock", json={}).json()["key"]}
        api.post("/start", headers=lock).raise_for_status()
        api.post("/acoustic/on", headers=lock).raise_for_status()
    _wait(lambda: boxes.generator.output.output_on and any(boxes.coils_v), timeout_s=10)
    return supervisor, log_path


def _server_pid(log_path: Path) -> int:
    """The last server the supervisors in this log announced."""
    found = re.findall(r"server pid (\d+)", log_path.read_text())
    if not found:
        raise RuntimeError(log_path.read_text())
    return int(found[-1])


def _time_to_safe_ms(boxes: OutputBoxes, pid: int, sent: signal.Signals, log_path: Path) -> float:
    started = time.monotonic()
    os.kill(pid, sent)
    try:
        _wait(lambda: boxes.safe, timeout_s=10, interval_s=0.001)
    except RuntimeError:  # a safety failure, not a slow run: say what the processes said
        log = log_path.read_text(errors="replace").splitlines()[-40:]
        raise RuntimeError(
            f"outputs not safe 10 s after {sent.name} (coils {boxes.coils_v}, generator on: "
            f"{boxes.generator.output.output_on}, amplifiers enabled: "
            f"{boxes.amplifiers_enabled}); the supervisor's log ends:\n" + "\n".join(log)
        ) from None
    return (time.monotonic() - started) * 1e3


def supervisor_benchmarks(repeats: int) -> dict[str, Any]:
    boxes = OutputBoxes()
    killed, stopped = [], []
    try:
        with tempfile.TemporaryDirectory(prefix="helixlab-bench-supervisor-") as scratch:
            for _ in range(repeats):
                supervisor, log_path = _in_acoustic(boxes, Path(scratch))
                server = _server_pid(log_path)
                killed.append(_time_to_safe_ms(boxes, server, signal.SIGKILL, log_path))
                supervisor.wait(timeout=30)
                supervisor, log_path = _in_acoustic(boxes, Path(scratch))
                stopped.append(_time_to_safe_ms(boxes, supervisor.pid, signal.SIGTERM, log_path))
                supervisor.wait(timeout=30)
    finally:
        boxes.close()
    return {
        "supervisor_outputs_off_ms": max(killed),  # goal ≤ 1000
        "sigterm_outputs_off_ms": max(stopped),  # goal ≤ 500
        "supervisor_repeats": repeats,
    }
