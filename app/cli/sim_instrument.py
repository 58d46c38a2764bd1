"""`helixlab sim-instrument 33220a`: a simulated instrument on the network, for any driver.

Runs until interrupted. Point a VISA client at TCPIP0::<host>::<port>::SOCKET with `\\n`
terminations (ours: `drivers.agilent33220a.Agilent33220A`).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from simulators.agilent33220a import Agilent33220A
from simulators.scpi_server import ScpiServer


def register(commands: Any) -> None:
    p = commands.add_parser(
        "sim-instrument",
        help="serve a simulated instrument over TCP",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("instrument", choices=["33220a"])
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (loopback)")
    p.add_argument("--port", type=int, default=5025, help="TCP port (5025, the SCPI raw socket)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    try:
        server = ScpiServer(Agilent33220A(), host=args.host, port=args.port)
    except OSError as error:
        raise ValueError(f"cannot listen on {args.host}:{args.port}: {error.strerror}") from None
    print(f"simulated 33220A at {server.visa_resource} (Ctrl-C to stop)", file=sys.stderr)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop_listening()
    return 0
