"""A run as a report reads it: the telemetry as columns, its events and its header.

Three sources: a run's directory (recorded by the server or by `helixlab campaign run
--record`), a run's telemetry.csv alone, or a CSV from `helixlab track` (positions only: no
modes, field, target or truth). Cells left empty (not found, no target) are NaN.
"""

from __future__ import annotations

import csv
import json
import math
from array import array
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from app.config import RigConfig
from app.records.strict_json import load_object

FloatArray = NDArray[np.float64]
AXES = ("x", "y", "z")


@dataclass
class RunTable:
    source: Path
    kind: str  # "run" (a recorded run's table) or "track" (a tracked video's)
    frame: NDArray[np.int64]
    time_s: FloatArray
    found: NDArray[np.bool_]
    position_mm: FloatArray  # (n, 3), NaN where not found
    mode: NDArray[np.str_] | None = None
    target_mm: FloatArray | None = None
    error_mm: FloatArray | None = None
    field_mt: FloatArray | None = None
    frequency_hz: FloatArray | None = None
    truth_com_mm: FloatArray | None = None  # simulated runs: the twin's centre of mass
    # simulated runs: where the camera sees the silhouette (its centroids' x averaged over the
    # two views, y and z from each), the estimate perfect vision would make
    truth_seen_mm: FloatArray | None = None
    x_disagreement_mm: FloatArray | None = None
    header: dict[str, Any] = field(default_factory=dict)  # run.json
    events: list[dict[str, Any]] = field(default_factory=list)  # events.jsonl

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def frame_period_s(self) -> float:
        fps = self.header.get("fps")
        if fps is not None and fps != 0:
            if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps <= 1e4:
                said = str(fps)[:40]
                raise ValueError(f"the run's header (run.json) has fps {said}, not a frame rate")
            return 1.0 / float(fps)
        steps = np.diff(self.time_s)
        return float(np.median(steps)) if len(steps) else 1.0

    def config(self) -> RigConfig | None:
        """The rig's configuration when the run was recorded (None: not recorded, or from a
        version whose settings no longer validate)."""
        try:
            return RigConfig.model_validate(self.header["config"])
        except (KeyError, ValidationError):
            return None


MAX_FRAMES = 1_100_000  # 10 h at 30 fps, 2.1 h at 143 fps: a report's process stays < 0.7 GB
FRAMES_COUNTED_BYTES = 1 << 20


def load_run(source: Path) -> RunTable:
    """A run's directory or a table (ValueError, in words, for anything else, a damaged file
    or a table over `MAX_FRAMES` rows). The table is read a row at a time into the columns
    a report uses: a few hundred bytes a frame (337 measured), whatever the run's length."""
    directory = source if source.is_dir() else None
    path = source / "telemetry.csv" if directory is not None else source
    if not path.is_file():
        raise ValueError(f"{source}: no run there (neither a run's directory nor a table)")
    header = (load_object(directory / "run.json") or {}) if directory is not None else {}
    events = _events(directory / "events.jsonl") if directory is not None else []
    lines = _count_lines(path)
    if lines > MAX_FRAMES + 1:
        raise ValueError(
            f"{path} has {lines - 1} rows; a report reads at most {MAX_FRAMES} frames "
            f"({MAX_FRAMES / 30 / 3600:.0f} h at 30 fps, "
            f"{MAX_FRAMES / 143 / 3600:.1f} h at 143 fps)"
        )
    with path.open(newline="") as table:
        numbers, texts = _read_columns(path, csv.reader(line for line in table if line[:1] != "#"))
    names = set(numbers) | set(texts)
    if not {"time_s", "x_mm", "y_mm", "z_mm", "found"} <= names:
        raise ValueError(f"{path} is not a telemetry table or a track (no time_s, x_mm, found)")
    if not numbers["time_s"]:
        raise ValueError(f"{path} has no rows")

    def floats(name: str) -> FloatArray:
        return np.frombuffer(numbers[name], dtype=np.float64)  # read-only: no copy

    frames = floats("frame") if "frame" in names else np.arange(len(numbers["time_s"]), dtype=float)
    if np.isnan(frames).any():
        raise ValueError(f"{path}: a row has no frame number")

    def triple(prefix: str, suffix: str = "_mm") -> FloatArray | None:
        wanted = [f"{prefix}{a}{suffix}" for a in AXES]
        if not set(wanted) <= names:
            return None
        values = np.column_stack([floats(n) for n in wanted])
        return None if np.isnan(values).all() else values

    run = "mode" in names
    return RunTable(
        source=source,
        kind="run" if run else "track",
        frame=frames.astype(np.int64),
        time_s=floats("time_s"),
        found=np.array(texts["found"]) == "1",
        position_mm=np.column_stack([floats(f"{a}_mm") for a in AXES]),
        mode=np.array(texts["mode"]) if run else None,
        target_mm=triple("target_"),
        error_mm=triple("error_"),
        field_mt=floats("field_mt") if "field_mt" in names else None,
        frequency_hz=floats("frequency_hz") if "frequency_hz" in names else None,
        truth_com_mm=triple("truth_com_") if "truth_com_x_mm" in names else triple("truth_"),
        truth_seen_mm=_seen(names, floats),
        x_disagreement_mm=floats("x_disagreement_mm") if "x_disagreement_mm" in names else None,
        header=header,
        events=events,
    )


USED = {
    "frame", "time_s", "found", "mode", "field_mt", "frequency_hz", "x_disagreement_mm",
    *(f"{a}_mm" for a in AXES),
    *(f"{prefix}{a}_mm" for prefix in ("target_", "error_", "truth_com_", "truth_") for a in AXES),
}  # fmt: skip


TEXT_COLUMNS = ("mode", "found")


def _read_columns(
    path: Path, rows: Iterator[list[str]]
) -> tuple[dict[str, array[float]], dict[str, list[str]]]:
    """The used columns, numbers as 8-byte floats (NaN where empty) and text shared between
    rows; a row of the wrong length (the last one, cut short by a crash) is left out, and a
    cell that should be a number and is not is a damaged table."""
    head = next(rows, None)
    if head is None:
        raise ValueError(f"{path} has no rows")
    used = USED | set(SILHOUETTE_COLUMNS)
    wanted = [(k, name) for k, name in enumerate(head) if name in used]
    numbers = {name: array("d") for _, name in wanted if name not in TEXT_COLUMNS}
    texts: dict[str, list[str]] = {name: [] for _, name in wanted if name in TEXT_COLUMNS}
    shared: dict[str, str] = {}
    width = len(head)
    for number, row in enumerate(rows, start=1):
        if len(row) != width:
            continue
        for k, name in wanted:
            cell = row[k]
            if name in texts:
                texts[name].append(shared.setdefault(cell, cell))
                continue
            try:
                numbers[name].append(float(cell) if cell else math.nan)
            except ValueError:
                said = f"{cell[:20]!r}, not a number"
                raise ValueError(f"{path}: row {number}: {name} is {said}") from None
    return numbers, texts


def _count_lines(path: Path) -> int:
    with path.open("rb") as table:
        return sum(
            chunk.count(b"\n") for chunk in iter(lambda: table.read(FRAMES_COUNTED_BYTES), b"")
        )


SILHOUETTE_COLUMNS = (
    "truth_silhouette_xy_x_mm", "truth_silhouette_xz_x_mm",
    "truth_silhouette_xy_y_mm", "truth_silhouette_xz_z_mm",
)  # fmt: skip


def _seen(names: set[str], floats: Callable[[str], FloatArray]) -> FloatArray | None:
    """The silhouettes' truth as a position (tables from before it was recorded: None)."""
    if not set(SILHOUETTE_COLUMNS) <= names:
        return None
    x_xy, x_xz, y, z = (floats(name) for name in SILHOUETTE_COLUMNS)
    seen = np.column_stack([0.5 * (x_xy + x_xz), y, z])
    return None if np.isnan(seen).all() else seen


def _events(path: Path) -> list[dict[str, Any]]:
    """Each line a JSON event; a line cut short by a crash is skipped, and so is one that is
    not an event (an object with its kind and frame)."""
    events = []
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return []
    for line in lines:
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(event, dict) and isinstance(event.get("kind"), str) and _has_frame(event):
            events.append(event)
    return events


def _has_frame(event: dict[str, Any]) -> bool:
    frame = event.get("frame")
    return isinstance(frame, int) and not isinstance(frame, bool)
