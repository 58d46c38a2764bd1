"""JOG: the operator sets the rotation axis' tilt and the rotation rate directly, open loop, for
as long as commands keep coming (a dead-man: a key or a trigger held in the panel, the panel
resending while it is).

The dead-man counts wall-clock time, not the frames': what it watches is the operator's hand and
their connection, which live on the wall clock even when the rig runs in virtual time. A tilt
is refused beyond the control settings' maximum, a rate outside [f_down, f_up]; the field it
makes then goes through the coils' limits like every other.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from app.config import RigConfig
from app.loop.modes import Mode, Transition, TransitionRefusedError

RELEASE_S = 0.25  # no jog command for this long: back to hover


class DeadMan:
    def __init__(
        self, release_s: float = RELEASE_S, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.release_s = release_s
        self.clock = clock
        self._pressed_at = -math.inf

    def press(self) -> None:
        self._pressed_at = self.clock()

    def released(self) -> bool:
        return self.clock() - self._pressed_at > self.release_s


def jog_tilt(config: RigConfig, tilt_y_deg: float, tilt_z_deg: float) -> tuple[float, float]:
    """The field's tilt (ê_B ∝ [1, tilt_y, tilt_z]) for the axis leaning `tilt_y_deg` toward +y
    and `tilt_z_deg` toward +z; ValueError when it leans further than the control's maximum."""
    tilt_y, tilt_z = (math.tan(math.radians(a)) for a in (tilt_y_deg, tilt_z_deg))
    lean_deg = math.degrees(math.atan(math.hypot(tilt_y, tilt_z)))
    maximum_deg = config.control.max_tilt_deg
    if lean_deg > maximum_deg + 1e-9:
        raise ValueError(
            f"a jog tilt of {lean_deg:.3g}° is beyond the control's maximum, {maximum_deg:.3g}°"
        )
    return tilt_y, tilt_z


class StaleJogError(TransitionRefusedError):
    """A jog of a press that has ended, or of an older one: a late copy (a stalled network,
    a proxy's retry) must not start the swimmer again after the operator let go."""

    def __init__(self, mode: Mode, press: int) -> None:
        RuntimeError.__init__(
            self,
            f"jog press {press} has ended (released, the dead-man's return to START, or a "
            "newer press): press again",
        )
        self.mode, self.transition = mode, Transition.JOG


def check_press(mode: Mode, last_press: int, press: int | None) -> int:
    """The press now in force; StaleJogError for a jog that belongs to no live press."""
    if press is None:
        return last_press
    if press < last_press or (press == last_press and mode != Mode.JOG):
        raise StaleJogError(mode, press)
    return press


def check_jog_rate(config: RigConfig, rate_hz: float) -> None:
    """ValueError for a rate outside the presets' sinking-to-rising range."""
    drive = config.drive
    low, high = sorted((drive.f_down_hz, drive.f_up_hz))
    if not low <= rate_hz <= high:
        raise ValueError(
            f"a jog rate of {rate_hz:.4g} Hz is outside f_down–f_up, {low:.4g}–{high:.4g} Hz"
        )
