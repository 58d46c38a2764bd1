"""Basler cameras (the lab's acA2440-75um, USB3) through pypylon, Basler's official binding.

Mono8 pixels; an optional region of interest (a smaller region allows more than 75 fps; the
sensor's centring switched off so the offsets hold) and frame rate; exposure and gain set by
hand, their auto modes off (a brightness that changes mid-run moves the vision's threshold).
Every value is read back after setting: sizes round to the camera's increments, an offset the
camera cannot take exactly is refused (it would move every position), and the rate reported is
the camera's resulting frame rate — `AcquisitionFrameRate` is only an upper limit, which the
exposure or the link can undercut — refused when it is below the one asked.

Frames keep the camera's own block ID, so a dropped frame shows as a gap in the numbers, and
its hardware timestamp in ticks of the camera's own tick frequency where it reports one (GigE),
else of `timestamp_tick_s` (USB3 cameras count nanoseconds). An incomplete frame (a USB3 packet
lost) is counted in `incomplete_frames` and skipped, not a fault. A camera whose configuration
fails is closed again. Features are looked up by their SFNC 2 name (USB3) and then by their
older `…Abs` name (GigE, pylon's emulator).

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
    check_frame_rate,
)

try:  # pypylon is an optional extra: `pip install helixlab[basler]`
    from pypylon import genicam, pylon
except ImportError:  # pragma: no cover - exercised only where pypylon is missing
    pylon = genicam = None


class BaslerCamera:
    buffered_frames = 10  # pylon's MaxNumBuffer default, set explicitly: the heartbeat counts it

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
        gain_db: float | None = None,
        timestamp_tick_s: float = 1e-9,  # USB3 cameras count nanoseconds
    ) -> None:
        if pylon is None:
            raise InstrumentError(
                "pypylon is not installed: install helixlab[basler] for Basler cameras"
            )
        self.serial = serial
        self.settings = (width_px, height_px, offset_x_px, offset_y_px, fps, exposure_us, gain_db)
        self.timestamp_tick_s = timestamp_tick_s
        self.incomplete_frames = 0
        self._camera: Any = None
        self._first_stamp: int | None = None
        self._opened_at_s = 0.0

    def open(self) -> CameraSettings:
        factory = pylon.TlFactory.GetInstance()
        devices = factory.EnumerateDevices()
        chosen = [d for d in devices if self.serial in (None, d.GetSerialNumber())]
        if not chosen:
            found = ", ".join(f"{d.GetModelName()} {d.GetSerialNumber()}" for d in devices)
            which = "" if self.serial is None else f" with serial {self.serial!r}"
            raise InstrumentDisconnectedError(f"no Basler camera{which} (found: {found or 'none'})")
        try:
            camera = pylon.InstantCamera(factory.CreateDevice(chosen[0]))
            camera.Open()
        except genicam.GenericException as error:
            raise InstrumentError(f"cannot open the Basler camera: {error}") from error
        try:
            accepted = self._configure(camera)
            camera.MaxNumBuffer.SetValue(self.buffered_frames)
            camera.StartGrabbing(pylon.GrabStrategy_OneByOne)
        except genicam.GenericException as error:
            camera.Close()  # or the next open finds it held
            raise InstrumentError(f"cannot configure the Basler camera: {error}") from error
        except InstrumentError:
            camera.Close()
            raise
        self._camera = camera
        self._first_stamp = None
        self._opened_at_s = time.monotonic()
        return accepted

    def _configure(self, camera: Any) -> CameraSettings:
        """Everything set, then read back: what the camera accepted."""
        width, height, offset_x, offset_y, fps, exposure_us, gain_db = self.settings
        camera.PixelFormat.Value = "Mono8"
        for centring in ("CenterX", "CenterY"):  # centred, the sensor ignores the offsets
            if _has(camera, centring):
                getattr(camera, centring).Value = False
        camera.OffsetX.Value = 0  # so any width fits before the offset is set
        camera.OffsetY.Value = 0
        if width is not None:
            camera.Width.Value = _to_increment(camera.Width, width)
        if height is not None:
            camera.Height.Value = _to_increment(camera.Height, height)
        for name, asked in (("OffsetX", offset_x), ("OffsetY", offset_y)):
            node = getattr(camera, name)
            node.Value = _to_increment(node, asked)
            if int(node.Value) != asked:
                raise InstrumentError(
                    f"the Basler camera cannot take {name} {asked} (it takes {int(node.Value)} "
                    f"in steps of {int(node.Inc)}): set [camera] sensor_offset_px to one it takes"
                )
        for auto in ("ExposureAuto", "GainAuto"):
            if _has(camera, auto):
                getattr(camera, auto).Value = "Off"
        exposure = _feature(camera, "ExposureTime", "ExposureTimeAbs")
        if exposure_us is not None:
            exposure.Value = float(exposure_us)
        gain = _feature(camera, "Gain", "GainAbs")
        if gain_db is not None:
            gain.Value = float(gain_db)
        if fps is not None:
            camera.AcquisitionFrameRateEnable.Value = True
            _feature(camera, "AcquisitionFrameRate", "AcquisitionFrameRateAbs").Value = float(fps)
        tick = _feature(camera, "GevTimestampTickFrequency", "TimestampTickFrequency", need=False)
        if tick is not None and int(tick.Value) > 0:
            self.timestamp_tick_s = 1.0 / int(tick.Value)
        resulting_fps = float(_feature(camera, "ResultingFrameRate", "ResultingFrameRateAbs").Value)
        accepted = CameraSettings(
            width_px=int(camera.Width.Value),
            height_px=int(camera.Height.Value),
            fps=resulting_fps,
            exposure_us=float(exposure.Value),
            gain_db=float(gain.Value),
        )
        if fps is not None:
            check_frame_rate(fps, resulting_fps, accepted.exposure_us)
        return accepted

    def grab(self, timeout_s: float = 1.0) -> Frame:
        """The next whole frame within `timeout_s` (incomplete ones are counted and skipped)."""
        if self._camera is None:
            raise InstrumentError("grab on a closed camera; open it first")
        deadline_s = time.monotonic() + timeout_s
        while True:
            left_ms = max(1, round((deadline_s - time.monotonic()) * 1000))
            try:
                result = self._camera.RetrieveResult(left_ms, pylon.TimeoutHandling_Return)
            except genicam.GenericException as error:
                raise InstrumentDisconnectedError(f"lost the Basler camera: {error}") from error
            if not result.IsValid():
                raise InstrumentTimeoutError(f"no frame from the Basler camera in {timeout_s} s")
            try:
                if result.GrabSucceeded():
                    image = np.array(result.Array, dtype=np.uint8, copy=True)
                    number, stamp = int(result.GetBlockID()), int(result.TimeStamp)
                    break
                self.incomplete_frames += 1  # e.g. a USB3 packet lost: the next one will do
            finally:
                result.Release()
            if time.monotonic() >= deadline_s:
                raise InstrumentTimeoutError(
                    f"no whole frame from the Basler camera in {timeout_s} s "
                    f"({self.incomplete_frames} incomplete so far)"
                )
        if self._first_stamp is None:
            self._first_stamp = stamp  # 0: a camera (or the emulator) without a clock
        if self._first_stamp:
            timestamp_s = (stamp - self._first_stamp) * self.timestamp_tick_s
        else:
            timestamp_s = time.monotonic() - self._opened_at_s
        return Frame(number, timestamp_s, image)

    def frames_waiting(self) -> int:
        """The grab results ready in pylon's output queue (grabbed OneByOne: every frame is
        kept for the record, the oldest first)."""
        if self._camera is None:
            return 0
        try:
            return int(self._camera.NumReadyBuffers.GetValue())
        except genicam.GenericException as error:
            raise InstrumentDisconnectedError(f"lost the Basler camera: {error}") from error

    def close(self) -> None:
        camera, self._camera = self._camera, None
        if camera is not None:
            camera.StopGrabbing()
            camera.Close()


def _has(camera: Any, name: str) -> bool:
    """Whether the camera has this feature and it can be used now."""
    try:
        return bool(genicam.IsAvailable(getattr(camera, name)))
    except (AttributeError, genicam.GenericException):
        return False


def _feature(camera: Any, *names: str, need: bool = True) -> Any:
    """The first of `names` the camera has (SFNC 2 first, then the older `…Abs`)."""
    for name in names:
        if _has(camera, name):
            return getattr(camera, name)
    if need:
        raise InstrumentError(f"the Basler camera has none of {', '.join(names)}")
    return None


def _to_increment(node: Any, value: int) -> int:
    """The nearest value the camera accepts for an integer feature (min, max, increment)."""
    low, high, step = int(node.Min), int(node.Max), int(node.Inc)
    return int(min(max(low + round((value - low) / step) * step, low), high))
