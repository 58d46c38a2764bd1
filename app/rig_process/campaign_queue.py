"""The campaign queue: queued campaigns run one after another in a worker thread of the rig's
process, so a campaign goes on whatever becomes of the API process. The queue is the catalog's:
it survives restarts, paused — after a restart nothing starts without an operator. Its
bookkeeping reads ids and states only: a campaign's spec is read when it starts, and never
decoded whole in one call: each step is read as it is to run (`StoredCampaign`), so a queue of
large campaigns cannot hold the loop's GIL, nor fill the heap the collector walks."""

from __future__ import annotations

import logging
import sqlite3
import threading
import time
from typing import Any

from app.campaigns.links import ThreadedEngine
from app.campaigns.runner import CampaignControl, CampaignRunner, campaign_status
from app.campaigns.spec import StoredCampaign
from app.loop.engine import Engine
from app.records.catalog import Catalog, new_campaign_id
from app.records.recording import Recorder

log = logging.getLogger(__name__)


class CampaignQueue:
    """Runs queued campaigns one after another in a worker thread; the queue is the catalog's,
    so it survives restarts — paused: after a restart nothing starts without an operator."""

    MAX_WAITING = 20  # queued or paused

    def __init__(self, catalog: Catalog, engine: Engine, recorder: Recorder) -> None:
        self.catalog = catalog
        for campaign_id, _ in catalog.campaign_states(["queued"]):
            catalog.update_campaign(campaign_id, status="paused")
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

    def submit(self, name: str, spec_json: str, steps: int) -> str:
        """Queue a campaign the API has validated and expanded (`spec_json` is its JSON,
        stored as it is; `steps` its count; it is validated again when it starts); its id.
        OverflowError when MAX_WAITING campaigns already wait."""
        waiting = len(self._waiting())
        if waiting >= self.MAX_WAITING:
            raise OverflowError(
                f"the campaign queue is full ({waiting} waiting); clear it or wait for them"
            )
        campaign_id = new_campaign_id()
        self.catalog.add_campaign(campaign_id, name, spec_json, steps)
        self._wake.set()
        return campaign_id

    def pause(self, campaign_id: str) -> None:
        """The running campaign holds at its next step boundary; a queued one waits."""
        status = self._existing(campaign_id)
        if campaign_id == self.active_id:
            self._control.paused.set()
            self.catalog.update_campaign(campaign_id, status="paused")
        elif status == "queued":
            self.catalog.update_campaign(campaign_id, status="paused")

    def resume(self, campaign_id: str) -> None:
        status = self._existing(campaign_id)
        if campaign_id == self.active_id:
            self._control.paused.clear()
            self.catalog.update_campaign(campaign_id, status="running")
        elif status == "paused":
            self.catalog.update_campaign(campaign_id, status="queued")
            self._wake.set()

    def abort(self, campaign_id: str) -> None:
        status = self._existing(campaign_id)
        if campaign_id == self.active_id:
            self._control.aborted.set()
        elif status in ("queued", "paused"):
            self.catalog.update_campaign(campaign_id, status="aborted")

    def clear(self) -> int:
        """Abort every waiting campaign (not the running one, even paused); how many."""
        waiting = self._waiting()
        for campaign_id in waiting:
            self.catalog.update_campaign(campaign_id, status="aborted")
        return len(waiting)

    def _waiting(self) -> list[str]:
        """The ids of the campaigns queued or paused that are not the running one."""
        states = self.catalog.campaign_states(["queued", "paused"])
        return [campaign_id for campaign_id, _ in states if campaign_id != self.active_id]

    def abort_active(self) -> None:
        if self.active_id is not None:
            self._control.aborted.set()

    def _existing(self, campaign_id: str) -> str:
        """Its status; KeyError if there is no such campaign."""
        status = self.catalog.campaign_status(campaign_id)
        if status is None:
            raise KeyError(campaign_id)
        return status

    def stop(self, timeout_s: float = 30.0) -> None:
        self._stop.set()
        self._control.aborted.set()
        self._wake.set()
        self._thread.join(timeout=timeout_s)

    def _work(self) -> None:
        while not self._stop.is_set():
            queued = self.catalog.campaign_states(["queued"])
            if not queued:
                self._wake.wait(timeout=1.0)
                self._wake.clear()
                continue
            self._run(queued[0][0])

    def _run(self, campaign_id: str) -> None:
        stored = self.catalog.campaign_to_run(campaign_id)
        if stored is None:  # deleted under it
            return
        spec_json, steps = stored
        try:
            campaign = StoredCampaign.read(spec_json)
        except ValueError as error:  # not what the API validated: refused, the queue goes on
            log.error("campaign %s is not a campaign: %s", campaign_id, error)
            self.catalog.update_campaign(campaign_id, status="failed")
            return
        self._control = CampaignControl()
        if self._stop.is_set():  # stopped while this one was read: it runs no step
            self._control.aborted.set()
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
            try:
                self.catalog.update_campaign(
                    campaign_id, status=status, step=steps, results=results
                )
            except sqlite3.ProgrammingError:  # closed: the rig stopped before a step ended
                log.warning(
                    "campaign %s outlived the rig's shutdown: the next start marks it interrupted",
                    campaign_id,
                )
