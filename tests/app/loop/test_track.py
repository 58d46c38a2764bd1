"""`helixlab track` on a recorded (lossless) video of the simulated camera, against shapely's
exact silhouettes of the twin's swimmer in every frame; the conventions it used stated in the
CSV and the summary, and changed by its flags."""

import csv
import json

import cv2
import numpy as np
import pytest

from app.config import RigConfig
from app.rig import camera_layout
from simulators.camera import SimulatedCamera
from simulators.renderer import swimmer_outline
from simulators.twin.channel import Channel
from simulators.twin.coils import rotating_field_currents
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig
from tests.console import helixlab
from tests.silhouette import exact_position_mm

FRAMES, BLANK = 12, 3


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A swimmer rising in the rotating field, then frames with nobody in view."""
    config = TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=Channel(1.5e-3))
    twin = Twin(config)
    twin.set_coil_currents(rotating_field_currents(config.coils, 5e-3, -5.0))
    layout = camera_layout(RigConfig())  # the simulated rig's, which `track` defaults to
    camera = SimulatedCamera(twin, layout, fps=30.0)
    camera.open()
    path = tmp_path_factory.mktemp("video") / "run.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (576, 740), False)
    truth = []
    for _ in range(FRAMES):
        frame = camera.grab()
        writer.write(frame.image)
        outline = swimmer_outline(config.swimmer, twin.state)
        truth.append(exact_position_mm(outline, layout.x_origin_mm))
    for _ in range(BLANK):
        writer.write(np.full((740, 576), 235, np.uint8))
    writer.release()
    return path, np.array(truth)


def read_track(path):
    """The conventions (the first line's comment) and the rows."""
    with path.open() as table:
        comment = table.readline()
        assert comment.startswith("# conventions: ")
        return json.loads(comment.removeprefix("# conventions: ")), list(csv.DictReader(table))


def positions(rows):
    found = [r for r in rows if r["found"] == "1"]
    return np.array([[float(r[k]) for k in ("x_mm", "y_mm", "z_mm")] for r in found])


def test_every_frame_is_tracked_to_the_exact_silhouette(recording, tmp_path):
    video, truth = recording
    out = tmp_path / "track.csv"
    done = helixlab("track", str(video), "--roi-xy", "0,0,575,284", "--roi-xz", "0,475,575,264",
                    "--mm-per-px", "0.0317", "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (summary["frames"], summary["found"]) == (FRAMES + BLANK, FRAMES)
    used, rows = read_track(out)
    assert used == summary["conventions"]
    assert (used["x_origin_mm"], used["y_sign"], used["z_sign"]) == (-0.5, 1, -1)
    assert list(rows[0]) == ["frame", "time_s", "x_mm", "y_mm", "z_mm", "found"]
    assert [float(r["time_s"]) for r in rows[:3]] == pytest.approx([0.0, 1 / 30, 2 / 30], abs=1e-6)
    got = np.array([[float(r[k]) for k in ("x_mm", "y_mm", "z_mm")] for r in rows[:FRAMES]])
    assert np.sqrt(np.mean((got - truth) ** 2, axis=0)) == pytest.approx([0, 0, 0], abs=0.03)
    assert np.ptp(got[:, 0]) > 0.1  # it moved
    for row in rows[FRAMES:]:
        assert (row["found"], row["x_mm"], row["y_mm"], row["z_mm"]) == ("0", "", "", "")


def test_bad_input_is_one_clear_line(recording, tmp_path):
    video, _ = recording
    missing = helixlab("track", str(tmp_path / "none.avi"), "--out", str(tmp_path / "o.csv"))
    assert missing.returncode == 2
    assert "cannot read the video" in missing.stderr
    too_big = helixlab("track", str(video), "--roi-xy", "0,0,600,284", "--out",
                       str(tmp_path / "o.csv"))  # fmt: skip
    assert too_big.returncode == 2
    assert "does not fit" in too_big.stderr


def test_the_flags_set_the_conventions_and_the_output_says_so(recording, tmp_path):
    video, _ = recording
    default, flipped = tmp_path / "default.csv", tmp_path / "flipped.csv"
    assert helixlab("track", str(video), "--out", str(default)).returncode == 0
    done = helixlab("track", str(video), "--out", str(flipped), "--x-origin-mm", "1.0",
                    "--y-sign", "-1", "--z-sign", "1")  # fmt: skip
    assert done.returncode == 0, done.stderr
    used, rows = read_track(flipped)
    assert (used["x_origin_mm"], used["y_sign"], used["z_sign"]) == (1.0, -1, 1)
    assert json.loads(done.stdout)["conventions"] == used
    before, after = positions(read_track(default)[1]), positions(rows)
    assert after[:, 0] == pytest.approx(before[:, 0] + 1.5, abs=1e-5)  # from -0.5 to 1.0
    assert after[:, 1:] == pytest.approx(-before[:, 1:], abs=1e-5)
    refused = helixlab("track", str(video), "--out", str(flipped), "--z-sign", "2")
    assert refused.returncode == 2
    assert "invalid choice" in refused.stderr
