"""The swimmer's exact silhouette in the camera's two views, from shapely, for tests.

Pixels by the documented formula (written out here, not taken from the renderer): in the
default layout, column = x / s; row = top + (H − 1)/2 ± lateral / s, z flipped by the mirror.
"""

import math

import numpy as np
from shapely import LineString, MultiPoint, unary_union

MM_PER_PX = 0.0317
VIEWS = {"xy": (0, 284), "xz": (475, 264)}  # top row, height: the default layout


def pixel(points_m: np.ndarray, view: str, x_origin_mm: float = 0.0) -> np.ndarray:
    """(column, row) in the whole image of lab points (n, 3)."""
    s = MM_PER_PX * 1e-3
    top, height = VIEWS[view]
    lateral = points_m[:, 1] if view == "xy" else -points_m[:, 2]
    column = (points_m[:, 0] - x_origin_mm * 1e-3) / s
    return np.column_stack([column, top + (height - 1) / 2 + lateral / s])


def exact_centroid(outline, view: str, x_origin_mm: float = 0.0) -> np.ndarray:
    """(column, row) in the whole image of the centroid of the swimmer's projection."""
    s = MM_PER_PX * 1e-3
    tail = LineString(pixel(outline.centreline_m, view, x_origin_mm)).buffer(
        outline.filament_radius_m / s, 64
    )
    ends = outline.head_ends_m
    if ends is None:  # a swimmer without a head: the tail alone
        c = tail.centroid
        return np.array([c.x, c.y])
    axis = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    u = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    a = np.linspace(0, 2 * math.pi, 256, endpoint=False)
    rim = outline.head_radius_m * (np.outer(np.cos(a), u) + np.outer(np.sin(a), v))
    rims = np.concatenate([ends[0] + rim, ends[1] + rim])
    head = MultiPoint(pixel(rims, view, x_origin_mm)).convex_hull
    c = unary_union([tail, head]).centroid
    return np.array([c.x, c.y])


def exact_position_mm(outline, x_origin_mm: float = 0.0) -> tuple[float, float, float]:
    """x, y, z of the silhouette centroids in the two views, by the documented formula."""
    (col_xy, row_xy), (col_xz, row_xz) = (exact_centroid(outline, v, x_origin_mm) for v in VIEWS)
    x = x_origin_mm + 0.5 * (col_xy + col_xz) * MM_PER_PX
    y = (row_xy - VIEWS["xy"][0] - (VIEWS["xy"][1] - 1) / 2) * MM_PER_PX
    z = -(row_xz - VIEWS["xz"][0] - (VIEWS["xz"][1] - 1) / 2) * MM_PER_PX
    return x, y, z
