"""Calibrate the facade case's unknown parameters to all of the dissertation's published figures.

The dissertation's Table 1 (the parameter values of equations 8-19) and Figure 16 (the weekly
internal-gains schedule) are lost from the text. This script fits them, within documented
physical ranges for a small south perimeter office, to every figure the text does publish
(section 4.1.5, Tables 3 and 4), using lookupmpc's own optimizer
(:func:`lookupmpc.optimize.minimize`, GPS Hooke-Jeeves) over the normalized parameters. Each
evaluation of the objective runs the method end to end through the public API: solve the
2880-point table (Table 2), simulate the baseline rule and the lookup controller over the year
and online MPC over the three periods, and solve and simulate the three Table 4 grids.

Published figures (targets)
---------------------------
* baseline 54.1 kWh/m² and lookup 33.4 kWh/m² over the occupied hours of the year (38.2 %);
* Table 3: lookup / MPC savings, March 64.1 / 72.2 %, June 18.1 / 26.6 %, December
  62.4 / 68.2 %, the six weeks 49.6 / 57.0 %;
* Table 4 (six weeks): captured 83.0 / 87.1 / 93.8 % and lookup savings 47.3 / 49.6 / 53.5 %
  at solar spacing 400 / 200 / 100 W/m².

The discrete choices (sky model isotropic / Perez, weekday-only occupancy or all days) are
enumerated around the continuous search; ``--only`` restricts them.

Usage::

    .venv/bin/python benchmarks/calibrate_facade.py                  # full calibration
    .venv/bin/python benchmarks/calibrate_facade.py --evaluate       # figures of the defaults
    .venv/bin/python benchmarks/calibrate_facade.py --sensitivity    # one-at-a-time table
    .venv/bin/python benchmarks/calibrate_facade.py --structural     # set-up choices, one at a time
    .venv/bin/python benchmarks/calibrate_facade.py --objective feasibility ...  # the goal itself
    .venv/bin/python benchmarks/calibrate_facade.py --summarize s.json  # a screen's period order
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

import lookupmpc
from lookupmpc.cases import facade
from lookupmpc.cases import facade_study as fs
from lookupmpc.control import LookupController, OnlineMPC, RuleController
from lookupmpc.optimize import minimize
from lookupmpc.optimize.base import ControlBounds, OptimizerSettings
from lookupmpc.simulate import compare, simulate
from lookupmpc.weather import (
    facade_disturbances,
    glazing_transmitted,
    read_weather,
    solar_on_surface,
)

#: Published figures: name -> (value, weight). Savings and shares in percent, energy in kWh/m².
#: Weights: one percentage point of any figure counts the same; the baseline's kWh/m² counts
#: as one point per kWh/m² (1.8 % of it).
TARGETS: dict[str, tuple[float, float]] = {
    "baseline_year": (54.1, 1.0),
    "lookup_year": (38.2, 1.0),
    "lookup_mar": (64.1, 1.0),
    "mpc_mar": (72.2, 1.0),
    "lookup_jun": (18.1, 1.0),
    "mpc_jun": (26.6, 1.0),
    "lookup_dec": (62.4, 1.0),
    "mpc_dec": (68.2, 1.0),
    "lookup_six": (49.6, 1.0),
    "mpc_six": (57.0, 1.0),
    "captured_400": (83.0, 1.0),
    "captured_200": (87.1, 1.0),
    "captured_100": (93.8, 1.0),
    "savings_400": (47.3, 0.5),
    "savings_200": (49.6, 0.5),
    "savings_100": (53.5, 0.5),
}

#: Calibrated parameters: name -> (lower, upper, reason). Ranges for a small (20 m² floor,
#: 4 m x 3 m facade) south perimeter office; sources in docs/results-facade.md.
RANGES: dict[str, tuple[float, float, str]] = {
    "u_wall": (0.3, 2.0, "insulated (0.3) to uninsulated masonry (2.0) wall [W/(m² K)]"),
    "u_window": (1.6, 5.8, "double low-e (1.6) to single glazing in metal frames (5.8)"),
    "shgc": (0.25, 0.85, "tinted/low-e double (0.25) to clear single glazing (0.85)"),
    "window_fraction": (0.2, 0.8, "window-to-wall ratio of the 12 m² facade"),
    "infil_min": (0.2, 1.5, "infiltration of a tight (0.2) to leaky (1.5) facade [1/h]"),
    "infil_max": (2.0, 10.0, "single-sided natural ventilation, 2-10 ACH"),
    "beta_direct": (0.5, 10.0, "daylight at the reference point per W/m² of beam [lx]"),
    "beta_diffuse": (1.0, 10.0, "daylight at the reference point per W/m² of diffuse [lx]"),
    "light_setpoint": (300.0, 750.0, "office illuminance setpoints (EN 12464-1, IES) [lx]"),
    "lighting_power_density": (5.0, 16.0, "LED (5) to older fluorescent (16) [W/m²]"),
    "cooling_cop": (2.0, 4.0, "packaged DX unit with fans (2) to chiller plant (4)"),
    "heating_efficiency": (0.7, 0.95, "older (0.7) to condensing (0.95) gas furnace"),
    "gains_peak": (6.0, 18.0, "weekday peak of people + plugs [W/m²], within the grid"),
    "solar_scale": (0.75, 1.0, "weather reader's irradiance relative to pvlib's"),
    "iam_b0": (0.0, 0.2, "ASHRAE incidence-angle coefficient: 0 none, ~0.1 single, ~0.17 double"),
    "floor_depth": (3.0, 6.0, "depth of the perimeter zone behind the 4 m facade [m]"),
}

FACADE_WIDTH, FACADE_HEIGHT = 4.0, 3.0  # [m]; floor 4 m x depth (5 m: 20 m²)

#: The facade's end uses (KPIs): name -> plant output [W/m²].
END_USES = {"heating": "heating_power", "cooling": "cooling_power", "lighting": "lighting_power"}


@dataclasses.dataclass(frozen=True)
class Setting:
    """One parameter set plus the discrete choices of the set-up."""

    values: Mapping[str, float]
    sky_model: str = "isotropic"
    weekdays_only: bool = False
    start_weekday: int | None = None
    #: Ground reflectance of the window's ground-reflected diffuse irradiance. [-]
    albedo: float = 0.2
    #: Hours by which the weather is applied late (1: each TMY record, an average over the
    #: hour *ending* at its stamp, applied to the hour *starting* there). [h]
    weather_lag: int = 0
    #: Bundled weather name or an EPW, TMY2 or TMY3 CSV path (``read_weather``).
    weather: str = "san_francisco"

    def model_parameters(self) -> dict[str, float]:
        """The :class:`FacadeParameters` overrides of this setting."""
        v = dict(self.values)
        derived = ("window_fraction", "gains_peak", "solar_scale", "iam_b0", "floor_depth")
        out = {k: float(v[k]) for k in v if k not in derived}
        if "floor_depth" in v:
            out["floor_area"] = FACADE_WIDTH * float(v["floor_depth"])
        if "window_fraction" in v:
            facade_area = FACADE_WIDTH * FACADE_HEIGHT
            out["window_area"] = facade_area * float(v["window_fraction"])
            out["wall_area"] = facade_area - out["window_area"]
        return out


_WEATHER: dict[tuple[str, str, float], pd.DataFrame] = {}
_SOLAR: dict[tuple[str, str, float], pd.DataFrame] = {}


def gains_schedule(
    index: pd.DatetimeIndex, peak: float, start_weekday: int | None = None
) -> np.ndarray:
    """The module's weekly gains schedule, rescaled so that its weekday peak is ``peak``."""
    base = fs.internal_gains_schedule(index, start_weekday)
    standby = float(min(fs._SUNDAY))
    top = float(max(fs._WEEKDAY))
    return standby + (base - standby) * (peak - standby) / (top - standby)


def disturbances(setting: Setting) -> pd.DataFrame:
    """Hourly disturbances of the setting (default: the bundled San Francisco TMY3)."""
    key = (setting.weather, setting.sky_model, float(setting.albedo))
    if key not in _WEATHER:
        weather = read_weather(setting.weather)
        _, sky, albedo = key
        frame = facade_disturbances(weather, model=sky, albedo=albedo)
        _WEATHER[key] = frame[["temp_air", "direct_solar", "diffuse_solar"]]
        _SOLAR[key] = solar_on_surface(weather, 90.0, 180.0, albedo=albedo, model=sky)
    frame = _WEATHER[key].copy()
    b0 = float(setting.values.get("iam_b0", 0.0))
    if b0 > 0.0:
        direct, diffuse = glazing_transmitted(_SOLAR[key], b0)
        frame["direct_solar"] = direct
        frame["diffuse_solar"] = diffuse
    scale = float(setting.values.get("solar_scale", 1.0))
    frame["direct_solar"] *= scale
    frame["diffuse_solar"] *= scale
    if setting.weather_lag:
        columns = ["temp_air", "direct_solar", "diffuse_solar"]
        frame[columns] = np.roll(frame[columns].to_numpy(), setting.weather_lag, axis=0)
    index = pd.DatetimeIndex(frame.index)
    if "gains_peak" in setting.values:
        frame["internal_gains"] = gains_schedule(
            index, float(setting.values["gains_peak"]), setting.start_weekday
        )
    else:
        frame["internal_gains"] = fs.internal_gains_schedule(index, setting.start_weekday)
    return frame


def _six(frame: Any) -> Any:
    return fs._six_weeks(frame)


def figures(
    setting: Setting, grid_spacing: bool = True, optimizer: OptimizerSettings | None = None
) -> dict[str, float]:
    """Every published figure for one setting, through lookupmpc's public API.

    ``optimizer`` replaces the facade problem's optimizer (table and online MPC), e.g. the
    dissertation's plain GenOpt search. Returns percent for savings and shares, kWh/m² for
    ``baseline_year`` and ``*_energy``.
    """
    params = setting.model_parameters()
    dist = disturbances(setting)
    kw = {"hours": fs.OCCUPIED_HOURS, "weekdays_only": setting.weekdays_only}
    optimization = facade.problem(optimizer=optimizer, **params)
    plant = facade.problem(**{**params, "penalty_weight": 0.0})
    table = lookupmpc.solve(optimization, executor="inprocess")
    # Only the evaluated (occupied) hours are simulated: the plant is stateless, so the KPIs
    # are the same as over a full-year run, at a third of the cost.
    hours = pd.DatetimeIndex(dist.index)
    keep = (hours.hour >= fs.OCCUPIED_HOURS[0]) & (hours.hour < fs.OCCUPIED_HOURS[1])
    if setting.weekdays_only:
        keep &= hours.day_of_week < 5
    dist = dist[keep]
    six_index = pd.concat([dist.loc[slice(*p)] for p in fs.PERIODS.values()])
    base = simulate(
        plant, RuleController(facade.baseline_rule), dist, name="baseline", energy=END_USES
    )
    look = simulate(plant, LookupController(table), dist, name="lookup", energy=END_USES)
    mpc = simulate(plant, OnlineMPC(optimization), six_index, name="mpc", energy=END_USES)
    year = compare({"baseline": base, "lookup": look}, **kw)
    out = {
        "baseline_year": float(year.loc["baseline", "ener_tot"]),
        "lookup_energy": float(year.loc["lookup", "ener_tot"]),
        "lookup_year": 100 * float(year.loc["lookup", "savings"]),
        "baseline_heating": float(year.loc["baseline", "ener_heating"]),
        "baseline_cooling": float(year.loc["baseline", "ener_cooling"]),
        "baseline_lighting": float(year.loc["baseline", "ener_lighting"]),
    }
    results = {"baseline": base, "lookup": look, "mpc": mpc}
    for key, period in fs.PERIODS.items():
        cmp = compare(results, period=period, **kw)
        out[f"lookup_{key}"] = 100 * float(cmp.loc["lookup", "savings"])
        out[f"mpc_{key}"] = 100 * float(cmp.loc["mpc", "savings"])
        out[f"captured_{key}"] = 100 * float(cmp.loc["lookup", "captured"])
    six = _six({"b": base, "l": look})
    six_cmp = compare({"baseline": six["b"], "lookup": six["l"], "mpc": mpc}, **kw)
    out["lookup_six"] = 100 * float(six_cmp.loc["lookup", "savings"])
    out["mpc_six"] = 100 * float(six_cmp.loc["mpc", "savings"])
    out["captured_six"] = 100 * float(six_cmp.loc["lookup", "captured"])
    if grid_spacing:
        base_six = six["b"]
        for spacing in (400.0, 200.0, 100.0):
            solar_max = 800.0 if spacing >= 400 else 600.0
            problem = facade.problem(
                direct_step=spacing,
                diffuse_step=spacing,
                solar_max=solar_max,
                optimizer=optimizer,
                **params,
            )
            t = lookupmpc.solve(problem, executor="inprocess")
            lk = simulate(plant, LookupController(t), six_index, name="lookup", energy=END_USES)
            cmp = compare({"baseline": base_six, "lookup": lk, "mpc": mpc}, **kw)
            out[f"captured_{spacing:.0f}"] = 100 * float(cmp.loc["lookup", "captured"])
            out[f"savings_{spacing:.0f}"] = 100 * float(cmp.loc["lookup", "savings"])
    return out


#: The goal is every figure within 5 points of the dissertation's: beyond ``BAND`` points
#: (a margin of 1 under the goal), each figure adds ``BAND_WEIGHT`` times its squared excess.
BAND, BAND_WEIGHT = 4.0, 10.0


def loss(fig: Mapping[str, float]) -> float:
    """Weighted sum of squared errors against :data:`TARGETS`, band excess, period ordering.

    Each figure further than :data:`BAND` points from its target adds
    ``BAND_WEIGHT * (|error| - BAND)²``; the ordering (March >= December > June for lookup
    and MPC savings) adds ``BAND_WEIGHT`` times the squared violation in percentage points.
    """
    total = 0.0
    for name, (target, weight) in TARGETS.items():
        if name in fig:
            error = fig[name] - target
            total += weight * error**2 + BAND_WEIGHT * max(abs(error) - BAND, 0.0) ** 2
    for who in ("lookup", "mpc"):
        total += BAND_WEIGHT * max(fig[f"{who}_dec"] - fig[f"{who}_mar"], 0.0) ** 2
        total += BAND_WEIGHT * max(fig[f"{who}_jun"] - fig[f"{who}_dec"], 0.0) ** 2
    return float(total) if np.isfinite(total) else float("inf")


#: :func:`feasibility_loss`: the margin kept under the 5-point goal and the period order's
#: margin [percentage points], the weight of their violations and of the plain squared errors.
FEASIBLE_BAND, ORDER_MARGIN, FEASIBLE_WEIGHT, FEASIBLE_SSE_WEIGHT = 4.5, 0.5, 100.0, 0.02


def feasibility_loss(fig: Mapping[str, float]) -> float:
    """The issue's goal itself as the objective: zero-ish iff every figure and the order pass.

    Each figure more than :data:`FEASIBLE_BAND` points from its target (the weights of
    :data:`TARGETS` are ignored: the goal is the same 5 points for each) adds
    ``FEASIBLE_WEIGHT`` times its squared excess; March >= December + :data:`ORDER_MARGIN` and
    December >= June + the margin (lookup and MPC) add the same weight times the squared
    shortfall. A small ``FEASIBLE_SSE_WEIGHT`` times the squared errors breaks ties, so that a
    feasible point still moves toward the published figures. Where :func:`loss` trades a
    figure's error against all the others, this objective asks only whether all of them can
    be inside the band at once.
    """
    total = 0.0
    for name, (target, _) in TARGETS.items():
        if name in fig:
            error = abs(fig[name] - target)
            total += FEASIBLE_WEIGHT * max(error - FEASIBLE_BAND, 0.0) ** 2
            total += FEASIBLE_SSE_WEIGHT * error**2
    for who in ("lookup", "mpc"):
        for high, low in (("mar", "dec"), ("dec", "jun")):
            short = fig[f"{who}_{low}"] - fig[f"{who}_{high}"] + ORDER_MARGIN
            total += FEASIBLE_WEIGHT * max(short, 0.0) ** 2
    return float(total) if np.isfinite(total) else float("inf")


#: The objectives of ``--objective``.
OBJECTIVES = {"sse": loss, "feasibility": feasibility_loss}


def calibrate(
    start: Mapping[str, float],
    names: list[str],
    sky_model: str,
    weekdays_only: bool,
    reductions: int = 3,
    max_evaluations: int = 400,
    verbose: bool = True,
    grid_spacing: bool = False,
    checkpoint: str = "",
    start_weekday: int | None = None,
    step: float = 0.2,
    objective: Any = loss,
    weather: str = "san_francisco",
) -> tuple[dict[str, float], float, int]:
    """GPS Hooke-Jeeves over the normalized parameters ``names`` (each in [0, 1]).

    Returns the best values (all of ``start`` with ``names`` replaced), the loss and the
    number of objective evaluations. With ``checkpoint``, the best values so far are written
    there (JSON, the format of ``--out``) at every improvement. ``objective`` maps the
    figures to the value minimized (:func:`loss` or :func:`feasibility_loss`).
    """
    lo = np.array([RANGES[n][0] for n in names])
    hi = np.array([RANGES[n][1] for n in names])
    x0 = np.clip((np.array([start[n] for n in names]) - lo) / (hi - lo), 0.0, 1.0)
    count = [0]
    best = [float("inf")]

    def values_of(z: np.ndarray) -> dict[str, float]:
        return {**start, **{n: float(lo[i] + z[i] * (hi[i] - lo[i])) for i, n in enumerate(names)}}

    def fun(x: np.ndarray, point: np.ndarray) -> np.ndarray:
        del point
        out = np.empty(x.shape[0])
        for r, z in enumerate(x):
            try:
                setting = Setting(
                    values_of(z), sky_model, weekdays_only, start_weekday, weather=weather
                )
                f = objective(figures(setting, grid_spacing=grid_spacing))
            except (ValueError, FloatingPointError):
                f = float("inf")
            out[r] = f
            count[0] += 1
            if f < best[0]:
                best[0] = f
                if checkpoint:
                    with open(checkpoint, "w") as fh:
                        json.dump(
                            [
                                {
                                    "sky_model": sky_model,
                                    "weekdays_only": weekdays_only,
                                    "start_weekday": start_weekday,
                                    "loss": f,
                                    "values": values_of(z),
                                    "evaluations": count[0],
                                }
                            ],
                            fh,
                            indent=1,
                        )
            if verbose and (f <= best[0] or count[0] % 25 == 0):
                print(f"  eval {count[0]:4d}  loss {f:9.2f}  best {best[0]:9.2f}", flush=True)
        return out

    bounds = ControlBounds(
        lower=np.zeros(len(names)),
        upper=np.ones(len(names)),
        initial=x0,
        step=np.full(len(names), step),
    )
    settings = OptimizerSettings(
        mesh_size_divider=2,
        number_of_step_reduction=reductions,
        max_evaluations=max_evaluations,
        poll="rotating",
    )
    res = minimize(fun, 1, bounds, settings)
    return values_of(res.x[0]), float(res.fun[0]), count[0]


def screen(
    names: list[str],
    options: list[tuple[str, bool]],
    samples: int,
    seed: int,
    fixed: Mapping[str, float],
    out: str = "",
    grid_spacing: bool = True,
    start_weekday: int | None = None,
    weather: str = "san_francisco",
) -> list[dict[str, Any]]:
    """Space-filling prescreen for multi-start: a Latin hypercube of ``samples`` points.

    Each point is evaluated with every discrete option in ``options`` (Table 4 included
    unless ``grid_spacing`` is false). Returns the records sorted by loss (the ``--out``
    format), and writes them to ``out`` every 20 samples if given (a checkpoint: an
    interrupted screen keeps its records), so that ``--start`` can continue from the best.
    """
    from scipy.stats import qmc

    lo = np.array([RANGES[n][0] for n in names])
    hi = np.array([RANGES[n][1] for n in names])
    z = qmc.LatinHypercube(d=len(names), seed=seed).random(samples)
    records: list[dict[str, Any]] = []
    for i, row in enumerate(z):
        values = {
            **fixed,
            **{n: float(lo[j] + row[j] * (hi[j] - lo[j])) for j, n in enumerate(names)},
        }
        for sky, weekdays in options:
            try:
                setting = Setting(values, sky, weekdays, start_weekday, weather=weather)
                fig = figures(setting, grid_spacing)
                f = loss(fig)
            except (ValueError, FloatingPointError):
                fig, f = {}, float("inf")
            records.append(
                {
                    "sky_model": sky,
                    "weekdays_only": weekdays,
                    "start_weekday": start_weekday,
                    "loss": f,
                    "values": values,
                    "figures": fig,
                }
            )
            print(f"  sample {i:4d} {sky:9s} weekdays {weekdays!s:5s} loss {f:9.1f}", flush=True)
        if out and (i % 20 == 19 or i == samples - 1):
            records.sort(key=lambda r: r["loss"])
            with open(out, "w") as fh:
                json.dump(records, fh)
    records.sort(key=lambda r: r["loss"])
    return records


def current_values() -> dict[str, float]:
    """The calibrated quantities as the package's defaults define them."""
    p = facade.FacadeParameters()
    sched_peak = float(max(fs._WEEKDAY))
    out = {n: float(getattr(p, n)) for n in RANGES if hasattr(p, n)}
    out["window_fraction"] = p.window_area / (FACADE_WIDTH * FACADE_HEIGHT)
    out["gains_peak"] = sched_peak
    out["solar_scale"] = float(getattr(fs, "SOLAR_SCALE", 1.0))
    out["iam_b0"] = float(getattr(fs, "IAM_B0", 0.0))
    out["floor_depth"] = p.floor_area / FACADE_WIDTH
    return out


def default_setting() -> Setting:
    """The package's current defaults as a :class:`Setting`."""
    return Setting(
        current_values(),
        sky_model=str(getattr(fs, "SKY_MODEL", "isotropic")),
        weekdays_only=bool(getattr(fs, "WEEKDAYS_ONLY", False)),
        start_weekday=getattr(fs, "SCHEDULE_START_WEEKDAY", None),
    )


def print_figures(fig: Mapping[str, float]) -> None:
    """Each published figure beside ours."""
    print(f"{'figure':16s}{'ours':>9s}{'diss.':>9s}{'diff':>8s}")
    for name, (target, _) in TARGETS.items():
        if name in fig:
            print(f"{name:16s}{fig[name]:9.1f}{target:9.1f}{fig[name] - target:8.1f}")
    extra = [k for k in fig if k not in TARGETS]
    print("also: " + ", ".join(f"{k} {fig[k]:.1f}" for k in extra))
    print(f"loss {loss(fig):.2f}, feasibility_loss {feasibility_loss(fig):.2f}")


#: The figures of the one-at-a-time tables (``--sensitivity``, ``--structural``), without
#: Table 4's.
HEADLINE = [
    "baseline_year",
    "baseline_heating",
    "baseline_cooling",
    "baseline_lighting",
    "lookup_year",
    "lookup_mar",
    "mpc_mar",
    "lookup_jun",
    "mpc_jun",
    "lookup_dec",
    "mpc_dec",
    "lookup_six",
    "mpc_six",
    "captured_jun",
    "captured_six",
]


def sensitivity(setting: Setting, rel: float = 0.2) -> pd.DataFrame:
    """One-at-a-time: each parameter -/+ ``rel`` of its range, the headline figures."""
    keys = HEADLINE
    rows = {}
    base = figures(setting, grid_spacing=False)
    rows["(calibrated)"] = {k: base[k] for k in keys}
    for name, (lo, hi, _) in RANGES.items():
        for sign in (-1, 1):
            v = dict(setting.values)
            v[name] = float(np.clip(v[name] + sign * rel * (hi - lo), lo, hi))
            f = figures(dataclasses.replace(setting, values=v), grid_spacing=False)
            rows[f"{name} {'-' if sign < 0 else '+'}{rel:.0%} = {v[name]:.3g}"] = {
                k: f[k] for k in keys
            }
    genopt = OptimizerSettings(poll="coordinate", mesh_size_divider=2, number_of_step_reduction=5)
    f = figures(setting, grid_spacing=False, optimizer=genopt)
    rows["dissertation's optimizer (plain GenOpt HJ, 5 reductions)"] = {k: f[k] for k in keys}
    for sky in ("isotropic", "perez"):
        for wk in (False, True):
            if (sky, wk) != (setting.sky_model, setting.weekdays_only):
                f = figures(dataclasses.replace(setting, sky_model=sky, weekdays_only=wk), False)
                rows[f"sky {sky}, weekdays_only {wk}"] = {k: f[k] for k in keys}
    for day in (None, 0, 6):
        if day != setting.start_weekday:
            f = figures(dataclasses.replace(setting, start_weekday=day), grid_spacing=False)
            rows[f"schedule starts on weekday {'calendar' if day is None else day}"] = {
                k: f[k] for k in keys
            }
    return pd.DataFrame.from_dict(rows, orient="index")


def structural_variants(setting: Setting) -> pd.DataFrame:
    """Choices of the set-up that are not parameters of equations 8-19, one at a time.

    The ground reflectance of the window's diffuse irradiance (0: sky diffuse only), the
    other sky-diffuse models of pvlib, the weather applied one hour late or early (a reader
    that takes the TMY records' hour-ending stamps as the hour's start, or the reverse), and
    the share of the lighting power that heats the zone (``lighting_heat_fraction``, eq. 13)
    and the penalty weight ``M`` of eq. 18 in the table and the MPC model (the plant keeps
    ``M = 0``). Table 4 is left out; ``loss`` and ``feasibility`` are therefore without its
    terms.
    """
    keys = HEADLINE
    variants: dict[str, Setting] = {"(calibrated)": setting}
    for albedo in (0.0, 0.1, 0.35):
        variants[f"albedo {albedo:g}"] = dataclasses.replace(setting, albedo=albedo)
    for sky in ("haydavies", "reindl", "klucher", "perez"):
        variants[f"sky {sky}"] = dataclasses.replace(setting, sky_model=sky)
    for lag in (1, -1):
        variants[f"weather {lag:+d} h late"] = dataclasses.replace(setting, weather_lag=lag)
    for share in (0.8, 0.6):
        values = {**setting.values, "lighting_heat_fraction": share}
        variants[f"lighting heat to the zone {share:.0%}"] = dataclasses.replace(
            setting, values=values
        )
    for weight in (0.01, 100.0):
        values = {**setting.values, "penalty_weight": weight}
        variants[f"M = {weight:g} W/(m² lx)"] = dataclasses.replace(setting, values=values)
    rows = {}
    for name, variant in variants.items():
        f = figures(variant, grid_spacing=False)
        rows[name] = {
            **{k: f[k] for k in keys},
            "loss": loss(f),
            "feasibility": feasibility_loss(f),
        }
    return pd.DataFrame.from_dict(rows, orient="index")


def screen_summary(records: list[dict[str, Any]]) -> dict[str, Any]:
    """How often a screen's samples reach the period order, and at what cost in June.

    ``records`` are those of ``--samples`` (each with its ``figures``). Returns the number
    of samples with figures, the shares with March >= December for the lookup table, for MPC
    and for both, how many of those also keep June's MPC savings within 5 points of the
    published 26.6 %, the best March lookup savings among them, the most figures within 5
    points of any sample and of the ordered ones (of the targets every sample has: 10
    without Table 4), per 4-point band of MPC's March - December difference the lowest
    June MPC savings of its samples, and a linear fit of that difference and of June's MPC
    savings on the standardized parameters (which levers move them).
    """
    figs = [r["figures"] for r in records if r.get("figures")]
    fig = {k: np.array([f[k] for f in figs]) for k in ("lookup_mar", "lookup_dec", "mpc_mar")}
    fig.update({k: np.array([f[k] for f in figs]) for k in ("mpc_dec", "mpc_jun", "lookup_jun")})
    gap_lookup = fig["lookup_mar"] - fig["lookup_dec"]
    gap_mpc = fig["mpc_mar"] - fig["mpc_dec"]
    ordered = (gap_lookup >= 0) & (gap_mpc >= 0)
    june_ok = np.abs(fig["mpc_jun"] - TARGETS["mpc_jun"][0]) <= 5.0
    both = ordered & june_ok
    names = [n for n in TARGETS if all(n in f for f in figs)]
    within = np.array([[abs(f[n] - TARGETS[n][0]) <= 5.0 for n in names] for f in figs])
    count = within.sum(axis=1)
    bands = {}
    for low in range(-20, 24, 4):
        band = (gap_mpc >= low) & (gap_mpc < low + 4)
        if band.any():
            bands[f"[{low}, {low + 4})"] = {
                "samples": int(band.sum()),
                "lowest June MPC savings": round(float(fig["mpc_jun"][band].min()), 1),
            }
    return {
        "samples": len(figs),
        "March >= December, lookup": round(float(np.mean(gap_lookup >= 0)), 3),
        "March >= December, MPC": round(float(np.mean(gap_mpc >= 0)), 3),
        "March >= December, both": round(float(np.mean(ordered)), 3),
        "ordered, lowest June MPC savings": round(float(fig["mpc_jun"][ordered].min()), 1)
        if ordered.any()
        else None,
        "ordered and June MPC within 5 points": int(both.sum()),
        "their best March lookup savings": round(float(fig["lookup_mar"][both].max()), 1)
        if both.any()
        else None,
        "figures compared": len(names),
        "most figures within 5 points, any sample": int(count.max()),
        "most figures within 5 points, ordered samples": int(count[ordered].max())
        if ordered.any()
        else None,
        "lowest June MPC savings by MPC March - December band [points]": bands,
        "linear fit on the normalized parameters [points per standard deviation]": {
            "MPC March - December": _linear_fit(records, gap_mpc),
            "June MPC savings": _linear_fit(records, fig["mpc_jun"]),
        },
    }


def _linear_fit(records: list[dict[str, Any]], y: np.ndarray) -> dict[str, Any]:
    """Least squares of ``y`` on the samples' standardized parameters: R² and the slopes."""
    rows = [r for r in records if r.get("figures")]
    names = [n for n in RANGES if all(n in r["values"] for r in rows)]
    x = np.array([[r["values"][n] for n in names] for r in rows])
    z = (x - x.mean(axis=0)) / np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    ok = np.isfinite(y)
    a = np.c_[z[ok], np.ones(ok.sum())]
    coef = np.linalg.lstsq(a, y[ok], rcond=None)[0]
    r2 = 1.0 - float(np.var(y[ok] - a @ coef) / np.var(y[ok]))
    slopes = sorted(zip(names, coef[:-1], strict=True), key=lambda t: -abs(t[1]))
    return {"R2": round(r2, 2), "slopes": {n: round(float(c), 1) for n, c in slopes}}


def period_breakdown(setting: Setting) -> pd.DataFrame:
    """End uses [kWh/m²] and mean controls of each controller in each MPC period.

    Over the occupied hours of the setting; shows where the savings and the lookup table's
    losses against online MPC come from (heating, cooling or lighting; shading or ventilation).
    """
    params = setting.model_parameters()
    dist = disturbances(setting)
    optimization = facade.problem(**params)
    plant = facade.problem(**{**params, "penalty_weight": 0.0})
    table = lookupmpc.solve(optimization, executor="inprocess")
    controllers = {
        "baseline": RuleController(facade.baseline_rule),
        "lookup": LookupController(table),
        "mpc": OnlineMPC(optimization),
    }
    rows = {}
    for key, (start, end) in fs.PERIODS.items():
        d = dist.loc[start:end]
        index = pd.DatetimeIndex(d.index)
        keep = (index.hour >= fs.OCCUPIED_HOURS[0]) & (index.hour < fs.OCCUPIED_HOURS[1])
        if setting.weekdays_only:
            keep &= index.day_of_week < 5
        d = d[keep]
        for name, ctrl in controllers.items():
            ds = simulate(plant, ctrl, d, name=name, energy=END_USES)
            row = {f"{k} [kWh/m²]": float(ds[v].sum()) / 1000 for k, v in END_USES.items()}
            row["shading"] = float(ds["u_shading"].mean())
            row["natvent"] = float(ds["u_natvent"].mean())
            rows[(key, name)] = row
        rows[(key, "(weather)")] = {
            "temp_air [°C]": float(d["temp_air"].mean()),
            "direct [W/m²]": float(d["direct_solar"].mean()),
            "diffuse [W/m²]": float(d["diffuse_solar"].mean()),
            "direct < 200 W/m² [share]": float((d["direct_solar"] < 200).mean()),
        }
    return pd.DataFrame.from_dict(rows, orient="index")


def table_statistics() -> dict[str, float]:
    """Optimum statistics of the default facade table and irradiance beyond the grids.

    ``near_zero_share`` is the share of grid points whose optimal total is below
    0.05 W/m² (no heating, no cooling, daylight meeting the setpoint). The ``beyond_*`` counts
    are occupied hours (``facade_study.OCCUPIED_HOURS``, ``WEEKDAYS_ONLY``) whose direct or
    diffuse irradiance exceeds 600 / 800 W/m², over the year and over the six weeks.
    """
    table = lookupmpc.solve(facade.problem(), executor="inprocess")
    f = np.asarray(table.dataset[table.objective].values, dtype=float).ravel()
    out = {
        "min": float(np.nanmin(f)),
        "max": float(np.nanmax(f)),
        "mean": float(np.nanmean(f)),
        "q25": float(np.nanpercentile(f, 25)),
        "median": float(np.nanpercentile(f, 50)),
        "q75": float(np.nanpercentile(f, 75)),
        "near_zero_share": float(np.mean(f < 0.05)),
        "mean_nfev": float(np.mean(table.dataset["nfev"].values)),
    }
    dist = fs.annual_disturbances()
    index = pd.DatetimeIndex(dist.index)
    occ = (index.hour >= fs.OCCUPIED_HOURS[0]) & (index.hour < fs.OCCUPIED_HOURS[1])
    if fs.WEEKDAYS_ONLY:
        occ &= index.day_of_week < 5
    six = np.zeros(len(dist), dtype=bool)
    for start, end in fs.PERIODS.values():
        six |= (index >= pd.Timestamp(start, tz=index.tz)) & (
            index < pd.Timestamp(end, tz=index.tz) + pd.Timedelta(days=1)
        )
    for limit in (600.0, 800.0):
        beyond = ((dist["direct_solar"] > limit) | (dist["diffuse_solar"] > limit)).to_numpy()
        out[f"beyond_{limit:.0f}_year"] = float(np.sum(beyond & occ))
        out[f"beyond_{limit:.0f}_six_weeks"] = float(np.sum(beyond & occ & six))
    out["direct_max"] = float(dist["direct_solar"].max())
    out["diffuse_max"] = float(dist["diffuse_solar"].max())
    out["direct_kwh"] = float(dist["direct_solar"].sum() / 1000)
    out["diffuse_kwh"] = float(dist["diffuse_solar"].sum() / 1000)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluate", action="store_true", help="figures of the defaults")
    parser.add_argument("--sensitivity", action="store_true", help="one-at-a-time table")
    parser.add_argument("--stats", action="store_true", help="optimum and clipping statistics")
    parser.add_argument("--periods", action="store_true", help="end uses per MPC period")
    parser.add_argument(
        "--weather",
        default="",
        help="weather of every run: a bundled name or an EPW, TMY2 (.tm2) or TMY3 (.csv) path"
        " (default: the bundled San Francisco TMY3)",
    )
    parser.add_argument(
        "--summarize", default="", help="a --samples output: how often the order is reached"
    )
    parser.add_argument(
        "--structural",
        action="store_true",
        help="one-at-a-time table of set-up choices: albedo, sky model, weather lag, M",
    )
    parser.add_argument("--only", default="", help="e.g. 'perez,weekdays' or 'isotropic,all'")
    parser.add_argument("--max-evaluations", type=int, default=400)
    parser.add_argument("--reductions", type=int, default=3)
    parser.add_argument("--step", type=float, default=0.2, help="initial step (normalized)")
    parser.add_argument("--out", default="", help="write the result as JSON here")
    parser.add_argument("--start", default="", help="JSON file of a previous run: start there")
    parser.add_argument(
        "--start-rank", type=int, default=0, help="with --start: the K-th best record (0 = best)"
    )
    parser.add_argument("--fix", default="", help="comma-separated names=values to hold fixed")
    parser.add_argument(
        "--samples", type=int, default=0, help="Latin-hypercube prescreen of N points (multi-start)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of --samples")
    parser.add_argument(
        "--objective",
        choices=sorted(OBJECTIVES),
        default="sse",
        help="what the local search minimizes: 'sse' (loss(), the default) or 'feasibility'"
        " (only the excess beyond 4.5 points and the period order, feasibility_loss())",
    )
    parser.add_argument(
        "--start-weekday",
        default="",
        help="day of the week of January 1st for the gains schedule (0 = Monday, or 'calendar')",
    )
    parser.add_argument(
        "--no-grid-spacing",
        action="store_true",
        help="leave Table 4 (three more tables per evaluation) out of the fit's objective",
    )
    args = parser.parse_args()
    setting = default_setting()
    if args.start:
        with open(args.start) as fh:
            previous = sorted(json.load(fh), key=lambda r: r["loss"])[args.start_rank]
        setting = Setting(
            {**current_values(), **previous["values"]},
            previous["sky_model"],
            previous["weekdays_only"],
            previous.get("start_weekday"),
        )
    if args.start_weekday:
        day = None if args.start_weekday == "calendar" else int(args.start_weekday)
        setting = dataclasses.replace(setting, start_weekday=day)
    if args.weather:
        setting = dataclasses.replace(setting, weather=args.weather)
    fixed = dict(item.split("=") for item in args.fix.split(",") if item)
    if fixed:
        values = {**setting.values, **{k: float(v) for k, v in fixed.items()}}
        setting = dataclasses.replace(setting, values=values)
    if args.evaluate:
        t0 = time.perf_counter()
        fig = figures(setting)
        print(
            f"defaults: sky {setting.sky_model}, weekdays_only {setting.weekdays_only},"
            f" start_weekday {setting.start_weekday}"
        )
        print(json.dumps(setting.values, indent=1))
        print_figures(fig)
        print(f"({time.perf_counter() - t0:.2f} s)")
        return
    if args.stats:
        print(json.dumps(table_statistics(), indent=1))
        return
    if args.periods:
        pd.set_option("display.width", 200)
        print(period_breakdown(setting).round(3).to_string())
        return
    if args.summarize:
        with open(args.summarize) as fh:
            print(json.dumps(screen_summary(json.load(fh)), indent=1))
        return
    if args.structural:
        pd.set_option("display.width", 250)
        print(structural_variants(setting).round(1).to_string())
        return
    if args.sensitivity:
        pd.set_option("display.width", 200)
        print(sensitivity(setting).round(1).to_string())
        return
    options = [(s, w) for s in ("isotropic", "perez") for w in (False, True)]
    if args.only:
        words = set(args.only.split(","))
        options = [
            (s, w)
            for s, w in options
            if (s in words or not words & {"isotropic", "perez"})
            and (("weekdays" in words) == w or not words & {"weekdays", "all"})
        ]
    names = [n for n in RANGES if n not in fixed]
    if args.samples:
        fixed_values = {k: float(v) for k, v in fixed.items()}
        records = screen(
            names,
            options,
            args.samples,
            args.seed,
            {**setting.values, **fixed_values},
            args.out,
            grid_spacing=not args.no_grid_spacing,
            start_weekday=setting.start_weekday,
            weather=setting.weather,
        )
        for r in records[:5]:
            print(f"loss {r['loss']:.1f} sky {r['sky_model']} weekdays_only {r['weekdays_only']}")
            print(json.dumps({k: round(v, 4) for k, v in r["values"].items()}))
        return
    results = []
    for sky, weekdays in options:
        t0 = time.perf_counter()
        print(f"sky {sky}, weekdays_only {weekdays}:", flush=True)
        values, _, n = calibrate(
            setting.values,
            names,
            sky,
            weekdays,
            args.reductions,
            args.max_evaluations,
            grid_spacing=not args.no_grid_spacing,
            checkpoint=f"{args.out}.best" if args.out else "",
            start_weekday=setting.start_weekday,
            step=args.step,
            objective=OBJECTIVES[args.objective],
            weather=setting.weather,
        )
        fig = figures(
            Setting(values, sky, weekdays, setting.start_weekday, weather=setting.weather)
        )
        print(json.dumps({k: round(v, 4) for k, v in values.items()}))
        print_figures(fig)
        if args.objective != "sse":
            print(f"{args.objective} {OBJECTIVES[args.objective](fig):.2f}")
        print(f"({n} evaluations, {time.perf_counter() - t0:.0f} s)\n", flush=True)
        results.append(
            {
                "sky_model": sky,
                "weekdays_only": weekdays,
                "start_weekday": setting.start_weekday,
                "loss": loss(fig),
                "values": values,
                "figures": fig,
            }
        )
    best = min(results, key=lambda r: r["loss"])
    print(
        f"best: sky {best['sky_model']}, weekdays_only {best['weekdays_only']},"
        f" loss {best['loss']:.2f}"
    )
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
