"""The simulated camera against exact geometry: shapely's silhouettes of the twin's swimmer,
mapped to pixels by the documented formula (written out here, not taken from the renderer)."""

import math

import numpy as np
import pytest
from shapely import LineString, MultiPoint, unary_union

from drivers.base import InstrumentDisconnectedError, InstrumentTimeoutError
from simulators.camera import SimulatedCamera
from simulators.renderer import CameraLayout, swimmer_outline
from simulators.twin.channel import Channel
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion

MM_PER_PX = 0.0317
LAYOUT = CameraLayout()  # 575 × 740; x–y rows 0–283, x–z rows 475–738; z flipped


def pixel(points_m: np.ndarray, view: str) -> np.ndarray:
    """col = x/s; row = (H − 1)/2 ± lateral/s, from the region's top-left corner."""
    s = MM_PER_PX * 1e-3
    if view == "xy":
        top, height, lateral = 0, 284, points_m[:, 1]
    else:
        top, height, lateral = 475, 264, -points_m[:, 2]
    return np.column_stack([points_m[:, 0] / s, top + (height - 1) / 2 + lateral / s])


def exact_centroid(outline, view: str) -> np.ndarray:
    s = MM_PER_PX * 1e-3
    tail = LineString(pixel(outline.centreline_m, view)).buffer(outline.filament_radius_m / s, 64)
    ends = outline.head_ends_m
    axis = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    u = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    a = np.linspace(0, 2 * math.pi, 256, endpoint=False)
    rim = outline.head_radius_m * (np.outer(np.cos(a), u) + np.outer(np.sin(a), v))
    head = MultiPoint(pixel(np.concatenate([ends[0] + rim, ends[1] + rim]), view)).convex_hull
    c = unary_union([tail, head]).centroid
    return np.array([c.x, c.y])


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
    camera = SimulatedCamera(twin, fps=1e6)  # a microsecond frame: the swimmer stays put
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
    assert frames[0].image.shape == (740, 575)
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
