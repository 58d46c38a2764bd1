"""Benchmarks of the coil path through nidaqmx's gRPC interpreter to the simulated NI-DAQmx
device: one write round trip (a 10 ms chunk of three channels, one WriteAnalogF64 RPC), and the
loop's latency at 30 fps on the wall clock with the coils on that path."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np
from nidaqmx.constants import AcquisitionType, FillMode

from app.bench.loop import loop_latency
from app.config import RigConfig
from drivers.nidaq import grpc_task_factory
from simulators.daqmx_grpc.device import SimulatedDaqmx
from simulators.daqmx_grpc.server import DaqmxServer

RATE_HZ, CHUNK = 20_000.0, 200


def rpc_round_trip(writes: int) -> dict[str, Any]:
    server = DaqmxServer(SimulatedDaqmx()).start()
    factory, close_channel = grpc_task_factory(server.address)
    try:
        task = factory()
        task.ao_channels.add_ao_voltage_chan("Dev1/ao0:2")
        task.timing.cfg_samp_clk_timing(RATE_HZ, sample_mode=AcquisitionType.CONTINUOUS)
        chunk = np.zeros((3, CHUNK))
        task.write(chunk, auto_start=True)  # regenerating: each write replaces the loop, no wait
        interpreter, handle = task._interpreter, task._handle
        layout = FillMode.GROUP_BY_CHANNEL.value
        samples_us = []
        for _ in range(writes):
            started = time.perf_counter()
            interpreter.write_analog_f64(handle, CHUNK, False, 10.0, layout, chunk)
            samples_us.append((time.perf_counter() - started) * 1e6)
        task.close()
    finally:
        close_channel()
        server.stop()
    return {"daqmx_grpc_rpc_us": statistics.median(samples_us)}


def daqmx_benchmarks(seconds: float, writes: int) -> dict[str, Any]:
    grpc_rig = RigConfig.model_validate({"coils": {"backend": "daqmx-grpc"}})
    return rpc_round_trip(writes) | loop_latency(seconds, grpc_rig, suffix="_daqmx_grpc")
