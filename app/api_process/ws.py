"""WebSockets: telemetry (events and snapshots) and JPEG video, at the display's rate.

A telemetry message is the rig's own encoding, forwarded as it came. A video message is the
frame's number (8 bytes, big-endian, unsigned) and then its JPEG, so a client can draw its own
overlay from the telemetry of the same frame.

Each client holds only the latest snapshot and frame; a slow client skips them, never slows
anyone else, and nothing a client does reaches the rig's process.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator

from fastapi import APIRouter, WebSocket, WebSocketDisconnect, status

from app.api_process.access import api_of, same_origin, websocket_caller

router = APIRouter(prefix="/api/v1/ws")
MAX_EVERY = 3600  # one in 3600: two minutes at 30 fps
MAX_FPS = 1000.0


async def _decimation(websocket: WebSocket) -> int | None:
    """`every` from the query (1 by default); a bad one closes the socket saying why."""
    text = websocket.query_params.get("every", "1")
    if text.isdigit() and 1 <= int(text) <= MAX_EVERY:
        return int(text)
    reason = f"every must be a whole number from 1 to {MAX_EVERY}, not {text[:20]!r}"
    await websocket.close(code=status.WS_1008_POLICY_VIOLATION, reason=reason)
    return None


async def _rate(websocket: WebSocket, default_fps: float) -> float | None:
    """`max_fps` from the query (the display's rate by default); a bad one closes the socket."""
    text = websocket.query_params.get("max_fps")
    if text is None:
        return default_fps
    try:
        fps = float(text)
    except ValueError:
        fps = -1.0
    if 0 < fps <= MAX_FPS:
        return fps
    reason = f"max_fps must be a number above 0, at most {MAX_FPS:g}, not {text[:20]!r}"
    await websocket.close(code=status.WS_1008_POLICY_VIOLATION, reason=reason)
    return None


async def _accepted(websocket: WebSocket) -> bool:
    allowed = api_of(websocket).config.server.cors_origins
    if not same_origin(websocket.headers, allowed):
        await websocket.close(
            code=status.WS_1008_POLICY_VIOLATION, reason="a WebSocket from another site"
        )
        return False
    if websocket_caller(websocket) is None:
        await websocket.close(
            code=status.WS_1008_POLICY_VIOLATION, reason="a valid token is needed"
        )
        return False
    await websocket.accept()
    return True


async def _next(ready: asyncio.Event) -> None:
    await ready.wait()
    ready.clear()


@contextlib.asynccontextmanager
async def _watched(websocket: WebSocket, ready: asyncio.Event) -> AsyncIterator[asyncio.Event]:
    """An event set once the client has gone: it closed, or the server is stopping (uvicorn
    tells only a handler that receives, and clients send these sockets nothing). `ready` is set
    then too, so that a handler waiting for something to send ends at once, rather than being
    cancelled (an ERROR and its traceback in the journal) when the shutdown's grace is over."""
    gone = asyncio.Event()

    async def watch() -> None:
        with contextlib.suppress(WebSocketDisconnect, RuntimeError):
            while (await websocket.receive())["type"] != "websocket.disconnect":
                pass  # anything a client sends is ignored
        gone.set()
        ready.set()

    watcher = asyncio.create_task(watch())
    try:
        yield gone
    finally:
        watcher.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await watcher


@router.websocket("/telemetry")
async def telemetry(websocket: WebSocket) -> None:
    """Every event, and the snapshot of one frame in `every` (1–3600), at most `max_fps` a
    second (default: `[server] display_fps`; up to 1000, beyond the camera's rate: all)."""
    if not await _accepted(websocket) or (every := await _decimation(websocket)) is None:
        return
    api = api_of(websocket)
    if (max_fps := await _rate(websocket, api.config.server.display_fps)) is None:
        return
    client = api.link.attach(every, max_fps)
    try:
        async with _watched(websocket, client.ready) as gone:
            while not gone.is_set():
                await _next(client.ready)
                while client.events:
                    await websocket.send_text(client.events.popleft())
                snapshot, client.latest = client.latest, None
                if snapshot is not None:
                    await websocket.send_text(snapshot)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        api.link.detach(client)


@router.websocket("/video")
async def video(websocket: WebSocket, overlay_on: bool = False) -> None:
    """JPEG frames as binary messages at the display's rate (`[server] display_fps`), `every=n`
    (1–3600) one in n of them; `overlay_on=true` draws regions, swimmer and target."""
    if not await _accepted(websocket) or (every := await _decimation(websocket)) is None:
        return
    hub = api_of(websocket).video
    if hub is None:
        await websocket.close(code=status.WS_1013_TRY_AGAIN_LATER, reason="starting")
        return
    client = hub.attach(overlay_on, every)
    try:
        async with _watched(websocket, client.ready) as gone:
            while not gone.is_set():
                await _next(client.ready)
                message, client.latest = client.latest, None
                if message is not None:
                    await websocket.send_bytes(message)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.detach(client)
