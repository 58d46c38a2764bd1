"""Steering beyond one target at the panel, in Chromium against `helixlab serve` on the wall
clock: a path drawn by shift-clicks, edited and followed; JOG from the keyboard and from a game
controller (the Gamepad API stubbed by the test), released every way an operator lets go; the
live numbers while hovering and during a push; and the transducer's frequency scan accepted into
the acoustic settings."""

import time

import httpx
import pytest
from playwright.sync_api import Page, expect

from app.config import RigConfig
from tests.polling import wait_for
from tests.scenarios.test_closed_loop import ACOUSTIC_RIG, hover_rate_hz
from tests.servers import REALTIME, free_port, start_server, stop_server
from tests.web.conftest import shoot, take_lock
from tests.web.test_panel import REACH_S, button, click_view_at, mode

pytestmark = REALTIME  # the panel's server on the wall clock

# The Gamepad API as the page sees it, with one standard-mapping controller the test moves.
GAMEPAD = """
window.__pad = { id: "test pad", index: 0, connected: true, mapping: "standard",
  axes: [0, 0, 0, 0], buttons: Array.from({ length: 17 }, () => ({ pressed: false, value: 0 })) };
navigator.getGamepads = () => [window.__pad];
"""


def hovering(api) -> None:
    """A script brings the swimmer into view and leaves the rig hovering, lock free."""
    script = take_lock(api)
    api.post(
        "/initialize", json={"target_mm": [9.0, 0.0, 0.0], "timeout_s": REACH_S}, headers=script
    )
    wait_for(lambda: api.get("/state").json()["mode"] == "START", timeout_s=REACH_S)
    api.request("DELETE", "/lock", headers=script)


def telemetry(page: Page, key: str):
    return page.evaluate(f"window.helixlabPanel.store.state.telemetry.{key}")


def test_the_operator_draws_a_path_edits_it_and_the_swimmer_follows_it(panels, rig, api):
    hovering(api)
    page = panels.open(rig)
    button(page, "Take lock").click()
    form = page.get_by_test_id("path-form")
    for x_mm, y_mm in ((9.0, 0.0), (9.5, 0.15), (10.0, 0.0), (10.5, 0.3)):
        page.keyboard.down("Shift")
        click_view_at(page, (x_mm, y_mm, 0.0), "xy")
        page.keyboard.up("Shift")
    rows = form.get_by_test_id("waypoints").locator("tbody tr")
    expect(rows).to_have_count(4)
    assert page.evaluate("window.helixlabPanel.store.state.target") is None  # not a target
    form.get_by_role("button", name="remove waypoint 4").click()  # edited before it is sent
    expect(rows).to_have_count(3)
    form.locator('input[name="waypoint_3_z_mm"]').fill("0.1")
    form.locator('input[name="waypoint_2_dwell_s"]').fill("0.5")
    form.locator('input[name="speed_mm_s"]').fill("0.4")
    mm_per_px = RigConfig().camera.mm_per_px
    typed = float(form.locator('input[name="waypoint_2_x_mm"]').input_value())
    assert abs(typed - 9.5) <= mm_per_px
    page.wait_for_function("window.helixlabPanel.stats.videoFrames > 3")
    shoot(page, "17-path-edited")
    button(page, "FOLLOW").click()
    expect(mode(page)).to_have_text("FOLLOW")
    path = wait_for(lambda: api.get("/state").json()["path"])
    assert [w["position_mm"][2] for w in path["waypoints"]] == [0.0, 0.0, 0.1]
    assert path["speed_mm_s"] == 0.4
    assert path["waypoints"][1]["dwell_s"] == 0.5
    expect(page.get_by_test_id("path-progress")).to_contain_text("waypoint")
    page.wait_for_function(
        "window.helixlabPanel.store.state.telemetry.path_progress.along_mm > 0.3"
    )
    shoot(page, "18-path-followed")
    expect(mode(page)).to_have_text("START", timeout=60_000)  # the path's end: hovering there
    assert api.get("/state").json()["path"] is None
    # a waypoint out of the channel: refused whole, and said; nothing moves
    form.locator('input[name="waypoint_3_y_mm"]').fill("2")
    button(page, "FOLLOW").click()
    expect(page.get_by_test_id("notice").last).to_contain_text("waypoint 3 of 3")
    assert api.get("/state").json()["mode"] == "START"


def test_the_operator_jogs_from_the_keyboard_and_letting_go_hovers(panels, rig, api):
    hovering(api)
    page = panels.open(rig)
    pad = page.get_by_test_id("jog-pad")
    expect(pad).to_contain_text("take the lock")
    button(page, "Take lock").click()
    expect(pad).to_contain_text("hold")
    pad.click()
    page.keyboard.down("ArrowRight")
    page.keyboard.down("PageUp")
    expect(mode(page)).to_have_text("JOG")
    # held: resent every 100 ms, the rig stays in JOG (waiting in Playwright, not in a sleep:
    # the guard's route handler must run for the page's requests to leave)
    page.wait_for_timeout(1_000)
    assert api.get("/state").json()["mode"] == "JOG"
    assert telemetry(page, "field.tilt_y") > 0.1  # ~10°: toward +y, at the maximum
    assert abs(telemetry(page, "field.tilt_z")) < 1e-3
    drive = api.get("/settings/coils").json()
    assert abs(telemetry(page, "field.frequency_hz")) == pytest.approx(drive["f_up_hz"], rel=1e-3)
    shoot(page, "19-jog-keyboard")
    page.keyboard.up("PageUp")
    page.keyboard.up("ArrowRight")  # all let go: START at once
    expect(mode(page)).to_have_text("START", timeout=2_000)
    expect(page.get_by_test_id("jog-state")).to_have_text("released")
    # focus lost while a key is held: released too
    pad.click()
    page.keyboard.down("ArrowUp")
    expect(mode(page)).to_have_text("JOG")
    page.get_by_test_id("video").click()
    expect(mode(page)).to_have_text("START", timeout=2_000)
    page.keyboard.up("ArrowUp")
    # the tab closed while a key is held: the rig's dead-man returns it to START by itself
    pad.click()
    page.keyboard.down("ArrowLeft")
    expect(mode(page)).to_have_text("JOG")
    page.context.close()
    closed = time.monotonic()
    wait_for(lambda: api.get("/state").json()["mode"] == "START", timeout_s=5)
    assert time.monotonic() - closed < 2.0


def test_the_operator_jogs_with_a_game_controllers_trigger_held(panels, rig, api):
    hovering(api)
    page = panels.open(rig, wait_live=False)
    page.add_init_script(GAMEPAD)
    page.reload()
    page.get_by_test_id("connection").filter(has_text="live").wait_for(timeout=30_000)
    button(page, "Take lock").click()
    expect(page.get_by_test_id("jog-pad")).to_contain_text("hold")
    page.evaluate("window.__pad.axes = [0, -1, 0, 0]")  # the left stick pushed up: +z
    page.wait_for_timeout(500)
    assert api.get("/state").json()["mode"] == "START"  # the sticks alone do nothing
    page.evaluate("window.__pad.buttons[7] = { pressed: true, value: 1 }")  # the dead-man
    expect(mode(page)).to_have_text("JOG")
    page.wait_for_timeout(500)
    assert telemetry(page, "field.tilt_z") > 0.1
    assert abs(telemetry(page, "field.tilt_y")) < 1e-3
    page.evaluate("window.__pad.buttons[7] = { pressed: false, value: 0 }")
    expect(mode(page)).to_have_text("START", timeout=2_000)


def test_the_live_numbers_show_the_velocity_while_hovering(panels, rig, api):
    hovering(api)
    page = panels.open(rig)
    velocity = page.get_by_test_id("live-velocity")
    expect(velocity).to_contain_text("±", timeout=10_000)
    expect(page.get_by_test_id("live-numbers")).to_contain_text("START")
    mean = float(velocity.inner_text().split("±")[0])
    assert abs(mean) < 0.1  # hovering where it is
    expect(page.get_by_test_id("live-delta-v")).to_have_count(0)  # not in ACOUSTIC


@pytest.fixture
def acoustic_rig(tmp_path):
    """A server whose transducer pushes measurably: a travelling wave in a thinner fluid, the
    twin's own hover rate; on the wall clock as `helixlab serve` runs."""
    config = RigConfig.model_validate(ACOUSTIC_RIG)
    f_hover = hover_rate_hz(config)
    path = tmp_path / "acoustic.toml"
    path.write_text(
        '[fluid]\nviscosity_pa_s = 0.2\n[transducer]\nwave = "travelling"\n'
        "[limits]\ntransducer_power_max_mw = 8000.0\n"
        f"[drive]\nf_hover_hz = {f_hover}\nf_up_hz = {f_hover + 5}\n"
    )
    port = free_port()
    server = start_server(tmp_path / "data", port, virtual_time=False, config=path)
    url = f"http://127.0.0.1:{port}"
    with httpx.Client(base_url=f"{url}/api/v1", timeout=15) as api:  # a continuous sine
        lock = take_lock(api)
        waveform = {"frequency_hz": 3.5e6, "amplitude_vpp": 0.03, "burst": None}
        assert api.put("/settings/acoustic", json=waveform, headers=lock).status_code == 200
        api.request("DELETE", "/lock", headers=lock)
    yield url
    stop_server(server)


def test_the_operator_scans_the_transducer_and_accepts_its_best_frequency(acoustic_rig, panels):
    # (the server first: its pages close before it stops)
    page = panels.open(acoustic_rig)
    button(page, "Take lock").click()
    page.locator('input[name="target_x_mm"]').fill("8")
    button(page, "INITIALIZE").click()
    expect(mode(page)).to_have_text("START", timeout=REACH_S * 1000)
    expect(page.get_by_test_id("live-velocity")).to_contain_text("±", timeout=10_000)
    button(page, "ACOUSTIC on").click()  # the live numbers of a push, as it happens
    expect(page.get_by_test_id("live-delta-v")).to_contain_text("±", timeout=15_000)
    measured = float(page.get_by_test_id("live-force").inner_text().split("±")[0])
    predicted = float(page.get_by_test_id("live-force-predicted").inner_text())
    assert measured == pytest.approx(predicted, rel=0.2)  # µN: Δv × R_xx against the twin's
    shoot(page, "21-live-numbers-acoustic")
    button(page, "ACOUSTIC off").click()
    expect(mode(page)).to_have_text("START")
    page.get_by_role("link", name="Settings").click()
    scan = page.get_by_test_id("scan-acoustic")
    scan.locator('input[name="scan_frequencies_mhz"]').fill("3.5, 3.0")
    scan.locator('input[name="scan_settle_s"]').fill("0.5")
    scan.locator('input[name="scan_measure_s"]').fill("2.5")
    scan.get_by_role("button", name="Scan the transducer").click()
    expect(page.get_by_test_id("scan-acoustic-progress")).to_contain_text("running")
    proposal = page.get_by_test_id("scan-acoustic-proposal")
    expect(proposal).to_be_visible(timeout=90_000)
    # the twin's chain of spheres resonates near 3.0 MHz: it pushes 14× harder there
    expect(page.get_by_test_id("proposed-frequency_mhz")).to_have_text("3")
    expect(proposal.locator("tbody tr")).to_have_count(2)
    shoot(page, "20-scan-acoustic")
    acoustic = page.get_by_test_id("settings-acoustic")
    expect(acoustic.locator('input[name="frequency_hz"]')).to_have_value("3500000")  # not yet
    proposal.get_by_role("button", name="Accept into the acoustic settings").click()
    expect(page.get_by_test_id("notice").last).to_contain_text("acoustic frequency set: 3 MHz")
    expect(acoustic.locator('input[name="frequency_hz"]')).to_have_value("3000000")
