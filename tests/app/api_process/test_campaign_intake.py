"""Campaigns as clients send them, each test a finding of the audit: a TOML of deep dotted keys
froze every client and took the machine (28 KB: 2.3 s, 750 MB), 40 000 tables echoed a 1.6 MB
error, a lone surrogate in a name answered 500, a name of 490 000 characters was accepted, and
`GET /campaigns` was one reply of 48 MB. Texts are bounded before they are parsed, read in a
worker process within a deadline, and refused with 422 naming the bound."""

import json

import pytest

from app.api_process import intake
from tests.app.api_process.test_api import client_for, locked

STOP = {"action": "stop"}
LONG = {"steps": [{"action": "hover", "duration_s": 600}]}  # waits in the queue


@pytest.fixture
def client(tmp_path):
    with client_for(tmp_path) as c:
        yield c


def submit_text(client, text: str, kind: str = "toml"):
    return client.post("/api/v1/campaigns/text", json={"text": text, "format": kind})


def test_a_toml_of_deep_dotted_keys_is_refused_before_it_is_parsed(client):
    locked(client)
    reply = submit_text(client, "a" + ".a" * 14_000 + " = 1\n")  # 28 KB
    assert reply.status_code == 422
    assert "a dotted key of 14001 parts; at most 16" in reply.json()["detail"]


def test_deep_nesting_is_refused_in_either_format_and_the_campaigns_nesting_is_not(client):
    locked(client)
    deep = "[" * 40 + "]" * 40
    refused = submit_text(client, f"steps = {deep}")
    assert refused.status_code == 422
    assert "nests 40 brackets deep; at most 16" in refused.json()["detail"]
    body = '{"steps": ' + deep + "}"
    posted = client.post("/api/v1/campaigns", content=body)
    assert posted.status_code == 422
    assert "nests 41 brackets deep" in posted.json()["detail"]
    sweep = {
        "steps": [{"action": "acoustic", "duration_s": 1, "frequency_hz": 3.5e6,
                   "amplitude_vpp": 0.1, "burst": {"cycles": 10, "rate_hz": 100}}],
        "sweep": {"parameter": "amplitude_vpp", "values": [0.1, 0.2]},
    }  # fmt: skip
    assert client.post("/api/v1/campaigns", json=sweep).status_code == 201


def test_a_refusal_of_forty_thousand_tables_says_the_first_problems_not_all(client):
    locked(client)
    reply = submit_text(client, "".join(f"[t{i}]\n" for i in range(40_000)))
    assert reply.status_code == 422
    detail = reply.json()["detail"]
    assert len(detail) < 2_000
    assert detail.endswith("and 39991 more")  # "steps" missing, then 9 of the tables


def test_a_text_that_overruns_the_deadline_is_refused_and_the_next_is_read(client, monkeypatch):
    locked(client)
    tables = "".join(f"[[steps]]\naction = 'wait'\nduration_s = {i % 9}\n" for i in range(9_000))
    monkeypatch.setattr(intake, "TIMEOUT_S", 0.001)
    overran = submit_text(client, tables)
    assert overran.status_code == 422
    assert overran.json()["detail"] == "the campaign took over 0.001 s to read"
    monkeypatch.undo()
    assert submit_text(client, tables).status_code == 201  # a new worker


def test_a_lone_surrogate_is_refused_not_a_server_error(client):
    locked(client)
    body = '{"name": "\\ud800", "steps": [{"action": "stop"}]}'
    reply = client.post("/api/v1/campaigns", content=body)
    assert reply.status_code == 422
    assert "name: Input should be a valid string" in reply.json()["detail"]
    json_body = {"content-type": "application/json"}
    echoed = client.post("/api/v1/lock", content='{"holder": "\\udfff"}', headers=json_body)
    assert echoed.status_code == 422  # the refusal echoes the value and still encodes
    assert json.loads(echoed.text)["detail"][0]["input"] == "\\udfff"


def test_names_are_bounded_and_refusals_do_not_echo_megabytes(client):
    locked(client)
    reply = client.post("/api/v1/campaigns", json={"name": "x" * 490_000, "steps": [STOP]})
    assert reply.status_code == 422
    assert "name: String should have at most 200 characters" in reply.json()["detail"]
    assert len(reply.text) < 1_000
    echoed = client.post("/api/v1/lock", json={"holder": "x" * 60_000})  # under 64 KB
    assert echoed.status_code == 422
    assert len(echoed.text) < 1_000
    schema = client.get("/openapi.json").json()
    campaign = schema["components"]["schemas"]["Campaign"]
    assert campaign["properties"]["name"]["maxLength"] == 200
    body = schema["paths"]["/api/v1/campaigns"]["post"]["requestBody"]["content"]
    assert body["application/json"]["schema"] == {"$ref": "#/components/schemas/Campaign"}
    text = schema["components"]["schemas"]["CampaignText"]["properties"]["text"]
    assert text["maxLength"] == 1_000_000


def test_campaigns_are_listed_a_page_at_a_time_and_their_results_one_at_a_time(client):
    locked(client)
    ids = [client.post("/api/v1/campaigns", json=LONG | {"name": f"n{i}"}).json()["id"]
           for i in range(3)]  # fmt: skip
    first = client.get("/api/v1/campaigns", params={"limit": 2}).json()
    assert (first["total"], first["offset"], first["limit"]) == (3, 0, 2)
    assert [c["id"] for c in first["campaigns"]] == ids[:0:-1]  # newest first
    assert all("results" not in c and "spec" not in c for c in first["campaigns"])
    rest = client.get("/api/v1/campaigns", params={"offset": 2, "limit": 2}).json()
    assert [c["id"] for c in rest["campaigns"]] == ids[:1]
    queued = client.get("/api/v1/campaigns", params={"status": "queued"}).json()
    assert queued["total"] == 2  # the first one runs
    running = client.get("/api/v1/campaigns", params={"status": ["running", "paused"]}).json()
    assert [c["id"] for c in running["campaigns"]] == ids[:1]
    assert running["campaigns"][0]["action"] == "hover"
    for bad in ({"limit": 0}, {"limit": 201}, {"offset": -1}, {"status": "lost"}):
        assert client.get("/api/v1/campaigns", params=bad).status_code == 422
    one = client.get(f"/api/v1/campaigns/{ids[0]}").json()
    assert (one["results"], one["runs"]) == ([], [])
    client.request("DELETE", "/api/v1/campaigns")
    client.post(f"/api/v1/campaigns/{ids[0]}/abort")
