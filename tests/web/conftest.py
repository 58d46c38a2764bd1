"""The panel in a real browser: Playwright driving Debian's Chromium against `helixlab serve`
on the simulated rig (wall clock, as an operator sees it), on a free loopback port.

Every page opened through `open_panel` is guarded: a request to any host but 127.0.0.1 is
aborted and collected, and so is every console error; both lists must be empty at the end.
Screenshots go to `.artifacts/panel/` for a person to look at.
"""

import contextlib
import os
import re
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlparse

import httpx
import pytest
from playwright.sync_api import Browser, ConsoleMessage, Page, Route, sync_playwright
from playwright.sync_api import Error as PlaywrightError

from app.bench.panel import CHROMIUM, launch
from tests import artifacts
from tests.servers import free_port, start_server, stop_server

ARTIFACTS = artifacts.ARTIFACTS / "panel"
# Chromium logs every non-2xx fetch as a console error; these are the API's refusals, which the
# panel explains on screen (the tests check that it does).
REFUSALS = re.compile(r"Failed to load resource: the server responded with a status of 4(09|22|23)")


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    if not CHROMIUM.exists():
        message = (
            f"Debian's Chromium is not installed ({CHROMIUM}); `make setup` as root installs it"
        )
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
    with sync_playwright() as playwright:
        browser = launch(playwright)
        yield browser
        browser.close()


class Guard:
    """What a page asked of other hosts, and what its console reported as errors."""

    def __init__(self) -> None:
        self.outside: list[str] = []
        self.errors: list[str] = []
        self.allowed: list[re.Pattern[str]] = [REFUSALS]

    def route(self, route: Route) -> None:
        url = route.request.url
        if url.startswith("data:") or urlparse(url).hostname == "127.0.0.1":
            route.continue_()
        else:
            self.outside.append(url)
            route.abort()

    def websocket(self, ws) -> None:
        if urlparse(ws.url).hostname != "127.0.0.1":
            self.outside.append(ws.url)

    def console(self, message: ConsoleMessage) -> None:
        if message.type == "error" and not any(p.search(message.text) for p in self.allowed):
            self.errors.append(message.text)

    def page_error(self, error) -> None:
        self.errors.append(f"uncaught: {error}")


class Panels:
    """Browser contexts (each a separate operator), each with its page and guard."""

    def __init__(self, browser: Browser) -> None:
        self.browser = browser
        self.opened: list[tuple[object, Guard]] = []

    def open(self, url: str, *, wait_live: bool = True, self_signed: bool = False) -> Page:
        """`self_signed`: the server's certificate is one the test made (trusted as such)."""
        context = self.browser.new_context(
            viewport={"width": 1400, "height": 1000},
            accept_downloads=True,
            ignore_https_errors=self_signed,
        )
        guard = Guard()
        context.route("**/*", guard.route)
        page = context.new_page()
        page.on("console", guard.console)
        page.on("pageerror", guard.page_error)
        page.on("websocket", guard.websocket)
        page.guard = guard
        page.goto(url)
        if wait_live:
            page.get_by_test_id("connection").filter(has_text="live").wait_for(timeout=30_000)
        self.opened.append((context, guard))
        return page

    def close(self) -> None:
        """Close every page (before its server stops: a page left open reconnects, and says so
        in its console)."""
        for context, _ in self.opened:
            with contextlib.suppress(PlaywrightError):  # closed already
                context.close()


@pytest.fixture
def panels(browser) -> Iterator[Panels]:
    opened = Panels(browser)
    yield opened
    opened.close()
    for _, guard in opened.opened:
        assert guard.outside == [], "the panel asked another host"
        assert guard.errors == [], "the console reported errors"


def shoot(page: Page, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.evaluate("window.scrollTo(0, 0)")  # the sticky strip is drawn where the view is
    page.screenshot(path=path, full_page=True)
    return path


@pytest.fixture(scope="session")
def rig(tmp_path_factory) -> Iterator[str]:
    """One server on the simulated rig for the panel tests, paced by the wall clock."""
    port = free_port()
    server = start_server(tmp_path_factory.mktemp("panel-data"), port, virtual_time=False)
    yield f"http://127.0.0.1:{port}"
    stop_server(server)


@pytest.fixture
def api(rig) -> Iterator[httpx.Client]:
    """The API as a script uses it, with a lock of its own; the rig is idle again afterwards."""
    with httpx.Client(base_url=f"{rig}/api/v1", timeout=15) as client:
        yield client
        for record in client.get("/campaigns", params={"limit": 200}).json()["campaigns"]:
            if record["status"] in ("queued", "running", "paused"):
                client.post(f"/campaigns/{record['id']}/abort")
        key = client.post("/lock", json={"force": True, "holder": "cleanup"}).json()["key"]
        headers = {"X-Helixlab-Lock": key}
        client.post("/stop", headers=headers)
        if client.get("/state").json()["mode"] == "FAULT":
            client.post("/reset", headers=headers)
        client.request("DELETE", "/lock", headers=headers)


def take_lock(api: httpx.Client) -> dict[str, str]:
    key = api.post("/lock", json={"force": True, "holder": "script"}).json()["key"]
    return {"X-Helixlab-Lock": key}
