"""Stokes-flow resistance of the swimmer: resistive-force theory for the tail, exact
ellipsoid drag for the head.

Resistance matrices map the body's rigid motion (U, Ω) about a reference point to the drag
it feels, (F, T) = −R (U, Ω). They are built in the body frame, where they are constant, once
per geometry.

Tail: the local drag per unit length K = c_t t̂t̂ + c_n (I − t̂t̂) is integrated along the
centreline by composite Gauss–Legendre quadrature (one panel per turn). The closed-form matrix
printed in the thesis (eqs. 3.22–3.26) is not used: it has errors, and quadrature is exact to
machine precision with a few panels.

Head: a cylinder of diameter D_h and length L_h is modelled as the spheroid with the same length
and diameter, whose Stokes resistance is known exactly (Jeffery 1922; Chwang & Wu 1975). Tail and
head are hydrodynamically independent (no mutual interaction), as in the thesis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import special

from simulators.twin.geometry import Head, Helix, Swimmer

DragModel = Literal["gray-hancock", "lighthill"]
Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class DragCoefficients:
    """Resistive-force coefficients per unit length, in N·s/m²."""

    tangential: float
    normal: float


def drag_coefficients(helix: Helix, viscosity_pa_s: float, model: DragModel) -> DragCoefficients:
    """Gray–Hancock (default) or Lighthill coefficients, b being the filament radius.

    Gray–Hancock: c_t = 2πμ / (ln(2λ/b) − ½), c_n = 2 c_t.
    Lighthill:    c_t = 2πμ / ln(2q/b), c_n = 4πμ / (ln(2q/b) + ½), q = 0.09 Λ.
    """
    b = helix.filament_radius_m
    mu = viscosity_pa_s
    if model == "gray-hancock":
        c_t = 2.0 * math.pi * mu / (math.log(2.0 * helix.pitch_m / b) - 0.5)
        return DragCoefficients(c_t, 2.0 * c_t)
    if model == "lighthill":
        log_term = math.log(2.0 * 0.09 * helix.contour_per_turn_m / b)
        return DragCoefficients(
            2.0 * math.pi * mu / log_term, 4.0 * math.pi * mu / (log_term + 0.5)
        )
    raise ValueError(f"unknown drag model {model!r}; use 'gray-hancock' or 'lighthill'")


def cross_matrix(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """[v]ₓ such that [v]ₓ w = v × w; works on stacks of vectors (..., 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


@dataclass(frozen=True)
class TailQuadrature:
    """Gauss–Legendre nodes along the tail: body-frame points, unit tangents, arc-length weights."""

    points_m: NDArray[np.float64]
    tangents: NDArray[np.float64]
    weights_m: NDArray[np.float64]


def tail_quadrature(helix: Helix, nodes_per_turn: int = 16) -> TailQuadrature:
    """Composite Gauss–Legendre rule, one panel per turn (the last one partial)."""
    if nodes_per_turn < 2:
        raise ValueError(f"nodes_per_turn must be at least 2, got {nodes_per_turn}")
    x, w = np.polynomial.legendre.leggauss(nodes_per_turn)
    span = helix.phase_span_rad
    edges = np.append(np.arange(0.0, span, 2.0 * math.pi), span)
    lo, hi = edges[:-1, None], edges[1:, None]
    phase = (0.5 * (hi - lo) * x + 0.5 * (hi + lo)).ravel()
    weights = (0.5 * (hi - lo) * w).ravel() * helix.arc_per_phase_m
    return TailQuadrature(helix.centreline_m(phase), helix.tangent(phase), weights)


def tail_resistance(
    quadrature: TailQuadrature, coefficients: DragCoefficients, about_m: NDArray[np.float64]
) -> Matrix:
    """6×6 resistance of the tail about `about_m` (body frame)."""
    t = quadrature.tangents
    tt = np.einsum("ni,nj->nij", t, t)
    K = coefficients.tangential * tt + coefficients.normal * (np.eye(3) - tt)
    X = cross_matrix(quadrature.points_m - about_m)
    w = quadrature.weights_m[:, None, None]
    A = np.sum(w * K, axis=0)
    B = -np.sum(w * K @ X, axis=0)
    D = -np.sum(w * X @ K @ X, axis=0)
    return np.block([[A, B], [B.T, D]])


@dataclass(frozen=True)
class EllipsoidDrag:
    """Principal translational (N·s/m) and rotational (N·m·s) resistances of an ellipsoid."""

    translational: NDArray[np.float64]
    rotational: NDArray[np.float64]


CYCLIC = ((0, 1, 2), (1, 2, 0), (2, 0, 1))  # each axis i with the other two, j and k


def ellipsoid_drag(semi_axes_m: tuple[float, float, float], viscosity_pa_s: float) -> EllipsoidDrag:
    """Exact Stokes drag of an ellipsoid along and about its principal axes (Jeffery 1922).

    With Δ(λ) = √Π(a_i² + λ), χ0 = ∫dλ/Δ and α_i = ∫dλ/((a_i² + λ)Δ) over [0, ∞):
    F_i = 16πμ U_i / (χ0 + a_i² α_i) and T_1 = 16πμ (a_2² + a_3²) Ω_1 / (3 (a_2² α_2 + a_3² α_3)).
    The integrals are Carlson's symmetric elliptic ones (DLMF 19.16.1, 19.16.5), in closed form:
    χ0 = 2 R_F(a_1², a_2², a_3²) and α_i = (2/3) R_D(a_j², a_k², a_i²).
    """
    a2 = np.array(semi_axes_m, dtype=float) ** 2
    chi0 = 2.0 * float(special.elliprf(*a2))
    alpha = np.array(
        [2.0 / 3.0 * float(special.elliprd(a2[j], a2[k], a2[i])) for i, j, k in CYCLIC]
    )
    mu = viscosity_pa_s
    translational = 16.0 * math.pi * mu / (chi0 + a2 * alpha)
    rotational = np.array(
        [
            16.0 * math.pi * mu * (a2[j] + a2[k]) / (3.0 * (a2[j] * alpha[j] + a2[k] * alpha[k]))
            for _, j, k in CYCLIC
        ]
    )
    return EllipsoidDrag(translational, rotational)


def shift_resistance(resistance_about_c: Matrix, c_minus_o_m: NDArray[np.float64]) -> Matrix:
    """Re-express a resistance about point c as one about point o.

    The motion at c is U_c = U_o + Ω × (c − o), and the torque about o adds (c − o) × F.
    """
    P = np.eye(6)
    P[:3, 3:] = -cross_matrix(c_minus_o_m)
    return P.T @ resistance_about_c @ P


def head_drag(head: Head, viscosity_pa_s: float) -> EllipsoidDrag:
    """The head as the spheroid of its length (along e1) and diameter."""
    return ellipsoid_drag(
        (0.5 * head.length_m, 0.5 * head.diameter_m, 0.5 * head.diameter_m), viscosity_pa_s
    )


def swimmer_resistance(
    swimmer: Swimmer,
    viscosity_pa_s: float,
    model: DragModel = "gray-hancock",
    nodes_per_turn: int = 16,
) -> Matrix:
    """Total 6×6 body-frame resistance about the swimmer's centre of mass."""
    com = swimmer.centre_of_mass_m
    quadrature = tail_quadrature(swimmer.helix, nodes_per_turn)
    coefficients = drag_coefficients(swimmer.helix, viscosity_pa_s, model)
    total = tail_resistance(quadrature, coefficients, com)
    if swimmer.head is not None:
        drag = head_drag(swimmer.head, viscosity_pa_s)
        about_centre = np.diag(np.concatenate([drag.translational, drag.rotational]))
        total = total + shift_resistance(about_centre, swimmer.head_centre_m - com)
    return total
