"""A run as a report reads it: the telemetry as columns, its events and its header.

Three sources: a run's directory (recorded by the server or by `helixlab campaign run
--record`), a run's telemetry.csv alone, or a CSV from `helixlab track` (positions only: no
modes, field, target or truth). Cells left empty (not found, no target) are NaN.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from app.config import RigConfig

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
        if fps:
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


def load_run(source: Path) -> RunTable:
    """A run's directory or a table (ValueError, in words, for anything else)."""
    directory = source if source.is_dir() else None
    path = source / "telemetry.csv" if directory is not None else source
    if not path.is_file():
        raise ValueError(f"{source}: no run there (neither a run's directory nor a table)")
    header = _json(directory / "run.json") if directory is not None else {}
    events = _events(directory / "events.jsonl") if directory is not None else []
    with path.open(newline="") as table:
        rows = list(csv.DictReader(line for line in table if not line.startswith("#")))
    rows = [r for r in rows if None not in r.values()]  # a last row cut short by a crash
    if not rows:
        raise ValueError(f"{path} has no rows")
    columns = set(rows[0])
    if not {"time_s", "x_mm", "y_mm", "z_mm", "found"} <= columns:
        raise ValueError(f"{path} is not a telemetry table or a track (no time_s, x_mm, found)")

    def floats(name: str) -> FloatArray:
        return np.array([float(r[name]) if r[name] else np.nan for r in rows])

    def triple(prefix: str, suffix: str = "_mm") -> FloatArray | None:
        names = [f"{prefix}{a}{suffix}" for a in AXES]
        if not set(names) <= columns:
            return None
        values = np.column_stack([floats(n) for n in names])
        return None if np.isnan(values).all() else values

    run = "mode" in columns
    return RunTable(
        source=source,
        kind="run" if run else "track",
        frame=np.array([int(r["frame"]) for r in rows])
        if "frame" in columns
        else np.arange(len(rows)),
        time_s=floats("time_s"),
        found=np.array([r["found"] == "1" for r in rows]),
        position_mm=np.column_stack([floats(f"{a}_mm") for a in AXES]),
        mode=np.array([r["mode"] for r in rows]) if run else None,
        target_mm=triple("target_"),
        error_mm=triple("error_"),
        field_mt=floats("field_mt") if "field_mt" in columns else None,
        frequency_hz=floats("frequency_hz") if "frequency_hz" in columns else None,
        truth_com_mm=triple("truth_com_") if "truth_com_x_mm" in columns else triple("truth_"),
        truth_seen_mm=_seen(rows, columns, floats),
        x_disagreement_mm=floats("x_disagreement_mm") if "x_disagreement_mm" in columns else None,
        header=header,
        events=events,
    )


SILHOUETTE_COLUMNS = (
    "truth_silhouette_xy_x_mm", "truth_silhouette_xz_x_mm",
    "truth_silhouette_xy_y_mm", "truth_silhouette_xz_z_mm",
)  # fmt: skip


def _seen(
    rows: list[dict[str, str]], columns: set[str], floats: Callable[[str], FloatArray]
) -> FloatArray | None:
    """The silhouettes' truth as a position (tables from before it was recorded: None)."""
    if not set(SILHOUETTE_COLUMNS) <= columns:
        return None
    x_xy, x_xz, y, z = (floats(name) for name in SILHOUETTE_COLUMNS)
    seen = np.column_stack([0.5 * (x_xy + x_xz), y, z])
    return None if np.isnan(seen).all() else seen


def _json(path: Path) -> dict[str, Any]:
    try:
        value = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return value if isinstance(value, dict) else {}


def _events(path: Path) -> list[dict[str, Any]]:
    """Each line a JSON event; a line cut short by a crash is skipped."""
    events = []
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return []
    for line in lines:
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return events
