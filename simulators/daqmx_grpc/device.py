"""A simulated NI-DAQmx driver with analog-output devices, as a program sees it through the API.

Tasks have unique names and hold channels; a task reserves its channels when it starts (another
task's start on them fails with -50103) and releases them when it stops. Timing is on demand
(each write sets the outputs at once) or by the sample clock, finite or continuous, with
regeneration (the buffer plays in a loop) or without (a FIFO the writer must keep fed: when it
runs dry the generation stops with -200290 and the outputs hold their last value; a write that
finds no room within its timeout fails with -200292, having written what fitted).

As on the cards: the sample clock divides the device's timebase, so the rate set is the
timebase over the nearest whole divisor (read it back); and a running generation keeps its
onboard FIFO full from the host buffer (NI's default transfer condition, "onboard memory not
full"), so what a writer has written and the card not yet played can be host buffer + FIFO. A
write larger than the free space streams in as the FIFO drains. Stopping a task applies each
channel's idle output behaviour where the device has that property (0 V, or the value in force),
else the value in force; resetting a device stops its tasks and, on an M Series card, sets its
outputs to 0 V (an AO Series card keeps generating the voltage last set).

Time is the simulation's: a `WallTime` plays the samples out as the wall clock runs (a standalone
server), a `SteppedTime` as the twin's time is advanced (`advance_to`), which waits a bounded
while for the writer, so a loop in virtual time is lockstep with its writer. Every block of
samples played goes to the listeners (the twin's amplifier feed, the tests' output history).
Faults can be injected: an underflow, writes that time out, the device removed, a channel stuck.

Digital output lines ("Dev1/port0/line0") are written on demand; digital input channels read,
on demand, the level on their line: what a device outside drives there (`drive_input`: an
amplifier's Ready output), else what the card drives, else what the wiring pulls it to
(`pulls`: low by default, the X Series' own pull-downs; a pull-up resistor, say, high).
Resetting the device tri-states its lines: they read their pulls again. A
device with a watchdog timer (the PCIe-6738, not the M Series PCI-6259) runs watchdog tasks:
started, each must be reset within its timeout, else it expires and drives its lines to their
expiration states; writes to those lines fail (-200678), and so does resetting it (-200644),
until the expiration is cleared, the task cleared or the device reset. A device whose watchdog
covers analog outputs takes AO expiration states too: on expiry those channels' generation stops
at the card's expiry time (its task fails with -200678) and they go to their states.

What each model has, and where it is said (anything not documented is assumed the unsafe way,
so a driver cannot come to rely on it):

- AO after a device reset: NI-DAQmx Help, "Initialized States for Terminals and Output
  Channels": on M Series the AO channels are set to 0 V; on AO Series devices NI-DAQmx "does
  not alter the AO channels. They continue to generate the DC voltage you last set them to."
  The PCIe-6738 is an analog-output device: assumed the AO Series' way.
- The watchdog: the X Series user manual's "Watchdog Timer" section sets it "for all DIO and
  PFI lines", and says nothing of AO; the cDAQ-9185/9189 user manual's (p. 1-33) adds "Analog
  output, digital output, and counter output channels". The PCIe-6738: DIO only; AO expiration
  states are refused with -200452 (Specified property is not supported by the device).
- AO idle output behaviour (`AO.IdleOutputBehavior`): neither card's manual documents it:
  refused with -200452; a generation that stops holds its last sample.
"""

from __future__ import annotations

import itertools
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

# NI-DAQmx error codes (nidaqmx.error_codes.DAQmxErrors), named here so this room needs no NI code
INVALID_TASK = -200088
DUPLICATE_TASK = -200089
RESOURCE_RESERVED = -50103
PHYSICAL_CHAN_DOES_NOT_EXIST = -200170
INVALID_DEVICE_ID = -200220
GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES = -200290
SAMPLES_CAN_NOT_YET_BE_WRITTEN = -200292
INVALID_ATTRIBUTE_VALUE = -200077
INVALID_AO_DATA_WRITE = -200561
DEVICE_REMOVED = -200045
OUTPUT_BUFFER_EMPTY = -200462
CANNOT_WRITE_NOT_STARTED_AUTO_START_FALSE = -200802
CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING = -200479
OPERATION_TIMED_OUT = -200474
NUM_CHANNELS_MISMATCH = -200463
WATCHDOG_TIMER_NOT_SUPPORTED = -200662
WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED = -200678
CANT_RESET_EXPIRED_WATCHDOG = -200644
ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT = -200452

# NI-DAQmx constants (nidaqmx.constants), likewise
CONTINUOUS, FINITE = 10123, 10178
ZERO_VOLTS, MAINTAIN_EXISTING_VALUE = 12526, 12528
AO_EXPIRE_AS_VOLTAGE = 10322  # WatchdogAOExpirState.VOLTAGE
ALLOW_REGENERATION, DONT_ALLOW_REGENERATION = 10097, 10158

HISTORY_S = 30.0  # output history kept per channel, in simulated seconds
RUN_FREE_GRACE_S = 0.2  # from lockstep to the wall clock: a writer's time to write its lead


class DaqmxError(Exception):
    """An NI-DAQmx error: its code, message and, for writes, the samples per channel written."""

    def __init__(self, code: int, message: str, samples_written: int | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.samples_written = samples_written


@dataclass(frozen=True)
class DeviceModel:
    product: str
    ao_channels: int
    range_v: float
    max_rate_hz: float
    port0_lines: int  # digital lines on port 0
    watchdog: bool  # a digital watchdog timer
    timebase_hz: float  # the sample clock is this over a whole divisor
    onboard_fifo_samples: int  # the AO FIFO, shared among the task's channels
    reset_zeroes_ao: bool = True  # a device reset sets the AO channels to 0 V
    ao_watchdog_states: bool = False  # the watchdog takes AO expiration states
    ao_idle_behaviour: bool = False  # the AO.IdleOutputBehavior property exists

    def rate_hz(self, asked_hz: float) -> float:
        """The sample rate the clock divider makes of the one asked."""
        return self.timebase_hz / max(1, round(self.timebase_hz / asked_hz))


# The M Series' FIFO is its data sheet's 8,191 samples; the same is assumed for the 6738 (the
# driver reads the card's own, `output_onbrd_buf_size`, and check-rig reports it).
# What each has after a reset, in its watchdog and when idle: the module's docstring.
PCIE_6738 = DeviceModel("PCIe-6738", 32, 10.0, 1.0e6, 16, True, 100e6, 8191, reset_zeroes_ao=False)
PCI_6259 = DeviceModel("PCI-6259", 4, 10.0, 2.86e6, 32, False, 80e6, 8191)
MODELS = {m.product: m for m in (PCIE_6738, PCI_6259)}


class DeviceFault(Enum):
    UNDERFLOW = "underflow"  # the running generation stops as if the writer fell behind
    TIMEOUT = "timeout"  # writes find no room, ever
    REMOVED = "removed"  # the device is gone: every operation on it fails
    STUCK = "stuck"  # a channel's output no longer follows its samples


class WallTime:
    """Samples play out as the wall clock runs (from `start_s` on)."""

    stepped = False

    def __init__(self, start_s: float = 0.0) -> None:
        self._offset_s = start_s - time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() + self._offset_s


class SteppedTime:
    """Samples play out as the simulation advances its time (`SimulatedDaqmx.advance_to`)."""

    stepped = True

    def __init__(self, start_s: float = 0.0) -> None:
        self.time_s = start_s

    def now_s(self) -> float:
        return self.time_s


@dataclass
class Channel:
    physical: str  # "Dev1/ao0"
    name: str
    min_v: float
    max_v: float
    idle_behavior: int = MAINTAIN_EXISTING_VALUE


@dataclass
class Watchdog:
    """A watchdog timer task's own state (its lines' expiration states, in the device's time)."""

    device: str
    timeout_s: float
    states: dict[str, bool] = field(default_factory=dict)  # line → level on expiration
    ao_states_v: dict[str, float] = field(default_factory=dict)  # AO channel → V on expiration
    running: bool = False
    reset_s: float = 0.0  # when it was last reset
    expired: bool = False
    expired_at_s: float | None = None  # on the card's clock: the last reset + the timeout


@dataclass
class Task:
    name: str
    channels: list[Channel] = field(default_factory=list)
    watchdog: Watchdog | None = None
    rate_hz: float | None = None  # None: on demand
    sample_mode: int = CONTINUOUS
    samps_per_chan: int = 1000
    regeneration: int = ALLOW_REGENERATION
    buffer_size: int | None = None  # set by CfgOutputBuffer
    running: bool = False
    start_s: float = 0.0
    queued: deque[NDArray[np.float64]] = field(default_factory=deque)  # FIFO blocks (n, channels)
    queued_samples: int = 0
    regen_buffer: NDArray[np.float64] | None = None
    written: int = 0  # samples per channel written since the task was created
    generated: int = 0  # samples per channel generated since start
    error: DaqmxError | None = None  # latched (an underflow)
    done: bool = False

    @property
    def timed(self) -> bool:
        return self.rate_hz is not None

    @property
    def device(self) -> str:
        """The device of its channels ("" before it has any); a task spans one device here."""
        return self.channels[0].physical.split("/")[0] if self.channels else ""

    @property
    def capacity(self) -> int:
        """Samples per channel the buffer holds: as configured, else, until the start sizes it,
        what was written before the start or the timing's samples per channel, the more."""
        if self.buffer_size is not None:
            return self.buffer_size
        return max(self.samps_per_chan, self.queued_samples)


Listener = Callable[[list[str], float, float, NDArray[np.float64]], None]
"""(physical channels, time of the first sample (s), rate (Hz), samples (n, channels))."""


class SimulatedDaqmx:
    """The driver's state: devices, tasks, reservations, outputs, and the samples played."""

    def __init__(
        self,
        devices: dict[str, DeviceModel] | None = None,
        clock: WallTime | SteppedTime | None = None,
        *,
        lockstep_wait_s: float = 2.0,
        driver_version: tuple[int, int, int] = (25, 3, 0),
    ) -> None:
        self.devices = dict(devices or {"Dev1": PCIE_6738})
        self.clock = clock or WallTime()
        self.lockstep_wait_s = lockstep_wait_s
        self.driver_version = driver_version
        self.tasks: dict[str, Task] = {}
        self.reserved: dict[str, str] = {}  # physical channel → task name
        self.outputs: dict[str, float] = {}
        self.listeners: list[Listener] = []
        self.history: dict[str, deque[tuple[float, float, NDArray[np.float64]]]] = {}
        self.faults: dict[str, set[DeviceFault]] = {name: set() for name in self.devices}
        self.stuck_v: dict[str, float] = {}  # physical channel → the value it is stuck at
        self.lines: dict[str, bool] = {}  # digital line → the level the card drives
        self.driven: dict[str, bool] = {}  # digital line → the level a device outside drives
        self.pulls: dict[str, bool] = {}  # digital line → where the wiring pulls it (else low)
        # called with (line, level) whenever the card changes what it drives on a line
        self.line_listeners: list[Callable[[str, bool], None]] = []
        self._unnamed = itertools.count()
        self._changed = threading.Condition(threading.RLock())

    # --- tasks ------------------------------------------------------------------------------

    def create_task(self, name: str, behaviour: int = 0) -> tuple[str, bool]:
        """The task's name and whether it is new. Behaviour 0 AUTO (attach to an existing task
        of that name, else create), 1 create only, 2 attach only."""
        with self._changed:
            if name and name in self.tasks:
                if behaviour == 1:
                    raise DaqmxError(DUPLICATE_TASK, f"A task named {name!r} already exists.")
                return name, False
            if behaviour == 2:
                raise DaqmxError(INVALID_TASK, f"No task named {name!r} exists to attach to.")
            if not name:
                name = f"_unnamedTask<{next(self._unnamed)}>"
            self.tasks[name] = Task(name)
            return name, True

    def task(self, name: str) -> Task:
        try:
            return self.tasks[name]
        except KeyError:
            raise DaqmxError(
                INVALID_TASK, f"Task specified is invalid or does not exist. Task: {name}"
            ) from None

    def clear_task(self, name: str) -> None:
        with self._changed:
            task = self.task(name)
            self._stop(task)
            del self.tasks[name]

    def add_ao_voltage_channels(
        self, name: str, physical: str, assigned: str, min_v: float, max_v: float
    ) -> None:
        with self._changed:
            task = self.task(name)
            if task.running:
                raise DaqmxError(
                    CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING, "Stop the task to add channels."
                )
            for channel in self.physical_channels(physical):
                device = self.devices[channel.split("/")[0]]
                if not (-device.range_v <= min_v < max_v <= device.range_v):
                    raise DaqmxError(
                        INVALID_ATTRIBUTE_VALUE,
                        f"Requested value is not a supported value for this property. "
                        f"Property: AO.Min/AO.Max, requested: [{min_v}, {max_v}], "
                        f"supported: [{-device.range_v}, {device.range_v}]. Channel: {channel}",
                    )
                task.channels.append(Channel(channel, assigned or channel, min_v, max_v))
                self.outputs.setdefault(channel, 0.0)

    def device(self, name: str) -> DeviceModel:
        try:
            return self.devices[name]
        except KeyError:
            raise DaqmxError(
                INVALID_DEVICE_ID,
                f"Device identifier is invalid. Device specified: {name}; devices on the "
                f"system: {', '.join(self.devices)}",
            ) from None

    def physical_channels(self, spec: str) -> list[str]:
        """'Dev1/ao0', 'Dev1/ao0:2', 'Dev1/ao0, Dev1/port0/line1:2' → each physical channel."""
        channels = []
        for part in (p.strip() for p in spec.split(",") if p.strip()):
            match = re.fullmatch(r"([^/]+)/(ao|port0/line)(\d+)(?::(\d+))?", part)
            if match is None:
                raise DaqmxError(PHYSICAL_CHAN_DOES_NOT_EXIST, f"No such channel: {part}")
            device, kind = match.group(1), match.group(2)
            model = self.device(device)
            count = model.ao_channels if kind == "ao" else model.port0_lines
            low = int(match.group(3))
            high = int(match.group(4) or low)
            for k in range(low, high + 1) if low <= high else range(low, high - 1, -1):
                if k >= count:
                    raise DaqmxError(
                        PHYSICAL_CHAN_DOES_NOT_EXIST,
                        f"Physical channel specified does not exist on this device. "
                        f"Physical channel: {device}/{kind}{k}; the device has "
                        f"{kind}0:{count - 1}",
                    )
                channels.append(f"{device}/{kind}{k}")
        return channels

    def task_channels(self, name: str, spec: str) -> list[Channel]:
        """The task's channels that `spec` names: assigned names, physical channels or ranges of
        them ('Dev1/ao0:2'), comma-separated; all of them for an empty spec."""
        task = self.task(name)
        chosen: list[Channel] = []
        for part in (p.strip() for p in spec.split(",") if p.strip()):
            named = [c for c in task.channels if c.name == part]
            if not named:
                physical = set(self.physical_channels(part))
                named = [c for c in task.channels if c.physical in physical]
            if not named:
                raise DaqmxError(INVALID_ATTRIBUTE_VALUE, f"No channel {part!r} in task {name}.")
            chosen += named
        return chosen or list(task.channels)

    def configure_sample_clock(
        self, name: str, rate_hz: float, sample_mode: int, samps_per_chan: int
    ) -> None:
        with self._changed:
            task = self.task(name)
            for device in {c.physical.split("/")[0] for c in task.channels}:
                maximum = self.devices[device].max_rate_hz
                if not 0 < rate_hz <= maximum:
                    raise DaqmxError(
                        INVALID_ATTRIBUTE_VALUE,
                        f"Requested value is not a supported value for this property. "
                        f"Property: SampClk.Rate, requested: {rate_hz}, maximum: {maximum}",
                    )
            model = self.devices[task.device] if task.channels else None
            task.rate_hz = rate_hz if model is None else model.rate_hz(rate_hz)
            task.sample_mode, task.samps_per_chan = sample_mode, samps_per_chan

    def onboard_samples(self, task: Task) -> int:
        """The FIFO's share of each of the task's channels (per channel, as NI reports it)."""
        if not task.channels:
            return 0
        return self.devices[task.device].onboard_fifo_samples // len(task.channels)

    # --- running ----------------------------------------------------------------------------

    def start(self, name: str) -> None:
        with self._changed:
            task = self.task(name)
            if task.watchdog is not None:
                task.watchdog.running, task.watchdog.reset_s = True, self.clock.now_s()
                return
            if task.running:
                return
            self._check_device(task)
            if task.timed and task.queued_samples == 0 and task.regen_buffer is None:
                raise DaqmxError(
                    OUTPUT_BUFFER_EMPTY,
                    "Output buffer is empty: write samples before starting the generation.",
                )
            for channel in task.channels:
                holder = self.reserved.get(channel.physical)
                if holder is not None and holder != name:
                    raise DaqmxError(
                        RESOURCE_RESERVED,
                        f"The specified resource is reserved. The operation could not be "
                        f"completed as specified. Channel {channel.physical} is used by task "
                        f"{holder}.",
                    )
            for channel in task.channels:
                self.reserved[channel.physical] = name
            if task.timed and task.buffer_size is None:  # sized now, by what it holds
                task.buffer_size = max(task.samps_per_chan, task.queued_samples)
            if task.timed and task.regeneration == ALLOW_REGENERATION:
                task.regen_buffer = self._drain(task)
            task.running, task.done, task.error = True, False, None
            task.start_s, task.generated = self.clock.now_s(), 0

    def stop(self, name: str) -> None:
        with self._changed:
            self._stop(self.task(name))

    def _stop(self, task: Task) -> None:
        if task.watchdog is not None:
            self._expire_watchdogs()
            task.watchdog.running = False
        if task.running and task.timed:
            self._play(task, self.clock.now_s())
            self._hold(task)
        task.running = False
        task.queued.clear()
        task.queued_samples = 0
        task.regen_buffer = None
        for channel in task.channels:
            if self.reserved.get(channel.physical) == task.name:
                del self.reserved[channel.physical]
            if channel.idle_behavior == ZERO_VOLTS:
                self._set_output(channel.physical, 0.0)
        self._changed.notify_all()

    def is_done(self, name: str) -> bool:
        with self._changed:
            task = self.task(name)
            self._update(task)
            if task.error is not None:
                raise task.error
            return not task.running or task.done

    def wait_until_done(self, name: str, timeout_s: float) -> None:
        deadline = time.monotonic() + (1e9 if timeout_s < 0 else timeout_s)
        while not self.is_done(name):
            if time.monotonic() > deadline:
                raise DaqmxError(OPERATION_TIMED_OUT, "Wait Until Done did not indicate done.")
            time.sleep(0.001)

    def reset_device(self, device: str) -> None:
        with self._changed:
            self.device(device)
            self.faults[device].clear()
            for task in self.tasks.values():
                if any(c.physical.startswith(f"{device}/") for c in task.channels):
                    task.running = False
                    task.queued.clear()
                    task.queued_samples = 0
            for channel in list(self.reserved):
                if channel.startswith(f"{device}/"):
                    del self.reserved[channel]
            for channel in [c for c in self.outputs if c.startswith(f"{device}/")]:
                self.stuck_v.pop(channel, None)
                if self.devices[device].reset_zeroes_ao:
                    self._set_output(channel, 0.0)
            for task in self.tasks.values():
                if task.watchdog is not None and task.watchdog.device == device:
                    task.watchdog.running = task.watchdog.expired = False
                    task.watchdog.expired_at_s = None
            for line in [c for c in self.lines if c.startswith(f"{device}/")]:
                self._set_line(line, None)  # tri-stated: the lines read what the wiring pulls
            self._changed.notify_all()

    # --- digital lines and the watchdog ---------------------------------------------------

    def add_line_channels(self, name: str, lines: str, assigned: str, output: bool) -> None:
        """Output or input channels, one per line (DAQmx's ChanPerLine grouping)."""
        with self._changed:
            task = self.task(name)
            for line in self.physical_channels(lines):
                if "/port0/line" not in line:
                    raise DaqmxError(PHYSICAL_CHAN_DOES_NOT_EXIST, f"{line} is not a line.")
                task.channels.append(Channel(line, assigned or line, 0.0, 1.0))
                if output:
                    self.lines.setdefault(line, False)

    def read_lines(self, name: str) -> list[bool]:
        """Each of the task's lines' level now (on demand: one sample)."""
        with self._changed:
            task = self.task(name)
            self._check_device(task)
            self._expire_watchdogs()
            return [self.level(c.physical) for c in task.channels]

    def level(self, line: str) -> bool:
        return self.driven.get(line, self.lines.get(line, self.pulls.get(line, False)))

    def drive_input(self, line: str, level: bool) -> None:
        """A device outside drives `line` (an amplifier's Ready output, say)."""
        with self._changed:
            (physical,) = self.physical_channels(line)
            self.driven[physical] = level

    def release_input(self, line: str) -> None:
        """The device outside stops driving `line` (an open collector opens): it reads what
        the card drives there, else its pull."""
        with self._changed:
            (physical,) = self.physical_channels(line)
            self.driven.pop(physical, None)

    def _set_line(self, line: str, level: bool | None) -> None:
        """What the card drives on `line` (None: nothing, tri-stated), told to the listeners."""
        before = self.level(line)
        if level is None:
            self.lines.pop(line, None)
        else:
            self.lines[line] = level
        if self.level(line) != before:
            for listener in self.line_listeners:
                listener(line, self.level(line))

    def write_lines(self, name: str, levels: NDArray[np.bool_], auto_start: bool) -> int:
        """Levels (n, channels) on the task's lines, on demand: the last sample holds."""
        with self._changed:
            task = self.task(name)
            self._check_device(task)
            self._expire_watchdogs()
            if levels.ndim != 2 or levels.shape[1] != len(task.channels):
                raise DaqmxError(NUM_CHANNELS_MISMATCH, "The data do not match the lines.", 0)
            for channel in task.channels:
                if self._expired_on(channel.physical):
                    raise DaqmxError(
                        WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED,
                        f"Write failed, because the watchdog timer expired. Line: "
                        f"{channel.physical}",
                        0,
                    )
            if not task.running and not auto_start:
                raise DaqmxError(CANNOT_WRITE_NOT_STARTED_AUTO_START_FALSE, "Not started.", 0)
            was_running = task.running
            self.start(name)
            for channel, level in zip(task.channels, levels[-1], strict=True):
                self._set_line(channel.physical, bool(level))
            if not was_running:
                self._stop(task)
            return len(levels)

    def line(self, channel: str) -> bool:
        """The line's level now."""
        with self._changed:
            self._expire_watchdogs()
            return self.level(channel)

    def create_watchdog(self, device: str, name: str, timeout_s: float) -> str:
        with self._changed:
            if not self.device(device).watchdog:
                raise DaqmxError(
                    WATCHDOG_TIMER_NOT_SUPPORTED,
                    f"The watchdog timer is not supported by this device. Device: {device}",
                )
            name, _ = self.create_task(name, 1 if name else 0)
            self.tasks[name].watchdog = Watchdog(device, timeout_s)
            return name

    def configure_expiration(self, name: str, lines: str, levels: list[bool]) -> None:
        with self._changed:
            watchdog = self._watchdog(name)
            chosen = self.physical_channels(lines)
            if len(chosen) != len(levels):
                raise DaqmxError(INVALID_ATTRIBUTE_VALUE, "One expiration state per line.")
            watchdog.states.update(zip(chosen, levels, strict=True))

    def configure_ao_expiration(
        self, name: str, channels: str, volts: list[float], output_types: list[int]
    ) -> None:
        """AO expiration states, on a device whose watchdog covers analog outputs."""
        with self._changed:
            watchdog = self._watchdog(name)
            if not self.device(watchdog.device).ao_watchdog_states:
                raise DaqmxError(
                    ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
                    "Specified property is not supported by the device or is not applicable "
                    f"to the task. Property: Watchdog AO expiration states. Device: "
                    f"{watchdog.device} ({self.device(watchdog.device).product})",
                )
            chosen = self.physical_channels(channels)
            if not len(chosen) == len(volts) == len(output_types):
                raise DaqmxError(INVALID_ATTRIBUTE_VALUE, "One expiration state per channel.")
            for channel, value_v, kind in zip(chosen, volts, output_types, strict=True):
                range_v = self.device(channel.split("/")[0]).range_v
                if "/ao" not in channel or kind != AO_EXPIRE_AS_VOLTAGE:
                    raise DaqmxError(
                        INVALID_ATTRIBUTE_VALUE, f"{channel}: voltage output channels only."
                    )
                if not (np.isfinite(value_v) and abs(value_v) <= range_v):
                    raise DaqmxError(
                        INVALID_ATTRIBUTE_VALUE, f"{channel}: {value_v} V is out of range."
                    )
                watchdog.ao_states_v[channel] = float(value_v)

    def check_idle_behaviour(self, channel: Channel) -> None:
        """-200452 on a device without the AO.IdleOutputBehavior property."""
        device = channel.physical.split("/")[0]
        if "/ao" in channel.physical and not self.device(device).ao_idle_behaviour:
            raise DaqmxError(
                ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
                "Specified property is not supported by the device or is not applicable to "
                f"the task. Property: AO.IdleOutputBehavior. Channel: {channel.physical} "
                f"({self.device(device).product})",
            )

    def reset_watchdog(self, name: str, clear_expiration: bool = False) -> None:
        with self._changed:
            watchdog = self._watchdog(name)
            self._expire_watchdogs()
            if clear_expiration:
                watchdog.expired, watchdog.expired_at_s = False, None
            elif watchdog.expired:
                raise DaqmxError(
                    CANT_RESET_EXPIRED_WATCHDOG,
                    "The watchdog timer expired: clear the expiration before resetting it.",
                )
            watchdog.reset_s = self.clock.now_s()

    def watchdog_expired(self, name: str) -> bool:
        """DAQmx's Expired, readable only while the watchdog task runs."""
        with self._changed:
            watchdog = self._watchdog(name)
            if not watchdog.running:
                raise DaqmxError(INVALID_TASK, "Expired can be read only while the task runs.")
            self._expire_watchdogs()
            return watchdog.expired

    def watchdog_expired_at_s(self, device: str) -> float | None:
        """When a watchdog timer of `device` expired, on the card's clock: the card's counter
        ran out then, whether or not anyone looked (None: none has)."""
        with self._changed:
            self._expire_watchdogs()
            times = [
                t.watchdog.expired_at_s
                for t in self.tasks.values()
                if t.watchdog is not None and t.watchdog.device == device
                and t.watchdog.expired_at_s is not None
            ]  # fmt: skip
            return min(times) if times else None

    def _watchdog(self, name: str) -> Watchdog:
        watchdog = self.task(name).watchdog
        if watchdog is None:
            raise DaqmxError(INVALID_TASK, f"Task {name} is not a watchdog timer task.")
        return watchdog

    def _expired_on(self, channel: str) -> bool:
        return any(
            t.watchdog is not None
            and t.watchdog.expired
            and (channel in t.watchdog.states or channel in t.watchdog.ao_states_v)
            for t in self.tasks.values()
        )

    def _expire_watchdogs(self) -> None:
        """Every running watchdog not reset within its timeout has expired: its lines go to
        their expiration states, and its AO channels' generation ends at the expiry and they
        go to theirs (done lazily, whenever the device is looked at)."""
        now_s = self.clock.now_s()
        for task in self.tasks.values():
            watchdog = task.watchdog
            if watchdog is None or not watchdog.running or watchdog.expired:
                continue
            if now_s - watchdog.reset_s > watchdog.timeout_s:
                watchdog.expired = True
                watchdog.expired_at_s = expired_at_s = watchdog.reset_s + watchdog.timeout_s
                for line, level in watchdog.states.items():
                    self._set_line(line, level)
                for channel, value_v in watchdog.ao_states_v.items():
                    self._expire_output(channel, value_v, expired_at_s)

    def _expire_output(self, channel: str, value_v: float, at_s: float) -> None:
        """A generation on the channel plays up to the expiry and fails; the channel goes to
        its expiration state then."""
        for task in self.tasks.values():
            if task.running and task.timed and any(c.physical == channel for c in task.channels):
                self._play(task, at_s)
                if task.error is None:
                    task.error = DaqmxError(
                        WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED,
                        f"The generation stopped: the watchdog timer expired. Channel: {channel}",
                    )
                task.queued.clear()
                task.queued_samples = 0
        self._set_output(channel, value_v, at_s)

    def _ao_expiry_s(self, task: Task) -> float | None:
        """When a running watchdog covering one of the task's channels will expire, if not
        reset: no sample after it may be played (None: no such watchdog)."""
        physical = {c.physical for c in task.channels}
        times = [
            t.watchdog.reset_s + t.watchdog.timeout_s
            for t in self.tasks.values()
            if t.watchdog is not None and t.watchdog.running and not t.watchdog.expired
            and physical & t.watchdog.ao_states_v.keys()
        ]  # fmt: skip
        return min(times) if times else None

    # --- writing ----------------------------------------------------------------------------

    def write(
        self, name: str, data: NDArray[np.float64], auto_start: bool, timeout_s: float
    ) -> int:
        """Samples (n, channels) into the task; the samples per channel written."""
        with self._changed:
            task = self.task(name)
            self._check_device(task)
            self._expire_watchdogs()
            expired = [c.physical for c in task.channels if self._expired_on(c.physical)]
            if expired:
                raise DaqmxError(
                    WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED,
                    f"Write failed, because the watchdog timer expired. Channel: {expired[0]}",
                    0,
                )
            if data.ndim != 2 or data.shape[1] != len(task.channels):
                raise DaqmxError(
                    NUM_CHANNELS_MISMATCH,
                    f"Write cannot be performed: the data has {data.shape[-1]} channels, the "
                    f"task {len(task.channels)}.",
                    0,
                )
            self._check_range(task, data)
            self._update(task)
            if task.error is not None:
                raise DaqmxError(task.error.code, task.error.message, 0)
            if not task.timed:
                return self._write_on_demand(task, data, auto_start)
            if not task.running:
                self._enqueue(task, data)
                if auto_start:
                    self.start(name)
                return len(data)
            if task.regeneration == ALLOW_REGENERATION:
                task.regen_buffer = data.copy()  # the new data replaces the loop
                task.written += len(data)
                return len(data)
            return self._stream_in(task, data, timeout_s)

    def room(self, task: Task) -> int:
        """What the task can take now: its host buffer, and once it runs its FIFO too (the
        card fills it at the start), less what they hold."""
        fifo = self.onboard_samples(task) if task.running else 0
        return max(0, task.capacity + fifo - task.queued_samples)

    def _stream_in(self, task: Task, data: NDArray[np.float64], timeout_s: float) -> int:
        """As much as fits, then more as the FIFO drains, until all is in or the timeout (for
        the whole write, in the simulation's time)."""
        done = 0
        deadline_s = self.clock.now_s() + (1e9 if timeout_s < 0 else timeout_s)
        while done < len(data):
            try:
                self._wait_for_room(task, 1, max(0.0, deadline_s - self.clock.now_s()))
            except DaqmxError as error:
                raise DaqmxError(error.code, error.message, done) from None
            part = data[done : done + self.room(task)]
            self._enqueue(task, part)
            done += len(part)
        return done

    def _write_on_demand(self, task: Task, data: NDArray[np.float64], auto_start: bool) -> int:
        if not task.running and not auto_start:
            raise DaqmxError(
                CANNOT_WRITE_NOT_STARTED_AUTO_START_FALSE,
                "Write cannot be performed when the auto start input to DAQmx Write is false, "
                "the task is not running, and timing is not configured.",
                0,
            )
        was_running = task.running
        self.start(task.name)
        for channel, value in zip(task.channels, data[-1], strict=True):
            self._set_output(channel.physical, float(value))
        task.written += len(data)
        if not was_running:  # an auto-started on-demand write: the task stops again
            self._stop(task)
        return len(data)

    def _wait_for_room(self, task: Task, samples: int, timeout_s: float) -> None:
        """Until the buffer has room. The timeout runs in the simulation's time: a stepped
        clock that stands still frees no room, and times nothing out."""
        device = task.device
        deadline = self.clock.now_s() + (1e9 if timeout_s < 0 else timeout_s)
        while DeviceFault.TIMEOUT in self.faults.get(device, ()) or self.room(task) < samples:
            remaining = deadline - self.clock.now_s()
            if remaining <= 0:
                raise DaqmxError(
                    SAMPLES_CAN_NOT_YET_BE_WRITTEN,
                    "Some or all of the samples to write could not be written to the buffer "
                    "yet. More space will free up as samples currently in the buffer are "
                    "generated.",
                    0,
                )
            self._changed.wait(0.1 if self.clock.stepped else min(remaining, 0.002))
            self._update(task)
            if task.error is not None:
                raise DaqmxError(task.error.code, task.error.message, 0)
            if not task.running:
                raise DaqmxError(INVALID_TASK, "The task stopped while the write waited.", 0)

    def _enqueue(self, task: Task, data: NDArray[np.float64]) -> None:
        task.queued.append(np.array(data, dtype=np.float64))
        task.queued_samples += len(data)
        task.written += len(data)
        self._changed.notify_all()

    def _drain(self, task: Task) -> NDArray[np.float64]:
        data = np.concatenate(list(task.queued)) if task.queued else np.zeros((0, 0))
        task.queued.clear()
        task.queued_samples = 0
        return data

    def _check_range(self, task: Task, data: NDArray[np.float64]) -> None:
        for k, channel in enumerate(task.channels):
            column = data[:, k]
            if not np.all(np.isfinite(column)) or (
                column.size and (column.min() < channel.min_v or column.max() > channel.max_v)
            ):
                raise DaqmxError(
                    INVALID_AO_DATA_WRITE,
                    f"Attempted writing analog data that is too large or too small. Channel: "
                    f"{channel.name}, range [{channel.min_v}, {channel.max_v}] V",
                    0,
                )

    def _check_device(self, task: Task) -> None:
        for device in {c.physical.split("/")[0] for c in task.channels}:
            if DeviceFault.REMOVED in self.faults.get(device, ()):
                raise DaqmxError(
                    DEVICE_REMOVED, f"Device has been removed from the system: {device}"
                )

    # --- time -------------------------------------------------------------------------------

    def advance_to(self, time_s: float) -> None:
        """SteppedTime: play every running generation up to `time_s`, waiting (a bounded while,
        `lockstep_wait_s` of wall time) for writers to supply the samples it needs."""
        if not isinstance(self.clock, SteppedTime):
            raise TypeError("advance_to needs a SteppedTime clock")
        deadline = time.monotonic() + self.lockstep_wait_s
        with self._changed:
            for task in [t for t in self.tasks.values() if t.running and t.timed]:
                while self._starved(task, time_s) and time.monotonic() < deadline:
                    self._changed.wait(max(0.0, deadline - time.monotonic()))
            self.clock.time_s = time_s
            for task in [t for t in self.tasks.values() if t.running and t.timed]:
                self._play(task, time_s)

    def _starved(self, task: Task, until_s: float) -> bool:
        """A running FIFO generation that has played what it has and needs more by `until_s`."""
        if (
            not task.running
            or task.error is not None
            or task.regeneration != DONT_ALLOW_REGENERATION
        ):
            return False
        device = task.device
        if self.faults.get(device, set()) & {DeviceFault.TIMEOUT, DeviceFault.UNDERFLOW}:
            return False
        self._play(task, until_s, allow_underflow=False)
        return self._due(task, until_s) > 0

    def run_free(self) -> None:
        """From a stepped clock to the wall clock, from the time reached: what is queued plays
        out without the simulation (a rig closing: the ramp down still reaches the outputs).
        In lockstep a generation plays exactly what its writer has supplied, so a writer that
        keeps a lead ahead of the card may have none left at this moment: the wall clock starts
        `RUN_FREE_GRACE_S` behind, the time a writer needs to write its lead again."""
        with self._changed:
            if isinstance(self.clock, SteppedTime):
                self.clock = WallTime(self.clock.time_s - RUN_FREE_GRACE_S)
            self._changed.notify_all()

    def _update(self, task: Task) -> None:
        if task.running and task.timed:
            self._play(task, self.clock.now_s())

    def _due(self, task: Task, until_s: float) -> int:
        assert task.rate_hz is not None
        total = int(np.floor((until_s - task.start_s) * task.rate_hz + 1e-9))
        if task.sample_mode == FINITE:
            total = min(total, task.samps_per_chan)
        return max(0, total - task.generated)

    def _play(self, task: Task, until_s: float, allow_underflow: bool = True) -> None:
        """Generate the samples due by `until_s` (some, if the FIFO runs short and underflow is
        not yet allowed: a lockstep advance waits for the writer)."""
        if task.rate_hz is None or not task.running or task.error is not None:
            return
        expiry_s = self._ao_expiry_s(task)
        if expiry_s is not None and until_s > expiry_s:  # the card's timer runs out first
            self._play(task, expiry_s, allow_underflow)
            self._expire_watchdogs()
            return
        device = task.device
        if DeviceFault.TIMEOUT in self.faults.get(device, ()):
            task.start_s = until_s - task.generated / task.rate_hz  # its clock has stopped
            return
        due = self._due(task, until_s)
        if DeviceFault.UNDERFLOW in self.faults.get(device, ()):
            self.faults[device].discard(DeviceFault.UNDERFLOW)
            self._underflow(task)
            return
        while due > 0:
            if task.regeneration == ALLOW_REGENERATION:
                loop = task.regen_buffer
                if loop is None or len(loop) == 0:
                    return
                index = (task.generated + np.arange(due)) % len(loop)
                block = loop[index]
            elif task.queued:
                head = task.queued[0]
                block, rest = head[:due], head[due:]
                if len(rest):
                    task.queued[0] = rest
                else:
                    task.queued.popleft()
                task.queued_samples -= len(block)
            elif allow_underflow:
                self._underflow(task)
                return
            else:
                break  # a lockstep advance waits for the writer
            first_s = task.start_s + task.generated / task.rate_hz
            task.generated += len(block)
            due -= len(block)
            self._record(task, first_s, task.rate_hz, block)
        if task.sample_mode == FINITE and task.generated >= task.samps_per_chan:
            task.done = True
        self._changed.notify_all()

    def _underflow(self, task: Task) -> None:
        """The generation stops; the outputs hold their last value; the error is latched."""
        task.error = DaqmxError(
            GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES,
            "The generation has stopped to prevent the regeneration of old samples. Your "
            "application was unable to write samples to the background buffer fast enough to "
            "prevent old samples from being regenerated.",
        )
        task.queued.clear()
        task.queued_samples = 0
        self._hold(task)
        self._changed.notify_all()

    # --- outputs ----------------------------------------------------------------------------

    def _hold(self, task: Task) -> None:
        """The generation has ended: each output holds its last value (a constant from now)."""
        if task.channels:
            held = np.array([[self.outputs.get(c.physical, 0.0) for c in task.channels]])
            for listener in self.listeners:
                listener([c.physical for c in task.channels], self.clock.now_s(), 0.0, held)

    def _record(
        self, task: Task, first_s: float, rate_hz: float, block: NDArray[np.float64]
    ) -> None:
        physical = [c.physical for c in task.channels]
        block = block.copy()
        for k, channel in enumerate(physical):
            if channel in self.stuck_v:
                block[:, k] = self.stuck_v[channel]
            self.outputs[channel] = float(block[-1, k])
            kept = self.history.setdefault(channel, deque())
            kept.append((first_s, rate_hz, block[:, k]))
            while kept and kept[0][0] < first_s - HISTORY_S:
                kept.popleft()
        for listener in self.listeners:
            listener(physical, first_s, rate_hz, block)

    def _set_output(self, channel: str, value_v: float, at_s: float | None = None) -> None:
        value_v = self.stuck_v.get(channel, value_v)
        if self.outputs.get(channel) == value_v:
            return
        at_s = self.clock.now_s() if at_s is None else at_s
        self.outputs[channel] = value_v
        block = np.array([[value_v]])
        self.history.setdefault(channel, deque()).append((at_s, 0.0, block[:, 0]))
        for listener in self.listeners:
            listener([channel], at_s, 0.0, block)

    def output(self, channel: str) -> float:
        """The channel's output now (V)."""
        with self._changed:
            self._catch_up()
            return self.outputs.get(channel, 0.0)

    def _catch_up(self) -> None:
        """Every running generation played up to now (the wall clock runs between calls)."""
        for task in self.tasks.values():
            self._update(task)

    def played(self, channel: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The channel's output history up to now: sample times (s) and values (V); on-demand
        values and idle changes appear as single samples at the time they were set."""
        with self._changed:
            self._catch_up()
            kept = list(self.history.get(channel, ()))
        if not kept:
            return np.zeros(0), np.zeros(0)
        times = [
            first + (np.arange(len(v)) / rate if rate else np.zeros(len(v)))
            for first, rate, v in kept
        ]
        return np.concatenate(times), np.concatenate([v for _, _, v in kept])

    # --- faults -----------------------------------------------------------------------------

    def clear_fault(self, fault: DeviceFault, device: str = "Dev1") -> None:
        """An injected fault ends (a TIMEOUT's sample clock runs again)."""
        with self._changed:
            self.faults[device].discard(fault)
            self._changed.notify_all()

    def inject(
        self, fault: DeviceFault, device: str = "Dev1", *, channel: str = "", value_v: float = 0.0
    ) -> None:
        """A fault from now on. STUCK holds `channel` (e.g. "Dev1/ao1") at `value_v`."""
        with self._changed:
            if device not in self.devices:
                raise KeyError(device)
            if fault == DeviceFault.STUCK:
                self.stuck_v[channel] = value_v
                self._set_output(channel, value_v)
            else:
                self.faults[device].add(fault)
            if fault == DeviceFault.REMOVED:  # unpowered, its outputs fall to 0 V
                for task in self.tasks.values():
                    if (
                        any(c.physical.startswith(f"{device}/") for c in task.channels)
                        and task.running
                    ):
                        task.error = DaqmxError(
                            DEVICE_REMOVED, f"Device has been removed: {device}"
                        )
                for channel in [c for c in self.outputs if c.startswith(f"{device}/")]:
                    self._set_output(channel, 0.0)
            self._changed.notify_all()
