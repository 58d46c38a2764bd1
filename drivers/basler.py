"""Basler cameras (the lab's acA2440-75um, USB3) through pypylon, Basler's official binding.

Mono8 pixels; an optional region of interest (a smaller region allows more than 75 fps) and
frame rate; every value is read back after setting, since the camera rounds to its increments.
Frames keep the camera's own block ID, so a dropped frame shows as a gap in the numbers, and
its hardware timestamp (in ticks of `timestamp_tick_s`) where the camera has one.

Without a camera, pylon's emulator stands in: set PYLON_CAMEMU=1 (the number of emulated
cameras) before the first import of pypylon.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from drivers.base import (
    CameraSettings,
    Frame,
    InstrumentDisconnectedError,
    InstrumentError,
    InstrumentTimeoutError,
)

try:  # pypylon is an optional extra: `pip install helixlab[basler]`
    from pypylon import genicam, pylon
except ImportError:  # pragma: no cover - exercised only where pypylon is missing
    pylon = genicam = None


class BaslerCamera:
    buffered_frames = 10  # pylon's MaxNumBuffer default, which this driver leaves as it is

    def __init__(
        self,
        serial: str | None = None,
        *,
        width_px: int | None = None,
        height_px: int | None = None,
        offset_x_px: int = 0,
        offset_y_px: int = 0,
        fps: float | None = None,
        exposure_us: float | None = None,
        timestamp_tick_s: float = 1e-9,  # USB3 cameras count nanoseconds
    ) -> None:
        if pylon is None:
            raise InstrumentError(
                "pypylon is not installed: install helixlab[basler] for Basler cameras"
            )
        self.serial = serial
        self.settings = (width_px, height_px, offset_x_px, offset_y_px, fps, exposure_us)
        self.timestamp_tick_s = timestamp_tick_s
        self._camera: Any = None
        self._first_stamp: int | None = None
        self._opened_at_s = 0.0

    def open(self) -> CameraSettings:
        factory = pylon.TlFactory.GetInstance()
        devices = factory.EnumerateDevices()
        chosen = [d for d in devices if self.serial in (None, d.GetSerialNumber())]
        if not chosen:
            found = ", ".join(f"{d.GetModelName()} {d.GetSerialNumber()}" for d in devices)
            raise InstrumentDisconnectedError(
                f"no Basler camera with serial {self.serial!r} (found: {found or 'none'})"
            )
        try:
            camera = pylon.InstantCamera(factory.CreateDevice(chosen[0]))
            camera.Open()
            self._configure(camera)
            camera.StartGrabbing(pylon.GrabStrategy_OneByOne)
        except genicam.GenericException as error:
            raise InstrumentError(f"cannot open the Basler camera: {error}") from error
        self._camera = camera
        self._first_stamp = None
        self._opened_at_s = time.monotonic()
        return CameraSettings(
            width_px=int(camera.Width.Value),
            height_px=int(camera.Height.Value),
            fps=float(camera.AcquisitionFrameRate.Value),
        )

    def _configure(self, camera: Any) -> None:
        width, height, offset_x, offset_y, fps, exposure_us = self.settings
        camera.PixelFormat.Value = "Mono8"
        camera.OffsetX.Value = 0  # so any width fits before the offset is set
        camera.OffsetY.Value = 0
        if width is not None:
            camera.Width.Value = _to_increment(camera.Width, width)
        if height is not None:
            camera.Height.Value = _to_increment(camera.Height, height)
        camera.OffsetX.Value = _to_increment(camera.OffsetX, offset_x)
        camera.OffsetY.Value = _to_increment(camera.OffsetY, offset_y)
        if fps is not None:
            camera.AcquisitionFrameRateEnable.Value = True
            camera.AcquisitionFrameRate.Value = float(fps)
        if exposure_us is not None:
            camera.ExposureTime.Value = float(exposure_us)

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if self._camera is None:
            raise InstrumentError("grab on a closed camera; open it first")
        try:
            result = self._camera.RetrieveResult(
                max(1, round(timeout_s * 1000)), pylon.TimeoutHandling_Return
            )
        except genicam.GenericException as error:
            raise InstrumentDisconnectedError(f"lost the Basler camera: {error}") from error
        if not result.IsValid():
            raise InstrumentTimeoutError(f"no frame from the Basler camera in {timeout_s} s")
        try:
            if not result.GrabSucceeded():
                raise InstrumentError(f"Basler grab failed: {result.GetErrorDescription()}")
            image = np.array(result.Array, dtype=np.uint8, copy=True)
            number, stamp = int(result.GetBlockID()), int(result.TimeStamp)
        finally:
            result.Release()
        if self._first_stamp is None:
            self._first_stamp = stamp  # 0: a camera (or the emulator) without a clock
        if self._first_stamp:
            timestamp_s = (stamp - self._first_stamp) * self.timestamp_tick_s
        else:
            timestamp_s = time.monotonic() - self._opened_at_s
        return Frame(number, timestamp_s, image)

    def close(self) -> None:
        camera, self._camera = self._camera, None
        if camera is not None:
            camera.StopGrabbing()
            camera.Close()


def _to_increment(node: Any, value: int) -> int:
    """The nearest value the camera accepts for an integer feature (min, max, increment)."""
    low, high, step = int(node.Min), int(node.Max), int(node.Inc)
    return int(min(max(low + round((value - low) / step) * step, low), high))
