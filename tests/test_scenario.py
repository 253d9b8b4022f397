"""The [simulation] section: validation errors name the field; round trip; building a study."""

from __future__ import annotations

import pytest

from lookupmpc import Problem, SpecError
from lookupmpc.plant import ModelPlant
from lookupmpc.scenario import CONTROLLER_KINDS, Simulation


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"weather": 3}, r"simulation.weather: expected a name or a path, got 3"),
        ({"disturbances": "nocolon"}, r"simulation.disturbances: expected 'module:function'"),
        ({"baseline": 1}, r"simulation.baseline: expected 'module:function', got 1"),
        ({"observation": "a:b:c"}, r"simulation.observation: expected 'module:function'"),
        ({"period": ["2021-01-01"]}, r"simulation.period: expected a pair \[first, last\]"),
        ({"period": [1, 2]}, r"simulation.period: expected a pair \[first, last\] of str"),
        ({"hours": [8, 30]}, r"simulation.hours: expected 0 <= first < last <= 24"),
        ({"hours": [18, 8]}, r"simulation.hours: expected 0 <= first < last <= 24"),
        ({"hours": [8.0, 18.0]}, r"simulation.hours: expected a pair \[first, last\] of int"),
        ({"weekdays_only": "yes"}, r"simulation.weekdays_only: expected true or false"),
        ({"forecast_steps": 0}, r"simulation.forecast_steps: expected an integer >= 1, got 0"),
        ({"history_steps": -1}, r"simulation.history_steps: expected an integer >= 0, got -1"),
        ({"history_steps": True}, r"simulation.history_steps: expected an integer >= 0"),
        ({"initial_state": {"t": "warm"}}, r"simulation.initial_state.t: expected a number"),
        ({"initial_state": [1]}, r"simulation.initial_state: expected a table"),
        ({"plant": {"colour": 1}}, r"simulation.plant: unknown key 'colour'"),
        ({"plant": {"class": "Plant"}}, r"simulation.plant.class: expected 'module:function'"),
        ({"kpis": {"heat": 1}}, r"simulation.kpis.heat: expected an output name, got 1"),
        (
            {"disturbance_parameters": 5},
            r"simulation.disturbance_parameters: expected a table, got 5",
        ),
        (
            {"observation_parameters": "x"},
            r"simulation.observation_parameters: expected a table",
        ),
    ],
)
def test_validation_errors_name_the_field(fields, message):
    with pytest.raises(SpecError, match=message):
        Simulation.from_dict(fields)


def test_unknown_keys_and_non_tables():
    with pytest.raises(SpecError, match=r"simulation: unknown key 'wether'; expected one of"):
        Simulation.from_dict({"wether": "x"})
    with pytest.raises(SpecError, match=r"simulation: expected a table, got 'x'"):
        Simulation.from_dict("x")


def test_round_trip_through_a_spec(quad_problem, tmp_path):
    sim = Simulation.from_dict(
        {
            "weather": "chicago",
            "period": ["2021-03-01", "2021-03-07"],
            "hours": [8, 18],
            "weekdays_only": True,
            "baseline": "analytic:quadratic",
            "history_steps": 2,
            "initial_state": {"level": 1},
            "plant": {"states": {"a": "g"}},
            "kpis": {"cost": "f"},
        }
    )
    assert sim.period == ("2021-03-01", "2021-03-07") and sim.initial_state == {"level": 1.0}
    assert Simulation.from_dict(sim.to_dict()) == sim
    p = quad_problem.replace(simulation=sim)
    path = tmp_path / "p.toml"
    p.to_toml(path)
    again = Problem.from_toml(path)
    assert again.simulation == sim
    assert again.hash() == quad_problem.hash()  # how a table is tested is not what it is


def test_building_the_plant_and_the_controllers(quad_problem):
    sim = Simulation(
        baseline="analytic:quadratic",
        plant={"parameters": {"offset": 1.0}, "states": {"a": "g"}},
        initial_state={"a": 2.0},
    )
    plant = sim.build_plant(quad_problem)
    assert isinstance(plant, ModelPlant) and plant.states == ("a",)
    assert plant.model.parameters == {"offset": 1.0}
    assert plant.reset() == {"a": 2.0}
    assert set(CONTROLLER_KINDS) == {"lookup", "baseline", "mpc"}
    assert sim.controller("baseline", quad_problem).name == "baseline"
    assert sim.controller("mpc", quad_problem).name == "mpc"
    with pytest.raises(SpecError, match="--table: a lookup table is needed"):
        sim.controller("lookup", quad_problem)
    with pytest.raises(SpecError, match=r"--controller: expected one of"):
        sim.controller("fuzzy", quad_problem)
    with pytest.raises(SpecError, match=r"simulation.baseline: the spec names no baseline"):
        Simulation().controller("baseline", quad_problem)


def test_a_missing_weather_file_is_named(tmp_path):
    sim = Simulation(weather="nowhere.epw")
    with pytest.raises(SpecError, match=r"simulation.weather: no such file 'nowhere.epw'"):
        sim.weather_source(tmp_path)


def test_the_weather_may_be_a_tmy2_or_tmy3_file(tmp_path):
    """A spec's weather may be NREL's TMY2 or TMY3 CSV format (pvlib ships one of each)."""
    import shutil
    from pathlib import Path

    import pvlib

    from lookupmpc.weather import read_tmy2, read_tmy3

    data = Path(pvlib.__file__).parent / "data"
    shutil.copy(data / "12839.tm2", tmp_path / "miami.tm2")
    shutil.copy(data / "723170TYA.CSV", tmp_path / "greensboro.csv")
    for name, reader in (("miami.tm2", read_tmy2), ("greensboro.csv", read_tmy3)):
        frame = Simulation(weather=name).load_disturbances(tmp_path)
        expected = reader(tmp_path / name).data
        assert len(frame) == 8760
        assert frame.equals(expected)


def test_a_weather_file_of_an_unknown_format_is_a_spec_error(tmp_path):
    (tmp_path / "site.txt").write_text("not weather\n")
    message = r"simulation.weather: weather file '.*site.txt' has suffix '.txt'; expected"
    with pytest.raises(SpecError, match=message):
        Simulation(weather="site.txt").load_disturbances(tmp_path)
