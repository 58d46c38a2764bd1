"""The panel's files: the vendored libraries are the ones VENDOR.md names, byte for byte, and a
wheel of the package carries the whole panel (a non-editable install serves it too)."""

import hashlib
import re
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
WEB = ROOT / "web"


def vendored() -> dict[str, str]:
    """VENDOR.md's table: file → sha256."""
    rows = re.findall(
        r"^\| (vendor/\S+) \|.*\| ([0-9a-f]{64}) \|$", (WEB / "VENDOR.md").read_text(), re.M
    )
    return dict(rows)


def test_every_vendored_file_is_listed_with_its_hash_and_matches_it():
    listed = vendored()
    on_disk = {str(p.relative_to(WEB)) for p in (WEB / "vendor").rglob("*") if p.is_file()}
    assert set(listed) == on_disk
    for name, sha256 in listed.items():
        assert hashlib.sha256((WEB / name).read_bytes()).hexdigest() == sha256, name


def test_the_page_loads_only_files_that_are_here():
    page = (WEB / "index.html").read_text()
    assert not re.search(r"(src|href)=\"(https?:)?//", page)
    imports = re.findall(r'"\./(vendor/[^"]+)"', page)
    assert len(imports) == 4
    for name in imports:
        assert (WEB / name).is_file(), name
    for script in (WEB / "panel").glob("*.js"):
        for module in re.findall(r'from "([^"]+)"', script.read_text()):
            assert module in ("preact", "preact/hooks", "htm", "uplot") or (
                module.startswith("./") and (script.parent / module).is_file()
            ), f"{script.name} imports {module}"


def python(*arguments: str, cwd: Path = ROOT) -> str:
    """This interpreter run with `arguments`; its stdout (AssertionError with stderr on failure)."""
    done = subprocess.run(
        [sys.executable, *arguments], capture_output=True, text=True, timeout=600, cwd=cwd
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_a_wheel_carries_the_panel_and_an_installed_copy_finds_it(wheel, tmp_path):
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {str(p.relative_to(ROOT)) for p in WEB.rglob("*") if p.is_file()}
    assert expected <= names
    target = tmp_path / "installed"
    python(
        "-m",
        "pip",
        "install",
        "--no-deps",
        "--no-index",
        "--quiet",
        "--target",
        str(target),
        str(wheel),
    )
    # -S: no site-packages, so not the editable install of this tree: only the installed copy
    where = python(
        "-S",
        "-c",
        f"import sys; sys.path.insert(0, {str(target)!r}); "
        "from app.api_process.web import web_root; print(web_root())",
        cwd=tmp_path,
    )
    root = Path(where.strip())
    assert root == target / "web"
    assert (root / "index.html").is_file()
    assert (root / "vendor" / "swagger-ui" / "swagger-ui-bundle.js").is_file()
