"""`helixlab simulate`: one swimmer in the rotating field of the coils, summarised.

The field B = B0 [0, sin ωt, cos ωt] rotates about the channel axis x, B0 at the coils' centre,
where the swimmer starts with its axis along +x (head up). A negative frequency reverses the
rotation (pusher ↔ puller). The fluid is unbounded unless a channel is given. The summary is
taken over the second half of the run. Defaults: the lab's 3-D printed swimmer in glycerol at
10 Hz and 5 mT.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.cli.force import burst
from app.cli.output import note, print_json
from app.cli.ranges import count, quantity, writable_file
from simulators.twin.acoustics import AcousticField
from simulators.twin.channel import Channel
from simulators.twin.coils import CoilSet, rotating_field_currents
from simulators.twin.geometry import Head, Helix, Swimmer
from simulators.twin.materials import FLUIDS, SOLIDS, fluid, solid
from simulators.twin.observables import mason_number, summarize, wobble_angle_rad
from simulators.twin.presets import PRINTED_HEAD, PRINTED_HELIX, PRINTED_MOMENT_AM2
from simulators.twin.twin import Trajectory, Twin, TwinConfig

MM = 1e-3


def register(commands: Any) -> None:
    p = commands.add_parser(
        "simulate",
        help="simulate a swimmer in the rotating field and summarise its motion",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    h = PRINTED_HELIX
    p.add_argument("--pitch-mm", type=quantity(0, 100, above=True), default=h.pitch_m / MM)
    p.add_argument("--amplitude-mm", type=quantity(0, 100, above=True), default=h.amplitude_m / MM)
    p.add_argument(
        "--filament-diameter-mm",
        type=quantity(0, 100, above=True),
        default=h.filament_diameter_m / MM,
    )
    p.add_argument("--turns", type=quantity(0.1, 1000), default=h.turns)
    p.add_argument("--handedness", choices=("right", "left"), default="right")
    p.add_argument("--tail-material", choices=sorted(SOLIDS), default="resin")
    p.add_argument("--head", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument(
        "--head-diameter-mm",
        type=quantity(0, 100, above=True),
        default=PRINTED_HEAD.diameter_m / MM,
    )
    p.add_argument(
        "--head-length-mm", type=quantity(0, 100, above=True), default=PRINTED_HEAD.length_m / MM
    )
    p.add_argument("--head-material", choices=sorted(SOLIDS), default="ndfeb")
    p.add_argument("--fluid", choices=sorted(FLUIDS), default="glycerol")
    p.add_argument("--viscosity-pa-s", type=quantity(1e-6, 1e3), help="default: the fluid's own")
    p.add_argument(
        "--field-mt", type=quantity(0, 1000), default=5.0, help="B0 at the coils' centre, mT"
    )
    p.add_argument(
        "--frequency-hz",
        type=quantity(-1000, 1000),
        default=10.0,
        help="field rotation; sign = sense",
    )
    p.add_argument("--uniform-field", action="store_true", help="ideal coils instead of the map")
    p.add_argument("--moment-am2", type=quantity(0, 1), default=PRINTED_MOMENT_AM2)
    p.add_argument(
        "--moment-angle-deg",
        type=quantity(-360, 360),
        default=0.0,
        help="direction of m in the cross-section, from the radial line at mid-length",
    )
    p.add_argument(
        "--rotations",
        type=quantity(0, 1e5, above=True),
        default=20.0,
        help="field rotations to simulate",
    )
    p.add_argument("--gravity", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument(
        "--acoustic-pressure-kpa",
        "--acoustic",
        dest="acoustic_pressure_kpa",
        type=quantity(0, 1e5),
        default=0.0,
        help="transducer on with this p_a (kPa); 0 = off",
    )
    p.add_argument("--acoustic-frequency-mhz", type=quantity(1e-3, 100), default=3.5)
    p.add_argument("--acoustic-wave", choices=("standing", "travelling"), default="standing")
    p.add_argument("--burst-cycles", type=count(1, 10**6))
    p.add_argument("--burst-rate-hz", type=quantity(0, 1e7, above=True))
    p.add_argument(
        "--channel-diameter-mm", type=quantity(0, 1000, above=True), help="default: unbounded fluid"
    )
    swirl = p.add_mutually_exclusive_group()
    swirl.add_argument(
        "--swirl",
        type=quantity(-100, 100),
        help="forced-vortex swirl Γ as in the thesis, per field rotation of 2π (it used π/10)",
    )
    swirl.add_argument(
        "--swirl-rad-s", type=quantity(-1e4, 1e4), help="forced-vortex swirl Γ in rad/s"
    )
    p.add_argument(
        "--poiseuille-mm-s", type=quantity(-1e4, 1e4), default=0.0, help="axial flow on the axis"
    )
    p.add_argument("--drag-model", choices=("gray-hancock", "lighthill"), default="gray-hancock")
    p.add_argument(
        "--time-step-ms", type=quantity(1e-3, 100), default=2.0, help="largest integrator step"
    )
    p.add_argument(
        "--temperature-k", type=quantity(0, 1000), default=293.15, help="Brownian motion; 0 = off"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out-csv", type=writable_file, help="write the trajectory here")
    p.set_defaults(handler=run)


def swimmer_from(args: argparse.Namespace) -> Swimmer:
    helix = Helix(
        pitch_m=args.pitch_mm * MM,
        amplitude_m=args.amplitude_mm * MM,
        filament_diameter_m=args.filament_diameter_mm * MM,
        turns=args.turns,
        handedness=args.handedness,
    )
    head = Head(args.head_diameter_mm * MM, args.head_length_mm * MM) if args.head else None
    return Swimmer(
        helix=helix,
        head=head,
        tail_material=solid(args.tail_material),
        head_material=solid(args.head_material),
        moment_am2=args.moment_am2,
        moment_angle_rad=math.radians(args.moment_angle_deg),
    )


def swirl_rad_s(args: argparse.Namespace) -> float:
    """The thesis' Γ is dimensionless against a field rotation of 2π: Γ [rad/s] = Γ × |f|."""
    if args.swirl is not None:
        return float(args.swirl * abs(args.frequency_hz))
    return 0.0 if args.swirl_rad_s is None else float(args.swirl_rad_s)


def channel_from(args: argparse.Namespace) -> Channel | None:
    if args.channel_diameter_mm is None:
        if swirl_rad_s(args) or args.poiseuille_mm_s:
            raise ValueError("swirl and Poiseuille flow need a channel (--channel-diameter-mm)")
        return None
    return Channel(
        radius_m=0.5 * args.channel_diameter_mm * MM,
        swirl_rad_s=swirl_rad_s(args),
        poiseuille_max_m_s=args.poiseuille_mm_s * MM,
    )


def write_csv(path: Path, trajectory: Trajectory) -> None:
    wobble = np.degrees(wobble_angle_rad(trajectory.orientation))
    with path.open("w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["time_s", "x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz", "wobble_deg"])
        for t, r, q, w in zip(
            trajectory.time_s,
            trajectory.position_m / MM,
            trajectory.orientation,
            wobble,
            strict=True,
        ):
            out.writerow(
                [f"{t:.6f}", *(f"{v:.6f}" for v in r), *(f"{v:.9f}" for v in q), f"{w:.4f}"]
            )


def run(args: argparse.Namespace) -> int:
    if args.frequency_hz == 0 or args.rotations <= 0 or args.field_mt <= 0:
        raise ValueError("need a non-zero --frequency-hz, positive --rotations and --field-mt")
    swimmer = swimmer_from(args)
    medium = fluid(args.fluid)
    if args.viscosity_pa_s is not None:
        medium = medium.with_viscosity(args.viscosity_pa_s)
    config = TwinConfig(
        swimmer=swimmer,
        fluid=medium,
        coils=CoilSet(uniform=args.uniform_field),
        channel=channel_from(args),
        gravity=args.gravity,
        drag_model=args.drag_model,
        time_step_s=args.time_step_ms * MM,
        temperature_k=args.temperature_k,
    )
    twin = Twin(config, seed=args.seed)
    field_t = args.field_mt * MM
    twin.set_coil_currents(rotating_field_currents(config.coils, field_t, args.frequency_hz))
    if args.acoustic_pressure_kpa > 0:
        twin.set_acoustic(
            AcousticField(
                frequency_hz=args.acoustic_frequency_mhz * 1e6,
                pressure_amplitude_pa=args.acoustic_pressure_kpa * 1e3,
                wave=args.acoustic_wave,
                burst=burst(args),
            )
        )
    duration_s = args.rotations / abs(args.frequency_hz)
    note("loading the twin's kernels (the first run ever compiles them, about 20 s)")
    twin.warm_up()
    started = time.perf_counter()
    trajectory = twin.record(duration_s)
    wall_s = time.perf_counter() - started
    summary = summarize(trajectory, swimmer.moment_body_am2, args.frequency_hz)
    if args.out_csv is not None:
        write_csv(args.out_csv, trajectory)
    print_json(
        {
            "mason_number": mason_number(
                swimmer.helix, medium.viscosity_pa_s, args.frequency_hz, swimmer.moment_am2, field_t
            ),
            "advance_per_rotation_mm": summary.advance_per_rotation_m / MM,
            "wobble_deg": summary.wobble_deg,
            "mean_velocity_mm_s": summary.mean_velocity_m_s / MM,
            "path_radius_mm": summary.path_radius_m / MM,
            "stepped_out": summary.stepped_out,
            "spin_to_field_turns": summary.spin_turns / summary.field_turns,
            "real_time_factor": duration_s / wall_s,
            "simulated_s": duration_s,
            "final_position_mm": trajectory.position_m[-1] / MM,
            "wall_blocked_steps": trajectory.wall_blocked_steps,
        }
    )
    return 0
