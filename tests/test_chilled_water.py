"""Chilled-water case (chapter 7): tank, plant, campus models, sub-table and the nightly MPC."""

from __future__ import annotations

import numpy as np
import pytest

import lookupmpc
from lookupmpc.cases import chilled_water as cw
from lookupmpc.cases import chilled_water_study
from lookupmpc.cases.chilled_water_model import (
    CP_WATER,
    SHORTFALL_TOLERANCE,
    ChilledWaterParameters,
    campus_return,
    night_charge,
    plant_power,
    tank_energy,
    tank_substep,
    wet_bulb,
)
from lookupmpc.cases.chilled_water_plant import CampusLoadPlant, TankPlant
from lookupmpc.decompose import DiscreteTables
from lookupmpc.models.table import TableModel
from lookupmpc.plant import Plant

P = ChilledWaterParameters()


def test_tank_substep_conserves_energy_and_volume() -> None:
    rng = np.random.default_rng(0)
    h = rng.uniform(0, 1, 200)
    ta = rng.uniform(8, 16, 200)
    mch = rng.uniform(0, 400, 200)
    mc = rng.uniform(0, 300, 200)
    tr = rng.uniform(8, 18, 200)
    e0 = tank_energy(h, ta)
    s = tank_substep(h, ta, mch, mc, tr, 900.0)
    e1 = tank_energy(s["h"], s["temp_warm"])
    # enthalpy change = campus return put in - what the chillers took out
    np.testing.assert_allclose(e1 - e0, s["campus_from_tank"] - s["charged"], atol=1e-6)
    assert np.all((s["h"] >= 0) & (s["h"] <= 1))
    # charging stops at full, the campus is served directly at empty
    full = tank_substep(0.99, 14.0, 400.0, 0.0, 10.0, 900.0)
    assert full["h"] == pytest.approx(1.0) and full["chiller_flow"] < 400.0
    empty = tank_substep(0.0, 14.0, 0.0, 100.0, 12.0, 900.0)
    assert empty["direct_cooling"] == pytest.approx(100 * 900 * CP_WATER * 8 / 3.6e6)


def test_tank_plant_closed_loop_energy_balance() -> None:
    plant = TankPlant()
    assert isinstance(plant, Plant) and not plant.stateless
    assert plant.reset({"h": 0.3, "temp_warm": 13.0}) == {"h": 0.3, "temp_warm": 13.0}
    e0 = plant.energy_stored()
    put_in = taken = 0.0
    for i in range(48):
        out = plant.step(
            {"charge": 1.0 if 2 <= i % 24 < 8 else 0.0, "temp_cws": 18.0},
            {"temp_wetbulb": 10.0, "temp_air": 20.0, "campus_load": 1500.0 if i % 24 > 9 else 200},
        )
        put_in += out["campus_from_tank"]
        taken += out["charged"]
        assert out["energy"] >= 0.0
    assert plant.energy_stored() - e0 == pytest.approx(put_in - taken, rel=1e-9, abs=1e-6)


def test_plant_model_trends() -> None:
    base = plant_power(12.0, 18.0, 14.0, 180.0)
    assert base["cooling"] == pytest.approx(180 * CP_WATER * 10 / 1000)
    assert 3.0 < base["cop"] < 7.0
    # a warmer return gives more cooling at a better COP (part load)
    assert plant_power(12.0, 18.0, 16.0, 180.0)["cop"] > base["cop"]
    # the towers cannot cool below wet bulb + approach: setpoints below that are not reached
    low = plant_power(12.0, 5.0, 14.0, 180.0)
    assert low["temp_cws"] > 12.0
    assert plant_power(12.0, 18.0, 14.0, 0.0)["power"] == 0.0


def test_campus_models() -> None:
    ret = campus_return(np.array([3e5, 1e6, 2e6]), 25.0)
    assert np.all(ret["converged"])
    # eq. 34 holds at the solution, and the return temperature rises with load (Figure 103)
    np.testing.assert_allclose(
        ret["flow"] * CP_WATER * (ret["temp_return"] - 4.0), [3e5, 1e6, 2e6], rtol=1e-6
    )
    assert np.all(np.diff(ret["temp_return"]) > 0)
    campus = CampusLoadPlant()
    campus.reset()
    loads = [
        campus.step(
            {}, {"temp_air": 32.0, "hour": h, "day_of_week": 2, "day_of_year": 200, "sky_cover": 0}
        )["campus_load"]
        for h in range(24)
    ]
    assert max(loads[9:18]) > max(loads[0:5]) > 0  # occupied and sunny hours load more
    assert wet_bulb(20.0, 50.0) == pytest.approx(13.7, abs=0.3)  # Stull 2011's check value


def test_night_charge_delivers_and_trades_off() -> None:
    r = night_charge(np.array([10.0, 40.0, 90.0]), 10.0, 6.0, 14.0, 0.0, 18.0)
    np.testing.assert_allclose(r["q_delivered"][:2], [10000.0, 40000.0], rtol=1e-9)
    assert r["shortfall"][2] > 0 and r["objective"][2] > r["energy"][2]
    assert np.all(np.diff(r["t_stop"]) > 0)
    # later starts charge at lower wet bulb: cheaper, until the night is too short
    sweep = night_charge(40.0, 10.0, 6.0, 14.0, np.linspace(0, 6, 7), 18.0)
    assert sweep["objective"][3] < sweep["objective"][0]
    assert sweep["shortfall"][-1] > 0


def test_one_chiller_charges_at_half_the_rate_and_cannot_exceed_its_night() -> None:
    ta = 14.0
    # the most one chiller can charge in the 10-hour window: full flow all night from a warm
    # node that only cools (the built-in curves return at 12 °C < 14 °C)
    bound = P.chiller_flow * CP_WATER * (ta - P.temp_supply) * 10 * 3600 / 3.6e9  # MWh
    starts = np.linspace(0.0, 6.0, 7)
    beyond = night_charge(bound + 1.0, 10.0, 6.0, ta, starts, 18.0, n_chillers=1)
    assert np.all(beyond["shortfall"] > 1000.0)
    strict = night_charge(
        bound + 1.0, 10.0, 6.0, ta, starts, 18.0, n_chillers=1, charge_required=True
    )
    assert np.all(np.isnan(strict["objective"]))  # infeasible at every start time
    two = night_charge(bound + 1.0, 10.0, 6.0, ta, 0.0, 18.0, n_chillers=2, charge_required=True)
    assert two["shortfall"] == 0.0 and np.isfinite(two["objective"])
    # a charge both can deliver takes one chiller about twice as long
    one = night_charge(15.0, 10.0, 6.0, ta, 0.0, 18.0, n_chillers=1, charge_required=True)
    two = night_charge(15.0, 10.0, 6.0, ta, 0.0, 18.0, n_chillers=2, charge_required=True)
    assert one["q_delivered"] == pytest.approx(15000.0) == two["q_delivered"]
    assert one["t_stop"] / two["t_stop"] == pytest.approx(2.0, rel=0.1)
    # the towers are shared: one chiller rejects half the heat at a smaller approach, so at
    # its best condenser setpoint it has the better COP on a warm night; on a cold night both
    # sit at the chillers' lowest setpoint and one chiller's fans run twice as long
    setpoints = np.linspace(13.0, 26.0, 27)
    for wb, one_better in ((16.0, True), (4.0, False)):
        p1 = plant_power(wb, setpoints, ta, P.chiller_flow, n_chillers=1)
        p2 = plant_power(wb, setpoints, ta, 2 * P.chiller_flow, n_chillers=2)
        np.testing.assert_allclose(p1["cooling"], p2["cooling"] / 2)
        assert np.all(p1["temp_cws"] <= p2["temp_cws"])
        assert (p1["cop"].max() > p2["cop"].max()) == one_better


def test_tank_plant_with_one_chiller() -> None:
    rates = {}
    for n in (1, 2):
        plant = TankPlant()
        plant.reset({"h": 0.3, "temp_warm": 14.0})
        out = plant.step(
            {"charge": 1.0, "temp_cws": 18.0, "n_chillers": n},
            {"temp_wetbulb": 10.0, "temp_air": 15.0, "campus_load": 0.0},
        )
        assert out["chillers_charging"] == n
        rates[n] = out["charged"]
    assert rates[1] == pytest.approx(rates[2] / 2, rel=1e-9)
    with pytest.raises(ValueError, match="n_chillers"):
        TankPlant().step(
            {"charge": 1.0, "n_chillers": 3},
            {"temp_wetbulb": 10.0, "temp_air": 15.0, "campus_load": 0.0},
        )


def test_full_grid_is_table_11() -> None:
    problem = cw.problem(curves={})
    assert problem.n_points == 4950
    assert problem.shape == (9, 10, 11, 5)


GRID = {"charge_step": 20.0, "wb_min_step": 6.0, "wb_range_step": 5.0, "warm_step": 4.0}


@pytest.fixture(scope="module")
def reduced_table() -> lookupmpc.LookupTable:
    problem = cw.problem(grid=GRID)
    return lookupmpc.solve(problem, executor=1, chunk_size=problem.n_points, progress=False)


@pytest.fixture(scope="module")
def chiller_tables(reduced_table) -> DiscreteTables:
    return cw.solve_chillers(reduced_table, grid=GRID)


def test_one_chiller_table_is_infeasible_beyond_its_capacity(reduced_table, chiller_tables) -> None:
    assert chiller_tables.values == (1.0, 2.0)
    assert chiller_tables.tables[2.0] is reduced_table  # the reproduction's table, reused
    one = chiller_tables.tables[1.0]
    ds = one.dataset
    # failed exactly where one chiller cannot deliver the charge even starting at 10 pm
    params = cw.problem(grid=GRID).model.to_spec()["parameters"]
    grid = np.meshgrid(*(ds[d].values for d in one.dims), indexing="ij")
    best = night_charge(*grid, 0.0, 18.0, **{**params, "n_chillers": 1})
    short = best["shortfall"] > SHORTFALL_TOLERANCE
    np.testing.assert_array_equal(ds["status"].values != 0, short)
    assert short.any() and not short.all()
    assert np.all(np.isnan(ds["objective"].values[short]))
    # where it is feasible the charge is delivered, in full
    np.testing.assert_array_less(ds["shortfall"].values[~short], SHORTFALL_TOLERANCE)
    summary = chilled_water_study.compare_chillers(chiller_tables)
    assert summary["feasible"] == int((~short).sum()) and summary["points"] == short.size
    warmest = [v for v in summary["by_charge"].values() if np.isfinite(v)]
    assert warmest == sorted(warmest)  # larger charges need a warmer tank (more per kg)
    # the discrete problem takes the number of chillers as a control (an array per point)
    discrete = cw.problem(grid=GRID, discrete=True)
    assert discrete.control_names == ("t_start", "temp_cws", "n_chillers")
    out = discrete.evaluate(
        {"q_charge": 20.0, "temp_wb_min": 6.0, "temp_wb_range": 6.0, "temp_warm_10pm": 16.0},
        {"t_start": 0.0, "temp_cws": 18.0, "n_chillers": np.array([1.0, 2.0])},
    )
    assert out["t_stop"][0] / out["t_stop"][1] == pytest.approx(2.0, rel=0.1)


def test_main_problem_picks_the_chillers_of_least_interpolated_energy(chiller_tables) -> None:
    sub = TableModel(table=chiller_tables)
    main = cw.main_problem(sub, nights=1)
    frame = cw.annual_disturbances()
    nights = cw.nightly_conditions(frame)
    pos = int(np.flatnonzero(frame["hour"].to_numpy() == cw.PLAN_HOUR)[190])
    base = cw.forecast_at(frame, nights, pos, 1, {"h": 0.3, "temp_warm": 12.0})
    seen = set()
    for wb_min, q in ((12.0, 10.0), (0.0, 10.0), (12.0, 50.0)):
        forecast = {**base, "temp_wb_min": np.array([wb_min]), "temp_wb_range": np.array([6.0])}
        point = {"q_charge": q, "temp_wb_min": wb_min, "temp_wb_range": 6.0, "temp_warm_10pm": 12}
        e = {n: t.interpolate(point)["objective"] for n, t in chiller_tables.tables.items()}
        least = 1.0 if np.isfinite(e[1.0]) and e[1.0] < e[2.0] else 2.0
        d = main.evaluate({"q_charge_1": q}, forecast)
        assert d["n_chillers"][0, 0] == least
        assert d["energy"][0, 0] == pytest.approx(float(e[least]))
        seen.add((least, bool(np.isfinite(e[1.0]))))
    # warm night, small charge: one chiller is cheaper; a cold night: two are; a charge one
    # chiller cannot deliver: two
    assert seen == {(1.0, True), (2.0, True), (2.0, False)}
    # the controller applies the choice at its plan's charge
    ctrl = cw.decomposed_controller(sub, nights=2, name="lookup_chillers")
    u = ctrl.step(cw.forecast_at(frame, nights, pos, 2, {"h": 0.3, "temp_warm": 12.0}))
    plan = ctrl.plan
    assert plan is not None and u["n_chillers"] == plan.details["n_chillers"][0]
    point = {
        "q_charge": max(u["q_charge"], 10.0),
        "temp_wb_min": nights["temp_wb_min"].iloc[190],
        "temp_wb_range": nights["temp_wb_range"].iloc[190],
        "temp_warm_10pm": 12.0,
    }
    e = {n: float(t.interpolate(point)["objective"]) for n, t in chiller_tables.tables.items()}
    assert u["n_chillers"] == min(e, key=lambda n: e[n] if np.isfinite(e[n]) else np.inf)


def test_sub_table_start_time_falls_with_charge(reduced_table) -> None:
    ds = reduced_table.dataset
    line = ds["t_start"].sel(temp_wb_min=6.0, temp_wb_range=6.0, temp_warm_10pm=16.0)
    assert np.all(np.diff(line.values) <= 1e-6)  # more charge, earlier start
    assert reduced_table.summary()["failed"] == 0


def test_main_problem_respects_minimum_height(reduced_table) -> None:
    frame = cw.annual_disturbances()
    nights = cw.nightly_conditions(frame)
    pos = int(np.flatnonzero(frame["hour"].to_numpy() == cw.PLAN_HOUR)[180])
    main = cw.main_problem(TableModel(table=reduced_table), nights=2, h_min=0.3)
    low = cw.forecast_at(frame, nights, pos, 2, {"h": 0.32, "temp_warm": 12.0})
    plan = main.solve(low)
    assert plan.details["h_10pm"][0] >= 0.3 - 0.01
    assert plan.decisions["q_charge_1"] > 0
    # a full tank needs no charge tonight
    high = cw.forecast_at(frame, nights, pos, 2, {"h": 0.99, "temp_warm": 12.0})
    assert main.solve(high).decisions["q_charge_1"] < plan.decisions["q_charge_1"]


def test_study_two_weeks(reduced_table, chiller_tables) -> None:
    result = chilled_water_study.run_study(
        reduced_table,
        chiller_tables,
        days=10,
        start_day=190,
        nights=2,
        initial_state={"h": 0.3, "temp_warm": 12.0},
    )
    ctrl = result["controllers"]
    assert set(ctrl) == {"base", "lookup", "lookup_chillers"}
    assert result["days"] == 10
    for r in ctrl.values():
        assert r["energy"] > 0 and r["direct_cooling"] == 0.0
    assert ctrl["base"]["savings"] == 0.0
    # pinned (July, 10 days from a 30 % tank): the rule is deterministic; the decomposed
    # controller keeps the 10 % minimum and charges at a better COP (over 10 days it also
    # ends with a lower tank, so its saving here is larger than over a year)
    assert ctrl["base"]["energy"] == pytest.approx(19766.0, rel=2e-3)
    assert ctrl["lookup"]["h_min_reached"] >= 0.09
    assert ctrl["lookup"]["cop"] > ctrl["base"]["cop"]
    assert ctrl["lookup"]["savings"] == pytest.approx(0.435, abs=0.06)
    assert result["main"]["lookup"]["plans"] == 10
    assert ctrl["lookup"]["nights_one_chiller"] == 0
    # the choice of 1 or 2 chillers (7.9.2): not worse than 2 fixed over these July nights,
    # one chiller on some, and every planned charge delivered by 8 am (none beyond capacity).
    # Not true of every period: on cool nights the two tables differ by under 1 %, less than
    # the sub-problem's approximations (wet-bulb profile, mean night returns), and some
    # spring and autumn 10-day periods cost more with the choice (docs/results-chilled-water.md)
    choice = ctrl["lookup_chillers"]
    assert choice["energy"] <= ctrl["lookup"]["energy"]
    assert choice["nights_one_chiller"] > 0
    assert choice["undelivered"] == pytest.approx(0.0, abs=1.0)
    assert choice["h_min_reached"] >= 0.09
    assert result["solve_chillers"]["failed"] > 0  # the infeasible 1-chiller charges
