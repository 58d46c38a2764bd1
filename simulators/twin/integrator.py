"""The compiled heart of the twin: loads, force–torque balance and time stepping.

State y = (r, q): the centre of mass in the lab frame (m) and the unit quaternion q = (w, x, y, z)
that turns body vectors into lab vectors. At Stokes' limit the body has no inertia, so at each
instant the loads fix the velocities: (U, Ω) = M (F, T), M = R⁻¹ the mobility. M is constant in
the body frame, so loads are turned into the body frame, multiplied, and turned back.

Stepping is classical RK4 with a fixed step h. Magnetic alignment is stiff at low Mason numbers
(its relaxation rate is about |m||B| times the largest rotational mobility, and RK4 at 100 steps
per rotation diverges below Ma ≈ 0.1), so each step is split into as many equal sub-steps as keep
h_sub × rate ≤ 1.5, well inside RK4's stability region; the count follows from the largest field
the present coil currents can make, so runs stay deterministic. Brownian motion, when on, adds
after each step a displacement with covariance 2kT·M·h in the body frame (fluctuation–
dissipation), drawn from noise supplied by the caller's seeded generator.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from simulators.twin.chain import chain_force_torque
from simulators.twin.channel import contact_force_torque, flow_at, may_touch, push_inside
from simulators.twin.coils import field_t
from simulators.twin.jit import kernel
from simulators.twin.vectors import Vec3, cross, rotation_matrix, to_body, to_lab

STABLE_RATE_STEP = 1.5

FloatArray = NDArray[np.float64]


class KernelModel(NamedTuple):
    """Everything the kernel needs, as plain arrays and numbers (SI; body frame, about the COM)."""

    mobility: FloatArray  # (6, 6)
    moment_am2: FloatArray  # (3,)
    net_gravity_n: FloatArray  # (3,) lab: weight plus buoyancy
    buoyancy_n: FloatArray  # (3,) lab: buoyancy alone, acting at the centre of volume
    buoyancy_lever_m: FloatArray  # (3,) centre of volume minus centre of mass
    coil_centre_m: FloatArray
    coil_radii_m: FloatArray
    coil_turns: FloatArray
    coil_uniform: bool
    acoustic_offsets_m: FloatArray  # (n, 3)
    acoustic_scale_n: FloatArray  # (n,)
    acoustic_wavenumber_1_m: float
    acoustic_attenuation_np_m: float
    acoustic_standing: bool
    channel_radius_m: float  # inf in bulk fluid
    floor_x_m: float  # −inf in bulk fluid
    swirl_rad_s: float
    poiseuille_max_m_s: float
    tail_points_m: FloatArray  # (nq, 3) quadrature nodes
    tail_tangents: FloatArray  # (nq, 3)
    tail_weights_m: FloatArray  # (nq,)
    drag_tangential: float
    drag_normal: float
    head_offset_m: FloatArray  # (3,); zeros without a head
    head_translational: FloatArray  # (3,) principal drag; zeros without a head
    head_rotational: FloatArray  # (3,)
    contact_points_m: FloatArray  # (nc, 3)
    contact_radii_m: FloatArray  # (nc,)
    contact_stiffness_n_m: float
    contact_axial_min_m: float  # the samples' bounding cylinder about e1
    contact_axial_max_m: float
    contact_lateral_m: float
    max_rotational_mobility: float
    max_translational_mobility: float
    max_lever_m: float


@kernel
def magnetic_field_t(
    model: KernelModel, position_m: FloatArray, time_s: float, waveform: FloatArray
) -> Vec3:
    return field_t(
        position_m,
        model.coil_centre_m,
        model.coil_radii_m,
        model.coil_turns,
        model.coil_uniform,
        waveform,
        time_s,
    )


@kernel
def _may_touch(model: KernelModel, position_m: FloatArray, rot: FloatArray) -> bool:
    if not math.isfinite(model.channel_radius_m):
        return False
    return may_touch(
        position_m,
        (rot[0, 0], rot[1, 0], rot[2, 0]),
        model.contact_axial_min_m,
        model.contact_axial_max_m,
        model.contact_lateral_m,
        model.channel_radius_m,
        model.floor_x_m,
    )


@kernel
def _flow_in_body(
    model: KernelModel, position_m: FloatArray, rot: FloatArray, px: float, py: float, pz: float
) -> tuple[float, float, float, float, float, float]:
    """Fluid velocity and rotation rate at body point p, both in the body frame."""
    lx, ly, lz = to_lab(rot, px, py, pz)
    ux, uy, uz, wx, wy, wz = flow_at(
        position_m[0] + lx,
        position_m[1] + ly,
        position_m[2] + lz,
        model.swirl_rad_s,
        model.poiseuille_max_m_s,
        model.channel_radius_m,
    )
    ux, uy, uz = to_body(rot, ux, uy, uz)
    wx, wy, wz = to_body(rot, wx, wy, wz)
    return ux, uy, uz, wx, wy, wz


@kernel
def _flow_load_body(
    model: KernelModel, position_m: FloatArray, rot: FloatArray
) -> tuple[float, float, float, float, float, float]:
    """(F, T) in the body frame that the background flow exerts through the body's drag."""
    fx = fy = fz = tx = ty = tz = 0.0
    c_t, c_n = model.drag_tangential, model.drag_normal
    for i in range(model.tail_points_m.shape[0]):
        px, py, pz = model.tail_points_m[i, 0], model.tail_points_m[i, 1], model.tail_points_m[i, 2]
        ux, uy, uz, _, _, _ = _flow_in_body(model, position_m, rot, px, py, pz)
        t0, t1, t2 = model.tail_tangents[i, 0], model.tail_tangents[i, 1], model.tail_tangents[i, 2]
        along = (c_t - c_n) * (ux * t0 + uy * t1 + uz * t2)
        w = model.tail_weights_m[i]
        gx, gy, gz = (
            w * (c_n * ux + along * t0),
            w * (c_n * uy + along * t1),
            w * (c_n * uz + along * t2),
        )
        cx, cy, cz = cross(px, py, pz, gx, gy, gz)
        fx, fy, fz, tx, ty, tz = fx + gx, fy + gy, fz + gz, tx + cx, ty + cy, tz + cz
    if model.head_translational[0] > 0.0:
        hx, hy, hz = model.head_offset_m[0], model.head_offset_m[1], model.head_offset_m[2]
        ux, uy, uz, wx, wy, wz = _flow_in_body(model, position_m, rot, hx, hy, hz)
        drag, spin = model.head_translational, model.head_rotational
        gx, gy, gz = drag[0] * ux, drag[1] * uy, drag[2] * uz
        cx, cy, cz = cross(hx, hy, hz, gx, gy, gz)
        fx, fy, fz = fx + gx, fy + gy, fz + gz
        tx, ty, tz = tx + cx + spin[0] * wx, ty + cy + spin[1] * wy, tz + cz + spin[2] * wz
    return fx, fy, fz, tx, ty, tz


@kernel
def velocities(
    model: KernelModel, time_s: float, y: FloatArray, waveform: FloatArray
) -> tuple[float, float, float, float, float, float]:
    """Lab-frame (U, Ω) of the body in state y at time t, as six numbers (no allocation in
    the integrator's innermost call)."""
    position = y[:3]
    rot = rotation_matrix(y[3:])
    fx, fy, fz = model.net_gravity_n[0], model.net_gravity_n[1], model.net_gravity_n[2]
    lever = model.buoyancy_lever_m
    bx, by, bz = model.buoyancy_n[0], model.buoyancy_n[1], model.buoyancy_n[2]
    ax, ay, az = to_lab(rot, lever[0], lever[1], lever[2])
    tx, ty, tz = cross(ax, ay, az, bx, by, bz)
    mx, my, mz = to_lab(rot, model.moment_am2[0], model.moment_am2[1], model.moment_am2[2])
    bx, by, bz = magnetic_field_t(model, position, time_s, waveform)
    cx, cy, cz = cross(mx, my, mz, bx, by, bz)
    tx += cx
    ty += cy
    tz += cz
    if model.acoustic_scale_n.shape[0] > 0:
        f, cy, cz = chain_force_torque(
            position,
            rot,
            model.acoustic_offsets_m,
            model.acoustic_scale_n,
            model.acoustic_wavenumber_1_m,
            model.acoustic_attenuation_np_m,
            model.acoustic_standing,
        )
        fx += f
        ty += cy
        tz += cz
    if _may_touch(model, position, rot):
        gx, gy, gz, cx, cy, cz = contact_force_torque(
            position,
            rot,
            model.contact_points_m,
            model.contact_radii_m,
            model.channel_radius_m,
            model.floor_x_m,
            model.contact_stiffness_n_m,
        )
        fx += gx
        fy += gy
        fz += gz
        tx += cx
        ty += cy
        tz += cz
    f0, f1, f2 = to_body(rot, fx, fy, fz)
    t0, t1, t2 = to_body(rot, tx, ty, tz)
    if model.swirl_rad_s != 0.0 or model.poiseuille_max_m_s != 0.0:
        g0, g1, g2, c0, c1, c2 = _flow_load_body(model, position, rot)
        f0, f1, f2, t0, t1, t2 = f0 + g0, f1 + g1, f2 + g2, t0 + c0, t1 + c1, t2 + c2
    load = (f0, f1, f2, t0, t1, t2)
    m = model.mobility
    u0 = u1 = u2 = w0 = w1 = w2 = 0.0
    for j in range(6):
        u0 += m[0, j] * load[j]
        u1 += m[1, j] * load[j]
        u2 += m[2, j] * load[j]
        w0 += m[3, j] * load[j]
        w1 += m[4, j] * load[j]
        w2 += m[5, j] * load[j]
    ux, uy, uz = to_lab(rot, u0, u1, u2)
    wx, wy, wz = to_lab(rot, w0, w1, w2)
    return ux, uy, uz, wx, wy, wz


@kernel
def _derivative(
    model: KernelModel, time_s: float, y: FloatArray, waveform: FloatArray, out: FloatArray
) -> None:
    vx, vy, vz, ox, oy, oz = velocities(model, time_s, y, waveform)
    w, x, yy, z = y[3], y[4], y[5], y[6]
    out[0], out[1], out[2] = vx, vy, vz
    out[3] = 0.5 * (-ox * x - oy * yy - oz * z)
    out[4] = 0.5 * (ox * w + oy * z - oz * yy)
    out[5] = 0.5 * (oy * w + oz * x - ox * z)
    out[6] = 0.5 * (oz * w + ox * yy - oy * x)


@kernel
def _rk4(
    model: KernelModel, t: float, y: FloatArray, h: float, waveform: FloatArray, work: FloatArray
) -> None:
    """One RK4 step of y in place; `work` is (5, 7) scratch space."""
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    _derivative(model, t, y, waveform, k1)
    for i in range(7):
        tmp[i] = y[i] + 0.5 * h * k1[i]
    _derivative(model, t + 0.5 * h, tmp, waveform, k2)
    for i in range(7):
        tmp[i] = y[i] + 0.5 * h * k2[i]
    _derivative(model, t + 0.5 * h, tmp, waveform, k3)
    for i in range(7):
        tmp[i] = y[i] + h * k3[i]
    _derivative(model, t + h, tmp, waveform, k4)
    for i in range(7):
        y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    norm = math.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2 + y[6] ** 2)
    for i in range(3, 7):
        y[i] /= norm


def substeps(model: KernelModel, h: float, max_field_t: float) -> int:
    """Sub-steps per step that keep RK4 stable against the stiffest relaxation in force.

    `max_field_t` bounds |B| over the step (the largest field the present currents can make).
    Plain Python: as a kernel, unboxing the model costs more than the sums, and compiling one
    that takes the model made `advance` 10 % slower (measured, cause unknown).
    """
    moment = float(np.linalg.norm(model.moment_am2))
    gravity_torque = float(
        np.linalg.norm(model.buoyancy_n) * np.linalg.norm(model.buoyancy_lever_m)
    )
    rate = model.max_rotational_mobility * (moment * max_field_t + gravity_torque)
    if math.isfinite(model.channel_radius_m):
        rate += model.contact_stiffness_n_m * (
            model.max_translational_mobility + model.max_lever_m**2 * model.max_rotational_mobility
        )
    return max(1, math.ceil(h * rate / STABLE_RATE_STEP))


@kernel
def centre_field_bound_t(
    waveform: FloatArray, gains_t_per_a: FloatArray, start_s: float, duration_s: float, steps: int
) -> float:
    """A bound on |B| over `duration_s` from `start_s`: the largest centre field at the
    `steps` + 1 step instants, with 10 % margin for the field map's departure from it (< 1 %
    within 0.2 R) and for peaks between instants."""
    largest_sq = 0.0
    for k in range(steps + 1):
        t = start_s + duration_s * k / steps
        sq = 0.0
        for axis in range(3):
            wave = waveform[0, axis] * math.sin(waveform[1, axis] * t + waveform[2, axis])
            b = (wave + waveform[3, axis]) * gains_t_per_a[axis]
            sq += b * b
        largest_sq = max(largest_sq, sq)
    return 1.1 * math.sqrt(largest_sq)


@kernel
def _rotate_quaternion(q: FloatArray, rx: float, ry: float, rz: float) -> None:
    """q ← exp(½ θ) ⊗ q for a lab-frame rotation vector θ = (rx, ry, rz), in place."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle == 0.0:
        return
    s = math.sin(0.5 * angle) / angle
    pw, px, py, pz = math.cos(0.5 * angle), s * rx, s * ry, s * rz
    w, x, y, z = q[0], q[1], q[2], q[3]
    q[0] = pw * w - px * x - py * y - pz * z
    q[1] = pw * x + px * w + py * z - pz * y
    q[2] = pw * y - px * z + py * w + pz * x
    q[3] = pw * z + px * y - py * x + pz * w


@kernel
def _fit(model: KernelModel, position_m: FloatArray, q: FloatArray) -> bool:
    return push_inside(
        position_m,
        rotation_matrix(q),
        model.contact_points_m,
        model.contact_radii_m,
        model.channel_radius_m,
        model.floor_x_m,
    )


@kernel
def _record(
    model: KernelModel,
    t: float,
    y: FloatArray,
    waveform: FloatArray,
    k: int,
    rec_time: FloatArray,
    rec_state: FloatArray,
    rec_velocity: FloatArray,
    rec_field: FloatArray,
) -> None:
    rec_time[k] = t
    rec_state[k] = y
    v = velocities(model, t, y, waveform)
    for i in range(6):
        rec_velocity[k, i] = v[i]
    rec_field[k, 0], rec_field[k, 1], rec_field[k, 2] = magnetic_field_t(model, y[:3], t, waveform)


@kernel
def advance(
    model: KernelModel,
    y0: FloatArray,
    t0: float,
    h: float,
    n_steps: int,
    n_sub: int,
    waveform: FloatArray,
    brownian_factor: FloatArray,
    noise: FloatArray,
    record_every: int,
    rec_time: FloatArray,
    rec_state: FloatArray,
    rec_velocity: FloatArray,
    rec_field: FloatArray,
) -> tuple[FloatArray, int]:
    """Take `n_steps` steps of h, each in `n_sub` RK4 sub-steps, from (t0, y0); record every
    `record_every`-th state.

    `brownian_factor` is √(2kT)·chol(M) (6×6) and `noise` holds standard normals (n_steps, 6);
    `noise` is empty when Brownian motion is off. Records (time, state, velocities, field at
    the swimmer) hold the initial state, every `record_every`-th step and the last one:
    1 + ceil(n_steps / record_every) rows. Returns the final state and the number of steps
    whose rotation the channel blocked.
    """
    y = y0.copy()
    previous = np.empty(7)
    work = np.empty((5, 7))
    position = np.empty(3)
    blocked = 0
    recorded = 0
    if record_every > 0:
        _record(model, t0, y, waveform, 0, rec_time, rec_state, rec_velocity, rec_field)
        recorded = 1
    for i in range(n_steps):
        t = t0 + i * h
        hs = h / n_sub
        previous[:] = y
        for j in range(n_sub):
            _rk4(model, t + j * hs, y, hs, waveform, work)
        if noise.shape[0] > 0:
            root_h = math.sqrt(h)
            k0 = k1 = k2 = k3 = k4 = k5 = 0.0  # the kick, brownian_factor @ noise[i] · √h
            for j in range(6):
                n = noise[i, j] * root_h
                k0 += brownian_factor[0, j] * n
                k1 += brownian_factor[1, j] * n
                k2 += brownian_factor[2, j] * n
                k3 += brownian_factor[3, j] * n
                k4 += brownian_factor[4, j] * n
                k5 += brownian_factor[5, j] * n
            rot = rotation_matrix(y[3:])
            dx, dy, dz = to_lab(rot, k0, k1, k2)
            y[0] += dx
            y[1] += dy
            y[2] += dz
            rx, ry, rz = to_lab(rot, k3, k4, k5)
            _rotate_quaternion(y[3:], rx, ry, rz)
        if _may_touch(model, y[:3], rotation_matrix(y[3:])):
            position[:] = y[:3]
            if not _fit(model, position, y[3:]):
                # The new orientation does not fit the channel: the wall blocks the turn,
                # and if the move does not fit either, the body stays where it was (which fit).
                blocked += 1
                y[3:] = previous[3:]
                position[:] = y[:3]
                if not _fit(model, position, y[3:]):
                    position[:] = previous[:3]
            y[:3] = position
        if record_every > 0 and ((i + 1) % record_every == 0 or i + 1 == n_steps):
            _record(
                model,
                t0 + (i + 1) * h,
                y,
                waveform,
                recorded,
                rec_time,
                rec_state,
                rec_velocity,
                rec_field,
            )
            recorded += 1
    return y, blocked
