"""`helixlab force`: acoustic radiation force and torque on a helix (chain of spheres).

The helix axis lies along x with its axial midpoint at x = x_c (default: the helix spans
x from −N·P to 0, just below the transducer face and the standing wave's pressure antinode).
`--spin-deg` turns the helix about its own axis, then `--tilt-deg` tilts the axis towards +y
(a rotation about z). The torque is about the helix's centre of mass.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from typing import Any

import numpy as np

from app.cli.output import print_json
from app.cli.ranges import count, quantity
from simulators.twin.acoustics import AcousticField, Burst, radiation_force_function
from simulators.twin.chain import acoustic_load, helix_chain
from simulators.twin.geometry import Helix
from simulators.twin.materials import FLUIDS, SOLIDS, ElasticSolid, fluid, solid
from simulators.twin.presets import ACOUSTIC_HELIX
from simulators.twin.scattering import contrast_factor, wavenumber_1_m

UM = 1e-6


def register(commands: Any) -> None:
    p = commands.add_parser(
        "force",
        help="acoustic radiation force and torque on a helix",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    h = ACOUSTIC_HELIX
    p.add_argument("--pitch-um", type=quantity(1, 1e5, above=True), default=h.pitch_m / UM)
    p.add_argument("--turns", type=quantity(0.1, 1000), default=h.turns)
    p.add_argument(
        "--filament-diameter-um",
        type=quantity(1, 1e4, above=True),
        default=h.filament_diameter_m / UM,
    )
    p.add_argument(
        "--helix-diameter-um", type=quantity(1, 1e5, above=True), default=h.diameter_m / UM
    )
    p.add_argument("--handedness", choices=("right", "left"), default="right")
    p.add_argument("--material", choices=sorted(SOLIDS), default="nickel")
    p.add_argument(
        "--density", type=quantity(1, 1e5), help="override the material's density, kg/m³"
    )
    p.add_argument(
        "--c-long", type=quantity(1, 2e4), help="override its longitudinal wave speed, m/s"
    )
    p.add_argument("--c-shear", type=quantity(0, 2e4), help="override its shear wave speed, m/s")
    p.add_argument("--fluid", choices=sorted(FLUIDS), default="water")
    p.add_argument(
        "--viscosity-pa-s", type=quantity(1e-6, 1e3), help="override the fluid's viscosity"
    )
    p.add_argument("--pressure-kpa", type=quantity(0, 1e5), default=100.0, help="p_a, kPa")
    p.add_argument("--frequency-mhz", type=quantity(1e-3, 100), default=3.5)
    p.add_argument("--wave", choices=("standing", "travelling"), default="standing")
    p.add_argument("--burst-cycles", type=count(1, 10**6), help="burst mode: cycles per burst")
    p.add_argument(
        "--burst-rate-hz", type=quantity(0, 1e7, above=True), help="burst mode: bursts per second"
    )
    p.add_argument(
        "--spheres", type=count(1, 10_000), help="N_sph (default: one per filament diameter, ≥ 21)"
    )
    p.add_argument(
        "--center-um", type=quantity(-1e6, 1e6), help="x_c, the helix's axial midpoint, µm"
    )
    p.add_argument("--tilt-deg", type=quantity(-360, 360), default=0.0)
    p.add_argument("--spin-deg", type=quantity(-360, 360), default=0.0)
    p.set_defaults(handler=run)


def chosen_material(args: argparse.Namespace) -> ElasticSolid:
    base = solid(args.material)
    overrides = {
        name: value
        for name, value in (
            ("density_kg_m3", args.density),
            ("c_long_m_s", args.c_long),
            ("c_shear_m_s", args.c_shear),
        )
        if value is not None
    }
    if not overrides:
        return base
    return replace(base, name=f"{base.name} (modified)", **overrides)


def burst(args: argparse.Namespace) -> Burst | None:
    if args.burst_cycles is None and args.burst_rate_hz is None:
        return None
    if args.burst_cycles is None or args.burst_rate_hz is None:
        raise ValueError("burst mode needs both --burst-cycles and --burst-rate-hz")
    return Burst(args.burst_cycles, args.burst_rate_hz)


def _rotation(tilt_rad: float, spin_rad: float) -> np.ndarray:
    c, s = math.cos(spin_rad), math.sin(spin_rad)
    spin = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    tilt = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rotation: np.ndarray = tilt @ spin
    return rotation


def run(args: argparse.Namespace) -> int:
    helix = Helix(
        pitch_m=args.pitch_um * UM,
        amplitude_m=0.5 * args.helix_diameter_um * UM,
        filament_diameter_m=args.filament_diameter_um * UM,
        turns=args.turns,
        handedness=args.handedness,
    )
    material = chosen_material(args)
    medium = fluid(args.fluid)
    if args.viscosity_pa_s is not None:
        medium = medium.with_viscosity(args.viscosity_pa_s)
    field = AcousticField(
        frequency_hz=args.frequency_mhz * 1e6,
        pressure_amplitude_pa=args.pressure_kpa * 1e3,
        wave=args.wave,
        burst=burst(args),
    )
    chain = helix_chain(helix, material, args.spheres)
    com = helix.centroid_m
    load = acoustic_load([chain], medium, field, com)

    rotation = _rotation(math.radians(args.tilt_deg), math.radians(args.spin_deg))
    centre_x = -0.5 * helix.axial_length_m if args.center_um is None else args.center_um * UM
    midpoint = np.array([0.5 * helix.axial_length_m, 0.0, 0.0])
    com_lab = np.array([centre_x, 0.0, 0.0]) + rotation @ (com - midpoint)
    force, torque = load.force_torque(com_lab, rotation)

    k = wavenumber_1_m(medium, field.frequency_hz)
    print_json(
        {
            "force_n": force,
            "torque_n_m": torque,
            "spheres": chain.count,
            "sphere_radius_m": chain.radius_m,
            "contrast_factor": contrast_factor(material, medium),
            "ka": k * chain.radius_m,
            "radiation_force_function": radiation_force_function(
                chain.radius_m, field.frequency_hz, material, medium, field.wave
            ),
            "wave": field.wave,
            "duty": field.duty,
            "energy_density_j_m3": field.energy_density_j_m3(medium),
            "attenuation_np_m": load.attenuation_np_m,
            "wavelength_m": 2.0 * math.pi / k,
            "centre_of_mass_m": com_lab,
            "material": {
                "name": material.name,
                "density_kg_m3": material.density_kg_m3,
                "c_long_m_s": material.c_long_m_s,
                "c_shear_m_s": material.c_shear_m_s,
                "compressibility_1_pa": material.compressibility_1_pa,
            },
            "fluid": {
                "name": medium.name,
                "density_kg_m3": medium.density_kg_m3,
                "sound_speed_m_s": medium.sound_speed_m_s,
                "viscosity_pa_s": medium.viscosity_pa_s,
            },
        }
    )
    return 0
