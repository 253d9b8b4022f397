"""Where chunks of grid points run: in-process, a local process pool, or a Dask cluster.

:func:`ensure_executor` turns the ``executor=`` argument of :func:`lookupmpc.solve` into
something with ``submit(fn, *args) -> future`` and tells whether we created it (and so must
shut it down). An executor the caller passed in is never shut down here.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

from .exceptions import SpecError

__all__ = ["InProcessExecutor", "OwnedExecutor", "cpu_count", "ensure_executor"]


def cpu_count() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class InProcessExecutor(Executor):
    """Runs each task at submit time, in this process (no pickling, no start-up cost)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        """Run ``fn(*args, **kwargs)`` now, in this process; return its completed future."""
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            future.set_exception(exc)
        return future


@dataclass
class OwnedExecutor:
    """An executor, whether this module created it, and whether its workers got the problem.

    ``installed`` is True when every worker ran the ``initializer`` (a pool made here, or a
    Dask client whose workers got the lookupmpc worker plugin): tasks then carry only the
    condition arrays of their points.
    """

    executor: Any
    owned: bool
    workers: int
    kind: str
    installed: bool = False
    #: Makes a fresh pool like this one (pools made here), to replace a broken one.
    remake: Callable[[], Any] | None = None

    def restart(self) -> bool:
        """Replace a broken process pool made here by a fresh one (its initializer runs again).

        A worker process that dies (a simulator's segfault, ``os._exit``, the OOM killer)
        breaks a ``ProcessPoolExecutor`` for good. Returns False if the pool is not this
        module's (a caller's executor is left to the caller).
        """
        if self.remake is None:
            return False
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self.remake()
        return True

    def shutdown(self) -> None:
        if not self.owned:
            return
        if self.kind == "dask":
            self.executor.close()
        else:
            self.executor.shutdown(wait=True, cancel_futures=True)


def ensure_executor(
    executor: Any,
    *,
    workers_if_auto: int | None = None,
    initializer: Callable[..., Any] | None = None,
    initargs: tuple[Any, ...] = (),
    start_method: str | None = None,
) -> OwnedExecutor:
    """Resolve the ``executor=`` argument.

    Parameters
    ----------
    executor : None, int, str, Executor or distributed.Client
        ``None`` or ``"auto"``: a local process pool of ``workers_if_auto`` processes, or
        in-process when that is 1 or less (the runner decides it from the measured cost of
        an evaluation); an int: that many processes (``0``/``1`` = in-process);
        ``"process"``: a pool sized to the cores; ``"inprocess"``; a string with ``://`` or
        ``host:port``: the address of a Dask scheduler; anything with ``submit`` (a
        ``concurrent.futures.Executor`` or ``distributed.Client``) is used as is.
    start_method : str, optional
        Start method of a pool made here (``"forkserver"``: workers that inherit nothing from
        this process, as simulator libraries that ran here need; default: the platform's).
    initializer, initargs
        Run once in every worker process of a pool made here (and through a Dask worker
        plugin on a scheduler given by address): the runner sends the problem this way, once
        per worker, and sets its model up there.
    """
    init = (initializer, initargs, start_method)
    if executor is None or executor == "auto":
        n = cpu_count() if workers_if_auto is None else workers_if_auto
        return _local(n, init)
    if isinstance(executor, bool):
        raise SpecError(
            f"executor: expected None, an int, an address or an executor, got {executor!r}"
        )
    if isinstance(executor, int):
        if executor < 1:
            raise SpecError(
                f"--workers: expected a number of processes >= 1 (1 = in-process), got {executor}"
            )
        return _local(executor, init)
    if isinstance(executor, str):
        if executor == "inprocess":
            return _local(1, init)
        if executor == "process":
            return _local(cpu_count(), init)
        if "://" in executor or ":" in executor:
            try:
                from distributed import Client
            except ImportError as exc:
                raise ImportError(
                    "dask.distributed is needed for a Dask scheduler address; install"
                    " lookupmpc[dask]"
                ) from exc
            try:
                client = Client(executor, timeout=30)
            except OSError as exc:
                raise SpecError(
                    f"--scheduler: cannot connect to the Dask scheduler {executor!r} ({exc})"
                ) from None
            n = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
            return OwnedExecutor(client, True, max(n, 1), "dask")
        raise SpecError(
            "executor: expected 'auto', 'inprocess', 'process' or a scheduler address"
            f" (tcp://host:port), got {executor!r}"
        )
    if hasattr(executor, "submit"):
        kind = "dask" if type(executor).__module__.startswith("distributed") else "futures"
        workers = 1
        if kind == "dask":
            info = executor.scheduler_info()["workers"]
            workers = max(sum(w.get("nthreads", 1) for w in info.values()), 1)
        else:
            workers = int(getattr(executor, "_max_workers", 1) or 1)
        return OwnedExecutor(executor, False, workers, kind)
    raise SpecError(f"executor: expected None, an int, an address or an executor, got {executor!r}")


def _local(
    n: int, init: tuple[Callable[..., Any] | None, tuple[Any, ...], str | None]
) -> OwnedExecutor:
    if n <= 1:
        return OwnedExecutor(InProcessExecutor(), True, 1, "inprocess")
    initializer, initargs, start_method = init
    context = None
    if start_method is not None:
        import multiprocessing

        context = multiprocessing.get_context(start_method)

    def make() -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=n, mp_context=context, initializer=initializer, initargs=initargs
        )

    return OwnedExecutor(make(), True, n, "process", installed=initializer is not None, remake=make)


def install_on_dask(client: Any, problem: Any, key: str) -> None:
    """Send the problem to every worker of a Dask cluster once, as a worker plugin.

    The plugin sets the model up on each worker (and on workers that join later); tasks then
    carry only condition arrays. Workers should run one thread each for simulators that are
    not thread-safe (EnergyPlus): ``dask worker ADDRESS --nthreads 1``.
    """
    from ._dask import ProblemPlugin

    client.register_plugin(ProblemPlugin(problem), name=f"lookupmpc-{key[:16]}")
