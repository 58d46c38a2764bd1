"""An operator at the panel: the whole experiment, E-STOP, two operators, a server that dies,
and campaigns, in Chromium against a live server on the simulated rig."""

import csv
import time

import httpx
import numpy as np
import pytest
from playwright.sync_api import Page, expect

from app.config import RigConfig
from app.rig import camera_layout
from tests.polling import wait_for
from tests.servers import REALTIME
from tests.web.conftest import shoot, take_lock

pytestmark = REALTIME  # the panel's server on the wall clock

REACH_S = 90  # INITIALIZE from a swimmer lying in the channel: 1–11 s on the twin


def mode(page: Page):
    return page.get_by_test_id("mode")


def button(page: Page, name: str):
    return page.get_by_role("button", name=name, exact=True)


def click_view_at(page: Page, position_mm, view: str) -> None:
    """Click the video where the simulated camera draws `position_mm` in `view` (its own map)."""
    layout = camera_layout(RigConfig())
    ((column, row),) = layout.to_pixels(np.array([position_mm]) * 1e-3, view)
    canvas = page.get_by_test_id("video")
    page.wait_for_function("window.helixlabPanel.stats.videoFrames > 0")
    box = canvas.bounding_box()
    scale = box["width"] / layout.width_px
    canvas.click(position={"x": (column + 0.5) * scale, "y": (row + 0.5) * scale})


def target_inputs(page: Page) -> list[float]:
    return [float(page.locator(f'input[name="target_{a}_mm"]').input_value()) for a in "xyz"]


def test_an_operator_runs_the_whole_experiment_from_the_panel(panels, rig, api, tmp_path):
    page = panels.open(rig)
    shoot(page, "01-idle-read-only")
    expect(page.get_by_test_id("readonly")).to_contain_text("take the lock")
    expect(button(page, "INITIALIZE")).to_be_disabled()

    button(page, "Take lock").click()
    expect(page.get_by_test_id("lock")).to_contain_text("you")
    expect(page.get_by_test_id("readonly")).to_have_count(0)

    click_view_at(page, (9.0, 0.2, 0.0), "xy")  # x–y view: sets x and y
    click_view_at(page, (9.0, 0.2, -0.1), "xz")  # x–z view: sets x and z
    x_mm, y_mm, z_mm = target_inputs(page)
    mm_per_px = RigConfig().camera.mm_per_px
    assert abs(x_mm - 9.0) <= mm_per_px
    assert abs(y_mm - 0.2) <= mm_per_px
    assert abs(z_mm + 0.1) <= mm_per_px
    page.locator('input[name="target_y_mm"]').fill("0")
    page.locator('input[name="target_z_mm"]').fill("0")
    button(page, "INITIALIZE").click()
    expect(mode(page)).to_have_text("INITIALIZE")
    shoot(page, "02-initialize")
    expect(mode(page)).to_have_text("START", timeout=REACH_S * 1000)
    expect(page.get_by_test_id("run")).not_to_contain_text("none")
    shoot(page, "03-start-hovering")

    page.get_by_role("link", name="Settings").click()
    acoustic = page.get_by_test_id("settings-acoustic")
    amplitude = acoustic.locator('input[name="amplitude_vpp"]')
    amplitude.fill("0.5")  # 281 Vpp at the transducer: beyond its limits
    expect(acoustic.get_by_test_id("preview-verdict")).to_contain_text("refused")
    expect(acoustic).to_contain_text("unsaved")
    acoustic.get_by_role("button", name="Apply").click()
    refusal = acoustic.get_by_test_id("field-error")
    expect(refusal).to_contain_text("limit")
    expect(refusal).to_contain_text("maximum")
    shoot(page, "04-unsafe-acoustic-refused")
    assert api.get("/settings/acoustic").json()["amplitude_vpp"] == pytest.approx(0.1)

    amplitude.fill("0.12")
    expect(acoustic.get_by_test_id("preview-verdict")).to_contain_text("within every limit")
    acoustic.get_by_role("button", name="Apply").click()
    expect(acoustic.get_by_test_id("settings-message")).to_have_text("applied")
    assert api.get("/settings/acoustic").json()["amplitude_vpp"] == pytest.approx(0.12)

    page.get_by_role("link", name="Live").click()
    button(page, "ACOUSTIC on").click()
    expect(mode(page)).to_have_text("ACOUSTIC")
    time.sleep(1.5)  # a little acoustic time on the plots
    shoot(page, "05-acoustic")
    button(page, "ACOUSTIC off").click()
    expect(mode(page)).to_have_text("START")
    page.once("dialog", lambda dialog: dialog.accept())  # a run is recording: STOP confirms
    button(page, "STOP").click()
    expect(mode(page)).to_have_text("IDLE")
    expect(page.get_by_test_id("run")).to_contain_text("none")
    page.get_by_test_id("events-filter").select_option("mode")
    kinds = page.get_by_test_id("events").locator("tbody tr td:nth-child(3)")
    expect(kinds.first).to_have_text("mode")
    assert set(kinds.all_inner_texts()) == {"mode"}

    page.get_by_role("link", name="Runs").click()
    row = page.get_by_test_id("runs").locator("tbody tr").first
    expect(row).to_contain_text("completed")
    row.get_by_role("link").click()
    run = page.get_by_test_id("run")
    expect(run.get_by_test_id("run-events")).to_contain_text("ACOUSTIC")
    expect(run.get_by_test_id("run-plot").locator("canvas")).to_have_count(1)
    shoot(page, "06-run")
    with page.expect_download() as download:
        run.get_by_role("link", name="telemetry.csv").click()
    saved = tmp_path / "telemetry.csv"
    download.value.save_as(saved)
    rows = list(csv.DictReader(saved.open()))
    assert len(rows) > 30
    assert {"ACOUSTIC", "START"} <= {r["mode"] for r in rows}

    report = run.get_by_test_id("run-report")
    report.get_by_role("button", name="Make the report").click()
    link = report.get_by_role("link", name="Open report.html")
    expect(link).to_be_visible(timeout=30_000)
    expect(report.get_by_test_id("report-windows").locator("tbody tr")).to_have_count(1)
    opened = page.request.get(rig + link.get_attribute("href"))
    assert opened.ok
    assert "ACOUSTIC windows" in opened.text()
    (window,) = api.get(f"/runs/{page.url.split('/')[-1]}/report").json()["acoustic_windows"]
    # a window of 1.5–2.5 s (clicks take their time): Δv, or why not (too short for it)
    assert window["delta_v_mm_s"] is not None or any(
        "shorter than" in note for note in window["not_computed"]
    )
    shoot(page, "16-run-report")


@pytest.mark.parametrize("where", ["INITIALIZE", "START", "ACOUSTIC"])
def test_e_stop_latches_a_fault_with_its_cause_within_a_second(panels, rig, api, where):
    page = panels.open(rig)  # no lock: E-STOP needs none
    headers = take_lock(api)
    api.post("/initialize", json={"target_mm": [9.0, 0, 0]}, headers=headers).raise_for_status()
    if where != "INITIALIZE":
        wait_for(lambda: api.get("/state").json()["mode"] == "START", timeout_s=REACH_S)
    if where == "ACOUSTIC":
        api.post("/acoustic/on", headers=headers).raise_for_status()
    expect(mode(page)).to_have_text(where)
    button(page, "E-STOP").click()
    expect(mode(page)).to_have_text("FAULT", timeout=1000)
    expect(page.get_by_test_id("fault")).to_contain_text("emergency stop", timeout=1000)
    shoot(page, f"07-estop-from-{where.lower()}")
    state = api.get("/state").json()
    assert state["mode"] == "FAULT"
    assert state["allowed"] == ["stop", "reset"]


def test_e_stop_is_reachable_by_keyboard(panels, rig, api):
    page = panels.open(rig)
    estop = page.get_by_test_id("estop")
    for _ in range(40):  # Tab until the button has the focus
        if estop.evaluate("element => element === document.activeElement"):
            break
        page.keyboard.press("Tab")
    else:
        pytest.fail("Tab never reached E-STOP")
    page.keyboard.press("Enter")
    expect(mode(page)).to_have_text("FAULT")


def test_the_lock_holder_controls_and_another_operator_watches(panels, rig, api):
    holder, watcher = panels.open(rig), panels.open(rig)
    button(holder, "Take lock").click()
    expect(holder.get_by_test_id("lock")).to_contain_text("you")
    expect(watcher.get_by_test_id("lock")).to_contain_text("lock: panel since")
    expect(watcher.get_by_test_id("readonly")).to_contain_text("take the lock")
    expect(button(watcher, "INITIALIZE")).to_be_disabled()
    expect(button(watcher, "Force take…")).to_be_enabled()
    button(holder, "INITIALIZE").click()
    expect(mode(watcher)).to_have_text("INITIALIZE")  # the watcher's view is live
    expect(button(watcher, "STOP")).to_be_disabled()
    shoot(watcher, "08-watcher-read-only")

    watcher.once("dialog", lambda dialog: dialog.accept())
    button(watcher, "Force take…").click()
    expect(watcher.get_by_test_id("lock")).to_contain_text("you")
    expect(holder.get_by_test_id("lock")).not_to_contain_text("you", timeout=5000)
    expect(button(holder, "STOP")).to_be_disabled()
    events = watcher.get_by_test_id("events")
    expect(events).to_contain_text("lock_forced")


CAMPAIGN = """
name = "from the panel"
[[steps]]
action = "initialize"
target_mm = [9.0, 0.0, 0.0]
timeout_s = 90
[[steps]]
action = "hover"
duration_s = 60
[[steps]]
action = "hover"
duration_s = 60
"""


def test_a_campaign_from_the_panel_runs_pauses_resumes_and_aborts(panels, rig, api):
    page = panels.open(rig)
    page.get_by_role("link", name="Campaigns").click()
    expect(page.get_by_test_id("campaign-submit").locator("textarea")).to_be_disabled()
    button(page, "Take lock").click()  # queueing is control
    form = page.get_by_test_id("campaign-submit")
    form.locator("textarea").fill("steps = [ { action = 'levitate' } ]")
    form.get_by_role("button", name="Submit").click()
    expect(page.get_by_test_id("notice").last).to_contain_text("steps")  # refused, and why
    page.get_by_role("button", name="Dismiss").last.click()

    form.locator("textarea").fill(CAMPAIGN)
    form.get_by_role("button", name="Submit").click()
    queue = page.get_by_test_id("campaign-queue")
    expect(queue).to_contain_text("running", timeout=10_000)
    expect(queue).to_contain_text("of 3")
    expect(queue).to_contain_text("initialize")
    expect(mode(page)).to_have_text("INITIALIZE")
    shoot(page, "09-campaign-running")
    queue.get_by_role("button", name="Pause").click()
    expect(queue).to_contain_text("paused")
    queue.get_by_role("button", name="Resume").click()
    expect(queue).to_contain_text("running")
    page.once("dialog", lambda dialog: dialog.accept())
    queue.get_by_role("button", name="Abort…").click()
    history = page.get_by_test_id("campaign-history")
    expect(history).to_contain_text("aborted", timeout=30_000)
    expect(history).to_contain_text("from the panel")
    shoot(page, "10-campaign-aborted")
    expect(mode(page)).to_have_text("IDLE")


def test_the_operator_calibrates_the_hover_rate_and_accepts_it_into_the_presets(panels, rig, api):
    presets = api.get("/settings/coils").json()
    script = take_lock(api)  # a script brings the swimmer into view, then leaves the rig
    api.post(
        "/initialize", json={"target_mm": [9.0, 0.0, 0.0], "timeout_s": REACH_S}, headers=script
    )
    wait_for(lambda: api.get("/state").json()["mode"] == "START", timeout_s=REACH_S)
    api.request("DELETE", "/lock", headers=script)
    page = panels.open(rig)
    page.get_by_role("link", name="Settings").click()
    section = page.get_by_test_id("calibrate-hover")
    expect(section.get_by_role("button", name="Calibrate hover")).to_be_disabled()
    button(page, "Take lock").click()
    section.locator('input[name="settle_s"]').fill("0.3")
    section.locator('input[name="measure_s"]').fill("0.6")
    section.get_by_role("button", name="Calibrate hover").click()
    expect(page.get_by_test_id("calibrate-hover-progress")).to_contain_text("running")
    proposal = page.get_by_test_id("calibrate-hover-proposal")
    expect(proposal).to_be_visible(timeout=REACH_S * 1000)
    proposed = float(page.get_by_test_id("proposed-f_hover_hz").inner_text())
    assert api.get("/settings/coils").json()["f_hover_hz"] == presets["f_hover_hz"]  # not yet
    shoot(page, "15-calibrate-hover")
    proposal.get_by_role("button", name="Accept into the coil presets").click()
    expect(page.get_by_test_id("notice").last).to_contain_text("coil presets set")
    accepted = api.get("/settings/coils").json()["f_hover_hz"]
    assert accepted == pytest.approx(proposed, rel=1e-3)
    assert abs(accepted - presets["f_hover_hz"]) < 0.3  # the twin's fluid is the preset's
    expect(page.locator('input[name="f_hover_hz"]')).to_have_value(str(accepted))
    api.put("/settings/coils", json=presets, headers=take_lock(api))  # for the tests after


def test_video_pauses_while_the_tab_is_hidden_and_plots_keep_a_bounded_window(panels, rig, api):
    page = panels.open(rig)
    page.wait_for_function("window.helixlabPanel.stats.videoFrames > 5")
    page.evaluate(
        """() => {
        Object.defineProperty(document, "hidden", { value: true, configurable: true });
        document.dispatchEvent(new Event("visibilitychange"));
    }"""
    )
    expect(page.get_by_test_id("video").locator("xpath=..")).to_contain_text("paused")
    time.sleep(0.5)  # a frame already on its way may still be drawn
    paused_at = page.evaluate("window.helixlabPanel.stats.videoFrames")
    time.sleep(1.0)
    assert page.evaluate("window.helixlabPanel.stats.videoFrames") == paused_at
    page.evaluate(
        """() => {
        Object.defineProperty(document, "hidden", { value: false, configurable: true });
        document.dispatchEvent(new Event("visibilitychange"));
    }"""
    )
    page.wait_for_function(f"window.helixlabPanel.stats.videoFrames > {paused_at + 5}")
    # the plots' window keeps the last `windowS` seconds only, whatever the rate
    kept = page.evaluate(
        """async () => {
        const { Window } = await import("/panel/plots.js");
        const window = new Window(2, 1.0);
        for (let k = 0; k <= 1000; k++) window.push([k * 0.01, k]);
        return [window.data[0].length, window.data[0][0], window.data[1].at(-1)];
    }"""
    )
    assert kept[0] == 101  # 9.00–10.00 s, at 100 Hz
    assert kept[1] == pytest.approx(9.0)
    assert kept[2] == 1000


def test_the_operator_learns_the_swimmer_sees_its_outline_and_applies_the_filters(panels, rig, api):
    """ "Learn this swimmer", a click on it: its outline in both views over the video, the
    filters measured; nothing changes until "Apply", which goes through PUT /settings/vision."""
    vision = api.get("/settings/vision").json()
    script = take_lock(api)  # a script brings the swimmer into view, then leaves the rig
    api.post(
        "/initialize", json={"target_mm": [9.0, 0.0, 0.0], "timeout_s": REACH_S}, headers=script
    )
    wait_for(lambda: api.get("/state").json()["mode"] == "START", timeout_s=REACH_S)
    refused = httpx.post(f"{rig}/api/v1/vision/learn", json={}, timeout=15)
    assert refused.status_code == 423  # the lock's holder only
    api.request("DELETE", "/lock", headers=script)
    page = panels.open(rig)
    learn = page.get_by_test_id("learn-swimmer")
    expect(learn.get_by_role("button", name="Learn this swimmer")).to_be_disabled()
    button(page, "Take lock").click()
    learn.get_by_role("button", name="Learn this swimmer").click()
    expect(learn).to_contain_text("click the swimmer")
    seen = api.get("/state").json()["estimate"]
    click_view_at(page, (seen["x_mm"], seen["y_mm"], seen["z_mm"]), "xy")
    proposal = page.get_by_test_id("learn-proposal")
    expect(proposal).to_be_visible(timeout=10_000)
    learned = page.evaluate("window.helixlabPanel.store.state.learn.proposal")
    assert sorted(s["view"] for s in learned["seen"]) == ["xy", "xz"]
    layout = camera_layout(RigConfig())
    for s in learned["seen"]:  # each outline around the swimmer, in its own view's region
        region = layout.region(s["view"])
        points = np.concatenate([np.array(piece) for piece in s["outline_px"]])
        assert np.all((points[:, 1] >= region.y) & (points[:, 1] < region.y + region.height))
        ((column, _),) = layout.to_pixels(np.array([[seen["x_mm"], 0, 0]]) * 1e-3, s["view"])
        assert points[:, 0].min() < column < points[:, 0].max()
    minor, major = learned["vision"]["minor_axis_px"], learned["vision"]["major_axis_px"]
    expect(page.get_by_test_id("learned-filters")).to_contain_text(f"{major[0]:.4g}")
    page.wait_for_function("window.helixlabPanel.stats.videoFrames > 3")
    shoot(page, "16-learn-swimmer")
    assert api.get("/settings/vision").json() == vision  # not yet
    proposal.get_by_role("button", name="Apply to the vision").click()
    expect(page.get_by_test_id("notice").last).to_contain_text("applied")
    applied = api.get("/settings/vision").json()
    assert applied["minor_axis_px"] == pytest.approx(minor)
    assert applied["major_axis_px"] == pytest.approx(major)
    assert applied["ref_area_px"] == pytest.approx(learned["vision"]["ref_area_px"])
    assert api.get("/state").json()["estimate"]["found"]  # the swimmer, by the learned filters
    api.put("/settings/vision", json=vision, headers=take_lock(api))  # for the tests after
