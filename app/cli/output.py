"""JSON on stdout, the contract of every physics subcommand; progress notes on stderr."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np


def _plain(value: Any) -> Any:
    """numpy values to JSON values; NaN becomes null (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_plain(v) for v in value]
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating | float):
        return None if math.isnan(value) else float(value)
    return value


def note(message: str) -> None:
    """A progress line for a person at a terminal; nothing when stderr is piped."""
    if sys.stderr.isatty():
        print(f"helixlab: {message}…", file=sys.stderr, flush=True)


def print_json(payload: dict[str, Any]) -> None:
    json.dump(_plain(payload), sys.stdout, indent=2)
    sys.stdout.write("\n")


class ProgressBar:
    """`[#####-----] 12/40 label` redrawn in place on stderr; drawn only for a terminal."""

    WIDTH = 30

    def __init__(self, total: int, label: str = "") -> None:
        self.total = max(total, 0)
        self.label = label
        self._drawn = sys.stderr.isatty()

    def update(self, done: int, label: str | None = None) -> None:
        if not self._drawn:
            return
        if label is not None:
            self.label = label
        filled = self.WIDTH if self.total == 0 else round(self.WIDTH * done / self.total)
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        total = self.total or "?"
        print(f"\r[{bar}] {done}/{total} {self.label}\x1b[K", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._drawn:
            print(file=sys.stderr, flush=True)
