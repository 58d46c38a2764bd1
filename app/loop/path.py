"""FOLLOW's reference: a path through 3-D waypoints, taken one after another or at a set speed.

Each waypoint has the threshold that says it is reached (every axis within it, for the
engine's `reached_updates` consecutive updates, as INITIALIZE's target) and a dwell, the time
to hold it once reached. Without a speed, the reference is the next waypoint until it is
reached and dwelt at (INITIALIZE to each in turn). With a speed, the reference leaves each
waypoint along the straight segment to the next at that speed (the thesis' chapter 3: up the
channel's axis, the lateral error held at zero) and waits at the next until the swimmer has
reached it. The first waypoint is reached first, wherever the swimmer starts.

The channel (a cylinder) and the view (an interval of x) are convex: a path whose waypoints are
all inside stays inside along its straight segments, so checking the waypoints checks the path.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from app.config import RigConfig
from app.loop.workspace import check_target

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class Waypoint:
    position_mm: Vector
    threshold_mm: float
    dwell_s: float = 0.0


@dataclass(frozen=True)
class Path:
    waypoints: tuple[Waypoint, ...]
    speed_mm_s: float | None = None  # None: from one waypoint straight to the next

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Path:
        """From the protocol's `follow` arguments (`app.protocol.FollowArgs`, validated)."""
        waypoints = tuple(
            Waypoint(tuple(w["position_mm"]), w["threshold_mm"], w["dwell_s"])
            for w in data["waypoints"]
        )
        return cls(waypoints, data.get("speed_mm_s"))

    def as_json(self) -> dict[str, Any]:
        return {
            "waypoints": [
                {"position_mm": list(w.position_mm), "threshold_mm": w.threshold_mm,
                 "dwell_s": w.dwell_s}
                for w in self.waypoints
            ],
            "speed_mm_s": self.speed_mm_s,
            "length_mm": self.length_mm,
        }  # fmt: skip

    @property
    def length_mm(self) -> float:
        points = [w.position_mm for w in self.waypoints]
        return sum(math.dist(a, b) for a, b in itertools.pairwise(points))

    def check(self, config: RigConfig) -> None:
        """ValueError naming the first waypoint outside the channel or the view."""
        if not self.waypoints:
            raise ValueError("a path needs one waypoint at least")
        for k, waypoint in enumerate(self.waypoints):
            try:
                check_target(config, waypoint.position_mm)
            except ValueError as error:
                raise ValueError(f"waypoint {k + 1} of {len(self.waypoints)}: {error}") from None


@dataclass(frozen=True)
class Progress:
    waypoint: int  # the waypoint steered to or dwelt at, from 0
    waypoints: int
    along_mm: float  # the reference's distance along the path from the first waypoint
    length_mm: float
    dwelling: bool

    def as_json(self) -> dict[str, Any]:
        return {
            "waypoint": self.waypoint,
            "waypoints": self.waypoints,
            "along_mm": self.along_mm,
            "length_mm": self.length_mm,
            "dwelling": self.dwelling,
        }


class PathFollower:
    """Where the swimmer should be on `path` now (a `Reference`), advanced by the engine at
    every update with the error from that reference."""

    def __init__(self, path: Path, reached_updates: int, start_s: float) -> None:
        self.path = path
        self._reached_updates = reached_updates
        self._index = 0
        self._leg_start_s = start_s  # when the reference left the previous waypoint
        self._arrived = True  # the reference is at the waypoint (the first: at once)
        self._within = 0
        self._dwell_until_s: float | None = None
        self.finished = False
        points = [w.position_mm for w in path.waypoints]
        self._done_mm = [0.0]  # the path's length up to each waypoint
        for a, b in itertools.pairwise(points):
            self._done_mm.append(self._done_mm[-1] + math.dist(a, b))

    @property
    def waypoint(self) -> Waypoint:
        return self.path.waypoints[self._index]

    @property
    def threshold_mm(self) -> float:
        return self.waypoint.threshold_mm

    def _leg_mm(self, time_s: float) -> float:
        """How far along the current leg the reference is."""
        if self._arrived or self.path.speed_mm_s is None:
            return self._done_mm[self._index] - self._done_mm[self._index - 1]
        return self.path.speed_mm_s * max(0.0, time_s - self._leg_start_s)

    def at(self, time_s: float) -> Vector:
        end = self.waypoint.position_mm
        if self._index == 0 or self._arrived:
            return end
        start = self.path.waypoints[self._index - 1].position_mm
        length_mm = self._done_mm[self._index] - self._done_mm[self._index - 1]
        f = min(1.0, self._leg_mm(time_s) / length_mm) if length_mm > 0 else 1.0
        x, y, z = (a + f * (b - a) for a, b in zip(start, end, strict=True))
        return (x, y, z)

    def progress(self, time_s: float) -> Progress:
        along = self._done_mm[self._index]
        if self._index > 0 and not self._arrived:
            length_mm = self._done_mm[self._index] - self._done_mm[self._index - 1]
            along = self._done_mm[self._index - 1] + min(self._leg_mm(time_s), length_mm)
        return Progress(
            self._index,
            len(self.path.waypoints),
            along,
            self._done_mm[-1],
            self._dwell_until_s is not None,
        )

    def update(self, time_s: float, error_mm: Vector) -> int | None:
        """Advance with this update's error from `at(time_s)`; the waypoint's index when it has
        just been reached (its dwell begins), else None. `finished` after the last's dwell."""
        if self.finished:
            return None
        if not self._arrived:
            length_mm = self._done_mm[self._index] - self._done_mm[self._index - 1]
            if self._leg_mm(time_s) < length_mm:
                return None
            self._arrived = True
        reached = None
        if self._dwell_until_s is None:
            within = max(abs(e) for e in error_mm) <= self.threshold_mm
            self._within = self._within + 1 if within else 0
            if self._within < self._reached_updates:
                return None
            self._dwell_until_s = time_s + self.waypoint.dwell_s
            reached = self._index
        if time_s >= self._dwell_until_s:
            self._next(time_s)
        return reached

    def _next(self, time_s: float) -> None:
        self._dwell_until_s, self._within = None, 0
        if self._index == len(self.path.waypoints) - 1:
            self.finished = True
            return
        self._index += 1
        self._leg_start_s = time_s
        self._arrived = self.path.speed_mm_s is None
