"""`helixlab bench`: benchmark results as JSON (also `make bench`)."""

from __future__ import annotations

import argparse
from typing import Any

from app.cli.output import print_json


def register(commands: Any) -> None:
    p = commands.add_parser("bench", help="run the benchmarks, print JSON", description=__doc__)
    p.add_argument(
        "--quick", action="store_true", help="shorter runs (a smoke test, not a measure)"
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from app.bench.suite import run_all  # every bench's imports: only for this command

    print_json(run_all(quick=args.quick))
    return 0
