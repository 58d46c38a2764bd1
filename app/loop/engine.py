"""The experiment engine: one frame is one heartbeat of the closed loop.

Each `step()`: grab a frame (in simulation this moves the twin one frame period), estimate the
position, apply the commands that arrived since the last frame (stamped with this frame's
number), run the mode's control and write the outputs, publish a snapshot. The thread that
calls `step()` owns the instruments: either `run()` in the engine's own thread (the server), or
a caller stepping it directly (campaigns in virtual time, which are then deterministic for a
seed). Other threads talk to it only through `submit()`.

Any instrument error or limit violation while running ends in FAULT: coils ramped to zero,
transducer off, the cause latched until a reset. So does tracking lost for longer than the
grace period; until then the last field command holds.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.config import RigConfig
from app.limits import LimitViolationError, generator_settings
from app.loop.commands import (
    TRANSITION_OF,
    Command,
    Configure,
    EmergencyStop,
    ExternalFault,
    Follow,
    Initialize,
    Jog,
    Note,
    Reset,
    Stop,
)
from app.loop.control import (
    FixedTarget,
    Reference,
    SteeringController,
    rotation_rate_hz,
    steering_sign,
)
from app.loop.field import FieldCommand, FieldSynthesis, rotation_frequency_hz
from app.loop.jog import DeadMan, check_jog_rate, check_press, jog_tilt
from app.loop.modes import Mode, TransitionRefusedError, next_mode
from app.loop.path import Path, PathFollower
from app.loop.telemetry import Event, Message, Snapshot, Vector
from app.loop.tracking import Tracker
from app.loop.view_check import ViewCheck
from app.loop.vision import Estimate, VisionSettings, estimate
from app.loop.workspace import check_target
from app.rig import Rig, field_synthesis, vision_settings
from drivers.base import Frame, GeneratorSettings, InstrumentError

log = logging.getLogger(__name__)
MM = 1e-3
STEERING_MODES = (Mode.INITIALIZE, Mode.START, Mode.ACOUSTIC, Mode.FOLLOW, Mode.JOG)
AXIAL_STEERING = (Mode.INITIALIZE, Mode.FOLLOW)  # the rate follows the axial error
GRAB_TIMEOUT_S = 0.2  # a camera that stops is a fault well within the supervisor's patience
_VISION_FLAGS = {  # why the vision gave no position, in a fault's words
    "views_disagree": "the two views disagree on x",
    "ambiguous_xy": "two candidates in the x–y view",
    "ambiguous_xz": "two candidates in the x–z view",
}


class Engine:
    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        config: RigConfig = rig.config
        self._config = config
        self._synthesis: FieldSynthesis = field_synthesis(config)
        self._vision = vision_settings(config)
        self._tracker = Tracker(self._vision)
        self._view_check = ViewCheck(config.vision.disagreement_alarm_s)
        self._period_s = 1.0 / config.camera.fps
        self._commands: queue.SimpleQueue[tuple[Command, Future[Any]]] = queue.SimpleQueue()
        self._subscribers: list[Callable[[Message], None]] = []
        self._stop = threading.Event()
        self.mode = Mode.IDLE
        self.fault: str | None = None
        self.frame = -1
        self.time_s = 0.0
        self._reference: Reference | None = None
        self._follower: PathFollower | None = None  # FOLLOW's reference, as such
        self._jog_field = FieldCommand()  # JOG's, from the operator's last command
        self.dead_man = DeadMan()
        self._jog_press = 0  # the last press a jog was taken from (`app.loop.jog.check_press`)
        self._threshold_mm = config.control.threshold_mm
        self._deadline_s = math.inf
        self._initialized_at_s = 0.0
        self._within = 0  # consecutive updates within the threshold
        self.frames_behind = 0  # newer frames waiting at the camera when this one was grabbed
        self._not_steered = 0  # consecutive frames superseded by a newer one
        self._behind_before = 0  # frames_behind at the last steering-mode frame
        self._last_seen_s = 0.0
        self._acquiring = False
        self._field = FieldCommand()
        self._coils_told = False  # this step has written a field
        self._transducer: GeneratorSettings | None = None
        self._steering = self._new_steering()
        self.last: Snapshot | None = None
        self._latest: Frame | None = None  # the last frame grabbed, to prove vision settings on
        self._good_config = config  # the settings the last whole step ran with
        self._failures, self._logged_at = 0, -math.inf  # failed steps, for a bounded log
        self.steps = 0  # run by `run()`, failed or not: the supervisor's sign of life
        self._stall_at_s = math.inf  # fault injection (engine.stall_after_acoustic_s)
        self._check_limits(config)  # a configuration beyond the limits does not start

    def _check_limits(self, config: RigConfig) -> None:
        synthesis = field_synthesis(config)
        self.rig.coils.limits.check(synthesis.waveform(self._worst_field(config)))
        self.rig.generator.limits.check(generator_settings(config.acoustic))

    # --- other threads ----------------------------------------------------------------------

    def submit(self, command: Command) -> Future[Any]:
        """Queue a command for the next frame; the future says what became of it."""
        done: Future[Any] = Future()
        self._commands.put((command, done))
        return done

    def subscribe(self, receiver: Callable[[Message], None]) -> None:
        self._subscribers = [*self._subscribers, receiver]  # a new list: safe while publishing

    def unsubscribe(self, receiver: Callable[[Message], None]) -> None:
        # ==, not is: a bound method is a new object each time it is looked up
        self._subscribers = [r for r in self._subscribers if r != receiver]

    def run(self) -> None:
        """Step until `shutdown()`; then outputs zero and off."""
        try:
            while not self._stop.is_set():
                try:
                    self.step()
                except Exception as error:  # a bug must not leave the outputs on
                    self._step_failed(error)
                    self._apply_commands()
                    time.sleep(self._period_s)  # a failing step must not spin the CPU
                self.steps += 1
        finally:
            self._safe_outputs()
            self._event("shutdown", transducer="off", coils="zero")

    def _step_failed(self, error: Exception) -> None:
        """A step raised (a bug, a setting that breaks the loop): FAULT, with the settings of
        the last step that ran whole; the log says so once a second at most, with the count."""
        self._failures += 1
        if time.monotonic() - self._logged_at >= 1.0:
            log.error("engine step failed (%d since the last report): %r", self._failures, error)
            self._failures, self._logged_at = 0, time.monotonic()
        if self._config is not self._good_config:
            self._use(self._good_config)
            self._event("setting_restored", reason=f"{error!r}")
        self._enter_fault(f"internal error: {error!r}")

    def shutdown(self) -> None:
        self._stop.set()

    def outputs_off_from_outside(self, reason: str) -> None:
        """Transducer off and coils to zero from another thread, for when the engine's own
        does not answer (wedged): the drivers are called directly, and the record says so."""
        self._safe_outputs()
        self._event("outputs_off", reason=reason, by="outside the engine thread")

    # --- the heartbeat ----------------------------------------------------------------------

    @property
    def config(self) -> RigConfig:
        return self._config

    @property
    def vision(self) -> VisionSettings:
        return self._vision

    def step(self) -> Snapshot:
        """One frame, start to end. Every step tells the coil output something (a field, or
        that nothing changed): the output's dead-man, outside this process, is how a frozen
        engine's last field is taken off the coils."""
        self._coils_told = False
        try:
            return self._step()
        finally:
            if not self._coils_told:
                self._keep_coils_alive()

    def _keep_coils_alive(self) -> None:
        try:
            self.rig.coils.keepalive()
        except InstrumentError as error:  # the output failed by itself (FAULT already says so)
            if self.mode != Mode.FAULT:
                self._enter_fault(f"InstrumentError: {error}")

    def _step(self) -> Snapshot:
        try:
            frame = self.rig.camera.grab(timeout_s=max(GRAB_TIMEOUT_S, 5 * self._period_s))
        except InstrumentError as error:
            self._apply_commands()
            self._enter_fault(f"camera: {error}")
            return self._publish_snapshot(None, None, 0.0, None)
        in_hand = time.perf_counter()
        try:
            self.frames_behind = self.rig.camera.frames_waiting()
        except InstrumentError as error:
            self._apply_commands()
            self._enter_fault(f"camera: {error}")
            return self._publish_snapshot(None, None, 0.0, None)
        self.frame, self.time_s = frame.number, frame.timestamp_s
        self._latest = frame
        in_force = self._config  # what this step runs with (commands may change it below)
        try:
            seen = self._tracker.estimate(frame)
            alarm = self._view_check.update(seen)
            if alarm is not None:
                self._event(alarm[0], **alarm[1])
        except Exception as error:  # commands still apply: STOP, ESTOP, RESET always work
            self._step_failed(error)
            self._apply_commands()
            return self._publish_snapshot(None, None, 0.0, frame.image)
        self._apply_commands()
        error_mm: Vector | None = None
        try:
            error_mm = self._control(seen)
        except (InstrumentError, LimitViolationError) as error:
            self._enter_fault(f"{type(error).__name__}: {error}")
        snapshot = self._publish_snapshot(
            seen, error_mm, time.perf_counter() - in_hand, frame.image
        )
        self._good_config = in_force  # a whole step ran with these settings
        if self.time_s >= self._stall_at_s:
            threading.Event().wait()  # injected: blocked for good, as a deadlock would
        return snapshot

    def _control(self, seen: Estimate) -> Vector | None:
        self._watch_outputs()
        if self.mode == Mode.JOG and self.dead_man.released():
            released_ms = self.dead_man.release_s * 1e3
            self._transition(Mode.START, f"jog released: no command for {released_ms:.0f} ms")
        if self.mode not in STEERING_MODES:
            return None
        position = seen.position_mm
        if position is None:
            engine = self._config.engine
            grace_s = engine.acquire_s if self._acquiring else engine.lost_tracking_grace_s
            if self.time_s - self._last_seen_s > grace_s:
                what = "found no swimmer in" if self._acquiring else "lost tracking for"
                why = f" ({_VISION_FLAGS[seen.flag]})" if seen.flag in _VISION_FLAGS else ""
                self._enter_fault(f"{what} {self.time_s - self._last_seen_s:.3g} s{why}")
            return None  # the last command holds
        self._last_seen_s = self.time_s
        self._acquiring = False
        if self.mode == Mode.JOG:
            self._set_field(self._jog_field)
            return None
        if self._reference is None:  # START without a target: hold where it is
            self._reference = FixedTarget(position)
        target = self._reference.at(self.time_s)
        error = (position[0] - target[0], position[1] - target[1], position[2] - target[2])
        if self._superseded():
            return error  # the last command holds until the newest frame
        drive = self._config.drive
        if self.mode in AXIAL_STEERING:
            rate_hz = rotation_rate_hz(
                error[0],
                self._config.control.axial_gain_per_mm,
                (drive.f_down_hz, drive.f_hover_hz, drive.f_up_hz),
            )
        else:
            rate_hz = drive.f_hover_hz
        tilt_y, tilt_z = self._steering.update((error[1], error[2]), rate_hz)
        self._set_field(self._drive_field(rate_hz, tilt_y, tilt_z))
        if self.mode == Mode.INITIALIZE:
            self._check_reached(error)
        elif self.mode == Mode.FOLLOW and self._follower is not None:
            self._follow(self._follower, error)
        return error

    def _superseded(self) -> bool:
        """Whether this frame is one the loop is catching up through: newer frames wait at the
        camera, and it is the first of them or they are fewer than before (after a stall,
        4, 3, 2, 1 waiting). It is tracked and recorded, and steering waits for the newest,
        which is already there. A loop that stays behind (one waiting, frame after frame)
        steers on what it has; so does one that skipped a whole camera buffer in a row."""
        behind, before = self.frames_behind, self._behind_before
        self._behind_before = behind
        catching_up = behind > 0 and (before == 0 or behind < before)
        if not catching_up or self._not_steered >= self.rig.camera.buffered_frames:
            self._not_steered = 0
            return False
        self._not_steered += 1
        return True

    def _check_reached(self, error: Vector) -> None:
        within = max(abs(e) for e in error) <= self._threshold_mm
        self._within = self._within + 1 if within else 0
        if self._within >= self._config.engine.reached_updates:
            elapsed_s = self.time_s - self._initialized_at_s
            self._transition(Mode.START, "target reached", time_to_target_s=elapsed_s)
        elif self.time_s >= self._deadline_s:
            self._transition(Mode.IDLE, "initialize timed out")

    def _follow(self, follower: PathFollower, error: Vector) -> None:
        reached = follower.update(self.time_s, error)
        if reached is not None:
            self._event(
                "waypoint_reached", waypoint=reached, waypoints=len(follower.path.waypoints)
            )
        if follower.finished:
            last = follower.waypoint
            elapsed_s = self.time_s - self._initialized_at_s
            self._transition(Mode.START, "path followed", time_to_end_s=elapsed_s)
            self._reference, self._threshold_mm = FixedTarget(last.position_mm), last.threshold_mm
        elif self.time_s >= self._deadline_s:
            self._transition(Mode.IDLE, "follow timed out")

    def _drive_field(
        self, rate_hz: float, tilt_y: float = 0.0, tilt_z: float = 0.0
    ) -> FieldCommand:
        """B0 of the presets, turning at `rate_hz` in the presets' sense, the axis tilted."""
        drive = self._config.drive
        handedness = self._config.swimmer.handedness
        head_down = self._config.swimmer.head_down
        frequency_hz = rotation_frequency_hz(rate_hz, drive.direction, handedness, head_down)
        return FieldCommand(drive.field_mt * MM, frequency_hz, tilt_y, tilt_z)

    def _set_field(self, command: FieldCommand) -> None:
        """Written every frame, changed or not: a failed device then reports within a frame."""
        self._coils_told = True
        self.rig.coils.apply(self._synthesis.waveform(command))
        self._field = command

    def _watch_outputs(self) -> None:
        """Once a second, in every mode, the coil output's state and the generator read back:
        a coil output that stopped by itself, a generator output on outside ACOUSTIC (its
        front panel, another program), off in it, a waveform that is not the one set, or any
        setting of the generator's known state changed (the driver's read-back raises), is a
        fault with the outputs off — not a silent experiment (in IDLE nothing else writes)."""
        if self.frame % max(1, round(1.0 / self._period_s)):
            return
        self.rig.coils.check()
        state = self.rig.generator.read_settings()
        expected = self._transducer
        if expected is None:
            if state.output_on:
                raise InstrumentError(
                    f"the function generator's output is on in {self.mode.value} "
                    f"({state.amplitude_vpp:.4g} Vpp at {state.frequency_hz:.6g} Hz), "
                    "set by something other than helixlab"
                )
            return
        if not state.output_on:
            raise InstrumentError("the function generator's output went off by itself")
        if not state.matches(expected):
            raise InstrumentError(
                f"the function generator's waveform changed by itself: {state} instead of "
                f"{expected}"
            )

    # --- commands ---------------------------------------------------------------------------

    def _apply_commands(self) -> None:
        while True:
            try:
                command, done = self._commands.get_nowait()
            except queue.Empty:
                return
            if not done.set_running_or_notify_cancel():
                continue
            try:
                done.set_result(self._apply(command))
            except InstrumentError as error:
                self._enter_fault(f"{type(error).__name__}: {error}")
                done.set_exception(error)
            except (TransitionRefusedError, ValueError) as error:  # incl. limit violations
                self._event("command_refused", command=type(command).__name__, reason=str(error))
                done.set_exception(error)

    def _apply(self, command: Command) -> Mode:
        if isinstance(command, Note):
            self._event(command.kind, **dict(command.detail))
            return self.mode
        if isinstance(command, Configure):
            self._configure(command)
            return self.mode
        if isinstance(command, EmergencyStop):
            self._event("emergency_stop", by=command.by)
            self._enter_fault(f"emergency stop by {command.by}")
            return self.mode
        if isinstance(command, ExternalFault):
            self._enter_fault(command.cause)
            return self.mode
        target = next_mode(self.mode, TRANSITION_OF[type(command)])
        if isinstance(command, Jog):
            press = check_press(self.mode, self._jog_press, command.press)
            check_jog_rate(self._config, command.rate_hz)
            tilt = jog_tilt(self._config, command.tilt_y_deg, command.tilt_z_deg)
            self._jog_press = press  # taken: every check passed
            self._jog_field = self._drive_field(command.rate_hz, *tilt)
            self.dead_man.press()
            if self.mode == Mode.JOG:
                return self.mode  # the same hand's next command: not a transition
        if isinstance(command, Follow):
            self._start_path(command.path, command.timeout_s)
        if isinstance(command, Initialize):
            check_target(self._config, command.target.at(self.time_s))
            threshold = command.threshold_mm
            if threshold is None:
                threshold = self._config.control.threshold_mm
            self._threshold_mm = threshold
            self._reference = command.target
            self._deadline_s = self.time_s + command.timeout_s
            self._initialized_at_s = self.time_s
            self._within = 0
            self._steering.reset()
        if isinstance(command, Reset):
            self.fault = None
        reason = command.reason if isinstance(command, Stop) else type(command).__name__.lower()
        self._transition(target, reason)
        return self.mode

    def _start_path(self, path: Path, timeout_s: float) -> None:
        """Checked whole before anything moves; the path goes into the record."""
        path.check(self._config)
        follower = PathFollower(path, self._config.engine.reached_updates, self.time_s)
        self._event("path", **path.as_json())
        self._follower = self._reference = follower
        self._deadline_s = self.time_s + timeout_s
        self._initialized_at_s = self.time_s
        self._steering.reset()

    @property
    def path(self) -> Path | None:
        """The path FOLLOW steers along, while it does (for the rig's status)."""
        follower = self._follower
        return None if follower is None else follower.path

    def _configure(self, command: Configure) -> None:
        """Check every new setting against the limits first, and prove new vision settings on
        the latest frame; apply all or none."""
        changes: dict[str, Any] = {
            name: value
            for name in ("drive", "control", "vision", "acoustic")
            if (value := getattr(command, name)) is not None
        }
        candidate = self._config.model_copy(update=changes)
        self._check_limits(candidate)
        if "vision" in changes and self._latest is not None:
            try:
                estimate(self._latest, vision_settings(candidate))
            except Exception as error:  # whatever the failure, the setting is refused
                raise ValueError(f"the vision settings fail on the latest frame: {error}") from None
        self._use(candidate)
        self._event("setting", **{name: value.model_dump() for name, value in changes.items()})
        if self.mode == Mode.ACOUSTIC and "acoustic" in changes:
            self._switch_transducer_on()

    def _use(self, config: RigConfig) -> None:
        """Settings in force from now (already checked)."""
        old = self._config
        steering_changed = (config.control, config.drive) != (old.control, old.drive)
        self._synthesis = field_synthesis(config)
        self._vision = vision_settings(config)
        self._tracker = Tracker(self._vision)
        self._view_check = ViewCheck(config.vision.disagreement_alarm_s)
        self._config = config
        if steering_changed:
            self._steering = self._new_steering()

    @staticmethod
    def _worst_field(config: RigConfig) -> FieldCommand:
        """The strongest field the loop may ask for: B0 with the axis at its maximum tilt."""
        tilt = math.tan(math.radians(config.control.max_tilt_deg)) / math.sqrt(2.0)
        rate = max(config.drive.f_down_hz, config.drive.f_hover_hz, config.drive.f_up_hz)
        return FieldCommand(config.drive.field_mt * MM, rate, tilt, tilt)

    def _new_steering(self) -> SteeringController:
        sign = steering_sign(self._config.drive.direction, self._config.swimmer.head_down)
        return SteeringController(self._config.control, self._period_s, sign)

    # --- modes ------------------------------------------------------------------------------

    def _transition(self, target: Mode, reason: str, **detail: Any) -> None:
        previous = self.mode
        self.mode = target
        if target != Mode.FOLLOW:
            self._follower = None
        # by hand there is no target; after it, or a path, hover where it is (a path's end
        # sets its last waypoint after this)
        if target == Mode.JOG or (target == Mode.START and previous in (Mode.FOLLOW, Mode.JOG)):
            self._reference = None
        if target == Mode.IDLE:
            self._reference = None
            self._safe_outputs()
        elif target in STEERING_MODES and previous not in STEERING_MODES:
            self._acquiring = True  # until the first fix, the acquisition grace applies
            self._last_seen_s = self.time_s
            self._steering.reset()
            self._set_field(self._drive_field(self._config.drive.f_hover_hz))  # aligns it
        if previous == Mode.ACOUSTIC and target == Mode.START:
            self.rig.coils.gate_ultrasound(False)
            self.rig.generator.output_off()
            self._transducer = None
        if target == Mode.ACOUSTIC:
            self._switch_transducer_on()
            stall_s = self._config.engine.stall_after_acoustic_s
            if stall_s is not None:
                self._stall_at_s = self.time_s + stall_s
        self._event("mode", previous=previous.value, mode=target.value, reason=reason, **detail)

    def _switch_transducer_on(self) -> None:
        """The ultrasound's gate opened (where the card has one), then the generator set on.
        What the generator read back (on its own resolution) is what later checks expect."""
        self.rig.coils.gate_ultrasound(True)
        self._transducer = self.rig.generator.apply(generator_settings(self._config.acoustic))

    def _enter_fault(self, cause: str) -> None:
        """FAULT with `cause` latched and the outputs off. Already latched, the first cause
        stays and the outputs are switched off again (whatever switched one on: an E-STOP
        must always work, a generator turned on from its front panel goes off)."""
        if self.mode == Mode.FAULT:
            self._safe_outputs()
            return
        log.error("FAULT at frame %d: %s", self.frame, cause)
        previous = self.mode
        self.mode = Mode.FAULT
        self.fault = cause
        self._safe_outputs()
        self._event("fault", previous=previous.value, cause=cause)
        self._event("mode", previous=previous.value, mode=Mode.FAULT.value, reason=cause)

    def _safe_outputs(self) -> None:
        """The ultrasound's gate closed (one write to the card: a hung generator is cut off
        too), the transducer off, then the coils to zero; each tried even if the others
        fail."""
        self._transducer = None
        self._field = FieldCommand()
        for name, action in (
            ("ultrasound gate closed", self._close_gate),
            ("transducer off", self.rig.generator.output_off),
            ("coils to zero", self.rig.coils.zero),
        ):
            try:
                action()
            except Exception as error:  # already failing: the cause is latched elsewhere
                log.error("%s failed: %s", name, error)

    def _close_gate(self) -> None:
        self.rig.coils.gate_ultrasound(False)

    # --- publishing -------------------------------------------------------------------------

    def _event(self, kind: str, **detail: Any) -> None:
        self._publish(Event(self.frame, self.time_s, kind, detail))

    def _publish(self, message: Message) -> None:
        for receiver in self._subscribers:
            receiver(message)

    def _publish_snapshot(
        self,
        seen: Estimate | None,
        error_mm: Vector | None,
        latency_s: float,
        image: NDArray[np.uint8] | None,
    ) -> Snapshot:
        waveform = self.rig.coils.waveform
        gains = self.rig.coils.limits.amplifier_a_per_v
        cx, cy, cz = (abs(a.amplitude_v) * g for a, g in zip(waveform.axes, gains, strict=True))
        truth_position = truth_axis = None
        if self.rig.twin is not None:
            state = self.rig.twin.state
            px, py, pz = (float(v) / MM for v in state.position_m)
            ax, ay, az = (float(v) for v in state.axis)
            truth_position, truth_axis = (px, py, pz), (ax, ay, az)
        seen_truth = {}
        if self.rig.simulated_camera is not None:
            seen_truth = self.rig.simulated_camera.silhouette_centroids_mm(self.frame) or {}
        target = threshold = progress = None
        if self._reference is not None and self.mode in STEERING_MODES:
            target, threshold = self._reference.at(self.time_s), self._threshold_mm
        follower = self._follower
        if follower is not None and self.mode == Mode.FOLLOW:
            threshold, progress = follower.threshold_mm, follower.progress(self.time_s)
        snapshot = Snapshot(
            frame=self.frame,
            time_s=self.time_s,
            mode=self.mode,
            estimate=seen,
            target_mm=target,
            threshold_mm=threshold,
            error_mm=error_mm,
            field_command=self._field,
            coil_waveform=waveform,
            coil_current_amplitude_a=(cx, cy, cz),
            transducer=self._transducer,
            fault=self.fault,
            loop_latency_s=latency_s,
            coil_latency_s=self.rig.coils.update_latency_s,
            frames_behind=self.frames_behind,
            path_progress=progress,
            truth_com_mm=truth_position,
            truth_axis=truth_axis,
            truth_silhouette_xy_mm=seen_truth.get("xy"),
            truth_silhouette_xz_mm=seen_truth.get("xz"),
            image=image,
        )
        self.last = snapshot
        self._publish(snapshot)
        return snapshot
