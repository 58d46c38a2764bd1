"""How a campaign reaches the engine: `SteppedEngine` steps it from the runner's thread (the CLI;
virtual time, deterministic), `ThreadedEngine` follows an engine running in its own thread (the
server). Either way one frame at a time, and commands applied at frames."""

from __future__ import annotations

import queue
from concurrent.futures import Future
from typing import Any, Protocol

from app.loop.commands import (
    Command,
)
from app.loop.engine import Engine
from app.loop.modes import Mode
from app.loop.telemetry import Message, Snapshot


class EngineLink(Protocol):
    """How a campaign reaches the engine: one frame at a time, commands applied at frames."""

    engine: Engine

    def frame(self) -> Snapshot: ...

    def command(self, command: Command) -> Mode: ...


class SteppedEngine:
    """The caller's thread steps the engine (virtual time, deterministic)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine

    def frame(self) -> Snapshot:
        return self.engine.step()

    def command(self, command: Command) -> Mode:
        done: Future[Any] = self.engine.submit(command)
        self.engine.step()
        return Mode(done.result(timeout=0))


class ThreadedEngine:
    """The engine runs in its own thread (the server); this follows its snapshots."""

    def __init__(self, engine: Engine, timeout_s: float = 30.0) -> None:
        self.engine = engine
        self.timeout_s = timeout_s
        self._snapshots: queue.SimpleQueue[Snapshot] = queue.SimpleQueue()
        engine.subscribe(self._receive)

    def _receive(self, message: Message) -> None:
        if isinstance(message, Snapshot):
            self._snapshots.put(message)

    def frame(self) -> Snapshot:
        return self._snapshots.get(timeout=self.timeout_s)

    def command(self, command: Command) -> Mode:
        while not self._snapshots.empty():  # what came before the command is not this step's
            self._snapshots.get_nowait()
        return Mode(self.engine.submit(command).result(timeout=self.timeout_s))

    def close(self) -> None:
        self.engine.unsubscribe(self._receive)
