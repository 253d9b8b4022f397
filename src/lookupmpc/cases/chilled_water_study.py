"""The chilled-water case's annual closed-loop test (dissertation section 7.7).

A TMY year (San Francisco: Merced's file is not shipped, see
:data:`lookupmpc.cases.chilled_water.WEATHER`) drives the campus load model; the
:class:`~lookupmpc.cases.chilled_water_plant.TankPlant` runs hour by hour under two
controllers, each deciding once per night:

* ``base``: the base case (section 7.1.3), at 9 pm: no charge above 60 % thermocline height,
  else charge from 9 pm until full, condenser setpoint from the night's mean wet bulb;
* ``lookup``: the decomposed controller (the "approximated MPC"), at 10 pm: the main problem
  picks the charge of each of the next N nights over the sub-table, and the first night's
  start time, condenser setpoint and charge are applied. Two chillers, as the dissertation
  (the reproduction);
* ``lookup_chillers``: the same over one sub-table per number of chillers (section 7.9.2's
  extension, :func:`lookupmpc.cases.chilled_water.solve_chillers`): each night runs 1 or 2
  chillers, whichever has the least interpolated energy for the planned charge.

The loop charges at full flow from the start time until the night's charge is delivered (the
last hour partly), the tank is full or 8 am. ``energy`` is the plant's electricity over the
period (charging, plus direct cooling if the tank ever runs empty); ``savings`` is the fraction
saved against ``base`` (the dissertation: 6.42 %).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from ..decompose import DiscreteTables
from ..models.table import TableModel
from ..runner import solve
from ..table import LookupTable
from . import chilled_water as cw
from .chilled_water_model import NIGHT_HOURS, ChilledWaterParameters
from .chilled_water_plant import TankPlant

__all__ = ["DISSERTATION", "closed_loop", "compare_chillers", "run_study"]

#: Section 7.7: energy saved by the approximated MPC against the base case.
DISSERTATION = {"base": {"savings": 0.0}, "lookup": {"savings": 0.0642}}


def closed_loop(
    controller: Any,
    frame: pd.DataFrame,
    nights: pd.DataFrame,
    decide_hour: int,
    horizon: int = 3,
    initial_state: Mapping[str, float] | None = None,
    params: ChilledWaterParameters | None = None,
) -> pd.DataFrame:
    """Hour-by-hour closed loop of a nightly controller on the tank plant.

    ``controller.step(observation)`` is called at ``decide_hour`` every day; the observation
    holds the tank states, the night's mean wet bulb and the main problem's forecast
    (:func:`lookupmpc.cases.chilled_water.forecast_at`). It returns ``t_start`` (hours after
    10 pm; -1 is 9 pm), ``temp_cws``, ``q_charge`` [MWh] (``inf``: until full) and
    optionally ``n_chillers`` (default ``params.n_chillers``, 2). The frame's ``night``
    column numbers the decisions (-1 before the first one); ``undelivered``, at each 8 am, is
    the night's planned charge the plant did not deliver [kWh] (0 for a charge until full).
    """
    p = params or ChilledWaterParameters()
    plant = TankPlant(p)
    state = plant.reset(initial_state or {"h": 0.5, "temp_warm": 12.0})
    if hasattr(controller, "reset"):
        controller.reset()
    hours = frame["hour"].to_numpy()
    names = ("temp_wetbulb", "temp_air", "campus_load", "campus_flow", "temp_return")
    cols = {c: frame[c].to_numpy(dtype=float) for c in names}
    night_of = {ts: i for i, ts in enumerate(nights.index)}
    rows = []
    window_end = -1.0  # absolute hour index where the current night's charging ends (8 am)
    start = np.inf
    remaining = 0.0
    tcws = 18.0
    n_chillers = float(p.n_chillers)
    night_number = -1
    for i in range(len(frame)):
        if hours[i] == decide_hour:
            pos_10pm = i + (cw.PLAN_HOUR - decide_hour)
            key = frame.index[pos_10pm % len(frame)]
            night = nights.iloc[night_of.get(key, 0)]
            obs = {
                **state,
                "temp_wb_mean": float(night["temp_wb_mean"]),
                **cw.forecast_at(frame, nights, pos_10pm % len(frame), horizon, state),
            }
            u = controller.step(obs)
            start = pos_10pm + float(u["t_start"])
            window_end = pos_10pm + NIGHT_HOURS
            remaining = float(u["q_charge"]) * 1000.0
            tcws = float(u["temp_cws"])
            n_chillers = float(u.get("n_chillers", p.n_chillers))
            night_number += 1
        # share of this hour within [start, 8 am] and needed for the remaining charge
        share = float(np.clip(min(i + 1.0, window_end) - max(float(i), start), 0.0, 1.0))
        if share > 0 and remaining > 0:
            full = cw.full_hour_charge(state["temp_warm"], p, n_chillers)
            share = min(share, remaining / full) if full > 0 else 0.0
        else:
            share = 0.0
        out = plant.step(
            {"charge": share, "temp_cws": tcws, "n_chillers": n_chillers},
            {c: float(v[i]) for c, v in cols.items()},
        )
        remaining -= out["charged"]
        state = {"h": out["h"], "temp_warm": out["temp_warm"]}
        rows.append(
            {
                "charge": share,
                "temp_cws": tcws,
                "night": night_number,
                "undelivered": _undelivered(remaining) if i + 1 == window_end else 0.0,
                **out,
            }
        )
    return pd.DataFrame(rows, index=frame.index)


def compare_chillers(tables: DiscreteTables) -> dict[str, Any]:
    """Where the 1-chiller table is feasible and where it beats 2 chillers (section 7.9.2).

    Parameters
    ----------
    tables : DiscreteTables
        Of :func:`lookupmpc.cases.chilled_water.solve_chillers`.

    Returns
    -------
    dict
        ``points``, ``feasible`` (1-chiller points that deliver their charge), ``cheaper``
        (feasible points where one chiller's energy is less than two's) and ``share_cheaper``;
        ``by_charge`` -> charge [MWh] -> the lowest warm-node temperature [°C] at which one
        chiller delivers it at some night (NaN: never); ``by_wet_bulb`` -> minimum wet bulb
        [°C] -> share of the feasible points where one chiller is cheaper and the least
        ratio of their energies (1 chiller / 2 chillers).
    """
    one = tables.tables[1.0].dataset["objective"]
    two = tables.tables[2.0].dataset["objective"]
    feasible = one.notnull()  # infeasible points are NaN
    cheaper = feasible & (one < two)
    ratio = (one / two).where(feasible)
    by_charge = {}
    for q in one["q_charge"].values:
        warm = feasible.sel(q_charge=q).any(dim=("temp_wb_min", "temp_wb_range"))
        temps = warm["temp_warm_10pm"].values[warm.values]
        by_charge[float(q)] = float(temps.min()) if temps.size else float("nan")
    by_wet_bulb = {}
    for wb in one["temp_wb_min"].values:
        f = int(feasible.sel(temp_wb_min=wb).sum())
        c = int(cheaper.sel(temp_wb_min=wb).sum())
        by_wet_bulb[float(wb)] = {
            "share_cheaper": c / f if f else float("nan"),
            "least_ratio": float(ratio.sel(temp_wb_min=wb).min()),
        }
    return {
        "points": int(one.size),
        "feasible": int(feasible.sum()),
        "cheaper": int(cheaper.sum()),
        "share_cheaper": float(cheaper.sum() / max(int(feasible.sum()), 1)),
        "by_charge": by_charge,
        "by_wet_bulb": by_wet_bulb,
    }


def _undelivered(remaining: float) -> float:
    """Planned charge left at 8 am (none for a charge until full). [kWh]"""
    return max(remaining, 0.0) if np.isfinite(remaining) else 0.0


class _Base:
    name = "base"

    def step(self, obs: Mapping[str, Any]) -> dict[str, float]:
        return cw.base_case_rule(obs["h"], obs["temp_wb_mean"])


def run_study(
    table: LookupTable | None = None,
    chillers_table: DiscreteTables | None = None,
    *,
    chillers: bool = True,
    nights: int = 3,
    h_min: float = 0.1,
    days: int | None = None,
    start_day: int = 0,
    grid: Mapping[str, float] | None = None,
    weather: str = cw.WEATHER,
    initial_state: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """The annual test: plant energy of the base case and the decomposed lookup controller.

    Parameters
    ----------
    table : LookupTable, optional
        The sub-table (solved from :func:`lookupmpc.cases.chilled_water.problem` if not given).
    chillers_table : DiscreteTables, optional
        The 1- and 2-chiller sub-tables of the ``lookup_chillers`` controller (solved with
        :func:`lookupmpc.cases.chilled_water.solve_chillers`, reusing ``table`` for 2
        chillers, if not given).
    chillers : bool
        Run the ``lookup_chillers`` controller (section 7.9.2's choice of 1 or 2 chillers).
    nights : int
        Prediction horizon of the main problem (the dissertation allows 1-6). [nights]
    h_min : float
        Minimum thermocline height at 10 pm. [-]
    days : int, optional
        Simulate only ``days`` days from ``start_day`` (0 = January 1st; tests); default the
        whole year.
    grid : mapping, optional
        Steps of a reduced sub-problem grid.
    weather : str
        Bundled TMY name, or an EPW, TMY2 or TMY3 CSV path
        (:func:`lookupmpc.weather.read_weather`).

    Returns
    -------
    dict
        ``controllers`` -> name -> ``{"energy" [kWh], "savings", "direct_cooling" [kWh],
        "charged" [kWh], "cop", "nights_charged", "nights_one_chiller",
        "nights_two_chillers", "undelivered" [kWh]}`` (``undelivered``: planned charges the
        plant did not deliver by 8 am, as the tank filled or the chillers fell short),
        ``dissertation``, ``solve`` (seconds, points, evaluations per point of the 2-chiller
        table), ``solve_chillers`` (the same for the 1-chiller table, with its infeasible
        points), ``main`` (plans, evaluations per plan, seconds per plan) and ``seconds``.
    """
    seconds: dict[str, float] = {}
    if table is None:
        t0 = time.perf_counter()
        problem = cw.problem(grid=grid, weather=weather)
        table = solve(problem, executor=1, chunk_size=problem.n_points, progress=False)
        seconds["solve"] = time.perf_counter() - t0
    s = table.summary()
    solved_chillers: dict[str, Any] = {}
    if chillers and chillers_table is None:
        t0 = time.perf_counter()
        chillers_table = cw.solve_chillers(table, grid=grid, weather=weather)
        seconds["solve_chillers"] = time.perf_counter() - t0
    if chillers and chillers_table is not None:
        one = chillers_table.tables[1.0].summary()
        solved_chillers = {
            "points": one["points"],
            "failed": one["failed"],
            "seconds": float(one.get("solve_seconds", seconds.get("solve_chillers", float("nan")))),
            "evaluations_per_point": one.get("evaluations", 0) / one["points"],
        }
    frame = cw.annual_disturbances(weather)
    if days is not None or start_day:
        first = 24 * int(start_day)
        frame = frame.iloc[first : None if days is None else first + 24 * int(days)]
    nights_frame = cw.nightly_conditions(cw.annual_disturbances(weather))
    controllers: dict[str, Any] = {
        "base": _Base(),
        "lookup": cw.decomposed_controller(TableModel(table=table), nights, h_min),
    }
    if chillers and chillers_table is not None:
        controllers["lookup_chillers"] = cw.decomposed_controller(
            TableModel(table=chillers_table), nights, h_min, name="lookup_chillers"
        )
    decide = {"base": cw.PLAN_HOUR - 1, "lookup": cw.PLAN_HOUR, "lookup_chillers": cw.PLAN_HOUR}
    results: dict[str, Any] = {}
    main: dict[str, Any] = {}
    for name, ctrl in controllers.items():
        t0 = time.perf_counter()
        out = closed_loop(ctrl, frame, nights_frame, decide[name], nights, initial_state)
        seconds[name] = time.perf_counter() - t0
        energy = float(out["energy"].sum())
        charged = float(out["charged"].sum())
        day = pd.DatetimeIndex(out.index).normalize()
        per_night = out["chillers_charging"].groupby(out["night"].to_numpy()).max()
        results[name] = {
            "energy": energy,
            "direct_cooling": float(out["direct_cooling"].sum()),
            "charged": charged,
            "cop": charged / energy if energy > 0 else float("nan"),
            "nights_charged": int((out["charge"].groupby(day).sum() > 0).sum()),
            "h_min_reached": float(out["h"].min()),
            "nights_one_chiller": int((per_night == 1.0).sum()),
            "nights_two_chillers": int((per_night == 2.0).sum()),
            "undelivered": float(out["undelivered"].sum()),
        }
        if hasattr(ctrl, "plans"):
            plans = [p for _, p in ctrl.plans]
            main[name] = {
                "plans": len(plans),
                "evaluations_per_plan": float(np.mean([p.nfev for p in plans])) if plans else 0.0,
                "seconds_per_plan": float(np.mean([p.seconds for p in plans])) if plans else 0.0,
            }
    base = results["base"]["energy"]
    for r in results.values():
        r["savings"] = (base - r["energy"]) / base if base > 0 else float("nan")
    return {
        "case": "chilled-water",
        "weather": weather,
        "days": int(len(frame) // 24),
        "nights": nights,
        "h_min": h_min,
        "controllers": results,
        "dissertation": DISSERTATION,
        "solve": {
            "points": s["points"],
            "failed": s["failed"],
            "seconds": float(s.get("solve_seconds", seconds.get("solve", float("nan")))),
            "evaluations_per_point": s.get("evaluations", 0) / s["points"],
        },
        "solve_chillers": solved_chillers,
        "main": main,
        "seconds": seconds,
    }
