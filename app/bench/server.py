"""Benchmarks of the server: the engine's frame rate with 20 WebSocket clients reading telemetry
at 30 Hz against none (and with 50 clients plus 20 GET /state a second), `GET /state` latency,
and the growth of resident memory while idle after campaigns (a leak shows as MB/h). The
simulated rig, paced at 30 fps, served by uvicorn in a thread on a loopback port."""

from __future__ import annotations

import asyncio
import os
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import uvicorn
from websockets.asyncio.client import connect

from app.api_process.app import create_app
from app.campaigns.spec import Campaign
from app.client import Client
from app.config import RigConfig
from app.rig_process.service import Service

CLIENTS = 20


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@contextmanager
def serving() -> Iterator[tuple[Service, int]]:
    """The simulated rig at 30 fps, served by uvicorn in a thread on a free loopback port, past
    its start-up (whose late frames the wall clock lets catch up)."""
    port = _free_port()
    with tempfile.TemporaryDirectory() as data:
        service = Service(RigConfig(), Path(data))
        server = uvicorn.Server(
            uvicorn.Config(create_app(service), host="127.0.0.1", port=port, log_level="warning")
        )
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        while not server.started:
            time.sleep(0.05)
        time.sleep(2.0)
        try:
            yield service, port
        finally:
            server.should_exit = True
            thread.join(timeout=60)


def frame_rate(service: Service, seconds: float) -> float:
    start_frame, start_s = service.engine.frame, time.perf_counter()
    time.sleep(seconds)
    return (service.engine.frame - start_frame) / (time.perf_counter() - start_s)


async def _read_telemetry(url: str, stop: asyncio.Event, counts: list[int], k: int) -> None:
    async with connect(url, max_size=None) as ws:
        while not stop.is_set():
            try:
                await asyncio.wait_for(ws.recv(), timeout=1.0)
                counts[k] += 1
            except TimeoutError:
                continue


def _clients(url: str, stop: threading.Event, counts: list[int]) -> None:
    async def main() -> None:
        done = asyncio.Event()
        readers = [
            asyncio.create_task(_read_telemetry(url, done, counts, k)) for k in range(len(counts))
        ]
        while not stop.is_set():
            await asyncio.sleep(0.05)
        done.set()
        await asyncio.gather(*readers)

    asyncio.run(main())


def _requests(base: str, stop: threading.Event, per_s: float) -> None:
    """GET /state at `per_s` requests a second, until `stop`."""
    with httpx.Client(base_url=base) as http:
        while not stop.wait(1.0 / per_s):
            http.get("/state")


def crowded_frame_rate(
    port: int, service: Service, clients: int, per_s: float, seconds: float
) -> tuple[float, float]:
    """The engine's frame rate with `clients` telemetry readers and `per_s` GET /state a
    second, and the messages each reader got per second."""
    stop, counts = threading.Event(), [0] * clients
    url = f"ws://127.0.0.1:{port}/api/v1/ws/telemetry"
    load = [threading.Thread(target=_clients, args=(url, stop, counts), daemon=True)]
    if per_s:
        base = f"http://127.0.0.1:{port}/api/v1"
        load.append(threading.Thread(target=_requests, args=(base, stop, per_s), daemon=True))
    for thread in load:
        thread.start()
    time.sleep(1.0)  # all connected
    received_before = sum(counts)
    fps = frame_rate(service, seconds)
    received = sum(counts) - received_before
    stop.set()
    for thread in load:
        thread.join(timeout=30)
    return fps, received / clients / seconds


def resident_mb() -> float:
    """This process's resident memory (Linux)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def rss_growth_after_campaigns(port: int, campaigns: int, idle_s: float) -> float:
    """MB/h of resident memory while idle after `campaigns` short campaigns over HTTP."""
    with Client(f"http://127.0.0.1:{port}") as lab:
        lab.take_lock(holder="bench")
        steps = [{"action": "hover", "duration_s": 1.0}, {"action": "stop"}]
        for _ in range(campaigns):
            campaign = Campaign.model_validate({"name": "bench", "steps": steps})
            lab.wait_for_campaign(lab.submit_campaign(campaign), poll_s=0.2)
        lab.release_lock()
    time.sleep(1.0)
    before = resident_mb()
    time.sleep(idle_s)
    return (resident_mb() - before) / idle_s * 3600.0


def server_benchmarks(seconds: float) -> dict[str, Any]:
    with serving() as (service, port):
        alone_fps = frame_rate(service, seconds)
        crowded_fps, per_client = crowded_frame_rate(port, service, CLIENTS, 0.0, seconds)
        busy_fps, _ = crowded_frame_rate(port, service, 50, 20.0, seconds)
        growth = rss_growth_after_campaigns(port, campaigns=3, idle_s=seconds)
        latencies_ms = []
        with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1") as http:
            for _ in range(200):
                started = time.perf_counter()
                http.get("/state").raise_for_status()
                latencies_ms.append((time.perf_counter() - started) * 1e3)
    return {
        "server_engine_fps_no_clients": alone_fps,
        "server_engine_fps_20_ws_clients": crowded_fps,
        "server_engine_fps_ratio": crowded_fps / alone_fps,
        "server_ws_messages_per_client_s": per_client,
        "engine_fps_ratio_50_ws_clients_20_rps": busy_fps / alone_fps,
        "server_rss_growth_mb_per_h_after_campaigns": growth,
        "server_state_latency_p50_ms": float(np.percentile(latencies_ms, 50)),
        "server_state_latency_p99_ms": float(np.percentile(latencies_ms, 99)),
    }
