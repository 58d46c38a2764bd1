"""Reference swimmers and the lab's rig, from `shared/reference/rig-parameters.md`."""

from __future__ import annotations

from simulators.twin.geometry import Head, Helix, Swimmer
from simulators.twin.materials import solid

# The 3-D printed swimmer of the control experiments: 4 mm tail of 1 mm pitch, 0.2 mm filament,
# 0.8 mm helix diameter; 0.8 × 1.5 mm head with a radially magnetised magnet, m ≈ 6e-4 A·m².
PRINTED_HELIX = Helix(pitch_m=1.0e-3, amplitude_m=0.4e-3, filament_diameter_m=0.2e-3, turns=4.0)
PRINTED_HEAD = Head(diameter_m=0.8e-3, length_m=1.5e-3)
PRINTED_MOMENT_AM2 = 6.0e-4

# The thesis' acoustic simulation helix: λ 370 µm, 3 turns, d 80 µm, D 500 µm, nickel.
ACOUSTIC_HELIX = Helix(pitch_m=370e-6, amplitude_m=250e-6, filament_diameter_m=80e-6, turns=3.0)


def printed_swimmer(moment_angle_rad: float = 0.0) -> Swimmer:
    return Swimmer(
        helix=PRINTED_HELIX,
        head=PRINTED_HEAD,
        tail_material=solid("resin"),
        head_material=solid("ndfeb"),
        moment_am2=PRINTED_MOMENT_AM2,
        moment_angle_rad=moment_angle_rad,
    )
