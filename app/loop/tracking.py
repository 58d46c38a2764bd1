"""The swimmer followed from frame to frame: each view searched first near where it was.

Between two frames the swimmer moves a few pixels (6 mm/s is 6 px at 30 fps), so the lab's
pipeline (`app.loop.vision`) runs on a window around the box it was last found in, SEARCH_MARGIN_PX
wider on every side, instead of on the whole region: an eighth of the pixels, the same answer.
The window is the region to the pipeline, so a swimmer reaching the window's edge is cleared
like one at the region's border; then, and whenever the window finds nothing, the whole
region is searched. The margin holds the rows the darkness weight takes its light from and
the edge detector's reach, so a blob found well inside the window is the one the whole region
gives, pixel for pixel.
"""

from __future__ import annotations

import dataclasses

from app.loop.vision import Blob, Estimate, FloatImage, VisionSettings, combine, find_swimmer
from drivers.base import Frame, Region

SEARCH_MARGIN_PX = 24  # > the light's 8 rows + Canny's 3 px + 6 px of motion (6 mm/s at 30 fps)


class Tracker:
    """Both views' last boxes, and `estimate` searching near them first."""

    def __init__(self, settings: VisionSettings) -> None:
        self.settings = settings
        self._boxes: dict[str, tuple[int, int, int, int] | None] = {"xy": None, "xz": None}
        self.whole_region_searches = 0  # how often the window was not enough (tests read it)

    def estimate(
        self, frame: Frame, lights: tuple[FloatImage | None, FloatImage | None] = (None, None)
    ) -> Estimate:
        xy = self._find("xy", self.settings.xy, frame, lights[0])
        xz = self._find("xz", self.settings.xz, frame, lights[1])
        return combine(frame, self.settings, xy, xz)

    def _find(
        self, view: str, region: Region, frame: Frame, light: FloatImage | None
    ) -> Blob | None:
        image = region.crop(frame.image)
        box = self._boxes[view]
        blob = None
        if box is not None:
            window = _around(box, image.shape)
            blob = find_swimmer(
                window.crop(image),
                self.settings.pipeline,
                None if light is None else window.crop(light),
            )
            if blob is not None:
                blob = _moved(blob, window.x, window.y)
        if blob is None:
            self.whole_region_searches += 1
            blob = find_swimmer(image, self.settings.pipeline, light)
        self._boxes[view] = None if blob is None else blob.box
        return blob


def _around(box: tuple[int, int, int, int], shape: tuple[int, ...]) -> Region:
    x, y, w, h = box
    left, top = max(0, x - SEARCH_MARGIN_PX), max(0, y - SEARCH_MARGIN_PX)
    right = min(shape[1], x + w + SEARCH_MARGIN_PX)
    bottom = min(shape[0], y + h + SEARCH_MARGIN_PX)
    return Region(left, top, right - left, bottom - top)


def _moved(blob: Blob, dx: int, dy: int) -> Blob:
    """A blob found in a window, in its region's pixels."""
    x, y, w, h = blob.box
    return dataclasses.replace(
        blob, column_px=blob.column_px + dx, row_px=blob.row_px + dy, box=(x + dx, y + dy, w, h)
    )
