"""What leaves the rig for its clients, in one thread of its own: each snapshot and event encoded
once (as the WebSocket message the API forwards unchanged), the status when it changes, images
into the frame ring at the rate an API asked for, and the replies to requests — all in the
order they happened, to every connected client (`app.protocol`).

The engine only queues (`_receive`); encoding, copying images and writing to sockets happen
here, never on the engine's thread, and a client that does not read is dropped by its own
session, not waited for. A snapshot is encoded only when a client is due one at the rate it
asked for: at 143 fps, encoding every frame's JSON held the rig's GIL 7.6 % of the time.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import TYPE_CHECKING, Any

from app.loop.modes import allowed
from app.loop.telemetry import Event, Message, Snapshot
from app.protocol import FrameRing, Pace, encode, lock_digest
from app.rig_process.service import RigService

if TYPE_CHECKING:
    from app.rig_process.sessions import Session

STATUS_PERIOD_S = 0.25  # how often the status is compared with what was last sent
MAX_QUEUED = 64  # snapshots beyond this many waiting are not queued: a late publisher skips
STATUS_EVENTS = frozenset({"mode", "fault", "setting", "setting_restored", "lock_forced"})
_STATUS = object()  # an item asking for the status to be sent now if it changed
_STOP = object()


def estimate_json(snapshot: Snapshot) -> dict[str, Any] | None:
    e = snapshot.estimate
    if e is None:
        return None
    return {
        "found": e.found,
        "x_mm": e.x_mm,
        "y_mm": e.y_mm,
        "z_mm": e.z_mm,
        "found_xy": e.found_xy,
        "found_xz": e.found_xz,
        "x_disagreement_mm": e.x_disagreement_mm,
        "flag": e.flag,
    }


def telemetry_message(s: Snapshot, live: dict[str, Any] | None = None) -> dict[str, Any]:
    """A snapshot as the API's `/ws/telemetry` sends it, with the last second's live numbers
    (`app.rig_process.live_numbers`: {} outside START and ACOUSTIC)."""
    f = s.field_command
    transducer = None
    if s.transducer is not None:
        t = s.transducer
        burst = None if t.burst is None else {"cycles": t.burst.cycles, "rate_hz": t.burst.rate_hz}
        transducer = {
            "frequency_hz": t.frequency_hz,
            "amplitude_vpp": t.amplitude_vpp,
            "burst": burst,
        }
    return {
        "type": "telemetry",
        "frame": s.frame,
        "time_s": s.time_s,
        "mode": s.mode.value,
        "allowed": [t.value for t in allowed(s.mode)],
        "estimate": estimate_json(s),
        "target_mm": s.target_mm,
        "threshold_mm": s.threshold_mm,
        "error_mm": s.error_mm,
        "field": {
            "field_mt": f.field_t * 1e3,
            "frequency_hz": f.frequency_hz,
            "tilt_y": f.tilt_y,
            "tilt_z": f.tilt_z,
        },
        "coil_current_amplitude_a": s.coil_current_amplitude_a,
        "transducer": transducer,
        "fault": s.fault,
        "loop_latency_ms": s.loop_latency_s * 1e3,
        "coil_latency_ms": s.coil_latency_s * 1e3,
        "frames_behind": s.frames_behind,
        "path_progress": None if s.path_progress is None else s.path_progress.as_json(),
        "live": live or {},
        "truth_com_mm": s.truth_com_mm,
        "truth_silhouette_mm": {"xy": s.truth_silhouette_xy_mm, "xz": s.truth_silhouette_xz_mm},
    }


def event_message(e: Event) -> dict[str, Any]:
    return {
        "type": "event",
        "frame": e.frame,
        "time_s": e.time_s,
        "kind": e.kind,
        "detail": e.detail,
    }


class StatusReader:
    """The rig's status off the frame, as a message; its settings dumped again only when the
    engine's configuration object changed."""

    def __init__(self, service: RigService) -> None:
        self._service = service
        self._config: object = None
        self._settings: dict[str, Any] = {}

    def read(self) -> dict[str, Any]:
        service = self._service
        config = service.engine.config
        if config is not self._config:
            self._config = config
            self._settings = {
                name: getattr(config, name).model_dump(mode="json")
                for name in ("drive", "control", "vision", "acoustic")
            }
        held = service.lock.held
        lock = None
        if held is not None:
            lock = {
                "holder": held.holder,
                "since_s": held.since_s,
                "by": held.by,
                "key_sha256": lock_digest(held.key),
            }
        queue_ = service.campaigns
        campaign = None
        if queue_.active_id is not None:
            campaign = {
                "id": queue_.active_id,
                "action": queue_.active_action,
                "since_s": queue_.active_since_s,
            }
        active = service.recorder.active
        path = service.engine.path
        return {
            "type": "status",
            "lock": lock,
            "active_run": None if active is None else active.id,
            "campaign": campaign,
            "settings": self._settings,
            "read_only": service.read_only,
            "path": None if path is None else path.as_json(),  # FOLLOW's, while it runs
        }


class Publisher:
    def __init__(self, service: RigService, ring: FrameRing) -> None:
        self._service = service
        self._ring = ring
        self._status = StatusReader(service)
        self._last_status: dict[str, Any] | None = None
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._sessions: list[Session] = []  # subscribed, in this thread only
        self._frames = Pace()  # images into the ring, at the fastest rate a session asked
        service.engine.subscribe(self._receive)
        self._thread = threading.Thread(target=self._run, name="publisher", daemon=True)
        self._thread.start()

    # --- from other threads -----------------------------------------------------------------

    def _receive(self, message: Message) -> None:
        """On the engine's thread: only queued (a snapshot only while the queue is short: each
        holds its image, and a publisher held off must not hold the rig's memory)."""
        if isinstance(message, Snapshot) and self._queue.qsize() > MAX_QUEUED:
            return
        self._queue.put(message)

    def reply(self, session: Session, message: dict[str, Any]) -> None:
        """Sent after everything that happened before it (the events a command caused)."""
        self._queue.put((session, encode(message)))

    def status_changed(self) -> None:
        self._queue.put(_STATUS)

    def subscribe(self, session: Session, telemetry_fps: float) -> None:
        self._queue.put(("subscribe", session, telemetry_fps))

    def unsubscribe(self, session: Session) -> None:
        self._queue.put(("unsubscribe", session))

    def status(self) -> dict[str, Any]:
        """The status now (for a welcome)."""
        return self._status.read()

    def close(self) -> None:
        self._queue.put(_STOP)
        self._thread.join(timeout=5.0)

    # --- the publisher's thread -------------------------------------------------------------

    def _run(self) -> None:
        due_s = time.monotonic() + STATUS_PERIOD_S
        while True:
            try:
                item = self._queue.get(timeout=max(0.0, due_s - time.monotonic()))
            except queue.Empty:
                item = _STATUS
            if item is _STOP:
                return
            if item is _STATUS or time.monotonic() >= due_s:
                due_s = time.monotonic() + STATUS_PERIOD_S
                self._send_status()
                if item is _STATUS:
                    continue
            self._handle(item)

    def _handle(self, item: Any) -> None:
        if isinstance(item, Snapshot):
            self._snapshot(item)
        elif isinstance(item, Event):
            self._broadcast(encode(event_message(item)))
            if item.kind in STATUS_EVENTS:
                self._send_status()
        elif item[0] == "subscribe":
            _, session, telemetry_fps = item
            session.telemetry.fps = telemetry_fps
            self._sessions.append(session)
            session.offer(encode(self._status.read()))
        elif item[0] == "unsubscribe":
            if item[1] in self._sessions:
                self._sessions.remove(item[1])
        else:
            session, data = item
            session.offer(data)

    def _snapshot(self, snapshot: Snapshot) -> None:
        sessions = self._sessions
        if not sessions:
            return
        now_s = time.monotonic()
        due = [session for session in sessions if session.telemetry.due(now_s)]
        if due:
            telemetry = encode(telemetry_message(snapshot, self._service.live.latest))
            for session in due:
                session.offer(telemetry, replaceable=True)
        self._frame(snapshot, sessions, now_s)

    def _frame(self, snapshot: Snapshot, sessions: list[Session], now_s: float) -> None:
        """The image into the ring if one is due at the fastest rate a session asked for."""
        self._frames.fps = max(s.frames_fps for s in sessions)
        image = snapshot.image
        if image is None or not self._frames.due(now_s):
            return
        if image.shape != (self._ring.height, self._ring.width):
            return  # a camera delivering another size than configured: no video, the loop on
        slot, sequence = self._ring.write(snapshot.frame, image)
        note = encode(
            {"type": "frame", "frame": snapshot.frame, "slot": slot, "sequence": sequence}
        )
        for session in sessions:
            if session.frames_fps > 0:
                session.offer(note)

    def _send_status(self) -> None:
        status = self._status.read()
        if status != self._last_status:
            self._last_status = status
            self._broadcast(encode(status))

    def _broadcast(self, data: bytes) -> None:
        for session in self._sessions:
            session.offer(data)
