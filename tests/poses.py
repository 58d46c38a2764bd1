"""Swimmers posed by hand and lit as under a microscope, for the vision's tests."""

import math

import numpy as np

from simulators.renderer import RenderStyle

# a real microscope's light: 18 % vignetting, a 10 % gradient along the channel, a 10 % shadow
# band across it (its edges soft over 30 px), noise σ 5 and a slight blur
UNEVEN = RenderStyle(
    noise_sigma=5.0, blur_sigma_px=1.0, vignetting=0.18, gradient=0.10, shadow_band=(0.10, 300, 120)
)


def random_lighting(seed: int) -> RenderStyle:
    """A microscope's light the vision has not seen: vignetting 15–25 %, a gradient of up to
    15 % either way along the channel, a shadow band of 5–15 % somewhere, noise σ 4–6, blur."""
    rng = np.random.default_rng(seed)
    return RenderStyle(
        noise_sigma=rng.uniform(4.0, 6.0),
        blur_sigma_px=rng.uniform(0.6, 1.2),
        vignetting=rng.uniform(0.15, 0.25),
        gradient=rng.uniform(-0.15, 0.15),
        shadow_band=(rng.uniform(0.05, 0.15), rng.uniform(100, 475), rng.uniform(60, 200)),
    )


def random_pose(rng):
    """Somewhere in the view, turned about an axis near x: a roll that sets the helix's phase
    in the picture, and a tilt of up to about 0.2 rad."""
    x, y, z = rng.uniform(5e-3, 13e-3), rng.uniform(-0.5e-3, 0.5e-3), rng.uniform(-0.5e-3, 0.5e-3)
    position = np.array([x, y, z])
    axis = np.array([1.0, rng.normal(0.0, 0.05), rng.normal(0.0, 0.05)])
    return position, axis, rng.uniform(0.0, 2.0 * math.pi)
