"""`helixlab estop [--data-dir DIR]`: the emergency stop from a shell, straight to the rig's
process over its socket — with or without the API's process, tokens or the lock. Outputs off,
FAULT latched with who pressed it (this user, from a shell), until a reset. Prints the rig's
answer as JSON; exit status 1 when no rig answers for that data directory."""

from __future__ import annotations

import argparse
import getpass
from pathlib import Path
from typing import Any

from app.cli.output import print_json
from app.cli.serve import data_root
from app.protocol import Op, RigError, connect, encode, rig_socket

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


def run(args: argparse.Namespace) -> int:
    root = data_root(args.data_dir)
    path = rig_socket(root)
    by = f"{getpass.getuser()} from a shell"
    try:
        handshake = connect(path, "shell", timeout_s=ANSWER_TIMEOUT_S)
    except (OSError, RigError) as error:
        print(f"helixlab estop: no rig answers for {root} ({path}): {error}", flush=True)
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
