"""A JSON file that a run's reader trusts: an object, whole, with only the numbers JSON has.

Python's json reads NaN and Infinity, which no reply can then hold (JSON has no spelling for
them: the server answered 500), and a tampered header can be a list or nest too deep. Anything
but a proper object reads as nothing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def load_object(path: Path) -> dict[str, Any] | None:
    try:
        value = json.loads(path.read_text(), parse_constant=_no_constant)
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    return value if isinstance(value, dict) else None


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not a number JSON has")
