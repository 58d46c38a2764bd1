"""The truths a simulated run carries: the twin's centre of mass, and the silhouette's centroid
in each view — what the camera can see — against shapely's exact silhouette of the same pose
(`tests/silhouette.py`, pixels by the documented formula, not the renderer's)."""

import numpy as np
import pytest

from app.config import RigConfig
from app.loop.commands import Start
from app.loop.engine import Engine
from app.records.catalog import Catalog
from app.records.disk import DataDisk
from app.records.recording import Recorder, VideoSettings
from app.report.table import load_run
from app.rig import assemble
from simulators.renderer import swimmer_outline
from tests.silhouette import MM_PER_PX, VIEWS, exact_centroid

X_ORIGIN_MM = RigConfig().camera.x_origin_mm


def exact_view_mm(outline, view: str) -> tuple[float, float]:
    column, row = exact_centroid(outline, view, X_ORIGIN_MM)
    top, height = VIEWS[view]
    lateral = (row - top - (height - 1) / 2) * MM_PER_PX
    return X_ORIGIN_MM + column * MM_PER_PX, lateral if view == "xy" else -lateral


def test_snapshots_and_recorded_runs_carry_the_silhouette_beside_the_centre_of_mass(tmp_path):
    every_frame = VideoSettings(30.0, keep_every_frame=True)
    recorder = Recorder(
        tmp_path, Catalog(tmp_path / "catalog.sqlite"), {}, every_frame, DataDisk(tmp_path, 0),
        on_failure=lambda cause: None,
    )  # fmt: skip
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        engine.subscribe(recorder)
        recorder.request_start()
        engine.submit(Start())
        for _ in range(45):
            last = engine.step()
            outline = swimmer_outline(rig.twin.config.swimmer, rig.twin.state)
            seen = {"xy": last.truth_silhouette_xy_mm, "xz": last.truth_silhouette_xz_mm}
            for view in VIEWS:
                # 4 × 4 samples a pixel: to a third of a pixel where the edges lie along the
                # pixel grid (the start, the axis along x), a few hundredths once it turns
                assert seen[view] == pytest.approx(exact_view_mm(outline, view), abs=0.01)
    recorder.close()
    # the printed swimmer's centre of mass is near its heavy head, 1.4 mm up the axis
    assert last.truth_com_mm[0] - last.truth_silhouette_xy_mm[0] == pytest.approx(1.4, abs=0.1)
    (run,) = (tmp_path / "runs").iterdir()
    table = load_run(run)
    found = table.found
    assert found.all()
    to_seen = np.linalg.norm(table.position_mm - table.truth_seen_mm, axis=1)
    to_com = np.linalg.norm(table.position_mm - table.truth_com_mm, axis=1)
    assert np.sqrt(np.mean(to_seen**2)) < 0.01  # mm: the vision finds what it can see
    assert to_com.min() > 1.3
