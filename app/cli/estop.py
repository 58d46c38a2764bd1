"""`helixlab estop [--data-dir DIR]`: the emergency stop from a shell, straight to the rig's
process over its socket — with or without the API's process, tokens or the lock. Outputs off,
FAULT latched with who pressed it (this user, from a shell), until a reset. Prints the rig's
answer as JSON; exit status 1 when no rig answers for that data directory. The rig is found
where it said it listens (a pointer in the data root), so a shell finds a service's rig whatever
its own runtime directory; root's shell stops a rig of any user's; nothing prints a
traceback."""

from __future__ import annotations

import argparse
import getpass
import os
from pathlib import Path
from typing import Any

from app.cli.output import print_json
from app.cli.serve import data_root
from app.protocol import SOCKET_POINTER, Op, RigError, connect, encode, rig_socket

ANSWER_TIMEOUT_S = 3.0  # the rig answers within 1 s, acknowledged by its engine or not


def register(commands: Any) -> None:
    p = commands.add_parser(
        "estop",
        help="emergency stop, from a shell, straight to the rig (no API needed)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--data-dir", type=Path, help="the data root the rig serves (as serve)")
    p.set_defaults(handler=run)


def sockets(root: Path) -> tuple[list[Path], list[str]]:
    """Where the rig of `root` may listen: where it said it does (the data root's pointer: a
    service's runtime directory is not this shell's), then where this user's runtime
    directory puts it; and why a place could not be read."""
    found, why = [], []
    try:
        found.append(Path((root / SOCKET_POINTER).read_text().strip()))
    except FileNotFoundError:
        pass
    except OSError as error:
        why.append(f"cannot read {root / SOCKET_POINTER}: {error.strerror}")
    try:
        found.append(rig_socket(root))
    except (OSError, PermissionError) as error:
        why.append(str(error))
    return list(dict.fromkeys(found)), why


def run(args: argparse.Namespace) -> int:
    root = data_root(args.data_dir)
    by = f"{getpass.getuser()} from a shell"
    try:  # root's shell stops the rig of whoever owns the data root
        rig_uid = root.stat().st_uid if os.getuid() == 0 else None
    except OSError:
        rig_uid = None
    paths, said = sockets(root)
    handshake = None
    for path in paths:
        try:
            handshake = connect(path, "shell", timeout_s=ANSWER_TIMEOUT_S, rig_uid=rig_uid)
            break
        except (OSError, RigError) as error:
            said.append(f"{path}: {error}")
    if handshake is None:
        print(f"helixlab estop: no rig answers for {root} ({'; '.join(said)})", flush=True)
        return 1
    with handshake.sock as sock:
        sock.settimeout(ANSWER_TIMEOUT_S)
        request = {"type": "request", "id": 1, "op": Op.ESTOP.value, "args": {"by": by}}
        try:
            sock.sendall(encode(request))
            reply = handshake.receiver.receive()
        except OSError as error:
            print(f"helixlab estop: the rig did not answer: {error}", flush=True)
            return 1
    if reply is None or not reply.get("ok"):
        print(f"helixlab estop: the rig refused: {reply}", flush=True)
        return 1
    print_json(reply["result"] | {"by": by})
    return 0
