"""Position estimation against independent truths: shapely's exact silhouettes of the twin's
swimmer (`tests.silhouette`), and ellipses drawn where the documented pixel formula puts them."""

import math

import cv2
import numpy as np
import pytest

from app.config import VisionConfig
from app.loop.vision import VisionSettings, estimate, find_swimmer
from drivers.base import Frame, Region
from simulators.camera import SimulatedCamera
from simulators.renderer import RenderStyle, swimmer_outline
from simulators.twin.channel import Channel
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion
from tests.poses import UNEVEN, random_lighting, random_pose
from tests.silhouette import exact_position_mm

SETTINGS = VisionSettings(xy=Region(0, 0, 575, 284), xz=Region(0, 475, 575, 264))
HARSH = RenderStyle(
    noise_sigma=6.0, blur_sigma_px=1.5, shadow_offset_px=(4.0, 6.0), shadow_depth=40.0
)


def mjpg(image, quality=90):
    """What a camera's MJPG stream makes of the frame."""
    _, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE)


def snapshot(position_m, axis, roll_rad, style, seed):
    """One frame of a swimmer posed by hand, and its exact outline."""
    config = TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=Channel(1.5e-3))
    twin = Twin(config, position_m=position_m, orientation=axis_angle_quaternion(axis, roll_rad))
    camera = SimulatedCamera(
        twin, style=style, fps=1e6, exposure_us=0.5, seed=seed
    )  # 1 µs: it stays put
    camera.open()
    return camera.grab(), swimmer_outline(config.swimmer, twin.state)


@pytest.mark.parametrize("style", [RenderStyle(), HARSH], ids=["clean", "noise-blur-shadow"])
def test_position_is_the_silhouettes_centroid_within_0_03_mm_rms(style):
    rng = np.random.default_rng(7)
    errors = []
    for seed in range(24):
        frame, outline = snapshot(*random_pose(rng), style, seed)
        found = estimate(frame, SETTINGS)
        assert found.found, f"pose {seed} not found"
        errors.append(np.subtract(found.position_mm, exact_position_mm(outline)))
    rms_mm = np.sqrt(np.mean(np.square(errors), axis=0))
    assert np.all(rms_mm <= 0.03), rms_mm


@pytest.mark.parametrize(
    "lighting", [None, 11, 12, 13], ids=["uneven", "seed11", "seed12", "seed13"]
)
def test_uneven_light_and_compression_do_not_move_the_position(lighting):
    """The darkness weight is the fraction of the light taken, against the light beside the
    swimmer in each column: the regional median grey made x 0.04 mm RMS wrong under `UNEVEN`
    (0.06 max). Also under light fields drawn at random (`random_lighting`)."""
    style = UNEVEN if lighting is None else random_lighting(lighting)
    rng = np.random.default_rng(7)  # the poses of the test above, all found on clean frames
    errors = []
    for seed in range(24):
        frame, outline = snapshot(*random_pose(rng), style, seed)
        found = estimate(Frame(frame.number, frame.timestamp_s, mjpg(frame.image)), SETTINGS)
        assert found.found, f"pose {seed} not found"
        errors.append(np.subtract(found.position_mm, exact_position_mm(outline)))
    assert np.sqrt(np.mean(np.square(errors), axis=0)) == pytest.approx([0, 0, 0], abs=0.020)
    assert np.abs(errors).max(axis=0) == pytest.approx([0, 0, 0], abs=0.060)
    for seed in range(6):  # the same light, nobody in view
        beyond, _ = snapshot(np.array([25e-3, 0.0, 0.0]), [1.0, 0.0, 0.0], 0.0, style, seed)
        assert not estimate(Frame(0, 0.0, mjpg(beyond.image)), SETTINGS).found


@pytest.mark.parametrize(
    "lateral_mm",
    [(0.9, 0.0), (1.0, 0.0), (1.1, 0.0), (0.0, 1.0), (-0.3, -1.05)],
    ids=["y0.9", "y1.0", "y1.1", "z1.0", "z-1.05"],
)
def test_a_swimmer_touching_a_wall_stays_found(lateral_mm):
    """The lab's border clearing took the wall line and the swimmer touching it together; the
    rows the wall fills from side to side are cut away, the swimmer stays."""
    y_mm, z_mm = lateral_mm
    position = np.array([9e-3, y_mm * 1e-3, z_mm * 1e-3])
    frame, outline = snapshot(position, [1.0, 0.0, 0.0], 0.3, UNEVEN, 1)
    found = estimate(Frame(0, 0.0, mjpg(frame.image)), SETTINGS)
    assert found.found
    error = np.subtract(found.position_mm, exact_position_mm(outline))
    assert error == pytest.approx([0, 0, 0], abs=0.025)


def test_out_of_view_is_not_found_never_a_wrong_position():
    frame, _ = snapshot(np.array([9e-3, 0.0, 0.0]), [1.0, 0.0, 0.0], 0.0, RenderStyle(), 0)
    blank = np.full_like(frame.image, 235)
    half = frame.image.copy()
    half[475:] = 235  # the mirror view lost
    beyond, _ = snapshot(np.array([19.5e-3, 0.0, 0.0]), [1.0, 0.0, 0.0], 0.0, RenderStyle(), 0)
    for image in (blank, half, beyond.image):
        found = estimate(Frame(3, 0.1, image), SETTINGS)
        assert not found.found
        assert found.position_mm is None
    found = estimate(Frame(3, 0.1, half), SETTINGS)
    assert (found.found_xy, found.found_xz) == (True, False)


def test_views_that_disagree_on_x_give_not_found():
    near, _ = snapshot(np.array([7e-3, 0.0, 0.0]), [1.0, 0.0, 0.0], 0.0, RenderStyle(), 0)
    far, _ = snapshot(np.array([11e-3, 0.0, 0.0]), [1.0, 0.0, 0.0], 0.0, RenderStyle(), 0)
    image = near.image.copy()
    image[475:] = far.image[475:]
    found = estimate(Frame(0, 0.0, image), SETTINGS)
    assert found.found_xy
    assert found.found_xz
    assert found.x_disagreement_mm == pytest.approx(-4.0, abs=0.05)
    assert not found.found


def ellipse_image(centres_px, axes_px=(90, 14)):
    """Dark ellipses on a light background, drawn at 1/16-px precision."""
    image = np.full((740, 576), 235, np.uint8)
    for col, row in centres_px:
        centre = (round(col * 16), round(row * 16))
        axes = (round(axes_px[0] * 16), round(axes_px[1] * 16))
        cv2.ellipse(image, centre, axes, 0.0, 0.0, 360.0, 40, -1, cv2.LINE_AA, 4)
    return cv2.GaussianBlur(image, (0, 0), 0.8)


@pytest.mark.parametrize(("y_sign", "z_sign"), [(1.0, -1.0), (-1.0, 1.0)])
def test_coordinates_follow_the_documented_formula_and_signs(y_sign, z_sign):
    # x–y region 575 × 284 from row 0; x–z region 575 × 264 from row 475; 0.0317 mm/px
    image = ellipse_image([(250.25, 141.5 + 20.0), (250.25, 475 + 131.5 - 10.0)])
    settings = VisionSettings(
        xy=SETTINGS.xy, xz=SETTINGS.xz, x_origin_mm=2.0, y_sign=y_sign, z_sign=z_sign
    )
    found = estimate(Frame(0, 0.0, image), settings)
    assert found.x_mm == pytest.approx(2.0 + 250.25 * 0.0317, abs=0.002)
    assert found.y_mm == pytest.approx(y_sign * 20.0 * 0.0317, abs=0.002)
    assert found.z_mm == pytest.approx(z_sign * -10.0 * 0.0317, abs=0.002)
    assert found.area_xy_px == pytest.approx(math.pi * 93 * 17, rel=0.05)  # grown by ~3 px


def test_components_are_chosen_by_axis_ranges_and_reference_area():
    big, small = (100, 20), (60, 12)
    region = np.full((284, 575), 235, np.uint8)
    for (col, row), axes in (((150, 80), big), ((420, 200), small)):
        cv2.ellipse(region, (col, row), axes, 0.0, 0.0, 360.0, 40, -1)
    near_small = VisionConfig(ref_area_px=math.pi * 60 * 12, major_axis_px=(50, 260))
    near_big = VisionConfig(ref_area_px=math.pi * 100 * 20, major_axis_px=(50, 260))
    assert find_swimmer(region, near_small).column_px == pytest.approx(420, abs=0.1)
    assert find_swimmer(region, near_big).column_px == pytest.approx(150, abs=0.1)
    # regionprops' axes: the full lengths 2a and 2b, of the component grown by the dilation
    blob = find_swimmer(region, near_big)
    assert blob.major_axis_px == pytest.approx(2 * 100 + 6, abs=2)  # edges ~3 px outside
    assert blob.minor_axis_px == pytest.approx(2 * 20 + 6, abs=2)
    too_long = VisionConfig(major_axis_px=(230, 260))
    assert find_swimmer(region, too_long) is None
    too_thin = VisionConfig(minor_axis_px=(0, 10), major_axis_px=(0, 260))
    assert find_swimmer(region, too_thin) is None


def test_a_shape_touching_the_border_is_cleared():
    region = np.full((284, 575), 235, np.uint8)
    cv2.ellipse(region, (40, 140), (100, 20), 0.0, 0.0, 360.0, 40, -1)  # cut by the left edge
    assert find_swimmer(region, VisionConfig(major_axis_px=(0, 400))) is None
