"""The protocol between the rig process and the API process (and `helixlab estop` from a shell).

The rig process owns the instruments and runs the loop; the API process serves the web. They
meet on one Unix socket in a directory only this user can enter, as Klipper's host and
Moonraker do, and the video's frames cross in shared memory. Nothing here imports the loop,
the twin or an instrument: both processes import this module.

**Connection.** The rig listens on `rig_socket(data_root)`. Each end checks the other's user
by its peer credentials (SO_PEERCRED): only this user's processes are served. The client sends
`hello`; the rig answers `welcome`, or `refused` with the reason and closes (another protocol
version, another user). With an API's welcome comes the frame ring's memory, as a file
descriptor passed on the socket. Then the client sends `subscribe` if it wants the streams.

**Rates.** The rig encodes a snapshot only for a client it is due to: each asks for telemetry
at most so many a second (`subscribe`, then `Op.TELEMETRY`), and for images in the ring at
most so many (`Op.FRAMES`); events always come, every one.

**Framing.** Each message is a 4-byte big-endian length, then that many bytes of one JSON
object (at most `MAX_MESSAGE_BYTES`) with a `type`:

rig → client
  - `welcome`   {protocol, rig: what does not change, status, engine, ring?}
  - `refused`   {reason}
  - `telemetry` a frame's snapshot, at the rate asked: the WebSocket telemetry message itself
  - `event`     each event the engine publishes: the WebSocket event message itself
  - `status`    what changes off the frame: {lock, active_run, campaign, settings, read_only,
                path}
  - `frame`     {frame, slot, sequence}: an image written into the ring, at the rate asked
  - `reply`     {id, ok: true, result} or {id, ok: false, error: {kind, message, detail}}

client → rig
  - `hello`     {protocol, client: "api" | "shell"}
  - `subscribe` {telemetry_fps}: events and status from now on, and snapshots at that rate
  - `request`   {id, op, args, lock?}: `op` one of `Op`, `args` as `ARGS[op]` says; control
                ops carry the lock's key

The rig sends a connection's messages in the order they happened: an event (a mode change)
always arrives before the reply to the request that caused it, so what the API shows after a
reply is never older than the reply. A client that stops reading is disconnected when its
backlog passes `MAX_BACKLOG_MESSAGES`; the rig never waits for it.

**Frames.** `FrameRing`: `slots` images in a memfd that the rig writes and the API maps. Each
slot starts with its sequence number (odd while being written) and the frame's number; the
reader checks the sequence before and after copying, so a slot overwritten mid-copy is
skipped, never shown torn.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import json
import math
import mmap
import os
import socket
import stat
import struct
import tempfile
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from app.config import AcousticConfig, ControlConfig, DriveConfig, PositionMm, VisionConfig
from app.limits import LimitViolationError
from app.strict_numbers import NumbersAreNumbers

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 16 * 2**20  # a campaign of 10 000 steps is a few MB
MAX_BACKLOG_MESSAGES = 5_000  # about 35 s of telemetry at 143 fps, coalesced when behind
LENGTH = struct.Struct(">I")
CREDENTIALS = struct.Struct("3i")  # struct ucred: pid, uid, gid


class Op(StrEnum):
    """What a client may ask of the rig."""

    INITIALIZE = "initialize"  # {target_mm, threshold_mm, timeout_s}
    FOLLOW = "follow"  # {waypoints: [{position_mm, threshold_mm, dwell_s}], speed_mm_s, timeout_s}
    JOG = "jog"  # {rate_hz, tilt_y_deg, tilt_z_deg}: resent while the operator holds it
    START = "start"
    ACOUSTIC_ON = "acoustic_on"
    ACOUSTIC_OFF = "acoustic_off"
    STOP = "stop"  # aborts a running campaign first
    RESET = "reset"
    CONFIGURE = "configure"  # {section, settings}
    ESTOP = "estop"  # {by}: no lock needed
    RECORD = "record"
    LOCK_TAKE = "lock_take"  # {holder, by, force}
    LOCK_RELEASE = "lock_release"  # {key}
    CAMPAIGN_SUBMIT = "campaign_submit"  # {name, spec, steps}
    CAMPAIGN_PAUSE = "campaign_pause"  # {id}
    CAMPAIGN_RESUME = "campaign_resume"  # {id}
    CAMPAIGN_ABORT = "campaign_abort"  # {id}
    CAMPAIGN_CLEAR = "campaign_clear"
    LEARN_SWIMMER = "learn_swimmer"  # {at_px}: the vision's filters from the latest frame
    FRAMES = "frames"  # {fps}: images into the ring at most this often (0: none)
    TELEMETRY = "telemetry"  # {fps}: snapshots at most this often (0: none)


CONTROL_OPS = frozenset(
    {
        Op.INITIALIZE, Op.FOLLOW, Op.JOG, Op.START, Op.ACOUSTIC_ON, Op.ACOUSTIC_OFF, Op.STOP,
        Op.RESET, Op.CONFIGURE, Op.RECORD, Op.CAMPAIGN_SUBMIT, Op.CAMPAIGN_PAUSE,
        Op.CAMPAIGN_RESUME, Op.CAMPAIGN_ABORT, Op.CAMPAIGN_CLEAR, Op.LEARN_SWIMMER,
    }
)  # fmt: skip


class Args(NumbersAreNumbers, BaseModel):  # BaseModel named: linters know it is one
    """A request's arguments: unknown keys refused, NaN and ±inf too, and numbers given as
    numbers (`app.strict_numbers`)."""

    model_config = ConfigDict(allow_inf_nan=False, extra="forbid")


class InitializeArgs(Args):
    target_mm: tuple[PositionMm, PositionMm, PositionMm]  # then the channel and the view
    threshold_mm: float = Field(0.1, gt=0, le=10)
    timeout_s: float = Field(60.0, gt=0, le=3_600)


MAX_WAYPOINTS = 200


class WaypointArgs(Args):
    position_mm: tuple[PositionMm, PositionMm, PositionMm]  # then the channel and the view
    threshold_mm: float = Field(0.1, gt=0, le=10)  # reached: every axis within it
    dwell_s: float = Field(0.0, ge=0, le=3_600)  # held once reached


class FollowArgs(Args):
    """A path: its waypoints in order; without a speed, straight from each to the next, with
    one, the reference moving along at it (`app.loop.path`)."""

    waypoints: list[WaypointArgs] = Field(min_length=1, max_length=MAX_WAYPOINTS)
    speed_mm_s: float | None = Field(None, gt=0, le=10)
    timeout_s: float = Field(600.0, gt=0, le=86_400)


class JogArgs(Args):
    """The bounds of the schema; the rig's control settings bound them further (the maximum
    tilt, the presets' f_down–f_up)."""

    rate_hz: float = Field(ge=0, le=500)
    tilt_y_deg: float = Field(0.0, ge=-89, le=89)
    tilt_z_deg: float = Field(0.0, ge=-89, le=89)
    # the press it belongs to: a number that grows with each new press (the panel: the time it
    # began, in ms since 1970); once a press has left JOG (released, the dead-man, a fault)
    # its late jogs, and any of an older press, are refused (409)
    press: int = Field(ge=1, le=2**53)


SETTINGS_SECTIONS: dict[str, type[BaseModel]] = {
    "drive": DriveConfig,
    "control": ControlConfig,
    "vision": VisionConfig,
    "acoustic": AcousticConfig,
}


class ConfigureArgs(Args):
    section: str = Field(pattern="^(drive|control|vision|acoustic)$")
    settings: dict[str, Any]  # validated by the section's model


class EstopArgs(Args):
    by: str = Field(max_length=200)


class LockTakeArgs(Args):
    holder: str = Field(max_length=64)
    by: str = Field(max_length=200)
    force: bool = False


class LockReleaseArgs(Args):
    key: str | None = Field(None, max_length=200)


# A campaign as the rig stores it (`app.campaigns.stored`), at most: a text of the most the API
# reads (1 MB) with every default written out. The rig reads it a step at a time.
MAX_CAMPAIGN_SPEC_CHARS = 3_000_000


class CampaignSubmitArgs(Args):
    name: str = Field(max_length=1_000)
    # the campaign as validated by the API, as JSON: stored as it is, validated again when it
    # starts (the rig neither decodes nor encodes it to queue it)
    spec_json: str = Field(max_length=MAX_CAMPAIGN_SPEC_CHARS)
    steps: int = Field(ge=0, le=10_000)
    # every target its INITIALIZE steps steer to (as expanded), checked against the channel
    # and the view when it is queued
    targets_mm: list[tuple[float, float, float]] = Field(default_factory=list, max_length=10_000)


class CampaignArgs(Args):
    id: str = Field(max_length=64)


PixelIndex = Annotated[float, Field(ge=0, le=100_000)]


class LearnSwimmerArgs(Args):
    at_px: tuple[PixelIndex, PixelIndex] | None = None  # column, row in the whole image


class FramesArgs(Args):
    fps: float = Field(ge=0, le=1_000)


@dataclass
class Pace:
    """At most `fps` a second, evenly spread: `due(now_s)` says whether one is due now (and
    counts it). A caller that comes late is not owed the ones it missed."""

    fps: float = 0.0
    _next_s: float = -math.inf

    def due(self, now_s: float) -> bool:
        if self.fps <= 0 or now_s < self._next_s:
            return False
        period_s = 1.0 / self.fps
        self._next_s = max(self._next_s + period_s, now_s - 0.5 * period_s)
        return True


ARGS: dict[Op, type[Args]] = {
    Op.INITIALIZE: InitializeArgs,
    Op.FOLLOW: FollowArgs,
    Op.JOG: JogArgs,
    Op.CONFIGURE: ConfigureArgs,
    Op.ESTOP: EstopArgs,
    Op.LOCK_TAKE: LockTakeArgs,
    Op.LOCK_RELEASE: LockReleaseArgs,
    Op.CAMPAIGN_SUBMIT: CampaignSubmitArgs,
    Op.CAMPAIGN_PAUSE: CampaignArgs,
    Op.CAMPAIGN_RESUME: CampaignArgs,
    Op.CAMPAIGN_ABORT: CampaignArgs,
    Op.LEARN_SWIMMER: LearnSwimmerArgs,
    Op.FRAMES: FramesArgs,
    Op.TELEMETRY: FramesArgs,
}  # the others take none


class ErrorKind(StrEnum):
    """Why a request was refused; the API answers each with its own HTTP status."""

    REFUSED = "refused"  # the mode table does not allow it (detail: mode)
    LIMIT = "limit"  # beyond a limit (detail: limit, value, maximum, unit)
    INVALID = "invalid"  # a value the rig cannot take
    INSTRUMENT = "instrument"
    TIMEOUT = "timeout"  # the engine did not answer in time
    LOCKED = "locked"  # the operator lock is not the caller's
    BUSY = "busy"  # a campaign runs, the queue is full, the lock is held
    NOT_FOUND = "not_found"
    READ_ONLY = "read_only"  # the data disk is full
    DISCONNECTED = "disconnected"  # no rig to ask
    PROTOCOL = "protocol"  # a message this rig does not understand
    FAILED = "failed"  # the rig tried and could not (a bug, or a disk it cannot write)


class RigError(Exception):
    """A request the rig refused, or could not be asked."""

    def __init__(self, kind: ErrorKind, message: str, detail: dict[str, Any] | None = None):
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.detail = detail or {}

    def as_json(self) -> dict[str, Any]:
        return {"kind": self.kind.value, "message": self.message, "detail": self.detail}

    @classmethod
    def beyond(cls, error: LimitViolationError, where: str = "") -> RigError:
        """A limit's refusal, with what it measured (`where`: what was being tried)."""
        detail = {"limit": error.limit, "value": error.value, "maximum": error.maximum}
        return cls(ErrorKind.LIMIT, f"{where}{error}", detail | {"unit": error.unit})

    @classmethod
    def of(cls, error: dict[str, Any]) -> RigError:
        try:
            kind = ErrorKind(str(error.get("kind")))
        except ValueError:
            kind = ErrorKind.PROTOCOL
        return cls(kind, str(error.get("message", "")), error.get("detail") or {})


def lock_digest(key: str) -> str:
    """What the rig's status tells of the lock's key: enough for the API to say whether a caller
    holds the lock, not the key (the rig checks the key itself on every control request)."""
    return hashlib.sha256(key.encode()).hexdigest()


# --- framing ----------------------------------------------------------------------------------


def encode(message: dict[str, Any]) -> bytes:
    """One message on the wire (NaN is spelled as JSON's neighbours spell it, as Starlette's
    `send_json` does)."""
    body = json.dumps(message, separators=(",", ":"), ensure_ascii=False).encode()
    if len(body) > MAX_MESSAGE_BYTES:
        raise ValueError(f"a message of {len(body)} bytes is over {MAX_MESSAGE_BYTES}")
    return LENGTH.pack(len(body)) + body


def body_of(data: bytes) -> str:
    """The JSON text of an encoded message (what a WebSocket forwards)."""
    return data[LENGTH.size :].decode()


def _decode(body: bytes) -> dict[str, Any]:
    message = json.loads(body)
    if not isinstance(message, dict) or not isinstance(message.get("type"), str):
        raise RigError(ErrorKind.PROTOCOL, "a message must be a JSON object with a type")
    return message


def _length(header: bytes) -> int:
    (length,) = LENGTH.unpack(header)
    if length > MAX_MESSAGE_BYTES:
        raise RigError(ErrorKind.PROTOCOL, f"a message of {length} bytes is over the limit")
    return int(length)


class Receiver:
    """Whole messages from a blocking socket (the rig's side, and the shell's), after any bytes
    already received."""

    def __init__(self, sock: socket.socket, received: bytes = b"") -> None:
        self._sock = sock
        self._buffer = bytearray(received)

    @property
    def pending(self) -> int:
        """Bytes received beyond the last whole message."""
        return len(self._buffer)

    def _fill(self, size: int) -> bool:
        while len(self._buffer) < size:
            chunk = self._sock.recv(max(65536, size - len(self._buffer)))
            if not chunk:
                return False
            self._buffer += chunk
        return True

    def receive(self) -> dict[str, Any] | None:
        """The next message; None when the other end closed."""
        if not self._fill(LENGTH.size):
            return None
        length = _length(bytes(self._buffer[: LENGTH.size]))
        if not self._fill(LENGTH.size + length):
            return None
        body = bytes(self._buffer[LENGTH.size : LENGTH.size + length])
        del self._buffer[: LENGTH.size + length]
        return _decode(body)


async def read_message(reader: asyncio.StreamReader) -> tuple[dict[str, Any], bytes] | None:
    """The next message and its bytes as sent (the API's side); None when the rig closed."""
    try:
        header = await reader.readexactly(LENGTH.size)
        body = await reader.readexactly(_length(header))
    except asyncio.IncompleteReadError:
        return None
    return _decode(body), header + body


# --- where the rig listens, and who may connect ------------------------------------------------


def runtime_directory() -> Path:
    """A directory only this user can enter: $HELIXLAB_RUNTIME_DIR, else $XDG_RUNTIME_DIR/helixlab
    (systemd's per-user tmpfs), else /tmp/helixlab-UID. Made 0700; refused if anyone else owns it
    or can enter it (a directory made by another user to catch the socket)."""
    if os.environ.get("HELIXLAB_RUNTIME_DIR"):
        directory = Path(os.environ["HELIXLAB_RUNTIME_DIR"])
    elif os.environ.get("XDG_RUNTIME_DIR"):
        directory = Path(os.environ["XDG_RUNTIME_DIR"]) / "helixlab"
    else:
        directory = Path(tempfile.gettempdir()) / f"helixlab-{os.getuid()}"
    with contextlib.suppress(FileExistsError):
        directory.mkdir(mode=0o700, parents=True)
    found = os.lstat(directory)
    if not stat.S_ISDIR(found.st_mode) or found.st_uid != os.getuid():
        raise PermissionError(f"{directory} is not a directory of this user's")
    if found.st_mode & 0o077:
        raise PermissionError(f"{directory} is open to other users (mode {found.st_mode:o})")
    return directory


def rig_socket(data_root: Path) -> Path:
    """The rig's socket for a data root: one rig per data root, found by anyone who knows it."""
    name = hashlib.sha256(str(data_root.resolve()).encode()).hexdigest()[:16]
    return runtime_directory() / f"rig-{name}.sock"


# In the data root, the path of the socket its rig listens on, written by the rig: found from a
# shell whose runtime directory is not the service's (`helixlab estop`).
SOCKET_POINTER = ".rig-socket"


def peer_credentials(sock: socket.socket) -> tuple[int, int, int]:
    """The other end's process, user and group, as the kernel saw them when it connected."""
    raw = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, CREDENTIALS.size)
    pid, uid, gid = CREDENTIALS.unpack(raw)
    return pid, uid, gid


def same_user(sock: socket.socket) -> bool:
    return peer_credentials(sock)[1] == os.getuid()


def trusted_client(sock: socket.socket) -> bool:
    """This user, or root (who may stop any rig: `helixlab estop` from a root shell)."""
    return peer_credentials(sock)[1] in (os.getuid(), 0)


@dataclass(frozen=True)
class Handshake:
    """A connected client's socket, what the rig said of itself, and the reader of what comes
    next (nothing does until the client subscribes or asks)."""

    sock: socket.socket
    welcome: dict[str, Any]
    ring_fd: int | None
    receiver: Receiver


def connect(
    path: Path, client: str, timeout_s: float = 5.0, rig_uid: int | None = None
) -> Handshake:
    """Connect to the rig at `path` and shake hands (blocking). OSError if nothing answers,
    RigError if it refuses. The rig must run as this user, or as `rig_uid` (root's shell
    stopping a service's rig)."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    fds: list[int] = []
    try:
        sock.settimeout(timeout_s)
        sock.connect(str(path))
        if peer_credentials(sock)[1] != (os.getuid() if rig_uid is None else rig_uid):
            raise RigError(ErrorKind.PROTOCOL, f"{path} is served by another user")
        hello = {"type": "hello", "protocol": PROTOCOL_VERSION, "client": client}
        sock.sendall(encode(hello))
        first, fds, _, _ = socket.recv_fds(sock, 1 << 20, 1)
        receiver = Receiver(sock, first)
        welcome = receiver.receive()
        if welcome is None:
            raise RigError(ErrorKind.DISCONNECTED, "the rig closed the connection")
        if welcome["type"] == "refused":
            raise RigError(ErrorKind.PROTOCOL, f"the rig refused: {welcome.get('reason')}")
        if welcome["type"] != "welcome":
            raise RigError(ErrorKind.PROTOCOL, f"expected a welcome, not {welcome['type']!r}")
        sock.settimeout(None)
        return Handshake(sock, welcome, fds[0] if fds else None, receiver)
    except BaseException:
        for fd in fds:
            os.close(fd)
        sock.close()
        raise


# --- the frame ring ----------------------------------------------------------------------------

RING_MAGIC = b"HLXRING1"
RING_HEADER = struct.Struct("<8sIII")  # magic, slots, height, width
SLOT_HEADER = struct.Struct("<QQ")  # sequence (odd while written), frame number
SLOT_ALIGN = 64


class FrameRing:
    """Grey images of one size in shared memory: the rig writes, the API reads."""

    def __init__(self, fd: int, memory: mmap.mmap, slots: int, height: int, width: int) -> None:
        self._fd = fd
        self._memory = memory
        self.slots, self.height, self.width = slots, height, width
        pixels = height * width
        self._stride = -(-(SLOT_HEADER.size + pixels) // SLOT_ALIGN) * SLOT_ALIGN
        self._next_slot = 0
        self._sequence = 0

    @staticmethod
    def size_of(slots: int, height: int, width: int) -> int:
        stride = -(-(SLOT_HEADER.size + height * width) // SLOT_ALIGN) * SLOT_ALIGN
        return SLOT_ALIGN + slots * stride

    @classmethod
    def create(cls, height: int, width: int, slots: int = 4) -> FrameRing:
        """A new ring in an anonymous memory file (freed with its last user)."""
        fd = os.memfd_create("helixlab-frames", os.MFD_CLOEXEC)
        size = cls.size_of(slots, height, width)
        os.ftruncate(fd, size)
        memory = mmap.mmap(fd, size)
        RING_HEADER.pack_into(memory, 0, RING_MAGIC, slots, height, width)
        return cls(fd, memory, slots, height, width)

    @classmethod
    def attach(cls, fd: int) -> FrameRing:
        """The ring whose memory file `fd` is (passed by the rig), read only."""
        magic, slots, height, width = RING_HEADER.unpack(os.pread(fd, RING_HEADER.size, 0))
        if magic != RING_MAGIC:
            os.close(fd)
            raise RigError(ErrorKind.PROTOCOL, "not a helixlab frame ring")
        memory = mmap.mmap(fd, cls.size_of(slots, height, width), prot=mmap.PROT_READ)
        return cls(fd, memory, slots, height, width)

    def fileno(self) -> int:
        return self._fd

    def _offset(self, slot: int) -> int:
        return SLOT_ALIGN + slot * self._stride

    def _pixels(self, slot: int) -> NDArray[np.uint8]:
        start = self._offset(slot) + SLOT_HEADER.size
        return np.frombuffer(self._memory, np.uint8, self.height * self.width, start).reshape(
            self.height, self.width
        )

    def write(self, frame: int, image: NDArray[np.uint8]) -> tuple[int, int]:
        """Copy `image` into the next slot; (slot, sequence) for the reader."""
        if image.shape != (self.height, self.width):
            raise ValueError(f"an image of {image.shape} in a ring of {self.height, self.width}")
        slot, self._next_slot = self._next_slot, (self._next_slot + 1) % self.slots
        offset = self._offset(slot)
        self._sequence += 2
        SLOT_HEADER.pack_into(self._memory, offset, self._sequence - 1, frame)  # being written
        np.copyto(self._pixels(slot), image)
        SLOT_HEADER.pack_into(self._memory, offset, self._sequence, frame)
        return slot, self._sequence

    def read(self, slot: int, sequence: int) -> NDArray[np.uint8] | None:
        """A copy of the image written as `sequence` in `slot`; None if it has been overwritten
        since (the reader was late) or is being written."""
        if not 0 <= slot < self.slots:
            return None
        offset = self._offset(slot)
        if SLOT_HEADER.unpack_from(self._memory, offset)[0] != sequence:
            return None
        image = self._pixels(slot).copy()
        if SLOT_HEADER.unpack_from(self._memory, offset)[0] != sequence:
            return None
        return image

    def close(self) -> None:
        with contextlib.suppress(BufferError, ValueError):
            self._memory.close()
        with contextlib.suppress(OSError):
            os.close(self._fd)
