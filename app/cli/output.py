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
