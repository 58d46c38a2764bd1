"""What an experimenter measures on a trajectory: wobble, speed, path, synchrony, Ma.

All summaries are taken over a window of the trajectory (by default its second half, after
the start-up transient).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simulators.twin.geometry import Helix
from simulators.twin.twin import Trajectory
from simulators.twin.vectors import rotation_matrix

FloatArray = NDArray[np.float64]

STEP_OUT_SLIP = 0.01  # a swimmer that loses more than 1 % of the field's turns has stepped out


def mason_number(
    helix: Helix, viscosity_pa_s: float, frequency_hz: float, moment_am2: float, field_t: float
) -> float:
    """Ma = μ Λ³ ω / (|m| B0), Λ = √(λ² + (πD)²) the contour length per turn (thesis eq. 2.18)."""
    omega = 2.0 * math.pi * abs(frequency_hz)
    return viscosity_pa_s * helix.contour_per_turn_m**3 * omega / (moment_am2 * field_t)


def body_axes(orientation: FloatArray) -> FloatArray:
    """Rotation matrices (n, 3, 3) of quaternions (n, 4); column k is body axis k in the lab."""
    return np.stack([rotation_matrix(q) for q in np.asarray(orientation, dtype=float)])


def wobble_angle_rad(orientation: FloatArray) -> FloatArray:
    """θ_ax = acos(|e1 · x̂|): the axis as a line, so a swimmer pointing down does not wobble."""
    e1_x = body_axes(orientation)[:, 0, 0]
    angle: FloatArray = np.arccos(np.clip(np.abs(e1_x), 0.0, 1.0))
    return angle


def turns_about_x(vectors: FloatArray) -> float:
    """Net turns a vector makes about the lab x axis (positive by the right-hand rule)."""
    angle = np.unwrap(np.arctan2(vectors[:, 2], vectors[:, 1]))
    return float((angle[-1] - angle[0]) / (2.0 * math.pi))


def path_radius_m(lateral_m: FloatArray) -> float:
    """Radius of the least-squares circle (Kåsa fit) through a (y, z) track.

    NaN when the track sweeps less than a quarter turn about the fitted centre: there is no
    helical path to speak of, only a drift.
    """
    y, z = lateral_m[:, 0], lateral_m[:, 1]
    y0, z0 = y.mean(), z.mean()
    u, v = y - y0, z - z0
    if np.allclose(u, 0.0, atol=1e-15) and np.allclose(v, 0.0, atol=1e-15):
        return 0.0
    a = np.column_stack([u, v, np.ones_like(u)])
    (cu, cv, c), _, rank, _ = np.linalg.lstsq(a, u * u + v * v, rcond=None)
    if rank < 3:  # collinear: no circle passes through a straight track
        return math.nan
    cu, cv = 0.5 * cu, 0.5 * cv
    radius = math.sqrt(max(c + cu * cu + cv * cv, 0.0))
    swept = np.unwrap(np.arctan2(v - cv, u - cu))
    if np.ptp(swept) < 0.5 * math.pi:
        return math.nan
    return radius


@dataclass(frozen=True)
class SwimSummary:
    wobble_deg: float
    mean_velocity_m_s: FloatArray
    advance_per_rotation_m: float
    path_radius_m: float
    spin_turns: float  # of the magnetic moment about x, over the window
    field_turns: float  # of the field at the swimmer, over the window
    stepped_out: bool


def summarize(
    trajectory: Trajectory,
    moment_body_am2: FloatArray,
    frequency_hz: float,
    start_fraction: float = 0.5,
) -> SwimSummary:
    """Summaries over the part of `trajectory` after `start_fraction` of its duration.

    The swimmer has stepped out when its moment turns about x measurably fewer times than the
    field it felt.
    """
    t = trajectory.time_s
    window = t >= t[0] + start_fraction * (t[-1] - t[0])
    time, position = t[window], trajectory.position_m[window]
    axes = body_axes(trajectory.orientation[window])
    duration = time[-1] - time[0]
    velocity = (position[-1] - position[0]) / duration
    spin = turns_about_x(axes @ moment_body_am2)
    field = turns_about_x(trajectory.field_t[window])
    return SwimSummary(
        wobble_deg=float(np.degrees(wobble_angle_rad(trajectory.orientation[window]).mean())),
        mean_velocity_m_s=velocity,
        advance_per_rotation_m=float(velocity[0] / abs(frequency_hz)),
        path_radius_m=path_radius_m(position[:, 1:]),
        spin_turns=spin,
        field_turns=field,
        stepped_out=abs(spin) < (1.0 - STEP_OUT_SLIP) * abs(field),
    )
