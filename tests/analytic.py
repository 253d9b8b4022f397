"""Analytic test models whose optimum per grid point is known in closed form.

Importable by worker processes (tests/ is put on sys.path by conftest.py), so adapters that
reference ``analytic:...`` pickle and resolve in every process.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np


def quadratic(a: Any, b: Any, x: Any, y: Any, offset: float = 0.0) -> dict[str, Any]:
    """f = (x - a/10)^2 + 2 (y - b/20)^2 + offset: argmin x = a/10, y = b/20."""
    a, b, x, y = (np.asarray(v, dtype=float) for v in (a, b, x, y))
    f = (x - a / 10) ** 2 + 2 * (y - b / 20) ** 2 + offset
    return {"f": f, "g": x + y}


def quadratic_forecast(a: Any, b: Any, later: Any, x: Any, y: Any) -> dict[str, Any]:
    """:func:`quadratic` with a condition ``later`` it never reads (a forecast beyond the
    objective's window); records the calls' ``later`` values to show where it was evaluated."""
    out = quadratic(a, b, x, y)
    out["later_seen"] = np.broadcast_to(np.asarray(later, dtype=float), np.shape(out["f"]))
    return out


def crash_at(a: Any, b: Any, x: Any, y: Any, driver: int = 0, crash_a: float = 3.0) -> Any:
    """:func:`quadratic`, but a worker process (any process but ``driver``) evaluating a point
    with ``a == crash_a`` exits at once, as a simulator's segfault would (no handler runs)."""
    if os.getpid() != driver and bool(np.any(np.asarray(a) == crash_a)):
        os._exit(13)
    return quadratic(a, b, x, y)


def quadratic_scalar(a: float, b: float, x: float, y: float) -> dict[str, float]:
    """Scalar version of :func:`quadratic`; raises at a = 3 (a failing simulation)."""
    if a == 3:
        raise RuntimeError("simulated crash at a=3")
    return {"f": (x - a / 10) ** 2 + 2 * (y - b / 20) ** 2, "g": x + y}


def slow_quadratic(a: Any, b: Any, x: Any, y: Any, delay: float = 0.0) -> dict[str, Any]:
    """:func:`quadratic` that sleeps ``delay`` seconds per call (a slow simulator)."""
    time.sleep(delay)
    return quadratic(a, b, x, y)


def pid_quadratic(a: Any, b: Any, x: Any, y: Any) -> dict[str, Any]:
    """:func:`quadratic` plus the process id, to see which process evaluated."""
    out = quadratic(a, b, x, y)
    out["pid"] = np.full(np.shape(out["f"]), float(os.getpid()))
    return out


def tank_step(level: Any, inflow: Any, u: Any, price: float = 1.0) -> dict[str, Any]:
    """A one-step storage model with a state: ``level_end = 0.5 level + inflow - u``.

    Pumping ``u`` costs ``price u``; a level above 2 costs ``(level_end - 2)^2`` (overflow).
    The optimum pumps just enough to keep the level at 2: ``u* = clip(0.5 level + inflow -
    2 + price / 2, 0, 1)`` from the first-order condition.
    """
    level, inflow, u = (np.asarray(v, dtype=float) for v in (level, inflow, u))
    end = 0.5 * level + inflow - u
    over = np.maximum(end - 2.0, 0.0)
    return {"cost": price * u + over**2, "level_end": end, "pumped": u}


def kinked3(a: Any, b: Any, c: Any, d: Any, x1: Any, x2: Any, x3: Any) -> dict[str, Any]:
    """Three controls, kinks along x1, x2 - x1 and x1 + x2 + x3 (not the control axes).

    ``f = |x1 - a| + 2 |x2 - x1 - b| + |x1 + x2 + x3 - c| + 0.1 (x3 - d)^2``. With the
    subgradient conditions, the unique minimum is ``x1 = a, x2 = a + b, x3 = c - 2a - b`` when
    ``|x3 - d| <= 2.5``, where ``f* = 0.1 (c - 2a - b - d)^2`` (:func:`kinked3_optimum`).
    """
    a, b, c, d, x1, x2, x3 = (np.asarray(v, dtype=float) for v in (a, b, c, d, x1, x2, x3))
    f = np.abs(x1 - a) + 2 * np.abs(x2 - x1 - b) + np.abs(x1 + x2 + x3 - c) + 0.1 * (x3 - d) ** 2
    return {"f": f}


def kinked3_optimum(a: Any, b: Any, c: Any, d: Any) -> Any:
    x3 = np.asarray(c) - 2 * np.asarray(a) - np.asarray(b)
    return 0.1 * (x3 - np.asarray(d)) ** 2


#: An invertible, non-diagonal map of four controls: the kinks of :func:`kinked4` lie along
#: its rows.
KINK4_MATRIX = np.array(
    [[1.0, -1.0, 0.0, 0.0], [0.0, 1.0, 0.5, 0.0], [0.3, 0.0, 1.0, -1.0], [1.0, 1.0, 1.0, 1.0]]
)


def kinked4(a: Any, b: Any, c: Any, x1: Any, x2: Any, x3: Any, x4: Any) -> dict[str, Any]:
    """Four controls with kinks along the rows of :data:`KINK4_MATRIX` (not the axes).

    ``f = sum_i w_i |(M (x - x*))_i|`` with ``x* = (a, b, c, 1)``: the unique minimum is
    ``x*``, ``f* = 0``, and x4's optimum lies on its upper bound (1).
    """
    xs = [np.asarray(v, dtype=float) for v in (x1, x2, x3, x4)]
    target = [np.asarray(v, dtype=float) for v in (a, b, c)] + [np.asarray(1.0)]
    w = (1.0, 1.5, 0.7, 0.4)
    f = 0.0
    for i in range(4):
        row = sum(KINK4_MATRIX[i, j] * (xs[j] - target[j]) for j in range(4))
        f = f + w[i] * np.abs(row)
    return {"f": np.asarray(f, dtype=float)}


def clipped3(a: Any, b: Any, c: Any, x1: Any, x2: Any, x3: Any) -> dict[str, Any]:
    """Three controls, two kinks off the axes, and an optimum that is not linear in (a, b, c).

    ``f = 10 |x1 + x2 - a| + 10 |x2 - x3 - b| + (x1 - x3 - c)^2 + 0.1 (x1 + x2 + x3 - 1)^2``
    with ``0 <= x1 <= 1``. The kinks' weights exceed the quadratic's slope, so the minimum lies
    on both kinks: ``x1 = t, x2 = a - t, x3 = a - b - t`` with ``t`` the minimizer of
    ``(2t - a + b - c)^2 + 0.1 (2a - b - 1 - t)^2`` clipped to x1's bounds
    (:func:`clipped3_optimum`): a warm start interpolated across the clipping is not exact.
    """
    a, b, c, x1, x2, x3 = (np.asarray(v, dtype=float) for v in (a, b, c, x1, x2, x3))
    f = (
        10 * np.abs(x1 + x2 - a)
        + 10 * np.abs(x2 - x3 - b)
        + (x1 - x3 - c) ** 2
        + 0.1 * (x1 + x2 + x3 - 1) ** 2
    )
    return {"f": f}


def clipped3_optimum(a: Any, b: Any, c: Any) -> tuple[Any, Any]:
    """``(x*, f*)`` of :func:`clipped3`: x* of shape (..., 3)."""
    a, b, c = (np.asarray(v, dtype=float) for v in (a, b, c))
    t = np.clip((4 * (a - b + c) + 0.2 * (2 * a - b - 1)) / 8.2, 0.0, 1.0)
    x = np.stack([t, a - t, a - b - t], axis=-1)
    f = (2 * t - a + b - c) ** 2 + 0.1 * (2 * a - b - 1 - t) ** 2
    return x, f


#: Controls of the kinked problems (``kinked3``, ``kinked4``, ``clipped3``): unequal steps,
#: searches from a fixed start. (name, lower, upper, initial, step) per control.
KINKED_CONTROLS: dict[str, tuple[tuple[str, float, float, float, float], ...]] = {
    "kinked3": (
        ("x1", 0.0, 1.0, 0.0, 0.1),
        ("x2", -0.5, 1.5, 0.0, 0.3),
        ("x3", -1.5, 3.0, 0.0, 0.05),
    ),
    "kinked4": (
        ("x1", -1.0, 1.0, 0.0, 0.25),
        ("x2", -0.5, 1.5, 0.5, 0.1),
        ("x3", -2.0, 2.0, 0.0, 0.4),
        ("x4", 0.0, 1.0, 0.5, 0.05),
    ),
    "clipped3": (
        ("x1", 0.0, 1.0, 0.0, 0.1),
        ("x2", -2.0, 3.0, 0.0, 0.25),
        ("x3", -3.0, 3.0, 0.0, 0.2),
    ),
}


def kinked_problem(name: str, axes: dict[str, Any], settings: Any) -> Any:
    """The :class:`lookupmpc.Problem` of kinked problem ``name`` over the grid ``axes``."""
    from lookupmpc import Condition, Control, Problem, PythonModel

    return Problem(
        name=name,
        conditions=tuple(Condition(k, tuple(float(x) for x in v)) for k, v in axes.items()),
        controls=tuple(
            Control(u, lo, hi, initial=x0, step=step)
            for u, lo, hi, x0, step in KINKED_CONTROLS[name]
        ),
        model=PythonModel(f"analytic:{name}", outputs={"f": "1"}),
        objective="f",
        optimizer=settings,
    )


def kinked_optimum(problem: Any) -> Any:
    """The exact optimal objective at every grid point of a :func:`kinked_problem`."""
    grid = problem.grid_conditions(np.arange(problem.n_points))
    if problem.name == "kinked3":
        return kinked3_optimum(grid["a"], grid["b"], grid["c"], grid["d"])
    if problem.name == "clipped3":
        return clipped3_optimum(grid["a"], grid["b"], grid["c"])[1]
    return np.zeros(problem.n_points)
