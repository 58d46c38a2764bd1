"""The vision's filters learned from the swimmer (`helixlab calibrate swimmer`): from an image
and from a video, the fragment applied to the rig's configuration finds a swimmer that the
default filters, tuned on another, never found; the operator's pixel picks the swimmer beside
something darker; a frame with no swimmer is refused in words."""

import dataclasses
import json
import tomllib

import cv2
import numpy as np

from app.config import RigConfig
from app.loop.vision import VisionSettings, estimate
from drivers.base import Frame, Region
from simulators.twin.family import FAMILY
from tests.console import helixlab
from tests.poses import UNEVEN
from tests.silhouette import exact_position_mm
from tests.swimmers import lighting, pose, shot, x_extent_mm

SETTINGS = VisionSettings(xy=Region(0, 0, 575, 284), xz=Region(0, 475, 575, 264))
SMALLEST = FAMILY[0]  # 1 mm long: shorter than the default filters' shortest swimmer
THIN = FAMILY[3]  # a 3 px filament and a small head: apart from the tail in one view


def x_error_um(member, vision, frames: int = 16) -> float:
    """The worst x error over frames under the family's lights, with these filters; inf if a
    frame did not find the swimmer."""
    rng = np.random.default_rng(11)
    settings = dataclasses.replace(SETTINGS, pipeline=vision)
    worst = 0.0
    for k in range(frames):
        image, outline = shot(member, *pose(member, rng), lighting(k % 8), 200 + k)
        found = estimate(Frame(k, 0.0, image), settings)
        if not found.found:
            return float("inf")
        worst = max(worst, abs(found.x_mm - exact_position_mm(outline)[0]) * 1e3)
    return worst


def learned_from(tmp_path, *args) -> RigConfig:
    fragment = tmp_path / "vision.toml"
    done = helixlab("calibrate", "swimmer", *args, "--out", str(fragment))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["out"] == str(fragment)
    text = fragment.read_text()
    assert "# xy: area" in text
    assert "# xz: area" in text
    return RigConfig.model_validate(tomllib.loads(text))


def test_filters_learned_from_one_image_find_a_swimmer_the_defaults_never_found(tmp_path):
    image, _ = shot(SMALLEST, *pose(SMALLEST, np.random.default_rng(2)), UNEVEN, 1)
    cv2.imwrite(str(tmp_path / "frame.png"), image)
    config = learned_from(tmp_path, str(tmp_path / "frame.png"))
    assert x_error_um(SMALLEST, RigConfig().vision) == float("inf")
    assert x_error_um(SMALLEST, config.vision) < 30.0


def test_filters_learned_from_a_video_cover_the_swimmer_rolling(tmp_path):
    path = tmp_path / "run.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (576, 740), False)
    rng = np.random.default_rng(4)
    for k in range(20):
        writer.write(shot(FAMILY[5], *pose(FAMILY[5], rng), UNEVEN, k)[0])
    writer.release()
    config = learned_from(tmp_path, str(path))
    assert x_error_um(FAMILY[5], config.vision) < 30.0


def test_the_operators_pixel_picks_the_swimmer_beside_something_darker(tmp_path):
    posed = (np.array([5.0e-3, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 0.3)
    image, _ = shot(THIN, *posed, UNEVEN, 1)
    for top in (142, 475 + 132):  # a thick dark rod beyond the swimmer, in both views
        cv2.line(image, (400, top), (520, top), 20, 14)
    cv2.imwrite(str(tmp_path / "frame.png"), image)
    rod = learned_from(tmp_path, str(tmp_path / "frame.png"))
    # regionprops' major axis of a line is 1.15 × its length: the rod's ≈ 140 px × 1.3, the
    # swimmer's (4.3 mm) ≈ 157 px × 1.3
    assert rod.vision.major_axis_px[1] < 200  # the rod was taken, darker than the swimmer
    low_mm, high_mm = x_extent_mm(THIN, *posed)
    at = f"{0.5 * (low_mm + high_mm) / 0.0317:.0f},142"
    swimmer = learned_from(tmp_path, str(tmp_path / "frame.png"), "--at", at)
    assert swimmer.vision.major_axis_px[1] > 200
    assert x_error_um(THIN, swimmer.vision) < 30.0


def test_a_frame_without_a_swimmer_is_refused_in_words(tmp_path):
    cv2.imwrite(str(tmp_path / "empty.png"), np.full((740, 576), 230, np.uint8))
    done = helixlab("calibrate", "swimmer", str(tmp_path / "empty.png"))
    assert done.returncode == 2
    assert "no swimmer found in both views" in done.stderr
    done = helixlab("calibrate", "swimmer", str(tmp_path / "missing.png"))
    assert done.returncode == 2
    assert "no such file" in done.stderr
    done = helixlab("calibrate", "swimmer", str(tmp_path / "empty.png"), "--at", "nan,3")
    assert done.returncode == 2
