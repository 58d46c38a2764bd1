"""The simulated NI-DAQmx device behind NI's gRPC interface (the `nidaqmx_grpc.NiDAQmx` service
whose stubs ship in the `nidaqmx` wheel), so that an unmodified nidaqmx program — given
`grpc_options` — runs against it, every line of nidaqmx included.

Errors cross as NI's gRPC Device Server sends them: status UNKNOWN, the message as details and
the code in the trailing metadata `ni-error` (with `ni-samps-per-chan-written` for writes), so
nidaqmx raises its own `DaqError` / `DaqWriteError` with the right code. RPCs this device does
not implement answer UNIMPLEMENTED, naming the RPC.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from concurrent import futures
from pathlib import Path
from typing import Any

import grpc
import numpy as np
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx._stubs import nidaqmx_pb2_grpc
from session_pb2 import Session

from simulators.daqmx_grpc.device import (
    ALLOW_REGENERATION,
    CONTINUOUS,
    INVALID_ATTRIBUTE_VALUE,
    NUM_CHANNELS_MISMATCH,
    DaqmxError,
    SimulatedDaqmx,
    Task,
)

MAX_MESSAGE_BYTES = 256 * 1024 * 1024  # large writes: 32 channels × 1 MS at 8 bytes
GROUP_BY_SCAN_NUMBER = 1
# Attribute IDs (NI-DAQmx C API), as nidaqmx sends them
SYS_DEV_NAMES = 0x193B
SYS_MAJOR, SYS_MINOR, SYS_UPDATE = 0x1272, 0x1923, 0x2F22
DEV_PRODUCT_TYPE, DEV_AO_PHYSICAL_CHANS = 0x0631, 0x231F
DEV_AO_MAX_RATE, DEV_AO_MIN_RATE, DEV_AO_VOLTAGE_RNGS = 0x2997, 0x2998, 0x299B
TASK_NAME, TASK_CHANNELS, TASK_NUM_CHANS, TASK_DEVICES, TASK_COMPLETE = (
    0x1276,
    0x1273,
    0x2181,
    0x230E,
    0x1274,
)
TIMING_RATE, TIMING_MODE, TIMING_SAMPS, TIMING_TYPE = 0x1344, 0x1300, 0x1310, 0x1347
SAMPLE_CLOCK, ON_DEMAND = 10388, 10390
WRITE_REGEN_MODE, WRITE_SPACE_AVAIL, WRITE_CURR_POS, WRITE_GENERATED = (
    0x1453,
    0x1460,
    0x1458,
    0x192B,
)
WRITE_NUM_CHANS = 0x217E
# the output stream's fault flags (overcurrent, overtemperature, …): never raised here
WRITE_FAULT_FLAGS = {0x3053, 0x30BB, 0x29EA, 0x29E8, 0x3084, 0x2A84, 0x29EC, 0x313F}
BUFFER_OUTPUT_SIZE, BUFFER_ONBOARD_SIZE = 0x186D, 0x230B
CHAN_AO_MAX, CHAN_AO_MIN, CHAN_AO_IDLE, CHAN_PHYSICAL = 0x1186, 0x1187, 0x2240, 0x18F5
CHAN_TYPE, CHAN_AO_OUTPUT_TYPE = 0x187F, 0x1108
ANALOG_OUTPUT, DIGITAL_OUTPUT, VOLTAGE = 10102, 10153, 10322
WRITE_DIGITAL_LINES_BYTES_PER_CHAN = 0x217F
CHAN_PER_LINE = 0  # a line grouping; one line "for all lines" is the same
LEVEL_HIGH, LEVEL_LOW = 10192, 10214
WDT_RESET_TIMER, WDT_CLEAR_EXPIRATION = 0, 1
WATCHDOG_EXPIRED = 0x21A8
TASK_START, TASK_STOP, TASK_VERIFY, TASK_COMMIT, TASK_RESERVE, TASK_UNRESERVE, TASK_ABORT = range(7)


def _attribute(request: Any) -> int:
    which = request.WhichOneof("attribute_enum")
    return int(getattr(request, which)) if which else 0


def _value(request: Any) -> int:
    which = request.WhichOneof("value_enum")
    return int(getattr(request, which)) if which else 0


def _unknown(attribute: int) -> DaqmxError:
    return DaqmxError(
        INVALID_ATTRIBUTE_VALUE,
        f"This simulated device does not support attribute 0x{attribute:X}.",
    )


def _daqmx(method: Callable[..., Any]) -> Callable[..., Any]:
    """A DAQmx error becomes the gRPC error NI's server sends."""

    @functools.wraps(method)
    def rpc(self: DaqmxServicer, request: Any, context: grpc.ServicerContext) -> Any:
        try:
            return method(self, request, context)
        except DaqmxError as error:
            metadata = [("ni-error", str(error.code))]
            if error.samples_written is not None:
                metadata.append(("ni-samps-per-chan-written", str(error.samples_written)))
            context.set_trailing_metadata(tuple(metadata))
            context.abort(grpc.StatusCode.UNKNOWN, error.message)

    return rpc


class DaqmxServicer(nidaqmx_pb2_grpc.NiDAQmxServicer):  # type: ignore[misc]
    def __init__(self, daqmx: SimulatedDaqmx) -> None:
        self.daqmx = daqmx

    # --- system, devices ----------------------------------------------------------------------

    @_daqmx
    def GetSystemInfoAttributeUInt32(self, request: Any, context: Any) -> Any:
        versions = dict(
            zip((SYS_MAJOR, SYS_MINOR, SYS_UPDATE), self.daqmx.driver_version, strict=True)
        )
        attribute = _attribute(request)
        if attribute not in versions:
            raise _unknown(attribute)
        return pb.GetSystemInfoAttributeUInt32Response(value=versions[attribute])

    @_daqmx
    def GetSystemInfoAttributeString(self, request: Any, context: Any) -> Any:
        if _attribute(request) != SYS_DEV_NAMES:
            raise _unknown(_attribute(request))
        return pb.GetSystemInfoAttributeStringResponse(value=", ".join(self.daqmx.devices))

    @_daqmx
    def GetDeviceAttributeString(self, request: Any, context: Any) -> Any:
        device, attribute = self.daqmx.device(request.device_name), _attribute(request)
        if attribute == DEV_PRODUCT_TYPE:
            value = device.product
        elif attribute == DEV_AO_PHYSICAL_CHANS:
            value = ", ".join(f"{request.device_name}/ao{k}" for k in range(device.ao_channels))
        else:
            raise _unknown(attribute)
        return pb.GetDeviceAttributeStringResponse(value=value)

    @_daqmx
    def GetDeviceAttributeDouble(self, request: Any, context: Any) -> Any:
        device, attribute = self.daqmx.device(request.device_name), _attribute(request)
        values = {DEV_AO_MAX_RATE: device.max_rate_hz, DEV_AO_MIN_RATE: 0.0}
        if attribute not in values:
            raise _unknown(attribute)
        return pb.GetDeviceAttributeDoubleResponse(value=values[attribute])

    @_daqmx
    def GetDeviceAttributeDoubleArray(self, request: Any, context: Any) -> Any:
        device, attribute = self.daqmx.device(request.device_name), _attribute(request)
        if attribute != DEV_AO_VOLTAGE_RNGS:
            raise _unknown(attribute)
        return pb.GetDeviceAttributeDoubleArrayResponse(value=[-device.range_v, device.range_v])

    @_daqmx
    def ResetDevice(self, request: Any, context: Any) -> Any:
        self.daqmx.reset_device(request.device_name)
        return pb.ResetDeviceResponse()

    # --- tasks --------------------------------------------------------------------------------

    @_daqmx
    def CreateTask(self, request: Any, context: Any) -> Any:
        name, new = self.daqmx.create_task(
            request.session_name, int(request.initialization_behavior)
        )
        return pb.CreateTaskResponse(task=Session(name=name), new_session_initialized=new)

    def _task(self, request: Any) -> Task:
        return self.daqmx.task(request.task.name)

    @_daqmx
    def ClearTask(self, request: Any, context: Any) -> Any:
        self.daqmx.clear_task(request.task.name)
        return pb.ClearTaskResponse()

    @_daqmx
    def StartTask(self, request: Any, context: Any) -> Any:
        self.daqmx.start(request.task.name)
        return pb.StartTaskResponse()

    @_daqmx
    def StopTask(self, request: Any, context: Any) -> Any:
        self.daqmx.stop(request.task.name)
        return pb.StopTaskResponse()

    @_daqmx
    def TaskControl(self, request: Any, context: Any) -> Any:
        which = request.WhichOneof("action_enum")
        action = int(getattr(request, which)) if which else TASK_VERIFY
        name = request.task.name
        if action == TASK_START:
            self.daqmx.start(name)
        elif action in (TASK_STOP, TASK_ABORT, TASK_UNRESERVE):
            self.daqmx.stop(name)
        else:  # verify, commit, reserve: checked when the task starts
            self._task(request)
        return pb.TaskControlResponse()

    @_daqmx
    def IsTaskDone(self, request: Any, context: Any) -> Any:
        return pb.IsTaskDoneResponse(is_task_done=self.daqmx.is_done(request.task.name))

    @_daqmx
    def WaitUntilTaskDone(self, request: Any, context: Any) -> Any:
        self.daqmx.wait_until_done(request.task.name, request.time_to_wait)
        return pb.WaitUntilTaskDoneResponse()

    @_daqmx
    def GetTaskAttributeString(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute == TASK_NAME:
            value = task.name
        elif attribute == TASK_CHANNELS:
            value = ", ".join(c.name for c in task.channels)
        elif attribute == TASK_DEVICES:
            value = ", ".join(dict.fromkeys(c.physical.split("/")[0] for c in task.channels))
        else:
            raise _unknown(attribute)
        return pb.GetTaskAttributeStringResponse(value=value)

    @_daqmx
    def GetTaskAttributeUInt32(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != TASK_NUM_CHANS:
            raise _unknown(attribute)
        return pb.GetTaskAttributeUInt32Response(value=len(task.channels))

    @_daqmx
    def GetTaskAttributeBool(self, request: Any, context: Any) -> Any:
        if _attribute(request) != TASK_COMPLETE:
            raise _unknown(_attribute(request))
        return pb.GetTaskAttributeBoolResponse(value=self.daqmx.is_done(request.task.name))

    # --- channels -----------------------------------------------------------------------------

    @_daqmx
    def CreateAOVoltageChan(self, request: Any, context: Any) -> Any:
        self.daqmx.add_ao_voltage_channels(
            request.task.name,
            request.physical_channel,
            request.name_to_assign_to_channel,
            request.min_val,
            request.max_val,
        )
        return pb.CreateAOVoltageChanResponse()

    @_daqmx
    def CreateDOChan(self, request: Any, context: Any) -> Any:
        self._add_lines(request, output=True)
        return pb.CreateDOChanResponse()

    @_daqmx
    def CreateDIChan(self, request: Any, context: Any) -> Any:
        self._add_lines(request, output=False)
        return pb.CreateDIChanResponse()

    def _add_lines(self, request: Any, output: bool) -> None:
        which = request.WhichOneof("line_grouping_enum")
        per_line = not which or int(getattr(request, which)) == CHAN_PER_LINE
        if not per_line and len(self.daqmx.physical_channels(request.lines)) > 1:
            raise DaqmxError(INVALID_ATTRIBUTE_VALUE, "Group several lines one channel per line.")
        self.daqmx.add_line_channels(
            request.task.name, request.lines, request.name_to_assign_to_lines, output
        )

    @_daqmx
    def ReadDigitalLines(self, request: Any, context: Any) -> Any:
        """On demand: the lines' levels now, one sample a channel."""
        levels = self.daqmx.read_lines(request.task.name)
        return pb.ReadDigitalLinesResponse(
            read_array=bytes(int(level) for level in levels),
            samps_per_chan_read=1,
            num_bytes_per_samp=1,
        )

    def _channels(self, request: Any) -> list[Any]:
        return self.daqmx.task_channels(request.task.name, request.channel)

    @_daqmx
    def GetChanAttributeInt32(self, request: Any, context: Any) -> Any:
        (channel, *_), attribute = self._channels(request), _attribute(request)
        if attribute == CHAN_AO_IDLE:
            self.daqmx.check_idle_behaviour(channel)
        digital = "/port0/line" in channel.physical
        values = {
            CHAN_AO_IDLE: channel.idle_behavior,
            CHAN_TYPE: DIGITAL_OUTPUT if digital else ANALOG_OUTPUT,
            CHAN_AO_OUTPUT_TYPE: VOLTAGE,
        }
        if attribute not in values:
            raise _unknown(attribute)
        return pb.GetChanAttributeInt32Response(value_raw=values[attribute])

    @_daqmx
    def SetChanAttributeInt32(self, request: Any, context: Any) -> Any:
        channels, attribute = self._channels(request), _attribute(request)
        if attribute != CHAN_AO_IDLE:
            raise _unknown(attribute)
        for channel in channels:
            self.daqmx.check_idle_behaviour(channel)
        for channel in channels:
            channel.idle_behavior = _value(request)
        return pb.SetChanAttributeInt32Response()

    @_daqmx
    def GetChanAttributeDouble(self, request: Any, context: Any) -> Any:
        (channel, *_), attribute = self._channels(request), _attribute(request)
        values = {CHAN_AO_MAX: channel.max_v, CHAN_AO_MIN: channel.min_v}
        if attribute not in values:
            raise _unknown(attribute)
        return pb.GetChanAttributeDoubleResponse(value=values[attribute])

    @_daqmx
    def GetChanAttributeString(self, request: Any, context: Any) -> Any:
        (channel, *_), attribute = self._channels(request), _attribute(request)
        if attribute != CHAN_PHYSICAL:
            raise _unknown(attribute)
        return pb.GetChanAttributeStringResponse(value=channel.physical)

    @_daqmx
    def GetNthTaskChannel(self, request: Any, context: Any) -> Any:
        task = self._task(request)
        if not 1 <= request.index <= len(task.channels):
            raise DaqmxError(INVALID_ATTRIBUTE_VALUE, f"No channel {request.index} in the task.")
        return pb.GetNthTaskChannelResponse(buffer=task.channels[request.index - 1].name)

    # --- timing and buffer --------------------------------------------------------------------

    @_daqmx
    def CfgSampClkTiming(self, request: Any, context: Any) -> Any:
        which = request.WhichOneof("sample_mode_enum")
        mode = int(getattr(request, which)) if which else CONTINUOUS
        self.daqmx.configure_sample_clock(
            request.task.name, request.rate, mode, request.samps_per_chan
        )
        return pb.CfgSampClkTimingResponse()

    @_daqmx
    def CfgOutputBuffer(self, request: Any, context: Any) -> Any:
        self._task(request).buffer_size = int(request.num_samps_per_chan)
        return pb.CfgOutputBufferResponse()

    @_daqmx
    def GetBufferAttributeUInt32(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute == BUFFER_OUTPUT_SIZE:
            value = task.capacity if task.timed else 0
        elif attribute == BUFFER_ONBOARD_SIZE:
            value = self.daqmx.onboard_samples(task)
        else:
            raise _unknown(attribute)
        return pb.GetBufferAttributeUInt32Response(value=value)

    @_daqmx
    def SetBufferAttributeUInt32(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != BUFFER_OUTPUT_SIZE:
            raise _unknown(attribute)
        task.buffer_size = int(request.value)
        return pb.SetBufferAttributeUInt32Response()

    @_daqmx
    def GetTimingAttributeDouble(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != TIMING_RATE or task.rate_hz is None:
            raise _unknown(attribute)
        return pb.GetTimingAttributeDoubleResponse(value=task.rate_hz)

    @_daqmx
    def SetTimingAttributeDouble(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != TIMING_RATE:
            raise _unknown(attribute)
        self.daqmx.configure_sample_clock(
            task.name, request.value, task.sample_mode, task.samps_per_chan
        )
        return pb.SetTimingAttributeDoubleResponse()

    @_daqmx
    def GetTimingAttributeInt32(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute == TIMING_MODE:
            value = task.sample_mode
        elif attribute == TIMING_TYPE:
            value = SAMPLE_CLOCK if task.timed else ON_DEMAND
        else:
            raise _unknown(attribute)
        return pb.GetTimingAttributeInt32Response(value_raw=value)

    @_daqmx
    def GetTimingAttributeUInt64(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != TIMING_SAMPS:
            raise _unknown(attribute)
        return pb.GetTimingAttributeUInt64Response(value=task.samps_per_chan)

    # --- the output stream --------------------------------------------------------------------

    @_daqmx
    def GetWriteAttributeInt32(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != WRITE_REGEN_MODE:
            raise _unknown(attribute)
        return pb.GetWriteAttributeInt32Response(value_raw=task.regeneration)

    @_daqmx
    def SetWriteAttributeInt32(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != WRITE_REGEN_MODE:
            raise _unknown(attribute)
        task.regeneration = _value(request)
        return pb.SetWriteAttributeInt32Response()

    @_daqmx
    def ResetWriteAttribute(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute != WRITE_REGEN_MODE:
            raise _unknown(attribute)
        task.regeneration = ALLOW_REGENERATION
        return pb.ResetWriteAttributeResponse()

    @_daqmx
    def GetWriteAttributeUInt32(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute == WRITE_SPACE_AVAIL:
            self.daqmx.is_done(task.name)  # brings the generation up to now
            value = min(task.capacity, self.daqmx.room(task)) if task.timed else 0
        elif attribute == WRITE_NUM_CHANS:
            value = len(task.channels)
        elif attribute == WRITE_DIGITAL_LINES_BYTES_PER_CHAN:
            value = 1  # one line per channel
        else:
            raise _unknown(attribute)
        return pb.GetWriteAttributeUInt32Response(value=value)

    @_daqmx
    def GetWriteAttributeBool(self, request: Any, context: Any) -> Any:
        self._task(request)
        if _attribute(request) not in WRITE_FAULT_FLAGS:
            raise _unknown(_attribute(request))
        return pb.GetWriteAttributeBoolResponse(value=False)

    @_daqmx
    def GetWriteAttributeUInt64(self, request: Any, context: Any) -> Any:
        task, attribute = self._task(request), _attribute(request)
        if attribute == WRITE_GENERATED:
            self.daqmx.is_done(task.name)  # brings the generation up to now
            value = task.generated
        elif attribute == WRITE_CURR_POS:
            value = task.written
        else:
            raise _unknown(attribute)
        return pb.GetWriteAttributeUInt64Response(value=value)

    @_daqmx
    def WriteAnalogF64(self, request: Any, context: Any) -> Any:
        task = self._task(request)
        which = request.WhichOneof("data_layout_enum")
        layout = int(getattr(request, which)) if which else 0
        samples = request.num_samps_per_chan
        flat = np.asarray(request.write_array, dtype=np.float64)
        channels = max(1, len(task.channels))
        if samples < 0 or flat.size != samples * channels:
            samples = flat.size // channels
        if layout == GROUP_BY_SCAN_NUMBER:
            data = flat[: samples * channels].reshape(samples, channels)
        else:
            data = flat[: samples * channels].reshape(channels, samples).T
        written = self.daqmx.write(task.name, data, request.auto_start, request.timeout)
        return pb.WriteAnalogF64Response(samps_per_chan_written=written)

    @_daqmx
    def WriteAnalogWaveforms(self, request: Any, context: Any) -> Any:
        """`task.write(AnalogWaveform)`, as nidaqmx's current examples write: one waveform per
        channel, in the task's channel order, all of one length (their timing is the task's)."""
        task = self._task(request)
        columns = [np.asarray(w.y_data, dtype=np.float64) for w in request.waveforms]
        if len(columns) != len(task.channels) or len({len(c) for c in columns}) > 1:
            raise DaqmxError(
                NUM_CHANNELS_MISMATCH,
                f"Write cannot be performed: {len(columns)} waveforms of lengths "
                f"{sorted({len(c) for c in columns})} for a task of {len(task.channels)} "
                "channels.",
                0,
            )
        data = np.column_stack(columns) if columns else np.zeros((0, 0))
        written = self.daqmx.write(task.name, data, request.auto_start, request.timeout)
        return pb.WriteAnalogWaveformsResponse(samps_per_chan_written=written)

    @_daqmx
    def WriteAnalogScalarF64(self, request: Any, context: Any) -> Any:
        task = self._task(request)
        data = np.full((1, len(task.channels)), request.value)
        self.daqmx.write(task.name, data, request.auto_start, request.timeout)
        return pb.WriteAnalogScalarF64Response()

    @_daqmx
    def WriteDigitalLines(self, request: Any, context: Any) -> Any:
        task = self._task(request)
        levels = np.frombuffer(request.write_array, dtype=np.uint8).astype(bool)
        channels = max(1, len(task.channels))
        samples = levels.size // channels
        which = request.WhichOneof("data_layout_enum")
        if (int(getattr(request, which)) if which else 0) == GROUP_BY_SCAN_NUMBER:
            data = levels[: samples * channels].reshape(samples, channels)
        else:
            data = levels[: samples * channels].reshape(channels, samples).T
        written = self.daqmx.write_lines(task.name, data, request.auto_start)
        return pb.WriteDigitalLinesResponse(samps_per_chan_written=written)

    # --- the watchdog timer -------------------------------------------------------------------

    @_daqmx
    def CreateWatchdogTimerTaskEx(self, request: Any, context: Any) -> Any:
        name = self.daqmx.create_watchdog(
            request.device_name, request.session_name, request.timeout
        )
        return pb.CreateWatchdogTimerTaskExResponse(
            task=Session(name=name), new_session_initialized=True
        )

    @_daqmx
    def CfgWatchdogDOExpirStates(self, request: Any, context: Any) -> Any:
        levels = list(request.expir_state_array)
        if any(level not in (LEVEL_HIGH, LEVEL_LOW) for level in levels):
            raise DaqmxError(INVALID_ATTRIBUTE_VALUE, "The lines expire high or low here.")
        self.daqmx.configure_expiration(
            request.task.name, request.channel_names, [level == LEVEL_HIGH for level in levels]
        )
        return pb.CfgWatchdogDOExpirStatesResponse()

    @_daqmx
    def CfgWatchdogAOExpirStates(self, request: Any, context: Any) -> Any:
        self.daqmx.configure_ao_expiration(
            request.task.name, request.channel_names, list(request.expir_state_array),
            [int(kind) for kind in request.output_type_array],
        )  # fmt: skip
        return pb.CfgWatchdogAOExpirStatesResponse()

    @_daqmx
    def GetWatchdogAttributeBool(self, request: Any, context: Any) -> Any:
        if _attribute(request) != WATCHDOG_EXPIRED:
            raise _unknown(_attribute(request))
        expired = self.daqmx.watchdog_expired(request.task.name)
        return pb.GetWatchdogAttributeBoolResponse(value=expired)

    @_daqmx
    def ControlWatchdogTask(self, request: Any, context: Any) -> Any:
        which = request.WhichOneof("action_enum")
        action = int(getattr(request, which)) if which else WDT_RESET_TIMER
        self.daqmx.reset_watchdog(request.task.name, action == WDT_CLEAR_EXPIRATION)
        return pb.ControlWatchdogTaskResponse()


def _unimplemented(name: str) -> Callable[..., Any]:
    def rpc(self: DaqmxServicer, request: Any, context: grpc.ServicerContext) -> Any:
        context.abort(
            grpc.StatusCode.UNIMPLEMENTED,
            f"{name} is not implemented by helixlab's simulated NI-DAQmx device",
        )

    return rpc


_RPCS = re.findall(
    r"def (\w+)\(self, request, context\)", Path(nidaqmx_pb2_grpc.__file__).read_text()
)
for _name in _RPCS:
    if _name not in DaqmxServicer.__dict__:
        setattr(DaqmxServicer, _name, _unimplemented(_name))


class DaqmxServer:
    """The servicer on a gRPC server, on host:port (0: a free one) or, given `unix_socket`, on
    that Unix-domain socket instead (no TCP port: only who may open the file can connect)."""

    def __init__(
        self,
        daqmx: SimulatedDaqmx,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        unix_socket: Path | None = None,
    ) -> None:
        self.daqmx = daqmx
        self.host = host
        self.port = port
        self.unix_socket = unix_socket
        self._server: grpc.Server | None = None

    def start(self) -> DaqmxServer:
        options = [
            ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
            ("grpc.max_send_message_length", MAX_MESSAGE_BYTES),
        ]
        server = grpc.server(futures.ThreadPoolExecutor(max_workers=16), options=options)
        nidaqmx_pb2_grpc.add_NiDAQmxServicer_to_server(DaqmxServicer(self.daqmx), server)
        if self.unix_socket is not None:
            server.add_insecure_port(f"unix:{self.unix_socket}")
        else:
            self.port = server.add_insecure_port(f"{self.host}:{self.port}")
        server.start()
        self._server = server
        return self

    @property
    def address(self) -> str:
        """For `grpc.insecure_channel`: "host:port" or "unix:/path"."""
        if self.unix_socket is not None:
            return f"unix:{self.unix_socket}"
        return f"{self.host}:{self.port}"

    def stop(self, grace_s: float = 1.0) -> None:
        if self._server is not None:
            self._server.stop(grace_s).wait()
            self._server = None
