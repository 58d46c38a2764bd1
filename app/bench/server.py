"""Benchmarks of the server as it is served (`app.bench.served`: the supervisor, the rig's
process and the API's, on the wall clock): the engine's frame rate with 20 WebSocket clients
reading telemetry against none (and with 50 clients plus 20 GET /state a second), `GET /state`
latency, and the growth of the rig's and the API's resident memory while idle after campaigns
(a leak shows as MB/h). The simulated rig at 30 fps."""

from __future__ import annotations

import asyncio
import threading
import time
from typing import Any

import httpx
import numpy as np
from websockets.asyncio.client import connect

from app.bench.served import Served, frame_rate, resident_mb, serving
from app.campaigns.spec import Campaign
from app.client import Client

CLIENTS = 20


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
    served: Served, clients: int, per_s: float, seconds: float
) -> tuple[float, float]:
    """The engine's frame rate with `clients` telemetry readers and `per_s` GET /state a
    second, and the messages each reader got per second."""
    stop, counts = threading.Event(), [0] * clients
    url = f"ws://127.0.0.1:{served.port}/api/v1/ws/telemetry?max_fps=1000"
    load = [threading.Thread(target=_clients, args=(url, stop, counts), daemon=True)]
    if per_s:
        load.append(
            threading.Thread(target=_requests, args=(served.base, stop, per_s), daemon=True)
        )
    for thread in load:
        thread.start()
    time.sleep(1.0)  # all connected
    received_before = sum(counts)
    fps = frame_rate(served, seconds)
    received = sum(counts) - received_before
    stop.set()
    for thread in load:
        thread.join(timeout=30)
    return fps, received / clients / seconds


def rss_growth_after_campaigns(served: Served, campaigns: int, idle_s: float) -> dict[str, float]:
    """MB/h of the rig's and the API's resident memory while idle after `campaigns` short
    campaigns over HTTP."""
    with Client(served.url) as lab:
        lab.take_lock(holder="bench")
        steps = [{"action": "hover", "duration_s": 1.0}, {"action": "stop"}]
        for _ in range(campaigns):
            campaign = Campaign.model_validate({"name": "bench", "steps": steps})
            lab.wait_for_campaign(lab.submit_campaign(campaign), poll_s=0.2)
        lab.release_lock()
    time.sleep(1.0)
    pids = {"rig": served.pid("rig"), "api": served.pid("API")}
    before = {name: resident_mb(pid) for name, pid in pids.items()}
    time.sleep(idle_s)
    return {name: (resident_mb(pid) - before[name]) / idle_s * 3600.0 for name, pid in pids.items()}


def server_benchmarks(seconds: float) -> dict[str, Any]:
    with serving() as served:
        alone_fps = frame_rate(served, seconds)
        crowded_fps, per_client = crowded_frame_rate(served, CLIENTS, 0.0, seconds)
        busy_fps, _ = crowded_frame_rate(served, 50, 20.0, seconds)
        growth = rss_growth_after_campaigns(served, campaigns=3, idle_s=seconds)
        latencies_ms = []
        with httpx.Client(base_url=served.base) as http:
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
        "server_rss_growth_mb_per_h_after_campaigns": growth["rig"],
        "api_rss_growth_mb_per_h_after_campaigns": growth["api"],
        "server_state_latency_p50_ms": float(np.percentile(latencies_ms, 50)),
        "server_state_latency_p99_ms": float(np.percentile(latencies_ms, 99)),
    }
