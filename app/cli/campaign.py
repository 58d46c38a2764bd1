"""`helixlab campaign run FILE --sim`: run a campaign (JSON or TOML) on the simulated rig and
print each step's outcome as JSON. `helixlab campaign submit FILE --server URL [--wait]`:
queue it on a running server instead (and follow it).

With --virtual-time the rig runs as fast as the CPU allows and the result depends only on the
seed; without it, at the camera's frame rate. `--config` takes the rig's parameters (swimmer,
fluid, channel, presets, limits) from a file; --sim then swaps every instrument for its twin.
`--record DIR` records the runs and the campaign in DIR as the server would (for `helixlab
report`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
from pathlib import Path
from typing import Any

from app.campaigns.runner import CampaignRunner
from app.campaigns.spec import load_campaign
from app.cli.output import ProgressBar, print_json
from app.client import Client
from app.config import load_config
from app.loop.clock import WallClock
from app.loop.engine import Engine
from app.presets import resolved
from app.records.recorded_campaign import recorded_campaign
from app.rig import assemble, simulated


def register(commands: Any) -> None:
    p = commands.add_parser(
        "campaign",
        help="run a campaign of experiment steps",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = p.add_subparsers(dest="campaign_command", required=True, metavar="ACTION")
    run_parser = actions.add_parser("run", help="run a campaign file on the simulated rig")
    run_parser.add_argument(
        "file", type=Path, help="the campaign, .json or .toml, or a preset's name"
    )
    run_parser.add_argument("--sim", action="store_true", help="on the simulated rig (required)")
    run_parser.add_argument(
        "--virtual-time", action="store_true", help="as fast as the CPU allows, deterministic"
    )
    run_parser.add_argument("--seed", type=int, help="the simulation's seed (default: config's)")
    run_parser.add_argument("--config", type=Path, help="the rig's TOML file")
    run_parser.add_argument(
        "--record",
        type=Path,
        metavar="DIR",
        help="record its runs (video, telemetry, events) and itself in DIR, as the server does",
    )
    run_parser.add_argument(
        "--json", action="store_true", help="print the results as JSON (the default and only form)"
    )
    run_parser.set_defaults(handler=run)
    submit = actions.add_parser("submit", help="queue a campaign file on a running server")
    submit.add_argument("file", type=Path, help="the campaign, .json or .toml, or a preset's name")
    submit.add_argument("--server", required=True, help="the server's URL, http://host:port")
    submit.add_argument("--token", help="an operator token (if the server has tokens)")
    submit.add_argument("--wait", action="store_true", help="follow it to the end (progress bar)")
    submit.set_defaults(handler=submit_campaign)


def run(args: argparse.Namespace) -> int:
    if not args.sim:
        raise ValueError("campaigns run here on the simulated rig only: add --sim")
    campaign = load_campaign(resolved(args.file, "campaigns"))
    config = simulated(load_config(args.config), args.seed)
    planned = len(campaign.expanded())
    bar = ProgressBar(planned, campaign.name)
    with (
        assemble(config, pace=None if args.virtual_time else WallClock()) as rig,
        contextlib.ExitStack() as recording,
    ):
        engine = Engine(rig)
        if args.record is not None:
            finish = recording.enter_context(
                recorded_campaign(args.record, config, engine, campaign)
            )
        runner = CampaignRunner(engine, progress=lambda i, n, action: bar.update(i, action))
        try:
            results = runner.run(campaign)
            if args.record is not None:
                finish(results)
        finally:
            bar.update(planned, "finished")
            bar.close()
    outcomes = [r.outcome for r in results]
    print_json(
        {
            "campaign": campaign.name,
            "seed": config.seed,
            "virtual_time": args.virtual_time,
            "recorded_in": None if args.record is None else str(args.record),
            "completed": all(o in ("reached", "done") for o in outcomes),
            "steps": [dataclasses.asdict(r) for r in results],
        }
    )
    return 0 if all(o in ("reached", "done") for o in outcomes) else 1


def submit_campaign(args: argparse.Namespace) -> int:
    campaign = load_campaign(resolved(args.file, "campaigns"))
    with Client(args.server, token=args.token) as lab:
        lab.take_lock(holder="campaign submit")  # queueing is control: it needs the lock
        try:
            campaign_id = lab.submit_campaign(campaign)
        finally:
            lab.release_lock()
        if not args.wait:
            print_json({"id": campaign_id, "status": "queued"})
            return 0
        bar = ProgressBar(len(campaign.expanded()), campaign.name)
        try:
            record = lab.wait_for_campaign(
                campaign_id, progress=lambda r: bar.update(r["step"], r["status"])
            )
        finally:
            bar.close()
    print_json(record)
    return 0 if record["status"] == "completed" else 1
