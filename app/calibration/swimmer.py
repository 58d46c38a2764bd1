"""The vision's filters learned from the swimmer itself, in place of numbers guessed for it.

The thesis' pipeline keeps the component whose ellipse axes lie in configured ranges and whose
area is nearest a reference, and says of those numbers that they "are determined manually for
each swimmer". Here, in each view, the pipeline's candidates are looked at through filters open
to anything a lab prints (`OPEN`), and the swimmer is the one that takes the most light (its
darkness summed over its pixels: dust and a bubble's rim take little), or the one under the
point the operator clicked. Its axes and area are measured in both views, in every frame given
(frames spread over a video: the swimmer rolls and moves); the filters are the measured ranges
widened by margins (a helix's projected width changes with its roll and tilt, the area with
the lighting), and the reference area is the median.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from app.config import VisionConfig
from app.loop.vision import (
    Component,
    VisionSettings,
    components,
    darkness_centroid,
    fits,
)
from drivers.base import Region

OPEN = VisionConfig(minor_axis_px=(3.0, 1000.0), major_axis_px=(8.0, 4000.0), ref_area_px=1.0)
MINOR_MARGIN = (0.6, 1.5)  # the measured range of the minor axis, widened by these factors
MAJOR_MARGIN = (0.75, 1.3)  # … of the major axis
MIN_DARKNESS_PX = 20.0  # a swimmer takes at least this much light (a dark pixel counts 1)
OUTLINE_PIECES, OUTLINE_POINTS = 8, 400  # an outline's pieces and each one's points, at most


class NoSwimmerError(ValueError):
    """No frame shows a swimmer in both views."""


@dataclass(frozen=True)
class SwimmerSeen:
    """The swimmer in one view of one frame, as the pipeline measures it."""

    view: str  # "xy" or "xz"
    frame: int
    area_px: float
    major_axis_px: float
    minor_axis_px: float
    box: tuple[int, int, int, int]  # in the view's region
    column_px: float  # its darkness-weighted centroid in the region
    row_px: float
    outline_px: tuple[tuple[tuple[int, int], ...], ...] = ()  # its pieces' contours, region px


@dataclass(frozen=True)
class LearnedSwimmer:
    seen: tuple[SwimmerSeen, ...]
    vision: VisionConfig  # the filters: the configured pipeline with learned ranges and area

    def fragment(self, source: str) -> str:
        """A `[vision]` section to paste into the rig's TOML, what was measured in comments."""
        v = self.vision
        lines = [f"# helixlab calibrate swimmer {source}: {len(self.frames)} frame(s)"]
        for view in ("xy", "xz"):
            mine = [s for s in self.seen if s.view == view]
            lines.append(
                f"# {view}: area {_span([s.area_px for s in mine], '.0f')} px, major axis "
                f"{_span([s.major_axis_px for s in mine], '.1f')} px, minor axis "
                f"{_span([s.minor_axis_px for s in mine], '.1f')} px"
            )
        lines += [
            "[vision]",
            f"minor_axis_px = [{v.minor_axis_px[0]:.1f}, {v.minor_axis_px[1]:.1f}]",
            f"major_axis_px = [{v.major_axis_px[0]:.1f}, {v.major_axis_px[1]:.1f}]",
            f"ref_area_px = {v.ref_area_px:.0f}",
        ]
        return "\n".join(lines) + "\n"

    @property
    def frames(self) -> list[int]:
        return sorted({s.frame for s in self.seen})


def _span(values: Sequence[float], form: str) -> str:
    low, high = min(values), max(values)
    return f"{low:{form}}" if low == high else f"{low:{form}}–{high:{form}}"


def seen_in(
    image: NDArray[np.uint8],
    settings: VisionSettings,
    frame: int = 0,
    at_px: tuple[float, float] | None = None,
) -> tuple[SwimmerSeen, SwimmerSeen] | None:
    """The swimmer in both views of one image, or None if a view shows none. `at_px`: a point
    the operator clicked (column, row in the whole image), in either view: there, the
    component under it (or nearest it); in the other view, the one at the same x."""
    pipeline = OPEN.model_copy(
        update={
            "smoothing_px": settings.pipeline.smoothing_px,
            "canny_low": settings.pipeline.canny_low,
            "canny_high": settings.pipeline.canny_high,
            "merge_gap_px": settings.pipeline.merge_gap_px,
        }
    )
    regions = {"xy": settings.xy, "xz": settings.xz}
    found = {view: _measured(image, region, pipeline) for view, region in regions.items()}
    chosen: dict[str, tuple[Component, tuple[float, float]]] = {}
    if at_px is None:
        for view, measured in found.items():
            if measured:
                chosen[view] = max(measured, key=lambda m: m[2])[:2]
    else:
        clicked = next((v for v, r in regions.items() if r.y <= at_px[1] < r.y + r.height), "xy")
        region = regions[clicked]
        point = (at_px[0] - region.x, at_px[1] - region.y)
        if found[clicked]:
            chosen[clicked] = min(found[clicked], key=lambda m: _distance(m[0], point))[:2]
        other = "xz" if clicked == "xy" else "xy"
        if clicked in chosen and found[other]:
            column = chosen[clicked][1][0]
            chosen[other] = min(found[other], key=lambda m: abs(m[1][0] - column))[:2]
    if len(chosen) < 2:
        return None
    xy, xz = (_seen(view, frame, *chosen[view]) for view in ("xy", "xz"))
    return xy, xz


def _measured(
    image: NDArray[np.uint8], region: Region, pipeline: VisionConfig
) -> list[tuple[Component, tuple[float, float], float]]:
    """Each candidate that fits the open filters and takes light: (component, centroid, the
    light it takes)."""
    crop = region.crop(image)
    found = []
    for component in components(crop, pipeline):
        if not fits(component, pipeline):
            continue
        blob = darkness_centroid(crop, component)
        if blob is not None and blob.darkness_px >= MIN_DARKNESS_PX:
            found.append((component, (blob.column_px, blob.row_px), blob.darkness_px))
    return found


def _distance(component: Component, point: tuple[float, float]) -> float:
    x, y, w, h = component.candidate.box
    dx = max(x - point[0], 0.0, point[0] - (x + w))
    dy = max(y - point[1], 0.0, point[1] - (y + h))
    return float(np.hypot(dx, dy))


def _seen(
    view: str, frame: int, component: Component, centroid: tuple[float, float]
) -> SwimmerSeen:
    return SwimmerSeen(
        view, frame, component.area_px, component.major_axis_px, component.minor_axis_px,
        component.candidate.box, centroid[0], centroid[1], _outline(component),
    )  # fmt: skip


def _outline(component: Component) -> tuple[tuple[tuple[int, int], ...], ...]:
    """The contour of each piece of the component, within a pixel, in the region's pixels (for
    the panel to draw over the video before the filters are applied)."""
    x, y, _, _ = component.candidate.box
    contours, _ = cv2.findContours(
        component.candidate.mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    pieces = []
    for contour in contours[:OUTLINE_PIECES]:
        points = cv2.approxPolyDP(contour, 1.0, True)[:, 0, :]
        pieces.append(tuple((int(c) + x, int(r) + y) for c, r in points[:OUTLINE_POINTS]))
    return tuple(pieces)


def learn(
    images: Sequence[NDArray[np.uint8]],
    settings: VisionSettings,
    at_px: tuple[float, float] | None = None,
) -> LearnedSwimmer:
    """The filters from every image that shows the swimmer in both views (`at_px`: where the
    operator clicked, in the first image); NoSwimmerError if none does."""
    seen: list[SwimmerSeen] = []
    for number, image in enumerate(images):
        pair = seen_in(image, settings, number, at_px if number == 0 else None)
        if pair is not None:
            seen.extend(pair)
    if not seen:
        raise NoSwimmerError(
            "no swimmer found in both views: check the regions ([camera] roi_xy, roi_xz) and "
            "that the swimmer is in the channel, whole, in both"
        )
    minor = [s.minor_axis_px for s in seen]
    major = [s.major_axis_px for s in seen]
    vision = settings.pipeline.model_copy(
        update={
            "minor_axis_px": (MINOR_MARGIN[0] * min(minor), MINOR_MARGIN[1] * max(minor)),
            "major_axis_px": (MAJOR_MARGIN[0] * min(major), MAJOR_MARGIN[1] * max(major)),
            "ref_area_px": statistics.median(s.area_px for s in seen),
        }
    )
    return LearnedSwimmer(tuple(seen), VisionConfig.model_validate(vision.model_dump()))
