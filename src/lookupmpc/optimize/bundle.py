"""A cutting-plane stall search after GPS Hooke-Jeeves: descent along crossing kinks.

Building objectives are piecewise (heating *or* cooling, penalties, ``max``/``min``); where two
or more kinks that are not aligned with the control axes cross, the directions of descent of
``f`` form a thin cone around the kinks' intersection, and a pattern search stops there with
every poll direction outside the cone (on ``tests/analytic.py`` ``kinked3`` about 1 % of all
directions descend at such a point, on ``kinked4`` 0.01-0.1 %). This stage starts where the
GPS search stopped and looks for the cone with a model instead of by chance.

Near a point ``x`` where the GPS search stopped, a piecewise-linear objective is
``f(x + h d) ~ f(x) + h phi(d)`` with ``phi(d) = max_j s_j . d``: ``s_j`` are the gradients of
the pieces that meet at ``x`` (its subdifferential). The cutting-plane model of ``phi`` from the
gradients found so far (Kelley's method; the direction is that of gradient sampling, Burke,
Lewis & Overton 2005) is least over the unit ball at ``d = -g / |g|``, ``g`` the least-norm
point of the convex hull of the ``s_j`` plus the normal cone of the active bounds. Each
iteration evaluates ``f(x + h d)``: a decrease gives a descent direction, then a line search;
otherwise the forward-difference gradient there is one more piece (a cut) and the model is
solved again. A polyhedral ``phi`` has finitely many pieces, so the search either descends or
finds ``g = 0`` (no descent direction: ``x`` is stationary) after a few cuts.

Everything runs in lockstep over the problems (one objective call per round, as the GPS
search). The points are off the GPS mesh: this stage departs from GenOpt (a documented
extension of the default, from three controls on and off for ``poll="coordinate"``; see
:func:`lookupmpc.optimize.multistart.stall_search_of`). Each problem's arithmetic is
independent of the other problems of the batch, so the results do not depend on the chunks.

Limits: the model's radius (:data:`RADIUS` of each control's range) bounds the precision, and
forward differences at ``1e-7`` of the range assume an objective without numerical noise at
that scale (a simulator with few printed digits needs ``stall_search = "none"``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from lookupmpc.optimize._mesh import counted_evaluator, within_budget
from lookupmpc.optimize.base import BatchObjective, ControlBounds

__all__ = ["STALL_SEARCHES", "bundle_search", "min_norm_point"]

#: Values of :attr:`OptimizerSettings.stall_search`.
STALL_SEARCHES = ("auto", "bundle", "kink", "none")

#: Radius of the model's trial points, relative to each control's range.
RADIUS = 1e-4
#: Forward-difference step, relative to :data:`RADIUS`.
DIFF = 1e-3
#: The line search stops refining the step length below this fraction of it.
REFINE = 0.0
#: Relative Frank-Wolfe gap at which the least-norm weights are taken as settled.
GAP = 1e-2
#: A model whose best direction gains less than this over the radius (relative to
#: ``1 + |f|``) means stationary: at a smooth minimum the cuts only see the curvature.
STATIONARY = 1e-8
#: Least relative decrease that counts.
_DECREASE = 1e-12


def min_norm_point(
    s: NDArray[np.float64],
    valid: NDArray[np.bool_],
    c: NDArray[np.float64],
    iterations: int = 40,
    lam0: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least-norm point of ``conv{s_j (valid)} + cone{c_i}``, for each of ``P`` problems.

    Parameters
    ----------
    s : ndarray, shape (P, J, m)
        Gradients (cuts); rows where not ``valid`` are ignored.
    valid : ndarray of bool, shape (P, J)
        At least one per problem.
    c : ndarray, shape (P, K, m)
        Generators of the normal cone of the active bounds (zero rows: none).
    iterations : int
        Most accelerated projected-gradient iterations (FISTA) on the weights; each problem
        stops when its weights settle.
    lam0 : ndarray, shape (P, J), optional
        Starting weights (the previous solution when a cut was added; renormalized).

    Returns
    -------
    g : ndarray, shape (P, m)
        The least-norm points.
    lam : ndarray, shape (P, J)
        The weights of the cuts.
    """
    # Problems are grouped by their number of cuts (the valid ones come first), so that the
    # arithmetic of each problem never depends on the other problems of the batch.
    count = valid.sum(axis=1)
    if np.unique(count).size > 1 or count[0] != s.shape[1]:
        out = np.zeros((s.shape[0], s.shape[2]))
        weights = np.zeros(valid.shape)
        for used in np.unique(count).tolist():
            rows = np.flatnonzero(count == used)
            cols = max(used, 1)
            out[rows], weights[rows, :cols] = min_norm_point(
                s[rows, :cols],
                valid[rows, :cols],
                c[rows],
                iterations,
                None if lam0 is None else lam0[rows, :cols],
            )
        return out, weights
    s = np.where(valid[:, :, None], s, 0.0)
    if s.shape[1] == 1:  # one cut: the cone generators are axes, so the answer is a clip
        g = s[:, 0].copy()
        up, low = (c > 0).any(axis=1), (c < 0).any(axis=1)
        g = np.where(up, np.maximum(g, 0.0), g)
        g = np.where(low, np.minimum(g, 0.0), g)
        return g, valid.astype(float)
    p, j, _ = s.shape
    k = c.shape[1]
    lam_out = np.where(valid, 1.0 / np.maximum(valid.sum(axis=1, keepdims=True), 1), 0.0)
    if lam0 is not None:
        start = np.where(valid, np.maximum(lam0, 0.0), 0.0)
        total = start.sum(axis=1, keepdims=True)
        lam_out = np.where(total > 0.5, start / np.maximum(total, 1e-300), lam_out)
    mu_out = np.zeros((p, k))
    lip = (s * s).sum(axis=(1, 2)) + (c * c).sum(axis=(1, 2)) + 1e-300
    ranks = np.arange(1, j + 1)
    # Each problem iterates until its own weights settle: its result never depends on the
    # other problems of the batch (the runner's results must not depend on the chunks).
    todo = np.arange(p)
    lam, mu = lam_out, mu_out
    lam_prev, mu_prev, ylam, ymu = lam, mu, lam, mu
    ss, cc, ll, vv = s, c, lip, valid
    t = 1.0
    for it in range(iterations):
        # elementwise products and sums: faster than stacked matmuls of tiny matrices
        g = (ylam[:, :, None] * ss).sum(axis=1) + (ymu[:, :, None] * cc).sum(axis=1)
        zl = ylam - (g[:, None, :] * ss).sum(axis=2) / ll[:, None]
        zm = ymu - (g[:, None, :] * cc).sum(axis=2) / ll[:, None]
        # projection of the valid weights onto the simplex (sort-based), cone weights >= 0
        zl = np.where(vv, zl, -np.inf)
        u = -np.sort(-zl, axis=1)
        finite = np.isfinite(u)
        css = np.cumsum(np.where(finite, u, 0.0), axis=1) - 1.0
        cond = finite & (u - css / ranks > 0)
        rho = j - 1 - np.argmax(cond[:, ::-1], axis=1)
        theta = css[np.arange(todo.size), rho] / (rho + 1)
        lam = np.where(vv, np.maximum(zl - theta[:, None], 0.0), 0.0)
        mu = np.maximum(zm, 0.0)
        if it % 10 == 9 or it == iterations - 1:
            # Frank-Wolfe gap of the weights: |g|^2 - min_j s_j.g (and the cone's -c_i.g)
            gl = (lam[:, :, None] * ss).sum(axis=1) + (mu[:, :, None] * cc).sum(axis=1)
            gg = (gl * gl).sum(axis=1)
            sg = np.where(vv, (gl[:, None, :] * ss).sum(axis=2), np.inf)
            cg = (gl[:, None, :] * cc).sum(axis=2)
            gap = gg - np.minimum(sg.min(axis=1), gg + np.minimum(cg.min(axis=1, initial=0), 0))
            change = np.where(gap <= GAP * gg + 1e-300, 0.0, 1.0)
            settled = (change == 0.0) | (it == iterations - 1)
            if settled.any():
                lam_out[todo[settled]] = lam[settled]
                mu_out[todo[settled]] = mu[settled]
                go = ~settled
                todo = todo[go]
                if not todo.size:
                    break
                lam, mu, lam_prev, mu_prev = lam[go], mu[go], lam_prev[go], mu_prev[go]
                ss, cc, ll, vv = ss[go], cc[go], ll[go], vv[go]
        t_next = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        w = (t - 1.0) / t_next
        ylam = lam + w * (lam - lam_prev)
        ymu = mu + w * (mu - mu_prev)
        lam_prev, mu_prev, t = lam, mu, t_next
    lam, mu = lam_out, mu_out
    return (lam[:, :, None] * s).sum(axis=1) + (mu[:, :, None] * c).sum(axis=1), lam


def bundle_search(
    fun: BatchObjective,
    bounds: ControlBounds,
    x: NDArray[np.float64],
    f: NDArray[np.float64],
    rounds: int = 40,
    max_cuts: int | None = None,
    budget: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Improve the points ``x`` (n, m) where a pattern search stopped; see the module text.

    Parameters
    ----------
    fun : BatchObjective
        ``fun(x (k, m), point (k,)) -> (k,)``.
    bounds : ControlBounds
        Box of the controls (``step`` sets the scale of a control without range).
    x, f : ndarray, shapes (n, m) and (n,)
        Start points and their objective values (+inf: not searched).
    rounds : int
        Most line searches per problem.
    max_cuts : int, optional
        Most cuts per descent direction (default ``4 m``).
    budget : ndarray of int, shape (n,), optional
        Evaluations each problem may still spend (``max_evaluations`` less what the pattern
        search spent); a problem stops at the first cut or round that finds its budget
        spent, so it may overrun it by one round's evaluations. None: no cap.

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
    if n == 0 or m == 0:
        return x, f, nfev
    lower = np.asarray(bounds.lower, dtype=float)
    upper = np.asarray(bounds.upper, dtype=float)
    scale = np.where(upper > lower, upper - lower, np.asarray(bounds.step, dtype=float))
    cuts_max = 4 * m if max_cuts is None else max_cuts
    width = cuts_max + 1
    h = RADIUS
    delta = RADIUS * DIFF

    evaluate = counted_evaluator(fun, lower, upper, nfev)  # clipped to the box
    within = within_budget(nfev, budget)

    def gradients(
        at: NDArray[np.float64], fat: NDArray[np.float64], who: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """Forward-difference gradients in scaled units at ``at`` (k, m), steps inside the box."""
        k = who.size
        sign = np.where(at + delta * scale > upper, -1.0, 1.0)  # (k, m)
        rows = np.repeat(at, m, axis=0).reshape(k, m, m)
        eye = np.eye(m)[None]
        rows = rows + eye * (sign * delta * scale)[:, None, :]
        values = evaluate(rows.reshape(k * m, m), np.repeat(who, m)).reshape(k, m)
        with np.errstate(invalid="ignore"):
            out = (values - fat[:, None]) / (sign * delta)
        return np.where(np.isfinite(out), out, np.nan)  # failed evaluations: no cut

    u0 = np.full(m, 1.0 / np.sqrt(m))
    u0[1::2] *= -1.0  # a fixed first direction, off the axes and the diagonal

    def first_cut(who: NDArray[np.intp]) -> NDArray[np.float64]:
        """The gradient of the piece at ``x + h u0`` (inside one piece, unlike at ``x``)."""
        y = np.clip(x[who] + h * u0 * scale, lower, upper)
        return gradients(y, evaluate(y, who), who)

    def cone(at: NDArray[np.float64]) -> NDArray[np.float64]:
        """Normal-cone generators of the active bounds at ``at`` (k, m): rows (k, m, m)."""
        tol = 1e-9 * scale
        up = at >= upper - tol
        low = at <= lower + tol
        return np.eye(m)[None] * (up.astype(float) - low.astype(float))[:, :, None]

    active = within(np.flatnonzero(np.isfinite(f)))
    last_step = np.full(n, 16.0 * h)  # step length of the last line search [scaled units]
    cut_s = np.zeros((n, width, m))
    cut_ok = np.zeros((n, width), dtype=bool)
    lam_keep = np.zeros((n, width))  # the cuts' weights of the last model
    if active.size:  # the first cut: the gradient of a piece at x
        cut_s[active, 0] = first_cut(active)
        cut_ok[active, 0] = np.isfinite(cut_s[active, 0]).all(axis=1)
        active = active[cut_ok[active, 0]]
    for _ in range(rounds):
        active = within(active)
        if not active.size:
            break
        # -- find a descent direction per active problem (cuts until descent or stationary)
        direction = np.zeros((n, m))
        first = np.full(n, np.inf)  # f(x + h d) of the descent direction found
        found = np.zeros(n, dtype=bool)
        searching = active.copy()
        while searching.size:
            searching = within(searching)  # a spent budget: no direction, the point stops
            if not searching.size:
                break
            g, lam_keep[searching] = min_norm_point(
                cut_s[searching], cut_ok[searching], cone(x[searching]), lam0=lam_keep[searching]
            )
            norm = np.linalg.norm(g, axis=1)
            # no descent worth STATIONARY over the radius: stationary (also at smooth minima, where
            # the cuts only see the curvature)
            stationary = norm * h <= STATIONARY * (1.0 + np.abs(f[searching]))
            searching, g, norm = searching[~stationary], g[~stationary], norm[~stationary]
            if not searching.size:
                break
            d = -g / norm[:, None]
            trial = x[searching] + h * d * scale
            ft = evaluate(trial, searching)
            better = ft < f[searching] - _DECREASE * np.abs(f[searching])
            hit = searching[better]
            direction[hit] = d[better]
            first[hit] = ft[better]
            found[hit] = True
            miss = ~better
            searching, trial, ft = searching[miss], trial[miss], ft[miss]
            if not searching.size:
                break
            slot = cut_ok[searching].sum(axis=1)
            full = slot >= width
            searching, trial, ft, slot = (
                searching[~full],
                trial[~full],
                ft[~full],
                slot[~full],
            )
            if not searching.size:
                break
            cut = gradients(np.clip(trial, lower, upper), ft, searching)
            good = np.isfinite(cut).all(axis=1)  # a failed evaluation ends the search there
            searching, cut, slot = searching[good], cut[good], slot[good]
            cut_s[searching, slot] = cut
            cut_ok[searching, slot] = True
        active = np.flatnonzero(found)
        if not active.size:
            break
        # -- line search along the direction: from the last step length, doubled while the
        # cost decreases, then a 1-D pattern search down to REFINE of the step
        d = direction[active]
        best_t = np.full(active.size, h)
        best_f = first[active].copy()
        t0 = np.maximum(2.0 * h, last_step[active])
        values = evaluate(x[active] + t0[:, None] * d * scale, active)
        going = values < best_f
        best_t[going] = t0[going]
        best_f[going] = values[going]
        w = np.where(going, best_t / 2.0, (t0 - h) / 2.0)
        while going.any():
            at = np.flatnonzero(going)
            tt = 2.0 * best_t[at]
            values = evaluate(x[active[at]] + tt[:, None] * d[at] * scale, active[at])
            improved = values < best_f[at]
            best_t[at[improved]] = tt[improved]
            best_f[at[improved]] = values[improved]
            w[at] = best_t[at] / 2.0
            going[at[~improved]] = False
            going &= best_t < 2.0  # beyond the box: the clipped points repeat
        while True:
            at = np.flatnonzero((w >= h) & (w >= REFINE * best_t))
            if not at.size:
                break
            todo = at
            for sign in (1.0, -1.0):
                tt = best_t[todo] + sign * w[todo]
                values = evaluate(x[active[todo]] + tt[:, None] * d[todo] * scale, active[todo])
                improved = values < best_f[todo]
                best_t[todo[improved]] = tt[improved]
                best_f[todo[improved]] = values[improved]
                todo = todo[~improved]  # the other side only where this one failed
            w[at] /= 2.0
        last_step[active] = best_t
        moved = best_f < f[active]
        x[active[moved]] = np.clip(
            x[active[moved]] + best_t[moved, None] * d[moved] * scale, lower, upper
        )
        f[active[moved]] = best_f[moved]
        active = active[moved]
        # the pieces met at the new point differ: new cuts there
        cut_ok[active] = False
        lam_keep[active] = 0.0
        if active.size:
            cut_s[active, 0] = first_cut(active)
            cut_ok[active, 0] = np.isfinite(cut_s[active, 0]).all(axis=1)
            active = active[cut_ok[active, 0]]
    return x, f, nfev


#: Type of :func:`bundle_search`, for the callers that take it as a parameter.
StallSearch = Callable[..., tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]]
