"""Campaigns as clients send them, read in a worker process of the API's.

Parsing, validating and expanding a campaign is pure Python: a 10 000-step sweep takes a
quarter of a second of a core, 40 000 TOML tables half a second. In the API's process that
would hold the GIL every client's video and telemetry need. The worker (forked from a server
that has imported the campaign models, so it starts in milliseconds) is started on first use,
reads one text at a time within `TIMEOUT_S` and `MEMORY_BYTES`, and is replaced when a text
overruns. The text's size and depth are bounded before it is parsed (`app.campaigns.bounds`).
"""

from __future__ import annotations

import asyncio
import multiprocessing
import resource
from multiprocessing.pool import Pool
from typing import Any, Literal

from app.campaigns.spec import Campaign, parse_campaign
from app.protocol import ErrorKind, RigError

TIMEOUT_S = 10.0
MEMORY_BYTES = 2 * 1024**3  # the worker's address space: the parser cannot take the machine
MAX_WAITING = 4  # texts being read or waiting; more are refused as busy

_CONTEXT = multiprocessing.get_context("forkserver")
_CONTEXT.set_forkserver_preload(["app.campaigns.spec"])


def read_campaign(text: str, kind: Literal["toml", "json"]) -> dict[str, Any]:
    """In the worker: the campaign as the rig queues it."""
    return queued(parse_campaign(text, kind))


def queued(campaign: Campaign) -> dict[str, Any]:
    """A campaign as the rig queues it (`CampaignSubmitArgs`): its name, spec, planned steps
    and the targets it steers to."""
    return {
        "name": campaign.name,
        "spec": campaign.model_dump(mode="json"),
        "steps": len(campaign.expanded()),
        "targets_mm": campaign.targets_mm(),
    }


def _bounded_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


class Intake:
    def __init__(self) -> None:
        self._pool: Pool | None = None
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
                return await self._read(text, kind)
        finally:
            self._waiting -= 1

    async def _read(self, text: str, kind: Literal["toml", "json"]) -> dict[str, Any]:
        if self._pool is None:  # the first start launches the fork server: off the event loop
            self._pool = await asyncio.to_thread(_CONTEXT.Pool, 1, initializer=_bounded_memory)
        loop = asyncio.get_running_loop()
        done: asyncio.Future[dict[str, Any]] = loop.create_future()

        def settle(result: Any, failed: bool) -> None:
            if done.done():
                return
            if failed:
                done.set_exception(result)
            else:
                done.set_result(result)

        self._pool.apply_async(
            read_campaign,
            (text, kind),
            callback=lambda r: loop.call_soon_threadsafe(settle, r, False),
            error_callback=lambda e: loop.call_soon_threadsafe(settle, e, True),
        )
        try:
            return await asyncio.wait_for(done, TIMEOUT_S)
        except TimeoutError:
            await asyncio.to_thread(self.close)  # the worker is still at it: a new one next
            raise ValueError(f"the campaign took over {TIMEOUT_S:g} s to read") from None
        except MemoryError:
            await asyncio.to_thread(self.close)
            raise ValueError(f"the campaign needs over {MEMORY_BYTES >> 30} GiB to read") from None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool = None
