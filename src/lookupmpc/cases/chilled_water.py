"""Case study: UC Merced-like chilled-water storage by problem decomposition (chapter 7).

A campus chiller + tower plant charges a two-million-gallon stratified tank overnight; the
campus draws from the tank (:mod:`lookupmpc.cases.chilled_water_model`,
:mod:`lookupmpc.cases.chilled_water_plant`).

The decomposition (section 7.2):

* **sub-problem** (offline table, eq. 24): for one night, given the charge ``q_charge``, the
  night's wet-bulb minimum and range and the warm-node temperature at 10 pm, the start time
  ``t_start`` and condenser setpoint ``temp_cws`` of least overnight plant energy. Grid of
  Table 11: charge 10-90 MWh step 10, ``T_wbMin`` 0-18 °C step 2, ``T_wbRange`` 1-11 K step 1,
  ``T_a10pm`` 8-16 °C step 2: 4950 points;
* **main problem** (online, eq. 25): the charge of each of the next N nights, minimizing the
  sum of the table's overnight energies, with the tank simulated through each following day
  (campus flow and return temperature) and a minimum thermocline height at 10 pm.

The dissertation fixes the number of chillers at 2 (section 7.1.4): that is the reproduction
(:func:`problem`, one table). Section 7.9.2's extension makes it a discrete control of the
sub-problem: :func:`solve_chillers` solves one table per value (1 and 2 chillers) and the
main problem, over :class:`~lookupmpc.decompose.DiscreteTables`, reads at each night and
candidate charge the number whose interpolated energy is least; a charge one chiller cannot
deliver in the night window is infeasible in the 1-chiller table (a hole), so 2 chillers
are chosen there.

Examples
--------
>>> from lookupmpc.cases import chilled_water
>>> chilled_water.problem(curves={}).n_points
4950
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..decompose import DecomposedController, DiscreteTables, MainProblem, Plan, solve_discrete
from ..models import PythonModel
from ..models.base import ModelAdapter
from ..optimize.base import OptimizerSettings
from ..problem import Condition, Control, Problem
from ..table import LookupTable
from .chilled_water_model import (
    CHILLED_WATER_OUTPUTS,
    CP_WATER,
    NIGHT_HOURS,
    ChilledWaterParameters,
    campus_return,
    tank_substep,
    wet_bulb,
)
from .chilled_water_plant import CampusLoadPlant

__all__ = [
    "WEATHER",
    "annual_disturbances",
    "base_case_rule",
    "main_problem",
    "night_profile",
    "nightly_conditions",
    "problem",
    "solve_chillers",
]

MODEL_FUNCTION = "lookupmpc.cases.chilled_water_model:night_charge_model"

#: Merced's TMY file is not shipped; the nearest bundled TMY3 is San Francisco (about 180 km
#: west, coastal: milder and more humid nights than the Central Valley).
WEATHER = "san_francisco"

#: Hour at which the main problem plans the night (the night window is 10 pm - 8 am).
PLAN_HOUR = 22


# ---------------------------------------------------------------------------- disturbances
@functools.lru_cache(maxsize=4)
def _annual(weather: str) -> pd.DataFrame:
    from ..weather import read_weather

    w = read_weather(weather)
    data = w.data
    index = pd.DatetimeIndex(data.index)
    frame = pd.DataFrame(
        {
            "temp_air": data["temp_air"].to_numpy(dtype=float),
            "temp_wetbulb": wet_bulb(data["temp_air"], data["relative_humidity"]),
            "hour": np.asarray(index.hour, dtype=float),
            "day_of_week": np.asarray(index.day_of_week, dtype=float),
            "day_of_year": np.asarray(index.day_of_year, dtype=float),
            "sky_cover": data["opaque_sky_cover"].fillna(5.0).to_numpy(dtype=float),
        },
        index=index,
    )
    campus = CampusLoadPlant()
    campus.reset()
    cols = {c: frame[c].to_numpy() for c in frame.columns}
    load = np.empty(len(frame))
    for _ in range(2):  # a first pass brings the masses to a periodic state
        for i in range(len(frame)):
            load[i] = campus.step({}, {c: float(v[i]) for c, v in cols.items()})["campus_load"]
    frame["campus_load"] = load
    ret = campus_return(load * 1000.0, frame["temp_air"].to_numpy(), 4.0)
    frame["campus_flow"] = ret["flow"]
    frame["temp_return"] = ret["temp_return"]
    return frame


def annual_disturbances(weather: str = WEATHER) -> pd.DataFrame:
    """Hourly disturbances of a TMY year for the chilled-water case.

    Returns
    -------
    DataFrame
        ``temp_air``, ``temp_wetbulb`` [°C] (Stull's formula from dry bulb and RH), calendar
        columns, ``sky_cover`` [tenths], ``campus_load`` [kW] (the campus RC model, appendix
        A.2, run twice through the year so its masses start periodic), ``campus_flow``
        [kg/s] and ``temp_return`` [°C] (the return-temperature model at a 4 °C supply).
    """
    return _annual(weather).copy()


def nightly_conditions(frame: pd.DataFrame) -> pd.DataFrame:
    """Wet-bulb minimum and range of each night, 10 pm to 8 am, indexed by its 10 pm hour.

    The last night of the year wraps around to the first morning.
    """
    twb = frame["temp_wetbulb"].to_numpy()
    hours = frame["hour"].to_numpy()
    starts = np.flatnonzero(hours == PLAN_HOUR)
    idx = (starts[:, None] + np.arange(NIGHT_HOURS)[None, :]) % len(twb)
    nights = twb[idx]
    return pd.DataFrame(
        {
            "temp_wb_min": nights.min(axis=1),
            "temp_wb_range": nights.max(axis=1) - nights.min(axis=1),
            "temp_wb_mean": nights.mean(axis=1),
        },
        index=frame.index[starts],
    )


def night_profile(weather: str = WEATHER) -> dict[str, list[float]]:
    """The sub-problem's fixed night curves, from the TMY year (sections 7.3, Figures 62-63).

    * ``wetbulb_profile``: each night normalized by its minimum and maximum, averaged by hour,
      renormalized to [0, 1] (nights with less than 0.5 K of range are skipped);
    * ``night_return_temp`` and ``night_campus_flow``: the hourly averages of the campus
      return temperature and flow over the year's nights.
    """
    frame = _annual(weather)
    hours = frame["hour"].to_numpy()
    starts = np.flatnonzero(hours == PLAN_HOUR)
    idx = (starts[:, None] + np.arange(NIGHT_HOURS)[None, :]) % len(frame)
    twb = frame["temp_wetbulb"].to_numpy()[idx]
    rng = twb.max(axis=1, keepdims=True) - twb.min(axis=1, keepdims=True)
    ok = rng[:, 0] >= 0.5
    norm = (twb[ok] - twb[ok].min(axis=1, keepdims=True)) / rng[ok]
    mean = norm.mean(axis=0)
    profile = (mean - mean.min()) / (mean.max() - mean.min())
    return {
        "wetbulb_profile": [round(float(v), 4) for v in profile],
        "night_return_temp": [
            round(float(v), 3) for v in frame["temp_return"].to_numpy()[idx].mean(axis=0)
        ],
        "night_campus_flow": [
            round(float(v), 3) for v in frame["campus_flow"].to_numpy()[idx].mean(axis=0)
        ],
    }


# ---------------------------------------------------------------------------- sub-problem
def conditions(
    charge_step: float = 10.0,
    wb_min_step: float = 2.0,
    wb_range_step: float = 1.0,
    warm_step: float = 2.0,
) -> tuple[Condition, ...]:
    """The sub-problem grid (Table 11); coarser steps give the reduced grids of the tests."""
    return (
        Condition.from_range("q_charge", 10, 90, charge_step, "MWh", "Charge of the night"),
        Condition.from_range(
            "temp_wb_min", 0, 18, wb_min_step, "degC", "Minimum overnight wet-bulb temperature"
        ),
        Condition.from_range(
            "temp_wb_range",
            1,
            11,
            wb_range_step,
            "K",
            "Range of the overnight wet-bulb temperature",
        ),
        Condition.from_range(
            "temp_warm_10pm", 8, 16, warm_step, "degC", "Tank warm-node temperature at 10 pm"
        ),
    )


CONTROLS = (
    Control(
        "t_start",
        0.0,
        10.0,
        initial=0.0,
        step=1.0,
        units="h",
        long_name="Charging start, hours after 10 pm",
    ),
    Control(
        "temp_cws",
        13.0,
        26.0,
        initial=18.0,
        step=2.0,
        units="degC",
        long_name="Condenser water supply setpoint of the night",
    ),
)


#: The discrete control of section 7.9.2's extension: chillers running while charging.
N_CHILLERS = Control(
    "n_chillers", values=(1.0, 2.0), units="1", long_name="Chillers running while charging"
)


def problem(
    optimizer: OptimizerSettings | None = None,
    grid: Mapping[str, float] | None = None,
    curves: Mapping[str, Any] | None = None,
    weather: str = WEATHER,
    discrete: bool = False,
    **parameters: Any,
) -> Problem:
    """The sub-problem: one night's start time and condenser setpoint (eq. 24).

    Parameters
    ----------
    optimizer : OptimizerSettings, optional
        Default: lookupmpc's robust GPS Hooke-Jeeves (the dissertation: GenOpt GPS
        Hooke-Jeeves, section 7.4.2).
    grid : mapping, optional
        Steps of :func:`conditions` for reduced grids.
    curves : mapping, optional
        The fixed night curves (default :func:`night_profile` of ``weather``; pass ``{}`` to
        keep :class:`ChilledWaterParameters`' built-in curves).
    discrete : bool
        Add the discrete control ``n_chillers`` (1 or 2; section 7.9.2), to be solved one
        table per value (:func:`solve_chillers`). Default: 2 chillers, the dissertation's.
    **parameters
        Overrides of :class:`ChilledWaterParameters`.
    """
    known = set(ChilledWaterParameters().to_dict())
    unknown = set(parameters) - known
    if unknown:
        raise TypeError(f"unknown chilled-water parameters {sorted(unknown)}")
    curves = dict(night_profile(weather) if curves is None else curves)
    fixed = {**ChilledWaterParameters().to_dict(), **curves, **parameters}
    if discrete:  # a control, not a parameter (solve_discrete fixes it as one per table)
        fixed.pop("n_chillers")
    model = PythonModel(
        MODEL_FUNCTION,
        parameters=fixed,
        vectorized=True,
        outputs={k: units for k, (units, _) in CHILLED_WATER_OUTPUTS.items()},
    )
    return Problem(
        name="chilled_water",
        description=(
            "Chilled-water storage sub-problem (Coffey 2011, chapter 7): the start time and"
            " condenser setpoint of least overnight plant energy for a given charge."
        ),
        conditions=conditions(**dict(grid or {})),
        controls=(*CONTROLS, N_CHILLERS) if discrete else CONTROLS,
        model=model,
        objective="objective",
        outputs=("energy", "t_stop", "q_delivered", "shortfall", "cop"),
        optimizer=optimizer or OptimizerSettings(),
    )


def solve_chillers(
    two: LookupTable | None = None,
    solve: Callable[[Problem], LookupTable] | None = None,
    **options: Any,
) -> DiscreteTables:
    """One sub-table per number of chillers, 1 and 2 (section 7.9.2), as :class:`DiscreteTables`.

    "The subproblem must be solved over this grid twice, once with the number of chillers
    fixed at 1 and once with it fixed at 2" (:func:`~lookupmpc.decompose.solve_discrete` on
    :func:`problem` with ``discrete=True``). The 2-chiller table is the dissertation's own
    (the reproduction's, charges beyond the plant's capacity penalized); the 1-chiller table
    is solved with ``charge_required``: a charge one chiller cannot deliver between the start
    time and 8 am is infeasible, so its grid points are holes (failed, ``objective not
    finite``) and the interpolated choice there is always 2 chillers. One chiller is an
    option where it delivers the charge, never a way to skip part of it.

    Parameters
    ----------
    two : LookupTable, optional
        The 2-chiller table if already solved (:func:`problem` over the same grid, e.g. the
        reproduction's), else it is solved too.
    solve : callable, optional
        ``solve(problem) -> LookupTable`` (default :func:`lookupmpc.solve` in process, one
        chunk: the model is vectorized).
    **options
        Of :func:`problem` (``grid``, ``curves``, ``weather``, ``optimizer``, parameters).
    """
    from ..runner import solve as run

    def solve_default(p: Problem) -> LookupTable:
        return run(p, executor=1, chunk_size=p.n_points, progress=False)

    solve_table = solve or solve_default

    def solve_one(p: Problem) -> LookupTable:
        n = float(p.model.to_spec()["parameters"]["n_chillers"])
        if n == 2.0 and two is not None:
            return two
        if n < 2.0:
            p = p.with_model_parameters(charge_required=True)
        return solve_table(p)

    return solve_discrete(problem(discrete=True, **options), "n_chillers", solve=solve_one)


# ---------------------------------------------------------------------------- main problem
def _overlap(a0: NDArray[np.float64], a1: NDArray[np.float64], j: int) -> NDArray[np.float64]:
    """Length of ``[a0, a1] ∩ [j, j + 1]``. [h]"""
    return np.clip(np.minimum(a1, j + 1.0) - np.maximum(a0, float(j)), 0.0, 1.0)


def _make_rollout(
    nights: int, h_min: float, params: ChilledWaterParameters, direct_cost: float, penalty: float
) -> Any:
    m_fixed = params.n_chillers * params.chiller_flow
    capacity = params.tank_capacity_per_kelvin * 10.0  # kWh at a 10 K warm node

    def rollout(
        decisions: dict[str, NDArray[np.float64]], forecast: Mapping[str, Any], sub: ModelAdapter
    ) -> dict[str, Any]:
        k = next(iter(decisions.values())).size
        h = np.full(k, float(forecast["h"]))
        ta = np.full(k, float(forecast["temp_warm"]))
        flow = np.asarray(forecast["campus_flow"], dtype=float)
        tret = np.asarray(forecast["temp_return"], dtype=float)
        objective = np.zeros(k)
        keys = ("q_charge", "t_start", "temp_cws", "t_stop", "h_10pm", "energy", "n_chillers")
        details: dict[str, Any] = {key: np.zeros((k, nights)) for key in keys}
        for i in range(nights):
            q = np.clip(decisions[f"q_charge_{i + 1}"], 0.0, None)
            qq = np.maximum(q, 10.0)
            ev = sub.evaluate(
                {
                    "q_charge": qq,
                    "temp_wb_min": np.full(k, forecast["temp_wb_min"][i]),
                    "temp_wb_range": np.full(k, forecast["temp_wb_range"][i]),
                    "temp_warm_10pm": ta,
                },
                {},
            )
            scale = q / qq  # below the grid's 10 MWh: energy and length pro rata down to 0
            energy = ev.outputs[sub_objective(sub)] * scale
            ts = ev.outputs["t_start"]
            stop = ts + (ev.outputs["t_stop"] - ts) * scale
            # the number of chillers of the sub-table's choice (section 7.9.2), else fixed
            n_ch = ev.outputs.get("n_chillers")
            m_max = m_fixed if n_ch is None else n_ch * params.chiller_flow
            charged = np.zeros(k)
            direct = np.zeros(k)
            for j in range(24):
                run = _overlap(ts, stop, j) if j < NIGHT_HOURS else np.zeros(k)
                if flow[24 * i + j] == 0.0 and not run.any():
                    continue  # nothing flows this hour: the tank is unchanged (exactly)
                s = tank_substep(
                    h,
                    ta,
                    m_max * run,
                    flow[24 * i + j],
                    tret[24 * i + j],
                    3600.0,
                    params.tank_volume,
                    params.temp_supply,
                )
                h, ta = s["h"], s["temp_warm"]
                charged += s["charged"]
                direct += s["direct_cooling"]
            short = np.maximum(q * 1000.0 - charged, 0.0)  # planned but not delivered (full)
            violation = np.maximum(h_min - h, 0.0)
            objective += energy + direct_cost * (direct + short) + penalty * capacity * violation
            for key, v in (
                ("q_charge", q),
                ("t_start", ts),
                ("temp_cws", ev.outputs["temp_cws"]),
                ("t_stop", stop),
                ("h_10pm", h),
                ("energy", energy),
                ("n_chillers", np.full(k, float(params.n_chillers)) if n_ch is None else n_ch),
            ):
                details[key][:, i] = v
        details["objective"] = objective
        return details

    return rollout


def sub_objective(sub: ModelAdapter) -> str:
    """Name of the sub-table's objective (``objective`` for the case's own tables)."""
    table = getattr(sub, "table", None)
    return str(getattr(table, "objective", "objective"))


def main_problem(
    sub: ModelAdapter,
    nights: int = 3,
    h_min: float = 0.1,
    settings: OptimizerSettings | None = None,
    params: ChilledWaterParameters | None = None,
    direct_cost: float = 0.3,
    penalty: float = 2.0,
) -> MainProblem:
    """The main problem (eq. 25): the charge of each of the next ``nights`` nights.

    The forecast (:func:`forecast_at`) holds the tank state at 10 pm, each night's wet-bulb
    minimum and range, and the hourly campus flow and return temperature from 10 pm for
    ``24 * nights`` hours. For each candidate plan the rollout reads the night's energy,
    start and stop times from the sub-table (below 10 MWh pro rata to zero), simulates the
    tank hour by hour through the night and the next day, and adds penalties:

    * ``penalty * capacity * max(h_min - h_10pm, 0)`` for each following 10 pm below the
      minimum thermocline height (``h_min``; with ``capacity`` the tank's kWh at 10 K), the
      constraint of eq. 25 applied after every planned night so that ``nights = 1`` is
      meaningful;
    * ``direct_cost`` kWh of electricity per kWh of cooling the tank could not supply
      (empty) or of planned charge it could not take (full).

    Over :class:`~lookupmpc.decompose.DiscreteTables` of the number of chillers
    (:func:`solve_chillers`) each night's energy, start and stop are those of the number of
    chillers of least interpolated energy at that night's charge and conditions, and the tank
    is charged at that number's flow (``n_chillers`` among the plan's details and controls).
    """
    p = params or ChilledWaterParameters()
    if not isinstance(nights, int) or nights < 1:
        raise ValueError(f"nights: expected an integer >= 1, got {nights!r}")
    decisions = tuple(
        Control(
            f"q_charge_{i + 1}",
            0.0,
            90.0,
            initial=30.0,
            step=10.0,
            units="MWh",
            long_name=f"Charge of night {i + 1}",
        )
        for i in range(nights)
    )

    def act(obs: Mapping[str, Any], plan: Plan, _: ModelAdapter) -> dict[str, Any]:
        d = plan.details
        return {
            "q_charge": float(d["q_charge"][0]),
            "t_start": float(d["t_start"][0]),
            "temp_cws": float(d["temp_cws"][0]),
            "t_stop": float(d["t_stop"][0]),
            "n_chillers": float(d["n_chillers"][0]),
        }

    return MainProblem(
        name="chilled_water_nights",
        decisions=decisions,
        sub=sub,
        rollout=_make_rollout(nights, h_min, p, direct_cost, penalty),
        act=act,
        settings=settings or OptimizerSettings(n_starts=4, number_of_step_reduction=4),
    )


def forecast_at(
    frame: pd.DataFrame,
    nights_frame: pd.DataFrame,
    position: int,
    nights: int,
    state: Mapping[str, float],
) -> dict[str, Any]:
    """The main problem's forecast at the hour ``position`` (a 10 pm) of ``frame``.

    Perfect forecasts (the TMY values and the campus model's loads; the year wraps around).
    """
    n = len(frame)
    hours = (position + np.arange(24 * nights)) % n
    night_pos = int(np.searchsorted(nights_frame.index, frame.index[position]))
    which = (night_pos + np.arange(nights)) % len(nights_frame)
    return {
        "h": float(state["h"]),
        "temp_warm": float(state["temp_warm"]),
        "temp_wb_min": nights_frame["temp_wb_min"].to_numpy()[which],
        "temp_wb_range": nights_frame["temp_wb_range"].to_numpy()[which],
        "campus_flow": frame["campus_flow"].to_numpy()[hours],
        "temp_return": frame["temp_return"].to_numpy()[hours],
    }


def decomposed_controller(
    sub: ModelAdapter, nights: int = 3, h_min: float = 0.1, name: str = "lookup", **kwargs: Any
) -> DecomposedController:
    """The approximated MPC: plans every night (the observation is :func:`forecast_at`).

    ``sub`` is the 2-chiller table (the dissertation's) or the tables of
    :func:`solve_chillers` (the controller then also returns ``n_chillers``).
    """
    return DecomposedController(main_problem(sub, nights, h_min, **kwargs), name=name)


def base_case_rule(h: float, temp_wb_mean: float, **_: Any) -> dict[str, float]:
    """The base case (section 7.1.3), decided at 9 pm.

    If the thermocline is above 60 % do not charge; otherwise start at 9 pm and charge until
    full (or 8 am). The condenser setpoint rises linearly from 14.5 °C at a mean overnight wet
    bulb of 4 °C to 20 °C at 16 °C (the text gives the range, not the function: assumption).
    """
    tcws = float(np.clip(14.5 + (temp_wb_mean - 4.0) * 5.5 / 12.0, 14.5, 20.0))
    return {
        "charge": float(h <= 0.6),
        "t_start": -1.0,
        "temp_cws": tcws,
        "q_charge": float("inf") if h <= 0.6 else 0.0,
    }


def full_hour_charge(
    temp_warm: float, params: ChilledWaterParameters | None = None, n_chillers: float | None = None
) -> float:
    """Cooling ``n_chillers`` (default ``params.n_chillers``) put into the tank in one hour at
    full flow. [kWh]"""
    p = params or ChilledWaterParameters()
    n = p.n_chillers if n_chillers is None else n_chillers
    return n * p.chiller_flow * CP_WATER * max(temp_warm - p.temp_supply, 0.0) / 1000.0
