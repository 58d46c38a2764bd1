"""What a sweep is: a campaign, the rig it runs on, and the points of parameters it runs at.

A sweep file (TOML or JSON) holds `name`, `campaign` (a campaign table, or the path of a
campaign file relative to the sweep file), `config` (a rig-configuration fragment every point
starts from), `seed` and `seeds` (each point is run with seeds seed … seed + seeds − 1), a
`grid` (parameter → values: every combination, the last parameter varying fastest) and/or a
`random` design (`points` drawn uniformly within `ranges`, from `seed`), and `plots`.

A parameter is a dotted path into the rig's configuration (`control.kp_per_mm`,
`fluid.viscosity_pa_s`, `channel.swirl_rad_s`, `camera.noise_grey`, `swimmer.pitch_mm`, …) or
`campaign.FIELD`, which replaces that field in every step that has it (`campaign.amplitude_vpp`).
Every point is validated before anything runs, so a bad value is reported with its point.

A point's identity is the hash of everything that decides its result (the whole rig
configuration, seed included, and the campaign): a sweep restarted, extended or edited reuses
exactly the points whose result cannot have changed.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from app.campaigns.spec import Campaign, load_campaign
from app.config import RigConfig, problems
from app.rig import simulated

MAX_POINTS = 10_000  # grid × random points × seeds
TABLE_VERSION = 1  # part of every point's identity: a new table layout recomputes
CAMPAIGN_PREFIX = "campaign."


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RandomDesign(Model):
    points: Annotated[int, Field(ge=1, le=MAX_POINTS)]
    ranges: dict[str, tuple[float, float]] = Field(min_length=1)

    @model_validator(mode="after")
    def _ranges_are_ordered(self) -> RandomDesign:
        for name, (low, high) in self.ranges.items():
            if not low <= high:
                raise ValueError(f"random range of {name!r}: low {low} is above high {high}")
        return self


class PlotSpec(Model):
    """A column of the table against a parameter, over the rows of one campaign step."""

    x: str
    y: str
    step: Annotated[int, Field(ge=0)] = 0  # the campaign step (0-based, as in the table)
    title: str | None = None


class SweepSpec(Model):
    name: str = "sweep"
    campaign: Campaign
    config: dict[str, Any] = Field(default_factory=dict)
    seed: int = 0
    seeds: Annotated[int, Field(ge=1, le=1_000)] = 1
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: RandomDesign | None = None
    plots: list[PlotSpec] = Field(default_factory=list, max_length=20)
    # each point's campaign recorded and reported as `helixlab report --campaign` does (in
    # OUT/reports/POINT_ID/): slower, since the video is written too
    report: bool = False

    @model_validator(mode="after")
    def _a_bounded_design(self) -> SweepSpec:
        for name, values in self.grid.items():
            if not values:
                raise ValueError(f"grid parameter {name!r} has no values")
        size = int(np.prod([len(v) for v in self.grid.values()], dtype=np.int64))
        size *= (self.random.points if self.random else 1) * self.seeds
        if size > MAX_POINTS:
            raise ValueError(f"the design has {size} points to run; at most {MAX_POINTS}")
        names = self.parameters
        if len(set(names)) != len(names):
            raise ValueError("a parameter is both in the grid and in the random design")
        for name in names:
            _check_path(name, self.campaign)
        return self

    @property
    def parameters(self) -> list[str]:
        return list(self.grid) + (list(self.random.ranges) if self.random else [])


@dataclass(frozen=True)
class Point:
    """One point of the design, everything a worker needs to run it (plain data: it travels)."""

    index: int
    point_id: str
    seed: int
    parameters: dict[str, Any]
    config: dict[str, Any]  # the whole rig configuration, simulated, seed set
    campaign: dict[str, Any]
    report: bool = False  # record the campaign and report it


def load_sweep(path: Path) -> SweepSpec:
    """A sweep from a .toml or .json file; a ValueError naming the file and the problem."""
    try:
        text = path.read_text()
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except OSError as error:
        raise ValueError(f"cannot read the sweep {path}: {error.strerror}") from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not valid {path.suffix[1:].upper()}: {error}") from None
    campaign = data.get("campaign") if isinstance(data, dict) else None
    if isinstance(campaign, str):  # a campaign file beside the sweep
        data["campaign"] = load_campaign(path.parent / campaign).model_dump(mode="json")
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as error:
        raise ValueError(f"{path}: {problems(error, 'sweep')}") from None


def points(spec: SweepSpec) -> list[Point]:
    """Every point of the design in order (grid, then random draws, then seeds fastest),
    each validated into a rig configuration and a campaign."""
    names = list(spec.grid)
    combinations = [
        dict(zip(names, values, strict=True)) for values in itertools.product(*spec.grid.values())
    ]
    if spec.random is not None:
        rng = np.random.default_rng(spec.seed)
        draws = [
            {
                name: float(rng.uniform(low, high))
                for name, (low, high) in spec.random.ranges.items()
            }
            for _ in range(spec.random.points)
        ]
        combinations = [grid | draw for grid in combinations for draw in draws]
    result: list[Point] = []
    for parameters in combinations:
        for replicate in range(spec.seeds):
            seed = spec.seed + replicate
            index = len(result)
            try:
                config, campaign = _point_models(spec, parameters, seed)
            except (ValidationError, ValueError) as error:
                raise ValueError(
                    f"point {index} ({_describe(parameters)}): {_reason(error)}"
                ) from None
            config_data, campaign_data = (
                config.model_dump(mode="json"),
                campaign.model_dump(mode="json"),
            )
            result.append(
                Point(
                    index,
                    point_id(config_data, campaign_data, spec.report),
                    seed,
                    parameters,
                    config_data,
                    campaign_data,
                    spec.report,
                )
            )
    return result


def point_id(config: dict[str, Any], campaign: dict[str, Any], report: bool = False) -> str:
    decides = {"config": config, "campaign": campaign, "table": TABLE_VERSION}
    if report:  # a point run with its report is not done by a run without
        decides["report"] = True
    text = json.dumps(decides, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _point_models(
    spec: SweepSpec, parameters: dict[str, Any], seed: int
) -> tuple[RigConfig, Campaign]:
    config: dict[str, Any] = json.loads(json.dumps(spec.config))  # a deep copy
    step_fields: dict[str, Any] = {}
    for name, value in parameters.items():
        if name.startswith(CAMPAIGN_PREFIX):
            step_fields[name[len(CAMPAIGN_PREFIX) :]] = value
            continue
        *parents, leaf = name.split(".")
        section = config
        for parent in parents:
            section = section.setdefault(parent, {})
        section[leaf] = value
    campaign = spec.campaign
    if step_fields:
        steps = [
            {
                **step.model_dump(),
                **{k: v for k, v in step_fields.items() if k in type(step).model_fields},
            }
            for step in campaign.steps
        ]
        campaign = Campaign.model_validate({**campaign.model_dump(), "steps": steps})
    return simulated(RigConfig.model_validate(config), seed), campaign


def _check_path(name: str, campaign: Campaign) -> None:
    """A parameter must name a step field or a field of the rig's configuration."""
    if name.startswith(CAMPAIGN_PREFIX):
        field = name[len(CAMPAIGN_PREFIX) :]
        if field == "action" or not any(field in type(s).model_fields for s in campaign.steps):
            raise ValueError(f"parameter {name!r}: no step of the campaign has a field {field!r}")
        return
    model: Any = RigConfig
    for part in name.split("."):
        fields = getattr(model, "model_fields", None)
        if fields is None or part not in fields:
            raise ValueError(f"parameter {name!r}: the rig configuration has no {part!r} there")
        model = fields[part].annotation
    if name == "seed":
        raise ValueError("the seed is not a parameter: set `seed` and `seeds`")


def _describe(parameters: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v}" for k, v in parameters.items()) or "no parameters"


def _reason(error: Exception) -> str:
    return problems(error) if isinstance(error, ValidationError) else str(error)
