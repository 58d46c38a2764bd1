"""The guard: random settings thrown at guarded simulated instruments; whatever reaches an
instrument is checked against quantities computed here, from what the instrument holds."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.config import RigConfig
from app.limits import (
    GuardedCoilOutput,
    GuardedFunctionGenerator,
    LimitViolationError,
    NonFiniteValueError,
)
from app.rig import coil_limits, generator_limits, twin_config
from drivers.agilent33220a import Agilent33220A
from drivers.base import AxisSine, BurstSettings, CoilWaveform, GeneratorSettings, InstrumentError
from simulators.agilent33220a import Agilent33220A as SimulatedGenerator
from simulators.coil_output import SimulatedCoilOutput
from simulators.scpi_server import ScpiServer
from simulators.twin.twin import Twin

CONFIG = RigConfig()
COILS = coil_limits(CONFIG)
GENERATOR = generator_limits(CONFIG)

axis = st.builds(
    AxisSine,
    amplitude_v=st.floats(0.0, 15.0),
    frequency_hz=st.sampled_from([0.0, 5.0, 10.0, 18.0]),
    phase_rad=st.floats(-math.pi, math.pi),
    offset_v=st.floats(-12.0, 12.0),
)


@given(x=axis, y=axis, z=axis)
def test_no_coil_waveform_beyond_the_limits_reaches_the_amplifiers(x, y, z):
    twin = Twin(twin_config(CONFIG))
    inner = SimulatedCoilOutput(twin)
    inner.start()
    guarded = GuardedCoilOutput(inner, COILS)
    waveform = CoilWaveform(x, y, z)
    try:
        guarded.apply(waveform)
    except LimitViolationError:
        assert inner.waveform == CoilWaveform()  # nothing was written
        return
    for sine, gain, limit in zip(
        waveform.axes, COILS.amplifier_a_per_v, COILS.current_limit_a, strict=True
    ):
        assert sine.peak_v <= COILS.daq_range_v
        assert sine.peak_v * gain <= limit
    # The field the twin will feel at the centre, sampled densely over two seconds.
    twin.advance(inner.update_latency_s + 1e-3)
    coils = twin.config.coils
    times = twin.state.time_s + np.linspace(0.0, 2.0, 4001)
    field = [coils.field_t(np.array(coils.centre_m), twin.coil_currents.at(t)) for t in times]
    assert np.linalg.norm(field, axis=1).max() <= COILS.field_max_t * (1 + 1e-9)


def test_refusals_name_their_limit():
    with pytest.raises(LimitViolationError, match=r"y DAQ output: 12 V exceeds the limit of 10 V"):
        COILS.check(CoilWaveform(y=AxisSine(10.0, 10.0, offset_v=2.0)))
    hot = CONFIG.coils.y.model_copy(update={"amplifier_a_per_v": 0.8})  # 8 V → 6.4 A
    limits = coil_limits(
        CONFIG.model_copy(update={"coils": CONFIG.coils.model_copy(update={"y": hot})})
    )
    with pytest.raises(
        LimitViolationError, match=r"y coil current: 6.4 A exceeds the limit of 5 A"
    ):
        limits.check(CoilWaveform(y=AxisSine(8.0, 10.0)))
    # 8 V on y and z in quadrature: 8 V × 0.5 A/V × ≈1 mT/A ≈ 4 mT rotating — within 10 mT.
    COILS.check(CoilWaveform(y=AxisSine(8.0, 10.0), z=AxisSine(8.0, 10.0, 0.5 * math.pi)))


def test_the_rotating_fields_magnitude_is_what_counts_not_the_sum_of_peaks():
    limits = coil_limits(
        CONFIG.model_copy(update={"limits": CONFIG.limits.model_copy(update={"field_max_mt": 4.5})})
    )
    volts = 4.4e-3 / (COILS.tesla_per_a[1] * 0.5)
    quadrature = CoilWaveform(
        y=AxisSine(volts, 10.0),
        z=AxisSine(volts * COILS.tesla_per_a[1] / COILS.tesla_per_a[2], 10.0, 0.5 * math.pi),
    )
    limits.check(quadrature)  # |B| = 4.4 mT at every instant
    in_phase = CoilWaveform(y=quadrature.y, z=AxisSine(quadrature.z.amplitude_v, 10.0, 0.0))
    with pytest.raises(LimitViolationError, match="field at the coils' centre"):
        limits.check(in_phase)  # peaks together: 6.2 mT


@given(
    st.lists(st.floats(0.0, 3.0), min_size=3, max_size=3),
    st.lists(st.floats(-7.0, 7.0), min_size=3, max_size=3),
    st.lists(st.sampled_from([0.0, 0.0, 0.4, -0.7]), min_size=3, max_size=3),
)
def test_the_peak_field_is_the_largest_over_a_finely_sampled_period(amplitudes, phases, offsets):
    """The guard's peak (exact without DC offsets, sampled with them) against 20 000 samples
    of |B| over the carrier's period: never below it, and above it by its margin at most."""
    limits = coil_limits(CONFIG)
    waveform = CoilWaveform(
        *(AxisSine(a, 10.0, p, o) for a, p, o in zip(amplitudes, phases, offsets, strict=True))
    )
    gain = np.array(limits.amplifier_a_per_v) * np.array(limits.tesla_per_a)
    carrier = np.linspace(0.0, 2 * math.pi, 20_000, endpoint=False)[:, None]
    field = gain * (np.array(amplitudes) * np.sin(carrier + phases) + offsets)
    sampled = float(np.linalg.norm(field, axis=1).max())
    assert sampled * (1 - 1e-9) <= limits.peak_field_t(waveform) <= sampled * (1 + 2e-4) + 1e-15


@pytest.fixture(scope="module")
def generator():
    instrument = SimulatedGenerator()
    with ScpiServer(instrument, port=0) as server:
        driver = Agilent33220A(server.visa_resource)
        driver.open()
        yield instrument, GuardedFunctionGenerator(driver, GENERATOR)
        driver.close()


settings = st.builds(
    GeneratorSettings,
    frequency_hz=st.floats(1e5, 8e6),
    amplitude_vpp=st.floats(0.01, 2.0),
    offset_v=st.floats(-0.3, 0.3),
    burst=st.none()
    | st.builds(BurstSettings, cycles=st.integers(1, 200), rate_hz=st.floats(10.0, 5e4)),
    output_on=st.booleans(),
)


@given(wanted=settings)
def test_no_generator_setting_beyond_the_limits_reaches_the_transducer(generator, wanted):
    instrument, guarded = generator
    before = instrument.output
    try:
        guarded.apply(wanted)
    except LimitViolationError:
        assert instrument.output == before  # nothing was written
        return
    except (ValueError, InstrumentError):
        pass  # refused by the driver or the instrument itself: check what it holds anyway
    out = instrument.output
    if not out.output_on:
        return
    into_amplifier = out.vpp_into(50.0) + 2 * abs(out.offset_emf_v) / 2
    transducer_vpp = into_amplifier * 10 ** (55 / 20)
    duty = out.burst_cycles / (out.burst_period_s * out.frequency_hz) if out.burst_on else 1.0
    power_w = (transducer_vpp / (2 * math.sqrt(2))) ** 2 / 50 * duty
    assert into_amplifier <= 1.0 * (1 + 1e-9)
    assert transducer_vpp <= 200.0 * (1 + 1e-9)
    assert power_w <= 0.125 * (1 + 1e-9)
    assert 2e6 <= out.frequency_hz <= 5e6


def test_the_v384_burst_drive_and_a_refusal():
    burst = GeneratorSettings(3.5e6, 0.1, burst=BurstSettings(5, 5e3), output_on=True)
    drive = GENERATOR.check(burst)
    assert drive.transducer_vpp == pytest.approx(0.1 * 10 ** (55 / 20))  # 56 Vpp
    assert drive.mean_power_w == pytest.approx(
        (drive.transducer_vpp / 8**0.5) ** 2 / 50 * 5 * 5e3 / 3.5e6
    )
    with pytest.raises(
        LimitViolationError, match=r"transducer mean power: .* mW exceeds the limit of 125 mW"
    ):
        GENERATOR.check(GeneratorSettings(3.5e6, 0.2, output_on=True))  # continuous: 1.6 W
    with pytest.raises(ValueError, match="outside 2e\\+06–5e\\+06 Hz"):
        GENERATOR.check(GeneratorSettings(10e6, 0.01))


NOT_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


@given(
    field=st.sampled_from(["amplitude_v", "frequency_hz", "phase_rad", "offset_v"]),
    axis_index=st.integers(0, 2),
    bad=NOT_FINITE,
)
def test_the_guard_refuses_a_non_finite_coil_value_on_its_own(field, axis_index, bad):
    twin = Twin(twin_config(CONFIG))
    inner = SimulatedCoilOutput(twin)
    inner.start()
    axes = [AxisSine(1.0, 10.0, 0.0, 0.0) for _ in range(3)]
    axes[axis_index] = AxisSine(**{**AxisSine(1.0, 10.0, 0.0, 0.0).__dict__, field: bad})
    with pytest.raises(NonFiniteValueError, match="not a finite number"):
        GuardedCoilOutput(inner, COILS).apply(CoilWaveform(*axes))
    assert inner.waveform == CoilWaveform()  # nothing was written


@given(
    field=st.sampled_from(["frequency_hz", "amplitude_vpp", "offset_v", "rate_hz", "cycles"]),
    bad=st.one_of(NOT_FINITE, st.just(10**400)),
)
def test_the_guard_refuses_a_non_finite_generator_value_on_its_own(generator, field, bad):
    simulated, guarded = generator
    burst = BurstSettings(10**400 if field == "cycles" else 5, bad if field == "rate_hz" else 5e3)
    values = {"frequency_hz": 3.5e6, "amplitude_vpp": 0.1, "offset_v": 0.0}
    if field in values:
        values[field] = bad
    settings = GeneratorSettings(**values, burst=burst, output_on=True)
    before = simulated.output
    with pytest.raises(NonFiniteValueError):
        guarded.apply(settings)
    assert simulated.output == before  # nothing was written


def test_limits_that_are_not_finite_are_no_limits():
    with pytest.raises(NonFiniteValueError):
        replace(COILS, field_max_t=math.inf)
    with pytest.raises(ValueError, match="finite number"):
        RigConfig.model_validate({"limits": {"field_max_mt": math.inf}})
