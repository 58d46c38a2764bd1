"""Where the browser panel's files are: the `web` folder, installed with the package (a wheel
carries it as package data; an editable install finds it in the source tree)."""

from __future__ import annotations

import importlib.util
from pathlib import Path


def web_root() -> Path:
    """The folder holding `index.html`, the panel's scripts and the vendored libraries.

    `web` has no Python in it, so it is a namespace package: its spec lists folders, not a file.
    """
    spec = importlib.util.find_spec("web")
    folders = [] if spec is None else list(spec.submodule_search_locations or [])
    for folder in map(Path, folders):
        if (folder / "index.html").is_file():
            return folder
    raise FileNotFoundError(f"the browser panel is missing: no web/index.html in {folders}")
