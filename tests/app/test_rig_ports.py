"""The simulated rig's in-process instruments leave no TCP port listening: the simulated
NI-DAQmx device listens on a private Unix socket, and the simulated 33220A's loopback port
(pyvisa-py speaks only TCP) listened only until the rig's own driver had connected."""

import os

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


def test_the_assembled_rig_listens_on_no_tcp_port():
    """Who may connect before the driver has is `PrivateScpiServer`'s business (its tests)."""
    before = listening_ports()
    config = RigConfig(coils=CoilsConfig(backend="daqmx-grpc"))
    with assemble(config) as rig:
        assert listening_ports() - before == set()  # the DAQ device's socket is a file
        assert not rig.generator.read_settings().output_on  # the rig's own driver works
