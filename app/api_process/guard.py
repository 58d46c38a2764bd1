"""The door in front of the API: a browser's request from another site is refused (403: the
cookies must not work for it); on a server with tokens, a request without a valid one is
refused (401) before its body is read; a body is bounded (413 beyond `max_bytes` for a
campaign's routes, `MAX_SMALL_BODY_BYTES` for every other) — so nobody without a token can make
the server read megabytes, and no body but a campaign's is parsed on the event loop at more
than a few kilobytes."""

from __future__ import annotations

import json
from collections.abc import Awaitable, Callable, MutableMapping, Sequence
from typing import Any

from starlette.requests import HTTPConnection

from app.api_process.access import Access, presented_token, same_origin

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

MAX_BODY_BYTES = 2 * 1024 * 1024  # a campaign file's text is at most 1 MB
MAX_SMALL_BODY_BYTES = 64 * 1024  # a setting, a lock, a target: a few hundred bytes
LARGE_BODIES = ("/api/v1/campaigns", "/api/v1/campaigns/text")
WITH_BODY = {"POST", "PUT", "PATCH", "DELETE"}


class RequestGuard:
    def __init__(
        self,
        app: ASGIApp,
        access: Access,
        origins: Sequence[str] = (),
        max_bytes: int = MAX_BODY_BYTES,
    ) -> None:
        self.app = app
        self.access = access
        self.origins = list(origins)
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in WITH_BODY:
            await self.app(scope, receive, send)
            return
        connection = HTTPConnection(scope)  # its headers and cookies; the body is not read
        headers = connection.headers
        limit = self.max_bytes if scope["path"] in LARGE_BODIES else MAX_SMALL_BODY_BYTES
        if not same_origin(headers, self.origins):
            await _refuse(send, 403, "a request from another site's page")
            return
        if not self.access.open and self.access.caller(presented_token(connection)) is None:
            await _refuse(send, 401, "a valid token is needed", {"www-authenticate": "Bearer"})
            return
        declared = headers.get("content-length", "")
        if declared.isdigit() and int(declared) > limit:
            await _refuse(send, 413, f"the body is over {limit} bytes")
            return
        body = bytearray()  # read here, bounded, whatever the length claimed
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            if len(body) > limit:
                await _refuse(send, 413, f"the body is over {limit} bytes")
                return
            if not message.get("more_body", False):
                break
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": bytes(body), "more_body": False}

        await self.app(scope, replay, send)


async def _refuse(
    send: Send, status: int, detail: str, extra: dict[str, str] | None = None
) -> None:
    body = json.dumps({"detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    headers += [(k.encode(), v.encode()) for k, v in (extra or {}).items()]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
