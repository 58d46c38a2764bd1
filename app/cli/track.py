"""`helixlab track VIDEO --out CSV`: the swimmer's position in every frame of a recorded video.

Columns: frame, time_s, x_mm, y_mm, z_mm, found (x, y, z empty where it was not found), and
x_disagreement_mm (x seen directly minus x in the mirror: `helixlab calibrate mirror`). The
regions, scale, conventions (x origin, the signs of y and z) and pipeline come from --config
(its camera and vision sections), else from the simulated rig's defaults; the flags override
either. The CSV's first line, a `#` comment, and the JSON summary state the conventions used.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.cli.output import print_json
from app.cli.ranges import quantity, writable_file
from app.cli.video import GreyVideo, check_fits, sampled_frames
from app.config import VisionConfig, load_config
from app.loop.background import median_light
from app.loop.vision import FloatImage, VisionSettings, conventions, estimate
from app.rig import vision_settings
from drivers.base import Frame, Region

SAMPLED_FRAMES = 31  # learning the light: enough that a moving swimmer leaves no trace
Lights = tuple[FloatImage | None, FloatImage | None]


def _numbers(text: str, count: int, kind: type) -> tuple[Any, ...]:
    parts = text.split(",")
    if len(parts) != count:
        raise argparse.ArgumentTypeError(f"expected {count} comma-separated numbers, got {text!r}")
    try:
        return tuple(kind(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {kind.__name__}s: {text!r}") from None


def region(text: str) -> Region:
    x, y, w, h = _numbers(text, 4, int)
    return Region(x, y, w, h)


def pair(text: str) -> tuple[float, float]:
    low, high = _numbers(text, 2, float)
    return (low, high)


def _light_model(
    kind: str, video: Path, settings: VisionSettings
) -> Callable[[NDArray[np.uint8]], Lights]:
    """What each frame's darkness weight is taken against (--background)."""
    if kind == "median":
        sampled = sampled_frames(video, SAMPLED_FRAMES)
        check_fits(sampled[0].shape, settings.xy, settings.xz)
        learned = median_light(sampled, settings)
        return lambda _: learned
    if kind == "none":
        return lambda grey: (_grey(grey, settings.xy), _grey(grey, settings.xz))
    return lambda _: (None, None)


def _grey(image: NDArray[np.uint8], region: Region) -> FloatImage:
    """One grey for the whole region, its median: the lab's background."""
    crop = region.crop(image)
    return np.full(crop.shape, np.median(crop), np.float32)


def _mm(value: float | None) -> str:
    return "" if value is None else f"{value:.5f}"


def register(commands: Any) -> None:
    p = commands.add_parser(
        "track",
        help="estimate the swimmer's position in every frame of a video",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("video", type=Path, help="a video file OpenCV can read")
    p.add_argument("--out", type=writable_file, required=True, help="the CSV to write")
    p.add_argument("--config", type=Path, help="the rig's TOML file (camera and vision)")
    p.add_argument("--roi-xy", type=region, metavar="X,Y,W,H", help="the direct view (0-based)")
    p.add_argument("--roi-xz", type=region, metavar="X,Y,W,H", help="the mirrored view")
    p.add_argument("--mm-per-px", type=quantity(0, 100, above=True), help="scale of both views")
    p.add_argument(
        "--x-origin-mm",
        type=quantity(-1e4, 1e4),
        help="x at each region's column 0 (the simulated rig: -0.5)",
    )
    p.add_argument("--y-sign", type=int, choices=(1, -1), help="+1: y grows with the row")
    p.add_argument(
        "--z-sign", type=int, choices=(1, -1), help="+1: z grows with the row (the mirror: -1)"
    )
    p.add_argument(
        "--background",
        choices=("median", "local", "none"),
        default="median",
        help="the light the darkness weight is taken against: median (default), the per-pixel "
        f"median of {SAMPLED_FRAMES} frames spread over the video with the swimmer masked out "
        "(where it never moved, as local); local, the light beside the swimmer in each frame "
        "(as the live engine); none, the region's median grey (the lab's pipeline)",
    )
    p.add_argument("--minor-axis-px", type=pair, metavar="A,B", help="accepted minor axis range")
    p.add_argument("--major-axis-px", type=pair, metavar="A,B", help="accepted major axis range")
    p.add_argument(
        "--ref-area-px",
        type=quantity(0, 1e8, above=True),
        help="the swimmer's area, to choose among blobs",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    settings = vision_settings(config)
    pipeline = {
        name: value
        for name in ("minor_axis_px", "major_axis_px", "ref_area_px")
        if (value := getattr(args, name)) is not None
    }
    settings = dataclasses.replace(
        settings,
        xy=args.roi_xy or settings.xy,
        xz=args.roi_xz or settings.xz,
        mm_per_px=args.mm_per_px or settings.mm_per_px,
        x_origin_mm=settings.x_origin_mm if args.x_origin_mm is None else args.x_origin_mm,
        y_sign=float(args.y_sign or settings.y_sign),
        z_sign=float(args.z_sign or settings.z_sign),
        pipeline=VisionConfig.model_validate(settings.pipeline.model_dump() | pipeline),
    )
    used = conventions(settings)
    video = GreyVideo(args.video)  # a video OpenCV cannot read: said before the CSV is made
    lights = _light_model(args.background, args.video, settings)
    found = frames = 0
    with args.out.open("w", newline="") as out:
        out.write(f"# conventions: {json.dumps(used)}\n")
        writer = csv.writer(out)
        writer.writerow(["frame", "time_s", "x_mm", "y_mm", "z_mm", "found", "x_disagreement_mm"])
        for number, time_s, grey in video:
            check_fits(grey.shape, settings.xy, settings.xz)
            seen = estimate(Frame(number, time_s, grey), settings, lights(grey))
            position = seen.position_mm or (None,) * 3
            x, y, z, disagreement = (_mm(v) for v in (*position, seen.x_disagreement_mm))
            writer.writerow([number, f"{time_s:.6f}", x, y, z, int(seen.found), disagreement])
            found += seen.found
            frames += 1
    print_json(
        {
            "video": str(args.video),
            "out": str(args.out),
            "frames": frames,
            "found": found,
            "found_fraction": found / frames if frames else None,
            "background": args.background,
            "conventions": used,
        }
    )
    return 0
