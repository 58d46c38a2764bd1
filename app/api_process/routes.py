"""REST under /api/v1: state, settings, transitions, the lock, runs, campaigns, calibrations."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Depends, HTTPException, Request, Response, status
from fastapi.responses import FileResponse
from pydantic import BaseModel

from app.api_process.access import LOCK_COOKIE, Caller, lock_key, role, service_of
from app.api_process.schemas import (
    AcousticPreview,
    CalibrateHoverRequest,
    CallerReply,
    CampaignReply,
    CampaignSubmitted,
    CampaignText,
    InitializeRequest,
    LimitRefusal,
    LockReply,
    LockRequest,
    LockState,
    ModeReply,
    RegionReply,
    RunReply,
    StateReply,
    StatusReply,
    ViewReply,
    estimate_json,
)
from app.campaigns.spec import CalibrateHoverStep, Campaign, InitializeStep, parse_campaign
from app.config import AcousticConfig, ControlConfig, DriveConfig, VisionConfig
from app.limits import LimitViolationError
from app.loop.commands import (
    AcousticOff,
    AcousticOn,
    Command,
    Configure,
    Initialize,
    Reset,
    Start,
    Stop,
    generator_settings,
)
from app.loop.control import FixedTarget
from app.loop.modes import TransitionRefusedError, allowed
from app.report.run_report import write_run_report
from app.rig_process.service import Service
from drivers.base import InstrumentError

COMMAND_TIMEOUT_S = 10.0
Observer = Annotated[Caller, Depends(role("observer"))]
Operator = Annotated[Caller, Depends(role("operator"))]
router = APIRouter(prefix="/api/v1")


def _service(request: Request) -> Service:
    return service_of(request)


ServiceDep = Annotated[Service, Depends(_service)]


async def controlling(request: Request, caller: Operator) -> Caller:
    """An operator holding the lock (423 without it)."""
    if not service_of(request).lock.holds(lock_key(request)):
        raise HTTPException(status.HTTP_423_LOCKED, "take the operator lock first (POST /lock)")
    return caller


Controller = Annotated[Caller, Depends(controlling)]


def _no_campaign(service: Service) -> None:
    if service.campaigns.active_id is not None:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"campaign {service.campaigns.active_id} is running; pause or abort it first",
        )


async def _apply(service: Service, command: Command) -> Any:
    """Send a command to the engine and wait for the frame it applies at."""
    future = service.command(command)
    try:
        return await asyncio.wait_for(asyncio.wrap_future(future), COMMAND_TIMEOUT_S)
    except TransitionRefusedError as error:
        raise HTTPException(
            status.HTTP_409_CONFLICT, {"message": str(error), "mode": error.mode.value}
        ) from None
    except LimitViolationError as error:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, LimitRefusal.of(error).model_dump()
        ) from None
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from None
    except InstrumentError as error:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, str(error)) from None
    except TimeoutError:
        raise HTTPException(status.HTTP_504_GATEWAY_TIMEOUT, "the engine did not answer") from None


async def _transition(service: Service, command: Command) -> ModeReply:
    _no_campaign(service)
    return ModeReply(mode=str(await _apply(service, command)))


# --- state -----------------------------------------------------------------------------------


def _view(service: Service) -> ViewReply:
    vision = service.engine.vision
    return ViewReply(
        xy=RegionReply(**asdict(vision.xy)),
        xz=RegionReply(**asdict(vision.xz)),
        mm_per_px=vision.mm_per_px,
        x_origin_mm=vision.x_origin_mm,
        y_sign=vision.y_sign,
        z_sign=vision.z_sign,
    )


def _lock(service: Service, request: Request) -> LockState | None:
    held = service.lock.held
    if held is None:
        return None
    yours = service.lock.holds(lock_key(request))
    return LockState(holder=held.holder, since_s=held.since_s, by=held.by, yours=yours)


@router.get("/state")
async def state(request: Request, service: ServiceDep, caller: Observer) -> StateReply:
    engine, rig, config = service.engine, service.rig, service.engine.config
    last = engine.last
    coils, generator = rig.coils.limits, rig.generator.limits
    recorder = service.recorder
    mode = engine.mode
    return StateReply(
        mode=mode.value,
        allowed=[t.value for t in allowed(mode)],
        frame=engine.frame,
        time_s=engine.time_s,
        fault=engine.fault,
        target_mm=None if last is None else last.target_mm,
        estimate=None if last is None else estimate_json(last),
        instruments={
            "coils": {
                "simulated": config.coils.simulated,
                "update_latency_s": rig.coils.update_latency_s,
            },
            "generator": {
                "simulated": config.generator.simulated,
                "transducer": config.transducer.profile,
            },
            "camera": {"backend": config.camera.backend, "fps": config.camera.fps},
        },
        limits={
            "field_max_mt": coils.field_max_t * 1e3,
            "coil_current_limit_a": coils.current_limit_a,
            "daq_range_v": coils.daq_range_v,
            "rf_max_input_vpp": generator.rf_max_input_vpp,
            "transducer_max_vpp": generator.transducer_max_vpp,
            "transducer_power_max_mw": generator.power_max_w * 1e3,
            "transducer_band_hz": generator.transducer_band_hz,
        },
        view=_view(service),
        lock=_lock(service, request),
        caller=CallerReply(role=caller.role, name=caller.name),
        read_only=service.read_only,
        active_run=None if recorder.active is None else recorder.active.id,
        active_campaign=service.campaigns.active_id,
    )


# --- settings --------------------------------------------------------------------------------

SECTIONS: dict[str, tuple[str, type[BaseModel]]] = {
    "coils": ("drive", DriveConfig),
    "control": ("control", ControlConfig),
    "vision": ("vision", VisionConfig),
    "acoustic": ("acoustic", AcousticConfig),
}


def _settings_routes(name: str, section: str, model: type[BaseModel]) -> None:
    async def read(service: ServiceDep, _: Observer) -> Any:
        return getattr(service.engine.config, section)

    async def write(settings: Any, service: ServiceDep, _: Controller) -> Any:
        _no_campaign(service)
        await _apply(service, Configure(**{section: settings}))
        return getattr(service.engine.config, section)

    write.__annotations__["settings"] = model  # the body's model, for validation and the docs

    router.add_api_route(
        f"/settings/{name}",
        read,
        methods=["GET"],
        response_model=model,
        summary=f"The {name} settings",
    )
    router.add_api_route(
        f"/settings/{name}",
        write,
        methods=["PUT"],
        response_model=model,
        summary=f"Replace the {name} settings (checked against the limits)",
        responses={422: {"model": LimitRefusal}},
    )


for _name, (_section, _model) in SECTIONS.items():
    _settings_routes(_name, _section, _model)


@router.post("/settings/acoustic/preview")
async def acoustic_preview(
    settings: AcousticConfig, service: ServiceDep, _: Observer
) -> AcousticPreview:
    """What a waveform would do to the transducer, against the limits; nothing is applied."""
    limits = service.rig.generator.limits
    candidate = generator_settings(settings)
    drive = limits.drive(candidate)
    refusal = None
    try:
        limits.check(candidate)
    except ValueError as error:
        refusal = str(error)
    return AcousticPreview(
        generator_vpp=drive.generator_vpp,
        transducer_vpp=drive.transducer_vpp,
        duty=drive.duty,
        mean_power_mw=drive.mean_power_w * 1e3,
        transducer_max_vpp=limits.transducer_max_vpp,
        mean_power_max_mw=limits.power_max_w * 1e3,
        rf_max_input_vpp=limits.rf_max_input_vpp,
        allowed=refusal is None,
        refusal=refusal,
    )


# --- transitions -----------------------------------------------------------------------------


@router.post("/initialize", responses={409: {}, 422: {}})
async def initialize(body: InitializeRequest, service: ServiceDep, _: Controller) -> ModeReply:
    command = Initialize(FixedTarget(body.target_mm), body.threshold_mm, body.timeout_s)
    return await _transition(service, command)


@router.post("/start")
async def start(service: ServiceDep, _: Controller) -> ModeReply:
    return await _transition(service, Start())


@router.post("/acoustic/on")
async def acoustic_on(service: ServiceDep, _: Controller) -> ModeReply:
    return await _transition(service, AcousticOn())


@router.post("/acoustic/off")
async def acoustic_off(service: ServiceDep, _: Controller) -> ModeReply:
    return await _transition(service, AcousticOff())


@router.post("/reset")
async def reset(service: ServiceDep, _: Controller) -> ModeReply:
    return await _transition(service, Reset())


@router.post("/stop")
async def stop(service: ServiceDep, _: Controller) -> ModeReply:
    """Back to IDLE from anywhere; a running campaign is aborted."""
    service.campaigns.abort_active()
    return ModeReply(mode=str(await _apply(service, Stop())))


@router.post("/estop")
async def estop(service: ServiceDep, caller: Operator) -> ModeReply:
    """Emergency stop: any operator, lock or not; aborts the campaign, outputs off, and latches
    FAULT (its cause names the caller) until a reset."""
    future = service.emergency_stop(caller.name)
    return ModeReply(mode=str(await asyncio.wait_for(asyncio.wrap_future(future), 10.0)))


@router.post("/record", responses={507: {}})
async def record(service: ServiceDep, _: Controller) -> StatusReply:
    """Start recording now (otherwise a run starts when INITIALIZE reaches its target)."""
    _writable(service)
    service.recorder.request_start()
    return StatusReply(status="recording requested")


# --- the lock --------------------------------------------------------------------------------


@router.post("/lock", responses={409: {}})
async def take_lock(
    response: Response,
    service: ServiceDep,
    caller: Operator,
    body: Annotated[LockRequest | None, Body()] = None,
) -> LockReply:
    body = body or LockRequest()
    try:
        lock, displaced = service.lock.take(body.holder or caller.name, caller.name, body.force)
    except PermissionError as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None
    if displaced is not None:
        service.note("lock_forced", holder=lock.holder, by=lock.by, displaced=displaced.holder)
    response.set_cookie(LOCK_COOKIE, lock.key, httponly=True, samesite="strict")
    return LockReply(key=lock.key, holder=lock.holder, since_s=lock.since_s)


@router.delete("/lock")
async def release_lock(
    request: Request, response: Response, service: ServiceDep, _: Operator
) -> StatusReply:
    try:
        service.lock.release(lock_key(request))
    except PermissionError as error:
        raise HTTPException(status.HTTP_423_LOCKED, str(error)) from None
    response.delete_cookie(LOCK_COOKIE)
    return StatusReply(status="released")


# --- runs ------------------------------------------------------------------------------------


def _run_directory(service: Service, run_id: str) -> tuple[dict[str, Any], Path]:
    run = service.catalog.run(run_id)
    if run is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no run {run_id}")
    return run, Path(run["directory"])


@router.get("/runs")
async def runs(service: ServiceDep, _: Observer) -> list[RunReply]:
    return [
        RunReply(**{k: v for k, v in r.items() if k != "directory"}) for r in service.catalog.runs()
    ]


@router.get("/runs/{run_id}")
async def run(run_id: str, service: ServiceDep, _: Observer) -> RunReply:
    record, directory = _run_directory(service, run_id)
    files = sorted(str(p.relative_to(directory)) for p in directory.rglob("*") if p.is_file())
    try:
        header = json.loads((directory / "run.json").read_text())
    except (OSError, json.JSONDecodeError):
        header = None
    fields = {k: v for k, v in record.items() if k != "directory"}
    return RunReply(**fields, files=files, header=header)


@router.get("/runs/{run_id}/report", responses={404: {}, 409: {}, 507: {}})
async def run_report(run_id: str, service: ServiceDep, _: Observer) -> dict[str, Any]:
    """The run's report (report.json's numbers, `app.report`), made once the run has ended and
    kept in its directory as `report/` (report.html, the PNGs: under `files/report/`); made
    again when the run's table is newer. 409 while the run is being recorded."""
    record, directory = _run_directory(service, run_id)
    if record["status"] == "running":
        raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id} is still being recorded")
    made = directory / "report" / "report.json"
    table = directory / "telemetry.csv"
    if made.is_file() and (not table.exists() or made.stat().st_mtime >= table.stat().st_mtime):
        report: dict[str, Any] = json.loads(made.read_text())
    else:
        _writable(service)
        try:
            report = await asyncio.to_thread(_make_report, directory)
        except ValueError as error:
            raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None
    return report | {"html": f"{router.prefix}/runs/{run_id}/files/report/report.html"}


_reporting = threading.Lock()  # one report at a time: each takes a core for a second or so


def _make_report(directory: Path) -> dict[str, Any]:
    with _reporting:
        return write_run_report(directory)


@router.get("/runs/{run_id}/files/{name:path}")
async def run_file(run_id: str, name: str, service: ServiceDep, _: Observer) -> FileResponse:
    root = _run_directory(service, run_id)[1].resolve()
    try:
        path = (root / name).resolve()
    except (ValueError, OSError):  # a NUL in the name, a name too long
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"run {run_id} has no such file") from None
    if not path.is_relative_to(root) or not path.is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"run {run_id} has no file {name!r}")
    return FileResponse(path)


# --- campaigns -------------------------------------------------------------------------------


def _campaign_reply(service: Service, record: dict[str, Any]) -> CampaignReply:
    queue = service.campaigns
    active = record["id"] == queue.active_id
    since_s = queue.active_since_s
    return CampaignReply(
        action=queue.active_action if active else None,
        elapsed_s=time.time() - since_s if active and since_s is not None else None,
        id=record["id"],
        name=record["name"],
        status=record["status"],
        submitted_at=record["submitted_at"],
        step=record["step"],
        steps=record["steps"],
        runs=service.catalog.campaign_runs(record["id"]),
        results=record["results"],
    )


def _writable(service: Service) -> None:
    """507 while the data disk is full: nothing new can be recorded or queued."""
    if service.read_only is not None:
        raise HTTPException(
            status.HTTP_507_INSUFFICIENT_STORAGE,
            f"read-only: {service.read_only}; make room and restart helixlab",
        )


def _queue(service: Service, campaign: Campaign) -> CampaignSubmitted:
    _writable(service)
    try:
        return CampaignSubmitted(id=service.campaigns.submit(campaign), status="queued")
    except OverflowError as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None


@router.post("/campaigns", status_code=status.HTTP_201_CREATED, responses={409: {}, 507: {}})
async def submit_campaign(
    campaign: Campaign, service: ServiceDep, _: Controller
) -> CampaignSubmitted:
    """Queue a campaign (the campaign file's format); it runs when those before it are done."""
    return _queue(service, campaign)


@router.delete("/campaigns")
async def clear_campaigns(service: ServiceDep, _: Controller) -> StatusReply:
    """Abort every campaign still waiting (queued or paused); the running one goes on."""
    cleared = service.campaigns.clear()
    return StatusReply(status=f"cleared {cleared}")


@router.post(
    "/campaigns/text", status_code=status.HTTP_201_CREATED, responses={409: {}, 422: {}, 507: {}}
)
async def submit_campaign_text(
    body: CampaignText, service: ServiceDep, _: Controller
) -> CampaignSubmitted:
    """Queue a campaign from a file's text (TOML or JSON), as the panel uploads it."""
    try:
        campaign = parse_campaign(body.text, body.format)
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from None
    return _queue(service, campaign)


@router.get("/campaigns")
async def campaigns(service: ServiceDep, _: Observer) -> list[CampaignReply]:
    return [_campaign_reply(service, r) for r in service.catalog.campaigns()]


@router.get("/campaigns/{campaign_id}")
async def campaign(campaign_id: str, service: ServiceDep, _: Observer) -> CampaignReply:
    record = service.catalog.campaign(campaign_id)
    if record is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no campaign {campaign_id}")
    return _campaign_reply(service, record)


@router.post("/campaigns/{campaign_id}/{action}")
async def campaign_action(
    campaign_id: str,
    action: Literal["pause", "resume", "abort"],
    service: ServiceDep,
    _: Controller,
) -> CampaignSubmitted:
    act = {
        "pause": service.campaigns.pause,
        "resume": service.campaigns.resume,
        "abort": service.campaigns.abort,
    }[action]
    try:
        act(campaign_id)
    except KeyError:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no campaign {campaign_id}") from None
    record = service.catalog.campaign(campaign_id) or {}
    return CampaignSubmitted(id=campaign_id, status=str(record.get("status")))


# --- calibrations ----------------------------------------------------------------------------


@router.post("/calibrate/hover", status_code=status.HTTP_201_CREATED, responses={409: {}, 507: {}})
async def calibrate_hover(
    body: CalibrateHoverRequest, service: ServiceDep, _: Controller
) -> CampaignSubmitted:
    """Queue the hover calibration: a campaign that brings the swimmer to `target_mm` (default:
    where it is seen now), which opens a recorded run, then measures its axial velocity at
    several rates and fits v(f). Its result (`GET /campaigns/{id}`) proposes f_hover_hz,
    f_down_hz and f_up_hz; the presets stay as they are until `PUT /settings/coils` accepts
    them. The rig is stopped at the end, as after any campaign."""
    target = body.target_mm
    if target is None:
        last = service.engine.last
        target = None if last is None or last.estimate is None else last.estimate.position_mm
    if target is None:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            "the swimmer is not in view: bring it into view or give target_mm",
        )
    hold = InitializeStep(action="initialize", target_mm=target)
    measure = CalibrateHoverStep.model_validate(body.model_dump(exclude={"target_mm"}))
    return _queue(service, Campaign(name="calibrate hover", steps=[hold, measure]))
