"""Coordinate pattern search with mesh expansion: the local search of warm-started points.

A point started from its solved neighbours' optimum (:mod:`lookupmpc.warmstart`) is usually
next to its own optimum, and then a fine initial mesh saves the coarse levels of a cold
search. But where the optimum changes regime between neighbours (a window that opens, a
shade that closes) the start is far away, and GenOpt's Hooke-Jeeves, whose step only grows
by one mesh step per pattern move, spends most of a point's evaluations travelling there.
This search therefore *expands* the mesh after repeated successes, as the mesh-size update
of GPS allows (Audet & Dennis 2003, "Analysis of generalized pattern searches", the mesh
size parameter is coarsened after successful iterations; MADS does the same), and refines
it as GenOpt's GPS does (GenOpt manual, section 5.1) when a complete poll fails:

* the poll directions are GenOpt's coordinate directions ``+-e_i``, tried opportunistically
  in GenOpt's order (each coordinate first in the direction that last succeeded for it),
  then the extra directions of ``settings.poll`` on the current mesh (none for
  ``"coordinate"``, the warm starts' poll; ``+-e_i +- e_j`` and the rotated ones otherwise,
  :func:`~.hooke_jeeves.poll_directions`);
* a trial is accepted on strict decrease, and the next trial repeats the successful
  direction; after :data:`EXPAND_AFTER` successes in a row in one direction the mesh is
  expanded by one level (``MeshSizeDivider`` times coarser), at most :data:`EXPANSION`
  levels above the initial mesh;
* the mesh is refined by one level when all ``2 m`` directions failed in a row (a complete
  poll around one point, on one mesh), and the search stops when that happens on the finest
  mesh (``NumberOfStepReduction`` levels below the initial one), or at ``max_evaluations``
  (evaluations) or ``max_iterations`` (complete polls' worth of trials).

Measured cold, from the controls' initial values (not a default: on the off-axis kinks of
``tests/analytic.py`` ``kinked3`` the expansion costs more than it saves), and as the warm
search in ``benchmarks/bench_warmstart.py``.

Every point is an integer vector on the finest mesh (:class:`~._mesh.Mesh`), so the cache
keys are exact; with ``options["cache"]`` (default on) a point is evaluated once per problem
(:class:`~._mesh.PointCache`), and ``nfev`` counts the distinct evaluations. Each problem's
iterates depend on its own objective only, never on the other problems of the batch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lookupmpc.optimize._mesh import (
    Mesh,
    PointCache,
    check_bounds,
    check_settings,
    evaluate_rows,
    option_bool,
)
from lookupmpc.optimize.base import (
    STATUS_CONVERGED,
    STATUS_FAILED,
    STATUS_MAX_EVALUATIONS,
    STATUS_MAX_ITERATIONS,
    BatchObjective,
    BatchResult,
    ControlBounds,
    OptimizerSettings,
)
from lookupmpc.optimize.hooke_jeeves import poll_directions

__all__ = ["EXPAND_AFTER", "EXPANSION", "expanding_search"]

#: Successes in a row, in one direction, after which the mesh is expanded by one level.
EXPAND_AFTER = 4
#: Most mesh levels above the initial one that expansion reaches.
EXPANSION = 2

_MESSAGES = {
    STATUS_CONVERGED: "Complete poll failed on the finest mesh.",
    STATUS_MAX_ITERATIONS: "Maximum number of iterations reached.",
    STATUS_MAX_EVALUATIONS: "Maximum number of evaluations reached.",
    STATUS_FAILED: "Every evaluation failed (objective NaN or inf).",
}


def expanding_search(
    fun: BatchObjective,
    n: int,
    bounds: ControlBounds,
    settings: OptimizerSettings,
    x0: NDArray[np.float64] | None = None,
) -> BatchResult:
    """Minimize ``n`` problems by coordinate search with mesh expansion, in lockstep.

    Parameters
    ----------
    fun : BatchObjective
        ``fun(x (k, m), point (k,)) -> (k,)``; one call per round, one trial per running
        problem.
    n : int
        Number of problems.
    bounds : ControlBounds
        Box, initial point and GenOpt ``Step`` of the m controls.
    settings : OptimizerSettings
        ``mesh_size_divider``, ``initial_mesh_size_exponent``,
        ``mesh_size_exponent_increment``, ``number_of_step_reduction`` (the mesh levels, as
        GenOpt's), ``poll``, ``max_iterations``, ``max_evaluations`` and
        ``options["cache"]``.
    x0 : ndarray, shape (n, m), optional
        Starting points (default ``bounds.initial``); feasible. The mesh of each problem is
        centred on its start.

    Returns
    -------
    BatchResult
        One row per problem; ``nfev`` counts evaluations (cache hits and infeasible trials,
        which are +inf without an evaluation, are not counted).
    """
    m = check_bounds(bounds)
    check_settings(settings)
    lower = np.asarray(bounds.lower, dtype=float)
    upper = np.asarray(bounds.upper, dtype=float)
    if x0 is None:
        origin_rows = np.tile(np.asarray(bounds.initial, dtype=float), (n, 1)).reshape(n, m)
    else:
        origin_rows = np.asarray(x0, dtype=float).reshape(n, m)
        if np.any(origin_rows < lower) or np.any(origin_rows > upper):
            raise ValueError("x0 must lie in [bounds.lower, bounds.upper]")
    mesh = Mesh.from_settings(settings, np.asarray(bounds.step, dtype=float)[:, None])
    origin = np.ascontiguousarray(origin_rows.T)  # (m, n)
    lo_col, hi_col = lower[:, None], upper[:, None]
    jlo, jhi = mesh.index_bounds(origin, lo_col, hi_col)
    n_red = mesh.n_red
    # units of the levels -EXPANSION .. n_red, in finest-lattice units (index: level + EXPANSION)
    units = np.array(
        [mesh.divider ** (mesh.increment * (n_red - t)) for t in range(-EXPANSION, n_red + 1)],
        dtype=np.int64,
    )
    cache = PointCache(jlo, jhi) if option_bool(settings, "cache", True) else None
    nfev = np.zeros(n, dtype=np.int64)
    rows = np.arange(n)

    def evaluate(j: NDArray[np.int64], who: NDArray[np.intp]) -> NDArray[np.float64]:
        """Values at lattice points ``j`` (m, k) of the distinct problems ``who`` (k,)."""
        out = np.full(who.size, np.inf)
        inside = np.all((j >= jlo[:, who]) & (j <= jhi[:, who]), axis=0)
        at = np.flatnonzero(inside)
        if not at.size:
            return out
        jj, ww = j[:, at], who[at]
        if cache is not None:
            found, cached = cache.lookup(ww, jj)
            out[at] = cached
            miss = np.flatnonzero(~found)
            if not miss.size:
                return out
            at, jj, ww = at[miss], jj[:, miss], ww[miss]
        x = mesh.to_x(origin[:, ww], jj, lo_col, hi_col).T
        fresh = evaluate_rows(fun, np.ascontiguousarray(x), ww)
        out[at] = fresh
        nfev[ww] += 1
        if cache is not None:
            cache.insert(ww, miss, fresh)
        return out

    j = np.zeros((m, n), dtype=np.int64)
    f = evaluate(j, rows) if m else np.asarray(fun(origin_rows, rows), dtype=float)
    status = np.full(n, STATUS_CONVERGED, dtype=np.int8)
    nit = np.zeros(n, dtype=np.int64)
    if m == 0 or n == 0:
        nfev[:] = 1 if m == 0 else 0
        return _result(mesh, origin, j, f, nfev, nit, status, lo_col, hi_col)
    level = np.zeros(n, dtype=np.int64)  # 0: the initial mesh; n_red: the finest
    memory = np.ones((m, n), dtype=np.int64)  # GenOpt cooPoi: the sign that last succeeded
    # extra poll directions of each level (none for "coordinate"), in mesh steps; the
    # expanded levels use those of the initial mesh
    extra = poll_directions(settings.poll, m, n_red + 1)
    extra = np.concatenate([np.repeat(extra[:1], EXPANSION, axis=0), extra])
    n_poll = 2 * m + extra.shape[1]  # a complete poll: the 2 m coordinate trials, the extras
    # the next trial: 2 i (memory's sign of coordinate i), 2 i + 1 (the other sign), or
    # 2 m + e (extra direction e)
    poll = np.zeros(n, dtype=np.int64)
    last = np.full(n, -1, dtype=np.int64)  # the direction of the last success (-1: none)
    fails = np.zeros(n, dtype=np.int64)  # failed trials in a row
    streak = np.zeros(n, dtype=np.int64)  # successes in a row in one direction
    active = rows.copy()
    max_ev = settings.max_evaluations
    max_trials = int(settings.max_iterations) * n_poll
    trials = np.zeros(n, dtype=np.int64)
    while active.size:
        a = active
        pa, unit = poll[a], units[level[a] + EXPANSION]
        on_axis = pa < 2 * m
        coord = np.where(on_axis, pa // 2, 0)
        sign = memory[coord, a] * (1 - 2 * (pa % 2))
        # direction ids: 2 i (+e_i), 2 i + 1 (-e_i), 2 m + e (extra direction e)
        direction = np.where(on_axis, 2 * coord + (sign < 0), pa)
        trial = j[:, a].copy()
        at = np.flatnonzero(on_axis)
        trial[coord[at], at] += sign[at] * unit[at]
        off = np.flatnonzero(~on_axis)
        if off.size:
            e = pa[off] - 2 * m
            trial[:, off] += (extra[level[a[off]] + EXPANSION, e] * unit[off, None]).T
        ft = evaluate(trial, a)
        trials[a] += 1
        better = ft < f[a]
        win, lose = a[better], a[~better]
        if win.size:
            wd = direction[better]
            j[:, win] = trial[:, better]
            f[win] = ft[better]
            # one more success in a row in one direction, or the first
            streak[win] = np.where((last[win] == wd) & (fails[win] == 0), streak[win] + 1, 1)
            last[win] = wd
            axis_win = on_axis[better]
            wc = coord[better][axis_win]
            memory[wc, win[axis_win]] = sign[better][axis_win]
            poll[win] = np.where(axis_win, 2 * coord[better], pa[better])  # the same again
            fails[win] = 0
            grow = streak[win] >= EXPAND_AFTER
            grow &= level[win] > -EXPANSION
            level[win[grow]] -= 1
            streak[win[grow]] = 0
        if lose.size:
            streak[lose] = 0
            fails[lose] += 1
            poll[lose] = (poll[lose] + 1) % n_poll
            complete = lose[fails[lose] >= n_poll]
            nit[complete] += 1
            fails[complete] = 0
            finest = complete[level[complete] >= n_red]
            status[finest] = STATUS_CONVERGED
            level[complete[level[complete] < n_red]] += 1
        else:
            finest = lose
        done = np.zeros(n, dtype=bool)
        done[finest] = True
        if max_ev is not None:
            spent = a[(nfev[a] >= max_ev) & ~done[a]]
            status[spent] = STATUS_MAX_EVALUATIONS
            done[spent] = True
        capped = a[(trials[a] >= max_trials) & ~done[a]]
        status[capped] = STATUS_MAX_ITERATIONS
        done[capped] = True
        active = a[~done[a]]
    status[~np.isfinite(f)] = STATUS_FAILED
    return _result(mesh, origin, j, f, nfev, nit, status, lo_col, hi_col)


def _result(
    mesh: Mesh,
    origin: NDArray[np.float64],
    j: NDArray[np.int64],
    f: NDArray[np.float64],
    nfev: NDArray[np.int64],
    nit: NDArray[np.int64],
    status: NDArray[np.int8],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
) -> BatchResult:
    x = np.ascontiguousarray(mesh.to_x(origin, j, lower, upper).T)
    f = np.where(np.isfinite(f), f, np.inf)
    return BatchResult(
        x=x,
        fun=f,
        nfev=nfev,
        nit=nit,
        success=(status == STATUS_CONVERGED) & np.isfinite(f),
        message=[_MESSAGES[int(s)] for s in status],
        status=status,
    )
