"""A recorded video's frames, grey, with their numbers and times, and a progress bar."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from app.cli.output import ProgressBar
from drivers.base import Region


class GreyVideo:
    """Opened at once (ValueError if OpenCV cannot read it: before anything is written);
    iterated, (number, time (s), grey image) per frame, the time the frame's number over the
    video's rate, or the container's own stamp."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._video = cv2.VideoCapture(str(path))
        if not self._video.isOpened():
            raise ValueError(f"OpenCV cannot read the video {path}")
        self.frame_count = max(0, int(self._video.get(cv2.CAP_PROP_FRAME_COUNT)))  # 0: unknown
        self.fps = self._video.get(cv2.CAP_PROP_FPS)

    def __iter__(self) -> Iterator[tuple[int, float, NDArray[np.uint8]]]:
        bar = ProgressBar(self.frame_count, self.path.name)
        number = 0
        try:
            while True:
                ok, image = self._video.read()
                if not ok:
                    return
                grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
                stamp_s = self._video.get(cv2.CAP_PROP_POS_MSEC) / 1e3
                time_s = number / self.fps if self.fps > 0 else stamp_s
                yield number, time_s, np.asarray(grey, dtype=np.uint8)
                number += 1
                bar.update(number)
        finally:
            self._video.release()
            bar.close()


def sampled_frames(path: Path, count: int) -> list[NDArray[np.uint8]]:
    """Up to `count` grey frames spread evenly over the video (ValueError: it has none)."""
    video = GreyVideo(path)
    every = max(1, video.frame_count // count)
    frames = [grey for number, _, grey in video if number % every == 0][:count]
    if not frames:
        raise ValueError(f"{path} has no frames")
    return frames


def check_fits(shape: tuple[int, ...], *regions: Region) -> None:
    """Each region inside frames of this shape, or a ValueError that says which does not."""
    height, width = shape[:2]
    for r in regions:
        if r.x + r.width > width or r.y + r.height > height:
            raise ValueError(f"the region {r} does not fit the {width}×{height} frames")
