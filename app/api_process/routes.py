"""REST under /api/v1: state, settings, transitions, the lock, runs, campaigns, calibrations.

What the rig last said (`RigLink`) answers every read; control goes to the rig's process as one
request each, carrying the caller's lock key, and the rig's refusal becomes the HTTP status
that says it (`STATUS_OF`).
"""

from __future__ import annotations

import asyncio
import copy
import os
import time
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Depends, HTTPException, Query, Request, Response, status
from fastapi.responses import FileResponse, JSONResponse
from pydantic import BaseModel, create_model
from pydantic_core import PydanticUndefined

from app.api_process.access import (
    LOCK_COOKIE,
    TOKEN_COOKIE,
    Caller,
    api_of,
    holds_lock,
    lock_key,
    presented_token,
    role,
)
from app.api_process.context import Api
from app.api_process.intake import queued
from app.api_process.schemas import (
    AcousticPreview,
    CalibrateAcousticRequest,
    CalibrateHoverRequest,
    CallerReply,
    CampaignListed,
    CampaignPage,
    CampaignReply,
    CampaignSubmitted,
    CampaignText,
    EstopReply,
    FollowRequest,
    InitializeRequest,
    JogRequest,
    LearnedSwimmerReply,
    LearnSwimmerRequest,
    LimitRefusal,
    LockReply,
    LockRequest,
    LockState,
    ModeReply,
    ProcessesReply,
    ProcessReply,
    RunReply,
    SafetyReply,
    StateReply,
    StatusReply,
    SupervisionReply,
    VideoReply,
    ViewReply,
)
from app.calibration.acoustic_scan import default_frequencies_hz
from app.campaigns.spec import CalibrateHoverStep, Campaign, InitializeStep, ScanAcousticStep
from app.config import AcousticConfig, ControlConfig, DriveConfig, RigConfig, VisionConfig
from app.hardware_chain import hardware_chain
from app.limits import GeneratorLimits, LimitViolationError, generator_settings
from app.loop.modes import Mode, allowed
from app.protocol import ErrorKind, Op, RigError
from app.records.catalog import Catalog
from app.records.secrets_redacted import redacted_header
from app.records.strict_json import load_object

COMMAND_TIMEOUT_S = 10.0
ESTOP_TIMEOUT_S = 3.0  # the rig answers within 1 s, acknowledged by the engine or not
Observer = Annotated[Caller, Depends(role("observer"))]
Operator = Annotated[Caller, Depends(role("operator"))]
router = APIRouter(prefix="/api/v1")
STATUS_OF: dict[ErrorKind, int] = {
    ErrorKind.REFUSED: status.HTTP_409_CONFLICT,
    ErrorKind.LIMIT: status.HTTP_422_UNPROCESSABLE_CONTENT,
    ErrorKind.INVALID: status.HTTP_422_UNPROCESSABLE_CONTENT,
    ErrorKind.INSTRUMENT: status.HTTP_503_SERVICE_UNAVAILABLE,
    ErrorKind.TIMEOUT: status.HTTP_504_GATEWAY_TIMEOUT,
    ErrorKind.LOCKED: status.HTTP_423_LOCKED,
    ErrorKind.BUSY: status.HTTP_409_CONFLICT,
    ErrorKind.NOT_FOUND: status.HTTP_404_NOT_FOUND,
    ErrorKind.READ_ONLY: status.HTTP_507_INSUFFICIENT_STORAGE,
    ErrorKind.DISCONNECTED: status.HTTP_503_SERVICE_UNAVAILABLE,
    ErrorKind.PROTOCOL: status.HTTP_500_INTERNAL_SERVER_ERROR,
    ErrorKind.FAILED: status.HTTP_500_INTERNAL_SERVER_ERROR,
}


def _api(request: Request) -> Api:
    return api_of(request)


ApiDep = Annotated[Api, Depends(_api)]


async def controlling(request: Request, caller: Operator) -> Caller:
    """An operator holding the lock (423 without it; the rig checks the key again)."""
    if not holds_lock(api_of(request).link.status.get("lock"), lock_key(request)):
        raise HTTPException(status.HTTP_423_LOCKED, "take the operator lock first (POST /lock)")
    return caller


Controller = Annotated[Caller, Depends(controlling)]


def refusal(error: RigError) -> HTTPException:
    """The rig's refusal as the HTTP status that says it, its detail as the API always gave it."""
    if error.kind == ErrorKind.LIMIT:
        detail: Any = LimitRefusal.of(error.detail, error.message).model_dump()
    elif error.kind == ErrorKind.REFUSED:
        detail = {"message": error.message, "mode": error.detail.get("mode")}
    else:
        detail = error.message
    return HTTPException(STATUS_OF[error.kind], detail)


async def ask(
    api: Api,
    op: Op,
    args: dict[str, Any] | None = None,
    request: Request | None = None,
    timeout_s: float = COMMAND_TIMEOUT_S,
) -> dict[str, Any]:
    """One request to the rig (with the caller's lock key if `request` is given); a refusal
    raised as its HTTP status. At most a few wait for the engine at once."""
    key = None if request is None else lock_key(request)
    async with api.commands:
        try:
            return await api.link.request(op, args, lock=key, timeout_s=timeout_s)
        except RigError as error:
            raise refusal(error) from None


# --- state -----------------------------------------------------------------------------------


def safety_reply(config: RigConfig) -> SafetyReply:
    chain = hardware_chain(config)
    return SafetyReply(
        held_lines=list(chain.held_lines), watchdog_ms=chain.watchdog_ms,
        coils_bound_ms=chain.coils_bound_ms, transducer_bound_ms=chain.transducer_bound_ms,
        waivers=list(chain.waivers),
    )  # fmt: skip


@router.get("/state")
async def state(request: Request, api: ApiDep, caller: Observer) -> StateReply:
    link = api.link
    rig, status_, engine = link.rig, link.status, link.engine
    telemetry = engine.telemetry or {}
    held = status_.get("lock")
    lock = None
    if held is not None:
        yours = holds_lock(held, lock_key(request))
        lock = LockState(holder=held["holder"], since_s=held["since_s"], by=held["by"], yours=yours)
    campaign = status_.get("campaign")
    video = api.video
    return StateReply(
        mode=engine.mode,
        allowed=[t.value for t in allowed(Mode(engine.mode))],
        frame=engine.frame,
        time_s=engine.time_s,
        fault=engine.fault,
        target_mm=telemetry.get("target_mm"),
        estimate=telemetry.get("estimate"),
        instruments=rig["instruments"],
        limits=rig["limits"],
        view=ViewReply.model_validate(rig["view"]),
        lock=lock,
        caller=CallerReply(role=caller.role, name=caller.name),
        read_only=status_.get("read_only"),
        path=status_.get("path"),
        active_run=status_.get("active_run"),
        active_campaign=None if campaign is None else campaign["id"],
        rig_connected=link.connected.is_set(),
        supervision=SupervisionReply.model_validate(rig["supervision"]),
        safety=safety_reply(api.config),
        processes=ProcessesReply(
            rig=ProcessReply.model_validate(rig["process"]),
            api=ProcessReply(pid=os.getpid(), priority=api.priority),
        ),
        video=VideoReply(
            display_fps=api.config.server.display_fps,
            clients=0 if video is None else video.clients,
            frames_shown=0 if video is None else video.frames_shown,
            jpegs_encoded=0 if video is None else video.jpegs_encoded,
        ),
    )


# --- settings --------------------------------------------------------------------------------

SECTIONS: dict[str, tuple[str, type[BaseModel]]] = {
    "coils": ("drive", DriveConfig),
    "control": ("control", ControlConfig),
    "vision": ("vision", VisionConfig),
    "acoustic": ("acoustic", AcousticConfig),
}


def every_field_required(model: type[BaseModel]) -> type[BaseModel]:
    """`model` with no field defaulted: a replacement names every field (422 naming those
    missing), so a partial body cannot reset the rest to the code's defaults."""
    fields: dict[str, Any] = {}
    for field_name, info in model.model_fields.items():
        required = copy.copy(info)
        required.default, required.default_factory = PydanticUndefined, None
        fields[field_name] = (info.annotation, required)
    return create_model(model.__name__ + "Replacement", __base__=model, **fields)


def _settings_routes(name: str, section: str, model: type[BaseModel]) -> None:
    async def read(api: ApiDep, _: Observer) -> Any:
        return api.link.status["settings"][section]

    async def write(settings: Any, request: Request, api: ApiDep, _: Controller) -> Any:
        args = {"section": section, "settings": settings.model_dump(mode="json")}
        return (await ask(api, Op.CONFIGURE, args, request))["settings"]

    # the body's model, for validation and the docs: every field required
    write.__annotations__["settings"] = every_field_required(model)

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
        description=(
            f"Every field is required (422 naming those missing): GET /settings/{name}, change "
            "what you mean to, PUT it back. Nothing is reset to a default behind your back."
        ),
        responses={422: {"model": LimitRefusal}},
    )


for _name, (_section, _model) in SECTIONS.items():
    _settings_routes(_name, _section, _model)


@router.post("/settings/acoustic/preview")
async def acoustic_preview(settings: AcousticConfig, api: ApiDep, _: Observer) -> AcousticPreview:
    """What a waveform would do to the transducer, against the limits; nothing is applied."""
    limits = GeneratorLimits(**api.link.rig["generator_limits"])
    candidate = generator_settings(settings)
    drive = limits.drive(candidate)
    refused = None
    try:
        limits.check(candidate)
    except ValueError as error:
        refused = str(error)
    return AcousticPreview(
        generator_vpp=drive.generator_vpp,
        transducer_vpp=drive.transducer_vpp,
        duty=drive.duty,
        mean_power_mw=drive.mean_power_w * 1e3,
        transducer_max_vpp=limits.transducer_max_vpp,
        mean_power_max_mw=limits.power_max_w * 1e3,
        rf_max_input_vpp=limits.rf_max_input_vpp,
        allowed=refused is None,
        refusal=refused,
    )


# --- transitions -----------------------------------------------------------------------------


async def _mode(
    api: Api, op: Op, request: Request, args: dict[str, Any] | None = None
) -> ModeReply:
    return ModeReply(mode=(await ask(api, op, args, request))["mode"])


@router.post("/initialize", responses={409: {}, 422: {}})
async def initialize(
    body: InitializeRequest, request: Request, api: ApiDep, _: Controller
) -> ModeReply:
    return await _mode(api, Op.INITIALIZE, request, body.model_dump())


@router.post("/follow", responses={409: {}, 422: {}})
async def follow(body: FollowRequest, request: Request, api: ApiDep, _: Controller) -> ModeReply:
    """FOLLOW: steer along the path with INITIALIZE's control law and limits; START at its
    end (hovering at the last waypoint), IDLE after `timeout_s`. A path with a waypoint outside
    the channel or the view is refused whole (422) before anything moves: both are convex, so
    its straight segments are inside too. A path opens a recorded run when none is open."""
    return await _mode(api, Op.FOLLOW, request, body.model_dump())


@router.post("/jog", responses={409: {}, 422: {}})
async def jog(body: JogRequest, request: Request, api: ApiDep, _: Controller) -> ModeReply:
    """JOG: the field at `rate_hz` about an axis leaning `tilt_y_deg` toward +y and
    `tilt_z_deg` toward +z, open loop, for the lock holder only. A dead-man: without another
    jog within 250 ms the rig returns to START, hovering where the swimmer is. Refused (422)
    beyond the control's maximum tilt or outside f_down–f_up; the field goes through the
    coils' limits as every other. `POST /start` releases it at once."""
    return await _mode(api, Op.JOG, request, body.model_dump())


@router.post("/start")
async def start(request: Request, api: ApiDep, _: Controller) -> ModeReply:
    return await _mode(api, Op.START, request)


@router.post("/acoustic/on")
async def acoustic_on(request: Request, api: ApiDep, _: Controller) -> ModeReply:
    return await _mode(api, Op.ACOUSTIC_ON, request)


@router.post("/acoustic/off")
async def acoustic_off(request: Request, api: ApiDep, _: Controller) -> ModeReply:
    return await _mode(api, Op.ACOUSTIC_OFF, request)


@router.post("/reset")
async def reset(request: Request, api: ApiDep, _: Controller) -> ModeReply:
    return await _mode(api, Op.RESET, request)


@router.post("/stop")
async def stop(request: Request, api: ApiDep, _: Controller) -> ModeReply:
    """Back to IDLE from anywhere; a running campaign is aborted."""
    return await _mode(api, Op.STOP, request)


@router.post("/estop")
async def estop(api: ApiDep, caller: Operator) -> EstopReply:
    """Emergency stop: any operator, lock or not, in one message to the rig; aborts the
    campaign, outputs off, and latches FAULT (its cause names the caller) until a reset. If
    the engine has not acknowledged within two frames, the rig switches the outputs off past
    it (`outputs_off_from_outside`). It never waits behind other requests."""
    try:
        reply = await api.link.request(Op.ESTOP, {"by": caller.name}, timeout_s=ESTOP_TIMEOUT_S)
    except RigError as error:
        raise refusal(error) from None
    return EstopReply.model_validate(reply)


@router.post("/record", responses={507: {}})
async def record(request: Request, api: ApiDep, _: Controller) -> StatusReply:
    """Start recording now (otherwise a run starts when INITIALIZE reaches its target)."""
    return StatusReply(status=(await ask(api, Op.RECORD, None, request))["status"])


# --- the lock --------------------------------------------------------------------------------


def _set_cookie(request: Request, response: Response, name: str, value: str) -> None:
    """A cookie no script reads, sent only to this site, and only over TLS when the request
    came over it (the server's own, or a trusted proxy's: `transport`)."""
    secure = request.url.scheme == "https"
    response.set_cookie(name, value, httponly=True, samesite="strict", secure=secure)


@router.post("/session")
async def start_session(request: Request, response: Response, caller: Observer) -> CallerReply:
    """The token presented (`Authorization: Bearer …`) kept in the `helixlab_token` cookie,
    HttpOnly (and Secure over TLS): how the panel keeps it, out of any script's reach."""
    token = presented_token(request)
    if token:
        _set_cookie(request, response, TOKEN_COOKIE, token)
    return CallerReply(role=caller.role, name=caller.name)


@router.delete("/session")
async def end_session(response: Response, _: Observer) -> StatusReply:
    response.delete_cookie(TOKEN_COOKIE)
    return StatusReply(status="ended")


@router.post("/lock", responses={409: {}})
async def take_lock(
    request: Request,
    response: Response,
    api: ApiDep,
    caller: Operator,
    body: Annotated[LockRequest | None, Body()] = None,
) -> LockReply:
    body = body or LockRequest()
    args = {"holder": body.holder or caller.name, "by": caller.name, "force": body.force}
    lock = await ask(api, Op.LOCK_TAKE, args)
    _set_cookie(request, response, LOCK_COOKIE, lock["key"])
    return LockReply.model_validate(lock)


@router.delete("/lock")
async def release_lock(
    request: Request, response: Response, api: ApiDep, _: Operator
) -> StatusReply:
    await ask(api, Op.LOCK_RELEASE, {"key": lock_key(request)})
    response.delete_cookie(LOCK_COOKIE)
    return StatusReply(status="released")


# --- runs ------------------------------------------------------------------------------------


def _catalog(api: Api) -> Catalog:
    if api.catalog is None:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "the API is starting")
    return api.catalog


def _run_directory(api: Api, run_id: str) -> tuple[dict[str, Any], Path]:
    run = _catalog(api).run(run_id)
    if run is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no run {run_id}")
    return run, Path(run["directory"])


@router.get("/runs")
async def runs(api: ApiDep, _: Observer) -> list[RunReply]:
    return [
        RunReply(**{k: v for k, v in r.items() if k != "directory"}) for r in _catalog(api).runs()
    ]


@router.get("/runs/{run_id}")
async def run(run_id: str, api: ApiDep, _: Observer) -> RunReply:
    record, directory = _run_directory(api, run_id)
    files = sorted(str(p.relative_to(directory)) for p in directory.rglob("*") if p.is_file())
    header = redacted_header(load_object(directory / "run.json"))  # an old run's in clear
    fields = {k: v for k, v in record.items() if k != "directory"}
    return RunReply(**fields, files=files, header=header)


@router.get("/runs/{run_id}/report", responses={404: {}, 409: {}, 507: {}})
async def run_report(run_id: str, api: ApiDep, _: Observer) -> dict[str, Any]:
    """The run's report (report.json's numbers, `app.report`), made once the run has ended and
    kept in its directory as `report/` (report.html, the PNGs: under `files/report/`); made
    again when the run's table is newer. 409 while the run is being recorded."""
    record, directory = _run_directory(api, run_id)
    if record["status"] == "running":
        raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id} is still being recorded")
    try:
        report = await api.reports.report(directory)
    except ValueError as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None
    except RigError as error:
        raise refusal(error) from None
    except OSError as error:  # the disk is full: said by `python -m app.report`
        raise HTTPException(
            status.HTTP_507_INSUFFICIENT_STORAGE, error.strerror or str(error)
        ) from None
    return report | {"html": f"{router.prefix}/runs/{run_id}/files/report/report.html"}


MAX_FILE_NAME_CHARS = 255


@router.get("/runs/{run_id}/files/{name:path}", responses={404: {}, 409: {}})
async def run_file(run_id: str, name: str, api: ApiDep, _: Observer) -> Response:
    root = _run_directory(api, run_id)[1].resolve()
    missing = HTTPException(status.HTTP_404_NOT_FOUND, f"run {run_id} has no such file")
    if len(name) > MAX_FILE_NAME_CHARS:
        raise missing
    try:
        path = (root / name).resolve()
        found = path.is_relative_to(root) and path.is_file()
    except (ValueError, OSError):  # a NUL in the name, a part too long
        raise missing from None
    if not found:
        raise missing
    if path == root / "run.json":  # a run written before redaction holds its tokens in clear
        header = redacted_header(load_object(path))
        if header is None:  # not JSON that can be redacted: nothing of it goes out
            raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id}'s run.json is not JSON")
        return JSONResponse(header)
    return FileResponse(path)


# --- campaigns -------------------------------------------------------------------------------


def _now_running(api: Api, campaign_id: str) -> dict[str, Any]:
    """The running campaign's current step and time since it started (nothing for another)."""
    active = api.link.status.get("campaign") or {}
    if campaign_id != active.get("id"):
        return {}
    since_s = active.get("since_s")
    elapsed_s = time.time() - since_s if since_s is not None else None
    return {"action": active.get("action"), "elapsed_s": elapsed_s}


def _campaign_reply(api: Api, record: dict[str, Any]) -> CampaignReply:
    runs = _catalog(api).campaign_runs(record["id"])
    return CampaignReply.model_validate(record | {"runs": runs} | _now_running(api, record["id"]))


async def _queue(api: Api, campaign: dict[str, Any], request: Request) -> CampaignSubmitted:
    """`campaign` as `Intake` read it: queued in the rig, which runs it when its turn comes."""
    submitted = await ask(api, Op.CAMPAIGN_SUBMIT, campaign, request)
    return CampaignSubmitted(id=submitted["id"], status="queued")


async def _read_and_queue(
    api: Api, text: str, kind: Literal["toml", "json"], request: Request
) -> CampaignSubmitted:
    try:
        campaign = await api.intake.campaign(text, kind)
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from None
    except RigError as error:
        raise refusal(error) from None
    return await _queue(api, campaign, request)


# The body of POST /campaigns is read by `Intake`, not by FastAPI on this event loop; its
# schema is still the campaign's (`app.api_process.app` adds it to the components).
CAMPAIGN_BODY = {
    "requestBody": {
        "required": True,
        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Campaign"}}},
    }
}


@router.post(
    "/campaigns",
    status_code=status.HTTP_201_CREATED,
    responses={409: {}, 422: {}, 507: {}},
    openapi_extra=CAMPAIGN_BODY,
)
async def submit_campaign(request: Request, api: ApiDep, _: Controller) -> CampaignSubmitted:
    """Queue a campaign (the campaign file's format, `Campaign`); it runs when those before it
    are done."""
    try:
        text = (await request.body()).decode()
    except UnicodeDecodeError:
        refused = "the body is not UTF-8"
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, refused) from None
    return await _read_and_queue(api, text, "json", request)


@router.delete("/campaigns")
async def clear_campaigns(request: Request, api: ApiDep, _: Controller) -> StatusReply:
    """Abort every campaign still waiting (queued or paused); the running one goes on."""
    cleared = (await ask(api, Op.CAMPAIGN_CLEAR, None, request))["cleared"]
    return StatusReply(status=f"cleared {cleared}")


@router.post(
    "/campaigns/text", status_code=status.HTTP_201_CREATED, responses={409: {}, 422: {}, 507: {}}
)
async def submit_campaign_text(
    body: CampaignText, request: Request, api: ApiDep, _: Controller
) -> CampaignSubmitted:
    """Queue a campaign from a file's text (TOML or JSON), as the panel uploads it."""
    return await _read_and_queue(api, body.text, body.format, request)


CampaignStatus = Literal[
    "queued", "running", "paused", "completed", "failed", "aborted", "interrupted"
]


@router.get("/campaigns")
async def campaigns(
    api: ApiDep,
    _: Observer,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    statuses: Annotated[list[CampaignStatus] | None, Query(alias="status")] = None,
) -> CampaignPage:
    """Campaigns newest first, summed up (outcomes counted, runs counted), `limit` at a time
    from `offset`; only those of the statuses given, if any (`?status=queued&status=running`)."""
    total, page = await asyncio.to_thread(_catalog(api).campaign_page, offset, limit, statuses)
    listed = [CampaignListed.model_validate(s | _now_running(api, s["id"])) for s in page]
    return CampaignPage(total=total, offset=offset, limit=limit, campaigns=listed)


@router.get("/campaigns/{campaign_id}")
async def campaign(campaign_id: str, api: ApiDep, _: Observer) -> CampaignReply:
    record = _catalog(api).campaign(campaign_id)
    if record is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no campaign {campaign_id}")
    return _campaign_reply(api, record)


@router.post("/campaigns/{campaign_id}/{action}")
async def campaign_action(
    campaign_id: str,
    action: Literal["pause", "resume", "abort"],
    request: Request,
    api: ApiDep,
    _: Controller,
) -> CampaignSubmitted:
    op = {"pause": Op.CAMPAIGN_PAUSE, "resume": Op.CAMPAIGN_RESUME, "abort": Op.CAMPAIGN_ABORT}
    done = await ask(api, op[action], {"id": campaign_id}, request)
    return CampaignSubmitted(id=campaign_id, status=str(done["status"]))


# --- calibrations ----------------------------------------------------------------------------


@router.post("/vision/learn", responses={409: {}, 422: {}})
async def learn_swimmer(
    body: LearnSwimmerRequest, request: Request, api: ApiDep, _: Controller
) -> LearnedSwimmerReply:
    """The vision's filters (axis ranges, reference area) learned from the swimmer in the
    latest frame, in both views: at `at_px` if given, else the candidate that takes the most
    light. Nothing changes: the reply proposes them, with each view's outline to show over the
    video, and `PUT /settings/vision` applies them (checked like any setting). 422 when no
    swimmer shows in both views."""
    reply = await ask(api, Op.LEARN_SWIMMER, body.model_dump(mode="json"), request)
    return LearnedSwimmerReply.model_validate(reply)


@router.post("/calibrate/hover", status_code=status.HTTP_201_CREATED, responses={409: {}, 507: {}})
async def calibrate_hover(
    body: CalibrateHoverRequest, request: Request, api: ApiDep, _: Controller
) -> CampaignSubmitted:
    """Queue the hover calibration: a campaign that brings the swimmer to `target_mm` (default:
    where it is seen now), which opens a recorded run, then measures its axial velocity at
    several rates and fits v(f). Its result (`GET /campaigns/{id}`) proposes f_hover_hz,
    f_down_hz and f_up_hz; the presets stay as they are until `PUT /settings/coils` accepts
    them. The rig is stopped at the end, as after any campaign."""
    measure = CalibrateHoverStep.model_validate(body.model_dump(exclude={"target_mm"}))
    campaign = Campaign(name="calibrate hover", steps=[_hold(api, body.target_mm), measure])
    return await _queue(api, queued(campaign), request)


@router.post(
    "/calibrate/acoustic",
    status_code=status.HTTP_201_CREATED,
    responses={409: {}, 422: {}, 507: {}},
)
async def calibrate_acoustic(
    body: CalibrateAcousticRequest, request: Request, api: ApiDep, _: Controller
) -> CampaignSubmitted:
    """Queue the transducer's frequency scan: a campaign that brings the swimmer to `target_mm`
    (default: where it is seen now), which opens a recorded run, then at each carrier
    frequency (default: the transducer's band in 0.5 MHz steps) measures the axial velocity
    with the transducer off and on at one drive. Its result (`GET /campaigns/{id}`) proposes
    the frequency of the largest push with its Δv, interval, and the frequencies it cannot be
    told from; the acoustic settings stay as they are until `PUT /settings/acoustic` accepts
    it. A frequency beyond a limit (the mean power grows with a burst's duty as the frequency
    falls) refuses the whole scan (422) before anything moves."""
    limits = GeneratorLimits(**api.link.rig["generator_limits"])
    current = AcousticConfig.model_validate(api.link.status.get("settings", {}).get("acoustic", {}))
    amplitude_vpp = body.amplitude_vpp or current.amplitude_vpp
    for frequency_hz in body.frequencies_hz or default_frequencies_hz(limits.transducer_band_hz):
        trial = current.model_copy(
            update={"frequency_hz": frequency_hz, "amplitude_vpp": amplitude_vpp}
        )
        try:
            limits.check(generator_settings(trial))
        except LimitViolationError as error:
            raise refusal(RigError.beyond(error, f"at {frequency_hz:g} Hz: ")) from None
        except ValueError as error:  # outside the transducer's band, a burst longer than 1
            said = f"at {frequency_hz:g} Hz: {error}"
            raise refusal(RigError(ErrorKind.INVALID, said)) from None
    measure = ScanAcousticStep.model_validate(body.model_dump(exclude={"target_mm"}))
    campaign = Campaign(name="scan acoustic", steps=[_hold(api, body.target_mm), measure])
    return await _queue(api, queued(campaign), request)


def _hold(api: Api, target_mm: tuple[float, float, float] | None) -> InitializeStep:
    """A calibration's first step: to `target_mm`, or where the swimmer is seen now (409 when
    it is not in view)."""
    if target_mm is None:
        seen = (api.link.engine.telemetry or {}).get("estimate") or {}
        x, y, z = seen.get("x_mm"), seen.get("y_mm"), seen.get("z_mm")
        if x is not None and y is not None and z is not None:
            target_mm = (x, y, z)
    if target_mm is None:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            "the swimmer is not in view: bring it into view or give target_mm",
        )
    return InitializeStep(action="initialize", target_mm=target_mm)
