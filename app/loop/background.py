"""Each view's light without the swimmer, learned from a video: the per-pixel median of frames
spread over it, each with the swimmer's box masked out (found with the frame-only light), so
that a moving swimmer leaves no trace in it. Where the swimmer never left (one hovering in place
covers the same pixels in every frame) the light is not known (NaN), and `find_swimmer` takes
the light beside the swimmer there, as it does without this model.

Measured on the renderer's uneven light (18 % vignetting, a 10 % gradient, a 10 % shadow band,
noise σ 5, blur, MJPG), 40 poses across the view: x, y, z RMS 3.3, 1.9, 0.6 µm (max 12.5 µm)
with this light, 5.5, 2.4, 1.2 µm (max 18.6) with the frame-only one, 41, 5, 3 µm (max 63) with
the region's one grey. A little better, not enough to matter beside the loop's 0.1 mm threshold,
so the engine, which would have to learn it live (and cannot under a swimmer that hovers),
keeps the frame-only light; `helixlab track` learns it by default, as it has the whole video.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from app.loop.vision import FloatImage, VisionSettings, find_swimmer

MASK_MARGIN_PX = 6  # beyond the component's box: the blur's halo


def median_light(
    frames: Sequence[NDArray[np.uint8]], settings: VisionSettings
) -> tuple[FloatImage, FloatImage]:
    """The light of the x–y and the x–z region, NaN where no frame showed it uncovered."""
    lights = []
    for region in (settings.xy, settings.xz):
        stack = np.empty((len(frames), region.height, region.width), np.float32)
        for k, image in enumerate(frames):
            stack[k] = crop = region.crop(image)
            blob = find_swimmer(crop, settings.pipeline)
            if blob is not None:
                x, y, w, h = blob.box
                m = MASK_MARGIN_PX
                stack[k, max(0, y - m) : y + h + m, max(0, x - m) : x + w + m] = np.nan
        with warnings.catch_warnings():  # a pixel covered in every frame: NaN, as documented
            warnings.simplefilter("ignore", RuntimeWarning)
            lights.append(np.asarray(np.nanmedian(stack, axis=0), np.float32))
    return lights[0], lights[1]
