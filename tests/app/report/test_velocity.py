"""A window's velocity: the slope through its blocks' means, with Student's t on its error."""

import numpy as np
import pytest
from scipy import stats

from app.report.velocity import window_velocity

T_975_2_DOF = 4.303  # Student's t, 97.5 % quantile, 2 degrees of freedom (published tables)


def test_the_interval_is_students_t_on_the_slopes_standard_error():
    time_s = np.linspace(0.0, 2.0, 201)  # four blocks of 0.5 s (the last frame in none)
    block = np.minimum(time_s // 0.5, 3).astype(int)
    block_means_mm = np.array([0.0, 1.0, 3.0, 3.5])  # scattered about a line
    x_mm = block_means_mm[block]
    velocity = window_velocity(time_s, x_mm, rotation_hz=0.0)
    assert not isinstance(velocity, str)
    centres_s = [time_s[(block == k) & (time_s < 2.0)].mean() for k in range(4)]
    line = stats.linregress(centres_s, block_means_mm)
    assert velocity.blocks == 4
    assert velocity.mean_mm_s == pytest.approx(line.slope)
    assert velocity.ci95_mm_s == pytest.approx(T_975_2_DOF * line.stderr, rel=1e-3)
