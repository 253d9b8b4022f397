"""``solve()``: the grid of a problem, in chunks, on an executor, into a store and a table.

Step 2 of the method (dissertation sections 3.3-3.4): at every grid point, minimize the
objective over the controls. Grid points go in chunks; a chunk is one task on an executor and
runs the batched optimizer over all its points (one model call per optimizer round for the
whole chunk). Each finished chunk is written at once to the SQLite store, so a killed run
resumes where it stopped; failures are data (status ``failed`` with the error text), never
exceptions that end the run.
"""

from __future__ import annotations

import atexit
import dataclasses
import json
import math
import os
import sys
import time
import traceback
from collections import deque
from collections.abc import Sequence
from concurrent.futures import CancelledError
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .executors import OwnedExecutor, cpu_count, ensure_executor
from .optimize.base import SOLVER_STATUS
from .optimize.base import STATUS_FAILED as SOLVER_FAILED
from .optimum import OptionResults, PointsOutcome, optimize_points
from .problem import Problem
from .store import PointResult, ResultStore, point_key
from .table import STATUS_FAILED, STATUS_MISSING, STATUS_OK, LookupTable
from .warmstart import run_phases

__all__ = ["ChunkOutcome", "SolveInterrupted", "choose_workers", "solve", "solve_chunk"]

#: Above this cost of one evaluation [s] (a simulator), each point is its own chunk, so that a
#: killed run loses no finished point (a chunk is stored when it finishes).
SLOW_EVALUATION_SECONDS = 0.01

# Per-process registry of set-up problems (the worker side of "the problem is sent to each
# worker once"): problem hash -> Problem whose model's setup() has run in this process.
# The pid guards against fork: a child inherits the parent's dict but not its set-up state.
_WORKER_PROBLEMS: dict[str, tuple[int, Problem]] = {}


class SolveInterrupted(KeyboardInterrupt):
    """Ctrl-C during a solve; the store keeps every finished point."""

    def __init__(self, done: int, total: int, store: str | None) -> None:
        self.done, self.total, self.store = done, total, store
        where = f"the store {store!r} keeps them" if store else "no store was given"
        super().__init__(f"interrupted after {done} of {total} points; {where}")


def install_problem(problem: Problem) -> str:
    """Set the problem's model up once in this process and keep it for tasks (returns its key).

    The pool initializer of worker processes and the Dask worker plugin call this once per
    worker; the in-process executor calls it in the driver.
    """
    key = problem.hash()
    entry = _WORKER_PROBLEMS.get(key)
    if entry is None or entry[0] != os.getpid():
        problem.model.setup()
        _WORKER_PROBLEMS[key] = (os.getpid(), problem)
        # Pool workers have no shutdown hook: release the model's resources (run folders,
        # loaded libraries) when the process ends.
        atexit.register(problem.model.close)
    return key


def solve_task(
    key: str, values: NDArray[np.float64], problem: Problem | None = None
) -> ChunkOutcome:
    """The unit of parallel work: optimize a chunk with the problem installed in this worker.

    ``problem`` travels with the task only for executors that were not made by lookupmpc (no
    initializer); it is then installed on its first task in each process.
    """
    entry = _WORKER_PROBLEMS.get(key)
    if entry is None or entry[0] != os.getpid():
        if problem is None and entry is not None:
            problem = entry[1]  # forked from a process that had it: set it up here
        if problem is None:
            raise RuntimeError(
                "worker: the problem was not installed in this process (a worker joined without"
                " the lookupmpc set-up)"
            )
        install_problem(problem)
    return optimize_points(_WORKER_PROBLEMS[key][1], values)


#: Above this estimated serial solve time [s], the automatic executor fans out to processes.
AUTO_PARALLEL_SECONDS = 20.0
#: Assumed model evaluations per grid point and start, for the automatic executor choice.
EVALS_PER_POINT = 100
#: Target model time of one chunk [s] when the chunk size is chosen automatically.
CHUNK_SECONDS = 10.0
#: Largest automatic chunk [points].
MAX_CHUNK = 8192
#: Worker deaths while a point runs alone after which it is marked failed (process pools).
MAX_WORKER_DEATHS = 2
#: Below this cost per point of a vectorized Python model [s], the automatic executor stays
#: in-process whatever the grid size.
VECTORIZED_POOL_SECONDS = 1e-3


#: What one chunk task sends back (per-point arrays in the chunk's order).
ChunkOutcome = PointsOutcome


def solve_chunk(problem: Problem, values: NDArray[np.float64]) -> ChunkOutcome:
    """Optimize the controls at ``k`` grid points (rows of ``values``, one column per dim)."""
    return optimize_points(problem, values)


def _point_results(problem: Problem, keys: Sequence[str], out: ChunkOutcome) -> list[PointResult]:
    per_point = out.seconds / max(len(keys), 1)
    results = []
    for i, key in enumerate(keys):
        ok = bool(np.isfinite(out.fun[i]))
        error = None if ok else _error_text(out, i)
        results.append(
            PointResult(
                key=key,
                status="ok" if ok else "failed",
                objective=float(out.fun[i]) if ok else None,
                controls={
                    n: float(out.x[i, j]) if ok else None
                    for j, n in enumerate(problem.control_names)
                },
                outputs={o: _num(out.outputs[o][i]) for o in out.outputs},
                nfev=int(out.nfev[i]),
                nit=int(out.nit[i]),
                wall_time=per_point,
                error=error,
                solver_status=int(out.status[i]),
                message=out.message[i] if i < len(out.message) else None,
                options=None if out.options is None else _options_of(out.options, i, problem),
            )
        )
    return results


def _options_of(options: OptionResults, i: int, problem: Problem) -> dict[str, Any]:
    return {
        "fun": [_num(v) for v in options.fun[i].tolist()],
        "x": {
            n: [_num(v) for v in options.x[i, :, j].tolist()]
            for j, n in enumerate(problem.control_names)
        },
    }


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _failed_results(
    problem: Problem, keys: Sequence[str], text: str, seconds: float
) -> list[PointResult]:
    nan_controls: dict[str, float | None] = dict.fromkeys(problem.control_names)
    return [
        PointResult(
            key,
            "failed",
            None,
            dict(nan_controls),
            {},
            0,
            0,
            seconds / len(keys),
            text,
            SOLVER_FAILED,
            "the chunk failed",
        )
        for key in keys
    ]


def _start_method(problem: Problem) -> str | None:
    """Worker start method for a pool made here: ``forkserver`` for simulator libraries.

    A forked worker inherits the driver's loaded libraries; EnergyPlus that already ran in the
    driver (a study, a notebook, a test session) fails in forked children. Forkserver workers
    start clean; other models keep the platform's (faster) default. Note that forkserver
    workers see the environment of the moment the server started (the first such pool).
    """
    if sys.platform.startswith("linux") and getattr(problem.model, "kind", "") == "energyplus":
        return "forkserver"
    return None


def _in_process_model(problem: Problem) -> bool:
    """A Python model or a solved table (cheap to time in the driver), not a simulator."""
    return getattr(problem.model, "kind", "python") in ("python", "table")


def _batched_model(problem: Problem) -> bool:
    """A model that evaluates a whole batch in one NumPy call (no per-point guard)."""
    model = problem.model
    if getattr(model, "kind", "") == "table":
        return True
    return (
        getattr(model, "kind", "") == "python"
        and bool(getattr(model, "vectorized", False))
        and getattr(model, "timeout", None) is None
    )


def measure_evaluation(problem: Problem, sample: int = 64) -> float:
    """Wall time of one model evaluation at one grid point. [s]

    Evaluates one grid point at the initial controls; if that takes over 10 ms (a simulator),
    that is the answer. Otherwise evaluates ``sample`` points in one batched call, which is
    what a vectorized model costs per point inside the optimizer.
    """
    if not _in_process_model(problem):
        return 1.0  # an external simulator: never run in the driver just to time it
    batched = _batched_model(problem)
    bounds = problem.bounds()

    def timed(n: int) -> float:
        ids = np.linspace(0, problem.n_points - 1, n).astype(np.intp)
        cond = problem.model_inputs(problem.grid_conditions(ids))
        ctrl = {u: np.full(n, bounds.initial[i]) for i, u in enumerate(problem.control_names)}
        t0 = time.perf_counter()
        problem.model.evaluate(cond, ctrl)
        return (time.perf_counter() - t0) / n

    try:
        one = timed(1)
        # A vectorized model is judged by its cost per point in a batch: one call of one
        # point measures the call's overhead (and a busy machine), not the model.
        if (one > SLOW_EVALUATION_SECONDS and not batched) or problem.n_points == 1:
            return one
        return timed(min(sample, problem.n_points))
    except Exception:  # the model fails here: the solve records it per point
        return SLOW_EVALUATION_SECONDS * 2


def choose_workers(problem: Problem, sample: int = 64) -> tuple[int, float]:
    """Workers for the automatic executor, from the measured cost of model evaluations.

    Estimates the serial solve time as cost per evaluation (:func:`measure_evaluation`) x
    points x evaluations per point. Cheap vectorized models stay in-process (a process pool
    would cost more in start-up and pickling than it saves); slow simulators fan out to all
    cores.

    Returns
    -------
    workers : int
        1 for in-process, else the number of processes.
    seconds_per_eval : float
        Measured wall time of one point evaluation. [s]
    """
    per_eval = measure_evaluation(problem, sample)
    combos = math.prod(len(u.values) for u in problem.controls if u.values is not None)
    estimate = per_eval * problem.n_points * EVALS_PER_POINT * problem.optimizer.n_starts * combos
    workers = cpu_count() if estimate > AUTO_PARALLEL_SECONDS else 1
    if _batched_model(problem) and per_eval < VECTORIZED_POOL_SECONDS:
        # A NumPy model batched over a whole chunk: processes add pickling and start-up but
        # little speed, and a busy machine (which inflates the measured cost) must not tip a
        # 0.2 s solve into a process pool.
        workers = 1
    return workers, per_eval


def _chunk_size_for(per_eval: float, problem: Problem) -> int:
    """Points per chunk so that a chunk takes about :data:`CHUNK_SECONDS` of model time.

    A chunk is written to the store when it finishes, so this bounds what a killed run loses;
    for a cheap vectorized model it is the whole grid (up to :data:`MAX_CHUNK` points), since
    the batched optimizer's cost is then dominated by its per-round overhead.
    """
    if per_eval > SLOW_EVALUATION_SECONDS:
        return 1  # a simulator: every point is stored the moment it finishes
    per_point = max(per_eval, 1e-9) * EVALS_PER_POINT * problem.optimizer.n_starts
    return int(min(MAX_CHUNK, max(1, CHUNK_SECONDS // per_point)))


def _with_auto_cache(problem: Problem) -> Problem:
    """Turn the optimizer's evaluation cache off for batched NumPy models.

    The cache saves evaluations of slow simulators; for a vectorized NumPy model (or a table
    model) evaluating a point again in the same batch call costs about what a lookup does.
    Either way the iterates are the same; only ``nfev`` (which then counts repeated points)
    and the wall time differ. The choice depends on the model's kind only, never on a timing,
    so the same problem gives the same table (``nfev`` included) on any machine and under any
    load. An explicit ``options["cache"]`` in the spec wins.
    """
    options = problem.optimizer.options
    if "cache" in options or not _batched_model(problem):
        return problem
    settings = dataclasses.replace(problem.optimizer, options={**options, "cache": False})
    return problem.replace(optimizer=settings)


def _wait_first(inflight: dict[Any, Any], kind: str) -> set[Any]:
    if kind == "dask":
        from distributed import wait as dask_wait

        return set(dask_wait(list(inflight), return_when="FIRST_COMPLETED").done)
    from concurrent.futures import FIRST_COMPLETED, wait

    return set(wait(list(inflight), return_when=FIRST_COMPLETED).done)


def solve(
    problem: Problem,
    executor: Any = None,
    store: ResultStore | str | Path | None = None,
    chunk_size: int | None = None,
    *,
    restart: bool = False,
    retry_failed: bool = False,
    progress: bool | None = None,
) -> LookupTable:
    """Solve the problem at every grid point and return the lookup table.

    Parameters
    ----------
    problem : Problem
        The control problem.
    executor : None, int, str, Executor or distributed.Client
        Where chunks run (see :func:`lookupmpc.executors.ensure_executor`). ``None`` chooses
        from the measured cost of an evaluation: in-process for cheap vectorized models, a
        process pool over all cores for slow simulators. Executors passed in are not shut
        down. The problem is sent to each worker once (pool initializer, Dask worker plugin)
        and its model set up there once; tasks carry only condition arrays.
    store : ResultStore, path or None
        SQLite file recording each finished point (resumable). ``None`` keeps results in
        memory only. A file that is not a lookupmpc store is refused and left unchanged.
    chunk_size : int, optional
        Grid points per task. Default: as many as take about 10 s of model time (the whole
        grid, up to 8192 points, for a cheap vectorized model; one point for a simulator
        slower than 10 ms per evaluation, so that a killed run loses no finished point), and
        with several workers at most a quarter of each worker's share (at most 1024 points).
    restart : bool
        Discard stored results first.
    retry_failed : bool
        Solve again the points stored as failed.
    progress : bool, optional
        Show a progress bar (points/s, ETA); default when stderr is a terminal or in Jupyter.

    Returns
    -------
    LookupTable
        Controls, objective, outputs, status, solver status and nfev over the grid; its
        ``from_store`` attr says how many points came from the store.

    Raises
    ------
    SolveInterrupted
        On Ctrl-C; every finished point is in the store.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem: expected a Problem, got {type(problem).__name__}")
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1
    ):
        raise ValueError(f"--chunk-size: expected a positive integer, got {chunk_size!r}")
    t_start = time.perf_counter()
    own_store = store is not None and not isinstance(store, ResultStore)
    db: ResultStore | None
    problem_hash = problem.hash()
    if store is None or isinstance(store, ResultStore):
        db = store
    else:
        db = ResultStore(store, problem_hash, problem.to_json(), restart=restart)
    # The store belongs to the whole problem; only the distinct points are optimized (axes
    # declared affects_optimum = false at their first value) and copied along afterwards.
    full, problem = problem, problem.distinct_problem()
    from_store = 0
    try:
        grid = problem.grid_conditions(np.arange(problem.n_points, dtype=np.intp))
        values = np.stack([grid[d] for d in problem.dims], axis=-1)
        acc = _Accumulator(problem, len(values))
        keys: list[str] = []
        todo = np.arange(len(values), dtype=np.intp)
        if db is not None:
            keys = [point_key(row) for row in values.tolist()]
            stored = db.read()
            pending = []
            for i, key in enumerate(keys):
                r = stored.get(key)
                if r is None or (retry_failed and r.status == "failed"):
                    pending.append(i)
                else:
                    acc.add_stored(i, r)
            from_store = len(keys) - len(pending)
            todo = np.array(pending, dtype=np.intp)
        workers_auto = None
        solving = problem
        auto_chunk = MAX_CHUNK
        if todo.size:
            workers_auto, per_eval = choose_workers(problem)
            solving = _with_auto_cache(problem)
            auto_chunk = _chunk_size_for(per_eval, solving)
        if todo.size:
            ex = ensure_executor(
                executor,
                workers_if_auto=workers_auto,
                initializer=install_problem,
                initargs=(solving,),
                start_method=_start_method(problem),
            )
            try:
                if chunk_size is None and ex.workers > 1:
                    # Balance the load too: about four chunks per worker.
                    balanced = math.ceil(todo.size / (4 * ex.workers))
                    auto_chunk = max(1, min(auto_chunk, balanced, 1024))
                size = auto_chunk if chunk_size is None else chunk_size
                run_phases(_run, solving, ex, db, acc, values, todo, keys, size, progress)
            finally:
                ex.shutdown()
    finally:
        if own_store and db is not None:
            db.close()
    table = _build_table(problem, acc)
    if full is not problem:
        table = _copy_along(table, full)
    attrs = dict(table.dataset.attrs)
    attrs["solve_seconds"] = time.perf_counter() - t_start
    attrs["from_store"] = from_store
    return LookupTable(table.dataset.assign_attrs(attrs))


class _Accumulator:
    """The table's arrays, filled from stored points and finished chunks."""

    def __init__(self, problem: Problem, n: int) -> None:
        self.problem = problem
        self.x = np.full((n, len(problem.controls)), np.nan)
        self.fun = np.full(n, np.nan)
        self.outputs = {o: np.full(n, np.nan) for o in problem.outputs}
        self.nfev = np.zeros(n, dtype=np.int64)
        self.status = np.full(n, STATUS_MISSING, dtype=np.int8)
        self.solver_status = np.full(n, -1, dtype=np.int8)
        self.errors = np.full(n, "", dtype=object)
        discrete = problem.discrete_values()
        self.n_options = math.prod(len(d) for d in discrete if d is not None)
        self.has_options = any(d is not None for d in discrete)
        if self.has_options:
            self.opt_fun = np.full((n, self.n_options), np.nan)
            self.opt_x = np.full((n, self.n_options, len(problem.controls)), np.nan)
            self.combinations: NDArray[np.float64] | None = None

    def add_stored(self, i: int, r: PointResult) -> None:
        self.nfev[i] = r.nfev
        self.solver_status[i] = -1 if r.solver_status is None else r.solver_status
        if r.status != "ok":
            self.status[i] = STATUS_FAILED
            self.errors[i] = r.error or "failed"
            return
        self.status[i] = STATUS_OK
        self.fun[i] = np.nan if r.objective is None else r.objective
        for j, name in enumerate(self.problem.control_names):
            value = r.controls.get(name)
            self.x[i, j] = np.nan if value is None else value
        for o, arr in self.outputs.items():
            value = r.outputs.get(o)
            arr[i] = np.nan if value is None else value
        if self.has_options and r.options is not None:
            self.opt_fun[i] = [np.nan if v is None else v for v in r.options["fun"]]
            for j, name in enumerate(self.problem.control_names):
                col = r.options["x"].get(name, [None] * self.n_options)
                self.opt_x[i, :, j] = [np.nan if v is None else v for v in col]

    def add_outcome(self, idx: NDArray[np.intp], out: ChunkOutcome) -> None:
        ok = np.isfinite(out.fun)
        self.nfev[idx] = out.nfev
        self.solver_status[idx] = out.status
        self.status[idx] = np.where(ok, STATUS_OK, STATUS_FAILED)
        self.fun[idx] = np.where(ok, out.fun, np.nan)
        self.x[idx] = np.where(ok[:, None], out.x, np.nan)
        for o, arr in self.outputs.items():
            arr[idx] = np.where(ok, out.outputs[o], np.nan)
        for pos in np.flatnonzero(~ok):
            self.errors[idx[pos]] = _error_text(out, int(pos))
        if self.has_options and out.options is not None:
            self.opt_fun[idx] = out.options.fun
            self.opt_x[idx] = out.options.x

    def add_failed(self, idx: NDArray[np.intp], text: str) -> None:
        self.status[idx] = STATUS_FAILED
        self.solver_status[idx] = SOLVER_FAILED
        self.errors[idx] = text


def _error_text(out: ChunkOutcome, pos: int) -> str:
    return out.errors.get(pos, "objective not finite at any evaluated control point")


def _run(
    problem: Problem,
    ex: OwnedExecutor,
    db: ResultStore | None,
    acc: _Accumulator,
    values: NDArray[np.float64],
    todo: NDArray[np.intp],
    keys: list[str],
    chunk_size: int,
    progress: bool | None,
) -> None:
    n = len(todo)
    if n == 0:
        return
    key = problem.hash()
    # Executors made here got the problem through their initializer; others get it with
    # each task (installed once per process on arrival). In-process: install it here.
    carry = None if ex.installed else problem
    if ex.kind == "inprocess":
        install_problem(problem)
        carry = None
    if ex.kind == "dask" and not ex.installed:
        from .executors import install_on_dask

        install_on_dask(ex.executor, problem, key)
        carry = None
    # Dask counts every task assigned to a worker that dies as a suspect (KilledWorker after
    # ``allowed-failures`` deaths), so a Dask worker thread holds one chunk at a time: a chunk
    # that crashes its worker then takes no innocent chunk down with it.
    window = {"inprocess": 1, "dask": ex.workers}.get(ex.kind, 2 * ex.workers)
    pending = deque(todo[start : start + chunk_size] for start in range(0, n, chunk_size))
    # A worker process that dies breaks a process pool and every chunk in flight with it. The
    # pool is replaced, the chunks in flight become single points in quarantine, and those
    # run alone, one at a time: a point whose worker dies while it runs alone is the cause,
    # and after MAX_WORKER_DEATHS such deaths it is marked failed; the others are solved.
    quarantine: deque[NDArray[np.intp]] = deque()
    deaths: dict[int, int] = {}
    generation = 0
    inflight: dict[Any, tuple[NDArray[np.intp], int, bool]] = {}
    show = _show_progress(progress)
    bar = _Progress(n, problem.name) if show else None
    done = 0

    def record_failed(idx: NDArray[np.intp], text: str) -> None:
        acc.add_failed(idx, text)
        if db is not None:
            db.write(_failed_results(problem, [keys[i] for i in idx], text, 0.0))

    try:
        while pending or inflight or quarantine:
            if quarantine and not inflight:
                idx = quarantine.popleft()
                inflight[ex.executor.submit(solve_task, key, values[idx], carry)] = (
                    idx, generation, True
                )  # fmt: skip
            while pending and not quarantine and len(inflight) < window:
                idx = pending.popleft()
                inflight[ex.executor.submit(solve_task, key, values[idx], carry)] = (
                    idx, generation, False
                )  # fmt: skip
            for fut in _wait_first(inflight, ex.kind):
                idx, gen, alone = inflight.pop(fut)
                try:
                    outcome = fut.result()
                except (BrokenProcessPool, CancelledError) as exc:  # cancelled: by a restart
                    if gen == generation:
                        if not ex.restart():  # a caller's pool stays broken: stop cleanly
                            record_failed(idx, f"chunk failed: worker process died ({exc})")
                            raise RuntimeError(
                                "executor: a worker process of the given process pool died"
                                f" and the pool is broken ({exc}); the points finished so far"
                                " are in the store: solve again to resume (a pool made by"
                                " lookupmpc is replaced and the solve goes on)"
                            ) from exc
                        generation += 1
                    if not alone:
                        quarantine.extend(idx[i : i + 1] for i in range(len(idx)))
                        continue
                    i = int(idx[0])
                    deaths[i] = deaths.get(i, 0) + 1
                    if deaths[i] < MAX_WORKER_DEATHS:
                        quarantine.append(idx)
                        continue
                    record_failed(
                        idx,
                        f"the worker process died {deaths[i]} times while it solved this point"
                        " alone (a crash of the model: a segfault, os._exit, out of memory)",
                    )
                except Exception as exc:  # the chunk as a whole failed: record, go on
                    if type(exc).__name__ == "KilledWorker" and len(idx) > 1:
                        # Workers died running it: one point may crash its process. Solve
                        # the points one by one, so only that point is marked failed.
                        pending.extend(idx[i : i + 1] for i in range(len(idx)))
                        continue
                    text = "chunk failed: " + "".join(traceback.format_exception_only(exc)).strip()
                    record_failed(idx, text)
                else:
                    acc.add_outcome(idx, outcome)
                    if db is not None:
                        db.write(_point_results(problem, [keys[i] for i in idx], outcome))
                done += len(idx)
                if bar is not None:
                    bar.advance(len(idx))
    except KeyboardInterrupt:
        for fut in inflight:
            fut.cancel()
        raise SolveInterrupted(done, n, None if db is None else db.path) from None
    finally:
        if bar is not None:
            bar.close()


def _show_progress(progress: bool | None) -> bool:
    if progress is not None:
        return progress
    if sys.stderr.isatty():
        return True
    try:  # a Jupyter kernel: rich renders its bar in the notebook
        from IPython import get_ipython

        return get_ipython() is not None and "IPKernelApp" in get_ipython().config
    except Exception:
        return False


class _Progress:
    """A rich progress bar with points/s and ETA."""

    def __init__(self, total: int, name: str) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._progress = Progress(
            TextColumn(f"solving {name}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("points"),
            TextColumn("{task.fields[rate]} points/s"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self._task = self._progress.add_task("solve", total=total, rate="-")
        self._start = time.perf_counter()
        self._done = 0
        self._progress.start()

    def advance(self, k: int) -> None:
        self._done += k
        rate = self._done / max(time.perf_counter() - self._start, 1e-9)
        self._progress.update(self._task, advance=k, rate=f"{rate:,.1f}")

    def close(self) -> None:
        self._progress.refresh()  # rich skips its last redraw in Jupyter
        self._progress.stop()


def _build_table(problem: Problem, acc: _Accumulator) -> LookupTable:
    shape = problem.shape
    data = {name: acc.x[:, j] for j, name in enumerate(problem.control_names)}
    data[problem.objective] = acc.fun
    data.update(acc.outputs)
    declared = problem.model.outputs
    units: dict[str, str] = (
        {**dict(declared), **dict(problem.units)}
        if declared is not None
        else {o: problem.units.get(o, "") for o in (problem.objective, *problem.outputs)}
    )
    long_names: dict[str, str] = {}
    for c in problem.conditions:
        units[c.name], long_names[c.name] = c.units, c.long_name or c.name
    for u in problem.controls:
        units[u.name], long_names[u.name] = u.units, u.long_name or u.name
    table = LookupTable.from_arrays(
        {c.name: c.values for c in problem.conditions},
        {k: v.reshape(shape) for k, v in data.items()},
        controls=problem.control_names,
        objective=problem.objective,
        outputs=problem.outputs,
        status=acc.status.reshape(shape),
        nfev=acc.nfev.reshape(shape),
        units=units,
        long_names=long_names,
        attrs={
            "title": f"lookupmpc lookup table: {problem.name}",
            "problem": problem.name,
            "spec": problem.to_json(),
            "problem_hash": problem.hash(),
            "history": f"solved by lookupmpc on {time.strftime('%Y-%m-%dT%H:%M:%S%z')}",
            "source": f"lookupmpc {_version()}",
        },
    )
    ds = table.dataset
    ds["error"] = (
        problem.dims,
        acc.errors.reshape(shape).astype(str),
        {"long_name": "Error text of failed points"},
    )
    codes = sorted(SOLVER_STATUS)
    ds["solver_status"] = (
        problem.dims,
        acc.solver_status.reshape(shape),
        {
            "long_name": "Why the optimizer stopped at the grid point (-1: unknown)",
            "flag_values": np.array(codes, dtype=np.int8),
            "flag_meanings": " ".join(SOLVER_STATUS[c] for c in codes),
        },
    )
    for u in problem.controls:
        ds[u.name].attrs.update(valid_min=float(u.lower), valid_max=float(u.upper))  # type: ignore[arg-type]
    if acc.has_options:
        from .optimize.discrete import combinations, split_discrete

        _, index, allowed = split_discrete(len(problem.controls), problem.discrete_values())
        combos = combinations(allowed)
        dims = (*problem.dims, "option")
        ds = ds.assign_coords(
            option=("option", np.arange(combos.shape[0]), {"long_name": "Discrete combination"})
        )
        ds["option_objective"] = (
            dims,
            acc.opt_fun.reshape(*shape, -1),
            {
                "long_name": f"{problem.objective} of each discrete combination's optimum",
                "units": units.get(problem.objective, ""),
            },
        )
        names = problem.control_names
        for j, name in enumerate(names):
            if j in index:
                ds[f"option_{name}"] = (
                    ("option",),
                    combos[:, index.index(j)],
                    {"long_name": f"{name} in each discrete combination", "units": units[name]},
                )
            else:
                ds[f"option_{name}"] = (
                    dims,
                    acc.opt_x[:, :, j].reshape(*shape, -1),
                    {"long_name": f"{name} at each combination's optimum", "units": units[name]},
                )
        ds.attrs["discrete_controls"] = json.dumps([names[j] for j in index])
    return LookupTable(ds)


def _copy_along(table: LookupTable, full: Problem) -> LookupTable:
    """The distinct points' table copied along the axes declared ``affects_optimum = false``.

    The copies carry the optimum of the point at the axis's first value and ``nfev`` 0 (no
    evaluation was spent on them); attrs ``distinct_points`` and ``copied_conditions``.
    """
    ds = table.dataset
    copied = full.copied_dims
    values = {c.name: c.array for c in full.conditions if c.name in copied}
    out = ds.reindex(values, method="nearest")
    for d in copied:
        out[d].attrs.update(ds[d].attrs)
    first = np.ones(full.shape, dtype=bool)
    for axis, c in enumerate(full.conditions):
        if c.name in copied:
            shape = [1] * len(full.shape)
            shape[axis] = len(c.values)
            first &= (np.arange(len(c.values)) == 0).reshape(shape)
    out["nfev"] = out["nfev"].where(first, 0).astype(ds["nfev"].dtype)
    out.attrs.update(
        spec=full.to_json(),
        problem_hash=full.hash(),
        distinct_points=int(table.dataset["nfev"].size),
        copied_conditions=json.dumps(list(copied)),
    )
    return LookupTable(out)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("lookupmpc")
    except PackageNotFoundError:
        return "unknown"
