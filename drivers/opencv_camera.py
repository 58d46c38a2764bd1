"""A camera through OpenCV's VideoCapture: a device index, a video file or a stream URL.

Requested width, height and frame rate are asked for and then read back: devices round them to
modes they support, and a file has its own; `open()` returns what was accepted. Frames are
delivered as 8-bit grey. A video file's frames carry its own timestamps; a device's, the time
since `open()`. The end of a file, or a device that stops delivering, is an `InstrumentError`.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from drivers.base import (
    CameraSettings,
    Frame,
    InstrumentDisconnectedError,
    InstrumentError,
    InstrumentTimeoutError,
)


class OpenCVCamera:
    buffered_frames = 1  # OpenCV's backends differ: none counted beyond the frame being read

    def __init__(
        self,
        source: int | str,
        *,
        width_px: int | None = None,
        height_px: int | None = None,
        fps: float | None = None,
    ) -> None:
        self.source = source
        self.requested = (width_px, height_px, fps)
        self._capture: cv2.VideoCapture | None = None
        self._number = -1
        self._opened_at_s = 0.0

    @property
    def is_file(self) -> bool:
        return isinstance(self.source, str) and "://" not in self.source

    def open(self) -> CameraSettings:
        capture = cv2.VideoCapture(self.source)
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
        return CameraSettings(
            width_px=int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            height_px=int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            fps=float(capture.get(cv2.CAP_PROP_FPS)),
        )

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if self._capture is None:
            raise InstrumentError("grab on a closed camera; open it first")
        if not self.is_file:
            self._capture.set(cv2.CAP_PROP_READ_TIMEOUT_MSEC, timeout_s * 1000.0)
        ok, image = self._capture.read()
        if not ok:
            if self.is_file:
                raise InstrumentDisconnectedError(f"the video {self.source!r} has no more frames")
            raise InstrumentTimeoutError(f"no frame from camera {self.source!r} in {timeout_s} s")
        self._number += 1
        if self.is_file:
            timestamp_s = self._capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        else:
            timestamp_s = time.monotonic() - self._opened_at_s
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return Frame(self._number, timestamp_s, np.ascontiguousarray(grey, dtype=np.uint8))

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None
