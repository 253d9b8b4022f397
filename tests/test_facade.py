"""Facade model (eqs. 8-19): energy balance, signs, penalty, the case's grid and baseline."""

from __future__ import annotations

import numpy as np
import pytest

from lookupmpc import OptimizerSettings
from lookupmpc.cases import facade
from lookupmpc.cases.facade_model import FacadeParameters, facade_model

P = FacadeParameters()


def test_energy_balance_of_the_massless_zone():
    rng = np.random.default_rng(1)
    n = 1000
    args = dict(
        temp_air=rng.uniform(-5, 35, n),
        direct_solar=rng.uniform(0, 1000, n),
        diffuse_solar=rng.uniform(0, 1000, n),
        internal_gains=rng.uniform(2, 18, n),
        u_shading=rng.uniform(0, 1, n),
        u_natvent=rng.uniform(0, 1, n),
    )
    out = facade_model(**args)
    # The HVAC removes exactly the net load: heating * eff - cooling * COP = -load.
    delivered = out["heating_power"] * P.heating_efficiency - out["cooling_power"] * P.cooling_cop
    np.testing.assert_allclose(delivered, -out["thermal_load"], atol=1e-9)
    # Never heats and cools at once; all energies are >= 0.
    assert not np.any((out["heating_power"] > 0) & (out["cooling_power"] > 0))
    for k in ("heating_power", "cooling_power", "lighting_power", "penalty"):
        assert (out[k] >= 0).all()
    total = out["heating_power"] + out["cooling_power"] + out["lighting_power"] + out["penalty"]
    np.testing.assert_allclose(out["total_power"], total)


def test_hand_computed_point():
    # 0 °C, dark, 10 W/m² gains, closed facade: all by hand from Table 1 values.
    out = facade_model(0.0, 0.0, 0.0, 10.0, 0.0, 0.0)
    ua = P.u_wall * P.wall_area + P.u_window * P.window_area
    infil = P.infil_min / 3600 * P.floor_area * P.ceiling_height * P.rho_air * P.cp_air
    load = (-22.0 * (ua + infil) + (P.lighting_power_density + 10.0) * P.floor_area) / P.floor_area
    assert float(out["thermal_load"]) == pytest.approx(load)
    assert float(out["heating_power"]) == pytest.approx(-load / P.heating_efficiency)
    assert float(out["lighting_power"]) == pytest.approx(P.lighting_power_density)


def test_signs_of_the_controls():
    # Cold and sunny: shading only removes free heat and daylight -> more energy.
    cold = dict(temp_air=2.0, direct_solar=300.0, diffuse_solar=100.0, internal_gains=4.0)
    e0 = facade_model(**cold, u_shading=0.0, u_natvent=0.0)["total_power"]
    e1 = facade_model(**cold, u_shading=1.0, u_natvent=0.0)["total_power"]
    assert e1 > e0
    # Ventilating with cold air when heating raises heating.
    e2 = facade_model(**cold, u_shading=0.0, u_natvent=1.0)["heating_power"]
    assert e2 >= facade_model(**cold, u_shading=0.0, u_natvent=0.0)["heating_power"]
    # Warm outside (above 22 °C) and cooling: ventilation adds heat.
    hot = dict(temp_air=28.0, direct_solar=0.0, diffuse_solar=200.0, internal_gains=12.0)
    assert (
        facade_model(**hot, u_shading=0.5, u_natvent=1.0)["cooling_power"]
        > facade_model(**hot, u_shading=0.5, u_natvent=0.0)["cooling_power"]
    )
    # Cool outside with internal gains: ventilation reduces cooling.
    mild = dict(temp_air=16.0, direct_solar=0.0, diffuse_solar=200.0, internal_gains=14.0)
    assert (
        facade_model(**mild, u_shading=0.5, u_natvent=1.0)["cooling_power"]
        < facade_model(**mild, u_shading=0.5, u_natvent=0.0)["cooling_power"]
    )


def test_penalty_only_with_excess_daylight_and_ventilation():
    # Diffuse light at twice the setpoint (any calibrated Table 1).
    diffuse = 2.0 * P.light_setpoint / P.beta_diffuse
    bright = dict(temp_air=18.0, direct_solar=0.0, diffuse_solar=diffuse, internal_gains=10.0)
    daylight = P.beta_diffuse * diffuse
    assert daylight > P.light_setpoint
    out = facade_model(**bright, u_shading=0.0, u_natvent=0.5)
    assert float(out["penalty"]) == pytest.approx(
        P.penalty_weight * (daylight - P.light_setpoint) * 0.5
    )
    assert (
        float(facade_model(**bright, u_shading=0.0, u_natvent=0.5, penalty_weight=0.0)["penalty"])
        == 0
    )
    dim = facade_model(**bright, u_shading=0.8, u_natvent=1.0)
    assert float(dim["penalty"]) == 0.0  # 0.2 x twice the setpoint is below it


def test_the_case_problem_is_table_2():
    p = facade.problem()
    assert p.n_points == 2880
    assert p.conditions[0].values == tuple(float(v) for v in range(0, 31, 2))
    assert p.conditions[1].values == (0.0, 200.0, 400.0, 600.0, 800.0, 1000.0)
    assert p.conditions[3].values == (2.0, 6.0, 10.0, 14.0, 18.0)
    assert p.optimizer == OptimizerSettings() and p.controls[0].step == 0.1
    assert (
        facade.problem(direct_step=100, diffuse_step=100, solar_max=600).n_points == 16 * 7 * 7 * 5
    )


def test_table_4_sizes_with_its_gains_axis():
    """Table 4's grid sizes (1152 / 2048 / 6272) with the 8-value gains axis they imply."""
    sizes = [
        facade.problem(
            direct_step=s, diffuse_step=s, solar_max=m, gains_values=facade.GAINS_VALUES_TABLE4
        ).n_points
        for s, m in ((400, 800), (200, 600), (100, 600))
    ]
    assert sizes == [1152, 2048, 6272]
    gains = facade.problem(gains_values=8).conditions[3].values
    assert gains[0] == 2.0 and gains[-1] == 18.0 and len(gains) == 8
    np.testing.assert_allclose(np.diff(gains), 16.0 / 7.0)


def test_baseline_rule_of_section_4_1_5():
    u = facade.baseline_rule(np.array([5.0, 12.0, 17.0, 22.0, 25.0]))
    np.testing.assert_allclose(u["u_shading"], [0, 0, 0.375, 0.75, 0.75])
    np.testing.assert_allclose(u["u_natvent"], [0, 0, 0.5, 1.0, 0.0])
