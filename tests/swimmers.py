"""A family of swimmers across the range a lab prints, posed and lit as under the microscope,
for the vision's tests: each frame with its exact outline (the truth `tests.silhouette` takes
the silhouette's centroid from)."""

import math

import cv2
import numpy as np

from simulators.camera import SimulatedCamera
from simulators.renderer import RenderStyle, swimmer_outline
from simulators.twin.channel import Channel
from simulators.twin.family import Member
from simulators.twin.materials import fluid
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion
from tests.poses import UNEVEN, random_lighting

MM_PER_PX = 0.0317
CHANNEL_RADIUS_M = 2.5e-3  # a 5 mm channel: the largest members tilted still fit
VIEW_WIDTH_MM = 575 * MM_PER_PX
WALL_CLEARANCE_MM = 0.25  # the family's poses keep off the walls (touching: `test_vision`)
HARSH = RenderStyle(
    noise_sigma=6.0, blur_sigma_px=1.5, shadow_offset_px=(4.0, 6.0), shadow_depth=40.0
)


def lighting(k: int) -> RenderStyle:
    """The earlier vision work's light, in turn: uneven, harsh (noise σ 6, blur, a shadow),
    and fields drawn at random (noise σ 4–6)."""
    return (UNEVEN, HARSH)[k] if k < 2 else random_lighting(k)


def pose(member: Member, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """Anywhere its whole silhouette stays in view (its centre of mass, where the twin places it,
    is near the heavy head), either end up, tilted up to 0.15 rad, rolled."""
    while True:
        x_mm = rng.uniform(0.0, VIEW_WIDTH_MM)
        room_mm = CHANNEL_RADIUS_M * 1e3 - member.amplitude_mm - 0.075 * member.length_mm - 0.3
        y_mm, z_mm = rng.uniform(-1.0, 1.0, 2) * max(0.0, min(room_mm, 0.8))
        tilt = rng.uniform(0.0, 0.15)
        turn = rng.uniform(0.0, 2.0 * math.pi)
        axis = np.array([1.0, tilt * math.cos(turn), tilt * math.sin(turn)])
        if rng.random() < 0.5:
            axis = -axis  # head down, or up
        posed = (np.array([x_mm, y_mm, z_mm]) * 1e-3, axis, rng.uniform(0.0, 2.0 * math.pi))
        try:
            low_mm, high_mm = x_extent_mm(member, *posed)
            lateral_mm = max(_extent_mm(member, *posed, along=(1, 2)))
        except ValueError:  # the twin cannot place it inside the channel so: another pose
            continue
        inside = low_mm > 0.5 and high_mm < VIEW_WIDTH_MM - 0.5  # clear of the region's ends
        if inside and lateral_mm < CHANNEL_RADIUS_M * 1e3 - WALL_CLEARANCE_MM:
            return posed


def x_extent_mm(member: Member, position_m, axis, roll_rad: float) -> tuple[float, float]:
    """The lowest and highest x its silhouette reaches."""
    low, high = _extent_mm(member, position_m, axis, roll_rad, along=(0,))
    return -low, high


def _extent_mm(member: Member, position_m, axis, roll_rad: float, along=(0,)):
    """How far the swimmer reaches along the lab's axes `along`: (−lowest, highest), mm."""
    twin = _twin(member, position_m, axis, roll_rad)
    outline = swimmer_outline(member.swimmer, twin.state)
    points = [outline.centreline_m]
    if outline.head_ends_m is not None:
        points += [
            outline.head_ends_m + outline.head_radius_m,
            outline.head_ends_m - outline.head_radius_m,
        ]
    values = np.concatenate(points)[:, list(along)] * 1e3
    reach_mm = outline.filament_radius_m * 1e3
    return float(-values.min() + reach_mm), float(values.max() + reach_mm)


def _twin(member: Member, position_m, axis, roll_rad: float) -> Twin:
    config = TwinConfig(
        swimmer=member.swimmer, fluid=fluid("glycerol"), channel=Channel(CHANNEL_RADIUS_M)
    )
    return Twin(config, position_m=position_m, orientation=axis_angle_quaternion(axis, roll_rad))


def shot(
    member: Member, position_m, axis, roll_rad: float, style: RenderStyle, seed: int, draw=None
):
    """One frame of `member` posed by hand (`draw(image)` adds what else is in the channel),
    through MJPG at quality 90, and its exact outline."""
    twin = _twin(member, position_m, axis, roll_rad)
    camera = SimulatedCamera(twin, style=style, fps=1e6, exposure_us=0.5, seed=seed)
    camera.open()
    image = camera.grab().image.copy()
    if draw is not None:
        draw(image)
    return mjpg(image), swimmer_outline(member.swimmer, twin.state)


def empty_shot(member: Member, style: RenderStyle, seed: int):
    """The same light and channel, the swimmer beyond the view."""
    beyond = np.array([VIEW_WIDTH_MM + member.length_mm + 5.0, 0.0, 0.0]) * 1e-3
    image, _ = shot(member, beyond, np.array([1.0, 0.0, 0.0]), 0.0, style, seed)
    return image


def mjpg(image, quality=90):
    """What a camera's MJPG stream makes of the frame."""
    _, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE)
