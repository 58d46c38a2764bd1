"""Elastic solids and fluids, described the way the acoustics needs them.

A solid is given by density and its longitudinal and shear wave speeds; everything else
(compressibility, Lamé constants, Young's modulus, Poisson's ratio) is derived from them,
so there is one source of truth per material. Values from the thesis' Table 4.2 where it has
them; the others are typical handbook values, good to about 10 %.
"""

from __future__ import annotations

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
    name: str
    density_kg_m3: float
    sound_speed_m_s: float
    viscosity_pa_s: float

    def __post_init__(self) -> None:
        _require_positive(
            density_kg_m3=self.density_kg_m3,
            sound_speed_m_s=self.sound_speed_m_s,
            viscosity_pa_s=self.viscosity_pa_s,
        )

    @property
    def compressibility_1_pa(self) -> float:
        """κ0 = 1 / (ρ0 c0²)."""
        return 1.0 / (self.density_kg_m3 * self.sound_speed_m_s**2)

    def with_viscosity(self, viscosity_pa_s: float) -> Fluid:
        """The same fluid at another viscosity (glycerol's changes 8 % per kelvin)."""
        return Fluid(self.name, self.density_kg_m3, self.sound_speed_m_s, viscosity_pa_s)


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

FLUIDS: dict[str, Fluid] = {
    f.name: f
    for f in (
        Fluid("water", 1000.0, 1480.0, 1.0e-3),
        # Pure glycerol at room temperature; its viscosity is a setting in practice.
        Fluid("glycerol", 1260.0, 1920.0, 1.0),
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
