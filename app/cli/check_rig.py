"""`helixlab check-rig`: the bring-up report. Assemble the rig from a configuration, report per
instrument what was opened and what it made of the configuration (identity, buffers and the
resulting latency, the watchdog, the sample rate set, the camera's frame rate, the generator's
error queue), each pass, warn or fail with the reason; grab one frame; close, outputs off.

Exit status 0 when nothing failed (warnings allowed), 1 when something did. Without --config it
checks the simulated rig. docs/bring-up.md says what to measure by hand beside it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from app.cli.bring_up import Finding, bring_up, failed
from app.cli.output import print_json
from app.config import load_config

MARKS = {"pass": "PASS", "warn": "WARN", "fail": "FAIL"}


def register(commands: Any) -> None:
    p = commands.add_parser(
        "check-rig", help="open every instrument once and report", description=__doc__
    )
    p.add_argument("--config", type=Path, help="the rig's TOML file (default: the simulated rig)")
    p.add_argument("--json", action="store_true", help="the findings as JSON, for a script")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    findings = bring_up(load_config(args.config))
    if args.json:
        print_json({"failed": failed(findings), "findings": [f.as_json() for f in findings]})
    else:
        sys.stdout.write(table(findings))
    return 1 if failed(findings) else 0


def table(findings: list[Finding]) -> str:
    """One line per finding, for a person at the rig."""
    lines = []
    for f in findings:
        value = "" if f.value is None else f" = {json.dumps(f.value, ensure_ascii=False)}"
        lines.append(f"{MARKS[f.verdict]}  {f.instrument}: {f.item}{value}\n      {f.reason}")
    verdict = "FAILED" if failed(findings) else "ready"
    return "\n".join(lines) + f"\n\n{verdict}\n"
