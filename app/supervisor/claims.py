"""What a served rig holds, claimed before anything is started: its data directory, and each
instrument it drives, system-wide, so that a second `helixlab serve` is refused before it
raises its priority, recovers the catalog or opens a box (a second one once starved the first
rig's coil stream, marked its run interrupted and took its instruments over).

A claim is an advisory lock (flock): the data directory's on the directory itself, an
instrument's on a file in the system's temporary directory named after its resource (every
user can open it, so a rig of another user's is seen too). The kernel drops a lock with the
process that held it, however it ended: nothing is left to clean up. The holder writes what it
is (into `.serve.lock` for the data directory), for the one refused to name it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from app.config import RigConfig

DATA_ROOT_LOCK = ".serve.lock"


@dataclass
class Claim:
    what: str  # "the data directory /srv/helixlab", "the DAQ device Dev1 (local NI-DAQmx)"
    fd: int

    def release(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


def instruments(config: RigConfig) -> list[str]:
    """The boxes the configuration drives, each named by how it is reached: the coils' DAQ
    device (real, or a simulated one served at an address) and the generator's VISA resource
    (real). The twin's in-process instruments are nobody else's."""
    named = []
    c = config.coils
    if not c.simulated or (c.backend == "daqmx-grpc" and c.grpc_address):
        where = c.grpc_address or "local NI-DAQmx"
        named.append(f"the DAQ device {config.daq.device} ({where})")
    if not config.generator.simulated:
        named.append(f"the generator at {config.generator.visa_resource}")
    return named


def instrument_lock(what: str) -> Path:
    digest = hashlib.sha256(what.encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"helixlab-instrument-{digest}.lock"


def claim(what: str, path: Path, holder: str, locked: Path | None = None) -> Claim:
    """`locked` (a directory; by default `path` itself) locked for this process and `holder`
    written into `path` (where it can be: a full or read-only disk takes no writes);
    ValueError naming who holds it otherwise."""
    flags = os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
    if locked is not None:
        fd = os.open(locked, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    else:
        try:
            fd = os.open(path, flags | os.O_RDWR, 0o644)
        except PermissionError:  # another user's file: it can be locked, not written
            fd = os.open(path, flags | os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        os.close(fd)
        if error.errno not in (errno.EWOULDBLOCK, errno.EACCES):
            raise
        said = ""
        with contextlib.suppress(OSError):
            said = path.read_text(errors="replace").strip()[:300]
        raise ValueError(
            f"{what} is in use by another helixlab serve ({said or 'of another user'}); stop "
            "it first: nothing was started"
        ) from None
    with contextlib.suppress(OSError):
        if locked is None:
            os.ftruncate(fd, 0)
            os.pwrite(fd, holder.encode(), 0)
        else:
            path.write_text(holder)
    return Claim(what, fd)


def claim_all(config: RigConfig, data_root: Path) -> list[Claim]:
    """The data directory, then every instrument; all or none (ValueError naming the first
    held)."""
    holder = f"pid {os.getpid()}, user {os.getuid()}, data directory {data_root}"
    claims: list[Claim] = []
    try:
        # the directory itself locked: a full or read-only disk can be locked all the same
        root = f"the data directory {data_root}"
        claims.append(claim(root, data_root / DATA_ROOT_LOCK, holder, locked=data_root))
        for what in instruments(config):
            claims.append(claim(what, instrument_lock(what), f"{holder}, driving {what}"))
    except BaseException:
        for held in claims:
            held.release()
        raise
    return claims
