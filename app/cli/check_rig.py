"""`helixlab check-rig`: assemble the rig from a configuration, report what each instrument
accepted, grab one frame, and close (outputs off). For bringing up real hardware.

Without --config it checks the simulated rig.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.output import print_json
from app.config import load_config
from app.rig import assemble
from drivers.base import InstrumentError


def register(commands: Any) -> None:
    p = commands.add_parser(
        "check-rig", help="open every instrument once and report", description=__doc__
    )
    p.add_argument("--config", type=Path, help="the rig's TOML file (default: the simulated rig)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    try:
        rig = assemble(config)
    except InstrumentError as error:
        raise ValueError(f"the rig did not come up: {error}") from error
    with rig:
        generator = rig.generator.read_settings()
        frame = rig.camera.grab(timeout_s=2.0)
        limits = rig.coils.limits
        print_json(
            {
                "coils": {
                    "simulated": config.coils.simulated,
                    "update_latency_s": rig.coils.update_latency_s,
                    "current_limit_a": limits.current_limit_a,
                    "field_max_mt": limits.field_max_t * 1e3,
                },
                "generator": {
                    "simulated": config.generator.simulated,
                    "frequency_hz": generator.frequency_hz,
                    "amplitude_vpp": generator.amplitude_vpp,
                    "output_on": generator.output_on,
                },
                "camera": {
                    "backend": config.camera.backend,
                    "frame_number": frame.number,
                    "frame_shape_px": frame.image.shape,
                    "mean_grey": float(frame.image.mean()),
                },
                "transducer": config.transducer.profile,
            }
        )
    return 0
