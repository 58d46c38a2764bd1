"""What the rig does with each request a client sends (`app.protocol.Op`).

Everything a request carries is validated here again, whatever the API checked: a bug in a
client cannot put a value into the rig that its models would refuse. Control requests need the
operator lock's key. Commands for the engine are replied to when the engine has applied them,
from the engine's own thread, through the publisher — so the events a command caused reach the
client before its reply. Nothing here waits for the engine.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from pydantic import BaseModel, ValidationError

from app.calibration.swimmer import NoSwimmerError
from app.calibration.swimmer import learn as learn_swimmer
from app.limits import LimitViolationError
from app.loop.commands import (
    AcousticOff,
    AcousticOn,
    Command,
    Configure,
    Follow,
    Initialize,
    Jog,
    Reset,
    Start,
    Stop,
)
from app.loop.control import FixedTarget
from app.loop.modes import TransitionRefusedError
from app.loop.path import Path
from app.loop.workspace import check_target
from app.protocol import (
    ARGS,
    CONTROL_OPS,
    SETTINGS_SECTIONS,
    CampaignArgs,
    CampaignSubmitArgs,
    ConfigureArgs,
    ErrorKind,
    EstopArgs,
    FollowArgs,
    FramesArgs,
    InitializeArgs,
    JogArgs,
    LearnSwimmerArgs,
    LockReleaseArgs,
    LockTakeArgs,
    Op,
    RigError,
)
from app.rig import vision_settings
from app.rig_process.publisher import Publisher
from app.rig_process.service import RigService
from app.rig_process.sessions import Session
from drivers.base import InstrumentError

log = logging.getLogger(__name__)
ESTOP_ANSWER_S = 1.0  # an engine that has not acknowledged by then: answered without it
TRANSITIONS: dict[Op, Callable[[], Command]] = {
    Op.START: Start,
    Op.ACOUSTIC_ON: AcousticOn,
    Op.ACOUSTIC_OFF: AcousticOff,
    Op.RESET: Reset,
}


def engine_error(error: BaseException) -> RigError:
    """What the engine raised for a command, as the protocol says it."""
    if isinstance(error, TransitionRefusedError):
        return RigError(ErrorKind.REFUSED, str(error), {"mode": error.mode.value})
    if isinstance(error, LimitViolationError):
        return RigError.beyond(error)
    if isinstance(error, ValueError):
        return RigError(ErrorKind.INVALID, str(error))
    if isinstance(error, InstrumentError):
        return RigError(ErrorKind.INSTRUMENT, str(error))
    log.error("a command failed: %r", error)
    return RigError(ErrorKind.INVALID, f"the command failed: {error!r}")


class Requests:
    def __init__(self, service: RigService, publisher: Publisher) -> None:
        self.service = service
        self.publisher = publisher
        self._slow = threading.Lock()  # held while a slow request runs off its session
        self._handlers: dict[Op, Callable[[Session, Any, Op, Any], None]] = {
            Op.INITIALIZE: self._initialize,
            Op.FOLLOW: self._follow,
            Op.JOG: self._jog,
            Op.START: self._transition,
            Op.ACOUSTIC_ON: self._transition,
            Op.ACOUSTIC_OFF: self._transition,
            Op.RESET: self._transition,
            Op.STOP: self._stop,
            Op.CONFIGURE: self._configure,
            Op.ESTOP: self._estop,
            Op.RECORD: self._record,
            Op.LOCK_TAKE: self._lock_take,
            Op.LOCK_RELEASE: self._lock_release,
            Op.CAMPAIGN_SUBMIT: self._campaign_submit,
            Op.CAMPAIGN_PAUSE: self._campaign_action,
            Op.CAMPAIGN_RESUME: self._campaign_action,
            Op.CAMPAIGN_ABORT: self._campaign_action,
            Op.CAMPAIGN_CLEAR: self._campaign_clear,
            Op.LEARN_SWIMMER: self._learn_swimmer,
            Op.FRAMES: self._frames,
            Op.TELEMETRY: self._telemetry,
        }

    def __call__(self, session: Session, message: dict[str, Any]) -> None:
        """On the session's reading thread."""
        kind = message["type"]
        if kind == "subscribe":
            try:
                fps = FramesArgs.model_validate({"fps": message.get("telemetry_fps", 0)}).fps
            except ValidationError:
                fps = 0.0
            self.publisher.subscribe(session, min(fps, self.service.config.camera.fps))
            return
        if kind != "request":
            log.warning("ignored a %r message from the %s client", kind, session.client)
            return
        request_id = message.get("id")
        if message.get("op") == Op.LEARN_SWIMMER.value:  # slow: the session reads on past it
            self._off_the_session(session, request_id, message)
            return
        self._handle(session, request_id, message)

    def _off_the_session(self, session: Session, request_id: Any, message: dict[str, Any]) -> None:
        """A slow request (learning the swimmer: a frame's image analysed) in a thread of its
        own, one at a time, so that what the session sends next — an E-STOP — is not queued
        behind it (it was, by 67 ms median, 130 ms worst)."""
        if not self._slow.acquire(blocking=False):
            busy = RigError(ErrorKind.BUSY, "the swimmer is being learned already: wait for it")
            self._fail(session, request_id, busy)
            return

        def handle() -> None:
            try:
                self._handle(session, request_id, message)
            finally:
                self._slow.release()

        threading.Thread(target=handle, name="rig-slow-request", daemon=True).start()

    def _handle(self, session: Session, request_id: Any, message: dict[str, Any]) -> None:
        try:
            op = Op(str(message.get("op")))
            args = self._args(op, message.get("args"))
            if op in CONTROL_OPS and not self.service.lock.holds(_key(message.get("lock"))):
                raise RigError(ErrorKind.LOCKED, "take the operator lock first (POST /lock)")
            self._handlers[op](session, request_id, op, args)
        except RigError as error:
            self._fail(session, request_id, error)
        except ValueError as error:  # not an op of this protocol
            self._fail(session, request_id, RigError(ErrorKind.PROTOCOL, str(error)))
        except sqlite3.Error as error:  # full, read-only: not a bug's error
            said = f"the run catalog cannot be written: {error}"
            self._fail(session, request_id, RigError(ErrorKind.READ_ONLY, said))
        except Exception as error:  # a bug: said, and the session goes on
            log.exception("request %r failed", message.get("op"))
            self._fail(session, request_id, RigError(ErrorKind.FAILED, repr(error)))

    @staticmethod
    def _args(op: Op, raw: Any) -> BaseModel | None:
        model = ARGS.get(op)
        if model is None:
            return None
        try:
            return model.model_validate(raw or {})
        except ValidationError as error:
            raise RigError(ErrorKind.INVALID, f"{op.value}: {error}") from None

    # --- replies ------------------------------------------------------------------------------

    def _reply(self, session: Session, request_id: Any, result: dict[str, Any]) -> None:
        self.publisher.reply(
            session, {"type": "reply", "id": request_id, "ok": True, "result": result}
        )

    def _fail(self, session: Session, request_id: Any, error: RigError) -> None:
        message = {"type": "reply", "id": request_id, "ok": False, "error": error.as_json()}
        self.publisher.reply(session, message)

    def _engine(
        self,
        session: Session,
        request_id: Any,
        command: Command,
        result: Callable[[Any], dict[str, Any]] | None = None,
    ) -> None:
        """Send `command`; reply when the engine has applied it (on the engine's thread)."""

        def applied(future: Future[Any]) -> None:
            error = future.exception()
            if error is not None:
                self._fail(session, request_id, engine_error(error))
                return
            mode = future.result()
            reply = {"mode": str(mode)} | (result(mode) if result else {})
            self._reply(session, request_id, reply)

        self.service.command(command).add_done_callback(applied)

    def _no_campaign(self) -> None:
        active = self.service.campaigns.active_id
        if active is not None:
            raise RigError(ErrorKind.BUSY, f"campaign {active} is running; pause or abort it first")

    def _writable(self) -> None:
        if self.service.read_only is not None:
            raise RigError(
                ErrorKind.READ_ONLY,
                f"read-only: {self.service.read_only}; make room and restart helixlab",
            )

    # --- the ops ------------------------------------------------------------------------------

    def _initialize(self, session: Session, request_id: Any, op: Op, args: InitializeArgs) -> None:
        """INITIALIZE reaching its target opens a recorded run: refused when none can be."""
        self._no_campaign()
        self._writable()
        command = Initialize(FixedTarget(args.target_mm), args.threshold_mm, args.timeout_s)
        self._engine(session, request_id, command)

    def _follow(self, session: Session, request_id: Any, op: Op, args: FollowArgs) -> None:
        """The whole path is checked by the engine before anything moves; a path opens a
        recorded run (when none is open): refused when none can be."""
        self._no_campaign()
        self._writable()
        self._engine(session, request_id, Follow(Path.from_json(args.model_dump()), args.timeout_s))

    def _jog(self, session: Session, request_id: Any, op: Op, args: JogArgs) -> None:
        self._no_campaign()
        command = Jog(args.rate_hz, args.tilt_y_deg, args.tilt_z_deg, args.press)
        self._engine(session, request_id, command)

    def _transition(self, session: Session, request_id: Any, op: Op, _: None) -> None:
        self._no_campaign()
        self._engine(session, request_id, TRANSITIONS[op]())

    def _stop(self, session: Session, request_id: Any, op: Op, _: None) -> None:
        """Back to IDLE from anywhere; a running campaign is aborted."""
        self.service.campaigns.abort_active()
        self._engine(session, request_id, Stop())

    def _configure(self, session: Session, request_id: Any, op: Op, args: ConfigureArgs) -> None:
        self._no_campaign()
        try:
            settings = SETTINGS_SECTIONS[args.section].model_validate(args.settings)
        except ValidationError as error:
            raise RigError(ErrorKind.INVALID, f"{args.section}: {error}") from None
        engine = self.service.engine

        def applied(_: Any) -> dict[str, Any]:
            return {"settings": getattr(engine.config, args.section).model_dump(mode="json")}

        command = Configure(**{args.section: settings})  # type: ignore[arg-type]  # its model's
        self._engine(session, request_id, command, applied)

    def _estop(self, session: Session, request_id: Any, op: Op, args: EstopArgs) -> None:
        """One hop to the engine; if it has not acknowledged within two frames, the outputs go
        off from this thread, past it. The reply waits for the engine's acknowledgement, but
        no longer than `ESTOP_ANSWER_S`."""
        future = self.service.emergency_stop(args.by)
        engine = self.service.engine
        answered = threading.Lock()
        switched_off = threading.Event()

        def answer(mode: str) -> None:
            if answered.acquire(blocking=False):
                result = {"mode": mode, "outputs_off_from_outside": switched_off.is_set()}
                self._reply(session, request_id, result)

        def acknowledged(done: Future[Any]) -> None:
            answer(str(done.result()) if done.exception() is None else engine.mode.value)

        def past_the_engine() -> None:
            if not future.done():
                switched_off.set()
                engine.outputs_off_from_outside(
                    f"emergency stop by {args.by}: the engine did not acknowledge within two frames"
                )

        future.add_done_callback(acknowledged)
        for delay_s, action in (
            (2 * self.service.frame_period_s, past_the_engine),
            (ESTOP_ANSWER_S, lambda: answer(engine.mode.value)),
        ):
            timer = threading.Timer(delay_s, action)
            timer.daemon = True
            timer.start()

    def _record(self, session: Session, request_id: Any, op: Op, _: None) -> None:
        self._writable()
        self.service.recorder.request_start()
        self._reply(session, request_id, {"status": "recording requested"})

    def _lock_take(self, session: Session, request_id: Any, op: Op, args: LockTakeArgs) -> None:
        try:
            lock, displaced = self.service.lock.take(args.holder or args.by, args.by, args.force)
        except PermissionError as error:
            raise RigError(ErrorKind.BUSY, str(error)) from None
        if displaced is not None:
            self.service.note(
                "lock_forced", holder=lock.holder, by=lock.by, displaced=displaced.holder
            )
        self.publisher.status_changed()
        self._reply(
            session, request_id, {"key": lock.key, "holder": lock.holder, "since_s": lock.since_s}
        )

    def _lock_release(
        self, session: Session, request_id: Any, op: Op, args: LockReleaseArgs
    ) -> None:
        try:
            self.service.lock.release(args.key)
        except PermissionError as error:
            raise RigError(ErrorKind.LOCKED, str(error)) from None
        self.publisher.status_changed()
        self._reply(session, request_id, {})

    def _campaign_submit(
        self, session: Session, request_id: Any, op: Op, args: CampaignSubmitArgs
    ) -> None:
        self._writable()
        for k, target_mm in enumerate(args.targets_mm):
            try:
                check_target(self.service.config, target_mm)
            except ValueError as error:
                raise RigError(
                    ErrorKind.INVALID, f"the campaign's target {k + 1}: {error}"
                ) from None
        try:
            campaign_id = self.service.campaigns.submit(args.name, args.spec_json, args.steps)
        except OverflowError as error:
            raise RigError(ErrorKind.BUSY, str(error)) from None
        self._reply(session, request_id, {"id": campaign_id})

    def _campaign_action(
        self, session: Session, request_id: Any, op: Op, args: CampaignArgs
    ) -> None:
        """Pause (at the next step boundary), resume or abort; the campaign's status after."""
        queue = self.service.campaigns
        act = {
            Op.CAMPAIGN_PAUSE: queue.pause,
            Op.CAMPAIGN_RESUME: queue.resume,
            Op.CAMPAIGN_ABORT: queue.abort,
        }[op]
        try:
            act(args.id)
        except KeyError:
            raise RigError(ErrorKind.NOT_FOUND, f"no campaign {args.id}") from None
        self.publisher.status_changed()
        self._reply(session, request_id, {"status": self.service.catalog.campaign_status(args.id)})

    def _campaign_clear(self, session: Session, request_id: Any, op: Op, _: None) -> None:
        self._reply(session, request_id, {"cleared": self.service.campaigns.clear()})

    def _learn_swimmer(
        self, session: Session, request_id: Any, op: Op, args: LearnSwimmerArgs
    ) -> None:
        """The vision's filters learned from the latest frame, proposed (nothing applied): on
        this session's thread, not the engine's."""
        engine = self.service.engine
        last = engine.last
        if last is None or last.image is None:
            raise RigError(ErrorKind.REFUSED, "no frame yet: wait for the camera")
        settings = vision_settings(engine.config)
        height_px, width_px = last.image.shape[:2]
        if args.at_px is not None and not (args.at_px[0] < width_px and args.at_px[1] < height_px):
            raise RigError(
                ErrorKind.INVALID,
                f"the pixel {list(args.at_px)} is outside the image ({width_px} × {height_px} "
                "px: columns 0 to width − 1, rows 0 to height − 1)",
            )
        try:
            learned = learn_swimmer([last.image], settings, args.at_px)
        except NoSwimmerError as error:
            raise RigError(ErrorKind.INVALID, str(error)) from None
        regions = {"xy": settings.xy, "xz": settings.xz}
        seen = [
            {
                "view": s.view,
                "area_px": s.area_px,
                "major_axis_px": s.major_axis_px,
                "minor_axis_px": s.minor_axis_px,
                "outline_px": [
                    [[c + regions[s.view].x, r + regions[s.view].y] for c, r in piece]
                    for piece in s.outline_px
                ],
            }
            for s in learned.seen
        ]
        vision = learned.vision.model_dump(mode="json")
        fragment = learned.fragment(f"frame {last.frame}")
        self._reply(session, request_id, {"frame": last.frame, "vision": vision, "seen": seen,
                                          "fragment": fragment})  # fmt: skip

    def _frames(self, session: Session, request_id: Any, op: Op, args: FramesArgs) -> None:
        session.frames_fps = min(args.fps, self.service.config.camera.fps)
        self._reply(session, request_id, {"fps": session.frames_fps})

    def _telemetry(self, session: Session, request_id: Any, op: Op, args: FramesArgs) -> None:
        session.telemetry.fps = min(args.fps, self.service.config.camera.fps)
        self._reply(session, request_id, {"fps": session.telemetry.fps})


def _key(value: Any) -> str | None:
    return value if isinstance(value, str) else None
