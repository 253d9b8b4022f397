"""Targets of the core pipeline on the facade case (dissertation chapter 4), in one process.

1. ``lookupmpc.solve(facade.problem())`` with its defaults against the loop a user would write:
   ``scipy.optimize.minimize(method="Nelder-Mead")`` per grid point from the same start
   (target: >= 100x faster, and an objective at least as low as the loop's at >= 99 % of the
   points). The dissertation needed 84.5 h for this grid with GenOpt.
2. The default result against an exhaustive 101 x 101 search of the controls (target: within
   0.5 %, or within 0.1 % of the mean optimum where the optimum is near zero, at >= 99 % of
   the points).

"At least as low" is reported twice: strictly (``f <= f_nm + 1e-9 |f_nm|``) and with the
same tolerance as target 2 (``f <= f_nm + max(0.005 |f_nm|, 0.001 mean f)``), because a mesh
method and a simplex method both stop at a finite resolution: at near-zero optima on kinks of
the objective, which of the two lands closer is decided below that resolution.

Run: ``.venv/bin/python benchmarks/bench_solve.py [--quick]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import xarray as xr
from numpy.typing import NDArray

import lookupmpc
from lookupmpc.cases import facade
from lookupmpc.optimize import OptimizerSettings, exhaustive_search, scipy_minimize_loop

#: Solves timed (the best counts).
REPEATS = 3


def batch_objective(problem: lookupmpc.Problem, values: NDArray[np.float64]):  # type: ignore[no-untyped-def]
    """The objective of ``problem`` at grid points ``values`` as a batch objective."""
    cond = {d: values[:, j] for j, d in enumerate(problem.dims)}
    names = problem.control_names

    def fun(x: NDArray[np.float64], point: NDArray[np.intp]) -> NDArray[np.float64]:
        c = {k: v[point] for k, v in cond.items()}
        u = {n: x[:, i] for i, n in enumerate(names)}
        return problem.model.evaluate(c, u).outputs[problem.objective]

    return fun


def within(f: NDArray[np.float64], ref: NDArray[np.float64], mean: float) -> NDArray[np.bool_]:
    return f <= ref + np.maximum(0.005 * np.abs(ref), 0.001 * mean)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="NM loop on every 8th point only")
    args = parser.parse_args()

    problem = facade.problem()
    # xarray imports dask.array lazily the first time it builds a Dataset (about 0.5 s when
    # dask is installed); that one-time import is not the solver's work, so pay it up front.
    t0 = time.perf_counter()
    xr.Dataset({"warm_up": ("x", np.zeros(1))})
    print(f"(one-time lazy import by xarray: {time.perf_counter() - t0:.2f} s, not counted)")
    # The first solve of a process also pays one-time costs (the optimizer's modules imported
    # on first use, NumPy's first calls); it is reported, and the speed-up uses the best of
    # REPEATS solves, as timeit does for short timings (the 16 s loop's own one-time costs are
    # a negligible share of it).
    t0 = time.perf_counter()
    table = lookupmpc.solve(problem)
    t_first = time.perf_counter() - t0
    t_solve = t_first
    for _ in range(REPEATS - 1):
        t0 = time.perf_counter()
        again = lookupmpc.solve(problem)
        t_solve = min(t_solve, time.perf_counter() - t0)
        assert np.array_equal(
            again.dataset[problem.objective].values, table.dataset[problem.objective].values
        )
    ds = table.dataset
    f_ours = ds[problem.objective].values.ravel()
    n = f_ours.size
    values = np.stack(
        [
            np.broadcast_to(
                ds[d].values.reshape([-1 if i == j else 1 for j in range(4)]),
                ds[problem.objective].shape,
            ).ravel()
            for i, d in enumerate(problem.dims)
        ],
        axis=-1,
    )
    ids = np.arange(0, n, 8 if args.quick else 1)
    fun = batch_objective(problem, values[ids])
    bounds = problem.bounds()

    t0 = time.perf_counter()
    nm = scipy_minimize_loop(fun, ids.size, bounds, method="Nelder-Mead")
    t_nm = time.perf_counter() - t0
    t_nm_full = t_nm * n / ids.size

    t0 = time.perf_counter()
    ex = exhaustive_search(
        batch_objective(problem, values),
        n,
        bounds,
        OptimizerSettings(method="exhaustive", exhaustive_points=101),
    )
    t_ex = time.perf_counter() - t0

    mean = float(np.mean(ex.fun))
    ok_ex = within(f_ours, ex.fun, mean)
    strict = f_ours[ids] <= nm.fun + 1e-9 * np.abs(nm.fun)
    tol = within(f_ours[ids], nm.fun, mean)
    nm_ex = within(nm.fun, ex.fun[ids], mean)
    per_point = int(ds["nfev"].sum()) / n
    scaled = " (1/8, scaled)" if args.quick else ""
    lines = [
        f"facade grid: {n} points, 2 controls; defaults: {problem.optimizer}",
        f"lookupmpc.solve (defaults): {t_solve:8.3f} s  {per_point:6.1f} evaluations/point"
        f" (best of {REPEATS}; the process's first solve {t_first:.3f} s)",
        f"Nelder-Mead loop{scaled}: {t_nm_full:8.3f} s  {nm.nfev.mean():6.1f} evaluations/point",
        f"speed-up: {t_nm_full / t_solve:.0f}x (target >= 100x; {t_nm_full / t_first:.0f}x against"
        " the first solve); dissertation: 84.5 h",
        f"objective <= NM loop's: strict {strict.mean():.2%},"
        f" within tolerance {tol.mean():.2%} (target >= 99 %)",
        f"within 0.5 % (0.1 % of mean) of exhaustive 101x101 ({t_ex:.1f} s):"
        f" ours {ok_ex.mean():.2%} (target >= 99 %), NM loop {nm_ex.mean():.2%}",
    ]
    for i in np.argsort(-(f_ours - ex.fun))[:3]:
        lines.append(
            f"  worst vs exhaustive: point {i}: ours {f_ours[i]:.5f},"
            f" exhaustive {ex.fun[i]:.5f} W/m2"
        )
    if (~strict).any():
        gap = (f_ours[ids] - nm.fun)[~strict]
        lines.append(
            f"  where NM is lower: median gap {np.median(gap):.2e}, max {gap.max():.2e} W/m2"
            f" (mean optimum {mean:.3f} W/m2)"
        )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
