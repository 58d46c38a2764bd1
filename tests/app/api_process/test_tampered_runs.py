"""A run's files as a careless hand or a full disk leaves them, each case a finding of the
audit: answered 500 (a header's fps a list or 1e308, event lines that are not events, `report`
a file, a cached report.json that is not one, a 5 000-character file name), served a page
cut short by a full disk ever after, or made one report twelve times for twelve callers.
Each is now a clear refusal, or a report made from what can be trusted; none is a 500."""

import asyncio
import errno
import json
import shutil
from concurrent.futures import ThreadPoolExecutor

import pytest

from app.api_process import reports
from app.report.__main__ import main as report_main
from tests.app.api_process.test_api import client_for, locked
from tests.polling import wait_for

HOLD = {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A client, and a finished run's id and directory (with a pristine copy beside it)."""
    root = tmp_path_factory.mktemp("tampered")
    with client_for(root) as client:
        locked(client)
        steps = [HOLD, {"action": "hover", "duration_s": 1}, {"action": "stop"}]
        campaign_id = client.post("/api/v1/campaigns", json={"steps": steps}).json()["id"]
        url = f"/api/v1/campaigns/{campaign_id}"
        done = wait_for(lambda: (c := client.get(url).json())["status"] == "completed" and c)
        (run_id,) = done["runs"]
        wait_for(lambda: client.get(f"/api/v1/runs/{run_id}").json()["status"] != "running")
        (directory,) = (root / "runs").iterdir()
        shutil.copytree(directory, root / "pristine")
        yield client, run_id, directory


@pytest.fixture
def run(recorded):
    client, run_id, directory = recorded
    yield client, run_id, directory
    shutil.rmtree(directory)
    shutil.copytree(directory.parent.parent / "pristine", directory)


def header_with(directory, **fields):
    path = directory / "run.json"
    path.write_text(json.dumps(json.loads(path.read_text()) | fields))


def report(client, run_id):
    return client.get(f"/api/v1/runs/{run_id}/report")


@pytest.mark.parametrize("fps", [[30], 1e308])
def test_a_header_whose_fps_is_no_frame_rate_is_refused_clearly(run, fps):
    client, run_id, directory = run
    header_with(directory, fps=fps)
    reply = report(client, run_id)
    assert reply.status_code == 409
    assert "run.json) has fps" in reply.json()["detail"]
    assert "not a frame rate" in reply.json()["detail"]


def test_event_lines_that_are_not_events_are_passed_over(run):
    client, run_id, directory = run
    with (directory / "events.jsonl").open("a") as events:
        for line in ("[1, 2]", '"text"', '{"kind": "setting", "acoustic": {}}', '{"frame": 3}'):
            events.write(line + "\n")
    made = report(client, run_id)
    assert made.status_code == 200, made.text
    assert made.json()["frames"] > 0


def test_a_cell_that_is_not_a_number_is_named_and_no_path_is_said(run):
    client, run_id, directory = run
    table = directory / "telemetry.csv"
    head, first, *rest = table.read_text().splitlines()
    x = head.split(",").index("x_mm")
    cells = first.split(",")
    cells[x] = "abc"
    table.write_text("\n".join([head, ",".join(cells), *rest]) + "\n")
    reply = report(client, run_id)
    assert reply.status_code == 409
    detail = reply.json()["detail"]
    assert f"run {run_id}/telemetry.csv: row 1: x_mm is 'abc', not a number" == detail
    assert str(directory.parent) not in detail


def test_a_report_that_cannot_be_written_there_is_refused_with_why(run):
    client, run_id, directory = run
    (directory / "report").write_text("a file where the report's directory goes")
    reply = report(client, run_id)
    assert reply.status_code == 409
    assert "the report cannot be written" in reply.json()["detail"]


@pytest.mark.parametrize(
    "cached",
    ["{}", '{"frames": NaN, "run_id": 1, "acoustic_windows": [], "not_computed": [],'
     ' "files": []}', "[" * 100_000],
    ids=["no keys", "a NaN", "too deep"],
)  # fmt: skip
def test_a_cached_report_that_is_not_one_is_made_again(run, cached):
    client, run_id, directory = run
    assert report(client, run_id).status_code == 200
    (directory / "report" / "report.json").write_text(cached)
    again = report(client, run_id)
    assert again.status_code == 200, again.text
    assert again.json()["frames"] > 0
    assert reports.cached(directory) == json.loads((directory / "report/report.json").read_text())


@pytest.mark.parametrize("header", ['{"fps": NaN}', '{"fps": 30, "gain": 1e400}'])
def test_a_header_that_is_not_json_s_own_is_not_served(run, header):
    client, run_id, directory = run
    (directory / "run.json").write_text(header)  # 1e400: Python's json reads infinity
    reply = client.get(f"/api/v1/runs/{run_id}")
    assert reply.status_code == 200
    assert reply.json()["header"] is None
    assert report(client, run_id).status_code == 200  # the table's own timing


def test_no_report_an_observer_reads_names_the_data_directory(run):
    client, run_id, directory = run
    made = report(client, run_id).json()
    assert made["source"] == directory.name
    page = client.get(made["html"]).text
    assert str(directory.parent) not in page
    assert str(directory.parent) not in json.dumps(made)


def test_a_file_name_of_five_thousand_characters_is_not_found(run):
    client, run_id, _ = run
    reply = client.get(f"/api/v1/runs/{run_id}/files/{'a' * 5_000}")
    assert reply.status_code == 404
    assert len(reply.text) < 200
    part = "/".join(["b" * 300] * 3)  # each part over the file system's 255
    assert client.get(f"/api/v1/runs/{run_id}/files/{part[:250]}").status_code == 404


def test_a_full_disk_leaves_no_page_cut_short_and_answers_507(run, monkeypatch):
    client, run_id, directory = run
    real = type(directory).write_text

    def full_after_half(path, text, *args, **kwargs):
        if path.name == "report.html.tmp":
            real(path, text[: len(text) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, text, *args, **kwargs)

    monkeypatch.setattr(type(directory), "write_text", full_after_half)
    assert report_main([str(directory)]) == 3  # what the API's report process exits with
    monkeypatch.undo()
    made = sorted(p.name for p in (directory / "report").iterdir())
    assert "report.html" not in made
    assert "report.html.tmp" not in made
    assert "report.json" not in made
    assert reports.cached(directory) is None

    async def full(*_):
        raise OSError(errno.ENOSPC, "the report cannot be written: No space left on device")

    monkeypatch.setattr(reports.Reports, "_make", full)
    reply = report(client, run_id)
    assert reply.status_code == 507
    assert reply.json()["detail"] == "the report cannot be written: No space left on device"


def test_twelve_callers_of_one_report_wait_for_one_making(run, monkeypatch):
    client, run_id, _ = run
    made = []
    real = asyncio.create_subprocess_exec

    async def counted(*args, **kwargs):
        made.append(args)
        return await real(*args, **kwargs)

    monkeypatch.setattr(reports.asyncio, "create_subprocess_exec", counted)
    with ThreadPoolExecutor(12) as callers:
        replies = list(callers.map(lambda _: report(client, run_id), range(12)))
    assert [r.status_code for r in replies] == [200] * 12
    assert len({r.text for r in replies}) == 1
    assert len(made) == 1
    assert client.get("/api/v1/state").status_code == 200


def test_no_reply_to_an_observer_names_the_data_directory(recorded):
    """Audit finding: absolute paths of the data directory appeared in replies."""
    client, run_id, directory = recorded
    root = str(directory.parent.parent)
    assert report(client, run_id).status_code == 200
    campaign_id = client.get("/api/v1/campaigns").json()["campaigns"][0]["id"]
    paths = client.get("/openapi.json").json()["paths"]
    gets = [p for p, ops in paths.items() if "get" in ops and "{name}" not in p]
    assert len(gets) >= 10
    for path in gets:
        url = path.replace("{run_id}", run_id).replace("{campaign_id}", campaign_id)
        reply = client.get(url)
        assert reply.status_code == 200, (url, reply.text)
        assert root not in reply.text, url


def test_reports_wait_in_a_bounded_queue(tmp_path, monkeypatch):
    """Beyond MAX_JOBS runs' reports being made or waiting, a caller is told to ask again."""
    monkeypatch.setattr(reports, "MAX_JOBS", 2)
    release = asyncio.Event()

    async def slow(self, directory):
        await release.wait()
        return {"run": directory.name}

    monkeypatch.setattr(reports.Reports, "_make", slow)

    async def ask_for_three() -> list[object]:
        queue = reports.Reports()
        waiting = [asyncio.create_task(queue.report(tmp_path / n)) for n in ("a", "b", "a")]
        await asyncio.sleep(0)
        with pytest.raises(reports.RigError, match="2 reports are being made"):
            await queue.report(tmp_path / "c")
        release.set()
        return await asyncio.gather(*waiting)

    assert asyncio.run(ask_for_three()) == [{"run": "a"}, {"run": "b"}, {"run": "a"}]


@pytest.mark.parametrize("viscosity_pa_s", [1e-30, 1e30])
def test_a_header_whose_fluid_is_no_fluid_is_not_a_server_error(run, viscosity_pa_s):
    """The audit's 37th run: a viscosity of 1e-30 Pa·s answered 500."""
    client, run_id, directory = run
    header = json.loads((directory / "run.json").read_text())
    header["config"]["fluid"]["viscosity_pa_s"] = viscosity_pa_s
    (directory / "run.json").write_text(json.dumps(header))
    reply = report(client, run_id)
    assert reply.status_code in (200, 409), reply.text
    json.loads(reply.text)
