"""Benchmarks of the server: the engine's frame rate with 20 WebSocket clients reading telemetry
at 30 Hz against none, and `GET /state` latency. The simulated rig, paced at 30 fps, served by
uvicorn in a thread on a loopback port."""

from __future__ import annotations

import asyncio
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

from app.config import RigConfig
from app.server.api.app import create_app
from app.server.service import Service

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
            asyncio.create_task(_read_telemetry(url, done, counts, k)) for k in range(CLIENTS)
        ]
        while not stop.is_set():
            await asyncio.sleep(0.05)
        done.set()
        await asyncio.gather(*readers)

    asyncio.run(main())


def server_benchmarks(seconds: float) -> dict[str, Any]:
    with serving() as (service, port):
        alone_fps = frame_rate(service, seconds)
        stop, counts = threading.Event(), [0] * CLIENTS
        url = f"ws://127.0.0.1:{port}/api/v1/ws/telemetry"
        readers = threading.Thread(target=_clients, args=(url, stop, counts), daemon=True)
        readers.start()
        time.sleep(1.0)  # all connected
        received_before = sum(counts)
        crowded_fps = frame_rate(service, seconds)
        received = sum(counts) - received_before
        stop.set()
        readers.join(timeout=30)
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
        "server_ws_messages_per_client_s": received / CLIENTS / seconds,
        "server_state_latency_p50_ms": float(np.percentile(latencies_ms, 50)),
        "server_state_latency_p99_ms": float(np.percentile(latencies_ms, 99)),
    }
