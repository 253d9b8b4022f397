"""Multi-start GPS Hooke-Jeeves: several starts per grid point, all run as one batch.

GenOpt's ``MultiStart = Uniform`` (GenOpt manual, section 5.2.3 "Multi-Start GPS Algorithms";
``ModelGPS.getRandomPoints``): the first start is the user's initial point, the others are
uniform random in the box, snapped to the closest point of the initial mesh around the initial
point (and moved one mesh step inwards when that closest point is outside the box). The
dissertation used it with 20 initial points where local minima were a concern (Coffey 2011,
section 6.1.4, "to avoid local minima").

Three deliberate differences from GenOpt: the random starts depend on ``settings.seed`` only
(numpy's generator, not Java's) and are the same for every grid point, so a point's result never
depends on how the grid was split into chunks; each start has its own GPS state (GenOpt carries
its coordinate direction memory from one start to the next); and each start has its own cache
of evaluated points (the starts run concurrently; GenOpt runs them one after the other on one
database, which is why it snaps them to the initial mesh).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lookupmpc.optimize._mesh import Mesh, check_bounds, check_settings, option_bool
from lookupmpc.optimize.base import (
    STATUS_CONVERGED,
    STATUS_MAX_EVALUATIONS,
    BatchObjective,
    BatchResult,
    ControlBounds,
    OptimizerSettings,
    best_of_replicas,
)
from lookupmpc.optimize.bundle import STALL_SEARCHES, bundle_search
from lookupmpc.optimize.expanding import expanding_search
from lookupmpc.optimize.hooke_jeeves import hooke_jeeves_batch
from lookupmpc.optimize.kink import kink_search

__all__ = ["best_of_starts", "multistart_hooke_jeeves", "stall_search_of", "start_points"]


def start_points(bounds: ControlBounds, settings: OptimizerSettings) -> NDArray[np.float64]:
    """The ``settings.n_starts`` starting points shared by every grid point, shape (S, m).

    Row 0 is ``bounds.initial``; rows 1.. are ``lower + u * (upper - lower)`` with ``u`` from
    ``numpy.random.default_rng(settings.seed)``, snapped to the initial mesh
    ``initial + k * step / r**s0`` (GenOpt ``getClosestEuclideanMeshPoint``) and moved one mesh
    step inwards if that leaves the box (GenOpt ``getRandomPoints``).

    Parameters
    ----------
    bounds : ControlBounds
        Box, initial point and ``Step`` of the controls.
    settings : OptimizerSettings
        ``n_starts``, ``seed``, ``mesh_size_divider``, ``initial_mesh_size_exponent``.

    Returns
    -------
    ndarray, shape (n_starts, m)
        Feasible starting points.
    """
    m = check_bounds(bounds)
    check_settings(settings)
    lower = np.asarray(bounds.lower, dtype=float)
    upper = np.asarray(bounds.upper, dtype=float)
    initial = np.asarray(bounds.initial, dtype=float)
    rng = np.random.default_rng(settings.seed)
    u = rng.random((settings.n_starts - 1, m))
    random = lower + u * (upper - lower)
    mesh = Mesh.from_settings(settings, np.asarray(bounds.step, dtype=float))
    unit0 = mesh.unit(0)  # initial mesh step, in finest-lattice units
    h0 = mesh.step * unit0 / mesh.fine_divisor
    k = np.rint((random - initial) / h0).astype(np.int64)
    jlo, jhi = mesh.index_bounds(initial, lower, upper)
    kmin = -((-jlo) // unit0)  # ceil(jlo / unit0): lowest feasible initial-mesh multiple
    kmax = jhi // unit0
    k = np.where(k * unit0 > jhi, k - 1, k)
    k = np.where(k * unit0 < jlo, k + 1, k)
    # a box narrower than one initial mesh step: fall back to the initial point's coordinate
    k = np.where((k < kmin) | (k > kmax), 0, k)
    starts = mesh.to_x(initial, k * unit0, lower, upper)
    return np.vstack([initial[None, :], starts]).reshape(settings.n_starts, m)


def best_of_starts(result: BatchResult, n: int, n_starts: int) -> BatchResult:
    """Reduce a batch of ``n * n_starts`` problems (point-major) to the best start per point.

    Ties go to the lowest start index; ``nfev`` and ``nit`` are summed over the starts; the
    ``success`` and ``message`` are those of the best start.
    """
    return best_of_replicas(result, n, n_starts, "starts", "start")[0]


def multistart_hooke_jeeves(
    fun: BatchObjective,
    n: int,
    bounds: ControlBounds,
    settings: OptimizerSettings,
    x0: NDArray[np.float64] | None = None,
) -> BatchResult:
    """GPS Hooke-Jeeves from ``settings.n_starts`` starts per problem, as one batch.

    Problem ``p``'s start ``s`` is batch problem ``p * S + s``; all ``n * S`` searches run in
    lockstep in one :func:`~lookupmpc.optimize.hooke_jeeves.hooke_jeeves_batch` call, so each
    round is still one call of ``fun``. The best start per problem is kept, and then improved
    by the stall search of ``settings.stall_search`` (:func:`stall_search_of`).

    Parameters
    ----------
    fun : BatchObjective
        ``fun(x (k, m), point (k,)) -> (k,)``.
    n : int
        Number of problems (grid points).
    bounds : ControlBounds
        Box, initial point and GenOpt ``Step`` of the controls.
    settings : OptimizerSettings
        GenOpt settings plus ``n_starts`` and ``seed``; with ``options["mesh_expansion"]``
        each start runs :func:`~lookupmpc.optimize.expanding.expanding_search` (the search
        of warm-started points) instead of Hooke-Jeeves.
    x0 : ndarray, shape (n, m), optional
        Each problem's first start (a warm start, :mod:`lookupmpc.warmstart`) instead of
        ``bounds.initial``; the random starts are unchanged.

    Returns
    -------
    BatchResult
        Best start per problem; ``nfev`` and ``nit`` summed over the starts.
    """
    starts = start_points(bounds, settings)
    n_starts = starts.shape[0]
    # options["mesh_expansion"]: the coordinate search with mesh expansion of warm starts
    search = (
        expanding_search if option_bool(settings, "mesh_expansion", False) else hooke_jeeves_batch
    )
    if n_starts == 1:
        result = search(fun, n, bounds, settings, x0=x0)
    else:
        first = None if x0 is None else np.asarray(x0, dtype=float)
        x0 = np.tile(starts, (n, 1))
        if first is not None:
            x0[::n_starts] = first

        def expanded(x: NDArray[np.float64], problem: NDArray[np.intp]) -> NDArray[np.float64]:
            return fun(x, problem // n_starts)

        result = search(expanded, n * n_starts, bounds, settings, x0=x0)
        result = best_of_starts(result, n, n_starts)
    stall = stall_search_of(settings, len(bounds.lower))
    if stall != "none":
        # max_evaluations caps a point's evaluations in all: the stall search may spend what
        # its starts left of n_starts * max_evaluations
        budget = None
        if settings.max_evaluations is not None:
            budget = n_starts * int(settings.max_evaluations) - result.nfev
        if stall == "bundle":
            x, f, nfev = bundle_search(fun, bounds, result.x, result.fun, budget=budget)
        else:
            x, f, nfev = kink_search(
                fun, bounds, settings, expanding_search, result.x, result.fun, budget=budget
            )
        status = result.status.copy()
        message = list(result.message)
        spent = np.zeros(n, dtype=bool)
        if budget is not None:
            spent = (nfev > 0) & (nfev >= budget) & (status == STATUS_CONVERGED)
            status[spent] = STATUS_MAX_EVALUATIONS
            for i in np.flatnonzero(spent):
                message[i] = "max_evaluations reached in the stall search"
        result = BatchResult(
            x=x,
            fun=f,
            nfev=result.nfev + nfev,
            nit=result.nit,
            success=result.success & ~spent,
            message=message,
            status=status,
        )
    return result


def stall_search_of(settings: OptimizerSettings, m: int = 3) -> str:
    """The stall search ``settings.stall_search`` means for ``m`` controls, checked.

    ``"auto"`` is ``"none"`` for ``poll = "coordinate"`` (GenOpt's algorithm) or one control,
    ``"kink"`` (:mod:`lookupmpc.optimize.kink`) for two controls and ``"bundle"``
    (:mod:`lookupmpc.optimize.bundle`) from three on. With two controls a stall point lies on
    one kink, and the slopes around the failed poll point along it: facade cold 99.90 % of
    points within tolerance at 100.3 evaluations per point, against 100 % at 133.4 with the
    cutting-plane search and 97.67 % at 98.3 without either; from three controls on, crossing
    kinks leave cones of 1 % of the directions or less, which only the cutting-plane model
    finds (kinked3: 100 % against 22.9 % with the kink search; ``benchmarks/bench_warmstart.py``,
    ``benchmarks/bench_robust.py``).

    Raises
    ------
    ValueError
        If it is not one of :data:`~lookupmpc.optimize.bundle.STALL_SEARCHES`.
    """
    value = settings.stall_search
    if value not in STALL_SEARCHES:
        raise ValueError(
            f"optimizer.stall_search: expected one of {list(STALL_SEARCHES)}, got {value!r}"
        )
    if value == "auto":
        if settings.poll == "coordinate" or m < 2:
            return "none"
        return "kink" if m == 2 else "bundle"
    return value
