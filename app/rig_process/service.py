"""The running rig: the engine in its own thread (it owns the instruments), the recorder, the
catalog's writes, the campaign queue, the operator lock, the live numbers and the supervisor's
heartbeat.

Start-up: the catalog marks runs and campaigns a crash left open as interrupted (on a full
disk nothing is written: the service is read-only), the rig is assembled (outputs zero and
off), the engine thread starts, and a supervisor, if one started this process, is told the
rig is up and how long a silence it may take for a hang. `close()`: campaigns stop, the engine
stops (transducer off, coils ramped to zero), the open run is closed, the catalog updated.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from app.config import RigConfig
from app.loop.clock import IdlePace, WallClock
from app.loop.commands import Command, EmergencyStop, ExternalFault, Note, Stop
from app.loop.engine import Engine
from app.loop.modes import Mode
from app.loop.telemetry import Message, Snapshot
from app.records.catalog import Catalog
from app.records.disk import DataDisk
from app.records.recording import Recorder, VideoSettings, run_header
from app.records.recovery import recover_runs
from app.rig import Rig, assemble
from app.rig_process.campaign_queue import CampaignQueue
from app.rig_process.live_numbers import LiveNumbers
from app.rig_process.lock import OperatorLock
from app.supervisor.heartbeat import HeartbeatLimit, HeartbeatSender

STEPS_BEFORE_HELLO = 10  # the loop's first steps, before the supervisor is armed


class RigService:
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
        self.virtual_time = virtual_time
        self.heartbeat = heartbeat
        self.disk = DataDisk(data_root, round(config.server.min_free_disk_mb * 1e6))
        read_only = self.disk.full is not None
        self.catalog = Catalog(data_root / "catalog.sqlite", read_only=read_only)
        if not read_only:
            recover_runs(self.catalog)
        beat = None if heartbeat is None else heartbeat.beat
        pace = IdlePace(self._idle) if virtual_time else WallClock()
        self.rig: Rig = assemble(config, pace=pace, after_coil_write=beat)
        try:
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
            self.live = LiveNumbers(self.engine)
            self.lock = OperatorLock()
            self.campaigns = CampaignQueue(self.catalog, self.engine, self.recorder)
            self.heartbeat_limit = HeartbeatLimit.of(
                self.rig.coils.update_latency_s, self.rig.camera.buffered_frames, config.camera.fps
            )
            self._thread = threading.Thread(target=self.engine.run, name="engine", daemon=True)
            self._thread.start()
            if heartbeat is not None:
                self._supervised_by(heartbeat)
        except BaseException:
            self.rig.close()
            raise

    def _idle(self) -> bool:
        """Nothing to steer, record or run: the outputs are off and no campaign is active (a
        campaign's next step may come any moment). Before the engine and the queue exist, the
        rig is being assembled and nothing is paced."""
        engine, campaigns = getattr(self, "engine", None), getattr(self, "campaigns", None)
        return (
            engine is not None
            and campaigns is not None
            and engine.mode in (Mode.IDLE, Mode.FAULT)
            and campaigns.active_id is None
        )

    def _supervised_by(self, heartbeat: HeartbeatSender) -> None:
        """Beats carry the engine's steps; the in-process model coil output, which has no
        stream of its own, beats with each step. The hello (which arms the supervisor) waits
        for the loop's first steps: the first frames search the whole view and warm caches,
        and the process is still starting."""
        engine = self.engine
        heartbeat.engine_steps = lambda: engine.steps
        model_coils = self.rig.simulated_coils is not None
        limit_s = self.heartbeat_limit.limit_s
        hello: list[bool] = []

        def on_snapshot(message: Message) -> None:
            if not isinstance(message, Snapshot):
                return
            if not hello and engine.steps >= STEPS_BEFORE_HELLO:
                hello.append(True)
                heartbeat.hello(limit_s)
            if model_coils:
                heartbeat.beat()

        engine.subscribe(on_snapshot)

    def _recording_failed(self, cause: str) -> None:
        """On the recorder's thread: the campaign stops, the engine goes to FAULT."""
        self.campaigns.abort_active()
        self.engine.submit(ExternalFault(cause))

    @property
    def read_only(self) -> str | None:
        """Why nothing can be recorded or queued (the data disk is full), or None."""
        return self.disk.full

    @property
    def frame_period_s(self) -> float:
        return 1.0 / self.config.camera.fps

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
        self.live.close()
        self.engine.shutdown()
        self._thread.join(timeout=timeout_s)
        if self._thread.is_alive():
            self.engine.outputs_off_from_outside("closing; the engine thread did not stop")
        self.rig.close()
        self.recorder.close(timeout_s)
        self.catalog.close()
