"""The `helixlab` console script, run as a user runs it: JSON on stdout, one-line errors."""

import json
import math
import os
import re
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest

from simulators.twin.materials import fluid, solid
from simulators.twin.scattering import contrast_factor, wavenumber_1_m
from tests.console import HELIXLAB, helixlab
from tests.servers import REALTIME


def run_json(*args: str) -> dict:
    done = helixlab(*args)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


FORCE_FLAGS = [
    "--pitch-um", "370", "--turns", "3", "--filament-diameter-um", "80",
    "--helix-diameter-um", "500", "--material", "nickel", "--fluid", "water",
    "--pressure-kpa", "100",
]  # fmt: skip


def test_force_reports_its_contract_keys():
    out = run_json("force", *FORCE_FLAGS, "--frequency-mhz", "3.5", "--wave", "standing")
    for key in ("force_n", "torque_n_m", "spheres", "sphere_radius_m", "contrast_factor", "ka"):
        assert key in out
    assert len(out["force_n"]) == len(out["torque_n_m"]) == 3
    assert out["spheres"] == 61
    assert out["contrast_factor"] == pytest.approx(contrast_factor(solid("nickel"), fluid("water")))


def test_force_of_small_spheres_is_the_gorkov_sum():
    """At 0.2 MHz each sphere is Gor'kov-small: F = Σ 4πΦ a³ k E_ac sin(2k x_j), along x."""
    out = run_json(
        "force", *FORCE_FLAGS, "--frequency-mhz", "0.2", "--wave", "standing", "--spheres", "30",
        "--center-um", "900",
    )  # fmt: skip
    water, nickel = fluid("water"), solid("nickel")
    k = wavenumber_1_m(water, 0.2e6)
    a = out["sphere_radius_m"]
    phase = (np.arange(30) + 0.5) / 30 * 6 * math.pi
    x = 900e-6 + 370e-6 * (phase / (2 * math.pi) - 1.5)
    energy = 100e3**2 / (4 * water.density_kg_m3 * water.sound_speed_m_s**2)
    gorkov = np.sum(
        4 * math.pi * contrast_factor(nickel, water) * a**3 * k * energy * np.sin(2 * k * x)
    )
    # Attenuation over the 1 mm span in water is 1e-4 relative; the Gor'kov limit (ka²) 1e-3.
    assert out["force_n"][0] == pytest.approx(gorkov, rel=2e-3)
    assert out["force_n"][1:] == [0.0, 0.0]


def test_force_burst_mode_scales_by_the_duty():
    continuous = run_json("force", *FORCE_FLAGS)
    bursts = run_json("force", *FORCE_FLAGS, "--burst-cycles", "5", "--burst-rate-hz", "5000")
    assert bursts["duty"] == pytest.approx(5 * 5000 / 3.5e6)
    assert bursts["force_n"][0] == pytest.approx(continuous["force_n"][0] * bursts["duty"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--pressure-kpa", "-5"], "--pressure-kpa: -5 is outside [0, 100000]"),
        (["--burst-cycles", "5"], "both --burst-cycles and --burst-rate-hz"),
        (["--c-shear", "5000"], "bulk modulus"),
        (["--burst-cycles", "50000", "--burst-rate-hz", "5000"], "duty"),
    ],
)
def test_force_refuses_bad_input_in_one_line(args, message):
    done = helixlab("force", *args)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr


def test_simulate_reports_its_contract_keys():
    out = run_json(
        "simulate", "--pitch-mm", "1", "--amplitude-mm", "0.4", "--filament-diameter-mm", "0.2",
        "--turns", "4", "--viscosity-pa-s", "1", "--field-mt", "5", "--frequency-hz", "10",
        "--moment-am2", "6e-4", "--moment-angle-deg", "30", "--rotations", "6", "--no-gravity",
    )  # fmt: skip
    for key in (
        "mason_number", "advance_per_rotation_mm", "wobble_deg", "mean_velocity_mm_s",
        "path_radius_mm", "stepped_out", "real_time_factor",
    ):  # fmt: skip
        assert key in out
    assert out["mason_number"] == pytest.approx(0.414, abs=0.001)
    assert out["stepped_out"] is False
    assert out["mean_velocity_mm_s"][0] == pytest.approx(10 * out["advance_per_rotation_mm"])
    assert out["real_time_factor"] > 0


def test_simulate_writes_the_trajectory(tmp_path):
    path = tmp_path / "run.csv"
    out = run_json(
        "simulate", "--rotations", "2", "--channel-diameter-mm", "3", "--acoustic",
        "650", "--burst-cycles", "5", "--burst-rate-hz", "5000", "--out-csv", str(path),
    )  # fmt: skip
    rows = path.read_text().splitlines()
    assert rows[0].startswith("time_s,x_mm,y_mm,z_mm")
    assert len(rows) == 1 + 1 + 100  # header, start, 2 rotations of 50 steps
    last = [float(v) for v in rows[-1].split(",")]
    assert last[1:4] == pytest.approx(out["final_position_mm"], abs=1e-6)


def test_simulate_refuses_swirl_without_a_channel():
    done = helixlab("simulate", "--swirl-rad-s", "3")
    assert done.returncode == 2
    assert "need a channel" in done.stderr


# Each benchmark group's keys, checked by running the group alone (`helixlab bench --quick
# --only`): the groups are independent, so the suite runs them side by side.
BENCH_KEYS = {
    "twin": ("twin_real_time_factor", "force_eval_us", "force_speedup_vs_osaft"),
    "loop": (
        "vision_tracked_ms_per_frame_largest_swimmer",
        # the thesis rig at the camera's rates, recording
        *(f"recording_mb_per_s_{rate}" for rate in ("30fps", "75fps", "143fps")),
        *(f"frames_dropped_{rate}" for rate in ("30fps", "75fps", "143fps")),
    ),
    "coils": (
        "coil_writer_woke_late_ms_max_143fps_own_process",
        "served_coil_stream_held_143fps_grpc",
        "default_frame_to_coil_frames_143fps",
    ),
    "server": ("server_engine_fps_no_clients", "server_ws_messages_per_client_s"),
    "panel": ("panel_fps", "server_engine_fps_ratio_3_panels"),
    "supervisor": (
        "supervisor_outputs_off_ms",
        "sigterm_outputs_off_ms",
        "estop_latency_ms",
        "time_to_safe_ms_host_freeze_amplifiers",
        "time_to_safe_ms_host_freeze_transducer",
        *(f"time_to_safe_ms_{who}_freeze" for who in ("rig", "streamer", "supervisor")),
    ),
    "processes": (  # the served system: its processes, with clients connected
        "served_frames_lost_pct_143fps_3_ws_panels",
        "served_frames_lost_pct_143fps_chromium_panel",
        "served_engine_fps_ratio_30fps_3_chromium_panels",
        "rig_heartbeat_max_gap_ms_operator_flow_default",
        "rig_heartbeat_max_gap_ms_operator_flow_thesis",
        "api_restart_s",
        "rig_heartbeat_max_gap_ms_20_maximal_campaigns_thesis",
    ),
    "after-the-run": ("report_s_1_min_run", "sweep_points_per_minute_2_workers"),
}


def test_the_bench_groups_are_those_the_suite_checks():
    from app.bench.suite import GROUPS

    assert list(GROUPS) == list(BENCH_KEYS)
    done = helixlab("bench", "--only", "twin,nonsense")
    assert done.returncode == 2
    assert "no benchmark group nonsense" in done.stderr


SERVED_BENCH_GROUPS = ("coils", "server", "panel", "supervisor", "processes")  # wall clock


@pytest.mark.parametrize(
    "group",
    [
        pytest.param(group, marks=REALTIME) if group in SERVED_BENCH_GROUPS else group
        for group in BENCH_KEYS
    ],
)
def test_bench_prints_the_measured_keys(group):
    out = run_json("bench", "--quick", "--only", group)
    assert set(BENCH_KEYS[group]) <= set(out), sorted(set(BENCH_KEYS[group]) - set(out))
    if group == "twin":
        assert all(out[k] > 0 for k in BENCH_KEYS["twin"])
        # Both implementations computed the same force, so the ratio compares like with like.
        assert out["force_relative_difference_vs_osaft"] < 1e-6
    if group == "loop":
        assert all(out[f"recording_mb_per_s_{r}"] > 0 for r in ("30fps", "75fps", "143fps"))
        assert all(isinstance(out[f"frames_dropped_{r}"], int) for r in ("30fps", "143fps"))
    if group == "coils":
        assert out["default_frame_to_coil_frames_143fps"] < 2.0  # the default stream, 143 fps


def test_a_command_imports_its_own_module_only():
    """`helixlab serve` (the supervisor) and `helixlab estop` start without the twin, the
    vision or the reports; the commands a lone parser knows are those of the whole one."""
    from app.cli import COMMANDS, build_parser

    subcommands = next(a for a in build_parser()._actions if a.dest == "command")
    assert list(subcommands.choices) == list(COMMANDS)  # type: ignore[attr-defined]
    probe = (
        "import sys; from app.cli import build_parser; build_parser('serve'); "
        "build_parser('estop'); "
        "heavy = {'app.rig', 'simulators.twin.twin', 'matplotlib', 'app.loop.engine'}; "
        "print(sorted(heavy & set(sys.modules)), file=sys.stderr)"
    )
    done = subprocess.run(
        [str(HELIXLAB.parent / "python"), "-c", probe], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip() == "[]"


def test_simulate_takes_the_thesis_swirl_and_the_acoustic_shorthand():
    from app.cli import build_parser
    from app.cli.simulate import swirl_rad_s

    parser = build_parser()
    args = parser.parse_args(["simulate", "--swirl", str(math.pi / 10), "--frequency-hz", "-10"])
    assert swirl_rad_s(args) == pytest.approx(math.pi)  # = ω/20, the thesis' ratio
    assert parser.parse_args(["simulate", "--acoustic", "650"]).acoustic_pressure_kpa == 650.0
    with pytest.raises(SystemExit):
        parser.parse_args(["simulate", "--swirl", "0.3", "--swirl-rad-s", "3"])


@REALTIME  # a simulated instrument served on the wall clock
def test_sim_instrument_serves_a_33220a_until_interrupted():
    import re
    import signal
    import socket as sockets

    from drivers.agilent33220a import Agilent33220A

    server = subprocess.Popen(
        [str(HELIXLAB), "sim-instrument", "33220a", "--port", "0"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        banner = server.stderr.readline()
        resource = re.search(r"TCPIP0::\S+::SOCKET", banner).group(0)
        generator = Agilent33220A(resource)
        assert "33220A" in generator.open()
        generator.close()
    finally:
        server.send_signal(signal.SIGINT)
        assert server.wait(timeout=10) == 0
    with sockets.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        done = helixlab("sim-instrument", "33220a", "--port", str(busy.getsockname()[1]))
    assert done.returncode == 2
    assert "cannot listen" in done.stderr


@REALTIME  # a simulated instrument served on the wall clock
def test_sim_instrument_serves_a_daqmx_device_to_any_nidaqmx_program():
    import re
    import signal

    from drivers.nidaq import grpc_task_factory

    server = subprocess.Popen(
        [str(HELIXLAB), "sim-instrument", "daqmx", "--port", "0", "--model", "PCI-6259"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        banner = server.stderr.readline()
        address = re.search(r"at (127\.0\.0\.1:\d+)", banner).group(1)
        factory, close_channel = grpc_task_factory(address)
        task = factory()
        task.ao_channels.add_ao_voltage_chan("Dev1/ao0:3")  # a 6259 has four
        task.write([1.0, 2.0, 3.0, 4.0], auto_start=True)
        assert task.devices[0].product_type == "PCI-6259"
        task.close()
        close_channel()
    finally:
        server.send_signal(signal.SIGINT)
        assert server.wait(timeout=10) == 0


def test_check_rig_brings_the_simulated_rig_up_and_down():
    out = run_json("check-rig", "--json")
    assert out["failed"] is False
    found = {(f["instrument"], f["item"]): f for f in out["findings"]}
    assert {f["verdict"] for f in out["findings"]} == {"pass"}
    assert found["coils", "latency (ms)"]["value"] == pytest.approx(32.0)  # lead 30 + chunk 2
    assert found["generator", "output"]["value"] == "off"
    assert found["generator", "error queue"]["value"] == []
    assert found["camera", "frame"]["value"]["shape_px"] == [740, 576]
    assert 200 < found["camera", "frame"]["value"]["mean_grey"] < 240  # white plexiglass


def test_check_rig_reports_the_cards_fifo_its_divider_and_its_watchdog(tmp_path):
    """The simulated NI device, through the real driver: 30 kHz is not a divisor of its 100 MHz
    timebase (a warning, not a failure), the FIFO is the card's, the watchdog is armed, and the
    card cannot zero its outputs by itself (said, a warning)."""
    config = tmp_path / "rig.toml"
    config.write_text(
        '[coils]\nsimulated = true\nbackend = "daqmx-grpc"\nenable_line = "port0/line0"\n'
        "[daq]\nrate_hz = 30000\n"
    )
    out = run_json("check-rig", "--json", "--config", str(config))
    found = {(f["instrument"], f["item"]): f for f in out["findings"]}
    assert out["failed"] is False
    rate = found["coils", "sample rate (Hz)"]
    assert (rate["verdict"], rate["value"]) == ("warn", pytest.approx(100e6 / 3333))
    assert found["coils", "buffers (samples per channel)"]["value"]["onboard_fifo"] == 8191 // 3
    assert found["coils", "Enable line"]["verdict"] == "pass"
    assert "watchdog timer drops it" in found["coils", "Enable line"]["reason"]
    for item in ("AO idle output", "AO watchdog expiration states"):  # a PCIe-6738 has neither
        assert found["coils", item]["verdict"] == "warn"
        assert "Enable low is what disables the amplifiers" in found["coils", item]["reason"]


def test_check_rig_says_why_real_hardware_did_not_come_up():
    """The lab's example on this machine: no NI driver, no USB generator, no camera (pylon's
    emulator, which the camera tests switch on for the whole session, left off)."""
    no_emulator = {k: v for k, v in os.environ.items() if k != "PYLON_CAMEMU"}
    lab_example = Path(__file__).parents[2] / "presets" / "rigs" / "lab.example.toml"
    done = helixlab("check-rig", "--config", str(lab_example), env=no_emulator)
    assert done.returncode == 1
    assert "FAIL  rig: assembly" in done.stdout
    # then each real instrument by itself: every problem said, not only the first
    assert "FAIL  coils: read\n      NI-DAQmx is not installed" in done.stdout  # no NI driver here
    assert "FAIL  generator: read\n      cannot reach the 33220A at USB0::" in done.stdout
    assert "FAIL  camera: read\n      no Basler camera (found: none)" in done.stdout
    assert "Traceback" not in done.stdout + done.stderr


@pytest.mark.parametrize(
    "arguments",
    [
        ["force", "--pitch-um", "inf"],
        ["force", "--turns", "1e9"],
        ["force", "--pressure-kpa", "1e308"],
        ["simulate", "--rotations", "inf"],
        ["simulate", "--rotations", "1e12"],
        ["simulate", "--field-mt", "1e30"],
        ["simulate", "--time-step-ms", "1e-9"],
        ["simulate", "--acoustic-pressure-kpa", "nan"],
        ["track", "video.avi", "--out", "x.csv", "--mm-per-px", "-0.0317"],
        ["track", "video.avi", "--out", "x.csv", "--mm-per-px", "0"],
        ["track", "video.avi", "--out", "x.csv", "--mm-per-px", "nan"],
        ["serve", "--port", "70000"],
        ["simulate", "--out-csv", "/proc/no/such/folder/out.csv"],
    ],
)
def test_a_flag_out_of_its_range_is_one_line_and_exit_2(arguments):
    done = helixlab(*arguments)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert re.search(r"outside|not a|cannot write", done.stderr), done.stderr


def test_serve_refuses_a_data_directory_it_cannot_use_before_starting(tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("")
    done = helixlab("serve", "--data-dir", str(a_file))
    assert done.returncode == 2
    assert "is a file" in done.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        done = helixlab(
            "serve", "--data-dir", str(tmp_path / "d"), "--port", str(busy.getsockname()[1])
        )
    assert done.returncode == 2
    assert "cannot listen" in done.stderr


def test_a_campaign_file_nested_beyond_reason_is_refused(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    done = helixlab("campaign", "run", str(path), "--sim", "--virtual-time")
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
