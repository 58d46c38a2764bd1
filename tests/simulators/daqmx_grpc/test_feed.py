"""What the amplifiers are fed from the device's samples: the exact sinusoid of each block."""

import math

import numpy as np
import pytest

from simulators.daqmx_grpc.feed import fit_sine

RATE_HZ = 20_000.0


@pytest.mark.parametrize(
    ("amplitude_v", "frequency_hz", "phase_rad", "offset_v"),
    [(2.0, 10.0, 0.3, 0.0), (7.5, 1.97, -2.0, 0.4), (0.5, 250.0, 1.0, -1.0), (3.0, 0.5, 0.0, 0.0)],
)
def test_a_block_of_a_sine_gives_back_that_sine(amplitude_v, frequency_hz, phase_rad, offset_v):
    times = 12.34 + np.arange(200) / RATE_HZ  # one 10 ms chunk, late in a run
    values = amplitude_v * np.sin(2 * math.pi * frequency_hz * times + phase_rad) + offset_v
    fitted = fit_sine(times, values)
    rebuilt = fitted.amplitude_v * np.sin(
        2 * math.pi * fitted.frequency_hz * times + fitted.phase_rad
    )
    np.testing.assert_allclose(rebuilt + fitted.offset_v, values, atol=1e-7)
    assert fitted.frequency_hz == pytest.approx(frequency_hz, rel=1e-4)
    later = times + 0.01  # and it continues as the sine does
    expected = amplitude_v * np.sin(2 * math.pi * frequency_hz * later + phase_rad) + offset_v
    continued = fitted.amplitude_v * np.sin(
        2 * math.pi * fitted.frequency_hz * later + fitted.phase_rad
    )
    np.testing.assert_allclose(continued + fitted.offset_v, expected, atol=1e-5)


def test_a_constant_block_is_a_constant():
    fitted = fit_sine(np.arange(200) / RATE_HZ, np.full(200, -3.25))
    assert (fitted.amplitude_v, fitted.offset_v) == (0.0, -3.25)
