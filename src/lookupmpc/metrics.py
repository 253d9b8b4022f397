"""KPIs of closed-loop results and comparisons of controllers: the one KPI engine.

Used alike by :func:`lookupmpc.simulate.simulate_problem`, ``lookupmpc compare``, the report and
the plots. A result (an ``xr.Dataset`` over ``time`` from :func:`lookupmpc.simulate.simulate`)
names its KPI outputs in ``attrs["kpis"]`` (JSON: KPI name -> output variable, from the spec's
``[simulation.kpis]``); the *units* of each output decide what is computed, following BOPTEST's
names where they apply:

================================ ============================= ==============================
output units                     KPI                           units of the KPI
================================ ============================= ==============================
``W m-2``                        ``ener_<name>`` (integral)    kWh/m²
``W``, ``kW``, ``MW``            ``ener_<name>`` (integral)    kWh
``kWh``, ``Wh``, ``J``, ``MJ``   ``ener_<name>`` (sum/step)    kWh
``USD h-1``                      ``cost_<name>`` (integral)    USD
``USD``                          ``cost_<name>`` (sum/step)    USD
``K`` (a deviation)              ``tdis_<name>`` (integral of  K h
                                 the absolute value)
``K h`` (discomfort per step)    ``tdis_<name>`` (sum/step)    K h
anything else (``%``, ``degC``)  ``mean_<name>`` (mean)        the output's units
================================ ============================= ==============================

Totals: ``ener_tot`` (sum of the energies, if they share units), ``cost_tot``, ``tdis_tot``;
``time_rat`` is the controller's computation time per simulated time [s/s]. ``compare`` adds
``savings`` (fraction of the reference's value of the savings KPI) and ``captured``, the share
of online MPC's savings, ``(E_base - E_x) / (E_base - E_mpc)`` (dissertation section 4.1.5).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
import xarray as xr

__all__ = [
    "KPI_UNITS",
    "captured_fraction",
    "compare",
    "kpi_kind",
    "kpi_outputs",
    "kpis",
    "savings_kpi",
]

#: Output units -> (KPI prefix, factor to the KPI's units per hour of a rate, KPI units,
#: whether the output is a rate (integrated over time) or an amount per step (summed)).
_UNITS: dict[str, tuple[str, float, str, bool]] = {
    "W m-2": ("ener", 1e-3, "kWh m-2", True),
    "W/m2": ("ener", 1e-3, "kWh m-2", True),
    "W": ("ener", 1e-3, "kWh", True),
    "kW": ("ener", 1.0, "kWh", True),
    "MW": ("ener", 1e3, "kWh", True),
    "kWh": ("ener", 1.0, "kWh", False),
    "Wh": ("ener", 1e-3, "kWh", False),
    "J": ("ener", 1 / 3.6e6, "kWh", False),
    "MJ": ("ener", 1 / 3.6, "kWh", False),
    "kWh m-2": ("ener", 1.0, "kWh m-2", False),
    "USD h-1": ("cost", 1.0, "USD", True),
    "USD/h": ("cost", 1.0, "USD", True),
    "USD": ("cost", 1.0, "USD", False),
    "K": ("tdis", 1.0, "K h", True),
    "K h": ("tdis", 1.0, "K h", False),
}

#: Units of the fixed KPI columns.
KPI_UNITS = {"time_rat": "s s-1", "hours": "h", "savings": "1", "captured": "1"}


def kpi_kind(units: str) -> tuple[str, float, str, bool]:
    """(prefix, factor, KPI units, is a rate) of an output with ``units``."""
    return _UNITS.get(units.strip(), ("mean", 1.0, units, False))


def kpi_outputs(result: xr.Dataset) -> dict[str, str]:
    """KPI name -> output variable of a result (its ``kpis`` attr; older files: ``energy``)."""
    for key in ("kpis", "energy"):
        if key in result.attrs:
            return dict(json.loads(result.attrs[key]))
    return {}


def _hours_mask(index: pd.DatetimeIndex, hours: tuple[int, int] | None, weekdays_only: bool) -> Any:
    mask = np.ones(len(index), dtype=bool)
    if hours is not None:
        mask &= (index.hour >= hours[0]) & (index.hour < hours[1])
    if weekdays_only:
        mask &= index.day_of_week < 5
    return mask


def _default_hours(result: xr.Dataset) -> tuple[int, int] | None:
    if "kpi_hours" in result.attrs:
        value = json.loads(result.attrs["kpi_hours"])
        return None if value is None else (int(value[0]), int(value[1]))
    return None


def kpis(
    result: xr.Dataset,
    *,
    period: tuple[str, str] | slice | None = None,
    hours: tuple[int, int] | str | None = "spec",
    weekdays_only: bool | None = None,
    price: float | None = None,
    outputs: Mapping[str, str] | None = None,
) -> dict[str, float]:
    """KPIs of one simulation result over a period and an hour filter.

    Parameters
    ----------
    result : xarray.Dataset
        Output of :func:`lookupmpc.simulate.simulate`.
    period : (start, end) or slice, optional
        Evaluation period (inclusive days), default the whole result.
    hours : (first, last), None or "spec"
        Evaluation hours ``first <= hour < last``; None for all hours; ``"spec"`` (default)
        the result's own ``kpi_hours`` attr (from the spec's ``simulation.hours``), else all.
    weekdays_only : bool, optional
        Count Monday-Friday only (default: the result's ``kpi_weekdays_only`` attr).
    price : float, optional
        Energy price [USD/kWh]: ``cost_tot`` = ``ener_tot`` x price.
    outputs : mapping, optional
        KPI name -> output variable (default: the result's ``kpis`` attr).

    Returns
    -------
    dict
        The KPIs of the module table, ``hours`` counted and ``time_rat``.

    Raises
    ------
    ValueError
        If no time step falls in ``period``, or a KPI output is missing from the result.
    """
    ds = result
    if period is not None:
        sl = period if isinstance(period, slice) else slice(period[0], period[1])
        ds = ds.sel(time=sl)
    index = pd.DatetimeIndex(ds["time"].values)
    if len(index) == 0:
        raise ValueError(
            f"period: no time steps of the result fall in {period!r}; the result covers"
            f" {pd.Timestamp(result['time'].values[0]).date()} to"
            f" {pd.Timestamp(result['time'].values[-1]).date()}"
        )
    if hours == "spec":
        hours = _default_hours(result)
    if weekdays_only is None:
        weekdays_only = bool(int(result.attrs.get("kpi_weekdays_only", 0)))
    step_h = 1.0 if len(index) < 2 else float((index[1] - index[0]) / pd.Timedelta(hours=1))
    mask = _hours_mask(index, hours, bool(weekdays_only))  # type: ignore[arg-type]
    names = dict(outputs) if outputs is not None else kpi_outputs(result)
    out: dict[str, float] = {}
    totals: dict[str, float] = {}
    total_units: dict[str, set[str]] = {}
    for name, var in names.items():
        if var not in ds:
            raise ValueError(
                f"kpis: output {var!r} of KPI {name!r} is not in the result; it has"
                f" {sorted(map(str, ds.data_vars))}"
            )
        units = str(ds[var].attrs.get("units", ""))
        prefix, factor, kpi_units, rate = kpi_kind(units)
        values = np.asarray(ds[var].values, dtype=float)[mask]
        if prefix == "mean":
            out[f"mean_{name}"] = float(np.nanmean(values)) if values.size else float("nan")
            continue
        if prefix == "tdis":
            values = np.abs(values)
        amount = float(np.nansum(values) * factor * (step_h if rate else 1.0))
        out[f"{prefix}_{name}"] = amount
        totals[prefix] = totals.get(prefix, 0.0) + amount
        total_units.setdefault(prefix, set()).add(kpi_units)
    for prefix, total in totals.items():
        if len(total_units[prefix]) == 1:
            out[f"{prefix}_tot"] = total
    if price is not None and "ener_tot" in out:
        out["cost_tot"] = out["ener_tot"] * price
    out["hours"] = float(np.sum(mask) * step_h)
    simulated_s = result.sizes["time"] * step_h * 3600.0
    out["time_rat"] = float(result.attrs.get("controller_seconds", 0.0)) / simulated_s
    return out


def captured_fraction(e_base: float, e_lookup: float, e_mpc: float) -> float:
    """Fraction of the MPC savings captured, ``(E_base - E_lookup) / (E_base - E_mpc)``."""
    denominator = e_base - e_mpc
    if denominator == 0 or not np.isfinite(denominator):
        return float("nan")
    return (e_base - e_lookup) / denominator


def savings_kpi(columns: Sequence[str], preferred: str | None = None) -> str | None:
    """The KPI that savings are computed on: ``preferred``, else ener_tot, cost_tot, ..."""
    if preferred is not None:
        return preferred if preferred in columns else None
    for name in ("ener_tot", "cost_tot", "tdis_tot"):
        if name in columns:
            return name
    means = [c for c in columns if str(c).startswith("mean_")]
    return means[0] if means else None


def compare(
    results: Mapping[str, xr.Dataset] | Sequence[xr.Dataset],
    *,
    reference: str = "baseline",
    best: str = "mpc",
    period: tuple[str, str] | slice | None = None,
    hours: tuple[int, int] | str | None = "spec",
    weekdays_only: bool | None = None,
    kpi: str | None = None,
) -> pd.DataFrame:
    """KPI table of several simulation results, with savings and captured MPC savings.

    Parameters
    ----------
    results : mapping name -> Dataset, or a sequence (named by their ``controller`` attr)
    reference : str
        Name of the reference (baseline) result; ``savings`` is relative to it.
    best : str
        Name of the online-MPC result; ``captured`` is the fraction of its savings.
    period, hours, weekdays_only
        See :func:`kpis`.
    kpi : str, optional
        The KPI of savings (default: the results' ``savings_kpi`` attr, else ``ener_tot``,
        ``cost_tot``, ``tdis_tot``, the first mean).

    Returns
    -------
    pandas.DataFrame
        One row per result: the KPIs, ``savings`` and ``captured`` (NaN where the reference
        or the best result is absent); ``attrs["note"]`` says over what, ``attrs["kpi"]`` which
        KPI the savings are of, ``attrs["units"]`` the units of each column.
    """
    if not isinstance(results, Mapping):
        results = {str(r.attrs.get("controller", i)): r for i, r in enumerate(results)}
    rows = {
        name: kpis(r, period=period, hours=hours, weekdays_only=weekdays_only)
        for name, r in results.items()
    }
    table = pd.DataFrame.from_dict(rows, orient="index")
    table.index.name = "controller"
    first = next(iter(results.values())) if results else None
    if kpi is None and first is not None:
        kpi = first.attrs.get("savings_kpi") or None
    chosen = savings_kpi(list(table.columns), kpi)
    nan = float("nan")
    if chosen is None:
        table["savings"] = nan
        table["captured"] = nan
    else:
        e_ref = table.loc[reference, chosen] if reference in table.index else nan
        e_best = table.loc[best, chosen] if best in table.index else nan
        table["savings"] = (e_ref - table[chosen]) / e_ref
        table["captured"] = [captured_fraction(e_ref, e, e_best) for e in table[chosen]]
    if hours == "spec":
        hours = None if first is None else _default_hours(first)
    hours_text = "all hours" if hours is None else f"hours {hours[0]} <= h < {hours[1]}"
    period_text = "the whole simulation" if period is None else f"{period}"
    table.attrs["kpi"] = chosen
    table.attrs["units"] = _column_units(table, results)
    missing = [n for n in (reference, best) if n not in table.index]
    why = ""
    if missing:
        why = (
            f" No {' and no '.join(repr(m) for m in missing)} result given, so"
            f" {'savings and captured are' if reference in missing else 'captured is'} empty."
        )
    table.attrs["note"] = (
        f"KPIs over {hours_text}{' (weekdays)' if weekdays_only else ''} of {period_text};"
        f" savings of {chosen} relative to {reference!r}; captured = fraction of the savings of"
        f" {best!r}.{why}"
    )
    return table


def _column_units(table: pd.DataFrame, results: Mapping[str, xr.Dataset]) -> dict[str, str]:
    units: dict[str, str] = dict(KPI_UNITS)
    first = next(iter(results.values()), None)
    if first is None:
        return units
    names = kpi_outputs(first)
    per_prefix: dict[str, set[str]] = {}
    for name, var in names.items():
        u = str(first[var].attrs.get("units", "")) if var in first else ""
        prefix, _f, kpi_units, _rate = kpi_kind(u)
        units[f"{prefix}_{name}"] = kpi_units
        per_prefix.setdefault(prefix, set()).add(kpi_units)
    for prefix, us in per_prefix.items():
        if len(us) == 1 and prefix != "mean":
            units[f"{prefix}_tot"] = next(iter(us))
    return {k: v for k, v in units.items() if k in table.columns}
