"""The simulated rig's in-process instruments open no TCP port that anyone else can use: the
simulated NI-DAQmx device listens on a private Unix socket, the simulated 33220A's loopback
port (pyvisa-py speaks only TCP) admits this process alone."""

import os
import subprocess
import sys

from app.config import CoilsConfig, RigConfig
from app.rig import assemble

LISTEN = "0A"


def listening_ports() -> set[int]:
    """The TCP ports this process listens on (from /proc: sockets whose inode is ours)."""
    ours = {
        os.readlink(f"/proc/self/fd/{fd}")[len("socket:[") : -1]
        for fd in os.listdir("/proc/self/fd")
        if os.path.exists(f"/proc/self/fd/{fd}")
        and os.readlink(f"/proc/self/fd/{fd}").startswith("socket:[")
    }
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as rows:
            next(rows)
            for row in rows:
                fields = row.split()
                if fields[3] == LISTEN and fields[9] in ours:
                    ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


ATTACK = """
import socket, sys
with socket.create_connection(("127.0.0.1", int(sys.argv[1])), timeout=5) as s:
    s.sendall(b"BURS:STAT OFF;VOLT 10;OUTP ON\\n*IDN?\\n")
    print(repr(s.recv(100)))
"""


def test_only_the_generator_listens_and_it_refuses_other_processes():
    before = listening_ports()
    config = RigConfig(coils=CoilsConfig(backend="daqmx-grpc"))
    with assemble(config) as rig:
        opened = listening_ports() - before
        assert len(opened) == 1  # the SCPI simulator's; the DAQ device's socket is a file
        (port,) = opened
        as_set = rig.simulated_generator.output
        attack = subprocess.run(
            [sys.executable, "-c", ATTACK, str(port)], capture_output=True, text=True, timeout=30
        )
        assert attack.stdout.strip() == "b''"  # closed unanswered
        assert rig.simulated_generator.output == as_set  # not one setting changed
        assert not as_set.output_on
        # the rig's own driver still works, reconnecting included
        assert not rig.generator.read_settings().output_on
