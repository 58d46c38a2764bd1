"""The loop as it is served, across its processes (`app.bench.served`: supervised, on the wall
clock), with clients connected:

- `served_frames_lost_pct_143fps_3_ws_panels`: the thesis rig (143 fps) recording in START
  while three WebSocket clients each take video and telemetry; the frames the camera lost
  (gaps in the run's frame numbers), in % of the frames it made;
- `served_frames_lost_pct_143fps_chromium_panel`: the same with one Chromium panel open;
- `served_engine_fps_ratio_30fps_3_chromium_panels`: the default rig's frame rate with three
  Chromium panels open, over none;
- `rig_heartbeat_max_gap_ms_operator_flow_<rig>`: the longest gap between the rig's heartbeats
  (the supervisor's verdict) over a session in which an operator works — a panel open, `/docs`
  opened, the schema fetched three times, a recorded ACOUSTIC run and its report, a campaign
  queued and aborted — besides the measurements above, with the limit and the supervisor's
  trips (0 is the goal);
- `api_restart_s`: kill -9 of the API's process to an open panel live again;
- `rig_heartbeat_max_gap_ms_20_maximal_campaigns_thesis`: the thesis rig at 143 fps, a campaign
  running while 20 of the largest the API takes are uploaded and wait (each about 1 MB of text,
  long FOLLOW paths), then the queue cleared: the supervisor's verdict (goal < 50 ms).

Without Chromium, the panel's numbers are null and `processes_panel_skipped` says why.
"""

from __future__ import annotations

import asyncio
import csv
import json
import os
import re
import signal
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import httpx
from websockets.asyncio.client import connect

from app.bench.panel import CHROMIUM, launch
from app.bench.served import Served, frame_rate, start, wait_until
from app.campaigns.bounds import MAX_TEXT_CHARS
from app.protocol import MAX_WAYPOINTS
from app.rig_process.campaign_queue import CampaignQueue

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

THESIS_RIG = Path(__file__).resolve().parents[2] / "presets" / "rigs" / "thesis-rig.toml"
WS_CLIENTS = 3
VERDICT = re.compile(r"longest heartbeat gap (\d+) ms \(limit (\d+) ms\)")


def _lock(api: httpx.Client) -> dict[str, str]:
    return {"X-Helixlab-Lock": api.post("/lock", json={"force": True}).json()["key"]}


@contextmanager
def _served(
    config: Path | None, verdicts: dict[str, dict[str, int]], name: str
) -> Iterator[Served]:
    """The served system on `config`; once stopped, the supervisor's verdict on its heartbeat
    over the whole session, into `verdicts[name]`."""
    with tempfile.TemporaryDirectory(prefix="helixlab-bench-processes-") as scratch:
        served = start(Path(scratch), config)
        try:
            yield served
        finally:
            log = served.stop()
            gap_ms, limit_ms = (int(v) for v in VERDICT.findall(log)[-1])
            trips = log.count("killed by the supervisor")
            verdicts[name] = {"gap_ms": gap_ms, "limit_ms": limit_ms, "trips": trips}


def _frames_lost_pct(run_dir: Path) -> float:
    """Frames the camera made that the run has no row for (its numbers skipped), in %."""
    with (run_dir / "telemetry.csv").open(newline="") as table:
        frames = [int(row["frame"]) for row in csv.DictReader(table)]
    made = frames[-1] - frames[0] + 1
    return 100.0 * (made - len(frames)) / made


def _recorded_hover(served: Served, seconds: float, load: Any) -> float:
    """START, recording, for `seconds` with `load` running; the run's frames lost in %."""
    with httpx.Client(base_url=served.base, timeout=10) as api:
        lock = _lock(api)
        api.post("/start", headers=lock).raise_for_status()
        time.sleep(2.0)  # tracking settled, the clients connected
        api.post("/record", headers=lock).raise_for_status()
        run_id = _wait_for_run(api)
        with load():
            time.sleep(seconds)
        api.post("/stop", headers=lock).raise_for_status()
        wait_until(lambda: api.get(f"/runs/{run_id}").json()["status"] != "running", 30)
    return _frames_lost_pct(served.data_dir / "runs" / run_id)


def _wait_for_run(api: httpx.Client) -> str:
    found: list[str] = []

    def recording() -> bool:
        run = api.get("/state").json()["active_run"]
        if run:
            found.append(run)
        return bool(run)

    wait_until(recording, 30)
    return found[0]


@contextmanager
def _ws_clients(served: Served, clients: int) -> Iterator[None]:
    """`clients` clients, each with a video and a telemetry socket, reading as fast as they can."""
    stop = threading.Event()

    async def read(url: str) -> None:
        async with connect(url, max_size=None) as ws:
            while not stop.is_set():
                try:
                    await asyncio.wait_for(ws.recv(), timeout=0.5)
                except TimeoutError:
                    continue

    async def main() -> None:
        base = f"ws://127.0.0.1:{served.port}/api/v1/ws"
        urls = [f"{base}/{path}" for _ in range(clients) for path in ("video", "telemetry")]
        await asyncio.gather(*(read(url) for url in urls))

    thread = threading.Thread(target=lambda: asyncio.run(main()), daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=10)


def _open_panel(browser: Browser, served: Served) -> Page:
    page = browser.new_context(viewport={"width": 1400, "height": 1000}).new_page()
    page.goto(served.url)
    page.wait_for_function("window.helixlabPanel.stats.videoFrames > 10", timeout=60_000)
    return page


def _live(page: Page) -> bool:
    return bool(page.evaluate("window.helixlabPanel.store.state.connection === 'connected'"))


def _operator_flow(served: Served, browser: Browser | None) -> None:
    """What an operator does in a session, each step as the panel or a script does it."""
    if browser is not None:
        page = _open_panel(browser, served)
        page.goto(f"{served.url}/docs")
        page.wait_for_selector(".swagger-ui .opblock", timeout=60_000)
        page.goto(served.url)
    with httpx.Client(base_url=served.base, timeout=60) as api:
        for _ in range(3):
            httpx.get(f"{served.url}/openapi.json", timeout=60).raise_for_status()
        lock = _lock(api)
        api.post("/start", headers=lock).raise_for_status()
        api.post("/record", headers=lock).raise_for_status()
        run_id = _wait_for_run(api)
        api.post("/acoustic/on", headers=lock).raise_for_status()
        time.sleep(3.0)
        api.post("/acoustic/off", headers=lock).raise_for_status()
        time.sleep(1.0)
        api.post("/stop", headers=lock).raise_for_status()
        wait_until(lambda: api.get(f"/runs/{run_id}").json()["status"] != "running", 30)
        api.get(f"/runs/{run_id}/report").raise_for_status()
        campaign = {"steps": [{"action": "hover", "duration_s": 60}]}
        campaign_id = api.post("/campaigns", json=campaign, headers=lock).json()["id"]
        wait_until(lambda: api.get("/state").json()["active_campaign"] == campaign_id, 30)
        api.post(f"/campaigns/{campaign_id}/abort", headers=lock).raise_for_status()


def api_restart_s(browser: Browser, served: Served) -> float:
    """kill -9 of the API to an open panel live again (it reconnects by itself)."""
    page = _open_panel(browser, served)
    killed_at = time.monotonic()
    os.kill(served.pid("API"), signal.SIGKILL)
    wait_until(lambda: not _live(page), 10, interval_s=0.01)
    wait_until(lambda: _live(page), 60, interval_s=0.01)
    restarted_s = time.monotonic() - killed_at
    page.context.close()
    return restarted_s


@contextmanager
def _panel(browser: Browser | None, served: Served) -> Iterator[None]:
    page = None if browser is None else _open_panel(browser, served)
    try:
        yield
    finally:
        if page is not None:
            page.context.close()


@contextmanager
def _chromium() -> Iterator[tuple[Browser | None, str | None]]:
    """Debian's Chromium through Playwright, or None and why not."""
    try:
        from playwright.sync_api import sync_playwright  # a dev dependency
    except ImportError:
        yield None, "playwright is not installed"
        return
    if not CHROMIUM.exists():
        yield None, f"no Chromium at {CHROMIUM}"
        return
    with sync_playwright() as playwright:
        browser = launch(playwright)
        try:
            yield browser, None
        finally:
            browser.close()


def maximal_campaign(name: str) -> dict[str, Any]:
    """As large a campaign as the API takes (its text just under `MAX_TEXT_CHARS`): FOLLOW
    steps of `MAX_WAYPOINTS` waypoints each, inside the thesis rig's channel and view."""
    path = [
        {"position_mm": [round(8.0 + 0.005 * k, 3), 0.0, round(0.1 * ((k % 5) - 2), 3)]}
        for k in range(MAX_WAYPOINTS)
    ]
    step = {"action": "follow", "waypoints": path, "speed_mm_s": 0.25}
    steps = (MAX_TEXT_CHARS - 1_000) // len(json.dumps(step))
    return {"name": name, "steps": [step] * steps}


def maximal_queue_gap_ms() -> int:
    """The longest heartbeat gap of the thesis rig while 20 maximal campaigns are uploaded and
    wait behind a running one, and the queue is cleared."""
    verdicts: dict[str, dict[str, int]] = {}
    with (
        _served(THESIS_RIG, verdicts, "campaigns") as served,
        httpx.Client(base_url=served.base, timeout=60) as api,
    ):
        lock = _lock(api)
        running = {"steps": [{"action": "hover", "duration_s": 600}]}
        api.post("/campaigns", json=running, headers=lock).raise_for_status()
        for k in range(CampaignQueue.MAX_WAITING):
            reply = api.post("/campaigns", json=maximal_campaign(f"maximal {k}"), headers=lock)
            reply.raise_for_status()
        api.delete("/campaigns", headers=lock).raise_for_status()
        api.post("/stop", headers=lock)
    return verdicts["campaigns"]["gap_ms"]


def process_benchmarks(seconds: float) -> dict[str, Any]:
    """Two sessions, one per rig, each ending in the supervisor's verdict on all it did."""
    results: dict[str, Any] = {}
    verdicts: dict[str, dict[str, int]] = {}
    with _chromium() as (browser, skipped):
        if browser is None:
            results["processes_panel_skipped"] = skipped
        with _served(THESIS_RIG, verdicts, "thesis") as served:
            results["served_frames_lost_pct_143fps_3_ws_panels"] = _recorded_hover(
                served, seconds, lambda: _ws_clients(served, WS_CLIENTS)
            )
            results["served_frames_lost_pct_143fps_chromium_panel"] = (
                None
                if browser is None
                else _recorded_hover(served, seconds, lambda: _panel(browser, served))
            )
            _operator_flow(served, browser)
        with _served(None, verdicts, "default") as served:
            ratio = None
            if browser is not None:
                time.sleep(2.0)
                alone_fps = frame_rate(served, seconds)
                with _panel(browser, served), _panel(browser, served), _panel(browser, served):
                    ratio = frame_rate(served, seconds) / alone_fps
            results["served_engine_fps_ratio_30fps_3_chromium_panels"] = ratio
            _operator_flow(served, browser)
            results["api_restart_s"] = None if browser is None else api_restart_s(browser, served)
    results["rig_heartbeat_max_gap_ms_20_maximal_campaigns_thesis"] = maximal_queue_gap_ms()
    for name, verdict in verdicts.items():
        results[f"rig_heartbeat_max_gap_ms_operator_flow_{name}"] = verdict["gap_ms"]
        results[f"rig_heartbeat_limit_ms_{name}"] = verdict["limit_ms"]
        results[f"supervisor_trips_operator_flow_{name}"] = verdict["trips"]
    return results
