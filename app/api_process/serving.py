"""uvicorn around the service, with stopping made safe: a stop signal switches the outputs off
first (through the engine, or past it if it hangs), and clients get `GRACE_S` to finish, so a
client that never reads cannot keep the transducer on or the process alive."""

from __future__ import annotations

import signal
from types import FrameType
from typing import Any

import uvicorn

from app.rig_process.service import Service

GRACE_S = 2  # seconds clients get to finish once a stop signal came


class SafeServer(uvicorn.Server):
    def __init__(self, app: Any, service: Service, *, host: str, port: int) -> None:
        config = uvicorn.Config(
            app, host=host, port=port, log_level="warning", timeout_graceful_shutdown=GRACE_S
        )
        super().__init__(config)
        self._service = service
        self._made_safe = False

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        if not self._made_safe:
            self._made_safe = True
            self._service.make_safe(f"signal {signal.Signals(sig).name}")
        super().handle_exit(sig, frame)
