"""The project's wheel, built as a release would build it but from a copy of what the build reads
(pyproject.toml, the README, the packages it finds): the checkout's own `build/` and
`*.egg-info` are neither read nor written, so a build interrupted (or two at once) cannot spoil
the next. No build isolation: setuptools comes from the project's environment, nothing is
fetched."""

import fnmatch
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def build_wheel(scratch: Path) -> Path:
    """The wheel of this checkout, built in `scratch` (which it fills)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = project["tool"]["setuptools"]["packages"]["find"]["include"]
    source = scratch / "source"
    source.mkdir()
    for name in ("pyproject.toml", project["project"]["readme"]):
        shutil.copy2(ROOT / name, source / name)
    for package in ROOT.iterdir():
        if package.is_dir() and any(fnmatch.fnmatch(package.name, p) for p in patterns):
            shutil.copytree(
                package, source / package.name, ignore=shutil.ignore_patterns("__pycache__")
            )
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    dist = scratch / "dist"
    build = [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(dist), str(source)]
    done = subprocess.run(build, capture_output=True, text=True, timeout=300, cwd=scratch)
    assert done.returncode == 0, done.stderr
    (wheel,) = dist.glob("helixlab-*.whl")
    return wheel
