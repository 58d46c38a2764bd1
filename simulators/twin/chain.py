"""The swimmer as a chain of spheres in the acoustic field (the thesis' method).

The helix becomes N_sph spheres centred in N_sph equal arc-length cells of the centreline,
their radius chosen so that their total volume equals the filament's; the head (when it is
included) becomes spheres along its axis in the same way. Each sphere feels the radiation
force of an isolated sphere at its centre; the swimmer feels their sum, and the torque
Σ (c_j − x_ref) × F_j about the reference point.

Where each sphere is small against the wavelength (ka ≪ 1) the answer converges in N_sph
(torques above ~20 spheres, as the thesis found). Near ka ≈ 1 it does not: equal-volume spheres
shrink as N_sph grows, and Y/ka depends on ka there (the thesis' helix at 3.5 MHz in water moves
17 % between 61 and 400 spheres). That is the method's own limit, kept as the thesis defined it.

Everything that depends only on the configuration (sphere offsets, Y_st or Y_p, energy density,
duty) is folded into an `AcousticLoad` once; evaluating it for a pose is a compiled loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simulators.twin.acoustics import AcousticField, attenuation_np_m, sphere_force_scale_n
from simulators.twin.geometry import Head, Helix
from simulators.twin.jit import kernel
from simulators.twin.materials import ElasticSolid, Fluid
from simulators.twin.scattering import wavenumber_1_m
from simulators.twin.vectors import to_lab

MIN_HELIX_SPHERES = 21  # torques converge only above about 20 spheres


@dataclass(frozen=True)
class SphereChain:
    centres_m: NDArray[np.float64]  # body frame, (n, 3)
    radius_m: float
    material: ElasticSolid

    @property
    def count(self) -> int:
        return len(self.centres_m)


def default_sphere_count(helix: Helix) -> int:
    """About one filament diameter between spheres, and never fewer than 21."""
    return max(MIN_HELIX_SPHERES, round(helix.arc_length_m / helix.filament_diameter_m))


def _equal_volume_radius(volume_m3: float, count: int) -> float:
    return math.cbrt(3.0 * volume_m3 / (4.0 * math.pi * count))


def helix_chain(helix: Helix, material: ElasticSolid, n_spheres: int | None = None) -> SphereChain:
    count = default_sphere_count(helix) if n_spheres is None else n_spheres
    if count < 1:
        raise ValueError(f"a chain needs at least one sphere, got {count}")
    phase = (np.arange(count) + 0.5) * helix.phase_span_rad / count
    return SphereChain(
        helix.centreline_m(phase), _equal_volume_radius(helix.volume_m3, count), material
    )


def head_chain(head: Head, centre_m: NDArray[np.float64], material: ElasticSolid) -> SphereChain:
    """Spheres spaced about one head diameter along the head's axis (body x)."""
    count = max(1, round(head.length_m / head.diameter_m))
    axial = (np.arange(count) + 0.5) / count - 0.5
    centres = np.asarray(centre_m, dtype=float) + np.outer(axial * head.length_m, [1.0, 0.0, 0.0])
    return SphereChain(centres, _equal_volume_radius(head.volume_m3, count), material)


@kernel
def chain_force_torque(
    position_m: NDArray[np.float64],
    rotation: NDArray[np.float64],
    offsets_m: NDArray[np.float64],
    force_scale_n: NDArray[np.float64],
    wavenumber_1_m: float,
    attenuation_np_m: float,
    standing: bool,
) -> tuple[float, float, float]:
    """(F_x, T_y, T_z) on spheres at body offsets from `position_m`, lab frame.

    Plane waves along x push along x only, so F_y = F_z = T_x = 0, and the torque about the
    reference point is Σ l_j × (f_j x̂) = (0, Σ f_j l_z, −Σ f_j l_y).
    """
    fx = 0.0
    moment_y = 0.0
    moment_z = 0.0
    for j in range(offsets_m.shape[0]):
        lx, ly, lz = to_lab(rotation, offsets_m[j, 0], offsets_m[j, 1], offsets_m[j, 2])
        x = position_m[0] + lx
        f = force_scale_n[j] * math.exp(-2.0 * attenuation_np_m * max(x, 0.0))
        if standing:
            f *= math.sin(2.0 * wavenumber_1_m * x)
        fx += f
        moment_y += f * ly
        moment_z += f * lz
    return fx, moment_z, -moment_y


@dataclass(frozen=True)
class AcousticLoad:
    """Spheres ready for evaluation: offsets from the reference point and per-sphere scales."""

    offsets_m: NDArray[np.float64]
    force_scale_n: NDArray[np.float64]
    wavenumber_1_m: float
    attenuation_np_m: float
    standing: bool

    def force_torque(
        self, position_m: NDArray[np.float64], rotation: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Force (N) and torque about the reference point (N·m), lab frame."""
        fx, ty, tz = chain_force_torque(
            np.asarray(position_m, dtype=float),
            np.asarray(rotation, dtype=float),
            self.offsets_m,
            self.force_scale_n,
            self.wavenumber_1_m,
            self.attenuation_np_m,
            self.standing,
        )
        return np.array([fx, 0.0, 0.0]), np.array([0.0, ty, tz])


def acoustic_load(
    chains: Sequence[SphereChain],
    fluid: Fluid,
    field: AcousticField,
    about_m: NDArray[np.float64],
) -> AcousticLoad:
    offsets = np.concatenate([c.centres_m for c in chains]) - np.asarray(about_m, dtype=float)
    scales = np.concatenate(
        [
            np.full(c.count, sphere_force_scale_n(c.radius_m, c.material, fluid, field))
            for c in chains
        ]
    )
    return AcousticLoad(
        offsets_m=offsets,
        force_scale_n=scales,
        wavenumber_1_m=wavenumber_1_m(fluid, field.frequency_hz),
        attenuation_np_m=attenuation_np_m(fluid, field.frequency_hz),
        standing=field.wave == "standing",
    )
