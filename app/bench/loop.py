"""Benchmarks of the closed loop: vision per frame, loop latency, frames per second.

- vision: both regions of the simulated camera's frame (575 × 284 and 575 × 264 px), OpenCV on
  one thread, against the same pipeline written with scikit-image (a bench-only dependency),
  which must find the same centroid.
- vision on the family of swimmers (`simulators.twin.family`), the thinnest and the largest,
  sinking through a 5 mm channel at 143 fps under a microscope's uneven light, the filters
  learned from their first frames: per frame as the loop runs it (`Tracker`: each view
  searched near where it was), and a whole-region search (at acquisition, or once lost).
- loop latency: frame in hand → coil command written, the simulated rig paced by the wall
  clock at 30 fps, hovering (START).
- loop rate: the same loop in virtual time, as fast as one core allows (the median of 3 runs).
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from app.config import RigConfig, VisionConfig
from app.loop.clock import WallClock
from app.loop.commands import Start
from app.loop.engine import Engine
from app.loop.vision import BACKGROUND_COLUMNS, BACKGROUND_ROWS, find_swimmer
from app.rig import assemble, vision_settings
from drivers.base import Frame


def _skimage_find(region: NDArray[np.uint8], settings: VisionConfig) -> tuple[float, float] | None:
    """The vision pipeline of `app.loop.vision` step by step in scikit-image, for comparison."""
    from scipy import ndimage
    from skimage import feature, measure, morphology, segmentation

    edges = feature.canny(
        region.astype(float),
        sigma=settings.smoothing_px,
        low_threshold=settings.canny_low,
        high_threshold=settings.canny_high,
    )
    edges = morphology.dilation(edges, np.ones((3, 1), bool))
    edges = morphology.dilation(edges, np.ones((1, 3), bool))
    filled = segmentation.clear_border(ndimage.binary_fill_holes(edges))
    best = None
    for blob in measure.regionprops(measure.label(filled)):
        minor, major = blob.axis_minor_length, blob.axis_major_length
        if not settings.minor_axis_px[0] <= minor <= settings.minor_axis_px[1]:
            continue
        if not settings.major_axis_px[0] <= major <= settings.major_axis_px[1]:
            continue
        if best is None or abs(blob.area - settings.ref_area_px) < abs(
            best.area - settings.ref_area_px
        ):
            best = blob
    if best is None:
        return None
    rows, cols = best.coords.T
    top_row, left, bottom_row, right = best.bbox  # the light beside it, column by column
    beside = [
        ndimage.uniform_filter1d(np.median(band, axis=0), BACKGROUND_COLUMNS, mode="nearest")
        for band in (region[max(0, top_row - BACKGROUND_ROWS) : top_row, left:right],
                     region[bottom_row : bottom_row + BACKGROUND_ROWS, left:right])
    ]  # fmt: skip
    across = (rows - top_row + 0.5) / (bottom_row - top_row)
    light = beside[0][cols - left] * (1 - across) + beside[1][cols - left] * across
    darkness = np.clip(1.0 - region[rows, cols] / light, 0.0, None)
    return float(cols @ darkness / darkness.sum()), float(rows @ darkness / darkness.sum())


def _median_s(repeats: int, call: Any) -> float:
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        samples.append(time.perf_counter() - started)
    return statistics.median(samples)


def vision_speed(repeats: int) -> dict[str, float]:
    config = RigConfig()
    with assemble(config) as rig:
        image = rig.camera.grab().image
    settings = vision_settings(config)
    regions = [settings.xy.crop(image), settings.xz.crop(image)]
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # one core
    try:
        ours_s = _median_s(repeats, lambda: [find_swimmer(r, config.vision) for r in regions])
        # `helixlab track`'s learned light (here a flat one: the same work per frame)
        lights = [np.full(r.shape, float(np.median(r)), np.float32) for r in regions]
        learned_s = _median_s(
            repeats,
            lambda: [
                find_swimmer(r, config.vision, g) for r, g in zip(regions, lights, strict=True)
            ],
        )
    finally:
        cv2.setNumThreads(threads)
    theirs_s = _median_s(
        max(3, repeats // 10), lambda: [_skimage_find(r, config.vision) for r in regions]
    )
    disagreement_px = 0.0
    for region in regions:
        ours, theirs = find_swimmer(region, config.vision), _skimage_find(region, config.vision)
        if ours is None or theirs is None:
            raise AssertionError("the two pipelines disagree on whether the swimmer is there")
        gap = float(np.hypot(ours.column_px - theirs[0], ours.row_px - theirs[1]))
        disagreement_px = max(disagreement_px, gap)
    return {
        "vision_ms_per_frame": ours_s * 1e3,  # the light beside the swimmer, as the engine
        "vision_learned_light_ms_per_frame": learned_s * 1e3,
        "vision_skimage_ms_per_frame": theirs_s * 1e3,
        "vision_speedup_vs_skimage": theirs_s / ours_s,
        "vision_centroid_gap_vs_skimage_px": disagreement_px,
    }


def vision_family_speed(frames: int) -> dict[str, float]:
    from app.calibration.swimmer import learn
    from app.loop.tracking import Tracker
    from app.loop.vision import estimate
    from simulators.camera import SimulatedCamera
    from simulators.renderer import RenderStyle
    from simulators.twin.channel import Channel
    from simulators.twin.family import LARGEST, THINNEST
    from simulators.twin.materials import fluid
    from simulators.twin.twin import Twin, TwinConfig

    light = RenderStyle(noise_sigma=5.0, blur_sigma_px=1.0, vignetting=0.18, gradient=0.10)
    settings = vision_settings(RigConfig())
    results = {}
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # one core
    try:
        for name, member in (("thinnest", THINNEST), ("largest", LARGEST)):
            config = TwinConfig(member.swimmer, fluid("glycerol"), channel=Channel(2.5e-3))
            twin = Twin(config, position_m=np.array([12e-3, 0.0, 0.0]))
            camera = SimulatedCamera(twin, style=light, fps=143.0, exposure_us=100.0)
            camera.open()
            images = [camera.grab().image for _ in range(frames)]
            learned = dataclasses.replace(settings, pipeline=learn(images[:5], settings).vision)
            tracker = Tracker(learned)
            tracked_s, searched_s = [], []
            for k, image in enumerate(images):
                started = time.perf_counter()
                tracker.estimate(Frame(k, 0.0, image))
                tracked_s.append(time.perf_counter() - started)
                started = time.perf_counter()
                estimate(Frame(k, 0.0, image), learned)
                searched_s.append(time.perf_counter() - started)
            results[f"vision_tracked_ms_per_frame_{name}_swimmer"] = (
                statistics.median(tracked_s[2:]) * 1e3
            )
            results[f"vision_search_ms_per_frame_{name}_swimmer"] = (
                statistics.median(searched_s) * 1e3
            )
    finally:
        cv2.setNumThreads(threads)
    return results


def loop_latency(
    seconds: float, config: RigConfig | None = None, suffix: str = ""
) -> dict[str, float]:
    """p50/p99 of frame in hand → coils written, at the camera's 30 fps on the wall clock (the
    default rig, or `config`, its keys ending in `suffix`)."""
    with assemble(config or RigConfig(), pace=WallClock()) as rig:
        engine = Engine(rig)
        engine.submit(Start())
        started = time.perf_counter()
        snapshots = [engine.step() for _ in range(round(seconds * rig.config.camera.fps))]
        wall_s = time.perf_counter() - started
    latencies_ms = np.array([s.loop_latency_s for s in snapshots[1:]]) * 1e3
    return {
        f"loop_latency_p50_ms{suffix}": float(np.percentile(latencies_ms, 50)),
        f"loop_latency_p99_ms{suffix}": float(np.percentile(latencies_ms, 99)),
        f"loop_wall_clock_fps{suffix}": len(snapshots) / wall_s,
    }


def loop_rate(seconds: float, repeats: int = 3) -> dict[str, float]:
    """Frames per second of the whole loop in virtual time (render, vision, control, twin):
    the median of `repeats` runs of `seconds` of simulated time, each on a fresh rig (this
    machine's speed wanders by ±10 % from one run to the next), and the slowest run's. On one
    core: OpenCV on one thread (on two, its small images gain nothing and use 1.45 cores)."""
    factors = []
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for _ in range(repeats):
            with assemble(RigConfig()) as rig:
                engine = Engine(rig)
                engine.submit(Start())
                engine.step()
                frames = round(seconds * rig.config.camera.fps)
                started = time.perf_counter()
                for _ in range(frames):
                    engine.step()
                factors.append(seconds / (time.perf_counter() - started))
    finally:
        cv2.setNumThreads(threads)
    fps = RigConfig().camera.fps
    return {
        "loop_virtual_time_fps": statistics.median(factors) * fps,
        "loop_virtual_time_factor": statistics.median(factors),
        "loop_virtual_time_factor_slowest": min(factors),
    }
