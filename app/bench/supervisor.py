"""How fast the outputs go safe: the served system (`app.bench.served`) driving the output boxes
of this process (the simulated NI device behind gRPC, the 33220A behind SCPI) in ACOUSTIC,
then its rig's process killed with -9 (the supervisor makes them safe), the supervisor sent
SIGTERM (the rig does), or `POST /estop` (one message to the rig; its engine does). Times run
from the signal or the request to every output safe (the generator's output off, 0 V on every
coil channel, the amplifiers disabled; for the E-STOP, which leaves the rig in FAULT with the
amplifiers enabled at zero, the first two), polled every millisecond; the worst of the repeats
is reported."""

from __future__ import annotations

import functools
import os
import signal
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from app.bench.served import Served, start, wait_until
from simulators.output_boxes import OutputBoxes


def _in_acoustic(boxes: OutputBoxes, served: Served) -> None:
    """Hovering with the transducer on (after a reset, if an E-STOP left it in FAULT)."""
    with httpx.Client(base_url=served.base, timeout=10) as api:
        lock = {"X-Helixlab-Lock": api.post("/lock", json={"force": True}).json()["key"]}
        if api.get("/state").json()["mode"] == "FAULT":
            api.post("/reset", headers=lock).raise_for_status()
        api.post("/start", headers=lock).raise_for_status()
        api.post("/acoustic/on", headers=lock).raise_for_status()
    wait_until(lambda: boxes.generator.output.output_on and any(boxes.coils_v), timeout_s=10)


def _served_in_acoustic(boxes: OutputBoxes, directory: Path) -> Served:
    config = directory / "rig.toml"
    config.write_text(boxes.rig_toml())
    served = start(directory, config)
    _in_acoustic(boxes, served)
    return served


def _time_to_safe_ms(
    boxes: OutputBoxes,
    act: Callable[[], object],
    what: str,
    served: Served,
    safe: Callable[[], bool] | None = None,
) -> float:
    """From `act` to `safe()` (default: every output safe, the amplifiers disabled too)."""
    started = time.monotonic()
    act()
    try:
        wait_until(safe or (lambda: boxes.safe), timeout_s=10, interval_s=0.001)
    except RuntimeError:  # a safety failure, not a slow run: say what the processes said
        log = served.log().splitlines()[-40:]
        raise RuntimeError(
            f"outputs not safe 10 s after {what} (coils {boxes.coils_v}, generator on: "
            f"{boxes.generator.output.output_on}, amplifiers enabled: "
            f"{boxes.amplifiers_enabled}); the supervisor's log ends:\n" + "\n".join(log)
        ) from None
    return (time.monotonic() - started) * 1e3


def supervisor_benchmarks(repeats: int) -> dict[str, Any]:
    boxes = OutputBoxes()
    killed, stopped, stopped_by_request = [], [], []
    with tempfile.TemporaryDirectory(prefix="helixlab-bench-supervisor-") as scratch:
        directory = Path(scratch)
        served = _served_in_acoustic(boxes, directory)
        try:
            estop = functools.partial(httpx.post, f"{served.base}/estop", timeout=10)
            for _ in range(repeats):
                off = _time_to_safe_ms(boxes, estop, "POST /estop", served, lambda: boxes.off)
                stopped_by_request.append(off)
                _in_acoustic(boxes, served)
            for k in range(repeats):
                kill = functools.partial(os.kill, served.pid("rig"), signal.SIGKILL)
                killed.append(_time_to_safe_ms(boxes, kill, "kill -9 of the rig", served))
                served.supervisor.wait(timeout=30)
                served = _served_in_acoustic(boxes, directory)
                term = served.supervisor.terminate
                stopped.append(_time_to_safe_ms(boxes, term, "SIGTERM", served))
                served.supervisor.wait(timeout=30)
                if k < repeats - 1:
                    served = _served_in_acoustic(boxes, directory)
        finally:
            served.stop()
            boxes.close()
    return {
        "supervisor_outputs_off_ms": max(killed),  # goal ≤ 1000
        "sigterm_outputs_off_ms": max(stopped),  # goal ≤ 500
        "estop_latency_ms": max(stopped_by_request),  # request to every output safe
        "supervisor_repeats": repeats,
    }
