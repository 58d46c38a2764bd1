"""Bounds on a campaign's text, checked before it is parsed: its size, and how deeply it nests.

tomllib's time and memory grow with the square of a dotted key's depth (`a.a.a…a = 1`: 12 KB
took 0.65 s, 28 KB 2.3 s and 750 MB), and both parsers recurse into nested arrays and tables.
A campaign nests four deep (`sweep.values`, `steps[].burst.cycles`), so the bounds leave room.
The scan is linear in the text and errs towards refusing: strings and comments are set aside
first, so what counts is what the parser would read as keys and brackets.
"""

from __future__ import annotations

import re
from typing import Literal

import numpy as np

MAX_TEXT_CHARS = 1_000_000  # a campaign of 10 000 steps written out in full is ≈ 400 KB
MAX_DEPTH = 16  # brackets and braces within each other; parts of a dotted key

# each alternative matches wherever its first character is: one pass, no retries
_TOML_SET_ASIDE = re.compile(
    r'"""[\s\S]*?(?:"""|\Z)|\'\'\'[\s\S]*?(?:\'\'\'|\Z)'  # multi-line strings
    r'|"(?:[^"\\\n]|\\.)*+"?|\'[^\'\n]*+\'?'  # strings on one line
    r"|#[^\n]*+"  # comments
)
_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*+"?')
# possessive, and only from a word's start: no backtracking, so linear on any text
_DOTTED_KEY = re.compile(r"(?<![\w-])[\w-]++(?:[ \t]*+\.[ \t]*+[\w-]++)++")
_NESTING = np.zeros(256, dtype=np.int8)
_NESTING[[ord("["), ord("{")]] = 1
_NESTING[[ord("]"), ord("}")]] = -1


def check_bounds(text: str, kind: Literal["toml", "json"], source: str = "the campaign") -> None:
    """ValueError naming the bound that `text` passes, before any parser sees it."""
    if len(text) > MAX_TEXT_CHARS:
        raise ValueError(f"{source} is {len(text)} characters long; at most {MAX_TEXT_CHARS}")
    bare = _without_strings(text, toml=kind == "toml")
    depth = _bracket_depth(bare)
    if depth > MAX_DEPTH:
        raise ValueError(f"{source} nests {depth} brackets deep; at most {MAX_DEPTH}")
    if kind == "toml":
        parts = max((m.group().count(".") + 1 for m in _DOTTED_KEY.finditer(bare)), default=1)
        if parts > MAX_DEPTH:
            raise ValueError(f"{source} has a dotted key of {parts} parts; at most {MAX_DEPTH}")


def _without_strings(text: str, *, toml: bool) -> str:
    """`text` with each string as `s` and (TOML) each comment gone. An unclosed string runs
    to the end of its line (or of the text, for TOML's multi-line strings)."""
    if not toml:
        return _JSON_STRING.sub("s", text)
    return _TOML_SET_ASIDE.sub(lambda m: "" if m.group()[0] == "#" else "s", text)


def _bracket_depth(text: str) -> int:
    steps = _NESTING[np.frombuffer(text.encode(errors="replace"), dtype=np.uint8)]
    return int(np.cumsum(steps, dtype=np.int64).max(initial=0))
