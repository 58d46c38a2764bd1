"""What every instrument is, real or simulated: three protocols and the values they exchange.

A driver never knows whether a real instrument or a simulated one is on the other side; the
rig assembly chooses. Every instrument failure reaches the caller as an `InstrumentError`
(`InstrumentTimeoutError`, `InstrumentDisconnectedError`), with the vendor's exception as its cause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

TAU = 2.0 * math.pi
PixelT = TypeVar("PixelT", bound=np.generic)


class InstrumentError(RuntimeError):
    """An instrument refused, failed or reported an error; the message says which and why."""


class InstrumentTimeoutError(InstrumentError):
    """The instrument did not answer in time."""


class InstrumentDisconnectedError(InstrumentError):
    """The instrument is gone (unplugged, powered off, connection closed)."""


# --- coil output -------------------------------------------------------------------------


@dataclass(frozen=True)
class AxisSine:
    """One analog output: amplitude_v · sin(carrier + phase_rad) + offset_v, in DAQ volts."""

    amplitude_v: float = 0.0
    frequency_hz: float = 0.0
    phase_rad: float = 0.0
    offset_v: float = 0.0

    @property
    def peak_v(self) -> float:
        return abs(self.offset_v) + abs(self.amplitude_v)

    def scaled(self, factor: float) -> AxisSine:
        return AxisSine(
            self.amplitude_v * factor, self.frequency_hz, self.phase_rad, self.offset_v * factor
        )


def _zero() -> AxisSine:
    return AxisSine()


@dataclass(frozen=True)
class CoilWaveform:
    """The three outputs that drive the x, y and z coil pairs' amplifiers."""

    x: AxisSine = field(default_factory=_zero)
    y: AxisSine = field(default_factory=_zero)
    z: AxisSine = field(default_factory=_zero)

    @property
    def axes(self) -> tuple[AxisSine, AxisSine, AxisSine]:
        return (self.x, self.y, self.z)

    def scaled(self, factor: float) -> CoilWaveform:
        return CoilWaveform(*(axis.scaled(factor) for axis in self.axes))

    @property
    def is_zero(self) -> bool:
        return all(axis.peak_v == 0.0 for axis in self.axes)

    def check_range(self, range_v: float) -> None:
        """Refuse outputs beyond the device's range (what a DAQ would refuse to write)."""
        for name, axis in zip("xyz", self.axes, strict=True):
            if axis.peak_v > range_v:
                raise ValueError(
                    f"{name}: {axis.peak_v:.6g} V peak exceeds the DAQ's ±{range_v} V range"
                )


def coil_output_stopped(cause: BaseException) -> InstrumentError:
    """The error every coil output raises once its device has failed."""
    error = InstrumentError(f"the coil output stopped: {cause}; outputs were set to 0 V")
    error.__cause__ = cause
    return error


class PhaseContinuousSines:
    """The three outputs in time, each `amplitude sin(carrier + phase_rad) + offset`.

    Two rules. Carriers never jump: an update changes amplitude, frequency, phase offset and
    DC offset from its start time on, and each running carrier continues from where it was,
    so a rotating field keeps turning smoothly through any number of updates. And axes that
    share a frequency share one carrier, so their relative phase is exactly the difference of
    their `phase_rad` — whatever the history (an idle axis that joins a rotation takes the
    running axes' carrier).
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._waveform = CoilWaveform()
        self._since_s = start_s
        self._carrier_rad = np.zeros(3)  # at `_since_s`

    @property
    def waveform(self) -> CoilWaveform:
        return self._waveform

    def carrier_rad(self, at_s: float) -> NDArray[np.float64]:
        """Each axis's carrier phase at `at_s` (not before the last update)."""
        if at_s < self._since_s:
            raise ValueError(f"{at_s} s is before the last update at {self._since_s} s")
        omega = TAU * np.array([a.frequency_hz for a in self._waveform.axes])
        result: NDArray[np.float64] = np.mod(
            self._carrier_rad + omega * (at_s - self._since_s), TAU
        )
        return result

    def update(self, waveform: CoilWaveform, at_s: float) -> None:
        carrier = self.carrier_rad(at_s)
        running = [a.amplitude_v != 0.0 for a in self._waveform.axes]
        frequencies = [a.frequency_hz for a in waveform.axes]
        for k, frequency in enumerate(frequencies):
            group = [j for j, f in enumerate(frequencies) if f == frequency]
            leader = next((j for j in group if running[j]), group[0])
            carrier[k] = carrier[leader]
        self._carrier_rad = carrier
        self._waveform = waveform
        self._since_s = at_s

    def sample(self, times_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Output volts (3, n) at `times_s`, none before the last update."""
        times = np.asarray(times_s, dtype=float)
        if times.size and times.min() < self._since_s:
            raise ValueError("cannot sample before the last update")
        axes = self._waveform.axes
        omega = TAU * np.array([a.frequency_hz for a in axes])[:, None]
        phase = self._carrier_rad[:, None] + np.array([a.phase_rad for a in axes])[:, None]
        amplitude = np.array([a.amplitude_v for a in axes])[:, None]
        offset = np.array([a.offset_v for a in axes])[:, None]
        result: NDArray[np.float64] = (
            amplitude * np.sin(omega * (times - self._since_s) + phase) + offset
        )
        return result


class CoilOutput(Protocol):
    """Three hardware-timed analog outputs feeding the coil amplifiers."""

    @property
    def update_latency_s(self) -> float:
        """Longest time from `apply` until the new waveform is at the outputs."""
        ...

    @property
    def waveform(self) -> CoilWaveform:
        """The waveform most recently applied (in force, or about to be)."""
        ...

    def start(self) -> None:
        """Begin generating (zeros until a waveform is applied)."""
        ...

    def apply(self, waveform: CoilWaveform) -> None:
        """Switch to `waveform`, phase-continuously, within `update_latency_s`."""
        ...

    def zero(self) -> None:
        """Ramp every output to zero and hold it there, still generating."""
        ...

    def stop(self) -> None:
        """Ramp to zero, write zeros and release the device. Safe to call twice."""
        ...

    def check(self) -> None:
        """Raise InstrumentError if the output has stopped by itself (a device fault); else
        nothing, and nothing changes: how a loop that writes nothing still watches it."""
        ...

    def keepalive(self) -> None:
        """The engine has stepped and needs nothing else of the output: what resets the
        output's dead-man (as `apply`, `zero` and `check` do). Raises the output's fault,
        if any, as `check` does; cheap: no I/O to the device."""
        ...

    def gate_ultrasound(self, passing: bool) -> None:
        """The ultrasound's gate, a line of the coils' card where one is wired (else nothing):
        RF reaches the amplifier only while it passes, and the card's watchdog closes it
        with Enable. Closed at the start; the engine opens it only for ACOUSTIC."""
        ...

    def bring_up(self) -> CoilBringUp:
        """What the started output set up, as the device reports it (for `check-rig`)."""
        ...


@dataclass(frozen=True)
class CoilBringUp:
    """A started coil output's stream, as the device made it."""

    path: str  # what the samples go through ("NI-DAQmx, Dev1", "simulated model", …)
    device: str  # what the device says it is ("PCIe-6738"; the model's name)
    rate_hz_asked: float
    rate_hz: float  # the sample clock's rate, read back
    host_buffer_samples: int  # per channel
    onboard_fifo_samples: int | None  # per channel; None where there is none
    lead_samples: int
    chunk_samples: int
    update_latency_s: float
    enable_line: str  # "" not wired
    watchdog_armed: bool
    ready_line: str  # the amplifiers' Ready output, read at every check; "" not wired
    gate_line: str = ""  # the ultrasound's gate, held with Enable; "" not wired
    # what the card does by itself to the set-points, as tried at start: "" where not tried
    # (no card), else "0 V" or why not ("not supported by the PCIe-6738: ...")
    idle_output: str = ""  # when the stream stops: AO idle output behaviour 0 V
    watchdog_expiry_output: str = ""  # when the watchdog expires: AO expiration states 0 V


# --- function generator -----------------------------------------------------------------

TriggerSource = Literal["IMM", "EXT", "BUS"]


@dataclass(frozen=True)
class BurstSettings:
    """Triggered burst mode: `cycles` periods of the carrier, `rate_hz` bursts per second."""

    cycles: int
    rate_hz: float
    phase_deg: float = 0.0
    trigger_source: TriggerSource = "IMM"

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class GeneratorSettings:
    """A sine generator's complete output state, amplitude as Vpp into its 50 Ω load."""

    frequency_hz: float
    amplitude_vpp: float
    offset_v: float = 0.0
    burst: BurstSettings | None = None
    output_on: bool = False

    @property
    def duty(self) -> float:
        """Fraction of time the carrier is on: cycles × burst rate / frequency, 1 if continuous."""
        if self.burst is None:
            return 1.0
        return self.burst.cycles * self.burst.rate_hz / self.frequency_hz

    def matches(self, other: GeneratorSettings, rel_tol: float = 1e-6) -> bool:
        """The same output state, numbers equal to `rel_tol` (what an instrument reads back)."""

        def near(x: float, y: float) -> bool:
            return math.isclose(x, y, rel_tol=rel_tol, abs_tol=1e-12)

        a, b = self, other
        if a.output_on != b.output_on or (a.burst is None) != (b.burst is None):
            return False
        scalars = near(a.frequency_hz, b.frequency_hz) and near(a.amplitude_vpp, b.amplitude_vpp)
        scalars = scalars and near(a.offset_v, b.offset_v)
        if a.burst is None or b.burst is None:
            return scalars
        return (
            scalars
            and a.burst.cycles == b.burst.cycles
            and near(a.burst.rate_hz, b.burst.rate_hz)
            and near(a.burst.phase_deg, b.burst.phase_deg)
            and a.burst.trigger_source == b.burst.trigger_source
        )


class FunctionGenerator(Protocol):
    @property
    def identity(self) -> str:
        """What it answered to *IDN?."""
        ...

    def apply(self, settings: GeneratorSettings) -> GeneratorSettings:
        """Make `settings` the generator's state; return what it reads back."""
        ...

    def read_settings(self) -> GeneratorSettings: ...

    def output_off(self) -> None:
        """Switch the output off. Always allowed, never refused."""
        ...

    def error_queue(self) -> list[str]:
        """The instrument's error queue, drained."""
        ...

    def close(self) -> None: ...


# --- camera ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Frame:
    """One image: its number since the camera opened, its time, and 8-bit grey pixels."""

    number: int
    timestamp_s: float
    image: NDArray[np.uint8]


@dataclass(frozen=True)
class Region:
    """A pixel rectangle of the image (0-based: column x, row y, then width and height)."""

    x: int
    y: int
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.x < 0 or self.y < 0 or self.width < 1 or self.height < 1:
            raise ValueError(f"a region needs x, y ≥ 0 and a positive size, got {self}")

    def crop(self, image: NDArray[PixelT]) -> NDArray[PixelT]:
        """The region of an image, as a view (writing to it writes to the image)."""
        return image[self.y : self.y + self.height, self.x : self.x + self.width]


@dataclass(frozen=True)
class CameraSettings:
    """What the camera accepted (read back after opening); `fps` is the rate it will run at
    (an exposure longer than the frame period, a slow link, cap what was asked)."""

    width_px: int
    height_px: int
    fps: float
    exposure_us: float | None = None  # None: not known (a webcam, a file)
    gain_db: float | None = None


def check_frame_rate(asked_fps: float, resulting_fps: float, exposure_us: float | None) -> None:
    """InstrumentError when the camera would run slower than asked: the loop's gains, the
    recording and the velocities all assume the configured rate."""
    if resulting_fps < 0.99 * asked_fps:
        why = "" if exposure_us is None else f" with an exposure of {exposure_us:g} µs"
        raise InstrumentError(
            f"the camera runs at {resulting_fps:.4g} fps{why}, not the {asked_fps:g} fps "
            "configured: shorten the exposure, or lower [camera] fps"
        )


class Camera(Protocol):
    # frames it holds for a reader that is late: a stall shorter than these loses none
    buffered_frames: int

    def open(self) -> CameraSettings: ...

    def grab(self, timeout_s: float = 1.0) -> Frame:
        """The next frame; `InstrumentTimeoutError` if none arrives in time."""
        ...

    def frames_waiting(self) -> int:
        """Frames captured and not yet grabbed, all newer than the one grabbed last: after a
        stall, the loop records them but steers only on the newest."""
        ...

    def close(self) -> None: ...
