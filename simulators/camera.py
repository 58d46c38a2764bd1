"""The simulated camera: each grab advances the twin by one frame period and draws it.

This is where simulated time moves. Before each frame it calls `before_frame(t)` (the rig uses
it to hand the twin the transducer's state), then advances the twin, then renders. With
`pace=None` frames come as fast as the CPU allows (virtual time, deterministic for a seed);
a `pace(t)` that sleeps until the frame's due time (and returns how late it already was) runs
it at the frame rate. Then, as the real camera with pylon's default ten buffers, a reader more
than BUFFER_FRAMES frames behind loses the frames it could not hold: their time passes and
their numbers are skipped (`frames_lost` counts them).

Faults, for reliability tests: `drop_frames(n)` loses the next n frames (their numbers and
time pass), `freeze()` makes grabs time out, `disconnect()` makes them fail, `knock_mirror(px)`
moves the x–z view's picture along the channel, `restore()`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from drivers.base import (
    CameraSettings,
    Frame,
    InstrumentDisconnectedError,
    InstrumentError,
    InstrumentTimeoutError,
    Region,
    check_frame_rate,
)
from drivers.sensors import Sensor
from simulators.renderer import (
    CameraLayout,
    Drawn,
    Rendered,
    RenderStyle,
    View,
    render,
    swimmer_outline,
)
from simulators.sensor_noise import SensorNoise
from simulators.twin.twin import Twin

BUFFER_FRAMES = 10  # pylon's MaxNumBuffer default: frames held for a reader that is late
EXPOSURE_US = 2000.0  # unless configured: short enough for 143 fps, long enough for the light


class SimulatedCamera:
    buffered_frames = BUFFER_FRAMES

    def __init__(
        self,
        twin: Twin,
        layout: CameraLayout | None = None,
        style: RenderStyle | None = None,
        *,
        fps: float = 30.0,
        seed: int = 0,
        before_frame: Callable[[float], None] | None = None,
        pace: Callable[[float], float] | None = None,
        sensor: Sensor | None = None,
        sensor_offset_px: tuple[int, int] = (0, 0),
        exposure_us: float = EXPOSURE_US,
    ) -> None:
        """`sensor`: the camera model whose readout limits the image and the rate (the image
        read from `sensor_offset_px` on it); refused at `open`, as the camera would. A frame
        takes its exposure at least: an exposure longer than the frame period caps the rate,
        and `open` refuses a rate below the one asked, as the driver of a real one does."""
        if not fps > 0:
            raise ValueError(f"frame rate must be positive, got {fps}")
        self.sensor = sensor
        self.sensor_offset_px = sensor_offset_px
        self.twin = twin
        self.layout = layout or CameraLayout()
        self.style = style or RenderStyle()
        self.fps = fps
        self.exposure_us = exposure_us
        self._rng = np.random.default_rng(seed)
        self._noise: SensorNoise | None = None  # drawn at the first frame
        self._before_frame = before_frame
        self._pace = pace
        self._number = -1
        self._open = False
        self._to_drop = 0
        self._frozen = False
        self._disconnected = False
        self._silhouettes: tuple[int, dict[View, Drawn]] = (-1, {})
        self.frames_lost = 0  # to a reader more than BUFFER_FRAMES behind (paced)
        self._waiting = 0  # frames held behind the last grabbed
        self._mirror_shift_px = 0  # a knocked mirror's shift of the x–z view (a fault)

    def open(self) -> CameraSettings:
        if self._disconnected:
            raise InstrumentDisconnectedError("the simulated camera is disconnected")
        if self.sensor is not None:
            size = (self.layout.width_px, self.layout.height_px)
            why = self.sensor.problem(*size, self.sensor_offset_px, self.fps)
            if why is not None:
                raise InstrumentError(f"the simulated camera cannot: {why}")
        resulting_fps = min(self.fps, 1e6 / self.exposure_us)
        check_frame_rate(self.fps, resulting_fps, self.exposure_us)
        self._open = True
        return CameraSettings(
            self.layout.width_px, self.layout.height_px, resulting_fps, self.exposure_us, 0.0
        )

    def close(self) -> None:
        self._open = False

    def warm_up(self) -> Frame:
        """A frame of the twin as it is, rendered without advancing it or counting a frame,
        and without drawing on this camera's random numbers (open or not): the renderer's
        compiled code loaded (the first frame's 230 ms) before anything runs on the clock."""
        self._make_noise()
        image = self._render(np.random.default_rng(0)).image
        return Frame(self._number, self.twin.time_s, image)

    def _make_noise(self) -> None:
        """The sensor's noise bank, drawn once from this camera's random numbers."""
        if self._noise is None and self.style.noise_sigma > 0:
            pixels = self.layout.width_px * self.layout.height_px
            self._noise = SensorNoise(self.style.noise_sigma, pixels, self._rng)

    def _render(self, rng: np.random.Generator) -> Rendered:
        state = self.twin.state
        channel = self.twin.config.channel
        return render(
            swimmer_outline(self.twin.config.swimmer, state),
            self.layout,
            self.style,
            rng,
            channel_radius_m=None if channel is None else channel.radius_m,
            noise=self._noise,
        )

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if not self._open:
            raise InstrumentError("grab on a closed camera; open it first")
        if self._disconnected:
            raise InstrumentDisconnectedError("the simulated camera is disconnected")
        if self._frozen:
            raise InstrumentTimeoutError(f"no frame from the simulated camera in {timeout_s} s")
        while True:
            late_s = self._expose()
            if late_s > BUFFER_FRAMES / self.fps:  # no buffer left for it: lost
                self.frames_lost += 1
                continue
            self._waiting = min(BUFFER_FRAMES - 1, int(late_s * self.fps))
            if self._to_drop == 0:
                break
            self._to_drop -= 1
        self._make_noise()
        rendered = self._render(self._rng)
        self._silhouettes = (self._number, rendered.silhouettes)
        image = rendered.image
        if self._mirror_shift_px:
            image = _shifted(image, self.layout.xz, self._mirror_shift_px)
        return Frame(self._number, self.twin.time_s, image)

    def frames_waiting(self) -> int:
        """The frames whose time had passed when the last was grabbed (a paced reader that
        is late); none in virtual time."""
        return self._waiting

    def silhouette_centroids_mm(self, frame: int) -> dict[View, tuple[float, float]] | None:
        """Where frame `frame` (the last grabbed) shows the swimmer's silhouette, per view it is
        in: (x, y) in the x–y view, (x, z) in the x–z view, mm by the vision's conventions —
        the truth the camera can see. None for any other frame."""
        number, silhouettes = self._silhouettes
        if number != frame:
            return None
        return {
            view: self.layout.to_lab_mm(*drawn.centroid_px, view)
            for view, drawn in silhouettes.items()
        }

    def _expose(self) -> float:
        """One frame period of the world; how late its reader is (s, on the wall clock)."""
        start_s = self.twin.time_s
        if self._before_frame is not None:
            self._before_frame(start_s)
        late_s = 0.0 if self._pace is None else self._pace(start_s + 1.0 / self.fps)
        self.twin.advance(1.0 / self.fps)
        self._number += 1
        return late_s

    # --- faults ----------------------------------------------------------------------------

    def drop_frames(self, count: int) -> None:
        self._to_drop += count

    def freeze(self) -> None:
        self._frozen = True

    def disconnect(self) -> None:
        self._disconnected = True

    def knock_mirror(self, shift_px: int) -> None:
        """The 45° mirror knocked: the x–z view's picture moves `shift_px` columns along the
        channel (the swimmer stays where it is, and the x–y view with it)."""
        self._mirror_shift_px = shift_px

    def restore(self) -> None:
        self._frozen = False
        self._disconnected = False
        self._mirror_shift_px = 0


def _shifted(image: NDArray[np.uint8], region: Region, shift_px: int) -> NDArray[np.uint8]:
    """The image with `region`'s content moved `shift_px` columns (the edge column repeated
    into what it leaves)."""
    moved = image.copy()
    rows = slice(region.y, region.y + region.height)
    left, right = region.x, region.x + region.width
    columns = np.clip(np.arange(left, right) - shift_px, left, right - 1)
    moved[rows, left:right] = image[rows][:, columns]
    return moved
