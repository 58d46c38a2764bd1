"""Elastic solids and fluids, described the way the acoustics needs them.

A solid is given by density and its longitudinal and shear wave speeds; everything else
(compressibility, Lamé constants, Young's modulus, Poisson's ratio) is derived from them,
so there is one source of truth per material. Values from the thesis' Table 4.2 where it has
them; the others are typical handbook values, good to about 10 %.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


def _require_positive(**values: float) -> None:
    for name, value in values.items():
        if not value > 0:
            raise ValueError(f"{name} must be positive, got {value!r}")


@dataclass(frozen=True)
class ElasticSolid:
    name: str
    density_kg_m3: float
    c_long_m_s: float
    c_shear_m_s: float

    def __post_init__(self) -> None:
        _require_positive(
            density_kg_m3=self.density_kg_m3,
            c_long_m_s=self.c_long_m_s,
            c_shear_m_s=self.c_shear_m_s,
        )
        if self.c_long_m_s**2 <= 4.0 * self.c_shear_m_s**2 / 3.0:
            raise ValueError(
                f"{self.name}: c_long² must exceed 4/3·c_shear² (positive bulk modulus), got "
                f"c_long={self.c_long_m_s} m/s, c_shear={self.c_shear_m_s} m/s"
            )

    @property
    def shear_modulus_pa(self) -> float:
        return self.density_kg_m3 * self.c_shear_m_s**2

    @property
    def lame_lambda_pa(self) -> float:
        return self.density_kg_m3 * (self.c_long_m_s**2 - 2.0 * self.c_shear_m_s**2)

    @property
    def compressibility_1_pa(self) -> float:
        """κ_s = 1 / (ρ (c_L² − 4 c_T²/3)), the inverse bulk modulus."""
        return 1.0 / (self.density_kg_m3 * (self.c_long_m_s**2 - 4.0 * self.c_shear_m_s**2 / 3.0))

    @property
    def youngs_modulus_pa(self) -> float:
        lam, mu = self.lame_lambda_pa, self.shear_modulus_pa
        return mu * (3.0 * lam + 2.0 * mu) / (lam + mu)

    @property
    def poisson_ratio(self) -> float:
        lam, mu = self.lame_lambda_pa, self.shear_modulus_pa
        return lam / (2.0 * (lam + mu))


@dataclass(frozen=True)
class Fluid:
    """A Newtonian fluid at `temperature_c`. Its viscosity changes by the fraction
    `viscosity_change_per_c` for each degree warmer, compounding (glycerol: −8.2 % per °C near
    23 °C), the only property here that changes enough across a lab's day to matter."""

    name: str
    density_kg_m3: float
    sound_speed_m_s: float
    viscosity_pa_s: float
    temperature_c: float = 25.0
    viscosity_change_per_c: float = 0.0

    def __post_init__(self) -> None:
        _require_positive(
            density_kg_m3=self.density_kg_m3,
            sound_speed_m_s=self.sound_speed_m_s,
            viscosity_pa_s=self.viscosity_pa_s,
        )
        if not -1.0 < self.viscosity_change_per_c < 1.0:
            raise ValueError(
                f"{self.name}: viscosity change per °C must lie in (−1, 1), got "
                f"{self.viscosity_change_per_c!r}"
            )

    @property
    def compressibility_1_pa(self) -> float:
        """κ0 = 1 / (ρ0 c0²)."""
        return 1.0 / (self.density_kg_m3 * self.sound_speed_m_s**2)

    def with_viscosity(self, viscosity_pa_s: float) -> Fluid:
        """The same fluid with another viscosity at its temperature (a measured value, or
        another mixture)."""
        return dataclasses.replace(self, viscosity_pa_s=viscosity_pa_s)

    def at_temperature(self, temperature_c: float) -> Fluid:
        """The same fluid warmed (or cooled) to `temperature_c`."""
        warmer_c = temperature_c - self.temperature_c
        viscosity = self.viscosity_pa_s * (1.0 + self.viscosity_change_per_c) ** warmer_c
        return dataclasses.replace(self, viscosity_pa_s=viscosity, temperature_c=temperature_c)


SOLIDS: dict[str, ElasticSolid] = {
    s.name: s
    for s in (
        ElasticSolid("nickel", 8900.0, 5639.0, 2970.0),  # thesis Table 4.2
        ElasticSolid("nylon", 1110.0, 2620.0, 1070.0),  # thesis Table 4.2
        ElasticSolid("ndfeb", 7500.0, 5010.0, 2930.0),  # sintered magnet, E ≈ 160 GPa, ν ≈ 0.24
        ElasticSolid("nichrome", 8400.0, 6020.0, 3160.0),  # NiCr 80/20, E ≈ 220 GPa, ν ≈ 0.31
        ElasticSolid("resin", 1180.0, 2500.0, 1100.0),  # 3-D printing photopolymer
    )
}

GLYCEROL_VISCOSITY_CHANGE_PER_C = -0.082  # near 23 °C (the thesis)

FLUIDS: dict[str, Fluid] = {
    f.name: f
    for f in (
        Fluid("water", 1000.0, 1480.0, 1.0e-3, 20.0, -0.023),
        # Pure glycerol at room temperature (1 Pa·s at 24 °C by the correlation below); its
        # viscosity is a setting in practice.
        Fluid("glycerol", 1260.0, 1920.0, 1.0, 24.0, GLYCEROL_VISCOSITY_CHANGE_PER_C),
        # 90 wt% glycerol in water at 25 °C: viscosity by Cheng's correlation (Ind. Eng. Chem.
        # Res. 47, 3285, 2008; it gives −6.9 %/°C here, the thesis' −8.2 %/°C is kept), density
        # and sound speed between water's and glycerol's. It takes up water from the air: 1 %
        # more water is −13 % viscosity.
        Fluid("glycerine-90", 1235.0, 1900.0, 0.156, 25.0, GLYCEROL_VISCOSITY_CHANGE_PER_C),
    )
}


def solid(name: str) -> ElasticSolid:
    try:
        return SOLIDS[name]
    except KeyError:
        raise ValueError(f"unknown solid {name!r}; known: {', '.join(sorted(SOLIDS))}") from None


def fluid(name: str) -> Fluid:
    try:
        return FLUIDS[name]
    except KeyError:
        raise ValueError(f"unknown fluid {name!r}; known: {', '.join(sorted(FLUIDS))}") from None
