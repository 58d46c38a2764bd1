"""The vertical channel: its wall and floor, and the background flows inside it.

The channel axis is the lab x axis (y = z = 0); its floor is the transducer face at x = 0.
Two flows, each optional:

- the forced vortex of the thesis (eqs. 3.27–3.31), U_f = Γ (0, −z, y): the fluid turns rigidly
  about the axis at Γ rad/s. Its drag along the tail makes pusher-mode swimmers trace helical
  paths. The thesis used Γ = π/10 against a field rotation of 2π, i.e. Γ = ω/20.
- axial Poiseuille flow u_x = U_max (1 − ρ²/R²), upward for U_max > 0.

A flow loads the swimmer through the same local drag as its own motion: ∫K u_f ds along the
tail, and the head's drag at its centre (translation with the local velocity, rotation with the
local fluid rotation rate, half the vorticity).

Contact: the swimmer is sampled by points with radii (the tail's centreline with the filament
radius, the head's axis with the head radius). Where a sample pokes through the wall or the
floor a stiff spring pushes it back (a force and a torque); after every step the body is also
translated back inside, so that no sample ever ends a step outside the channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simulators.twin.jit import inline_kernel, kernel
from simulators.twin.vectors import body_point_to_lab

PUSH_MARGIN_M = 1e-12  # land just inside, not on the boundary up to rounding
MAX_SWEEPS = 64


@dataclass(frozen=True)
class Channel:
    radius_m: float
    floor_x_m: float = 0.0
    swirl_rad_s: float = 0.0
    poiseuille_max_m_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.radius_m > 0:
            raise ValueError(f"channel radius must be positive, got {self.radius_m!r}")


@kernel
def flow_at(
    x: float, y: float, z: float, swirl_rad_s: float, poiseuille_max_m_s: float, radius_m: float
) -> tuple[float, float, float, float, float, float]:
    """Fluid velocity (m/s) and rotation rate (rad/s, half the vorticity) at a lab point."""
    ux = 0.0
    wy = 0.0
    wz = 0.0
    rho2 = (y * y + z * z) / (radius_m * radius_m)
    if poiseuille_max_m_s != 0.0 and rho2 < 1.0:
        ux = poiseuille_max_m_s * (1.0 - rho2)
        wy = -poiseuille_max_m_s * z / (radius_m * radius_m)
        wz = poiseuille_max_m_s * y / (radius_m * radius_m)
    return ux, -swirl_rad_s * z, swirl_rad_s * y, swirl_rad_s, wy, wz


@kernel
def may_touch(
    position_m: NDArray[np.float64],
    axis: tuple[float, float, float],
    axial_min_m: float,
    axial_max_m: float,
    lateral_m: float,
    radius_m: float,
    floor_x_m: float,
) -> bool:
    """Cheap test: can any sample touch wall or floor?

    All samples lie in a cylinder about the body axis: axial offsets from the reference point
    in [axial_min, axial_max], distance from the axis at most `lateral_m` (radii included).
    Its distance from the channel axis is largest at an end, and so is its depth.
    """
    ex, ey, ez = axis
    for s in (axial_min_m, axial_max_m):
        x = position_m[0] + s * ex
        y = position_m[1] + s * ey
        z = position_m[2] + s * ez
        if math.sqrt(y * y + z * z) + lateral_m >= radius_m or x - lateral_m <= floor_x_m:
            return True
    return False


@inline_kernel
def _through_wall(rho2: float, clearance_m: float) -> bool:
    """Is a sample whose centre is √rho2 from the axis, with `clearance_m` = R − r, outside?"""
    return clearance_m <= 0.0 or rho2 > clearance_m * clearance_m


@kernel
def contact_force_torque(
    position_m: NDArray[np.float64],
    rotation: NDArray[np.float64],
    points_m: NDArray[np.float64],
    radii_m: NDArray[np.float64],
    radius_m: float,
    floor_x_m: float,
    stiffness_n_m: float,
) -> tuple[float, float, float, float, float, float]:
    """Spring loads (F, T about `position_m`, lab frame) of wall and floor on the samples."""
    fx = fy = fz = tx = ty = tz = 0.0
    for j in range(points_m.shape[0]):
        x, y, z = body_point_to_lab(position_m, rotation, points_m, j)
        r_j = radii_m[j]
        rho2 = y * y + z * z
        wall = _through_wall(rho2, radius_m - r_j) and rho2 > 0.0
        floor = floor_x_m - (x - r_j)
        if not wall and floor <= 0.0:
            continue
        gx = gy = gz = 0.0
        if wall:
            rho = math.sqrt(rho2)
            push = stiffness_n_m * (rho + r_j - radius_m) / rho
            gy = -push * y
            gz = -push * z
        if floor > 0.0:
            gx = stiffness_n_m * floor
        lx, ly, lz = x - position_m[0], y - position_m[1], z - position_m[2]
        fx += gx
        fy += gy
        fz += gz
        tx += ly * gz - lz * gy
        ty += lz * gx - lx * gz
        tz += lx * gy - ly * gx
    return fx, fy, fz, tx, ty, tz


@kernel
def push_inside(
    position_m: NDArray[np.float64],
    rotation: NDArray[np.float64],
    points_m: NDArray[np.float64],
    radii_m: NDArray[np.float64],
    radius_m: float,
    floor_x_m: float,
) -> bool:
    """Translate the body (in place) until no sample is outside; False if it cannot.

    Cyclic projection: each sweep moves the body back across every boundary a sample
    crosses. Wall discs and the floor are convex, so this converges whenever the body fits.
    """
    if radii_m.shape[0] > 0 and radii_m.max() >= radius_m:
        return False  # a sample wider than the channel never fits
    for _ in range(MAX_SWEEPS):
        clear = True
        for j in range(points_m.shape[0]):
            x, y, z = body_point_to_lab(position_m, rotation, points_m, j)
            r_j = radii_m[j]
            rho2 = y * y + z * z
            if _through_wall(rho2, radius_m - r_j):
                rho = math.sqrt(rho2)
                depth = rho + r_j - radius_m + PUSH_MARGIN_M
                position_m[1] -= depth * y / rho
                position_m[2] -= depth * z / rho
                clear = False
            if x - r_j < floor_x_m:
                position_m[0] += floor_x_m - (x - r_j) + PUSH_MARGIN_M
                clear = False
        if clear:
            return True
    return False
