"""The camera's scale and its two regions, from the channel's walls in the image.

The channel's inner diameter is known, and each view shows both walls as dark lines along
the channel (rows, for the camera's x along the columns). In each column block the row
profile's dips are located to a fraction of a pixel (the darkness-weighted centre of each
dip, against the profile's own running median, so uneven light does not move them); a line
through the blocks' positions gives each wall's row, its tilt and the scatter about it. The
walls' spacing is the diameter in pixels: mm per pixel, with the uncertainty that scatter
gives. Each region is centred on its walls, keeping the configured size.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivers.base import Region

BLOCKS = 12  # column blocks per wall: a line through them, and a scatter about it
TREND_ROWS = 31  # the running median that the dips are measured against
MIN_DIP_GREY = 8.0  # a wall darker than its surroundings by less than this is not one
DIPS_PER_BLOCK = 6  # dips looked at in each block's profile
LOOSE_PX = 4.0  # dips of two blocks this close may be on one wall (a tilt of 0.4°)
MATCH_PX = 1.0  # … and this close to the line through them are
SEPARATE_PX = 10.0  # the two walls are at least this far apart


@dataclass(frozen=True)
class Wall:
    row_px: float  # at the image's middle column
    slope: float  # rows per column
    error_px: float  # the standard error of `row_px`


@dataclass(frozen=True)
class ViewScale:
    walls: tuple[Wall, Wall]
    mm_per_px: float
    error_mm_per_px: float
    region: Region

    @property
    def tilt_deg(self) -> float:
        return math.degrees(math.atan(0.5 * (self.walls[0].slope + self.walls[1].slope)))


def _profile_dips(profile: NDArray[np.float64]) -> NDArray[np.float64]:
    """How much darker each row is than the running median of the rows around it."""
    half = TREND_ROWS // 2
    padded = np.pad(profile, half, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, TREND_ROWS)
    return np.clip(np.median(windows, axis=1) - profile, 0.0, None)


def _dip_centres(dips: NDArray[np.float64], rows: tuple[int, int], count: int) -> list[float]:
    """The `count` strongest dips within rows [start, stop), each located by its weighted
    centre over ±3 rows, top to bottom."""
    start, stop = rows
    band = dips[start:stop].copy()
    centres = []
    for _ in range(count):
        peak = int(np.argmax(band))
        if band[peak] < MIN_DIP_GREY:
            break
        low, high = max(0, peak - 3), min(len(band), peak + 4)
        weights = band[low:high]
        centres.append(start + float(np.arange(low, high) @ weights / weights.sum()))
        band[max(0, peak - 6) : peak + 7] = 0.0  # the same wall is not found twice
    return sorted(centres)


def _walls(image: NDArray[np.float64], rows: tuple[int, int]) -> tuple[Wall, Wall]:
    """The two rows where most column blocks have a dip: the walls run the whole width, the
    swimmer's dark body (and whatever else) only through some blocks."""
    width = image.shape[1]
    edges = np.linspace(0, width, BLOCKS + 1).astype(int)
    blocks = []  # (the block's middle column from the image's middle, its dips' rows)
    for left, right in itertools.pairwise(edges):
        profile = np.median(image[:, left:right], axis=1)
        dips = np.array(_dip_centres(_profile_dips(profile), rows, DIPS_PER_BLOCK))
        blocks.append((0.5 * (left + right - 1) - 0.5 * (width - 1), dips))

    def support(row: float) -> int:
        return sum(bool(np.any(np.abs(dips - row) <= LOOSE_PX)) for _, dips in blocks)

    chosen: list[float] = []
    for row in sorted((float(r) for _, dips in blocks for r in dips), key=support, reverse=True):
        if len(chosen) < 2 and all(abs(row - c) > SEPARATE_PX for c in chosen):
            chosen.append(row)  # the best supported rows, one per wall
    if len(chosen) < 2 or min(support(r) for r in chosen) < BLOCKS // 2:
        raise ValueError(
            f"did not find two walls along the whole width in rows {rows[0]}–{rows[1] - 1}: "
            "is the channel in view, lit, and along the columns?"
        )
    top, bottom = (_line(blocks, row) for row in sorted(chosen))
    return top, bottom


def _line(blocks: list[tuple[float, NDArray[np.float64]]], row: float) -> Wall:
    """A line through the blocks' dips near `row` (a tilted camera's walls cross rows), then
    again through those within `MATCH_PX` of that line."""
    slope, middle_row = 0.0, row
    for tolerance_px in (LOOSE_PX, MATCH_PX):
        points = []
        for column, dips in blocks:
            off = np.abs(dips - (slope * column + middle_row))
            if len(dips) and off.min() <= tolerance_px:
                points.append((column, float(dips[np.argmin(off)])))
        columns, rows = np.array(points).T
        slope, middle_row = np.polyfit(columns, rows, 1)
    residuals = rows - (slope * columns + middle_row)
    scatter = float(np.std(residuals, ddof=2)) if len(rows) > 2 else 0.0
    return Wall(float(middle_row), float(slope), scatter / math.sqrt(len(rows)))


def measure_view(
    image: NDArray[np.float64], rows: tuple[int, int], diameter_mm: float, region: Region
) -> ViewScale:
    """One view: its walls between rows [start, stop), the scale they give, and `region`
    moved to be centred on them (its size kept, inside the image)."""
    top, bottom = _walls(image, rows)
    spacing = bottom.row_px - top.row_px
    spacing_error = math.hypot(top.error_px, bottom.error_px)
    middle = 0.5 * (top.row_px + bottom.row_px)
    first_row = round(middle - 0.5 * (region.height - 1))
    first_row = min(max(first_row, 0), image.shape[0] - region.height)
    return ViewScale(
        walls=(top, bottom),
        mm_per_px=diameter_mm / spacing,
        error_mm_per_px=diameter_mm * spacing_error / spacing**2,
        region=Region(region.x, first_row, region.width, region.height),
    )


def measure(
    image: NDArray[np.float64], diameter_mm: float, xy: Region, xz: Region
) -> tuple[ViewScale, ViewScale]:
    """Both views. Each is looked for in its configured rows, widened to half way to the
    other view (or the image's edge), so that a region set roughly still finds its walls."""
    height = image.shape[0]
    upper, lower = (xy, xz) if xy.y <= xz.y else (xz, xy)
    split = (upper.y + upper.height + lower.y) // 2
    above, below = (0, split), (split, height)
    xy_rows, xz_rows = (above, below) if upper is xy else (below, above)
    return (
        measure_view(image, xy_rows, diameter_mm, xy),
        measure_view(image, xz_rows, diameter_mm, xz),
    )
