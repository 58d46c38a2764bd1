"""The physics twin: a swimmer in the rig, advanced in time under the rig's inputs.

Inputs are what the instruments set — the coil currents and the transducer's field — and they
hold until changed. `advance(duration)` integrates with a fixed step no longer than
`time_step_s` (equal steps that end exactly at the requested time), so a simulated camera can
advance it one frame period at a time and stay in lockstep with a virtual clock; `record`
does the same and returns the sampled trajectory.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from simulators.twin.acoustics import AcousticField
from simulators.twin.chain import AcousticLoad, acoustic_load, head_chain, helix_chain
from simulators.twin.channel import Channel, push_inside
from simulators.twin.coils import CoilCurrents, CoilSet
from simulators.twin.geometry import Swimmer
from simulators.twin.hydrodynamics import (
    DragModel,
    TailQuadrature,
    drag_coefficients,
    head_drag,
    swimmer_resistance,
    tail_quadrature,
)
from simulators.twin.integrator import (
    KernelModel,
    advance,
    centre_field_bound_t,
    substeps,
    velocities,
)
from simulators.twin.materials import Fluid
from simulators.twin.vectors import rotation_matrix

BOLTZMANN_J_K = 1.380649e-23
STANDARD_GRAVITY_M_S2 = 9.80665
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TwinConfig:
    swimmer: Swimmer
    fluid: Fluid
    coils: CoilSet = field(default_factory=CoilSet)
    channel: Channel | None = None
    gravity: bool = True
    drag_model: DragModel = "gray-hancock"
    quadrature_nodes_per_turn: int = 16
    tail_spheres: int | None = None  # default: about one filament diameter apart, ≥ 21
    head_in_acoustics: bool = True
    # RK4 at 2 ms is accurate to ~0.1 µm over 2 s at 25 Hz; stiff cases get sub-steps.
    time_step_s: float = 2.0e-3
    temperature_k: float = 293.15  # Brownian motion; 0 turns it off

    def __post_init__(self) -> None:
        if not self.time_step_s > 0:
            raise ValueError(f"time step must be positive, got {self.time_step_s!r}")
        if self.temperature_k < 0:
            raise ValueError(f"temperature must be ≥ 0 K, got {self.temperature_k!r}")


def swimmer_mobility(config: TwinConfig) -> FloatArray:
    """The 6 × 6 mobility (velocities per force and torque, about the centre of mass, body
    frame) of the configured swimmer in the configured fluid; symmetrised, as it must be."""
    inverse = np.linalg.inv(
        swimmer_resistance(
            config.swimmer,
            config.fluid.viscosity_pa_s,
            config.drag_model,
            config.quadrature_nodes_per_turn,
        )
    )
    return np.asarray(0.5 * (inverse + inverse.T), dtype=np.float64)


@dataclass(frozen=True)
class TwinState:
    time_s: float
    position_m: FloatArray  # centre of mass, lab frame
    orientation: FloatArray  # unit quaternion (w, x, y, z), body → lab

    @property
    def rotation(self) -> FloatArray:
        result: FloatArray = rotation_matrix(self.orientation)
        return result

    @property
    def axis(self) -> FloatArray:
        """e1, the helix axis from tail to head, in the lab frame."""
        return self.rotation[:, 0]


@dataclass(frozen=True)
class Trajectory:
    """Sampled motion: times (n,), positions (n, 3), quaternions (n, 4), velocities and the
    field felt (n, 3) each."""

    time_s: FloatArray
    position_m: FloatArray
    orientation: FloatArray
    velocity_m_s: FloatArray
    angular_velocity_rad_s: FloatArray
    field_t: FloatArray  # (n, 3) the magnetic field at the swimmer
    wall_blocked_steps: int


def _concatenate(parts: list[Trajectory]) -> Trajectory:
    """Join consecutive trajectories, dropping each later part's repeated first sample."""
    first, rest = parts[0], parts[1:]
    fields = ("time_s", "position_m", "orientation", "velocity_m_s", "angular_velocity_rad_s")
    joined = {
        name: np.concatenate([getattr(first, name)] + [getattr(p, name)[1:] for p in rest])
        for name in (*fields, "field_t")
    }
    return Trajectory(**joined, wall_blocked_steps=sum(p.wall_blocked_steps for p in parts))


def axis_angle_quaternion(axis: FloatArray, angle_rad: float) -> FloatArray:
    """Unit quaternion (w, x, y, z) of a rotation by `angle_rad` about `axis`."""
    unit = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(0.5 * angle_rad)], math.sin(0.5 * angle_rad) * unit])


def _contact_samples(
    swimmer: Swimmer, quad: TailQuadrature, com: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The tail's quadrature nodes with the filament radius, the head's axis with its radius."""
    points = [quad.points_m]
    radii = [np.full(len(quad.points_m), swimmer.helix.filament_radius_m)]
    if swimmer.head is not None:
        head = swimmer.head
        axial = np.array([-0.5, 0.0, 0.5]) * head.length_m
        points.append(swimmer.head_centre_m + np.outer(axial, [1.0, 0.0, 0.0]))
        radii.append(np.full(3, 0.5 * head.diameter_m))
    return np.concatenate(points) - com, np.concatenate(radii)


class Twin:
    """A swimmer in the rig, with its state, inputs and a seeded noise source."""

    def __init__(
        self,
        config: TwinConfig,
        *,
        seed: int = 0,
        position_m: FloatArray | None = None,
        orientation: FloatArray | None = None,
    ) -> None:
        self.config = config
        self._rng = np.random.default_rng(seed)
        swimmer = config.swimmer
        self._com_body = swimmer.centre_of_mass_m
        self._derive_from_fluid()
        self._centre_gains_t_per_a = config.coils.centre_gains_t_per_a
        self._acoustic_chains = [
            helix_chain(swimmer.helix, swimmer.tail_material, config.tail_spheres)
        ]
        if swimmer.head is not None and config.head_in_acoustics:
            self._acoustic_chains.append(
                head_chain(swimmer.head, swimmer.head_centre_m, swimmer.head_material)
            )
        self._model = self._build_model()
        self._pending: list[tuple[float, CoilCurrents]] = []
        self._switch_currents(CoilCurrents())
        self._acoustic: AcousticField | None = None
        start = np.array(config.coils.centre_m, dtype=float) if position_m is None else position_m
        q = np.array([1.0, 0.0, 0.0, 0.0]) if orientation is None else orientation
        self._y = np.concatenate([np.asarray(start, dtype=float), np.asarray(q, dtype=float)])
        self._y[3:] /= np.linalg.norm(self._y[3:])
        if config.channel is not None:
            self._place_inside(config.channel)
        self._time_s = 0.0

    def _derive_from_fluid(self) -> None:
        """The mobility and what scales the Brownian kicks, √(2kT)·chol(M) (none at 0 K)."""
        self.mobility: FloatArray = swimmer_mobility(self.config)
        self._brownian_factor: FloatArray = np.zeros((6, 6))
        if self.config.temperature_k > 0:
            kt_j = BOLTZMANN_J_K * self.config.temperature_k
            cholesky = np.linalg.cholesky(self.mobility)
            self._brownian_factor = np.asarray(math.sqrt(2.0 * kt_j) * cholesky, np.float64)

    def _build_model(self) -> KernelModel:
        config, swimmer, fluid = self.config, self.config.swimmer, self.config.fluid
        com = self._com_body
        g = STANDARD_GRAVITY_M_S2 if config.gravity else 0.0
        buoyancy = np.array([fluid.density_kg_m3 * swimmer.volume_m3 * g, 0.0, 0.0])
        weight = np.array([-swimmer.mass_kg * g, 0.0, 0.0])
        quad = tail_quadrature(swimmer.helix, config.quadrature_nodes_per_turn)
        coefficients = drag_coefficients(swimmer.helix, fluid.viscosity_pa_s, config.drag_model)
        if swimmer.head is not None:
            drag = head_drag(swimmer.head, fluid.viscosity_pa_s)
            head_offset = swimmer.head_centre_m - com
            head_translational, head_rotational = drag.translational, drag.rotational
        else:
            head_offset = head_translational = head_rotational = np.zeros(3)
        contact_points, contact_radii = _contact_samples(swimmer, quad, com)
        channel = config.channel
        rot_mobility = float(np.linalg.eigvalsh(self.mobility[3:, 3:]).max())
        trans_mobility = float(np.linalg.eigvalsh(self.mobility[:3, :3]).max())
        max_lever = float(np.linalg.norm(contact_points, axis=1).max())
        lateral = np.hypot(contact_points[:, 1], contact_points[:, 2]) + contact_radii
        # The wall's spring relaxes a penetration over about four steps.
        stiffness = 0.25 / (config.time_step_s * (trans_mobility + max_lever**2 * rot_mobility))
        return KernelModel(
            mobility=np.ascontiguousarray(self.mobility),
            moment_am2=swimmer.moment_body_am2.astype(float),
            net_gravity_n=weight + buoyancy,
            buoyancy_n=buoyancy,
            buoyancy_lever_m=swimmer.centre_of_volume_m - com,
            coil_centre_m=np.array(config.coils.centre_m, dtype=float),
            coil_radii_m=config.coils.radii_m,
            coil_turns=config.coils.turns,
            coil_uniform=bool(config.coils.uniform),
            acoustic_offsets_m=np.zeros((0, 3)),
            acoustic_scale_n=np.zeros(0),
            acoustic_wavenumber_1_m=0.0,
            acoustic_attenuation_np_m=0.0,
            acoustic_standing=True,
            channel_radius_m=math.inf if channel is None else float(channel.radius_m),
            floor_x_m=-math.inf if channel is None else float(channel.floor_x_m),
            swirl_rad_s=0.0 if channel is None else float(channel.swirl_rad_s),
            poiseuille_max_m_s=0.0 if channel is None else float(channel.poiseuille_max_m_s),
            tail_points_m=quad.points_m - com,
            tail_tangents=quad.tangents,
            tail_weights_m=quad.weights_m,
            drag_tangential=float(coefficients.tangential),
            drag_normal=float(coefficients.normal),
            head_offset_m=np.asarray(head_offset, dtype=float),
            head_translational=np.asarray(head_translational, dtype=float),
            head_rotational=np.asarray(head_rotational, dtype=float),
            contact_points_m=contact_points,
            contact_radii_m=contact_radii,
            contact_stiffness_n_m=float(stiffness),
            contact_axial_min_m=float(contact_points[:, 0].min()),
            contact_axial_max_m=float(contact_points[:, 0].max()),
            contact_lateral_m=float(lateral.max()),
            max_rotational_mobility=rot_mobility,
            max_translational_mobility=trans_mobility,
            max_lever_m=max_lever,
        )

    def _place_inside(self, channel: Channel) -> None:
        """Move the starting body inside the channel, or refuse a pose that cannot fit."""
        position = self._y[:3].copy()
        rotation = rotation_matrix(self._y[3:])
        points, radii = self._model.contact_points_m, self._model.contact_radii_m
        if not push_inside(position, rotation, points, radii, channel.radius_m, channel.floor_x_m):
            raise ValueError(
                f"the swimmer does not fit a {2e3 * channel.radius_m:.3g} mm channel in its "
                "starting orientation"
            )
        self._y[:3] = position

    # --- inputs -------------------------------------------------------------------------

    def set_coil_currents(self, currents: CoilCurrents, at_s: float | None = None) -> None:
        """Coil currents from now on, or from a later time `at_s` (a device's latency):
        integration stops there to switch. A change supersedes those pending after it."""
        if at_s is None or at_s <= self._time_s:
            self._pending = []
            self._switch_currents(currents)
            return
        self._pending = [(t, c) for t, c in self._pending if t < at_s]
        self._pending.append((at_s, currents))

    def _switch_currents(self, currents: CoilCurrents) -> None:
        self._currents = currents
        self._waveform = currents.as_array()

    @property
    def coil_currents(self) -> CoilCurrents:
        return self._currents

    def set_acoustic(self, acoustic: AcousticField | None) -> None:
        """Transducer on with this field, or off with None."""
        self._acoustic = acoustic
        if acoustic is None or acoustic.pressure_amplitude_pa == 0.0:
            self._model = self._model._replace(
                acoustic_offsets_m=np.zeros((0, 3)), acoustic_scale_n=np.zeros(0)
            )
            return
        load = self.acoustic_load(acoustic)
        self._model = self._model._replace(
            acoustic_offsets_m=load.offsets_m,
            acoustic_scale_n=load.force_scale_n,
            acoustic_wavenumber_1_m=load.wavenumber_1_m,
            acoustic_attenuation_np_m=load.attenuation_np_m,
            acoustic_standing=load.standing,
        )

    def acoustic_load(self, acoustic: AcousticField) -> AcousticLoad:
        return acoustic_load(self._acoustic_chains, self.config.fluid, acoustic, self._com_body)

    def set_fluid_temperature(self, temperature_c: float) -> None:
        """The fluid warmed (or cooled) to `temperature_c` from now on: its viscosity, and with
        it every drag and mobility, follow (`Fluid.at_temperature`); the state is kept."""
        if not math.isfinite(temperature_c):
            raise ValueError(f"the fluid's temperature must be finite, got {temperature_c!r}")
        fluid = self.config.fluid.at_temperature(temperature_c)
        self.config = dataclasses.replace(self.config, fluid=fluid)
        self._derive_from_fluid()
        self._model = self._build_model()
        self.set_acoustic(self._acoustic)

    @property
    def acoustic(self) -> AcousticField | None:
        return self._acoustic

    # --- state --------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """The twin's clock (s): `state.time_s` without copying the state."""
        return self._time_s

    @property
    def state(self) -> TwinState:
        return TwinState(self._time_s, self._y[:3].copy(), self._y[3:].copy())

    def outline_m(self, state: TwinState | None = None) -> tuple[FloatArray, FloatArray]:
        """The swimmer as sample points (lab frame, m) and their radii (m), for `state`
        (default: now). The channel's contact acts on these; a renderer can draw them."""
        state = self.state if state is None else state
        points = state.position_m + self._model.contact_points_m @ state.rotation.T
        return points, self._model.contact_radii_m.copy()

    def velocities(self) -> tuple[FloatArray, FloatArray]:
        """(U, Ω) in the lab frame now."""
        v = np.array(velocities(self._model, self._time_s, self._y, self._waveform))
        return v[:3], v[3:]

    # --- time ---------------------------------------------------------------------------

    def warm_up(self) -> None:
        """Load (or, the first time ever, compile) the kernels without moving the swimmer,
        so that what follows can be timed."""
        advance(
            self._model, self._y, self._time_s, self.config.time_step_s, 0, 1, self._waveform,
            np.zeros((6, 6)), np.zeros((0, 6)), 0, np.zeros(0), np.zeros((0, 7)), np.zeros((0, 6)),
            np.zeros((0, 3)),
        )  # fmt: skip

    def advance(self, duration_s: float) -> None:
        """Integrate for `duration_s` under the inputs in force (and those scheduled)."""
        self._check_duration(duration_s)
        for segment_s in self._segments(duration_s):
            self._integrate(segment_s, 0)

    def record(self, duration_s: float, every: int = 1) -> Trajectory:
        """Integrate for `duration_s`, sampling the start, every `every`-th step, the end, and
        the instants where a scheduled input takes over."""
        if every < 1:
            raise ValueError(f"record every ≥ 1 step, got {every}")
        self._check_duration(duration_s)
        if duration_s == 0.0:
            raise ValueError("cannot record a trajectory of zero duration")
        parts = [self._integrate(segment_s, every) for segment_s in self._segments(duration_s)]
        return _concatenate([p for p in parts if p is not None])

    @staticmethod
    def _check_duration(duration_s: float) -> None:
        if not duration_s >= 0:
            raise ValueError(f"cannot advance by {duration_s} s")

    def _segments(self, duration_s: float) -> Iterator[float]:
        """Durations between scheduled input changes, switching inputs between them."""
        end_s = self._time_s + duration_s
        while self._pending and self._pending[0][0] < end_s:
            at_s, currents = self._pending.pop(0)
            if at_s > self._time_s:
                yield at_s - self._time_s
            self._time_s = at_s  # exact, whatever the rounding of the segment sum
            self._switch_currents(currents)
        if end_s > self._time_s:
            yield end_s - self._time_s
        self._time_s = end_s

    def _integrate(self, duration_s: float, every: int) -> Trajectory | None:
        if duration_s == 0.0:
            return None
        n_steps = max(1, math.ceil(duration_s / self.config.time_step_s - 1e-9))
        h = duration_s / n_steps
        n_rec = 1 + math.ceil(n_steps / every) if every > 0 else 0
        rec_time = np.zeros(n_rec)
        rec_state = np.zeros((n_rec, 7))
        rec_velocity = np.zeros((n_rec, 6))
        rec_field = np.zeros((n_rec, 3))
        noise = np.zeros((0, 6))
        if self.config.temperature_k > 0:
            noise = self._rng.standard_normal((n_steps, 6))
        bound_t = centre_field_bound_t(
            self._waveform, self._centre_gains_t_per_a, self._time_s, duration_s, n_steps
        )
        n_sub = substeps(self._model, h, bound_t)
        y, blocked = advance(
            self._model,
            self._y,
            self._time_s,
            h,
            n_steps,
            n_sub,
            self._waveform,
            self._brownian_factor,
            noise,
            every,
            rec_time,
            rec_state,
            rec_velocity,
            rec_field,
        )
        if not np.isfinite(y).all():
            raise FloatingPointError(
                f"the twin's state diverged at t = {self._time_s:.6g} s (within the next "
                f"{duration_s:.3g} s); its last finite state is kept"
            )
        self._y = y
        self._time_s += duration_s
        if every == 0:
            return None
        return Trajectory(
            time_s=rec_time,
            position_m=rec_state[:, :3],
            orientation=rec_state[:, 3:],
            velocity_m_s=rec_velocity[:, :3],
            angular_velocity_rad_s=rec_velocity[:, 3:],
            field_t=rec_field,
            wall_blocked_steps=int(blocked),
        )
