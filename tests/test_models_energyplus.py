"""The EnergyPlus model adapter and co-simulation plant, with the real engine (pyenergyplus).

Every run here is a real EnergyPlus simulation of one or two days (about 0.3-1 s each).
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from lookupmpc.cases import slab as slab_case
from lookupmpc.exceptions import SpecError
from lookupmpc.models import model_from_spec
from lookupmpc.models.energyplus import (
    EnergyPlusModel,
    EnergyPlusPlant,
    Expr,
    _overlap,
    bundled_models,
    engine_data_dir,
)

OFFICE = "bundled:RefBldgSmallOfficeNew2004_Chicago.idf"
CHICAGO = "bundled:USA_IL_Chicago-OHare.Intl.AP.725300_TMY3.epw"
SF = "bundled:USA_CA_San.Francisco.Intl.AP.724940_TMY3.epw"
# the slab model of chapter 5: package data of the slab case
SLAB = Path(slab_case.IDF)
KWH = 1 / 3.6e6
CLG = ["Schedule:Compact", "Schedule Value", "CLGSETP_SCH"]
OUTPUTS = {
    "hvac_kwh": {"meter": "Electricity:HVAC", "reduce": "sum", "scale": KWH, "units": "kWh"},
    "temp_core": {
        "variable": ["Zone Mean Air Temperature", "Core_ZN"],
        "reduce": "mean",
        "hours": [12, 18],
        "units": "degC",
    },
}


def office(**fields):
    spec = dict(
        idf=OFFICE,
        weather=CHICAGO,
        start="07-15 00:00",
        horizon=24,
        day_of_week="Tuesday",
        outputs=OUTPUTS,
    )
    spec.update(fields)
    return EnergyPlusModel(**spec)


def one(model, **inputs):
    ev = model.evaluate({}, {k: np.array([float(v)]) for k, v in inputs.items()})
    return {k: float(v[0]) for k, v in ev.outputs.items()}, ev.errors


def test_actuator_changes_the_output_and_reruns_are_identical():
    model = office(
        actuators=[{"actuator": CLG, "value": "clg", "start": 6, "length": 16, "otherwise": 26.7}]
    )
    try:
        cold, err_cold = one(model, clg=22.0)
        warm, err_warm = one(model, clg=26.0)
        again, _ = one(model, clg=22.0)
    finally:
        model.close()
    assert not err_cold and not err_warm
    # a lower cooling setpoint costs more HVAC electricity and gives a colder zone
    assert cold["hvac_kwh"] > warm["hvac_kwh"] * 1.2
    assert abs(cold["temp_core"] - 22.0) < 0.6 and abs(warm["temp_core"] - 26.0) < 0.6
    # a reused (reset) EnergyPlus state gives bit-identical results
    assert again == cold


def test_broken_idf_fails_the_point_with_its_error_text(tmp_path):
    text = (engine_data_dir() / "model" / OFFICE.split(":")[1]).read_text()
    # the core zone's people refer to a schedule that does not exist
    field = "!- Number of People Schedule Name"
    broken = text.replace(
        f"BLDG_OCC_SCH,            {field}", f"NO_SUCH_SCHEDULE,        {field}", 1
    )
    assert broken != text
    (tmp_path / "broken.idf").write_text(broken)
    model = EnergyPlusModel(
        idf="broken.idf", weather=CHICAGO, start="07-15", outputs=OUTPUTS, base_dir=tmp_path
    )
    ev = model.evaluate({}, {"x": np.array([1.0, 2.0])})
    model.close()
    assert np.isnan(ev.outputs["hvac_kwh"]).all()
    assert set(ev.errors) == {0, 1}
    # EnergyPlus 25.2 segfaults on this input: the isolated child dies, the point fails with
    # the severe errors of eplusout.err, and the next point gets a new child
    assert "NO_SUCH_SCHEDULE" in ev.errors[0] and "Severe" in ev.errors[0]
    assert "NO_SUCH_SCHEDULE" in ev.errors[1]


def test_runtime_fatal_fails_one_point_and_the_solve_goes_on():
    """Slab model: a radiant cooling setpoint below the heating one is fatal in EnergyPlus."""
    import lookupmpc

    spec = {
        "type": "energyplus",
        "idf": str(SLAB),
        "weather": SF,
        "start": "07-01 21:00",
        "horizon": 3,
        "actuators": [
            {
                "actuator": ["Schedule:Compact", "Schedule Value", "RadiantSysAvailSched"],
                "value": 1.0,
            },
            {
                "actuator": ["Schedule:Compact", "Schedule Value", "Radiant Heating Setpoints"],
                "value": 15.0,
            },
            {
                "actuator": ["Schedule:Compact", "Schedule Value", "Radiant Cooling Setpoints"],
                "value": "clg",
            },
        ],
        "outputs": {
            "temp_air": {"variable": ["Zone Mean Air Temperature", "EAST ZONE"], "units": "degC"}
        },
    }
    problem = lookupmpc.Problem(
        name="fatal",
        conditions=(lookupmpc.Condition("clg", (5.0, 20.0), "degC"),),
        controls=(lookupmpc.Control("u", 0.0, 1.0, initial=0.0, step=1.0),),
        model=model_from_spec(spec),
        objective="temp_air",
        optimizer=lookupmpc.OptimizerSettings(number_of_step_reduction=0, max_evaluations=2),
    )
    table = lookupmpc.solve(problem, executor=None, progress=False)
    ds = table.dataset
    assert np.isnan(float(ds["temp_air"].sel(clg=5.0)))
    assert np.isfinite(float(ds["temp_air"].sel(clg=20.0)))
    failures = table.failures()
    assert [f["clg"] for f in failures] == [5.0]
    assert "Severe" in failures[0]["error"] or "Fatal" in failures[0]["error"]


def test_timeout_and_retries_are_recorded():
    model = office(timeout=0.05, retries=1)
    out, errors = one(model)
    model.close()
    assert np.isnan(out["hvac_kwh"])
    assert errors[0].count("timeout after 0.05 s") == 2  # both attempts
    model = office(timeout=60.0)
    out, errors = one(model)
    model.close()
    assert not errors and out["hvac_kwh"] > 0


def test_partial_timestep_overlap_is_scaled():
    """A window starting inside a timestep scales the value by the overlap (weather actuator)."""
    model = office(
        horizon=2,
        actuators=[
            {
                "actuator": ["Weather Data", "Outdoor Dry Bulb", "Environment"],
                "value": 40.0,
                "otherwise": 20.0,
                "start": "s",
                "length": 1.0,
            }
        ],
        outputs={
            "first": {
                "variable": ["Site Outdoor Air Drybulb Temperature", "Environment"],
                "reduce": "first",
                "units": "degC",
            },
            "mean": {
                "variable": ["Site Outdoor Air Drybulb Temperature", "Environment"],
                "reduce": "mean",
                "units": "degC",
            },
        },
    )
    try:
        # timestep 10 min: a window from 0.05 h covers 70 % of the first timestep
        scaled, _ = one(model, s=0.05)
        whole, _ = one(model, s=0.0)
    finally:
        model.close()
    assert scaled["first"] == pytest.approx(20.0 + 20.0 * 0.7, abs=1e-6)
    assert whole["first"] == pytest.approx(40.0, abs=1e-6)
    # the window is exactly 1 h of 2 in both cases: the mean does not depend on the start
    assert scaled["mean"] == pytest.approx(30.0, abs=1e-6)
    assert whole["mean"] == pytest.approx(30.0, abs=1e-6)


def test_initialization_period_hits_its_state_targets():
    model = EnergyPlusModel(
        idf=str(SLAB),
        weather=SF,
        start="07-01 21:00",
        horizon=2,
        initialization={
            "days": 1,
            "knobs": {
                "temp_out_init": {
                    "actuator": ["Weather Data", "Outdoor Dry Bulb", "Environment"],
                    "lower": -20.0,
                    "upper": 50.0,
                    "initial": 20.0,
                    "gain": 0.74,
                    "units": "degC",
                }
            },
            "targets": {
                "temp_floor": {
                    "variable": ["Surface Inside Face Temperature", "Zn002:Flr001"],
                    "tolerance": 0.01,
                    "units": "degC",
                }
            },
        },
        outputs={
            "temp_air": {"variable": ["Zone Mean Air Temperature", "EAST ZONE"], "units": "degC"}
        },
    )
    try:
        ev = model.evaluate({"temp_floor": np.array([21.0, 25.0])}, {})
    finally:
        model.close()
    assert not ev.errors
    achieved = ev.outputs["temp_floor_achieved"]
    assert np.all(np.abs(achieved - [21.0, 25.0]) <= 0.01)
    # a warmer floor needs a warmer initialization weather
    assert ev.outputs["temp_out_init"][1] > ev.outputs["temp_out_init"][0] + 2.0
    assert model.outputs["temp_floor_achieved"] == "degC"


def test_plant_with_constant_controller_reproduces_the_schedule():
    """Co-simulation with a constant 24 °C equals the IDF whose schedule says 24 °C."""
    schedules = {"CLGSETP_SCH": 24.0}
    bare = office(schedules=schedules, horizon=24)
    reference, errors = one(bare)
    bare.close()
    assert not errors
    model = office(
        schedules=schedules,
        actuators=[
            {
                "actuator": ["Schedule:Constant", "Schedule Value", "CLGSETP_SCH"],
                "value": "clg",
                "warmup": True,
            }
        ],
    )
    plant = EnergyPlusPlant(
        model,
        step_hours=1.0,
        period=("07-15", "07-15"),
        day_of_week="Tuesday",
        states={"temp_core": ["Zone Mean Air Temperature", "Core_ZN"]},
        warmup_controls={"clg": 24.0},
    )

    class Constant:
        name = "constant"

        def step(self, observation):
            return {"clg": 24.0}

    ds = plant.run(Constant())
    model.close()
    assert ds.sizes["time"] == 24
    assert float(ds["hvac_kwh"].sum()) == pytest.approx(reference["hvac_kwh"], rel=1e-9)
    assert np.isfinite(ds["temp_core"]).all()
    # a different constant changes the result: the actuator is live
    with pytest.raises(SpecError, match="warmup_controls"):
        EnergyPlusPlant(model, period=("07-15", "07-15")).reset()
    plant2 = EnergyPlusPlant(
        model,
        step_hours=6.0,
        period=("07-15", "07-15"),
        day_of_week="Tuesday",
        warmup_controls={"clg": 24.0},
    )
    first = plant2.reset()
    assert first == {}
    totals = [plant2.step({"clg": 27.0}, {})["hvac_kwh"] for _ in range(4)]
    plant2.close()
    model.close()
    assert sum(totals) < reference["hvac_kwh"] * 0.9


def test_plant_run_in_the_callback_equals_stepping_from_another_thread():
    """run() calls the controller inside EnergyPlus's callback; reset/step hand off between
    threads: the same controls, outputs and states, and a controller's error keeps its type."""
    model = office(
        actuators=[
            {"actuator": ["Schedule:Compact", "Schedule Value", "CLGSETP_SCH"], "value": "clg"}
        ],
    )

    def make():
        return EnergyPlusPlant(
            model,
            step_hours=3.0,
            period=("07-15", "07-15"),
            day_of_week="Tuesday",
            states={"temp_core": ["Zone Mean Air Temperature", "Core_ZN"]},
        )

    class Varying:
        name = "varying"

        def step(self, observation):  # reacts to the time and to the observed state
            t, core = observation["t"], observation.get("temp_core", 24.0)
            return {"clg": 23.0 + (t // 3) % 3 + (0.5 if core > 24.5 else 0.0)}

    inline = make().run(Varying())
    stepped = make()
    last = stepped.reset()
    rows = []
    for k in range(8):
        u = Varying().step({**last, "t": 3.0 * k})
        last = stepped.step(u, {})
        rows.append({**u, **last})
    stepped.close()
    assert inline.sizes["time"] == 8
    assert len(set(np.round(inline["clg"].values, 6))) >= 3  # the controls really varied
    for key in ("clg", "hvac_kwh", "temp_core"):
        np.testing.assert_allclose(inline[key].values, [r[key] for r in rows], rtol=1e-12)

    class Broken:
        def step(self, observation):
            raise ZeroDivisionError("controller bug")

    with pytest.raises(ZeroDivisionError, match="controller bug"):
        make().run(Broken())
    model.close()


def test_keep_runs_keeps_the_run_folder(monkeypatch):
    monkeypatch.setenv("LOOKUPMPC_KEEP_RUNS", "1")
    model = office(horizon=1)
    one(model)
    work = model.work_dir
    model.close()
    assert work is not None and any(work.glob("run-*/eplusout.err"))
    monkeypatch.delenv("LOOKUPMPC_KEEP_RUNS")
    import shutil

    shutil.rmtree(work)
    model = office(horizon=1)
    one(model)
    work = model.work_dir
    assert work is not None and not any(work.glob("run-*"))
    model.close()
    assert not work.exists()


def test_unknown_actuator_names_similar_ones():
    model = office(actuators=[{"actuator": ["Schedule:Compact", "Schedule Value", "CLGSETP"],
                               "value": 24.0}])  # fmt: skip
    _, errors = one(model)
    model.close()
    assert "not found" in errors[0] and "CLGSETP_SCH" in errors[0]


def test_spec_round_trip_pickle_and_fingerprint(tmp_path):
    model = office(actuators=[{"actuator": CLG, "value": "clg"}])
    spec = model.to_spec()
    again = model_from_spec(spec)
    assert again.to_spec() == spec
    assert pickle.loads(pickle.dumps(model)).to_spec() == spec
    # the fingerprint follows the IDF's contents
    idf = tmp_path / "m.idf"
    idf.write_text((engine_data_dir() / "model" / OFFICE.split(":")[1]).read_text())
    a = EnergyPlusModel(idf="m.idf", weather=CHICAGO, outputs=OUTPUTS, base_dir=tmp_path)
    fp = a.fingerprint()
    idf.write_text(idf.read_text() + "\n! edited\n")
    assert a.fingerprint() != fp
    assert "RefBldgSmallOfficeNew2004_Chicago.idf" in bundled_models()


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"outputs": {"x": {"meter": "Electricity:HVAC"}}}, "outputs.x.units"),
        ({"outputs": {"x": {"units": "kWh"}}}, "exactly one of meter"),
        ({"outputs": {"x": {"units": "1", "meter": "m", "reduce": "median"}}}, "reduce"),
        ({"actuators": [{"actuator": ["a", "b"], "value": 1}]}, "actuators[0].actuator"),
        ({"actuators": [{"actuator": ["a", "b", "c"], "value": "__import__('os')"}]},
         "unknown function"),
        ({"actuators": [{"actuator": ["a", "b", "c"], "value": 1, "partial": "scale"}]},
         "otherwise"),
        ({"start": "13-01"}, "model.start"),
        ({"horizon": -1}, "model.horizon"),
        ({"idf": "missing.idf"}, "model.idf"),
        ({"idf": "bundled:Nope.idf"}, "no bundled file"),
        ({"day_of_week": "Funday"}, "model.day_of_week"),
    ],
)  # fmt: skip
def test_spec_errors_name_the_field(fields, message):
    with pytest.raises(SpecError) as info:
        office(**fields)
    assert message in str(info.value)


def test_expressions_and_overlap():
    e = Expr("max(a, 2) * 3 + (1 if t > 0 else 0)", "x")
    assert e({"a": 1.0, "t": 1.0}) == 7.0
    assert e.timed
    with pytest.raises(SpecError, match="not inputs"):
        Expr("a + b", "x")({"a": 1.0})
    assert _overlap(0.0, 1 / 6, 0.05, 1.0) == pytest.approx(0.7)
    assert _overlap(1.0, 1 / 6, 0.05, 1.0) == pytest.approx(0.3)
    assert _overlap(2.0, 1 / 6, 0.05, 1.0) == 0.0


def test_core_imports_without_the_engine_module():
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['pyenergyplus'] = None; import lookupmpc;"
        " from lookupmpc.cases import CASES; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ})  # fmt: skip
    assert out.stdout.strip() == "ok", out.stderr


def test_hard_sizing_switches_sizing_off_with_the_same_result():
    spec = dict(
        idf=str(SLAB),
        weather=SF,
        start="07-01 21:00",
        horizon=6,
        outputs={
            "temp_air": {"variable": ["Zone Mean Air Temperature", "EAST ZONE"], "units": "degC"}
        },
    )
    sized = EnergyPlusModel(**spec, hard_size=True)
    plain = EnergyPlusModel(**spec)
    try:
        a, _ = one(sized)
        b, _ = one(plain)
        sized.setup()
    finally:
        sized.close()
        plain.close()
    # the 6 autosized radiant capacities are fixed from the sizing run, sizing is then off
    assert sized.hard_sized == (6, True)
    assert a["temp_air"] == pytest.approx(b["temp_air"], rel=1e-6)
