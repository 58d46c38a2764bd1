"""`helixlab presets [--json]`: the rigs (`--config NAME`) and the campaigns and studies
(`helixlab campaign run NAME`, `helixlab sweep NAME`) that ship with helixlab, with what each
is and where its file is (to read, or to copy and adjust)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.output import print_json
from app.presets import Kind, names, resolved, summary


def register(commands: Any) -> None:
    p = commands.add_parser("presets", help="the rigs and campaigns that ship, by name")
    p.add_argument("--json", action="store_true", help="as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    kinds: tuple[Kind, ...] = ("rigs", "campaigns")
    listed: dict[str, list[dict[str, str]]] = {
        kind: [
            {"name": n, "about": summary(kind, n), "file": str(resolved(Path(n), kind))}
            for n in names(kind)
        ]
        for kind in kinds
    }
    if args.json:
        print_json(listed)
        return 0
    usage = {
        "rigs": "--config NAME",
        "campaigns": "helixlab campaign run NAME / helixlab sweep NAME",
    }
    for kind in kinds:
        print(f"{kind} ({usage[kind]}):")
        for preset in listed[kind]:
            print(f"  {preset['name']:<16} {preset['about']}")
            print(f"  {'':<16} {preset['file']}")
    return 0
