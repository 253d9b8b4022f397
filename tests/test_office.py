"""The office case (EnergyPlus small office): spec, parametrization, solve and closed loop."""

from __future__ import annotations

import numpy as np
import pytest

import lookupmpc
from lookupmpc.cases import CASES, office
from lookupmpc.control import LookupController
from lookupmpc.models import model_from_spec


def test_registered_and_init_writes_a_spec_that_loads(tmp_path):
    from lookupmpc.cli import main

    assert "office" in CASES
    assert main(["init", "office", str(tmp_path)]) == 0
    loaded = lookupmpc.Problem.from_toml(tmp_path / "office.toml")
    problem = office.problem()
    assert loaded.hash() == problem.hash()
    assert loaded.model.kind == "energyplus"
    assert loaded.n_points == problem.n_points == 12


def test_weather_parametrization_hits_max_and_range():
    day = office.office_weather(196, 31.0, 9.0)
    assert len(day) == 24
    assert day["temp_air"].max() == pytest.approx(31.0)
    assert day["temp_air"].max() - day["temp_air"].min() == pytest.approx(9.0)
    assert (day["temp_dew"] <= day["temp_air"] + 1e-12).all()
    assert day.index[0].month == 7 and day.index[0].day == 15
    days = office.daily_conditions()
    assert len(days) == 365 and (days["temp_range"] >= 0).all()


def test_both_controls_at_24_are_the_idfs_own_control():
    conditions = {"day_of_year": 196.0, "temp_max": 32.0, "temp_range": 10.0}
    problem = office.problem()
    own = {k: v for k, v in office.model_spec().items() if k != "actuators"}
    bare = model_from_spec(own)
    try:
        at_24 = problem.evaluate(conditions, {"precool_setpoint": 24.0, "peak_setpoint": 24.0})
        setup = problem.evaluate(conditions, {"precool_setpoint": 24.0, "peak_setpoint": 26.0})
        ref = bare.evaluate({k: np.array([v]) for k, v in conditions.items()}, {})
    finally:
        problem.model.close()
        bare.close()
    assert float(at_24["cost"]) == float(ref.outputs["cost"][0])
    # a set-up during the peak price saves peak energy and overheats the south zone
    assert float(setup["hvac_peak_kwh"]) < float(at_24["hvac_peak_kwh"]) * 0.9
    assert float(setup["overheat_kh"]) > float(at_24["overheat_kh"])


def test_small_solve_then_closed_loop_with_the_table():
    problem = office.problem(
        day_of_year=(196.0,),
        temp_max=(26.0, 34.0),
        temp_range=(10.0,),
        optimizer=lookupmpc.OptimizerSettings(
            poll="coordinate", mesh_size_divider=2, number_of_step_reduction=1, max_evaluations=6
        ),
    )
    table = lookupmpc.solve(problem, executor=2, progress=False)
    ds = table.dataset
    assert (ds["status"] == 0).all()
    # the optimum is no worse than the start (the IDF's own 24/24 control) at every point
    for tmax in (26.0, 34.0):
        start = problem.evaluate(
            {"day_of_year": 196.0, "temp_max": tmax, "temp_range": 10.0},
            {"precool_setpoint": 24.0, "peak_setpoint": 24.0},
        )
        assert float(ds["cost"].sel(temp_max=tmax).squeeze()) <= float(start["cost"]) + 1e-9
    problem.model.close()

    controller = LookupController(table)
    result = office.closed_loop(controller, period=("07-17", "07-19"))
    base = office.closed_loop(office.BaselineController(), period=("07-17", "07-19"))
    assert result.sizes["time"] == base.sizes["time"] == 3
    for k in range(3):  # the plant ran the table's controls at each day's observed conditions
        obs = {d: float(result[d][k]) for d in ("day_of_year", "temp_max", "temp_range")}
        expected = controller.step(obs)
        for u in ("precool_setpoint", "peak_setpoint"):
            assert float(result[u][k]) == pytest.approx(float(np.asarray(expected[u])))
    kpis, kpis_base = office.kpis(result), office.kpis(base)
    assert all(np.isfinite(v) for v in kpis.values())
    assert (base["peak_setpoint"] == 24.0).all()
    if not np.allclose(result["peak_setpoint"], 24.0) or not np.allclose(
        result["precool_setpoint"], 24.0
    ):
        assert kpis["hvac_kwh"] != kpis_base["hvac_kwh"]


def test_the_spec_simulates_like_the_case_closed_loop():
    """`lookupmpc simulate office.toml` (simulate_problem) equals office.closed_loop."""
    from lookupmpc.exceptions import SpecError
    from lookupmpc.simulate import simulate_problem

    problem = office.problem()
    via_spec = simulate_problem(problem, "baseline", period=("2021-07-17", "2021-07-19"))
    direct = office.closed_loop(office.BaselineController(), period=("07-17", "07-19"))
    assert via_spec.sizes["time"] == direct.sizes["time"] == 3
    for var in ("cost", "hvac_kwh", "overheat_kh"):
        np.testing.assert_allclose(via_spec[var].values, direct[var].values, rtol=1e-12)
    for var in ("temp_max", "temp_range", "day_of_year"):  # the observed daily conditions
        np.testing.assert_allclose(via_spec[var].values, direct[var].values)
    kpis = lookupmpc.simulate.kpis(via_spec)
    assert kpis["cost_hvac_and_comfort"] == pytest.approx(float(direct["cost"].sum()))
    assert kpis["tdis_overheating"] == pytest.approx(float(direct["overheat_kh"].sum()))

    frame = office.disturbances(lookupmpc.weather.read_epw("chicago"))
    hourly = frame.resample("1h").ffill()  # not one row per daily control step
    with pytest.raises(SpecError, match="steps every 1 h; the EnergyPlus plant's step_hours is 24"):
        simulate_problem(
            problem, "baseline", disturbances=hourly, period=("2021-07-17", "2021-07-18")
        )


def test_cli_simulates_the_written_spec(tmp_path, capsys):
    """`lookupmpc init office` + `simulate --controller baseline` + `compare`, as in the docs."""
    import json

    from lookupmpc.cli import main

    assert main(["init", "office", str(tmp_path)]) == 0
    spec = str(tmp_path / "office.toml")
    capsys.readouterr()
    args = ["simulate", spec, "--controller", "baseline", "--period", "2021-07-19:2021-07-20"]
    assert main([*args, "--out", str(tmp_path / "baseline.nc"), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["steps"] == 2
    direct = office.closed_loop(office.BaselineController(), period=("07-19", "07-20"))
    assert printed["kpis"]["cost_hvac_and_comfort"] == pytest.approx(float(direct["cost"].sum()))
    assert printed["kpis"]["ener_hvac"] == pytest.approx(float(direct["hvac_kwh"].sum()))
    assert printed["units"]["cost_hvac_and_comfort"] == "USD"
