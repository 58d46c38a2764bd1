"""The API end to end: the app in front of the rig's process run in threads beside it (the same
socket and protocol as between processes), on the simulated rig in virtual time."""

import json
import math
import re
import struct
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api_process.app import create_app
from app.config import RigConfig
from app.loop.modes import TRANSITIONS, Mode
from app.rig_process.host import RigHost
from tests.polling import wait_for
from tests.servers import REALTIME

OBSERVER = "observer-token-0123456789"
OPERATOR = "operator-token-0123456789"
TOKENS = [{"token": OBSERVER, "role": "observer"}, {"token": OPERATOR, "role": "operator"}]


ACTIVE = ("queued", "running", "paused")  # a campaign not finished


@contextmanager
def client_for(tmp_path, **config) -> Iterator[TestClient]:
    """A client of the API, with the rig's host behind it in this process."""
    rig_config = RigConfig.model_validate(config)
    with (
        RigHost(rig_config, tmp_path, virtual_time=True) as rig,
        TestClient(
            create_app(rig_config, tmp_path, rig.socket_path), base_url="http://127.0.0.1"
        ) as client,
    ):
        yield client


@pytest.fixture
def client(tmp_path):
    with client_for(tmp_path) as c:
        yield c


def locked(client: TestClient) -> dict[str, str]:
    reply = client.post("/api/v1/lock", json={"holder": "test"})
    assert reply.status_code == 200, reply.text
    return {"X-Helixlab-Lock": reply.json()["key"]}


def test_the_access_matrix(tmp_path):
    with client_for(tmp_path, server={"tokens": TOKENS}) as client:
        observer = {"Authorization": f"Bearer {OBSERVER}"}
        operator = {"Authorization": f"Bearer {OPERATOR}"}
        assert client.get("/api/v1/state").status_code == 401
        assert (
            client.get("/api/v1/state", headers={"Authorization": "Bearer nope"}).status_code == 401
        )
        assert client.get("/api/v1/state", headers=observer).status_code == 200
        assert client.post("/api/v1/start", headers=observer).status_code == 403
        assert client.post("/api/v1/lock", json={}, headers=observer).status_code == 403
        assert client.post("/api/v1/start", headers=operator).status_code == 423
        key = client.post("/api/v1/lock", json={}, headers=operator).json()["key"]
        control = operator | {"X-Helixlab-Lock": key}
        refused = client.post("/api/v1/acoustic/on", headers=control)
        assert refused.status_code == 409
        assert refused.json()["detail"]["mode"] == "IDLE"
        loud = {"frequency_hz": 3.5e6, "amplitude_vpp": 0.3, "burst": None}
        too_loud = client.put("/api/v1/settings/acoustic", json=loud, headers=control)
        assert too_loud.status_code == 422
        assert too_loud.json()["detail"]["limit"] == "transducer mean power"
        assert (
            client.get("/api/v1/settings/acoustic", headers=observer).json()["amplitude_vpp"] == 0.1
        )
        assert client.post("/api/v1/start", headers=control).json() == {"mode": "START"}
        # the lock is also a cookie, set by POST /lock (the browser's way)
        assert client.post("/api/v1/acoustic/on", headers=operator).json() == {"mode": "ACOUSTIC"}


def test_a_held_lock_is_taken_only_by_force_and_that_is_recorded(client):
    locked(client)
    client.cookies.clear()
    assert client.post("/api/v1/lock", json={"holder": "other"}).status_code == 409
    forced = client.post("/api/v1/lock", json={"holder": "other", "force": True})
    assert forced.status_code == 200
    with client.websocket_connect("ws://127.0.0.1/api/v1/ws/telemetry") as ws:
        client.post("/api/v1/lock", json={"holder": "third", "force": True})
        kinds = set()
        for _ in range(200):
            message = ws.receive_json()
            if message["type"] == "event":
                kinds.add(message["kind"])
            if "lock_forced" in kinds:
                break
        assert "lock_forced" in kinds


def test_preview_derives_the_transducer_drive_without_applying(client):
    waveform = {
        "frequency_hz": 3.5e6,
        "amplitude_vpp": 0.14,
        "burst": {"cycles": 5, "rate_hz": 5e3},
    }
    preview = client.post("/api/v1/settings/acoustic/preview", json=waveform).json()
    gain = 10 ** (55 / 20)
    assert preview["transducer_vpp"] == pytest.approx(0.14 * gain)
    assert preview["duty"] == pytest.approx(5 * 5e3 / 3.5e6)
    power_mw = (0.14 * gain / (2 * 2**0.5)) ** 2 / 50 * preview["duty"] * 1e3
    assert preview["mean_power_mw"] == pytest.approx(power_mw)
    assert preview["allowed"]
    waveform["amplitude_vpp"] = 0.2
    assert not client.post("/api/v1/settings/acoustic/preview", json=waveform).json()["allowed"]
    assert client.get("/api/v1/settings/acoustic").json()["amplitude_vpp"] == 0.1  # unchanged


def test_initialize_records_a_run_that_downloads_and_plays_back(client, tmp_path):
    control = locked(client)
    target = {"target_mm": [9.0, 0.0, 0.0], "threshold_mm": 0.1, "timeout_s": 30}
    assert client.post("/api/v1/initialize", json=target, headers=control).json()["mode"] in (
        "INITIALIZE",
        "START",
    )
    wait_for(lambda: client.get("/api/v1/state").json()["mode"] == "START")
    run_id = wait_for(lambda: client.get("/api/v1/state").json()["active_run"])
    time.sleep(1.5)
    assert client.post("/api/v1/stop", headers=control).json() == {"mode": "IDLE"}
    run = wait_for(
        lambda: (r := client.get(f"/api/v1/runs/{run_id}").json())["status"] != "running" and r
    )
    assert run["status"] == "completed"
    assert run["header"]["outcome"] == "completed"
    assert {"telemetry.csv", "events.jsonl", "run.json", "video/segment-00000.avi"} <= set(
        run["files"]
    )
    table = client.get(f"/api/v1/runs/{run_id}/files/telemetry.csv").text.splitlines()
    assert table[0].startswith("frame,time_s,mode")
    video = client.get(f"/api/v1/runs/{run_id}/files/video/segment-00000.avi")
    path = tmp_path / "downloaded.avi"
    path.write_bytes(video.content)
    capture = cv2.VideoCapture(str(path))
    frames = 0
    while capture.read()[0]:
        frames += 1
    assert frames >= min(run["frames"], 60) - 1
    assert client.get(f"/api/v1/runs/{run_id}/files/../../catalog.sqlite").status_code == 404
    assert (
        client.get(f"/api/v1/runs/{run_id}/files/%2e%2e/%2e%2e/catalog.sqlite").status_code == 404
    )
    assert client.get("/api/v1/runs/nope").status_code == 404


def test_a_campaign_over_http_runs_to_completion(client):
    campaign = {
        "name": "short",
        "steps": [
            {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30},
            {"action": "hover", "duration_s": 0.5},
            {"action": "stop"},
        ],
    }
    assert client.post("/api/v1/campaigns", json=campaign).status_code == 423  # queueing is control
    locked(client)
    submitted = client.post("/api/v1/campaigns", json=campaign)
    assert submitted.status_code == 201
    campaign_id = submitted.json()["id"]
    done = wait_for(
        lambda: (
            (c := client.get(f"/api/v1/campaigns/{campaign_id}").json())["status"]
            in ("completed", "failed", "aborted")
            and c
        )
    )
    assert done["status"] == "completed", done
    assert [r["outcome"] for r in done["results"]] == ["reached", "done", "done"]
    assert len(done["runs"]) == 1
    assert client.get(f"/api/v1/runs/{done['runs'][0]}").json()["campaign_id"] == campaign_id
    bad = client.post("/api/v1/campaigns", json={"steps": [{"action": "fly"}]})
    assert bad.status_code == 422


def test_a_path_is_followed_over_http_into_a_recorded_run_or_refused_whole(client):
    path = {
        "waypoints": [
            {"position_mm": [8.0, 0.0, 0.0], "threshold_mm": 0.15},
            {"position_mm": [8.6, 0.2, 0.0], "threshold_mm": 0.15, "dwell_s": 0.3},
            {"position_mm": [9.2, 0.0, 0.2], "threshold_mm": 0.15},
        ],
        "speed_mm_s": 0.5,
        "timeout_s": 60,
    }
    assert client.post("/api/v1/follow", json=path).status_code == 423  # steering is control
    control = locked(client)
    leaving = {"waypoints": [*path["waypoints"], {"position_mm": [9.0, 1.6, 0.0]}]}
    refused = client.post("/api/v1/follow", json=leaving, headers=control)
    assert refused.status_code == 422
    assert "waypoint 4 of 4" in refused.json()["detail"]
    state = client.get("/api/v1/state").json()
    assert (state["mode"], state["path"], state["active_run"]) == ("IDLE", None, None)
    assert client.post("/api/v1/follow", json=path, headers=control).json() == {"mode": "FOLLOW"}
    following = wait_for(
        lambda: (s := client.get("/api/v1/state").json())["path"] and s["active_run"] and s
    )  # a path opens a run
    points = [w["position_mm"] for w in path["waypoints"]]
    assert [w["position_mm"] for w in following["path"]["waypoints"]] == points
    legs_mm = math.dist(points[0], points[1]) + math.dist(points[1], points[2])
    assert following["path"]["length_mm"] == pytest.approx(legs_mm)
    run_id = following["active_run"]
    wait_for(lambda: client.get("/api/v1/state").json()["mode"] == "START", timeout_s=60)
    assert client.get("/api/v1/state").json()["path"] is None
    client.post("/api/v1/stop", headers=control)
    wait_for(lambda: client.get(f"/api/v1/runs/{run_id}").json()["status"] == "completed")
    events = client.get(f"/api/v1/runs/{run_id}/files/events.jsonl").text.splitlines()
    kinds = [json.loads(line)["kind"] for line in events]
    assert kinds[0] == "path"
    assert kinds.count("waypoint_reached") == 3


@REALTIME  # the dead-man counts 250 ms of wall-clock time
def test_a_jog_lasts_while_it_is_resent_and_only_for_the_lock_holder(client):
    # at the hover rate, leaning: the rig runs in virtual time as fast as the CPU allows, so
    # the test's 1 s of wall time can be 30 s of the swimmer's; rising at 3 Hz it had left the
    # view on a fast day (lost tracking: FAULT), whatever the jog did right
    hover_hz = RigConfig().drive.f_hover_hz
    jog = {"rate_hz": hover_hz, "tilt_y_deg": 5.0, "tilt_z_deg": -2.0, "press": 1_000}
    assert client.post("/api/v1/jog", json=jog).status_code == 423
    control = locked(client)
    assert client.post("/api/v1/start", headers=control).json() == {"mode": "START"}
    wait_for(lambda: (client.get("/api/v1/state").json()["estimate"] or {}).get("found"))
    too_far = client.post("/api/v1/jog", json=jog | {"tilt_y_deg": 12.0}, headers=control)
    assert too_far.status_code == 422
    assert "beyond the control's maximum" in too_far.json()["detail"]
    for _ in range(10):  # 1 s of a key held: the panel resends every 100 ms
        assert client.post("/api/v1/jog", json=jog, headers=control).json() == {"mode": "JOG"}
        time.sleep(0.1)
    assert client.get("/api/v1/state").json()["mode"] == "JOG"
    with client.websocket_connect("ws://127.0.0.1/api/v1/ws/telemetry") as ws:
        field = next(
            m["field"] for m in (ws.receive_json() for _ in range(50)) if m["type"] == "telemetry"
        )
    assert math.degrees(math.atan(field["tilt_y"])) == pytest.approx(5.0)
    assert math.degrees(math.atan(field["tilt_z"])) == pytest.approx(-2.0)
    released = time.monotonic()  # the key let go: nothing more is sent
    wait_for(lambda: client.get("/api/v1/state").json()["mode"] == "START")
    assert time.monotonic() - released < 2.0
    # late copies of a press that has left JOG (a stalled network, a proxy's retry) are refused
    late = client.post("/api/v1/jog", json=jog, headers=control)
    assert late.status_code == 409
    assert "press 1000 has ended" in late.json()["detail"]["message"]
    pressed = jog | {"press": 1_001}  # a new press jogs
    assert client.post("/api/v1/jog", json=pressed, headers=control).json() == {"mode": "JOG"}
    assert client.post("/api/v1/start", headers=control).json() == {"mode": "START"}  # let go
    for stale in (pressed, jog):  # that press's late copy, and an older press's
        assert client.post("/api/v1/jog", json=stale, headers=control).status_code == 409
    assert client.get("/api/v1/state").json()["mode"] == "START"


def test_the_telemetry_carries_the_live_numbers_while_hovering(client):
    control = locked(client)
    with client.websocket_connect("ws://127.0.0.1/api/v1/ws/telemetry") as ws:
        first = next(m for m in (ws.receive_json() for _ in range(50)) if m["type"] == "telemetry")
        assert first["live"] == {}  # IDLE: nothing to say
        client.post("/api/v1/start", headers=control)
        live = {}
        for _ in range(5_000):  # at most a few seconds: once a second, the rig runs ahead
            message = ws.receive_json()
            live = message.get("live") or {}
            if (live.get("velocity") or {}).get("mean_mm_s") is not None:
                break
    assert live["mode"] == "START"
    assert abs(live["velocity"]["mean_mm_s"]) < 0.1  # holding where it is
    assert live["velocity"]["ci95_mm_s"] > 0
    assert live["acoustic"] is None


def test_the_hover_calibration_over_http_proposes_records_and_waits_for_acceptance(client):
    request = {"rates_hz": [1.6, 2.0, 2.4], "settle_s": 0.3, "measure_s": 0.6}
    assert client.post("/api/v1/calibrate/hover", json=request).status_code == 423
    control = locked(client)
    bad = client.post("/api/v1/calibrate/hover", json={"rates_hz": [-1.0]})
    assert bad.status_code == 422
    request["target_mm"] = [9.0, 0.0, 0.0]  # where it lies in IDLE (x 3 mm) is near the bottom
    submitted = client.post("/api/v1/calibrate/hover", json=request)
    assert submitted.status_code == 201, submitted.text
    url = f"/api/v1/campaigns/{submitted.json()['id']}"
    done = wait_for(lambda: (c := client.get(url).json())["status"] not in ACTIVE and c)
    assert done["status"] == "completed", done
    hold, measured = done["results"]
    assert (hold["outcome"], measured["outcome"]) == ("reached", "done")
    proposal = measured["detail"]["proposal"]
    assert 1.6 <= proposal["f_hover_hz"] <= 2.4
    assert client.get("/api/v1/settings/coils").json()["f_hover_hz"] == 1.97  # only proposed
    (run_id,) = done["runs"]
    # the recorder writes behind the engine (in virtual time, well behind): a run's files are
    # whole once it has ended
    wait_for(lambda: client.get(f"/api/v1/runs/{run_id}").json()["status"] != "running")
    events = client.get(f"/api/v1/runs/{run_id}/files/events.jsonl").text.splitlines()
    recorded = [e for e in map(json.loads, events) if e["kind"] == "calibration"]
    assert [e["proposal"] for e in recorded] == [proposal]
    mirror = client.get(f"/api/v1/runs/{run_id}").json()["header"]["mirror"]
    assert mirror["frames_with_both_views"] > 0
    assert mirror["warning"] is None  # the simulated mirror is aligned
    accepted = client.get("/api/v1/settings/coils").json() | {
        k: proposal[k] for k in ("f_down_hz", "f_hover_hz", "f_up_hz")
    }
    applied = client.put("/api/v1/settings/coils", json=accepted, headers=control)
    assert applied.json()["f_hover_hz"] == proposal["f_hover_hz"]


def test_a_partial_settings_body_is_refused_naming_the_missing_fields_and_changes_nothing(
    client,
):
    """The audit's case: `{"field_mt": 5}` reset the drive's other fields to the code's
    defaults (a puller became a pusher); `{}` reset the control law."""
    locked(client)
    drive = client.get("/api/v1/settings/coils").json()
    partial = client.put("/api/v1/settings/coils", json={"field_mt": 5})
    assert partial.status_code == 422
    missing = {e["loc"][-1] for e in partial.json()["detail"] if e["type"] == "missing"}
    assert missing == set(drive) - {"field_mt"}
    assert client.put("/api/v1/settings/control", json={}).status_code == 422
    assert client.get("/api/v1/settings/coils").json() == drive
    schema = client.get("/openapi.json").json()["components"]["schemas"]
    assert set(schema["DriveConfigReplacement"]["required"]) == set(drive)  # as documented
    assert client.put("/api/v1/settings/coils", json=drive | {"field_mt": 5}).status_code == 200


def test_the_frequency_scan_over_http_is_refused_whole_beyond_a_limit_or_queued(client):
    scan = {"frequencies_hz": [3.5e6, 2.0e6], "amplitude_vpp": 0.14, "target_mm": [9.0, 0, 0]}
    assert client.post("/api/v1/calibrate/acoustic", json=scan).status_code == 423
    locked(client)
    refused = client.post("/api/v1/calibrate/acoustic", json=scan)
    assert refused.status_code == 422  # 5 cycles at 5 kHz of 2 MHz: 194 mW > 125 mW
    assert refused.json()["detail"]["limit"] == "transducer mean power"
    assert refused.json()["detail"]["message"].startswith("at 2e+06 Hz: ")
    outside = client.post("/api/v1/calibrate/acoustic", json=scan | {"frequencies_hz": [16e6]})
    assert outside.status_code == 422
    assert (
        outside.json()["detail"]
        == "at 1.6e+07 Hz: transducer band: 1.6e+07 Hz is outside 2e+06–5e+06 Hz"
    )
    assert client.get("/api/v1/state").json()["active_campaign"] is None  # nothing queued
    scan |= {"amplitude_vpp": 0.1, "settle_s": 0.3, "measure_s": 2.5}
    submitted = client.post("/api/v1/calibrate/acoustic", json=scan)
    assert submitted.status_code == 201, submitted.text
    url = f"/api/v1/campaigns/{submitted.json()['id']}"
    done = wait_for(lambda: (c := client.get(url).json())["status"] not in ACTIVE and c)
    hold, measured = done["results"]
    assert (hold["action"], measured["action"]) == ("initialize", "scan_acoustic")
    points = measured["detail"]["points"]
    assert [p["frequency_hz"] for p in points] == [3.5e6, 2.0e6]
    # the default rig's standing wave pushes little: a proposal, or why there is none
    assert "proposal" in measured["detail"] or measured["detail"]["reason"]
    assert client.get("/api/v1/settings/acoustic").json()["frequency_hz"] == 3.5e6  # proposed


def test_a_runs_report_is_made_once_it_has_ended_and_kept(client):
    locked(client)
    campaign = {
        "steps": [
            {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30},
            {"action": "hover", "duration_s": 3},
            {"action": "acoustic", "duration_s": 3, "frequency_hz": 3.5e6, "amplitude_vpp": 0.1,
             "burst": {"cycles": 5, "rate_hz": 5000}},
            {"action": "hover", "duration_s": 3},
        ]
    }  # fmt: skip
    url = f"/api/v1/campaigns/{client.post('/api/v1/campaigns', json=campaign).json()['id']}"
    run_id = wait_for(lambda: client.get("/api/v1/state").json()["active_run"])
    assert client.get(f"/api/v1/runs/{run_id}/report").status_code == 409  # still recording
    assert wait_for(lambda: (c := client.get(url).json())["status"] not in ACTIVE and c)
    wait_for(lambda: client.get(f"/api/v1/runs/{run_id}").json()["status"] != "running")
    made = client.get(f"/api/v1/runs/{run_id}/report")
    assert made.status_code == 200, made.text
    report = made.json()
    (window,) = report["acoustic_windows"]
    assert window["duration_s"] == pytest.approx(3.0, abs=0.1)
    assert window["delta_v_mm_s"] is not None
    # the thesis' burst (duty 0.7 %) in a standing wave pushes by nanonewtons: Δv ~ 0
    assert abs(window["force_predicted_n"]) < 1e-8
    page = client.get(report["html"])
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/")
    assert "data:image/png;base64," in page.text
    again = client.get(f"/api/v1/runs/{run_id}/report").json()
    assert again == report  # kept, not made again
    assert client.get("/api/v1/runs/nope/report").status_code == 404


def test_the_hover_calibration_needs_a_swimmer_in_view_or_a_target(tmp_path):
    blind = {"minor_axis_px": [1, 2]}  # no blob is that thin: the swimmer is never seen
    with client_for(tmp_path, vision=blind) as client:
        locked(client)
        wait_for(lambda: client.get("/api/v1/state").json()["frame"] > 3)
        unseen = client.post("/api/v1/calibrate/hover", json={})
        assert unseen.status_code == 409
        assert "not in view" in unseen.json()["detail"]
        assert client.get("/api/v1/campaigns").json()["campaigns"] == []


def test_control_is_refused_while_a_campaign_runs_and_stop_aborts_it(client):
    control = locked(client)
    long = {"steps": [{"action": "hover", "duration_s": 60}]}
    campaign_id = client.post("/api/v1/campaigns", json=long).json()["id"]
    wait_for(lambda: client.get("/api/v1/state").json()["active_campaign"] == campaign_id)
    assert client.post("/api/v1/start", headers=control).status_code == 409
    assert client.post("/api/v1/stop", headers=control).json() == {"mode": "IDLE"}
    wait_for(lambda: client.get(f"/api/v1/campaigns/{campaign_id}").json()["status"] == "aborted")


def test_websocket_telemetry_and_video(client):
    with client.websocket_connect("ws://127.0.0.1/api/v1/ws/telemetry?every=2") as ws:
        frames = [m for m in (ws.receive_json() for _ in range(10)) if m["type"] == "telemetry"]
    assert frames
    numbers = [m["frame"] for m in frames]
    assert numbers == sorted(set(numbers))  # the latest each time, never twice, never back
    assert {"mode", "estimate", "field", "coil_current_amplitude_a"} <= set(frames[0])
    with client.websocket_connect("ws://127.0.0.1/api/v1/ws/video?overlay_on=true") as ws:
        data = ws.receive_bytes()
    (frame,) = struct.unpack(">Q", data[:8])  # the frame's number, then its JPEG
    assert frame >= frames[-1]["frame"]  # a frame made since
    picture = cv2.imdecode(np.frombuffer(data[8:], np.uint8), cv2.IMREAD_COLOR)
    assert picture.shape == (740, 576, 3)


def test_each_frame_shown_is_encoded_once_for_every_client(client):
    """Three video clients read the same frames: the same JPEG bytes, made once a frame."""
    with (
        client.websocket_connect("ws://127.0.0.1/api/v1/ws/video") as first,
        client.websocket_connect("ws://127.0.0.1/api/v1/ws/video") as second,
        client.websocket_connect("ws://127.0.0.1/api/v1/ws/video") as third,
    ):
        received = [{}, {}, {}]
        while not set(received[0]) & set(received[1]) & set(received[2]):
            for ws, seen in zip((first, second, third), received, strict=True):
                data = ws.receive_bytes()
                seen[struct.unpack(">Q", data[:8])[0]] = data
        common = set(received[0]) & set(received[1]) & set(received[2])
        frame = min(common)
        assert received[0][frame] == received[1][frame] == received[2][frame]
        video = client.get("/api/v1/state").json()["video"]
    assert video["clients"] == 3
    assert video["jpegs_encoded"] == video["frames_shown"] > 0  # none plain twice


def test_websockets_need_a_token_when_tokens_are_configured(tmp_path):
    with client_for(tmp_path, server={"tokens": TOKENS}) as client:
        telemetry = "ws://127.0.0.1/api/v1/ws/telemetry"
        with pytest.raises(Exception), client.websocket_connect(telemetry) as ws:  # noqa: B017, PT011
            ws.receive_json()
        with client.websocket_connect(f"ws://127.0.0.1/api/v1/ws/telemetry?token={OBSERVER}") as ws:
            assert ws.receive_json()["type"] in ("telemetry", "event")


def test_openapi_documents_every_route_with_units(client):
    spec = client.get("/openapi.json").json()
    assert {"/api/v1/state", "/api/v1/settings/acoustic/preview", "/api/v1/campaigns"} <= set(
        spec["paths"]
    )
    preview = spec["components"]["schemas"]["AcousticPreview"]["properties"]
    assert "mean_power_mw" in preview


def test_a_campaign_pauses_at_a_step_boundary_resumes_and_aborts(client):
    locked(client)
    steps = [{"action": "hover", "duration_s": 0.3}] * 40
    campaign_id = client.post("/api/v1/campaigns", json={"steps": steps}).json()["id"]
    url = f"/api/v1/campaigns/{campaign_id}"
    wait_for(lambda: client.get(url).json()["step"] >= 2)
    assert client.post(f"{url}/pause").json() == {"id": campaign_id, "status": "paused"}
    time.sleep(1.0)  # the step under way finishes; then it holds
    held = client.get(url).json()["step"]
    time.sleep(1.5)
    assert client.get(url).json()["step"] == held
    client.post(f"{url}/resume")
    wait_for(lambda: client.get(url).json()["step"] > held)
    client.post(f"{url}/abort")
    record = wait_for(lambda: (c := client.get(url).json())["status"] == "aborted" and c)
    outcomes = [r["outcome"] for r in record["results"]]
    assert "aborted" in outcomes
    assert outcomes[-1] == "skipped"
    assert client.post(f"{url}/jump").status_code == 422
    assert client.post("/api/v1/campaigns/c-none/pause").status_code == 404


def test_the_state_offers_exactly_the_transitions_of_the_mode_table(client):
    state = client.get("/api/v1/state").json()
    assert state["mode"] == "IDLE"
    from_table = {t.value for (m, t) in TRANSITIONS if m == Mode.IDLE}
    assert set(state["allowed"]) == from_table == {"initialize", "follow", "jog", "start", "stop"}
    with client.websocket_connect("ws://127.0.0.1/api/v1/ws/telemetry") as ws:
        message = next(m for m in (ws.receive_json() for _ in range(5)) if m["type"] == "telemetry")
    assert set(message["allowed"]) == from_table
    headers = locked(client)
    client.post("/api/v1/estop", headers=headers)
    assert set(client.get("/api/v1/state").json()["allowed"]) == {"stop", "reset"}


def test_the_state_gives_the_camera_map_the_caller_and_whose_lock_it_is(client):
    camera = RigConfig().camera
    view = client.get("/api/v1/state").json()["view"]
    assert [view["xy"][k] for k in ("x", "y", "width", "height")] == list(camera.roi_xy)
    assert [view["xz"][k] for k in ("x", "y", "width", "height")] == list(camera.roi_xz)
    assert view["mm_per_px"] == camera.mm_per_px
    assert view["x_origin_mm"] == camera.x_origin_mm
    headers = locked(client)
    mine = client.get("/api/v1/state", headers=headers).json()
    assert mine["caller"] == {"role": "operator", "name": "local"}
    assert mine["lock"]["holder"] == "test"
    assert mine["lock"]["yours"] is True
    client.cookies.clear()
    assert client.get("/api/v1/state").json()["lock"]["yours"] is False


def test_e_stop_latches_a_fault_naming_who_pressed_it_until_a_reset(client):
    headers = locked(client)
    assert client.post("/api/v1/start", headers=headers).json() == {"mode": "START"}
    client.cookies.clear()  # no lock needed
    stopped = {"mode": "FAULT", "outputs_off_from_outside": False}  # the engine acknowledged
    assert client.post("/api/v1/estop").json() == stopped
    state = client.get("/api/v1/state").json()
    assert state["fault"] == "emergency stop by local"
    assert client.post("/api/v1/estop").json() == stopped  # again: still latched
    assert client.get("/api/v1/state").json()["fault"] == "emergency stop by local"
    assert client.post("/api/v1/stop", headers=headers).json() == {"mode": "FAULT"}
    assert client.post("/api/v1/reset", headers=headers).json() == {"mode": "IDLE"}
    assert client.get("/api/v1/state").json()["fault"] is None


def test_a_campaign_file_is_queued_from_its_text_or_refused_with_its_problem(client):
    locked(client)
    text = (Path(__file__).parents[3] / "presets" / "campaigns" / "acoustic-sweep.toml").read_text()
    queued = client.post("/api/v1/campaigns/text", json={"text": text, "format": "toml"})
    assert queued.status_code == 201
    record = client.get(f"/api/v1/campaigns/{queued.json()['id']}").json()
    assert record["name"] == "acoustic sweep"
    assert record["steps"] == 24  # 3 amplitudes × 2 repeats × 4 steps
    broken = client.post("/api/v1/campaigns/text", json={"text": "steps = [", "format": "toml"})
    assert broken.status_code == 422
    assert "not valid TOML" in broken.json()["detail"]
    unknown = '{"steps": [{"action": "levitate"}]}'
    refused = client.post("/api/v1/campaigns/text", json={"text": unknown, "format": "json"})
    assert refused.status_code == 422
    assert "steps.0" in refused.json()["detail"]


def test_the_panel_and_the_docs_are_served_with_no_outside_asset(client):
    page = client.get("/")
    assert page.status_code == 200
    assert '<script type="module" src="panel/main.js">' in page.text
    assert client.get("/panel/main.js").headers["content-type"].startswith("text/javascript")
    docs = client.get("/docs").text
    assert "/vendor/swagger-ui/swagger-ui-bundle.js" in docs
    assert not re.search(r"https?://", docs)
    assert client.get("/vendor/swagger-ui/swagger-ui-bundle.js").status_code == 200
    assert client.get("/redoc").status_code == 404


def test_the_api_connects_again_by_itself_when_the_rigs_connection_drops(tmp_path):
    config = RigConfig()
    with (
        RigHost(config, tmp_path, virtual_time=True) as rig,
        TestClient(
            create_app(config, tmp_path, rig.socket_path), base_url="http://127.0.0.1"
        ) as client,
    ):
        control = locked(client)
        (first,) = rig.sessions
        first.close()  # as when the rig drops a client that stopped reading
        wait_for(lambda: [s for s in rig.sessions if s is not first])
        wait_for(lambda: client.get("/api/v1/state").json()["rig_connected"])
        assert client.post("/api/v1/start", headers=control).json() == {"mode": "START"}
        assert client.get("/api/v1/state", headers=control).json()["lock"]["yours"]
