"""The run catalog: one SQLite file (WAL) indexing runs and campaigns under the data root.

Each run's own files are the record; the catalog is the index and the campaign queue. Opening
it after a crash marks whatever was running as interrupted — its files stay as written.
"""

from __future__ import annotations

import json
import secrets
import sqlite3
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from app.campaigns.stored import from_lines

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    directory TEXT NOT NULL,
    started_at TEXT NOT NULL,
    ended_at TEXT,
    status TEXT NOT NULL,          -- running, completed, fault, interrupted
    reason TEXT,
    frames INTEGER NOT NULL DEFAULT 0,
    campaign_id TEXT
);
CREATE TABLE IF NOT EXISTS campaigns (
    id TEXT PRIMARY KEY,
    submitted_at TEXT NOT NULL,
    name TEXT NOT NULL,
    spec TEXT NOT NULL,            -- the campaign as submitted (JSON)
    status TEXT NOT NULL,  -- queued, running, paused, completed, failed, aborted, interrupted
    step INTEGER NOT NULL DEFAULT 0,
    steps INTEGER NOT NULL,
    results TEXT NOT NULL DEFAULT '[]'
);
CREATE INDEX IF NOT EXISTS runs_of_campaign ON runs (campaign_id);
"""


INTERRUPTED = "the server stopped during the run"
SUMMARY = """SELECT id, name, status, submitted_at, step, steps,
    (SELECT count(*) FROM runs WHERE runs.campaign_id = campaigns.id) AS run_count,
    (SELECT json_group_object(outcome, n) FROM (
        SELECT json_extract(value, '$.outcome') AS outcome, count(*) AS n
        FROM json_each(campaigns.results) GROUP BY outcome)) AS outcomes
FROM campaigns"""


def new_campaign_id() -> str:
    return "c-" + secrets.token_hex(4)


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


class Catalog:
    def __init__(self, path: Path, *, read_only: bool = False, live: bool = False) -> None:
        """`read_only` (a full disk): the catalog as it is on disk, any write refused; none yet
        is an empty one. Immutable: no lock or WAL files are made, as none would fit. `live`
        (the API's process): read-only too, but reading what the rig's process writes."""
        self._lock = threading.Lock()
        if read_only:
            self._db = _read_only(path, live)
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        with self._transaction() as db:
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=NORMAL")
            db.executescript(SCHEMA)

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            yield self._db

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def recover(self) -> list[str]:
        """After a crash: runs and campaigns left running are marked interrupted."""
        with self._transaction() as db:
            ids = [r["id"] for r in db.execute("SELECT id FROM runs WHERE status = 'running'")]
            db.execute(
                "UPDATE runs SET status = 'interrupted', ended_at = ?, reason = ? "
                "WHERE status = 'running'",
                (now_iso(), INTERRUPTED),
            )
            db.execute("UPDATE campaigns SET status = 'interrupted' WHERE status = 'running'")
        return ids

    # --- runs -----------------------------------------------------------------------------

    def add_run(self, run_id: str, directory: Path, campaign_id: str | None) -> None:
        with self._transaction() as db:
            db.execute(
                "INSERT INTO runs (id, directory, started_at, status, campaign_id) "
                "VALUES (?, ?, ?, 'running', ?)",
                (run_id, str(directory), now_iso(), campaign_id),
            )

    def finish_run(
        self, run_id: str, status: str, reason: str, frames: int, ended_at: str | None = None
    ) -> None:
        """The run's outcome; it ended now, or at `ended_at` (ISO 8601) when recovered."""
        with self._transaction() as db:
            db.execute(
                "UPDATE runs SET status = ?, reason = ?, frames = ?, ended_at = ? WHERE id = ?",
                (status, reason, frames, ended_at or now_iso(), run_id),
            )

    def runs(self) -> list[dict[str, Any]]:
        with self._transaction() as db:
            return [dict(r) for r in db.execute("SELECT * FROM runs ORDER BY started_at DESC")]

    def run(self, run_id: str) -> dict[str, Any] | None:
        with self._transaction() as db:
            row = db.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        return None if row is None else dict(row)

    # --- campaigns ------------------------------------------------------------------------

    def add_campaign(self, campaign_id: str, name: str, spec_json: str, steps: int) -> None:
        """Queued, its spec stored as the JSON it came as (nothing decoded)."""
        with self._transaction() as db:
            db.execute(
                "INSERT INTO campaigns (id, submitted_at, name, spec, status, steps) "
                "VALUES (?, ?, ?, ?, 'queued', ?)",
                (campaign_id, now_iso(), name, spec_json, steps),
            )

    def campaign_states(self, statuses: Sequence[str]) -> list[tuple[str, str]]:
        """(id, status) of the campaigns of `statuses`, oldest first: the queue's bookkeeping
        reads no spec and no results."""
        where = ", ".join("?" * len(statuses))
        with self._transaction() as db:
            rows = db.execute(
                f"SELECT id, status FROM campaigns WHERE status IN ({where}) "  # ours: "?, ?"
                "ORDER BY submitted_at, rowid",
                list(statuses),
            ).fetchall()
        return [(r["id"], r["status"]) for r in rows]

    def campaign_status(self, campaign_id: str) -> str | None:
        with self._transaction() as db:
            row = db.execute("SELECT status FROM campaigns WHERE id = ?", (campaign_id,)).fetchone()
        return None if row is None else str(row["status"])

    def campaign_to_run(self, campaign_id: str) -> tuple[str, int] | None:
        """Its stored spec (JSON) and planned steps."""
        with self._transaction() as db:
            row = db.execute(
                "SELECT spec, steps FROM campaigns WHERE id = ?", (campaign_id,)
            ).fetchone()
        return None if row is None else (str(row["spec"]), int(row["steps"]))

    def update_campaign(self, campaign_id: str, **fields: Any) -> None:
        if "results" in fields:  # result by result: no one call holds the rig's GIL long
            fields["results"] = "[" + ",".join(map(json.dumps, fields["results"])) + "]"
        assignments = ", ".join(f"{name} = ?" for name in fields)
        with self._transaction() as db:
            db.execute(
                f"UPDATE campaigns SET {assignments} WHERE id = ?",  # names are ours, not input
                (*fields.values(), campaign_id),
            )

    def campaigns(self, status: str | None = None) -> list[dict[str, Any]]:
        query, args = "SELECT * FROM campaigns", []
        if status is not None:
            query, args = query + " WHERE status = ?", [status]
        with self._transaction() as db:
            rows = db.execute(query + " ORDER BY submitted_at", args).fetchall()
        return [_campaign(r) for r in rows]

    def campaign_page(
        self, offset: int, limit: int, statuses: Sequence[str] | None = None
    ) -> tuple[int, list[dict[str, Any]]]:
        """How many campaigns there are (of `statuses`), and `limit` of them from `offset`,
        newest first, each summed up: no spec and no results, but its outcomes counted and
        its runs counted, by SQLite (which lets go of the GIL while it works)."""
        where, args = "", list(statuses or [])
        if statuses:
            where = f" WHERE status IN ({', '.join('?' * len(statuses))})"
        with self._transaction() as db:
            total = db.execute("SELECT count(*) FROM campaigns" + where, args).fetchone()[0]
            rows = db.execute(SUMMARY + where + " ORDER BY submitted_at DESC, rowid DESC"
                              " LIMIT ? OFFSET ?", [*args, limit, offset]).fetchall()  # fmt: skip
        summaries = [dict(r) for r in rows]
        for summary in summaries:
            summary["outcomes"] = json.loads(summary["outcomes"] or "{}")
        return total, summaries

    def campaign(self, campaign_id: str) -> dict[str, Any] | None:
        with self._transaction() as db:
            row = db.execute("SELECT * FROM campaigns WHERE id = ?", (campaign_id,)).fetchone()
        return None if row is None else _campaign(row)

    def campaign_runs(self, campaign_id: str) -> list[str]:
        with self._transaction() as db:
            rows = db.execute(
                "SELECT id FROM runs WHERE campaign_id = ? ORDER BY started_at", (campaign_id,)
            )
            return [r["id"] for r in rows]


def _read_only(path: Path, live: bool) -> sqlite3.Connection:
    if path.exists():
        uri = f"{path.resolve().as_uri()}?mode=ro" + ("" if live else "&immutable=1")
        db = sqlite3.connect(uri, uri=True, check_same_thread=False, isolation_level=None)
    else:
        db = sqlite3.connect(":memory:", check_same_thread=False, isolation_level=None)
        db.executescript(SCHEMA)
        db.execute("PRAGMA query_only = ON")
    db.row_factory = sqlite3.Row
    return db


def _campaign(row: sqlite3.Row) -> dict[str, Any]:
    result = dict(row)
    result["spec"] = from_lines(result["spec"])
    result["results"] = json.loads(result["results"])
    return result
