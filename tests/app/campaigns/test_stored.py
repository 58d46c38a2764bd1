"""A campaign as the catalog stores it and the rig reads it back: the same steps in the same
order (sweeps and repeats too), one step per line, the older one-object form still read, and
a campaign too large to store refused with the bound named."""

import json

import pytest

from app.campaigns.spec import Campaign, StoredCampaign, stored_spec
from app.campaigns.stored import from_lines
from app.protocol import MAX_CAMPAIGN_SPEC_CHARS

SWEPT = {
    "name": "swept",
    "steps": [
        {"action": "initialize", "target_mm": [8.0, 0.0, 0.0]},
        {"action": "follow", "waypoints": [{"position_mm": [9.0, 0.0, 0.2]}], "speed_mm_s": 0.5},
        {"action": "hover", "duration_s": 2},
    ],
    "repeats": 2,
    "sweep": {"parameter": "speed_mm_s", "values": [0.25, 1.0]},
}


def test_a_stored_campaign_runs_the_steps_of_the_one_submitted_in_its_order():
    campaign = Campaign.model_validate(SWEPT)
    text = stored_spec(campaign)
    assert len(text.splitlines()) == 1 + len(SWEPT["steps"])  # the head, then a step a line
    stored = StoredCampaign.read(text)
    assert stored.total == len(campaign.expanded()) == 12
    assert list(stored.planned()) == campaign.expanded()
    assert Campaign.model_validate(from_lines(text)) == campaign  # served as submitted


def test_the_older_one_object_form_is_read_too():
    campaign = Campaign.model_validate(SWEPT)
    older = json.dumps(campaign.model_dump(mode="json"))
    assert list(StoredCampaign.read(older).planned()) == campaign.expanded()
    assert Campaign.model_validate(from_lines(older)) == campaign


def test_a_campaign_too_large_to_store_is_refused_naming_the_bound():
    path = [{"position_mm": [8.0 + 0.005 * k, 0.0, 0.0]} for k in range(200)]
    steps = [{"action": "follow", "waypoints": path}] * 300
    with pytest.raises(ValueError, match=f"at most {MAX_CAMPAIGN_SPEC_CHARS}"):
        stored_spec(Campaign.model_validate({"steps": steps}))
