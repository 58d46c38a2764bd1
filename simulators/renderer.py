"""Draws the twin's swimmer as the rig's camera sees it: one image holding the direct x–y
view and, through the 45° mirror, the x–z view, each in its own region.

Pixel geometry (shared with the vision): within a region of height H, column c shows lab
x = x_origin + c·s and row r shows y = (r − (H − 1)/2)·s·y_sign (z likewise, with z_sign; the
mirror flips one axis), s being the scale in mm per pixel. The channel runs along the rows; its
walls are dark lines at ±R.

Silhouettes are exact: a tube of radius b around a curve projects to the curve's projection
widened by b (the union of discs along it); a cylinder projects to the convex hull of its two
end circles. Each pixel holds the fraction of its 4 × 4 sample points inside them
(`simulators.silhouette`); blur, a shadow and sensor noise are added on top.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from drivers.base import Region
from simulators import silhouette
from simulators.sensor_noise import SensorNoise, with_noise
from simulators.twin.geometry import Swimmer
from simulators.twin.twin import TwinState

View = Literal["xy", "xz"]
VIEWS: tuple[View, View] = ("xy", "xz")
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Outline:
    """The swimmer's shape in the lab frame: the tail's centreline, the head's axis and the rims
    of its two end faces (the points whose projections' hull is the head's silhouette)."""

    centreline_m: FloatArray  # (n, 3)
    filament_radius_m: float
    head_ends_m: FloatArray | None  # (2, 3)
    head_radius_m: float
    head_rims_m: FloatArray | None  # (2 × RIM_POINTS, 3)


RIM_POINTS = 64  # per end face: the hull's edges within 0.12 % of the radius of the ellipses


def swimmer_outline(swimmer: Swimmer, state: TwinState, points_per_turn: int = 32) -> Outline:
    """32 points per turn: chords within 0.5 % of the amplitude of the true helix."""
    centreline, ends, rims = _body_outline_m(swimmer, points_per_turn)
    rotation = state.rotation

    def to_lab(points: FloatArray) -> FloatArray:
        lab: FloatArray = state.position_m + points @ rotation.T
        return lab

    head_radius = 0.0 if swimmer.head is None else 0.5 * swimmer.head.diameter_m
    return Outline(
        to_lab(centreline),
        swimmer.helix.filament_radius_m,
        None if ends is None else to_lab(ends),
        head_radius,
        None if rims is None else to_lab(rims),
    )


@functools.lru_cache(maxsize=16)
def _body_outline_m(
    swimmer: Swimmer, points_per_turn: int
) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """The outline in the body frame about the centre of mass, made once per swimmer: the
    centreline, the head's two ends (along the body's x axis) and their rims."""
    helix, com = swimmer.helix, swimmer.centre_of_mass_m
    n = max(8, round(points_per_turn * helix.turns)) + 1
    centreline = helix.centreline_m(np.linspace(0.0, helix.phase_span_rad, n)) - com
    if swimmer.head is None:
        return centreline, None, None
    half = 0.5 * swimmer.head.length_m
    ends = swimmer.head_centre_m + np.array([[-half, 0.0, 0.0], [half, 0.0, 0.0]]) - com
    angles = np.linspace(0.0, 2 * np.pi, RIM_POINTS, endpoint=False)
    rim = (
        0.5
        * swimmer.head.diameter_m
        * np.column_stack([np.zeros_like(angles), np.cos(angles), np.sin(angles)])
    )
    rims = np.concatenate([ends[0] + rim, ends[1] + rim])
    for array in (centreline, ends, rims):
        array.setflags(write=False)
    return centreline, ends, rims


def _default_xy() -> Region:
    return Region(0, 0, 575, 284)  # the lab's x–y region (thesis Appendix A, 0-based)


def _default_xz() -> Region:
    return Region(0, 475, 575, 264)


@dataclass(frozen=True)
class CameraLayout:
    width_px: int = 576  # even, for video encoders; the regions are the lab's 575
    height_px: int = 740
    mm_per_px: float = 0.0317
    xy: Region = field(default_factory=_default_xy)
    xz: Region = field(default_factory=_default_xz)
    x_origin_mm: float = 0.0
    y_sign: float = 1.0
    z_sign: float = -1.0  # the mirror image is flipped

    def __post_init__(self) -> None:
        for name in ("xy", "xz"):
            r: Region = getattr(self, name)
            if r.x + r.width > self.width_px or r.y + r.height > self.height_px:
                raise ValueError(
                    f"the {name} region {r} does not fit a {self.width_px}×{self.height_px} image"
                )

    def region(self, view: View) -> Region:
        return self.xy if view == "xy" else self.xz

    def to_pixels(self, points_m: FloatArray, view: View) -> FloatArray:
        """(column, row) in the whole image for lab points (n, 3)."""
        region = self.region(view)
        scale_m = self.mm_per_px * 1e-3
        lateral, sign = (
            (points_m[:, 1], self.y_sign) if view == "xy" else (points_m[:, 2], self.z_sign)
        )
        column = (points_m[:, 0] - self.x_origin_mm * 1e-3) / scale_m + region.x
        row = lateral * sign / scale_m + 0.5 * (region.height - 1) + region.y
        return np.column_stack([column, row])

    def to_lab_mm(self, column_px: float, row_px: float, view: View) -> tuple[float, float]:
        """(x, y) or (x, z) in mm of a point of a view's region (its own pixels), as the
        vision's conventions read it (`app.loop.vision.combine`)."""
        region, sign = self.region(view), self.y_sign if view == "xy" else self.z_sign
        lateral_mm = (row_px - 0.5 * (region.height - 1)) * self.mm_per_px * sign
        return self.x_origin_mm + column_px * self.mm_per_px, lateral_mm


@dataclass(frozen=True)
class RenderStyle:
    background: float = 235.0  # white plexiglass behind the channel
    swimmer: float = 40.0
    wall: float = 90.0
    wall_width_px: float = 2.0
    blur_sigma_px: float = 0.8
    noise_sigma: float = 3.0
    shadow_offset_px: tuple[float, float] = (0.0, 0.0)
    shadow_depth: float = 0.0  # grey levels at full coverage; 0: no shadow
    # the light, as a microscope's is: everything seen is multiplied by it
    vignetting: float = 0.0  # fraction of the light lost at the image's corners (quadratic)
    gradient: float = 0.0  # fraction lost from the first column to the last (linear)
    shadow_band: tuple[float, float, float] = (0.0, 0.0, 0.0)  # depth, centre column, width px


@functools.lru_cache(maxsize=8)
def illumination(
    height_px: int,
    width_px: int,
    vignetting: float,
    gradient: float,
    shadow_band: tuple[float, float, float],
) -> NDArray[np.float32]:
    """The light across the image (1: full): vignetting about the centre, a gradient along
    the columns, and a soft-edged band of columns in shadow (a fixture across the channel)."""
    rows = (np.arange(height_px) - 0.5 * (height_px - 1))[:, None]
    columns = np.arange(width_px, dtype=float)[None, :]
    centred = columns - 0.5 * (width_px - 1)
    corner_sq = (0.5 * (height_px - 1)) ** 2 + (0.5 * (width_px - 1)) ** 2
    light = 1.0 - vignetting * (rows**2 + centred**2) / corner_sq
    light = light * (1.0 - gradient * columns / max(width_px - 1, 1))
    depth, centre, width = shadow_band
    if depth > 0 and width > 0:
        edge = 0.25 * width  # the band's edges soften over a quarter of its width
        inside = np.clip((0.5 * width - np.abs(columns - centre)) / edge + 0.5, 0.0, 1.0)
        light = light * (1.0 - depth * inside)
    lit: NDArray[np.float32] = np.ascontiguousarray(light, dtype=np.float32)
    lit.setflags(write=False)
    return lit


@dataclass(frozen=True)
class Drawn:
    """The swimmer's silhouette in one region: its box there and each pixel's covered fraction."""

    column: int  # the box's first column and row in the region
    row: int
    coverage: NDArray[np.float32]
    # the silhouette's centroid (column, row) in the region: what a camera can see of where
    # the swimmer is (its centre of mass lies elsewhere, nearer the heavy head)
    centroid_px: tuple[float, float]


def coverage(outline: Outline, layout: CameraLayout, view: View) -> Drawn | None:
    """Fraction of each pixel of the swimmer's box in the region that its silhouette covers
    (every pixel outside the box: none); None when it is out of the region's view."""
    region = layout.region(view)
    lateral_axis, sign = (1, layout.y_sign) if view == "xy" else (2, layout.z_sign)
    column, row, values, centroid_column, centroid_row = silhouette.in_view(
        outline.centreline_m,
        _NO_RIMS if outline.head_rims_m is None else outline.head_rims_m,
        outline.filament_radius_m,
        lateral_axis,
        sign,
        layout.mm_per_px * 1e-3,
        layout.x_origin_mm * 1e-3,
        region.width,
        region.height,
    )
    return Drawn(column, row, values, (centroid_column, centroid_row)) if values.size else None


_NO_RIMS = np.empty((0, 3))


def _walls(region: Region, radius_px: float, width_px: float) -> FloatArray:
    """Coverage of the two wall lines (horizontal bands ±radius from the middle row)."""
    rows = np.arange(region.height, dtype=float)[:, None]
    middle = 0.5 * (region.height - 1)
    cover = np.zeros((region.height, 1))
    for centre in (middle - radius_px, middle + radius_px):
        top, bottom = (
            np.maximum(rows - 0.5, centre - 0.5 * width_px),
            np.minimum(rows + 0.5, centre + 0.5 * width_px),
        )
        cover += np.clip(bottom - top, 0.0, 1.0)
    return np.broadcast_to(cover, (region.height, region.width))


@dataclass(frozen=True)
class Scene:
    """The frame with nobody in it, which every frame shares: the background and the walls
    (unlit), the light, the lit scene blurred, and that in grey levels (noise comes on top,
    per frame)."""

    unlit: NDArray[np.float32]
    light: NDArray[np.float32] | None
    blurred: NDArray[np.float32]
    grey: NDArray[np.uint8]


@functools.lru_cache(maxsize=8)
def scene(layout: CameraLayout, style: RenderStyle, channel_radius_m: float | None) -> Scene:
    unlit = np.full((layout.height_px, layout.width_px), style.background, dtype=np.float32)
    if channel_radius_m is not None:
        for view in ("xy", "xz"):
            region = layout.region(view)
            region.crop(unlit)[:] -= (style.background - style.wall) * _walls(
                region, channel_radius_m / (layout.mm_per_px * 1e-3), style.wall_width_px
            )
    light = None
    if style.vignetting or style.gradient or style.shadow_band[0]:
        light = illumination(
            layout.height_px, layout.width_px, style.vignetting, style.gradient, style.shadow_band
        )
    lit = unlit if light is None else unlit * light
    blurred = _blur(lit, style.blur_sigma_px)
    grey = _grey(blurred)
    for image in (unlit, blurred, grey):
        image.setflags(write=False)
    return Scene(unlit, light, blurred, grey)


def _grey(values: NDArray[np.float32]) -> NDArray[np.uint8]:
    """Grey levels without noise: rounded to the nearest (ties to even), clipped to 0–255."""
    return np.asarray(cv2.add(values, np.zeros_like(values), dtype=cv2.CV_8U), np.uint8)


def _blur(image: NDArray[np.float32], sigma_px: float) -> NDArray[np.float32]:
    if sigma_px <= 0:
        return image.copy()
    return np.asarray(cv2.GaussianBlur(image, (0, 0), sigma_px), np.float32)


def _reach_px(sigma_px: float) -> int:
    """How far OpenCV's Gaussian of this σ reaches (its kernel's half width, float images)."""
    return 0 if sigma_px <= 0 else (round(sigma_px * 8 + 1) | 1) // 2


def _window(lo: int, hi: int, margin: int, size: int) -> tuple[int, int]:
    return max(0, lo - margin), min(size, hi + margin)


@dataclass(frozen=True)
class Change:
    """What the swimmer changes in the blurred scene: `values` added from (row, column)."""

    row: int
    column: int
    values: NDArray[np.float32]

    def window(self) -> tuple[slice, slice]:
        height, width = self.values.shape
        return slice(self.row, self.row + height), slice(self.column, self.column + width)


@dataclass(frozen=True)
class Rendered:
    """A frame, and the swimmer's silhouette in each view it is in (what drew it)."""

    image: NDArray[np.uint8]
    silhouettes: dict[View, Drawn]


def render(
    outline: Outline,
    layout: CameraLayout,
    style: RenderStyle,
    rng: np.random.Generator,
    channel_radius_m: float | None = None,
    noise: SensorNoise | None = None,
) -> Rendered:
    """The frame, with the silhouettes that drew it: the shared scene, changed only around
    the swimmer. Blur and light are linear, so the swimmer's change (and its shadow's) is lit
    and blurred on its own, in a window twice the blur's reach around it, whose edges the blur
    then sees as the zeros they are: the frame is the one a whole-image composition makes (to
    float rounding). The scene plus the noise becomes grey levels in one pass; each window is
    done again with its change. `noise`: the camera's bank (one is drawn for this frame
    without it)."""
    shared = scene(layout, style, channel_radius_m)
    sensor = None
    if style.noise_sigma > 0:
        pixels = layout.height_px * layout.width_px
        sensor = noise or SensorNoise(style.noise_sigma, pixels, rng, frames=1)
        grain = sensor.frame(shared.blurred.shape, rng)
        image = np.empty_like(shared.grey)
        with_noise(shared.blurred, grain, sensor.step, image)
    else:
        image = shared.grey.copy()
    drawn: dict[View, Drawn] = {}
    changes = []
    for view in VIEWS:
        if (silhouette_in_view := coverage(outline, layout, view)) is not None:
            drawn[view] = silhouette_in_view
            changes.append(_change(silhouette_in_view, layout, style, shared, view))
    for change in changes:
        rows, columns = change.window()
        values = shared.blurred[rows, columns] + change.values
        for other in changes:  # the two views' windows meet only in layouts with close regions
            if other is not change:
                _add_overlap(values, change, other)
        if sensor is None:
            image[rows, columns] = _grey(values)
        else:
            with_noise(values, grain[rows, columns], sensor.step, image[rows, columns])
    return Rendered(image, drawn)


def _change(
    drawn: Drawn, layout: CameraLayout, style: RenderStyle, shared: Scene, view: View
) -> Change:
    """The swimmer's change to one view: its silhouette (and shadow) over the unlit scene,
    lit, blurred, placed in the whole image. Where the silhouette covers a fraction c of a
    pixel, the unlit pixel u becomes u + (swimmer − u)·c; its shadow darkens what the
    silhouette leaves uncovered."""
    region = layout.region(view)
    height, width = drawn.coverage.shape
    shadow_sigma_px = 3.0
    margin = 0
    if style.shadow_depth > 0:
        shift = max(abs(v) for v in style.shadow_offset_px)
        margin = int(np.ceil(shift)) + 2 * _reach_px(shadow_sigma_px)
    # the window the change is made in (the box and the shadow's margin, within the region),
    # and around it the blur's reach (within the image), in image pixels
    top, left = region.y + drawn.row, region.x + drawn.column  # the box, in the image
    x0, x1 = _window(left, left + width, margin, region.x + region.width)
    y0, y1 = _window(top, top + height, margin, region.y + region.height)
    x0, y0 = max(x0, region.x), max(y0, region.y)
    reach = 2 * _reach_px(style.blur_sigma_px)
    px0, px1 = _window(x0, x1, reach, shared.unlit.shape[1])
    py0, py1 = _window(y0, y1, reach, shared.unlit.shape[0])
    padded = np.zeros((py1 - py0, px1 - px0), np.float32)
    window = padded[y0 - py0 : y1 - py0, x0 - px0 : x1 - px0]
    box = window[top - y0 : top - y0 + height, left - x0 : left - x0 + width]
    unlit = shared.unlit[top : top + height, left : left + width]
    np.multiply(style.swimmer - unlit, drawn.coverage, out=box)
    if style.shadow_depth > 0:
        silhouette = np.zeros(window.shape, np.float32)
        silhouette[top - y0 : top - y0 + height, left - x0 : left - x0 + width] = drawn.coverage
        dx, dy = style.shadow_offset_px
        move = np.array([[1, 0, dx], [0, 1, dy]], dtype=np.float32)
        size = (x1 - x0, y1 - y0)
        shadow = cv2.GaussianBlur(cv2.warpAffine(silhouette, move, size), (0, 0), shadow_sigma_px)
        window -= style.shadow_depth * shadow * (1.0 - silhouette)
    if shared.light is not None:
        window *= shared.light[y0:y1, x0:x1]
    return Change(py0, px0, _blur(padded, style.blur_sigma_px))


def _add_overlap(values: NDArray[np.float32], into: Change, other: Change) -> None:
    """values (into's window) += the part of other's change inside that window."""
    (rows, columns), (other_rows, other_columns) = into.window(), other.window()
    top, bottom = max(rows.start, other_rows.start), min(rows.stop, other_rows.stop)
    left, right = max(columns.start, other_columns.start), min(columns.stop, other_columns.stop)
    if top < bottom and left < right:
        values[
            top - rows.start : bottom - rows.start, left - columns.start : right - columns.start
        ] += other.values[
            top - other.row : bottom - other.row, left - other.column : right - other.column
        ]
