"""Slab pre-cooling case (dissertation ch. 5) with the real EnergyPlus engine.

A reduced grid (4 points, the parametrized 48 h weather, two-knob initialization) solved with
the case's solver, and a one-week closed loop on the EnergyPlus co-simulation plant.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lookupmpc.cases import CASES, STUDIES, slab, slab_study
from lookupmpc.control import LookupController
from lookupmpc.models import model_from_spec
from lookupmpc.optimize.base import OptimizerSettings

AXES = {
    "temp_floor": (24.0, 28.0),
    "dtemp_zone": (-0.5,),
    "day1_max": (17.0, 25.0),
    "day1_range": (8.0,),
    "day2_max": (16.0, 32.0),
    "day2_range": (10.0,),
}


@pytest.fixture(scope="module")
def table():
    # one step reduction (final mesh 1 h) keeps the test short; the case default makes two
    settings = OptimizerSettings(poll="coordinate", mesh_size_divider=2, number_of_step_reduction=1)
    prob = slab.problem(axes=AXES, optimizer=settings)
    try:
        return slab.solve_table(prob, executor=2, progress=False)
    finally:
        prob.model.close()


def test_registered_and_full_grid_is_table5():
    assert "slab" in CASES and "slab-summer" in STUDIES
    full = slab.problem()
    assert full.n_points == 2880
    assert full.shape == (4, 4, 5, 4, 3, 3)
    assert (slab.DATA_DIR / "LICENSE-EnergyPlus.txt").is_file()
    assert (slab.DATA_DIR / "PROVENANCE.md").is_file()


def test_reduced_grid_solves_with_states_hit(table):
    ds = table.dataset
    assert table.shape == (2, 1, 2, 1, 2, 1)
    assert ds.attrs["distinct_points"] == 4 and not table.failures()
    floor = ds["temp_floor_achieved"].values
    target = ds["temp_floor"].values.reshape(-1, 1, 1, 1, 1, 1)
    assert np.all(np.abs(floor - target) <= 0.011)
    zone = ds["temp_zone_achieved"].values
    assert np.all(np.abs(zone - (target - 0.5)) <= 0.021)
    # the warmer initial floor needs a warmer initialization weather
    knob = ds["temp_out_init"].values
    assert np.all(knob[1] > knob[0] + 3.0)
    # a hotter next day is less comfortable at its optimum
    ppd = ds["ppd"].values
    assert np.all(ppd[:, :, 1] > ppd[:, :, 0])
    # day 2 cannot change the next day's optimum (copied along the day-2 axis)
    np.testing.assert_array_equal(ppd[..., 0, :], ppd[..., 1, :])
    for name in ("start", "length"):
        x = ds[name].values
        assert np.all((x >= 0.0) & (x <= 10.0))


def test_optimum_beats_no_charge_and_day2_is_causal(table):
    prob = slab.problem(axes=AXES, horizon=48.0)
    point = {k: np.array([v[0]]) for k, v in AXES.items()}
    point["day1_max"] = np.array([25.0])
    x = table.dataset.sel(temp_floor=24.0, day1_max=25.0, day2_max=16.0).squeeze()
    try:
        ins = prob.model_inputs(point)
        ev = prob.model.evaluate(
            ins, {"start": np.array([float(x["start"]), 0.0]),
                  "length": np.array([float(x["length"]), 0.0])},
        )  # fmt: skip
        other = dict(ins, day2_max=np.array([32.0]))
        ev2 = prob.model.evaluate(
            other, {"start": np.array([float(x["start"])]),
                    "length": np.array([float(x["length"])])},
        )  # fmt: skip
    finally:
        prob.model.close()
    assert not ev.errors and not ev2.errors
    ppd_opt, ppd_off = ev.outputs["ppd"]
    # the 48 h run gives the 27 h table's value (up to the initialization's tolerance: this
    # fresh model finds its knobs from another start), and charging helps
    assert ppd_opt == pytest.approx(float(x["ppd"]), abs=0.05)
    assert ev.outputs["temp_floor_achieved"][0] == pytest.approx(24.0, abs=0.011)
    assert ppd_opt < ppd_off - 1.0
    # same knobs (cached), day 2 at 16 or 32 °C: the same next day, to the last bit
    assert ev2.outputs["temp_out_init"][0] == ev.outputs["temp_out_init"][0]
    assert ev2.outputs["ppd"][0] == pytest.approx(ppd_opt, abs=1e-9)


def test_one_week_closed_loop(table):
    period = ("07-12", "07-18")
    base = slab.closed_loop(slab.Basecase1(), period=period)
    off = slab.closed_loop(slab.ConstantController(0.0, 0.0, "off"), period=period)
    look = slab.closed_loop(LookupController(table), period=period)
    assert len(look["decisions"]) == 7
    d = look["decisions"]
    assert d["length"].between(0, 10).all() and d["start"].between(0, 10).all()
    assert np.isfinite(d["temp_floor"]).all() and np.isfinite(d["day1_max"]).all()
    # the lookup controller reacts to its observations: not the same charge every night
    assert d["length"].nunique() + d["start"].nunique() > 2
    for r in (base, off, look):
        assert r["kpis"]["occupied_hours"] == 5 * 12  # 5 weekdays x 06-18 h
    # charging the slab improves comfort over never charging
    assert look["kpis"]["mean_ppd"] < off["kpis"]["mean_ppd"] - 1.0
    assert base["kpis"]["mean_ppd"] < off["kpis"]["mean_ppd"] - 1.0


def test_mpc3_replays_the_closed_loops_history():
    # two nights: MPC3's model runs from the closed loop's first day with the true weather and
    # the charge MPC3 applied the night before, so at each 21:00 its states are the plant's;
    # before the weekend its objective is Monday's (a finite PPD: an occupied day)
    assert [slab_study.occupied_day(d) for d in (193, 194, 195, 196)] == [True, False, False, True]
    ctrl = slab_study.Mpc3()
    res = slab.closed_loop(ctrl, period=("07-12", "07-13"))  # Friday and Saturday
    d = res["decisions"]
    assert len(d) == len(ctrl.nights) == 2
    assert [h[1:] for h in ctrl.history] == list(zip(d["start"], d["length"], strict=True))
    # within 0.05 K, not exactly: EnergyPlus's sun positions (shading updated every 20 days
    # by default) depend on the run period's end, which differs between plant and model
    miss = slab_study.state_miss(ctrl, d)
    assert miss["state_miss_floor"] < 0.05 and miss["state_miss_zone"] < 0.05
    for night in ctrl.nights:
        assert 0.0 <= night["length"] <= 10.0 and np.isfinite(night["ppd"])
    assert ctrl.history[0][2] > 1.0  # the first night charged: the history matters
    # the second night's model without the first night's charge starts from another state
    day, _, _ = ctrl.history[1]
    bare = slab_study.mpc3_problem([], day, first_day=ctrl.history[0][0])
    try:
        ev = bare.model.evaluate({"day_of_year": np.array([float(day)])},
                                 {"start": np.array([0.0]), "length": np.array([0.0])})  # fmt: skip
    finally:
        bare.model.close()
    assert not ev.errors
    assert ev.outputs["temp_floor_decision"][0] > ctrl.nights[1]["temp_floor_decision"] + 0.2


def test_mpc3_state_miss_comes_from_the_shading_period(tmp_path):
    # the same day simulated in runs that end 0 or 5 days later: with EnergyPlus's default
    # shading (sun positions averaged over 20-day periods, cut at the run period's end) the
    # 21:00 states differ slightly; with the shading updated every day they are identical
    idf = tmp_path / "daily_shading.idf"
    idf.write_text(
        Path(slab.IDF).read_text() + "\nShadowCalculation,PolygonClipping,Periodic,1,15000;\n"
    )
    floors = {}
    for name, path in (("default", slab.IDF), ("daily", str(idf))):
        for extra in (0.0, 120.0):
            spec = slab_study.mpc3_problem([], 196, first_day=196).model.to_spec()
            spec.update(idf=path, horizon=spec["horizon"] + extra)
            model = model_from_spec(spec)
            try:
                controls = {"start": np.array([0.0]), "length": np.array([0.0])}
                ev = model.evaluate({"day_of_year": np.array([196.0])}, controls)
            finally:
                model.close()
            assert not ev.errors
            floors[name, extra] = float(ev.outputs["temp_floor_decision"][0])
    assert floors["daily", 0.0] == floors["daily", 120.0]
    assert 1e-4 < abs(floors["default", 0.0] - floors["default", 120.0]) < 0.05
