"""Is the API answering? A hung API (stopped, or its event loop wedged) still holds its port:
the kernel accepts connections for it, nothing replies, and the panel and `POST /estop` are
dead until someone notices. The supervisor asks it, from a thread of its own, every
`PING_EVERY_S`; any HTTP reply proves it lives (a 401 too). Not answered for `HUNG_AFTER_S`
(after its first answer, or `START_GRACE_S` from its start), it is killed, and started again
as when it dies.
"""

from __future__ import annotations

import http.client
import ssl
import threading
import time

PING_EVERY_S = 1.0
REPLY_TIMEOUT_S = 1.0
HUNG_AFTER_S = 5.0
START_GRACE_S = 30.0  # a first start (the fork server, the routes) takes a second or two
ANY_ADDRESS = ("0.0.0.0", "::", "")  # listening on every interface: asked on loopback


class ApiPing:
    def __init__(self, host: str, port: int, tls: bool) -> None:
        self.host = "127.0.0.1" if host in ANY_ADDRESS else host.strip("[]")
        self.port = port
        self.tls = tls
        self.answered_at_s: float | None = None
        self.started_at_s = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._ask, name="api-ping", daemon=True)
        self._thread.start()

    def restarted(self) -> None:
        self.answered_at_s, self.started_at_s = None, time.monotonic()

    def hung_for_s(self, now_s: float) -> float | None:
        """How long it has not answered, once that is past the bound; else None."""
        if self.answered_at_s is None:
            silent_s = now_s - self.started_at_s
            return silent_s if silent_s > START_GRACE_S else None
        silent_s = now_s - self.answered_at_s
        return silent_s if silent_s > HUNG_AFTER_S else None

    def stop(self) -> None:
        self._stop.set()

    def _ask(self) -> None:
        while not self._stop.wait(PING_EVERY_S):
            asked_at_s = time.monotonic()
            if self._answers():
                self.answered_at_s = asked_at_s

    def _answers(self) -> bool:
        if self.tls:  # its certificate is checked by its clients, not here: only the reply
            context = ssl.create_default_context()
            context.check_hostname, context.verify_mode = False, ssl.CERT_NONE
            connection: http.client.HTTPConnection = http.client.HTTPSConnection(
                self.host, self.port, timeout=REPLY_TIMEOUT_S, context=context
            )
        else:
            connection = http.client.HTTPConnection(self.host, self.port, timeout=REPLY_TIMEOUT_S)
        try:
            connection.request("GET", "/api/v1/state")
            connection.getresponse().read(0)
        except (OSError, http.client.HTTPException):
            return False
        finally:
            connection.close()
        return True
