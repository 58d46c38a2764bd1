"""A sweep's results on disk, in its output directory:

- `points/<point id>.json`: each finished point's rows (and its error, cost and parameters),
  written atomically as it arrives. The id is the hash of what decides the result
  (`app.sweep.design`), so a restarted sweep skips every point that has a file without an
  error, and re-runs those that failed.
- `reports/<point id>/`: a point's campaign report, when the sweep asks for them.
- `sweep.parquet` and `sweep.csv`: the table, one row per point and campaign step, in the
  design's order (not the order points finished in), rewritten as points arrive.
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from app.sweep.design import Point
from app.sweep.point import STEP_COLUMNS, PointResult, identity

TABLE_EVERY_S = 2.0  # the table is rewritten at most this often while points arrive


class SweepStore:
    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.points_directory = directory / "points"
        self.points_directory.mkdir(parents=True, exist_ok=True)
        self._written_at = -float("inf")

    @property
    def parquet_path(self) -> Path:
        return self.directory / "sweep.parquet"

    @property
    def csv_path(self) -> Path:
        return self.directory / "sweep.csv"

    def finished(self) -> dict[str, PointResult]:
        """Points already done without an error, by id."""
        done = {}
        for path in self.points_directory.glob("*.json"):
            try:
                record = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError):
                continue  # a file cut short (the sweep was killed mid-write): run it again
            if record.get("error") is None:
                done[path.stem] = PointResult(path.stem, record["rows"], None, record["wall_s"])
        return done

    def save(self, point: Point, result: PointResult) -> None:
        record = {
            "point_id": result.point_id,
            "parameters": point.parameters,
            "seed": point.seed,
            "error": result.error,
            "wall_s": result.wall_s,
            "rows": result.rows,
        }
        report = self.directory / "reports" / result.point_id
        for name, contents in result.report.items():  # before the record: it says "done"
            path = report / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(contents)
        _write_atomically(self.points_directory / f"{result.point_id}.json", json.dumps(record))

    def write_table(
        self, design: list[Point], results: dict[str, PointResult], *, force: bool = True
    ) -> None:
        """The table of the points in `results`, in the design's order (throttled unless forced)."""
        now = time.monotonic()
        if not force and now - self._written_at < TABLE_EVERY_S:
            return
        self._written_at = now
        # identity from the design as it is now: a point kept from an earlier run of an edited
        # sweep has its place (and parameters' names) in this one
        rows = [
            identity(point) | {name: row.get(name) for name in STEP_COLUMNS}
            for point in design
            if point.point_id in results
            for row in results[point.point_id].rows
        ]
        columns = _columns(rows)
        schema = _schema(rows, columns)
        text = [f.name for f in schema if f.type == pa.string()]
        typed = [row | {n: str(row[n]) for n in text if row.get(n) is not None} for row in rows]
        table = pa.Table.from_pylist(typed, schema=schema) if rows else pa.table({})
        temporary = self.parquet_path.with_suffix(".parquet.part")
        pq.write_table(table, temporary)
        os.replace(temporary, self.parquet_path)
        temporary = self.csv_path.with_suffix(".csv.part")
        with temporary.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, columns)
            writer.writeheader()
            writer.writerows(rows)
        os.replace(temporary, self.csv_path)


def read_table(path: Path) -> list[dict[str, Any]]:
    """The rows of a sweep's Parquet table."""
    rows: list[dict[str, Any]] = pq.read_table(path).to_pylist()
    return rows


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    columns: list[str] = []
    for row in rows:
        columns.extend(name for name in row if name not in columns)
    return columns


def _schema(rows: list[dict[str, Any]], columns: list[str]) -> pa.Schema:
    """Each column's type from its values (ints among floats are floats; all None: text)."""
    fields = []
    for name in columns:
        values = [row.get(name) for row in rows if row.get(name) is not None]
        if not values:
            kind = pa.string()
        elif all(isinstance(v, bool) for v in values):
            kind = pa.bool_()
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            kind = pa.int64()
        elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            kind = pa.float64()
        else:
            kind = pa.string()
        fields.append(pa.field(name, kind))
    return pa.schema(fields)


def _write_atomically(path: Path, text: str) -> None:
    temporary = path.with_suffix(path.suffix + ".part")
    temporary.write_text(text)
    os.replace(temporary, path)
