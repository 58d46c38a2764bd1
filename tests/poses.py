"""Swimmers posed by hand and lit as under a microscope, for the vision's tests."""

import math

import numpy as np

from simulators.renderer import RenderStyle

# a real microscope's light: 18 % vignetting, a 10 % gradient along the channel, a 10 % shadow
# band across it (its edges soft over 30 px), noise σ 5 and a slight blur
UNEVEN = RenderStyle(
    noise_sigma=5.0, blur_sigma_px=1.0, vignetting=0.18, gradient=0.10, shadow_band=(0.10, 300, 120)
)


def random_pose(rng):
    """Somewhere in the view, turned about an axis near x: a roll that sets the helix's phase
    in the picture, and a tilt of up to about 0.2 rad."""
    x, y, z = rng.uniform(5e-3, 13e-3), rng.uniform(-0.5e-3, 0.5e-3), rng.uniform(-0.5e-3, 0.5e-3)
    position = np.array([x, y, z])
    axis = np.array([1.0, rng.normal(0.0, 0.05), rng.normal(0.0, 0.05)])
    return position, axis, rng.uniform(0.0, 2.0 * math.pi)
