"""The live numbers against the twin's own truths: its centre of mass's velocity while hovering,
and the velocity change its mobility and the radiation force predict in ACOUSTIC."""

import numpy as np
import pytest

from app.config import RigConfig
from app.loop.commands import AcousticOn, Start
from app.loop.engine import Engine
from app.rig import assemble, twin_config
from app.rig_process.live_numbers import numbers
from simulators.twin.acoustics import AcousticField
from simulators.twin.twin import Twin
from tests.scenarios.test_closed_loop import ACOUSTIC_RIG, hover_rate_hz

FPS = 30.0


def frames_of(snapshots) -> list[tuple[float, float, float, str]]:
    """As `LiveNumbers` keeps them."""
    return [
        (
            s.time_s,
            s.estimate.x_mm if s.estimate.found else float("nan"),
            abs(s.field_command.frequency_hz),
            s.mode.value,
        )
        for s in snapshots
    ]


@pytest.fixture(scope="module")
def acoustic_run():
    """START for 6 s, then ACOUSTIC for 6 s, on a rig whose hover rate is the twin's own."""
    config = RigConfig.model_validate(ACOUSTIC_RIG)
    f_hover = hover_rate_hz(config)
    config = RigConfig.model_validate(
        ACOUSTIC_RIG | {"drive": {"f_hover_hz": f_hover, "f_up_hz": f_hover + 5}}
    )
    with assemble(config) as rig:
        engine = Engine(rig)
        engine.submit(Start())
        snapshots = [engine.step() for _ in range(round(6 * FPS))]
        engine.submit(AcousticOn())
        snapshots += [engine.step() for _ in range(round(6 * FPS))]
        pose = rig.twin.state
    return config, snapshots, pose


def test_hovering_the_velocity_of_the_last_seconds_holds_the_twins_own(acoustic_run):
    config, snapshots, _ = acoustic_run
    hovering = snapshots[: round(6 * FPS)]
    live = numbers(frames_of(hovering), config)
    assert live["mode"] == "START"
    assert live["acoustic"] is None
    velocity = live["velocity"]
    assert velocity["to_s"] - velocity["from_s"] == pytest.approx(4.0, abs=0.6)  # the last 4 s
    late = [s for s in hovering if s.time_s >= velocity["from_s"]]
    t = np.array([s.time_s for s in late])
    truth_mm_s = np.polyfit(t, [s.truth_com_mm[0] for s in late], 1)[0]
    assert abs(velocity["mean_mm_s"] - truth_mm_s) <= max(velocity["ci95_mm_s"], 0.01)
    assert velocity["ci95_mm_s"] < 0.05


def test_in_acoustic_the_velocity_change_and_its_force_are_those_the_twin_predicts(acoustic_run):
    config, snapshots, pose = acoustic_run
    live = numbers(frames_of(snapshots), config)
    assert live["mode"] == "ACOUSTIC"
    acoustic = live["acoustic"]
    assert acoustic["since_s"] == pytest.approx(6.0, abs=0.1)
    # independent: U = M·F, the twin's mobility times the radiation force at the pose, from
    # the documented chain, 0.09 Vpp × 10^(55/20) × 3.25 kPa/V
    probe = Twin(twin_config(config), position_m=pose.position_m, orientation=pose.orientation)
    still, _ = probe.velocities()
    probe.set_acoustic(AcousticField(3.5e6, 0.09 * 10 ** (55 / 20) * 3.25e3, "travelling"))
    pushed, _ = probe.velocities()
    predicted_mm_s = (pushed - still)[0] * 1e3
    assert acoustic["delta_v_mm_s"] == pytest.approx(predicted_mm_s, rel=0.15)
    assert 0 < acoustic["delta_v_ci95_mm_s"] < 0.2 * predicted_mm_s
    ratio = acoustic["force_measured_n"] / acoustic["force_predicted_n"]
    assert ratio == pytest.approx(1.0, abs=0.2)
    assert acoustic["force_measured_ci95_n"] / acoustic["force_measured_n"] == pytest.approx(
        acoustic["delta_v_ci95_mm_s"] / acoustic["delta_v_mm_s"]
    )


def test_too_short_a_window_says_why_and_outside_hovering_there_is_nothing(acoustic_run):
    config, snapshots, _ = acoustic_run
    live = numbers(frames_of(snapshots[:30]), config)  # one second of START
    assert live["velocity"]["mean_mm_s"] is None
    assert "shorter than 4 blocks" in live["velocity"]["why_not"]
    idle = [(0.0, 5.0, 0.0, "IDLE"), (0.033, 5.0, 0.0, "IDLE")]
    assert numbers(idle, config) == {}


def test_the_first_frames_of_a_mode_say_there_are_none_yet(acoustic_run):
    """A window with no frame in it yet (ACOUSTIC just on, its first block skipped) is said in
    words, not computed from an empty slice (numpy's RuntimeWarning is an error here)."""
    config, snapshots, _ = acoustic_run
    live = numbers(frames_of(snapshots[: round(6 * FPS) + 1]), config)
    assert live["mode"] == "ACOUSTIC"
    assert live["velocity"]["why_not"] == "no frames"
    assert live["acoustic"]["during"]["why_not"] == "no frames"
    assert live["acoustic"]["before"]["mean_mm_s"] is not None  # six seconds of START
