"""The supervisor with the instruments in processes of their own (here, the test's: the
simulated NI-DAQmx device behind its gRPC server, on the wall clock, and the 33220A behind its
SCPI server), so that the server's death does not end them: kill -9, SIGSTOP and an engine
thread blocked on purpose, each in ACOUSTIC, leave the coils at 0 V, the amplifiers' Enable
line low and the generator off within 1 s; the run's log says what the supervisor did; the
catalog marks the run interrupted with the frames it holds. SIGTERM stops both in order. With
the supervisor frozen too, the card's watchdog timer still drops the Enable line."""

import json
import os
import signal
import time

import httpx
import pytest

from app.records.catalog import Catalog
from simulators.output_boxes import OutputBoxes
from tests.polling import wait_for
from tests.servers import REALTIME, children, free_port, rig_pid, start_server, stop_server

pytestmark = REALTIME  # supervised servers on the wall clock, real instruments

SAFE_WITHIN_S = 1.0


@pytest.fixture
def instruments():
    boxes = OutputBoxes()
    yield boxes
    boxes.close()


def in_acoustic(port: int) -> str:
    """Recording, hovering with the transducer on; the run's id."""
    with httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=10) as api:
        lock = {"X-Helixlab-Lock": api.post("/lock", json={}).json()["key"]}
        api.post("/record", headers=lock).raise_for_status()
        api.post("/start", headers=lock).raise_for_status()
        api.post("/acoustic/on", headers=lock).raise_for_status()
        assert api.get("/state").json()["mode"] == "ACOUSTIC"
        return wait_for(lambda: api.get("/state").json()["active_run"])


def time_to_safe(instruments: OutputBoxes, since_s: float, supervisor) -> float:
    """Seconds from `since_s` until every output is safe; a failure says which was not, and
    what the supervisor did."""
    try:
        wait_for(lambda: instruments.safe, timeout_s=10, interval_s=0.002)
    except AssertionError:
        state = (instruments.generator.output.output_on, instruments.coils_v,
                 instruments.amplifiers_enabled)  # fmt: skip
        log = supervisor.log_path.read_text()[-3000:]
        raise AssertionError(
            f"not safe in 10 s: (output on, coils V, enabled) {state}\n{log}"
        ) from None
    return time.monotonic() - since_s


def supervised(tmp_path, instruments, extra=""):
    port = free_port()
    config = tmp_path / "rig.toml"
    config.write_text(instruments.rig_toml() + extra)
    supervisor = start_server(
        tmp_path / "data", port, virtual_time=False, config=config, supervised=True
    )
    return supervisor, port


def check_recorded(tmp_path, run_id: str, causes: tuple[str, ...]) -> None:
    """The run's log ends with what the supervisor did; the catalog has it interrupted, with
    as many frames as its table holds whole."""
    run_dir = tmp_path / "data" / "runs" / run_id
    last = json.loads((run_dir / "events.jsonl").read_text().splitlines()[-1])
    assert last["kind"] == "supervisor"
    assert any(cause in last["cause"] for cause in causes), last["cause"]
    assert any("output off (read back)" in did for did in last["did"])
    coils = next(did for did in last["did"] if did.startswith("coils:"))
    assert "0 V" in coils
    assert "lines low" in coils or "Enable Dev1/port0/line0 low" in coils
    catalog = Catalog(tmp_path / "data" / "catalog.sqlite")
    try:
        run = catalog.run(run_id)
    finally:
        catalog.close()
    rows = (run_dir / "telemetry.csv").read_text().splitlines()
    assert run["status"] == "interrupted"
    assert run["frames"] in (len(rows) - 1, len(rows) - 2)  # a row cut mid-write is not counted
    assert json.loads((run_dir / "run.json").read_text())["frames"] == run["frames"]


@pytest.mark.parametrize(
    ("how", "causes"),
    [
        (signal.SIGKILL, ("killed by SIGKILL",)),  # an OOM kill, a crash
        # a hung process: whichever is noticed first
        (signal.SIGSTOP, ("no heartbeat from the coil output", "the engine has not stepped")),
    ],
)
def test_a_dead_or_hung_server_leaves_every_output_safe_within_1_s(
    tmp_path, instruments, how, causes
):
    supervisor, port = supervised(tmp_path, instruments)
    try:
        run_id = in_acoustic(port)
        wait_for(lambda: any(instruments.coils_v))
        assert instruments.generator.output.output_on
        assert instruments.amplifiers_enabled
        killed_at = time.monotonic()
        os.kill(rig_pid(supervisor), how)
        assert time_to_safe(instruments, killed_at, supervisor) < SAFE_WITHIN_S
        assert supervisor.wait(timeout=10) == 1
    finally:
        stop_server(supervisor)
    check_recorded(tmp_path, run_id, causes)


def test_an_engine_blocked_on_purpose_is_killed_and_made_safe_within_1_s(tmp_path, instruments):
    supervisor, port = supervised(tmp_path, instruments, "[engine]\nstall_after_acoustic_s = 0.5")
    try:
        run_id = in_acoustic(port)
        # the coil stream goes on beating: only the engine's steps stop
        stalled_at = time.monotonic() + 0.5
        assert time_to_safe(instruments, stalled_at, supervisor) < SAFE_WITHIN_S
        assert supervisor.wait(timeout=10) == 1
    finally:
        stop_server(supervisor)
    check_recorded(tmp_path, run_id, ("the engine has not stepped",))


def test_sigterm_stops_server_and_supervisor_in_order(tmp_path, instruments):
    supervisor, port = supervised(tmp_path, instruments)
    try:
        in_acoustic(port)
        asked_at = time.monotonic()
        supervisor.send_signal(signal.SIGTERM)
        assert time_to_safe(instruments, asked_at, supervisor) < SAFE_WITHIN_S
        assert supervisor.wait(timeout=10) == 0
        assert time.monotonic() - asked_at < 5.0
    finally:
        stop_server(supervisor)
    log = supervisor.log_path.read_text()
    assert "made safe in" not in log  # the server switched off itself: nothing left to do


def test_with_the_supervisor_frozen_too_the_watchdog_timer_drops_the_enable_line(
    tmp_path, instruments
):
    supervisor, port = supervised(tmp_path, instruments)
    streamers = []
    try:
        in_acoustic(port)
        wait_for(lambda: any(instruments.coils_v))
        assert instruments.amplifiers_enabled
        supervisor.send_signal(signal.SIGSTOP)  # nothing left to make anything safe: the PC hangs
        rig = rig_pid(supervisor)
        streamers = children(rig)  # the coil streamer, which would ramp down by itself
        for streamer in streamers:
            os.kill(streamer, signal.SIGSTOP)
        killed_at = time.monotonic()
        os.kill(rig, signal.SIGKILL)
        wait_for(lambda: not instruments.amplifiers_enabled, timeout_s=10, interval_s=0.002)
        assert time.monotonic() - killed_at < SAFE_WITHIN_S  # its timeout: 0.5 s
        # the amplifiers are disabled by the card alone; the generator only software can reach
        assert instruments.generator.output.output_on
        assert any(instruments.coils_v)  # held, but no longer a current
    finally:
        for streamer in streamers:
            os.kill(streamer, signal.SIGKILL)
        supervisor.kill()
        supervisor.wait(timeout=10)
