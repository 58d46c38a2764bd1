"""Geometry of a helical swimmer: a helical tail and an optional cylindrical head.

Body frame: the helix axis is the body x axis (e1), pointing from the tail to the head; the
origin is on the axis where the tail starts. The centreline is

    p(φ) = (λ φ / 2π, A cos φ, χ A sin φ),   φ ∈ [0, 2π N],

with χ = +1 for a right-handed and −1 for a left-handed helix. The parameter runs at constant
speed |p'(φ)| = Λ / 2π, Λ = √(λ² + (2πA)²) being the contour length of one turn, so equal
steps in φ are equal steps in arc length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from simulators.twin.materials import ElasticSolid

Handedness = Literal["right", "left"]
Vector = NDArray[np.float64]


@dataclass(frozen=True)
class Helix:
    pitch_m: float
    amplitude_m: float
    filament_diameter_m: float
    turns: float
    handedness: Handedness = "right"

    def __post_init__(self) -> None:
        for name in ("pitch_m", "amplitude_m", "filament_diameter_m", "turns"):
            if not getattr(self, name) > 0:
                raise ValueError(f"helix {name} must be positive, got {getattr(self, name)!r}")
        if self.handedness not in ("right", "left"):
            raise ValueError(f"handedness must be 'right' or 'left', got {self.handedness!r}")

    @property
    def chirality(self) -> float:
        return 1.0 if self.handedness == "right" else -1.0

    @property
    def diameter_m(self) -> float:
        return 2.0 * self.amplitude_m

    @property
    def filament_radius_m(self) -> float:
        return 0.5 * self.filament_diameter_m

    @property
    def contour_per_turn_m(self) -> float:
        """Λ = √(λ² + (πD)²), the arc length of one turn."""
        return math.hypot(self.pitch_m, math.pi * self.diameter_m)

    @property
    def arc_length_m(self) -> float:
        return self.turns * self.contour_per_turn_m

    @property
    def axial_length_m(self) -> float:
        return self.turns * self.pitch_m

    @property
    def phase_span_rad(self) -> float:
        return 2.0 * math.pi * self.turns

    @property
    def volume_m3(self) -> float:
        """Filament volume π (d/2)² × arc length (a tube along the centreline)."""
        return math.pi * self.filament_radius_m**2 * self.arc_length_m

    @property
    def arc_per_phase_m(self) -> float:
        return self.contour_per_turn_m / (2.0 * math.pi)

    def centreline_m(self, phase_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        phi = np.asarray(phase_rad, dtype=float)
        return np.stack(
            [
                self.pitch_m * phi / (2.0 * math.pi),
                self.amplitude_m * np.cos(phi),
                self.chirality * self.amplitude_m * np.sin(phi),
            ],
            axis=-1,
        )

    def tangent(self, phase_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """Unit tangent of the centreline."""
        phi = np.asarray(phase_rad, dtype=float)
        d = np.stack(
            [
                np.full_like(phi, self.pitch_m / (2.0 * math.pi)),
                -self.amplitude_m * np.sin(phi),
                self.chirality * self.amplitude_m * np.cos(phi),
            ],
            axis=-1,
        )
        return d / self.arc_per_phase_m

    @property
    def centroid_m(self) -> Vector:
        """Arc-length mean of the centreline: the centre of mass of a uniform filament."""
        span = self.phase_span_rad
        return np.array(
            [
                0.5 * self.axial_length_m,
                self.amplitude_m * math.sin(span) / span,
                self.chirality * self.amplitude_m * (1.0 - math.cos(span)) / span,
            ]
        )

    def radial_direction(self, phase_rad: float) -> Vector:
        """Unit vector from the axis to the centreline at one phase."""
        return np.array([0.0, math.cos(phase_rad), self.chirality * math.sin(phase_rad)])


@dataclass(frozen=True)
class Head:
    """A cylinder on the helix axis, just beyond the tail's end, carrying the magnet."""

    diameter_m: float
    length_m: float

    def __post_init__(self) -> None:
        if not (self.diameter_m > 0 and self.length_m > 0):
            raise ValueError(f"head diameter and length must be positive, got {self!r}")

    @property
    def volume_m3(self) -> float:
        return math.pi * (0.5 * self.diameter_m) ** 2 * self.length_m


@dataclass(frozen=True)
class Swimmer:
    """Tail, head, their materials and the magnet.

    The magnetic moment is perpendicular to the axis (a radially magnetised head); its
    direction in the cross-section is `moment_angle_rad`, measured about +e1 from the line
    joining the axis to the centreline at the helix's mid-length.
    """

    helix: Helix
    head: Head | None
    tail_material: ElasticSolid
    head_material: ElasticSolid
    moment_am2: float
    moment_angle_rad: float = 0.0

    def __post_init__(self) -> None:
        if not self.moment_am2 > 0:
            raise ValueError(f"magnetic moment must be positive, got {self.moment_am2!r}")

    @property
    def head_centre_m(self) -> Vector:
        if self.head is None:
            raise ValueError("this swimmer has no head")
        return np.array([self.helix.axial_length_m + 0.5 * self.head.length_m, 0.0, 0.0])

    @property
    def head_volume_m3(self) -> float:
        return 0.0 if self.head is None else self.head.volume_m3

    @property
    def volume_m3(self) -> float:
        return self.helix.volume_m3 + self.head_volume_m3

    @property
    def mass_kg(self) -> float:
        return (
            self.tail_material.density_kg_m3 * self.helix.volume_m3
            + self.head_material.density_kg_m3 * self.head_volume_m3
        )

    def _weighted_centre(self, tail_weight: float, head_weight: float) -> Vector:
        total = self.helix.centroid_m * tail_weight
        if self.head is not None:
            total = total + self.head_centre_m * head_weight
        return total / (tail_weight + head_weight)

    @cached_property
    def centre_of_mass_m(self) -> Vector:
        return self._weighted_centre(
            self.tail_material.density_kg_m3 * self.helix.volume_m3,
            self.head_material.density_kg_m3 * self.head_volume_m3,
        )

    @cached_property
    def centre_of_volume_m(self) -> Vector:
        """Where buoyancy acts."""
        return self._weighted_centre(self.helix.volume_m3, self.head_volume_m3)

    @cached_property
    def moment_body_am2(self) -> Vector:
        radial = self.helix.radial_direction(0.5 * self.helix.phase_span_rad)
        c, s = math.cos(self.moment_angle_rad), math.sin(self.moment_angle_rad)
        direction = np.array([0.0, radial[1] * c - radial[2] * s, radial[1] * s + radial[2] * c])
        return self.moment_am2 * direction
