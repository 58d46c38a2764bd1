"""Inputs a hostile or careless client sends, each a finding of the robustness audit: none may
pass a limit, wedge the engine, hang the server or bleed its memory."""

import json
import math
import time

import pytest
from starlette.websockets import WebSocketDisconnect

from app.bench.served import serving
from app.bench.server import rss_growth_after_campaigns
from app.campaigns.links import ThreadedEngine
from app.config import RigConfig, load_config
from app.loop.engine import Engine
from app.rig import assemble
from tests.app.api_process.test_api import OPERATOR, TOKENS, client_for, locked
from tests.polling import wait_for
from tests.servers import REALTIME


def send(client, method: str, path: str, body, **headers):
    """`body` as JSON with NaN and Infinity spelled out, as a JavaScript client sends them."""
    return client.request(
        method,
        f"/api/v1{path}",
        content=json.dumps(body, allow_nan=True),
        headers={"content-type": "application/json", **headers},
    )


@pytest.fixture
def client(tmp_path):
    with client_for(tmp_path) as c:
        yield c


@pytest.mark.parametrize(
    ("method", "path", "body"),
    [
        ("POST", "/initialize", {"target_mm": [8, math.nan, 0]}),
        ("POST", "/initialize", {"target_mm": [8, 0, 0], "timeout_s": math.inf}),
        ("PUT", "/settings/coils", {"offset_mt": [math.nan, 0, 0]}),
        ("PUT", "/settings/coils", {"gain": [math.inf, 1, 1]}),
        ("PUT", "/settings/coils", {"f_up_hz": math.inf}),
        ("PUT", "/settings/control", {"kp_per_mm": math.inf}),
        ("PUT", "/settings/vision", {"smoothing_px": 1e300}),
        ("PUT", "/settings/vision", {"smoothing_px": 200}),
        ("PUT", "/settings/acoustic", {"amplitude_vpp": math.nan}),
        ("PUT", "/settings/acoustic", {"burst": {"cycles": 10**400, "rate_hz": 5e3}}),
        ("POST", "/settings/acoustic/preview", {"amplitude_vpp": math.inf}),
        (
            "POST",
            "/campaigns",
            {"steps": [{"action": "initialize", "target_mm": [math.nan, 0, 0]}]},
        ),
        ("POST", "/campaigns", {"steps": [{"action": "hover", "duration_s": 1e300}]}),
        (
            "POST",
            "/campaigns",
            {"steps": [{"action": "hover", "duration_s": 1}], "repeats": 130056434},
        ),
    ],
)
def test_a_value_out_of_its_range_is_refused_with_422_naming_it(client, method, path, body):
    headers = locked(client)
    settings_before = client.get("/api/v1/settings/coils").json()
    reply = send(client, method, path, body, **headers)
    assert reply.status_code == 422, reply.text
    json.loads(reply.text)  # a refusal is valid JSON (no NaN in it)
    assert client.get("/api/v1/settings/coils").json() == settings_before
    assert client.get("/api/v1/state").json()["mode"] == "IDLE"


def test_a_configuration_file_with_an_infinite_limit_does_not_load(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("[limits]\nfield_max_mt = inf\n")
    with pytest.raises(ValueError, match="field_max_mt"):
        load_config(path)


def test_a_huge_campaign_is_refused_at_once(client):
    headers = locked(client)
    steps = [{"action": "hover", "duration_s": 1}] * 10
    body = {"steps": steps, "repeats": 1000, "sweep": {"parameter": "duration_s", "values": [1, 2]}}
    started = time.perf_counter()
    reply = send(client, "POST", "/campaigns", body, **headers)
    assert reply.status_code == 422
    assert "at most 10000" in reply.text
    assert time.perf_counter() - started < 5.0  # not expanded first (20,000 steps)


def test_campaigns_are_control_they_need_the_lock_and_the_queue_is_bounded(client):
    long = {"steps": [{"action": "hover", "duration_s": 600}]}
    assert send(client, "POST", "/campaigns", long).status_code == 423
    headers = locked(client)
    first = send(client, "POST", "/campaigns", long, **headers).json()["id"]
    wait_for(lambda: client.get("/api/v1/state").json()["active_campaign"] == first)
    client.cookies.clear()  # now without the lock
    assert client.post(f"/api/v1/campaigns/{first}/pause").status_code == 423
    assert client.post(f"/api/v1/campaigns/{first}/abort").status_code == 423
    waiting = [send(client, "POST", "/campaigns", long, **headers) for _ in range(21)]
    assert [r.status_code for r in waiting].count(201) == 20
    assert waiting[-1].status_code == 409
    assert "full" in waiting[-1].json()["detail"]
    cleared = client.request("DELETE", "/api/v1/campaigns", headers=headers)
    assert cleared.json() == {"status": "cleared 20"}
    statuses = [c["status"] for c in client.get("/api/v1/campaigns").json()["campaigns"]]
    assert statuses.count("aborted") == 20
    assert statuses.count("running") == 1  # the running one goes on until aborted
    assert client.post(f"/api/v1/campaigns/{first}/abort", headers=headers).status_code == 200


def test_the_lock_takes_an_empty_body_and_refuses_a_long_or_odd_name(client):
    assert client.post("/api/v1/lock").status_code == 200
    client.request("DELETE", "/api/v1/lock")
    assert client.post("/api/v1/lock", json={"holder": "x" * 65}).status_code == 422
    assert client.post("/api/v1/lock", json={"holder": "a\nb"}).status_code == 422


def test_bodies_are_bounded_and_a_server_with_tokens_refuses_before_reading(tmp_path):
    with client_for(tmp_path, server={"tokens": TOKENS}) as client:
        big = b"x" * (3 * 1024 * 1024)
        anonymous = client.post("/api/v1/campaigns", content=big)
        assert anonymous.status_code == 401
        operator = {"Authorization": f"Bearer {OPERATOR}"}
        too_big = client.post("/api/v1/campaigns", content=big, headers=operator)
        assert too_big.status_code == 413
        setting = b'{"gain": [1, 1, 1], "pad": "' + b"x" * 70_000 + b'"}'  # not a campaign
        too_big = client.put("/api/v1/settings/coils", content=setting, headers=operator)
        assert too_big.status_code == 413
        assert too_big.json()["detail"] == "the body is over 65536 bytes"
        assert client.get("/api/v1/state", headers=operator).status_code == 200


def test_a_campaign_leaves_no_subscriber_behind():
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        before = len(engine._subscribers)
        ThreadedEngine(engine).close()
        assert len(engine._subscribers) == before


def test_another_sites_page_can_neither_post_nor_open_a_websocket(client):
    evil = {"Origin": "http://evil.example"}
    assert client.post("/api/v1/lock", headers=evil).status_code == 403
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("ws://127.0.0.1/api/v1/ws/telemetry", headers=evil) as ws,
    ):
        ws.receive_json()
    assert refused.value.code == 1008
    ours = {"Origin": "http://127.0.0.1"}  # the server's own pages
    assert client.post("/api/v1/lock", headers=ours).status_code == 200
    with client.websocket_connect("ws://127.0.0.1/api/v1/ws/telemetry", headers=ours) as ws:
        assert ws.receive_json()["type"] in ("telemetry", "event")


def test_a_run_file_name_with_a_nul_is_not_found(client):
    headers = locked(client)
    client.post("/api/v1/record", headers=headers)
    run_id = wait_for(lambda: client.get("/api/v1/state").json()["active_run"])
    assert client.get(f"/api/v1/runs/{run_id}/files/run%00.json").status_code == 404


def test_the_lock_records_who_took_it_whatever_name_they_gave(client):
    client.post("/api/v1/lock", json={"holder": "Ana"})
    lock = client.get("/api/v1/state").json()["lock"]
    assert (lock["holder"], lock["by"]) == ("Ana", "local")


@REALTIME  # served on the wall clock
def test_memory_stays_flat_after_campaigns():
    """Measured as a rate over a short idle spell, in the rig's process and the API's of the
    served system: the leak this guards against (every frame kept for a campaign long gone)
    grew 44 GB/h; flat is a few MB/h of noise at most."""
    with serving() as served:
        growth_mb_per_h = rss_growth_after_campaigns(served, campaigns=2, idle_s=3.0)
    assert growth_mb_per_h["rig"] < 2_000
    assert growth_mb_per_h["api"] < 2_000


@pytest.mark.parametrize("every", ["abc", "0", "1000000000", "-1"])
def test_a_bad_decimation_is_a_clear_refusal(client, every):
    with (
        client.websocket_connect(f"ws://127.0.0.1/api/v1/ws/telemetry?every={every}") as ws,
        pytest.raises(WebSocketDisconnect) as refused,
    ):
        ws.receive_json()
    assert refused.value.code == 1008
    assert "every must be a whole number" in refused.value.reason


@pytest.mark.parametrize(
    ("path", "body", "named"),
    [
        ("/calibrate/hover", {"rates_hz": [0, 0], "target_mm": [9, 0, 0]}, "rates_hz"),
        ("/calibrate/hover", {"rates_hz": [2, 2], "target_mm": [9, 0, 0]}, "two different"),
        ("/calibrate/hover", {"speed_mm_s": 1e-300, "target_mm": [9, 0, 0]}, "speed_mm_s"),
        ("/calibrate/hover", {"target_mm": [1e300, 0, 0]}, "target_mm"),
        ("/campaigns", {"steps": [{"action": "check_coils", "rates_hz": [0]}]}, "rates_hz"),
        ("/campaigns", {"steps": [{"action": "check_coils", "resolution_hz": 1e-300}]},
         "resolution_hz"),
        ("/campaigns", {"steps": [{"action": "initialize", "target_mm": [1e300, 0, 0]}]},
         "target_mm"),
        ("/initialize", {"target_mm": [1e300, 0, 0]}, "target_mm"),
    ],
)  # fmt: skip
def test_a_calibration_or_target_that_cannot_be_measured_or_reached_is_refused(
    client, path, body, named
):
    """Audit findings: check_coils at [0] failed with no reason, calibrate_hover at [0, 0]
    said "SVD did not converge", a resolution of 1e-300 Hz said "done" with an uncertainty
    of 0, a speed of 1e-300 mm/s proposed f_down = f_hover = f_up, and a campaign steering
    to x = 1e300 mm was queued (201)."""
    headers = locked(client)
    reply = send(client, "POST", path, body, **headers)
    assert reply.status_code == 422, reply.text
    assert named in reply.text
    assert client.get("/api/v1/state").json()["active_campaign"] is None


def test_a_campaign_steering_out_of_the_channel_or_view_is_refused_when_queued(client):
    headers = locked(client)
    hold = {"action": "initialize", "target_mm": [9.0, 0.0, 0.0]}
    sweep = {"parameter": "target_mm", "values": [[9.0, 0.0, 0.0], [9.0, 0.0, 5.0]]}
    reply = send(client, "POST", "/campaigns", {"steps": [hold], "sweep": sweep}, **headers)
    assert reply.status_code == 422
    assert "target 2: target (0, 5) mm is not inside the 3 mm channel" in reply.json()["detail"]
    away = {"steps": [hold | {"target_mm": [900.0, 0.0, 0.0]}]}
    reply = send(client, "POST", "/campaigns", away, **headers)
    assert reply.status_code == 422
    assert "target x 900 mm is outside the view" in reply.json()["detail"]
    assert client.get("/api/v1/campaigns").json()["total"] == 0


def test_a_read_only_rig_refuses_to_initialize_since_it_could_not_record(tmp_path):
    """Audit finding: on a read-only data disk INITIALIZE ran to START with nothing recorded
    and nothing said but the strip's flag."""
    with client_for(tmp_path, server={"min_free_disk_mb": 1e12}) as client:
        headers = locked(client)
        assert client.get("/api/v1/state").json()["read_only"]
        reply = send(client, "POST", "/initialize", {"target_mm": [9, 0, 0]}, **headers)
        assert reply.status_code == 507
        assert "read-only: the data disk has" in reply.json()["detail"]
        assert client.get("/api/v1/state").json()["mode"] == "IDLE"


def test_dns_rebinding_is_refused_for_http_and_websockets(client):
    """The audit's case: a page whose name re-resolves to 127.0.0.1 sends Host and Origin both
    its own name: same site to an origin check, refused by the name."""
    rebound = {"Host": "rebind.example:8000", "Origin": "http://rebind.example:8000"}
    taken = client.post("/api/v1/lock", json={"force": True}, headers=rebound)
    assert taken.status_code == 421
    assert "rebind.example" in taken.json()["detail"]
    assert client.get("/api/v1/state", headers=rebound).status_code == 421
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("ws://rebind.example:8000/api/v1/ws/telemetry") as ws,
    ):
        ws.receive_json()
    assert refused.value.code == 1008
    for name in ("localhost:8000", "127.0.0.1", "[::1]:8000"):  # loopback's names answer
        assert client.get("/api/v1/state", headers={"Host": name}).status_code == 200


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("/jog", {"rate_hz": "2", "press": 1}, "rate_hz"),
        ("/jog", {"rate_hz": 2, "tilt_y_deg": True, "press": 1}, "tilt_y_deg"),
        ("/initialize", {"target_mm": [9, 0, "0"]}, "target_mm"),
        ("/campaigns", {"steps": [{"action": "hover", "duration_s": "9"}]}, "duration_s"),
        ("/settings/acoustic/preview", {"amplitude_vpp": "0.1"}, "amplitude_vpp"),
    ],
)
def test_a_string_or_a_boolean_is_no_number(client, path, body, field):
    """pydantic's lax mode read `"9"` as 9 and `true` as 1; a lab means neither."""
    reply = send(client, "POST", path, body, **locked(client))
    assert reply.status_code == 422, reply.text
    assert f"{field}: a number is due" in reply.text
    drive = client.get("/api/v1/settings/coils").json()
    as_text = client.put("/api/v1/settings/coils", json=drive | {"field_mt": "5"})
    assert as_text.status_code == 422
    assert "field_mt: a number is due" in as_text.text
