"""A JSON file that a run's reader trusts: an object, whole, with only the numbers JSON has.

Python's json reads NaN and Infinity (and 1e400 as infinity), which no reply can then hold
(JSON has no spelling for them: the server answered 500), and a tampered header can be a list
or nest too deep. Anything but a proper object reads as nothing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


def load_object(path: Path) -> dict[str, Any] | None:
    try:
        value = json.loads(path.read_text(), parse_constant=_no_constant, parse_float=_finite)
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    return value if isinstance(value, dict) else None


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not a number JSON has")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text[:20]} is beyond a float's range")
    return value
