"""The shared value types: phase-continuous sines."""

import math

import numpy as np
import pytest

from drivers.base import AxisSine, CoilWaveform, PhaseContinuousSines, Region


def test_a_carrier_continues_through_an_update():
    sines = PhaseContinuousSines()
    sines.update(CoilWaveform(y=AxisSine(1.0, 10.0)), 0.0)
    sines.update(CoilWaveform(y=AxisSine(2.0, 25.0)), 0.0123)
    before = 10.0 * 0.0123  # turns of the 10 Hz carrier by the update
    t = np.array([0.0123, 0.02])
    expected = 2.0 * np.sin(2 * math.pi * (before + 25.0 * (t - 0.0123)))
    np.testing.assert_allclose(sines.sample(t)[1], expected, atol=1e-12)


def test_an_idle_axis_joining_a_rotation_takes_its_carrier():
    """The steering field on x must be phased against the y–z rotation, not its own past."""
    sines = PhaseContinuousSines()
    drive = {"y": AxisSine(1.0, 10.0, 0.0), "z": AxisSine(1.0, 10.0, 0.5 * math.pi)}
    sines.update(CoilWaveform(**drive), 0.0)
    sines.update(CoilWaveform(x=AxisSine(0.5, 10.0, 0.25 * math.pi), **drive), 0.0371)
    t = np.linspace(0.04, 0.2, 17)
    x, y, _ = sines.sample(t)
    carrier = 2 * math.pi * 10.0 * t  # the rotation's, running since t = 0
    np.testing.assert_allclose(y, np.sin(carrier), atol=1e-12)
    np.testing.assert_allclose(x, 0.5 * np.sin(carrier + 0.25 * math.pi), atol=1e-12)


def test_no_sampling_before_the_last_update():
    sines = PhaseContinuousSines()
    sines.update(CoilWaveform(), 1.0)
    with pytest.raises(ValueError, match="before"):
        sines.sample(np.array([0.5]))


def test_regions_refuse_nonsense_and_crop_views():
    with pytest.raises(ValueError, match="positive size"):
        Region(0, 0, 0, 10)
    image = np.zeros((10, 20), np.uint8)
    Region(2, 3, 4, 5).crop(image)[:] = 7
    assert image.sum() == 7 * 20
