"""Run reports for the API: made in a process of their own (`python -m app.report`), one at a
time, and once per run however many callers ask meanwhile — they all wait for the same one.

A report takes a core for a second or more and, for a long run, much memory; its analysis
uses the twin's physics. None of that belongs in the API's process, nor near the rig's.
"""

from __future__ import annotations

import asyncio
import errno
import sys
from pathlib import Path
from typing import Any

from app.protocol import ErrorKind, RigError
from app.records.strict_json import load_object

MAX_JOBS = 8  # reports waiting or being made; more callers are refused until they are done
JOB_TIMEOUT_S = 600.0


REPORT_KEYS = {"run_id", "frames", "acoustic_windows", "not_computed", "files"}


def cached(directory: Path) -> dict[str, Any] | None:
    """The report kept in the run's directory, if it is one (an object with a report's keys,
    every number finite) and not older than its table; otherwise it is made again."""
    made = directory / "report" / "report.json"
    table = directory / "telemetry.csv"
    try:
        if table.exists() and made.stat().st_mtime < table.stat().st_mtime:
            return None
    except OSError:
        return None
    report = load_object(made)
    return report if report is not None and set(report) >= REPORT_KEYS else None


class Reports:
    def __init__(self) -> None:
        self._jobs: dict[Path, asyncio.Task[dict[str, Any]]] = {}
        self._one_at_a_time = asyncio.Semaphore(1)

    async def report(self, directory: Path) -> dict[str, Any]:
        """The run's report, kept or made now. ValueError: the run cannot give one (why);
        RigError (busy): too many reports are being made."""
        job = self._jobs.get(directory)
        if job is None:
            if len(self._jobs) >= MAX_JOBS:
                raise RigError(ErrorKind.BUSY, f"{MAX_JOBS} reports are being made; ask again soon")
            job = asyncio.create_task(self._make(directory))
            self._jobs[directory] = job
            job.add_done_callback(lambda _: self._jobs.pop(directory, None))
        return await asyncio.shield(job)

    async def _make(self, directory: Path) -> dict[str, Any]:
        async with self._one_at_a_time:
            report = cached(directory)  # made while this one waited
            if report is not None:
                return report
            process = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "app.report", str(directory),
                stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE,
            )  # fmt: skip
            try:
                _, errors = await asyncio.wait_for(process.communicate(), JOB_TIMEOUT_S)
            except TimeoutError:
                process.kill()
                await process.wait()
                raise RuntimeError(f"the report took over {JOB_TIMEOUT_S:g} s") from None
            said = errors.decode(errors="replace").strip()
            reason = said.splitlines()[-1][:500] if said else "the run gives no report"
            reason = reason.replace(str(directory), f"run {directory.name}")  # no path said
            if process.returncode == 2:
                raise ValueError(reason)
            if process.returncode == 3:
                raise OSError(errno.ENOSPC, reason)
            if process.returncode != 0:
                raise RuntimeError(f"the report failed ({process.returncode}): {said[-500:]}")
            report = cached(directory)
            if report is None:
                raise RuntimeError("the report was made but cannot be read back")
            return report
