"""The supervisor's process: start the server as a child, read its heartbeat, and when it
dies or hangs, kill it and make the outputs safe through connections of its own.

A stop signal (SIGTERM, SIGINT, SIGHUP) is passed on to the server, which switches its
outputs off and exits; if it has not exited within `STOP_TIMEOUT_S`, it is killed like a hung
one. The server runs in a session of its own (a terminal's Ctrl-C reaches the supervisor
once, not both), and on Linux it is sent SIGTERM if the supervisor itself dies.
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

from app.config import RigConfig
from app.records.catalog import Catalog
from app.records.recovery import recover_runs
from app.supervisor.heartbeat import FD_VARIABLE, MESSAGE, HeartbeatMonitor
from app.supervisor.safe_outputs import make_outputs_safe, preload

STOP_TIMEOUT_S = 4.5  # then killed: with making safe, a stop signal ends both within 5 s
POLL_S = 0.01
READ_BYTES = 4096 * MESSAGE.size  # whole messages only (each write is one, atomic)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
PR_SET_PDEATHSIG = 1


def say(message: str) -> None:
    print(f"helixlab supervisor: {message}", file=sys.stderr, flush=True)


def supervise(server_command: Sequence[str], config: RigConfig, data_root: Path) -> int:
    """Run the server until it ends; its exit code, or 1 when it had to be made safe. Stop
    signals are only noted (and passed on) until the end: a second Ctrl-C cannot interrupt
    the making safe."""
    preload(config)
    received: list[int] = []

    def on_signal(number: int, frame: FrameType | None) -> None:
        received.append(number)

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    try:
        monitor = HeartbeatMonitor(config.supervisor.engine_timeout_s, STOP_TIMEOUT_S)
        child, cause = _run(server_command, monitor, received)
        code = child.returncode
        if cause is None and _orderly(code, monitor, received):
            return 0  # the server switched its outputs off before it exited
        if cause is None and not monitor.armed:
            return code  # it ended before the rig was up: outputs as assembled, zero and off
        return _make_safe(config, data_root, cause or _ending(code))
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def _run(
    server_command: Sequence[str], monitor: HeartbeatMonitor, received: list[int]
) -> tuple[subprocess.Popen[bytes], str | None]:
    """The server started and watched until it ended (or was killed, and why)."""
    read_end, write_end = os.pipe()
    try:
        child = subprocess.Popen(
            list(server_command),
            pass_fds=(write_end,),
            env={**os.environ, FD_VARIABLE: str(write_end)},
            start_new_session=True,
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        os.close(write_end)
        say(f"server pid {child.pid}; outputs are made safe if it dies or hangs")
        return child, _watch(child, read_end, monitor, received)
    finally:
        os.close(read_end)


def _watch(
    child: subprocess.Popen[bytes], beats: int, monitor: HeartbeatMonitor, received: list[int]
) -> str | None:
    """Until the child exits (None) or must be killed (why; it is killed and reaped)."""
    forwarded = False
    watching = [beats]
    while True:
        ready, _, _ = select.select(watching, [], [], POLL_S)
        if ready:
            data = os.read(beats, READ_BYTES)
            if data:
                monitor.receive(data, time.monotonic())
            else:
                watching = []  # the write end closed: the child is exiting or dead
        if received and not forwarded:
            child.send_signal(received[0])
            monitor.begin_stop(time.monotonic())
            forwarded = True
        if child.poll() is not None:
            return None
        cause = monitor.judge(time.monotonic())
        if cause is not None:
            child.kill()  # works on a stopped process too
            child.wait()
            return f"{cause}: killed by the supervisor"


def _orderly(code: int, monitor: HeartbeatMonitor, received: list[int]) -> bool:
    """Exited by itself, or stopped in order by the signal passed on (uvicorn re-raises it
    once it has shut down, so the exit status is that signal's)."""
    stopped = monitor.stopping_since_s is not None
    return code == 0 or (stopped and bool(received) and code == -received[0])


def _ending(code: int) -> str:
    if code < 0:
        return f"the server was killed by {signal.Signals(-code).name}"
    return f"the server exited with code {code}"


def _make_safe(config: RigConfig, data_root: Path, cause: str) -> int:
    started = time.monotonic()
    did = make_outputs_safe(config)
    took_ms = round((time.monotonic() - started) * 1e3)
    say(f"{cause}; made safe in {took_ms} ms: " + "; ".join(did))
    try:
        catalog = Catalog(data_root / "catalog.sqlite")
        try:
            runs = recover_runs(catalog, "supervisor", cause=cause, did=did, took_ms=took_ms)
        finally:
            catalog.close()
    except (OSError, sqlite3.Error) as error:  # a full disk: the next start recovers them
        say(f"could not mark the run interrupted: {error}")
        return 1
    if runs:
        say(f"marked interrupted: {', '.join(runs)}")
    return 1


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the supervisor dies (Linux's PR_SET_PDEATHSIG)."""
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
