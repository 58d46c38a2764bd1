"""Recording: every run in its own directory under the data root, written as it happens.

A run starts when INITIALIZE reaches its target (as in the lab) or on request, and ends when
the engine goes IDLE (completed) or FAULT (fault). Its directory holds:

- `video/segment-NNNNN.avi`: lossless FFV1, a new segment every `segment_s` (2 s), so a kill
  loses at most the segment being written;
- `telemetry.csv`: one row per frame, flushed as it goes;
- `events.jsonl`: one JSON line per event, each with its frame number, fsynced;
- `run.json`: the configuration snapshot, versions, start, and (at the end) the outcome and
  the mirror's alignment over the run (`app.calibration.mirror`).

The engine thread only queues messages (`__call__`); a writer thread does the writing, so a
slow disk never slows the loop.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import logging
import os
import platform
import queue
import secrets
import sqlite3
import threading
from collections.abc import Callable
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from app.calibration.mirror import MirrorCheck
from app.config import RigConfig
from app.loop.modes import Mode
from app.loop.telemetry import Event, Message, Snapshot
from app.loop.vision import conventions
from app.rig import vision_settings
from app.server.catalog import Catalog, now_iso
from app.server.disk import DataDisk
from app.server.recovery import event_line, recorded_extent

log = logging.getLogger(__name__)
TELEMETRY_COLUMNS = [
    "frame",
    "time_s",
    "mode",
    "found",
    "x_mm",
    "y_mm",
    "z_mm",
    "target_x_mm",
    "target_y_mm",
    "target_z_mm",
    "error_x_mm",
    "error_y_mm",
    "error_z_mm",
    "field_mt",
    "frequency_hz",
    "tilt_y",
    "tilt_z",
    "coil_x_a",
    "coil_y_a",
    "coil_z_a",
    "transducer_on",
    "loop_latency_ms",
    "truth_x_mm",
    "truth_y_mm",
    "truth_z_mm",
    "x_disagreement_mm",  # x seen directly minus x seen in the mirror
]
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)
_START = object()  # a request to start recording at the next frame
_CLOSE = object()


def versions() -> dict[str, str]:
    names = ("helixlab", "numpy", "scipy", "numba", "opencv-python-headless", "pydantic")
    found = {"python": platform.python_version()}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def run_header(config: RigConfig) -> dict[str, Any]:
    """What every run's run.json says of the rig it ran on: its configuration and the
    conventions that turned pixels into millimetres."""
    return {
        "config": config.model_dump(mode="json"),
        "conventions": conventions(vision_settings(config)),
    }


def new_run_id() -> str:
    return datetime.now(UTC).strftime("%Y%m%d-%H%M%S-") + secrets.token_hex(2)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def telemetry_row(s: Snapshot) -> list[str]:
    e = s.estimate
    position = (e.position_mm if e is not None else None) or (None, None, None)
    target = s.target_mm or (None, None, None)
    error = s.error_mm or (None, None, None)
    truth = s.truth_position_mm or (None, None, None)
    f = s.field_command
    values = [
        s.frame,
        s.time_s,
        s.mode.value,
        int(e is not None and e.found),
        *position,
        *target,
        *error,
        f.field_t * 1e3,
        f.frequency_hz,
        f.tilt_y,
        f.tilt_z,
        *s.coil_current_amplitude_a,
        int(s.transducer is not None),
        s.loop_latency_s * 1e3,
        *truth,
        None if e is None else e.x_disagreement_mm,
    ]
    return [_cell(v) for v in values]


class Run:
    """One run's open files."""

    def __init__(
        self,
        root: Path,
        about: dict[str, Any],
        fps: float,
        segment_s: float,
        reason: str,
        campaign_id: str | None,
    ) -> None:
        self.id = new_run_id()
        self.directory = root / self.id
        (self.directory / "video").mkdir(parents=True)
        self.fps = fps
        self.frames_per_segment = max(1, round(segment_s * fps))
        self.frames = 0
        self.mirror = MirrorCheck()
        self._segment: cv2.VideoWriter | None = None
        self._segment_index = 0
        self._telemetry: IO[str] = (self.directory / "telemetry.csv").open("w", newline="")
        self._table = csv.writer(self._telemetry)
        self._table.writerow(TELEMETRY_COLUMNS)
        self._telemetry.flush()
        self._events: IO[str] = (self.directory / "events.jsonl").open("a")
        self.header = {
            "id": self.id,
            "started_at": now_iso(),
            "reason": reason,
            "campaign_id": campaign_id,
            "fps": fps,
            "versions": versions(),
            **about,
            "outcome": None,
        }
        self._write_header()

    def _write_header(self) -> None:
        temporary = self.directory / "run.json.tmp"
        temporary.write_text(json.dumps(self.header, indent=2, default=str))
        os.replace(temporary, self.directory / "run.json")

    def frame(self, snapshot: Snapshot) -> None:
        if snapshot.image is not None:
            self._video(snapshot.image)
        self._table.writerow(telemetry_row(snapshot))
        self._telemetry.flush()
        self.frames += 1
        if snapshot.estimate is not None:
            self.mirror.add(snapshot.estimate.x_disagreement_mm)

    def _video(self, image: np.ndarray) -> None:
        if self._segment is None or self.frames % self.frames_per_segment == 0:
            if self._segment is not None:
                self._segment.release()
            path = self.directory / "video" / f"segment-{self._segment_index:05d}.avi"
            height, width = image.shape[:2]
            fourcc = cv2.VideoWriter.fourcc(*"FFV1")
            self._segment = cv2.VideoWriter(str(path), fourcc, self.fps, (width, height), False)
            self._segment_index += 1
        self._segment.write(image)

    def event(self, event: Event) -> None:
        self._events.write(event_line(event.frame, event.time_s, event.kind, event.detail))
        self._events.flush()
        os.fsync(self._events.fileno())

    def close(self, outcome: str, reason: str) -> None:
        if self._segment is not None:
            self._segment.release()
        self._telemetry.close()
        self._events.close()
        # what the table holds whole: after a failed write, the truth, not the count of tries
        self.frames = recorded_extent(self.directory)[0]
        self.header.update(
            outcome=outcome,
            outcome_reason=reason,
            ended_at=now_iso(),
            frames=self.frames,
            mirror=self.mirror.report(),
        )
        self._write_header()


class Recorder:
    """Subscribes to the engine; opens and closes runs; records them in the catalog."""

    def __init__(
        self,
        data_root: Path,
        catalog: Catalog,
        about: dict[str, Any],
        fps: float,
        segment_s: float,
        disk: DataDisk,
        on_failure: Callable[[str], None],
    ) -> None:
        """`about` goes into every run's header (the configuration, the conventions);
        `on_failure(cause)` is called once, on this writer's thread, when recording stops for
        good (a full or failing disk)."""
        self.runs_root = data_root / "runs"
        self.disk = disk
        if disk.full is None:
            self.runs_root.mkdir(parents=True, exist_ok=True)
        self.catalog = catalog
        self.about = about
        self.fps = fps
        self.segment_s = segment_s
        self.campaign_id: str | None = None  # runs made while a campaign runs belong to it
        self.active: Run | None = None
        self._on_failure = on_failure
        self._last: Snapshot | None = None
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._start_requested = False
        self._thread = threading.Thread(target=self._write, name="recorder", daemon=True)
        self._thread.start()

    def __call__(self, message: Message) -> None:
        self._queue.put(message)

    def request_start(self) -> None:
        """Start recording at the next frame, whatever the mode (an operator's request)."""
        self._queue.put(_START)

    def close(self, timeout_s: float = 30.0) -> None:
        """Close the open run (as completed) and stop the writer, after what is queued."""
        self._queue.put(_CLOSE)
        self._thread.join(timeout=timeout_s)

    def _write(self) -> None:
        while True:
            item = self._queue.get()
            try:
                self._handle(item)
            except (OSError, sqlite3.Error) as error:  # the disk is full, or failing
                full = getattr(error, "errno", None) in FULL_ERRNOS or "full" in str(error)
                what = "data disk full" if full else "recording failed"
                self._recording_failed(f"{what}: writing the record failed: {error}")
            except Exception:
                log.exception("recording failed")
            if item is _CLOSE:
                return  # whatever the last write did: closing is bounded

    def _handle(self, item: Any) -> None:
        if item is _CLOSE:
            self._finish("completed", "the server stopped")
        elif item is _START:
            self._start_requested = True
        elif isinstance(item, Event):
            self._on_event(item)
        elif isinstance(item, Snapshot):
            self._on_snapshot(item)

    def _on_snapshot(self, snapshot: Snapshot) -> None:
        if self.active is None and self._start_requested:
            self._open("requested")
        if self.active is None:
            return
        self.active.frame(snapshot)
        self._last = snapshot
        if self.active.frames % max(1, round(self.fps)) == 0:  # once a second
            cause = self.disk.low()
            if cause is not None:
                self._recording_failed(f"data disk full: {cause}")

    def _recording_failed(self, cause: str) -> None:
        """FAULT asked for first (outputs off), then the reserve freed and the run ended with
        an event that says why; from now on nothing more is recorded."""
        first = self.disk.full is None
        self.disk.fill(cause)
        if first:
            log.error("recording stopped: %s", cause)
            self._on_failure(cause)
        run = self.active
        if run is None:
            return
        frame, time_s = (-1, 0.0) if self._last is None else (self._last.frame, self._last.time_s)
        detail = {"cause": cause, "then": "the run ends in FAULT; helixlab is read-only"}
        with contextlib.suppress(OSError):
            run.event(Event(frame, time_s, "disk_full", detail))
        try:
            self._finish("fault", cause)
        except (OSError, sqlite3.Error):
            log.exception("could not close the run on a full disk")
            self.active = None

    def _on_event(self, event: Event) -> None:
        if event.kind == "mode":
            mode = event.detail.get("mode")
            if self.active is None and event.detail.get("reason") == "target reached":
                self._open("initialize reached its target")
            elif mode in (Mode.IDLE.value, Mode.FAULT.value) and self.active is not None:
                self.active.event(event)
                status = "completed" if mode == Mode.IDLE.value else "fault"
                self._finish(status, str(event.detail.get("reason", "")))
                return
        if self.active is not None:
            self.active.event(event)

    def _open(self, reason: str) -> None:
        self._start_requested = False
        if self.disk.full is not None:
            log.warning("not recording (%s): %s", reason, self.disk.full)
            return
        run = Run(self.runs_root, self.about, self.fps, self.segment_s, reason, self.campaign_id)
        self.catalog.add_run(run.id, run.directory, self.campaign_id)
        self.active = run

    def _finish(self, status: str, reason: str) -> None:
        if self.active is None:
            return
        run, self.active = self.active, None
        run.close(status, reason)
        self.catalog.finish_run(run.id, status, reason, run.frames)
