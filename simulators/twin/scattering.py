"""Scattering of a plane acoustic wave by an elastic sphere in an ideal fluid.

Hasegawa & Yosioka (1969), after Faran (1951). Time factor e^{−iωt}. Around a sphere of radius a
the fluid's velocity potential in partial wave n is a_n [j_n(kr) + s_n h_n⁽¹⁾(kr)] P_n(cos θ);
inside, the displacement is ∇Φ + ∇×∇×(rΨ) with Φ = A j_n(k_L r) P_n, Ψ = B j_n(k_T r) P_n.
At r = a: normal velocity and normal stress continuous, shear stress zero. The solid's side of
these conditions is real, so it reduces to one real surface stiffness per order, and s_n follows
without a matrix solve (and without a pole when the solid's normal displacement vanishes).

For a lossless sphere |1 + 2 s_n| = 1, i.e. α_n = −|s_n|² with s_n = α_n + i β_n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import special

from simulators.twin.materials import ElasticSolid, Fluid


def series_length(ka: float) -> int:
    """Orders needed for convergence to double precision (Wiscombe's rule, with margin)."""
    return int(ka + 4.0 * ka ** (1.0 / 3.0) + 12)


@dataclass(frozen=True)
class _SolidTerms:
    """Combinations of j_n(x) the solid's boundary conditions need, each formed without
    cancellation at small x (a stiff solid's x_T can be 1e-6) through j_{n+1}:
    x j_n' = n j_n − x j_{n+1}, x² j_n'' = (n² − n) j_n + 2x j_{n+1} − x² j_n."""

    j: float  # j_n
    x_dj: float  # x j_n'
    x2_ddj: float  # x² j_n''
    x_dj_minus_j: float  # x j_n' − j_n = (n − 1) j_n − x j_{n+1}
    shear_term: float  # (n² + n − 2) j_n + x² j_n'' = 2(n² − 1) j_n + 2x j_{n+1} − x² j_n

    @classmethod
    def at(cls, n: int, x: float) -> _SolidTerms:
        j = float(special.spherical_jn(n, x))
        xj1 = x * float(special.spherical_jn(n + 1, x))
        return cls(
            j=j,
            x_dj=n * j - xj1,
            x2_ddj=(n * n - n) * j + 2.0 * xj1 - x * x * j,
            x_dj_minus_j=(n - 1) * j - xj1,
            shear_term=2.0 * (n * n - 1) * j + 2.0 * xj1 - x * x * j,
        )


def scattering_coefficients(
    ka: float, solid: ElasticSolid, fluid: Fluid, n_max: int | None = None
) -> NDArray[np.complex128]:
    """s_n for n = 0 … n_max (default: `series_length(ka)`)."""
    if not ka > 0:
        raise ValueError(f"ka must be positive, got {ka!r}")
    orders = series_length(ka) if n_max is None else n_max
    x = ka
    x_l = ka * fluid.sound_speed_m_s / solid.c_long_m_s
    x_t = ka * fluid.sound_speed_m_s / solid.c_shear_m_s
    lame_ratio = solid.lame_lambda_pa / solid.shear_modulus_pa
    density_ratio = solid.density_kg_m3 / fluid.density_kg_m3
    out = np.empty(orders + 1, dtype=complex)
    for n in range(orders + 1):
        lo = _SolidTerms.at(n, x_l)
        sh = _SolidTerms.at(n, x_t)
        nn = n * (n + 1)
        # Shear-free surface fixes B/A; n = 0 has no shear wave.
        b_over_a = 0.0 if n == 0 else -2.0 * lo.x_dj_minus_j / sh.shear_term
        # a·u_r and a²·σ_rr/μ_s per unit A.
        u = lo.x_dj + b_over_a * nn * sh.j
        s = -lame_ratio * x_l**2 * lo.j + 2.0 * lo.x2_ddj + b_over_a * 2.0 * nn * sh.x_dj_minus_j
        j = float(special.spherical_jn(n, x))
        dj = float(special.spherical_jn(n, x, derivative=True))
        h = complex(j, float(special.spherical_yn(n, x)))
        dh = complex(dj, float(special.spherical_yn(n, x, derivative=True)))
        # (j + s_n h) / (j' + s_n h') = −(ρ_s/ρ0) x S / (x_T² U), solved for s_n.
        p = u * x_t**2
        q = density_ratio * x * s
        out[n] = -(p * j + q * dj) / (p * h + q * dh)
    return out


def radiation_force_travelling(s: NDArray[np.complex128], ka: float) -> float:
    """Y_p (Hasegawa 1977): F = π a² E Y_p, E = p_a² / (2 ρ0 c0²), along the propagation."""
    a, b = s.real, s.imag
    n = np.arange(len(s) - 1)
    terms = (n + 1) * (a[:-1] + a[1:] + 2.0 * (a[:-1] * a[1:] + b[:-1] * b[1:]))
    return float(-4.0 / ka**2 * np.sum(terms))


def radiation_force_standing(s: NDArray[np.complex128], ka: float) -> float:
    """Y_st (Hasegawa 1979 as corrected by Mitri 2005): F = π a² E_ac Y_st sin(2kh).

    For p = p_a cos(kx) cos(ωt), E_ac = p_a² / (4 ρ0 c0²) and h is the sphere centre's distance
    from the pressure antinode.
    """
    a, b = s.real, s.imag
    n = np.arange(len(s) - 1)
    sign = np.where(n % 2 == 0, 1.0, -1.0)
    terms = sign * (n + 1) * (b[1:] * (1.0 + 2.0 * a[:-1]) - b[:-1] * (1.0 + 2.0 * a[1:]))
    return float(4.0 / ka**2 * np.sum(terms))


def gorkov_coefficients(solid: ElasticSolid, fluid: Fluid) -> tuple[float, float]:
    """Monopole and dipole coefficients f1 = 1 − κ_s/κ0, f2 = 2(ρ̃ − 1)/(2ρ̃ + 1)."""
    rho = solid.density_kg_m3 / fluid.density_kg_m3
    f1 = 1.0 - solid.compressibility_1_pa / fluid.compressibility_1_pa
    f2 = 2.0 * (rho - 1.0) / (2.0 * rho + 1.0)
    return f1, f2


def contrast_factor(solid: ElasticSolid, fluid: Fluid) -> float:
    """Gor'kov/Bruus acoustic contrast factor Φ = f1/3 + f2/2 (thesis eq. 4.24)."""
    f1, f2 = gorkov_coefficients(solid, fluid)
    return f1 / 3.0 + f2 / 2.0


def wavenumber_1_m(fluid: Fluid, frequency_hz: float) -> float:
    return 2.0 * math.pi * frequency_hz / fluid.sound_speed_m_s
