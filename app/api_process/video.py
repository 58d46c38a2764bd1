"""The video clients see: frames from the rig's ring at the display's rate, each read once and
JPEG-encoded once for every client (once more with the overlay, if a client asked for it).

The rig writes images into the ring only while someone watches, at `[server] display_fps`
whatever the camera's rate (recording keeps every frame, in the rig). Encoding runs on a
thread of its own, so neither a report nor a slow client can hold the video up; a client that
reads slowly gets the latest frame, never a queue.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import struct
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from app.api_process.link import RigLink
from app.protocol import Op, RigError

log = logging.getLogger(__name__)
JPEG_QUALITY = 85
GREEN, RED, BLUE = (0, 200, 0), (0, 0, 255), (255, 128, 0)
FRAME_NUMBER = struct.Struct(">Q")  # the header of every video message


@dataclass(eq=False)  # compared and hashed by identity: one per client
class VideoClient:
    overlay: bool = False
    every: int = 1  # one in `every` of the frames shown
    latest: bytes | None = None
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    shown: int = 0


def overlay(
    telemetry: dict[str, Any] | None, image: NDArray[np.uint8], view: dict[str, Any]
) -> NDArray[np.uint8]:
    """The frame in colour with the two regions, the detected swimmer and the target, where
    the vision's formula puts them (`ViewReply` says how)."""
    picture = np.asarray(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    xy, xz, mm_per_px = view["xy"], view["xz"], view["mm_per_px"]
    for region in (xy, xz):
        corner = (region["x"] + region["width"] - 1, region["y"] + region["height"] - 1)
        cv2.rectangle(picture, (region["x"], region["y"]), corner, BLUE, 1)

    def mark(position: list[float], colour: tuple[int, int, int]) -> None:
        x, y, z = position
        for region, lateral, sign in ((xy, y, view["y_sign"]), (xz, z, view["z_sign"])):
            column = region["x"] + (x - view["x_origin_mm"]) / mm_per_px
            row = region["y"] + 0.5 * (region["height"] - 1) + sign * lateral / mm_per_px
            cv2.drawMarker(picture, (round(column), round(row)), colour, cv2.MARKER_CROSS, 15, 2)

    if telemetry is not None:
        estimate = telemetry.get("estimate") or {}
        if estimate.get("found"):
            mark([estimate["x_mm"], estimate["y_mm"], estimate["z_mm"]], GREEN)
        if telemetry.get("target_mm") is not None:
            mark(telemetry["target_mm"], RED)
    return picture


def jpeg(picture: NDArray[np.uint8]) -> bytes | None:
    ok, data = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return bytes(data) if ok else None


class VideoHub:
    def __init__(self, link: RigLink, display_fps: float) -> None:
        self._link = link
        self.display_fps = display_fps
        self._clients: set[VideoClient] = set()
        self._pending: dict[str, Any] | None = None
        self._task: asyncio.Task[None] | None = None
        self._asking: asyncio.Task[None] | None = None
        self._encoder = ThreadPoolExecutor(1, thread_name_prefix="video")
        self.frames_shown = 0  # images read from the ring and sent on
        self.jpegs_encoded = 0
        link.frame_listeners.append(self._frame)
        link.on_connect.append(self._ask)

    @property
    def clients(self) -> int:
        return len(self._clients)

    def attach(self, overlay_on: bool, every: int) -> VideoClient:
        client = VideoClient(overlay_on, every)
        self._clients.add(client)
        if len(self._clients) == 1:
            self._ask_soon()
        return client

    def detach(self, client: VideoClient) -> None:
        self._clients.discard(client)
        if not self._clients:
            self._ask_soon()

    def _ask_soon(self) -> None:
        if self._asking is None or self._asking.done():
            self._asking = asyncio.create_task(self._ask())

    async def _ask(self) -> None:
        """Images into the ring at the display's rate while anyone watches, else none."""
        with contextlib.suppress(RigError):
            await self._link.request(Op.FRAMES, {"fps": self.display_fps if self._clients else 0})

    def _frame(self, message: dict[str, Any]) -> None:
        """An image the rig wrote into the ring: the latest is encoded, older ones skipped."""
        if not self._clients:
            return
        self._pending = message
        if self._task is None or self._task.done():
            self._task = asyncio.create_task(self._encode_pending())

    async def _encode_pending(self) -> None:
        loop = asyncio.get_running_loop()
        while (message := self._pending) is not None:
            self._pending = None
            ring = self._link.ring
            image = None if ring is None else ring.read(message["slot"], message["sequence"])
            if image is None:
                continue  # overwritten before it was read: a newer one is coming
            frame = int(message["frame"])
            variants = {client.overlay for client in self._clients}
            telemetry = self._link.telemetry_of(frame)
            view = self._link.rig["view"]
            encoded = await loop.run_in_executor(
                self._encoder, self._encode, image, variants, telemetry, view
            )
            self.frames_shown += 1
            self.jpegs_encoded += len(encoded)
            header = FRAME_NUMBER.pack(frame)
            for client in self._clients:
                data = encoded.get(client.overlay)
                if data is not None and client.shown % client.every == 0:
                    client.latest = header + data
                    client.ready.set()
                client.shown += 1

    @staticmethod
    def _encode(
        image: NDArray[np.uint8],
        variants: set[bool],
        telemetry: dict[str, Any] | None,
        view: dict[str, Any],
    ) -> dict[bool, bytes]:
        encoded = {}
        for with_overlay in variants:
            data = jpeg(overlay(telemetry, image, view) if with_overlay else image)
            if data is not None:
                encoded[with_overlay] = data
        return encoded

    def close(self) -> None:
        self._encoder.shutdown(wait=False, cancel_futures=True)
