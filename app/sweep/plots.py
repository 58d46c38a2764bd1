"""A sweep's plots (the file's `plots`): a table column against a parameter over one campaign
step's rows, every seed's value and their mean, PNG through matplotlib's Agg backend."""

from __future__ import annotations

import math
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, whatever the machine's display
import matplotlib.pyplot as plt

from app.sweep.design import PlotSpec

DPI = 110


def plot(spec: PlotSpec, rows: list[dict[str, Any]], directory: Path) -> Path:
    """The plot's PNG in `directory`; a ValueError naming what the table lacks."""
    chosen = [r for r in rows if r.get("step") == spec.step and r.get("error") is None]
    for name in (spec.x, spec.y):
        if chosen and name not in chosen[0]:
            raise ValueError(f"plot: the table has no column {name!r}")
    by_x: dict[float, list[float]] = defaultdict(list)
    for row in chosen:
        x, y = row.get(spec.x), row.get(spec.y)
        if isinstance(x, int | float) and isinstance(y, int | float) and math.isfinite(y):
            by_x[float(x)].append(float(y))
    figure, ax = plt.subplots(figsize=(6.5, 4.2))
    for x, ys in sorted(by_x.items()):
        ax.scatter([x] * len(ys), ys, color="#93c5fd", s=18, zorder=2)
    xs = sorted(by_x)
    ax.plot(
        xs,
        [sum(by_x[x]) / len(by_x[x]) for x in xs],
        "o-",
        color="#1d4ed8",
        label="mean over seeds",
        zorder=3,
    )
    ax.set_xlabel(spec.x)
    ax.set_ylabel(spec.y)
    action = chosen[0]["action"] if chosen else "?"
    ax.set_title(
        spec.title or f"{spec.y} against {spec.x} (step {spec.step}: {action})",
        fontsize=10,
        wrap=True,
    )
    ax.grid(alpha=0.3)
    ax.legend()
    figure.tight_layout()
    path = directory / f"{_slug(spec.y)}-vs-{_slug(spec.x)}.png"
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return path


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", name).strip("-")
