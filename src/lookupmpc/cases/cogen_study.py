"""The cogeneration case's annual closed-loop test (dissertation section 6.1.6, Table 10).

A Chicago TMY3 year (the bundled file) drives the dissertation's probabilistic campus demands
and electricity price (:func:`annual_demands`, fixed seed); three plans run the plant of
:mod:`lookupmpc.cases.cogen_model` hour by hour:

* ``no_cogen``: no generator (grid, electric chiller, boiler);
* ``base``: the base-case rule (generator at capacity or at the load, waste heat to heating
  first, then to the absorption chiller);
* ``lookup``: the decomposed controller, a monthly threshold from the main problem and the
  hourly signals interpolated from the sub-table (one table with a continuous generator
  signal, as the dissertation);
* ``lookup_discrete`` (optional): the same with one sub-table per generator state (off / on),
  choosing at each hour the state of least interpolated cost (section 7.9.2's method).

The cost of a month is its grid + gas cost plus the demand charge ($1.20/kW) on its peak hourly
grid purchase; the annual cost is the sum over the months. ``savings`` is the fraction saved
against ``no_cogen`` (as Table 10's 11.06 % and 11.59 %).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..decompose import DiscreteTables, solve_discrete
from ..models import PythonModel
from ..models.table import TableModel
from ..plant import StaticPlant
from ..runner import solve
from ..table import LookupTable
from . import cogen
from .cogen_model import COGEN_OUTPUTS, CogenParameters, base_case_rule

__all__ = ["DISSERTATION", "SEED", "annual_demands", "closed_loop", "run_study"]

#: Seed of the demands and prices (fixed so the study is reproducible).
SEED = 20110601

#: Table 10 of the dissertation: annual cost [USD] and savings against no cogeneration.
DISSERTATION = {
    "no_cogen": {"cost": 316322.0, "savings": 0.0},
    "base": {"cost": 281352.0, "savings": 0.1106},
    "lookup": {"cost": 279647.0, "savings": 0.1159},
}

#: Daytime hours of the electricity demand, ``first <= hour < last`` (assumption: the text
#: says "during the day" only).
DAY_HOURS = (8, 18)


def annual_demands(weather: str = "chicago", seed: int = SEED) -> pd.DataFrame:
    """Hourly campus demands and grid price of a TMY year (section 6.1.6, Figure 57).

    The text gives the electricity demand (uniform 100-200 kW at night, 300-500 kW by day) and
    says heating and cooling are "probability functions of the outdoor temperature" and the
    price "uniformly random between $0.07-0.14/kWh when the outdoor temperature is low, and
    varies as a probabilistic function of the cooling load in the summer". Our functions
    (assumptions, documented in ``docs/results-cogen.md``), with ``e ~ U(0.7, 1.3)``:

    * heating ``= clip(10 kW/K * (18 °C - T) * e, 0, 200)`` kW (200 kW near -2 °C);
    * cooling ``= clip(7 kW/K * (T - 16 °C) * e, 0, 100)`` kW (100 kW above about 30 °C);
    * price ``~ U(0.07, 0.14)`` $/kWh without cooling load, else
      ``clip(0.09 + 0.001 * cooling + N(0, 0.01), 0.07, 0.20)``.

    Returns
    -------
    DataFrame
        Indexed by hour (local standard time): ``temp_air`` [°C], ``elec_demand``,
        ``heating_demand``, ``cooling_demand`` [kW], ``price`` [USD/kWh], ``month``.
    """
    from ..weather import read_weather

    w = read_weather(weather)
    temp = np.asarray(w.data["temp_air"], dtype=float)
    index = pd.DatetimeIndex(w.data.index)
    rng = np.random.default_rng(seed)
    n = temp.size
    hour = np.asarray(index.hour)
    day = (hour >= DAY_HOURS[0]) & (hour < DAY_HOURS[1])
    elec = np.where(day, rng.uniform(300, 500, n), rng.uniform(100, 200, n))
    heating = np.clip(10.0 * (18.0 - temp) * rng.uniform(0.7, 1.3, n), 0, 200)
    cooling = np.clip(7.0 * (temp - 16.0) * rng.uniform(0.7, 1.3, n), 0, 100)
    cold_price = rng.uniform(0.07, 0.14, n)
    warm_price = np.clip(0.09 + 0.001 * cooling + rng.normal(0, 0.01, n), 0.07, 0.20)
    price = np.where(cooling > 0, warm_price, cold_price)
    return pd.DataFrame(
        {
            "temp_air": temp,
            "elec_demand": elec,
            "heating_demand": heating,
            "cooling_demand": cooling,
            "price": price,
            "month": np.asarray(index.month),
        },
        index=index,
    )


def _plant(**parameters: Any) -> Any:
    model = PythonModel(
        cogen.MODEL_FUNCTION,
        parameters={**CogenParameters().to_dict(), **parameters},
        vectorized=True,
        outputs={k: units for k, (units, _) in COGEN_OUTPUTS.items()},
    )
    return StaticPlant(model)


_DEMANDS = ("elec_demand", "heating_demand", "cooling_demand", "price")


def closed_loop(controller: Any, demands: pd.DataFrame, plant: Any = None) -> pd.DataFrame:
    """Hour-by-hour closed loop: ``plant.reset``, then ``controller.step`` / ``plant.step``.

    ``controller`` is anything with ``step(observation) -> {"u_gen", "u_abs", ...}``; the
    observation is the hour's demands, price and month, plus ``threshold`` (infinite, i.e. no
    threshold, unless the controller returns one). Returns the plant's outputs per hour with
    the controls.
    """
    plant = plant if plant is not None else _plant()
    plant.reset()
    if hasattr(controller, "reset"):
        controller.reset()
    cols = {c: demands[c].to_numpy(dtype=float) for c in (*_DEMANDS, "month")}
    rows = []
    for i in range(len(demands)):
        obs = {c: float(v[i]) for c, v in cols.items()}
        u = controller.step(obs)
        dist = {c: obs[c] for c in _DEMANDS}
        dist["threshold"] = float(u.get("threshold", np.inf))
        ctrl = {"u_gen": float(u["u_gen"]), "u_abs": float(u["u_abs"])}
        if "generator_on" in u:
            dist["generator_on"] = float(u["generator_on"])
        out = plant.step(ctrl, dist)
        rows.append({**ctrl, "threshold": dist["threshold"], **out})
    return pd.DataFrame(rows, index=demands.index)


def _costs(frame: pd.DataFrame, demand_charge: float) -> dict[str, Any]:
    month = pd.DatetimeIndex(frame.index).month
    energy = frame["energy_cost"].groupby(month).sum()
    peak = frame["grid_power"].groupby(month).max()
    demand = demand_charge * peak
    return {
        "cost": float(energy.sum() + demand.sum()),
        "energy_cost": float(energy.sum()),
        "demand_cost": float(demand.sum()),
        "monthly_peak": {int(m): float(v) for m, v in peak.items()},
    }


class _Rule:
    """The base-case rule as a controller."""

    name = "base"

    def step(self, obs: Mapping[str, float]) -> dict[str, float]:
        u = base_case_rule(obs["elec_demand"], obs["heating_demand"])
        return {k: float(v) for k, v in u.items()}


class _Off:
    name = "no_cogen"

    def step(self, obs: Mapping[str, float]) -> dict[str, float]:
        return {"u_gen": 0.0, "u_abs": 0.0}


def run_study(
    table: LookupTable | None = None,
    discrete_table: DiscreteTables | None = None,
    *,
    discrete: bool = False,
    grid: Mapping[str, float] | None = None,
    months: Sequence[int] | None = None,
    weather: str = "chicago",
    seed: int = SEED,
    demand_charge: float = cogen.DEMAND_CHARGE,
) -> dict[str, Any]:
    """The annual test: costs of no cogeneration, the base case and the lookup controller.

    Parameters
    ----------
    table : LookupTable, optional
        The sub-table (solved from :func:`lookupmpc.cases.cogen.problem` if not given).
    discrete_table : DiscreteTables, optional
        On/off sub-tables; with ``discrete=True`` they are solved if not given, and the
        ``lookup_discrete`` controller is added.
    grid : mapping, optional
        Steps of a reduced sub-problem grid (tests), see :func:`lookupmpc.cases.cogen.conditions`.
    months : sequence of int, optional
        Simulate only these months (tests); default the year.
    weather, seed
        TMY file and seed of :func:`annual_demands`.
    demand_charge : float
        Monthly peak demand charge. [USD/kW]

    Returns
    -------
    dict
        ``controllers`` -> name -> ``{"cost", "savings", "energy_cost", "demand_cost",
        "thresholds" (lookup only), "monthly_peak"}``, ``dissertation`` (Table 10),
        ``solve`` (seconds, points, evaluations per point of each table) and ``seconds``.
    """
    seconds: dict[str, float] = {}
    solved: dict[str, Any] = {}
    if table is None:
        t0 = time.perf_counter()
        problem = cogen.problem(grid=grid)
        table = solve(problem, executor=1, chunk_size=problem.n_points, progress=False)
        seconds["solve"] = time.perf_counter() - t0
    s = table.summary()
    solved["lookup"] = {
        "points": s["points"],
        "seconds": float(s.get("solve_seconds", seconds.get("solve", float("nan")))),
        "evaluations_per_point": s.get("evaluations", 0) / s["points"],
    }
    if discrete and discrete_table is None:
        t0 = time.perf_counter()
        discrete_table = solve_discrete(cogen.problem(grid=grid, discrete=True), "generator_on")
        seconds["solve_discrete"] = time.perf_counter() - t0
    if discrete_table is not None:
        evals = sum(t.summary().get("evaluations", 0) for t in discrete_table.tables.values())
        points = sum(t.summary()["points"] for t in discrete_table.tables.values())
        solved["lookup_discrete"] = {
            "points": points,
            "seconds": seconds.get("solve_discrete", float("nan")),
            "evaluations_per_point": evals / points,
        }
    demands = annual_demands(weather, seed)
    if months is not None:
        demands = demands[np.isin(demands["month"], list(months))]
    forecasts = {
        int(m): {
            **{c: g[c].to_numpy(dtype=float) for c in _DEMANDS},
            "demand_charge": demand_charge,
        }
        for m, g in demands.groupby("month")
    }
    controllers: dict[str, Any] = {
        "no_cogen": _Off(),
        "base": _Rule(),
        "lookup": cogen.monthly_controller(TableModel(table=table), forecasts, name="lookup"),
    }
    if discrete_table is not None:
        controllers["lookup_discrete"] = cogen.monthly_controller(
            TableModel(table=discrete_table), forecasts, name="lookup_discrete"
        )
    results: dict[str, Any] = {}
    clipped: dict[str, int] = {}
    for name, ctrl in controllers.items():
        t0 = time.perf_counter()
        frame = closed_loop(ctrl, demands)
        seconds[name] = time.perf_counter() - t0
        results[name] = _costs(frame, demand_charge)
        if hasattr(ctrl, "plans"):
            results[name]["thresholds"] = {int(k): p.decisions["threshold"] for k, p in ctrl.plans}
            results[name]["main_evaluations"] = int(sum(p.nfev for _, p in ctrl.plans))
    reference = results["no_cogen"]["cost"]
    for r in results.values():
        r["savings"] = (reference - r["cost"]) / reference
    # hours whose conditions lay outside the table's grid (prices below 0.10 $/kWh)
    lookup = TableModel(table=table)
    ev = lookup.evaluate(
        {c: demands[c].to_numpy(dtype=float) for c in _DEMANDS},
        {"threshold": np.full(len(demands), 375.0)},
    )
    clipped["lookup"] = int(ev.outputs["table_clipped"].sum())
    return {
        "case": "cogen",
        "hours": len(demands),
        "controllers": results,
        "dissertation": DISSERTATION,
        "solve": solved,
        "clipped_hours": clipped,
        "seconds": seconds,
        "seed": seed,
        "weather": weather,
    }
