"""FOLLOW's reference against hand-worked paths: where it is at each time, when it moves on."""

import math

import pytest

from app.config import RigConfig
from app.loop.path import Path, PathFollower, Waypoint

REACHED = 3  # consecutive updates within the threshold


def follower(path: Path) -> PathFollower:
    return PathFollower(path, REACHED, start_s=0.0)


def hold(f: PathFollower, time_s: float, error_mm=(0.0, 0.0, 0.0), updates: int = REACHED):
    """`updates` updates at `time_s` with this error; what the last returned."""
    reached = None
    for _ in range(updates):
        reached = f.update(time_s, error_mm)
    return reached


def test_without_a_speed_each_waypoint_is_the_target_until_reached_and_dwelt_at():
    a, b = (5.0, 0.0, 0.0), (8.0, 0.4, 0.0)
    f = follower(Path((Waypoint(a, 0.1, dwell_s=2.0), Waypoint(b, 0.2))))
    assert f.at(0.0) == a
    assert hold(f, 1.0, (0.15, 0.0, 0.0)) is None  # outside 0.1 on x: not reached
    assert hold(f, 1.0, (0.05, -0.05, 0.05), updates=REACHED - 1) is None
    assert f.update(1.0, (0.05, -0.05, 0.05)) == 0  # the third in a row
    assert f.at(2.9) == a
    assert f.progress(2.9).dwelling  # dwelling 2 s
    assert f.update(3.0, (0.0, 0.0, 0.0)) is None
    assert f.at(3.0) == b
    assert f.threshold_mm == 0.2
    assert f.progress(3.0).along_mm == pytest.approx(math.dist(a, b))  # jumped there
    assert hold(f, 4.0, (0.19, 0.0, 0.0)) == 1
    assert f.finished


def test_with_a_speed_the_reference_moves_along_each_leg_and_waits_at_its_end():
    a, b = (5.0, 0.0, 0.0), (9.0, 0.0, 0.3)  # a leg of 4.011 mm
    f = follower(Path((Waypoint(a, 0.1), Waypoint(b, 0.1)), speed_mm_s=0.5))
    assert hold(f, 1.0) == 0  # the first waypoint, reached at 1 s (no dwell): the leg starts
    leg_mm = math.dist(a, b)
    for elapsed_s in (0.0, 2.0, 6.0):
        expected = [p + 0.5 * elapsed_s / leg_mm * (q - p) for p, q in zip(a, b, strict=True)]
        assert f.at(1.0 + elapsed_s) == pytest.approx(expected)
        assert f.progress(1.0 + elapsed_s).along_mm == pytest.approx(0.5 * elapsed_s)
    late_s = 1.0 + leg_mm / 0.5 + 5.0
    assert f.at(late_s) == pytest.approx(b)
    f.update(late_s, (0.3, 0.0, 0.0))  # the swimmer lags: the path waits for it
    assert not f.finished
    assert f.at(late_s + 10.0) == pytest.approx(b)
    assert hold(f, late_s + 10.0) == 1
    assert f.finished


def test_a_waypoint_is_not_reached_before_the_reference_arrives_there():
    a, b = (5.0, 0.0, 0.0), (7.0, 0.0, 0.0)
    f = follower(Path((Waypoint(a, 0.1), Waypoint(b, 0.1)), speed_mm_s=1.0))
    hold(f, 0.0)
    assert hold(f, 1.0) is None  # halfway along, on the reference: not b yet
    assert f.progress(1.0).waypoint == 1
    assert not f.finished


def test_the_path_is_checked_waypoint_by_waypoint_against_the_channel_and_the_view():
    config = RigConfig()  # a 3 mm channel; x from −0.5 to 17.7 mm in view
    inside = Waypoint((8.0, 0.0, 0.0), 0.1)
    Path((inside, Waypoint((12.0, 1.4, 0.0), 0.1))).check(config)
    with pytest.raises(ValueError, match=r"waypoint 2 of 3: .* not inside the 3 mm channel"):
        Path((inside, Waypoint((9.0, 1.2, 1.2), 0.1), inside)).check(config)
    with pytest.raises(ValueError, match=r"waypoint 1 of 2: target x 30 mm is outside the view"):
        Path((Waypoint((30.0, 0.0, 0.0), 0.1), inside)).check(config)


def test_a_path_crosses_the_protocol_and_back_unchanged():
    path = Path((Waypoint((5.0, 0.1, -0.2), 0.05, 1.5), Waypoint((6.0, 0.0, 0.0), 0.1)), 0.25)
    data = path.as_json()
    assert data["length_mm"] == pytest.approx(math.dist((5.0, 0.1, -0.2), (6.0, 0.0, 0.0)))
    assert Path.from_json(data) == path
