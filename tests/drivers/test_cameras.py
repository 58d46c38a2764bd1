"""The OpenCV camera on real video files, the Basler camera on pylon's own emulator."""

import os
from types import SimpleNamespace

os.environ.setdefault("PYLON_CAMEMU", "1")  # before pypylon is first imported

import cv2
import numpy as np
import pytest

from drivers.base import CameraSettings, InstrumentDisconnectedError, InstrumentError
from drivers.basler import BaslerCamera, _to_increment
from drivers.opencv_camera import OpenCVCamera


@pytest.fixture
def video(tmp_path):
    """Five lossless (FFV1) 64 × 48 grey frames at 25 fps."""
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(
        str(path), cv2.VideoWriter_fourcc(*"FFV1"), 25.0, (64, 48), isColor=False
    )
    frames = [np.random.default_rng(i).integers(0, 256, (48, 64), dtype=np.uint8) for i in range(5)]
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path, frames


def test_opencv_reads_a_video_file_frame_by_frame(video):
    path, frames = video
    camera = OpenCVCamera(str(path))
    assert camera.open() == CameraSettings(64, 48, 25.0)
    got = [camera.grab() for _ in range(5)]
    assert [f.number for f in got] == [0, 1, 2, 3, 4]
    for frame, original in zip(got, frames, strict=True):
        assert frame.image.dtype == np.uint8
        assert frame.image.ndim == 2
        np.testing.assert_array_equal(frame.image, original)
    times = [f.timestamp_s for f in got]
    np.testing.assert_allclose(np.diff(times), 1 / 25)
    with pytest.raises(InstrumentDisconnectedError, match="no more frames"):
        camera.grab()
    camera.close()


def test_opencv_says_what_it_cannot_open(tmp_path):
    with pytest.raises(InstrumentDisconnectedError, match="cannot open"):
        OpenCVCamera(str(tmp_path / "missing.avi")).open()
    with pytest.raises(InstrumentError, match="closed"):
        OpenCVCamera(0).grab()


def test_basler_emulator_region_of_interest_and_frames():
    camera = BaslerCamera(width_px=640, height_px=480, offset_x_px=16, fps=50.0)
    settings = camera.open()
    try:
        assert (settings.width_px, settings.height_px) == (640, 480)
        assert settings.fps == pytest.approx(50.0)
        frames = [camera.grab(timeout_s=2.0) for _ in range(4)]
    finally:
        camera.close()
    assert [f.number for f in frames] == [0, 1, 2, 3]  # the camera's own block IDs
    assert all(f.image.shape == (480, 640) and f.image.dtype == np.uint8 for f in frames)
    assert np.all(np.diff([f.timestamp_s for f in frames]) > 0)
    assert frames[0].image.std() > 0  # the emulator's test pattern, not a blank


@pytest.mark.parametrize(("asked", "accepted"), [(641, 640), (643, 644), (10, 16), (5000, 2448)])
def test_basler_settings_round_to_the_cameras_increments(asked, accepted):
    # The acA2440-75um's Width: 16 … 2448 in steps of 4.
    width = SimpleNamespace(Min=16, Max=2448, Inc=4)
    assert _to_increment(width, asked) == accepted


def test_basler_by_serial_and_a_missing_one():
    camera = BaslerCamera(serial="0815-0000")
    camera.open()
    camera.close()
    with pytest.raises(InstrumentDisconnectedError, match="0815-0000"):
        BaslerCamera(serial="12345678").open()
