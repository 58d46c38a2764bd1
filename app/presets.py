"""The presets that ship with helixlab, by name: rigs (`--config thesis-rig`) and campaigns and
studies (`helixlab campaign run acoustic-sweep`, `helixlab sweep gain-study`).

They are the package's own files — `presets/rigs/*.toml` and `presets/campaigns/*.toml` in the
repository, package data in the wheel — read through importlib.resources, so an installed
helixlab has them wherever it runs. A path to a file is that file; a bare name (no directory)
that is not a file here is the preset of that name.
"""

from __future__ import annotations

from importlib import resources
from importlib.abc import Traversable
from pathlib import Path
from typing import Literal

Kind = Literal["rigs", "campaigns"]


def _folder(kind: Kind) -> Traversable:
    return resources.files("presets") / kind


def names(kind: Kind) -> list[str]:
    return sorted(f.name[:-5] for f in _folder(kind).iterdir() if f.name.endswith(".toml"))


def summary(kind: Kind, name: str) -> str:
    """What the preset is: the first sentence of its opening comment."""
    words = []
    for line in (_folder(kind) / f"{name}.toml").read_text().splitlines():
        if not line.startswith("#") or line.startswith("#   "):  # the comment, or its usage
            break
        words.append(line[1:].strip())
    text = " ".join(words)
    end = text.find(". ")
    return text if end < 0 else text[: end + 1]


def resolved(path: Path, kind: Kind) -> Path:
    """`path` itself where it is a file (or names one elsewhere), else the preset it names;
    ValueError listing the presets when it is neither."""
    if path.exists() or len(path.parts) != 1:
        return path
    preset = _folder(kind) / f"{path.name}.toml"
    if preset.is_file():
        with resources.as_file(preset) as file:  # a file on disk: wheels install unzipped
            return Path(file)
    if path.suffix in (".toml", ".json"):
        return path  # a file that is not there: its reader says so
    known = ", ".join(names(kind))
    raise ValueError(f"{path} is neither a file nor a preset ({kind}: {known})")
