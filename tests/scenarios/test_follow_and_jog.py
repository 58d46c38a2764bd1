"""FOLLOW and JOG closed around the twin in virtual time. Truths: the twin's own centre of mass
and the physics of a tilted rotation axis, never the vision's estimate."""

import math

import numpy as np
import pytest

from app.config import RigConfig
from app.loop.commands import Follow, Jog, Start
from app.loop.engine import Engine
from app.loop.modes import Mode
from app.loop.path import Path, Waypoint
from app.loop.telemetry import Event
from app.rig import assemble

FPS = 30.0


def events_of(engine: Engine) -> list[Event]:
    events: list[Event] = []
    engine.subscribe(lambda m: events.append(m) if isinstance(m, Event) else None)
    return events


def run_while(engine: Engine, mode: Mode, limit_s: float) -> list:
    snapshots = [engine.step()]
    while snapshots[-1].mode == mode and len(snapshots) < limit_s * FPS:
        snapshots.append(engine.step())
    return snapshots


def lateral_rms_mm(snapshots) -> float:
    """RMS of the twin's centre of mass from the reference, across the channel (y, z)."""
    off = [np.subtract(s.truth_com_mm[1:], s.target_mm[1:]) for s in snapshots]
    return float(np.sqrt(np.mean(np.sum(np.square(off), axis=1))))


def test_a_five_waypoint_path_in_a_swirling_channel_is_followed_to_its_end():
    config = RigConfig.model_validate({"channel": {"diameter_mm": 3.0, "swirl_rad_s": 0.3}})
    with assemble(config) as rig:
        engine = Engine(rig)
        events = events_of(engine)
        x0 = engine.step().estimate.x_mm
        corners = [(0, 0, 0), (1, 0.3, 0), (2, 0.3, 0.3), (3, 0, 0.3), (4, 0, 0)]
        waypoints = tuple(Waypoint((x0 + a, b, c), 0.1, dwell_s=0.5) for a, b, c in corners)
        engine.submit(Follow(Path(waypoints, speed_mm_s=0.2), timeout_s=120.0))
        snapshots = run_while(engine, Mode.FOLLOW, limit_s=121.0)[1:]
        hovering = [engine.step() for _ in range(round(2 * FPS))]
    assert snapshots[-1].mode == Mode.START
    reached = [e.detail["waypoint"] for e in events if e.kind == "waypoint_reached"]
    assert reached == [0, 1, 2, 3, 4]
    ended = next(e for e in events if e.detail.get("reason") == "path followed")
    assert ended.detail["time_to_end_s"] < 40.0  # 4.2 mm at 0.2 mm/s and five 0.5 s dwells: 23.4 s
    # measured 0.12 mm, of which the helix's own wobble about its path is most
    assert lateral_rms_mm([s for s in snapshots if s.mode == Mode.FOLLOW]) <= 0.15
    progress = [s.path_progress.along_mm for s in snapshots if s.path_progress is not None]
    assert np.all(np.diff(progress) >= 0)
    assert progress[-1] == pytest.approx(4.176, abs=1e-3)
    # at the end it hovers at the last waypoint, not where the path's last frame left it
    assert hovering[-1].target_mm == waypoints[-1].position_mm
    assert abs(hovering[-1].error_mm[0]) <= 0.15


def test_up_the_channels_axis_at_a_set_speed_the_lateral_error_stays_near_zero():
    """The thesis' chapter 3 experiment: a reference rising along the axis."""
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        x0 = engine.step().estimate.x_mm
        path = Path((Waypoint((x0, 0.0, 0.0), 0.1), Waypoint((x0 + 3.0, 0.0, 0.0), 0.1)), 0.3)
        engine.submit(Follow(path, timeout_s=60.0))
        snapshots = run_while(engine, Mode.FOLLOW, limit_s=61.0)[1:]
    assert snapshots[-1].mode == Mode.START
    rising = [s for s in snapshots if s.path_progress is not None and s.path_progress.waypoint == 1]
    assert lateral_rms_mm(rising) <= 0.1
    com_x = np.array([s.truth_com_mm[0] for s in rising])
    t = np.array([s.time_s for s in rising])
    assert np.polyfit(t, com_x, 1)[0] == pytest.approx(0.3, rel=0.2)  # it rose at the speed set


def test_a_path_leaving_the_channel_is_refused_before_anything_moves():
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        engine.step()
        path = Path((Waypoint((8.0, 0.0, 0.0), 0.1), Waypoint((9.0, 1.6, 0.0), 0.1)))
        refused = engine.submit(Follow(path))
        engine.step()
        with pytest.raises(ValueError, match="waypoint 2 of 2"):
            refused.result(timeout=0)
        assert engine.mode == Mode.IDLE
        assert all(a.amplitude_v == 0.0 for a in rig.coils.waveform.axes)


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def test_a_jog_tilts_the_axis_and_the_swimmer_goes_that_way_until_the_commands_stop():
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        events = events_of(engine)
        clock = FakeClock()
        engine.dead_man.clock = clock
        engine.submit(Start())
        for _ in range(round(2 * FPS)):
            engine.step()
        start = engine.last.truth_com_mm
        drive = engine.config.drive
        for _ in range(round(3 * FPS)):  # the panel resends every frame here: 33 ms apart
            clock.now_s += 1 / FPS
            engine.submit(Jog(drive.f_up_hz, tilt_y_deg=8.0, tilt_z_deg=0.0))
            snapshot = engine.step()
            assert snapshot.mode == Mode.JOG
            assert snapshot.target_mm is None  # by hand: no target shown
        axis = snapshot.field_command.axis
        assert math.degrees(math.atan2(axis[1], axis[0])) == pytest.approx(8.0)
        moved = np.subtract(engine.last.truth_com_mm, start)
        assert moved[0] > 0.5  # rising at f_up
        assert moved[1] > 0.05  # toward +y, the tilt's side
        assert abs(moved[2]) < 0.5 * moved[1]
        clock.now_s += 0.2  # within the dead-man's time: still jogging
        assert engine.step().mode == Mode.JOG
        clock.now_s += 0.1  # 0.3 s without a command: released
        released = engine.step()
        assert released.mode == Mode.START
        for _ in range(round(2 * FPS)):
            held = engine.step()
    mode_events = [e.detail for e in events if e.kind == "mode"]
    assert [m["mode"] for m in mode_events] == ["START", "JOG", "START"]  # one JOG, not 90
    assert mode_events[-1]["reason"] == "jog released: no command for 250 ms"
    assert held.target_mm is not None  # hovering where it was let go
    assert math.dist(held.target_mm, released.estimate.position_mm) < 0.3


@pytest.mark.parametrize(
    ("jog", "refusal"),
    [
        (
            dict(rate_hz=3.0, tilt_y_deg=8.0, tilt_z_deg=8.0),
            "11.2° is beyond the control's maximum, 10°",
        ),
        (dict(rate_hz=9.0), "9 Hz is outside f_down–f_up, 1–5 Hz"),
        (dict(rate_hz=0.5), "0.5 Hz is outside f_down–f_up"),
    ],
)
def test_a_jog_beyond_the_tilt_or_the_rates_is_refused_and_nothing_changes(jog, refusal):
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        engine.step()
        refused = engine.submit(Jog(**jog))
        engine.step()
        with pytest.raises(ValueError, match=refusal):
            refused.result(timeout=0)
        assert engine.mode == Mode.IDLE
        assert all(a.amplitude_v == 0.0 for a in rig.coils.waveform.axes)
