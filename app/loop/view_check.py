"""The two views held against each other over time: which one moved when they disagree.

A frame whose views disagree on x beyond the limit gives no position (`vision.combine` flags
it), and the loop holds on it. A disagreement that lasts is a fault of the optics or of the
vision in one view — the mirror knocked, a view that took something else for the swimmer, a
view that lost part of it — so once it has lasted `alarm_s`, one event says so and names the
view whose x moved from where the two last agreed (the other stayed with the swimmer), and
another when they agree again.
"""

from __future__ import annotations

from typing import Any

from app.loop.vision import Estimate

ONSET_S = 0.2  # the last agreeing frame at most this long before the first disagreeing one


class ViewCheck:
    def __init__(self, alarm_s: float) -> None:
        self.alarm_s = alarm_s
        self._agreed: list[tuple[float, float, float]] = []  # the last two: t, x seen by each
        self._onset: tuple[float, dict[str, Any]] | None = None  # t, and what moved at the start
        self._alarmed = False

    def update(self, seen: Estimate) -> tuple[str, dict[str, Any]] | None:
        """An event (kind, detail) when a disagreement has lasted, or has ended after one."""
        if seen.x_xy_mm is None or seen.x_xz_mm is None:
            return None  # a view saw nothing: nothing to compare, the disagreement goes on
        if seen.flag != "views_disagree":
            self._agreed = [*self._agreed[-1:], (seen.time_s, seen.x_xy_mm, seen.x_xz_mm)]
            self._onset = None
            if self._alarmed:
                self._alarmed = False
                return "views_agree", {"x_disagreement_mm": seen.x_disagreement_mm}
            return None
        if self._onset is None:
            self._onset = (seen.time_s, self._moved(seen))
        began_s, moved = self._onset
        lasted_s = seen.time_s - began_s
        if self._alarmed or lasted_s < self.alarm_s:
            return None
        self._alarmed = True
        return "views_disagree", {
            "x_disagreement_mm": seen.x_disagreement_mm, "for_s": lasted_s, **moved,
        }  # fmt: skip

    def _moved(self, seen: Estimate) -> dict[str, Any]:
        """Which view's x left the swimmer's course at the disagreement's first frame."""
        none = {"view_moved": None, "moved_mm": None}
        if not self._agreed or seen.time_s - self._agreed[-1][0] > ONSET_S:
            return none
        assert seen.x_xy_mm is not None
        assert seen.x_xz_mm is not None
        t1, xy1, xz1 = self._agreed[-1]
        speed = 0.0
        if len(self._agreed) == 2 and t1 > self._agreed[0][0]:
            t0, xy0, xz0 = self._agreed[0]
            speed = 0.5 * ((xy1 - xy0) + (xz1 - xz0)) / (t1 - t0)
        course = speed * (seen.time_s - t1)
        moved = {"xy": seen.x_xy_mm - xy1 - course, "xz": seen.x_xz_mm - xz1 - course}
        view, other = sorted(moved, key=lambda v: -abs(moved[v]))
        if abs(moved[view]) < 2.0 * abs(moved[other]):
            return none
        return {"view_moved": view, "moved_mm": moved[view]}
