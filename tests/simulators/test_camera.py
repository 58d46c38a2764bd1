"""The simulated camera against exact geometry: shapely's silhouettes of the twin's swimmer,
mapped to pixels by the documented formula (`tests.silhouette`, not the renderer's code)."""

import itertools

import cv2
import numpy as np
import pytest

from drivers.base import InstrumentDisconnectedError, InstrumentError, InstrumentTimeoutError
from simulators.camera import SimulatedCamera
from simulators.renderer import (
    CameraLayout,
    RenderStyle,
    coverage,
    illumination,
    render,
    swimmer_outline,
)
from simulators.twin.channel import Channel
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion
from tests.silhouette import exact_centroid

MM_PER_PX = 0.0317


def dark_centroid(image: np.ndarray, view: str, wall_rows: tuple[float, float]) -> np.ndarray:
    top, height = (0, 284) if view == "xy" else (475, 264)
    region = image[top : top + height].astype(float)
    dark = region < 0.5 * (235 + 40)
    rows = np.arange(height)[:, None]
    dark &= (rows > wall_rows[0] + 3) & (rows < wall_rows[1] - 3)  # not the channel walls
    r, c = np.nonzero(dark)
    return np.array([c.mean(), r.mean() + top])


POSES = [
    (np.array([0.009, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 0.0),
    (np.array([0.008, 0.25e-3, -0.2e-3]), np.array([0.2, 0.3, 1.0]), 0.4),
    (np.array([0.011, -0.3e-3, 0.35e-3]), np.array([1.0, -0.5, 0.2]), 2.5),
    (np.array([0.007, 0.1e-3, 0.1e-3]), np.array([0.0, 1.0, 0.0]), 0.6),
]


@pytest.mark.parametrize(("position", "axis", "angle"), POSES)
def test_dark_pixels_centre_on_the_swimmers_projection(position, axis, angle):
    wide = Channel(2.8e-3)  # the lab's 5.6 mm channel, room for a tilted swimmer
    config = TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=wide)
    twin = Twin(config, position_m=position, orientation=axis_angle_quaternion(axis, angle))
    camera = SimulatedCamera(
        twin, fps=1e6, exposure_us=0.5
    )  # a microsecond frame: the swimmer stays put
    camera.open()
    frame = camera.grab()
    outline = swimmer_outline(config.swimmer, twin.state)
    for view, height in (("xy", 284), ("xz", 264)):
        walls = ((height - 1) / 2 - 2.8 / MM_PER_PX, (height - 1) / 2 + 2.8 / MM_PER_PX)
        got = dark_centroid(frame.image, view, walls)
        np.testing.assert_allclose(got, exact_centroid(outline, view), atol=1.0)


def test_walls_are_drawn_where_the_channel_is():
    twin = Twin(
        TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=Channel(1.5e-3))
    )
    camera = SimulatedCamera(twin)
    camera.open()
    image = camera.grab().image.astype(float)
    column = image[:, 30]  # left of the swimmer
    for top, height in ((0, 284), (475, 264)):
        middle = top + (height - 1) / 2
        darkest_above = top + np.argmin(column[top : int(middle)])
        assert darkest_above == pytest.approx(middle - 1.5 / MM_PER_PX, abs=1.0)


def test_frames_are_numbered_and_timed_by_the_twin():
    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), temperature_k=0.0))
    starts = []
    camera = SimulatedCamera(twin, fps=30.0, before_frame=starts.append)
    camera.open()
    frames = [camera.grab() for _ in range(3)]
    assert [f.number for f in frames] == [0, 1, 2]
    assert [f.timestamp_s for f in frames] == pytest.approx([1 / 30, 2 / 30, 3 / 30])
    assert starts == pytest.approx([0.0, 1 / 30, 2 / 30])
    assert frames[0].image.dtype == np.uint8
    assert frames[0].image.shape == (740, 576)
    camera.drop_frames(2)
    dropped = camera.grab()
    assert dropped.number == 5
    assert dropped.timestamp_s == pytest.approx(6 / 30)


def test_same_seed_same_pictures():
    def first_image(seed):
        twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")), seed=seed)
        camera = SimulatedCamera(twin, seed=seed)
        camera.open()
        return camera.grab().image

    np.testing.assert_array_equal(first_image(3), first_image(3))
    assert np.any(first_image(3) != first_image(4))


def test_faults():
    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")))
    camera = SimulatedCamera(twin)
    camera.open()
    camera.freeze()
    with pytest.raises(InstrumentTimeoutError):
        camera.grab(timeout_s=0.1)
    camera.disconnect()
    with pytest.raises(InstrumentDisconnectedError):
        camera.grab()
    camera.restore()
    assert camera.grab().number == 0


def test_the_light_is_as_described():
    """Vignetting about the centre, a gradient along the columns, a soft-edged shadow band."""
    light = illumination(101, 201, 0.18, 0.0, (0.0, 0.0, 0.0))
    assert light[50, 100] == pytest.approx(1.0)
    assert light[0, 0] == light[100, 200] == pytest.approx(0.82)  # the corners
    light = illumination(101, 201, 0.0, 0.10, (0.0, 0.0, 0.0))
    assert light[:, 0] == pytest.approx(1.0)
    assert light[:, 200] == pytest.approx(0.90)
    light = illumination(101, 201, 0.0, 0.0, (0.10, 100.0, 40.0))
    assert light[:, 100] == pytest.approx(0.90)  # inside the band
    assert light[:, 60] == pytest.approx(1.0)  # beyond its soft edge (±20 px ± 5 px)
    assert 0.90 < light[0, 80] < 1.0  # on it
    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")))
    camera = SimulatedCamera(twin, style=RenderStyle(noise_sigma=0, vignetting=0.2), fps=30.0)
    camera.open()
    image = camera.grab().image.astype(float)
    assert image[0, 0] == pytest.approx(235 * 0.8, abs=1)  # the scene, times the light


def whole_image(outline, layout, style, channel_radius_m):
    """The frame composed over the whole image, step by step as the renderer's docstring
    describes it (no noise): walls and silhouette, the shadow, the light, the blur."""
    image = np.full((layout.height_px, layout.width_px), style.background, np.float32)
    for view in ("xy", "xz"):
        region = layout.region(view)
        patch = region.crop(image)
        rows = np.arange(region.height)[:, None]  # pixel r spans r ± 0.5
        middle = 0.5 * (region.height - 1)
        radius_px = channel_radius_m / (layout.mm_per_px * 1e-3)
        for centre in (middle - radius_px, middle + radius_px):  # each wall's covered fraction
            top = np.maximum(rows - 0.5, centre - 0.5 * style.wall_width_px)
            bottom = np.minimum(rows + 0.5, centre + 0.5 * style.wall_width_px)
            patch -= (style.background - style.wall) * np.clip(bottom - top, 0, 1)
        silhouette = np.zeros(patch.shape, np.float32)
        drawn = coverage(outline, layout, view)
        if drawn is not None:
            h, w = drawn.coverage.shape
            silhouette[drawn.row : drawn.row + h, drawn.column : drawn.column + w] = drawn.coverage
        dx, dy = style.shadow_offset_px
        moved = cv2.warpAffine(silhouette, np.float32([[1, 0, dx], [0, 1, dy]]), patch.shape[::-1])
        patch -= style.shadow_depth * cv2.GaussianBlur(moved, (0, 0), 3.0)
        patch[:] = patch * (1 - silhouette) + style.swimmer * silhouette
    image *= illumination(
        layout.height_px, layout.width_px, style.vignetting, style.gradient, style.shadow_band
    )
    return np.clip(np.rint(cv2.GaussianBlur(image, (0, 0), style.blur_sigma_px)), 0, 255)


@pytest.mark.parametrize(("position", "axis", "angle"), POSES)
def test_the_frame_changed_around_the_swimmer_is_the_whole_images(position, axis, angle):
    """The renderer changes the shared scene only near the swimmer (its speed); the frame must
    be the one composed over the whole image, to a grey level where float rounding tips it."""
    style = RenderStyle(noise_sigma=0.0, blur_sigma_px=1.5, shadow_offset_px=(4.0, 6.0),
                        shadow_depth=40.0, vignetting=0.18, gradient=0.1,
                        shadow_band=(0.1, 300.0, 120.0))  # fmt: skip
    config = TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"))  # walls drawn only
    twin = Twin(config, position_m=position, orientation=axis_angle_quaternion(axis, angle))
    outline = swimmer_outline(config.swimmer, twin.state)
    layout = CameraLayout()
    fast = render(outline, layout, style, np.random.default_rng(0), 1.5e-3).image.astype(float)
    slow = whole_image(outline, layout, style, 1.5e-3)
    assert np.abs(fast - slow).max() <= 1
    assert np.mean(fast != slow) < 1e-3


def test_sensor_noise_is_white_and_new_in_every_frame():
    """The noise bank read at random offsets must still be what a sensor gives: σ grey levels
    in each frame, no correlation between neighbouring pixels, and a pixel's noise in two
    frames two independent draws (the difference of two frames: σ√2)."""
    sigma = 3.0
    style = RenderStyle(noise_sigma=sigma, blur_sigma_px=0.0)
    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")), seed=2)
    camera = SimulatedCamera(twin, style=style, seed=5)
    camera.open()
    frames = [camera.grab().image[300:460].astype(float) for _ in range(12)]  # between the views
    for image in frames:
        noise = image - 235.0
        assert noise.std() == pytest.approx(sigma, rel=0.05)
        assert abs(np.corrcoef(noise[:, :-1].ravel(), noise[:, 1:].ravel())[0, 1]) < 0.02
    for a, b in itertools.pairwise(frames):
        assert (a - b).std() == pytest.approx(sigma * np.sqrt(2), rel=0.05)
        assert abs(np.corrcoef((a - 235).ravel(), (b - 235).ravel())[0, 1]) < 0.02


def test_a_reader_more_than_its_buffers_behind_loses_the_frames_beyond_them():
    """Paced by a clock, the camera holds BUFFER_FRAMES frames for a late reader, as pylon's
    ten buffers do; the frames beyond are lost (their time passes, their numbers skipped)."""
    fps = 100.0
    wall = {"now_s": 0.0}

    def pace(due_s: float) -> float:  # a wall clock that moves only when the reader works
        late_s = wall["now_s"] - due_s
        wall["now_s"] = max(wall["now_s"], due_s)
        return max(late_s, 0.0)

    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")))
    camera = SimulatedCamera(twin, fps=fps, pace=pace)
    camera.open()
    first = [camera.grab().number for _ in range(5)]
    wall["now_s"] += 25 / fps  # the reader is busy for 25 frame periods
    late = [camera.grab() for _ in range(11)]
    assert first == [0, 1, 2, 3, 4]
    # frames 5 … 18 were more than 10 periods late: lost; 19 on were held for the reader
    assert camera.frames_lost == 14
    assert [f.number for f in late] == list(range(19, 30))
    assert late[0].timestamp_s == pytest.approx(20 / fps)  # the world went on meanwhile
    assert camera.grab().number == 30  # caught up: none lost
    assert camera.frames_lost == 14


def test_an_exposure_longer_than_the_frame_period_caps_the_rate_and_is_refused():
    """As a real camera does, and as its driver refuses: 143 fps leaves 7 ms a frame."""
    twin = Twin(TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol")))
    assert SimulatedCamera(twin, fps=143.0, exposure_us=5000.0).open().fps == 143.0
    with pytest.raises(InstrumentError, match=r"runs at 100 fps with an exposure of 10000 µs"):
        SimulatedCamera(twin, fps=143.0, exposure_us=10_000.0).open()
