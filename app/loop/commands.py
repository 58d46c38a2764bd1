"""The commands the engine takes, each applied at the next frame boundary.

Transitions (`Initialize`, `Follow`, `Jog`, `Start`, `AcousticOn`, `AcousticOff`, `Stop`,
`Reset`) go through the mode table (`app.loop.modes`); `EmergencyStop` latches a FAULT from any
mode, as any fault does; `Configure` replaces settings after the limits have passed them; `Note`
puts an event from outside the loop into the record.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.config import AcousticConfig, ControlConfig, DriveConfig, VisionConfig
from app.loop.control import Reference
from app.loop.modes import Transition
from app.loop.path import Path


@dataclass(frozen=True)
class Initialize:
    target: Reference
    threshold_mm: float | None = None  # default: the control settings' threshold
    timeout_s: float = 60.0


@dataclass(frozen=True)
class Follow:
    """Steer along `path` (`app.loop.path`); START at its end, IDLE after `timeout_s`."""

    path: Path
    timeout_s: float = 600.0


@dataclass(frozen=True)
class Jog:
    """The field turning at `rate_hz` (presets' sense) about an axis leaning `tilt_y_deg`
    toward +y and `tilt_z_deg` toward +z, until the next jog; none within the dead-man's
    time returns to START (`app.loop.jog`)."""

    rate_hz: float
    tilt_y_deg: float = 0.0
    tilt_z_deg: float = 0.0
    press: int | None = None  # the press it belongs to (`app.protocol.JogArgs`); None: no check


@dataclass(frozen=True)
class Start:
    pass


@dataclass(frozen=True)
class AcousticOn:
    pass


@dataclass(frozen=True)
class AcousticOff:
    pass


@dataclass(frozen=True)
class Stop:
    reason: str = "stop"  # for the record: an operator's STOP, or why the server stopped


@dataclass(frozen=True)
class Reset:
    pass


@dataclass(frozen=True)
class EmergencyStop:
    """Outputs off now and FAULT latched, whatever the mode; only a reset leaves it."""

    by: str = "an operator"


@dataclass(frozen=True)
class ExternalFault:
    """A fault found outside the loop (the data disk full): FAULT with the outputs off and
    `cause` latched, as for an instrument's."""

    cause: str


@dataclass(frozen=True)
class Configure:
    """New settings; each is checked against the limits before it replaces the old."""

    drive: DriveConfig | None = None
    control: ControlConfig | None = None
    vision: VisionConfig | None = None
    acoustic: AcousticConfig | None = None


@dataclass(frozen=True)
class Note:
    """An event for the record from outside the loop (say, the operator lock taken by force)."""

    kind: str
    detail: tuple[tuple[str, Any], ...] = ()


Command = (
    Initialize
    | Follow
    | Jog
    | Start
    | AcousticOn
    | AcousticOff
    | Stop
    | Reset
    | EmergencyStop
    | ExternalFault
    | Configure
    | Note
)
TRANSITION_OF: dict[type, Transition] = {
    Initialize: Transition.INITIALIZE,
    Follow: Transition.FOLLOW,
    Jog: Transition.JOG,
    Start: Transition.START,
    AcousticOn: Transition.ACOUSTIC_ON,
    AcousticOff: Transition.ACOUSTIC_OFF,
    Stop: Transition.STOP,
    Reset: Transition.RESET,
}
