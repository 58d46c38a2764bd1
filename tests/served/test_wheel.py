"""helixlab installed from its wheel into a fresh virtual environment and run from a directory
that is not the repository: the presets are package data, the same files as the repository's,
reachable by name; `serve --config thesis-rig` serves the panel, the docs and the API; a
campaign and a sweep run by name.

The wheel is this checkout's (`tests.wheel`: setuptools, no build isolation, nothing fetched),
installed with its own files only; its dependencies come from the project's environment, put
on the new one's path by a .pth file, so that the test measures the wheel, not an install."""

import json
import subprocess
import sys
import sysconfig
from pathlib import Path

import httpx
import pytest

from tests.servers import REALTIME, free_port, start_server, stop_server

pytestmark = REALTIME  # it serves the thesis rig (143 fps) on the wall clock
REPO = Path(__file__).resolve().parents[2]
SITE_PACKAGES = Path(sysconfig.get_paths()["purelib"])  # the project's environment's


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """The fresh environment's directory, with the wheel installed."""
    venv = tmp_path_factory.mktemp("installed") / "venv"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([*pip, "--python", str(python), "install", "--no-deps", str(wheel)], check=True)
    site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()
    )  # fmt: skip
    (site / "dependencies.pth").write_text(f"{SITE_PACKAGES}\n")
    return venv


def run(venv: Path, *args: str, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(venv / "bin" / "helixlab"), *args],
        capture_output=True, text=True, timeout=timeout, cwd=cwd,
    )  # fmt: skip


def test_the_installed_code_is_the_wheels_not_the_repositorys(installed, tmp_path):
    where = subprocess.run(
        [str(installed / "bin" / "python"), "-c", "import app, presets; print(app.__file__)"],
        capture_output=True, text=True, check=True, cwd=tmp_path,
    ).stdout  # fmt: skip
    assert where.startswith(str(installed))


def test_the_presets_ship_as_the_repositorys_own_files(installed, tmp_path):
    listed = run(installed, "presets", "--json", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    presets = json.loads(listed.stdout)
    assert {p["name"] for p in presets["rigs"]} == {"default", "thesis-rig", "lab.example"}
    assert {"acoustic-sweep", "gain-study", "hover-viscosity"} <= {
        p["name"] for p in presets["campaigns"]
    }
    for kind, entries in presets.items():
        for entry in entries:
            shipped = Path(entry["file"])
            assert shipped.is_relative_to(installed), shipped
            assert shipped.read_bytes() == (REPO / "presets" / kind / shipped.name).read_bytes()


def test_serve_by_name_gives_the_panel_the_docs_and_the_thesis_rig(installed, tmp_path):
    port = free_port()
    server = start_server(
        tmp_path / "data", port, virtual_time=False, config=Path("thesis-rig"),
        helixlab=installed / "bin" / "helixlab", cwd=tmp_path,
    )  # fmt: skip
    try:
        base = f"http://127.0.0.1:{port}"
        panel = httpx.get(f"{base}/", timeout=15)
        assert panel.status_code == 200
        assert "<title>" in panel.text
        assert httpx.get(f"{base}/docs", timeout=15).status_code == 200
        assert httpx.get(f"{base}/api/v1/state", timeout=15).status_code == 200
        drive = httpx.get(f"{base}/api/v1/settings/coils", timeout=15).json()
        assert drive["f_hover_hz"] == 18.0  # the thesis rig's, not the default rig's
    finally:
        stop_server(server)


def test_a_campaign_and_a_sweep_run_by_name(installed, tmp_path):
    campaign = run(
        installed, "campaign", "run", "acoustic-sweep", "--sim", "--virtual-time", "--json",
        cwd=tmp_path,
    )  # fmt: skip
    assert campaign.returncode == 0, campaign.stderr
    assert json.loads(campaign.stdout)["completed"]
    sweep = run(installed, "sweep", "hover-viscosity", "--workers", "2", cwd=tmp_path, timeout=600)
    assert sweep.returncode == 0, sweep.stderr
    assert (tmp_path / "hover-viscosity.sweep").is_dir()  # in the working directory
