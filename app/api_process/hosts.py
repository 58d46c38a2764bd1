"""The names this server answers to: a request whose Host is another is refused (421 for HTTP;
a WebSocket is closed before it is accepted).

A same-origin check alone lets DNS rebinding through: a page on `rebind.example`, whose name
re-resolves to 127.0.0.1 after it loads, sends Host and Origin both `rebind.example:PORT`, the
same site to the browser and to an origin check, and reached the tokenless loopback default
(the audit took the lock, jogged and queued a campaign so). The server answers to the loopback
names, the address it is bound to, and `[server] hosts` (the names a lab gives it) only.
"""

from __future__ import annotations

import json
from collections.abc import Awaitable, Callable, MutableMapping, Sequence
from typing import Any

Scope = MutableMapping[str, Any]
ASGIApp = Callable[[Scope, Any, Any], Awaitable[None]]

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
WILDCARDS = ("0.0.0.0", "::", "")


def hostname(header: str) -> str:
    """The name in a Host header, without its port, lower case ("[::1]:8000" → "::1")."""
    header = header.strip().lower()
    if header.startswith("["):
        return header[1 : header.find("]")] if "]" in header else header
    return header.rsplit(":", 1)[0] if header.count(":") == 1 else header


def allowed_names(configured: Sequence[str], bound_host: str) -> frozenset[str]:
    names = {*LOOPBACK_NAMES, *(hostname(n) for n in configured)}
    if bound_host not in WILDCARDS:
        names.add(hostname(bound_host) if ":" not in bound_host.strip("[]") else bound_host)
    return frozenset(names)


class HostGuard:
    def __init__(self, app: ASGIApp, names: frozenset[str]) -> None:
        self.app = app
        self.names = names

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        name = hostname(headers.get(b"host", b"").decode("latin-1"))
        if name in self.names:
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":
            await receive()  # websocket.connect
            await send({"type": "websocket.close", "code": 1008, "reason": "unknown Host"})
            return
        detail = (
            f"this server does not answer to the name {name[:100]!r}; add it to [server] hosts "
            "if it is one of this rig's"
        )
        body = json.dumps({"detail": detail}).encode()
        await send({
            "type": "http.response.start",
            "status": 421,
            "headers": [(b"content-type", b"application/json"),
                        (b"content-length", str(len(body)).encode())],
        })  # fmt: skip
        await send({"type": "http.response.body", "body": body})
