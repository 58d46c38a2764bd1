"""The running rig behind the API: the engine in its own thread, the recorder, the catalog, the
campaign queue, the operator lock, and the fan-out of telemetry to WebSocket clients.

Start-up: the catalog marks runs and campaigns a crash left open as interrupted (on a full
disk nothing is written: the service is read-only), the rig is assembled (outputs zero and
off), the engine thread starts, and a supervisor, if one started this process, is told the
rig is up. `close()`: campaigns stop, the engine stops (transducer off, coils ramped to zero),
the open run is closed, the catalog updated — the same on SIGINT/SIGTERM (uvicorn's lifespan)
as on any error.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import secrets
import threading
import time
from collections import deque
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.campaigns.links import ThreadedEngine
from app.campaigns.runner import CampaignControl, CampaignRunner, campaign_status
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.loop.clock import WallClock
from app.loop.commands import Command, EmergencyStop, ExternalFault, Note, Stop
from app.loop.engine import Engine
from app.loop.telemetry import Event, Message, Snapshot
from app.records.catalog import Catalog, new_campaign_id
from app.records.disk import DataDisk
from app.records.recording import Recorder, VideoSettings, run_header
from app.records.recovery import recover_runs
from app.rig import Rig, assemble
from app.supervisor.heartbeat import HeartbeatSender

log = logging.getLogger(__name__)


# --- the operator lock -----------------------------------------------------------------------


@dataclass
class Lock:
    key: str
    holder: str  # the name the holder gave (shown)
    since_s: float
    by: str  # who took it, by their token's identity (recorded)


class OperatorLock:
    """One controlling client at a time. Its key is a secret the holder presents."""

    def __init__(self) -> None:
        self._held: Lock | None = None
        self._mutex = threading.Lock()

    @property
    def held(self) -> Lock | None:
        return self._held

    def take(self, holder: str, by: str, force: bool) -> tuple[Lock, Lock | None]:
        """The new lock, and the one it displaced (taking a held lock needs `force`)."""
        with self._mutex:
            previous = self._held
            if previous is not None and not force:
                raise PermissionError(f"the lock is held by {previous.holder or 'another client'}")
            self._held = Lock(secrets.token_urlsafe(24), holder, time.time(), by)
            return self._held, previous

    def release(self, key: str | None) -> None:
        with self._mutex:
            if self._held is None or self.holds(key):
                self._held = None
            else:
                raise PermissionError("only the holder can release the lock")

    def holds(self, key: str | None) -> bool:
        held = self._held
        return held is not None and key is not None and secrets.compare_digest(held.key, key)


# --- WebSocket fan-out -----------------------------------------------------------------------


@dataclass(eq=False)  # compared and hashed by identity: one per client
class Subscriber:
    """One WebSocket client: the latest snapshot (older ones are skipped) and its events."""

    every: int = 1  # send every n-th snapshot
    latest: Snapshot | None = None
    events: deque[Event] = field(default_factory=lambda: deque(maxlen=1000))
    ready: asyncio.Event = field(default_factory=asyncio.Event)


class Hub:
    """The engine thread hands each message to the event loop once; the loop fans it out."""

    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._subscribers: set[Subscriber] = set()

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def publish(self, message: Message) -> None:
        """On the engine thread: never blocks, whatever the clients do."""
        loop = self._loop
        if loop is not None and self._subscribers:
            with contextlib.suppress(RuntimeError):  # the loop has closed: shutting down
                loop.call_soon_threadsafe(self._distribute, message)

    def _distribute(self, message: Message) -> None:
        for subscriber in self._subscribers:
            if isinstance(message, Event):
                subscriber.events.append(message)
            elif message.frame % subscriber.every == 0:
                subscriber.latest = message
            else:
                continue
            subscriber.ready.set()

    def attach(self, every: int = 1) -> Subscriber:
        subscriber = Subscriber(every=max(1, every))
        self._subscribers.add(subscriber)
        return subscriber

    def detach(self, subscriber: Subscriber) -> None:
        self._subscribers.discard(subscriber)

    @property
    def clients(self) -> int:
        return len(self._subscribers)


# --- campaigns -------------------------------------------------------------------------------


class CampaignQueue:
    """Runs queued campaigns one after another in a worker thread; the queue is the catalog's,
    so it survives restarts — paused: after a restart nothing starts without an operator."""

    MAX_WAITING = 20  # queued or paused

    def __init__(self, catalog: Catalog, engine: Engine, recorder: Recorder) -> None:
        self.catalog = catalog
        for record in catalog.campaigns("queued"):
            catalog.update_campaign(record["id"], status="paused")
        self.engine = engine
        self.recorder = recorder
        self.active_id: str | None = None
        self.active_action: str | None = None  # the running campaign's step, in words
        self.active_since_s: float | None = None  # Unix time it started
        self._control = CampaignControl()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._work, name="campaigns", daemon=True)
        self._thread.start()

    def submit(self, campaign: Campaign) -> str:
        """Its id; OverflowError when MAX_WAITING campaigns already wait."""
        waiting = len(self._waiting())
        if waiting >= self.MAX_WAITING:
            raise OverflowError(
                f"the campaign queue is full ({waiting} waiting); clear it or wait for them"
            )
        campaign_id = new_campaign_id()
        spec = campaign.model_dump(mode="json")
        self.catalog.add_campaign(campaign_id, campaign.name, spec, len(campaign.expanded()))
        self._wake.set()
        return campaign_id

    def pause(self, campaign_id: str) -> None:
        """The running campaign holds at its next step boundary; a queued one waits."""
        record = self._existing(campaign_id)
        if campaign_id == self.active_id:
            self._control.paused.set()
            self.catalog.update_campaign(campaign_id, status="paused")
        elif record["status"] == "queued":
            self.catalog.update_campaign(campaign_id, status="paused")

    def resume(self, campaign_id: str) -> None:
        record = self._existing(campaign_id)
        if campaign_id == self.active_id:
            self._control.paused.clear()
            self.catalog.update_campaign(campaign_id, status="running")
        elif record["status"] == "paused":
            self.catalog.update_campaign(campaign_id, status="queued")
            self._wake.set()

    def abort(self, campaign_id: str) -> None:
        record = self._existing(campaign_id)
        if campaign_id == self.active_id:
            self._control.aborted.set()
        elif record["status"] in ("queued", "paused"):
            self.catalog.update_campaign(campaign_id, status="aborted")

    def clear(self) -> int:
        """Abort every waiting campaign (not the running one, even paused); how many."""
        waiting = self._waiting()
        for record in waiting:
            self.catalog.update_campaign(record["id"], status="aborted")
        return len(waiting)

    def _waiting(self) -> list[dict[str, Any]]:
        """The campaigns queued or paused that are not the running one."""
        records = self.catalog.campaigns("queued") + self.catalog.campaigns("paused")
        return [r for r in records if r["id"] != self.active_id]

    def abort_active(self) -> None:
        if self.active_id is not None:
            self._control.aborted.set()

    def _existing(self, campaign_id: str) -> dict[str, Any]:
        record = self.catalog.campaign(campaign_id)
        if record is None:
            raise KeyError(campaign_id)
        return record

    def stop(self, timeout_s: float = 30.0) -> None:
        self._stop.set()
        self._control.aborted.set()
        self._wake.set()
        self._thread.join(timeout=timeout_s)

    def _work(self) -> None:
        while not self._stop.is_set():
            queued = self.catalog.campaigns("queued")
            if not queued:
                self._wake.wait(timeout=1.0)
                self._wake.clear()
                continue
            self._run(queued[0])

    def _run(self, record: dict[str, Any]) -> None:
        campaign_id = record["id"]
        campaign = Campaign.model_validate(record["spec"])
        self._control = CampaignControl()
        self.active_id = campaign_id
        self.active_since_s = time.time()
        self.recorder.campaign_id = campaign_id
        self.catalog.update_campaign(campaign_id, status="running", step=0)
        link = ThreadedEngine(self.engine)

        def progress(index: int, total: int, action: str) -> None:
            self.active_action = action
            self.catalog.update_campaign(campaign_id, step=index)

        status = "failed"
        results: list[dict[str, Any]] = []
        try:
            outcomes = CampaignRunner(link, progress, self._control).run(campaign)
            results = [r.__dict__ for r in outcomes]
            status = campaign_status(outcomes, self._control.aborted.is_set())
        except Exception:
            log.exception("campaign %s failed", campaign_id)
        finally:
            link.close()
            self.recorder.campaign_id = None
            self.active_id = self.active_action = self.active_since_s = None
            steps = len(campaign.expanded())
            self.catalog.update_campaign(campaign_id, status=status, step=steps, results=results)


# --- the service ------------------------------------------------------------------------------


class Service:
    def __init__(
        self,
        config: RigConfig,
        data_root: Path,
        *,
        virtual_time: bool = False,
        heartbeat: HeartbeatSender | None = None,
    ) -> None:
        self.config = config
        self.data_root = data_root
        self.heartbeat = heartbeat
        self.disk = DataDisk(data_root, round(config.server.min_free_disk_mb * 1e6))
        read_only = self.disk.full is not None
        self.catalog = Catalog(data_root / "catalog.sqlite", read_only=read_only)
        if not read_only:
            recover_runs(self.catalog)
        beat = None if heartbeat is None else heartbeat.beat
        pace = None if virtual_time else WallClock()
        self.rig: Rig = assemble(config, pace=pace, after_coil_write=beat)
        try:
            if self.rig.twin is not None:
                self.rig.twin.warm_up()  # compile (once per machine) before taking requests
            self.engine = Engine(self.rig)
            self.recorder = Recorder(
                data_root,
                self.catalog,
                run_header(config),
                VideoSettings.of(config, keep_every_frame=virtual_time),
                disk=self.disk,
                on_failure=self._recording_failed,
            )
            self.engine.subscribe(self.recorder)
            self.hub = Hub()
            self.engine.subscribe(self.hub.publish)
            self.lock = OperatorLock()
            self.campaigns = CampaignQueue(self.catalog, self.engine, self.recorder)
            self._thread = threading.Thread(target=self.engine.run, name="engine", daemon=True)
            self._thread.start()
            if heartbeat is not None:
                self._supervised_by(heartbeat)
        except BaseException:
            self.rig.close()
            raise

    def _supervised_by(self, heartbeat: HeartbeatSender) -> None:
        """Beats carry the engine's steps; the in-process model coil output, which has no
        stream of its own, beats with each step."""
        engine = self.engine
        heartbeat.engine_steps = lambda: engine.steps
        if self.rig.simulated_coils is not None:
            engine.subscribe(lambda m: heartbeat.beat() if isinstance(m, Snapshot) else None)
        heartbeat.hello(self.rig.coils.update_latency_s)

    def _recording_failed(self, cause: str) -> None:
        """On the recorder's thread: the campaign stops, the engine goes to FAULT."""
        self.campaigns.abort_active()
        self.engine.submit(ExternalFault(cause))

    @property
    def read_only(self) -> str | None:
        """Why nothing can be recorded or queued (the data disk is full), or None."""
        return self.disk.full

    def command(self, command: Command) -> Future[Any]:
        return self.engine.submit(command)

    def note(self, kind: str, **detail: Any) -> None:
        self.engine.submit(Note(kind, tuple(detail.items())))

    def emergency_stop(self, by: str) -> Future[Any]:
        """The running campaign aborted, outputs off, FAULT latched with who pressed it."""
        self.campaigns.abort_active()
        return self.engine.submit(EmergencyStop(by))

    def make_safe(self, reason: str, timeout_s: float = 1.0) -> None:
        """Outputs off now, before anything else of a shutdown: by the engine if it answers
        within `timeout_s`, else through the drivers from this thread."""
        if self.heartbeat is not None:
            self.heartbeat.stopping()
        self.campaigns.abort_active()
        try:
            self.engine.submit(Stop(f"{reason}: outputs off first")).result(timeout=timeout_s)
        except TimeoutError:
            self.engine.outputs_off_from_outside(f"{reason}; the engine did not answer")

    def close(self, timeout_s: float = 2.0) -> None:
        """Campaigns stopped, the engine stopped with outputs off, the run closed; each wait
        bounded, so a stop signal ends the process within seconds whatever hangs."""
        self.campaigns.stop(timeout_s)
        self.engine.shutdown()
        self._thread.join(timeout=timeout_s)
        if self._thread.is_alive():
            self.engine.outputs_off_from_outside("closing; the engine thread did not stop")
        self.rig.close()
        self.recorder.close(timeout_s)
        self.catalog.close()
