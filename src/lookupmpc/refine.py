"""Adaptive refinement of a rectilinear grid: add the grid lines that matter most.

The dissertation found that most of the gain of a finer facade grid came from one added grid
line (section 4.1.5, Table 4) and names irregular and adaptive grids as future work (section
9.2). :func:`refine` grows a grid one line at a time and keeps it rectilinear, so the table
stays an ordinary lookup table (multilinear interpolation, BAS exports unchanged):

1. solve the current grid (every solved point goes to the store);
2. for every cell interval ``[v_k, v_k+1]`` of every axis, the candidate line is its midpoint
   ``m``; solve a few *midpoint samples* on that line (``m`` on the axis, existing grid
   values on the other axes) and estimate the loss of the current table there:

   - ``criterion="loss"`` (default): the closed-loop loss, ``J(u_table(s), s) - J*(s)``, the
     extra objective of applying the table's interpolated controls instead of the optimum
     (never negative: an optimizer's ``J*`` above the table's is counted as 0);
   - ``criterion="plant"``: the same closed-loop loss on the spec's static plant (the model
     with its ``[simulation] plant.parameters``), in the sum of its ``[simulation] kpis``
     outputs: what a closed-loop comparison measures (the facade's objective carries the
     penalty of eq. 18, which its plant, ``M = 0``, does not pay);
   - ``criterion="objective"``: the interpolation error of the objective,
     ``|J_table(s) - J*(s)|``;

3. weight the estimate by how often the interval is visited: the share of ``observed``
   conditions (e.g. a year of weather) inside it, or its share of the axis range without
   observations;
4. add the candidate with the largest estimated loss per added point; repeat until no
   candidate fits in ``budget`` (points of the table) or none has an estimated loss.

Midpoint samples are points of the grid that adding their line would make, so they are
solved once: the store keys points by their condition values, and the problem hash excludes
them (:meth:`lookupmpc.Problem.hash`), so every grid of a refinement, its samples, and
earlier uniform grids of the same problem share one store.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import SpecError
from .problem import Condition, Problem
from .runner import solve
from .store import ResultStore
from .table import STATUS_OK, LookupTable

__all__ = [
    "CRITERIA",
    "Candidate",
    "RefineResult",
    "RefineStep",
    "candidates",
    "observed_from_csv",
    "refine",
    "refine_table_attrs",
]

#: Error estimates a refinement can minimize (see the module docstring).
CRITERIA = ("loss", "plant", "objective")


@dataclass(frozen=True)
class Candidate:
    """A grid line that could be added, with its estimated loss.

    Attributes
    ----------
    axis : str
        The condition whose axis gets the line.
    value : float
        The line's value: the midpoint of an interval of the axis. [units of the axis]
    interval : tuple of float
        The interval ``(v_k, v_k+1)`` it splits. [units of the axis]
    loss : float
        Mean estimated loss at its midpoint samples. [objective units]
    weight : float
        Share of the observed conditions (or of the axis range) in the interval. [-]
    cost : int
        Points the line adds to the table.
    samples : int
        Midpoint samples behind the estimate.
    """

    axis: str
    value: float
    interval: tuple[float, float]
    loss: float
    weight: float
    cost: int
    samples: int

    @property
    def score(self) -> float:
        """Weighted estimated loss, the expected loss the line removes. [objective units]"""
        return self.loss * self.weight

    @property
    def score_per_point(self) -> float:
        """:attr:`score` per added point, the greedy choice. [objective units]"""
        return self.score / max(self.cost, 1)


@dataclass(frozen=True)
class RefineStep:
    """One grid of a refinement: the start or the grid after one added line.

    Attributes
    ----------
    conditions : tuple of Condition
        The grid's axes.
    points : int
        Points of the grid's table.
    solved : int
        Points solved by the refinement so far (grids and midpoint samples, without points
        found in the store before it started).
    added : Candidate or None
        The line added to reach this grid (None for the start).
    estimated_loss : float
        Sum of the scores of all candidates of the grid *before* this step's line: the
        weighted loss estimate left on that grid. [objective units]
    """

    conditions: tuple[Condition, ...]
    points: int
    solved: int
    added: Candidate | None
    estimated_loss: float

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-safe) for ``lookupmpc refine --json``."""
        added = None
        if self.added is not None:
            a = self.added
            added = {
                "axis": a.axis,
                "value": a.value,
                "interval": list(a.interval),
                "loss": a.loss,
                "weight": a.weight,
                "score": a.score,
                "cost": a.cost,
            }
        return {
            "points": self.points,
            "solved": self.solved,
            "added": added,
            "estimated_loss": self.estimated_loss,
            "grid": {c.name: list(c.values) for c in self.conditions},
        }


@dataclass
class RefineResult:
    """What :func:`refine` returns.

    Attributes
    ----------
    table : LookupTable
        The refined grid's table.
    problem : Problem
        The problem with the refined conditions (same hash as the input problem).
    history : list of RefineStep
        The starting grid, then one step per added line.
    candidates : list of Candidate
        The candidates of the final grid (what the next line would have been), best first.
    """

    table: LookupTable
    problem: Problem
    history: list[RefineStep] = field(default_factory=list)
    candidates: list[Candidate] = field(default_factory=list)

    def problem_at(self, budget: int) -> Problem:
        """The problem of the largest grid of the history with at most ``budget`` points."""
        fitting = [s for s in self.history if s.points <= budget]
        if not fitting:
            raise SpecError(
                f"budget: {budget} points is below the starting grid's {self.history[0].points}"
            )
        return self.problem.replace(conditions=fitting[-1].conditions)


def _check_budget(budget: Any, start: int) -> int:
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer):
        raise SpecError(f"--budget: expected a number of points, got {budget!r}")
    if budget < start:
        raise SpecError(
            f"--budget: {budget} points is fewer than the starting grid's {start} points;"
            " expected at least that many"
        )
    return int(budget)


def _observed_array(
    problem: Problem, observed: Mapping[str, ArrayLike] | None
) -> NDArray[np.float64] | None:
    """Observed conditions as ``(n, ndim)``, clipped to the grid (where the table clips)."""
    if observed is None:
        return None
    missing = [d for d in problem.dims if d not in observed]
    if missing:
        raise SpecError(
            f"observed: missing conditions {missing}; expected columns {list(problem.dims)}"
        )
    cols = [np.asarray(observed[d], dtype=float).ravel() for d in problem.dims]
    n = {len(c) for c in cols}
    if len(n) != 1:
        raise SpecError(f"observed: columns of different lengths {sorted(n)}")
    arr = np.stack(cols, axis=-1)
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    if not len(arr):
        raise SpecError("observed: no row with finite values of every condition")
    for j, c in enumerate(problem.conditions):
        arr[:, j] = np.clip(arr[:, j], c.values[0], c.values[-1])
    return arr


def _nearest_index(values: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.intp]:
    pos = np.clip(np.searchsorted(values, x), 1, len(values) - 1)
    left = values[pos - 1]
    return np.where(x - left <= values[pos] - x, pos - 1, pos).astype(np.intp)


def _sample_axes(
    problem: Problem,
    axis: int,
    lo: float,
    hi: float,
    samples: int,
    observed: NDArray[np.float64] | None,
) -> tuple[list[tuple[float, ...]], NDArray[np.float64] | None, float]:
    """Other-axis values of the midpoint samples of interval ``(lo, hi)`` of ``axis``.

    Returns, for each axis, the values of the sample grid (the candidate's axis left empty),
    the observed weight of each sample point (None for uniform) and the interval's weight.
    """
    conds = problem.conditions
    others = [j for j in range(len(conds)) if j != axis]
    # Per-axis sample size m so that m ** (ndim - 1) <= samples (at least 2 where possible).
    m = max(1, math.floor(samples ** (1 / max(len(others), 1)) + 1e-9))
    chosen: list[tuple[float, ...]] = [()] * len(conds)
    if observed is None:
        span = conds[axis].values[-1] - conds[axis].values[0]
        weight = (hi - lo) / span
        for j in others:
            v = conds[j].array
            idx = np.unique(np.round(np.linspace(0, len(v) - 1, min(m, len(v)))).astype(int))
            chosen[j] = tuple(float(v[i]) for i in idx)
        return chosen, None, weight
    x = observed[:, axis]
    inside = (x >= lo) & (x <= hi) if hi == conds[axis].values[-1] else (x >= lo) & (x < hi)
    weight = float(np.mean(inside))
    rows = observed[inside]
    nearest = {j: _nearest_index(conds[j].array, rows[:, j]) for j in others}
    for j in others:
        v = conds[j].array
        if len(rows):
            counts = np.bincount(nearest[j], minlength=len(v))
            top = np.argsort(-counts, kind="stable")[: min(m, len(v))]
            top = top[counts[top] > 0] if np.any(counts[top] > 0) else top
        else:
            top = np.unique(np.round(np.linspace(0, len(v) - 1, min(m, len(v)))).astype(int))
        chosen[j] = tuple(float(v[i]) for i in np.sort(top))
    if not len(rows):
        return chosen, None, weight
    # Weight of each sample point: observed rows whose nearest nodes are the point's nodes.
    grids = np.meshgrid(*[np.asarray(chosen[j]) for j in others], indexing="ij")
    sample_nodes = np.stack([g.ravel() for g in grids], axis=-1)
    row_nodes = np.stack([conds[j].array[nearest[j]] for j in others], axis=-1)
    w = np.array([np.sum(np.all(row_nodes == s, axis=1)) for s in sample_nodes], dtype=float)
    return chosen, w, weight


def _plant_cost(problem: Problem) -> Callable[..., NDArray[np.float64]]:
    """Cost of the spec's static plant: the sum of its KPI outputs (``criterion="plant"``).

    The plant is the problem's model with the ``[simulation] plant.parameters`` overrides
    (the facade's "real" plant has ``M = 0``, section 4.1.2); its KPIs are the outputs
    that :mod:`lookupmpc.metrics` totals (``[simulation] kpis``).
    """
    sim = problem.simulation
    if sim is None or not sim.kpis:
        raise SpecError(
            "--criterion: 'plant' needs the spec's [simulation] kpis (plant outputs to total);"
            " this problem has none; use 'loss' or 'objective'"
        )
    other = sorted(set(sim.plant) - {"parameters"})
    if other:
        raise SpecError(
            f"--criterion: 'plant' evaluates the model as a static plant; the spec's plant"
            f" sets {other}; use 'loss' or 'objective'"
        )
    parameters = dict(sim.plant.get("parameters", {}))
    plant = problem.with_model_parameters(**parameters) if parameters else problem
    outputs = sorted(set(sim.kpis.values()))
    units = plant.model_outputs()
    kinds = {units.get(o, "") for o in outputs}
    if len(kinds) > 1:
        raise SpecError(
            f"--criterion: 'plant' totals the spec's [simulation] kpis {outputs}, but their"
            f" units differ ({sorted(kinds)}); expected one unit; use 'loss' or 'objective'"
        )

    def cost(conditions: Mapping[str, Any], controls: Mapping[str, Any]) -> NDArray[np.float64]:
        out = plant.evaluate(conditions, controls)
        return np.asarray(sum(out[o] for o in outputs), dtype=float)

    return cost


def _losses(
    problem: Problem,
    table: LookupTable,
    sample: LookupTable,
    criterion: str,
    cost: Callable[..., NDArray[np.float64]] | None = None,
) -> NDArray[np.float64]:
    """Estimated loss of ``table`` at the solved points of ``sample`` (NaN where failed)."""
    ds = sample.dataset
    grids = np.meshgrid(*[ds[d].values for d in problem.dims], indexing="ij")
    cond = {d: g.ravel() for d, g in zip(problem.dims, grids, strict=True)}
    best = ds[problem.objective].values.ravel()
    ok = ds["status"].values.ravel() == STATUS_OK
    if criterion == "objective":
        approx = table.interpolate(cond, [problem.objective])[problem.objective]
        loss = np.abs(approx - best)
    else:
        interp = table.interpolate(cond, list(problem.control_names))
        controls = {u: interp[u] for u in problem.control_names}
        if cost is None:
            achieved = problem.evaluate(cond, controls)[problem.objective]
        else:  # the plant's cost at the table's controls and at the optimum's
            optimum = {u: ds[u].values.ravel() for u in problem.control_names}
            achieved, best = cost(cond, controls), cost(cond, optimum)
        loss = np.maximum(achieved - best, 0.0)
    return np.where(ok & np.isfinite(loss), loss, np.nan)


def candidates(
    problem: Problem,
    table: LookupTable,
    db: ResultStore,
    *,
    budget: int | None = None,
    criterion: str = "loss",
    samples: int = 16,
    observed: NDArray[np.float64] | None = None,
    min_spacing: Mapping[str, float] | None = None,
    executor: Any = None,
) -> list[Candidate]:
    """Every line that fits in ``budget``, with its estimated loss, best first.

    Solves the midpoint samples of each candidate (into ``db``, reused from it when stored).
    """
    out: list[Candidate] = []
    spacing = dict(min_spacing or {})
    plant_cost = _plant_cost(problem) if criterion == "plant" else None
    for j, cond in enumerate(problem.conditions):
        if not cond.affects_optimum:  # its lines would be copies: nothing to gain
            continue
        cost = problem.n_points // len(cond.values)
        if budget is not None and problem.n_points + cost > budget:
            continue
        for lo, hi in zip(cond.values[:-1], cond.values[1:], strict=True):
            if hi - lo < 2 * spacing.get(cond.name, 0.0):
                continue
            mid = float(np.round((lo + hi) / 2, 12))
            if not lo < mid < hi:
                continue
            chosen, w, weight = _sample_axes(problem, j, lo, hi, samples, observed)
            if weight <= 0:
                continue
            chosen[j] = (mid,)
            sample_conditions = tuple(
                Condition(c.name, chosen[i], c.units, c.long_name)
                for i, c in enumerate(problem.conditions)
            )
            sample_problem = problem.replace(conditions=sample_conditions)
            sample = solve(sample_problem, executor=executor, store=db, progress=False)
            loss = _losses(problem, table, sample, criterion, plant_cost)
            good = np.isfinite(loss)
            if not np.any(good):
                continue
            if w is not None and np.sum(w[good]) > 0:
                mean = float(np.sum(loss[good] * w[good]) / np.sum(w[good]))
            else:
                mean = float(np.mean(loss[good]))
            out.append(
                Candidate(
                    cond.name, mid, (float(lo), float(hi)), mean, weight, cost, int(good.sum())
                )
            )
    out.sort(key=lambda c: (-c.score_per_point, c.axis, c.value))
    return out


def refine(
    problem: Problem,
    budget: int,
    *,
    store: ResultStore | str | Path | None = None,
    executor: Any = None,
    criterion: str = "loss",
    samples: int = 16,
    observed: Mapping[str, ArrayLike] | None = None,
    min_spacing: Mapping[str, float] | None = None,
    max_lines: int | None = None,
) -> RefineResult:
    """Refine the problem's grid line by line until ``budget`` points (see the module doc).

    Parameters
    ----------
    problem : Problem
        The starting grid (its conditions) and everything else of the problem.
    budget : int
        Most points of the refined table (midpoint samples that do not become grid points
        are not counted; :attr:`RefineStep.solved` counts every solved point).
    store : ResultStore, path or None
        The result store; the starting grid, every refined grid and the midpoint samples
        share it (and reuse points solved earlier, e.g. by ``lookupmpc solve``). ``None``:
        an in-memory store for this call.
    executor
        Where points are solved (see :func:`lookupmpc.solve`).
    criterion : {"loss", "plant", "objective"}
        Loss of the table's controls in the objective, or in the spec's static plant's KPIs
        (closed-loop loss), or the interpolation error of the objective (module docstring).
        [objective or KPI units]
    samples : int
        Most midpoint samples per candidate line (>= 1).
    observed : mapping of str to array_like, optional
        Conditions the controller will see (e.g. every occupied hour of a weather year), one
        array per condition: candidates are weighted by the share of them inside their
        interval. Values outside the grid count at its edge (the table clips them).
        Default: weight by the interval's share of the axis range.
    min_spacing : mapping of str to float, optional
        Smallest spacing of lines per axis. [units of the axis]
    max_lines : int, optional
        Most lines to add.

    Returns
    -------
    RefineResult

    Raises
    ------
    SpecError
        On a budget below the starting grid's points, an unknown criterion, bad samples or
        observed conditions without a column of every condition.
    """
    if criterion not in CRITERIA:
        raise SpecError(f"--criterion: expected one of {list(CRITERIA)}, got {criterion!r}")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SpecError(f"--samples: expected a positive number of points, got {samples!r}")
    if criterion == "plant":
        _plant_cost(problem)  # check the spec first
    if criterion != "objective" and any(u.discrete for u in problem.controls):
        raise SpecError(
            f"--criterion: {criterion!r} interpolates the controls, which discrete controls do not"
            f" allow ({[u.name for u in problem.controls if u.discrete]}); use 'objective'"
        )
    limit = _check_budget(budget, problem.n_points)
    obs = _observed_array(problem, observed)
    own = not isinstance(store, ResultStore)
    db = (
        store
        if isinstance(store, ResultStore)
        else ResultStore(":memory:" if store is None else store, problem.hash(), problem.to_json())
    )
    try:
        before = len(db.read())
        current = problem
        table = solve(current, executor=executor, store=db, progress=False)
        history = [
            RefineStep(current.conditions, current.n_points, len(db.read()) - before, None, 0.0)
        ]
        cands: list[Candidate] = []
        while max_lines is None or len(history) <= max_lines:
            cands = candidates(
                current,
                table,
                db,
                budget=limit,
                criterion=criterion,
                samples=samples,
                observed=obs,
                min_spacing=min_spacing,
                executor=executor,
            )
            estimated = float(sum(c.score for c in cands))
            if not cands or cands[0].score <= 0:
                break
            best = cands[0]
            axis = current.dims.index(best.axis)
            old = current.conditions[axis]
            new = Condition(
                old.name, tuple(sorted((*old.values, best.value))), old.units, old.long_name
            )
            current = current.replace(
                conditions=tuple(new if i == axis else c for i, c in enumerate(current.conditions))
            )
            table = solve(current, executor=executor, store=db, progress=False)
            history.append(
                RefineStep(
                    current.conditions, current.n_points, len(db.read()) - before, best, estimated
                )
            )
        return RefineResult(table, current, history, cands)
    finally:
        if own:
            db.close()


def refine_table_attrs(result: RefineResult) -> dict[str, Any]:
    """NetCDF attrs that record a refinement in its table (JSON strings)."""
    import json

    return {
        "refinement": json.dumps(
            [{k: v for k, v in s.to_dict().items() if k != "grid"} for s in result.history]
        ),
    }


def observed_from_csv(path: str | Path, dims: Sequence[str]) -> dict[str, NDArray[np.float64]]:
    """Observed conditions from a CSV file with a column named after every condition."""
    import pandas as pd

    frame = pd.read_csv(path)
    missing = [d for d in dims if d not in frame.columns]
    if missing:
        raise SpecError(
            f"--observed: {str(path)!r} has no column {missing}; expected columns {list(dims)}"
        )
    return {d: frame[d].to_numpy(dtype=float) for d in dims}
