"""uvicorn for the API, with stopping bounded: clients get `GRACE_S` to finish once a stop signal
came, so a client that never reads cannot keep the process alive; no connection is held
without a request, nor idle, for long (`app.api_process.connections`). In one process with the rig
(`helixlab serve --no-supervisor`), `on_stop` switches the outputs off first."""

from __future__ import annotations

import asyncio
import signal
from collections.abc import Callable
from types import FrameType
from typing import Any

import uvicorn

from app.api_process.connections import (
    IDLE_TIMEOUT_S,
    MAX_CONCURRENCY,
    AcceptErrors,
    HeaderBoundedH11,
    raise_open_files_limit,
)

GRACE_S = 2  # seconds clients get to finish once a stop signal came
WS_MAX_MESSAGE_BYTES = 4096  # clients send the WebSockets nothing; uvicorn would buffer 16 MB


class ApiServer(uvicorn.Server):
    def __init__(
        self,
        app: Any,
        *,
        host: str,
        port: int,
        on_stop: Callable[[str], None] | None = None,
        transport: dict[str, Any] | None = None,
    ) -> None:
        """`transport`: TLS and whose forwarded headers to believe (`uvicorn_transport`)."""
        config = uvicorn.Config(
            app,
            host=host,
            port=port,
            log_level="warning",
            timeout_graceful_shutdown=GRACE_S,
            ws_max_size=WS_MAX_MESSAGE_BYTES,
            http=HeaderBoundedH11,
            timeout_keep_alive=IDLE_TIMEOUT_S,
            limit_concurrency=MAX_CONCURRENCY,
            **(transport or {"proxy_headers": False}),
        )
        super().__init__(config)
        self._on_stop = on_stop
        self.open_files = raise_open_files_limit()

    async def startup(self, sockets: Any = None) -> None:
        asyncio.get_running_loop().set_exception_handler(AcceptErrors())
        await super().startup(sockets)

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        on_stop, self._on_stop = self._on_stop, None
        if on_stop is not None:
            on_stop(f"signal {signal.Signals(sig).name}")
        super().handle_exit(sig, frame)
