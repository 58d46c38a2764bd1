"""The presets by name: every file under presets/ is one, a path stays a path, a name that is
neither is refused with the names there are, and each says what it is."""

from pathlib import Path

import pytest

from app.config import load_config
from app.presets import names, resolved, summary

PRESETS = Path(__file__).resolve().parents[2] / "presets"


@pytest.mark.parametrize("kind", ["rigs", "campaigns"])
def test_every_file_is_a_preset_by_its_name_and_says_what_it_is(kind):
    files = sorted(p.stem for p in (PRESETS / kind).glob("*.toml"))
    assert names(kind) == files
    for name in files:
        assert (
            resolved(Path(name), kind).read_bytes()
            == (PRESETS / kind / f"{name}.toml").read_bytes()
        )
        assert len(summary(kind, name)) > 20


def test_a_rig_by_name_is_its_file_and_the_default_is_the_defaults():
    assert load_config(Path("thesis-rig")).camera.fps == 143.0
    assert load_config(Path("default")) == load_config(None)


def test_a_path_stays_a_path_and_a_name_that_is_neither_is_refused(tmp_path):
    mine = tmp_path / "thesis-rig"  # a file of that name, given by its path
    assert resolved(mine, "rigs") == mine
    assert resolved(Path("rig.toml"), "rigs") == Path("rig.toml")  # its reader says it is missing
    with pytest.raises(ValueError, match=r"neither a file nor a preset.*thesis-rig"):
        resolved(Path("thesis"), "rigs")
