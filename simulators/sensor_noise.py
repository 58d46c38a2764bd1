"""The camera sensor's noise, and the scene made grey levels with it.

White Gaussian noise of σ grey levels per pixel. Drawing a frame of it per frame was the
renderer's largest cost, so a bank of `frames` frames' worth is drawn once (from the camera's
generator) and each frame reads a frame's worth from a random offset in it. Within a frame
the noise is white; one pixel's noise in two frames is two different draws unless their
offsets coincide (one chance in the bank's length).

The bank holds each draw in steps of σ/24 as one byte (±5.3σ; beyond, one pixel in eight
million is clipped there): the added rounding is σ/83 RMS, and a frame's pass reads a quarter
of the bytes, which on this machine's caches is what the pass costs (115 µs a frame of
576 × 740 against 258 for float32 through OpenCV).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from simulators.twin.jit import kernel

STEPS_PER_SIGMA = 24.0


class SensorNoise:
    def __init__(self, sigma: float, pixels: int, rng: np.random.Generator, frames: int = 8):
        self.pixels = pixels
        self.step = np.float32(sigma / STEPS_PER_SIGMA)  # grey levels per unit of the bank
        draws = np.empty(pixels * frames, np.float32)
        # OpenCV's generator (4× numpy's speed) is per thread; seeded from `rng`, reproducible
        cv2.setRNGSeed(int(rng.integers(2**31)))
        cv2.randn(draws, np.zeros(1), np.full(1, STEPS_PER_SIGMA))
        self._bank = np.clip(np.rint(draws), -127, 127).astype(np.int8)

    def frame(self, shape: tuple[int, int], rng: np.random.Generator) -> NDArray[np.int8]:
        if shape[0] * shape[1] != self.pixels:
            raise ValueError(f"noise drawn for {self.pixels} pixels, asked for {shape}")
        start = int(rng.integers(len(self._bank) - self.pixels + 1))
        return self._bank[start : start + self.pixels].reshape(shape)


@kernel
def with_noise(
    values: NDArray[np.float32], noise: NDArray[np.int8], step: np.float32, out: NDArray[np.uint8]
) -> None:
    """out = values + step · noise in grey levels: rounded (halves up) and clipped to 0–255."""
    half, low, high = np.float32(0.5), np.float32(0.0), np.float32(255.0)
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            v = values[r, c] + step * np.float32(noise[r, c]) + half
            out[r, c] = np.uint8(np.int32(min(max(v, low), high)))
