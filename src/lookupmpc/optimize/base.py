"""Shared shapes of the batched optimizers.

Every optimizer in :mod:`lookupmpc.optimize` minimizes ``n`` independent problems in lockstep
(one per grid point of a chunk): at each iteration it asks the batch objective for the values of
all trial points of all problems in **one** call, so a vectorized model evaluates a whole chunk
at once and a slow simulator can fan the call out. This is the batch form of the per-point
GenOpt loop of the dissertation (section 3.5).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SOLVER_STATUS",
    "STATUS_CONVERGED",
    "STATUS_FAILED",
    "STATUS_MAX_EVALUATIONS",
    "STATUS_MAX_ITERATIONS",
    "BatchObjective",
    "BatchResult",
    "ControlBounds",
    "OptimizerSettings",
    "best_of_replicas",
]

#: Per-point solver status codes (:attr:`BatchResult.status`), stored in the result store and in
#: the table's ``solver_status`` variable.
STATUS_CONVERGED, STATUS_MAX_ITERATIONS, STATUS_MAX_EVALUATIONS, STATUS_FAILED = 0, 1, 2, 3
SOLVER_STATUS = {
    STATUS_CONVERGED: "converged",
    STATUS_MAX_ITERATIONS: "max_iterations",
    STATUS_MAX_EVALUATIONS: "max_evaluations",
    STATUS_FAILED: "failed",
}

#: ``fun(x, point)`` -> objective values. ``x`` has shape ``(k, m)`` (k trial control vectors,
#: m controls) and ``point`` shape ``(k,)``: the index in ``[0, n)`` of the problem (grid point)
#: each row belongs to. Returns shape ``(k,)``; NaN or +inf marks a failed evaluation, which the
#: optimizers treat as +inf (never as an improvement).
BatchObjective = Callable[[NDArray[np.float64], NDArray[np.intp]], NDArray[np.float64]]


@dataclass(frozen=True)
class ControlBounds:
    """Bounds and search steps of the ``m`` continuous controls, in the problem's order.

    Attributes
    ----------
    lower, upper : ndarray, shape (m,)
        Box bounds; the objective is +inf outside them (GenOpt's treatment of bounds).
    initial : ndarray, shape (m,)
        Initial point of a single-start search.
    step : ndarray, shape (m,)
        GenOpt's per-variable ``Step``: the mesh spacing of variable ``i`` at mesh size
        ``Delta`` is ``Delta * step[i]``.
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    initial: NDArray[np.float64]
    step: NDArray[np.float64]


@dataclass(frozen=True)
class OptimizerSettings:
    """Settings of the grid optimizer, with GenOpt's names where GenOpt has them.

    Attributes
    ----------
    method : str
        Key of :data:`lookupmpc.optimize.METHODS` (``"hooke_jeeves"``, ``"exhaustive"``, ...).
    mesh_size_divider : int
        GenOpt ``MeshSizeDivider`` r (> 1): the mesh size is ``1 / r**s``. The default, 4
        (GenOpt's is 2), is part of the robust default; see ``number_of_step_reduction``.
    initial_mesh_size_exponent : int
        GenOpt ``InitialMeshSizeExponent`` s0 (>= 0).
    mesh_size_exponent_increment : int
        GenOpt ``MeshSizeExponentIncrement`` (>= 1): added to s at each step reduction.
    number_of_step_reduction : int
        GenOpt ``NumberOfStepReduction``: the search of a point stops after this many mesh
        reductions (the dissertation used 5 for the facade, section 4.1.3). The default, 6
        with ``mesh_size_divider = 4``, is part of the robust default (with ``poll``): with
        ``step = 0.1`` on a [0, 1] control the final mesh is 0.1 / 4**6 = 2.4e-5, which the
        steep kinks of building objectives need (see :mod:`lookupmpc.optimize`, "The robust
        default").
    poll : str
        Poll directions tried before each mesh reduction, on the current mesh (an extension
        of GenOpt's GPS, still a GPS method: GenOpt manual, section 5.2.1):
        ``"coordinate"`` is GenOpt's GPS Hooke-Jeeves exactly (exploration along +-e_i only);
        ``"diagonal"`` adds the ``2m(m-1)`` directions ``+-e_i +- e_j``; ``"rotating"`` (the
        default) adds the diagonals and ``2m`` orthogonal directions rotated at each mesh
        level (a Halton sequence, as OrthoMADS), which lets the search follow kinked valleys
        in any direction. See :mod:`lookupmpc.optimize.hooke_jeeves`.
    n_starts : int
        Number of starting points: 1 starts from each control's ``initial``; more adds uniform
        random starts snapped to the initial mesh (GenOpt ``MultiStart = Uniform``).
    seed : int
        Seed of the random starts (GenOpt ``Seed``).
    max_iterations : int
        Cap on Hooke-Jeeves *iterations* per start and point: one iteration is an exploration
        around the pattern point or x_k (up to 2 m evaluations), a pattern move, or a mesh
        refinement. This is **not** GenOpt's ``MaxIte``, which counts simulations: that is
        ``max_evaluations``.
    max_evaluations : int, optional
        GenOpt's ``MaxIte``: cap on model evaluations (simulations) per start and point, cache
        hits not counted. Checked where an exploration ends, so a point may overrun it by at
        most 2 m evaluations; the point's status is then ``max_evaluations``. The stall search
        after the pattern search spends only what the starts left of ``n_starts *
        max_evaluations``, checked before each of its rounds (an overrun of one round, some
        tens of evaluations); a point it stops so is ``max_evaluations`` too. None: no cap.
    stall_search : str
        What follows the GPS search of each point (off the GPS mesh: a departure from
        GenOpt): ``"kink"`` the kink-line search of :mod:`lookupmpc.optimize.kink` (descent
        along a thin valley the coordinate poll's slopes point to, then the pattern search
        again); ``"bundle"`` the cutting-plane search of :mod:`lookupmpc.optimize.bundle` (a
        descent direction where kinks cross, then line searches, until none is left);
        ``"none"`` nothing (GenOpt); ``"auto"`` (the default) ``"kink"`` for two controls,
        ``"bundle"`` from three, ``"none"`` for one control or ``poll = "coordinate"`` (so
        that GenOpt's settings give GenOpt's algorithm).
    exhaustive_points : int
        Points per control of the exhaustive validation search (101 gives a 101 x 101 grid for
        two controls).
    options : dict
        Extra method-specific options.
    """

    method: str = "hooke_jeeves"
    mesh_size_divider: int = 4
    initial_mesh_size_exponent: int = 0
    mesh_size_exponent_increment: int = 1
    number_of_step_reduction: int = 6
    n_starts: int = 1
    seed: int = 1
    max_iterations: int = 2000
    max_evaluations: int | None = None
    exhaustive_points: int = 101
    poll: str = "rotating"
    stall_search: str = "auto"
    options: dict[str, float | int | str | bool] = field(default_factory=dict)


@dataclass
class BatchResult:
    """Result of a batched minimization, one row per problem (like scipy's ``OptimizeResult``).

    Attributes
    ----------
    x : ndarray, shape (n, m)
        Best control vector found for each problem.
    fun : ndarray, shape (n,)
        Objective at ``x`` (+inf where every evaluation failed).
    nfev : ndarray of int, shape (n,)
        Objective evaluations charged to each problem (cache hits are not charged).
    nit : ndarray of int, shape (n,)
        Iterations of each problem.
    success : ndarray of bool, shape (n,)
        True where the search ended by its own criterion with a finite objective.
    message : list of str
        Why each search stopped.
    status : ndarray of int8, shape (n,)
        :data:`SOLVER_STATUS` code of each point (default: converged where ``success``,
        failed where ``fun`` is not finite, else ``max_iterations``).
    """

    x: NDArray[np.float64]
    fun: NDArray[np.float64]
    nfev: NDArray[np.int64]
    nit: NDArray[np.int64]
    success: NDArray[np.bool_]
    message: list[str]
    status: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, dtype=np.int8))

    def __post_init__(self) -> None:
        if self.status.size != np.asarray(self.fun).size:
            finite = np.isfinite(np.asarray(self.fun, dtype=float))
            self.status = np.select(
                [~finite, np.asarray(self.success, dtype=bool)],
                [STATUS_FAILED, STATUS_CONVERGED],
                STATUS_MAX_ITERATIONS,
            ).astype(np.int8)


def best_of_replicas(
    result: BatchResult, n: int, k: int, what: str, label: str
) -> tuple[BatchResult, NDArray[np.intp]]:
    """Reduce ``n * k`` problems (point-major: k replicas of each point) to the best per point.

    Used for multi-start (replicas = starts) and discrete enumeration (replicas = discrete
    combinations). Ties go to the lowest replica index; ``nfev`` and ``nit`` are summed over
    the replicas; ``x``, ``success`` and ``message`` are the best replica's.

    Returns
    -------
    BatchResult
        One row per point.
    best : ndarray of int, shape (n,)
        Index of the best replica of each point.
    """
    best = np.argmin(result.fun.reshape(n, k), axis=1)  # first minimum on ties
    rows = np.arange(n) * k + best
    return (
        BatchResult(
            x=result.x[rows],
            fun=result.fun[rows],
            nfev=result.nfev.reshape(n, k).sum(axis=1),
            nit=result.nit.reshape(n, k).sum(axis=1),
            success=result.success[rows],
            status=result.status[rows],
            message=[
                f"{result.message[r]} (best of {k} {what}: {label + ' ' if label else ''}{b})"
                for r, b in zip(rows.tolist(), best.tolist(), strict=True)
            ],
        ),
        best,
    )
