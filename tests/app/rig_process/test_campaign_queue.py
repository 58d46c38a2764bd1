"""A catalog full of the largest campaigns the API takes never stops the rig: it starts (its
queued campaigns paused), takes a new campaign and clears its queue; the queue's bookkeeping
reads ids and states, not specs (a campaign's spec is read when it is to run)."""

import json

from app.bench.processes import maximal_campaign
from app.campaigns.spec import parse_campaign, stored_spec
from app.config import RigConfig
from app.records.catalog import Catalog
from app.rig_process.campaign_queue import CampaignQueue
from app.rig_process.service import RigService


def test_a_catalog_of_maximal_campaigns_starts_takes_one_more_and_clears(tmp_path, monkeypatch):
    spec_json = stored_spec(parse_campaign(json.dumps(maximal_campaign("maximal")), "json"))
    catalog = Catalog(tmp_path / "catalog.sqlite")
    for k in range(CampaignQueue.MAX_WAITING - 1):
        catalog.add_campaign(f"c-{k:08x}", "maximal", spec_json, 138)
    catalog.close()
    decoded: list[str] = []
    monkeypatch.setattr(
        "app.records.catalog.from_lines", lambda text: decoded.append(text) or {"steps": []}
    )
    service = RigService(RigConfig(), tmp_path, virtual_time=True)
    try:
        queue = service.campaigns
        assert {s for _, s in catalog_states(service)} == {"paused"}  # nothing starts alone
        taken = queue.submit("one more", spec_json, 138)  # the 20th waiting: taken
        assert service.catalog.campaign_status(taken) in ("queued", "running")
        cleared = queue.clear()  # the waiting ones; the new one too unless it started
        assert cleared in (CampaignQueue.MAX_WAITING - 1, CampaignQueue.MAX_WAITING)
        queue.abort(taken)
        assert {s for _, s in catalog_states(service)} <= {"running"}  # the new one, ending
        assert decoded == []  # no spec was decoded for the bookkeeping
    finally:
        service.close()


def catalog_states(service: RigService) -> list[tuple[str, str]]:
    return service.catalog.campaign_states(["queued", "paused", "running"])
