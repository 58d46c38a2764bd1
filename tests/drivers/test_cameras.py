"""The OpenCV camera on real video files, the Basler camera on pylon's own emulator."""

import contextlib
import functools
import os
import threading
import time
from types import SimpleNamespace

os.environ.setdefault("PYLON_CAMEMU", "1")  # before pypylon is first imported

import cv2
import numpy as np
import pytest

from drivers.base import (
    CameraSettings,
    InstrumentDisconnectedError,
    InstrumentError,
    InstrumentTimeoutError,
    check_frame_rate,
)
from drivers.basler import BaslerCamera, _to_increment
from drivers.opencv_camera import OpenCVCamera
from tests.servers import REALTIME

pytestmark = REALTIME  # the cameras' frames on the wall clock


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


def test_basler_exposure_and_gain_are_set_by_hand_and_read_back():
    settings = BaslerCamera(fps=50.0, exposure_us=5000.0, gain_db=6.0).open()
    assert settings.exposure_us == pytest.approx(5000.0)
    assert settings.gain_db == pytest.approx(6.0, abs=0.01)  # the camera's own gain steps
    assert settings.fps == pytest.approx(50.0)  # its resulting frame rate, read back


def test_a_basler_camera_whose_configuration_fails_is_closed_again(monkeypatch):
    """Left open, the camera stayed held by a process that had given up on it."""
    from pypylon import pylon

    made = []
    real = pylon.InstantCamera

    def recorded(device):
        made.append(real(device))
        return made[-1]

    monkeypatch.setattr(pylon, "InstantCamera", recorded)
    with pytest.raises(InstrumentError, match=r"cannot configure.*Exposure"):
        BaslerCamera(exposure_us=1e9).open()  # beyond the camera's range
    (camera,) = made
    assert not camera.IsOpen()


@pytest.mark.parametrize(("resulting", "refused"), [(143.0, False), (141.6, False), (100.0, True)])
def test_a_camera_slower_than_asked_is_refused(resulting, refused):
    """AcquisitionFrameRate is an upper limit: an exposure longer than the frame period caps
    the rate the camera runs at, which the loop would otherwise take for 143 fps."""
    if refused:
        with pytest.raises(InstrumentError, match="runs at 100 fps with an exposure of 9000 µs"):
            check_frame_rate(143.0, resulting, 9000.0)
    else:
        check_frame_rate(143.0, resulting, 5000.0)


class LiveSource:
    """A live OpenCV source as the backends behave: `read()` blocks until a frame is due —
    for ever, once `stalled` — and returns early only when released."""

    def __init__(self, source, api, params, *, fps=200.0):
        assert params[0] == cv2.CAP_PROP_OPEN_TIMEOUT_MSEC  # asked for at open, as documented
        self.period_s, self.stalled = 1.0 / fps, threading.Event()
        self.released = threading.Event()

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return True

    def set(self, prop, value):
        return True

    def get(self, prop):
        return {cv2.CAP_PROP_FRAME_WIDTH: 64, cv2.CAP_PROP_FRAME_HEIGHT: 48}.get(prop, 0.0)

    def read(self):
        if self.stalled.is_set():
            self.released.wait()  # for ever, until released
            return False, None
        if self.released.wait(self.period_s):
            return False, None
        return True, np.zeros((48, 64, 3), np.uint8)

    def release(self):
        self.released.set()


def test_a_live_source_that_stops_delivering_times_out_instead_of_blocking():
    """OpenCV's read timeout is an open-time setting of two backends only: `read()` on any
    other blocked the engine's thread for ever (and, supervised, the server was killed)."""
    sources: list[LiveSource] = []

    def opened(*arguments):
        sources.append(LiveSource(*arguments))
        return sources[-1]

    camera = OpenCVCamera(0, capture_factory=opened)
    camera.open()
    try:
        assert camera.grab(timeout_s=1.0).image.shape == (48, 64)
        sources[0].stalled.set()
        time.sleep(0.05)
        with contextlib.suppress(InstrumentTimeoutError):
            camera.grab(timeout_s=0.05)  # the frame the reader still held, if any
        started = time.monotonic()
        with pytest.raises(InstrumentTimeoutError):
            camera.grab(timeout_s=0.2)
        assert time.monotonic() - started < 5.0  # it returned: the read is stuck, not the loop
    finally:
        camera.close()


def test_frames_a_late_loop_did_not_take_show_as_gaps_and_are_counted():
    camera = OpenCVCamera(0, capture_factory=LiveSource)
    camera.open()
    try:
        first = camera.grab(timeout_s=1.0)
        time.sleep(0.1)  # 20 frames at 200 fps
        later = camera.grab(timeout_s=1.0)
    finally:
        camera.close()
    assert later.number - first.number > 10
    assert camera.frames_lost == later.number - first.number - 1
    assert later.timestamp_s - first.timestamp_s == pytest.approx(0.1, abs=0.05)


def test_after_a_stall_the_basler_says_how_many_frames_wait_behind_the_one_grabbed():
    """Grabbed one by one, every frame is kept, the oldest first: after a stall the loop must
    know that newer ones wait, or it steers on frames up to ten periods old."""
    camera = BaslerCamera(width_px=320, height_px=240, fps=100.0)
    camera.open()
    try:
        first = camera.grab(timeout_s=2.0)
        assert camera.frames_waiting() <= 1
        time.sleep(0.3)  # 30 frame periods: the ten buffers fill
        oldest = camera.grab(timeout_s=2.0)
        waiting = camera.frames_waiting()
        rest = [camera.grab(timeout_s=2.0) for _ in range(waiting)]
    finally:
        camera.close()
    assert waiting == BaslerCamera.buffered_frames - 1
    assert oldest.number == first.number + 1  # the oldest kept, not the newest
    assert [f.number for f in rest] == list(range(oldest.number + 1, oldest.number + 1 + waiting))


def test_a_live_opencv_source_says_whether_a_newer_frame_has_arrived():
    camera = OpenCVCamera(0, capture_factory=functools.partial(LiveSource, fps=10.0))
    camera.open()
    try:
        camera.grab(timeout_s=1.0)
        time.sleep(0.35)  # 3 frames at 10 fps: the reader keeps the latest
        assert camera.frames_waiting() == 1
        camera.grab(timeout_s=1.0)
        assert camera.frames_waiting() == 0
    finally:
        camera.close()
