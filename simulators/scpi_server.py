"""A TCP server that puts a simulated SCPI instrument on the network, like the raw socket
(port 5025) of a LAN instrument: one program message per line, answers on one line.

`ScpiServer` admits every client, as a LAN instrument does. `PrivateScpiServer` stands in for
an instrument of the rig itself: it serves one client, from its own process (the peer's
address and port both checked), and listens only while that client is not connected — so
that, once the rig's driver has connected, its process listens on no TCP port at all.

Fault injection for reliability tests: `disconnect()` drops every connection and refuses new
ones (an unplugged instrument), `freeze()` keeps connections but answers nothing (queries time
out), `restore()` ends either. Errors the instrument itself reports are injected on the
instrument (`push_error`).
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import socket
import socketserver
import threading
from typing import Protocol

from simulators.scpi import INPUT_BUFFER_OVERRUN

log = logging.getLogger(__name__)
POLL_S = 0.05  # how soon `stop` takes effect
MAX_LINE_BYTES = 1024 * 1024  # a 64 k-point arbitrary waveform in ASCII fits; longer overruns


class Instrument(Protocol):
    def execute(self, message: str) -> str | None: ...

    def push_error(self, code: int, message: str) -> None: ...


def serve_lines(
    rfile: io.BufferedIOBase,
    wfile: io.BufferedIOBase,
    instrument: Instrument,
    disconnected: threading.Event,
    frozen: threading.Event,
) -> None:
    """One connection: each line a program message, each answer a line, until the peer (or a
    fault) closes it. A line longer than the input buffer: the instrument says so and skips
    the rest of it (read in bounded pieces, so memory stays bounded however long it is)."""
    with contextlib.suppress(OSError):  # the peer or a fault closed the connection
        while raw := rfile.readline(MAX_LINE_BYTES + 1):
            if disconnected.is_set():
                return
            if len(raw) > MAX_LINE_BYTES and not raw.endswith(b"\n"):
                while (piece := rfile.readline(MAX_LINE_BYTES)) and not piece.endswith(b"\n"):
                    pass
                instrument.push_error(INPUT_BUFFER_OVERRUN.code, INPUT_BUFFER_OVERRUN.message)
                continue
            if frozen.is_set():
                continue
            answer = instrument.execute(raw.decode("ascii", "replace"))
            if answer is not None:
                wfile.write(answer.encode("ascii") + b"\n")
                wfile.flush()


class _Handler(socketserver.StreamRequestHandler):
    server: _Server

    def handle(self) -> None:
        server = self.server
        if server.disconnected.is_set():
            return
        server.track(self.request, add=True)
        try:
            flags = (server.disconnected, server.frozen)
            serve_lines(self.rfile, self.wfile, server.instrument, *flags)
        finally:
            server.track(self.request, add=False)


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], instrument: Instrument) -> None:
        super().__init__(address, _Handler)
        self.instrument = instrument
        self.disconnected = threading.Event()
        self.frozen = threading.Event()
        self._clients: set[socket.socket] = set()
        self._lock = threading.Lock()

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
    """Whether the IPv4 loopback TCP connection from `address` was opened by this very process:
    on Linux, the socket bound to that address and port (in /proc/net/tcp) is one of this
    process's descriptors. Both are compared: a peer at 127.0.0.2 on a port of ours is not us.
    Where /proc is missing, nothing can be checked and nobody is admitted."""
    if not os.path.isdir("/proc/self/fd"):
        return False
    ours = set()
    for fd in os.listdir("/proc/self/fd"):
        with contextlib.suppress(OSError):  # closed meanwhile
            link = os.readlink(f"/proc/self/fd/{fd}")
            if link.startswith("socket:["):
                ours.add(link[len("socket:[") : -1])
    host, port = address[0], address[1]
    try:
        packed = socket.inet_aton(host)
    except OSError:
        return False
    local = f"{int.from_bytes(packed, 'little'):08X}:{port:04X}"  # as the kernel prints it
    with contextlib.suppress(OSError), open("/proc/net/tcp") as rows:
        next(rows)  # the header
        for row in rows:
            fields = row.split()
            if fields[1] == local and fields[9] in ours:
                return True
    return False


class PrivateScpiServer:
    """`instrument` for this process's own driver: one client at a time, admitted only if this
    process opened it (`peer_in_this_process`), on a loopback port that is listening only
    while no client is connected. Start it, then connect the driver to `visa_resource`."""

    def __init__(self, instrument: Instrument, host: str = "127.0.0.1") -> None:
        self.instrument = instrument
        self.host = host
        self._listener: socket.socket | None = self._listen(0)
        self.port = int(self._listener.getsockname()[1])
        self._client: socket.socket | None = None
        self._stop = threading.Event()
        self._never = threading.Event()  # this server is not for fault injection
        self._thread = threading.Thread(target=self._serve, name="scpi-private", daemon=True)

    @property
    def visa_resource(self) -> str:
        return f"TCPIP0::{self.host}::{self.port}::SOCKET"

    @property
    def listening(self) -> bool:
        return self._listener is not None

    def _listen(self, port: int) -> socket.socket:
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self.host, port))
        listener.listen(1)
        listener.settimeout(POLL_S)
        return listener

    def start(self) -> PrivateScpiServer:
        self._thread.start()
        return self

    def _serve(self) -> None:
        while not self._stop.is_set():
            if self._listener is None:
                try:
                    self._listener = self._listen(self.port)
                except OSError:  # the port is still held by the last connection's close
                    self._stop.wait(POLL_S)
                    continue
            try:
                client, peer = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return  # closed by `stop`
            if not peer_in_this_process(peer):
                log.warning("SCPI simulator: refused a connection from %s:%s", *peer[:2])
                client.close()
                continue
            self._listener.close()
            self._listener = None  # nobody else can connect while the driver is connected
            self._client = client
            with client, client.makefile("rb") as rfile, client.makefile("wb") as wfile:
                serve_lines(rfile, wfile, self.instrument, self._stop, self._never)
            self._client = None

    def stop(self) -> None:
        self._stop.set()
        for sock in (self._listener, self._client):
            if sock is not None:
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)
                sock.close()
        self._thread.join(timeout=5.0)


class ScpiServer:
    """Serve `instrument` on host:port (port 0 picks a free one); a context manager."""

    def __init__(
        self,
        instrument: Instrument,
        host: str = "127.0.0.1",
        port: int = 5025,
    ) -> None:
        self.instrument = instrument
        self._server = _Server((host, port), instrument)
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
