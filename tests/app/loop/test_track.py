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
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion
from tests.console import helixlab
from tests.poses import UNEVEN, random_pose
from tests.silhouette import exact_position_mm

FRAMES, BLANK = 12, 3
UNEVEN_FRAMES = 40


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
    assert list(rows[0]) == [
        "frame",
        "time_s",
        "x_mm",
        "y_mm",
        "z_mm",
        "found",
        "x_disagreement_mm",
    ]
    assert [float(r["time_s"]) for r in rows[:3]] == pytest.approx([0.0, 1 / 30, 2 / 30], abs=1e-6)
    got = np.array([[float(r[k]) for k in ("x_mm", "y_mm", "z_mm")] for r in rows[:FRAMES]])
    assert np.sqrt(np.mean((got - truth) ** 2, axis=0)) == pytest.approx([0, 0, 0], abs=0.03)
    assert np.ptp(got[:, 0]) > 0.1  # it moved
    for row in rows[FRAMES:]:
        assert (row["found"], row["x_mm"], row["y_mm"], row["z_mm"]) == ("0", "", "", "")


@pytest.fixture(scope="module")
def uneven_recording(tmp_path_factory):
    """A microscope's light (`UNEVEN`: vignetting, gradient, shadow band, noise, blur) in MJPG:
    the swimmer posed by hand across the view in each frame (so that it uncovers the light
    everywhere), then frames with nobody in view."""
    layout = camera_layout(RigConfig())
    path = tmp_path_factory.mktemp("video") / "uneven.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (576, 740), False)
    rng = np.random.default_rng(3)
    truth = []
    for seed in range(UNEVEN_FRAMES + BLANK):
        position, axis, roll = random_pose(rng)
        if seed >= UNEVEN_FRAMES:
            position = np.array([25e-3, 0.0, 0.0])  # beyond the view
        config = TwinConfig(
            swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=Channel(1.5e-3)
        )
        twin = Twin(config, position_m=position, orientation=axis_angle_quaternion(axis, roll))
        camera = SimulatedCamera(
            twin, layout, UNEVEN, fps=1e6, exposure_us=0.5, seed=seed
        )  # 1 µs: it stays put
        camera.open()
        writer.write(camera.grab().image)
        truth.append(
            exact_position_mm(swimmer_outline(config.swimmer, twin.state), layout.x_origin_mm)
        )
    writer.release()
    return path, np.array(truth[:UNEVEN_FRAMES])


def test_under_uneven_light_the_learned_and_local_light_meet_the_goal(uneven_recording, tmp_path):
    """The issue's goal: ≥ 98 % found, RMS ≤ 20 µm and max ≤ 60 µm per axis, no false positives;
    the region's one grey (the lab's) misses it along x."""
    video, truth = uneven_recording
    rms = {}
    for background in ("median", "local", "none"):
        out = tmp_path / f"{background}.csv"
        done = helixlab("track", str(video), "--out", str(out), "--background", background)
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["background"] == background
        rows = read_track(out)[1]
        assert all(r["found"] == "0" for r in rows[UNEVEN_FRAMES:])  # nobody there: nobody found
        found = [k for k, r in enumerate(rows[:UNEVEN_FRAMES]) if r["found"] == "1"]
        assert len(found) >= 0.98 * UNEVEN_FRAMES, background
        errors = positions(rows[:UNEVEN_FRAMES]) - truth[found]
        rms[background] = np.sqrt(np.mean(errors**2, axis=0))
        if background != "none":
            assert rms[background] == pytest.approx([0, 0, 0], abs=0.020), background
            assert np.abs(errors).max(axis=0) == pytest.approx([0, 0, 0], abs=0.060), background
    assert rms["none"][0] > 2 * rms["median"][0]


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
