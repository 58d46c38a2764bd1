"""The coil constants checked by step-out: the search against the closed-form step-out curve of a
magnetic dipole in a rotating field, and the campaign action on the twin, whose amplifiers are
not what the configuration says (the field it makes is then 5/6 of the one configured)."""

import math

import pytest

from app.calibration.step_out import (
    SYNCHRONOUS,
    StepOutSearch,
    coil_check,
    moment_field_a_m2_t,
)
from app.campaigns.runner import CampaignRunner
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.loop.engine import Engine
from app.loop.telemetry import Event
from app.rig import assemble, rotational_mobility_rad_s_n_m


def dipole_propulsion_mm_s(rate_hz: float, step_out_hz: float, advance_mm: float = 0.4) -> float:
    """A dipole follows the field up to step-out; above it, it spins on average at
    f − √(f² − f_so²) (the Adler equation), and so advances."""
    if rate_hz <= step_out_hz:
        return advance_mm * rate_hz
    return advance_mm * (rate_hz - math.sqrt(rate_hz**2 - step_out_hz**2))


@pytest.mark.parametrize("step_out_hz", [3.3, 7.0, 11.8])
def test_the_search_brackets_the_step_out_rate_to_its_resolution(step_out_hz):
    search = StepOutSearch([2.0, 4.0, 6.0, 8.0, 10.0, 12.0], resolution_hz=0.1)
    while (rate := search.next_rate()) is not None:
        search.record(rate, dipole_propulsion_mm_s(rate, step_out_hz))
    low, high = search.step_out_hz()
    # where the Adler curve falls to SYNCHRONOUS of the advance: 1.1 % above step-out
    seen_hz = step_out_hz / math.sqrt(1 - (1 - SYNCHRONOUS) ** 2)
    assert low <= seen_hz < high
    assert seen_hz / step_out_hz < 1.012
    assert high - low <= 0.1
    assert len(search.points) <= 6 + math.ceil(math.log2(2.0 / 0.1))


def test_a_search_that_cannot_say_says_why():
    stalled = StepOutSearch([2.0, 4.0], resolution_hz=0.1)
    with pytest.raises(ValueError, match="does not advance at 2 Hz"):
        stalled.record(2.0, 0.0)
    following = StepOutSearch([2.0, 4.0], resolution_hz=0.1)
    while (rate := following.next_rate()) is not None:
        following.record(rate, dipole_propulsion_mm_s(rate, 20.0))
    with pytest.raises(ValueError, match="followed the field up to 4 Hz"):
        following.step_out_hz()


def test_the_check_warns_beyond_ten_percent_only():
    mobility = 1e8  # rad/s per N·m
    truth = moment_field_a_m2_t(8.0, mobility)
    assert truth == pytest.approx(2 * math.pi * 8.0 / mobility)
    assert coil_check((7.9, 8.1), mobility, truth / 1e-3, 1e-3)["warning"] is None
    near = coil_check((8.6, 8.8), mobility, truth / 1e-3, 1e-3)  # 9 % off
    assert near["ratio"] == pytest.approx(1.0875)
    assert near["warning"] is None
    far = coil_check((9.0, 9.2), mobility, truth / 1e-3, 1e-3)
    assert far["warning"] is not None
    assert "coil constants" in far["warning"]


CHECK = {
    "steps": [
        {"action": "initialize", "target_mm": [9.0, 0.0, 0.0], "timeout_s": 30},
        {"action": "check_coils"},
    ]
}


@pytest.mark.parametrize(
    ("configured_a_per_v", "field_ratio"), [(0.5, 1.0), (0.6, 0.5 / 0.6)], ids=["right", "wrong"]
)
def test_step_out_on_the_twin_measures_the_field_it_really_makes(configured_a_per_v, field_ratio):
    """The twin's amplifiers give 0.5 A/V; the configuration says `configured_a_per_v`, so the
    engine asks for volts that make `field_ratio` times the field it believes it makes."""
    truth = RigConfig()
    with assemble(truth) as rig:
        configured = {"amplifier_a_per_v": configured_a_per_v}
        axes = {a: getattr(truth.coils, a).model_copy(update=configured) for a in "xyz"}
        rig.config = truth.model_copy(update={"coils": truth.coils.model_copy(update=axes)})
        engine = Engine(rig)
        events: list[Event] = []
        engine.subscribe(lambda m: events.append(m) if isinstance(m, Event) else None)
        result = CampaignRunner(engine).run(Campaign.model_validate(CHECK))[-1]
        assert result.outcome == "done", result.detail
        assert engine.config.drive == truth.drive  # the presets put back
    check = result.detail["check"]
    field_t = result.detail["field_mt"] * 1e-3
    mobility = rotational_mobility_rad_s_n_m(truth)
    exact_hz = truth.swimmer.moment_am2 * field_t * field_ratio * mobility / (2 * math.pi)
    low, high = check["step_out_interval_hz"]
    assert low - 0.3 <= exact_hz <= high + 0.3  # the dipole's step-out, to a resolution or so
    assert check["ratio"] == pytest.approx(field_ratio, rel=0.05)
    assert (check["warning"] is None) == (field_ratio == 1.0)
    recorded = [e for e in events if e.kind == "calibration"]
    assert [e.detail["action"] for e in recorded] == ["check_coils"]
    assert recorded[0].detail["check"] == check
