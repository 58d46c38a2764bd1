"""Magnetic field of the rig's three Helmholtz coil pairs.

Each pair is two coaxial circular loops of radius R, N turns each, spaced R apart (the
Helmholtz condition, which makes the field flat to fourth order at the centre). A loop's field
comes from the Biot–Savart law in closed form with complete elliptic integrals K(m), E(m),
computed by the arithmetic–geometric mean so that the same code runs inside the compiled
integrator.

The field is linear in the currents: B(r) = G(r) I, where column k of the 3×3 matrix G is the
field per ampere of the pair along axis k. With `uniform=True`, G is the constant matrix of
centre gains (4/5)^{3/2} μ0 N / R, the ideal-coil option.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from simulators.twin.jit import kernel

MU0_H_M = 1.25663706212e-6  # vacuum permeability (CODATA 2018)
HELMHOLTZ_FACTOR = 0.8**1.5  # (4/5)^{3/2}


@kernel
def centre_gain_t_per_a(radius_m: float, turns: float) -> float:
    """B0 / I = (4/5)^{3/2} μ0 N / R at a Helmholtz pair's centre."""
    return HELMHOLTZ_FACTOR * MU0_H_M * turns / radius_m


@kernel
def elliptic_ke(m: float) -> tuple[float, float]:
    """Complete elliptic integrals K(m), E(m) of parameter m = k², 0 ≤ m < 1 (AGM)."""
    a = 1.0
    b = math.sqrt(1.0 - m)
    c2_sum = 0.5 * m  # Σ 2^{n−1} c_n², starting with c_0² = m
    power = 0.5
    for _ in range(40):
        if abs(a - b) <= 1e-16 * a:
            break
        c = 0.5 * (a - b)
        a, b = 0.5 * (a + b), math.sqrt(a * b)
        power *= 2.0
        c2_sum += power * c * c
    k = 0.5 * math.pi / a
    return k, k * (1.0 - c2_sum)


@kernel
def loop_field(radius_m: float, rho_m: float, z_m: float) -> tuple[float, float]:
    """(B_ρ, B_z) per ampere of one circular loop in the plane z = 0, centred on the axis."""
    r2 = radius_m * radius_m + rho_m * rho_m + z_m * z_m
    alpha2 = r2 - 2.0 * radius_m * rho_m
    beta2 = r2 + 2.0 * radius_m * rho_m
    beta = math.sqrt(beta2)
    k, e = elliptic_ke(1.0 - alpha2 / beta2)
    c = MU0_H_M / math.pi
    b_z = (
        c
        / (2.0 * alpha2 * beta)
        * ((radius_m * radius_m - rho_m * rho_m - z_m * z_m) * e + alpha2 * k)
    )
    if rho_m < 1e-12 * radius_m:
        return 0.0, b_z
    b_rho = c * z_m / (2.0 * alpha2 * beta * rho_m) * (r2 * e - alpha2 * k)
    return b_rho, b_z


@kernel
def pair_field(
    axis: int, radius_m: float, turns: float, dx: float, dy: float, dz: float
) -> tuple[float, float, float]:
    """Field per ampere of a Helmholtz pair along `axis`, at offset (dx, dy, dz) from its centre."""
    offset = (dx, dy, dz)
    a1 = (axis + 1) % 3
    a2 = (axis + 2) % 3
    rho = math.hypot(offset[a1], offset[a2])
    b_rho = 0.0
    b_ax = 0.0
    for side in (-0.5, 0.5):
        br, bz = loop_field(radius_m, rho, offset[axis] - side * radius_m)
        b_rho += br
        b_ax += bz
    b_ax *= turns
    b_1 = turns * b_rho * offset[a1] / rho if rho > 0.0 else 0.0
    b_2 = turns * b_rho * offset[a2] / rho if rho > 0.0 else 0.0
    if axis == 0:
        return b_ax, b_1, b_2
    if axis == 1:
        return b_2, b_ax, b_1
    return b_1, b_2, b_ax


@kernel
def _column(
    k: int,
    point_m: NDArray[np.float64],
    centre_m: NDArray[np.float64],
    radii_m: NDArray[np.float64],
    turns: NDArray[np.float64],
    uniform: bool,
) -> tuple[float, float, float]:
    """Field per ampere of pair k at `point_m`: the map, or the centre value along axis k."""
    if uniform:
        gain = centre_gain_t_per_a(radii_m[k], turns[k])
        return (gain if k == 0 else 0.0), (gain if k == 1 else 0.0), (gain if k == 2 else 0.0)
    return pair_field(
        k,
        radii_m[k],
        turns[k],
        point_m[0] - centre_m[0],
        point_m[1] - centre_m[1],
        point_m[2] - centre_m[2],
    )


@kernel
def field_per_ampere(
    point_m: NDArray[np.float64],
    centre_m: NDArray[np.float64],
    radii_m: NDArray[np.float64],
    turns: NDArray[np.float64],
    uniform: bool,
) -> NDArray[np.float64]:
    """G(r): column k is the field in tesla per ampere in pair k at `point_m`."""
    g = np.zeros((3, 3))
    for k in range(3):
        g[0, k], g[1, k], g[2, k] = _column(k, point_m, centre_m, radii_m, turns, uniform)
    return g


@kernel
def field_t(
    point_m: NDArray[np.float64],
    centre_m: NDArray[np.float64],
    radii_m: NDArray[np.float64],
    turns: NDArray[np.float64],
    uniform: bool,
    waveform: NDArray[np.float64],
    time_s: float,
) -> tuple[float, float, float]:
    """B (T) at `point_m` and `time_s` for the currents of a `CoilCurrents.as_array` waveform."""
    bx = 0.0
    by = 0.0
    bz = 0.0
    for k in range(3):
        current = (
            waveform[0, k] * math.sin(waveform[1, k] * time_s + waveform[2, k]) + waveform[3, k]
        )
        if current != 0.0:
            gx, gy, gz = _column(k, point_m, centre_m, radii_m, turns, uniform)
            bx += gx * current
            by += gy * current
            bz += gz * current
    return bx, by, bz


@dataclass(frozen=True)
class HelmholtzPair:
    radius_m: float
    turns: float

    def __post_init__(self) -> None:
        if not (self.radius_m > 0 and self.turns > 0):
            raise ValueError(f"coil radius and turns must be positive, got {self!r}")

    @property
    def centre_gain_t_per_a(self) -> float:
        gain: float = centre_gain_t_per_a(self.radius_m, self.turns)
        return gain


def _default_pairs() -> tuple[HelmholtzPair, HelmholtzPair, HelmholtzPair]:
    # Nested pairs of about 1 mT/A each (5 mT at the amplifiers' 5 A continuous).
    return (HelmholtzPair(0.040, 45.0), HelmholtzPair(0.055, 62.0), HelmholtzPair(0.070, 78.0))


@dataclass(frozen=True)
class CoilSet:
    """The rig's three orthogonal pairs (x, y, z), sharing one centre in the lab frame."""

    pairs: tuple[HelmholtzPair, HelmholtzPair, HelmholtzPair] = field(
        default_factory=_default_pairs
    )
    centre_m: tuple[float, float, float] = (0.009, 0.0, 0.0)  # mid-view of the lab's camera
    uniform: bool = False

    @property
    def radii_m(self) -> NDArray[np.float64]:
        return np.array([p.radius_m for p in self.pairs])

    @property
    def turns(self) -> NDArray[np.float64]:
        return np.array([p.turns for p in self.pairs])

    @property
    def centre_gains_t_per_a(self) -> NDArray[np.float64]:
        return np.array([p.centre_gain_t_per_a for p in self.pairs])

    def field_per_ampere(self, point_m: NDArray[np.float64]) -> NDArray[np.float64]:
        point = np.asarray(point_m, dtype=float)
        result: NDArray[np.float64] = field_per_ampere(
            point, np.asarray(self.centre_m, dtype=float), self.radii_m, self.turns, self.uniform
        )
        return result

    def field_t(
        self, point_m: NDArray[np.float64], currents_a: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """B (T) at a lab point for steady currents (A) in the three pairs."""
        field: NDArray[np.float64] = self.field_per_ampere(point_m) @ np.asarray(currents_a, float)
        return field


@dataclass(frozen=True)
class CoilCurrents:
    """Per-pair currents I_k(t) = amplitude_k sin(2π f_k t + phase_k) + offset_k, in amperes."""

    amplitude_a: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency_hz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_a: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def as_array(self) -> NDArray[np.float64]:
        """Rows: amplitude (A), angular frequency (rad/s), phase (rad), offset (A)."""
        return np.array(
            [
                self.amplitude_a,
                2.0 * math.pi * np.asarray(self.frequency_hz),
                self.phase_rad,
                self.offset_a,
            ],
            dtype=float,
        )

    def at(self, time_s: float) -> NDArray[np.float64]:
        """Currents (A) at one instant."""
        amplitude, omega, phase, offset = self.as_array()
        result: NDArray[np.float64] = amplitude * np.sin(omega * time_s + phase) + offset
        return result


def rotating_field_currents(coils: CoilSet, field_t: float, frequency_hz: float) -> CoilCurrents:
    """Currents for B = B0 [0, sin ωt, cos ωt] at the coils' centre (thesis eq. 5.6).

    A negative frequency reverses the sense of rotation (pusher ↔ puller).
    """
    gains = coils.centre_gains_t_per_a
    return CoilCurrents(
        amplitude_a=(0.0, field_t / gains[1], field_t / gains[2]),
        frequency_hz=(0.0, frequency_hz, frequency_hz),
        phase_rad=(0.0, 0.0, 0.5 * math.pi),
    )
