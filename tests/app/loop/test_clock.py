"""The pacing a served rig in virtual time runs with: a frame period of wall time per frame
while idle, none while it works, and never late (sleeps recorded, not timed)."""

import pytest

from app.loop import clock
from app.loop.clock import IdlePace

PERIOD_S = 1 / 30


def test_idle_frames_wait_their_period_and_busy_ones_none(monkeypatch):
    slept: list[float] = []
    monkeypatch.setattr(clock.time, "sleep", slept.append)
    idle = [True]
    pace = IdlePace(lambda: idle[0])
    lateness = [pace(k * PERIOD_S) for k in range(1, 4)]  # the first has no period before it
    assert slept == pytest.approx([PERIOD_S, PERIOD_S])
    idle[0] = False  # INITIALIZE, START, a campaign: as fast as the CPU allows
    lateness += [pace(k * PERIOD_S) for k in range(4, 10)]
    assert len(slept) == 2
    idle[0] = True
    lateness.append(pace(10 * PERIOD_S))
    assert slept == pytest.approx([PERIOD_S] * 3)
    assert lateness == [0.0] * 10  # a virtual-time frame is never late: none lost, none waiting
