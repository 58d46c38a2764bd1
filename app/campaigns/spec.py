"""What a campaign is: a validated list of experiment steps, with optional sweeps and repeats, as
a file (JSON or TOML, the same fields) or a request's body.

Steps: `initialize` (target_mm, threshold_mm, timeout_s), `follow` (waypoints, speed_mm_s,
timeout_s: `app.protocol.FollowArgs`), `hover` (duration_s), `acoustic`
(duration_s, frequency_hz, amplitude_vpp, burst {cycles, rate_hz} or none), `set_coils` (any of
field_mt, direction, f_down_hz, f_hover_hz, f_up_hz), `calibrate_hover`, `check_coils` and
`scan_acoustic` (the rig measuring its own hover rate, coil constants and the transducer's best
carrier frequency: `app.calibration`), `wait` (duration_s),
`stop`. A sweep names one step field and its values: the steps run once per value (`repeats`
times each), with that field replaced in every step that has it.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from app.campaigns.bounds import check_bounds
from app.campaigns.stored import split, to_lines
from app.config import (
    BurstConfig,
    CarrierHz,
    FieldMt,
    GeneratorVpp,
    PositionMm,
    RateHz,
    Text,
    problems,
)
from app.protocol import MAX_CAMPAIGN_SPEC_CHARS, FollowArgs
from app.strict_numbers import NumbersAreNumbers

MAX_PLANNED_STEPS = 10_000  # steps × repeats × sweep values
DurationS = Annotated[float, Field(ge=0, le=86_400)]  # a step lasts a day at most
TimeoutS = Annotated[float, Field(gt=0, le=3_600)]
MeasuredRateHz = Annotated[float, Field(gt=0, le=500)]  # a rate a calibration measures at


def _distinct_rates(rates_hz: list[float]) -> list[float]:
    """A fit of v(f) needs two rates at least: [0, 0] failed deep in the fit ("SVD did not
    converge")."""
    if len(set(rates_hz)) == 1:
        raise ValueError("give two different rates at least, or none (the default rates)")
    return rates_hz


class Step(NumbersAreNumbers, BaseModel):  # BaseModel named: linters know it is one
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class InitializeStep(Step):
    action: Literal["initialize"]
    target_mm: tuple[PositionMm, PositionMm, PositionMm]  # then the channel and the view
    threshold_mm: Annotated[float, Field(gt=0, le=10)] = 0.1
    timeout_s: TimeoutS = 60.0


class FollowStep(FollowArgs, Step):
    """A path of waypoints, as `POST /follow` takes it; reached at its end."""

    action: Literal["follow"]


class HoverStep(Step):
    action: Literal["hover"]
    duration_s: DurationS


class AcousticStep(Step):
    action: Literal["acoustic"]
    duration_s: DurationS
    frequency_hz: CarrierHz
    amplitude_vpp: GeneratorVpp
    burst: BurstConfig | None = None


class SetCoilsStep(Step):
    action: Literal["set_coils"]
    field_mt: FieldMt | None = None
    direction: Literal["pusher", "puller"] | None = None
    f_down_hz: RateHz | None = None
    f_hover_hz: RateHz | None = None
    f_up_hz: RateHz | None = None


class CalibrateHoverStep(Step):
    """Hover at each rate for `settle_s`, then measure the axial velocity for `measure_s`; fit
    v(f) and propose f_hover and f_down / f_up (∓ `speed_mm_s`). The presets in force are put
    back: the proposal (in the step's detail) is for an operator to accept."""

    action: Literal["calibrate_hover"]
    rates_hz: Annotated[
        list[MeasuredRateHz], Field(max_length=20), AfterValidator(_distinct_rates)
    ] = []  # []: hover ± 20 %
    settle_s: DurationS = 1.0
    measure_s: DurationS = 2.0
    # f_down and f_up are f_hover ∓ this speed's worth: 1e-300 made all three the same rate
    speed_mm_s: Annotated[float, Field(ge=0.01, le=10)] = 0.2


class CheckCoilsStep(Step):
    """Propel the swimmer at rising rates (pusher, then puller, at each) until it steps out of
    the field; m·B from the step-out rate, against the configured moment and coil constants
    (`app.calibration.step_out`). The swimmer is brought back to where it started whenever it
    has drifted `recentre_mm` from it; the presets in force are put back."""

    action: Literal["check_coils"]
    # None: the field at which the configured constants put step-out at 8 Hz, a rate at which
    # the swimmer stays in view long enough to be measured (never above the presets' field)
    field_mt: FieldMt | None = None
    # []: 0.4–1.6 × the predicted step-out rate
    rates_hz: list[MeasuredRateHz] = Field(default_factory=list, max_length=20)
    settle_s: DurationS = 0.3
    measure_s: DurationS = 0.7
    # the step-out search stops at this: 1e-300 said "done" with an uncertainty of 0
    resolution_hz: Annotated[float, Field(ge=0.01, le=50)] = 0.25
    recentre_mm: Annotated[float, Field(gt=0, le=100)] = 2.5


class ScanAcousticStep(Step):
    """Hold the swimmer in START and at each carrier frequency measure the axial velocity for
    `measure_s` with the transducer off, then on, each after `settle_s`: Δv per frequency, at
    one drive (the acoustic settings' burst). Every frequency's setting is checked against the
    limits before anything moves (a burst's duty, cycles × rate / f, and with it the mean
    power grow as the frequency falls). The swimmer is brought back to where it started when it
    has drifted `recentre_mm`. Proposes the frequency of the largest push; the acoustic
    settings in force are put back."""

    action: Literal["scan_acoustic"]
    # []: the transducer's band in 0.5 MHz steps (2.0–5.0 MHz for the V384)
    frequencies_hz: list[CarrierHz] = Field(default_factory=list, max_length=40)
    amplitude_vpp: GeneratorVpp | None = None  # None: the acoustic settings'
    settle_s: DurationS = 1.0
    # four blocks of whole turns (at least 0.5 s each) and a frame: the estimator's least
    measure_s: Annotated[float, Field(ge=2.5, le=3_600)] = 3.0
    recentre_mm: Annotated[float, Field(gt=0, le=100)] = 1.0


class WaitStep(Step):
    action: Literal["wait"]
    duration_s: DurationS


class StopStep(Step):
    action: Literal["stop"]


CALIBRATIONS = (
    CalibrateHoverStep,
    CheckCoilsStep,
    ScanAcousticStep,
)  # their results are recorded as events

AnyStep = Annotated[
    InitializeStep
    | FollowStep
    | HoverStep
    | AcousticStep
    | SetCoilsStep
    | CalibrateHoverStep
    | CheckCoilsStep
    | ScanAcousticStep
    | WaitStep
    | StopStep,
    Field(discriminator="action"),
]


class Sweep(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    parameter: str = Field(max_length=64, pattern=r"^[a-z_]+$")  # a step's field
    values: list[Any] = Field(min_length=1, max_length=1_000)


class CampaignHead(BaseModel):
    """A campaign but its steps."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    name: Text = "campaign"
    repeats: Annotated[int, Field(ge=1, le=1_000)] = 1
    sweep: Sweep | None = None


class Campaign(CampaignHead):
    steps: list[AnyStep] = Field(min_length=1, max_length=MAX_PLANNED_STEPS)

    @model_validator(mode="after")
    def _sweep_names_a_step_field(self) -> Campaign:
        values = 1 if self.sweep is None else len(self.sweep.values)
        planned = len(self.steps) * self.repeats * values
        if planned > MAX_PLANNED_STEPS:
            raise ValueError(
                f"{len(self.steps)} steps × {self.repeats} repeats × {values} sweep values = "
                f"{planned} steps to run; at most {MAX_PLANNED_STEPS}"
            )
        if self.sweep is not None:
            name = self.sweep.parameter
            if not any(name in type(step).model_fields and name != "action" for step in self.steps):
                raise ValueError(f"sweep parameter {name!r} is not a field of any step")
            self.expanded()  # every value must make valid steps
        return self

    def expanded(self) -> list[Planned]:
        """The steps in the order they run, each with its sweep value and repeat number (each
        sweep value's steps validated once, however many repeats)."""
        values: list[Any] = [None] if self.sweep is None else self.sweep.values
        planned: list[Planned] = []
        for value in values:
            steps = [_swept(self.sweep, step, value) for step in self.steps]
            for repeat in range(self.repeats):
                planned.extend(Planned(step, value, repeat) for step in steps)
        return planned

    def targets_mm(self) -> list[tuple[float, float, float]]:
        """Every target its INITIALIZE steps steer to and every waypoint of its FOLLOW steps,
        each once, as the steps are run."""
        found: list[tuple[float, float, float]] = []
        for planned in self.expanded():
            step = planned.step
            if isinstance(step, InitializeStep):
                found.append(step.target_mm)
            elif isinstance(step, FollowStep):
                found.extend(w.position_mm for w in step.waypoints)
        return list(dict.fromkeys(found))


def _swept(sweep: Sweep | None, step: Step, value: Any) -> Step:
    """`step` with the sweep's field set to `value`, where it has that field."""
    if sweep is None or sweep.parameter not in type(step).model_fields:
        return step
    data = step.model_dump() | {sweep.parameter: value}
    return type(step).model_validate(data)


_STEP = TypeAdapter(AnyStep)


def stored_spec(campaign: Campaign) -> str:
    """The campaign as the catalog stores it (`app.campaigns.stored`); ValueError beyond
    `MAX_CAMPAIGN_SPEC_CHARS`."""
    text = to_lines(campaign.model_dump(mode="json"))
    if len(text) > MAX_CAMPAIGN_SPEC_CHARS:
        raise ValueError(
            f"the campaign is {len(text)} characters as stored, defaults included; at most "
            f"{MAX_CAMPAIGN_SPEC_CHARS}: split it into several campaigns"
        )
    return text


@dataclass(frozen=True)
class StoredCampaign:
    """A campaign as the rig runs it from the catalog: its head validated, each step decoded
    and validated only when it is about to run (the API validated the whole; a step that no
    longer validates fails the campaign there)."""

    head: CampaignHead
    step_lines: list[str]  # each step's JSON, as stored

    @classmethod
    def read(cls, text: str) -> StoredCampaign:
        head, step_lines = split(text)
        return cls(CampaignHead.model_validate(head), step_lines)

    @property
    def total(self) -> int:
        values = 1 if self.head.sweep is None else len(self.head.sweep.values)
        return len(self.step_lines) * self.head.repeats * values

    def planned(self) -> Iterator[Planned]:
        """The steps in the order they run, as `Campaign.expanded` gives them."""
        sweep = self.head.sweep
        for value in [None] if sweep is None else sweep.values:
            for repeat in range(self.head.repeats):
                for line in self.step_lines:
                    yield Planned(_swept(sweep, _STEP.validate_json(line), value), value, repeat)


@dataclass(frozen=True)
class Planned:
    step: Step
    sweep_value: Any
    repeat: int


def load_campaign(path: Path) -> Campaign:
    """A campaign from a .json or .toml file; a clear error naming the problem otherwise."""
    try:
        text = path.read_text()
    except OSError as error:
        raise ValueError(f"cannot read the campaign {path}: {error.strerror}") from None
    return parse_campaign(text, "toml" if path.suffix.lower() == ".toml" else "json", str(path))


def parse_campaign(
    text: str, kind: Literal["toml", "json"], source: str = "the campaign"
) -> Campaign:
    """A campaign from a file's text; a ValueError naming `source` and every problem otherwise
    (a bound of `app.campaigns.bounds` before anything is parsed)."""
    check_bounds(text, kind, source)
    try:
        data = tomllib.loads(text) if kind == "toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{source} is not valid {kind.upper()}: {error}") from None
    except RecursionError:
        raise ValueError(f"{source} nests too deeply to be a campaign") from None
    try:
        return Campaign.model_validate(data)
    except RecursionError:
        raise ValueError(f"{source} nests too deeply to be a campaign") from None
    except ValidationError as error:
        raise ValueError(f"{source}: {problems(error, 'campaign')}") from None
