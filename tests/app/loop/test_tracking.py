"""The tracker against the whole-region search it stands in for: the same position in every
frame of a moving swimmer, while it searches the whole region only when the window is not
enough (the first frame, a jump beyond the window, a swimmer out of view)."""

import numpy as np
import pytest

from app.loop.tracking import Tracker
from app.loop.vision import VisionSettings, estimate
from drivers.base import Frame, Region
from simulators.camera import SimulatedCamera
from simulators.twin.channel import Channel
from simulators.twin.materials import fluid
from simulators.twin.presets import printed_swimmer
from simulators.twin.twin import Twin, TwinConfig, axis_angle_quaternion

SETTINGS = VisionSettings(xy=Region(0, 0, 575, 284), xz=Region(0, 475, 575, 264))
CONFIG = TwinConfig(swimmer=printed_swimmer(), fluid=fluid("glycerol"), channel=Channel(1.5e-3))
START_M = np.array([8e-3, 1e-4, -1e-4])


def posed(k: int, position_m: np.ndarray) -> Frame:
    """Frame k: the swimmer at `position_m`, turned 0.7 rad a frame about its axis (as it
    spins at 3.3 Hz seen at 30 fps), with the camera's noise (seeded by k)."""
    twin = Twin(
        CONFIG, position_m=position_m, orientation=axis_angle_quaternion([1, 0, 0], 0.7 * k)
    )
    camera = SimulatedCamera(twin, fps=1e6, exposure_us=0.5, seed=k)  # 1 µs a frame: it stays put
    camera.open()
    return camera.grab()


def test_the_tracker_gives_the_whole_regions_position_in_every_frame():
    tracker = Tracker(SETTINGS)
    drift_m = np.array([3e-5, 4e-6, -3e-6])  # a pixel along the channel a frame, and across
    for k in range(40):
        frame = posed(k, START_M + k * drift_m)
        ours, whole = tracker.estimate(frame), estimate(frame, SETTINGS)
        assert whole.found
        assert ours.found
        np.testing.assert_allclose(ours.position_mm, whole.position_mm, atol=1e-9)
        assert ours.x_disagreement_mm == pytest.approx(whole.x_disagreement_mm, abs=1e-12)
    assert tracker.whole_region_searches == 2  # the first frame, one per view


def test_a_swimmer_that_jumps_or_leaves_is_searched_for_in_the_whole_region():
    tracker = Tracker(SETTINGS)
    jumped = START_M + np.array([3e-3, 0.0, 0.0])  # 3 mm up the channel: beyond the window
    gone = np.array([-5e-3, 0.0, 0.0])  # out of view
    poses = [START_M, START_M, jumped, jumped, gone, gone, START_M, START_M]
    seen = [tracker.estimate(posed(k, p)) for k, p in enumerate(poses)]
    assert [s.found for s in seen] == [True] * 4 + [False] * 2 + [True] * 2
    assert seen[2].x_mm - seen[1].x_mm == pytest.approx(3.0, abs=0.05)
    assert seen[7].x_mm == pytest.approx(seen[0].x_mm, abs=0.01)
    # per view: the first frame, the jump, both frames out of view, the return
    assert tracker.whole_region_searches == 2 * 5
