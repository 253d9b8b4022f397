"""The FMU adapter and plant on a real FMU (rc_tank, compiled from C here), checked in Python."""

from __future__ import annotations

import pickle
import shutil
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

import lookupmpc
from lookupmpc import Condition, ModelError, OptimizerSettings, Problem, SpecError
from lookupmpc.cases import get_case, rc_tank
from lookupmpc.models import model_from_spec
from lookupmpc.models._fmu_build import build_fmu, builtin_fmu_sources
from lookupmpc.models.fmu import FMUModel, FMUPlant, reduce_series

OUTPUTS = {
    "cost": {"units": "USD"},
    "energy_cost": {"units": "USD"},
    "temp_zone_end": {"variable": "temp_zone", "units": "degC"},
    "temp_tank_end": {"variable": "temp_tank"},
    "temp_tank_start": {"variable": "temp_tank", "reduce": "first"},
    "temp_zone_mean": {"variable": "temp_zone", "reduce": "mean"},
    "heat_discharged": {"variable": "q_discharge", "reduce": "integral", "units": "J"},
}


@pytest.fixture(scope="session")
def fmu_file(tmp_path_factory) -> Path:
    """The rc_tank FMU, compiled from its sources with the C compiler (once per session)."""
    return build_fmu(builtin_fmu_sources("rc_tank"), tmp_path_factory.mktemp("fmu") / "rc.fmu")


@pytest.fixture(scope="session")
def fmu3_file(tmp_path_factory) -> Path:
    """The FMI 3.0 build of rc_tank (same physics header)."""
    sources = builtin_fmu_sources("rc_tank_fmi3")
    return build_fmu(sources, tmp_path_factory.mktemp("fmu3") / "rc3.fmu")


@pytest.fixture(autouse=True)
def _fmu_cache(tmp_path_factory, monkeypatch):
    """Source folders build into a per-session cache, never into the user's home."""
    root = tmp_path_factory.getbasetemp() / "lookupmpc-cache"
    monkeypatch.setenv("LOOKUPMPC_CACHE", str(root))


def _model(fmu_file: Path, **changes) -> FMUModel:
    fields = dict(
        fmu=str(fmu_file),
        outputs=OUTPUTS,
        inputs={"temp_tank_init": "temp_tank"},
        stop_time=rc_tank.HORIZON,
        step_size=rc_tank.STEP,
    )
    fields.update(changes)
    return FMUModel(**fields)


POINTS = {
    "temp_out": np.array([-5.0, 5.0, 15.0, 0.0]),
    "temp_tank_init": np.array([30.0, 50.0, 70.0, 85.0]),
}
CONTROLS = {"u_charge": np.array([0.1, 0.5, 0.9, 0.0]), "u_discharge": np.array([0.3, 0.0, 1, 1])}


def test_built_fmu_is_a_valid_fmi2_fmu_with_its_sources(fmu_file):
    assert fmpy.validation.validate_fmu(str(fmu_file)) == []
    names = zipfile.ZipFile(fmu_file).namelist()
    assert "modelDescription.xml" in names and "sources/rc_tank.c" in names
    assert any(n.startswith(f"binaries/{fmpy.platform}/rc_tank.") for n in names)
    md = fmpy.read_model_description(str(fmu_file))
    assert md.coSimulation is not None and md.modelExchange is not None


def test_build_is_cached_by_source_digest_and_compile_errors_are_clear(tmp_path):
    sources = tmp_path / "src"
    shutil.copytree(builtin_fmu_sources("rc_tank"), sources)
    first = build_fmu(sources)
    stamp = first.stat().st_mtime_ns
    assert build_fmu(sources) == first and first.stat().st_mtime_ns == stamp  # reused
    with open(sources / "sources" / "rc_tank.c", "a") as f:
        f.write("\n/* edited */\n")
    second = build_fmu(sources)
    assert second != first and second.is_file()
    with open(sources / "sources" / "rc_tank.c", "a") as f:
        f.write("\nthis is not C;\n")
    with pytest.raises(ModelError, match=r"compiling the FMU 'rc_tank' failed .*error"):
        build_fmu(sources)


def test_fmi3_build_is_valid_and_shares_the_physics(fmu3_file):
    assert fmpy.validation.validate_fmu(str(fmu3_file)) == []
    md = fmpy.read_model_description(str(fmu3_file))
    assert md.fmiVersion == "3.0" and md.coSimulation and md.modelExchange
    assert any(
        n.startswith(f"binaries/{fmpy.platform_tuple}/")
        for n in zipfile.ZipFile(fmu3_file).namelist()
    )
    two, three = (
        builtin_fmu_sources(n) / "sources" / "rc_tank_physics.h"
        for n in ("rc_tank", "rc_tank_fmi3")
    )
    assert two.read_bytes() == three.read_bytes()


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
@pytest.mark.parametrize(("fmi_type", "rtol"), [("CoSimulation", 1e-13), ("ModelExchange", 2e-4)])
def test_outputs_match_the_same_model_in_python(fmu_file, fmu3_file, fmi, fmi_type, rtol):
    model = _model(fmu_file if fmi == "2.0" else fmu3_file, fmi_type=fmi_type)
    assert model.fmi_version == fmi
    ev = model.evaluate(POINTS, CONTROLS)
    assert ev.errors == {}
    py = rc_tank.rc_tank_model(**POINTS, **CONTROLS)
    for name in ("cost", "energy_cost", "temp_zone_end", "temp_tank_end"):
        np.testing.assert_allclose(ev.outputs[name], py[name], rtol=rtol, atol=1e-9)
    # The grid's initial state is the FMU state's start value, exactly.
    np.testing.assert_array_equal(ev.outputs["temp_tank_start"], POINTS["temp_tank_init"])


def test_reductions_over_the_horizon(fmu_file):
    model = _model(fmu_file)
    ev = model.evaluate(POINTS, CONTROLS)
    result = model.simulate_horizon(
        {"temp_out": 5.0, "temp_tank_init": 50.0, "u_charge": 0.5, "u_discharge": 0.0}
    )
    t = result["time"]
    assert t[0] == 0 and t[-1] == rc_tank.HORIZON and len(t) == 73  # every 300 s
    zone = result["temp_zone"]
    assert ev.outputs["temp_zone_mean"][1] == pytest.approx(np.trapezoid(zone, t) / t[-1])
    assert ev.outputs["heat_discharged"][1] == 0.0  # no discharge flow
    assert ev.outputs["heat_discharged"][3] > 0.0
    assert model.outputs["temp_tank_end"] == "degC"  # the FMU's unit when not given


def test_reduce_series():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    v = np.array([0.0, 2.0, 2.0, 6.0])
    assert reduce_series(t, v, "integral") == 1.0 + 2.0 + 8.0
    assert reduce_series(t, v, "mean") == 11.0 / 4
    assert reduce_series(t, v, "max", (0.5, 2.0)) == 2.0
    assert reduce_series(t, v, "first", (1.0, 4.0)) == 2.0
    with pytest.raises(ValueError, match="no output sample in the window"):
        reduce_series(t, v, "last", (5.0, 6.0))


def _small(engine: str, **changes) -> Problem:
    fields = dict(
        conditions=(
            Condition("temp_out", (-5.0, 10.0), "degC"),
            Condition("temp_tank_init", (35.0, 65.0), "degC"),
        ),
        # the cache on for every engine: nfev counts distinct points for each (the runner
        # turns it off for batched Python models unless the spec says)
        optimizer=OptimizerSettings(number_of_step_reduction=2, options={"cache": True}),
    )
    fields.update(changes)
    return rc_tank.problem(engine, **fields)


@pytest.fixture(scope="module")
def python_reference():
    """The small problem solved with the Python model (all 4 points batched per call)."""
    return lookupmpc.solve(_small("python"), executor=1, chunk_size=4).dataset


def test_fmu_optimum_per_grid_point_equals_the_python_model(fmu_file, python_reference):
    reference = python_reference
    problem = _small("fmu").replace(model=rc_tank.fmu_model(fmu=str(fmu_file)))
    ds = lookupmpc.solve(problem, executor=2, chunk_size=1).dataset
    for var in ("u_charge", "u_discharge", "nfev"):
        np.testing.assert_array_equal(ds[var].values, reference[var].values)
    for var in ("cost", "temp_tank_end"):
        np.testing.assert_allclose(ds[var].values, reference[var].values, rtol=1e-12)
    assert (ds["status"].values == 0).all()
    # Interior optima: the problem is not trivially at a bound everywhere.
    u = ds["u_charge"].values
    assert np.any((u > 0) & (u < 1))


def test_model_exchange_optimum_is_close_to_the_python_model(python_reference):
    reference = python_reference
    ds = lookupmpc.solve(_small("fmu-me"), executor=1).dataset
    # CVode's tolerance moves the optimum by at most a few final mesh steps (0.25 / 16).
    for var in ("u_charge", "u_discharge"):
        np.testing.assert_allclose(ds[var].values, reference[var].values, atol=3 * 0.25 / 16)
    np.testing.assert_allclose(ds["cost"].values, reference["cost"].values, rtol=1e-3)


def test_source_folder_builds_at_setup_in_every_worker(tmp_path, monkeypatch):
    monkeypatch.setenv("LOOKUPMPC_CACHE", str(tmp_path / "cache"))
    problem = _small(
        "fmu", conditions=(Condition("temp_out", (0.0,)), Condition("temp_tank_init", (50.0,)))
    )
    assert problem.model.fmu == "builtin:rc_tank"  # the shipped sources, not a binary
    table = lookupmpc.solve(problem, executor=2)
    assert (table.status == 0).all()
    assert len(list((tmp_path / "cache" / "fmu").glob("rc_tank-*.fmu"))) == 1


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_an_fmu_error_fails_that_point_only(fmu_file, fmu3_file, fmi):
    model = _model(fmu_file if fmi == "2" else fmu3_file)
    points = {"temp_out": np.array([0.0, 0.0, 0.0]), "temp_tank_init": np.array([50, 95, 50.0])}
    controls = {"u_charge": 0.2, "u_discharge": 0.5}
    ev = model.evaluate(points, controls)
    assert list(ev.errors) == [1]
    assert ev.errors[1] == (
        f"fmi{fmi}ExitInitializationMode failed with status 3 (error). FMU log: temp_tank = 95"
        " degC is above temp_tank_max = 90 degC"
    )
    assert np.isnan(ev.outputs["cost"][1])
    assert ev.outputs["cost"][0] == ev.outputs["cost"][2]  # the instance was re-made cleanly


def test_failed_grid_points_in_a_solve_keep_their_reason(fmu_file):
    problem = _small(
        "fmu",
        conditions=(Condition("temp_out", (0.0,)), Condition("temp_tank_init", (40.0, 95.0))),
    ).replace(model=rc_tank.fmu_model(fmu=str(fmu_file)))
    table = lookupmpc.solve(problem, executor=1)
    assert table.status.ravel().tolist() == [0, 1]
    (failure,) = table.failures()
    assert failure["temp_tank_init"] == 95.0
    assert "temp_tank = 95 degC is above temp_tank_max = 90 degC" in failure["error"]


def test_unknown_input_fails_with_the_settable_variables(fmu_file):
    ev = _model(fmu_file).evaluate(
        {"temp_outdoor": [0.0], "temp_tank_init": [40.0]}, {"u_charge": [0.0], "u_discharge": [0.0]}
    )
    assert "input(s) ['temp_outdoor'] are not variables of the FMU" in ev.errors[0]
    assert "'temp_out'" in ev.errors[0]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"fmu": "missing.fmu"}, r"model.fmu: no such file 'missing.fmu'"),
        ({"outputs": {"x": {"variable": "nope"}}}, r"model.outputs.x.variable: 'nope' is not a"),
        ({"outputs": {"x": {"reduce": "median"}}}, r"model.outputs.x.reduce: expected one of"),
        ({"inputs": {"u": "cost"}}, r"model.inputs.u: the FMU variable 'cost' cannot be set"),
        ({"parameters": {"nope": 1.0}}, r"model.parameters.nope: 'nope' is not a variable"),
        ({"fmi_type": "Scheduled"}, r"model.fmi_type: expected one of"),
        ({"stop_time": 0}, r"model.stop_time: expected > start_time"),
        ({"outputs": None}, r"model.outputs: required"),
    ],
)
def test_spec_errors_name_the_field(fmu_file, changes, message):
    with pytest.raises(SpecError, match=message):
        _model(fmu_file, **changes)


def test_from_toml_pickle_and_fingerprint(fmu_file, tmp_path):
    text = f"""
[problem]
name = "fmu_toml"
objective = "cost"
outputs = ["temp_tank_end"]

[model]
type = "fmu"
fmu = "{fmu_file}"
stop_time = 21600
step_size = 300
[model.inputs]
temp_tank_init = "temp_tank"
[model.parameters]
price = 0.30
[model.outputs.cost]
units = "USD"
[model.outputs.temp_tank_end]
variable = "temp_tank"

[[conditions]]
name = "temp_out"
values = [5.0]
[[conditions]]
name = "temp_tank_init"
values = [60.0]

[[controls]]
name = "u_charge"
lower = 0
upper = 1
initial = 0
step = 0.25
[[controls]]
name = "u_discharge"
lower = 0
upper = 1
initial = 0
step = 0.25

[optimizer]
number_of_step_reduction = 2
"""
    problem = Problem.from_toml(text)
    assert isinstance(problem.model, FMUModel)
    assert problem.model_outputs() == {"cost": "USD", "temp_tank_end": "degC"}
    table = lookupmpc.solve(problem, executor=1)
    assert (table.status == 0).all()
    expected = rc_tank.rc_tank_model(
        5.0,
        60.0,
        float(table.dataset["u_charge"].values.ravel()[0]),
        float(table.dataset["u_discharge"].values.ravel()[0]),
        price=0.30,  # the spec's parameter reached the FMU
    )["cost"]
    assert float(table.dataset["cost"].values.ravel()[0]) == pytest.approx(float(expected))
    model = problem.model
    clone = pickle.loads(pickle.dumps(model))
    rebuilt = model_from_spec(model.to_spec())
    assert clone.fingerprint() == model.fingerprint() == rebuilt.fingerprint()
    copy = tmp_path / "edited.fmu"
    shutil.copy(fmu_file, copy)
    with zipfile.ZipFile(copy, "a") as zf:
        zf.writestr("documentation/note.txt", "edited")
    edited = model_from_spec({**model.to_spec(), "fmu": str(copy)})
    assert edited.fingerprint() != model.fingerprint()


def test_timeout_runs_the_fmu_in_a_child_process(fmu_file):
    model = _model(fmu_file, timeout=30)
    ev = model.evaluate(POINTS, CONTROLS)
    model.close()
    direct = _model(fmu_file).evaluate(POINTS, CONTROLS)
    np.testing.assert_array_equal(ev.outputs["cost"], direct.outputs["cost"])


# ---------------------------------------------------------------------- the plant
@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
def test_plant_steps_carry_state_and_match_the_python_model(fmu_file, fmu3_file, fmi):
    plant = FMUPlant(_model(fmu_file if fmi == "2.0" else fmu3_file), step=rc_tank.STEP)
    assert plant.states == ("temp_zone", "temp_mass", "temp_tank", "energy_cost", "discomfort")
    assert plant.stateless is False and plant.outputs["temp_tank"] == "degC"
    states = plant.reset({"temp_tank": 60.0, "temp_zone": 19.0})
    assert states["temp_tank"] == 60.0 and states["temp_zone"] == 19.0
    zone, mass, tank = 19.0, 20.0, 60.0
    schedule = [(1.0, 0.0), (0.0, 1.0), (0.3, 0.2)] * 4  # controls change every step
    for u_charge, u_discharge in schedule:
        obs = plant.step({"u_charge": u_charge, "u_discharge": u_discharge}, {"temp_out": 2.0})
        one = rc_tank.rc_tank_model(
            2.0,
            tank,
            u_charge,
            u_discharge,
            temp_zone_init=zone,
            temp_mass_init=mass,
            horizon=rc_tank.STEP,
        )
        zone, tank = float(one["temp_zone_end"]), float(one["temp_tank_end"])
        mass = obs["temp_mass"]  # (the Python model reports no mass temperature)
        assert obs["temp_zone"] == pytest.approx(zone, rel=1e-13)
        assert obs["temp_tank"] == pytest.approx(tank, rel=1e-13)
    # A reset starts again from the given state, with the accumulators at zero.
    again = plant.reset({"temp_tank": 40.0})
    assert again["temp_tank"] == 40.0 and again["energy_cost"] == 0.0
    plant.close()


def test_plant_over_the_horizon_equals_one_horizon_evaluation(fmu_file):
    model = _model(fmu_file)
    plant = FMUPlant(model, step=rc_tank.STEP, states={"temp_tank_init": "temp_tank"})
    plant.reset({"temp_tank_init": 55.0})
    for _ in range(round(rc_tank.HORIZON / rc_tank.STEP)):
        obs = plant.step({"u_charge": 0.4, "u_discharge": 0.6}, {"temp_out": -2.0, "other": 1.0})
    ev = model.evaluate(
        {"temp_out": [-2.0], "temp_tank_init": [55.0]}, {"u_charge": [0.4], "u_discharge": [0.6]}
    )
    assert obs["cost"] == pytest.approx(float(ev.outputs["cost"][0]), rel=1e-13)
    assert obs["temp_tank_init"] == pytest.approx(float(ev.outputs["temp_tank_end"][0]))


def test_plant_errors_are_clear(fmu_file):
    plant = FMUPlant(_model(fmu_file), step=600)
    with pytest.raises(RuntimeError, match="temp_tank = 99 degC is above temp_tank_max"):
        plant.reset({"temp_tank": 99.0})
    plant.reset({"temp_tank": 50.0})
    with pytest.raises(SpecError, match=r"plant.controls.price: not an input of the FMU"):
        plant.step({"price": 1.0}, {"temp_out": 0.0})
    with pytest.raises(SpecError, match=r"initial_state: \['nope'\] are not states"):
        plant.reset({"nope": 1.0})
    with pytest.raises(SpecError, match=r"plant.step: expected a positive number"):
        FMUPlant(_model(fmu_file), step=0)
    plant.close()


def test_rc_tank_case_is_registered_and_its_spec_is_portable(tmp_path):
    problem = get_case("rc_tank")
    assert problem.n_points == 9 and isinstance(problem.model, FMUModel)
    assert problem.model.inputs == {"temp_tank_init": "temp_tank"}
    path = tmp_path / "rc_tank.toml"
    problem.to_toml(path)
    assert 'fmu = "builtin:rc_tank"' in path.read_text()
    again = Problem.from_toml(path)
    assert again.model.fingerprint() == problem.model.fingerprint()
    with pytest.raises(SpecError, match=r"model.fmu: no built-in FMU sources 'nope'"):
        FMUModel("builtin:nope", outputs={"cost": "USD"})


def test_closed_loop_simulate_with_a_lookup_controller(fmu_file):
    import pandas as pd

    from lookupmpc import LookupController
    from lookupmpc.simulate import simulate

    problem = rc_tank.problem("fmu", optimizer=OptimizerSettings(number_of_step_reduction=2))
    problem = problem.replace(model=rc_tank.fmu_model(fmu=str(fmu_file)))
    table = lookupmpc.solve(problem, executor=1)
    plant = FMUPlant(
        problem.model, step=3600, states={"temp_tank_init": "temp_tank"}, inputs=table.dims
    )
    index = pd.date_range("2021-01-01", periods=12, freq="h")
    weather = pd.DataFrame({"temp_out": np.linspace(-5.0, 10.0, 12)}, index=index)
    result = simulate(plant, LookupController(table), weather, initial_state={"temp_tank_init": 60})
    tank = result["temp_tank_init"].values  # what the controller saw at each step's start
    assert tank[0] == 60.0
    np.testing.assert_array_equal(tank[1:], result["temp_tank_end"].values[:-1])  # carried
    # The controls are the table's at the observed (outdoor, tank) conditions ...
    controller = LookupController(table)
    for t in (0, 5, 11):
        u = controller.step({"temp_out": weather["temp_out"].iloc[t], "temp_tank_init": tank[t]})
        assert float(np.asarray(u["u_charge"])) == pytest.approx(result["u_charge"].values[t])
    # ... and the plant's trajectory is the Python model stepped with those controls.
    zone, mass, tank_py = 20.0, 20.0, 60.0
    for t in range(12):
        one = rc_tank.rc_tank_model(
            weather["temp_out"].iloc[t],
            tank_py,
            result["u_charge"].values[t],
            result["u_discharge"].values[t],
            temp_zone_init=zone,
            temp_mass_init=mass,
            horizon=3600.0,
            step=3600.0,
        )
        zone, mass = float(one["temp_zone_end"]), float(one["temp_mass_end"])
        tank_py = float(one["temp_tank_end"])
        assert result["temp_tank_end"].values[t] == pytest.approx(tank_py, rel=1e-12)
        assert result["temp_zone_end"].values[t] == pytest.approx(zone, rel=1e-12)
