"""The report's pictures, PNG through matplotlib's Agg backend (no display needed): positions
against time with the target and the modes shaded, the trajectory's two projections, the axial
velocity with the ACOUSTIC windows, the position error, and the field."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # before pyplot: files only, whatever the machine's display
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from app.report.analysis import segments
from app.report.table import AXES, RunTable
from app.report.velocity import smoothed_velocity

PLOTTED_POINTS = 20_000  # per line: more than a figure's pixels, whatever the run's length
SHADES = {"INITIALIZE": "#dbeafe", "START": "#dcfce7", "ACOUSTIC": "#fed7aa", "FAULT": "#fecaca"}
DPI = 110


def _envelope(time_s: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`values` against `time_s` in at most PLOTTED_POINTS points: each stretch of frames as
    its least and greatest value, so a long run's plot keeps its band (a plain stride would
    alias the helix's wobble into slow waves) in a bounded memory."""
    every = -(-len(values) // (PLOTTED_POINTS // 2))
    if every <= 1:
        return time_s, values
    whole = len(values) // every * every
    stretches = values[:whole].reshape(-1, every)
    lows, highs = np.fmin.reduce(stretches, axis=1), np.fmax.reduce(stretches, axis=1)
    return np.repeat(time_s[:whole:every], 2), np.column_stack([lows, highs]).ravel()


def _line(ax: Axes, time_s: np.ndarray, values: np.ndarray, *style: str, **options: Any) -> None:
    ax.plot(*_envelope(time_s, values), *style, **options)


def _shade_modes(ax: Axes, table: RunTable, only: tuple[str, ...] = tuple(SHADES)) -> None:
    if table.mode is None:
        return
    period_s = table.frame_period_s
    for mode in only:
        for k, (start, stop) in enumerate(segments(table.mode, mode)):
            ax.axvspan(
                table.time_s[start], table.time_s[stop - 1] + period_s, color=SHADES[mode],
                zorder=0, label=mode if k == 0 else None,
            )  # fmt: skip


def positions(table: RunTable) -> Figure:
    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 6.5))
    for k, (ax, name) in enumerate(zip(axes, AXES, strict=True)):
        _shade_modes(ax, table)
        _line(ax, table.time_s, table.position_mm[:, k], lw=1, color="#1f2937", label="estimate")
        if table.target_mm is not None:
            _line(
                ax, table.time_s, table.target_mm[:, k], "--", lw=1, color="#dc2626", label="target"
            )
        ax.set_ylabel(f"{name} (mm)")
    axes[0].legend(loc="upper left", fontsize=7, ncol=6)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle("Position (the silhouette's centroid) and target; modes shaded")
    return figure


def trajectory(table: RunTable) -> Figure:
    figure, axes = plt.subplots(1, 2, sharey=True, figsize=(8, 6))
    every = -(-len(table) // PLOTTED_POINTS)  # a path, not a time series: a stride will do
    path = table.position_mm[::every]
    for ax, k, name in ((axes[0], 1, "y"), (axes[1], 2, "z")):
        ax.plot(path[:, k], path[:, 0], lw=0.8, color="#1f2937")
        ax.set_xlabel(f"{name} (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"x–{name}")
    axes[0].set_ylabel("x, up the channel (mm)")
    figure.suptitle("The trajectory's projections")
    return figure


def velocity(table: RunTable, report: dict[str, Any]) -> Figure:
    figure, ax = plt.subplots(figsize=(9, 4))
    _shade_modes(ax, table, ("ACOUSTIC",))
    rotation = (
        0.0 if table.frequency_hz is None else float(np.nanmedian(np.abs(table.frequency_hz)))
    )
    trace = smoothed_velocity(table.time_s, table.position_mm[:, 0], rotation)
    _line(ax, table.time_s, trace * 1e3, lw=1, color="#1f2937", label="smoothed")
    for window in report.get("acoustic_windows", []):
        for phase, colour in (("before", "#2563eb"), ("during", "#ea580c"), ("after", "#2563eb")):
            fit = window[phase]
            if fit is not None:
                ax.hlines(fit["mean_mm_s"] * 1e3, fit["from_s"], fit["to_s"], colors=colour, lw=2)
    window_s = report["velocity_smoothing"]["window_s"]
    ax.set_title(f"Axial velocity, smoothed over {window_s:.2f} s (whole turns); bars: the "
                 "windows' means")  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel("dx/dt (µm/s)")
    ax.legend(loc="upper left", fontsize=7)
    return figure


def error(table: RunTable) -> Figure:
    figure, ax = plt.subplots(figsize=(9, 4))
    _shade_modes(ax, table)
    assert table.error_mm is not None
    for k, name in enumerate(AXES):
        _line(ax, table.time_s, table.error_mm[:, k], lw=1, label=f"e_{name}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position − target (mm)")
    ax.set_title("Position error")
    ax.legend(loc="upper right", fontsize=7, ncol=4)
    return figure


def field(table: RunTable) -> Figure:
    figure, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 4.5))
    assert table.frequency_hz is not None
    assert table.field_mt is not None
    for ax, values, label in (
        (axes[0], table.frequency_hz, "rotation rate, signed (Hz)"),
        (axes[1], table.field_mt, "B0 (mT)"),
    ):
        _shade_modes(ax, table)
        _line(ax, table.time_s, values, lw=1, color="#1f2937")
        ax.set_ylabel(label)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle("The drive field")
    return figure


def figures(table: RunTable, report: dict[str, Any]) -> dict[str, Callable[[], Figure]]:
    """The pictures this table can give, by file name, each made when called."""
    made: dict[str, Callable[[], Figure]] = {
        "positions.png": lambda: positions(table),
        "trajectory.png": lambda: trajectory(table),
        "velocity.png": lambda: velocity(table, report),
    }
    if table.error_mm is not None:
        made["error.png"] = lambda: error(table)
    if table.frequency_hz is not None and table.field_mt is not None:
        made["field.png"] = lambda: field(table)
    return made


def save(figure: Figure, path: Path) -> None:
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
