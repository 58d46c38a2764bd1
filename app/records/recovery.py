"""After a crash: what a run cut short holds, and the catalog and run.json made to say so.

Used at start-up by the service, and by the supervisor the moment the server dies, which
first appends what it did to the run's event log. Light on purpose (no video, no numpy): the
supervisor imports it.
"""

from __future__ import annotations

import csv
import json
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from app.records.catalog import INTERRUPTED, Catalog

TIME_COLUMN = "time_s"


def event_line(frame: int, time_s: float | None, kind: str, detail: dict[str, Any]) -> str:
    """One line of a run's event log (events.jsonl)."""
    return (
        json.dumps({"frame": frame, "time_s": time_s, "kind": kind, **detail}, default=str) + "\n"
    )


def recorded_extent(directory: Path) -> tuple[int, float | None, str | None]:
    """What a run that was cut short holds: its complete telemetry rows (one per frame), the
    rig time of the last (s), and when it was written (ISO 8601), from the table itself."""
    path = directory / "telemetry.csv"
    frames, last_time_s = 0, None
    try:
        with path.open(newline="") as table:
            rows = csv.reader(table)
            header = next(rows, [])
            column = header.index(TIME_COLUMN) if TIME_COLUMN in header else None
            for row in rows:
                if len(row) == len(header):
                    frames += 1
                    if column is not None:
                        last_time_s = float(row[column])
        ended = datetime.fromtimestamp(path.stat().st_mtime, UTC)
    except (OSError, ValueError):
        return frames, last_time_s, None
    return frames, last_time_s, ended.isoformat(timespec="milliseconds")


def mark_interrupted(directory: Path, frames: int, ended_at: str | None) -> None:
    """The run's header says it was interrupted, with the frames it holds and when it ended;
    everything else stays as written."""
    _amend_header(
        directory, outcome="interrupted", outcome_reason=INTERRUPTED, frames=frames,
        ended_at=ended_at,
    )  # fmt: skip


def _amend_header(directory: Path, **fields: Any) -> None:
    """run.json with `fields` set, replaced whole; a header killed before it was complete is
    left alone (the catalog still says what happened)."""
    path = directory / "run.json"
    try:
        header = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return
    header.update(fields)
    temporary = directory / "run.json.tmp"
    temporary.write_text(json.dumps(header, indent=2, default=str))
    os.replace(temporary, path)


def recover_runs(catalog: Catalog, kind: str = "", **detail: Any) -> list[str]:
    """Every run (and campaign) the catalog has as running is marked interrupted, with its
    real extent; with `kind`, an event saying what happened is appended to each run's log
    first. The ids of the runs."""
    run_ids = catalog.recover()
    for run_id in run_ids:
        run = catalog.run(run_id)
        if run is None:
            continue
        directory = Path(run["directory"])
        frames, last_time_s, ended_at = recorded_extent(directory)
        if kind:
            try:
                with (directory / "events.jsonl").open("a") as log:
                    log.write(event_line(frames - 1, last_time_s, kind, detail))
            except OSError:
                pass  # the run's directory is gone or full: the catalog still says it
        catalog.finish_run(run_id, "interrupted", INTERRUPTED, frames, ended_at)
        mark_interrupted(directory, frames, ended_at)
        remove_empty_segments(directory)
    return run_ids


def remove_empty_segments(directory: Path) -> list[str]:
    """A kill between a segment's creation and its first frame leaves an empty file that no
    reader can open: removed (the names, said in the run's header)."""
    removed = []
    for segment in sorted((directory / "video").glob("segment-*.avi")):
        try:
            if segment.stat().st_size == 0:
                segment.unlink()
                removed.append(segment.name)
        except OSError:
            continue
    if removed:
        _amend_header(directory, video_segments_removed_empty=removed)
    return removed
