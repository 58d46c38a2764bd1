"""Connections nobody may hold: a request's headers must all come within `HEADER_TIMEOUT_S`
of the connection (uvicorn bounds only the idle time between requests, so a client that sends
its headers a byte at a time, or never, held its connection — and one file descriptor — for
ever: 4,200 of them under the unit's file limit made fresh requests wait 9 s, and the loop
logged a traceback for every accept that failed, 405 MB in a minute). Accept errors are said
once per `ACCEPT_ERROR_EVERY_S`, with how many there were; the process's open-file limit is
raised to what the system allows it.
"""

from __future__ import annotations

import asyncio
import logging
import resource
import time
from typing import Any

from uvicorn.protocols.http.h11_impl import H11Protocol

HEADER_TIMEOUT_S = 10.0  # from the connection to its request's last header line
IDLE_TIMEOUT_S = 5  # s, between requests on a kept-alive connection (uvicorn's own)
MAX_CONCURRENCY = 20_000  # connections or requests at once; beyond, 503 at once
ACCEPT_ERROR_EVERY_S = 10.0
OPEN_FILES_WANTED = 65_536

log = logging.getLogger("helixlab.api")


class HeaderBoundedH11(H11Protocol):
    """uvicorn's HTTP/1.1 protocol, closing a connection whose request has not begun (all its
    headers read) within `HEADER_TIMEOUT_S`."""

    _headers_due: asyncio.TimerHandle | None = None
    _began = False  # a request's headers have all come

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._headers_due = self.loop.call_later(HEADER_TIMEOUT_S, self._headers_late)

    def handle_events(self) -> None:
        super().handle_events()
        cycle: object | None = self.cycle  # None until a request has begun
        if cycle is not None and self._headers_due is not None:
            self._began = True
            self._headers_due.cancel()
            self._headers_due = None

    def connection_lost(self, exc: Exception | None) -> None:
        if self._headers_due is not None:
            self._headers_due.cancel()
            self._headers_due = None
        super().connection_lost(exc)

    def _headers_late(self) -> None:
        self._headers_due = None
        if not self._began and not self.transport.is_closing():
            self.transport.close()


class AcceptErrors:
    """The loop's exception handler: a failed accept (out of file descriptors, say) said once
    per `ACCEPT_ERROR_EVERY_S` with a count; anything else as asyncio says it."""

    def __init__(self) -> None:
        self.said_at_s = -float("inf")
        self.unsaid = 0

    def __call__(self, loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        if not str(context.get("message", "")).startswith("socket.accept()"):
            loop.default_exception_handler(context)
            return
        now_s = time.monotonic()
        if now_s - self.said_at_s < ACCEPT_ERROR_EVERY_S:
            self.unsaid += 1
            return
        log.warning(
            "cannot accept connections: %s (%d more since the last time said)",
            context.get("exception"),
            self.unsaid,
        )
        self.said_at_s, self.unsaid = now_s, 0


def raise_open_files_limit() -> int:
    """The soft limit on open files raised towards `OPEN_FILES_WANTED`, within the hard one;
    the limit now."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    wanted = OPEN_FILES_WANTED if hard == resource.RLIM_INFINITY else min(hard, OPEN_FILES_WANTED)
    if soft < wanted:
        resource.setrlimit(resource.RLIMIT_NOFILE, (wanted, hard))
        soft = wanted
    return soft
