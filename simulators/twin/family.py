"""A family of helical swimmers across the range a lab prints, for the vision's tests and
benchmarks: the filament 2–10 camera pixels wide (0.0317 mm each), the helix's amplitude
0.2–0.8 mm, its pitch 0.5–1.5 mm, 2–6 turns, no head to a 2 mm one (as wide as long)."""

from __future__ import annotations

from dataclasses import dataclass

from simulators.twin.geometry import Head, Helix, Swimmer
from simulators.twin.materials import solid

MM_PER_PX = 0.0317  # the lab's camera scale, in which the filament's width is given


@dataclass(frozen=True)
class Member:
    filament_px: float  # the filament's diameter, in the camera's pixels
    amplitude_mm: float  # the helix's radius
    pitch_mm: float
    turns: float
    head_mm: float  # the head's diameter and length; 0: none

    @property
    def name(self) -> str:
        head = f"head{self.head_mm:g}" if self.head_mm else "headless"
        return (
            f"d{self.filament_px:g}px-a{self.amplitude_mm:g}-p{self.pitch_mm:g}-"
            f"n{self.turns:g}-{head}"
        )

    @property
    def swimmer(self) -> Swimmer:
        """Printed resin with an NdFeB head (the magnet's moment as the printed swimmer's)."""
        head = None if not self.head_mm else Head(self.head_mm * 1e-3, self.head_mm * 1e-3)
        helix = Helix(
            self.pitch_mm * 1e-3, self.amplitude_mm * 1e-3, self.filament_px * MM_PER_PX * 1e-3,
            self.turns,
        )  # fmt: skip
        return Swimmer(helix, head, solid("resin"), solid("ndfeb"), 6.0e-4)

    @property
    def length_mm(self) -> float:
        return self.pitch_mm * self.turns + self.head_mm


# the corners and the middle of the range: filament 2–10 px, amplitude 0.2–0.8 mm, pitch
# 0.5–1.5 mm, 2–6 turns, no head to a 2 mm one
FAMILY = (
    Member(2, 0.2, 0.5, 2, 0.0),  # the thinnest and smallest
    Member(2, 0.8, 1.5, 6, 0.0),
    Member(2, 0.5, 1.0, 4, 0.3),
    Member(3, 0.5, 1.0, 4, 0.3),  # the issue's: a thin filament and a small head
    Member(3, 0.8, 0.5, 6, 1.0),
    Member(6, 0.4, 1.0, 4, 0.8),  # about the lab's printed swimmer
    Member(6, 0.2, 1.5, 3, 2.0),
    Member(10, 0.8, 1.5, 6, 2.0),  # the largest
    Member(10, 0.2, 0.5, 2, 0.0),
    Member(4, 0.6, 1.2, 5, 0.5),
    Member(8, 0.3, 0.8, 3, 1.5),
    Member(2, 0.8, 1.0, 2, 2.0),
)
THINNEST, LARGEST = FAMILY[0], FAMILY[7]
