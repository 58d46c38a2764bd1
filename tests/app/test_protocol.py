"""The protocol between the rig's process and the API's (`app.protocol`), against a rig host
in this process: who may connect (this user only, in a private directory), the versioned
handshake, the framing's bounds, the order of events and replies, and the frame ring."""

import contextlib
import os
import socket
import stat
import struct
import tempfile

import numpy as np
import pytest

from app.config import RigConfig
from app.protocol import (
    LENGTH,
    MAX_MESSAGE_BYTES,
    PROTOCOL_VERSION,
    FrameRing,
    Op,
    Receiver,
    RigError,
    connect,
    encode,
    rig_socket,
    runtime_directory,
)
from app.rig_process.host import RigHost


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """A rig whose socket is in a runtime directory of its own, in /tmp (which `nobody` can
    cross): a test here opens it to other users for a moment, which would refuse every other
    helixlab this user starts meanwhile (`make run`, a test beside it)."""
    with (
        tempfile.TemporaryDirectory(prefix="helixlab-protocol-") as runtime,
        pytest.MonkeyPatch.context() as patch,
    ):
        patch.setenv("HELIXLAB_RUNTIME_DIR", runtime)
        data_root = tmp_path_factory.mktemp("protocol")
        with RigHost(RigConfig(), data_root, virtual_time=True) as host:
            yield host


def raw(rig, message: dict) -> dict | None:
    """What the rig answers a hand-made first message with."""
    with socket.socket(socket.AF_UNIX) as sock:
        sock.settimeout(10)
        sock.connect(str(rig.socket_path))
        with contextlib.suppress(BrokenPipeError):  # refused at the door: its words are here
            sock.sendall(encode(message))
        return Receiver(sock).receive()


def test_the_socket_is_in_a_directory_only_this_user_can_enter(rig):
    directory = rig.socket_path.parent
    assert directory == runtime_directory()
    found = os.stat(directory)
    assert found.st_uid == os.getuid()
    assert stat.S_IMODE(found.st_mode) == 0o700
    assert stat.S_IMODE(os.stat(rig.socket_path).st_mode) == 0o600
    assert rig.socket_path == rig_socket(rig.service.data_root)


def test_a_directory_others_can_enter_is_refused(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir(mode=0o777)
    shared.chmod(0o777)
    monkeypatch.setenv("HELIXLAB_RUNTIME_DIR", str(shared))
    with pytest.raises(PermissionError, match="open to other users"):
        runtime_directory()


def test_another_protocol_version_or_no_hello_is_refused_with_the_reason(rig):
    wrong = raw(rig, {"type": "hello", "protocol": PROTOCOL_VERSION + 1, "client": "api"})
    assert wrong["type"] == "refused"
    assert f"this rig speaks {PROTOCOL_VERSION}" in wrong["reason"]
    assert raw(rig, {"type": "request", "op": "estop"})["type"] == "refused"
    stranger = raw(rig, {"type": "hello", "protocol": PROTOCOL_VERSION, "client": "browser"})
    assert "not one of api, shell" in stranger["reason"]


@pytest.mark.skipif(os.getuid() != 0, reason="only root can run a process as another user")
def test_another_user_is_refused_by_its_peer_credentials(rig):
    os.chmod(rig.socket_path.parent, 0o711)  # let `nobody` reach the socket: the kernel's check
    os.chmod(rig.socket_path, 0o666)  # is out of the way, the rig's own is what is tested
    read_end, write_end = os.pipe()
    child = os.fork()
    if child == 0:  # pragma: no cover - runs in the child
        os.close(read_end)
        os.setgid(65534)
        os.setuid(65534)  # nobody
        try:
            answer = raw(rig, {"type": "hello", "protocol": PROTOCOL_VERSION, "client": "shell"})
            os.write(write_end, (answer or {}).get("reason", "none").encode())
        except BaseException as error:
            os.write(write_end, repr(error).encode())
        finally:
            os._exit(0)
    os.close(write_end)
    try:
        said = os.read(read_end, 1000).decode()
        os.waitpid(child, 0)
    finally:
        os.close(read_end)
        os.chmod(rig.socket_path.parent, 0o700)
        os.chmod(rig.socket_path, 0o600)
    assert said == "only the user running helixlab (or root) may connect"


def test_a_second_rig_on_the_same_data_directory_is_refused(rig):
    with pytest.raises(ValueError, match="another helixlab rig is running"):
        RigHost(RigConfig(), rig.service.data_root, virtual_time=True)
    assert raw(rig, {"type": "hello", "protocol": PROTOCOL_VERSION, "client": "shell"})["type"] == (
        "welcome"
    )  # the first is untouched


def test_a_message_longer_than_the_bound_is_refused_before_it_is_read():
    with pytest.raises(ValueError, match="over"):
        encode({"type": "x", "text": "a" * MAX_MESSAGE_BYTES})
    left, right = socket.socketpair()
    with left, right:
        left.sendall(LENGTH.pack(MAX_MESSAGE_BYTES + 1))
        with pytest.raises(RigError, match="over the limit"):
            Receiver(right).receive()


def request(handshake, op: Op, args=None, lock=None, request_id=1) -> dict:
    message = {"type": "request", "id": request_id, "op": op.value, "args": args or {}}
    if lock is not None:
        message["lock"] = lock
    handshake.sock.sendall(encode(message))
    while True:
        reply = handshake.receiver.receive()
        if reply["type"] == "reply" and reply["id"] == request_id:
            return reply


def test_control_needs_the_lock_and_an_estop_does_not(rig):
    shell = connect(rig.socket_path, "shell")
    with shell.sock:
        refused = request(shell, Op.START)
        assert refused["error"]["kind"] == "locked"
        key = request(shell, Op.LOCK_TAKE, {"holder": "test", "by": "test", "force": True})
        key = key["result"]["key"]
        assert request(shell, Op.START, lock=key)["result"]["mode"] == "START"
        stopped = request(shell, Op.ESTOP, {"by": "the test"})["result"]
        assert stopped == {"mode": "FAULT", "outputs_off_from_outside": False}
        assert request(shell, Op.RESET, lock=key)["result"]["mode"] == "IDLE"
        bad = request(shell, Op.INITIALIZE, {"target_mm": [9, 0, float("nan")]}, lock=key)
        assert bad["error"]["kind"] == "invalid"  # validated again in the rig
        shell.sock.sendall(encode({"type": "request", "id": 7, "op": "levitate"}))
        assert shell.receiver.receive()["error"]["kind"] == "protocol"


def test_a_commands_events_arrive_before_its_reply(rig):
    api = connect(rig.socket_path, "api")
    if api.ring_fd is not None:
        os.close(api.ring_fd)
    with api.sock:
        api.sock.sendall(encode({"type": "subscribe"}))
        key = request(api, Op.LOCK_TAKE, {"holder": "t", "by": "t", "force": True})["result"]["key"]
        api.sock.sendall(encode({"type": "request", "id": 9, "op": "start", "lock": key}))
        seen = []
        while True:
            message = api.receiver.receive()
            if message["type"] == "reply" and message["id"] == 9:
                break
            seen.append(message)
        mode_events = [m for m in seen if m["type"] == "event" and m["kind"] == "mode"]
        assert mode_events[-1]["detail"]["mode"] == "START"
        assert message["result"]["mode"] == "START"
        assert request(api, Op.STOP, lock=key, request_id=10)["result"]["mode"] == "IDLE"


def test_the_ring_hands_frames_whole_and_skips_one_overwritten():
    ring = FrameRing.create(height=4, width=6, slots=2)
    reader = FrameRing.attach(os.dup(ring.fileno()))
    try:
        first = np.arange(24, dtype=np.uint8).reshape(4, 6)
        slot, sequence = ring.write(7, first)
        np.testing.assert_array_equal(reader.read(slot, sequence), first)
        ring.write(8, first + 1)
        ring.write(9, first + 2)  # the first slot again
        assert reader.read(slot, sequence) is None  # the reader was late: skipped, not torn
        with pytest.raises(ValueError, match="in a ring of"):
            ring.write(10, np.zeros((5, 6), np.uint8))
    finally:
        reader.close()
        ring.close()


def test_a_torn_read_is_never_shown():
    """A writer in another process races the reader on one slot, as the rig races the API:
    every image the reader gets is one the writer wrote whole (all its pixels one value)."""
    ring = FrameRing.create(height=512, width=1024, slots=1)
    reader = FrameRing.attach(os.dup(ring.fileno()))
    notes_read, notes_write = os.pipe()
    child = os.fork()
    if child == 0:  # pragma: no cover - the writer, in the child
        os.close(notes_read)
        try:
            for value in range(1, 4000):
                slot, sequence = ring.write(value, np.full((512, 1024), value % 256, np.uint8))
                os.write(notes_write, struct.pack("<qq", slot, sequence))
        finally:
            os._exit(0)
    os.close(notes_write)
    whole = skipped = 0
    try:
        with os.fdopen(notes_read, "rb") as notes:
            while note := notes.read(16):
                image = reader.read(*struct.unpack("<qq", note))
                if image is None:
                    skipped += 1
                else:
                    assert image.min() == image.max()
                    whole += 1
    finally:
        os.waitpid(child, 0)
        reader.close()
        ring.close()
    assert whole > 0
