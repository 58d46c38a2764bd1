"""`helixlab bench`: benchmark results as JSON (also `make bench`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from app.cli.output import print_json


def register(commands: Any) -> None:
    p = commands.add_parser("bench", help="run the benchmarks, print JSON", description=__doc__)
    p.add_argument(
        "--quick", action="store_true", help="shorter runs (a smoke test, not a measure)"
    )
    p.add_argument(
        "--only",
        metavar="GROUP[,GROUP]",
        type=lambda text: [name.strip() for name in text.split(",") if name.strip()],
        default=[],
        help="run these groups alone: twin, loop, coils, server, panel, supervisor, "
        "processes, after-the-run",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from app.bench.suite import run_all  # every bench's imports: only for this command

    try:
        results = run_all(quick=args.quick, only=args.only)
    except ValueError as error:
        print(f"helixlab bench: {error}", file=sys.stderr)
        return 2
    print_json(results)
    return 0
