"""What the engine publishes: one immutable snapshot per frame, and events.

Both carry the frame number at which they took effect, so the record ties every event to the
video. Subscribers (the recorder, the API) receive them on the engine's thread and must only
hand them on: queue them, never block.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.loop.field import FieldCommand
from app.loop.modes import Mode
from app.loop.path import Progress
from app.loop.vision import Estimate
from drivers.base import CoilWaveform, GeneratorSettings

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class Event:
    frame: int
    time_s: float
    kind: str  # "mode", "setting", "fault", "command_refused", …
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Snapshot:
    frame: int
    time_s: float
    mode: Mode
    estimate: Estimate | None  # None when no frame came
    target_mm: Vector | None
    threshold_mm: float | None  # with the target: "reached" means every axis within it
    error_mm: Vector | None  # estimate − target
    field_command: FieldCommand
    coil_waveform: CoilWaveform
    coil_current_amplitude_a: Vector  # set-point amplitude × amplifier gain, per axis
    transducer: GeneratorSettings | None  # the waveform in force while ACOUSTIC, else None
    fault: str | None
    loop_latency_s: float  # frame in hand → coil command written
    coil_latency_s: float  # coil command written → at the outputs, at most (the coil output's)
    # newer frames waiting at the camera when this one was grabbed: > 0, not steered on
    frames_behind: int = 0
    path_progress: Progress | None = None  # FOLLOW's: the waypoint steered to, how far along
    # simulation's truths: the twin's centre of mass, and the swimmer's axis (tail → head)
    truth_com_mm: Vector | None = None
    truth_axis: Vector | None = None
    # what the camera can see: the silhouette's centroid in each view, (x, y) and (x, z) —
    # 1.4 mm from the centre of mass along the printed swimmer, which is heavy at its head
    truth_silhouette_xy_mm: tuple[float, float] | None = None
    truth_silhouette_xz_mm: tuple[float, float] | None = None
    image: NDArray[np.uint8] | None = field(default=None, repr=False, compare=False)  # the frame


Message = Snapshot | Event
