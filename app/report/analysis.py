"""A run's numbers: time in each mode, how much of it was tracked, the mirror's alignment, the
helical path's radius, the position error, and for every ACOUSTIC window the axial velocity
before, during and after, Δv with its interval, the settling time and the force (measured from
Δv and predicted by the twin). What cannot be computed is said, with why, never made up."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.calibration.mirror import MirrorCheck
from app.config import AcousticConfig, RigConfig
from app.report import force
from app.report.table import RunTable
from app.report.velocity import (
    MIN_BLOCKS,
    Velocity,
    block_s,
    smoothed_velocity,
    window_velocity,
)
from simulators.twin.observables import path_radius_m

STEERING = ("INITIALIZE", "START", "ACOUSTIC", "FOLLOW", "JOG")
HOVERING = ("START", "ACOUSTIC")
CONTEXT_S = (2.0, 30.0)  # before and after a window: as long as it, within these bounds
# settled: the smoothed velocity within this fraction of Δv of the window's late velocity, or
# within NOISE_BAND of the trace's own spread there, whichever is wider
SETTLED_FRACTION = 0.1
NOISE_BAND = 3.0


def segments(mode: np.ndarray, name: str) -> list[tuple[int, int]]:
    """[start, stop) of each stretch of frames in `name`."""
    inside = np.concatenate([[0], (mode == name).astype(int), [0]])
    edges = np.flatnonzero(np.diff(inside))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def acoustic_at(table: RunTable, frame: int, config: RigConfig | None) -> AcousticConfig | None:
    """The acoustic settings in force at `frame`: the run's configuration, then every setting
    event up to that frame."""
    current = None if config is None else config.acoustic
    for event in table.events:
        if event.get("kind") == "setting" and "acoustic" in event and event["frame"] <= frame:
            current = AcousticConfig.model_validate(event["acoustic"])
    return current


def analyse(table: RunTable) -> dict[str, Any]:
    missing: list[str] = []
    period_s = table.frame_period_s
    report: dict[str, Any] = {
        "source": table.source.name,  # the run's directory or the table's file: no path
        "kind": table.kind,
        "run_id": table.header.get("id"),
        "outcome": table.header.get("outcome"),
        "frames": len(table),
        "duration_s": float(table.time_s[-1] - table.time_s[0] + period_s),
        "found_fraction": float(table.found.mean()),
        "velocity_smoothing": {
            "method": "centred difference over whole turns of the field, at least 0.5 s",
            "window_s": block_s(_rotation_hz(table, 0, len(table))),
        },
    }
    if table.header.get("outcome") == "interrupted":
        missing.append("the run was interrupted: it ends where its table ends")
    report["mirror"] = _mirror(table, missing)
    if table.mode is None:
        missing.append("modes, field, target, ACOUSTIC windows, force: a track has positions only")
        report.update(time_in_mode_s=None, found_fraction_steering=None, acoustic_windows=[])
        report["helical_path_radius_mm"] = _path_radius(table, np.ones(len(table), bool), missing)
        report["not_computed"] = missing
        return report
    steering = np.isin(table.mode, STEERING)
    report["time_in_mode_s"] = {
        str(m): float((table.mode == m).sum() * period_s) for m in np.unique(table.mode)
    }
    report["found_fraction_steering"] = (
        float(table.found[steering].mean()) if steering.any() else None
    )
    report["helical_path_radius_mm"] = _path_radius(table, np.isin(table.mode, HOVERING), missing)
    report["position_error_rms_mm"] = _error_rms(table, steering, missing)
    config = table.config()
    if config is None:
        missing.append("force: the run's configuration is not in its header")
    report["acoustic_windows"] = [
        _window(table, k, on, off, config)
        for k, (on, off) in enumerate(segments(table.mode, "ACOUSTIC"))
    ]
    if not report["acoustic_windows"]:
        missing.append("Δv and force: the run has no ACOUSTIC window")
    report["force_model"] = None
    if config is not None:
        try:
            report["force_model"] = {
                "axial_resistance_n_s_m": force.axial_resistance_n_s_m(config),
                "visible_offset_mm": force.visible_offset_mm(config),
                "wave": config.transducer.wave,
            }
        except ValueError as error:
            missing.append(f"force model: {error}")
    report["not_computed"] = missing
    return report


def _mirror(table: RunTable, missing: list[str]) -> dict[str, Any] | None:
    if table.x_disagreement_mm is None:
        missing.append("mirror: the table has no x_disagreement_mm column")
        return None
    check = MirrorCheck()
    for value in table.x_disagreement_mm:
        check.add(None if math.isnan(value) else float(value))
    return check.report()


def _path_radius(table: RunTable, frames: np.ndarray, missing: list[str]) -> float | None:
    seen = frames & table.found
    if seen.sum() < 10:
        missing.append("helical path radius: fewer than 10 tracked frames hovering")
        return None
    radius_m = path_radius_m(table.position_mm[seen][:, 1:] * 1e-3)
    if math.isnan(radius_m):
        missing.append("helical path radius: the track sweeps less than a quarter turn (a drift)")
        return None
    return radius_m * 1e3


def _error_rms(
    table: RunTable, steering: np.ndarray, missing: list[str]
) -> dict[str, float] | None:
    if table.error_mm is None:
        missing.append("position error: the run had no target")
        return None
    errors = table.error_mm[steering & np.isfinite(table.error_mm).all(axis=1)]
    if not len(errors):
        missing.append("position error: no tracked frame had a target")
        return None
    rms = np.sqrt(np.mean(errors**2, axis=0))
    return {"x": float(rms[0]), "y": float(rms[1]), "z": float(rms[2]),
            "norm": float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))}  # fmt: skip


def _rotation_hz(table: RunTable, start: int, stop: int) -> float:
    if table.frequency_hz is None:
        return 0.0
    rates = np.abs(table.frequency_hz[start:stop])
    rates = rates[np.isfinite(rates)]
    return float(np.median(rates)) if len(rates) else 0.0


def _velocity(table: RunTable, start: int, stop: int) -> Velocity | str:
    return window_velocity(
        table.time_s[start:stop], table.position_mm[start:stop, 0], _rotation_hz(table, start, stop)
    )


def _window(
    table: RunTable, index: int, on: int, off: int, config: RigConfig | None
) -> dict[str, Any]:
    """One ACOUSTIC window: frames [on, off)."""
    assert table.mode is not None
    missing: list[str] = []
    period_s = table.frame_period_s
    duration_s = (off - on) * period_s
    context = round(min(max(duration_s, CONTEXT_S[0]), CONTEXT_S[1]) / period_s)
    ended = off < len(table)
    result: dict[str, Any] = {
        "index": index,
        "on_s": float(table.time_s[on]),
        "off_s": float(table.time_s[off - 1] + period_s),
        "duration_s": duration_s,
        "ended": ended,
        "found_fraction": float(table.found[on:off].mean()),
    }
    # a block after a change of mode is left out: the field's rate changed there
    skip = round(block_s(_rotation_hz(table, max(0, on - context), on)) / period_s)
    before_start = on
    while before_start > max(0, on - context) and table.mode[before_start - 1] == "START":
        before_start -= 1
    if before_start == 0 or table.mode[before_start - 1] != "START":
        before_start = min(on, before_start + skip)  # the START began here
    before = _velocity(table, before_start, on) if before_start < on else "no START before it"
    after_stop = off
    while after_stop < min(len(table), off + context + skip) and table.mode[after_stop] == "START":
        after_stop += 1
    if not ended:
        after: Velocity | str = "the run ended in ACOUSTIC"
    elif after_stop > off + skip:
        after = _velocity(table, off + skip, after_stop)
    else:
        after = "no START after it"
    settling_s, during = _settling(table, on, off, before)
    result["settling_time_s"] = settling_s
    if settling_s is None:
        missing.append("settling time: the velocity had not settled before the window's late part")
    for name, value in (("before", before), ("during", during), ("after", after)):
        result[name] = value.as_json() if isinstance(value, Velocity) else None
        if not isinstance(value, Velocity):
            missing.append(f"velocity {name}: {value}")
    delta = None
    if isinstance(before, Velocity) and isinstance(during, Velocity):
        delta = (
            during.mean_mm_s - before.mean_mm_s,
            math.hypot(during.ci95_mm_s, before.ci95_mm_s),
        )
    result["delta_v_mm_s"], result["delta_v_ci95_mm_s"] = delta or (None, None)
    if delta is None:
        missing.append("Δv: needs the velocity before and during")
    acoustic = acoustic_at(table, int(table.frame[on]), config)
    result["acoustic"] = None if acoustic is None else acoustic.model_dump(mode="json")
    result.update(_forces(table, on, off, config, acoustic, delta, missing))
    result["not_computed"] = missing
    return result


def _settling(
    table: RunTable, on: int, off: int, before: Velocity | str
) -> tuple[float | None, Velocity | str]:
    """How long after ACOUSTIC on the smoothed velocity takes to stay near the window's late
    velocity (its second half's), and the velocity over the rest of the window."""
    period_s = table.frame_period_s
    rotation_hz = _rotation_hz(table, on, off)
    blocks = math.ceil((MIN_BLOCKS + 1) * block_s(rotation_hz) / period_s)
    middle = max(on, min((on + off) // 2, off - blocks))  # the late part: half, or enough
    late = _velocity(table, middle, off)
    if not isinstance(late, Velocity):
        return None, _velocity(table, on, off)
    change = late.mean_mm_s - before.mean_mm_s if isinstance(before, Velocity) else 0.0
    reach = round(0.5 * block_s(rotation_hz) / period_s)  # the trace's look past the window
    trace = smoothed_velocity(table.time_s, table.position_mm[:, 0], rotation_hz)[on : off - reach]
    noise = float(np.nanstd(trace[middle - on :])) if off - reach > middle else 0.0
    tolerance = max(SETTLED_FRACTION * abs(change), NOISE_BAND * noise, late.ci95_mm_s)
    # only before the late part: there the trace's own spread sets the band, and 3 of it are
    # crossed by chance somewhere in a few dozen correlated samples one time in ten
    early = trace[: middle - on]
    away = np.flatnonzero(np.abs(early - late.mean_mm_s) > tolerance)  # NaN compares False
    first = 0 if not len(away) else int(away[-1]) + 1
    if on + first >= middle:
        return None, late  # it had not settled before the late part: the late part it is
    return first * period_s, _velocity(table, on + first, off)


def _forces(
    table: RunTable,
    on: int,
    off: int,
    config: RigConfig | None,
    acoustic: AcousticConfig | None,
    delta: tuple[float, float] | None,
    missing: list[str],
) -> dict[str, Any]:
    out: dict[str, Any] = dict.fromkeys(
        ("pressure_kpa", "force_measured_n", "force_measured_ci95_n", "force_predicted_n",
         "force_ratio"),
    )  # fmt: skip
    if config is None or acoustic is None:
        missing.append("force: the run's configuration is not in its header")
        return out
    out["pressure_kpa"] = force.acoustic_field(config, acoustic).pressure_amplitude_pa * 1e-3
    resistance = force.axial_resistance_n_s_m(config)
    if delta is not None:
        out["force_measured_n"] = delta[0] * 1e-3 * resistance
        out["force_measured_ci95_n"] = delta[1] * 1e-3 * resistance
    try:
        out["force_predicted_n"] = force.predicted_force_n(
            config, acoustic, table.position_mm[on:off, 0]
        )
    except ValueError as error:
        missing.append(f"predicted force: {error}")
    measured, predicted = out["force_measured_n"], out["force_predicted_n"]
    if measured is not None and predicted:
        out["force_ratio"] = measured / predicted
    return out
