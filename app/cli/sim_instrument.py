"""`helixlab sim-instrument 33220a|daqmx`: a simulated instrument on the network, for any driver.

Runs until interrupted.
- 33220a: point a VISA client at TCPIP0::<host>::<port>::SOCKET with `\\n` terminations (ours:
  `drivers.agilent33220a.Agilent33220A`).
- daqmx: an NI-DAQmx device behind NI's gRPC interface; any nidaqmx program reaches it with
  `nidaqmx.Task(grpc_options=nidaqmx.GrpcSessionOptions(grpc.insecure_channel("<host>:<port>"),
  ""))` (ours: `drivers.nidaq.grpc_task_factory`). Its samples play out on the wall clock.
"""

from __future__ import annotations

import argparse
import sys
import threading
from typing import Any

from simulators.agilent33220a import Agilent33220A
from simulators.scpi_server import ScpiServer

DEFAULT_PORTS = {"33220a": 5025, "daqmx": 31763}  # SCPI raw socket; NI gRPC Device Server's


def register(commands: Any) -> None:
    p = commands.add_parser(
        "sim-instrument",
        help="serve a simulated instrument over the network",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("instrument", choices=sorted(DEFAULT_PORTS))
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (loopback)")
    p.add_argument("--port", type=int, help="port (5025 for the 33220A, 31763 for DAQmx)")
    p.add_argument("--device", default="Dev1", help="daqmx: the device's name (Dev1)")
    p.add_argument(
        "--model",
        default="PCIe-6738",
        choices=["PCIe-6738", "PCI-6259"],
        help="daqmx: 32 AO (PCIe-6738) or 4 AO (PCI-6259), both ±10 V",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    port = DEFAULT_PORTS[args.instrument] if args.port is None else args.port
    if args.instrument == "daqmx":
        return _serve_daqmx(args, port)
    try:
        server = ScpiServer(Agilent33220A(), host=args.host, port=port)
    except OSError as error:
        raise ValueError(f"cannot listen on {args.host}:{port}: {error.strerror}") from None
    print(f"simulated 33220A at {server.visa_resource} (Ctrl-C to stop)", file=sys.stderr)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop_listening()
    return 0


def _serve_daqmx(args: argparse.Namespace, port: int) -> int:
    from simulators.daqmx_grpc.device import MODELS, SimulatedDaqmx
    from simulators.daqmx_grpc.server import DaqmxServer

    daqmx = SimulatedDaqmx({args.device: MODELS[args.model]})
    try:
        server = DaqmxServer(daqmx, args.host, port).start()
    except RuntimeError as error:
        raise ValueError(f"cannot listen on {args.host}:{port}: {error}") from None
    print(
        f"simulated NI-DAQmx {args.model} {args.device} at {server.address} (Ctrl-C to stop)",
        file=sys.stderr,
    )
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0
