"""Draws the twin's swimmer as the rig's camera sees it: one image holding the direct x–y
view and, through the 45° mirror, the x–z view, each in its own region.

Pixel geometry (shared with the vision): within a region of height H, column c shows lab
x = x_origin + c·s and row r shows y = (r − (H − 1)/2)·s·y_sign (z likewise, with z_sign; the
mirror flips one axis), s being the scale in mm per pixel. The channel runs along the rows; its
walls are dark lines at ±R.

Silhouettes are exact: a tube of radius b around a curve projects to the curve's projection
widened by b (the union of discs along it), drawn as one quadrilateral per segment and one disc
per vertex; a cylinder projects to the convex hull of its two end circles. They are filled at
4× and averaged down, so each pixel holds the fraction it covers (areas within 0.1 % of the
exact ones); blur, a shadow and sensor noise are added on top.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from drivers.base import Region
from simulators.twin.geometry import Swimmer
from simulators.twin.twin import TwinState

View = Literal["xy", "xz"]
SHIFT = 4  # OpenCV's fixed-point drawing: coordinates in 1/16 px
SUB = 1 << SHIFT
SUPERSAMPLE = 4  # drawn at 4×, averaged down: each pixel's covered fraction to 1/16
EDGE_SPREAD_PX = 0.5 / SUPERSAMPLE  # how far OpenCV's scan conversion spreads an edge
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Outline:
    """The swimmer's shape in the lab frame: the tail's centreline and the head's axis."""

    centreline_m: FloatArray  # (n, 3)
    filament_radius_m: float
    head_ends_m: FloatArray | None  # (2, 3)
    head_radius_m: float


def swimmer_outline(swimmer: Swimmer, state: TwinState, points_per_turn: int = 32) -> Outline:
    """32 points per turn: chords within 0.5 % of the amplitude of the true helix."""
    helix = swimmer.helix
    n = max(8, round(points_per_turn * helix.turns)) + 1
    body = helix.centreline_m(np.linspace(0.0, helix.phase_span_rad, n))
    rotation, com = state.rotation, swimmer.centre_of_mass_m

    def to_lab(points: FloatArray) -> FloatArray:
        lab: FloatArray = state.position_m + (points - com) @ rotation.T
        return lab

    head_ends = None
    head_radius = 0.0
    if swimmer.head is not None:
        half = 0.5 * swimmer.head.length_m
        head_ends = to_lab(swimmer.head_centre_m + np.array([[-half, 0, 0], [half, 0, 0]]))
        head_radius = 0.5 * swimmer.head.diameter_m
    return Outline(to_lab(body), helix.filament_radius_m, head_ends, head_radius)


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


def _fixed(points_px: FloatArray) -> NDArray[np.int32]:
    """Region pixels → OpenCV fixed point on the supersampled canvas."""
    return np.round(((points_px + 0.5) * SUPERSAMPLE - 0.5) * SUB).astype(np.int32)


def _inset_convex(points: FloatArray, distance: float) -> FloatArray:
    """A convex polygon (counter-clockwise or not) with every edge moved inward."""
    area2 = np.sum(
        points[:, 0] * np.roll(points[:, 1], -1) - np.roll(points[:, 0], -1) * points[:, 1]
    )
    edges = np.roll(points, -1, axis=0) - points
    normals = np.column_stack([-edges[:, 1], edges[:, 0]]) * np.sign(area2)  # inward
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    offsets = np.sum(normals * points, axis=1) + distance  # n · p = offset on each edge line
    previous = np.roll(np.arange(len(points)), 1)
    a = np.stack([normals[previous], normals], axis=1)
    b = np.stack([offsets[previous], offsets], axis=1)
    inset: FloatArray = np.linalg.solve(a, b[..., None])[..., 0]
    return inset


def _draw_tube(canvas: NDArray[np.uint8], path_px: FloatArray, radius_px: float) -> None:
    radius = radius_px - EDGE_SPREAD_PX  # OpenCV's fill covers every pixel an edge touches
    p, q = path_px[:-1], path_px[1:]
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    keep = length > 0
    normal = np.column_stack([-d[keep, 1], d[keep, 0]]) / length[keep, None] * radius
    quads = _fixed(
        np.stack([p[keep] + normal, q[keep] + normal, q[keep] - normal, p[keep] - normal], axis=1)
    )
    for quad in quads:
        cv2.fillConvexPoly(canvas, quad, 255, cv2.LINE_8, SHIFT)
    r = round(radius * SUPERSAMPLE * SUB)
    for x, y in _fixed(path_px).tolist():
        cv2.circle(canvas, (x, y), r, 255, -1, cv2.LINE_8, SHIFT)


def _cylinder_outline_px(
    ends_m: FloatArray, radius_m: float, project: Callable[[FloatArray], FloatArray]
) -> FloatArray:
    """The projected cylinder: the convex hull of its two end circles, in region pixels."""
    axis = ends_m[1] - ends_m[0]
    axis /= np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    angles = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    rim = radius_m * (np.outer(np.cos(angles), u) + np.outer(np.sin(angles), v))
    projected = project(np.concatenate([ends_m[0] + rim, ends_m[1] + rim]))
    hull: FloatArray = cv2.convexHull(projected.astype(np.float32))[:, 0, :].astype(float)
    return hull


def coverage(outline: Outline, layout: CameraLayout, view: View) -> NDArray[np.float32]:
    """Fraction of each pixel of the region covered by the swimmer's silhouette."""
    region = layout.region(view)
    scale_m = layout.mm_per_px * 1e-3
    offset = np.array([region.x, region.y], dtype=float)

    def project(points_m: FloatArray) -> FloatArray:
        projected: FloatArray = layout.to_pixels(points_m, view) - offset
        return projected

    path = project(outline.centreline_m)
    tube_radius = outline.filament_radius_m / scale_m
    head = None
    if outline.head_ends_m is not None:
        head = _cylinder_outline_px(outline.head_ends_m, outline.head_radius_m, project)
    # Draw only the swimmer's bounding box (with a margin), at 4×.
    extent = path if head is None else np.concatenate([path, head])
    lo = np.floor(extent.min(axis=0) - tube_radius - 2).astype(int)
    hi = np.ceil(extent.max(axis=0) + tube_radius + 2).astype(int)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [region.width, region.height])
    result = np.zeros((region.height, region.width), np.float32)
    if np.any(hi <= lo):
        return result  # out of view
    box = hi - lo
    canvas = np.zeros((box[1] * SUPERSAMPLE, box[0] * SUPERSAMPLE), np.uint8)
    _draw_tube(canvas, path - lo, tube_radius)
    if head is not None:
        quad = _fixed(_inset_convex(head - lo, EDGE_SPREAD_PX))
        cv2.fillConvexPoly(canvas, quad, 255, cv2.LINE_8, SHIFT)
    small = cv2.resize(canvas, (int(box[0]), int(box[1])), interpolation=cv2.INTER_AREA)
    result[lo[1] : hi[1], lo[0] : hi[0]] = small.astype(np.float32) / np.float32(255.0)
    return result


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


def render(
    outline: Outline,
    layout: CameraLayout,
    style: RenderStyle,
    rng: np.random.Generator,
    channel_radius_m: float | None = None,
) -> NDArray[np.uint8]:
    image = np.full((layout.height_px, layout.width_px), style.background, dtype=np.float32)
    for view in ("xy", "xz"):
        region = layout.region(view)
        patch = region.crop(image)  # a view: drawing into it draws into the image
        if channel_radius_m is not None:
            patch -= (style.background - style.wall) * _walls(
                region, channel_radius_m / (layout.mm_per_px * 1e-3), style.wall_width_px
            )
        silhouette = coverage(outline, layout, view)
        if style.shadow_depth > 0:
            dx, dy = style.shadow_offset_px
            shift = np.array([[1, 0, dx], [0, 1, dy]], dtype=np.float32)
            size = (silhouette.shape[1], silhouette.shape[0])
            shadow = cv2.GaussianBlur(cv2.warpAffine(silhouette, shift, size), (0, 0), 3.0)
            patch -= style.shadow_depth * shadow
        patch[:] = patch * (1.0 - silhouette) + style.swimmer * silhouette
    if style.vignetting or style.gradient or style.shadow_band[0]:
        image *= illumination(
            layout.height_px, layout.width_px, style.vignetting, style.gradient, style.shadow_band
        )
    if style.blur_sigma_px > 0:
        image = np.asarray(cv2.GaussianBlur(image, (0, 0), style.blur_sigma_px), np.float32)
    if style.noise_sigma > 0:
        # OpenCV's generator is per thread; seeding it from `rng` keeps frames reproducible.
        noise = np.empty_like(image)
        cv2.setRNGSeed(int(rng.integers(2**31)))
        cv2.randn(noise, np.zeros(1), np.full(1, style.noise_sigma))
        image += noise
    result: NDArray[np.uint8] = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return result
