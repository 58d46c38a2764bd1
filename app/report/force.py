"""The acoustic force, measured and predicted, for the configured swimmer, fluid and transducer.

Measured: the field holds the swimmer's rotation rate, so an added axial force F changes its
velocity by Δv = F / R_xx, R the translational block of the twin's resistance matrix (with the
rotation held, not free: 3 % apart for the printed swimmer). Predicted: the twin's chain of
spheres in the field the configured chain makes (generator → RF gain → transducer's kPa per
volt, the wave, the burst's duty: `app.rig.acoustic_chain`, as the simulated rig has it), at
the swimmer's positions in the window. The camera sees the silhouette's centroid, not the
centre of mass: their offset along the axis is measured on the twin's own rendering of the
configured swimmer, head up, averaged over its turn.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from app.config import AcousticConfig, RigConfig
from app.loop.vision import estimate
from app.rig import acoustic_chain, camera_layout, twin_config, vision_settings
from simulators.camera import SimulatedCamera
from simulators.renderer import RenderStyle
from simulators.twin.acoustics import AcousticField, Burst
from simulators.twin.twin import Twin, axis_angle_quaternion, swimmer_mobility

MM = 1e-3
ROLLS = 8  # the silhouette's centroid averaged over this many angles of a turn


def axial_resistance_n_s_m(config: RigConfig) -> float:
    """R_xx: axial force per axial velocity with the rotation held by the field."""
    return _axial_resistance_n_s_m(config.model_dump_json())


# A report asks for these once per ACOUSTIC window, of one configuration: the swimmer's
# hydrodynamics (numerical integrals) took 0.1 s a window, 60 s of a 10-hour run's report.
@lru_cache(maxsize=8)
def _axial_resistance_n_s_m(config_json: str) -> float:
    resistance = np.linalg.inv(
        swimmer_mobility(twin_config(RigConfig.model_validate_json(config_json)))
    )
    return float(1.0 / np.linalg.inv(resistance[:3, :3])[0, 0])


@lru_cache(maxsize=8)
def _twin(config_json: str) -> Twin:
    """The configured swimmer at rest, for its acoustic load (which does not move it)."""
    return Twin(twin_config(RigConfig.model_validate_json(config_json)))


def acoustic_field(config: RigConfig, acoustic: AcousticConfig) -> AcousticField:
    """The field this generator setting makes in the configured rig (the chain the simulated
    rig uses: the RF amplifier saturating where it does, the transducer's kPa per volt)."""
    burst = None if acoustic.burst is None else Burst(acoustic.burst.cycles, acoustic.burst.rate_hz)
    return acoustic_chain(config).field_at(acoustic.amplitude_vpp, acoustic.frequency_hz, burst)


@lru_cache(maxsize=8)
def _visible_offset_mm(config_json: str) -> float:
    config = RigConfig.model_validate_json(config_json)
    layout, settings = camera_layout(config), vision_settings(config)
    centre = np.array(config.coils.centre_mm) * MM
    offsets = []
    for k in range(ROLLS):
        roll = axis_angle_quaternion(np.array([1.0, 0.0, 0.0]), 2 * math.pi * k / ROLLS)
        twin = Twin(twin_config(config), position_m=centre, orientation=roll)
        camera = SimulatedCamera(
            twin, layout, RenderStyle(noise_sigma=0.0), fps=1e6, exposure_us=0.5
        )
        camera.open()
        seen = estimate(camera.grab(), settings)
        if seen.x_mm is not None:
            offsets.append(seen.x_mm - twin.state.position_m[0] / MM)
    if not offsets:
        raise ValueError("the configured swimmer is not found in its own rendering")
    return float(np.mean(offsets))


def visible_offset_mm(config: RigConfig) -> float:
    """x of the silhouette's centroid minus x of the centre of mass, head up."""
    return _visible_offset_mm(config.model_dump_json())


def predicted_force_n(
    config: RigConfig, acoustic: AcousticConfig, centroid_x_mm: NDArray[np.float64]
) -> float:
    """The chain-of-spheres axial force, time-averaged over the burst, at each seen position
    (the silhouette's centroid) of the window, averaged."""
    load = _twin(config.model_dump_json()).acoustic_load(acoustic_field(config, acoustic))
    com_x_m = (centroid_x_mm[np.isfinite(centroid_x_mm)] - visible_offset_mm(config)) * MM
    if not len(com_x_m):
        raise ValueError("no tracked position in the window")
    upright = np.eye(3)
    forces = [load.force_torque(np.array([x, 0.0, 0.0]), upright)[0][0] for x in com_x_m]
    return float(np.mean(forces))
