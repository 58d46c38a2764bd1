"""Schema fuzzing (schemathesis, a fuzzer no one here wrote) of the OpenAPI spec against a live
`helixlab serve` on the simulated rig, as a user starts it (supervised, on the wall clock), with
the operator lock held, then the audit's hostile campaign texts: no request may answer 5xx, and
afterwards the server still answers, RESET still leaves FAULT, and the supervisor never stepped
in. Bounded in examples."""

import subprocess

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings

from tests.servers import REALTIME, free_port, start_server, stop_server

pytestmark = REALTIME  # a live supervised server on the wall clock

EXAMPLES_PER_OPERATION = 25


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    port = free_port()
    server = start_server(tmp_path_factory.mktemp("fuzz-data"), port, virtual_time=False)
    yield server, f"http://127.0.0.1:{port}"
    stop_server(server)


@pytest.fixture
def live(served):
    SERVERS[served[1]] = served[0]
    return served[1]


SERVERS: dict[str, subprocess.Popen] = {}  # by address: whose log a failure shows


def lock_key(base: str) -> str:
    """The lock, taken anew for each case (a fuzzed DELETE /lock or force-take may drop it)."""
    reply = httpx.post(f"{base}/api/v1/lock", json={"force": True, "holder": "fuzz"}, timeout=15)
    assert reply.status_code == 200, (reply.text, SERVERS[base].log_path.read_text()[-4000:])
    return str(reply.json()["key"])


def test_no_request_makes_the_server_fail(live):
    schema = schemathesis.openapi.from_url(f"{live}/openapi.json")
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) > 20

    for operation in operations:

        @given(case=operation.as_strategy())
        @settings(
            max_examples=EXAMPLES_PER_OPERATION,
            deadline=None,
            phases=[Phase.generate],
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        def fuzz(case):
            headers = {"X-Helixlab-Lock": lock_key(live)}
            case.call_and_validate(
                base_url=live,
                headers=headers,
                timeout=15,
                checks=[schemathesis.checks.not_a_server_error],
            )

        fuzz()


@pytest.mark.parametrize(
    "text",
    ["a" + ".a" * 6_000 + " = 1\n", "".join(f"[t{i}]\n" for i in range(40_000))],
    ids=["12 KB of dotted keys", "40 000 tables"],
)
def test_hostile_campaign_texts_are_refused_by_the_served_server(live, text):
    """Each stopped the heartbeat of a supervised server (the supervisor killed it); the trip
    is looked for in the server's log by the test after this one."""
    headers = {"X-Helixlab-Lock": lock_key(live)}
    body = {"text": text, "format": "toml"}
    reply = httpx.post(f"{live}/api/v1/campaigns/text", json=body, headers=headers, timeout=30)
    assert reply.status_code == 422
    assert len(reply.text) < 2_000


def test_a_websocket_client_that_sends_a_megabyte_is_closed_unread(live):
    """The WebSockets take nothing from clients; uvicorn would have buffered 16 MB of it."""
    import asyncio

    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    async def send_a_megabyte() -> int | None:
        url = live.replace("http://", "ws://") + "/api/v1/ws/telemetry"
        async with connect(url) as ws:
            await ws.send("x" * 1_000_000)
            try:
                while True:
                    await asyncio.wait_for(ws.recv(), 10)
            except ConnectionClosed as closed:
                return closed.rcvd.code if closed.rcvd else None

    assert asyncio.run(send_a_megabyte()) == 1009  # "message too big"


def test_after_the_fuzzing_the_server_answers_and_reset_leaves_fault(served, live):
    with httpx.Client(base_url=f"{live}/api/v1", timeout=15) as api:
        headers = {"X-Helixlab-Lock": lock_key(live)}
        for record in api.get("/campaigns", params={"limit": 200}).json()["campaigns"]:
            if record["status"] == "running":
                api.post(f"/campaigns/{record['id']}/abort", headers=headers)
        assert api.post("/estop").json()["mode"] == "FAULT"
        assert api.post("/reset", headers=headers).json() == {"mode": "IDLE"}
        assert api.get("/state").json()["mode"] == "IDLE"
    assert "killed by the supervisor" not in served[0].log_path.read_text()
