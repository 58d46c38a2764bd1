"""The silhouette sampler against closed-form areas: a disc, a capsule, a square on the pixel
grid (which 4 × 4 sampling gets exactly), and a bent tube against shapely's exact buffer."""

import math

import numpy as np
import pytest
from shapely import LineString, MultiPoint, Polygon

from simulators.silhouette import coverage, hull, in_view

NO_HEAD = np.empty((0, 2))


def test_a_point_is_a_disc_and_a_segment_a_capsule():
    disc = coverage(np.array([[20.0, 20.0]]), 8.0, NO_HEAD, 40, 40)  # 3200 samples inside
    assert disc.sum() == pytest.approx(math.pi * 64, rel=5e-3)  # a lattice's count of a disc
    capsule = coverage(np.array([[10.0, 20.0], [50.0, 23.0]]), 6.0, NO_HEAD, 70, 40)
    assert capsule.sum() == pytest.approx(2 * 6 * math.hypot(40, 3) + math.pi * 36, rel=2e-3)


def test_a_square_on_the_pixel_grid_covers_whole_pixels():
    square = np.array([[1.5, 1.5], [9.5, 1.5], [9.5, 5.5], [1.5, 5.5]])  # pixel edges
    values = coverage(np.array([[30.0, 30.0]]), 0.0, square, 40, 40)
    np.testing.assert_array_equal(values[2:6, 2:10], 1.0)
    assert values.sum() == 32.0


def test_a_bent_tube_is_shapelys_buffer():
    t = np.linspace(0, 3 * math.pi, 97)
    path = np.column_stack([10 + 12 * t, 30 + 15 * np.sin(t)])
    values = coverage(path, 3.2, NO_HEAD, 140, 60)
    exact = LineString(path).buffer(3.2, 256)
    assert values.sum() == pytest.approx(exact.area, rel=1e-3)
    rows, columns = np.mgrid[0:60, 0:140]
    centroid = [(columns * values).sum() / values.sum(), (rows * values).sum() / values.sum()]
    # 4 × 4 samples a pixel: the centroid to a tenth of a pixel (3 µm in the lab's scale)
    assert centroid == pytest.approx([exact.centroid.x, exact.centroid.y], abs=0.1)


def test_the_hull_is_shapelys_convex_hull():
    rng = np.random.default_rng(3)
    for points in (rng.normal(size=(128, 2)), np.repeat(rng.normal(size=(9, 2)), 3, axis=0)):
        ours = hull(points)
        exact = MultiPoint(points).convex_hull
        assert Polygon(ours).area == pytest.approx(exact.area, rel=1e-12)
        assert len(ours) == len(exact.exterior.coords) - 1  # no repeated or collinear vertex
        assert Polygon(ours).exterior.is_ccw


def test_a_view_samples_its_projection_clipped_to_the_region():
    """`in_view` projects the lab's x along the columns and the lateral axis down the rows
    about the middle one; a swimmer half out of the region is cut at its edge."""
    scale_m = 2.0**-16  # about 15 µm a pixel, and every coordinate below exact in it
    line_m = np.array([[-20.0, 0.0, 30.0], [40.0, 0.0, 30.0]]) * scale_m  # z = 30 px
    no_head = np.empty((0, 3))
    column, row, values, *centroid = in_view(
        line_m, no_head, 5 * scale_m, 2, -1.0, scale_m, 0.0, 50, 81
    )
    assert (column, row) == (0, 40 - 30 - 5 - 2)  # flipped: above the middle row
    assert values.shape == (2 * (5 + 2), 40 + 5 + 2)  # from the region's first column
    # the band from the first pixel's left edge (−0.5) to the end, and the end's half disc
    assert values.sum() == pytest.approx(2 * 5 * 40.5 + math.pi * 25 / 2, rel=5e-3)
    assert centroid[1] == pytest.approx(10.0, abs=1e-9)  # the row it lies on, by symmetry
    moved_m = line_m + np.array([0.0, 0.0, 60 * scale_m])
    _, _, outside, *_ = in_view(moved_m, no_head, 5 * scale_m, 2, -1.0, scale_m, 0.0, 50, 81)
    assert outside.shape == (0, 0)
