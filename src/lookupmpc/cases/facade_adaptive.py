"""Facade: adaptive rectilinear grids against the uniform grids of Table 4.

The dissertation found that most of the gain of a finer facade grid came from one added grid
line, and names irregular and adaptive grids as future work (sections 4.1.5 and 9.2). This
study grows a coarse facade grid line by line with :func:`lookupmpc.refine.refine` (the line
whose midpoint samples show the largest closed-loop loss of the table per added point,
weighted by how often the year's occupied hours fall in its cell) and measures, like
``facade-grid-spacing``, the share of online-MPC savings that each table captures over the
dissertation's six weeks.

The weights come from the occupied hours of the whole TMY year; the captured share is
measured on the six weeks of that same year (as Table 4's grids are): the refinement sees
where the weather goes, not how the controllers do.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from ..control import LookupController, OnlineMPC, RuleController
from ..problem import Condition, Problem
from ..refine import refine
from ..runner import solve
from ..simulate import compare, simulate_problem
from ..store import ResultStore
from ..table import LookupTable
from . import facade, facade_study

__all__ = ["BUDGETS", "START_GRID", "run_study", "start_problem"]

#: Budgets [points] of the adaptive grids; 1960 is half of the uniform 100 W/m² grid.
BUDGETS = (400, 800, 1200, 1960)

#: The coarse starting grid: 6 x 3 x 3 x 3 = 162 points (Table 2's ranges, solar to 800 W/m²
#: as the uniform 400 W/m² grid of Table 4).
START_GRID: dict[str, tuple[float, ...]] = {
    "temp_air": (0.0, 6.0, 12.0, 18.0, 24.0, 30.0),
    "direct_solar": (0.0, 400.0, 800.0),
    "diffuse_solar": (0.0, 400.0, 800.0),
    "internal_gains": (2.0, 10.0, 18.0),
}


def start_problem(grid: dict[str, Sequence[float]] | None = None) -> Problem:
    """The facade problem on the coarse starting grid (:data:`START_GRID` by default)."""
    problem = facade.problem()
    values = START_GRID if grid is None else grid
    conditions = tuple(
        Condition(c.name, tuple(values[c.name]), c.units, c.long_name) for c in problem.conditions
    )
    return problem.replace(conditions=conditions)


def _six_weeks(ds: xr.Dataset) -> xr.Dataset:
    parts = [ds.sel(time=slice(*p)) for p in facade_study.PERIODS.values()]
    return xr.concat(parts, dim="time").assign_attrs(ds.attrs)


class _Evaluator:
    """Captured share of MPC savings over the six weeks, as ``facade-grid-spacing``."""

    def __init__(self, weather: str) -> None:
        self.optimization = facade.problem()
        self.disturbances = facade_study.annual_disturbances(weather)
        kw = {"disturbances": self.disturbances}
        base = simulate_problem(
            self.optimization, RuleController(facade.baseline_rule), name="baseline", **kw
        )
        mpc = simulate_problem(self.optimization, OnlineMPC(self.optimization), name="mpc", **kw)
        self.base, self.mpc = _six_weeks(base), _six_weeks(mpc)

    def __call__(self, table: LookupTable) -> dict[str, float]:
        lookup = simulate_problem(
            self.optimization,
            LookupController(table),
            disturbances=self.disturbances,
            name="lookup",
        )
        results = {"baseline": self.base, "lookup": _six_weeks(lookup), "mpc": self.mpc}
        cmp = compare(
            results, hours=facade_study.OCCUPIED_HOURS, weekdays_only=facade_study.WEEKDAYS_ONLY
        )
        return {
            "captured": float(cmp.loc["lookup", "captured"]),
            "savings": float(cmp.loc["lookup", "savings"]),
            "mpc_savings": float(cmp.loc["mpc", "savings"]),
            "ener_tot": float(cmp.loc["lookup", "ener_tot"]),
        }

    def observed(self) -> dict[str, np.ndarray]:
        """Conditions of every occupied hour of the year (the refinement's weights)."""
        frame = self.disturbances
        index = pd.DatetimeIndex(frame.index)
        lo, hi = facade_study.OCCUPIED_HOURS
        occupied = (index.hour >= lo) & (index.hour < hi)
        if facade_study.WEEKDAYS_ONLY:
            occupied &= index.day_of_week < 5
        return {c: frame[c].to_numpy(dtype=float)[occupied] for c in frame.columns}


def run_study(
    weather: str = "san_francisco",
    budgets: Sequence[int] = BUDGETS,
    spacings: Sequence[float] = (400.0, 200.0, 100.0),
    criterion: str = "plant",
    samples: int = 16,
    start: Problem | None = None,
) -> dict[str, Any]:
    """Uniform grids of Table 4 against adaptive grids of growing budgets.

    Parameters
    ----------
    weather : str
        Bundled weather name, or an EPW, TMY2 or TMY3 CSV path
        (:func:`lookupmpc.weather.read_weather`).
    budgets : sequence of int
        Most points of each adaptive grid (one refinement to the largest; each budget's
        grid is the last one of its path that fits).
    spacings : sequence of float
        Solar spacings of the uniform grids (Table 4). [W/m²]
    criterion : str
        Error estimate of :func:`lookupmpc.refine.refine`; ``"plant"`` (default) is the
        closed-loop loss on the "real" plant (``M = 0``) in heating + cooling + lighting.
    samples : int
        Midpoint samples per candidate line.
    start : Problem, optional
        Starting grid (default :func:`start_problem`).

    Returns
    -------
    dict
        ``grids``: one row per table, ``grid`` ("uniform 400", ..., "adaptive start",
        "adaptive 800", ...), ``budget``, ``points`` (of the table), ``solved`` (points the
        refinement solved to reach it, midpoint samples included; the table's points for a
        uniform grid), ``captured`` and ``savings`` (fractions, six weeks), ``mpc_savings``,
        ``ener_tot`` [kWh/m²]; ``lines``: the refinement's path, one row per added line;
        ``target``: the uniform 100 W/m² grid against the best adaptive grid within half its
        points; ``settings``; ``units``; ``seconds``.
    """
    t0 = time.perf_counter()
    evaluate = _Evaluator(weather)
    seconds: dict[str, float] = {"baseline_and_mpc": time.perf_counter() - t0}
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for spacing in spacings:
        solar_max = 800.0 if spacing >= 400 else 600.0
        problem = facade.problem(direct_step=spacing, diffuse_step=spacing, solar_max=solar_max)
        table = solve(problem, progress=False)
        rows.append(
            {
                "grid": f"uniform {spacing:g}",
                "budget": None,
                "points": int(problem.n_points),
                "solved": int(problem.n_points),
                **evaluate(table),
            }
        )
    seconds["uniform"] = time.perf_counter() - t0

    begin = start_problem() if start is None else start
    budgets = sorted(int(b) for b in budgets)
    t0 = time.perf_counter()
    with ResultStore(":memory:", begin.hash(), begin.to_json()) as db:
        result = refine(
            begin,
            budgets[-1],
            store=db,
            criterion=criterion,
            samples=samples,
            observed=evaluate.observed(),
        )
        seconds["refine"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        history = result.history
        picks: list[tuple[str, int | None, Any]] = [("adaptive start", None, history[0])]
        for budget in budgets:
            fitting = [s for s in history if s.points <= budget]
            if fitting:
                picks.append((f"adaptive {budget}", budget, fitting[-1]))
        for name, limit, step in picks:
            table = solve(begin.replace(conditions=step.conditions), store=db, progress=False)
            rows.append(
                {
                    "grid": name,
                    "budget": limit,
                    "points": step.points,
                    "solved": step.solved,
                    **evaluate(table),
                }
            )
    seconds["adaptive_tables"] = time.perf_counter() - t0
    lines = [
        {
            "step": i,
            "axis": s.added.axis,
            "value": s.added.value,
            "points": s.points,
            "solved": s.solved,
            "estimated_loss": s.added.score,
        }
        for i, s in enumerate(history[1:], start=1)
        if s.added is not None
    ]
    return {
        "grids": rows,
        "lines": lines,
        "target": _target(rows),
        "settings": {
            "criterion": criterion,
            "samples": samples,
            "start_points": history[0].points,
            "observed": "occupied hours of the year",
            "captured_over": "six weeks (Table 4)",
        },
        "units": {
            "points": "1",
            "solved": "1",
            "captured": "1",
            "savings": "1",
            "mpc_savings": "1",
            "ener_tot": "kWh m-2",
            "estimated_loss": "W m-2",
            "value": "units of the axis",
        },
        "seconds": seconds,
    }


def _target(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The uniform 100 W/m² grid against the best adaptive grid with at most half its points."""
    reference = next((r for r in rows if r["grid"] == "uniform 100"), None)
    if reference is None:
        return {}
    half = reference["points"] // 2
    adaptive = [r for r in rows if r["grid"].startswith("adaptive") and r["points"] <= half]
    if not adaptive:
        return {"reference": "uniform 100", "reference_points": reference["points"]}
    best = max(adaptive, key=lambda r: r["captured"])
    reaching = [r for r in adaptive if r["captured"] >= reference["captured"]]
    first = min(reaching, key=lambda r: r["points"]) if reaching else None
    return {
        "reference": "uniform 100",
        "reference_points": reference["points"],
        "reference_captured": reference["captured"],
        "half_points": half,
        "best_adaptive": best["grid"],
        "best_adaptive_points": best["points"],
        "best_adaptive_captured": best["captured"],
        "fewest_points_reaching_reference": None if first is None else first["points"],
        "met": first is not None,
    }
