"""The rig's configuration: one TOML file, validated by pydantic models.

Every field has a default, and the defaults are the simulated rig, so no file at all runs the
simulated rig; `simulated = true` per instrument swaps in its twin. Units are in every name.
A misspelt or unknown key is an error, not a silent default.
"""

from __future__ import annotations

import ipaddress
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from app.strict_numbers import NumbersAreNumbers
from drivers.sensors import SENSORS

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
NonNegativeInt = Annotated[int, Field(ge=0)]


Text = Annotated[str, Field(max_length=200)]  # a name, a note: whatever a person types
PositionMm = Annotated[float, Field(ge=-1_000, le=1_000)]  # a target's coordinate: a rig < 2 m


class Model(NumbersAreNumbers, BaseModel):  # BaseModel named: linters know it is one
    """Every configuration model: unknown keys refused, NaN and ±inf refused everywhere, and
    numbers given as numbers (`app.strict_numbers`)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class CoilAxisConfig(Model):
    turns: Positive
    radius_mm: Positive
    amplifier_a_per_v: Positive = 0.5  # Maxon ADS 50/5: calibrate on the unit
    current_limit_a: Positive = 5.0  # the amplifier's continuous current
    time_constant_ms: NonNegative = 0.5
    daq_channel: str
    # this amplifier's Ready output on a line of the DAQ device of its own ("port0/line3"; ""
    # not wired): read after Enable and the settling time, then once a second; a trip names it
    ready_line: Annotated[str, Field(pattern=r"^(port\d+/line\d+)?$")] = ""


class ScheduledFault(Model):
    """A fault the simulated DAQ device suffers at a time of the simulation."""

    at_s: NonNegative
    fault: Literal["underflow", "timeout", "removed", "stuck"]
    channel: str = ""  # stuck: the physical channel, e.g. "Dev1/ao1"
    value_v: Annotated[float, Field(ge=-10.0, le=10.0)] = 0.0  # stuck: the value it holds (V)


class CoilsConfig(Model):
    simulated: bool = True
    # simulated: "model", the in-process coil output (fast); "daqmx-grpc", the real driver and
    # nidaqmx over gRPC to a simulated NI-DAQmx device that feeds the amplifier model and twin
    backend: Literal["model", "daqmx-grpc"] = "model"
    # daqmx-grpc: where the simulated device listens ("" a private Unix socket); not simulated:
    # an NI gRPC Device Server in front of the real DAQ ("" the local NI-DAQmx driver)
    grpc_address: str = ""
    device_model: Literal["PCIe-6738", "PCI-6259"] = "PCIe-6738"  # daqmx-grpc
    faults: list[ScheduledFault] = []  # daqmx-grpc: injected into the simulated device
    # the amplifiers' Enable input on a line of the DAQ device ("port0/line0"; "" not wired):
    # high while the coils stream, held by the card's watchdog timer where it has one
    enable_line: Annotated[str, Field(pattern=r"^(port\d+/line\d+)?$")] = ""
    # the sense of the amplifiers' Ready outputs ([coils.x] ready_line …): "active-low", the
    # ADS 50/5's open collector switched to ground while healthy (a pull-up makes an open one,
    # a trip or a pulled cable, read high); "active-high", an output high while ready
    ready_polarity: Literal["active-low", "active-high"] = "active-low"
    # how long after Enable rises the amplifiers' Ready is read for the first time
    ready_settle_ms: Annotated[float, Field(ge=0, le=5_000)] = 100.0
    # the card drops Enable when the stream has not reset its watchdog for this long: above a
    # busy PC's pauses, well below what heats a coil
    enable_watchdog_ms: Annotated[float, Field(ge=10, le=10_000)] = 500.0
    # the coil output's dead-man, in the card's time: an engine that asks nothing of it for
    # this long (frozen, deadlocked) has its last field ramped to 0 V and Enable dropped, by the
    # streaming process, before the supervisor or the card's watchdog would act
    engine_deadman_ms: Annotated[float, Field(ge=20, le=10_000)] = 250.0
    # on real coils with no Enable line, why this rig runs so (shown by check-rig, /state and
    # the panel); without a reason, `serve` refuses: nothing would bound the coils' current
    # when the PC hangs
    enable_waiver: Annotated[str, Field(max_length=500)] = ""
    x: CoilAxisConfig = CoilAxisConfig(turns=45, radius_mm=40, daq_channel="ao0")
    y: CoilAxisConfig = CoilAxisConfig(turns=62, radius_mm=55, daq_channel="ao1")
    z: CoilAxisConfig = CoilAxisConfig(turns=78, radius_mm=70, daq_channel="ao2")
    centre_mm: tuple[float, float, float] = (9.0, 0.0, 0.0)
    uniform_field: bool = False  # simulation: ideal coils instead of the field map

    @property
    def axes(self) -> tuple[CoilAxisConfig, CoilAxisConfig, CoilAxisConfig]:
        return (self.x, self.y, self.z)

    @property
    def ready_lines(self) -> dict[str, str]:
        """The wired amplifiers' Ready lines, by axis ("x": "port0/line3")."""
        return {n: a.ready_line for n, a in zip("xyz", self.axes, strict=True) if a.ready_line}


MIN_LEAD_MS, MAX_LEAD_MS = 4.0, 30.0  # the default lead: the scheduler's worst, the old default


class DaqConfig(Model):
    """The coil output's stream. A new waveform reaches the outputs within lead + chunk (the
    samples left unplayed when the next chunk is written, and that chunk); the lead must ride
    through the writer's worst pause, or the card underflows. The writer streams from a process
    of its own (`drivers.nidaq_streamer`), so its pauses are the scheduler's, not the engine's.

    Unset, both follow the frame rate and the path to the card. With the local NI-DAQmx
    driver, frame → coil stays under two frames (one to see and act, then lead + chunk within
    the next): a 1 ms chunk above 50 fps (else 2 ms), and a lead of a frame less the chunk and
    1 ms, between 4 and 30 ms (143 fps: 1 + 5 ms; 30 fps: 2 + 30 ms). Through a gRPC device
    server (two RPCs per chunk, and a server that may share the machine) 10 and 60 ms."""

    device: str = "Dev1"
    rate_hz: Positive = 20_000.0
    chunk_ms: Positive | None = None
    lead_ms: Positive | None = None
    ramp_ms: Positive = 50.0
    range_v: Positive = 10.0

    def stream_ms(self, through_grpc: bool, fps: float) -> tuple[float, float]:
        """(chunk, lead) in ms for this path to the card and this camera's frame rate."""
        if through_grpc:
            chunk_ms, lead_ms = 10.0, 60.0
        else:
            period_ms = 1e3 / fps
            chunk_ms = 1.0 if period_ms < 20.0 else 2.0
            lead_ms = min(max(period_ms - chunk_ms - 1.0, MIN_LEAD_MS), MAX_LEAD_MS)
        return self.chunk_ms or chunk_ms, self.lead_ms or lead_ms


class GeneratorConfig(Model):
    simulated: bool = True
    visa_resource: str = "TCPIP0::192.168.1.10::5025::SOCKET"  # unused when simulated
    timeout_s: Positive = 2.0
    load_ohm: Positive = 50.0  # the RF amplifier's input
    # the ultrasound's hardware gate: a line of the coils' DAQ device ("port0/line2"; "" none)
    # driving an RF switch in the generator → amplifier cable (or the amplifier's RF-inhibit
    # input), closed only while the line is high. High only in ACOUSTIC and while the coil
    # stream proves the chain alive, dropped by the same watchdog as Enable: a frozen PC, a hung
    # driver or a hung generator leaves the transducer undriven (docs/safety.md)
    gate_line: Annotated[str, Field(pattern=r"^(port\d+/line\d+)?$")] = ""
    # on a real generator with no gate line, why this rig runs so (as [coils] enable_waiver)
    gate_waiver: Annotated[str, Field(max_length=500)] = ""


class RfAmplifierConfig(Model):
    gain_db: float = 55.0  # ENI A-150, nominal: calibrate
    max_input_vpp: Positive = 1.0
    max_output_vpp: Positive = 400.0  # where it saturates (simulation)
    input_ohm: Positive = 50.0


class TransducerProfile(Model):
    centre_frequency_hz: Positive
    band_hz: tuple[Positive, Positive]
    max_vpp: Positive
    burst_cycles: int
    burst_rate_hz: Positive


TRANSDUCERS: dict[str, TransducerProfile] = {
    "V384-N-SU": TransducerProfile(
        centre_frequency_hz=3.5e6, band_hz=(2.0e6, 5.0e6), max_vpp=200.0,
        burst_cycles=5, burst_rate_hz=5e3,
    ),
    "A327-SU": TransducerProfile(
        centre_frequency_hz=10e6, band_hz=(7.0e6, 13.0e6), max_vpp=300.0,
        burst_cycles=3, burst_rate_hz=5e3,
    ),
}  # fmt: skip


class TransducerConfig(Model):
    profile: Literal["V384-N-SU", "A327-SU"] = "V384-N-SU"
    pressure_kpa_per_v: Positive = 3.25  # hydrophone: 162.5 kPa at 50 V, 650 kPa at 200 V
    wave: Literal["standing", "travelling"] = "standing"  # simulation

    @property
    def spec(self) -> TransducerProfile:
        return TRANSDUCERS[self.profile]


class CameraConfig(Model):
    """The camera and the image it reads out. `model`: a camera whose sensor limits the region
    and the rate (`drivers.sensors`); "generic" (the default) has no limits but these."""

    backend: Literal["simulated", "opencv", "basler"] = "simulated"
    model: Literal["generic", "acA2440-75um"] = "generic"
    sensor_offset_px: tuple[NonNegativeInt, NonNegativeInt] = (0, 0)  # the region on the sensor
    source: int | str = 0  # opencv: device index, video file or URL
    serial: str | None = None  # basler: None takes the first camera
    width_px: Annotated[int, Field(gt=0)] = 576  # even: video encoders drop an odd column
    height_px: Annotated[int, Field(gt=0)] = 740
    fps: Annotated[float, Field(ge=0.1, le=1000)] = 30.0
    # set with auto exposure and auto gain off (a brightness that changes mid-run moves the
    # threshold); None: the simulated camera 2000 µs, a Basler keeps what it has
    exposure_us: Annotated[float, Field(gt=0, le=1e6)] | None = None
    gain_db: Annotated[float, Field(ge=0, le=48)] | None = None
    mm_per_px: Positive = 0.0317
    roi_xy: tuple[int, int, int, int] = (0, 0, 575, 284)  # x, y, width, height (0-based)
    roi_xz: tuple[int, int, int, int] = (0, 475, 575, 264)
    x_origin_mm: float = -0.5  # x at column 0: the view starts below the transducer's tip
    y_sign: Literal[1, -1] = 1
    z_sign: Literal[1, -1] = -1  # the mirror flips the x–z view
    noise_grey: NonNegative = 3.0  # simulation
    blur_px: NonNegative = 0.8  # simulation

    @model_validator(mode="after")
    def _readable(self) -> CameraConfig:
        if self.model != "generic":
            why = SENSORS[self.model].problem(
                self.width_px, self.height_px, self.sensor_offset_px, self.fps
            )
            if why is not None:
                raise ValueError(why)
        return self


class SwimmerConfig(Model):
    pitch_mm: Positive = 1.0
    amplitude_mm: Positive = 0.4
    filament_diameter_mm: Positive = 0.2
    turns: Positive = 4.0
    handedness: Literal["right", "left"] = "right"
    head: bool = True
    head_diameter_mm: Positive = 0.8
    head_length_mm: Positive = 1.5
    tail_material: str = "resin"
    head_material: str = "ndfeb"
    moment_am2: Positive = 6e-4
    moment_angle_deg: float = 0.0
    # the head points down the channel (−x), where gravity holds a head-heavy swimmer; the
    # drive's pusher/puller sense follows it (simulation: the swimmer starts so)
    head_down: bool = False
    start_mm: tuple[float, float, float] | None = None  # simulation; default: the coils' centre


class FluidConfig(Model):
    """The fluid, at its temperature: its viscosity at `temperature_c` is `viscosity_pa_s` (a
    value measured on the day) or else the fluid's own, warmed or cooled from its reference
    temperature by `viscosity_change_per_c` for each degree (compounding)."""

    name: str = "glycerol"
    # at temperature_c; default: the fluid's own. A liquid's: hot water's 3e-4 Pa·s to a
    # thick syrup's 1e3 (a run's header with 1e-30 broke the report's physics)
    viscosity_pa_s: Annotated[float, Field(ge=1e-4, le=1e3)] | None = None
    temperature_c: Annotated[float, Field(ge=-20, le=100)] | None = None  # default: its own
    viscosity_change_per_c: Annotated[float, Field(gt=-1, lt=1)] | None = None  # glycerol −0.082


class ChannelConfig(Model):
    diameter_mm: Positive = 3.0
    swirl_rad_s: float = 0.0
    poiseuille_mm_s: float = 0.0


# Physical ranges of the operator's settings, stated in the schema (the limits guard still has
# the last word on what reaches an instrument).
FieldMt = Annotated[float, Field(gt=0, le=100)]
Gain = Annotated[float, Field(gt=0, le=10)]
OffsetMt = Annotated[float, Field(ge=-100, le=100)]
RateHz = Annotated[float, Field(ge=0, le=500)]
ControlGain = Annotated[float, Field(ge=0, le=100)]


class DriveConfig(Model):
    """The operator's presets (the GUI's coil control): B0, the sense, and the rotation rates at
    which the swimmer sinks, stays put and rises. Rates are magnitudes; `direction` signs them."""

    field_mt: FieldMt = 5.0  # the limits guard has the last word
    direction: Literal["pusher", "puller"] = "pusher"
    f_down_hz: RateHz = 1.0  # twin: below ~0.7 Hz the head-heavy swimmer tips over
    f_hover_hz: RateHz = 1.97  # the simulated printed swimmer in glycerol: ±0.002 mm/s
    f_up_hz: RateHz = 5.0
    profiles: tuple[Literal["sine", "cosine"], Literal["sine", "cosine"]] = ("sine", "cosine")
    gain: tuple[Gain, Gain, Gain] = (1.0, 1.0, 1.0)  # per axis: balance the coils
    offset_mt: tuple[OffsetMt, OffsetMt, OffsetMt] = (0.0, 0.0, 0.0)  # per axis: a DC field


class ControlConfig(Model):
    """The control law (`app.loop.control`); the lab used P with K_p = 1 and a ±0.1 mm threshold."""

    type: Literal["P", "PI", "PD", "PID"] = "P"
    kp_per_mm: ControlGain = 1.0
    ki_per_mm_s: ControlGain = 0.0
    kd_s_per_mm: ControlGain = 0.0
    threshold_mm: Annotated[float, Field(ge=0, le=10)] = 0.1
    max_tilt_deg: Annotated[float, Field(gt=0, lt=90)] = 10.0  # a 5.5 mm swimmer in 3 mm
    axial_gain_per_mm: ControlGain = 2.0  # full rising/sinking rate at 0.5 mm axial error

    @property
    def uses_integral(self) -> bool:
        return "I" in self.type

    @property
    def uses_derivative(self) -> bool:
        return "D" in self.type


AxisPx = Annotated[float, Field(ge=0, le=10_000)]


class VisionConfig(Model):
    """The position-estimation pipeline (`app.loop.vision`); the regions are the camera's."""

    # Gaussian σ before Canny; 0: Canny's Sobel alone (fast). Beyond 10 px the swimmer (15–60 px
    # wide) is blurred away, and the kernel's cost grows with σ.
    smoothing_px: Annotated[float, Field(ge=0, le=10)] = 0.0
    canny_low: Annotated[float, Field(ge=0, le=1500)] = (
        40.0  # grey levels per pixel: a 3×3 Sobel of 8 bits ≤ 1442
    )
    canny_high: Annotated[float, Field(ge=0, le=1500)] = 120.0
    minor_axis_px: tuple[AxisPx, AxisPx] = (15.0, 60.0)
    major_axis_px: tuple[AxisPx, AxisPx] = (120.0, 260.0)
    ref_area_px: Annotated[float, Field(gt=0, le=1e7)] = (
        3900.0  # the simulated printed swimmer; the lab's was 7200
    )
    # the views' x further apart than this: no position (flagged), the loop holds; for longer
    # than `disagreement_alarm_s`: an event naming the view that moved
    max_x_disagreement_mm: Annotated[float, Field(gt=0, le=100)] = 0.5
    disagreement_alarm_s: Annotated[float, Field(gt=0, le=3600)] = 1.0
    # pieces whose boxes come this close are one swimmer (a filament the edges break, a head
    # apart from its tail); 0: only pieces that touch
    merge_gap_px: Annotated[float, Field(ge=0, le=100)] = 6.0

    @model_validator(mode="after")
    def _ranges(self) -> VisionConfig:
        for name in ("minor_axis_px", "major_axis_px"):
            low, high = getattr(self, name)
            if low > high:
                raise ValueError(f"{name} must be (low, high) with low ≤ high, got {(low, high)}")
        if self.canny_low > self.canny_high:
            raise ValueError(f"canny_low {self.canny_low} exceeds canny_high {self.canny_high}")
        return self


CarrierHz = Annotated[float, Field(gt=0, le=20e6)]  # the 33220A's sine range
GeneratorVpp = Annotated[float, Field(gt=0, le=10)]  # its maximum into 50 Ω


class BurstConfig(Model):
    cycles: Annotated[int, Field(gt=0, le=50_000)]  # the 33220A's burst count
    rate_hz: Annotated[float, Field(gt=0, le=500e3)]  # its burst period ≥ 2 µs


class AcousticConfig(Model):
    """The transducer's waveform for ACOUSTIC, as the generator is set (before the RF amplifier)."""

    frequency_hz: CarrierHz = 3.5e6
    amplitude_vpp: GeneratorVpp = 0.1
    burst: BurstConfig | None = BurstConfig(cycles=5, rate_hz=5e3)


class EngineConfig(Model):
    lost_tracking_grace_s: Annotated[float, Field(ge=0, le=60)] = 0.5
    acquire_s: Annotated[float, Field(ge=0, le=600)] = (
        5.0  # entering a steering mode: time to the first fix (hover field on)
    )
    reached_updates: Annotated[int, Field(gt=0, le=10_000)] = 5  # the lab waited 5 iterations
    # fault injection for the supervisor's tests: the engine thread blocks for good this long
    # after ACOUSTIC begins (never set on a rig)
    stall_after_acoustic_s: Annotated[float, Field(ge=0, le=3600)] | None = None


class SupervisorConfig(Model):
    """The process that starts the rig's and the API's (`helixlab serve` without
    --no-supervisor), and outlives them."""

    # the engine's steps may stop this long before the rig counts as hung: above its
    # slowest step (a generator read-back, the camera's frame timeout), below 1 s
    engine_timeout_s: Annotated[float, Field(ge=0.1, le=60)] = 0.5
    # the rig's (and the supervisor's) scheduling on the wall clock: SCHED_RR at this priority
    # where the OS allows it (CAP_SYS_NICE, or an RLIMIT_RTPRIO that reaches it), else this
    # nice value where allowed; 0: never real-time. Measured here: a nice -10 process woke
    # up to 173 ms late while Chromium loaded the panel, a SCHED_RR one never over 40 ms
    rig_realtime_priority: Annotated[int, Field(ge=0, le=99)] = 20
    rig_nice: Annotated[int, Field(ge=-20, le=19)] = -10
    # the API's, below a rig that could not be made real-time (always allowed)
    api_nice: Annotated[int, Field(ge=0, le=19)] = 10


class TokenConfig(Model):
    token: Annotated[str, Field(min_length=16)]
    role: Literal["observer", "operator"]
    name: str = ""  # who holds it, for the record


def _proxy_addresses(value: str) -> str:
    """Addresses or networks, each a real one: a catch-all ("0.0.0.0/0") would believe anyone's
    forwarded headers."""
    for part in (p.strip() for p in value.split(",") if p.strip()):
        try:
            network = ipaddress.ip_network(part, strict=False)
        except ValueError:
            raise ValueError(f"{part!r} is not an address or a network") from None
        if network.prefixlen == 0:
            raise ValueError(f"{part!r} is every address: name the proxy's own")
    return value


class ServerConfig(Model):
    """Access to the API. Without tokens the server only listens on loopback, open to all."""

    tokens: list[TokenConfig] = []
    cors_origins: list[str] = []  # closed by default
    # the names the server answers to besides loopback's and the address it is bound to (the
    # Host header; any other is refused, 421: `app/api_process/hosts.py`)
    hosts: list[Annotated[str, Field(max_length=253, pattern=r"^[A-Za-z0-9.:\[\]-]+$")]] = []
    video_segment_s: Positive = 2.0  # a kill loses at most this much video
    # ffv1: lossless, 7 ms a frame of 576 × 740 here; mjpg: JPEG at `video_quality`, a fifth of
    # that and half the size at 95 (RMS error 1.8 grey levels, under the sensor's noise)
    video_codec: Literal["ffv1", "mjpg"] = "ffv1"
    video_quality: Annotated[int, Field(ge=50, le=100)] = 95  # mjpg
    # video the writer may hold back while the disk or the encoder falls behind the camera;
    # beyond it a frame's image is dropped (its telemetry row kept, the count in run.json)
    video_backlog_s: Annotated[float, Field(gt=0, le=60)] = 2.0
    # below this, a run ends in FAULT (checked once a second); at start-up: read-only
    min_free_disk_mb: Annotated[float, Field(ge=0)] = 50.0
    # what clients are shown, whatever the camera's rate: video frames (each JPEG-encoded once
    # for all) and, by default, telemetry snapshots per second; recording keeps every frame
    display_fps: Annotated[float, Field(ge=1, le=240)] = 30.0
    # HTTPS and WSS with this certificate (PEM, with its chain) and its key; `helixlab serve
    # --tls-cert/--tls-key` give them too. Needed on any address but loopback, unless…
    tls_certfile: Path | None = None
    tls_keyfile: Path | None = None
    # … a reverse proxy that terminates TLS is in front, at this address: its X-Forwarded-For
    # and -Proto headers are believed from it alone (`app/api_process/transport.py`)
    trusted_proxy: Annotated[
        str,
        Field(default="", max_length=200, pattern=r"^[0-9A-Fa-f.:/, ]*$"),
        AfterValidator(_proxy_addresses),
    ] = ""


class LimitsConfig(Model):
    """Limits beyond each instrument's own (coil currents, DAQ range, RF input, transducer)."""

    field_max_mt: Positive = 10.0
    transducer_power_max_mw: Positive = 125.0  # manufacturer guidance
    transducer_impedance_ohm: Positive = 50.0


class RigConfig(Model):
    seed: int = 0
    time_step_ms: Positive = 2.0  # the twin's largest integration step
    coils: CoilsConfig = CoilsConfig()
    daq: DaqConfig = DaqConfig()
    generator: GeneratorConfig = GeneratorConfig()
    rf_amplifier: RfAmplifierConfig = RfAmplifierConfig()
    transducer: TransducerConfig = TransducerConfig()
    camera: CameraConfig = CameraConfig()
    swimmer: SwimmerConfig = SwimmerConfig()
    fluid: FluidConfig = FluidConfig()
    channel: ChannelConfig = ChannelConfig()
    limits: LimitsConfig = LimitsConfig()
    drive: DriveConfig = DriveConfig()
    control: ControlConfig = ControlConfig()
    vision: VisionConfig = VisionConfig()
    acoustic: AcousticConfig = AcousticConfig()
    engine: EngineConfig = EngineConfig()
    server: ServerConfig = ServerConfig()
    supervisor: SupervisorConfig = SupervisorConfig()

    @model_validator(mode="after")
    def _regions_fit_the_image(self) -> RigConfig:
        c = self.camera
        for name, (x, y, w, h) in (("roi_xy", c.roi_xy), ("roi_xz", c.roi_xz)):
            if x < 0 or y < 0 or w < 1 or h < 1 or x + w > c.width_px or y + h > c.height_px:
                size = f"{c.width_px}×{c.height_px}"
                raise ValueError(f"camera.{name} {[x, y, w, h]} does not fit the {size} image")
        return self

    @model_validator(mode="after")
    def _the_gate_fits_its_wiring(self) -> RigConfig:
        g, c = self.generator, self.coils
        if not g.gate_line:
            return self
        if c.simulated and c.backend == "model":
            raise ValueError(
                "generator.gate_line is a line of the coils' DAQ device: the coils must be on a "
                'card (simulated = false, or backend = "daqmx-grpc")'
            )
        if g.gate_line in (c.enable_line, *c.ready_lines.values()):
            raise ValueError(f"generator.gate_line {g.gate_line} is already the coils' line")
        return self

    @model_validator(mode="after")
    def _a_line_for_each_amplifier(self) -> RigConfig:
        c = self.coils
        ready = list(c.ready_lines.values())
        if len(set(ready)) != len(ready) or c.enable_line in ready:
            raise ValueError(
                "each amplifier's Ready needs a line of its own, not Enable's: wired together "
                f"the healthy ones hide a trip ({c.ready_lines}, Enable {c.enable_line!r})"
            )
        return self


MAX_PROBLEMS_SAID = 10
MAX_PATH_CHARS = 80


def problems(error: ValidationError, whole: str = "") -> str:
    """A validation error in one line: each field's dotted path and what is wrong with it
    (`whole` names a problem with the thing itself). Bounded: the first few problems, each
    path cut short — a text of 40 000 unknown tables is not echoed back whole."""
    said = []
    for e in error.errors()[:MAX_PROBLEMS_SAID]:
        path = ".".join(str(p) for p in e["loc"]) or whole
        if len(path) > MAX_PATH_CHARS:
            path = path[: MAX_PATH_CHARS - 1] + "…"
        said.append(f"{path}: {e['msg']}")
    more = error.error_count() - len(said)
    return "; ".join(said) + (f"; and {more} more" if more > 0 else "")


def load_config(path: Path | None = None) -> RigConfig:
    """The configuration in `path` (a file, or the name of a rig preset: `app.presets`), or the
    simulated rig's defaults without one."""
    if path is None:
        return RigConfig()
    from app.presets import resolved

    path = resolved(path, "rigs")
    try:
        data = tomllib.loads(path.read_text())
    except OSError as error:
        raise ValueError(f"cannot read the configuration {path}: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path} is not valid TOML: {error}") from None
    try:
        return RigConfig.model_validate(data)
    except ValidationError as error:
        raise ValueError(f"{path}: {problems(error, 'configuration')}") from None
