"""A campaign run outside the server (`helixlab campaign run --sim --record DIR`), recorded as
the server records one: its runs under `DIR/runs`, the campaign and its results in
`DIR/catalog.sqlite`, so that reports and the panel read it alike."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from collections.abc import Callable, Iterator
from pathlib import Path

from app.campaigns.runner import StepResult, campaign_status
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.loop.engine import Engine
from app.records.catalog import Catalog, new_campaign_id
from app.records.disk import DataDisk
from app.records.recording import Recorder, VideoSettings, run_header

log = logging.getLogger(__name__)


@contextlib.contextmanager
def recorded_campaign(
    data_root: Path, config: RigConfig, engine: Engine, campaign: Campaign
) -> Iterator[Callable[[list[StepResult]], None]]:
    """A campaign run outside the server (`helixlab campaign run --record DIR`), recorded as the
    server records one: runs under `data_root/runs`, the campaign and its results in the
    catalog. Yields `finish(results)`, which writes its ending; every run is closed on exit."""
    data_root = data_root.resolve()  # the catalog keeps each run's directory as given
    data_root.mkdir(parents=True, exist_ok=True)
    disk = DataDisk(data_root, round(config.server.min_free_disk_mb * 1e6))
    if disk.full is not None:
        raise ValueError(f"cannot record in {data_root}: {disk.full}")
    catalog = Catalog(data_root / "catalog.sqlite")

    def failed(cause: str) -> None:
        log.error("recording stopped: %s", cause)

    recorder = Recorder(  # virtual time: every frame's image is kept
        data_root, catalog, run_header(config), VideoSettings.of(config, True), disk, failed
    )
    campaign_id = new_campaign_id()
    catalog.add_campaign(
        campaign_id, campaign.name, campaign.model_dump_json(), len(campaign.expanded())
    )
    catalog.update_campaign(campaign_id, status="running")
    recorder.campaign_id = campaign_id
    engine.subscribe(recorder)

    ended: list[str] = []

    def finish(results: list[StepResult]) -> None:
        ended.append(campaign_status(results))
        catalog.update_campaign(
            campaign_id,
            status=ended[-1],
            step=len(campaign.expanded()),
            results=[dataclasses.asdict(r) for r in results],
        )

    try:
        yield finish
    finally:
        engine.unsubscribe(recorder)
        recorder.close()
        if not ended:  # the run raised: the record says so
            catalog.update_campaign(campaign_id, status="failed")
        catalog.close()
