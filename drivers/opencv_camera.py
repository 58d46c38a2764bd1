"""A camera through OpenCV's VideoCapture: a device index, a video file or a stream URL.

Requested width, height and frame rate are asked for and then read back: devices round them to
modes they support, and a file has its own; `open()` returns what was accepted. Frames are
delivered as 8-bit grey. The end of a file, or a device that stops delivering, is an
`InstrumentError`.

A file is read when a frame is asked for, and its frames carry the file's own timestamps. A
live source (a device, a stream) is read by a thread of its own, as fast as it delivers: OpenCV
documents its read timeout as an open-time parameter of the FFmpeg and GStreamer backends only,
so `read()` can block for ever — on the reader, not on the loop, which waits for a frame at most
its `timeout_s`. Each frame is stamped when the reader received it (the backend's own stamp,
`CAP_PROP_POS_MSEC`, where it gives one), and numbered as read: a frame the loop did not take
before the next arrived is lost, and shows as a gap in the numbers (`frames_lost` counts them).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from drivers.base import (
    CameraSettings,
    Frame,
    InstrumentDisconnectedError,
    InstrumentError,
    InstrumentTimeoutError,
)

OPEN_TIMEOUT_MS = 5000  # FFmpeg and GStreamer: how long opening a stream may take


class OpenCVCamera:
    buffered_frames = 1  # the frame the reader holds for the loop

    def __init__(
        self,
        source: int | str,
        *,
        width_px: int | None = None,
        height_px: int | None = None,
        fps: float | None = None,
        capture_factory: Callable[..., Any] = cv2.VideoCapture,
    ) -> None:
        self.source = source
        self.requested = (width_px, height_px, fps)
        self._capture_factory = capture_factory
        self._capture: Any = None
        self._number = -1
        self._opened_at_s = 0.0
        self._reader: threading.Thread | None = None
        self._latest: Frame | None = None
        self._arrived = threading.Condition()
        self._stop = threading.Event()
        self._ended: str | None = None  # why the live source stopped delivering
        self.frames_lost = 0

    @property
    def is_file(self) -> bool:
        return isinstance(self.source, str) and "://" not in self.source

    def open(self) -> CameraSettings:
        timeouts = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, OPEN_TIMEOUT_MS]
        capture = self._capture_factory(self.source, cv2.CAP_ANY, timeouts)
        if not capture.isOpened():
            raise InstrumentDisconnectedError(
                f"OpenCV cannot open the camera source {self.source!r}"
            )
        width, height, fps = self.requested
        for prop, value in (
            (cv2.CAP_PROP_FRAME_WIDTH, width),
            (cv2.CAP_PROP_FRAME_HEIGHT, height),
            (cv2.CAP_PROP_FPS, fps),
        ):
            if value is not None and not self.is_file:
                capture.set(prop, float(value))
        self._capture = capture
        self._number = -1
        self._opened_at_s = time.monotonic()
        self._latest, self._ended = None, None
        self.frames_lost = 0
        accepted = CameraSettings(
            width_px=int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            height_px=int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            fps=float(capture.get(cv2.CAP_PROP_FPS)),
        )
        if not self.is_file:
            self._stop.clear()
            self._reader = threading.Thread(target=self._read_live, name="camera", daemon=True)
            self._reader.start()
        return accepted

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if self._capture is None:
            raise InstrumentError("grab on a closed camera; open it first")
        if self.is_file:
            return self._read_file()
        with self._arrived:
            self._arrived.wait_for(lambda: self._latest is not None or self._ended, timeout_s)
            frame, self._latest = self._latest, None
        if frame is not None:
            return frame
        if self._ended:
            raise InstrumentDisconnectedError(self._ended)
        raise InstrumentTimeoutError(f"no frame from camera {self.source!r} in {timeout_s} s")

    def frames_waiting(self) -> int:
        """A live source: 1 if a newer frame has arrived since the last grab (the reader keeps
        only the latest). A video file: 0, its frames are played, not waiting."""
        with self._arrived:
            return int(self._latest is not None)

    def _read_file(self) -> Frame:
        ok, image = self._capture.read()
        if not ok:
            raise InstrumentDisconnectedError(f"the video {self.source!r} has no more frames")
        self._number += 1
        timestamp_s = self._capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        return Frame(self._number, timestamp_s, _grey(image))

    def _read_live(self) -> None:
        """On the reader: every frame the source delivers, the latest kept for the loop."""
        capture = self._capture
        while not self._stop.is_set():
            ok, image = capture.read()
            received_s = time.monotonic() - self._opened_at_s
            if self._stop.is_set():
                return
            if not ok:
                with self._arrived:
                    self._ended = f"camera {self.source!r} stopped delivering frames"
                    self._arrived.notify_all()
                return
            stamp_ms = float(capture.get(cv2.CAP_PROP_POS_MSEC) or 0.0)
            self._number += 1
            # the backend's own stamp of the buffer where it gives one (V4L2's, say)
            timestamp_s = stamp_ms / 1000.0 if stamp_ms > 0.0 else received_s
            frame = Frame(self._number, timestamp_s, _grey(image))
            with self._arrived:
                if self._latest is not None:
                    self.frames_lost += 1
                self._latest = frame
                self._arrived.notify_all()

    def close(self) -> None:
        """The reader stopped (it finishes the read it is in), then the capture released. A
        reader stuck in `read()` is left with its capture: releasing one under a read can
        crash OpenCV's backends, and the reader is a daemon."""
        self._stop.set()
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.join(timeout=1.0)
        capture, self._capture = self._capture, None
        if capture is not None and (reader is None or not reader.is_alive()):
            capture.release()


def _grey(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return np.ascontiguousarray(grey, dtype=np.uint8)
