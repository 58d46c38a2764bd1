"""A campaign's spec as the catalog stores it: JSON lines, the campaign without its steps on
the first line, then one step per line.

The rig reads a stored campaign while it runs the loop at up to 143 fps; one call of the JSON
decoder on a whole campaign of long paths (2 MB: 100 ms) would hold the GIL for a dozen frames.
Line by line, no call reads more than one step (a path of 200 waypoints: about 13 KB, under a
millisecond), and a step is read only when it is to run, so a campaign's thousands of
waypoints are never all alive at once for the collector to walk. Specs stored before this form
(one JSON object on one line) are read too.
"""

from __future__ import annotations

import json
from typing import Any


def to_lines(spec: dict[str, Any]) -> str:
    """`spec` (a campaign as JSON data) as stored."""
    head = {k: v for k, v in spec.items() if k != "steps"}
    return "\n".join(json.dumps(part, separators=(",", ":")) for part in [head, *spec["steps"]])


def split(text: str) -> tuple[dict[str, Any], list[str]]:
    """The campaign without its steps, and each step's JSON (decoded when it is to run)."""
    if "\n" not in text:  # the older form: one object (json.dumps writes no raw newline)
        spec = json.loads(text)
        return spec, [json.dumps(step) for step in spec.pop("steps", [])]
    head, _, rest = text.partition("\n")
    return json.loads(head), rest.split("\n")


def from_lines(text: str) -> dict[str, Any]:
    """The stored campaign as JSON data, as it was submitted."""
    head, steps = split(text)
    return {**head, "steps": [json.loads(step) for step in steps]}
