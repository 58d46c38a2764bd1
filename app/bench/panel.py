"""Benchmarks of the browser panel, in Debian's Chromium driven by Playwright against the
served system (`app.bench.served`) on the simulated rig at 30 fps: the video frames and plot
redraws one page sustains (its own counters, `window.helixlabPanel.stats`), and the engine's
frame rate with three panels open over none.
Without Chromium or Playwright the numbers are null and `panel_skipped` says why."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.bench.served import frame_rate, serving

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page, Playwright

CHROMIUM = Path("/usr/lib/chromium/chromium")  # the real binary: the /usr/bin wrapper misbehaves
PANELS = 3
STATS = "() => ({...window.helixlabPanel.stats})"


def panel_benchmarks(seconds: float) -> dict[str, Any]:
    try:
        from playwright.sync_api import sync_playwright  # a dev dependency
    except ImportError:
        return _skipped("playwright is not installed")
    if not CHROMIUM.exists():
        return _skipped(f"no Chromium at {CHROMIUM}")
    with serving() as served, sync_playwright() as playwright:
        alone_fps = frame_rate(served, seconds)
        browser = launch(playwright)
        try:
            page_rates = _rates(_open(browser, served.port), seconds)
            for _ in range(PANELS - 1):
                _open(browser, served.port)
            crowded_fps = frame_rate(served, seconds)
        finally:
            browser.close()
    return {
        "panel_fps": page_rates["videoFrames"],
        "panel_plot_redraws_per_s": page_rates["plotRedraws"],
        "server_engine_fps_3_panels": crowded_fps,
        "server_engine_fps_ratio_3_panels": crowded_fps / alone_fps,
    }


def launch(playwright: Playwright) -> Browser:
    """Debian's Chromium, headless, with nothing of its own on the network."""
    return playwright.chromium.launch(
        executable_path=str(CHROMIUM),
        args=["--disable-gpu", "--disable-background-networking", "--disable-component-update"],
    )


def _open(browser: Browser, port: int) -> Page:
    page = browser.new_context(viewport={"width": 1400, "height": 1000}).new_page()
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_function("window.helixlabPanel.stats.videoFrames > 10")
    return page


def _rates(page: Page, seconds: float) -> dict[str, float]:
    """The page's counters per second over `seconds`."""
    before = page.evaluate(STATS)
    started = time.perf_counter()
    time.sleep(seconds)
    after = page.evaluate(STATS)
    elapsed_s = time.perf_counter() - started
    return {k: (after[k] - before[k]) / elapsed_s for k in ("videoFrames", "plotRedraws")}


def _skipped(why: str) -> dict[str, Any]:
    return {
        "panel_fps": None,
        "panel_plot_redraws_per_s": None,
        "server_engine_fps_ratio_3_panels": None,
        "panel_skipped": why,
    }
