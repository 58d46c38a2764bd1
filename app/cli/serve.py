"""`helixlab serve`: the rig behind the REST/WebSocket API (OpenAPI docs at /docs).

Without --config it serves the simulated rig, paced by the wall clock (the SCPI simulator runs
in-process on loopback). Runs are recorded under the data root: --data-dir, else
$HELIXLAB_DATA_DIR, else $XDG_DATA_HOME/helixlab (~/.local/share/helixlab). On any address
but loopback it refuses to start unless the configuration has access tokens. All outputs are
zero and off at start-up and at shutdown (Ctrl-C, SIGTERM).

The server runs as the child of a small supervisor: when the server dies or hangs (no
heartbeat from the coil output, an engine that stops stepping), the supervisor kills it,
switches the generator's output off and writes 0 V on the coils through its own
connections, and records that in the run. --no-supervisor serves without one (development).
"""

from __future__ import annotations

import argparse
import gc
import ipaddress
import os
import socket
import sys
from pathlib import Path
from typing import Any

from app.cli.output import note
from app.cli.ranges import count
from app.config import load_config


def register(commands: Any) -> None:
    p = commands.add_parser(
        "serve",
        help="serve the rig's API (the simulated rig without --config)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, help="the rig's TOML file")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=count(0, 65535), default=8000)
    p.add_argument("--data-dir", type=Path, help="where runs and the catalog are kept")
    p.add_argument(
        "--virtual-time", action="store_true", help="simulation as fast as the CPU allows (tests)"
    )
    p.add_argument(
        "--no-supervisor",
        action="store_true",
        help="no supervisor process: nothing makes the outputs safe if the server dies",
    )
    p.set_defaults(handler=run)


def data_root(argument: Path | None) -> Path:
    if argument is not None:
        return argument
    if os.environ.get("HELIXLAB_DATA_DIR"):
        return Path(os.environ["HELIXLAB_DATA_DIR"])
    base = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(base) / "helixlab"


def usable_data_root(root: Path) -> Path:
    """The data root, made if need be, and writable (a clear error otherwise, before the rig)."""
    if root.exists() and not root.is_dir():
        raise ValueError(f"the data directory {root} is a file")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"cannot make the data directory {root}: {error.strerror}") from None
    if not os.access(root, os.W_OK):
        raise ValueError(f"cannot write the data directory {root}")
    return root


def check_port(host: str, port: int) -> None:
    """The address is free to listen on (said before the rig is assembled, not after)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as error:
            raise ValueError(f"cannot listen on {host}:{port}: {error.strerror}") from None


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def server_command(args: argparse.Namespace, root: Path) -> list[str]:
    """The supervised server: this command, as given, without a supervisor of its own."""
    command = [sys.executable, "-m", "app.cli", "serve", "--no-supervisor"]
    command += ["--host", args.host, "--port", str(args.port), "--data-dir", str(root.resolve())]
    if args.config is not None:
        command += ["--config", str(args.config.resolve())]
    if args.virtual_time:
        command.append("--virtual-time")
    return command


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if not is_loopback(args.host) and not config.server.tokens:
        raise ValueError(
            f"refusing to serve on {args.host} without access tokens: add [[server.tokens]] "
            "to the configuration, or serve on 127.0.0.1"
        )
    # the server's own dependencies, loaded only to serve
    from app.api_process.app import create_app
    from app.api_process.serving import SafeServer
    from app.rig_process.service import Service

    root = usable_data_root(data_root(args.data_dir))
    check_port(args.host, args.port)
    if not args.no_supervisor:
        from app.supervisor.process import supervise

        return supervise(server_command(args, root), config, root)
    note("starting the rig (the first run on a machine compiles the twin, about 20 s)")
    from app.supervisor.heartbeat import HeartbeatSender

    heartbeat = HeartbeatSender.from_environment()
    service = Service(config, root, virtual_time=args.virtual_time, heartbeat=heartbeat)
    # What start-up made (the twin, compiled code, the app) lives as long as the process: kept
    # out of the collector, a full collection stays short, and with it the heartbeat's gaps.
    gc.freeze()
    print(
        f"helixlab: serving on http://{args.host}:{args.port} (docs at /docs); data in {root}",
        file=sys.stderr,
        flush=True,
    )
    if service.read_only is not None:
        print(
            f"helixlab: READ-ONLY, nothing will be recorded: {service.read_only}",
            file=sys.stderr,
            flush=True,
        )
    SafeServer(create_app(service), service, host=args.host, port=args.port).run()
    return 0
