"""The engine driven through its real inputs (commands) on the simulated rig, in virtual time."""

import threading

import pytest

from app.config import AcousticConfig, DriveConfig, RigConfig
from app.limits import LimitViolationError
from app.loop.commands import (
    AcousticOff,
    AcousticOn,
    Configure,
    EmergencyStop,
    Initialize,
    Reset,
    Start,
    Stop,
)
from app.loop.control import FixedTarget
from app.loop.engine import Engine
from app.loop.modes import Mode, TransitionRefusedError
from app.loop.telemetry import Event
from app.rig import assemble
from simulators.coil_output import CoilFault


@pytest.fixture
def engine():
    with assemble(RigConfig()) as rig:
        yield Engine(rig)


def record(engine):
    events = []
    engine.subscribe(lambda m: events.append(m) if isinstance(m, Event) else None)
    return events


def test_a_transition_the_table_does_not_allow_is_refused_with_the_mode(engine):
    events = record(engine)
    refused = engine.submit(AcousticOn())
    engine.step()
    with pytest.raises(TransitionRefusedError) as error:
        refused.result(timeout=0)
    assert error.value.mode == Mode.IDLE
    assert engine.mode == Mode.IDLE
    assert events[-1].kind == "command_refused"


def test_commands_apply_at_the_next_frame_and_events_carry_it(engine):
    events = record(engine)
    for _ in range(3):
        engine.step()
    started = engine.submit(Start())
    assert engine.mode == Mode.IDLE  # nothing happens between frames
    snapshot = engine.step()
    assert started.result(timeout=0) == Mode.START
    assert snapshot.mode == Mode.START
    (event,) = [e for e in events if e.kind == "mode"]
    assert event.frame == snapshot.frame == 3
    assert event.detail == {"previous": "IDLE", "mode": "START", "reason": "start"}


def test_start_holds_the_swimmer_where_it_is_and_drives_the_coils(engine):
    engine.submit(Start())
    first = engine.step()
    for _ in range(10):
        last = engine.step()
    assert last.target_mm == pytest.approx(first.estimate.position_mm)
    assert not last.coil_waveform.is_zero
    assert last.field_command.frequency_hz == pytest.approx(-1.97)  # pusher, right-handed: ω < 0
    assert engine.rig.coils.waveform == last.coil_waveform


def test_settings_beyond_a_limit_are_refused_and_nothing_changes(engine):
    before = engine.config
    too_strong = Configure(drive=DriveConfig(field_mt=9.9))  # × √(1 + tan² 10°) > 10 mT
    too_loud = Configure(acoustic=AcousticConfig(amplitude_vpp=0.5, burst=None))
    futures = [engine.submit(too_strong), engine.submit(too_loud)]
    engine.step()
    for future in futures:
        with pytest.raises(LimitViolationError):
            future.result(timeout=0)
    assert engine.config == before
    accepted = engine.submit(Configure(drive=DriveConfig(field_mt=4.0)))
    engine.step()
    accepted.result(timeout=0)
    assert engine.config.drive.field_mt == 4.0


def test_targets_outside_the_channel_or_the_view_are_refused(engine):
    for target in ((9.0, 1.6, 0.0), (25.0, 0.0, 0.0), (-1.0, 0.0, 0.0)):
        future = engine.submit(Initialize(FixedTarget(target)))
        engine.step()
        with pytest.raises(ValueError, match=r"channel|view"):
            future.result(timeout=0)
    assert engine.mode == Mode.IDLE


def test_acoustic_switches_the_generator_and_the_twins_field(engine):
    generator = engine.rig.simulated_generator
    engine.submit(Start())
    engine.step()
    engine.submit(AcousticOn())
    snapshot = engine.step()
    assert snapshot.mode == Mode.ACOUSTIC
    assert generator.output.output_on
    assert generator.output.frequency_hz == pytest.approx(3.5e6)
    assert generator.output.vpp_into(50.0) == pytest.approx(0.1)
    assert generator.output.burst_on
    assert generator.output.burst_cycles == 5
    engine.step()  # the twin takes the transducer's state before each frame
    assert engine.rig.twin.acoustic is not None
    engine.submit(AcousticOff())
    assert engine.step().mode == Mode.START
    assert not generator.output.output_on
    engine.step()
    assert engine.rig.twin.acoustic is None


def test_initialize_that_times_out_returns_to_idle(engine):
    events = record(engine)
    engine.submit(Initialize(FixedTarget((15.0, 0.0, 0.0)), timeout_s=0.5))
    for _ in range(20):
        engine.step()
    assert engine.mode == Mode.IDLE
    assert [e.detail["reason"] for e in events if e.kind == "mode"] == [
        "initialize",
        "initialize timed out",
    ]
    assert engine.rig.coils.waveform.is_zero


def test_fault_is_latched_until_reset(engine):
    engine.submit(Start())
    engine.step()
    engine.rig.camera.freeze()
    snapshot = engine.step()
    assert snapshot.mode == Mode.FAULT
    assert "camera" in snapshot.fault
    assert engine.rig.coils.waveform.is_zero
    engine.rig.camera.restore()
    stop = engine.submit(Stop())
    refused = engine.submit(Start())
    engine.step()
    assert stop.result(timeout=0) == Mode.FAULT  # stop is accepted; the fault stays
    with pytest.raises(TransitionRefusedError):
        refused.result(timeout=0)
    engine.submit(Reset())
    snapshot = engine.step()
    assert snapshot.mode == Mode.IDLE
    assert snapshot.fault is None


def test_run_in_its_own_thread_obeys_commands_and_leaves_outputs_off(engine):
    thread = threading.Thread(target=engine.run)
    thread.start()
    try:
        assert engine.submit(Start()).result(timeout=30) == Mode.START
        assert engine.submit(Stop()).result(timeout=30) == Mode.IDLE
        assert engine.submit(Start()).result(timeout=30) == Mode.START
    finally:
        engine.shutdown()
        thread.join(timeout=30)
    assert not thread.is_alive()
    assert engine.rig.coils.waveform.is_zero
    assert not engine.rig.simulated_generator.output.output_on


def test_a_swimmer_never_found_faults_after_the_acquisition_time():
    config = RigConfig.model_validate(
        {"swimmer": {"start_mm": (30.0, 0.0, 0.0)}, "engine": {"acquire_s": 1.0}}
    )  # above the view
    with assemble(config) as rig:
        engine = Engine(rig)
        engine.submit(Start())
        first = engine.step()
        assert first.mode == Mode.START
        assert not first.coil_waveform.is_zero  # the hover field, to align it meanwhile
        snapshots = [engine.step() for _ in range(40)]
    faulted = next(s for s in snapshots if s.mode == Mode.FAULT)
    assert "found no swimmer in 1" in faulted.fault
    assert faulted.time_s - first.time_s == pytest.approx(1.0, abs=0.1)


def fails_with(smoothing_px: float):
    """The real vision, except that it raises under one setting (a setting that breaks it)."""
    from app.loop import vision

    def estimate(frame, settings):
        if settings.pipeline.smoothing_px == smoothing_px:
            raise RuntimeError("the pipeline broke")
        return vision.estimate(frame, settings)

    return estimate


def test_a_vision_setting_is_proven_on_the_latest_frame_before_it_is_taken(engine, monkeypatch):
    monkeypatch.setattr("app.loop.engine.estimate", fails_with(7.0))
    engine.step()
    before = engine.config.vision
    broken = before.model_copy(update={"smoothing_px": 7.0})
    future = engine.submit(Configure(vision=broken))
    engine.step()
    with pytest.raises(ValueError, match="fail on the latest frame"):
        future.result(timeout=0)
    assert engine.config.vision == before
    assert engine.step().mode == Mode.IDLE  # and the loop goes on


def test_a_setting_that_breaks_the_next_steps_is_rolled_back_into_a_fault(engine, monkeypatch):
    from app.loop.tracking import Tracker

    engine.submit(Start())
    engine.step()
    proven_on = engine.frame + 1  # the next step's frame: the new setting is proven on it
    tracked = Tracker.estimate

    def estimate(tracker, frame):  # the setting works on that frame, then breaks the pipeline
        if tracker.settings.pipeline.smoothing_px == 1.0 and frame.number > proven_on:
            raise RuntimeError("the pipeline broke")
        return tracked(tracker, frame)

    monkeypatch.setattr(Tracker, "estimate", estimate)
    good = engine.config.vision
    events = record(engine)
    taken = engine.submit(Configure(vision=good.model_copy(update={"smoothing_px": 1.0})))
    engine.step()
    assert taken.result(timeout=0) == Mode.START
    stop = engine.submit(Stop())
    assert engine.step().mode == Mode.FAULT  # the step fails: FAULT, outputs off
    assert stop.result(timeout=0) == Mode.FAULT  # the command applied all the same
    assert "internal error" in engine.fault
    assert engine.config.vision == good  # the last good settings are back
    assert any(e.kind == "setting_restored" for e in events)
    reset = engine.submit(Reset())
    assert engine.step().mode == Mode.IDLE
    assert reset.result(timeout=0) == Mode.IDLE
    assert engine.rig.coils.waveform.is_zero


def test_a_generator_switched_on_behind_the_engines_back_is_a_fault_in_any_mode(engine):
    generator = engine.rig.simulated_generator
    for command in ("BURS:STAT OFF", "VOLT 1", "OUTP ON"):  # its front panel, another program
        generator.execute(command)
    snapshots = [engine.step() for _ in range(31)]  # read back once a second
    assert snapshots[-1].mode == Mode.FAULT
    assert "output is on in IDLE" in engine.fault
    assert not generator.output.output_on  # and it is off again


def test_a_coil_output_that_stops_by_itself_is_a_fault_in_idle_too(engine):
    engine.rig.simulated_coils.inject(CoilFault.DISCONNECT)  # nothing writes to it in IDLE
    snapshots = [engine.step() for _ in range(31)]  # looked at once a second
    assert snapshots[-1].mode == Mode.FAULT
    assert "coil output stopped" in engine.fault


def test_a_waveform_changed_behind_the_engines_back_in_acoustic_is_a_fault(engine):
    engine.submit(Start())
    engine.step()
    engine.submit(AcousticOn())
    engine.step()
    assert engine.mode == Mode.ACOUSTIC
    engine.rig.simulated_generator.execute("VOLT 0.2")
    snapshots = [engine.step() for _ in range(31)]
    assert snapshots[-1].mode == Mode.FAULT
    assert "waveform changed by itself" in engine.fault
    assert not engine.rig.simulated_generator.output.output_on


@pytest.mark.parametrize("command", ["FUNC SQU", "BURS:MODE GAT;:BURS:STAT ON", "OUTP:LOAD INF"])
def test_a_setting_of_the_known_state_changed_in_acoustic_is_a_fault(engine, command):
    """The amplitude, frequency and output still read back as set: before, ACOUSTIC went on."""
    engine.submit(Start())
    engine.step()
    engine.submit(AcousticOn())
    engine.step()
    assert engine.mode == Mode.ACOUSTIC
    engine.rig.simulated_generator.execute(command)
    snapshots = [engine.step() for _ in range(31)]
    assert snapshots[-1].mode == Mode.FAULT
    assert "behind helixlab's back" in engine.fault
    assert not engine.rig.simulated_generator.output.output_on


def test_in_fault_a_generator_switched_on_goes_off_again_and_the_first_cause_stays(engine):
    engine.submit(EmergencyStop("test"))
    engine.step()
    assert engine.fault == "emergency stop by test"
    generator = engine.rig.simulated_generator
    for command in ("BURS:STAT OFF", "VOLT 1", "OUTP ON"):
        generator.execute(command)
    snapshots = [engine.step() for _ in range(31)]  # read back once a second
    assert snapshots[-1].mode == Mode.FAULT
    assert not generator.output.output_on
    assert engine.fault == "emergency stop by test"


class Stall:
    """A pace for the simulated camera: on time, but at `at_frame` the reader is `frames`
    frames late (a stall), and catches up a frame at each grab; `always` late by that much."""

    def __init__(self, fps: float, at_frame: int, frames: float, always: bool = False) -> None:
        self.period_s, self.at_frame, self.frames, self.always = 1.0 / fps, at_frame, frames, always
        self.grabs = 0

    def __call__(self, due_s: float) -> float:
        self.grabs += 1
        behind = self.frames - (0 if self.always else max(0, self.grabs - self.at_frame))
        return max(0.0, behind) * self.period_s if self.grabs >= self.at_frame else 0.0


def steered_frames(pace: Stall, frames: int) -> list[tuple[int, bool]]:
    """(frames behind, whether a coil command was written) for each frame in START."""
    with assemble(RigConfig(), pace=pace) as rig:
        engine = Engine(rig)
        engine.submit(Start())
        engine.step()
        written = []
        apply = rig.coils.apply
        rig.coils.apply = lambda waveform: (written.append(engine.frame), apply(waveform))
        seen = []
        for _ in range(frames):
            snapshot = engine.step()
            assert snapshot.error_mm is not None  # tracked, whether steered or not
            seen.append((snapshot.frames_behind, snapshot.frame in written))
    return seen


def test_after_a_stall_the_loop_records_the_frames_waiting_and_steers_on_the_newest():
    """Four frames waiting after a stall (the camera keeps every frame, oldest first): each is
    tracked and recorded, and the coils keep their command until the newest (grabbed one by
    one, they were steered on frames up to 4 frames old)."""
    seen = steered_frames(Stall(RigConfig().camera.fps, at_frame=6, frames=4.5), frames=14)
    assert [behind for behind, _ in seen[4:9]] == [4, 3, 2, 1, 0]
    assert [written for _, written in seen[4:9]] == [False, False, False, False, True]
    assert all(written for behind, written in seen if behind == 0)


def test_a_loop_that_stays_behind_steers_on_what_it_has():
    """Two frames waiting, frame after frame (a loop slower than the camera): waiting for the
    newest would never steer; it steers on every one after the first (which Start took)."""
    seen = steered_frames(Stall(RigConfig().camera.fps, at_frame=1, frames=2.5, always=True), 40)
    assert all(behind == 2 for behind, _ in seen)
    assert all(written for _, written in seen)


def test_a_knocked_mirror_is_flagged_held_and_named_in_an_event(engine):
    """The x–z view's picture moves 20 px (0.63 mm) along the channel: each frame is flagged
    and gives no position, the loop holds (then faults, saying why), and once it has lasted
    the configured second an event names the view that moved and by how much."""
    events = record(engine)
    engine.submit(Start())
    for _ in range(10):
        engine.step()
    assert engine.last.estimate.found
    engine.rig.simulated_camera.knock_mirror(20)
    snapshots = [engine.step() for _ in range(45)]  # 1.5 s at 30 fps
    assert all(s.estimate.flag == "views_disagree" for s in snapshots)
    assert all(s.estimate.position_mm is None for s in snapshots)
    assert "the two views disagree on x" in snapshots[-1].fault
    (alarm,) = [e for e in events if e.kind == "views_disagree"]
    assert alarm.detail["view_moved"] == "xz"
    assert alarm.detail["moved_mm"] == pytest.approx(20 * 0.0317, abs=0.02)
    assert 1.0 <= alarm.detail["for_s"] < 1.1
    engine.rig.simulated_camera.restore()
    engine.step()
    assert [e.kind for e in events].count("views_agree") == 1
