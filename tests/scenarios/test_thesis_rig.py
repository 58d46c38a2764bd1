"""The thesis' rigs on the twin, against what the thesis saw. Its acoustic rig
(`presets/rigs/thesis-rig.toml`, §5.5): the printed swimmer hovers at f_m ≈ 18 Hz in puller mode,
falls at 3 Hz, slows as its glycerine thins over half an hour, and hangs head down.

A rise at 10 Hz cannot hold in that rig: below step-out the swimmer advances a fixed distance
per turn, so its speed is linear in the rate (checked here to 2 %) and a swimmer that hovers at
18 Hz falls at every rate below it. The thesis steered at 10 Hz in its control experiments
(Chapter 3), in a more viscous glycerol: that is the simulated default rig, where the swimmer
rises at 10 Hz, and where the half-hour drift is checked on that rise. In the acoustic rig it
is checked on the rise at the preset's f_up (24 Hz), and at 10 Hz as the faster fall it makes.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from app.config import RigConfig, load_config
from app.loop.field import rotation_frequency_hz
from app.rig import start_orientation, twin_config
from simulators.twin.coils import rotating_field_currents
from simulators.twin.twin import Twin, axis_angle_quaternion

PRESET = load_config(Path(__file__).parents[2] / "presets" / "rigs" / "thesis-rig.toml")
MM = 1e-3
THIRTY_MINUTES_C = 1.0  # the half-hour drift: −8.2 % viscosity, one degree warmer (or ≈ 0.6 %
# more water, by Cheng's correlation); the thesis says only that runs 30 min apart differed


def twin(start_x_mm: float = 9.0, orientation=None) -> Twin:
    return Twin(
        twin_config(PRESET),
        seed=1,
        position_m=np.array([start_x_mm * MM, 0.0, 0.0]),
        orientation=start_orientation(PRESET) if orientation is None else orientation,
    )


def drive(swimmer: Twin, rate_hz: float) -> None:
    """The preset's field turning at `rate_hz` in its sense (puller, head down)."""
    s = PRESET.swimmer
    frequency_hz = rotation_frequency_hz(rate_hz, "puller", s.handedness, s.head_down)
    swimmer.set_coil_currents(
        rotating_field_currents(swimmer.config.coils, PRESET.drive.field_mt * MM, frequency_hz)
    )


def speed_mm_s(swimmer: Twin, rate_hz: float | None, seconds: float = 0.6) -> float:
    """Mean axial speed over `seconds`, after 0.2 s to settle (whole turns where it turns)."""
    if rate_hz is None:
        swimmer.set_coil_currents(rotating_field_currents(swimmer.config.coils, 0.0, 1.0))
    else:
        drive(swimmer, rate_hz)
        seconds = math.ceil(seconds * rate_hz) / rate_hz
    swimmer.advance(0.2)
    start_m = swimmer.state.position_m[0]
    swimmer.advance(seconds)
    return float((swimmer.state.position_m[0] - start_m) / seconds / MM)


def hover_rate_hz() -> float:
    low, high = 6.0, 36.0
    while high - low > 0.05:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if speed_mm_s(twin(), middle) < 0 else (low, middle)
    return 0.5 * (low + high)


def test_it_hovers_at_the_theses_18_hz_in_puller_mode():
    hover_hz = hover_rate_hz()
    assert 18.0 * 0.7 <= hover_hz <= 18.0 * 1.3  # the thesis' tolerance
    assert hover_hz == pytest.approx(PRESET.drive.f_hover_hz, rel=0.02)  # the preset says so
    assert abs(speed_mm_s(twin(), PRESET.drive.f_hover_hz)) < 0.05  # mm/s: stays put


def test_it_falls_at_3_hz_slower_than_it_sinks_on_a_line_through_the_hover():
    """Below step-out the speed is linear in the rate: v(f) = u·f − v_sink, zero at the hover.
    At 3 Hz it falls, slower than with the field off (its free fall)."""
    rates_hz = np.array([3.0, 10.0, 18.0, 24.0])
    speeds = np.array([speed_mm_s(twin(14.0 if f < 18 else 9.0), f) for f in rates_hz])
    slope, intercept = np.polyfit(rates_hz, speeds, 1)
    residuals = speeds - (intercept + slope * rates_hz)
    assert np.abs(residuals).max() < 0.02 * np.ptp(speeds)
    assert -intercept / slope == pytest.approx(hover_rate_hz(), rel=0.02)
    free = speed_mm_s(twin(14.0), None)
    assert free < speeds[0] < 0.0


def test_a_thinner_glycerine_slows_the_rise_by_its_faster_sinking():
    """Half an hour's drift (−8.2 % viscosity) leaves the propulsion per turn and speeds the
    sinking by 1/0.918: the rise at 24 Hz slows by that much more sinking, and the fall at
    10 Hz quickens."""
    free = speed_mm_s(twin(14.0), None)
    for rate_hz in (PRESET.drive.f_up_hz, 10.0):
        before, after = twin(), twin()
        after.set_fluid_temperature(PRESET.fluid.temperature_c + THIRTY_MINUTES_C)
        assert after.config.fluid.viscosity_pa_s == pytest.approx(0.918 * 0.11)
        rise_before, rise_after = speed_mm_s(before, rate_hz), speed_mm_s(after, rate_hz)
        assert rise_after - rise_before == pytest.approx(free * (1 / 0.918 - 1), rel=0.05)
    assert rise_before < 0.0  # 10 Hz, the last: a fall, below the hover


def test_it_hangs_head_down_and_turns_back_to_it():
    """In puller mode the head-down swimmer stays so (its axis, tail → head, along −x) and a
    tilted one is turned back within a second; with the field off, gravity rights it."""
    for tilt_deg in (0.0, 15.0):  # as far as a 3 mm channel lets a 5.5 mm swimmer lean
        tilted = axis_angle_quaternion(np.array([0.0, 1.0, 0.0]), math.pi + math.radians(tilt_deg))
        swimmer = twin(orientation=tilted)
        drive(swimmer, PRESET.drive.f_hover_hz)
        swimmer.advance(1.0)
        assert swimmer.state.axis[0] < -math.cos(math.radians(2.0))
        swimmer.advance(9.0)
        assert swimmer.state.axis[0] < -math.cos(math.radians(2.0))
    nearly_up = axis_angle_quaternion(np.array([0.0, 1.0, 0.0]), math.radians(10.0))
    unbounded = Twin(dataclasses.replace(twin_config(PRESET), channel=None), orientation=nearly_up)
    unbounded.advance(2.0)  # no current: sinking, and turning over (a 3 mm channel forbids it)
    assert unbounded.state.axis[0] < -math.cos(math.radians(2.0))


def test_the_steering_rigs_rise_at_10_hz_slows_as_its_glycerol_thins():
    """The default rig (the control experiments': pure glycerol, pusher, head up): it rises at
    10 Hz, and half an hour's drift slows the rise by the faster sinking alone."""
    steering = RigConfig()
    speeds = []
    for warmer_c in (0.0, THIRTY_MINUTES_C):
        swimmer = Twin(twin_config(steering), seed=1)
        swimmer.set_fluid_temperature(swimmer.config.fluid.temperature_c + warmer_c)
        frequency_hz = rotation_frequency_hz(10.0, "pusher", "right")
        coils = swimmer.config.coils
        swimmer.set_coil_currents(rotating_field_currents(coils, 5 * MM, frequency_hz))
        swimmer.advance(0.2)
        start_m = swimmer.state.position_m[0]
        swimmer.advance(1.0)
        speeds.append((swimmer.state.position_m[0] - start_m) / MM)
    before, after = speeds
    assert before > 2.0  # mm/s: it rises, as steering at 10 Hz needs
    assert after < before
    hover_hz = steering.drive.f_hover_hz  # sinking, in propulsion: v_sink = u·f_hover
    sinking = before * hover_hz / (10.0 - hover_hz)
    assert before - after == pytest.approx(sinking * (1 / 0.918 - 1), rel=0.1)
