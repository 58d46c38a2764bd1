"""Who may do what: tokens with a role, and the operator lock for control calls.

Without tokens in the configuration everyone is an operator (the server then listens on
loopback only; `helixlab serve` refuses any other address). With tokens, each request presents
one as `Authorization: Bearer …` or the `helixlab_token` cookie; WebSockets, whose browser API
cannot set headers, may also use a `token` query parameter. Observers read (state, telemetry,
video, runs); operators also control. Control calls also need the operator lock's key, by the
`X-Helixlab-Lock` header or the `helixlab_lock` cookie.
"""

from __future__ import annotations

import secrets
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any
from urllib.parse import urlsplit

from fastapi import HTTPException, Request, WebSocket, status
from starlette.requests import HTTPConnection

from app.api_process.schemas import Role
from app.config import TokenConfig
from app.protocol import lock_digest

if TYPE_CHECKING:
    from app.api_process.context import Api

TOKEN_COOKIE = "helixlab_token"
LOCK_COOKIE = "helixlab_lock"
LOCK_HEADER = "X-Helixlab-Lock"
RANK: dict[Role, int] = {"observer": 0, "operator": 1}


@dataclass(frozen=True)
class Caller:
    role: Role
    name: str


class Access:
    def __init__(self, tokens: list[TokenConfig]) -> None:
        self._tokens = tokens

    @property
    def open(self) -> bool:
        return not self._tokens

    def caller(self, token: str | None) -> Caller | None:
        if self.open:
            return Caller("operator", "local")
        if not token:
            return None
        for known in self._tokens:
            if secrets.compare_digest(known.token.encode(), token.encode()):
                return Caller(known.role, known.name or known.role)
        return None


def api_of(request: Request | WebSocket) -> Api:
    api: Api = request.app.state.api
    return api


def presented_token(connection: HTTPConnection) -> str | None:
    """The token a request or WebSocket presents: a Bearer header, else the token cookie."""
    header = connection.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip()
    return connection.cookies.get(TOKEN_COOKIE)


def role(needed: Role) -> Callable[[Request], Awaitable[Caller]]:
    """A dependency: the caller, if their token carries at least `needed` (401, 403)."""

    async def dependency(request: Request) -> Caller:
        access: Access = request.app.state.access
        caller = access.caller(presented_token(request))
        if caller is None:
            raise HTTPException(
                status.HTTP_401_UNAUTHORIZED,
                "a valid token is needed",
                headers={"WWW-Authenticate": "Bearer"},
            )
        if RANK[caller.role] < RANK[needed]:
            raise HTTPException(status.HTTP_403_FORBIDDEN, f"{caller.role}s cannot do this")
        return caller

    return dependency


def lock_key(request: Request) -> str | None:
    return request.headers.get(LOCK_HEADER) or request.cookies.get(LOCK_COOKIE)


def holds_lock(lock: dict[str, Any] | None, key: str | None) -> bool:
    """Whether `key` is the key of the lock the rig's status describes (by its digest: the rig
    keeps the key itself, and checks it again on every control request)."""
    if lock is None or key is None:
        return False
    return secrets.compare_digest(lock_digest(key), str(lock.get("key_sha256", "")))


def same_origin(headers: Mapping[str, str], allowed: Sequence[str]) -> bool:
    """A browser's request from this server's own pages (or a configured origin): its Origin,
    if it sent one, names this host. Without this, a page elsewhere could use the cookies
    (cross-site WebSocket hijacking, forged POSTs). Non-browser clients send no Origin."""
    origin = headers.get("origin")
    if origin is None or origin in allowed:
        return True
    return urlsplit(origin).netloc == headers.get("host", "")


def websocket_caller(websocket: WebSocket) -> Caller | None:
    token = presented_token(websocket) or websocket.query_params.get("token")
    caller: Caller | None = websocket.app.state.access.caller(token)
    return caller
