"""Running a campaign on the engine, through a link (`app.campaigns.links`).

Pause holds at the next step boundary; abort ends the step at the next frame. Each step is
judged: `reached`, `done`, `timeout`, `refused` (a limit or a transition, with the reason),
`fault`, `aborted`, `failed` (a calibration that could not say, with the reason); after anything
but `reached`/`done` the rest is `skipped`. The rig is stopped at the end whatever happened. A
calibration's result is also an event of the engine's, and so of the run that records it.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import ValidationError

from app.calibration.acoustic_scan import best_frequency, default_frequencies_hz
from app.calibration.hover import hover_fit
from app.calibration.step_out import StepOutSearch, coil_check, step_out_rate_hz
from app.campaigns.links import EngineLink, SteppedEngine
from app.campaigns.spec import (
    CALIBRATIONS,
    AcousticStep,
    CalibrateHoverStep,
    Campaign,
    CheckCoilsStep,
    FollowStep,
    HoverStep,
    InitializeStep,
    Planned,
    ScanAcousticStep,
    SetCoilsStep,
    Step,
    StoredCampaign,
    WaitStep,
)
from app.config import (
    AcousticConfig,
    DriveConfig,
)
from app.limits import generator_settings
from app.loop.commands import (
    AcousticOff,
    AcousticOn,
    Command,
    Configure,
    Follow,
    Initialize,
    Note,
    Start,
    Stop,
)
from app.loop.control import FixedTarget
from app.loop.engine import Engine
from app.loop.field import Direction, propels_up
from app.loop.modes import Mode, TransitionRefusedError
from app.loop.path import Path
from app.loop.telemetry import Snapshot
from app.report.velocity import Velocity, window_velocity
from app.rig import rotational_mobility_rad_s_n_m
from drivers.base import InstrumentError

MT = 1e-3  # tesla per millitesla
EXPECTED_STEP_OUT_HZ = 8.0  # check_coils' default field puts step-out here


@dataclass
class StepResult:
    index: int
    action: str
    outcome: str
    duration_s: float = 0.0
    frames: int = 0
    final_error_mm: float | None = None
    mean_axial_velocity_mm_s: float | None = None
    mean_lateral_error_mm: float | None = None  # the path's mean distance from the target's axis
    sweep_value: Any = None
    repeat: int = 0
    detail: dict[str, Any] = field(default_factory=dict)


class _RefusedError(Exception):
    pass


class _AbortedError(Exception):
    pass


@dataclass
class CampaignControl:
    """Set from other threads: pause holds at the next step boundary, abort ends it."""

    paused: threading.Event = field(default_factory=threading.Event)
    aborted: threading.Event = field(default_factory=threading.Event)


class CampaignRunner:
    """Runs a campaign through a link to the engine; the link's thread owns the steps."""

    def __init__(
        self,
        link: Engine | EngineLink,
        progress: Callable[[int, int, str], None] | None = None,
        control: CampaignControl | None = None,
    ) -> None:
        self.link: EngineLink = SteppedEngine(link) if isinstance(link, Engine) else link
        self.engine = self.link.engine
        self.progress = progress
        self.control = control or CampaignControl()

    def run(self, campaign: Campaign | StoredCampaign) -> list[StepResult]:
        """Every planned step in order (a stored campaign's read as each comes)."""
        if isinstance(campaign, StoredCampaign):
            return self._run_planned(campaign.planned(), campaign.total)
        planned = campaign.expanded()
        return self._run_planned(iter(planned), len(planned))

    def _run_planned(self, planned: Iterator[Planned], total: int) -> list[StepResult]:
        results: list[StepResult] = []
        try:
            for index, item in enumerate(planned):
                action = item.step.model_dump()["action"]
                if self.progress is not None:
                    self.progress(index, total, action)
                self._hold_while_paused()
                if results and results[-1].outcome not in ("reached", "done"):
                    result = StepResult(index, action, "skipped")
                else:
                    result = self._run_step(index, item.step)
                result.sweep_value, result.repeat = item.sweep_value, item.repeat
                results.append(result)
        finally:
            with contextlib.suppress(Exception):  # stopping is best effort: a fault stops anyway
                self.link.command(Stop())
        return results

    def _hold_while_paused(self) -> None:
        while self.control.paused.is_set() and not self.control.aborted.is_set():
            self.link.frame()  # the rig goes on in its mode; the next step waits

    def _run_step(self, index: int, step: Step) -> StepResult:
        action = step.model_dump()["action"]
        snapshots: list[Snapshot] = []
        detail: dict[str, Any] = {}
        try:
            outcome = self._execute(step, snapshots, detail)
        except _RefusedError as refusal:
            return StepResult(index, action, "refused", detail={"reason": str(refusal)})
        except _AbortedError:
            outcome = "aborted"
        result = self._judge(index, action, outcome, snapshots)
        result.detail.update(detail)
        if isinstance(step, CALIBRATIONS):  # into the run's events, beside its video and table
            with contextlib.suppress(_RefusedError):
                self._command(
                    Note("calibration", (("action", action), ("outcome", outcome), *detail.items()))
                )
        return result

    def _execute(self, step: Step, snapshots: list[Snapshot], detail: dict[str, Any]) -> str:
        if self.control.aborted.is_set():
            raise _AbortedError
        if isinstance(step, InitializeStep):
            target = FixedTarget(step.target_mm)
            self._command(Initialize(target, step.threshold_mm, step.timeout_s))
            while self.engine.mode == Mode.INITIALIZE:
                snapshots.append(self._frame())
            if self.engine.mode == Mode.START:
                return "reached"
            return "fault" if self.engine.mode == Mode.FAULT else "timeout"
        if isinstance(step, FollowStep):
            self._command(Follow(Path.from_json(step.model_dump()), step.timeout_s))
            while self.engine.mode == Mode.FOLLOW:
                snapshots.append(self._frame())
            if self.engine.mode == Mode.START:
                return "reached"
            return "fault" if self.engine.mode == Mode.FAULT else "timeout"
        if isinstance(step, HoverStep):
            self._hovering()
            return self._for(step.duration_s, snapshots)
        if isinstance(step, AcousticStep):
            waveform = AcousticConfig(
                frequency_hz=step.frequency_hz, amplitude_vpp=step.amplitude_vpp, burst=step.burst
            )
            self._command(Configure(acoustic=waveform))
            self._hovering()
            self._command(AcousticOn())
            outcome = self._for(step.duration_s, snapshots)
            if outcome == "done":
                self._command(AcousticOff())
            return outcome
        if isinstance(step, SetCoilsStep):
            changes = step.model_dump(exclude={"action"}, exclude_none=True)
            self._command(Configure(drive=self.engine.config.drive.model_copy(update=changes)))
            return "done"
        if isinstance(step, CalibrateHoverStep):
            return self._calibrate_hover(step, snapshots, detail)
        if isinstance(step, CheckCoilsStep):
            return self._check_coils(step, snapshots, detail)
        if isinstance(step, ScanAcousticStep):
            return self._scan_acoustic(step, snapshots, detail)
        if isinstance(step, WaitStep):
            return self._for(step.duration_s, snapshots)
        self._command(Stop())
        return "done"

    def _calibrate_hover(
        self, step: CalibrateHoverStep, snapshots: list[Snapshot], detail: dict[str, Any]
    ) -> str:
        self._hovering()
        drive = self.engine.config.drive
        rates = step.rates_hz or [drive.f_hover_hz * k for k in (0.8, 0.9, 1.0, 1.1, 1.2)]
        points: list[tuple[float, float]] = []
        detail["points"] = points
        try:
            for rate in rates:
                outcome, velocity = self._velocity(step, drive, {"f_hover_hz": rate}, snapshots)
                if outcome != "done":
                    return outcome
                if velocity is not None:
                    points.append((rate, velocity))
        finally:
            self._restore(drive, detail)
        try:
            detail["proposal"] = hover_fit(points, step.speed_mm_s)
        except ValueError as error:
            detail["reason"] = str(error)
            return "failed"
        return "done"

    def _check_coils(
        self, step: CheckCoilsStep, snapshots: list[Snapshot], detail: dict[str, Any]
    ) -> str:
        self._hovering()
        config = self.engine.config
        drive = config.drive
        mobility = rotational_mobility_rad_s_n_m(config)
        moment = config.swimmer.moment_am2
        field_mt = step.field_mt or min(
            drive.field_mt, EXPECTED_STEP_OUT_HZ * 2 * math.pi / (moment * mobility) / MT
        )
        predicted_hz = step_out_rate_hz(moment * field_mt * MT, mobility)
        rates = step.rates_hz or [predicted_hz * k for k in (0.4, 0.7, 0.9, 1.1, 1.3, 1.6)]
        search = StepOutSearch(rates, step.resolution_hz)
        home = self._position_mm()
        detail.update(field_mt=field_mt, points=search.points)
        # the sense that lifts the swimmer first, whichever way its head points
        head_down = config.swimmer.head_down
        senses: tuple[Direction, Direction] = ("pusher", "puller")
        rising_first = senses if propels_up("pusher", head_down) else senses[::-1]
        try:
            while (rate := search.next_rate()) is not None:
                velocities = []
                for direction in rising_first:
                    changes = {"field_mt": field_mt, "f_hover_hz": rate, "direction": direction}
                    outcome, velocity = self._velocity(step, drive, changes, snapshots)
                    if outcome != "done":
                        return outcome
                    velocities.append(velocity)
                rose, sank = velocities
                if rose is None or sank is None:
                    detail["reason"] = f"the swimmer was not seen at {rate:g} Hz"
                    return "failed"
                search.record(rate, 0.5 * (rose - sank))
                here = self._position_mm()
                if (
                    home is not None
                    and here is not None
                    and abs(here[0] - home[0]) > step.recentre_mm
                ):
                    outcome = self._recentre(drive, home, snapshots)
                    if outcome != "reached":
                        return outcome
            detail["check"] = coil_check(search.step_out_hz(), mobility, moment, field_mt * MT)
        except ValueError as error:
            detail["reason"] = str(error)
            return "failed"
        finally:
            self._restore(drive, detail)
        return "done"

    def _scan_acoustic(
        self, step: ScanAcousticStep, snapshots: list[Snapshot], detail: dict[str, Any]
    ) -> str:
        config = self.engine.config
        original = config.acoustic
        frequencies = step.frequencies_hz or default_frequencies_hz(config.transducer.spec.band_hz)
        amplitude_vpp = step.amplitude_vpp or original.amplitude_vpp
        trials = []
        for frequency_hz in frequencies:  # every one checked before anything moves
            try:
                trial = AcousticConfig.model_validate(
                    original.model_dump() | {"frequency_hz": frequency_hz,
                                             "amplitude_vpp": amplitude_vpp}
                )  # fmt: skip
                self.engine.rig.generator.limits.check(generator_settings(trial))
            except ValueError as error:  # a ValidationError too
                raise _RefusedError(f"scan_acoustic at {frequency_hz:g} Hz: {error}") from error
            trials.append(trial)
        self._hovering()
        home = self._position_mm()
        points: list[dict[str, Any]] = []
        detail.update(amplitude_vpp=amplitude_vpp, points=points)
        try:
            for trial in trials:
                self._command(Configure(acoustic=trial))
                outcome, before = self._window(step, snapshots)
                if outcome == "done":
                    self._command(AcousticOn())
                    outcome, during = self._window(step, snapshots)
                if outcome != "done":
                    return outcome  # a fault (outputs off already) or an abort
                self._command(AcousticOff())
                points.append(_scan_point(trial.frequency_hz, before, during))
                here = self._position_mm()
                if (
                    home is not None
                    and here is not None
                    and abs(here[0] - home[0]) > step.recentre_mm
                ):
                    outcome = self._recentre(config.drive, home, snapshots)
                    if outcome != "reached":
                        return outcome
        finally:
            if self.engine.mode == Mode.ACOUSTIC:
                self._command(AcousticOff())
            try:
                self._command(Configure(acoustic=original))
            except _RefusedError as error:
                detail["settings_not_restored"] = str(error)
        try:
            detail["proposal"] = best_frequency(points)
        except ValueError as error:
            detail["reason"] = str(error)
            return "failed"
        return "done"

    def _window(
        self, step: ScanAcousticStep, snapshots: list[Snapshot]
    ) -> tuple[str, Velocity | str]:
        """The mode in force for `settle_s`, then the axial velocity over `measure_s` with the
        report's estimator (a reason instead where it cannot say)."""
        measured: list[Snapshot] = []
        for duration_s, kept in ((step.settle_s, []), (step.measure_s, measured)):
            outcome = self._for(duration_s, kept)
            snapshots += kept
            if outcome != "done":
                return outcome, "not measured"
        return "done", _window_velocity(measured)

    def _velocity(
        self,
        step: CalibrateHoverStep | CheckCoilsStep,
        drive: DriveConfig,
        changes: dict[str, Any],
        snapshots: list[Snapshot],
    ) -> tuple[str, float | None]:
        """The presets with `changes` for the step's settle_s, then the axial velocity over its
        measure_s (None when unseen); and how the frames went ("done", or what ended them)."""
        try:  # validated: a default rate (a preset + 20 %, say) may be beyond the range
            trial = DriveConfig.model_validate(drive.model_dump() | changes)
        except ValidationError as error:
            rate = changes["f_hover_hz"]
            raise _RefusedError(f"{step.action} at {rate:g} Hz: {error}") from error
        self._command(Configure(drive=trial))
        measured: list[Snapshot] = []
        for duration_s, kept in ((step.settle_s, []), (step.measure_s, measured)):
            outcome = self._for(duration_s, kept)
            snapshots += kept
            if outcome != "done":
                return outcome, None
        return "done", _axial_velocity_mm_s(measured)

    def _position_mm(self) -> tuple[float, float, float] | None:
        last = self.engine.last
        return None if last is None or last.estimate is None else last.estimate.position_mm

    def _recentre(
        self, drive: DriveConfig, home: tuple[float, float, float], snapshots: list[Snapshot]
    ) -> str:
        """Back to `home` with the presets' drive, by the closed loop; then hovering again."""
        self._command(Configure(drive=drive))
        return self._execute(InitializeStep(action="initialize", target_mm=home), snapshots, {})

    def _restore(self, drive: DriveConfig, detail: dict[str, Any]) -> None:
        """The presets as they were, in any mode (FAULT included: a reset must find them)."""
        try:
            self._command(Configure(drive=drive))
        except _RefusedError as error:
            detail["presets_not_restored"] = str(error)

    def _frame(self) -> Snapshot:
        if self.control.aborted.is_set():
            raise _AbortedError
        return self.link.frame()

    def _hovering(self) -> None:
        if self.engine.mode == Mode.ACOUSTIC:
            self._command(AcousticOff())
        elif self.engine.mode != Mode.START:
            self._command(Start())

    def _for(self, duration_s: float, snapshots: list[Snapshot]) -> str:
        frames = round(duration_s * self.engine.config.camera.fps)
        for _ in range(frames):
            snapshots.append(self._frame())
            if snapshots[-1].mode == Mode.FAULT:
                return "fault"
        return "done"

    def _command(self, command: Command) -> Mode:
        """Submit and wait for the frame it applies at; a refusal becomes `_RefusedError`."""
        try:
            return self.link.command(command)
        except (TransitionRefusedError, ValueError, InstrumentError) as error:
            raise _RefusedError(f"{type(command).__name__.lower()}: {error}") from error

    def _judge(
        self, index: int, action: str, outcome: str, snapshots: list[Snapshot]
    ) -> StepResult:
        result = StepResult(index, action, outcome, frames=len(snapshots))
        if snapshots:
            period_s = 1.0 / self.engine.config.camera.fps
            result.duration_s = round(snapshots[-1].time_s - snapshots[0].time_s + period_s, 9)
            errors = [s.error_mm for s in snapshots if s.error_mm is not None]
            if errors:
                result.final_error_mm = float(np.linalg.norm(errors[-1]))
                result.mean_lateral_error_mm = float(np.mean([math.hypot(*e[1:]) for e in errors]))
            result.mean_axial_velocity_mm_s = _axial_velocity_mm_s(snapshots)
        if outcome == "fault":
            result.detail["fault"] = self.engine.fault
        return result


def campaign_status(results: list[StepResult], aborted: bool = False) -> str:
    """A campaign's ending in the catalog's words: aborted, completed (every step reached or
    done), or failed."""
    if aborted:
        return "aborted"
    return "completed" if all(r.outcome in ("reached", "done") for r in results) else "failed"


def _window_velocity(snapshots: list[Snapshot]) -> Velocity | str:
    time_s = np.array([s.time_s for s in snapshots])
    x_mm = np.array(
        [np.nan if s.estimate is None or s.estimate.x_mm is None else s.estimate.x_mm
         for s in snapshots]
    )  # fmt: skip
    rates = [abs(s.field_command.frequency_hz) for s in snapshots]
    return window_velocity(time_s, x_mm, float(np.median(rates)) if rates else 0.0)


def _scan_point(
    frequency_hz: float, before: Velocity | str, during: Velocity | str
) -> dict[str, Any]:
    point: dict[str, Any] = {"frequency_hz": frequency_hz, "delta_v_mm_s": None,
                             "delta_v_ci95_mm_s": None}  # fmt: skip
    for name, value in (("before", before), ("during", during)):
        point[f"{name}_mm_s"] = value.mean_mm_s if isinstance(value, Velocity) else None
        if not isinstance(value, Velocity):
            point["why_not"] = f"velocity {name}: {value}"
    if isinstance(before, Velocity) and isinstance(during, Velocity):
        point["delta_v_mm_s"] = during.mean_mm_s - before.mean_mm_s
        point["delta_v_ci95_mm_s"] = math.hypot(during.ci95_mm_s, before.ci95_mm_s)
    return point


def _axial_velocity_mm_s(snapshots: list[Snapshot]) -> float | None:
    """Least-squares slope of the estimated x against time; None with fewer than 2 estimates."""
    points = [
        (s.time_s, s.estimate.x_mm)
        for s in snapshots
        if s.estimate is not None and s.estimate.x_mm is not None
    ]
    if len(points) < 2:
        return None
    t, x = np.array(points).T
    slope = float(np.polyfit(t, x, 1)[0])
    return slope if math.isfinite(slope) else None
