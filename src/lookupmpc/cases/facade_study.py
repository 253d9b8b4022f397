"""The facade case's annual closed-loop study (dissertation section 4.1.5, tables 3 and 4).

San Francisco TMY3 year, a vertical south window, a weekly internal-gains schedule, occupied
hours 8-18. Three controllers: the rule-based baseline, the lookup table and online MPC (with
the optimization model, ``M`` large), all driving the "real" plant (``M = 0``). Online MPC runs
over the full year, batched, and over the dissertation's three periods.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

from ..control import Controller, LookupController, OnlineMPC, RuleController
from ..runner import solve
from ..simulate import compare, simulate_problem
from ..table import LookupTable
from . import facade

__all__ = [
    "PERIODS",
    "FacadeStudy",
    "annual_disturbances",
    "grid_spacing_study",
    "internal_gains_schedule",
    "run_study",
]

#: The dissertation's online-MPC periods (inclusive days of the TMY year).
PERIODS: dict[str, tuple[str, str]] = {
    "mar": ("2021-03-01", "2021-03-14"),
    "jun": ("2021-06-09", "2021-06-23"),
    "dec": ("2021-12-17", "2021-12-31"),
}

#: Occupied hours of the KPIs, ``8 <= hour < 18`` (section 4.1.5).
OCCUPIED_HOURS = (8, 18)

#: Count the KPIs' occupied hours on Monday-Friday only (the calibration's choice, see
#: docs/results-facade.md and benchmarks/calibrate_facade.py).
WEEKDAYS_ONLY = False

#: Sky-diffuse model of the window irradiance (pvlib ``"isotropic"`` or ``"perez"``) and the
#: factor applied to both components (the calibration's choices, docs/results-facade.md).
SKY_MODEL = "isotropic"
SOLAR_SCALE = 0.969

#: ASHRAE incidence-angle coefficient ``b0`` of the glazing
#: (:func:`lookupmpc.weather.glazing_transmitted`): the beam and diffuse irradiance of the
#: disturbances are weighted by the glazing's transmission relative to normal incidence,
#: to which the SHGC of eq. 10 and the daylight coefficients of eq. 11 refer; 0 = none.
IAM_B0 = 0.025

# Weekly schedule of people + plug gains [W/m² floor] by hour of day (Figure 16's values are
# lost): an office occupied on weekdays with a lunch dip, lightly used on Saturday mornings,
# and 2 W/m² of standby plug load otherwise; its weekday peak (6.75 W/m²) is calibrated to the
# dissertation's figures by `.venv/bin/python benchmarks/calibrate_facade.py`
# (docs/results-facade.md).
_WEEKDAY = [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 3.41, 5.79, 6.75, 6.75, 6.75, 4.84, 6.75, 6.75,
            6.75, 5.79, 4.38, 2.96, 2.46, 2.0, 2.0, 2.0, 2.0]  # fmt: skip
_SATURDAY = [2.0] * 8 + [3.41, 3.41, 3.41, 3.41, 2.96, 2.96] + [2.0] * 10
_SUNDAY = [2] * 24


#: Day of the week on which the gains schedule's year begins (0 = Monday), or ``None`` for the
#: calendar of the weather's index (2021: Friday). A TMY year has no weekdays of its own; a
#: TRNSYS weekly schedule starts at the simulation's first hour. 6: the year starts on a
#: Sunday, the first day of a US week (the calibration's choice, docs/results-facade.md).
SCHEDULE_START_WEEKDAY: int | None = 6


def internal_gains_schedule(
    index: pd.DatetimeIndex, start_weekday: int | None = SCHEDULE_START_WEEKDAY
) -> np.ndarray:
    """People + plug gains of the weekly schedule at each hour of ``index``. [W/m² floor]

    ``start_weekday`` (0 = Monday) is the schedule's day of January 1st; ``None`` takes the
    day of the week from the calendar of ``index``.
    """
    table = np.array([_WEEKDAY] * 5 + [_SATURDAY, _SUNDAY], dtype=float)  # (day of week, hour)
    if start_weekday is None:
        day = np.asarray(index.day_of_week)
    else:
        day = (np.asarray(index.day_of_year) - 1 + int(start_weekday)) % 7
    return table[day, np.asarray(index.hour)]


def annual_disturbances(
    weather: str = "san_francisco",
    surface_azimuth: float = 180.0,
    sky_model: str = SKY_MODEL,
    solar_scale: float = SOLAR_SCALE,
    iam_b0: float = IAM_B0,
) -> pd.DataFrame:
    """Hourly facade disturbances of a TMY year.

    Parameters
    ----------
    weather : str
        Bundled weather name, or an EPW, TMY2 or TMY3 CSV path
        (:func:`lookupmpc.weather.read_weather`).
    surface_azimuth : float
        Window azimuth from north, clockwise (180 = south). [°]
    sky_model : str
        pvlib sky-diffuse model, see :func:`lookupmpc.weather.solar_on_surface`.
    solar_scale : float
        Factor on both irradiance components on the window. [-]
    iam_b0 : float
        ASHRAE incidence-angle coefficient of the glazing, see
        :func:`lookupmpc.weather.glazing_transmitted` (0: irradiance incident on the
        glass). [-]

    Returns
    -------
    DataFrame
        Indexed by the start of each hour (local standard time) with ``temp_air`` [°C],
        ``direct_solar`` and ``diffuse_solar`` on a vertical window [W/m²] (pvlib,
        ``sky_model``, weighted by the glazing's incidence-angle modifier ``iam_b0``, times
        ``solar_scale``) and ``internal_gains`` [W/m² floor].
    """
    from ..weather import Weather, facade_disturbances, read_weather

    w = weather if isinstance(weather, Weather) else read_weather(weather)
    frame = facade_disturbances(w, surface_azimuth=surface_azimuth, model=sky_model, iam_b0=iam_b0)
    frame = frame[["temp_air", "direct_solar", "diffuse_solar"]].copy()
    frame[["direct_solar", "diffuse_solar"]] *= solar_scale
    frame["internal_gains"] = internal_gains_schedule(pd.DatetimeIndex(frame.index))
    return frame


@dataclass
class FacadeStudy:
    """Results of :func:`run_study`."""

    table: LookupTable
    results: dict[str, xr.Dataset]
    annual: pd.DataFrame
    periods: dict[str, pd.DataFrame]
    six_weeks: pd.DataFrame
    seconds: dict[str, float]


def _six_weeks(results: dict[str, xr.Dataset]) -> dict[str, xr.Dataset]:
    sel = {}
    for name, ds in results.items():
        parts = [ds.sel(time=slice(*p)) for p in PERIODS.values()]
        sel[name] = xr.concat(parts, dim="time").assign_attrs(ds.attrs)
    return sel


def run_study(table: LookupTable | None = None, weather: str = "san_francisco") -> FacadeStudy:
    """Baseline, lookup and online MPC over the full year and the three periods.

    Parameters
    ----------
    table : LookupTable, optional
        The facade table (solved with :func:`lookupmpc.solve` if not given).
    weather : str
        Bundled weather name, or an EPW, TMY2 or TMY3 CSV path
        (:func:`lookupmpc.weather.read_weather`).
    """
    seconds: dict[str, float] = {}
    optimization = facade.problem()
    if table is None:
        t0 = time.perf_counter()
        table = solve(optimization)
        seconds["solve"] = time.perf_counter() - t0
    disturbances = annual_disturbances(weather)
    controllers: dict[str, Controller] = {
        "baseline": RuleController(facade.baseline_rule, name="baseline"),
        "lookup": LookupController(table),
        "mpc": OnlineMPC(optimization, name="mpc"),
    }
    results: dict[str, xr.Dataset] = {}
    for name, ctrl in controllers.items():
        t0 = time.perf_counter()
        results[name] = simulate_problem(optimization, ctrl, disturbances=disturbances, name=name)
        seconds[name] = time.perf_counter() - t0
    kw: dict[str, Any] = {"hours": OCCUPIED_HOURS, "weekdays_only": WEEKDAYS_ONLY}
    annual = compare(results, **kw)
    periods = {k: compare(results, period=p, **kw) for k, p in PERIODS.items()}
    six = compare(_six_weeks(results), **kw)
    return FacadeStudy(table, results, annual, periods, six, seconds)


def grid_spacing_study(
    spacings: Sequence[float] = (400.0, 200.0, 100.0),
    weather: str = "san_francisco",
    period: str = "six_weeks",
    gains_values: int = facade.GAINS_VALUES,
) -> list[dict[str, Any]]:
    """Table 4: solve the facade grid at several solar spacings and measure the capture.

    The solar axes run to 800 W/m² at spacing 400 and to 600 W/m² otherwise, as in Table 4.
    Savings and captured fraction are over the three periods (``period="six_weeks"``, as in
    the dissertation) or the full year (``period="year"``). ``gains_values`` is the number of
    values of the internal-gains axis: Table 2's 5 by default, or the 8 that Table 4's grid
    sizes imply (:data:`lookupmpc.cases.facade.GAINS_VALUES_TABLE4`: 1152 / 2048 / 6272
    points).

    Returns
    -------
    list of dict
        One per spacing: ``spacing`` [W/m²], ``points``, ``solve_seconds`` [s], ``savings``
        and ``captured`` (fractions), ``ener_tot`` of the lookup controller [kWh/m²] and
        ``clipped_hours`` (occupied hours of ``period`` whose conditions lay outside the
        grid).
    """
    optimization = facade.problem()
    disturbances = annual_disturbances(weather)
    base = simulate_problem(
        optimization,
        RuleController(facade.baseline_rule),
        disturbances=disturbances,
        name="baseline",
    )
    mpc = simulate_problem(
        optimization, OnlineMPC(optimization), disturbances=disturbances, name="mpc"
    )
    rows = []
    for spacing in spacings:
        solar_max = 800.0 if spacing >= 400 else 600.0
        problem = facade.problem(
            direct_step=spacing,
            diffuse_step=spacing,
            solar_max=solar_max,
            gains_values=gains_values,
        )
        t0 = time.perf_counter()
        table = solve(problem)
        solve_seconds = time.perf_counter() - t0
        controller = LookupController(table)
        lookup = simulate_problem(
            optimization, controller, disturbances=disturbances, name="lookup"
        )
        results = {"baseline": base, "lookup": lookup, "mpc": mpc}
        if period == "six_weeks":
            results = _six_weeks(results)
        elif period != "year":
            raise ValueError(f"period: expected 'six_weeks' or 'year', got {period!r}")
        cmp = compare(results, hours=OCCUPIED_HOURS, weekdays_only=WEEKDAYS_ONLY)
        # Clipped occupied hours of the evaluated period (the "clipped" flags of the result).
        clip_ds = results["lookup"]
        index = pd.DatetimeIndex(clip_ds["time"].values)
        occupied = (index.hour >= OCCUPIED_HOURS[0]) & (index.hour < OCCUPIED_HOURS[1])
        if WEEKDAYS_ONLY:
            occupied &= index.day_of_week < 5
        clipped = clip_ds["clipped"].values.astype(bool)
        rows.append(
            {
                "spacing": float(spacing),
                "points": int(problem.n_points),
                "solve_seconds": solve_seconds,
                "savings": float(cmp.loc["lookup", "savings"]),
                "captured": float(cmp.loc["lookup", "captured"]),
                "mpc_savings": float(cmp.loc["mpc", "savings"]),
                "ener_tot": float(cmp.loc["lookup", "ener_tot"]),
                "clipped_hours": int(np.sum(np.asarray(clipped) & occupied)),
            }
        )
    return rows


def disturbances(weather: Any, **options: Any) -> pd.DataFrame:
    """The facade's disturbances from a :class:`lookupmpc.weather.Weather` (the spec's hook).

    ``[simulation] disturbances = "lookupmpc.cases.facade_study:disturbances"`` of the facade
    spec; ``options`` are those of :func:`annual_disturbances` (``surface_azimuth``, ...).
    """
    return annual_disturbances(weather, **options)


def annual_summary(weather: str = "san_francisco") -> dict[str, Any]:
    """:func:`run_study` as plain data: the year, the six weeks and each period.

    Returns
    -------
    dict
        ``year``, ``six_weeks`` and ``periods`` (name -> table): controller -> KPIs
        (``ener_*`` [kWh/m²], ``savings`` and ``captured`` as fractions); ``seconds`` [s];
        ``units``.
    """
    import json as _json

    result = run_study(weather=weather)

    def rows(frame: pd.DataFrame) -> Any:
        return _json.loads(frame.to_json(orient="index"))

    return {
        "year": rows(result.annual),
        "six_weeks": rows(result.six_weeks),
        "periods": {k: rows(v) for k, v in result.periods.items()},
        "seconds": result.seconds,
        "units": result.annual.attrs.get("units", {}),
    }
