"""The experiment's modes and the commands that move between them, as one table.

IDLE (outputs zero and off) → INITIALIZE (steer to a target) → START (hover) ⇄ ACOUSTIC
(hover with the transducer on). FOLLOW steers along a path of waypoints; JOG is the
operator's hand on the field (tilt and rate), for as long as commands keep coming. STOP
returns to IDLE from anywhere but FAULT, which only RESET leaves. The engine adds the
transitions it makes by itself: INITIALIZE → START when the target is reached, FOLLOW → START
at the path's end, either → IDLE on its timeout, JOG → START when its commands stop, and
anything → FAULT.
"""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    IDLE = "IDLE"
    INITIALIZE = "INITIALIZE"
    START = "START"
    ACOUSTIC = "ACOUSTIC"
    FOLLOW = "FOLLOW"
    JOG = "JOG"
    FAULT = "FAULT"


class Transition(StrEnum):
    INITIALIZE = "initialize"
    START = "start"
    ACOUSTIC_ON = "acoustic_on"
    ACOUSTIC_OFF = "acoustic_off"
    FOLLOW = "follow"
    JOG = "jog"
    STOP = "stop"
    RESET = "reset"


TRANSITIONS: dict[tuple[Mode, Transition], Mode] = {
    (Mode.IDLE, Transition.INITIALIZE): Mode.INITIALIZE,
    (Mode.INITIALIZE, Transition.INITIALIZE): Mode.INITIALIZE,  # a new target
    (Mode.START, Transition.INITIALIZE): Mode.INITIALIZE,
    (Mode.IDLE, Transition.START): Mode.START,
    (Mode.INITIALIZE, Transition.START): Mode.START,  # hover where it is
    (Mode.START, Transition.ACOUSTIC_ON): Mode.ACOUSTIC,
    (Mode.ACOUSTIC, Transition.ACOUSTIC_OFF): Mode.START,
    (Mode.IDLE, Transition.FOLLOW): Mode.FOLLOW,
    (Mode.INITIALIZE, Transition.FOLLOW): Mode.FOLLOW,
    (Mode.START, Transition.FOLLOW): Mode.FOLLOW,
    (Mode.FOLLOW, Transition.FOLLOW): Mode.FOLLOW,  # a new path
    (Mode.JOG, Transition.FOLLOW): Mode.FOLLOW,
    (Mode.FOLLOW, Transition.INITIALIZE): Mode.INITIALIZE,
    (Mode.JOG, Transition.INITIALIZE): Mode.INITIALIZE,
    (Mode.FOLLOW, Transition.START): Mode.START,  # hover where it is
    (Mode.IDLE, Transition.JOG): Mode.JOG,
    (Mode.INITIALIZE, Transition.JOG): Mode.JOG,
    (Mode.START, Transition.JOG): Mode.JOG,
    (Mode.FOLLOW, Transition.JOG): Mode.JOG,
    (Mode.JOG, Transition.JOG): Mode.JOG,  # the operator's next command
    (Mode.JOG, Transition.START): Mode.START,  # released: hover where it is
    (Mode.IDLE, Transition.STOP): Mode.IDLE,
    (Mode.INITIALIZE, Transition.STOP): Mode.IDLE,
    (Mode.START, Transition.STOP): Mode.IDLE,
    (Mode.ACOUSTIC, Transition.STOP): Mode.IDLE,
    (Mode.FOLLOW, Transition.STOP): Mode.IDLE,
    (Mode.JOG, Transition.STOP): Mode.IDLE,
    (Mode.FAULT, Transition.STOP): Mode.FAULT,  # stop is always accepted; the fault stays
    (Mode.FAULT, Transition.RESET): Mode.IDLE,
}


class TransitionRefusedError(RuntimeError):
    """The state machine does not allow this transition from the current mode."""

    def __init__(self, mode: Mode, transition: Transition) -> None:
        super().__init__(f"{transition.value} is not allowed in {mode.value}")
        self.mode = mode
        self.transition = transition


def allowed(mode: Mode) -> list[Transition]:
    """The transitions the table allows from `mode`, for a panel to offer (and no others)."""
    return [transition for (start, transition) in TRANSITIONS if start == mode]


def next_mode(mode: Mode, transition: Transition) -> Mode:
    try:
        return TRANSITIONS[(mode, transition)]
    except KeyError:
        raise TransitionRefusedError(mode, transition) from None
