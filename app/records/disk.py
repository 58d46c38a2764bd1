"""The data disk: room kept back for the record of its own filling up, and the free space
watched, so that a full disk ends a run in FAULT with a reason instead of silently.

At start-up a reserve file is allocated; when the disk fills (free space under the minimum,
or a write fails), the reserve is freed so that the event saying why, the run's header and
the catalog's update still fit. A disk already full at start-up makes the server read-only.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

RESERVE_BYTES = 4 * 1024 * 1024
RESERVE_NAME = ".reserve"


def megabytes(count_bytes: float) -> str:
    return f"{count_bytes / 1e6:.1f} MB"


class DataDisk:
    def __init__(self, root: Path, min_free_bytes: int) -> None:
        self.root = root
        self.min_free_bytes = min_free_bytes
        self.reserve = root / RESERVE_NAME
        self.full: str | None = None  # why the server is read-only, once it is
        self.full = self.low() or self._keep_reserve()

    def free_bytes(self) -> int:
        return shutil.disk_usage(self.root).free

    def low(self) -> str | None:
        """Why the disk counts as full now, or None."""
        free = self.free_bytes()
        if free < self.min_free_bytes:
            return (
                f"the data disk has {megabytes(free)} free, under the "
                f"{megabytes(self.min_free_bytes)} minimum ([server] min_free_disk_mb)"
            )
        return None

    def _keep_reserve(self) -> str | None:
        try:
            descriptor = os.open(self.reserve, os.O_WRONLY | os.O_CREAT, 0o600)
            try:
                if hasattr(os, "posix_fallocate"):  # the blocks themselves, not a sparse file
                    os.posix_fallocate(descriptor, 0, RESERVE_BYTES)
                elif os.fstat(descriptor).st_size < RESERVE_BYTES:  # macOS: written out
                    os.pwrite(descriptor, bytes(RESERVE_BYTES), 0)
            finally:
                os.close(descriptor)
        except OSError as error:
            return f"cannot keep {megabytes(RESERVE_BYTES)} in reserve on the data disk: {error}"
        return None

    def fill(self, cause: str) -> None:
        """The disk is full from now on (read-only); the reserve is given back for the record."""
        self.full = self.full or cause
        with contextlib.suppress(OSError):
            self.reserve.unlink()
