"""The run catalog: WAL, and what a restart after a crash makes of what was running."""

import sqlite3

from app.records.catalog import Catalog


def test_a_restart_marks_what_was_running_interrupted_and_keeps_the_queue(tmp_path):
    path = tmp_path / "catalog.sqlite"
    catalog = Catalog(path)
    catalog.add_run("r1", tmp_path / "r1", None)
    catalog.add_run("r2", tmp_path / "r2", "c1")
    catalog.finish_run("r1", "completed", "stopped", 120)
    for name in ("c1", "c2"):
        catalog.add_campaign(name, name, '{"name": "' + name + '"}', 3)
    catalog.update_campaign("c1", status="running", step=1)
    # killed here: nothing closed
    reopened = Catalog(path)
    assert reopened.recover() == ["r2"]
    assert reopened.run("r1")["status"] == "completed"
    assert reopened.run("r2")["status"] == "interrupted"
    assert [(c["id"], c["status"]) for c in reopened.campaigns()] == [
        ("c1", "interrupted"),
        ("c2", "queued"),
    ]
    assert reopened.campaign_runs("c1") == ["r2"]
    mode = sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"
    catalog.close()
    reopened.close()
