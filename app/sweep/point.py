"""One point of a sweep, run where Dask puts it: the campaign in virtual time on a simulated rig
built from the point's configuration, and its table rows (one per campaign step).

Whatever goes wrong at a point (a configuration the limits refuse, an instrument fault, a bug)
becomes that point's error row: a sweep never stops for one point. The rows hold only what the
point's configuration and seed decide, never wall-clock times or where it ran, so the table is
the same whichever worker ran which point.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.campaigns.runner import CampaignRunner, StepResult
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.loop.engine import Engine
from app.records.recorded_campaign import recorded_campaign
from app.report.campaign_report import find_campaign, write_campaign_report
from app.rig import assemble
from app.sweep.design import Point

STEP_COLUMNS = (
    "step",
    "action",
    "outcome",
    "duration_s",
    "frames",
    "final_error_mm",
    "mean_axial_velocity_mm_s",
    "mean_lateral_error_mm",
    "sweep_value",
    "repeat",
    "detail",
    "error",
)


@dataclass(frozen=True)
class PointResult:
    point_id: str
    rows: list[dict[str, Any]]
    error: str | None  # the point failed: its one row says why
    wall_s: float  # what it cost (kept beside the table, not in it)
    report: dict[str, bytes] = dataclasses.field(default_factory=dict)  # file → its contents


def run_point(point: Point) -> PointResult:
    started = time.perf_counter()
    try:
        config = RigConfig.model_validate(point.config)
        campaign = Campaign.model_validate(point.campaign)
        if point.report:
            results, report = _reported(config, campaign)
        else:
            with assemble(config) as rig:  # no pace: virtual time, as fast as the CPU allows
                results, report = CampaignRunner(Engine(rig)).run(campaign), {}
        rows = [_row(point, result) for result in results]
        return PointResult(point.point_id, rows, None, time.perf_counter() - started, report)
    except Exception as error:  # the point's error is its result
        return failed(point, error, time.perf_counter() - started)


def _reported(config: RigConfig, campaign: Campaign) -> tuple[list[StepResult], dict[str, bytes]]:
    """The campaign recorded where the worker is (a scratch directory) and reported there;
    the report's files come back (they travel: the worker may be another machine)."""
    with tempfile.TemporaryDirectory(prefix="helixlab-point-") as scratch:
        root = Path(scratch)
        with assemble(config) as rig:
            engine = Engine(rig)
            with recorded_campaign(root, config, engine, campaign) as finish:
                results = CampaignRunner(engine).run(campaign)
                finish(results)
        record, runs = find_campaign(str(root), root)
        out = root / "report"
        write_campaign_report(record, runs, out)
        files = {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    return results, files


def failed(point: Point, error: BaseException, wall_s: float = 0.0) -> PointResult:
    """The one row of a point that could not run, with the error's last frames."""
    where = traceback.extract_tb(error.__traceback__)[-3:]
    text = f"{type(error).__name__}: {error}"
    if where:
        text += (
            " (at "
            + " < ".join(f"{f.filename.rsplit('/', 1)[-1]}:{f.lineno}" for f in reversed(where))
            + ")"
        )
    row = identity(point) | dict.fromkeys(STEP_COLUMNS) | {"outcome": "error", "error": text}
    return PointResult(point.point_id, [row], text, wall_s)


def identity(point: Point) -> dict[str, Any]:
    """A row's first columns: which point of the design it belongs to."""
    return {"point": point.index, "point_id": point.point_id, "seed": point.seed} | {
        name: _cell(value) for name, value in point.parameters.items()
    }


def _row(point: Point, result: StepResult) -> dict[str, Any]:
    step = dataclasses.asdict(result)
    row = identity(point) | {
        name: step.get(name) for name in STEP_COLUMNS if name not in ("step", "detail", "error")
    }
    row |= {
        "step": result.index,
        "sweep_value": _cell(result.sweep_value),
        "detail": json.dumps(result.detail, sort_keys=True, default=str) if result.detail else None,
        "error": None,
    }
    return {name: row[name] for name in (*identity(point), *STEP_COLUMNS)}


def _cell(value: Any) -> Any:
    """Scalars as they are; anything else (a position, a list of rates) as JSON text."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return json.dumps(value)
