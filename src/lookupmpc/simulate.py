"""Closed-loop simulation: a controller drives a plant, with state feedback.

Step 6 of the method (dissertation sections 3.7 and 4.1.5): drive a "real" plant with a
controller over a year of disturbances and measure energy, cost or comfort. The loop::

    states = plant.reset(initial_state)
    for each control step t:
        observation = observe(disturbances, t, states)     # conditions the table was built on
        controls = controller.step(observation)
        outputs = plant.step(controls, disturbances[t])   # outputs and the new states
        states = the plant's states in outputs

The *observation builder* (:class:`ObservationBuilder`) makes what the controller sees from the
plant's states, the disturbance history and the forecast window, through the problem's
conditions parametrization where it has one (e.g. "daily max and range of tomorrow's
temperature" from the forecast), so a controller sees exactly the conditions its table was
built on. A stateless plant with the default observation may run a whole period as one batch
(``mode="batch"``, the default then): the controller is asked once for every step, which makes
a full year of online MPC take seconds.

KPIs and comparisons are in :mod:`lookupmpc.metrics` (re-exported here).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import xarray as xr

from .control import Controller
from .exceptions import SpecError
from .metrics import captured_fraction, compare, kpis
from .plant import ModelPlant, Plant
from .problem import Problem

if TYPE_CHECKING:
    from .table import LookupTable

__all__ = [
    "ObservationBuilder",
    "captured_fraction",
    "compare",
    "kpis",
    "simulate",
    "simulate_problem",
]


class ObservationBuilder:
    """What the controller observes at each step: states, disturbances, forecast.

    Parameters
    ----------
    conditions : sequence of str
        The controller's conditions (a table's dims, a problem's conditions).
    function : callable, optional
        ``function(forecast=DataFrame, history=DataFrame, states=dict, **parameters)`` ->
        mapping of conditions: the conditions parametrization of a forecast window (rows
        ``t .. t + forecast_steps - 1`` of the disturbances) and the history (rows
        ``t - history_steps .. t - 1``). Conditions it does not return come from the states
        and the current disturbances.
    forecast_steps, history_steps : int
        Window lengths, in control steps. The forecast is perfect (the disturbances
        themselves) and is cut at the end of the data.
    parameters : mapping, optional
        Extra keyword arguments of ``function``.
    """

    def __init__(
        self,
        conditions: Sequence[str],
        function: Callable[..., Mapping[str, Any]] | None = None,
        forecast_steps: int = 1,
        history_steps: int = 0,
        parameters: Mapping[str, Any] | None = None,
    ) -> None:
        self.conditions = tuple(conditions)
        self.function = function
        self.forecast_steps = int(forecast_steps)
        self.history_steps = int(history_steps)
        self.parameters = dict(parameters or {})

    @property
    def batchable(self) -> bool:
        """True if every step's observation is the disturbances' row (no function)."""
        return self.function is None

    def check(self, frame: pd.DataFrame, states: Sequence[str]) -> None:
        """Raise a clear error if a condition can come from nowhere."""
        if self.function is not None:
            return
        missing = [c for c in self.conditions if c not in frame.columns and c not in states]
        if missing:
            raise SpecError(
                f"disturbances: missing {missing}; the controller observes {list(self.conditions)}"
                f" and the plant's states are {list(states)}"
            )

    def __call__(
        self, frame: pd.DataFrame, t: int, states: Mapping[str, float], row: Mapping[str, float]
    ) -> dict[str, float]:
        obs: dict[str, float] = {}
        if self.function is not None:
            forecast = frame.iloc[t : t + self.forecast_steps]
            history = frame.iloc[max(0, t - self.history_steps) : t]
            obs.update(
                {
                    k: float(v)
                    for k, v in self.function(
                        forecast=forecast, history=history, states=dict(states), **self.parameters
                    ).items()
                }
            )
        for c in self.conditions:
            if c in obs:
                continue
            if c in states:
                obs[c] = float(states[c])
            elif c in row:
                obs[c] = float(row[c])
            else:
                raise SpecError(
                    f"observation: no value for condition {c!r} at step {t} (not a state, not"
                    " a disturbance, not returned by the observation function)"
                )
        return obs

    def batch(self, frame: pd.DataFrame) -> dict[str, np.ndarray]:
        """Every step's observation at once (only when :attr:`batchable`)."""
        return {c: frame[c].to_numpy(dtype=float) for c in self.conditions if c in frame.columns}


def _as_frame(disturbances: pd.DataFrame | xr.Dataset | Mapping[str, Any]) -> pd.DataFrame:
    if isinstance(disturbances, pd.DataFrame):
        return disturbances
    if isinstance(disturbances, xr.Dataset):
        return disturbances.to_dataframe()
    return pd.DataFrame(dict(disturbances))


def _select_period(frame: pd.DataFrame, period: tuple[str, str] | slice | None) -> pd.DataFrame:
    if period is None:
        return frame
    if isinstance(period, slice):
        sl = period
    else:
        try:
            start, end = (pd.Timestamp(p) for p in period)
        except (ValueError, TypeError) as exc:
            raise SpecError(
                f"--period: expected dates START:END (e.g. 2021-03-01:2021-03-14), got"
                f" {period!r} ({exc})"
            ) from None
        if end < start:
            raise SpecError(f"--period: the end {period[1]!r} is before the start {period[0]!r}")
        sl = slice(period[0], period[1])
    selected = frame.loc[sl]
    if len(frame) and not isinstance(period, slice):
        first, last = pd.Timestamp(frame.index[0]), pd.Timestamp(frame.index[-1])
        begin, end = pd.Timestamp(period[0]), pd.Timestamp(period[1])
        if first.tz is not None:  # weather indexes carry the file's standard time zone
            begin, end = begin.tz_localize(first.tz), end.tz_localize(first.tz)
        if len(selected) == 0 or begin.normalize() < first.normalize() or end > last:
            raise SpecError(
                f"--period: {period!r} is outside the weather data, which covers"
                f" {first.date()} to {last.date()}"
            )
    return selected


def _diagnostics(controller: Any, n: int) -> np.ndarray | None:
    """Where the controller's last step clipped a condition (from its declared diagnostics)."""
    diag = getattr(controller, "diagnostics", None)
    if not diag or "clipped" not in diag:
        return None
    return np.broadcast_to(np.asarray(diag["clipped"], dtype=bool).ravel(), (n,)).copy()


def simulate(
    plant: Plant | Problem,
    controller: Controller,
    disturbances: pd.DataFrame | xr.Dataset | Mapping[str, Any],
    *,
    period: tuple[str, str] | slice | None = None,
    observe: ObservationBuilder | None = None,
    initial_state: Mapping[str, float] | None = None,
    mode: str = "auto",
    name: str | None = None,
    kpis: Mapping[str, str] | None = None,
    energy: Mapping[str, str] | None = None,
    hours: tuple[int, int] | None = None,
    weekdays_only: bool = False,
    savings_kpi: str | None = None,
) -> xr.Dataset:
    """Simulate ``controller`` driving ``plant`` over the disturbances.

    Parameters
    ----------
    plant : Plant or Problem
        The plant (:mod:`lookupmpc.plant`); a :class:`Problem` is wrapped as a stateless
        :class:`~lookupmpc.plant.ModelPlant` of its model.
    controller : Controller
        Anything with ``step(observation) -> controls`` (and optionally ``reset()`` and
        ``diagnostics``).
    disturbances : DataFrame, Dataset or mapping
        Time series of the plant's disturbances, indexed by time (one row per control step).
    period : (start, end) or slice, optional
        Sub-period to simulate, e.g. ``("2021-03-01", "2021-03-14")`` (inclusive days).
    observe : ObservationBuilder, optional
        What the controller sees; default: the plant's states and the current disturbances,
        for the conditions of the plant model (a problem's dims).
    initial_state : mapping, optional
        The plant's initial states (for :meth:`Plant.reset`).
    mode : {"auto", "batch", "loop"}
        ``"batch"`` asks the controller once for all steps (stateless plants with the default
        observation only); ``"loop"`` steps one control step at a time, as a building
        automation system would; ``"auto"`` picks batch where allowed.
    name : str, optional
        Controller label stored in the result (default: the controller's ``name``).
    kpis : mapping of str to str, optional
        KPI name -> plant output, stored in the result's ``kpis`` attr for
        :mod:`lookupmpc.metrics` (``energy`` is an older name of it).
    hours, weekdays_only, savings_kpi
        Defaults of the KPIs of this result (stored as attrs).

    Returns
    -------
    xarray.Dataset
        Over ``time``: the disturbances, the observed conditions that are not disturbances
        (states, parametrized forecasts), the controls and every plant output, with units and
        long names; ``clipped`` where a lookup controller clipped its conditions; attrs
        ``controller``, ``controller_seconds`` [s], ``mode``, ``kpis`` (JSON) and the KPI
        defaults.

    Raises
    ------
    SpecError
        If the disturbances lack a condition, the period is outside them, or a stateful plant
        is asked to run as one batch.
    """
    if isinstance(plant, Problem):
        problem = plant
        plant = ModelPlant(problem.model, inputs=problem.dims, units=problem.units)
        _label_plant(plant, problem)
    if observe is None:
        dims = getattr(plant, "inputs", None)
        observe = ObservationBuilder(dims if dims is not None else ())
    frame = _select_period(_as_frame(disturbances), period)
    if len(frame) == 0:
        raise SpecError("disturbances: no time steps in the chosen period")
    stateless = bool(getattr(plant, "stateless", False))
    if mode == "auto":
        mode = (
            "batch"
            if stateless and observe.batchable and hasattr(plant, "evaluate_batch")
            else "loop"
        )
    if mode not in ("batch", "loop"):
        raise ValueError(f"mode: expected 'auto', 'batch' or 'loop', got {mode!r}")
    if mode == "batch" and not (stateless and observe.batchable):
        raise SpecError(
            "mode: 'batch' needs a stateless plant and the default observation; this plant has"
            f" states {list(plant.states)}"
        )
    observe.check(frame, plant.states)
    reset = getattr(controller, "reset", None)
    if callable(reset):
        reset()
    columns = [str(c) for c in frame.columns]
    seconds = 0.0
    clipped: np.ndarray | None = None
    extra: dict[str, np.ndarray] = {}
    n = len(frame)
    if mode == "batch":
        obs = observe.batch(frame)
        t0 = time.perf_counter()
        raw = controller.step(obs)
        seconds = time.perf_counter() - t0
        controls = {
            k: np.broadcast_to(np.asarray(v, dtype=float), n).copy() for k, v in raw.items()
        }
        clipped = _diagnostics(controller, n)
        outputs = plant.evaluate_batch(  # type: ignore[attr-defined]
            {c: frame[c].to_numpy(dtype=float) for c in columns}, controls
        )
    else:
        # A plant with a clock of its own (a co-simulation) is told which steps to run.
        set_period = getattr(plant, "set_period", None)
        if callable(set_period):
            set_period(frame.index)
        states = plant.reset(initial_state)
        rows = frame.to_dict(orient="records")
        steps: list[dict[str, float]] = []
        outs: list[dict[str, float]] = []
        observed: list[dict[str, float]] = []
        flags: list[bool] = []
        has_flags = True
        for t, row in enumerate(rows):
            ob = observe(frame, t, states, row)
            t0 = time.perf_counter()
            u = controller.step(ob)
            seconds += time.perf_counter() - t0
            u = {k: float(np.asarray(v, dtype=float).reshape(())) for k, v in u.items()}
            flag = _diagnostics(controller, 1)
            if flag is None:
                has_flags = False
            else:
                flags.append(bool(flag[0]))
            y = plant.step(u, row)
            states = {s: y[s] for s in plant.states}
            steps.append(u)
            outs.append(y)
            observed.append(ob)
        controls = {k: np.array([s[k] for s in steps]) for k in steps[0]}
        # A state's value in the result is what the controller observed at the start of the
        # step; its value at the end is the plant output it comes from.
        outputs = {k: np.array([o[k] for o in outs]) for k in outs[0] if k not in plant.states}
        for c in observe.conditions:
            if c not in columns:
                extra[c] = np.array([o[c] for o in observed])
        if has_flags and flags:
            clipped = np.array(flags)
    close = getattr(plant, "close", None)
    if callable(close):
        close()
    return _dataset(
        frame,
        columns,
        controls,
        outputs,
        extra,
        clipped,
        plant,
        controller,
        seconds,
        mode,
        name,
        dict(kpis if kpis is not None else (energy or {})),
        hours,
        weekdays_only,
        savings_kpi,
    )


def _dataset(
    frame: pd.DataFrame,
    columns: list[str],
    controls: dict[str, np.ndarray],
    outputs: dict[str, np.ndarray],
    extra: dict[str, np.ndarray],
    clipped: np.ndarray | None,
    plant: Any,
    controller: Any,
    seconds: float,
    mode: str,
    name: str | None,
    kpi_map: dict[str, str],
    hours: tuple[int, int] | None,
    weekdays_only: bool,
    savings_kpi: str | None,
) -> xr.Dataset:
    units = dict(plant.outputs)
    attrs_of = {
        **dict(getattr(plant, "control_attrs", {}) or {}),
        **dict(getattr(controller, "control_attrs", {}) or {}),
    }
    time_index = pd.DatetimeIndex(frame.index)
    tz = ""
    if time_index.tz is not None:
        # NetCDF has no time zones: keep local standard time and say so in the attrs.
        tz = str(time_index.tz)
        time_index = time_index.tz_localize(None)
    data: dict[str, Any] = {}
    condition_attrs = dict(getattr(plant, "condition_attrs", {}) or {})
    for c in columns:
        a = condition_attrs.get(c, {"long_name": c, "units": ""})
        data[c] = ("time", frame[c].to_numpy(dtype=float), a)
    for c, v in extra.items():
        data[c] = ("time", v, condition_attrs.get(c, {"long_name": c, "units": ""}))
    for u, v in controls.items():
        data[u] = ("time", v, attrs_of.get(u, {"long_name": u, "units": ""}))
    for o, v in outputs.items():
        if o in data:
            continue
        data[o] = ("time", np.asarray(v, dtype=float), {"long_name": o, "units": units.get(o, "")})
    if clipped is not None:
        data["clipped"] = (
            "time",
            clipped.astype(np.int8),
            {"long_name": "Conditions outside the lookup table's grid (clipped)", "units": "1"},
        )
    missing = [v for v in kpi_map.values() if v not in data]
    if missing:
        raise SpecError(
            f"simulation.kpis: {missing} are not outputs of the plant; it has {sorted(outputs)}"
        )
    label = name or getattr(controller, "name", type(controller).__name__)
    attrs: dict[str, Any] = {
        "controller": label,
        "controller_seconds": seconds,
        "mode": mode,
        "plant": repr(plant),
        "kpis": json.dumps(kpi_map),
        "kpi_hours": json.dumps(None if hours is None else list(hours)),
        "kpi_weekdays_only": int(bool(weekdays_only)),
    }
    if savings_kpi is not None:
        attrs["savings_kpi"] = savings_kpi
    return xr.Dataset(
        data,
        coords={"time": ("time", time_index, {"long_name": "Start of the step", "timezone": tz})},
        attrs=attrs,
    )


def _label_plant(plant: Any, problem: Problem) -> None:
    """Give a plant the problem's units and long names of conditions and controls."""
    if not hasattr(plant, "condition_attrs"):
        try:
            plant.condition_attrs = {
                c.name: {"long_name": c.long_name or c.name, "units": c.units}
                for c in problem.conditions
            }
        except AttributeError:  # a plant class with __slots__: no labels
            return
    if not hasattr(plant, "control_attrs"):
        plant.control_attrs = {
            u.name: {"long_name": u.long_name or u.name, "units": u.units} for u in problem.controls
        }


def simulate_problem(
    problem: Problem,
    controller: str | Controller,
    table: LookupTable | None = None,
    *,
    period: tuple[str, str] | slice | None = None,
    disturbances: pd.DataFrame | None = None,
    name: str | None = None,
) -> xr.Dataset:
    """Closed-loop simulation of a problem from its spec's ``[simulation]`` section.

    Parameters
    ----------
    problem : Problem
        A problem whose :attr:`~lookupmpc.Problem.simulation` is set.
    controller : {"lookup", "baseline", "mpc"} or Controller
        Which controller (``lookup`` needs ``table``), or a controller object.
    table : LookupTable, optional
        The solved table, for ``lookup``.
    period : (start, end), optional
        Default: the spec's ``simulation.period``, else all of the disturbances.
    disturbances : DataFrame, optional
        Default: loaded from the spec's weather (and ``simulation.disturbances``).
    name : str, optional
        Label of the result (default: the controller kind).

    Returns
    -------
    xarray.Dataset
        As :func:`simulate`, with the spec's KPI outputs and hours.
    """
    sim = problem.simulation
    if sim is None:
        raise SpecError(
            f"simulation: the problem {problem.name!r} has no [simulation] section; add one to"
            " the spec (see the guide, 'Closed-loop simulation')"
        )
    if disturbances is None:
        disturbances = sim.load_disturbances(problem.base_dir)
    ctrl = sim.controller(controller, problem, table) if isinstance(controller, str) else controller
    plant = sim.build_plant(problem)
    _label_plant(plant, problem)
    label = name or (controller if isinstance(controller, str) else None)
    result = simulate(
        plant,
        ctrl,
        disturbances,
        period=period if period is not None else sim.period,
        observe=sim.observation_builder(problem),
        initial_state=sim.initial_state or None,
        name=label,
        kpis=sim.kpis,
        hours=sim.hours,
        weekdays_only=sim.weekdays_only,
        savings_kpi=sim.savings_kpi,
    )
    result.attrs["problem"] = problem.name
    return result
