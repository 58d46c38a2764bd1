"""Which view moved, from each view's x over time, against closed-form courses."""

import pytest

from app.loop.view_check import ViewCheck
from app.loop.vision import Estimate

FPS = 30.0
LIMIT_MM = 0.5


def seen(k: int, x_xy: float, x_xz: float) -> Estimate:
    d = x_xy - x_xz
    flag = "views_disagree" if abs(d) > LIMIT_MM else None
    x = None if flag else 0.5 * (x_xy + x_xz)
    return Estimate(
        k, k / FPS, x, None if flag else 0.0, None if flag else 0.0, True, True, d, 1.0, 1.0,
        flag=flag, x_xy_mm=x_xy, x_xz_mm=x_xz,
    )  # fmt: skip


def events(courses) -> list:
    check = ViewCheck(alarm_s=1.0)
    return [e for k in range(90) if (e := check.update(seen(k, *courses(k / FPS))))]


@pytest.mark.parametrize("view", ["xy", "xz"])
def test_the_view_that_jumped_is_named_though_the_swimmer_moves_fast(view):
    """10 mm/s up the channel (0.33 mm a frame, more than half the jump): the jumping view is
    the one off the swimmer's course, not the one that moved the most."""

    def courses(t):
        x = 8.0 + 10.0 * t
        jump = -0.6 if t >= 1.0 else 0.0
        return (x + jump, x) if view == "xy" else (x, x + jump)

    (alarm,) = events(courses)
    kind, detail = alarm
    assert kind == "views_disagree"
    assert detail["view_moved"] == view
    assert detail["moved_mm"] == pytest.approx(-0.6, abs=1e-9)
    assert detail["for_s"] == pytest.approx(1.0, abs=1.5 / FPS)


def test_a_disagreement_both_views_share_names_neither_and_the_end_is_told():
    def courses(t):
        split = 0.3 if 1.0 <= t < 2.5 else 0.0  # each view 0.3 mm off, opposite ways
        return 8.0 + split, 8.0 - split

    alarm, agreed = events(courses)
    assert alarm[0] == "views_disagree"
    assert alarm[1]["view_moved"] is None
    assert agreed[0] == "views_agree"
