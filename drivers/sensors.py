"""Camera sensors: the image sizes and frame rates a model allows.

A CMOS sensor reads out row by row, so its fastest frame rate is its row rate over the rows
read: the acA2440-75um does 75 fps on all 2048 rows and 143 fps on 1080 (Basler's data sheet),
both about 154 000 rows a second. Narrower regions do not make it faster.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Sensor:
    name: str
    width_px: int
    height_px: int
    rows_per_s: float

    def max_fps(self, rows: int) -> float:
        return self.rows_per_s / rows

    def problem(
        self, width_px: int, height_px: int, offset_px: tuple[int, int], fps: float
    ) -> str | None:
        """Why this region and rate cannot be read out, or None when they can."""
        x, y = offset_px
        if x < 0 or y < 0 or x + width_px > self.width_px or y + height_px > self.height_px:
            return (
                f"a {width_px} × {height_px} region at ({x}, {y}) does not fit the {self.name}'s "
                f"{self.width_px} × {self.height_px} sensor"
            )
        if fps > self.max_fps(height_px):
            return (
                f"the {self.name} reads {height_px} rows at up to {self.max_fps(height_px):.4g} "
                f"fps, not {fps:g} (fewer rows allow more)"
            )
        return None


SENSORS = {
    s.name: s
    for s in (Sensor("acA2440-75um", 2448, 2048, 143.0 * 1080),)  # 75.4 fps on 2048 rows
}
