"""The simulated 33220A a rig serves to itself: the real driver in this process is served; any
other process is refused — even from 127.0.0.2 on one of this process's own ports, which a
check of the port alone let in — and while the driver is connected nothing listens."""

import subprocess
import sys

import pytest

from drivers.agilent33220a import Agilent33220A as Driver
from simulators.agilent33220a import Agilent33220A
from simulators.scpi_server import PrivateScpiServer
from tests.polling import wait_for
from tests.servers import REALTIME

pytestmark = REALTIME  # a served instrument on the wall clock

STRANGER = """
import socket, sys
s = socket.socket()
s.settimeout(5)
if len(sys.argv) > 3:
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind((sys.argv[3], int(sys.argv[2])))  # the server's own port, from another address
try:
    s.connect(("127.0.0.1", int(sys.argv[1])))
    s.sendall(b"*IDN?\\n")
    print(s.recv(100).decode() or "closed")
except OSError as error:
    print(type(error).__name__)
"""


REFUSED = ("closed", "ConnectionResetError", "BrokenPipeError")  # no answer, whichever way


def stranger(port: int, *source: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", STRANGER, str(port), *source],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    return done.stdout.strip()


@pytest.fixture
def server():
    served = PrivateScpiServer(Agilent33220A()).start()
    yield served
    served.stop()


def test_only_this_process_is_served_and_nothing_listens_while_it_is(server):
    assert stranger(server.port) in REFUSED  # another process: told nothing
    assert stranger(server.port, str(server.port), "127.0.0.2") in REFUSED
    driver = Driver(server.visa_resource)
    try:
        assert "33220A" in driver.open()
        wait_for(lambda: not server.listening, timeout_s=5)
        assert stranger(server.port) == "ConnectionRefusedError"  # no listener at all
        driver.output_off()
    finally:
        driver.close()
    wait_for(lambda: server.listening, timeout_s=5)  # for the driver to open again
    again = Driver(server.visa_resource)
    try:
        assert "33220A" in again.open()
    finally:
        again.close()
