"""The swimmer's silhouette sampled exactly: which of each pixel's 4 × 4 sample points (the
centres of a 4×-finer grid) lie in the tube around the tail's centreline or in the head's
outline, row by row of samples.

A tube of radius b around a polyline is the union of its segments' capsules (the points
within b of a segment), and a capsule meets a row in one interval: the hull of where the row
crosses its two end discs and its band. The head is a convex polygon, met in one interval too.
Each sample is then in or out by the geometry itself, with no edge rule to correct for, and
a pixel's value is the fraction of its samples inside. The frame's other layers (light, blur,
noise) are `simulators.renderer`'s; `in_view` does a view's projection and box here too,
where the per-frame glue of a dozen small numpy calls cost as much as the sampling.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from simulators.twin.jit import inline_kernel, kernel

FloatArray = NDArray[np.float64]
SAMPLES = 4  # per pixel side: 16 a pixel, its covered fraction to 1/16


@inline_kernel
def _fill_row(mask: NDArray[np.uint8], row: int, lo: float, hi: float) -> None:
    """Set the samples of `row` whose centres lie in [lo, hi] (pixel coordinates)."""
    first = max(0, math.ceil((lo + 0.5) * SAMPLES - 0.5))
    last = min(mask.shape[1] - 1, math.floor((hi + 0.5) * SAMPLES - 0.5))
    if first <= last:
        mask[row, first : last + 1] = 1


@inline_kernel
def _sample_rows(low: float, high: float, rows: int) -> tuple[int, int]:
    """The sample rows whose centres lie in [low, high] (pixel coordinates)."""
    first = max(0, math.ceil((low + 0.5) * SAMPLES - 0.5))
    last = min(rows - 1, math.floor((high + 0.5) * SAMPLES - 0.5))
    return first, last


@inline_kernel
def _capsule(mask: NDArray[np.uint8], px: float, py: float, qx: float, qy: float, r: float) -> None:
    dx, dy = qx - px, qy - py
    length = math.sqrt(dx * dx + dy * dy)
    ux, uy = (dx / length, dy / length) if length > 0.0 else (1.0, 0.0)
    first, last = _sample_rows(min(py, qy) - r, max(py, qy) + r, mask.shape[0])
    for row in range(first, last + 1):
        y = (row + 0.5) / SAMPLES - 0.5
        lo, hi = math.inf, -math.inf
        h = r * r - (y - py) * (y - py)  # the end discs
        if h >= 0.0:
            lo, hi = px - math.sqrt(h), px + math.sqrt(h)
        h = r * r - (y - qy) * (y - qy)
        if h >= 0.0:
            lo, hi = min(lo, qx - math.sqrt(h)), max(hi, qx + math.sqrt(h))
        if length > 0.0:  # the band: 0 ≤ (X − p)·u ≤ length and |(X − p)·n| ≤ r, n = (−uy, ux)
            yy = y - py
            a, b = -math.inf, math.inf
            if abs(ux) > 1e-12:
                t0, t1 = -yy * uy / ux, (length - yy * uy) / ux
                a, b = max(a, min(t0, t1)), min(b, max(t0, t1))
            elif not 0.0 <= yy * uy <= length:
                a, b = math.inf, -math.inf
            if abs(uy) > 1e-12:
                s0, s1 = (yy * ux + r) / uy, (yy * ux - r) / uy
                a, b = max(a, min(s0, s1)), min(b, max(s0, s1))
            elif abs(yy * ux) > r:
                a, b = math.inf, -math.inf
            if a <= b:
                lo, hi = min(lo, px + a), max(hi, px + b)
        if lo <= hi:
            _fill_row(mask, row, lo, hi)


@kernel
def _convex(mask: NDArray[np.uint8], polygon: FloatArray) -> None:
    """A convex polygon (vertices in order): each sample row between its lowest and highest
    crossing, found edge by edge (each row meets two edges, so the work is the rows')."""
    n = polygon.shape[0]
    first, last = _sample_rows(polygon[:, 1].min(), polygon[:, 1].max(), mask.shape[0])
    if first > last:
        return
    lo = np.full(last - first + 1, math.inf)
    hi = np.full(last - first + 1, -math.inf)
    for k in range(n):
        ax, ay = polygon[k, 0], polygon[k, 1]
        bx, by = polygon[(k + 1) % n, 0], polygon[(k + 1) % n, 1]
        top, bottom = _sample_rows(min(ay, by), max(ay, by), mask.shape[0])
        for row in range(max(top, first), min(bottom, last) + 1):
            y = (row + 0.5) / SAMPLES - 0.5
            x = ax if ay == by else ax + (y - ay) * (bx - ax) / (by - ay)
            lo[row - first], hi[row - first] = min(lo[row - first], x), max(hi[row - first], x)
    for row in range(first, last + 1):
        if lo[row - first] <= hi[row - first]:
            _fill_row(mask, row, lo[row - first], hi[row - first])


@kernel
def coverage(
    path_px: FloatArray,
    radius_px: float,
    head_px: FloatArray,
    width: int,
    height: int,
) -> NDArray[np.float32]:
    """Each pixel's covered fraction, in a box of `width` × `height` pixels: the tube of
    `radius_px` around `path_px` (n, 2) and the convex `head_px` (m, 2; m = 0: none), all in
    the box's pixel coordinates (pixel centres at integers)."""
    mask = np.zeros((height * SAMPLES, width * SAMPLES), np.uint8)
    for k in range(max(1, path_px.shape[0] - 1)):  # one point: one disc
        following = min(k + 1, path_px.shape[0] - 1)
        px, py = path_px[k, 0], path_px[k, 1]
        _capsule(mask, px, py, path_px[following, 0], path_px[following, 1], radius_px)
    if head_px.shape[0] >= 3:
        _convex(mask, head_px)
    # a pixel's 4 samples in a row are one 32-bit word: their sum is its bytes' sum
    words = mask.view(np.uint32)
    fraction = np.empty((height, width), np.float32)
    for row in range(height):
        for column in range(width):
            inside = 0
            for sample_row in range(row * SAMPLES, (row + 1) * SAMPLES):
                inside += (words[sample_row, column] * 0x01010101) >> 24 & 0xFF
            fraction[row, column] = inside / (SAMPLES * SAMPLES)
    return fraction


@kernel
def hull(points: FloatArray) -> FloatArray:
    """The convex hull of points (n, 2), counter-clockwise (Andrew's monotone chain)."""
    by_y = np.argsort(points[:, 1], kind="mergesort")
    sorted_points = points[by_y[np.argsort(points[by_y, 0], kind="mergesort")]]  # by x, then y
    n = len(points)
    chain = np.empty((2 * n, 2))
    size = 0
    for sweep in range(2):  # the lower hull left to right, then the upper right to left
        start = size
        for k in range(n):
            x, y = sorted_points[k if sweep == 0 else n - 1 - k]
            while (
                size >= start + 2
                and (chain[size - 1, 0] - chain[size - 2, 0]) * (y - chain[size - 2, 1])
                - (chain[size - 1, 1] - chain[size - 2, 1]) * (x - chain[size - 2, 0])
                <= 0.0
            ):
                size -= 1
            chain[size, 0], chain[size, 1] = x, y
            size += 1
        size -= 1  # each chain's last point is the other's first
    return chain[:size].copy()


@kernel
def in_view(
    centreline_m: FloatArray,
    head_rims_m: FloatArray,
    radius_m: float,
    lateral_axis: int,
    lateral_sign: float,
    scale_m: float,
    x_origin_m: float,
    width: int,
    height: int,
) -> tuple[int, int, NDArray[np.float32], float, float]:
    """The swimmer's coverage in one view's region of `width` × `height` pixels: the lab's x
    along the columns (from `x_origin_m`), the `lateral_axis` (1: y, 2: z) times its sign down
    the rows from the middle one, `scale_m` per pixel. The tube of `radius_m` about the
    centreline (n, 3) and the hull of the head's rims (m, 3; m = 0: none), sampled in their
    box (2 px of margin) clipped to the region: (box column, box row, coverage, and the
    coverage's centroid column and row in the region), the coverage (0, 0) when the swimmer
    is out of the region."""
    middle = 0.5 * (height - 1)

    def project(points_m: FloatArray) -> FloatArray:
        pixels = np.empty((points_m.shape[0], 2))
        for k in range(points_m.shape[0]):
            pixels[k, 0] = (points_m[k, 0] - x_origin_m) / scale_m
            pixels[k, 1] = points_m[k, lateral_axis] * lateral_sign / scale_m + middle
        return pixels

    path = project(centreline_m)
    radius_px = radius_m / scale_m
    head = hull(project(head_rims_m)) if head_rims_m.shape[0] >= 3 else np.empty((0, 2))
    low = np.minimum(_column_min(path), _column_min(head))
    high = np.maximum(_column_max(path), _column_max(head))
    column = max(0, math.floor(low[0] - radius_px - 2))
    row = max(0, math.floor(low[1] - radius_px - 2))
    right = min(width, math.ceil(high[0] + radius_px + 2))
    bottom = min(height, math.ceil(high[1] + radius_px + 2))
    if right <= column or bottom <= row:
        return column, row, np.zeros((0, 0), np.float32), math.nan, math.nan
    path[:, 0] -= column
    path[:, 1] -= row
    head[:, 0] -= column
    head[:, 1] -= row
    values = coverage(path, radius_px, head, right - column, bottom - row)
    centroid_column, centroid_row = _centroid_px(values)
    return column, row, values, column + centroid_column, row + centroid_row


@inline_kernel
def _centroid_px(values: NDArray[np.float32]) -> tuple[float, float]:
    """The coverage-weighted centroid (column, row) of a box's pixels, in the box."""
    total = column_sum = row_sum = 0.0
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            total += values[r, c]
            column_sum += c * values[r, c]
            row_sum += r * values[r, c]
    if total == 0.0:
        return math.nan, math.nan
    return column_sum / total, row_sum / total


@inline_kernel
def _column_min(points: FloatArray) -> FloatArray:
    low = np.full(2, math.inf)
    for k in range(points.shape[0]):
        low[0], low[1] = min(low[0], points[k, 0]), min(low[1], points[k, 1])
    return low


@inline_kernel
def _column_max(points: FloatArray) -> FloatArray:
    high = np.full(2, -math.inf)
    for k in range(points.shape[0]):
        high[0], high[1] = max(high[0], points[k, 0]), max(high[1], points[k, 1])
    return high
