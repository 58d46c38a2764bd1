"""Request and response models of the API, units in every field name."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.campaigns.spec import CalibrateHoverStep
from app.limits import LimitViolationError
from app.loop.modes import allowed
from app.loop.telemetry import Event, Snapshot


class ModeReply(BaseModel):
    mode: str


class InitializeRequest(BaseModel):
    model_config = ConfigDict(allow_inf_nan=False)
    target_mm: tuple[float, float, float]  # also checked against the channel and the view
    threshold_mm: float = Field(0.1, gt=0, le=10)
    timeout_s: float = Field(60.0, gt=0, le=3_600)


class CalibrateHoverRequest(CalibrateHoverStep):
    """The `calibrate_hover` step's fields, and where to hold the swimmer while it runs."""

    action: Literal["calibrate_hover"] = "calibrate_hover"
    # None: where the swimmer is seen now; also checked against the channel and the view
    target_mm: tuple[float, float, float] | None = None


class LockRequest(BaseModel):
    force: bool = False
    holder: str = Field(default="", max_length=64, pattern=r"^[\w .@()-]*$")  # shown to all


class LockReply(BaseModel):
    key: str
    holder: str
    since_s: float


class LimitRefusal(BaseModel):
    limit: str
    value: float
    maximum: float
    unit: str
    message: str

    @classmethod
    def of(cls, error: LimitViolationError) -> LimitRefusal:
        return cls(
            limit=error.limit,
            value=error.value,
            maximum=error.maximum,
            unit=error.unit,
            message=str(error),
        )


class AcousticPreview(BaseModel):
    generator_vpp: float
    transducer_vpp: float
    duty: float
    mean_power_mw: float
    transducer_max_vpp: float
    mean_power_max_mw: float
    rf_max_input_vpp: float
    allowed: bool
    refusal: str | None


class CampaignText(BaseModel):
    """A campaign file's text, as uploaded or pasted."""

    text: str = Field(max_length=1_000_000)
    format: Literal["toml", "json"] = "toml"


class CampaignSubmitted(BaseModel):
    id: str
    status: str


class StatusReply(BaseModel):
    status: str


class CampaignReply(BaseModel):
    id: str
    name: str
    status: str
    submitted_at: str
    step: int
    steps: int
    action: str | None = None  # the running campaign's current step
    elapsed_s: float | None = None  # since the running campaign started
    runs: list[str]
    results: list[dict[str, Any]]


class RunReply(BaseModel):
    id: str
    status: str
    started_at: str
    ended_at: str | None
    reason: str | None
    frames: int
    campaign_id: str | None
    files: list[str] = []
    header: dict[str, Any] | None = None


class RegionReply(BaseModel):
    """A view's region of the camera frame, in pixels (0-based)."""

    x: int
    y: int
    width: int
    height: int


class ViewReply(BaseModel):
    """How positions map to the frame's pixels (the vision's map): column = region.x +
    (x − x_origin_mm) / mm_per_px; row = region.y + (height − 1) / 2 + sign · lateral / mm_per_px,
    lateral being y in the x–y view and z in the x–z view."""

    xy: RegionReply
    xz: RegionReply
    mm_per_px: float
    x_origin_mm: float
    y_sign: float
    z_sign: float


class LockState(BaseModel):
    holder: str
    since_s: float  # Unix time
    by: str  # who took it: the identity of their token
    yours: bool  # the caller presented this lock's key


class CallerReply(BaseModel):
    role: str
    name: str


class StateReply(BaseModel):
    mode: str
    allowed: list[str]  # the transitions the state machine allows now
    frame: int
    time_s: float
    fault: str | None
    target_mm: tuple[float, float, float] | None
    estimate: dict[str, Any] | None
    instruments: dict[str, Any]
    limits: dict[str, Any]
    view: ViewReply
    lock: LockState | None
    caller: CallerReply
    read_only: str | None = None  # why nothing can be recorded or queued (disk full)
    active_run: str | None
    active_campaign: str | None


Role = Literal["observer", "operator"]


def estimate_json(snapshot: Snapshot) -> dict[str, Any] | None:
    e = snapshot.estimate
    if e is None:
        return None
    return {
        "found": e.found,
        "x_mm": e.x_mm,
        "y_mm": e.y_mm,
        "z_mm": e.z_mm,
        "found_xy": e.found_xy,
        "found_xz": e.found_xz,
        "x_disagreement_mm": e.x_disagreement_mm,
    }


def telemetry_json(s: Snapshot) -> dict[str, Any]:
    f = s.field_command
    transducer = None
    if s.transducer is not None:
        t = s.transducer
        burst = None if t.burst is None else {"cycles": t.burst.cycles, "rate_hz": t.burst.rate_hz}
        transducer = {
            "frequency_hz": t.frequency_hz,
            "amplitude_vpp": t.amplitude_vpp,
            "burst": burst,
        }
    return {
        "type": "telemetry",
        "frame": s.frame,
        "time_s": s.time_s,
        "mode": s.mode.value,
        "allowed": [t.value for t in allowed(s.mode)],
        "estimate": estimate_json(s),
        "target_mm": s.target_mm,
        "threshold_mm": s.threshold_mm,
        "error_mm": s.error_mm,
        "field": {
            "field_mt": f.field_t * 1e3,
            "frequency_hz": f.frequency_hz,
            "tilt_y": f.tilt_y,
            "tilt_z": f.tilt_z,
        },
        "coil_current_amplitude_a": s.coil_current_amplitude_a,
        "transducer": transducer,
        "fault": s.fault,
        "loop_latency_ms": s.loop_latency_s * 1e3,
        "truth_com_mm": s.truth_com_mm,
        "truth_silhouette_mm": {"xy": s.truth_silhouette_xy_mm, "xz": s.truth_silhouette_xz_mm},
    }


def event_json(e: Event) -> dict[str, Any]:
    return {
        "type": "event",
        "frame": e.frame,
        "time_s": e.time_s,
        "kind": e.kind,
        "detail": e.detail,
    }
