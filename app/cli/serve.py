"""`helixlab serve`: the rig behind the REST/WebSocket API (OpenAPI docs at /docs).

Without --config it serves the simulated rig, paced by the wall clock (the SCPI simulator runs
in the rig's process on loopback). Runs are recorded under the data root: --data-dir, else
$HELIXLAB_DATA_DIR, else $XDG_DATA_HOME/helixlab (~/.local/share/helixlab). On any address
but loopback it refuses to start unless the configuration has access tokens, and TLS: its own
(--tls-cert and --tls-key, or [server] tls_certfile and tls_keyfile: HTTPS and WSS), or a
reverse proxy that terminates it, named by [server] trusted_proxy. All outputs are zero and
off at start-up and at shutdown (Ctrl-C, SIGTERM).

Three processes: a small supervisor starts the rig's process (the engine and the instruments,
at a higher scheduling priority where the OS allows it; no TCP port) and the API's (the web);
they talk over a Unix socket. When the rig dies or hangs (no heartbeat from the coil output,
an engine that stops stepping), the supervisor kills it, switches the generator's output off
and writes 0 V on the coils through its own connections, and records that in the run. When
the API dies, the supervisor starts it again; the experiment goes on. --no-supervisor runs the
rig and the API in one process (development: nothing makes the outputs safe if it dies, and
the web shares the loop's interpreter).
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import signal
import socket
import sys
from pathlib import Path
from typing import Any

from app import journal
from app.api_process.transport import check_transport, is_loopback, with_tls
from app.cli.output import note
from app.cli.ranges import count
from app.config import RigConfig, load_config
from app.hardware_chain import hardware_chain, refusal
from app.presets import resolved
from app.protocol import runtime_directory
from app.records.secrets_redacted import tighten
from app.supervisor.claims import claim_all


def register(commands: Any) -> None:
    p = commands.add_parser(
        "serve",
        help="serve the rig's API (the simulated rig without --config)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--config", type=Path, help="the rig's TOML file, or a preset's name (helixlab presets)"
    )
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=count(0, 65535), default=8000)
    p.add_argument("--data-dir", type=Path, help="where runs and the catalog are kept")
    p.add_argument("--tls-cert", type=Path, help="HTTPS and WSS: the certificate (PEM, chain)")
    p.add_argument("--tls-key", type=Path, help="… and its private key (PEM)")
    p.add_argument(
        "--virtual-time",
        action="store_true",
        help="simulation as fast as the CPU allows, at the camera's rate while idle (tests)",
    )
    p.add_argument(
        "--no-supervisor",
        action="store_true",
        help="no supervisor process: nothing makes the outputs safe if the server dies",
    )
    p.set_defaults(handler=run)


STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


log = logging.getLogger("helixlab.serve")


def say(message: str) -> None:
    log.info(message)


def data_root(argument: Path | None) -> Path:
    if argument is not None:
        return argument
    if os.environ.get("HELIXLAB_DATA_DIR"):
        return Path(os.environ["HELIXLAB_DATA_DIR"])
    base = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(base) / "helixlab"


def usable_data_root(root: Path) -> Path:
    """The data root, made if need be (0700), and writable (a clear error otherwise, before the
    rig); what it holds readable by this user alone: what this process and its children make
    from now on (umask 077), and what an earlier server left looser (tightened, and said)."""
    if root.exists() and not root.is_dir():
        raise ValueError(f"the data directory {root} is a file")
    os.umask(0o077)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"cannot make the data directory {root}: {error.strerror}") from None
    if not os.access(root, os.W_OK):
        raise ValueError(f"cannot write the data directory {root}")
    tightened = tighten(root)
    if tightened:
        say(f"the data directory {root}: {tightened} files and folders readable by others made "
            "private (0700 folders, 0600 files)")  # fmt: skip
    return root


def check_port(host: str, port: int) -> None:
    """The address is free to listen on (said before the rig is assembled, not after)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as error:
            raise ValueError(f"cannot listen on {host}:{port}: {error.strerror}") from None


def rig_command(args: argparse.Namespace, root: Path) -> list[str]:
    """The rig's process, for the supervisor to start."""
    command = [sys.executable, "-m", "app.rig_process", "--data-dir", str(root.resolve())]
    if args.config is not None:
        command += ["--config", str(args.config.resolve())]
    if args.virtual_time:
        command.append("--virtual-time")
    return command


def api_command(args: argparse.Namespace, root: Path) -> list[str]:
    """The API's process, for the supervisor to start (and start again)."""
    command = [sys.executable, "-m", "app.api_process", "--data-dir", str(root.resolve())]
    command += ["--host", args.host, "--port", str(args.port)]
    if args.config is not None:
        command += ["--config", str(args.config.resolve())]
    if args.tls_cert is not None and args.tls_key is not None:
        command += ["--tls-cert", str(args.tls_cert.resolve())]
        command += ["--tls-key", str(args.tls_key.resolve())]
    return command


def run(args: argparse.Namespace) -> int:
    journal.configure("serve")
    if args.config is not None:  # a preset's name becomes its file, for the processes started
        args.config = resolved(args.config, "rigs")
    config = with_tls(load_config(args.config), args.tls_cert, args.tls_key)
    if not is_loopback(args.host) and not config.server.tokens:
        raise ValueError(
            f"refusing to serve on {args.host} without access tokens: add [[server.tokens]] "
            "to the configuration, or serve on 127.0.0.1"
        )
    chain = hardware_chain(config)
    why_not = refusal(chain)
    if why_not is not None:
        raise ValueError(why_not)
    for waiver in chain.waivers:
        say(f"SAFETY WAIVED: {waiver}")
    say(f"the API: {check_transport(config.server, args.host)}")
    root = usable_data_root(data_root(args.data_dir))
    try:  # where the rig's socket goes: said now, not as a traceback of each process
        runtime_directory()
    except PermissionError as error:
        raise ValueError(
            f"the runtime directory is not safe for the rig's socket: {error} (set "
            "HELIXLAB_RUNTIME_DIR to a directory of this user's, mode 0700)"
        ) from None
    claims = claim_all(config, root.resolve())  # before any priority, catalog or instrument
    try:
        check_port(args.host, args.port)
        if not args.no_supervisor:
            from app.supervisor.process import supervise

            rig, api = rig_command(args, root), api_command(args, root)
            tls = args.tls_cert is not None or config.server.tls_certfile is not None
            return supervise(
                rig, api, config, root, virtual_time=args.virtual_time,
                api_address=(args.host, args.port, tls),
            )  # fmt: skip
        return in_one_process(config, root, args.host, args.port, args.virtual_time)
    finally:
        for held in claims:
            held.release()


def in_one_process(config: RigConfig, root: Path, host: str, port: int, virtual_time: bool) -> int:
    """The rig and the API in threads of this process, over the rig's socket as ever. A stop
    signal switches the outputs off first; uvicorn passes it on once it has stopped, which
    here is only noted, so that the rig is closed (its run too) before the process ends."""
    from app.api_process.app import create_app
    from app.api_process.serving import ApiServer
    from app.api_process.transport import uvicorn_transport
    from app.rig_process.host import RigHost

    received: list[int] = []
    previous = {s: signal.signal(s, lambda n, _: received.append(n)) for s in STOP_SIGNALS}
    try:
        note("starting the rig (the first run on a machine compiles the twin, about 20 s)")
        with RigHost(config, root, virtual_time=virtual_time) as rig:
            # What start-up made (the twin, compiled code) lives as long as the process: kept
            # out of the collector, a full collection stays short.
            gc.freeze()
            scheme = "https" if config.server.tls_certfile else "http"
            say(f"serving on {scheme}://{host}:{port} (docs at /docs); data in {root}")
            if rig.service.read_only is not None:
                say(f"READ-ONLY, nothing will be recorded: {rig.service.read_only}")
            if received:  # stopped while it started: nothing to serve
                rig.make_safe(f"signal {signal.Signals(received[0]).name}")
                return 0
            app = create_app(config, root, rig.socket_path)
            transport = uvicorn_transport(config.server)
            ApiServer(app, host=host, port=port, on_stop=rig.make_safe, transport=transport).run()
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    return 0
