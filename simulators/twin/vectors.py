"""Rotations and 3-vector arithmetic for the compiled kernels, on scalars and tuples.

At this size heap arrays and BLAS calls cost more than the arithmetic, so hot paths pass
(x, y, z) tuples; rotation matrices turn body vectors into lab vectors.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from simulators.twin.jit import inline_kernel, kernel

Vec3 = tuple[float, float, float]


@kernel
def rotation_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    r = np.empty((3, 3))
    r[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[0, 1] = 2.0 * (x * y - z * w)
    r[0, 2] = 2.0 * (x * z + y * w)
    r[1, 0] = 2.0 * (x * y + z * w)
    r[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[1, 2] = 2.0 * (y * z - x * w)
    r[2, 0] = 2.0 * (x * z - y * w)
    r[2, 1] = 2.0 * (y * z + x * w)
    r[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r


@inline_kernel
def to_lab(r: NDArray[np.float64], x: float, y: float, z: float) -> Vec3:
    """R v."""
    return (
        r[0, 0] * x + r[0, 1] * y + r[0, 2] * z,
        r[1, 0] * x + r[1, 1] * y + r[1, 2] * z,
        r[2, 0] * x + r[2, 1] * y + r[2, 2] * z,
    )


@inline_kernel
def to_body(r: NDArray[np.float64], x: float, y: float, z: float) -> Vec3:
    """Rᵀ v."""
    return (
        r[0, 0] * x + r[1, 0] * y + r[2, 0] * z,
        r[0, 1] * x + r[1, 1] * y + r[2, 1] * z,
        r[0, 2] * x + r[1, 2] * y + r[2, 2] * z,
    )


@inline_kernel
def body_point_to_lab(
    position_m: NDArray[np.float64], r: NDArray[np.float64], points_m: NDArray[np.float64], j: int
) -> Vec3:
    """Lab position of body point j (an offset from the reference point at `position_m`)."""
    lx, ly, lz = to_lab(r, points_m[j, 0], points_m[j, 1], points_m[j, 2])
    return position_m[0] + lx, position_m[1] + ly, position_m[2] + lz


@inline_kernel
def cross(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> Vec3:
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
