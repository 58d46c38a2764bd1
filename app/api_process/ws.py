"""WebSockets: telemetry (state changes, events, per-frame snapshots) and JPEG video.

A video message is the frame's number (8 bytes, big-endian, unsigned) and then its JPEG, so a
client can draw its own overlay from the telemetry of the same frame.

Each client holds only the latest snapshot; a slow client skips frames, never slows the
engine (the engine thread hands each message to the event loop once, `service.Hub`).
"""

from __future__ import annotations

import asyncio
import struct

import cv2
import numpy as np
from fastapi import APIRouter, WebSocket, WebSocketDisconnect, status
from numpy.typing import NDArray

from app.api_process.access import same_origin, service_of, websocket_caller
from app.api_process.schemas import event_json, telemetry_json
from app.loop.telemetry import Snapshot
from app.loop.vision import VisionSettings
from app.rig_process.service import Subscriber

router = APIRouter(prefix="/api/v1/ws")
JPEG_QUALITY = 85
GREEN, RED, BLUE = (0, 200, 0), (0, 0, 255), (255, 128, 0)
FRAME_NUMBER = struct.Struct(">Q")  # the header of every video message


MAX_EVERY = 3600  # one snapshot in 3600: two minutes at 30 fps


async def _decimation(websocket: WebSocket) -> int | None:
    """`every` from the query (1 by default); a bad one closes the socket saying why."""
    text = websocket.query_params.get("every", "1")
    if text.isdigit() and 1 <= int(text) <= MAX_EVERY:
        return int(text)
    reason = f"every must be a whole number from 1 to {MAX_EVERY}, not {text[:20]!r}"
    await websocket.close(code=status.WS_1008_POLICY_VIOLATION, reason=reason)
    return None


async def _accepted(websocket: WebSocket) -> bool:
    allowed = service_of(websocket).config.server.cors_origins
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


async def _latest(subscriber: Subscriber) -> None:
    await subscriber.ready.wait()
    subscriber.ready.clear()


@router.websocket("/telemetry")
async def telemetry(websocket: WebSocket) -> None:
    """`every=n` (1–3600): one snapshot in n (events always)."""
    if not await _accepted(websocket) or (every := await _decimation(websocket)) is None:
        return
    hub = service_of(websocket).hub
    subscriber = hub.attach(every)
    try:
        while True:
            await _latest(subscriber)
            while subscriber.events:
                await websocket.send_json(event_json(subscriber.events.popleft()))
            snapshot, subscriber.latest = subscriber.latest, None
            if snapshot is not None:
                await websocket.send_json(telemetry_json(snapshot))
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.detach(subscriber)


def overlay(
    snapshot: Snapshot, image: NDArray[np.uint8], settings: VisionSettings
) -> NDArray[np.uint8]:
    """The frame in colour with the two regions, the detected swimmer and the target."""
    picture = np.asarray(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    xy, xz, mm_per_px = settings.xy, settings.xz, settings.mm_per_px
    for region in (xy, xz):
        cv2.rectangle(
            picture,
            (region.x, region.y),
            (region.x + region.width - 1, region.y + region.height - 1),
            BLUE,
            1,
        )

    def mark(position: tuple[float, float, float], colour: tuple[int, int, int]) -> None:
        """At the pixels the vision's formula maps `position` to, in both views."""
        x, y, z = position
        for region, lateral, sign in ((xy, y, settings.y_sign), (xz, z, settings.z_sign)):
            column = region.x + (x - settings.x_origin_mm) / mm_per_px
            row = region.y + 0.5 * (region.height - 1) + sign * lateral / mm_per_px
            cv2.drawMarker(picture, (round(column), round(row)), colour, cv2.MARKER_CROSS, 15, 2)

    if snapshot.estimate is not None and snapshot.estimate.position_mm is not None:
        mark(snapshot.estimate.position_mm, GREEN)
    if snapshot.target_mm is not None:
        mark(snapshot.target_mm, RED)
    return picture


@router.websocket("/video")
async def video(websocket: WebSocket, overlay_on: bool = False) -> None:
    """JPEG frames as binary messages, `every=n` (1–3600) one in n; `overlay_on=true` draws
    regions, swimmer and target."""
    if not await _accepted(websocket) or (every := await _decimation(websocket)) is None:
        return
    service = service_of(websocket)
    settings = service.engine.vision
    subscriber = service.hub.attach(every)
    try:
        while True:
            await _latest(subscriber)
            subscriber.events.clear()
            snapshot, subscriber.latest = subscriber.latest, None
            if snapshot is None or snapshot.image is None:
                continue

            def encode(s: Snapshot = snapshot, image: NDArray[np.uint8] = snapshot.image) -> bytes:
                picture = overlay(s, image, settings) if overlay_on else image
                ok, data = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                return FRAME_NUMBER.pack(s.frame) + bytes(data) if ok else b""

            message = await asyncio.to_thread(encode)
            if message:
                await websocket.send_bytes(message)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        service.hub.detach(subscriber)
