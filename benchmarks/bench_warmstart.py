"""Evaluations per grid point with warm starts from solved neighbours (issue 13, part 2).

Both sides in one process, through ``lookupmpc.solve`` with the optimizer's cache on (the
evaluations a slow simulator would see: distinct points per grid point):

* cold: the problem's settings at every point (today's default);
* warm: ``options={"warm_start": True}`` (:mod:`lookupmpc.warmstart`): the coarsest
  sub-grid (first and last value of each axis) cold, then sub-grids of halved strides, each
  point from its solved neighbours' optima, with :func:`lookupmpc.warmstart.warm_settings`
  (a coordinate search with mesh expansion, :mod:`lookupmpc.optimize.expanding`).

The facade (two controls) is also shown with the cutting-plane stall search forced on
(``stall_search = "bundle"``; the default ``"auto"`` uses it from three controls on, and the
kink-line search of :mod:`lookupmpc.optimize.kink` for two) and with no stall search
(``stall_search = "none"``).

Figures: evaluations per point (all points; the coarsest sub-grid, solved cold; the
others), share within the benchmark tolerance of
the reference optimum (facade: the 101 x 101 exhaustive search and the tolerance of
``benchmarks/bench_solve.py``; kinked3: its exact optimum, ``|f - f*| <= 1e-3 (1 + |f*|)``),
the solve's CPU time, and the warm phases (solved one after the other: with many workers and
a slow simulator, the small early phases leave workers idle).

Run: ``.venv/bin/python benchmarks/bench_warmstart.py``
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import analytic
import lookupmpc
from bench_robust import kinked3
from bench_solve import batch_objective, within
from lookupmpc.cases import facade
from lookupmpc.optimize import OptimizerSettings, exhaustive_search
from lookupmpc.warmstart import coarse_mask, phases, strides


def with_options(problem: lookupmpc.Problem, **options: bool) -> lookupmpc.Problem:
    settings = problem.optimizer
    return problem.replace(
        optimizer=dataclasses.replace(settings, options={**settings.options, **options})
    )


def run(problem: lookupmpc.Problem) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """(objective per point, evaluations per point, CPU seconds) of ``lookupmpc.solve``.

    CPU time of this process (the solve runs in-process): on a shared machine the wall time
    says more about the other jobs than about the solver.
    """
    t0 = time.process_time()
    table = lookupmpc.solve(problem, executor=1)
    seconds = time.process_time() - t0
    ds = table.dataset
    return (
        ds[problem.objective].values.ravel(),
        ds["nfev"].values.ravel().astype(float),
        seconds,
    )


def report(
    label: str,
    problem: lookupmpc.Problem,
    ok: NDArray[np.bool_],
    nfev: NDArray[np.float64],
    seconds: float,
) -> None:
    """One line: evaluations per point (all, the coarsest sub-grid, the others), accuracy."""
    coarse = coarse_mask(problem.shape, strides(problem.shape)[0])
    print(
        f"  {label:28s}: {nfev.mean():6.1f} evaluations/point (coarsest sub-grid"
        f" {nfev[coarse].mean():5.1f} at {coarse.sum()} points,"
        f" others {nfev[~coarse].mean():5.1f}),"
        f" {ok.mean():7.2%} within tolerance, {seconds:5.2f} s CPU"
    )


def makespan(nfev: NDArray[np.float64], groups: list[NDArray[np.intp]], workers: int) -> float:
    """Evaluations on the critical path with ``workers`` workers, one point per task.

    Each group (phase) starts when the previous one has finished; inside a group the points
    go to the least-loaded worker, longest first. For a simulator of ``t`` seconds per
    evaluation this times ``t`` is the wall time of the solve.
    """
    total = 0.0
    for group in groups:
        loads = np.zeros(workers)
        for cost in np.sort(nfev[group])[::-1]:
            loads[np.argmin(loads)] += cost
        total += float(loads.max())
    return total


def describe_phases(
    problem: lookupmpc.Problem, cold: NDArray[np.float64], warm: NDArray[np.float64]
) -> None:
    """The warm phases of the grid (each one waits for the previous one) and what they cost
    in wall time: the evaluations on the critical path for 1, 8 and 64 workers."""
    ph = phases(problem.shape)
    print(
        f"  warm phases: {len(ph)} in sequence, strides {strides(problem.shape)};"
        f" points per phase {[int(p.points.size) for p in ph]}"
    )
    every = [np.arange(cold.size)]
    spans = []
    for workers in (1, 8, 64):
        c, w = makespan(cold, every, workers), makespan(warm, [p.points for p in ph], workers)
        spans.append(f"{workers} workers {c:.0f} -> {w:.0f} ({c / w:.1f}x)")
    print("  evaluations on the critical path, cold -> warm: " + ", ".join(spans))


def facade_case() -> None:
    base = with_options(facade.problem(), cache=True)
    n = base.n_points
    grid = base.grid_conditions(np.arange(n))
    values = np.stack([grid[d] for d in base.dims], axis=-1)
    ex = exhaustive_search(
        batch_objective(base, values),
        n,
        base.bounds(),
        OptimizerSettings(method="exhaustive", exhaustive_points=101),
    )
    mean = float(np.mean(ex.fun))
    print(f"facade ({n} points, 2 controls), cache on, vs the 101 x 101 exhaustive optimum:")
    bundle = base.replace(optimizer=dataclasses.replace(base.optimizer, stall_search="bundle"))
    none = base.replace(optimizer=dataclasses.replace(base.optimizer, stall_search="none"))
    counts = {}
    for label, problem in (
        ("cold", base),
        ("warm", with_options(base, warm_start=True)),
        ("cold, stall_search = bundle", bundle),
        ("warm, stall_search = bundle", with_options(bundle, warm_start=True)),
        ("cold, stall_search = none", none),
        ("warm, stall_search = none", with_options(none, warm_start=True)),
    ):
        f, nfev, seconds = run(problem)
        report(label, problem, within(f, ex.fun, mean), nfev, seconds)
        counts[label] = nfev
    describe_phases(base, counts["cold"], counts["warm"])


def kinked3_case() -> None:
    base = with_options(kinked3(OptimizerSettings()), cache=True)
    grid = base.grid_conditions(np.arange(base.n_points))
    best = analytic.kinked3_optimum(grid["a"], grid["b"], grid["c"], grid["d"])
    print(f"kinked3 ({base.n_points} points, 3 controls), cache on, vs the exact optimum:")
    counts = {}
    for label, problem in (("cold", base), ("warm", with_options(base, warm_start=True))):
        f, nfev, seconds = run(problem)
        report(label, problem, np.abs(f - best) <= 1e-3 * (1 + np.abs(best)), nfev, seconds)
        counts[label] = nfev
    describe_phases(base, counts["cold"], counts["warm"])


def clipped3_problem() -> lookupmpc.Problem:
    """``tests/analytic.py`` ``clipped3``: an optimum not linear in the conditions."""
    return lookupmpc.Problem(
        name="clipped3",
        conditions=(
            lookupmpc.Condition("a", tuple(np.linspace(0.0, 2.0, 9))),
            lookupmpc.Condition("b", tuple(np.linspace(-0.5, 0.5, 5))),
            lookupmpc.Condition("c", tuple(np.linspace(-0.5, 1.0, 7))),
        ),
        controls=(
            lookupmpc.Control("x1", 0.0, 1.0, initial=0.0, step=0.1),
            lookupmpc.Control("x2", -2.0, 3.0, initial=0.0, step=0.25),
            lookupmpc.Control("x3", -3.0, 3.0, initial=0.0, step=0.2),
        ),
        model=lookupmpc.PythonModel("analytic:clipped3", outputs={"f": "1"}),
        objective="f",
        optimizer=OptimizerSettings(options={"cache": True}),
    )


def clipped3_case() -> None:
    base = clipped3_problem()
    grid = base.grid_conditions(np.arange(base.n_points))
    best = analytic.clipped3_optimum(grid["a"], grid["b"], grid["c"])[1]
    print(f"clipped3 ({base.n_points} points, 3 controls), cache on, vs the exact optimum:")
    for label, problem in (("cold", base), ("warm", with_options(base, warm_start=True))):
        f, nfev, seconds = run(problem)
        report(label, problem, np.abs(f - best) <= 1e-3 * (1 + np.abs(best)), nfev, seconds)


def main() -> None:
    facade_case()
    kinked3_case()
    clipped3_case()


if __name__ == "__main__":
    main()
