"""Whole experiments: the engine closed around the twin through the simulated camera, coils and
generator, in virtual time. Truths are the twin's own state and physics, never the vision's."""

import math

import numpy as np
import pytest

from app.config import RigConfig
from app.loop.commands import AcousticOn, Configure, Initialize, Start
from app.loop.control import FixedTarget, SineTarget
from app.loop.engine import Engine
from app.loop.modes import Mode
from app.loop.telemetry import Event
from app.rig import assemble, twin_config
from simulators.coil_output import CoilFault
from simulators.twin.acoustics import AcousticField
from simulators.twin.coils import rotating_field_currents
from simulators.twin.twin import Twin

FPS = 30.0


def rig_config(**sections) -> RigConfig:
    return RigConfig.model_validate(sections)


def run(engine: Engine, seconds: float) -> list:
    return [engine.step() for _ in range(round(seconds * FPS))]


def run_while(engine: Engine, mode: Mode, limit_s: float) -> list:
    snapshots = []
    while len(snapshots) < limit_s * FPS:
        snapshots.append(engine.step())
        if snapshots[-1].mode != mode:
            break
    return snapshots


def events_of(engine: Engine) -> list[Event]:
    events: list[Event] = []
    engine.subscribe(lambda m: events.append(m) if isinstance(m, Event) else None)
    return events


def axial_velocity_mm_s(snapshots) -> float:
    """Slope of a straight line through the estimated x (mm) against time."""
    t, x = np.array([(s.time_s, s.estimate.x_mm) for s in snapshots if s.estimate.found]).T
    return float(np.polyfit(t, x, 1)[0])


# --- 1. initialize from random starts ---------------------------------------------------------


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_initialize_reaches_a_target_from_a_random_start(seed):
    rng = np.random.default_rng(seed)

    def somewhere(x_range_mm):
        radius, angle = rng.uniform(0.0, 0.5), rng.uniform(0, 2 * math.pi)
        return (rng.uniform(*x_range_mm), radius * math.cos(angle), radius * math.sin(angle))

    start_mm, target_mm = somewhere((6.5, 13.0)), somewhere((5.0, 11.5))  # COM, silhouette
    with assemble(rig_config(seed=seed, swimmer={"start_mm": start_mm})) as rig:
        engine = Engine(rig)
        events = events_of(engine)
        engine.submit(Initialize(FixedTarget(target_mm), threshold_mm=0.1, timeout_s=30.0))
        snapshots = run_while(engine, Mode.INITIALIZE, limit_s=31.0)
    last = snapshots[-1]
    assert last.mode == Mode.START, f"from {start_mm} to {target_mm}: {last.mode}"
    assert max(abs(e) for e in last.error_mm) <= 0.1
    reached = next(e for e in events if e.detail.get("reason") == "target reached")
    assert 0.0 < reached.detail["time_to_target_s"] < 30.0
    # the twin's truth: laterally, its centre of mass is on the silhouette's axis line
    lateral_error_mm = np.subtract(last.truth_com_mm[1:], target_mm[1:])
    assert np.all(np.abs(lateral_error_mm) <= 0.1 + 0.03)


# --- 2. swirl ---------------------------------------------------------------------------------


def path_radius_about_the_axis_mm(kp_per_mm: float) -> float:
    config = rig_config(
        channel={"diameter_mm": 3.0, "swirl_rad_s": math.pi / 10 * 5.0},  # Γ = π/10 at f_up
        control={"kp_per_mm": kp_per_mm},
        swimmer={"start_mm": (5.0, 0.7, 0.0)},
    )
    with assemble(config) as rig:
        engine = Engine(rig)
        engine.submit(Initialize(FixedTarget((16.0, 0.0, 0.0)), timeout_s=30.0))
        snapshots = run(engine, 8.0)  # rising through the view, about two turns of the swirl
    assert all(s.mode == Mode.INITIALIZE for s in snapshots)
    late = np.array([s.truth_com_mm for s in snapshots if s.time_s > 3.0])
    return float(np.hypot(late[:, 1], late[:, 2]).mean())


def test_steering_shrinks_the_helical_path_in_a_swirl_at_least_fivefold():
    free_mm, steered_mm = path_radius_about_the_axis_mm(0.0), path_radius_about_the_axis_mm(1.0)
    assert free_mm == pytest.approx(0.7, abs=0.05)  # carried round at its start radius
    assert steered_mm * 5 <= free_mm


# --- 3. a moving reference --------------------------------------------------------------------


def test_a_slow_sinusoidal_z_reference_is_tracked_within_0_05_mm_rms():
    with assemble(rig_config(control={"threshold_mm": 0.02})) as rig:
        engine = Engine(rig)
        x_mm = engine.step().estimate.x_mm
        reference = SineTarget((x_mm, 0.0, 0.0), (0.0, 0.0, 0.2), period_s=30.0)
        engine.submit(Initialize(reference, threshold_mm=0.1, timeout_s=10.0))
        snapshots = run(engine, 30.0)
    tracked = [s for s in snapshots if s.mode == Mode.START]
    assert len(tracked) > 0.9 * len(snapshots)
    truth_z = np.array([s.truth_com_mm[2] for s in tracked])
    wanted_z = np.array([reference.at(s.time_s)[2] for s in tracked])
    assert np.ptp(wanted_z) > 0.39  # the reference went through its whole swing
    assert np.sqrt(np.mean((truth_z - wanted_z) ** 2)) <= 0.05


# --- 4. hover ---------------------------------------------------------------------------------


def test_hover_at_f_hover_drifts_less_than_0_2_mm_in_10_s():
    with assemble(RigConfig()) as rig:
        engine = Engine(rig)
        engine.submit(Start())
        snapshots = run(engine, 10.0)
    assert all(s.mode == Mode.START for s in snapshots)
    x_mm = np.array([s.truth_com_mm[0] for s in snapshots])
    assert np.max(np.abs(x_mm - x_mm[0])) <= 0.2


# --- 5. acoustics -----------------------------------------------------------------------------

# A rig for acoustic runs: 90 % glycerine (0.2 Pa·s), a travelling wave, a continuous 3.5 MHz
# drive of 0.09 Vpp (51 Vpp, 6.4 W at the transducer) under a raised 8 W limit. At the default
# 125 mW the push on this swimmer is 0.006 mm/s in 0.2 Pa·s: too small to see in 10 s.
ACOUSTIC_RIG = {
    "fluid": {"viscosity_pa_s": 0.2},
    "transducer": {"wave": "travelling"},
    "limits": {"transducer_power_max_mw": 8000.0},
    "acoustic": {"frequency_hz": 3.5e6, "amplitude_vpp": 0.09, "burst": None},
}


def hover_rate_hz(config: RigConfig) -> float:
    """The rotation rate at which the twin's swimmer stays put, by bisection (open loop)."""
    twin_setup = twin_config(config)

    def rise_m_s(rate_hz):
        twin = Twin(twin_setup, seed=0)
        twin.set_coil_currents(rotating_field_currents(twin_setup.coils, 5e-3, -rate_hz))
        twin.advance(0.5)
        x0 = twin.state.position_m[0]
        twin.advance(1.0)
        return twin.state.position_m[0] - x0

    low, high = 1.0, 40.0
    for _ in range(20):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if rise_m_s(middle) < 0 else (low, middle)
    return 0.5 * (low + high)


def test_acoustic_changes_the_axial_velocity_as_the_radiation_force_predicts():
    config = rig_config(**ACOUSTIC_RIG)
    f_hover = hover_rate_hz(config)
    config = rig_config(**ACOUSTIC_RIG, drive={"f_hover_hz": f_hover, "f_up_hz": f_hover + 5})
    with assemble(config) as rig:
        engine = Engine(rig)
        engine.submit(Start())
        run(engine, 1.0)  # settle
        hover = run(engine, 4.0)
        engine.submit(AcousticOn())
        acoustic = run(engine, 4.0)[15:]  # the first half second: the switch
        pose = rig.twin.state
    assert all(s.mode == Mode.ACOUSTIC for s in acoustic)
    measured_mm_s = axial_velocity_mm_s(acoustic) - axial_velocity_mm_s(hover)
    # The prediction: U = M·F, the twin's mobility times the radiation force at the pose,
    # from the documented chain: 0.09 Vpp × 10^(55/20) × 3.25 kPa/V.
    pressure_pa = 0.09 * 10 ** (55 / 20) * 3.25e3
    probe = Twin(twin_config(config), position_m=pose.position_m, orientation=pose.orientation)
    still, _ = probe.velocities()
    probe.set_acoustic(AcousticField(3.5e6, pressure_pa, "travelling"))
    pushed, _ = probe.velocities()
    predicted_mm_s = (pushed - still)[0] * 1e3
    assert predicted_mm_s > 0.1  # pushed away from the transducer, enough to measure
    assert measured_mm_s == pytest.approx(predicted_mm_s, rel=0.15)


# --- 6. faults --------------------------------------------------------------------------------


def assert_outputs_zero_and_off(rig):
    assert rig.coils.waveform.is_zero
    assert not rig.simulated_generator.output.output_on
    run_s = rig.coils.update_latency_s + 0.1  # the ramp plays out
    rig.twin.advance(run_s)
    assert rig.twin.coil_currents.as_array()[[0, 3]].max() == 0.0
    assert rig.twin.acoustic is None or not rig.simulated_generator.output.output_on


def test_tracking_lost_beyond_its_grace_ends_in_fault_with_outputs_off():
    with assemble(rig_config(swimmer={"start_mm": (16.0, 0.0, 0.0)})) as rig:
        engine = Engine(rig)
        engine.submit(Start())
        run(engine, 0.5)
        engine.submit(AcousticOn())
        engine.submit(Configure(drive=engine.config.drive.model_copy(update={"f_hover_hz": 5.0})))
        snapshots = run_while(engine, Mode.ACOUSTIC, limit_s=10.0)  # rises out of the view
        assert snapshots[-1].mode == Mode.FAULT
        assert "lost tracking" in snapshots[-1].fault
        lost = [s for s in snapshots if not s.estimate.found]
        assert len(lost) == pytest.approx(0.5 * FPS, abs=2)  # the grace period, held
        assert len({s.field_command for s in lost[:-1]}) == 1
        assert_outputs_zero_and_off(rig)


def hovering_with_acoustics(rig) -> Engine:
    engine = Engine(rig)
    engine.submit(Start())
    run(engine, 0.5)
    engine.submit(AcousticOn())
    run(engine, 0.5)
    return engine


def test_a_coil_output_failure_ends_in_fault_with_outputs_off():
    with assemble(RigConfig()) as rig:
        engine = hovering_with_acoustics(rig)
        rig.simulated_coils.inject(CoilFault.DISCONNECT)
        snapshot = engine.step()
        assert snapshot.mode == Mode.FAULT
        assert "Device has been removed" in snapshot.fault
        assert not rig.simulated_generator.output.output_on
        assert rig.twin.coil_currents.as_array()[[0, 3]].max() == 0.0


def test_a_generator_that_drops_out_during_acoustic_ends_in_fault():
    with assemble(RigConfig()) as rig:
        engine = hovering_with_acoustics(rig)
        rig.simulated_generator.execute("OUTP OFF")  # the front panel's Output key, say
        snapshots = run_while(engine, Mode.ACOUSTIC, limit_s=1.5)
        assert snapshots[-1].mode == Mode.FAULT
        assert "output went off" in snapshots[-1].fault
        assert_outputs_zero_and_off(rig)
