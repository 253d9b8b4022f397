"""A first EnergyPlus case: TOU pre-cooling of the DOE small office (issue 9).

The DOE/ASHRAE reference small office (``RefBldgSmallOfficeNew2004_Chicago.idf``, 511 m², five
zones, packaged single-zone air conditioners with gas furnaces) shipped with ``pyenergyplus``,
simulated with Chicago O'Hare TMY3 weather, is the black-box model (dissertation section 3.4):
every evaluation is one EnergyPlus run of one summer weekday (after EnergyPlus's warm-up
days). Two controls move the cooling setpoint of all zones on weekdays:

* ``precool_setpoint``: 06:00-12:00, 21-24 °C (pre-cooling before the peak price);
* ``peak_setpoint``: 12:00-18:00, 24-27 °C (set-up during the peak price).

Outside these windows the IDF's own schedule applies (24 °C 06-22 h on weekdays, 26.7 °C
otherwise); with both controls at 24 °C the run *is* the IDF's own control. The objective is
the day's cost: HVAC electricity under a time-of-use tariff (0.25 USD/kWh 12-18 h on weekdays,
0.08 USD/kWh otherwise) plus a comfort penalty of 0.4 USD per K·h of the south perimeter zone's
air temperature above 25 °C during 08-18 h.

Three conditions describe the day (a conditions parametrization, dissertation chapter 5): the
day of year (sun position and the TMY day's humidity and solar), the day's maximum outdoor
temperature and its range. :func:`office_weather` turns them into the weather of the
simulated day: the TMY3 day's hourly temperature shape rescaled to the given maximum and
range, dew point capped at the dry bulb.

Examples
--------
>>> from lookupmpc.cases import office
>>> office.problem().n_points
12
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..optimize.base import OptimizerSettings
from ..problem import Condition, Control, Problem

__all__ = [
    "IDF",
    "WEATHER",
    "BaselineController",
    "baseline_rule",
    "closed_loop",
    "daily_conditions",
    "disturbances",
    "kpis",
    "model_spec",
    "office_weather",
    "plant",
    "problem",
    "study",
]

IDF = "bundled:RefBldgSmallOfficeNew2004_Chicago.idf"
WEATHER = "bundled:USA_IL_Chicago-OHare.Intl.AP.725300_TMY3.epw"
#: Time-of-use price of electricity [USD/kWh] and comfort penalty [USD/(K h)].
PRICE_PEAK, PRICE_OFFPEAK, PENALTY = 0.25, 0.08, 0.4
J_PER_KWH = 3.6e6
CLGSETP = ["Schedule:Compact", "Schedule Value", "CLGSETP_SCH"]


def _epw_path(name: str = WEATHER) -> Any:
    from ..models.energyplus import engine_data_dir

    return engine_data_dir() / "weather" / name.removeprefix("bundled:")


@functools.lru_cache(maxsize=4)
def _tmy(name: str = WEATHER) -> pd.DataFrame:
    """Hourly dry bulb and dew point of the TMY3 file, 8760 rows (hour-ending 1-24 in EPW)."""
    cols = {1: "month", 2: "day", 3: "hour", 6: "temp_air", 7: "temp_dew"}
    raw = pd.read_csv(_epw_path(name), skiprows=8, header=None, usecols=list(cols))
    return raw.rename(columns=cols)


def daily_conditions(name: str = WEATHER) -> pd.DataFrame:
    """The conditions of every day of the weather file (a perfect daily forecast).

    Returns
    -------
    DataFrame
        Indexed by day of year 1-365: ``temp_max`` and ``temp_range`` of the day's dry bulb
        [°C, K] and ``day_of_year``.
    """
    days = _daily(_tmy(name)["temp_air"].to_numpy(dtype=float))
    days.index = pd.Index(days["day_of_year"].astype(int).to_numpy(), name="day_of_year")
    return days


def _daily(temp_hourly: np.ndarray, index: pd.DatetimeIndex | None = None) -> pd.DataFrame:
    """``day_of_year``, ``temp_max`` and ``temp_range`` of each whole day of hourly dry bulbs."""
    n = len(temp_hourly) // 24
    t = temp_hourly[: n * 24].reshape(n, 24)
    return pd.DataFrame(
        {
            "day_of_year": np.arange(1.0, n + 1) if index is None else index.day_of_year,
            "temp_max": t.max(1),
            "temp_range": t.max(1) - t.min(1),
        },
        index=index,
    ).astype({"day_of_year": float})


def office_weather(day_of_year: float, temp_max: float, temp_range: float) -> pd.DataFrame:
    """Weather of the simulated day from the conditions (the conditions parametrization).

    The TMY3 day's hourly dry bulb is normalized to [0, 1] and rescaled to
    ``temp_max - temp_range * (1 - shape)``; the dew point is the TMY3 value capped at the new
    dry bulb, and the relative humidity follows (Magnus formula). Solar and wind stay the TMY3
    day's.

    Parameters
    ----------
    day_of_year : float
        Day of year, 1-365 (rounded). [d]
    temp_max : float
        Maximum outdoor dry-bulb temperature of the day. [°C]
    temp_range : float
        Daily range of the outdoor dry bulb, max - min. [K]

    Returns
    -------
    DataFrame
        24 hour-beginning rows with ``temp_air``, ``temp_dew``, ``relative_humidity``.
    """
    d = round(day_of_year)
    day = _tmy().iloc[(d - 1) * 24 : d * 24]
    t = day["temp_air"].to_numpy(dtype=float)
    span = t.max() - t.min()
    shape = (t - t.min()) / span if span > 0 else np.ones(24)
    temp = temp_max - temp_range * (1.0 - shape)
    dew = np.minimum(day["temp_dew"].to_numpy(dtype=float), temp)

    def sat(x: np.ndarray) -> np.ndarray:
        return np.asarray(np.exp(17.625 * x / (243.04 + x)))

    rh = np.clip(100.0 * sat(dew) / sat(temp), 1.0, 100.0)
    month, dom = int(day["month"].iloc[0]), int(day["day"].iloc[0])
    index = pd.date_range(f"2017-{month:02d}-{dom:02d}", periods=24, freq="h")
    return pd.DataFrame({"temp_air": temp, "temp_dew": dew, "relative_humidity": rh}, index=index)


def _outputs() -> dict[str, Any]:
    kwh = 1.0 / J_PER_KWH
    return {
        "hvac_kwh": {"meter": "Electricity:HVAC", "reduce": "sum", "scale": kwh, "units": "kWh"},
        "hvac_peak_kwh": {
            "meter": "Electricity:HVAC",
            "reduce": "sum",
            "scale": kwh,
            "hours": [12, 18],
            "weekdays_only": True,
            "units": "kWh",
        },
        # 6 timesteps per hour: a zone timestep's J / 600 s / 1000 = kW
        "peak_kw": {
            "meter": "Electricity:HVAC",
            "reduce": "max",
            "scale": 1.0 / 600.0 / 1000.0,
            "units": "kW",
        },
        "overheat_kh": {
            "variable": ["Zone Mean Air Temperature", "Perimeter_ZN_1"],
            "reduce": "integral",
            "above": 25.0,
            "hours": [8, 18],
            "weekdays_only": True,
            "units": "K h",
        },
        "cost": {
            "expression": f"{PRICE_PEAK} * hvac_peak_kwh"
            f" + {PRICE_OFFPEAK} * (hvac_kwh - hvac_peak_kwh) + {PENALTY} * overheat_kh",
            "units": "USD",
        },
    }


def model_spec(weather: str = WEATHER, timeout: float = 120.0) -> dict[str, Any]:
    """The ``[model]`` table of the office (EnergyPlus adapter, one weekday per evaluation)."""
    window = {"daily": True, "weekdays_only": True, "partial": "nearest"}
    return {
        "type": "energyplus",
        "idf": IDF,
        "weather": "lookupmpc.cases.office:office_weather",
        "weather_base": weather,
        "weather_inputs": ["day_of_year", "temp_max", "temp_range"],
        "start": "01-01 00:00",
        "start_day": "day_of_year",
        "day_of_week": "Tuesday",
        "horizon": 24,
        "timestep": 6,
        "timeout": timeout,
        "actuators": [
            {"actuator": CLGSETP, "value": "precool_setpoint", "start": 6, "length": 6, **window},
            {"actuator": CLGSETP, "value": "peak_setpoint", "start": 12, "length": 6, **window},
        ],
        "outputs": _outputs(),
    }


CONTROLS = (
    Control(
        "precool_setpoint",
        21.0,
        24.0,
        initial=24.0,
        step=1.0,
        units="degC",
        long_name="Cooling setpoint 06-12 h on weekdays (pre-cooling)",
    ),
    Control(
        "peak_setpoint",
        24.0,
        27.0,
        initial=24.0,
        step=1.0,
        units="degC",
        long_name="Cooling setpoint 12-18 h on weekdays (peak price)",
    ),
)


def problem(
    day_of_year: Sequence[float] = (172.0, 213.0),
    temp_max: Sequence[float] = (24.0, 29.0, 34.0),
    temp_range: Sequence[float] = (6.0, 12.0),
    optimizer: OptimizerSettings | None = None,
    weather: str = WEATHER,
) -> Problem:
    """The office lookup-table problem (default grid 2 x 3 x 2 = 12 points, minutes on 2 cores).

    Parameters
    ----------
    day_of_year, temp_max, temp_range : sequence of float
        Grid values of the conditions. [d, °C, K]
    optimizer : OptimizerSettings, optional
        Default: coordinate GPS Hooke-Jeeves with mesh divider 2 and 2 step reductions (final
        mesh 0.25 K from the 1 K step), about 15-25 EnergyPlus runs per point.
    weather : str
        The TMY3 file whose days are rescaled (bundled name or path).
    """
    from ..models import model_from_spec
    from ..scenario import Simulation

    conditions = (
        Condition("day_of_year", tuple(day_of_year), "d", "Day of year (sun, humidity)"),
        Condition("temp_max", tuple(temp_max), "degC", "Daily maximum outdoor temperature"),
        Condition("temp_range", tuple(temp_range), "K", "Daily outdoor temperature range"),
    )
    return Problem(
        name="office",
        description=(
            "DOE small office (EnergyPlus, Chicago TMY3): weekday pre-cooling and peak-price"
            " cooling setpoints minimizing TOU HVAC electricity cost plus an overheating penalty."
        ),
        conditions=conditions,
        controls=CONTROLS,
        model=model_from_spec(model_spec(weather)),
        objective="cost",
        outputs=("hvac_kwh", "hvac_peak_kwh", "peak_kw", "overheat_kh"),
        optimizer=optimizer
        or OptimizerSettings(poll="coordinate", mesh_size_divider=2, number_of_step_reduction=2),
        # `lookupmpc simulate office.toml`: the co-simulation plant, daily steps, KPIs from
        # the run's own meters; lookupmpc's bundled "chicago" is the same TMY3 file.
        simulation=Simulation(
            weather="chicago" if weather == WEATHER else weather,
            disturbances="lookupmpc.cases.office:disturbances",
            baseline="lookupmpc.cases.office:baseline_rule",
            plant={
                "class": "lookupmpc.cases.office:plant",
                "parameters": {"step_hours": 24.0, "weather": weather},
            },
            kpis={"hvac_and_comfort": "cost", "hvac": "hvac_kwh", "overheating": "overheat_kh"},
            savings_kpi="cost_tot",
        ),
    )


class BaselineController:
    """The IDF's own control: 24 °C all occupied hours (both controls at 24 °C)."""

    name = "baseline"

    def __init__(self) -> None:
        self.diagnostics: dict[str, Any] = {}

    def step(self, observation: Mapping[str, Any]) -> dict[str, float]:
        return {"precool_setpoint": 24.0, "peak_setpoint": 24.0}

    def reset(self) -> None:
        """Nothing to reset."""


def baseline_rule(**observation: float) -> dict[str, float]:
    """The IDF's own control as a ``[simulation] baseline`` rule: both setpoints 24 °C."""
    del observation
    return {"precool_setpoint": 24.0, "peak_setpoint": 24.0}


def disturbances(weather: Any) -> pd.DataFrame:
    """The closed loop's disturbances: one row per day at 00:00 with the day's conditions.

    The ``[simulation] disturbances`` function of the office: a perfect daily forecast of
    ``day_of_year``, ``temp_max`` and ``temp_range`` from the weather file (the same values
    as :func:`daily_conditions`); EnergyPlus itself runs on the file's hourly weather.

    Parameters
    ----------
    weather : lookupmpc.weather.Weather
        The hourly weather (:func:`lookupmpc.weather.read_epw`).
    """
    data = weather.data
    days = len(data) // 24
    return _daily(data["temp_air"].to_numpy(dtype=float), pd.DatetimeIndex(data.index[::24][:days]))


def plant(
    step_hours: float = 24.0, weather: str = WEATHER, period: tuple[str, str] = ("01-01", "12-31")
) -> Any:
    """The office as an EnergyPlus co-simulation plant (``[simulation.plant] class``).

    One EnergyPlus run over the period with the real weather file; under
    :func:`lookupmpc.simulate.simulate` the period is set from the simulated steps
    (:meth:`EnergyPlusPlant.set_period`). Warm-up runs the IDF's own control (both setpoints
    24 °C).

    Parameters
    ----------
    step_hours : float
        Control step. [h]
    weather : str
        EPW file of the run (``"bundled:NAME"`` or a path).
    period : (str, str)
        First and last day, ``("MM-DD", "MM-DD")``.
    """
    from ..models.energyplus import EnergyPlusModel, EnergyPlusPlant

    spec = {k: v for k, v in model_spec(weather).items() if k != "type"}
    spec["timeout"] = None
    return EnergyPlusPlant(
        EnergyPlusModel(**spec),
        step_hours=step_hours,
        period=period,
        weather=weather,
        warmup_controls={"precool_setpoint": 24.0, "peak_setpoint": 24.0},
    )


def closed_loop(
    controller: Any,
    period: tuple[str, str] = ("01-01", "12-31"),
    step_hours: float = 24.0,
    weather: str = WEATHER,
) -> Any:
    """Closed-loop co-simulation of a controller on the office over a period.

    EnergyPlus runs the period with the real TMY3 weather (:class:`EnergyPlusPlant`); at every
    control step the controller gets the day's conditions (day of year, maximum and range of
    the day's outdoor temperature: a perfect daily forecast) and its setpoints go to the
    actuators. KPIs come from the run's own meters: the outputs of each step.

    Returns
    -------
    xarray.Dataset
        Over ``time`` (hours since the period start): controls, conditions and outputs.
    """
    co_sim = plant(step_hours, weather, period)
    days = daily_conditions(weather)
    first = int(days.index[0])
    month, day = (int(x) for x in period[0].split("-"))
    start_doy = int(pd.Timestamp(2017, month, day).day_of_year)
    seen: list[dict[str, float]] = []

    def observe(t: float, last: Mapping[str, float]) -> dict[str, float]:
        d = start_doy + math.floor(t / 24.0 + 1e-9)
        row = days.loc[max(first, min(365, d))]
        obs = {k: float(row[k]) for k in ("day_of_year", "temp_max", "temp_range")}
        seen.append(obs)
        return obs

    ds = co_sim.run(controller, observe)
    for key in ("day_of_year", "temp_max", "temp_range"):
        ds[key] = ("time", np.array([o[key] for o in seen[: ds.sizes["time"]]]))
    return ds


def kpis(result: Any) -> dict[str, float]:
    """Totals of a closed-loop result: cost [USD], HVAC electricity [kWh], overheating [K h]."""
    return {
        "cost_usd": float(result["cost"].sum()),
        "hvac_kwh": float(result["hvac_kwh"].sum()),
        "hvac_peak_kwh": float(result["hvac_peak_kwh"].sum()),
        "overheat_kh": float(result["overheat_kh"].sum()),
        "peak_kw": float(result["peak_kw"].max()),
        "wall_seconds": float(result.attrs.get("wall_seconds", math.nan)),
    }


def study(
    table: Any = None,
    mpc_period: tuple[str, str] = ("07-17", "07-21"),
    executor: Any = 2,
) -> dict[str, Any]:
    """The office study: solve, annual lookup vs the IDF's own control, online MPC on a period.

    Parameters
    ----------
    table : LookupTable, optional
        A solved table (default: solve :func:`problem` on ``executor``).
    mpc_period : (str, str)
        Days of the online-MPC comparison (each day optimized at its observed conditions).
    executor : int or executor
        Where the grid is solved.

    Returns
    -------
    dict
        ``table``, the closed-loop results (``lookup``, ``baseline`` over the year;
        ``lookup_period``, ``baseline_period``, ``mpc_period`` over ``mpc_period``), their
        :func:`kpis` as ``kpis`` (a DataFrame) and the wall times.
    """
    import time

    from ..control import LookupController, OnlineMPC
    from ..runner import solve

    timings: dict[str, float] = {}
    if table is None:
        t = time.perf_counter()
        prob = problem()
        table = solve(prob, executor=executor, progress=False)
        prob.model.close()
        timings["solve"] = time.perf_counter() - t
    runs: dict[str, Any] = {}
    for name, ctrl, period in (
        ("lookup", LookupController(table), ("01-01", "12-31")),
        ("baseline", BaselineController(), ("01-01", "12-31")),
        ("lookup_period", LookupController(table), mpc_period),
        ("baseline_period", BaselineController(), mpc_period),
        ("mpc_period", OnlineMPC(problem()), mpc_period),
    ):
        t = time.perf_counter()
        runs[name] = closed_loop(ctrl, period=period)
        timings[name] = time.perf_counter() - t
    rows = {name: kpis(ds) for name, ds in runs.items()}
    return {
        "table": table,
        **runs,
        "kpis": pd.DataFrame(rows).T,
        "timings": timings,
    }
