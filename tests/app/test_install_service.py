"""`helixlab install-service`: the systemd unit written for this installation, which systemd's
own checker accepts, whose ExecStart serves the rig as written with every line in the
journal's form; and the refusals a careful installer wants."""

import re
import shlex
import shutil
import signal
import subprocess
import time

import httpx
import pytest

from tests.console import helixlab
from tests.servers import REALTIME, free_port

pytestmark = REALTIME  # it serves on the wall clock


def installed_unit(tmp_path, *extra: str) -> str:
    unit = tmp_path / "helixlab.service"
    done = helixlab(
        "install-service", "--config", "thesis-rig", "--out", str(unit),
        "--data-dir", str(tmp_path / "data"), *extra,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "systemctl daemon-reload && systemctl enable --now helixlab" in done.stdout
    return unit.read_text()


def test_the_unit_names_this_installation_and_systemd_accepts_it(tmp_path):
    text = installed_unit(tmp_path)
    assert "@" not in text.replace("%t", "")  # every placeholder filled
    for line in ("Restart=on-failure", "LimitRTPRIO=20", "StandardError=journal"):
        assert line in text.splitlines()
    (command,) = [
        line[len("ExecStart=") :] for line in text.splitlines() if line.startswith("ExecStart=")
    ]
    program, *args = shlex.split(command)
    assert shutil.which(program)  # this installation's helixlab
    assert args[args.index("--config") + 1].endswith("presets/rigs/thesis-rig.toml")
    if shutil.which("systemd-analyze") is None:
        pytest.skip(
            "systemd-analyze is not installed: the unit's syntax was not checked by systemd"
        )
    (tmp_path / "data").mkdir()
    checked = subprocess.run(
        ["systemd-analyze", "verify", str(tmp_path / "helixlab.service")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert checked.stderr.strip() == "", checked.stderr  # it warns on stderr, whatever the code


def test_its_command_serves_and_logs_one_line_per_event_with_its_level(tmp_path):
    text = installed_unit(tmp_path)
    (command,) = [
        line[len("ExecStart=") :] for line in text.splitlines() if line.startswith("ExecStart=")
    ]
    args = shlex.split(command)
    port = free_port()
    args[args.index("--port") + 1] = str(port)
    (tmp_path / "data").mkdir()
    log = tmp_path / "journal.log"
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "JOURNAL_STREAM": "8:1234"}
    with log.open("wb") as stream:
        server = subprocess.Popen(args, stdout=stream, stderr=stream, env=env)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and server.poll() is None:
            try:
                if httpx.get(f"http://127.0.0.1:{port}/api/v1/state", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        assert server.poll() is None, log.read_text()
    finally:
        server.send_signal(signal.SIGTERM)
        code = server.wait(timeout=30)
    assert code == 0
    lines = log.read_text().splitlines()
    assert any("verdict: the rig stopped in order" in line for line in lines)
    for line in lines:  # the journal's form: a priority, the process, one event
        assert re.match(r"^<[0-7]>helixlab (serve|supervisor|rig|api): ", line), line


def test_it_refuses_what_would_not_serve_or_would_overwrite(tmp_path):
    installed_unit(tmp_path)
    unit = tmp_path / "helixlab.service"
    unit.write_text(unit.read_text() + "# edited by hand\n")
    again = helixlab("install-service", "--config", "thesis-rig", "--out", str(unit))
    assert again.returncode == 2
    assert "exists and differs" in again.stderr
    beyond = helixlab("install-service", "--config", "thesis-rig", "--host", "10.0.0.9", "--print")
    assert beyond.returncode == 2
    assert "needs [[server.tokens]]" in beyond.stderr
    nobody = helixlab("install-service", "--config", "default", "--user", "no-such-user", "--print")
    assert nobody.returncode == 2
    assert "no user 'no-such-user'" in nobody.stderr
