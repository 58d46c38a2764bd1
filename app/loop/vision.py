"""The swimmer's 3-D position from one camera frame: the direct x–y view and the mirrored x–z view.

Per view, the lab's pipeline (thesis Appendix A), in OpenCV: Canny edges (optionally after a
Gaussian; by default Canny's own Sobel is all the smoothing, which the tests' noise, blur and
shadow allow, at half the time); dilate with a vertical and a horizontal 3-px line; fill holes
(each outer contour filled); clear the border (contours touching the region's edge go, with
the channel walls that span it); keep components whose ellipse axes (regionprops' definition)
lie in the configured ranges; take the one whose area is closest to the reference area.

Two departures. A swimmer touching a wall line makes one contour with it, which the border
clearing took away: a contour that spans the region has the rows it fills from side to side
(the wall) cut away, and what remains is a candidate like any other (its centroid then misses
the few rows it had on the wall: 10 µm at most in the tests).

The other, measured: the binary component's centroid sits about 6 px (0.2 mm) tailward of
the silhouette's, because dilation adds area in proportion to perimeter and the thin tail has
most of it. So the centroid is the darkness-weighted one over the chosen component's pixels,
weight = 1 − pixel / background: the fraction of the light the swimmer takes, which does not
depend on how much light there is. The background is the light beside the swimmer, column by
column (`local_background`), not one grey for the region: under a microscope's uneven light
(18 % vignetting, a 10 % gradient and a 10 % shadow band, noise, MJPG) the region's median
grey and a difference of greys put x 0.045 mm RMS (0.063 max) off; this, 0.004 (0.015).
On clean frames it is the silhouette's centroid to a few µm. Offline, `helixlab track` passes
the light it learned from the whole video instead (`app.loop.background`).

Coordinates (shared with `simulators.renderer`): column c is x = x_origin + c·s; row r of a
region of height H is lateral = (r − (H − 1)/2)·s·sign, s in mm per pixel. A view that finds
nothing, or two views that disagree on x, give "not found" — never a wrong position.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from app.config import VisionConfig
from drivers.base import Frame, Region

# Dilating by a vertical then a horizontal 3-px line is dilating by their Minkowski sum, the
# 3 × 3 square: one pass instead of two, the same pixels.
LINES_3PX = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))
FloatImage = NDArray[np.float32]
WALL_SPAN = 0.9  # a component filling rows across this much of the region's width: a wall
BACKGROUND_ROWS = 8  # rows above and below the swimmer's box whose median is the light there
BACKGROUND_COLUMNS = 9  # columns that median is averaged over, against the noise


@dataclass(frozen=True)
class VisionSettings:
    """Where the two views are in the image, their scale and signs, and the pipeline's tuning."""

    xy: Region
    xz: Region
    mm_per_px: float = 0.0317
    x_origin_mm: float = 0.0
    y_sign: float = 1.0
    z_sign: float = -1.0  # the mirror flips the x–z view
    pipeline: VisionConfig = field(default_factory=VisionConfig)


def conventions(settings: VisionSettings) -> dict[str, Any]:
    """How pixels become millimetres, for the record beside every position (a CSV's header,
    a run's run.json): a reader needs them to compare positions across setups."""
    return {
        "mm_per_px": settings.mm_per_px,
        "roi_xy": list(dataclasses.astuple(settings.xy)),
        "roi_xz": list(dataclasses.astuple(settings.xz)),
        "x_origin_mm": settings.x_origin_mm,
        "y_sign": round(settings.y_sign),
        "z_sign": round(settings.z_sign),
        "x_mm": "x_origin_mm + column in the region × mm_per_px (up the channel; both views)",
        "y_mm": "(row − roi_xy's middle row) × mm_per_px × y_sign",
        "z_mm": "(row − roi_xz's middle row) × mm_per_px × z_sign (the mirrored view)",
    }


@dataclass(frozen=True)
class Blob:
    """The swimmer as one view sees it, in that region's pixels (0-based, pixel centres)."""

    column_px: float
    row_px: float
    area_px: float
    major_axis_px: float
    minor_axis_px: float
    box: tuple[int, int, int, int]  # x, y, width, height of its component in the region


@dataclass(frozen=True)
class Estimate:
    """One frame's position. x, y, z are None unless both views found the swimmer and agree."""

    frame: int
    time_s: float
    x_mm: float | None
    y_mm: float | None
    z_mm: float | None
    found_xy: bool
    found_xz: bool
    x_disagreement_mm: float | None  # x seen directly minus x seen in the mirror
    area_xy_px: float | None
    area_xz_px: float | None

    @property
    def found(self) -> bool:
        return self.x_mm is not None

    @property
    def position_mm(self) -> tuple[float, float, float] | None:
        if self.x_mm is None or self.y_mm is None or self.z_mm is None:
            return None
        return (self.x_mm, self.y_mm, self.z_mm)


def _axes_px(moments: dict[str, float]) -> tuple[float, float]:
    """Major and minor axis lengths of the ellipse with the same second moments (regionprops)."""
    area = moments["m00"]
    a = moments["mu20"] / area + 1.0 / 12.0
    b = moments["mu11"] / area
    c = moments["mu02"] / area + 1.0 / 12.0
    root = math.sqrt((a - c) ** 2 + 4.0 * b * b)
    return 2.0 * math.sqrt(2.0 * (a + c + root)), 2.0 * math.sqrt(2.0 * max(a + c - root, 0.0))


def find_swimmer(
    region: NDArray[np.uint8], settings: VisionConfig, light: FloatImage | None = None
) -> Blob | None:
    """The component in one region's grey image that best matches the swimmer, or None.
    `light`: the region's grey without the swimmer, per pixel (NaN where it is not known), for
    the darkness weight; where it does not cover the swimmer's box, the light beside it is."""
    smooth = region
    if settings.smoothing_px > 0:
        size = 2 * math.ceil(2.0 * settings.smoothing_px) + 1  # the Gaussian to ±2σ
        smooth = np.asarray(cv2.GaussianBlur(region, (size, size), settings.smoothing_px))
    edges = cv2.Canny(smooth, settings.canny_low, settings.canny_high, L2gradient=True)
    edges = cv2.dilate(edges, LINES_3PX)
    contours, _ = cv2.findContours(edges, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    # the best match so far: area mismatch, the candidate, area, major, minor axis
    best: tuple[float, Candidate, float, float, float] | None = None
    smallest_px = math.pi / 4 * settings.minor_axis_px[0] * settings.major_axis_px[0]
    for candidate in _candidates(contours, region.shape, smallest_px):
        moments = cv2.moments(candidate.mask, binaryImage=True)
        major, minor = _axes_px(moments)
        low, high = settings.minor_axis_px
        if not low <= minor <= high:
            continue
        low, high = settings.major_axis_px
        if not low <= major <= high:
            continue
        mismatch = abs(moments["m00"] - settings.ref_area_px)
        if best is None or mismatch < best[0]:
            best = (mismatch, candidate, moments["m00"], major, minor)
    if best is None:
        return None
    _, chosen, area, major, minor = best
    x, y, w, h = chosen.box
    known = None if light is None else light[y : y + h, x : x + w]
    if known is not None and np.isfinite(known).all():
        background = known
    else:
        background = local_background(region, x, y, w, h, chosen.wall)
    # the fraction of the light the swimmer takes, whatever the light there is
    patch = region[y : y + h, x : x + w].astype(np.float32)
    darkness = np.clip(1.0 - patch / np.maximum(background, 1.0), 0.0, None)
    weighted = cv2.moments(darkness * chosen.mask)
    if weighted["m00"] <= 0.0:
        return None  # a component no darker than the background is not the swimmer
    return Blob(
        x + weighted["m10"] / weighted["m00"],
        y + weighted["m01"] / weighted["m00"],
        area,
        major,
        minor,
        chosen.box,
    )


@dataclass(frozen=True)
class Candidate:
    """A filled component that may be the swimmer, before its axes are looked at."""

    box: tuple[int, int, int, int]  # x, y, width, height in the region
    mask: NDArray[np.uint8]  # filled, the box's size
    wall: Literal["above", "below"] | None = None  # a wall it touched, cut away there


def _candidates(
    contours: Sequence[Any], shape: tuple[int, int], smallest_px: float
) -> Iterator[Candidate]:
    """Each contour filled, those touching the region's border cleared (the lab's pipeline).
    A contour that spans the region is a wall line, or a wall and a swimmer touching it: the
    rows it fills from side to side (the wall) are cut away, and what is left of at least
    `smallest_px` (the smallest ellipse the axis ranges allow) is looked at."""
    height, width = shape

    def inside(x: int, y: int, w: int, h: int) -> bool:
        return x > 0 and y > 0 and x + w < width and y + h < height

    for contour in contours:
        x, y, w, h = cv2.boundingRect(contour)
        if not inside(x, y, w, h) and w < WALL_SPAN * width:
            continue  # border clearing
        mask = np.zeros((h, w), np.uint8)
        cv2.drawContours(mask, [contour], -1, 1, cv2.FILLED, offset=(-x, -y))  # holes filled
        if inside(x, y, w, h):
            yield Candidate((x, y, w, h), mask)
            continue
        walls = np.flatnonzero(mask.mean(axis=1) >= WALL_SPAN)
        if not len(walls):
            continue
        mask[walls] = 0
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        large = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= smallest_px)
        for k in large[large > 0]:  # label 0: the rest
            px, py, pw, ph = (int(v) for v in stats[k, :4])
            if inside(x + px, y + py, pw, ph):
                part = (labels[py : py + ph, px : px + pw] == k).astype(np.uint8)
                side: Literal["above", "below"] = "below" if walls.min() >= py + ph else "above"
                yield Candidate((x + px, y + py, pw, ph), part, side)


def local_background(
    region: NDArray[np.uint8],
    x: int,
    y: int,
    w: int,
    h: int,
    wall: Literal["above", "below"] | None = None,
) -> FloatImage:
    """The grey the box (x, y, w, h) would have without the swimmer: in each column, the median
    of the rows just above the box and of those just below (averaged over a few columns),
    interpolated linearly across the box. Light that changes along the channel is followed
    where it changes; across the swimmer's few hundred µm it is nearly linear."""
    # A box kept is clear of the region's border: there is a row or more on either side.
    # Beside a wall, the wall is not the light: the other side's is taken for both.
    top = _light(region[max(0, y - BACKGROUND_ROWS) : y, x : x + w])
    bottom = _light(region[y + h : y + h + BACKGROUND_ROWS, x : x + w])
    if wall == "above":
        top = bottom
    elif wall == "below":
        bottom = top
    across = ((np.arange(h, dtype=np.float32) + 0.5) / h)[:, None]  # 0 at the top, 1 at the bottom
    return np.asarray(top + (bottom - top) * across, np.float32)


def _light(rows: NDArray[np.uint8]) -> FloatImage:
    """The median of each column of a few rows, then a running mean along them."""
    ordered = np.sort(rows, axis=0).astype(np.float32)
    count = len(ordered)
    median = (0.5 * (ordered[(count - 1) // 2] + ordered[count // 2]))[None, :]
    smooth = cv2.blur(median, (BACKGROUND_COLUMNS, 1), borderType=cv2.BORDER_REPLICATE)
    return np.asarray(smooth[0], np.float32)


def estimate(
    frame: Frame,
    settings: VisionSettings,
    lights: tuple[FloatImage | None, FloatImage | None] = (None, None),
) -> Estimate:
    """Both views of one frame, combined into a position (or "not found"); `lights`: each
    view's light without the swimmer, if known (`find_swimmer`)."""
    xy = find_swimmer(settings.xy.crop(frame.image), settings.pipeline, lights[0])
    xz = find_swimmer(settings.xz.crop(frame.image), settings.pipeline, lights[1])
    return combine(frame, settings, xy, xz)


def combine(frame: Frame, settings: VisionSettings, xy: Blob | None, xz: Blob | None) -> Estimate:
    """The position the two views' blobs give, if both are there and agree on x."""
    s = settings.mm_per_px
    x_mm = y_mm = z_mm = disagreement = None
    if xy is not None and xz is not None:
        x_direct = settings.x_origin_mm + xy.column_px * s
        x_mirror = settings.x_origin_mm + xz.column_px * s
        disagreement = x_direct - x_mirror
        if abs(disagreement) <= settings.pipeline.max_x_disagreement_mm:
            x_mm = 0.5 * (x_direct + x_mirror)
            y_mm = (xy.row_px - 0.5 * (settings.xy.height - 1)) * s * settings.y_sign
            z_mm = (xz.row_px - 0.5 * (settings.xz.height - 1)) * s * settings.z_sign
    return Estimate(
        frame=frame.number,
        time_s=frame.timestamp_s,
        x_mm=x_mm,
        y_mm=y_mm,
        z_mm=z_mm,
        found_xy=xy is not None,
        found_xz=xz is not None,
        x_disagreement_mm=disagreement,
        area_xy_px=None if xy is None else xy.area_px,
        area_xz_px=None if xz is None else xz.area_px,
    )
