"""`helixlab`: one console script, one subcommand per job.

Each subcommand module registers its parser and handler; a handler returns the exit code.
Bad input (a ValueError from the models) is reported in one line, exit code 2, no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

# The subcommands, in the order `helixlab --help` lists them: module names under app.cli.
COMMANDS = (
    "force",
    "simulate",
    "bench",
    "sim-instrument",
    "check-rig",
    "campaign",
    "track",
    "calibrate",
    "report",
    "sweep",
    "serve",
    "estop",
    "presets",
    "install-service",
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Every subcommand's parser, or `only` that one's: a command imports just its own module
    (`helixlab serve` and `helixlab estop` start in a fraction of a second, not after the
    twin, the vision and the reports have been imported)."""
    parser = argparse.ArgumentParser(
        prog="helixlab",
        description="Control software and physics twin of a magneto-acoustic microswimmer rig.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS if only is None else (only,):
        importlib.import_module(f"app.cli.{name.replace('-', '_')}").register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = argv[0] if argv and argv[0] in COMMANDS else None
    args = build_parser(command).parse_args(argv)
    try:
        code: int = args.handler(args)
    except ValueError as error:
        print(f"helixlab {args.command}: error: {error}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader left early (`helixlab force | head`): stop quietly, as Python's docs advise.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
