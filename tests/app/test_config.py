"""Configuration: defaults are the simulated rig; files are validated strictly."""

from pathlib import Path

import pytest

from app.config import TRANSDUCERS, RigConfig, load_config

LAB_EXAMPLE = Path(__file__).parents[2] / "presets" / "rigs" / "lab.example.toml"


def test_no_file_is_the_simulated_rig():
    config = load_config(None)
    assert config == RigConfig()
    assert config.coils.simulated
    assert config.generator.simulated
    assert config.camera.backend == "simulated"
    assert config.transducer.spec == TRANSDUCERS["V384-N-SU"]


def test_a_file_overrides_what_it_names(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(
        """
        seed = 7
        [coils.x]
        turns = 50
        radius_mm = 42
        daq_channel = "ao3"
        [camera]
        backend = "opencv"
        source = "run.avi"
        [transducer]
        profile = "A327-SU"
        """
    )
    config = load_config(path)
    assert config.seed == 7
    assert (config.coils.x.turns, config.coils.x.daq_channel) == (50, "ao3")
    assert config.coils.y == RigConfig().coils.y
    assert config.camera.source == "run.avi"
    assert config.transducer.spec.max_vpp == 300.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[coils.x]\nturn = 5\nradius_mm = 1\ndaq_channel = 'ao0'\nturns = 3", "coils.x.turn"),
        ("[channel]\ndiameter_mm = -3", "channel.diameter_mm"),
        ("[camera]\nroi_xy = [0, 0, 900, 10]", "does not fit"),
        ("[transducer]\nprofile = 'V999'", "transducer.profile"),
        ("[limits\nfield_max_mt = 5", "not valid TOML"),
    ],
)
def test_mistakes_are_named(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_config(path)


def test_a_missing_file_is_reported(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        load_config(tmp_path / "nope.toml")


def test_the_lab_example_is_valid_and_uses_real_instruments():
    config = load_config(LAB_EXAMPLE)
    assert not config.coils.simulated
    assert not config.generator.simulated
    assert config.camera.backend == "basler"
