"""Massive-slab pre-cooling in EnergyPlus: conditions parametrization (dissertation chapter 5).

The EnergyPlus example ``RadLoTempHydrCoolTower.idf`` (three zones, 130 m², a hydronic
low-temperature radiant floor whose "chilled" water comes from a cooling tower only; shipped
as package data with its provenance and the EnergyPlus license) is the black-box model. Every
night at 21:00 the controller picks when to start charging the slab (``start``, 0-10 h after
21:00) and for how long (``length``, 0-10 h); outside the charge window the radiant system is
off and the slab floats. The objective is the mean PPD (Fanger) of the East zone over the
occupied timesteps of the next day (dissertation section 5.1.1).

Conditions parametrization (sections 5.1.3-5.1.4, Table 5), 6 grid dimensions:

* ``temp_floor``: East-zone floor surface temperature at 21:00 [°C];
* ``dtemp_zone``: East-zone air minus floor temperature at 21:00 [K];
* ``day1_max``, ``day1_range``, ``day2_max``, ``day2_range``: the 48 h forecast reduced to
  each day's maximum dry bulb and range (:mod:`lookupmpc.parametrize`, fitted on the San
  Francisco TMY3; every other weather field follows from them).

EnergyPlus cannot set states, so each evaluation simulates an *initialization day* before
21:00 with two knobs held constant through warm-up and that day, found by Broyden's method
(adapter's ``[model.initialization]``): the outdoor dry bulb (moves the floor, about 0.74 K
per K) and the East zone's equipment power (moves the air against the floor). The knobs are
cached per state target in each worker, so only the first evaluation of a state costs the
search.

Charging is "forced on" by availability 1, heating setpoint 0 °C and cooling setpoint 10 °C
(a cooling setpoint below the heating one is fatal in EnergyPlus), and off by availability 0.

Examples
--------
>>> from lookupmpc.cases import slab
>>> slab.problem().n_points
2880
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from ..optimize.base import OptimizerSettings
from ..problem import Condition, Control, Problem

__all__ = [
    "AVAILABILITY",
    "CONTROLS",
    "DATA_DIR",
    "DAY2",
    "IDF",
    "TABLE5",
    "TABLE5_DISSERTATION",
    "WEATHER",
    "Basecase1",
    "Basecase2",
    "ConstantController",
    "charge_actuators",
    "closed_loop",
    "grid_axes",
    "kpis",
    "model_inputs",
    "model_spec",
    "ppd_outputs",
    "problem",
    "slab_weather",
    "solve_table",
]

DATA_DIR = Path(__file__).parent / "data" / "slab"
IDF = str(DATA_DIR / "RadLoTempHydrCoolTower.idf")
WEATHER = "bundled:USA_CA_San.Francisco.Intl.AP.724940_TMY3.epw"
#: The model's calendar: the initialization day is a Monday (07-14), the horizon starts on the
#: Tuesday at 21:00 and the objective day (07-16) is a Wednesday, an occupied weekday.
START = "07-15 21:00"
DAY1 = "2021-07-16"
FIRST_WEEKDAY = "Monday"
EAST_FLOOR = ["Surface Inside Face Temperature", "Zn002:Flr001"]
EAST_AIR = ["Zone Mean Air Temperature", "EAST ZONE"]
PPD = ["Zone Thermal Comfort Fanger Model PPD", "EAST ZONE"]
OCCUPIED = ["People Occupant Count", "EAST ZONE", ">", 0]
#: The radiant floors' availability (1 inside a charge window, 0 outside).
AVAILABILITY = ["Schedule:Compact", "Schedule Value", "RadiantSysAvailSched"]
_SCHED = "Schedule:Compact"
#: The forecast of day 2: after the objective's window (declared ``affects_optimum = false``).
DAY2 = ("day2_max", "day2_range")

#: Table 5 of the dissertation as printed (its step sizes for the floor and range rows are
#: garbled; these are the ones that give its 2880 points: 4 x 4 x 5 x 4 x 3 x 3).
TABLE5_DISSERTATION: dict[str, tuple[float, ...]] = {
    "temp_floor": (20.0, 22.0, 24.0, 26.0),
    "dtemp_zone": (2.0, 2.5, 3.0, 3.5),
    "day1_max": (16.0, 20.0, 24.0, 28.0, 32.0),
    "day1_range": (4.0, 8.0, 12.0, 16.0),
    "day2_max": (16.0, 24.0, 32.0),
    "day2_range": (4.0, 10.0, 16.0),
}
#: The grid used here: Table 5's shape (2880 points, same weather axes), with the two state
#: axes moved to the states this model visits at 21:00 in San Francisco summers (floor 24-30
#: °C, air 0-1.5 K *below* the floor; measured in closed loop, see docs/results-slab.md). On
#: Table 5's state axes the closed loop would always sit outside the grid.
TABLE5: dict[str, tuple[float, ...]] = {
    "temp_floor": (24.0, 26.0, 28.0, 30.0),
    "dtemp_zone": (-1.5, -1.0, -0.5, 0.0),
    "day1_max": (16.0, 20.0, 24.0, 28.0, 32.0),
    "day1_range": (4.0, 8.0, 12.0, 16.0),
    "day2_max": (16.0, 24.0, 32.0),
    "day2_range": (4.0, 10.0, 16.0),
}
_UNITS = {
    "temp_floor": ("degC", "East-zone floor surface temperature at 21:00"),
    "dtemp_zone": ("K", "East-zone air minus floor temperature at 21:00"),
    "day1_max": ("degC", "Maximum outdoor dry bulb, day 1 (the next day)"),
    "day1_range": ("K", "Outdoor dry-bulb range, day 1"),
    "day2_max": ("degC", "Maximum outdoor dry bulb, day 2"),
    "day2_range": ("K", "Outdoor dry-bulb range, day 2"),
}

CONTROLS = (
    Control("start", 0.0, 10.0, initial=4.0, step=2.0, units="h",
            long_name="Charge start, hours after 21:00"),
    Control("length", 0.0, 10.0, initial=4.0, step=2.0, units="h",
            long_name="Charge length"),
)  # fmt: skip


def grid_axes(points: int | None = None) -> dict[str, tuple[float, ...]]:
    """Table 5's axes, or a reduced grid of ``points`` values per dimension (ends kept)."""
    if points is None:
        return dict(TABLE5)
    out = {}
    for k, v in TABLE5.items():
        n = min(points, len(v))
        idx = np.unique(np.round(np.linspace(0, len(v) - 1, n)).astype(int))
        out[k] = tuple(v[i] for i in idx)
    return out


@functools.lru_cache(maxsize=1)
def _param() -> Any:
    from ..parametrize import fitted

    return fitted("san_francisco")


def slab_weather(
    day1_max: float, day1_range: float, day2_max: float, day2_range: float
) -> pd.DataFrame:
    """The 48 h weather of a grid point (days 1 and 2 after the 21:00 decision).

    The parametrization of :mod:`lookupmpc.parametrize` (San Francisco TMY3): hourly
    temperature from the normalized daily curve between each day's max and min, the other
    fields from their fitted correlations or hourly means. The rows replace the TMY3's on
    07-16 and 07-17; the hours before (the initialization day and 00:00-21:00 of the
    decision day) keep the TMY3's, except the dry bulb, which the initialization knob holds.

    Parameters
    ----------
    day1_max, day2_max : float
        Daily maximum outdoor dry bulb. [°C]
    day1_range, day2_range : float
        Daily range of the outdoor dry bulb. [K]
    """
    from ..weather import WEATHER_COLUMNS

    point = {"day1_max": day1_max, "day1_range": day1_range,
             "day2_max": day2_max, "day2_range": day2_range}  # fmt: skip
    frame: pd.DataFrame = _param().hourly(point, DAY1, columns=WEATHER_COLUMNS)
    return frame


def model_inputs(**conditions: Any) -> dict[str, Any]:
    """The problem's parametrization: adds ``temp_zone = temp_floor + dtemp_zone`` [°C]."""
    out = dict(conditions)
    out["temp_zone"] = np.asarray(conditions["temp_floor"]) + np.asarray(conditions["dtemp_zone"])
    return out


def charge_actuators(start: str = "start", length: str = "length") -> list[dict[str, Any]]:
    """Radiant floors forced on in the window ``[start, start + length)`` (expressions of the
    inputs [h]), off outside, at the timestep's resolution (``partial = "nearest"``)."""
    win = {"start": start, "length": length, "partial": "nearest"}
    return [
        {"actuator": list(AVAILABILITY), "value": 1.0,
         "otherwise": 0.0, **win},
        {"actuator": [_SCHED, "Schedule Value", "Radiant Heating Setpoints"], "value": 0.0,
         **win},
        {"actuator": [_SCHED, "Schedule Value", "Radiant Cooling Setpoints"], "value": 10.0,
         **win},
    ]  # fmt: skip


def ppd_outputs(start: float | None, length: float | None) -> dict[str, Any]:
    """The objective ``ppd`` (mean occupied PPD of the East zone [%]), ``ppd_max`` and
    ``temp_air_occupied`` [°C], over ``[start, start + length)`` hours after the horizon start
    (``None``: each reduction's whole span)."""
    win = {} if start is None else {"start": start, "length": length}
    return {
        "ppd": {"variable": PPD, "reduce": "mean", "where": OCCUPIED, "units": "%", **win},
        "ppd_max": {"variable": PPD, "reduce": "max", "where": OCCUPIED, "units": "%", **win},
        "temp_air_occupied": {"variable": EAST_AIR, "reduce": "mean", "where": OCCUPIED,
                              "units": "degC", **win},
    }  # fmt: skip


def model_spec(
    horizon: float = 27.0,
    warmup_days: int | None = 1,
    weather: str = WEATHER,
    timeout: float | None = 120.0,
    isolate: bool = False,
) -> dict[str, Any]:
    """The ``[model]`` table: one EnergyPlus run from the initialization day to the horizon.

    Parameters
    ----------
    horizon : float
        Hours simulated after 21:00. The objective ends at 24:00 of day 1 (27 h): a forward
        simulation cannot let day 2's weather change it, so the default stops there; 48
        simulates the dissertation's whole prediction horizon (same objective). [h]
    warmup_days : int, optional
        Minimum warm-up days (``None``: the IDF's). With the knobs held constant the warm-up
        converges on its own tolerances, so 1 is valid and the fastest.
    isolate : bool
        Run evaluations in a child process (protects the worker from an engine crash).
    """
    init = {
        "days": 1,
        "max_runs": 8,
        "knobs": {
            "temp_out_init": {"actuator": ["Weather Data", "Outdoor Dry Bulb", "Environment"],
                              "lower": -20.0, "upper": 50.0, "initial": 15.0, "gain": 0.74,
                              "units": "degC"},
            "gain_init": {"actuator": ["ElectricEquipment", "Electricity Rate",
                                       "EAST ZONE ElecEq 1"],
                          "lower": -4000.0, "upper": 8000.0, "initial": 0.0, "gain": 0.002,
                          "units": "W"},
        },
        "targets": {
            "temp_floor": {"variable": EAST_FLOOR, "tolerance": 0.01, "units": "degC"},
            "temp_zone": {"variable": EAST_AIR, "tolerance": 0.02, "units": "degC"},
        },
    }  # fmt: skip
    spec: dict[str, Any] = {
        "type": "energyplus",
        "idf": IDF,
        "weather": "lookupmpc.cases.slab:slab_weather",
        "weather_base": weather,
        "weather_inputs": ["day1_max", "day1_range", "day2_max", "day2_range"],
        "start": START,
        "day_of_week": FIRST_WEEKDAY,
        "horizon": horizon,
        "isolate": isolate,
        "actuators": charge_actuators(),
        "initialization": init,
        "outputs": ppd_outputs(3.0, 24.0),
    }
    if warmup_days is not None:
        spec["warmup_days"] = warmup_days
    if timeout is not None:
        spec["timeout"] = timeout
    return spec


def problem(
    axes: Mapping[str, Sequence[float]] | None = None,
    optimizer: OptimizerSettings | None = None,
    warm_start: bool = True,
    **model_options: Any,
) -> Problem:
    """The slab lookup-table problem (default: Table 5, 2880 points).

    Parameters
    ----------
    axes : mapping, optional
        Grid values per condition (default :data:`TABLE5`; :func:`grid_axes` gives reduced
        grids).
    optimizer : OptimizerSettings, optional
        Default: coordinate GPS Hooke-Jeeves, mesh divider 2, 2 step reductions (final mesh
        0.5 h from the 2 h step: three 10-minute timesteps), warm starts from solved
        neighbours (coarse sub-grid first).
    warm_start : bool
        Warm starts of the default optimizer.
    **model_options
        Passed to :func:`model_spec` (``horizon``, ``warmup_days``, ``isolate``...).
    """
    from ..models import model_from_spec

    axes = dict(axes or TABLE5)
    # day 2 lies after the objective's window: declared not to affect the optimum, so a
    # solve optimizes the first day-2 values only and copies the optima along (see solve_table)
    conditions = tuple(
        Condition(name, tuple(float(x) for x in axes[name]), *_UNITS[name],
                  affects_optimum=name not in DAY2)
        for name in TABLE5
    )  # fmt: skip
    opt = optimizer or OptimizerSettings(
        poll="coordinate",
        mesh_size_divider=2,
        number_of_step_reduction=2,
        options={"warm_start": True} if warm_start else {},
    )
    return Problem(
        name="slab",
        description=(
            "Radiant slab pre-cooling (EnergyPlus RadLoTempHydrCoolTower, San Francisco):"
            " overnight charge start and length minimizing the next day's mean occupied PPD"
            " of the East zone; 6 parametrized conditions (dissertation ch. 5)."
        ),
        conditions=conditions,
        controls=CONTROLS,
        model=model_from_spec(model_spec(**model_options)),
        objective="ppd",
        outputs=("ppd_max", "temp_air_occupied", "temp_floor_achieved", "temp_zone_achieved",
                 "temp_out_init", "gain_init"),
        parametrization="lookupmpc.cases.slab:model_inputs",
        optimizer=opt,
    )  # fmt: skip


# ---------------------------------------------------------------------------- closed loop
class ConstantController:
    """The same charge every night (``start``, ``length`` [h])."""

    def __init__(self, start: float, length: float, name: str = "constant") -> None:
        self.start, self.length, self.name = float(start), float(length), name
        self.diagnostics: dict[str, Any] = {}

    def step(self, observation: Mapping[str, Any]) -> dict[str, float]:
        return {"start": self.start, "length": self.length}

    def reset(self) -> None:
        """Nothing to reset."""


class Basecase1:
    """No day-ahead prediction: charge from 21:00 + 3 h for a length that varies monthly.

    The dissertation says only that basecase1 "does not use any day-ahead prediction and its
    charge length varies monthly"; the lengths here (June 5 h, July 6 h, August 7 h,
    September 6 h; 4 h otherwise) follow San Francisco's late-summer peak.
    """

    name = "basecase1"
    LENGTH: ClassVar[dict[int, float]] = {6: 5.0, 7: 6.0, 8: 7.0, 9: 6.0}

    def __init__(self) -> None:
        self.diagnostics: dict[str, Any] = {}

    def step(self, observation: Mapping[str, Any]) -> dict[str, float]:
        month = int(observation.get("month", 7))
        return {"start": 3.0, "length": self.LENGTH.get(month, 4.0)}

    def reset(self) -> None:
        """Nothing to reset."""


class Basecase2:
    """A rule read off the lookup table: charge length from the next day's maximum.

    ``length = clip(0.5 (day1_max - 14 °C) + 0.5 (temp_floor - 22 °C), 0, 10)`` hours, timed
    to end at 09:00 (start = min(12 h - length, 10 h)), just before the morning condensation
    cut-off (about 09:20): the table's optima charge long on warm days and as late as the
    cut-off allows. The dissertation's basecase2 was also "derived after learning from the
    lookup table visualizations"; its rule is not given.
    """

    name = "basecase2"

    def __init__(self) -> None:
        self.diagnostics: dict[str, Any] = {}

    def step(self, observation: Mapping[str, Any]) -> dict[str, float]:
        tmax = float(observation.get("day1_max", 20.0))
        floor = float(observation.get("temp_floor", 22.0))
        length = min(max(0.5 * (tmax - 14.0) + 0.5 * (floor - 22.0), 0.0), 10.0)
        return {"start": min(12.0 - length, 10.0), "length": length}

    def reset(self) -> None:
        """Nothing to reset."""


@functools.lru_cache(maxsize=2)
def _tmy_frame(weather: str = WEATHER) -> pd.DataFrame:
    """The TMY3 dry bulb on an hour-beginning 2021 index (the true weather)."""
    from ..models.energyplus import engine_data_dir

    path = engine_data_dir() / "weather" / weather.removeprefix("bundled:")
    raw = pd.read_csv(path, skiprows=8, header=None, usecols=[6])
    index = pd.date_range("2021-01-01", periods=8760, freq="h")
    return pd.DataFrame({"temp_air": raw[6].to_numpy(dtype=float)}, index=index)


class _Nightly:
    """Wraps a daily controller into the plant's hourly hand-offs.

    The controller decides at every 21:00 boundary from the observation; at each hourly step
    the plant gets the charge window relative to that step's start.
    """

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.name = getattr(controller, "name", type(controller).__name__)
        self.decision: tuple[float, float, float] | None = None  # (t decided, start, length)
        self.log: list[dict[str, float]] = []

    def decide(self, t: float, observation: Mapping[str, Any]) -> None:
        out = self.controller.step(observation)
        start = float(np.clip(float(np.asarray(out["start"])), 0.0, 10.0))
        length = float(np.clip(float(np.asarray(out["length"])), 0.0, 10.0))
        self.decision = (t, start, length)
        self.log.append({"t": t, "start": start, "length": length, **{
            k: float(v) for k, v in observation.items() if np.ndim(v) == 0}})  # fmt: skip

    def step(self, observation: Mapping[str, Any]) -> dict[str, float]:
        t = float(observation["t"])
        if self.decision is None:
            return {"start": -100.0, "length": 0.0}
        t0, start, length = self.decision
        return {"start": t0 + start - t, "length": length}


def _doy(mmdd: str) -> int:
    month, day = (int(x) for x in mmdd.split("-"))
    return int(pd.Timestamp(2021, month, day).day_of_year)


def closed_loop(
    controller: Any,
    period: tuple[str, str] = ("07-01", "07-07"),
    weather: str = WEATHER,
) -> dict[str, Any]:
    """Closed-loop co-simulation of a nightly controller on the slab building.

    EnergyPlus runs the period with the true TMY3 weather (:class:`EnergyPlusPlant`, hourly
    hand-offs). At every 21:00 the controller observes the East zone's floor and air
    temperatures (``temp_floor``, ``dtemp_zone``), the parametrized conditions of the next two
    days of the true weather (``day1_max`` ... ``day2_range``: a perfect forecast reduced as in
    the table), ``month`` and ``day_of_year``, and returns ``start`` and ``length``.

    Returns
    -------
    dict
        ``hourly`` (xarray.Dataset of the plant's hourly outputs and states), ``decisions``
        (DataFrame, one row per night), ``kpis`` (:func:`kpis`).
    """
    from ..models.energyplus import EnergyPlusModel, EnergyPlusPlant

    spec = {k: v for k, v in model_spec().items()
            if k not in ("type", "initialization", "weather_inputs", "weather_base")}  # fmt: skip
    spec.update(weather=weather, timeout=None, start=f"{period[0]} 00:00", horizon=24.0,
                outputs=ppd_outputs(None, None))  # fmt: skip
    spec.pop("day_of_week", None)
    spec.pop("warmup_days", None)
    plant = EnergyPlusPlant(
        EnergyPlusModel(**spec),
        step_hours=1.0,
        period=period,
        weather=weather,
        states={"temp_floor": EAST_FLOOR, "temp_zone": EAST_AIR},
    )
    wrapper = _Nightly(controller)
    param = _param()
    tmy = _tmy_frame(weather)
    doy0 = _doy(period[0])

    def observe(t: float, last: Mapping[str, float]) -> dict[str, float]:
        if abs((t % 24.0) - 21.0) < 1e-6 and "temp_floor" in last:
            day = pd.Timestamp("2021-01-01") + pd.Timedelta(days=doy0 - 1 + math.floor(t / 24))
            nxt = day + pd.Timedelta(days=1)
            window = tmy.loc[nxt : nxt + pd.Timedelta(hours=47)]
            obs: dict[str, float] = {
                "temp_floor": float(last["temp_floor"]),
                "dtemp_zone": float(last["temp_zone"] - last["temp_floor"]),
                "month": float(nxt.month),
                "day_of_year": float(nxt.day_of_year),
            }
            if len(window) == 48:
                obs.update(param.conditions(window, start=nxt))
            else:  # the last night of the year: repeat the next day
                obs.update(
                    param.conditions(
                        pd.concat([window, window])
                        .iloc[:48]
                        .set_axis(pd.date_range(nxt, periods=48, freq="h")),
                        start=nxt,
                    )
                )
            wrapper.decide(t, obs)
        return {"t": t}

    ds = plant.run(wrapper, observe)
    decisions = pd.DataFrame(wrapper.log)
    return {"hourly": ds, "decisions": decisions, "kpis": kpis(ds, decisions)}


def kpis(hourly: Any, decisions: pd.DataFrame | None = None) -> dict[str, float]:
    """Mean occupied PPD of the East zone [%] (occupied hours; every occupied hour has all its
    timesteps occupied), its maximum, hours above 10 % PPD and the wall time [s]."""
    ppd = np.asarray(hourly["ppd"], dtype=float)
    occ = np.isfinite(ppd)
    out = {
        "mean_ppd": float(ppd[occ].mean()) if occ.any() else math.nan,
        "max_ppd": float(np.nanmax(ppd)) if occ.any() else math.nan,
        "hours_above_10": float((ppd[occ] > 10.0).sum()),
        "occupied_hours": float(occ.sum()),
        "wall_seconds": float(hourly.attrs.get("wall_seconds", math.nan)),
    }
    if decisions is not None and len(decisions):
        out["mean_length_h"] = float(decisions["length"].mean())
        out["mean_start_h"] = float(decisions["start"].mean())
    return out


# ---------------------------------------------------------------------------- solving


def solve_table(problem_: Problem | None = None, executor: Any = 2, **solve_options: Any) -> Any:
    """Solve the grid, optimizing each distinct next-day problem once.

    The objective (the next day's occupied PPD) ends at 24:00 of day 1, so in a forward
    simulation day 2's weather cannot change it: every point differs from its day-2
    neighbours only in weather the run never reaches (with the default 27 h horizon it is not
    even simulated; with 48 h it is simulated after the objective ends, tested identical).
    :func:`problem` declares the day-2 conditions ``affects_optimum = false``, so
    :func:`lookupmpc.solve` (and ``lookupmpc solve`` on the spec of ``lookupmpc init slab``)
    optimizes the 4-D sub-grid at the first day-2 values (320 of Table 5's 2880 points) and
    copies its optima along the day-2 axes, which stay in the table as conditions.

    Parameters
    ----------
    problem_ : Problem, optional
        Default :func:`problem`.
    executor : int or executor
        Passed to :func:`lookupmpc.solve`, as are ``solve_options`` (``store``, ...).

    Returns
    -------
    LookupTable
        Over all six conditions; attrs ``distinct_points`` (optimized) and ``points``.
    """
    from ..runner import solve

    prob = problem_ or problem()
    table = solve(prob, executor=executor, **solve_options)
    table.dataset.attrs["points"] = int(prob.n_points)
    return table
