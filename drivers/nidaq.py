"""Coil output on an NI DAQ through the official `nidaqmx` package.

One task, three analog output channels (±10 V) feeding the coil amplifiers' set-point inputs,
hardware-timed and continuous, with regeneration off: a background thread computes short
chunks of the three sines and writes them as the device consumes them. (The rig runs this
output in a process of its own, `drivers.nidaq_streamer`, so that the thread has a GIL to
itself.)

How far ahead of the output the samples are is set by the writer, not left to the buffers:
with regeneration off a card moves samples from the host buffer into its onboard FIFO whenever
the FIFO is less than full (NI's default data transfer condition), so a blocking write alone
would keep host buffer + FIFO ahead — on an X Series card thousands of samples, many camera
frames. The writer reads the samples generated (`total_samp_per_chan_generated`) and writes the
next chunk only once at most `lead` samples are left unplayed, so a new waveform reaches the
outputs within `lead + chunk` samples wherever they wait: the reported `update_latency_s`. The
host buffer is sized explicitly (lead + chunk) and the sample rate the card's clock divider
actually made is read back and used.

`zero()` and `stop()` ramp the outputs down; `stop()` waits until the card has generated the
ramp's last sample (zeros keep streaming behind it, so the card never runs dry), then stops the
task; it and every error path end with an on-demand write of 0 V to all three channels, so the
coils are never left driven.

Where the amplifiers' Enable input is wired to a digital line, it is high only while the output
streams; a DAQmx watchdog timer (where the card has one) drives it low by itself if the program
stops, whatever stopped it. The timer is fed only on proof that the whole chain lives: the
engine has asked something of the output (a waveform, or `keepalive` on a step that changed
nothing) within `deadman_s` of the card's own time, *and* the card has generated samples since
the last reset. An engine that falls silent for longer trips the output's dead-man: the
outputs ramp to 0 V, Enable drops, and the output is failed (the engine's next call raises);
a frozen streamer or a stopped sample clock proves nothing, and the card's timer expires. A
timer that expired or a reset that failed is a fault of the coil output (`check()` raises it,
as it raises a stopped stream): the amplifiers are disabled, and the engine must not steer on.

Where the amplifiers' Ready outputs are wired, each to a digital input of its own, they are
read once Enable is high and the amplifiers have settled (`ready_settle_s`), then at every
`check()`: the Maxon ADS 50/5 opens its open-collector Ready on over-current or
over-temperature (its operating instructions, §5.2.3), latched until it is re-enabled, and its
outputs are then off whatever the set-points say. A trip names its amplifier.
"""

from __future__ import annotations

import contextlib
import functools
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import nidaqmx
import nidaqmx.errors
import nidaqmx.system
import numpy as np
from nidaqmx.constants import (
    AcquisitionType,
    AOIdleOutputBehavior,
    Level,
    RegenerationMode,
    WatchdogAOExpirState,
)
from nidaqmx.error_codes import DAQmxErrors
from nidaqmx.stream_readers import DigitalMultiChannelReader
from nidaqmx.stream_writers import AnalogMultiChannelWriter
from nidaqmx.system.watchdog import AOExpirationState, DOExpirationState, WatchdogTask
from numpy.typing import NDArray

from drivers.base import (
    CoilBringUp,
    CoilWaveform,
    InstrumentError,
    PhaseContinuousSines,
    coil_output_stopped,
)

INSTALL_HINT = (
    "NI-DAQmx is not installed on this computer. Install NI's NI-DAQmx driver to drive the "
    "coils, or set `simulated = true` under [coils] in the configuration to use the simulated "
    "coil output."
)


def grpc_session(address: str) -> tuple[nidaqmx.GrpcSessionOptions, Callable[[], None]]:
    """nidaqmx's session options for an NI gRPC Device Server at `address` ("host:port"), and
    the closer of their channel. Large writes need a raised message limit."""
    import grpc  # nidaqmx's `grpc` extra

    limit = 256 * 1024 * 1024
    channel = grpc.insecure_channel(
        address,
        options=[
            ("grpc.max_send_message_length", limit),
            ("grpc.max_receive_message_length", limit),
        ],
    )
    return nidaqmx.GrpcSessionOptions(channel, ""), channel.close  # "": a session per task


def grpc_task_factory(address: str) -> tuple[Callable[[], Any], Callable[[], None]]:
    """Tasks on an NI gRPC Device Server at `address`, and the closer of their channel."""
    options, close = grpc_session(address)
    return functools.partial(nidaqmx.Task, grpc_options=options), close


def _write_on_demand(
    task_factory: Callable[[], Any], add_channels: Callable[[Any], object], data: Any
) -> None:
    """`data` written now from a fresh task with the channels `add_channels` gives it, then
    the task closed (nidaqmx's errors raised: a caller that can do nothing more suppresses)."""
    task = task_factory()
    try:
        add_channels(task)
        task.write(data, auto_start=True)
    finally:
        with contextlib.suppress(nidaqmx.errors.Error):
            task.close()


def write_zero_volts(
    task_factory: Callable[[], Any], physical_channels: Sequence[str], range_v: float
) -> None:
    """0 V on every channel now."""

    def add(task: Any) -> None:
        for channel in physical_channels:
            task.ao_channels.add_ao_voltage_chan(channel, min_val=-range_v, max_val=range_v)

    _write_on_demand(task_factory, add, [0.0] * len(physical_channels))


def write_lines(task_factory: Callable[[], Any], lines: Sequence[str], level: bool) -> None:
    """Digital lines set now, together (one write)."""

    def add(task: Any) -> None:
        for line in lines:
            task.do_channels.add_do_chan(line)

    _write_on_demand(task_factory, add, level if len(lines) == 1 else [level] * len(lines))


def reset_device(device: str, grpc_options: nidaqmx.GrpcSessionOptions | None = None) -> None:
    """Abort every task on the device and return its outputs to 0 V (DAQmx Reset Device)."""
    nidaqmx.system.Device(device, grpc_options=grpc_options).reset_device()


def make_safe_on_demand(
    task_factory: Callable[[], Any],
    device: str,
    lines: Sequence[str],
    channels: Sequence[str],
    range_v: float,
    grpc_options: nidaqmx.GrpcSessionOptions | None = None,
) -> str:
    """From fresh tasks, in the order that matters: the lines low first (the amplifiers
    disabled and the ultrasound gated off, whatever the set-points: one write), then 0 V on
    the channels; each tried whatever the other did. Where a fresh task cannot write (a gRPC
    device server keeps a killed client's task, its channels reserved), the device is reset
    (every task aborted, outputs at 0 V, lines no longer driven). What was done, in words;
    ValueError if the connection to a device server is closed. (A reset alone is not enough:
    NI's AO Series cards keep generating the voltage last set through a reset, so 0 V is
    written again after it.)"""
    done, failed = [], []
    if lines:
        try:
            write_lines(task_factory, lines, False)
            done.append(f"lines low ({', '.join(lines)}: Enable, the gate)")
        except nidaqmx.errors.Error as error:
            if _expired(error):
                done.append(f"lines low already (the card's watchdog expired: {', '.join(lines)})")
            else:
                failed.append(str(error).splitlines()[0])
    try:
        write_zero_volts(task_factory, channels, range_v)
        done.append(f"0 V written on {', '.join(channels)}")
    except nidaqmx.errors.Error as error:
        if _expired(error):  # the card's watchdog holds them at their expiration state, 0 V
            done.append(f"0 V already (the card's watchdog expired: {', '.join(channels)})")
        else:
            failed.append(str(error).splitlines()[0])
    if not failed:
        return ", then ".join(done)
    try:
        reset_device(device, grpc_options)
        write_zero_volts(task_factory, channels, range_v)
    except nidaqmx.errors.Error as error:
        return f"COULD NOT make {device} safe: {failed[0]}; reset, then 0 V: {error}"
    return (
        f"{device} reset (its lines no longer driven: lines low through the wiring's "
        f"pull-downs), then 0 V written (a fresh task could not write before: {failed[0]})"
    )


def _expired(error: nidaqmx.errors.Error) -> bool:
    """A write refused because the card's watchdog holds the channel at its expiry state."""
    return bool(
        getattr(error, "error_code", None) == DAQmxErrors.WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED
    )


class EnableLine:
    """The amplifiers' Enable input on a digital line (and the ultrasound's gate, where wired,
    on another: high only while Enable is and the engine opens it, dropped with Enable), with a
    watchdog timer that drops them when it is not reset within `timeout_s` (cards without one:
    the lines alone, `watchdog` False).

    The timer is reset from a thread of its own, and only after a new proof that the chain
    lives (`proved`): the stream's path stays one RPC per chunk, and a chain that stops proving
    lets the timer expire within `timeout_s` of its last proof, plus one poll (a tenth)."""

    def __init__(
        self,
        enable: str,
        gate: str,
        task_factory: Callable[[], Any],
        watchdog_factory: Callable[..., Any],
        timeout_s: float,
    ) -> None:
        self.lines = tuple(line for line in (enable, gate) if line)
        self.gate = gate
        self.line = ", ".join(self.lines)  # in words
        self.timeout_s = timeout_s
        self._task_factory = task_factory
        self._watchdog_factory = watchdog_factory
        self._task: Any = None
        self._watchdog: Any = None
        self._proofs = 0  # proofs that the chain lives, counted by the stream
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.watchdog = False
        self.lapsed: str | None = None  # why the timer could no longer be reset
        self.expiry_output = ""  # what the timer does to the set-points: "0 V", or why not

    def enable(self, ao_channels: Sequence[str] = ()) -> None:
        """The lines' task made, the watchdog armed (the lines low on expiry, and where the
        card's watchdog covers analog outputs `ao_channels` at 0 V too), then the lines high (a
        crash in between leaves them low)."""
        self._task = self._task_factory()
        for line in self.lines:
            self._task.do_channels.add_do_chan(line)
        try:
            device = self.lines[0].split("/")[0]
            watchdog = self._watchdog_factory(device, timeout=self.timeout_s)
        except nidaqmx.errors.DaqError as error:
            if error.error_code != DAQmxErrors.WATCHDOG_TIMER_NOT_SUPPORTED:
                raise
        else:
            self._watchdog = watchdog
            watchdog.cfg_watchdog_do_expir_states(
                [DOExpirationState(line, Level.LOW) for line in self.lines]
            )
            self.expiry_output = tried(
                lambda: watchdog.cfg_watchdog_ao_expir_states(
                    [AOExpirationState(c, 0.0, WatchdogAOExpirState.VOLTAGE) for c in ao_channels]
                )
            )
            watchdog.start()
            self.watchdog = True
            self._stop.clear()
            self._thread = threading.Thread(target=self._reset, name="watchdog", daemon=True)
            self._thread.start()
        self._task.write(self._levels(True), auto_start=True)

    def gate_ultrasound(self, passing: bool) -> None:
        """The gate line to `passing`, Enable held high (one on-demand write)."""
        if not self.gate or self._task is None:
            return
        self._task.write(self._levels(True, passing), auto_start=True)

    def _levels(self, level: bool, gate: bool = False) -> bool | list[bool]:
        """One sample for every line, Enable at `level` and the gate at `gate` and `level`
        (nidaqmx takes a scalar for one channel, a list for more)."""
        levels = [level and gate if line == self.gate else level for line in self.lines]
        return levels[0] if len(levels) == 1 else levels

    def proved(self) -> None:
        """The chain lives: the card generated samples since the last proof, and the engine
        spoke within its dead-man (called by the stream; no I/O)."""
        self._proofs += 1

    def _reset(self) -> None:
        """Every tenth of the timeout, if a proof came since the last reset; else not, so that
        the timer expires `timeout_s` after the last reset (the line drops; the card's
        `expired` is what `check` reads). A reset that fails is kept for `check`."""
        reset_at = self._proofs
        while not self._stop.wait(self.timeout_s / 10):
            if self._proofs == reset_at:
                continue
            reset_at = self._proofs
            try:
                self._watchdog.reset_timer()
            except nidaqmx.errors.Error as error:
                self.lapsed = f"the watchdog timer on {self.line} could not be reset: {error}"
                return

    def check(self) -> None:
        """InstrumentError if the Enable line is (or is about to be) low while streaming."""
        if self.lapsed is not None:
            raise InstrumentError(self.lapsed)
        if self._watchdog is not None and self._watchdog.expired:
            raise InstrumentError(
                f"the watchdog timer on {self.line} expired: the lines are low (the amplifiers "
                "disabled, the ultrasound gated off where its gate is wired)"
            )

    def disable(self) -> None:
        """Line low, then the watchdog ended (each tried whatever the other did)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2 * self.timeout_s + 1.0)
        task, self._task = self._task, None
        watchdog, self._watchdog = self._watchdog, None
        if task is not None:
            with contextlib.suppress(nidaqmx.errors.Error, ValueError):  # expired: already low
                task.write(self._levels(False), auto_start=True)
            with contextlib.suppress(nidaqmx.errors.Error, ValueError):
                task.close()
        if watchdog is not None:
            with contextlib.suppress(nidaqmx.errors.Error, ValueError):
                watchdog.close()


def tried(configure: Callable[[], None]) -> str:
    """ "0 V" if the card took a setting that puts its outputs at 0 V by itself, else why not
    (the card has no such property: not every model has them, and the driver asks rather than
    assumes)."""
    try:
        configure()
    except nidaqmx.errors.DaqError as error:
        return f"not supported: {str(error).splitlines()[0]} (error {error.error_code})"
    return "0 V"


class StreamStalledError(Exception):
    """The card stopped generating while the stream waited on it."""


class EngineSilentError(Exception):
    """The engine asked nothing of the output for longer than its dead-man."""


class ReadyLines:
    """The amplifiers' Ready outputs, one digital input line each (axis → physical line), read
    together on demand. `active_low`: ready while the line is low (the ADS 50/5's open
    collector, switched to ground while it has no fault; a trip, or a pulled cable, lets the
    wiring's pull-up take it high)."""

    def __init__(
        self, lines: dict[str, str], active_low: bool, task_factory: Callable[[], Any]
    ) -> None:
        self.lines = dict(lines)
        self.active_low = active_low
        self.line = ", ".join(self.lines.values())  # in words
        self.trips = dict.fromkeys(self.lines, 0)  # trips seen, by amplifier
        self._tripped: set[str] = set()
        self._task_factory = task_factory
        self._task: Any = None
        self._reader: Any = None

    def open(self) -> None:
        self._task = self._task_factory()
        for line in self.lines.values():
            self._task.di_channels.add_di_chan(line)
        self._reader = DigitalMultiChannelReader(self._task.in_stream)
        self._reader.verify_array_shape = False  # one sample per line, as many as it has

    def check(self) -> None:
        """InstrumentError naming each tripped amplifier (each trip counted once)."""
        levels = np.zeros(len(self.lines), dtype=bool)
        self._reader.read_one_sample_one_line(levels, timeout=1.0)
        tripped = [
            axis for axis, level in zip(self.lines, levels, strict=True) if level == self.active_low
        ]
        for axis in set(tripped) - self._tripped:
            self.trips[axis] += 1
        self._tripped = set(tripped)
        if tripped:
            said = ", ".join(f"{axis} ({self.lines[axis]})" for axis in tripped)
            sense = "high" if self.active_low else "low"
            raise InstrumentError(
                f"the Ready output of the {said} amplifier{'s' if len(tripped) > 1 else ''} "
                f"is {sense}: a latched over-current or over-temperature trip, or its cable "
                "pulled; it drives nothing until re-enabled (the coil output restarted), once "
                "the cause is found"
            )

    def close(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            with contextlib.suppress(nidaqmx.errors.Error, ValueError):
                task.close()


class NidaqCoilOutput:
    def __init__(
        self,
        device: str = "Dev1",
        channels: Sequence[str] = ("ao0", "ao1", "ao2"),
        *,
        rate_hz: float = 20_000.0,
        chunk_s: float = 0.002,
        lead_s: float = 0.030,
        ramp_s: float = 0.05,
        range_v: float = 10.0,
        grpc_options: nidaqmx.GrpcSessionOptions | None = None,
        task_factory: Callable[[], Any] | None = None,
        writer_factory: Callable[..., Any] = AnalogMultiChannelWriter,
        after_write: Callable[[], None] = lambda: None,
        enable_line: str = "",
        watchdog_timeout_s: float = 0.5,
        watchdog_factory: Callable[..., Any] | None = None,
        ready_lines: dict[str, str] | None = None,
        deadman_s: float = 0.25,
        gate_line: str = "",
        ready_active_low: bool = True,
        ready_settle_s: float = 0.1,
    ) -> None:
        """Tasks through `grpc_options` (an NI gRPC Device Server), else the local driver;
        the factories, when given, make them instead (tests). `deadman_s`: the longest the
        engine may ask nothing, in the card's time, once it has asked something."""
        if len(channels) != 3:
            raise ValueError(f"the coil output needs three channels, got {list(channels)}")
        self.physical_channels = [f"{device}/{c}" for c in channels]
        through = " through a gRPC device server" if grpc_options else ""
        self.path = f"NI-DAQmx, {device}{through}"
        self._device = functools.partial(nidaqmx.system.Device, device, grpc_options=grpc_options)
        self.rate_hz_asked = rate_hz
        self.rate_hz = rate_hz  # as asked; once started, as the card's clock made it
        self.chunk_samples = max(2, round(chunk_s * rate_hz))
        self.lead_samples = max(self.chunk_samples, round(lead_s * rate_hz))
        self.onboard_samples: int | None = None  # the card's FIFO, per channel, once started
        self.ramp_s = ramp_s
        self.ramp_samples = max(1, round(ramp_s * rate_hz))
        self.range_v = range_v
        self.deadman_samples = max(1, round(deadman_s * rate_hz))
        task_factory = task_factory or functools.partial(nidaqmx.Task, grpc_options=grpc_options)
        watchdog_factory = watchdog_factory or functools.partial(
            WatchdogTask, grpc_options=grpc_options
        )
        self._task_factory = task_factory
        self._writer_factory = writer_factory
        self._after_write = after_write  # a heartbeat: each chunk reached the device
        self.gate_line = f"{device}/{gate_line}" if gate_line else ""
        self.enable_line = (
            EnableLine(
                f"{device}/{enable_line}" if enable_line else "", self.gate_line, task_factory,
                watchdog_factory, watchdog_timeout_s,
            )
            if enable_line or gate_line
            else None
        )  # fmt: skip
        ready = {axis: f"{device}/{line}" for axis, line in (ready_lines or {}).items()}
        self.ready_lines = ReadyLines(ready, ready_active_low, task_factory) if ready else None
        self.ready_settle_s = ready_settle_s
        self._lock = threading.Lock()
        self._sines = PhaseContinuousSines()
        self._requested = CoilWaveform()
        self._ramp_start_sample: int | None = None
        self._next_sample = 0  # samples per channel computed (and written)
        self._task: Any = None
        self._writer: Any = None
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._fault: BaseException | None = None
        self._generated_seen = 0  # the card's generated samples, as last read
        self._proved_generated = 0  # ... when the chain was last proved alive
        self._engine_generated: int | None = None  # ... when the engine last spoke (None: not yet)
        self._deadman_end: int | None = None  # tripped: the sample by which the ramp has played
        self.idle_output = ""  # what the card holds once the stream stops, as tried at start

    @property
    def buffer_samples(self) -> int:
        """The host buffer, per channel: the lead and the chunk written on top of it."""
        return self.lead_samples + self.chunk_samples

    @property
    def update_latency_s(self) -> float:
        """How late a new waveform can reach the outputs: the samples left unplayed when the
        next chunk is written, and that chunk."""
        return (self.lead_samples + self.chunk_samples) / self.rate_hz

    @property
    def waveform(self) -> CoilWaveform:
        with self._lock:
            return self._requested

    # --- lifecycle -------------------------------------------------------------------------

    def start(self) -> None:
        """0 V on demand first (whatever an earlier program left on the outputs: Enable is
        raised only onto zero set-points), then the stream's task, its lead of zeros, Enable
        (and the gate), and the clock."""
        try:
            write_zero_volts(self._task_factory, self.physical_channels, self.range_v)
            task = self._task_factory()
        except nidaqmx.errors.DaqNotFoundError as error:
            raise InstrumentError(INSTALL_HINT) from error
        except nidaqmx.errors.Error as error:
            raise InstrumentError(f"cannot create the DAQ task: {error}") from error
        self._task = task
        try:
            for channel in self.physical_channels:
                task.ao_channels.add_ao_voltage_chan(
                    channel, min_val=-self.range_v, max_val=self.range_v
                )
            task.timing.cfg_samp_clk_timing(
                self.rate_hz,
                sample_mode=AcquisitionType.CONTINUOUS,
                samps_per_chan=self.buffer_samples,
            )
            self.idle_output = tried(
                lambda: setattr(task.ao_channels.all, "ao_idle_output_behavior",
                                AOIdleOutputBehavior.ZERO_VOLTS)
            )  # fmt: skip
            self.rate_hz = task.timing.samp_clk_rate  # the divider's rate, not the one asked
            task.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
            task.out_stream.output_buf_size = self.buffer_samples
            self.onboard_samples = task.out_stream.output_onbrd_buf_size
            if self.ready_lines is not None:
                self.ready_lines.open()
            self._writer = self._writer_factory(task.out_stream, auto_start=False)
            while self._next_sample < self.lead_samples:  # the lead, before the clock starts
                self._writer.write_many_sample(self._next_chunk(), timeout=self._timeout_s)
            if self.enable_line is not None:  # before the clock: the set-points are still 0 V
                self.enable_line.enable(self.physical_channels)
            task.start()
        except nidaqmx.errors.Error as error:
            self._fail(error)
            raise InstrumentError(f"cannot start the coil output: {error}") from error
        self._running.set()
        self._thread = threading.Thread(target=self._stream, name="coil-output", daemon=True)
        self._thread.start()
        if self.ready_lines is not None:  # enabled, streaming zeros: ready once settled?
            time.sleep(self.ready_settle_s)
            try:
                self.ready_lines.check()
            except (InstrumentError, nidaqmx.errors.Error) as error:  # nothing left running
                self._running.clear()  # the stream ends before its task does
                self._thread.join(timeout=self._timeout_s + 1.0)
                self._fail(error)
                raise InstrumentError(f"the amplifiers are not ready: {error}") from error

    def apply(self, waveform: CoilWaveform) -> None:
        self.keepalive()
        waveform.check_range(self.range_v)
        with self._lock:
            self._requested = waveform
            self._ramp_start_sample = None

    def zero(self) -> None:
        """Ramp down from the waveform in force over `ramp_s`, then hold 0 V."""
        self.keepalive()
        self._ramp_down()

    def _ramp_down(self) -> None:
        with self._lock:
            if self._ramp_start_sample is None and not self._requested.is_zero:
                self._ramp_start_sample = self._next_sample
            self._requested = CoilWaveform()

    def keepalive(self) -> None:
        """The engine has stepped (it needed nothing else of the output): its dead-man is
        reset. The stream's fault, if any, is raised."""
        self._raise_fault()
        if self._deadman_end is not None:
            raise InstrumentError(
                "the coil output's dead-man tripped (the engine was silent too long): it is "
                "ramping to 0 V and stopping"
            )
        self._engine_generated = self._generated_seen

    def gate_ultrasound(self, passing: bool) -> None:
        self.keepalive()
        if self.enable_line is None:
            return
        try:
            self.enable_line.gate_ultrasound(passing)
        except (nidaqmx.errors.Error, ValueError) as error:  # expired: the card holds it low
            raise InstrumentError(f"cannot set the ultrasound's gate: {error}") from error

    def check(self) -> None:
        """The stream's fault, the Enable line's watchdog expired, or the amplifiers not
        ready."""
        self.keepalive()
        if self._task is None:
            return
        try:
            if self.enable_line is not None:
                self.enable_line.check()
            if self.ready_lines is not None:
                self.ready_lines.check()
        except nidaqmx.errors.Error as error:
            raise InstrumentError(f"cannot read the amplifiers' lines: {error}") from error

    def bring_up(self) -> CoilBringUp:
        line = self.enable_line
        try:
            product = str(self._device().product_type)
        except nidaqmx.errors.Error as error:
            raise InstrumentError(f"cannot read the DAQ device's type: {error}") from error
        return CoilBringUp(
            self.path, product, self.rate_hz_asked, self.rate_hz, self.buffer_samples,
            self.onboard_samples, self.lead_samples, self.chunk_samples, self.update_latency_s,
            "" if line is None else line.line, line is not None and line.watchdog,
            "" if self.ready_lines is None else self.ready_lines.line, self.gate_line,
            self.idle_output, "" if line is None else line.expiry_output,
        )  # fmt: skip

    def stop(self) -> None:
        """Ramp down, play the ramp out, then stop and write 0 V."""
        if self._task is None:
            return
        if self._thread is not None and self._fault is None:
            self._ramp_down()  # not `zero`: a stop is no word from the engine, nor refused
            self._wait_until_generated(self._wait_for_ramp())  # zeros stream behind it
            self._running.clear()
            self._thread.join(timeout=5 * self.update_latency_s + self.ramp_s + 1.0)
        self._shut_down()

    # --- streaming -------------------------------------------------------------------------

    @property
    def _timeout_s(self) -> float:
        return 10 * self.chunk_samples / self.rate_hz + 1.0

    def _generated(self) -> int:
        return int(self._task.out_stream.total_samp_per_chan_generated)

    def _wait_for_lead(self) -> None:
        """Until at most `lead_samples` written samples are left unplayed; `StreamStalledError` if
        the card generates nothing for the write timeout (its sample clock has stopped: a
        blocking writer would have timed out in its write, this one would wait for ever)."""
        progress = (self._generated(), time.monotonic())
        while self._running.is_set():
            generated = self._generated()
            self._prove_or_trip(generated)
            unplayed = self._next_sample - generated
            if unplayed <= self.lead_samples:
                return
            now_s = time.monotonic()
            if generated != progress[0]:
                progress = (generated, now_s)
            elif now_s - progress[1] > self._timeout_s:
                raise StreamStalledError(
                    f"the card generated no sample for {now_s - progress[1]:.1f} s with "
                    f"{unplayed} to play: its sample clock has stopped"
                )
            time.sleep((unplayed - self.lead_samples) / self.rate_hz)

    def _prove_or_trip(self, generated: int) -> None:
        """The card's count read: proof for the watchdog if it advanced while the engine
        speaks; past the engine's dead-man, the ramp to 0 V (once), and once it has played,
        `EngineSilentError`."""
        self._generated_seen = generated
        spoke = self._engine_generated
        tripped = self._deadman_end is not None  # for good: a late word does not undo it
        if tripped or (spoke is not None and generated - spoke > self.deadman_samples):
            if self._deadman_end is None:
                self._ramp_down()
                self._deadman_end = self._next_sample + self.ramp_samples + self.chunk_samples
            elif generated >= self._deadman_end:
                raise EngineSilentError(
                    f"the engine asked nothing of the coil output for longer than its "
                    f"dead-man ({self.deadman_samples / self.rate_hz * 1e3:.0f} ms): ramped "
                    "to 0 V, amplifiers disabled"
                )
            return
        if generated > self._proved_generated:
            self._proved_generated = generated
            if self.enable_line is not None:
                self.enable_line.proved()

    def _wait_until_generated(self, sample: int) -> None:
        """Until the card has generated `sample` (the stream keeps it fed meanwhile), or the
        stream has failed (and its task is gone: the zero write follows)."""
        task = self._task
        deadline = time.monotonic() + self.update_latency_s + 1.0
        with contextlib.suppress(nidaqmx.errors.Error):
            while time.monotonic() < deadline and self._task is task and self._fault is None:
                left = sample - int(task.out_stream.total_samp_per_chan_generated)
                if left <= 0:
                    return
                time.sleep(max(0.0005, left / self.rate_hz))

    def _stream(self) -> None:
        while self._running.is_set():
            try:
                self._wait_for_lead()
                self._writer.write_many_sample(self._next_chunk(), timeout=self._timeout_s)
            except (nidaqmx.errors.Error, StreamStalledError, EngineSilentError) as error:
                self._fail(error)
                return
            self._after_write()

    def _next_chunk(self) -> NDArray[np.float64]:
        """The next chunk of samples (3, n), with whatever waveform is requested now."""
        with self._lock:
            n0 = self._next_sample
            times = (n0 + np.arange(self.chunk_samples)) / self.rate_hz
            start_s = n0 / self.rate_hz
            if self._ramp_start_sample is not None:
                data = self._sines.sample(times)
                into_ramp = n0 + np.arange(self.chunk_samples) - self._ramp_start_sample
                envelope = np.clip((self.ramp_samples - into_ramp) / self.ramp_samples, 0.0, 1.0)
                data *= envelope
                if envelope[-1] == 0.0:
                    self._sines.update(CoilWaveform(), times[-1])
                    self._ramp_start_sample = None
            else:
                if self._requested != self._sines.waveform:
                    self._sines.update(self._requested, start_s)
                data = self._sines.sample(times)
            self._next_sample = n0 + self.chunk_samples
        return np.ascontiguousarray(data)

    def _wait_for_ramp(self) -> int:
        """Until the ramp has been written; the sample from which only zeros follow."""
        deadline = time.monotonic() + self.ramp_s + 5 * self.update_latency_s + 1.0
        while time.monotonic() < deadline and self._fault is None:
            with self._lock:
                if self._ramp_start_sample is None and self._sines.waveform.is_zero:
                    return self._next_sample
            time.sleep(0.002)
        return self._next_sample

    # --- failures --------------------------------------------------------------------------

    def _fail(self, error: BaseException) -> None:
        """Zero the outputs, then make the fault visible (so its message is true when read)."""
        self._running.clear()
        self._shut_down()
        self._fault = error

    def _raise_fault(self) -> None:
        if self._fault is not None:
            raise coil_output_stopped(self._fault)

    def _shut_down(self) -> None:
        """Enable (and the gate) low first, then the streaming task stopped and released, then
        0 V written on demand."""
        if self.enable_line is not None:
            self.enable_line.disable()
        task, self._task = self._task, None
        if task is not None:
            # Already failing or stopping: the on-demand zero write below is what matters (and
            # ValueError: the connection to a device server closed meanwhile).
            with contextlib.suppress(nidaqmx.errors.Error, ValueError):
                task.stop()
            with contextlib.suppress(nidaqmx.errors.Error, ValueError):
                task.close()
        self._write_zero_on_demand()
        if self.ready_lines is not None:
            self.ready_lines.close()

    def _write_zero_on_demand(self) -> None:
        # No driver, the device gone or the connection to it closed (ValueError): nothing can
        # be written, and the amplifiers see no set-point either way.
        with contextlib.suppress(nidaqmx.errors.Error, ValueError):
            write_zero_volts(self._task_factory, self.physical_channels, self.range_v)
