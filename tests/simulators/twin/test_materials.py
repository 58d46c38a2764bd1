"""Materials: derived constants against published handbook values and the defining formulas."""

import pytest

from simulators.twin.materials import ElasticSolid, Fluid, fluid, solid


def test_nickel_moduli_from_wave_speeds_match_handbook_values():
    # Handbook nickel: E ≈ 200–210 GPa, ν ≈ 0.31, bulk modulus ≈ 180 GPa.
    nickel = solid("nickel")
    assert nickel.youngs_modulus_pa == pytest.approx(205e9, rel=0.03)
    assert nickel.poisson_ratio == pytest.approx(0.31, abs=0.01)
    assert 1.0 / nickel.compressibility_1_pa == pytest.approx(180e9, rel=0.05)


def test_compressibility_is_inverse_bulk_modulus_of_the_lame_constants():
    nylon = solid("nylon")
    bulk = nylon.lame_lambda_pa + 2.0 / 3.0 * nylon.shear_modulus_pa
    assert nylon.compressibility_1_pa == pytest.approx(1.0 / bulk, rel=1e-12)


def test_nylon_compressibility_follows_its_wave_speeds_not_the_thesis_table():
    # 1 / (1110 × (2620² − 4/3 × 1070²)) = 1.688e-10 1/Pa; the thesis lists 3.33e-10.
    kappa = solid("nylon").compressibility_1_pa
    assert kappa == pytest.approx(1.688e-10, rel=1e-3)
    assert abs(kappa / 3.33e-10 - 1.0) > 0.4


def test_water_compressibility():
    assert fluid("water").compressibility_1_pa == pytest.approx(1.0 / (1000.0 * 1480.0**2))


@pytest.mark.parametrize(("c_long", "c_shear"), [(1000.0, 900.0), (-1.0, 100.0), (2000.0, 0.0)])
def test_unphysical_solids_are_refused(c_long, c_shear):
    with pytest.raises(ValueError, match=r"c_long|c_shear"):
        ElasticSolid("bad", 1000.0, c_long, c_shear)


def test_unknown_names_list_the_known_ones():
    with pytest.raises(ValueError, match="nickel"):
        solid("unobtainium")
    with pytest.raises(ValueError, match="glycerol"):
        fluid("honey")


def test_viscosity_change_keeps_the_rest():
    thin = fluid("glycerol").with_viscosity(0.2)
    assert (thin.viscosity_pa_s, thin.density_kg_m3) == (0.2, 1260.0)
    with pytest.raises(ValueError, match="viscosity_pa_s"):
        Fluid("x", 1000.0, 1480.0, 0.0)


def test_viscosity_falls_with_temperature_at_its_rate_compounded():
    """−8.2 % per °C (the thesis' glycerol): one degree is a factor 0.918, five are 0.918⁵, and
    back again is where it started."""
    cold = fluid("glycerine-90")
    assert (cold.temperature_c, cold.viscosity_change_per_c) == (25.0, -0.082)
    assert cold.at_temperature(26.0).viscosity_pa_s == pytest.approx(0.918 * 0.156)
    warm = cold.at_temperature(30.0)
    assert warm.viscosity_pa_s == pytest.approx(0.156 * 0.918**5)
    assert (warm.temperature_c, warm.density_kg_m3) == (30.0, cold.density_kg_m3)
    assert warm.at_temperature(25.0).viscosity_pa_s == pytest.approx(0.156)
    with pytest.raises(ValueError, match="per °C"):
        Fluid("x", 1000.0, 1480.0, 1e-3, 20.0, -1.0)
