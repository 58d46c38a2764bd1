"""Campaigns as clients send them, read in a worker process of the API's.

Parsing, validating and expanding a campaign is pure Python: a 10 000-step sweep takes a
quarter of a second of a core, 40 000 TOML tables half a second. In the API's process that
would hold the GIL every client's video and telemetry need. Each text is read by a process of
its own, forked from a server that has imported the campaign models (so it starts in
milliseconds), within `TIMEOUT_S` and `MEMORY_BYTES`, and killed if it overruns: nothing is
shared with it but a pipe, so a kill cannot leave a lock held (a `multiprocessing.Pool`
terminated mid-task could). The text's size and depth are bounded before it is parsed
(`app.campaigns.bounds`).
"""

from __future__ import annotations

import asyncio
import multiprocessing
import resource
from multiprocessing.connection import Connection
from typing import Any, Literal

from app.campaigns.spec import Campaign, parse_campaign, stored_spec
from app.protocol import ErrorKind, RigError

TIMEOUT_S = 10.0
MEMORY_BYTES = 2 * 1024**3  # the reader's address space: the parser cannot take the machine
MAX_WAITING = 4  # texts being read or waiting; more are refused as busy

_CONTEXT = multiprocessing.get_context("forkserver")
_CONTEXT.set_forkserver_preload(["app.campaigns.spec"])


def queued(campaign: Campaign) -> dict[str, Any]:
    """A campaign as the rig queues it (`CampaignSubmitArgs`): its name, stored spec, planned
    steps and the targets it steers to; ValueError if it is too large to store."""
    return {
        "name": campaign.name,
        "spec_json": stored_spec(campaign),
        "steps": len(campaign.expanded()),
        "targets_mm": campaign.targets_mm(),
    }


def _read(text: str, kind: Literal["toml", "json"], reply: Connection) -> None:
    """In the reader: ("queued", the campaign as queued) or ("refused", why)."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))
    try:
        reply.send(("queued", queued(parse_campaign(text, kind))))
    except ValueError as error:
        reply.send(("refused", str(error)))
    except MemoryError:
        reply.send(("refused", f"the campaign needs over {MEMORY_BYTES >> 30} GiB to read"))


class Intake:
    def __init__(self) -> None:
        self._waiting = 0
        self._one_at_a_time = asyncio.Lock()

    async def campaign(self, text: str, kind: Literal["toml", "json"]) -> dict[str, Any]:
        """ValueError (why, naming the bound) for a text that is not a campaign; RigError
        (busy) when `MAX_WAITING` texts are already being read."""
        if self._waiting >= MAX_WAITING:
            raise RigError(ErrorKind.BUSY, f"{MAX_WAITING} campaigns are being read; try again")
        self._waiting += 1
        try:
            async with self._one_at_a_time:
                return await asyncio.to_thread(_read_in_a_process, text, kind)
        finally:
            self._waiting -= 1


def _read_in_a_process(text: str, kind: Literal["toml", "json"]) -> dict[str, Any]:
    """On a thread of the API's: the reader started (the first start launches the fork
    server), waited for within the deadline, and its answer taken before it is joined (a
    large answer waits in the pipe until it is read)."""
    receive, reply = _CONTEXT.Pipe(duplex=False)
    reader = _CONTEXT.Process(target=_read, args=(text, kind, reply), daemon=True)
    reader.start()
    reply.close()
    try:
        if not receive.poll(TIMEOUT_S):
            raise ValueError(f"the campaign took over {TIMEOUT_S:g} s to read")
        try:
            outcome, said = receive.recv()
        except EOFError:  # it died: the kernel's OOM killer, a crash
            reader.join()
            raise ValueError(f"the campaign's reader died (exit {reader.exitcode})") from None
    finally:
        receive.close()
        reader.kill()
        reader.join()
    if outcome == "refused":
        raise ValueError(said)
    return dict(said)
