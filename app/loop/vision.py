"""The swimmer's 3-D position from one camera frame: the direct x–y view and the mirrored x–z view.

Per view, the lab's pipeline (thesis Appendix A), in OpenCV: Canny edges (optionally after a
Gaussian; by default Canny's own Sobel is all the smoothing, which the tests' noise, blur and
shadow allow, at half the time); dilate with a vertical and a horizontal 3-px line; fill holes
(each outer contour filled); clear the border (contours touching the region's edge go, with
the channel walls that span it); keep components whose ellipse axes (regionprops' definition)
lie in the configured ranges; take the one whose area is closest to the reference area.

Three departures. A swimmer touching a wall line makes one contour with it, which the border
clearing took away: a contour that spans the region has the rows it fills from side to side
(the wall) cut away, and what remains is a candidate like any other (its centroid then misses
the few rows it had on the wall: 10 µm at most in the tests).

Pieces whose boxes come within `merge_gap_px` are one candidate: a thin filament that the
edges break, or a head narrower than the helix, which sits on its axis away from the tail's
end and in one view shows apart from it (taken alone, the tail moved that view's x by 0.2 mm).
Filters learned from the swimmer (`app.calibration.swimmer`) then find any member of the
family a lab prints (`tests/app/loop/test_vision_family.py`). A second candidate that fits
the filters as well (its area as near the reference, within AMBIGUOUS_AREA) makes the view
ambiguous: no position, and the estimate's flag says so, rather than a guess.

The third, measured: the binary component's centroid sits about 6 px (0.2 mm) tailward of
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
nothing, an ambiguous view, or two views that disagree on x, give "not found" (flagged where a
view saw something) — never a wrong position.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterable, Iterator, Sequence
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
MIN_PIECE_PX = 30  # a filled piece smaller than this is noise, not part of a swimmer
SLIVER_ROWS = 3  # what a wall's cut leaves this thin is the wall's ragged edge
MAX_PIECES = 64  # pieces grouped at most (a frame full of noise is not searched for ever)
AMBIGUOUS_AREA = 0.2  # two components within this fraction of the reference area: ambiguous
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
    darkness_px: float = 0.0  # the light it takes, in pixels' worth (a dark pixel counts 1)
    rivals: int = 0  # other components as good a match: the view cannot tell which it is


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
    # why a position was withheld though a view saw something: "ambiguous_xy" / "ambiguous_xz"
    # (two candidates as good), "views_disagree" (their x differ beyond the configured limit)
    flag: str | None = None
    x_xy_mm: float | None = None  # x as each view sees it
    x_xz_mm: float | None = None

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


@dataclass(frozen=True)
class Component:
    """A candidate measured: what the filters look at."""

    candidate: Candidate
    area_px: float
    major_axis_px: float
    minor_axis_px: float


def components(region: NDArray[np.uint8], settings: VisionConfig) -> list[Component]:
    """Every candidate in one region's grey image, grouped and measured, before the filters."""
    smooth = region
    if settings.smoothing_px > 0:
        size = 2 * math.ceil(2.0 * settings.smoothing_px) + 1  # the Gaussian to ±2σ
        smooth = np.asarray(cv2.GaussianBlur(region, (size, size), settings.smoothing_px))
    edges = cv2.Canny(smooth, settings.canny_low, settings.canny_high, L2gradient=True)
    edges = cv2.dilate(edges, LINES_3PX)
    contours, _ = cv2.findContours(edges, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    found = []
    for candidate in _grouped(_candidates(contours, region.shape), settings.merge_gap_px):
        moments = cv2.moments(candidate.mask, binaryImage=True)
        major, minor = _axes_px(moments)
        found.append(Component(candidate, moments["m00"], major, minor))
    return found


def fits(component: Component, settings: VisionConfig) -> bool:
    low, high = settings.minor_axis_px
    if not low <= component.minor_axis_px <= high:
        return False
    low, high = settings.major_axis_px
    return bool(low <= component.major_axis_px <= high)


def find_swimmer(
    region: NDArray[np.uint8], settings: VisionConfig, light: FloatImage | None = None
) -> Blob | None:
    """The component in one region's grey image that best matches the swimmer, or None.
    `light`: the region's grey without the swimmer, per pixel (NaN where it is not known), for
    the darkness weight; where it does not cover the swimmer's box, the light beside it is.
    Another component that fits the filters with an area as near the reference (within
    AMBIGUOUS_AREA of it, as the chosen one is) is a rival: the blob says how many."""
    ref = settings.ref_area_px
    fitting = sorted(
        (c for c in components(region, settings) if fits(c, settings)),
        key=lambda c: abs(c.area_px - ref),
    )
    if not fitting:
        return None
    chosen = fitting[0]
    near = AMBIGUOUS_AREA * ref
    rivals = 0
    if abs(chosen.area_px - ref) <= near:
        rivals = sum(1 for c in fitting[1:] if abs(c.area_px - ref) <= near)
    blob = darkness_centroid(region, chosen, light)
    return None if blob is None else dataclasses.replace(blob, rivals=rivals)


def darkness_centroid(
    region: NDArray[np.uint8], component: Component, light: FloatImage | None = None
) -> Blob | None:
    """The component's blob, at the darkness-weighted centroid of its pixels; None if it is
    no darker than the light around it (not the swimmer)."""
    chosen = component.candidate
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
        component.area_px,
        component.major_axis_px,
        component.minor_axis_px,
        chosen.box,
        darkness_px=float(weighted["m00"]),
    )


@dataclass(frozen=True)
class Candidate:
    """A filled component that may be the swimmer, before its axes are looked at."""

    box: tuple[int, int, int, int]  # x, y, width, height in the region
    mask: NDArray[np.uint8]  # filled, the box's size
    wall: Literal["above", "below"] | None = None  # a wall it touched, cut away there


def _candidates(contours: Sequence[Any], shape: tuple[int, int]) -> Iterator[Candidate]:
    """Each contour filled, those touching the region's border cleared (the lab's pipeline).
    A contour that spans the region is a wall line, or a wall and a swimmer touching it: the
    rows it fills from side to side (the wall) are cut away, and what is left of at least
    MIN_PIECE_PX and more than SLIVER_ROWS tall (not the wall's ragged edge) is looked at."""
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
        large = np.flatnonzero(
            (stats[:, cv2.CC_STAT_AREA] >= MIN_PIECE_PX)
            & (stats[:, cv2.CC_STAT_HEIGHT] > SLIVER_ROWS)
        )
        for k in large[large > 0]:  # label 0: the rest
            px, py, pw, ph = (int(v) for v in stats[k, :4])
            if inside(x + px, y + py, pw, ph):
                part = (labels[py : py + ph, px : px + pw] == k).astype(np.uint8)
                side: Literal["above", "below"] = "below" if walls.min() >= py + ph else "above"
                yield Candidate((x + px, y + py, pw, ph), part, side)


def _grouped(pieces: Iterable[Candidate], gap_px: float) -> Iterator[Candidate]:
    """The pieces whose boxes come within `gap_px` of each other, as one candidate each: a thin
    filament that the edges break, or a head apart from its tail in this view (a head narrower
    than the helix sits on its axis, away from the tail's end), is still one swimmer. Pieces
    smaller than MIN_PIECE_PX (the sensor's noise, found by the edges) are left alone."""
    kept: list[Candidate] = []
    for piece in pieces:
        if len(kept) < MAX_PIECES and int(piece.mask.sum()) >= MIN_PIECE_PX:
            kept.append(piece)
    if len(kept) < 2:
        yield from kept
        return
    group = list(range(len(kept)))  # union-find: each piece's group

    def root(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    for i, j in itertools.combinations(range(len(kept)), 2):
        (xi, yi, wi, hi), (xj, yj, wj, hj) = kept[i].box, kept[j].box
        apart_x = max(xi, xj) - min(xi + wi, xj + wj)  # > 0: the gap between them
        apart_y = max(yi, yj) - min(yi + hi, yj + hj)
        if max(apart_x, apart_y) <= gap_px:
            group[root(i)] = root(j)
    members: dict[int, list[Candidate]] = {}
    for i, piece in enumerate(kept):
        members.setdefault(root(i), []).append(piece)
    for together in members.values():
        yield together[0] if len(together) == 1 else _joined(together)


def _joined(pieces: list[Candidate]) -> Candidate:
    """Pieces as one candidate: their masks in the box that holds them all."""
    left = min(p.box[0] for p in pieces)
    top = min(p.box[1] for p in pieces)
    right = max(p.box[0] + p.box[2] for p in pieces)
    bottom = max(p.box[1] + p.box[3] for p in pieces)
    mask = np.zeros((bottom - top, right - left), np.uint8)
    for p in pieces:
        x, y, w, h = p.box
        mask[y - top : y - top + h, x - left : x - left + w] |= p.mask
    wall = next((p.wall for p in pieces if p.wall is not None), None)
    return Candidate((left, top, right - left, bottom - top), mask, wall)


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
    """The position the two views' blobs give, if both are there, unambiguous, and agree on x;
    else none, and the estimate's flag says why where a view saw something."""
    s = settings.mm_per_px
    x_mm = y_mm = z_mm = disagreement = flag = None
    x_direct = None if xy is None else settings.x_origin_mm + xy.column_px * s
    x_mirror = None if xz is None else settings.x_origin_mm + xz.column_px * s
    if x_direct is not None and x_mirror is not None and xy is not None and xz is not None:
        disagreement = x_direct - x_mirror
        if abs(disagreement) > settings.pipeline.max_x_disagreement_mm:
            flag = "views_disagree"
        else:
            x_mm = 0.5 * (x_direct + x_mirror)
            y_mm = (xy.row_px - 0.5 * (settings.xy.height - 1)) * s * settings.y_sign
            z_mm = (xz.row_px - 0.5 * (settings.xz.height - 1)) * s * settings.z_sign
    for view, blob in (("xy", xy), ("xz", xz)):
        if blob is not None and blob.rivals:
            x_mm = y_mm = z_mm = None
            flag = f"ambiguous_{view}"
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
        flag=flag,
        x_xy_mm=x_direct,
        x_xz_mm=x_mirror,
    )
