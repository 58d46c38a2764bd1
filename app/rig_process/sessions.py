"""The rig's socket: who may connect, the handshake, and one session per client.

A session reads the client's requests on a thread of its own and writes what the publisher
offers it on another, in order. It never makes the rig wait: a telemetry message still
unsent is replaced by the next one, and a client whose backlog passes
`MAX_BACKLOG_MESSAGES` (one that stopped reading) is disconnected.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.protocol import (
    MAX_BACKLOG_MESSAGES,
    PROTOCOL_VERSION,
    Pace,
    Receiver,
    RigError,
    encode,
    trusted_client,
)

log = logging.getLogger(__name__)
HANDSHAKE_TIMEOUT_S = 5.0
CLIENTS = ("api", "shell")

Dispatch = Callable[["Session", dict[str, Any]], None]


class Session:
    def __init__(
        self,
        sock: socket.socket,
        receiver: Receiver,
        client: str,
        dispatch: Dispatch,
        on_close: Callable[[Session], None],
    ) -> None:
        self.client = client
        self.telemetry = Pace()  # snapshots at most this often, as asked
        self.frames_fps = 0.0  # images into the ring at most this often, as asked
        self._sock = sock
        self._receiver = receiver
        self._dispatch = dispatch
        self._on_close = on_close
        self._pending: deque[tuple[bytes, bool]] = deque()
        self._ready = threading.Condition()
        self._closed = False
        self._threads = [
            threading.Thread(target=self._read, name=f"{client}-requests", daemon=True),
            threading.Thread(target=self._write, name=f"{client}-messages", daemon=True),
        ]

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def offer(self, data: bytes, replaceable: bool = False) -> None:
        """Queue `data` to be sent; a `replaceable` message (telemetry) still waiting at the end
        of the queue is replaced by the next one. Never blocks."""
        with self._ready:
            if self._closed:
                return
            if replaceable and self._pending and self._pending[-1][1]:
                self._pending[-1] = (data, True)
            else:
                self._pending.append((data, replaceable))
            overflowing = len(self._pending) > MAX_BACKLOG_MESSAGES
            self._ready.notify()
        if overflowing:
            log.warning("the %s client stopped reading: disconnected", self.client)
            self.close()

    def _write(self) -> None:
        while True:
            with self._ready:
                while not self._pending and not self._closed:
                    self._ready.wait()
                if self._closed:
                    return
                data, _ = self._pending.popleft()
            try:
                self._sock.sendall(data)
            except OSError:
                self.close()
                return

    def _read(self) -> None:
        try:
            while (message := self._receiver.receive()) is not None:
                self._dispatch(self, message)
        except (OSError, RigError, ValueError) as error:  # a reset, a message not ours
            log.info("the %s client's connection ended: %s", self.client, error)
        finally:
            self.close()

    def close(self) -> None:
        with self._ready:
            if self._closed:
                return
            self._closed = True
            self._pending.clear()
            self._ready.notify_all()
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)
        self._sock.close()
        self._on_close(self)


class Listener:
    """Listens on the rig's socket (no TCP port); refuses to start where another rig answers."""

    def __init__(
        self,
        path: Path,
        welcome: Callable[[str], dict[str, Any]],
        ring_fd: int | None,
        dispatch: Dispatch,
        on_close: Callable[[Session], None],
    ) -> None:
        self.path = path
        self._welcome = welcome
        self._ring_fd = ring_fd
        self._dispatch = dispatch
        self._on_close = on_close
        self._sessions: set[Session] = set()
        self._mutex = threading.Lock()
        _claim(path)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.bind(str(path))
        os.chmod(path, 0o600)
        self._sock.listen(8)
        self._thread = threading.Thread(target=self._accept, name="rig-socket", daemon=True)
        self._thread.start()

    @property
    def sessions(self) -> list[Session]:
        with self._mutex:
            return list(self._sessions)

    def _accept(self) -> None:
        while True:
            try:
                connection, _ = self._sock.accept()
            except OSError:
                return  # closed
            threading.Thread(
                target=self._handshake, args=(connection,), name="rig-handshake", daemon=True
            ).start()

    def _handshake(self, connection: socket.socket) -> None:
        """Another user, another protocol version or no hello in time: refused and closed."""
        try:
            if not trusted_client(connection):
                _refuse(connection, "only the user running helixlab (or root) may connect")
                return
            connection.settimeout(HANDSHAKE_TIMEOUT_S)
            receiver = Receiver(connection)
            hello = receiver.receive()
            if hello is None or hello.get("type") != "hello":
                _refuse(connection, "a connection starts with a hello")
                return
            if hello.get("protocol") != PROTOCOL_VERSION:
                _refuse(
                    connection,
                    f"protocol {hello.get('protocol')!r}; this rig speaks {PROTOCOL_VERSION}",
                )
                return
            client = hello.get("client")
            if client not in CLIENTS:
                _refuse(connection, f"client {client!r} is not one of {', '.join(CLIENTS)}")
                return
            connection.settimeout(None)
            welcome = encode(self._welcome(str(client)))
            if client == "api" and self._ring_fd is not None:
                socket.send_fds(connection, [welcome], [self._ring_fd])
            else:
                connection.sendall(welcome)
        except (OSError, RigError, ValueError) as error:
            log.info("a handshake failed: %s", error)
            connection.close()
            return
        session = Session(connection, receiver, str(client), self._dispatch, self._closed)
        with self._mutex:
            self._sessions.add(session)
        session.start()

    def _closed(self, session: Session) -> None:
        with self._mutex:
            self._sessions.discard(session)
        self._on_close(session)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)
        self._sock.close()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        for session in self.sessions:
            session.close()


def _claim(path: Path) -> None:
    """The socket's path made free: a rig that answers there is refused, a stale file removed."""
    if not path.exists():
        return
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.settimeout(1.0)
        probe.connect(str(path))
    except OSError:
        path.unlink()  # left by a rig that died
        return
    finally:
        probe.close()
    raise ValueError(f"another helixlab rig is running on this data directory ({path})")


def _refuse(connection: socket.socket, reason: str) -> None:
    with contextlib.suppress(OSError):
        connection.sendall(encode({"type": "refused", "reason": reason}))
    connection.close()
