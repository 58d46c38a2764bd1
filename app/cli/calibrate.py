"""`helixlab calibrate scale IMAGE_OR_VIDEO --out FRAGMENT.toml`: the camera's mm per pixel and
its two regions, measured from the channel's walls (the channel's inner diameter is known:
[channel] diameter_mm, or --diameter-mm).

`helixlab calibrate swimmer IMAGE_OR_VIDEO [--out FRAGMENT.toml] [--at COLUMN,ROW]`: the
vision's filters (axis lengths, area) learned from the swimmer in both views, over up to 15
frames spread over a video; `--at` picks the swimmer at a pixel of the first frame where
something else is darker. The `[vision]` fragment (printed, or written to --out) says what
was measured in its comments.

A video is reduced to the per-pixel median of up to 31 frames spread over it (a moving
swimmer leaves it; the walls stay). The regions keep their configured size and are centred
on their walls. The fragment is a `[camera]` section to paste into the rig's TOML, with the
measurement in its comments; the summary (JSON) gives each view's walls, scale, uncertainty
and tilt.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from app.calibration import swimmer as learn_module
from app.calibration.mirror import MirrorCheck
from app.calibration.scale import ViewScale, measure
from app.cli.output import print_json
from app.cli.ranges import quantity, writable_file
from app.cli.video import check_fits, sampled_frames
from app.config import load_config
from app.rig import vision_settings
from drivers.base import Region

SAMPLED_FRAMES = 31
SWIMMER_FRAMES = 15  # frames of a video the swimmer is learned from


def register(commands: Any) -> None:
    p = commands.add_parser(
        "calibrate",
        help="measure the rig's constants from the rig (scale: the walls; mirror: a run)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    what = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    scale = what.add_parser(
        "scale",
        help="mm per pixel and both regions, from the walls",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    scale.add_argument("source", type=Path, help="an image or a video OpenCV can read")
    scale.add_argument("--out", type=writable_file, required=True, help="the TOML fragment")
    scale.add_argument("--config", type=Path, help="the rig's TOML (regions, channel)")
    scale.add_argument(
        "--diameter-mm",
        type=quantity(0, 1000, above=True),
        help="the channel's inner diameter (default: [channel] diameter_mm)",
    )
    scale.set_defaults(handler=run_scale)
    mirror = what.add_parser(
        "mirror",
        help="the mirror's alignment over a run: the views' x disagreement, mean and spread",
        description=MirrorCheck.__doc__,
    )
    mirror.add_argument(
        "table",
        type=Path,
        help="a run's directory, its telemetry.csv, or a CSV from `helixlab track`",
    )
    mirror.set_defaults(handler=run_mirror)
    swimmer = what.add_parser(
        "swimmer",
        help="the vision's filters (axes, area), learned from the swimmer in both views",
        description=learn_module.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    swimmer.add_argument("source", type=Path, help="an image or a video OpenCV can read")
    swimmer.add_argument("--config", type=Path, help="the rig's TOML (regions, scale, vision)")
    swimmer.add_argument("--out", type=writable_file, help="the TOML fragment (default: print)")
    swimmer.add_argument(
        "--at", type=pixel, metavar="COLUMN,ROW", help="the swimmer is at this pixel (frame 1)"
    )
    swimmer.set_defaults(handler=run_swimmer)


def run_scale(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    diameter_mm = args.diameter_mm or config.channel.diameter_mm
    image = read_still(args.source)
    xy_region, xz_region = Region(*config.camera.roi_xy), Region(*config.camera.roi_xz)
    check_fits(image.shape, xy_region, xz_region)
    xy, xz = measure(image, diameter_mm, xy_region, xz_region)
    weights = [1.0 / max(v.error_mm_per_px, 1e-12) ** 2 for v in (xy, xz)]
    mm_per_px = (weights[0] * xy.mm_per_px + weights[1] * xz.mm_per_px) / sum(weights)
    error = max(1.0 / math.sqrt(sum(weights)), abs(xy.mm_per_px - xz.mm_per_px) / 2)
    args.out.write_text(_fragment(args.source, diameter_mm, mm_per_px, error, xy, xz))
    print_json(
        {
            "source": str(args.source),
            "out": str(args.out),
            "diameter_mm": diameter_mm,
            "mm_per_px": mm_per_px,
            "mm_per_px_error": error,  # the larger of the fit's and half the views' difference
            "views": {"xy": _summary(xy), "xz": _summary(xz)},
        }
    )
    return 0


def run_mirror(args: argparse.Namespace) -> int:
    path = args.table / "telemetry.csv" if args.table.is_dir() else args.table
    try:
        with path.open(newline="") as table:
            rows = csv.DictReader(line for line in table if not line.startswith("#"))
            if "x_disagreement_mm" not in (rows.fieldnames or []):
                raise ValueError(
                    f"{path} has no x_disagreement_mm column (recorded before helixlab kept it)"
                )
            check = MirrorCheck()
            for row in rows:
                cell = row["x_disagreement_mm"]
                check.add(float(cell) if cell else None)
    except OSError as error:
        raise ValueError(f"cannot read {path}: {error.strerror}") from None
    report = check.report()
    print_json({"table": str(path), **report})
    if report["warning"]:
        print(f"warning: {report['warning']}", file=sys.stderr)
    return 0


def run_swimmer(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    settings = vision_settings(config)
    if not args.source.is_file():
        raise ValueError(f"cannot read {args.source}: no such file")
    image = cv2.imread(str(args.source), cv2.IMREAD_GRAYSCALE)
    frames: list[NDArray[np.uint8]] = (
        [np.asarray(image, np.uint8)]
        if image is not None
        else sampled_frames(args.source, SWIMMER_FRAMES)
    )
    check_fits(frames[0].shape, settings.xy, settings.xz)
    learned = learn_module.learn(frames, settings, args.at)
    fragment = learned.fragment(args.source.name)
    if args.out is None:
        sys.stdout.write(fragment)
        return 0
    args.out.write_text(fragment)
    v = learned.vision
    print_json(
        {
            "source": str(args.source),
            "out": str(args.out),
            "frames_used": len(learned.frames),
            "frames_read": len(frames),
            "minor_axis_px": list(v.minor_axis_px),
            "major_axis_px": list(v.major_axis_px),
            "ref_area_px": v.ref_area_px,
            "seen": [dataclasses.asdict(s) for s in learned.seen],
        }
    )
    return 0


def pixel(text: str) -> tuple[float, float]:
    """ "COLUMN,ROW": a pixel of the whole image."""
    try:
        column, row = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not COLUMN,ROW (two numbers)") from None
    if not (math.isfinite(column) and math.isfinite(row) and column >= 0 and row >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: a pixel has finite, non-negative indices")
    return column, row


def read_still(source: Path) -> NDArray[np.float64]:
    """An image, or the per-pixel median of frames spread over a video; grey, as floats."""
    image = cv2.imread(str(source), cv2.IMREAD_GRAYSCALE) if source.is_file() else None
    if image is not None:
        return image.astype(np.float64)
    if not source.is_file():
        raise ValueError(f"cannot read {source}: no such file")
    return np.median(np.stack(sampled_frames(source, SAMPLED_FRAMES)), axis=0)


def _summary(view: ViewScale) -> dict[str, Any]:
    return {
        "walls_row_px": [w.row_px for w in view.walls],
        "walls_error_px": [w.error_px for w in view.walls],
        "mm_per_px": view.mm_per_px,
        "mm_per_px_error": view.error_mm_per_px,
        "tilt_deg": view.tilt_deg,
        "region": list(dataclasses.astuple(view.region)),
    }


def _fragment(
    source: Path, diameter_mm: float, mm_per_px: float, error: float, xy: ViewScale, xz: ViewScale
) -> str:
    def walls(view: ViewScale) -> str:
        top, bottom = view.walls
        return (
            f"walls at rows {top.row_px:.2f} and {bottom.row_px:.2f} px, "
            f"{view.mm_per_px:.6f} ± {view.error_mm_per_px:.6f} mm/px, "
            f"tilt {view.tilt_deg:.3f}°"
        )

    when = datetime.now(UTC).isoformat(timespec="seconds")
    return (
        f"# helixlab calibrate scale {source.name} ({when}), a {diameter_mm:g} mm channel\n"
        f"# x–y view: {walls(xy)}\n"
        f"# x–z view: {walls(xz)}\n"
        "[camera]\n"
        f"mm_per_px = {mm_per_px:.6g}  # ± {error:.2g}\n"
        f"roi_xy = {list(dataclasses.astuple(xy.region))}\n"
        f"roi_xz = {list(dataclasses.astuple(xz.region))}\n"
    )
