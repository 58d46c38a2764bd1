"""The API's connection to the rig's process (`app.protocol`).

It keeps what the rig last said — its description, its status, the engine's mode and latest
telemetry — so that `GET /state` and the settings never cost the rig anything; it fans each
telemetry message and event out to the WebSocket clients as the rig encoded them; it sends
requests and waits for their replies; and it maps the frame ring the rig shares. When the
connection drops it says so (requests answer `disconnected`) and connects again by itself.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.loop.modes import Mode
from app.protocol import (
    ErrorKind,
    FrameRing,
    Op,
    Pace,
    RigError,
    body_of,
    connect,
    encode,
    read_message,
)

log = logging.getLogger(__name__)
RECONNECT_S = 0.5  # after the rig's connection is lost
# While the rig starts: a refused connect to its Unix socket costs microseconds, so it is tried
# often, and the API answers for the rig as soon as the rig listens (not up to 0.5 s later).
CONNECT_RETRY_S = 0.05
RECENT_FRAMES = 64  # telemetry kept by frame number, for the overlay of a late video frame
REQUEST_TIMEOUT_S = 10.0


@dataclass
class EngineState:
    """The engine as its last message told: a telemetry snapshot, or an event in between."""

    mode: str = Mode.IDLE.value
    fault: str | None = None
    frame: int = -1
    time_s: float = 0.0
    telemetry: dict[str, Any] | None = None


@dataclass(eq=False)  # compared and hashed by identity: one per client
class TelemetryClient:
    """One `/ws/telemetry` client: the latest snapshot due to it (older ones are skipped), and
    every event. One snapshot in `every` of those the rig sends, at most `max_fps` a second."""

    every: int = 1
    max_fps: float = 30.0
    latest: str | None = None
    events: deque[str] = field(default_factory=lambda: deque(maxlen=1000))
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    _seen: int = 0
    _pace: Pace = field(default_factory=Pace)

    def offer(self, text: str, now_s: float) -> None:
        self._seen += 1
        self._pace.fps = self.max_fps
        if (self._seen - 1) % self.every or not self._pace.due(now_s):
            return
        self.latest = text
        self.ready.set()

    def event(self, text: str) -> None:
        self.events.append(text)
        self.ready.set()


FrameListener = Callable[[dict[str, Any]], None]


class RigLink:
    def __init__(self, path: Path, telemetry_fps: float) -> None:
        self.path = path
        self.telemetry_fps = telemetry_fps  # asked of the rig: the display's, or a client's more
        self.rig: dict[str, Any] = {}
        self.status: dict[str, Any] = {}
        self.engine = EngineState()
        self.ring: FrameRing | None = None
        self.connected = asyncio.Event()
        self.on_connect: list[Callable[[], Coroutine[Any, Any, None]]] = []
        self.frame_listeners: list[FrameListener] = []
        self._clients: set[TelemetryClient] = set()
        self._recent: OrderedDict[int, dict[str, Any]] = OrderedDict()
        self._pending: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._ids = itertools.count(1)
        self._writer: asyncio.StreamWriter | None = None
        self._task: asyncio.Task[None] | None = None
        self._floor_fps = telemetry_fps
        self._background: set[asyncio.Task[None]] = set()

    # --- the connection ------------------------------------------------------------------------

    async def start(self, timeout_s: float) -> None:
        """Connect (retrying while the rig starts); RigError if no rig answered in time."""
        self._task = asyncio.create_task(self._run(), name="rig-link")
        try:
            await asyncio.wait_for(self.connected.wait(), timeout_s)
        except TimeoutError:
            raise RigError(
                ErrorKind.DISCONNECTED, f"no rig answered at {self.path} within {timeout_s:g} s"
            ) from None

    async def _run(self) -> None:
        while True:
            try:
                handshake = await asyncio.to_thread(connect, self.path, "api")
            except (OSError, RigError) as error:
                log.debug("the rig does not answer at %s: %s", self.path, error)
                await asyncio.sleep(CONNECT_RETRY_S)
                continue
            reader, writer = await asyncio.open_unix_connection(sock=handshake.sock)
            self._welcome(handshake.welcome, handshake.ring_fd)
            self._writer = writer
            writer.write(encode({"type": "subscribe", "telemetry_fps": self.telemetry_fps}))
            self.connected.set()
            for hook in self.on_connect:  # they ask the rig: the replies need the loop below
                self._in_background(hook())
            try:
                while (received := await read_message(reader)) is not None:
                    self._dispatch(*received)
            except (OSError, RigError) as error:
                log.warning("the rig's connection failed: %s", error)
            finally:
                self._lost(writer)
            await asyncio.sleep(RECONNECT_S)

    def _welcome(self, welcome: dict[str, Any], ring_fd: int | None) -> None:
        self.rig = welcome["rig"]
        self.status = welcome["status"]
        engine = welcome["engine"]
        self.engine = EngineState(
            engine["mode"], engine["fault"], engine["frame"], engine["time_s"], engine["telemetry"]
        )
        if self.ring is not None:
            self.ring.close()
        self.ring = None if ring_fd is None else FrameRing.attach(ring_fd)

    def _lost(self, writer: asyncio.StreamWriter) -> None:
        self.connected.clear()
        self._writer = None
        writer.close()
        for future in self._pending.values():
            if not future.done():
                future.set_exception(RigError(ErrorKind.DISCONNECTED, "the rig disconnected"))
        self._pending.clear()

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if self._writer is not None:
            self._writer.close()
        if self.ring is not None:
            self.ring.close()
            self.ring = None

    # --- what the rig sends --------------------------------------------------------------------

    def _dispatch(self, message: dict[str, Any], raw: bytes) -> None:
        kind = message["type"]
        if kind == "telemetry":
            self._telemetry(message, raw)
        elif kind == "event":
            self._event(message, raw)
        elif kind == "status":
            self.status = message
        elif kind == "frame":
            for listener in self.frame_listeners:
                listener(message)
        elif kind == "reply":
            request_id = message.get("id")
            future = self._pending.pop(request_id, None) if isinstance(request_id, int) else None
            if future is not None and not future.done():
                future.set_result(message)

    def _telemetry(self, message: dict[str, Any], raw: bytes) -> None:
        frame = message["frame"]
        self.engine = EngineState(
            message["mode"], message["fault"], frame, message["time_s"], message
        )
        self._recent[frame] = message
        while len(self._recent) > RECENT_FRAMES:
            self._recent.popitem(last=False)
        if self._clients:
            text, now_s = body_of(raw), time.monotonic()
            for client in self._clients:
                client.offer(text, now_s)

    def _event(self, message: dict[str, Any], raw: bytes) -> None:
        detail = message.get("detail") or {}
        if message.get("kind") == "fault":
            self.engine.fault = detail.get("cause")
        elif message.get("kind") == "mode":
            self.engine.mode = str(detail.get("mode"))
            if self.engine.mode != Mode.FAULT.value:
                self.engine.fault = None
        if self._clients:
            text = body_of(raw)
            for client in self._clients:
                client.event(text)

    def telemetry_of(self, frame: int) -> dict[str, Any] | None:
        """The telemetry of a recent frame (for drawing over its image)."""
        return self._recent.get(frame)

    def attach(self, every: int, max_fps: float) -> TelemetryClient:
        client = TelemetryClient(every=every, max_fps=max_fps)
        self._clients.add(client)
        self._ask_rate()
        return client

    def detach(self, client: TelemetryClient) -> None:
        self._clients.discard(client)
        self._ask_rate()

    def _ask_rate(self) -> None:
        """Snapshots from the rig as fast as the fastest client wants them (never slower than
        the display's rate, which `GET /state` and the overlay use)."""
        wanted = max([self._floor_fps, *(c.max_fps for c in self._clients)])
        if wanted != self.telemetry_fps:
            self.telemetry_fps = wanted
            if self._writer is not None:
                self._in_background(self._tell_rate(wanted))

    def _in_background(self, work: Coroutine[Any, Any, None]) -> None:
        task = asyncio.create_task(work)
        self._background.add(task)  # kept until done: the loop holds tasks weakly
        task.add_done_callback(self._background.discard)

    async def _tell_rate(self, fps: float) -> None:
        with contextlib.suppress(RigError):
            await self.request(Op.TELEMETRY, {"fps": fps})

    @property
    def clients(self) -> int:
        return len(self._clients)

    # --- requests ------------------------------------------------------------------------------

    async def request(
        self,
        op: Op,
        args: dict[str, Any] | None = None,
        *,
        lock: str | None = None,
        timeout_s: float = REQUEST_TIMEOUT_S,
    ) -> dict[str, Any]:
        """The rig's result; RigError if it refused, did not answer or is not connected."""
        writer = self._writer
        if writer is None:
            raise RigError(ErrorKind.DISCONNECTED, "the rig's process is not connected")
        request_id = next(self._ids)
        future: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._pending[request_id] = future
        message = {"type": "request", "id": request_id, "op": op.value, "args": args or {}}
        if lock is not None:
            message["lock"] = lock
        try:
            writer.write(encode(message))
            await writer.drain()
            reply = await asyncio.wait_for(future, timeout_s)
        except TimeoutError:
            raise RigError(
                ErrorKind.TIMEOUT, f"the rig did not answer within {timeout_s:g} s"
            ) from None
        except OSError as error:
            raise RigError(
                ErrorKind.DISCONNECTED, f"the rig's connection failed: {error}"
            ) from None
        finally:
            self._pending.pop(request_id, None)
        if not reply.get("ok"):
            raise RigError.of(reply.get("error") or {})
        result: dict[str, Any] = reply.get("result") or {}
        return result
