"""`helixlab`: one console script, one subcommand per job.

Each subcommand module registers its parser and handler; a handler returns the exit code.
Bad input (a ValueError from the models) is reported in one line, exit code 2, no traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from app.cli import (
    bench,
    calibrate,
    campaign,
    check_rig,
    estop,
    force,
    install_service,
    presets,
    report,
    serve,
    sim_instrument,
    simulate,
    sweep,
    track,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="helixlab",
        description="Control software and physics twin of a magneto-acoustic microswimmer rig.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (
        force,
        simulate,
        bench,
        sim_instrument,
        check_rig,
        campaign,
        track,
        calibrate,
        report,
        sweep,
        serve,
        estop,
        presets,
        install_service,
    ):
        module.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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
