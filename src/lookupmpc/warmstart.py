"""Warm starts from solved neighbours: sub-grids of halving strides, each from the coarser.

Coffey (2011), section 9 (future work) names warm starts from neighbouring solutions: the
optimal controls vary smoothly over most of the conditions grid, so a point started from its
neighbours' optimum, with a finer initial mesh, needs far fewer model evaluations than a
cold start. The grid is solved in phases (:func:`phases`):

1. the *coarsest sub-grid* (:func:`coarse_mask` of the first of :func:`strides`: the first
   and last value of each axis, 16 points for four axes) from the problem's own initial
   point, with the problem's settings (a cold search, about 60-90 evaluations each on the
   facade case, whence so few of them);
2. for each halved stride down to 1, the points of that sub-grid not yet solved, in
   diamond-square order: first those with one *odd* axis (an index between two solved
   values), then two, ...; each starts from the linear interpolation of its two solved
   neighbours along each odd axis, averaged over its odd axes (:func:`warm_starts`), snapped
   to the cold search's lattice, with :func:`warm_settings`: a coordinate search on a finer
   initial mesh that expands its mesh after repeated successes
   (:mod:`lookupmpc.optimize.expanding`), so that a start across a change of regime (a window
   that opens between two neighbours) still travels fast.

Opt-in (``optimizer.options["warm_start"] = true``): figures in :mod:`lookupmpc.optimize`
("The robust default") and ``benchmarks/bench_warmstart.py``.

A point's start depends only on the grid and on the results of earlier phases, never on
which chunk finished first, so the results do not depend on the executor, the number of
workers or the chunk size. Points read from a store count as solved (they are the same
results). The phases run one after the other, so the early, small phases leave workers
idle: the benchmark prints the evaluations on the critical path for 1, 8 and 64 workers.
The starting point of each warm-started point travels to
:func:`lookupmpc.optimum.optimize_points` as ``m`` extra columns of its condition values
(:func:`with_starts`), so that the runner's chunk tasks need no other argument.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .optimize._mesh import finer_levels, option_bool
from .optimize.base import OptimizerSettings
from .optimize.multistart import stall_search_of

if TYPE_CHECKING:
    from .problem import Problem

__all__ = [
    "WARM_LEVELS",
    "Phase",
    "coarse_mask",
    "phases",
    "run_phases",
    "snap_to_mesh",
    "strides",
    "uses_warm_starts",
    "warm_settings",
    "warm_starts",
    "with_starts",
]

#: Coarse mesh levels a warm-started point skips unless the cutting-plane stall search
#: follows: it starts at ``initial_mesh_size_exponent + WARM_LEVELS *
#: mesh_size_exponent_increment`` (with the default divider 4: ``step / 16``), and the mesh
#: expansion of :mod:`lookupmpc.optimize.expanding` may take it up to ``step`` where the start
#: is far from the optimum. On the facade with the kink search (``benchmarks/bench_warmstart.py``
#: and a sweep of these two constants): 1 level 26.8 evaluations per point, 2 levels 25.2,
#: 3 levels 25.1, all at 100 % of points within tolerance; without the finest-level drop
#: (``WARM_DROP = 0``) 31.1 / 29.5 / 29.5, also at 100 %.
WARM_LEVELS = 2
#: Finest mesh levels a warm-started point leaves out unless the cutting-plane stall search
#: follows (its last mesh is ``step / 4**5`` with the defaults, one level coarser than the
#: cold search's; two levels: 20.6 evaluations per point at 99.65 %).
WARM_DROP = 1
#: Mesh reductions a warm-started point keeps with the stall search
#: (:mod:`lookupmpc.optimize.bundle`) and three controls or more: it starts on the cold
#: search's last-but-``WARM_STALL_KEEP`` mesh and leaves the precision to the stall search.
WARM_STALL_KEEP = 1
#: Poll of the warm-started points: GenOpt's coordinate directions (the stall search of the
#: problem's settings, :mod:`lookupmpc.optimize.kink` or :mod:`lookupmpc.optimize.bundle`,
#: still follows where it is on).
WARM_POLL = "coordinate"
#: Stride of the finest sub-grid that is not the grid itself; the coarser ones double it
#: (:func:`strides`).
STRIDE = 2


class Phase(NamedTuple):
    """One phase of :func:`run_phases`: its points and where their starts come from."""

    #: Flat (C-order) ids of the grid points of the phase.
    points: NDArray[np.intp]
    #: Stride of the sub-grid of the neighbours the starts are read from; 0: cold starts.
    coarser: int


def uses_warm_starts(problem: Problem) -> bool:
    """Whether :func:`run_phases` warm-starts this problem.

    Only with ``optimizer.options["warm_start"] = true`` (opt-in: a warm-started point's
    result depends on its neighbours, so the table no longer equals a cold online MPC at the
    grid nodes, which ``tests/test_simulate.py`` checks for the default), GPS Hooke-Jeeves
    with one start, continuous controls and an axis of more than :data:`STRIDE` values.
    """
    settings = problem.optimizer
    if settings.method != "hooke_jeeves" or settings.n_starts != 1:
        return False
    if not option_bool(settings, "warm_start", False):
        return False
    if not problem.controls or settings.number_of_step_reduction < 1:
        return False
    if any(d is not None for d in problem.discrete_values()):
        return False
    return any(size > STRIDE for size in problem.shape)


def coarse_mask(shape: tuple[int, ...], stride: int = STRIDE) -> NDArray[np.bool_]:
    """Flat (C-order) mask of the coarse sub-grid: every ``stride``-th index and the last.

    Parameters
    ----------
    shape : tuple of int
        Number of values of each grid axis.
    stride : int
        Sub-grid stride (>= 1).

    Returns
    -------
    ndarray of bool, shape (prod(shape),)
    """
    axes = []
    for size in shape:
        on = np.zeros(size, dtype=bool)
        on[::stride] = True
        on[-1] = True
        axes.append(on)
    mask = np.ones((), dtype=bool)
    for on in axes:
        mask = np.logical_and.outer(mask, on)
    return np.asarray(mask, dtype=bool).reshape(-1)


def _bracket(
    size: int, stride: int, axis_values: NDArray[np.float64] | None = None
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[Any]]:
    """Per index of an axis: the coarse indices at or below and at or above it, and the
    interpolation weight of the one above (in the axis values if given, else in indices)."""
    coarse = np.flatnonzero(coarse_mask((size,), stride))
    i = np.arange(size)
    lo = coarse[np.searchsorted(coarse, i, side="right") - 1]
    hi = coarse[np.searchsorted(coarse, i, side="left")]
    v = i.astype(float) if axis_values is None else np.asarray(axis_values, dtype=float)
    span = v[hi] - v[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where((hi > lo) & (span != 0), (v - v[lo]) / np.where(span != 0, span, 1), 0.0)
    return lo, hi, weight


def strides(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Strides of the sub-grids of :func:`phases`, coarsest first: ``(2**k, ..., 4, 2)``.

    ``2**k`` is the least power of two >= (longest axis - 1), so that the coarsest sub-grid
    holds the first and last values of every axis only (16 points for four axes): each of
    its points costs a cold search, and halving the stride level by level leaves every other
    point a start from neighbours one level closer.

    Examples
    --------
    >>> strides((16, 6, 6, 5))
    (16, 8, 4, 2)
    >>> strides((3,))
    (2,)
    """
    longest = max(shape, default=1)
    top = STRIDE
    while top < longest - 1:
        top *= 2
    out = [top]
    while out[-1] > STRIDE:
        out.append(out[-1] // 2)
    return tuple(out)


def phases(shape: tuple[int, ...], strides_: tuple[int, ...] | None = None) -> list[Phase]:
    """The warm-start phases of a grid, in the order they are solved.

    The coarsest sub-grid (:func:`coarse_mask` of ``strides_[0]``) comes first, solved cold.
    Then, for each finer stride ``s`` (the next ones of ``strides_``, then 1), the points of
    the ``s`` sub-grid not on the ``2 s`` one (the *level*), grouped by their number ``k`` of
    *odd* axes (indices not on the coarser sub-grid of the level), ``k = 1 .. d``: a point's
    neighbours along its odd axes on the coarser sub-grid have ``k - 1`` odd axes, so they are
    solved in an earlier phase (a diamond-square order). Only the grid decides the phases.

    Parameters
    ----------
    shape : tuple of int
        Grid shape.
    strides_ : tuple of int, optional
        Strides of the sub-grids, coarsest first, each half the previous one, the last 2
        (default :func:`strides`).

    Returns
    -------
    list of Phase
        Flat (C-order) point ids of each phase and the stride of the coarser sub-grid its
        starts are read from (0 for the cold first phase). Every grid point is in one phase.
    """
    steps = strides(shape) if strides_ is None else tuple(strides_)
    idx = np.unravel_index(np.arange(int(np.prod(shape))), shape)
    solved = coarse_mask(shape, steps[0])
    out = [Phase(np.flatnonzero(solved), 0)]
    coarser = steps[0]
    for stride in (*steps[1:], 1):
        level = coarse_mask(shape, stride) & ~solved
        odd = np.zeros(level.size, dtype=np.intp)
        for axis, size in enumerate(shape):
            odd += ~coarse_mask((size,), coarser)[idx[axis]]
        for k in range(1, len(shape) + 1):
            points = np.flatnonzero(level & (odd == k))
            if points.size:
                out.append(Phase(points, coarser))
        solved |= level
        coarser = stride
    return out


def warm_starts(
    shape: tuple[int, ...],
    solved_x: NDArray[np.float64],
    points: NDArray[np.intp],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    coarser: int = STRIDE,
    axes: Sequence[NDArray[np.float64]] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Starts of ``points`` from their solved neighbours on the ``coarser`` sub-grid.

    Along each *odd* axis of a point (its index is not on the ``coarser`` sub-grid), the
    linear interpolation, in the axis values (grid indices without ``axes``), of the optima
    of its two neighbours there (the bracketing indices on that sub-grid, the other indices
    unchanged); the start is the mean over its odd axes. Failed neighbours (NaN) are left out
    and the weights of the others renormalized. For an optimum linear in the conditions the
    start is exact, on irregular (refined) axes too.

    Parameters
    ----------
    shape : tuple of int
        Grid shape.
    solved_x : ndarray, shape (prod(shape), m)
        Optimal controls of the grid points (NaN: failed or not solved yet); only the
        neighbours' rows are read, which :func:`phases` solves before ``points``.
    points : ndarray of int
        Flat ids of the points to start.
    lower, upper : ndarray, shape (m,)
        Control bounds (the start is clipped to them).
    coarser : int
        Stride of the sub-grid the neighbours are on.
    axes : sequence of ndarray, optional
        Values of each grid axis (the interpolation weights); default: the indices.

    Returns
    -------
    x0 : ndarray, shape (len(points), m)
        Starting points (NaN rows where every neighbour failed).
    found : ndarray of bool, shape (len(points),)
        Where a start was found.
    """
    points = np.asarray(points, dtype=np.intp)
    m = solved_x.shape[1]
    idx = np.stack(np.unravel_index(points, shape)) if points.size else np.zeros((len(shape), 0))
    idx = idx.astype(np.intp)
    total = np.zeros((points.size, m))
    wsum = np.zeros(points.size)
    for axis, size in enumerate(shape):
        i = idx[axis]
        odd = ~coarse_mask((size,), coarser)[i]
        lo, hi, w = _bracket(size, coarser, None if axes is None else axes[axis])
        for neighbour, weight in ((lo[i], 1.0 - w[i]), (hi[i], w[i])):
            at = idx.copy()
            at[axis] = neighbour
            x = solved_x[np.ravel_multi_index(tuple(at), shape)]
            ok = odd & np.all(np.isfinite(x), axis=1) & (weight > 0)
            total[ok] += weight[ok, None] * x[ok]
            wsum[ok] += weight[ok]
    found = wsum > 0
    x0 = np.full((points.size, m), np.nan)
    x0[found] = np.clip(total[found] / wsum[found, None], lower, upper)
    return x0, found


def warm_settings(settings: OptimizerSettings, m: int) -> OptimizerSettings:
    """Settings of a warm-started point of a problem with ``m`` controls.

    The search is GenOpt's mesh with :data:`WARM_POLL` directions and mesh expansion after
    repeated successes (``options["mesh_expansion"]``,
    :mod:`lookupmpc.optimize.expanding`), from a finer initial mesh: :data:`WARM_LEVELS`
    levels finer than a cold start and :data:`WARM_DROP` levels short of its finest mesh,
    then the stall search of the problem's settings (``"auto"`` resolved for ``m``: the kink
    search for two controls, which starts from the point and mesh the pattern search ends
    on); with the cutting-plane stall search (:mod:`lookupmpc.optimize.bundle`) and three
    controls or more, only the last :data:`WARM_STALL_KEEP` reductions of the cold search,
    the stall search then refining (with two controls a forced cutting-plane search follows
    the mesh levels of the others). At least one reduction is kept.
    Measured with ``benchmarks/bench_warmstart.py``.
    """
    stall = stall_search_of(settings, m)
    n_red = settings.number_of_step_reduction
    if stall == "bundle" and m >= 3:
        keep = min(max(WARM_STALL_KEEP, 1), n_red)
        skip = n_red - keep
    else:
        skip = min(WARM_LEVELS, max(n_red - 1, 0))
        keep = max(n_red - skip - WARM_DROP, min(n_red, 1))
    return finer_levels(
        settings,
        skip,
        keep,
        poll=WARM_POLL,
        stall_search=stall,
        options={**settings.options, "mesh_expansion": True},
    )


def with_starts(values: NDArray[np.float64], x0: NDArray[np.float64]) -> NDArray[np.float64]:
    """Condition values with the starts as ``m`` extra columns (read by ``optimize_points``)."""
    return np.hstack([np.asarray(values, dtype=float), np.asarray(x0, dtype=float)])


RunChunks = Callable[..., None]


def run_phases(
    run: RunChunks,
    problem: Problem,
    executor: Any,
    db: Any,
    acc: Any,
    values: NDArray[np.float64],
    todo: NDArray[np.intp],
    keys: list[str],
    chunk_size: int,
    progress: bool | None,
) -> None:
    """Solve ``todo`` with the runner's chunk loop ``run``, phase by phase (:func:`phases`).

    ``run(problem, executor, db, acc, values, todo, keys, chunk_size, progress)`` is
    :func:`lookupmpc.runner._run`; ``acc.x`` holds the controls solved so far (stored points
    included). Without warm starts (:func:`uses_warm_starts`) this is one call of ``run``.
    """
    if not uses_warm_starts(problem):
        run(problem, executor, db, acc, values, todo, keys, chunk_size, progress)
        return
    bounds = problem.bounds()
    warm = warm_settings(problem.optimizer, len(problem.controls))
    spacing = bounds.step / float(warm.mesh_size_divider) ** warm.initial_mesh_size_exponent
    pending = np.zeros(values.shape[0], dtype=bool)
    pending[todo] = True
    axes = [c.array for c in problem.conditions]
    for phase in phases(problem.shape):
        points = phase.points[pending[phase.points]]  # stored points count as solved
        if not points.size:
            continue
        if not phase.coarser:
            run(problem, executor, db, acc, values, points, keys, chunk_size, progress)
            continue
        x0, found = warm_starts(
            problem.shape, acc.x, points, bounds.lower, bounds.upper, phase.coarser, axes
        )
        if not found.all():  # every neighbour failed: from the controls' initial values
            x0[~found] = bounds.initial
        x0 = snap_to_mesh(x0, bounds.initial, spacing, bounds.lower, bounds.upper)
        starts = np.full((values.shape[0], x0.shape[1]), np.nan)
        starts[points] = x0  # the rows not in points are never read
        run(
            problem,
            executor,
            db,
            acc,
            with_starts(values, starts),
            points,
            keys,
            chunk_size,
            progress,
        )


def snap_to_mesh(
    x0: NDArray[np.float64],
    initial: NDArray[np.float64],
    spacing: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Round starts to the lattice ``initial + k * spacing`` inside the bounds.

    A warm start on the cold search's lattice keeps the bounds (and every point a cold search
    could reach) on the warm search's mesh; an off-lattice start would approach an optimum on
    a bound in ever smaller steps without reaching it.
    """
    k = np.rint((x0 - initial) / spacing)
    x = initial + k * spacing
    x = np.where(x > upper + 1e-12 * np.abs(upper), x - spacing, x)
    x = np.where(x < lower - 1e-12 * np.abs(lower), x + spacing, x)
    return np.clip(x, lower, upper)
