"""`python -m app.api_process`: the API's process, as the supervisor starts it (and restarts it
when it dies). It lowers its priority first, before any import starts a thread, so that the
rig's process gets the CPU ahead of it; then it waits for the rig's socket and serves."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from app import journal
from app.api_process.transport import with_tls
from app.config import load_config
from app.supervisor.priority import lower_priority

log = logging.getLogger("helixlab.api")


def say(message: str) -> None:
    log.info(message)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.api_process", description=__doc__)
    parser.add_argument("--config", type=Path)
    parser.add_argument("--data-dir", type=Path, required=True)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--tls-cert", type=Path)
    parser.add_argument("--tls-key", type=Path)
    args = parser.parse_args(argv)
    journal.configure("api")
    config = with_tls(load_config(args.config), args.tls_cert, args.tls_key)
    priority = lower_priority(config.supervisor.api_nice)

    from app.api_process.app import create_app  # FastAPI, OpenCV: after the priority
    from app.api_process.serving import ApiServer
    from app.api_process.transport import uvicorn_transport
    from app.protocol import rig_socket

    socket_path = rig_socket(args.data_dir)
    app = create_app(config, args.data_dir, socket_path, priority=priority, bound_host=args.host)
    scheme = "https" if config.server.tls_certfile else "http"
    say(f"{priority}; serving {scheme}://{args.host}:{args.port} for the rig at {socket_path}")
    transport = uvicorn_transport(config.server)
    ApiServer(app, host=args.host, port=args.port, transport=transport).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
