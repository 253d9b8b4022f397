"""Batched optimizers of the grid points: GenOpt's GPS Hooke-Jeeves, in lockstep over a chunk.

Step 2 of the method (Coffey 2011, section 3.5): at every point of the conditions grid,
find the controls that minimize the objective, with the model as a black box. The dissertation
ran GenOpt's GPS Hooke-Jeeves once per point; here all points of a chunk advance together and
each round of the search is **one** call of the batch objective (:data:`~.base.BatchObjective`)
over all of them, so a vectorized model evaluates a chunk at once.

Methods (:data:`METHODS`, selected by :attr:`OptimizerSettings.method`)
-----------------------------------------------------------------------
``"hooke_jeeves"`` (default)
    GPS Hooke-Jeeves with GenOpt's semantics (:mod:`.hooke_jeeves`), from ``n_starts`` starts
    (:mod:`.multistart`; GenOpt ``MultiStart = Uniform`` for ``n_starts > 1``).
``"exhaustive"``
    Full grid of ``exhaustive_points`` values per control (:mod:`.exhaustive`), for validation.
``"nelder_mead"``, ``"scipy"``
    The per-point ``scipy.optimize.minimize`` loop (:mod:`.scipy`), the benchmark baseline
    (``"scipy"`` takes the method from ``options["scipy_method"]``).

Discrete controls (``discrete[i]`` = allowed values) are enumerated around any method
(:mod:`.discrete`).

The robust default
------------------
Building objectives are piecewise (heating *or* cooling, daylight above or below the setpoint,
penalties), and their optima sit on kinks, often on a bound. Plain GenOpt GPS Hooke-Jeeves
(``poll="coordinate"``) stalls where the valley floor is a kink that no coordinate step
follows (e.g. ``|x1 - x2| + 0.1 |x1 + x2 - 1|``), and its result is only as precise as its
finest mesh, which the steep walls of a kink make costly. The default settings therefore are:

* ``poll = "rotating"``: before each mesh reduction, poll ``+-e_i +- e_j`` and ``2m``
  orthogonal directions rotated at every mesh level (OrthoMADS-like, deterministic); a success
  becomes the next iterate and the pattern move then follows the valley
  (:mod:`.hooke_jeeves`);
* ``mesh_size_divider = 4`` with ``number_of_step_reduction = 6``: the final mesh is
  ``step / 4096`` (the dissertation's 5 reductions at GenOpt's divider 2 give ``step / 32``).
  The optima of zero-energy points sit where two kinks cross; reaching them takes a fine
  mesh, and dividing by 4 gets there in fewer rounds than halving ten times;
* ``n_starts = 1``: on the facade case, random starts did not add to the two measures above
  (see ``benchmarks/bench_optimizer.py``); they stay available for multi-modal problems.

Measured on the facade case (2880 points, controls from 0 with ``step = 0.1``;
``benchmarks/bench_solve.py``), against a 101 x 101 exhaustive search, the share of points
within 0.5 % (or 0.1 % of the mean optimum where the optimum is near zero), and against the
per-point scipy Nelder-Mead loop from the same start, the share of points at least as low
within the same tolerance:

==============================================================  ==========  =======  ========
settings                                                        exhaustive  NM loop  evals/pt
==============================================================  ==========  =======  ========
default (rotating poll, divider 4, 6 reductions)                99.93 %     99.55 %  126
rotating poll, divider 2, 10 reductions                         100.0 %     99.06 %  148
rotating poll, divider 2, 8 reductions                          99.93 %     90.0 %   123
plain GenOpt (coordinate poll, divider 2, 5 reductions)         95.0 %      --       40
plain GenOpt, ``step = 0.25`` (dissertation-like)               85.2 %      --       31
==============================================================  ==========  =======  ========

(Rows 2-5 from a start at 0.5; the evaluation counts are with the cache off, as the runner
runs cheap vectorized models; with the cache on the default needs 88-93 per point. Measured
before the facade model's last calibration and before the kink search below;
``benchmarks/bench_solve.py`` has today's.)

After the GPS search, the default runs a *stall search* (``stall_search = "auto"``), which
departs from GenOpt (its trial points are off the GPS mesh; ``poll="coordinate"`` turns it
off, so GenOpt's settings stay GenOpt's algorithm):

* with **two controls**, the kink-line search (:mod:`.kink`): where the coordinate poll has
  failed at every control strictly inside its bounds, the poll's slopes give, for each of
  the two ways the sides of a kink can pair up, the steepest descent of the piecewise-linear
  model (the least-norm point of the two pieces' gradients); one trial each, and where one
  descends a line search that doubles the step up to the box, then the pattern search again
  from there. It is for thin valleys that run almost, not exactly, along an axis: on the
  calibrated facade (natural ventilation up to its bound while the shading eases by a few
  hundredths, at diffuse-only grid points) the pattern search stops anywhere along the floor
  at 2.3 % of the points; the kink search takes the cold default from 97.67 % to 99.90 % of
  points within tolerance for 2.0 more evaluations per point, and the warm-started solve to
  100 % at 25.2 evaluations per point (95.66 % at 23.9 without it, the same warm settings;
  ``benchmarks/bench_warmstart.py``, table below). Gains below
  :data:`~.kink.MIN_GAIN` (1e-6) of the cost are not taken, so nearly flat valleys keep the
  pattern search's point (the chilled-water sub-table is unchanged to the bit);
* from **three controls** on, the cutting-plane search (:mod:`.bundle`): where two or more
  kinks that are not aligned with the control axes cross, the directions of descent form a
  thin cone around the kinks' intersection (about 1 % of all directions on
  ``tests/analytic.py`` ``kinked3``, 0.01-0.1 % on ``kinked4``), which no coordinate,
  diagonal or rotated poll direction meets, nor the kink search's pairs of axes (forced on
  kinked3: 22.9 % of points cold, 14.3 % warm). A cutting-plane model of the objective around
  the point (the gradients of the pieces that meet there, by forward differences) gives the
  direction of least model increase (the least-norm point of their convex hull and of the
  active bounds' normal cone, as in gradient sampling); a trial along it either decreases the
  cost (then a line search) or adds one more piece to the model, until a descent is found or
  none is left. With two controls it reaches 100 % on the facade too, at 133.4 evaluations
  per point cold and 60.2 warm, which is why two controls get the kink search.

On ``kinked3`` (735 points, 3 controls, steps 0.1 / 0.3 / 0.05) and ``kinked4`` (216 points,
4 controls, x4's optimum on its bound), within 1e-3 (abs + rel) of the exact optimum, through
``lookupmpc.solve`` (``benchmarks/bench_robust.py``, evaluations per point with the cache off
as the runner runs these cheap models; ``tests/test_optimize_robust.py`` checks >= 99.5 %):

==============================================================  =========== ===========
settings                                                        kinked3     kinked4
==============================================================  =========== ===========
default (rotating poll, divider 4, 6 reductions, stall search)  100.0 %/398 100.0 %/728
the same without the stall search (the previous default)        22.9 %/273  16.7 %/460
plain GenOpt (coordinate, divider 2, 5 reductions)              18.5 %/87   0.0 %/141
tried: range-normalized rotations, poll ~ sqrt(mesh), 4/level   96.1 %      81.0 %
tried: the same, 3, 5 or 6 rotations per level                  31-59 %     21-81 %
tried: gradient-sampling steps with a fixed sample, 12 rounds   95.5 %      37.0 %
==============================================================  =========== ===========

Not yet robust: ``tests/analytic.py`` ``clipped3`` (kink weights 10 against a quadratic,
optimum clipped by a bound at a third of the points): 61 % (36 points; no stall search 36 %,
plain GenOpt 28 %). There the line searches along the model's direction zig-zag across a
kink that lies closer than the model's radius. Measured and not adopted: the model's
radius shrunk tenfold (down to 1e-7) where no descent is found, 94 %; that and the cuts kept
across moves (a true bundle, renewed when full or when stale cuts fake stationarity), 100 % on
clipped3, kinked3 and kinked4 but at 1828, 642 and 1245 evaluations per point and about ten
times the CPU time.

(The least-norm weights are solved to a 1 % gap in at most 40 iterations: to 0.01 % in 100
iterations the default needs 346 and 566 evaluations at about 3 times the CPU time. The
"tried" rows were measured with the cache on, 650-1350 evaluations per point; random
and rotated polls meet the thin cones by chance, as their erratic shares show.) On the facade
the stall search forced on (``stall_search = "bundle"``) reaches 100 % of the points within
the benchmark tolerance at 122 evaluations per point (cache on) and 6 times the CPU time of
the solve; ``"auto"`` keeps the facade at 88 evaluations and 0.10 s CPU.

Warm starts (``options["warm_start"] = True``, opt-in; :mod:`lookupmpc.warmstart`): the
coarsest sub-grid (first and last value of each axis) cold, then sub-grids of halved strides
in diamond-square order, each point from its solved neighbours' optima, with a coordinate
search that starts on a finer mesh and expands it after repeated successes
(``options["mesh_expansion"]``, :mod:`.expanding`; :func:`lookupmpc.warmstart.warm_settings`).
Distinct evaluations per point (all points, the cold ones included), cache on
(``benchmarks/bench_warmstart.py``):

===============================================================  ==========  ========
settings                                                         within      evals/pt
===============================================================  ==========  ========
facade, default (kink search), cold                              99.90 %     100.3
facade, default + warm_start (16 cold points 64.2, others 25.0)  100.0 %     25.2
facade, without the kink search, cold                            97.67 %     98.3
facade, without the kink search, + warm_start                    95.66 %     23.9
facade, cutting-plane search forced, cold                        100.0 %     133.4
facade, cutting-plane search forced, + warm_start                100.0 %     60.2
kinked3, default, cold                                           100.0 %     387
kinked3, default + warm_start (16 cold points 312, others 61)    100.0 %     66.3
clipped3, default, cold                                          60.3 %      879
clipped3, default + warm_start                                   90.8 %      150
===============================================================  ==========  ========

(facade, calibrated defaults of commit efaf3ad: within the tolerance of
``benchmarks/bench_solve.py`` of the 101 x 101 exhaustive optimum; kinked3, clipped3: within
1e-3 of the exact one.) The issue's target, at most 30 evaluations per point on the facade at
>= 99 % of points within tolerance, is met with the kink search: 25.2 at 100 %. Without it
the warm search gives 23.9 at 95.66 % (the ``stall_search = "none"`` rows; with the
calibration of commit 98be850 and the warm start one level finer than cold, 24.6 at 97.53 %):
the thin off-axis kink valleys above defeat the coordinate, diagonal and rotated polls from a
start on the wrong side. Before the calibrations of issue 15,
with the warm start three levels finer, 23.4 at 100 % (88.1 cold at 99.97 %; benchmark at
commit 8acf6ff); the former scheme, a stride-2 sub-grid with multilinear starts and
Hooke-Jeeves, gave 42.8 at 99.2 % (benchmark at commit 1b4751f). Tried in development and not
adopted: stopping the refinement where the poll's changes bound the remaining gain below the
tolerance (on the facade's steep kinks that bound almost never falls below it); a finer last
mesh, diagonal or rotating polls, Hooke-Jeeves pattern moves in the warm search (none follows
the valleys above); a cross-check of each point against its neighbours' optima (the
neighbours stop in the same valleys). Warm starts stay opt-in because a warm-started point's
result depends on its neighbours, so the table would no longer equal an online MPC at the grid
nodes (``tests/test_simulate.py`` checks that for the default); and the phases run one after
the other (13 on the facade), so with many workers the early small phases leave workers idle
(the benchmark prints the critical path: 2.3 times fewer evaluations than cold with 64
workers, 4.0 times with one).

``OptimizerSettings(poll="coordinate", mesh_size_divider=2)`` is GenOpt's algorithm exactly
(the scalar reference :func:`~.hooke_jeeves.hooke_jeeves_scalar`, which the batched iterates
equal).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lookupmpc.optimize._mesh import check_settings, option_bool
from lookupmpc.optimize.base import (
    SOLVER_STATUS,
    BatchObjective,
    BatchResult,
    ControlBounds,
    OptimizerSettings,
)
from lookupmpc.optimize.discrete import minimize_discrete
from lookupmpc.optimize.exhaustive import exhaustive_search
from lookupmpc.optimize.hooke_jeeves import (
    POLLS,
    hooke_jeeves_batch,
    hooke_jeeves_scalar,
    poll_directions,
)
from lookupmpc.optimize.multistart import (
    multistart_hooke_jeeves,
    stall_search_of,
    start_points,
)
from lookupmpc.optimize.scipy import scipy_method, scipy_minimize_loop

__all__ = [
    "METHODS",
    "POLLS",
    "SOLVER_STATUS",
    "BatchObjective",
    "BatchResult",
    "ControlBounds",
    "Method",
    "OptimizerSettings",
    "exhaustive_search",
    "hooke_jeeves_batch",
    "hooke_jeeves_scalar",
    "minimize",
    "multistart_hooke_jeeves",
    "scipy_minimize_loop",
    "start_points",
]

#: Signature shared by the methods: ``method(fun, n, bounds, settings) -> BatchResult``
#: (methods with :attr:`Method.starts` also take ``x0=``, per-problem starting points).
MethodFunction = Callable[..., BatchResult]


def _nelder_mead(
    fun: BatchObjective, n: int, bounds: ControlBounds, settings: OptimizerSettings
) -> BatchResult:
    """Per-point scipy Nelder-Mead (options ``xatol``, ``fatol``, ``maxfev``, ... passed on)."""
    options = {**settings.options, "scipy_method": "Nelder-Mead"}
    return scipy_method(fun, n, bounds, dataclasses.replace(settings, options=options))


def _check_options(
    settings: OptimizerSettings, allowed: dict[str, type | tuple[type, ...]], method: str
) -> None:
    for key, value in settings.options.items():
        if key not in allowed:
            raise ValueError(
                f"optimizer.options.{key}: not an option of method {method!r}; expected one of"
                f" {sorted(allowed)}"
            )
        kinds = allowed[key]
        if isinstance(value, bool) and bool not in (
            kinds if isinstance(kinds, tuple) else (kinds,)
        ):
            raise ValueError(f"optimizer.options.{key}: expected {kinds}, got {value!r}")
        if not isinstance(value, kinds):
            raise ValueError(f"optimizer.options.{key}: expected {kinds}, got {value!r}")


_SCIPY_OPTIONS: dict[str, type | tuple[type, ...]] = {
    "xatol": (int, float),
    "fatol": (int, float),
    "xtol": (int, float),
    "ftol": (int, float),
    "gtol": (int, float),
    "maxfev": int,
    "maxiter": int,
    "adaptive": bool,
    "cache": (bool, int, str),  # set by the runner for cheap models; unused by scipy
}


@dataclass(frozen=True)
class Method:
    """An optimizer of the registry: its function, the settings it reads, its own options.

    Attributes
    ----------
    function : callable
        ``function(fun, n, bounds, settings) -> BatchResult``.
    fields : tuple of str
        The :class:`OptimizerSettings` fields this method reads (the others are ignored, and
        the spec writer is told so by :meth:`validate` when they differ from the defaults).
    options : dict
        Its ``settings.options`` keys and their types.
    description : str
        One line for docs and error messages.
    starts : bool
        Whether the method takes per-problem starting points (``x0=``, warm starts).
    """

    function: MethodFunction
    fields: tuple[str, ...]
    options: dict[str, type | tuple[type, ...]]
    description: str
    starts: bool = False

    def validate(self, settings: OptimizerSettings, name: str) -> None:
        """Check the settings this method reads, once (raises ValueError naming the field)."""
        check_settings(settings)
        poll_directions(settings.poll, 0, 1)
        stall_search_of(settings, 3)
        if settings.max_evaluations is not None and (
            isinstance(settings.max_evaluations, bool)
            or not isinstance(settings.max_evaluations, int)
            or settings.max_evaluations < 1
        ):
            raise ValueError(
                "optimizer.max_evaluations: expected an integer >= 1 or none, got"
                f" {settings.max_evaluations!r}"
            )
        _check_options(settings, self.options, name)
        for key in ("warm_start", "mesh_expansion"):
            if key not in settings.options:
                continue
            try:
                option_bool(settings, key, False)
            except ValueError as exc:
                raise ValueError(
                    f"optimizer.options.{key}: expected true or false, got"
                    f" {settings.options[key]!r}"
                ) from exc
        if name == "scipy":
            scipy_name = settings.options.get("scipy_method", "Nelder-Mead")
            if not isinstance(scipy_name, str):
                raise ValueError(
                    f"optimizer.options.scipy_method: expected a string, got {scipy_name!r}"
                )

    def __call__(
        self,
        fun: BatchObjective,
        n: int,
        bounds: ControlBounds,
        settings: OptimizerSettings,
        x0: NDArray[np.float64] | None = None,
    ) -> BatchResult:
        if x0 is None:
            return self.function(fun, n, bounds, settings)
        if not self.starts:
            raise ValueError(
                f"x0: method {settings.method!r} takes no starting points; expected x0=None"
            )
        return self.function(fun, n, bounds, settings, x0=x0)


_GPS_FIELDS = (
    "mesh_size_divider",
    "initial_mesh_size_exponent",
    "mesh_size_exponent_increment",
    "number_of_step_reduction",
    "poll",
    "stall_search",
    "n_starts",
    "seed",
    "max_iterations",
    "max_evaluations",
)

#: Registry of the methods, by :attr:`OptimizerSettings.method`.
METHODS: dict[str, Method] = {
    "hooke_jeeves": Method(
        multistart_hooke_jeeves,
        _GPS_FIELDS,
        {
            "cache": (bool, int, str),
            "warm_start": (bool, int, str),
            "mesh_expansion": (bool, int, str),
        },
        "GPS Hooke-Jeeves (GenOpt), batched, optionally multi-start",
        starts=True,
    ),
    "exhaustive": Method(
        exhaustive_search,
        ("exhaustive_points",),
        {"chunk_size": int, "cache": (bool, int, str)},
        "full grid of exhaustive_points values per control (validation)",
    ),
    "nelder_mead": Method(
        _nelder_mead,
        (),
        _SCIPY_OPTIONS,
        "per-point scipy Nelder-Mead loop (the benchmark baseline)",
    ),
    "scipy": Method(
        scipy_method,
        (),
        {**_SCIPY_OPTIONS, "scipy_method": str},
        "per-point scipy.optimize.minimize loop, method options.scipy_method",
    ),
}


def minimize(
    fun: BatchObjective,
    n: int,
    bounds: ControlBounds,
    settings: OptimizerSettings,
    discrete: Sequence[Sequence[float] | None] | None = None,
    x0: NDArray[np.float64] | None = None,
) -> BatchResult:
    """Minimize ``n`` problems (grid points) over the controls, batched.

    Parameters
    ----------
    fun : BatchObjective
        ``fun(x (k, m), point (k,)) -> (k,)``: objective of the control vectors ``x`` at the
        grid points ``point`` (indices in ``[0, n)``); NaN or inf marks a failed evaluation,
        never chosen.
    n : int
        Number of problems.
    bounds : ControlBounds
        Box, initial point and GenOpt ``Step`` of the ``m = len(bounds.lower)`` controls.
    settings : OptimizerSettings
        ``settings.method`` selects the method in :data:`METHODS`.
    discrete : sequence, optional
        ``discrete[i]`` is None for a continuous control, or the allowed values of control
        ``i`` (enumerated; :mod:`.discrete`).
    x0 : ndarray, shape (n, m), optional
        Starting point of each problem (warm starts, :mod:`lookupmpc.warmstart`) instead of
        ``bounds.initial``; feasible. Only for methods with :attr:`Method.starts` and
        continuous controls.

    Returns
    -------
    BatchResult
        One row per problem, ``x`` with all m controls.

    Raises
    ------
    ValueError
        For an unknown method (listing :data:`METHODS`), bad bounds, settings or ``discrete``.
    """
    if not isinstance(settings, OptimizerSettings):
        raise ValueError(f"settings must be an OptimizerSettings, got {type(settings).__name__}")
    method = METHODS.get(settings.method)
    if method is None:
        raise ValueError(
            f"settings.method: unknown {settings.method!r}; expected one of {sorted(METHODS)}"
        )
    method.validate(settings, settings.method)
    m = int(np.asarray(bounds.lower).size)
    if discrete is not None:
        if len(discrete) != m:
            raise ValueError(
                f"discrete must have one entry per control (len(bounds.lower) = {m}), "
                f"got {len(discrete)}"
            )
        if any(d is not None for d in discrete):
            if x0 is not None:
                raise ValueError("x0: starting points are not supported with discrete controls")
            return minimize_discrete(method, fun, n, bounds, settings, discrete)
    return method(fun, n, bounds, settings, x0=x0)
