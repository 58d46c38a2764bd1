"""The sweep file: its points in order, parameters checked before anything runs, and point
identities that change exactly when something that decides the result changes."""

import json

import pytest

from app.sweep.design import SweepSpec, load_sweep, points

CAMPAIGN = {
    "steps": [
        {"action": "initialize", "target_mm": [9.0, 0.0, 0.0]},
        {"action": "acoustic", "duration_s": 1, "frequency_hz": 3.5e6, "amplitude_vpp": 0.1},
    ]
}


def spec(**fields):
    return SweepSpec.model_validate({"campaign": CAMPAIGN} | fields)


def test_the_grid_runs_every_combination_last_parameter_fastest_then_seeds():
    design = points(
        spec(grid={"control.kp_per_mm": [0.5, 1.0], "channel.swirl_rad_s": [0, 2]}, seeds=2, seed=7)
    )
    seen = [
        (p.parameters["control.kp_per_mm"], p.parameters["channel.swirl_rad_s"], p.seed)
        for p in design
    ]
    assert seen == [(kp, swirl, seed) for kp in (0.5, 1.0) for swirl in (0, 2) for seed in (7, 8)]
    assert [p.index for p in design] == list(range(8))
    first = design[0].config
    assert first["control"]["kp_per_mm"] == 0.5
    assert first["channel"]["swirl_rad_s"] == 0
    assert first["seed"] == 7
    assert first["camera"]["backend"] == "simulated"  # every instrument its twin
    assert first["coils"]["simulated"]


def test_a_random_design_is_drawn_from_the_seed_within_its_ranges():
    fields = {"random": {"points": 20, "ranges": {"fluid.viscosity_pa_s": [0.9, 1.1]}}, "seed": 3}
    drawn = [p.parameters["fluid.viscosity_pa_s"] for p in points(spec(**fields))]
    assert drawn == [p.parameters["fluid.viscosity_pa_s"] for p in points(spec(**fields))]
    assert all(0.9 <= v <= 1.1 for v in drawn)
    assert len(set(drawn)) == 20
    assert drawn != [
        p.parameters["fluid.viscosity_pa_s"] for p in points(spec(**fields | {"seed": 4}))
    ]


def test_a_campaign_parameter_replaces_the_field_in_every_step_that_has_it():
    design = points(spec(grid={"campaign.amplitude_vpp": [0.05, 0.14]}))
    amplitudes = [p.campaign["steps"][1]["amplitude_vpp"] for p in design]
    assert amplitudes == [0.05, 0.14]
    assert "amplitude_vpp" not in design[0].campaign["steps"][0]


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"grid": {"control.kp": [1]}}, "no 'kp'"),
        ({"grid": {"campaign.pitch_mm": [1]}}, "no step of the campaign has a field 'pitch_mm'"),
        ({"grid": {"control.kp_per_mm": []}}, "has no values"),
        ({"grid": {"control.kp_per_mm": list(range(101))}, "seeds": 100}, "at most 10000"),
        ({"random": {"points": 2, "ranges": {"fluid.viscosity_pa_s": [1.1, 0.9]}}}, "above high"),
    ],
)
def test_a_bad_design_is_refused_before_anything_runs(fields, message):
    with pytest.raises(ValueError, match=message):
        spec(**fields)


def test_a_bad_value_is_reported_with_its_point():
    with pytest.raises(ValueError, match=r"point 1 \(control.kp_per_mm = -1\).*kp_per_mm"):
        points(spec(grid={"control.kp_per_mm": [1.0, -1]}))


def test_a_point_is_identified_by_what_decides_its_result():
    base = points(spec(grid={"control.kp_per_mm": [0.5, 1.0]}))
    again = points(spec(grid={"control.kp_per_mm": [1.0, 0.5, 2.0]}))  # reordered, extended
    assert {p.point_id for p in base} < {p.point_id for p in again}
    other_rig = points(
        spec(grid={"control.kp_per_mm": [0.5, 1.0]}, config={"channel": {"swirl_rad_s": 1}})
    )
    assert not {p.point_id for p in base} & {p.point_id for p in other_rig}
    other_seed = points(spec(grid={"control.kp_per_mm": [0.5, 1.0]}, seed=1))
    assert not {p.point_id for p in base} & {p.point_id for p in other_seed}


def test_a_sweep_file_may_name_its_campaign_file(tmp_path):
    (tmp_path / "climb.json").write_text(json.dumps(CAMPAIGN))
    (tmp_path / "sweep.toml").write_text(
        'campaign = "climb.json"\n[grid]\n"camera.noise_grey" = [2, 4]\n'
    )
    design = points(load_sweep(tmp_path / "sweep.toml"))
    assert [p.config["camera"]["noise_grey"] for p in design] == [2, 4]
    (tmp_path / "bad.toml").write_text('campaign = "climb.json"\nseeds = 0\n')
    with pytest.raises(ValueError, match=r"bad\.toml: seeds"):
        load_sweep(tmp_path / "bad.toml")


def test_the_command_refuses_a_bad_sweep_in_one_line(tmp_path, capsys):
    from app.cli import main

    (tmp_path / "sweep.toml").write_text("[campaign]\nsteps = []\n")
    assert main(["sweep", str(tmp_path / "sweep.toml")]) == 2
    said = capsys.readouterr().err.strip()
    assert said.startswith("helixlab sweep: error:")
    assert "campaign.steps" in said
    assert "\n" not in said
