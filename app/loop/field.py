"""Field synthesis: from what the loop wants of the field to the three coil set-points.

The drive field rotates about x, B_drive = B0 [0, sin ωt, cos ωt] (thesis eq. 5.6); steering
adds a field along x in quadrature, B_control = B0 (a_c cos ωt + b_c sin ωt) x̂ (eqs. 3.9–3.13),
which tilts the rotation axis to ê_B ∝ [1, −b_c, −a_c]. A command names that axis by its
lateral tilt (ê_B ∝ [1, tilt_y, tilt_z]), so a_c = −tilt_z and b_c = −tilt_y.

The sign of ω is the sense of rotation; with the swimmer's head up (+x), pusher (head first,
rising) is ω < 0 for a right-handed tail and ω > 0 for a left-handed one (measured on the twin).

Per axis, as the lab's GUI had: the y and z drive profiles (sine or cosine; swapping them
reverses the sense), a gain (to balance unequal coils) and a DC offset. Each axis's field is
amplitude · sin(ωt + phase) at the coils' centre, turned into DAQ volts by the pair's tesla per
ampere and the amplifier's ampere per volt. The amplifiers' lag (0.5 ms: 0.03 rad at 10 Hz) is
common to all axes and left uncorrected. Phase continuity across updates is the coil output's
(`drivers.base.PhaseContinuousSines`): axes at one frequency share one carrier.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from drivers.base import AxisSine, CoilWaveform

Direction = Literal["pusher", "puller"]
Handedness = Literal["right", "left"]
Profile = Literal["sine", "cosine"]
PROFILE_PHASE_RAD: dict[Profile, float] = {"sine": 0.0, "cosine": 0.5 * math.pi}


def propels_up(direction: Direction, head_down: bool) -> bool:
    """Whether the drive moves the swimmer up the channel (+x): head first with the head up
    (pusher), tail first with the head down (puller). A helix's screw sense moves it the same
    way in the lab whichever end is up, so this is what signs the rotation."""
    return (direction == "pusher") != head_down


def rotation_frequency_hz(
    rate_hz: float, direction: Direction, handedness: Handedness, head_down: bool = False
) -> float:
    """The signed field frequency that makes the swimmer push (or pull) at `rate_hz`, its
    head up or down: a right-handed tail rises for ω < 0."""
    chirality = 1.0 if handedness == "right" else -1.0
    sense = -chirality if propels_up(direction, head_down) else chirality
    return sense * abs(rate_hz)


@dataclass(frozen=True)
class FieldCommand:
    """The field the loop asks for: B0 at the coils' centre, the signed rotation frequency,
    and the rotation axis's tilt (ê_B ∝ [1, tilt_y, tilt_z])."""

    field_t: float = 0.0
    frequency_hz: float = 0.0
    tilt_y: float = 0.0
    tilt_z: float = 0.0

    @property
    def control_coefficients(self) -> tuple[float, float]:
        """(a_c, b_c) of B_control = B0 (a_c cos ωt + b_c sin ωt) x̂."""
        return -self.tilt_z, -self.tilt_y

    @property
    def axis(self) -> tuple[float, float, float]:
        norm = math.sqrt(1.0 + self.tilt_y**2 + self.tilt_z**2)
        return (1.0 / norm, self.tilt_y / norm, self.tilt_z / norm)


@dataclass(frozen=True)
class AxisTrim:
    gain: float = 1.0
    offset_t: float = 0.0


@dataclass(frozen=True)
class FieldSynthesis:
    """Turns field commands into coil set-points for one rig's coils and amplifiers."""

    volts_per_tesla: tuple[float, float, float]  # 1 / (pair's T/A × amplifier's A/V)
    trims: tuple[AxisTrim, AxisTrim, AxisTrim] = (AxisTrim(), AxisTrim(), AxisTrim())
    drive_profiles: tuple[Profile, Profile] = ("sine", "cosine")  # y, z

    def waveform(self, command: FieldCommand) -> CoilWaveform:
        a_c, b_c = command.control_coefficients
        # a cos ωt + b sin ωt = √(a² + b²) sin(ωt + atan2(a, b))
        fields = (
            (command.field_t * math.hypot(a_c, b_c), math.atan2(a_c, b_c)),
            (command.field_t, PROFILE_PHASE_RAD[self.drive_profiles[0]]),
            (command.field_t, PROFILE_PHASE_RAD[self.drive_profiles[1]]),
        )
        axes = []
        for (amplitude_t, phase_rad), trim, volts_per_tesla in zip(
            fields, self.trims, self.volts_per_tesla, strict=True
        ):
            axes.append(
                AxisSine(
                    amplitude_v=amplitude_t * trim.gain * volts_per_tesla,
                    frequency_hz=command.frequency_hz,
                    phase_rad=phase_rad,
                    offset_v=trim.offset_t * trim.gain * volts_per_tesla,
                )
            )
        return CoilWaveform(*axes)
