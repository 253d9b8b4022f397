"""Kink-line search after GPS: descent along a thin valley that runs off the control axes.

Building objectives are piecewise linear in places: heating *or* cooling of a load that is
linear in the controls, plus lighting, give a cost whose valley floor is the line of zero
load. When that line runs almost, but not exactly, along a control axis, the valley is
thinner than any mesh step across it: every coordinate step climbs out of it, one side into
heating and the other into cooling, and a pattern search stops anywhere along the floor (on
the facade case of chapter 4 with natural ventilation between 4 and 89 % where the optimum
ventilates fully; ``benchmarks/bench_warmstart.py``). The cutting-plane stall search
(:mod:`lookupmpc.optimize.bundle`) finds the way out but builds its model from
forward-difference gradients at every point: on the cold facade 133.4 evaluations per point
against 98.3 for the pattern search alone. This search reads the way out from around the
complete poll that has just failed: 100.3 per point, and 99.90 % of the points within the
benchmark's tolerance of the exhaustive optimum instead of 97.67 %.

At a point ``x`` where the coordinate poll failed on mesh step ``h`` (in each control's
units), the kink passes within one step of ``x``, so the poll's own secants mix the two
pieces; one step further out each side lies on one piece, and ``p_i = f(x + 2 h_i e_i) -
f(x + h_i e_i)``, ``q_i = f(x - 2 h_i e_i) - f(x - h_i e_i)`` are the pieces' slopes per mesh
step. If one kink line of ``f = max(s_1 . d, s_2 . d)`` passes through ``x``, the pieces'
gradients have, along each axis ``i``, the components ``p_i`` (the piece on the ``+`` side)
and ``-q_i``; for a pair of axes ``(i, j)`` either the same piece lies on both ``+`` sides
(``s_1 = (p_i, p_j)``, ``s_2 = (-q_i, -q_j)``) or on opposite ones (``s_1 = (p_i, -q_j)``,
``s_2 = (-q_i, p_j)``). For each of the two pairings the steepest descent of the
piecewise-linear model is ``d = -g / |g|``, ``g`` the least-norm point of the segment
``[s_1, s_2]`` (as in gradient sampling, Burke, Lewis & Overton 2005): for the right pairing
it runs along the kink, descending at rate ``|g|``. (The first steps' secants instead, which
on the facade point a few hundredths of a radian off the valley, left 14 cold points of 2880
outside the tolerance against 6, at 0.9 more evaluations per point, with the facade's
previous calibration.) Each candidate costs one
evaluation at ``x + h d``; a decrease starts a line search that doubles the step while the
cost decreases, up to where the ray leaves the box, and the pattern search then restarts
there on its finest mesh (with mesh expansion, :mod:`lookupmpc.optimize.expanding`), to
follow the next kink or bound. Rounds repeat while a candidate descends, at most
:data:`ROUNDS` times.

Cost where nothing descends: the ``2 m`` poll values (evaluated again here, since the search
before keeps no cache across calls), the ``2 m`` one step further and up to ``m (m - 1)``
candidates per point whose controls all lie two steps or more inside their bounds; points
with a control on a bound are left to the pattern search (descent along the bound is a
coordinate direction; a valley that leaves a bound into the box is missed, as at the last 3
cold facade points outside the tolerance, shading on its bound). Points leave the mesh
of the search: the result is off GenOpt's lattice, like the cutting-plane stall search's.

Each problem's arithmetic is independent of the other problems of the batch, so the results
do not depend on the chunks.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from lookupmpc.optimize._mesh import Mesh, counted_evaluator, finer_levels, within_budget
from lookupmpc.optimize.base import BatchObjective, BatchResult, ControlBounds, OptimizerSettings

__all__ = ["MIN_GAIN", "ROUNDS", "kink_directions", "kink_search"]

#: Most rounds of candidates, line search and restarted pattern search per problem.
ROUNDS = 6
#: Least relative decrease of a point's cost that the search keeps (a smaller gain leaves the
#: point where the pattern search stopped): the thin valleys this search is for cost percents
#: (the facade: 1-20 %), while moves that gain 1e-8 of the cost only shift the controls along
#: a nearly flat valley and make the table noisy (section 4.3.1), which changes closed-loop
#: results without a better optimum (the chilled-water case: gains below 6.3e-8).
MIN_GAIN = 1e-6
#: Least relative decrease that counts in a single trial.
_DECREASE = 1e-12

Search = Callable[..., BatchResult]


def _least_norm_on_segment(s1: NDArray[np.float64], s2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Least-norm point of the segment ``[s1, s2]``, row by row: shapes (k, m)."""
    d = s1 - s2
    dd = (d * d).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(dd > 0, -(s2 * d).sum(axis=1) / np.where(dd > 0, dd, 1.0), 0.0)
    return s2 + np.clip(t, 0.0, 1.0)[:, None] * d


def _to_box(
    x: NDArray[np.float64],
    step: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Per row, the largest ``t >= 0`` with ``x + t step`` inside ``[lower, upper]``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(step > 0, (upper - x) / step, np.inf)
        down = np.where(step < 0, (lower - x) / step, np.inf)
    return np.maximum(np.minimum(up, down).min(axis=1), 0.0)


def kink_directions(plus: NDArray[np.float64], minus: NDArray[np.float64]) -> NDArray[np.float64]:
    """Descent candidates along a kink from the slopes of a failed coordinate poll.

    Parameters
    ----------
    plus, minus : ndarray, shape (k, m)
        The pieces' slopes per mesh step on the ``+`` and ``-`` side of each axis
        (``p_i``, ``q_i`` of the module text).

    Returns
    -------
    ndarray, shape (k, m (m - 1), m)
        Unit directions in mesh steps, two per pair of axes (the two pairings of the sides,
        module text); zero rows where a pairing gives no descent (``g = 0``) or a slope is not
        finite.
    """
    k, m = plus.shape
    out = np.zeros((k, max(m * (m - 1), 0), m))
    c = 0
    for i in range(m):
        for j in range(i + 1, m):
            for pair_j in ((plus[:, j], -minus[:, j]), (-minus[:, j], plus[:, j])):
                s1 = np.stack([plus[:, i], pair_j[0]], axis=1)
                s2 = np.stack([-minus[:, i], pair_j[1]], axis=1)
                g = _least_norm_on_segment(s1, s2)
                norm = np.linalg.norm(g, axis=1)
                good = np.isfinite(norm) & (norm > 0)
                safe = np.where(good, norm, 1.0)
                out[good, c, i] = -g[good, 0] / safe[good]
                out[good, c, j] = -g[good, 1] / safe[good]
                c += 1
    return out


def kink_search(
    fun: BatchObjective,
    bounds: ControlBounds,
    settings: OptimizerSettings,
    search: Search,
    x: NDArray[np.float64],
    f: NDArray[np.float64],
    rounds: int = ROUNDS,
    budget: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Improve the points ``x`` (n, m) where a pattern search stopped; see the module text.

    Parameters
    ----------
    fun : BatchObjective
        ``fun(x (k, m), point (k,)) -> (k,)``.
    bounds : ControlBounds
        Box and GenOpt ``Step`` of the controls.
    settings : OptimizerSettings
        The settings of the search that stopped: its finest mesh step
        (``step / MeshSizeDivider**(InitialMeshSizeExponent + increment *
        NumberOfStepReduction)``) is the poll's ``h``, and the restarted search starts one
        level above it.
    search : callable
        The pattern search to restart, ``search(fun, k, bounds, settings, x0=...)``
        (:func:`~lookupmpc.optimize.expanding.expanding_search`).
    x, f : ndarray, shapes (n, m) and (n,)
        Start points and their objective values (+inf: not searched).
    rounds : int
        Most rounds per problem.
    budget : ndarray of int, shape (n,), optional
        Evaluations each problem may still spend (``max_evaluations`` less what the pattern
        search spent): a round starts only where some are left, so a problem may overrun
        its budget by one round (poll, line search and restarted pattern search). None: no
        cap.

    Returns
    -------
    x, f : ndarray
        The improved points (never worse).
    nfev : ndarray of int, shape (n,)
        Evaluations spent per problem.
    """
    x = np.array(x, dtype=float)
    f = np.array(f, dtype=float)
    n, m = x.shape
    nfev = np.zeros(n, dtype=np.int64)
    if n == 0 or m < 2:
        return x, f, nfev
    lower = np.asarray(bounds.lower, dtype=float)
    upper = np.asarray(bounds.upper, dtype=float)
    mesh = Mesh.from_settings(settings, np.asarray(bounds.step, dtype=float)[:, None])
    h = np.asarray(bounds.step, dtype=float) / mesh.fine_divisor  # the finest mesh step
    n_red = settings.number_of_step_reduction
    restart = finer_levels(
        settings,
        max(n_red - 1, 0),
        min(n_red, 1),
        poll="coordinate",
        options={**settings.options, "mesh_expansion": True},
    )
    evaluate = counted_evaluator(fun, lower, upper, nfev)
    within = within_budget(nfev, budget)
    offsets = np.concatenate([np.diag(h), -np.diag(h)])  # the poll's steps, (2 m, m)

    def searchable(rows: NDArray[np.intp]) -> NDArray[np.intp]:
        """The problems among ``rows`` two mesh steps or more inside the box."""
        inside = np.all((x[rows] - 2.0 * h >= lower) & (x[rows] + 2.0 * h <= upper), axis=1)
        return rows[inside & np.isfinite(f[rows])]

    active = searchable(np.arange(n))
    for _ in range(rounds):
        active = within(active)
        if not active.size:
            break
        k = active.size
        xa, fa = x[active], f[active]
        # the failed poll: f one mesh step away along each axis
        rows = (xa[:, None, :] + offsets[None]).reshape(k * 2 * m, m)
        values = evaluate(rows, np.repeat(active, 2 * m)).reshape(k, 2 * m)
        # a coordinate step that descends (the search stopped elsewhere): no kink here
        stalled = np.flatnonzero(np.all(values >= fa[:, None], axis=1))
        # the pieces' slopes one step further out: where the search stalled, the kink passes
        # within one step of x, so the first step's secant mixes the two pieces
        rows = (xa[stalled, None, :] + 2.0 * offsets[None]).reshape(stalled.size * 2 * m, m)
        outer = evaluate(rows, np.repeat(active[stalled], 2 * m)).reshape(stalled.size, 2 * m)
        # failed or infeasible evaluations (NaN, inf) around a point: no model of its kink
        finite = np.all(np.isfinite(outer) & np.isfinite(values[stalled]), axis=1)
        stalled, outer = stalled[finite], outer[finite]
        slope = outer - values[stalled]
        cand = np.zeros((k, max(m * (m - 1), 0), m))
        cand[stalled] = kink_directions(slope[:, :m], slope[:, m:])
        best_f = fa.copy()
        best_d = np.zeros((k, m))
        for c in range(cand.shape[1]):
            d = cand[:, c]
            use = np.flatnonzero(np.abs(d).sum(axis=1) > 0)
            if not use.size:
                continue
            trial = xa[use] + d[use] * h
            inside = np.all((trial >= lower) & (trial <= upper), axis=1)
            use, trial = use[inside], trial[inside]
            ft = evaluate(trial, active[use])
            better = ft < best_f[use] - _DECREASE * np.abs(best_f[use])
            best_f[use[better]] = ft[better]
            best_d[use[better]] = d[use[better]]
        moved = np.flatnonzero(best_f < fa)
        if not moved.size:
            break
        # line search: double the step while the cost decreases, inside the box
        who, d = active[moved], best_d[moved]
        t = np.ones(moved.size)
        fb = best_f[moved]
        going = np.ones(moved.size, dtype=bool)
        while going.any():
            g = np.flatnonzero(going)
            tt = 2.0 * t[g]
            trial = x[who[g]] + tt[:, None] * d[g] * h
            inside = np.all((trial >= lower) & (trial <= upper), axis=1)
            # a doubled step beyond the box: the last trial is where the ray meets the box
            # (an optimum at the end of a valley on a bound lies there)
            out = np.flatnonzero(~inside)
            if out.size:
                tt[out] = _to_box(x[who[g[out]]], d[g[out]] * h, lower, upper)
                trial[out] = x[who[g[out]]] + tt[out, None] * d[g[out]] * h
                going[g[out]] = False
                last = tt > t[g] * (1.0 + 1e-12)
                g, tt, trial = g[last], tt[last], trial[last]
            if not g.size:
                break
            ft = evaluate(trial, who[g])
            improved = ft < fb[g]
            t[g[improved]] = tt[improved]
            fb[g[improved]] = ft[improved]
            going[g[~improved]] = False
        x_new = np.clip(x[who] + t[:, None] * d * h, lower, upper)
        # the pattern search again from there, on its finest meshes, with expansion

        def restarted(
            z: NDArray[np.float64], p: NDArray[np.intp], who: NDArray[np.intp] = who
        ) -> NDArray[np.float64]:
            return fun(z, who[p])

        res = search(restarted, who.size, bounds, restart, x0=x_new)
        nfev[who] += res.nfev
        fr = np.where(np.isfinite(res.fun), res.fun, np.inf)
        take = fr <= fb
        x_new[take], fb[take] = res.x[take], fr[take]
        keep = fb < f[who] - MIN_GAIN * np.abs(f[who])
        x[who[keep]] = x_new[keep]
        f[who[keep]] = fb[keep]
        # the next round where the point moved and is still inside the box
        active = searchable(who[keep])
    return x, f, nfev
