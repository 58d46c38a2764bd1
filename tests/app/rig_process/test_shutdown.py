"""Stopping always works: with the engine thread wedged, the outputs go off through the drivers
from the stopping thread, and closing the service still ends in bounded time."""

import threading
import time

from app.config import RigConfig
from app.loop.commands import AcousticOn, Initialize
from app.loop.control import FixedTarget
from app.loop.modes import Mode
from app.loop.telemetry import Event
from app.rig_process.service import RigService
from tests.polling import wait_for
from tests.servers import REALTIME

pytestmark = REALTIME  # stopping within bounds of wall-clock time


def test_a_wedged_engine_cannot_keep_the_outputs_on(tmp_path):
    service = RigService(RigConfig(), tmp_path, virtual_time=True)
    release = threading.Event()
    events: list[Event] = []
    service.engine.subscribe(lambda m: events.append(m) if isinstance(m, Event) else None)
    try:
        service.command(Initialize(FixedTarget((9.0, 0.0, 0.0)))).result(timeout=30)
        wait_for(lambda: service.engine.mode == Mode.START, timeout_s=60)
        assert service.command(AcousticOn()).result(timeout=10) == Mode.ACOUSTIC
        assert service.rig.simulated_generator.output.output_on
        service.engine.step = lambda: release.wait(30)  # the next step never returns
        time.sleep(0.2)
        started = time.monotonic()
        service.make_safe("test", timeout_s=0.5)
        assert time.monotonic() - started < 2.0
        assert not service.rig.simulated_generator.output.output_on
        assert service.rig.coils.waveform.is_zero
        assert any(e.kind == "outputs_off" for e in events)
    finally:
        started = time.monotonic()
        service.close(timeout_s=1.0)
        assert time.monotonic() - started < 10.0
        release.set()


def test_a_campaign_that_outlives_the_shutdown_ends_without_a_write_to_a_closed_catalog(
    tmp_path, monkeypatch
):
    """A step that has not ended when the close's wait for campaigns runs out: the catalog is
    closed under it, and when it ends its record is left for the next start to mark
    interrupted (the thread raised on the closed database)."""
    crashed: list[threading.ExceptHookArgs] = []
    monkeypatch.setattr(threading, "excepthook", crashed.append)
    service = RigService(RigConfig(), tmp_path, virtual_time=True)
    release = threading.Event()
    engine_step = service.engine.step
    try:
        spec = '{"steps": [{"action": "hover", "duration_s": 600}]}'
        campaign_id = service.campaigns.submit("long", spec, 1)
        wait_for(lambda: service.campaigns.active_id == campaign_id, timeout_s=30)
        service.engine.step = lambda: release.wait(30) and engine_step()  # held
        time.sleep(0.2)
        service.campaigns.stop(timeout_s=0.1)  # as close() does, its wait run out
        service.catalog.close()
        release.set()
        service.campaigns._thread.join(timeout=30)
        assert not service.campaigns._thread.is_alive()
        assert crashed == []
    finally:
        release.set()
        service.close(timeout_s=1.0)
