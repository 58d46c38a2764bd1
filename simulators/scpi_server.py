"""A TCP server that puts a simulated SCPI instrument on the network, like the raw socket
(port 5025) of a LAN instrument: one program message per line, answers on one line.

`accept` decides who may connect (every client by default); `peer_in_this_process` admits only
the process that serves, for a simulator that stands in for an instrument of the rig itself.

Fault injection for reliability tests: `disconnect()` drops every connection and refuses new
ones (an unplugged instrument), `freeze()` keeps connections but answers nothing (queries time
out), `restore()` ends either. Errors the instrument itself reports are injected on the
instrument (`push_error`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import socketserver
import threading
from collections.abc import Callable
from typing import Any, Protocol

from simulators.scpi import INPUT_BUFFER_OVERRUN

log = logging.getLogger(__name__)
POLL_S = 0.05  # how soon `stop` takes effect
MAX_LINE_BYTES = 1024 * 1024  # a 64 k-point arbitrary waveform in ASCII fits; longer overruns


class Instrument(Protocol):
    def execute(self, message: str) -> str | None: ...

    def push_error(self, code: int, message: str) -> None: ...


class _Handler(socketserver.StreamRequestHandler):
    server: _Server

    def handle(self) -> None:
        if self.server.disconnected.is_set():
            return
        self.server.track(self.request, add=True)
        try:
            while raw := self.rfile.readline(MAX_LINE_BYTES + 1):
                if self.server.disconnected.is_set():
                    return
                if len(raw) > MAX_LINE_BYTES and not raw.endswith(b"\n"):
                    self._overrun()
                    continue
                if self.server.frozen.is_set():
                    continue
                answer = self.server.instrument.execute(raw.decode("ascii", "replace"))
                if answer is not None:
                    self.wfile.write(answer.encode("ascii") + b"\n")
        except OSError:
            return  # the peer or a fault closed the connection
        finally:
            self.server.track(self.request, add=False)

    def _overrun(self) -> None:
        """A line longer than the input buffer: the instrument says so and skips the rest of
        it (read in bounded pieces, so memory stays bounded however long it is)."""
        while (piece := self.rfile.readline(MAX_LINE_BYTES)) and not piece.endswith(b"\n"):
            pass
        self.server.instrument.push_error(INPUT_BUFFER_OVERRUN.code, INPUT_BUFFER_OVERRUN.message)


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(
        self,
        address: tuple[str, int],
        instrument: Instrument,
        accept: Callable[[tuple[str, int]], bool],
    ) -> None:
        super().__init__(address, _Handler)
        self.instrument = instrument
        self.accept = accept
        self.disconnected = threading.Event()
        self.frozen = threading.Event()
        self._clients: set[socket.socket] = set()
        self._lock = threading.Lock()

    def verify_request(self, request: Any, client_address: Any) -> bool:
        if self.accept(client_address):
            return True
        log.warning("SCPI simulator: refused a connection from %s:%s", *client_address[:2])
        return False

    def track(self, client: socket.socket, add: bool) -> None:
        with self._lock:
            (self._clients.add if add else self._clients.discard)(client)

    def drop_clients(self) -> None:
        with self._lock:
            clients, self._clients = list(self._clients), set()
        for client in clients:
            with contextlib.suppress(OSError):  # already gone
                client.shutdown(socket.SHUT_RDWR)
            client.close()


def peer_in_this_process(address: tuple[str, int]) -> bool:
    """Whether the loopback TCP connection from `address` was opened by this very process:
    on Linux, the peer socket's inode (in /proc/net/tcp) is one of this process's descriptors.
    Where /proc is missing, nothing can be checked and every client is admitted."""
    if not os.path.isdir("/proc/self/fd"):
        return True
    ours = set()
    for fd in os.listdir("/proc/self/fd"):
        with contextlib.suppress(OSError):  # closed meanwhile
            link = os.readlink(f"/proc/self/fd/{fd}")
            if link.startswith("socket:["):
                ours.add(link[len("socket:[") : -1])
    local_port = f":{address[1]:04X}"
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with contextlib.suppress(OSError), open(table) as rows:
            next(rows)  # the header
            for row in rows:
                fields = row.split()
                if fields[1].endswith(local_port) and fields[9] in ours:
                    return True
    return False


class ScpiServer:
    """Serve `instrument` on host:port (port 0 picks a free one); a context manager."""

    def __init__(
        self,
        instrument: Instrument,
        host: str = "127.0.0.1",
        port: int = 5025,
        accept: Callable[[tuple[str, int]], bool] = lambda _: True,
    ) -> None:
        self.instrument = instrument
        self._server = _Server((host, port), instrument, accept)
        self._thread = threading.Thread(target=self.serve_forever, name="scpi-server", daemon=True)

    @property
    def host(self) -> str:
        return str(self._server.server_address[0])

    @property
    def port(self) -> int:
        return int(self._server.server_address[1])

    @property
    def visa_resource(self) -> str:
        return f"TCPIP0::{self.host}::{self.port}::SOCKET"

    def start(self) -> ScpiServer:
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self._server.serve_forever(poll_interval=POLL_S)

    def stop(self) -> None:
        """Stop a server started with `start`."""
        self._server.shutdown()
        self.stop_listening()

    def stop_listening(self) -> None:
        """Close every connection and the listening socket."""
        self._server.drop_clients()
        self._server.server_close()

    def __enter__(self) -> ScpiServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- faults --------------------------------------------------------------------------

    def disconnect(self) -> None:
        self._server.disconnected.set()
        self._server.drop_clients()

    def freeze(self) -> None:
        self._server.frozen.set()

    def restore(self) -> None:
        self._server.disconnected.clear()
        self._server.frozen.clear()
