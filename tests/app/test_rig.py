"""The simulated rig assembled from the default configuration, driven through its
instruments as the engine will drive it."""

import math

import numpy as np
import pytest

from app.config import RigConfig
from app.limits import LimitViolationError
from app.rig import assemble, coil_limits
from drivers.base import AxisSine, BurstSettings, CoilWaveform, GeneratorSettings

B0_T, F_HZ = 4e-3, 10.0


@pytest.fixture
def rig():
    with assemble(RigConfig()) as rig:
        yield rig


def rotating(field_t: float) -> CoilWaveform:
    limits = coil_limits(RigConfig())
    volts = [
        field_t / (g * a) for g, a in zip(limits.tesla_per_a, limits.amplifier_a_per_v, strict=True)
    ]
    return CoilWaveform(y=AxisSine(volts[1], F_HZ), z=AxisSine(volts[2], F_HZ, 0.5 * math.pi))


def test_a_commanded_field_turns_the_swimmer_seen_by_the_camera(rig):
    rig.coils.apply(rotating(B0_T))
    frames = [rig.camera.grab() for _ in range(30)]  # one second
    assert [f.number for f in frames] == list(range(30))
    assert frames[-1].timestamp_s == pytest.approx(1.0)
    coils = rig.twin.config.coils
    field = coils.field_t(
        np.array(coils.centre_m), rig.twin.coil_currents.at(rig.twin.state.time_s)
    )
    lag = 1 / math.hypot(1, 2 * math.pi * F_HZ * 0.5e-3)  # the amplifiers' first-order lag
    assert np.linalg.norm(field) == pytest.approx(B0_T * lag, rel=1e-6)
    assert frames[-1].image.shape == (740, 576)
    assert not np.array_equal(frames[0].image, frames[-1].image)  # it moved


def test_the_generator_drives_the_twins_transducer(rig):
    burst = GeneratorSettings(3.5e6, 0.1, burst=BurstSettings(5, 5e3), output_on=True)
    assert rig.generator.apply(burst) == burst
    rig.camera.grab()
    field = rig.twin.acoustic
    assert field.pressure_amplitude_pa == pytest.approx(3.25e3 * 0.1 * 10 ** (55 / 20))
    assert field.duty == pytest.approx(5 * 5e3 / 3.5e6)
    rig.generator.output_off()
    rig.camera.grab()
    assert rig.twin.acoustic is None


def test_limits_are_installed_on_every_output(rig):
    with pytest.raises(LimitViolationError, match="mean power"):
        rig.generator.apply(GeneratorSettings(3.5e6, 0.1, output_on=True))
    assert not rig.simulated_generator.output.output_on
    with pytest.raises(LimitViolationError, match="DAQ output"):
        rig.coils.apply(CoilWaveform(x=AxisSine(11.0, 10.0)))
    assert rig.coils.waveform == CoilWaveform()


def test_closing_turns_everything_off():
    rig = assemble(RigConfig())
    rig.coils.apply(rotating(B0_T))
    rig.generator.apply(GeneratorSettings(3.5e6, 0.1, burst=BurstSettings(5, 5e3), output_on=True))
    rig.camera.grab()
    generator, twin = rig.simulated_generator, rig.twin
    rig.close()
    assert not generator.output.output_on
    twin.advance(0.2)  # the ramp the coil output scheduled plays out
    assert twin.coil_currents.amplitude_a == (0.0, 0.0, 0.0)
