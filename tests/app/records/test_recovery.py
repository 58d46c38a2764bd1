"""After a kill -9: a run left running is marked interrupted with what it holds, and an empty
video segment (created, killed before its first frame) is removed and said in its header."""

import json

from app.records.catalog import Catalog
from app.records.recovery import recover_runs


def test_an_interrupted_run_loses_its_empty_segment_and_says_so(tmp_path):
    run = tmp_path / "runs" / "r1"
    (run / "video").mkdir(parents=True)
    (run / "video" / "segment-00000.avi").write_bytes(b"RIFF" + bytes(100))
    (run / "video" / "segment-00001.avi").write_bytes(b"")  # killed before its first frame
    (run / "telemetry.csv").write_text("frame,time_s\n0,0.0\n1,0.03\n2")  # a torn last row
    (run / "run.json").write_text(json.dumps({"outcome": None}))
    catalog = Catalog(tmp_path / "catalog.sqlite")
    catalog.add_run("r1", run, None)
    assert recover_runs(catalog) == ["r1"]
    assert sorted(p.name for p in (run / "video").iterdir()) == ["segment-00000.avi"]
    header = json.loads((run / "run.json").read_text())
    assert header["video_segments_removed_empty"] == ["segment-00001.avi"]
    assert (header["outcome"], header["frames"]) == ("interrupted", 2)
    assert catalog.run("r1")["status"] == "interrupted"
    catalog.close()
