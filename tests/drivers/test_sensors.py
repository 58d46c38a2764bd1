"""The acA2440-75um's readout against its data sheet: 75 fps on the whole 2448 × 2048 sensor,
143 fps on 1080 rows; the simulated camera and the configuration refuse what it cannot do."""

import pytest

from app.config import RigConfig
from drivers.base import InstrumentError
from drivers.sensors import SENSORS
from simulators.camera import SimulatedCamera
from simulators.renderer import CameraLayout
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig

BASLER = SENSORS["acA2440-75um"]


def test_the_data_sheets_modes_are_readable_and_no_faster():
    assert BASLER.problem(2448, 2048, (0, 0), 75.0) is None  # full frame
    assert BASLER.problem(2448, 1080, (0, 0), 143.0) is None  # the fast region
    assert BASLER.problem(576, 740, (936, 654), 143.0) is None  # the lab's views, centred
    assert "up to 75.4" in BASLER.problem(2448, 2048, (0, 0), 143.0)
    assert "up to 143 fps" in BASLER.problem(2448, 1080, (0, 0), 150.0)
    assert "does not fit" in BASLER.problem(576, 740, (2000, 0), 30.0)


def test_the_simulated_camera_refuses_a_rate_its_sensor_cannot_read():
    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")))
    full = CameraLayout(width_px=2448, height_px=2048)
    camera = SimulatedCamera(twin, full, fps=75.0, sensor=BASLER)
    camera.open()
    frame = camera.grab()  # the full frame, at its full rate
    assert frame.image.shape == (2048, 2448)
    assert frame.timestamp_s == pytest.approx(1 / 75.0)
    with pytest.raises(InstrumentError, match=r"2048 rows at up to 75\.41 fps, not 143"):
        SimulatedCamera(twin, full, fps=143.0, sensor=BASLER).open()


def test_the_configuration_says_which_limit_a_camera_setting_passes():
    camera = {"model": "acA2440-75um", "width_px": 576, "height_px": 740}
    assert RigConfig.model_validate({"camera": {**camera, "fps": 143.0}}).camera.fps == 143.0
    with pytest.raises(ValueError, match=r"740 rows at up to 208\.7 fps, not 300"):
        RigConfig.model_validate({"camera": {**camera, "fps": 300.0}})
    with pytest.raises(ValueError, match="does not fit"):
        RigConfig.model_validate({"camera": {**camera, "sensor_offset_px": (2000, 0)}})
