"""Integer mesh coordinates, input checks and the evaluation cache shared by the GPS optimizers.

GenOpt's Generalized Pattern Search (GenOpt manual, section 5.1, the mesh M_k) only evaluates
points of a mesh ``x0 + Delta_k * sum_i z_i * step_i * e_i`` with integer ``z_i`` and mesh size
``Delta_k = 1 / r**s_k``. Since ``s_k`` only grows, in steps of ``MeshSizeExponentIncrement``,
every mesh visited by a search is a sub-lattice of the *finest* one, whose spacing is
``step_i / r**(s_0 + increment * NumberOfStepReduction)``. The optimizers here keep every point
as an int64 vector ``j`` on that finest lattice: mesh arithmetic (pattern moves, trial steps) is
exact, bound tests are exact, and the cache keys are exact integers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lookupmpc.optimize.base import BatchObjective, ControlBounds, OptimizerSettings

__all__ = [
    "Mesh",
    "PointCache",
    "check_bounds",
    "check_settings",
    "evaluate_rows",
    "option_bool",
]

#: Largest mesh refinement ``r**(increment * NumberOfStepReduction)`` accepted: keeps the integer
#: coordinates of the finest mesh far from int64 overflow.
MAX_REFINEMENT = 2**40

#: Relative tolerance of the bound tests on the finest lattice (absorbs the rounding of
#: ``(bound - x0) / spacing``).
_BOUND_TOL = 1e-9


def check_bounds(bounds: ControlBounds) -> int:
    """Validate the shapes and values of ``bounds`` and return the number of controls ``m``.

    Parameters
    ----------
    bounds : ControlBounds
        Bounds, initial point and GenOpt ``Step`` of the controls.

    Returns
    -------
    int
        Number of controls ``m`` (may be 0).

    Raises
    ------
    ValueError
        If the arrays are not 1-D of one length, not finite, ``lower > upper``, ``initial``
        outside the box, or a ``step`` not > 0.
    """
    arrays = {
        name: np.asarray(getattr(bounds, name), dtype=float)
        for name in ("lower", "upper", "initial", "step")
    }
    m = arrays["lower"].size
    for name, arr in arrays.items():
        if arr.ndim != 1 or arr.size != m:
            raise ValueError(
                f"bounds.{name} must be a 1-D array of length {m} (len(bounds.lower)), "
                f"got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"bounds.{name} must be finite, got {arr.tolist()}")
    lower, upper, initial, step = (arrays[k] for k in ("lower", "upper", "initial", "step"))
    if np.any(lower > upper):
        raise ValueError(
            f"bounds.lower must be <= bounds.upper, got lower={lower.tolist()}, "
            f"upper={upper.tolist()}"
        )
    if np.any(initial < lower) or np.any(initial > upper):
        raise ValueError(
            f"bounds.initial must lie in [lower, upper] (GenOpt: initial point not feasible), "
            f"got initial={initial.tolist()}, lower={lower.tolist()}, upper={upper.tolist()}"
        )
    if np.any(step <= 0):
        raise ValueError(f"bounds.step must be > 0, got {step.tolist()}")
    return int(m)


def check_settings(settings: OptimizerSettings) -> None:
    """Validate the GenOpt fields of ``settings`` (the keyword ranges of GenOpt manual 5.2.1).

    Raises
    ------
    ValueError
        Naming the field, its value and the accepted range.
    """
    checks: list[tuple[str, int, int]] = [
        ("mesh_size_divider", settings.mesh_size_divider, 2),
        ("initial_mesh_size_exponent", settings.initial_mesh_size_exponent, 0),
        ("mesh_size_exponent_increment", settings.mesh_size_exponent_increment, 1),
        ("number_of_step_reduction", settings.number_of_step_reduction, 0),
        ("n_starts", settings.n_starts, 1),
        ("max_iterations", settings.max_iterations, 1),
        ("exhaustive_points", settings.exhaustive_points, 1),
    ]
    for name, value, minimum in checks:
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise ValueError(f"settings.{name} must be an integer, got {value!r}")
        if value < minimum:
            raise ValueError(f"settings.{name} must be >= {minimum}, got {value}")
    refinement = settings.mesh_size_divider ** (
        settings.mesh_size_exponent_increment * settings.number_of_step_reduction
    )
    if refinement > MAX_REFINEMENT:
        raise ValueError(
            "settings.mesh_size_divider**(mesh_size_exponent_increment*number_of_step_reduction)"
            f" must be <= 2**40 (exact integer mesh coordinates), got {refinement}"
        )


def option_bool(settings: OptimizerSettings, key: str, default: bool) -> bool:
    """Read a boolean from ``settings.options`` (accepts bools, 0/1 and "true"/"false").

    Raises
    ------
    ValueError
        If the value is not a recognizable boolean.
    """
    value = settings.options.get(key, default)
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0", "yes", "no"):
        return value.strip().lower() in ("true", "1", "yes")
    raise ValueError(f"settings.options[{key!r}] must be a boolean, got {value!r}")


@dataclass(frozen=True)
class Mesh:
    """The finest GPS mesh of a search, in integer coordinates (GenOpt manual, section 5.1).

    A point is ``x = x0 + j * step / r**(s0 + increment * n_red)`` with integer ``j``; at mesh
    level ``t`` (after ``t`` step reductions, mesh size ``Delta = 1 / r**(s0 + increment * t)``)
    GenOpt's trial step ``Delta * step_i`` is ``unit(t) = r**(increment * (n_red - t))``
    finest-lattice units.

    Attributes
    ----------
    divider : int
        ``MeshSizeDivider`` r.
    exponent0 : int
        ``InitialMeshSizeExponent`` s0.
    increment : int
        ``MeshSizeExponentIncrement``.
    n_red : int
        ``NumberOfStepReduction``: the finest level.
    step : ndarray, shape (m,)
        GenOpt ``Step`` of each control, in control units.
    """

    divider: int
    exponent0: int
    increment: int
    n_red: int
    step: NDArray[np.float64]

    @classmethod
    def from_settings(cls, settings: OptimizerSettings, step: NDArray[np.float64]) -> Mesh:
        """Build the mesh of ``settings`` (assumed checked) for controls with ``step``."""
        return cls(
            divider=int(settings.mesh_size_divider),
            exponent0=int(settings.initial_mesh_size_exponent),
            increment=int(settings.mesh_size_exponent_increment),
            n_red=int(settings.number_of_step_reduction),
            step=np.asarray(step, dtype=float),
        )

    @property
    def fine_divisor(self) -> float:
        """``r**(s0 + increment * n_red)``: finest-lattice spacing is ``step / fine_divisor``."""
        return float(self.divider ** (self.exponent0 + self.increment * self.n_red))

    def unit(self, level: int) -> int:
        """Trial step ``Delta_t * step`` at mesh level ``t``, in finest-lattice units."""
        return int(self.divider ** (self.increment * (self.n_red - level)))

    def units(self) -> NDArray[np.int64]:
        """``unit(t)`` for ``t = 0 .. n_red`` (index with the level)."""
        return np.array([self.unit(t) for t in range(self.n_red + 1)], dtype=np.int64)

    def to_x(
        self,
        x0: NDArray[np.float64],
        j: NDArray[np.int64],
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Control values of lattice points ``j`` around origins ``x0`` (broadcasting).

        The result is clipped to ``[lower, upper]`` so that a lattice point accepted by the
        exact integer bound test never leaves the box by a rounding error.
        """
        return np.clip(x0 + (j * self.step) / self.fine_divisor, lower, upper)

    def coordinate_values(
        self,
        x0: NDArray[np.float64],
        jlo: NDArray[np.int64],
        jhi: NDArray[np.int64],
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
    ) -> list[NDArray[np.float64]]:
        """Values of each control at its feasible lattice coordinates, around one origin ``x0``.

        Parameters
        ----------
        x0, jlo, jhi, lower, upper : ndarray, shape (m,) or (m, 1)
            Origin, feasible lattice range (:meth:`index_bounds`) and box of the m controls.

        Returns
        -------
        list of ndarray
            ``values[i][j - jlo[i] + 1]`` is control ``i`` at lattice coordinate ``j``
            (computed by the arithmetic of :meth:`to_x`, hence equal to it bit for bit), for
            ``jlo[i] <= j <= jhi[i]``; the first and last entries are NaN, so that a lookup
            with ``take(..., mode="clip")`` gives NaN for every infeasible coordinate.
        """
        x0, lower, upper = (np.asarray(a, dtype=float).reshape(-1) for a in (x0, lower, upper))
        lo, hi = np.asarray(jlo).reshape(-1), np.asarray(jhi).reshape(-1)
        step = np.asarray(self.step, dtype=float).reshape(-1)
        tables = []
        for i in range(lo.size):
            j = np.arange(lo[i], hi[i] + 1, dtype=np.int64)
            values = np.full(j.size + 2, np.nan)
            values[1:-1] = np.clip(x0[i] + (j * step[i]) / self.fine_divisor, lower[i], upper[i])
            tables.append(values)
        return tables

    def index_bounds(
        self,
        x0: NDArray[np.float64],
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Feasible integer range ``[jlo, jhi]`` of each coordinate around origins ``x0``."""
        scale = self.fine_divisor / self.step
        qlo = (lower - x0) * scale
        qhi = (upper - x0) * scale
        jlo = np.ceil(qlo - _BOUND_TOL * np.maximum(1.0, np.abs(qlo))).astype(np.int64)
        jhi = np.floor(qhi + _BOUND_TOL * np.maximum(1.0, np.abs(qhi))).astype(np.int64)
        return jlo, np.maximum(jhi, jlo)


_HASH_MULT = np.uint64(0x9E3779B97F4A7C15)
_EMPTY = 0  # stored keys are the mixed-radix index + 1 (zeroed memory is an empty table)
_WINDOW = 8  # slots compared per numpy pass (linear probing)
_WINDOW_OFFSETS = np.arange(_WINDOW, dtype=np.intp)[:, None]
# _WINDOW - position in the window: the largest of those over the stops of a window is the
# position of its first stop (argmax over the window is several times slower)
_WINDOW_RANK = (_WINDOW - np.arange(_WINDOW)).astype(np.int8)[:, None]
_PAD = 4 * _WINDOW  # overflow slots at the end of each block (probing does not wrap around)
_BUCKETS0 = 256  # initial hash slots per problem
_GROWTH = 2  # block growth factor
_LOAD_NUM, _LOAD_DEN = 3, 4  # blocks fuller than this are moved to larger ones
_CHECK_EVERY = 8  # insert calls between two checks of the loads
_GROW_BATCH = 16  # insert calls that may pass before the blocks found too full are moved
_INT32_KEYS = 2**31 - 2  # keys up to this fit int32 (+1 for the empty mark)


class PointCache:
    """Exact per-problem cache of evaluated lattice points, vectorized over problems.

    GenOpt looks every point up in its database of simulations before simulating it
    (``Optimizer.getF``), so a point is never simulated twice. Here each problem owns a block of an
    open-addressing hash table (linear probing, at most about 3/4 full, no wrap-around: each block
    ends with ``_PAD`` overflow slots), all blocks in one flat arena of keys and one of values. A
    key is the exact mixed-radix index of ``j - jmin`` in the union of the problems' feasible
    boxes, plus one (an int32 when the keys fit, so that the arena is small and stays in the
    CPU caches, else an int64; 0 marks an empty slot, so fresh zeroed memory is an empty table).
    A round of the lockstep search looks up at most one point per problem, so a lookup is one
    vectorized pass over a window of ``_WINDOW`` slots per point (rarely more); it also returns
    the free slot where a missing point is to be stored, so an insertion is a plain scatter. The
    loads are checked every few insertions; the blocks found too full are moved a few insertions
    later, together, to blocks twice as large at the end of the arena (only those problems'
    points are rehashed, by sorting), and at once when a probe finds no free slot within reach.
    When the keys would not fit an int64 (huge meshes, many controls) a Python ``dict`` is used
    instead.

    Parameters
    ----------
    jlo, jhi : ndarray of int64, shape (m, n)
        Feasible lattice range of each problem (one per column; only feasible points are ever
        cached).
    """

    def __init__(self, jlo: NDArray[np.int64], jhi: NDArray[np.int64]) -> None:
        m, n = jlo.shape
        jmin = jlo.min(axis=1) if n else np.zeros(m, dtype=np.int64)
        widths = (jhi.max(axis=1) - jmin + 1) if n else np.ones(m, dtype=np.int64)
        size = math.prod(int(w) for w in widths)
        self._exact = size < 2**62
        self._dict: dict[tuple[int, ...], float] = {}
        strides = np.ones(m, dtype=np.int64)
        if self._exact:
            for i in range(m - 2, -1, -1):
                strides[i] = strides[i + 1] * widths[i + 1]
        self._strides = strides
        self._key0 = 1 - int(strides @ jmin) if self._exact else 0  # key = strides @ j + key0
        self._key_dtype: type = np.int32 if size <= _INT32_KEYS else np.int64
        length = _BUCKETS0 + _PAD
        # np.zeros: the pages of the arena are only touched when blocks are used
        self._keys = np.zeros(2 * n * length, dtype=self._key_dtype)
        self._vals = np.empty(2 * n * length, dtype=float)
        self._used = n * length
        self._offset = np.arange(n, dtype=np.intp) * length
        self._buckets = np.full(n, _BUCKETS0, dtype=np.intp)
        self._shift = np.full(n, 64 - int(math.log2(_BUCKETS0)), dtype=np.uint64)
        self._count = np.zeros(n, dtype=np.intp)
        self._calls = 0  # insert calls
        self._full = np.zeros(0, dtype=np.intp)  # blocks found too full, to be moved
        self._full_since = 0  # insert calls since they were found

    def lookup(
        self, rows: NDArray[np.intp], j: NDArray[np.int64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """Look up points ``j`` (m, k) of distinct problems ``rows`` (k,).

        Returns ``(found, values)``; ``values`` is valid where ``found``. The slots of the
        missing points are remembered for the following :meth:`insert`.
        """
        if not self._exact:
            k = rows.size
            found = np.zeros(k, dtype=bool)
            values = np.full(k, np.inf)
            for idx in range(k):
                hit = self._dict.get((int(rows[idx]), *map(int, j[:, idx])))
                if hit is not None:
                    found[idx] = True
                    values[idx] = hit
            self._pending: tuple[NDArray[np.intp], NDArray[np.int64]] = (rows, j)
            return found, values
        keys = self._strides @ j
        keys += self._key0
        found, values, slots = self._probe(rows, keys)
        self._pending_keys, self._pending_slots = keys, slots
        return found, values

    def _home(self, rows: NDArray[np.intp], keys: NDArray[np.int64]) -> NDArray[np.intp]:
        """First probe slot (flat arena index) of each key in its problem's block."""
        h = (keys.view(np.uint64) * _HASH_MULT) >> self._shift.take(rows)
        return self._offset.take(rows) + h.astype(np.intp)

    def _probe(
        self, rows: NDArray[np.intp], keys: NDArray[np.int64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.intp]]:
        # Linear probing without deletions: the first slot of the probe sequence that holds the
        # key or is empty settles the lookup (found there / to be stored there). Probing stays
        # within the block's _PAD overflow slots; a key not settled by then gets slot -1.
        start = self._home(rows, keys)
        stored_keys: NDArray[Any] = keys.astype(self._key_dtype, copy=False)
        found, values, slots, settled = self._window(start, stored_keys)
        todo = None
        offset = 0
        while not settled.all():  # rare: a window full of other keys
            more = (~settled).nonzero()[0]
            todo = more if todo is None else todo.take(more)
            offset += _WINDOW
            if offset >= _PAD:
                break
            f, v, s, settled = self._window(start.take(todo) + offset, stored_keys.take(todo))
            found[todo], values[todo], slots[todo] = f, v, s
        return found, values, slots

    def _window(
        self, start: NDArray[np.intp], keys: NDArray[Any]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.intp], NDArray[np.bool_]]:
        """Probe the ``_WINDOW`` slots from ``start``: found, value, slot (-1: none), settled."""
        stored = self._keys.take(start + _WINDOW_OFFSETS)  # (W, q): numpy is fast over axis 0
        hit = stored == keys
        stop = hit | (stored == _EMPTY)  # the key, if stored, precedes every empty slot
        score = (stop * _WINDOW_RANK).max(axis=0)  # _WINDOW - position of the first stop
        settled = score > 0
        slot = start + _WINDOW
        slot -= score
        found = hit.any(axis=0)
        values = np.where(found, self._vals.take(slot, mode="clip"), np.inf)
        return found, values, np.where(settled, slot, -1), settled

    def insert(
        self, rows: NDArray[np.intp], select: NDArray[np.intp], values: NDArray[np.float64]
    ) -> None:
        """Store the values of the points ``select`` (indices into the last :meth:`lookup`).

        ``rows`` are their problems, i.e. the rows given to that lookup at ``select``.
        """
        if not self._exact:
            prow, pj = self._pending
            for pos, idx in enumerate(select.tolist()):
                self._dict[(int(prow[idx]), *map(int, pj[:, idx]))] = float(values[pos])
            return
        if select.size == 0:
            return
        slots = self._pending_slots.take(select)
        keys = self._pending_keys.take(select)
        lost = slots < 0
        if lost.any():  # a block without a free slot within reach: move it, then store
            self._move(np.unique(rows[lost]))
            slots = np.where(lost, self._probe(rows, keys)[2], slots)
        self._keys[slots] = keys
        self._vals[slots] = values
        self._count[rows] += 1
        # A block gains one point per call at most: checked every _CHECK_EVERY calls and moved
        # _GROW_BATCH calls later, a block found 3/4 full is moved before it is 7/8 full.
        self._calls += 1
        if self._full.size:
            self._full_since += 1
        if self._calls % _CHECK_EVERY == 0:
            full = (_LOAD_DEN * self._count > _LOAD_NUM * self._buckets).nonzero()[0]
            if full.size:
                self._full = full
        if self._full.size and self._full_since >= _GROW_BATCH:
            self._move(self._full)
            self._full = self._full[:0]
            self._full_since = 0

    def _move(self, rows: NDArray[np.intp]) -> None:
        """Move the blocks of ``rows`` to new blocks ``_GROWTH`` times larger."""
        for buckets in np.unique(self._buckets[rows]).tolist():
            group = rows[self._buckets[rows] == buckets]
            length = buckets + _PAD
            old = self._offset[group][:, None] + np.arange(length)
            stored = np.take(self._keys, old)
            r, c = np.nonzero(stored != _EMPTY)
            keys, vals = stored[r, c], np.take(self._vals, old[r, c])
            new_buckets = buckets * _GROWTH
            while True:
                new_length = new_buckets + _PAD
                need = self._used + group.size * new_length
                if need > self._keys.size:
                    size = max(need, 2 * self._keys.size)
                    keys_grown = np.zeros(size, dtype=self._key_dtype)
                    keys_grown[: self._used] = self._keys[: self._used]
                    vals_grown = np.empty(size, dtype=float)
                    vals_grown[: self._used] = self._vals[: self._used]
                    self._keys, self._vals = keys_grown, vals_grown
                offsets = self._used + np.arange(group.size) * new_length
                self._offset[group] = offsets
                self._buckets[group] = new_buckets
                self._shift[group] = 64 - int(math.log2(new_buckets))
                if self._place(group[r], keys, vals, new_length):
                    self._used = need
                    break
                self._keys[self._used : need] = _EMPTY
                new_buckets *= _GROWTH

    def _place(
        self,
        rows: NDArray[np.intp],
        keys: NDArray[Any],
        values: NDArray[np.float64],
        length: int,
    ) -> bool:
        """Insert keys (distinct per row) into empty blocks by sorting; False on overflow."""
        start = self._home(rows, keys.astype(np.int64, copy=False))
        order = np.argsort(start, kind="stable")
        start = start[order]
        # linear probing of sorted homes: slot_i = max(home_i, slot_{i-1} + 1) within a block
        i = np.arange(start.size)
        slot = i + np.maximum.accumulate(start - i) if start.size else start
        end = self._offset[rows[order]] + length
        if start.size and bool(np.any(slot >= end)):
            return False
        self._keys[slot] = keys[order]
        self._vals[slot] = values[order]
        return True


def evaluate_rows(
    fun: BatchObjective,
    x: NDArray[np.float64],
    point: NDArray[np.intp],
) -> NDArray[np.float64]:
    """Call the batch objective once and return its values with failures mapped to +inf.

    Parameters
    ----------
    fun : BatchObjective
        ``fun(x (k, m), point (k,)) -> (k,)``.
    x : ndarray, shape (k, m)
        Trial control vectors.
    point : ndarray of intp, shape (k,)
        Problem (grid point) index of each row.

    Returns
    -------
    ndarray, shape (k,)
        Objective values; NaN and +-inf (failed evaluations) become +inf. Without failures
        this may be the array ``fun`` returned itself: read it, do not modify it.

    Raises
    ------
    ValueError
        If ``fun`` does not return ``k`` values.
    """
    values = np.asarray(fun(x, point), dtype=float)
    if values.shape != (x.shape[0],):
        values = values.reshape(-1) if values.size == x.shape[0] else values
        if values.shape != (x.shape[0],):
            raise ValueError(
                f"the batch objective must return shape ({x.shape[0]},) for x of shape "
                f"{x.shape}, got {np.shape(values)}"
            )
    # no NaN or inf: two fast reductions (NaN propagates, silently), else the replacement
    if not values.size or (-np.inf < values.min() and values.max() < np.inf):
        return values
    return np.where(np.isfinite(values), values, np.inf)


def counted_evaluator(
    fun: BatchObjective,
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    nfev: NDArray[np.int64],
) -> Callable[[NDArray[np.float64], NDArray[np.intp]], NDArray[np.float64]]:
    """``evaluate(points (k, m), who (k,))`` for the off-mesh stall searches.

    Clips the points to ``[lower, upper]``, adds one to ``nfev[who]`` per row (a problem may
    appear in several rows) and returns :func:`evaluate_rows` of them.
    """

    def evaluate(points: NDArray[np.float64], who: NDArray[np.intp]) -> NDArray[np.float64]:
        if not who.size:
            return np.zeros(0)
        np.add.at(nfev, who, 1)
        return evaluate_rows(fun, np.clip(points, lower, upper), who)

    return evaluate


def within_budget(
    nfev: NDArray[np.int64], budget: NDArray[np.int64] | None
) -> Callable[[NDArray[np.intp]], NDArray[np.intp]]:
    """``within(rows)``: the problems among ``rows`` whose ``nfev`` is still below ``budget``.

    The stall searches' cap (``max_evaluations`` less what the pattern search spent, see
    :func:`lookupmpc.optimize.multistart.multistart_hooke_jeeves`); ``budget=None``: no cap.
    """
    if budget is None:
        return lambda rows: rows
    left = np.asarray(budget)
    return lambda rows: rows[nfev[rows] < left[rows]]


def finer_levels(
    settings: OptimizerSettings, skip: int, keep: int, **changes: Any
) -> OptimizerSettings:
    """``settings`` on the mesh levels ``skip .. skip + keep`` of its own mesh.

    The search starts ``skip`` levels finer than ``settings`` would
    (``InitialMeshSizeExponent + skip * MeshSizeExponentIncrement``) and refines ``keep``
    times; ``changes`` replace other fields (e.g. ``poll``).
    """
    return dataclasses.replace(
        settings,
        initial_mesh_size_exponent=settings.initial_mesh_size_exponent
        + skip * settings.mesh_size_exponent_increment,
        number_of_step_reduction=keep,
        **changes,
    )
