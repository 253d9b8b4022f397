"""The slab case's closed-loop comparison (dissertation Tables 6-7), with EnergyPlus as plant.

Controllers, all on :func:`lookupmpc.cases.slab.closed_loop` (EnergyPlus co-simulation with the
true San Francisco TMY3 weather, decisions at 21:00):

* ``basecase1``, ``basecase2``: the fixed rules of :class:`~lookupmpc.cases.slab.Basecase1`
  and :class:`~lookupmpc.cases.slab.Basecase2`;
* ``lookup``: the solved table (multilinear interpolation, clipped to the grid);
* ``mpc1``: online MPC on the same 6 parametrized conditions (the table's model at the
  observed, not interpolated, conditions);
* ``full_charge``, ``no_charge``: references (10 h from 21:00 every night; never);
* ``mpc2``: online MPC with the true hourly weather (the TMY3 file itself from the decision
  day on; the initial states still from the initialization day);
* ``mpc3``: online MPC with the true hourly weather whose initial state comes from a 7-day
  history instead of the initialization day (dissertation section 5.2.1: "a 7-day
  initialization horizon with historical weather and control values"): every evaluation runs
  EnergyPlus from 7 days before the decision with the TMY3 weather and the charges the
  controller itself applied on the previous nights (:class:`Mpc3`, :func:`mpc3_problem`).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ModelError, SpecError
from . import slab

__all__ = [
    "DISSERTATION",
    "HISTORY_DAYS",
    "JANUARY_1",
    "Mpc3",
    "mpc2_problem",
    "mpc3_problem",
    "occupied_day",
    "run_study",
    "state_miss",
]

#: Mean summer occupied PPD of the East zone [%], dissertation Tables 6-7.
DISSERTATION = {"basecase1": 11.71, "basecase2": 11.12, "lookup": 10.84, "mpc1": 10.33,
                "mpc2": 10.26, "mpc3": 10.24}  # fmt: skip
#: A solved table is looked for here when none is given (``lookupmpc study slab-summer``).
TABLE_ENV = "LOOKUPMPC_SLAB_TABLE"
#: MPC3's history: days simulated before the decision's 21:00 (dissertation section 5.2.1).
HISTORY_DAYS = 7
#: Weekday of 1 January in the IDF's calendar (its RunPeriod), which the co-simulation plant
#: and MPC3's model keep; the East zone is occupied Monday to Friday (``BLDG SCH 1``).
JANUARY_1 = "Tuesday"
_WEEK = ("Sunday", "Monday", "Tuesday", "Wednesday", "Thursday", "Friday", "Saturday")


def occupied_day(day: int) -> bool:
    """True if day of year ``day`` is a weekday (occupied) in the IDF's calendar."""
    return 1 <= (_WEEK.index(JANUARY_1) + int(day) - 1) % 7 <= 5


def mpc2_problem(weather: str = slab.WEATHER) -> Any:
    """The slab problem with the true hourly weather: conditions are the states and the day.

    The run starts at 21:00 of ``day_of_year`` (the decision day) on the TMY3 file itself; the
    initialization knobs depend on the day too (``depends_on``: the day's sun).
    """
    import dataclasses

    from ..models import model_from_spec
    from ..problem import Condition

    spec = slab.model_spec(weather=weather)
    for key in ("weather_inputs", "weather_base"):
        spec.pop(key)
    spec.update(weather=weather, start="01-01 21:00", start_day="day_of_year")
    spec["initialization"] = dict(spec["initialization"], depends_on=["day_of_year"])
    base = slab.problem(axes=slab.grid_axes(2))
    conditions = (
        base.conditions[0],
        base.conditions[1],
        Condition("day_of_year", (152.0, 273.0), "d", "Decision day (21:00), day of year"),
    )
    return dataclasses.replace(
        base, name="slab_mpc2", conditions=conditions, model=model_from_spec(spec)
    )


def mpc3_problem(
    history: Sequence[tuple[float, float, float]],
    decision_day: int,
    first_day: int | None = None,
    weather: str = slab.WEATHER,
    days: int = HISTORY_DAYS,
) -> Any:
    """MPC3's problem for one night: the true weather and the closed loop's own history.

    The model has no initialization period: EnergyPlus runs from 00:00 of the day ``days``
    before the decision (or of ``first_day``, the closed loop's first day, if that is later:
    before it the plant itself has only its warm-up) with the TMY3 file and the IDF's own
    calendar, as the co-simulation plant does, and replays the charges applied on the previous
    nights; the candidate charge starts at the decision's 21:00 and the objective is the mean
    occupied PPD of the next occupied day (dissertation section 5.2.1: the next day, as for
    MPC1 and MPC2). MPC1 and MPC2 always see a weekday (their calendar is fixed); MPC3's model
    keeps the true calendar for its history, so before a weekend its objective is Monday's
    and the candidate charge is applied every night until then (tonight's is the decision;
    the next nights decide again). The history is part of the model, so the problem is built
    anew every night (:class:`Mpc3`).

    Parameters
    ----------
    history : sequence of (day, start, length)
        The charges applied so far: decision day of year (21:00), start after 21:00 [h] and
        length [h]; those outside the simulated days are left out.
    decision_day : int
        Day of year of the decision (21:00). [d]
    first_day : int, optional
        First day of the closed loop (default: ``days`` before the decision). [d]
    weather : str
        The true weather (EPW, ``"bundled:NAME"``).
    days : int
        History length. [d]

    Returns
    -------
    Problem
        One condition, ``day_of_year`` (the decision day, the model's ``start_day`` is derived
        from it); outputs ``temp_floor_decision`` and ``temp_zone_decision``, the model's East
        floor and air temperatures at the decision (end of the last timestep before 21:00)
        [°C], besides the MPC outputs.
    """
    import dataclasses

    from ..models import model_from_spec
    from ..problem import Condition

    decision_day = int(decision_day)
    first = decision_day - days if first_day is None else max(decision_day - days, int(first_day))
    n = decision_day - first
    if n < 0:
        raise SpecError(
            f"mpc3_problem.first_day: {first_day!r} is after the decision day {decision_day}"
        )
    t_d = 24.0 * n  # the decision, in hours after 21:00 of the first simulated day
    acts: list[dict[str, Any]] = []
    for day, start, length in history:
        a = 24.0 * (float(day) - first) + float(start)
        if length > 0 and a < t_d and a + length > -21.0:  # overlaps the simulated history
            acts += _window(a, float(length))
    ahead = 1  # days from the decision to the objective day, the next occupied one
    while not occupied_day(decision_day + ahead) and ahead < 7:
        ahead += 1
    for k in range(ahead):  # the candidate charge, every night until the objective day
        acts += _window(f"{t_d + 24.0 * k:g} + start", "length")
    acts.append({"actuator": list(slab.AVAILABILITY), "value": 0.0})  # off outside the windows
    outputs = slab.ppd_outputs(t_d + 3.0 + 24.0 * (ahead - 1), 24.0)
    for name, var in (
        ("temp_floor_decision", slab.EAST_FLOOR),
        ("temp_zone_decision", slab.EAST_AIR),
    ):
        outputs[name] = {"variable": var, "reduce": "last", "start": t_d - 0.17, "length": 0.17,
                         "units": "degC"}  # fmt: skip
    spec = {
        "type": "energyplus",
        "idf": slab.IDF,
        "weather": weather,
        "start": "01-01 21:00",
        "start_day": f"day_of_year - {n}",
        "horizon": t_d + 27.0 + 24.0 * (ahead - 1),
        "isolate": False,
        "timeout": 600.0,
        "actuators": acts,
        "outputs": outputs,
    }
    base = slab.problem(axes=slab.grid_axes(2))
    cond = Condition(
        "day_of_year", (float(decision_day),), "d", "Decision day (21:00), day of year"
    )
    return dataclasses.replace(
        base, name="slab_mpc3", conditions=(cond,), model=model_from_spec(spec),
        parametrization=None,
        outputs=("ppd_max", "temp_air_occupied", "temp_floor_decision", "temp_zone_decision"),
    )  # fmt: skip


def _window(start: float | str, length: float | str) -> list[dict[str, Any]]:
    """A charge window (the radiant floors forced on) without a value outside it."""
    acts = slab.charge_actuators()
    for a in acts:
        a.pop("otherwise", None)
        a.update(start=start, length=length)
    return acts


class Mpc3:
    """MPC3: online MPC on the true weather, initial state from the closed loop's own history.

    Every night it builds :func:`mpc3_problem` from the charges it applied on the previous
    nights (recorded in :attr:`history` as they are returned, clipped to the controls'
    bounds as the plant applies them), optimizes the next day's PPD, and records the night.
    The closed loop is taken to start at 00:00 of the first decision's day (as
    :func:`lookupmpc.cases.slab.closed_loop` does) unless ``first_day`` is given.

    Attributes
    ----------
    history : list of (day, start, length)
        Applied charges: decision day of year, start after 21:00 [h], length [h].
    nights : list of dict
        Per night: ``day``, ``start``, ``length``, ``ppd`` (predicted [%]),
        ``temp_floor_decision`` and ``temp_zone_decision`` (the model's states at 21:00 [°C]),
        ``nfev``, ``seconds``.
    """

    name = "mpc3"

    def __init__(
        self, weather: str = slab.WEATHER, days: int = HISTORY_DAYS, first_day: int | None = None
    ) -> None:
        self.weather, self.days, self.first_day = weather, int(days), first_day
        self.history: list[tuple[int, float, float]] = []
        self.nights: list[dict[str, float]] = []
        self.diagnostics: dict[str, Any] = {}
        self.problem: Any = None  # the last night's

    def step(self, observation: Mapping[str, Any]) -> dict[str, float]:
        from ..control import OnlineMPC

        day = round(float(observation["day_of_year"])) - 1  # the decision day
        if self.first_day is None:
            self.first_day = day
        t = time.perf_counter()
        self.problem = mpc3_problem(self.history, day, self.first_day, self.weather, self.days)
        try:
            mpc = OnlineMPC(self.problem, name=self.name)
            out = mpc.step({"day_of_year": float(day)})
            res = mpc.last_result
        finally:
            self.problem.model.close()
        start, length = float(out["start"]), float(out["length"])
        if not (math.isfinite(start) and math.isfinite(length)):
            raise ModelError(
                f"mpc3: no optimum for the night of day {day}: {res.message[0] if res else ''}"
            )
        start, length = (float(np.clip(v, 0.0, 10.0)) for v in (start, length))
        self.history.append((day, start, length))
        night = {"day": float(day), "start": start, "length": length,
                 "ppd": float(res.fun[0]), "nfev": float(res.nfev[0]),
                 "seconds": time.perf_counter() - t}  # fmt: skip
        for key in ("temp_floor_decision", "temp_zone_decision"):
            night[key] = float(res.outputs[key][0])
        self.nights.append(night)
        self.diagnostics = dict(night)
        return {"start": start, "length": length}

    def reset(self) -> None:
        """Forget the history (a new closed loop)."""
        self.history, self.nights, self.diagnostics = [], [], {}


def _table(table: Any) -> Any:
    from ..table import LookupTable, open_table

    if isinstance(table, LookupTable):
        return table
    if table is not None:
        return open_table(table)
    path = Path(os.environ.get(TABLE_ENV, "slab.nc"))
    if path.is_file():
        return open_table(path)
    # no solved table: a reduced grid (2 values per dimension) solved here
    return slab.solve_table(slab.problem(axes=slab.grid_axes(2)), executor=2, progress=False)


def run_study(
    table: Any = None,
    period: tuple[str, str] = ("07-01", "07-14"),
    mpc_period: tuple[str, str] | None = None,
    weather: str | None = None,
    controllers: tuple[str, ...] = ("basecase1", "basecase2", "lookup", "mpc1", "mpc2", "mpc3"),
) -> dict[str, Any]:
    """Closed-loop comparison of the slab controllers over a summer period.

    Parameters
    ----------
    table : LookupTable or path, optional
        The solved table (default: ``$LOOKUPMPC_SLAB_TABLE`` or ``slab.nc`` if it exists, else a
        reduced 2-per-dimension grid solved here).
    period : (str, str)
        Days of the comparison (``"MM-DD"``); the dissertation's is the summer.
    mpc_period : (str, str), optional
        Days of the online-MPC runs (default ``period``).
    weather : str, optional
        EPW of the plant (default the San Francisco TMY3).
    controllers : tuple of str
        Which of basecase1, basecase2, lookup, mpc1, mpc2, mpc3 to run; also ``full_charge``
        (21:00 + 10 h every night) and ``no_charge``, references outside the dissertation.

    Returns
    -------
    dict
        ``rows``: per controller the KPIs of :func:`slab.kpis` (``mean_ppd`` [%], ...) and the
        dissertation's value; ``captured``: share of the possible improvement (basecase1 minus
        MPC3, the dissertation's reference, or minus the best of MPC1 and MPC2 when MPC3 is not
        run) captured by each controller [%]; ``units``; ``table``: grid facts.
    """
    from ..control import LookupController, OnlineMPC

    weather = weather or slab.WEATHER
    mpc_period = mpc_period or period
    makers: dict[str, Any] = {
        "basecase1": lambda: slab.Basecase1(),
        "basecase2": lambda: slab.Basecase2(),
        "full_charge": lambda: slab.ConstantController(0.0, 10.0, "full_charge"),
        "no_charge": lambda: slab.ConstantController(0.0, 0.0, "no_charge"),
        "lookup": lambda: LookupController(_table(table) if tab is None else tab),
        "mpc1": lambda: OnlineMPC(slab.problem(axes=slab.grid_axes(2)), name="mpc1"),
        "mpc2": lambda: _Mpc2(OnlineMPC(mpc2_problem(weather), name="mpc2")),
        "mpc3": lambda: Mpc3(weather),
    }
    unknown = [c for c in controllers if c not in makers]
    if unknown:
        raise SpecError(f"controllers: unknown {unknown}; expected some of {sorted(makers)}")
    tab: Any = _table(table) if "lookup" in controllers else None
    rows: dict[str, dict[str, Any]] = {}
    for name in controllers:
        ctrl = makers[name]()
        per = mpc_period if name.startswith("mpc") else period
        t = time.perf_counter()
        res = slab.closed_loop(ctrl, period=per, weather=weather)
        k = dict(res["kpis"])
        k.update(period=f"{per[0]}..{per[1]}", seconds=time.perf_counter() - t,
                 dissertation_mean_ppd=DISSERTATION.get(name))  # fmt: skip
        if isinstance(ctrl, Mpc3):
            k.update(state_miss(ctrl, res["decisions"]))
        problem = getattr(getattr(ctrl, "mpc", ctrl), "problem", None)
        if problem is not None:
            problem.model.close()
        rows[name] = k
    captured: dict[str, float] = {}
    base = rows.get("basecase1", {}).get("mean_ppd")
    # the dissertation's reference is MPC3; without it the best online MPC run
    best = [rows[m]["mean_ppd"] for m in (("mpc3",) if "mpc3" in rows else ("mpc1", "mpc2"))
            if m in rows]  # fmt: skip
    if base is not None and best and all(r["period"] == rows["basecase1"]["period"]
                                         for r in rows.values()):  # fmt: skip
        gap = base - min(best)
        for name, r in rows.items():
            captured[name] = 100.0 * (base - r["mean_ppd"]) / gap if gap > 0 else math.nan
    out: dict[str, Any] = {
        "rows": [{"controller": n, **r} for n, r in rows.items()],
        "captured_percent": captured,
        "units": {"mean_ppd": "%", "max_ppd": "%", "hours_above_10": "h", "seconds": "s",
                  "mean_length_h": "h", "mean_start_h": "h", "state_miss_floor": "K",
                  "state_miss_zone": "K"},
    }  # fmt: skip
    if tab is not None:
        out["table"] = {
            "shape": list(tab.shape),
            "distinct_points": int(tab.dataset.attrs.get("distinct_points", np.prod(tab.shape))),
        }
    return out


def state_miss(ctrl: Mpc3, decisions: Any) -> dict[str, float]:
    """How far MPC3's model was from the plant at the decisions: the largest absolute
    difference over the nights of the East floor (``state_miss_floor``) and air
    (``state_miss_zone``) temperatures at 21:00 [K]."""
    floor = np.array([n["temp_floor_decision"] for n in ctrl.nights])
    zone = np.array([n["temp_zone_decision"] for n in ctrl.nights])
    plant_floor = decisions["temp_floor"].to_numpy(dtype=float)
    plant_zone = plant_floor + decisions["dtemp_zone"].to_numpy(dtype=float)
    return {
        "state_miss_floor": float(np.max(np.abs(floor - plant_floor))),
        "state_miss_zone": float(np.max(np.abs(zone - plant_zone))),
    }


class _Mpc2:
    """MPC2's observation: the states and the decision day (the weather is the true file)."""

    def __init__(self, mpc: Any) -> None:
        self.mpc = mpc
        self.problem = mpc.problem
        self.name = "mpc2"
        self.diagnostics: dict[str, Any] = {}

    def step(self, observation: Mapping[str, Any]) -> dict[str, Any]:
        obs = {
            "temp_floor": observation["temp_floor"],
            "dtemp_zone": observation["dtemp_zone"],
            "day_of_year": float(observation["day_of_year"]) - 1.0,  # the decision day
        }
        return dict(self.mpc.step(obs))

    def reset(self) -> None:
        self.mpc.reset()
