"""The operator lock: one controlling client at a time. It lives in the rig's process, so an API
process that dies and comes back finds it as it was, held by the same operator."""

from __future__ import annotations

import secrets
import threading
import time
from dataclasses import dataclass


@dataclass
class Lock:
    key: str
    holder: str  # the name the holder gave (shown)
    since_s: float
    by: str  # who took it, by their token's identity (recorded)


class OperatorLock:
    """Its key is a secret the holder presents with every control request."""

    def __init__(self) -> None:
        self._held: Lock | None = None
        self._mutex = threading.Lock()

    @property
    def held(self) -> Lock | None:
        return self._held

    def take(self, holder: str, by: str, force: bool) -> tuple[Lock, Lock | None]:
        """The new lock, and the one it displaced (taking a held lock needs `force`)."""
        with self._mutex:
            previous = self._held
            if previous is not None and not force:
                raise PermissionError(f"the lock is held by {previous.holder or 'another client'}")
            self._held = Lock(secrets.token_urlsafe(24), holder, time.time(), by)
            return self._held, previous

    def release(self, key: str | None) -> None:
        with self._mutex:
            if self._held is None or self.holds(key):
                self._held = None
            else:
                raise PermissionError("only the holder can release the lock")

    def holds(self, key: str | None) -> bool:
        held = self._held
        return held is not None and key is not None and secrets.compare_digest(held.key, key)
