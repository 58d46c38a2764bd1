"""`helixlab calibrate scale` against the simulated camera, whose scale and regions are known:
the walls of a 3 mm channel give mm per pixel to 0.2 % and put each region back where its walls
are, under uneven light and MJPG, from an image with the swimmer in it, a tilted one, or a
video; an image without a channel is one clear line."""

import json

import cv2
import numpy as np
import pytest

from app.config import load_config
from drivers.base import Region
from simulators.camera import SimulatedCamera
from simulators.renderer import CameraLayout, RenderStyle
from simulators.twin.channel import Channel
from simulators.twin.coils import rotating_field_currents
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig
from tests.console import helixlab

UNEVEN = RenderStyle(
    noise_sigma=5.0, blur_sigma_px=1.0, vignetting=0.18, gradient=0.10, shadow_band=(0.10, 300, 120)
)
# a camera that is not the default one: another scale, regions elsewhere
LAYOUT = CameraLayout(
    mm_per_px=0.0251, xy=Region(0, 40, 575, 300), xz=Region(0, 420, 575, 300), x_origin_mm=-0.5
)


def camera(layout=LAYOUT, style=UNEVEN):
    config = TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=Channel(1.5e-3))
    twin = Twin(config, position_m=np.array([7e-3, 0.3e-3, -0.2e-3]))
    twin.set_coil_currents(rotating_field_currents(config.coils, 5e-3, 10.0))
    camera = SimulatedCamera(twin, layout, style, fps=30.0)
    camera.open()
    return camera


def mjpg(image):
    _, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE)


def calibrate(tmp_path, source, *flags):
    out = tmp_path / "camera.toml"
    rough = tmp_path / "rough.toml"  # the regions set by eye, 15 rows off
    rough.write_text("[camera]\nroi_xy = [0, 55, 575, 300]\nroi_xz = [0, 405, 575, 300]\n")
    done = helixlab("calibrate", "scale", str(source), "--out", str(out), "--config", str(rough),
                    *flags)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout), out


def test_an_image_gives_the_scale_and_the_regions(tmp_path):
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), mjpg(camera().grab().image))
    summary, out = calibrate(tmp_path, image)
    assert summary["mm_per_px"] == pytest.approx(LAYOUT.mm_per_px, rel=0.002)
    assert summary["mm_per_px_error"] < 0.002 * LAYOUT.mm_per_px
    assert summary["views"]["xy"]["region"] == [0, 40, 575, 300]  # back on its walls
    assert summary["views"]["xz"]["region"] == [0, 420, 575, 300]
    fragment = load_config(out).camera  # a valid [camera] section, as written
    assert fragment.mm_per_px == pytest.approx(summary["mm_per_px"], rel=1e-5)  # 6 digits
    assert (fragment.roi_xy, fragment.roi_xz) == ((0, 40, 575, 300), (0, 420, 575, 300))
    assert "walls at rows" in out.read_text()


def test_a_tilted_camera_is_measured_and_said(tmp_path):
    frame = mjpg(camera().grab().image)
    turn = cv2.getRotationMatrix2D((287.5, 369.5), 0.3, 1.0)  # counter-clockwise, as seen
    image = tmp_path / "tilted.png"
    cv2.imwrite(
        str(image), cv2.warpAffine(frame, turn, (576, 740), borderMode=cv2.BORDER_REPLICATE)
    )
    summary, _ = calibrate(tmp_path, image)
    assert summary["mm_per_px"] == pytest.approx(LAYOUT.mm_per_px, rel=0.002)
    for view in ("xy", "xz"):
        assert summary["views"][view]["tilt_deg"] == pytest.approx(-0.3, abs=0.03)


def test_a_video_gives_the_same(tmp_path):
    source, grabbing = tmp_path / "run.avi", camera()
    video = cv2.VideoWriter(str(source), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (576, 740), False)
    for _ in range(40):
        video.write(grabbing.grab().image)
    video.release()
    summary, _ = calibrate(tmp_path, source)
    assert summary["mm_per_px"] == pytest.approx(LAYOUT.mm_per_px, rel=0.002)
    assert summary["views"]["xz"]["region"] == [0, 420, 575, 300]


def test_no_channel_in_view_is_one_clear_line(tmp_path):
    image = tmp_path / "blank.png"
    rng = np.random.default_rng(0)
    cv2.imwrite(str(image), np.clip(rng.normal(235, 5, (740, 576)), 0, 255).astype(np.uint8))
    done = helixlab("calibrate", "scale", str(image), "--out", str(tmp_path / "c.toml"))
    assert done.returncode == 2
    assert "did not find two walls" in done.stderr
    missing = helixlab("calibrate", "scale", str(tmp_path / "none.png"), "--out", "c.toml")
    assert missing.returncode == 2
    assert "cannot read" in missing.stderr
