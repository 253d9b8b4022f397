"""The computations behind the HTTP API, free of any web framework.

Every function here takes plain Python data (as parsed from a request) and returns plain,
JSON-safe data: no NaN or infinity ever leaves this module (a missing value is ``None`` and a
flag says why), and every user error is a :class:`RequestError` that names the field (its
``loc``, as FastAPI's validation errors do), the value and what was expected. The app in
:mod:`lookupmpc.web.app` only routes requests here, so the numbers of ``POST .../control`` are
those of ``lookupmpc query`` (the same :meth:`LookupTable.interpolate` call).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..exceptions import LookupMPCError, SpecError
from ..interpolate import MultilinearInterpolator
from ..table import Interpolated, LookupTable, open_table

__all__ = [
    "Limits",
    "Registry",
    "RequestError",
    "TableEntry",
    "clean",
    "control",
    "energy",
    "forecast_conditions",
    "results_info",
    "results_series",
    "slice_data",
    "table_info",
]

_NAME_RE = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class Limits:
    """Limits on what one request may ask of the server (read-only, bounded work).

    Attributes
    ----------
    max_body_bytes : int
        Largest request body accepted; larger ones get 413. [bytes]
    max_batch : int
        Most observations in one batch control query. [1]
    max_forecast_rows : int
        Most time steps in one forecast. [1]
    max_panels : int
        Most panels in one slice. [1]
    max_series_points : int
        Most time steps in one result time-series response. [1]
    """

    max_body_bytes: int = 4_000_000
    max_batch: int = 10_000
    max_forecast_rows: int = 2_000
    max_panels: int = 16
    max_series_points: int = 20_000


class RequestError(LookupMPCError, ValueError):
    """A request the server cannot answer: HTTP ``status``, the field's ``loc`` and a message."""

    def __init__(self, loc: Sequence[str | int], msg: str, status: int = 422) -> None:
        super().__init__(msg)
        self.loc = tuple(loc)
        self.msg = msg
        self.status = status

    def detail(self) -> list[dict[str, Any]]:
        """The error in FastAPI's ``detail`` layout (a list of ``loc``/``msg``/``type``)."""
        return [{"loc": list(self.loc), "msg": self.msg, "type": "value_error"}]


def clean(value: Any) -> Any:
    """Recursively turn numpy scalars/arrays into Python data, and NaN/inf into ``None``."""
    if isinstance(value, Mapping):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return clean(value.tolist())
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value) + 0.0  # + 0.0: no "-0.0" in the answer
        return f if math.isfinite(f) else None
    if isinstance(value, str | int) or value is None:
        return value
    return str(value)


def _floats(arr: Any) -> Any:
    """A value or array of floats as JSON data: ``None`` where not finite."""
    a = np.asarray(arr, dtype=float) + 0.0  # + 0.0: no "-0.0" in the answer
    if a.ndim == 0:
        f = float(a)
        return f if math.isfinite(f) else None
    return [v if math.isfinite(v) else None for v in a.ravel().tolist()]


def _flags(arr: Any) -> Any:
    a = np.asarray(arr, dtype=bool)
    return bool(a) if a.ndim == 0 else a.ravel().tolist()


def _fmt(value: float) -> str:
    return f"{value:.6g}"


# ---------------------------------------------------------------------------- registry
@dataclass
class TableEntry:
    """A served table with what every request about it needs, computed once."""

    name: str
    table: LookupTable
    interpolator: MultilinearInterpolator
    dims: tuple[str, ...]
    coords: dict[str, np.ndarray]
    controls: list[str]
    objective: str
    outputs: list[str]
    variables: list[str]
    path: str | None = None
    units: dict[str, str] = field(default_factory=dict)
    long_names: dict[str, str] = field(default_factory=dict)
    bounds: dict[str, dict[str, Any]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def build(cls, name: str, table: LookupTable, path: str | None = None) -> TableEntry:
        ds = table.dataset
        dims, coords, variables = table.dims, table.coords, table.variables
        # The kernel of LookupTable.interpolate, over the same stacked values (see
        # :meth:`interpolate`); LookupTable re-reads its dims from the dataset on every call
        # (about 0.2 ms a query), which a server answering thousands per second avoids.
        stacked = np.stack(
            [np.asarray(ds[v].transpose(*dims).values, dtype=float) for v in variables], axis=-1
        )
        interpolator = MultilinearInterpolator([coords[d] for d in dims], stacked, names=list(dims))
        units: dict[str, str] = {}
        long_names: dict[str, str] = {}
        for var in (*table.dims, *table.variables):
            units[var] = str(ds[var].attrs.get("units", ""))
            long_names[var] = str(ds[var].attrs.get("long_name", var))
        bounds: dict[str, dict[str, Any]] = {}
        for u in table.spec.get("controls", []):
            if isinstance(u, Mapping) and "name" in u:
                bounds[str(u["name"])] = {
                    "lower": u.get("lower"),
                    "upper": u.get("upper"),
                    "values": u.get("values"),
                }
        entry = cls(
            name,
            table,
            interpolator,
            dims,
            coords,
            table.controls,
            table.objective,
            table.outputs,
            variables,
            path,
            units,
            long_names,
            bounds,
        )
        entry.info = clean(_info(entry))
        return entry

    def interpolate(
        self,
        conditions: Mapping[str, Any],
        variables: Sequence[str] | None = None,
        out_of_range: str = "clip",
    ) -> Interpolated:
        """:meth:`LookupTable.interpolate`, with the table's layout read once.

        The same points go to the same :class:`MultilinearInterpolator` kernel over the same
        values, so the numbers and flags are identical (tests/test_web_api.py checks it
        against ``LookupTable.interpolate`` and ``lookupmpc query``).
        """
        names = self.variables
        wanted = names if variables is None else list(variables)
        arrays = [np.asarray(conditions[d], dtype=float) for d in self.dims]
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
        if shape == ():
            points = np.array([[float(a) for a in arrays]])
        else:
            points = np.stack([np.broadcast_to(a, shape).ravel() for a in arrays], axis=-1)
        res = self.interpolator(points, out_of_range=out_of_range)  # type: ignore[arg-type]
        col = {n: i for i, n in enumerate(names)}
        values = {v: res.values[:, col[v]].reshape(shape) for v in wanted}
        holes = {v: res.holes[:, col[v]].reshape(shape) for v in wanted}
        clipped = {d: res.clipped[:, i].reshape(shape) for i, d in enumerate(self.dims)}
        return Interpolated(values, clipped, holes)

    @property
    def parametrization(self) -> str | None:
        """What maps forecasts to this table's conditions, as text; ``None`` if nothing.

        The places :func:`lookupmpc.parametrize.parametrization_of_spec` looks: a
        ``problem.parametrization`` reference (``"module:attr"``) or inline payload, or a
        top-level ``weather_parametrization`` entry of the spec.
        """
        spec = self.table.spec
        head = spec.get("problem", {})
        value = head.get("parametrization") if isinstance(head, Mapping) else None
        if isinstance(value, str):
            return value
        if value is not None or spec.get("weather_parametrization") is not None:
            return "weather parametrization stored in the table's spec"
        return None

    def describe(self, var: str) -> dict[str, Any]:
        return {"name": var, "units": self.units[var], "long_name": self.long_names[var]}


def _unique_name(wanted: str, taken: Iterable[str]) -> str:
    base = _NAME_RE.sub("-", wanted).strip("-.") or "table"
    taken = set(taken)
    name, i = base, 2
    while name in taken:
        name, i = f"{base}-{i}", i + 1
    return name


def _result_name(ds: xr.Dataset, path: Path | None) -> str:
    return str(ds.attrs.get("controller") or (path.stem if path else "result"))


@dataclass
class Registry:
    """The tables and closed-loop results an app serves, by URL-safe name.

    Parameters
    ----------
    tables : sequence of path or LookupTable, or mapping of str to either
        Tables to serve; names are the file stems (or the mapping's keys), made unique.
    results : sequence of path or xarray.Dataset, or mapping of str to either
        Closed-loop simulation results (from :func:`lookupmpc.simulate.simulate`), named by
        their ``controller`` attr.
    """

    tables: dict[str, TableEntry] = field(default_factory=dict)
    results: dict[str, xr.Dataset] = field(default_factory=dict)

    @classmethod
    def load(
        cls,
        tables: Sequence[str | Path | LookupTable] | Mapping[str, str | Path | LookupTable],
        results: Sequence[str | Path | xr.Dataset] | Mapping[str, str | Path | xr.Dataset] = (),
    ) -> Registry:
        reg = cls()
        items = tables.items() if isinstance(tables, Mapping) else [(None, t) for t in tables]
        for i, (key, item) in enumerate(items):
            path: str | None = None
            table: LookupTable
            if isinstance(item, LookupTable):
                table = item
                wanted = key or str(table.spec.get("problem", {}).get("name", f"table{i + 1}"))
            else:
                table = open_table(Path(item))
                path = Path(item).name  # the file name only: no server paths to clients
                wanted = key or Path(item).stem
            name = _unique_name(wanted, reg.tables)
            reg.tables[name] = TableEntry.build(name, table, path)
        if not reg.tables:
            raise SpecError("tables: expected at least one lookup table to serve, got none")
        r_items = results.items() if isinstance(results, Mapping) else [(None, r) for r in results]
        for key, r_item in r_items:
            rpath: Path | None = None
            if isinstance(r_item, xr.Dataset):
                ds = r_item
            else:
                rpath = Path(r_item)
                if not rpath.is_file():
                    raise SpecError(f"results: no such file {str(rpath)!r}")
                with xr.open_dataset(rpath) as opened:
                    ds = opened.load()
            if "time" not in ds.dims:
                raise SpecError(
                    f"results: {key or rpath!s} has no 'time' dimension; expected a closed-loop"
                    " simulation result"
                )
            reg.results[_unique_name(key or _result_name(ds, rpath), reg.results)] = ds
        return reg

    def table(self, name: str) -> TableEntry:
        entry = self.tables.get(name)
        if entry is None:
            raise RequestError(
                ["path", "name"],
                f"no table {name!r}; the served tables are {sorted(self.tables)}",
                status=404,
            )
        return entry

    def result(self, name: str) -> xr.Dataset:
        ds = self.results.get(name)
        if ds is None:
            raise RequestError(
                ["path", "name"],
                f"no result {name!r}; the served results are {sorted(self.results)}",
                status=404,
            )
        return ds


# ---------------------------------------------------------------------------- table info
def _info(entry: TableEntry) -> dict[str, Any]:
    table = entry.table
    spec = table.spec
    head = spec.get("problem", {}) if isinstance(spec.get("problem"), Mapping) else {}
    ds = table.dataset
    conditions = []
    for d, values in table.coords.items():
        conditions.append(
            {**entry.describe(d), "values": values, "min": values[0], "max": values[-1]}
        )
    controls = []
    for u in table.controls:
        b = entry.bounds.get(u, {})
        controls.append(
            {
                **entry.describe(u),
                "lower": b.get("lower"),
                "upper": b.get("upper"),
                "values": b.get("values"),
            }
        )
    ranges = {}
    for v in table.variables:
        arr = np.asarray(ds[v].values, dtype=float)
        finite = arr[np.isfinite(arr)]
        ranges[v] = (
            {"min": float(finite.min()), "max": float(finite.max())} if finite.size else None
        )
    return {
        "name": entry.name,
        "path": entry.path,
        "problem": head.get("name"),
        "description": head.get("description", ""),
        "conditions": conditions,
        "controls": controls,
        "objective": entry.describe(table.objective),
        "outputs": [entry.describe(o) for o in table.outputs],
        "ranges": ranges,
        "summary": table.summary(),
        "failures": table.failures()[:100],
        "parametrization": entry.parametrization,
    }


def table_info(entry: TableEntry) -> dict[str, Any]:
    """Conditions (grid values, units), controls (bounds, units), objective, outputs, stats."""
    return entry.info


# ---------------------------------------------------------------------------- control
def _check_conditions(entry: TableEntry, conditions: Mapping[str, Any], loc: str) -> None:
    dims = entry.dims
    unknown = [k for k in conditions if k not in dims]
    if unknown:
        raise RequestError(
            ["body", loc, unknown[0]],
            f"unknown condition {unknown[0]!r}; the table's conditions are {list(dims)}",
        )
    missing = [d for d in dims if d not in conditions]
    if missing:
        raise RequestError(
            ["body", loc],
            f"missing conditions {missing}; the table's conditions are {list(dims)}",
        )


def control(
    entry: TableEntry,
    conditions: Mapping[str, float | Sequence[float]],
    out_of_range: str = "clip",
    limits: Limits | None = None,
) -> dict[str, Any]:
    """The table's controls (and objective, outputs) at one observation or a batch.

    The numbers are those of ``lookupmpc query``: :meth:`LookupTable.interpolate` with the
    same out-of-range policy (``"clip"`` by default: conditions outside the grid are clamped
    to it and flagged in ``clipped``). A value that has no number (a failed grid point with
    weight in the interpolation, flagged in ``holes``, or a query outside the grid with
    ``out_of_range="nan"``) is ``None``.

    Parameters
    ----------
    entry : TableEntry
        The table.
    conditions : mapping of str to float or list of float
        A value for every condition (one observation), or lists of one common length (a
        batch; plain numbers broadcast against the lists).
    out_of_range : {"clip", "nan", "raise"}
        Policy outside the grid; ``"raise"`` answers 422 naming the condition.
    limits : Limits, optional
        ``max_batch`` bounds the batch size.

    Returns
    -------
    dict
        ``batch``, ``n``, ``conditions``, ``controls`` (value, units, bounds, hole flag per
        control), ``values`` and ``units`` of every variable, ``clipped`` (per condition),
        ``holes`` (per variable), ``any_clipped``, ``any_hole`` and ``warnings``.
    """
    limits = limits or Limits()
    table = entry
    _check_conditions(entry, conditions, "conditions")
    lengths = {k: len(v) for k, v in conditions.items() if isinstance(v, list | tuple)}
    batch = bool(lengths)
    n = 1
    if batch:
        sizes = sorted(set(lengths.values()))
        if len(sizes) > 1:
            raise RequestError(
                ["body", "conditions"],
                f"batch lists of different lengths {lengths}; expected one common length",
            )
        n = sizes[0]
        if n > limits.max_batch:
            name = next(iter(lengths))
            raise RequestError(
                ["body", "conditions", name],
                f"batch of {n} observations; at most {limits.max_batch} per request",
            )
    # Plain numbers broadcast against the batch lists (a batch answers lists throughout).
    arrays = {
        d: np.broadcast_to(np.asarray(v, dtype=float), (n,)) if batch else np.asarray(v, float)
        for d, v in conditions.items()
    }
    try:
        res = table.interpolate(arrays, out_of_range=out_of_range)
    except ValueError as exc:
        raise RequestError(["body", "conditions"], str(exc)) from None
    # Convert once to Python data (a single query is answered in well under a millisecond).
    values = {v: _floats(x) for v, x in res.values.items()}
    holes = {v: _flags(f) for v, f in res.holes.items()}
    clipped = {d: _flags(f) for d, f in res.clipped.items()}
    if batch:
        any_clipped: Any = np.logical_or.reduce(list(res.clipped.values())).tolist()
        any_hole: Any = np.logical_or.reduce(list(res.holes.values())).tolist()
    else:
        any_clipped, any_hole = any(clipped.values()), any(holes.values())
    controls = {}
    for u in table.controls:
        b = entry.bounds.get(u, {})
        controls[u] = {
            "value": values[u],
            "units": entry.units[u],
            "lower": b.get("lower"),
            "upper": b.get("upper"),
            "hole": holes[u],
        }
    return {
        "table": entry.name,
        "batch": batch,
        "n": n,
        "out_of_range": out_of_range,
        "conditions": {d: _floats(arrays[d]) for d in table.dims},
        "controls": controls,
        "objective": table.objective,
        "outputs": table.outputs,
        "values": values,
        "units": {v: entry.units[v] for v in values},
        "clipped": clipped,
        "holes": holes,
        "any_clipped": any_clipped,
        "any_hole": any_hole,
        "warnings": _warnings(entry, arrays, clipped, holes, batch, n, out_of_range),
    }


def _warnings(
    entry: TableEntry,
    arrays: Mapping[str, np.ndarray],
    clipped: Mapping[str, bool | list[bool]],
    holes: Mapping[str, bool | list[bool]],
    batch: bool,
    n: int,
    out_of_range: str = "clip",
) -> list[str]:
    coords = entry.coords
    out = []
    for d, flag in clipped.items():
        count = sum(flag) if isinstance(flag, list) else int(flag)
        if not count:
            continue
        lo, hi = coords[d][0], coords[d][-1]
        unit = f" {entry.units[d]}" if entry.units[d] else ""
        grid = f"[{_fmt(lo)}, {_fmt(hi)}]{unit}"
        if batch:
            out.append(f"{d}: {count} of {n} observations outside the grid {grid}")
        else:
            value = float(arrays[d])
            edge = lo if value < lo else hi
            then = (
                f"the table's value at {_fmt(edge)}{unit} is used"
                if out_of_range == "clip"
                else "no value (out_of_range 'nan')"
            )
            out.append(f"{d} = {_fmt(value)}{unit} is outside the grid {grid}; {then}")
    failed = [v for v, flag in holes.items() if (any(flag) if isinstance(flag, list) else flag)]
    if failed:
        where = "some observations are" if batch else "the conditions are"
        out.append(f"{where} next to a failed grid point: no value for {', '.join(failed)}")
    return out


# ---------------------------------------------------------------------------- slice
def _parse_fix(items: Sequence[str], entry: TableEntry) -> dict[str, float]:
    dims = entry.dims
    fixed: dict[str, float] = {}
    for i, item in enumerate(items):
        name, sep, text = item.replace("=", ":", 1).partition(":")
        if not sep:
            raise RequestError(
                ["query", "fix", i], f"expected name:value (e.g. {dims[0]}:1.5), got {item!r}"
            )
        if name not in dims:
            raise RequestError(
                ["query", "fix", i],
                f"unknown condition {name!r}; the table's conditions are {list(dims)}",
            )
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise RequestError(
                ["query", "fix", i], f"{name}: expected a finite number, got {text!r}"
            )
        fixed[name] = value
    return fixed


def _spread(values: np.ndarray, k: int) -> np.ndarray:
    if values.size <= k:
        return values
    idx = np.unique(np.round(np.linspace(0, values.size - 1, k)).astype(int))
    return values[idx]


def _parse_panels(items: Sequence[str], entry: TableEntry) -> dict[str, np.ndarray]:
    dims = entry.dims
    if len(items) > 2:
        raise RequestError(["query", "panel"], f"at most two panel conditions, got {len(items)}")
    panels: dict[str, np.ndarray] = {}
    for i, item in enumerate(items):
        name, sep, text = item.partition(":")
        if name not in dims:
            raise RequestError(
                ["query", "panel", i],
                f"unknown condition {name!r}; the table's conditions are {list(dims)}",
            )
        if name in panels:
            raise RequestError(["query", "panel", i], f"condition {name!r} given twice")
        if not sep or not text.strip():
            panels[name] = _spread(entry.coords[name], 3)
            continue
        try:
            values = np.array([float(t) for t in text.split(",") if t.strip()], dtype=float)
        except ValueError:
            values = np.array([math.nan])
        if values.size == 0 or not np.all(np.isfinite(values)):
            raise RequestError(
                ["query", "panel", i],
                f"{name}: expected comma-separated finite numbers, got {text!r}",
            )
        panels[name] = values
    return panels


def slice_data(
    entry: TableEntry,
    var: str,
    x: str,
    hue: str | None = None,
    fix: Sequence[str] = (),
    panel: Sequence[str] = (),
    limits: Limits | None = None,
) -> dict[str, Any]:
    """A slice through the table for a plot (dissertation section 3.6, Figures 13-14).

    ``var`` over the grid values of condition ``x``, one series per grid value of ``hue``
    (if given), one panel per value of up to two ``panel`` conditions; every other condition
    is held at its ``fix`` value (default: the middle grid value), which may lie between grid
    values (multilinear interpolation, clipped to the grid and flagged). Because the
    interpolation is linear between grid values of ``x``, the series at the grid values of
    ``x`` describe the slice exactly.

    Parameters
    ----------
    entry : TableEntry
    var : str
        A control, the objective or an output.
    x, hue : str
        Conditions on the horizontal axis and per series.
    fix : sequence of str
        ``"name:value"`` for conditions held fixed.
    panel : sequence of str
        ``"name"`` (three grid values spread over the axis) or ``"name:v1,v2,..."``.
    limits : Limits, optional
        ``max_panels`` bounds the number of panels.

    Returns
    -------
    dict
        ``var``, ``x``, ``hue`` (descriptions with values), ``fixed``, ``clipped`` (fixed
        conditions outside the grid), ``range`` (the variable over the whole table, for a
        steady axis) and ``panels``: each with its ``fixed`` values and ``series`` of ``y``
        (``None`` at holes) and ``holes`` flags.
    """
    limits = limits or Limits()
    table = entry
    dims = table.dims
    if var not in table.variables:
        raise RequestError(
            ["query", "var"], f"unknown variable {var!r}; expected one of {table.variables}"
        )
    if x not in dims:
        raise RequestError(
            ["query", "x"], f"unknown condition {x!r}; the table's conditions are {list(dims)}"
        )
    if hue is not None and hue not in dims:
        raise RequestError(
            ["query", "hue"],
            f"unknown condition {hue!r}; the table's conditions are {list(dims)}",
        )
    if hue == x:
        raise RequestError(["query", "hue"], f"hue {hue!r} is also the x axis")
    fixed = _parse_fix(fix, entry)
    panels = _parse_panels(panel, entry)
    for where, name in (("x", x), ("hue", hue)):
        if name is not None and name in fixed:
            raise RequestError(["query", "fix"], f"{name!r} is the {where} axis; cannot fix it")
        if name is not None and name in panels:
            raise RequestError(["query", "panel"], f"{name!r} is the {where} axis")
    for name in panels:
        if name in fixed:
            raise RequestError(["query", "fix"], f"{name!r} is a panel condition; cannot fix it")
    n_panels = math.prod(v.size for v in panels.values())
    if n_panels > limits.max_panels:
        raise RequestError(["query", "panel"], f"{n_panels} panels; at most {limits.max_panels}")
    coords = table.coords
    hue_values = coords[hue] if hue is not None else np.array([math.nan])
    pnames = list(panels)
    # Query axes: (panel 1, panel 2, hue, x); scalars broadcast.
    conditions: dict[str, Any] = {}
    used: dict[str, float] = {}
    for d in dims:
        if d == x:
            conditions[d] = coords[d].reshape(1, 1, 1, -1)
        elif d == hue:
            conditions[d] = coords[d].reshape(1, 1, -1, 1)
        elif d in panels:
            pshape = [1, 1, 1, 1]
            pshape[pnames.index(d)] = -1
            conditions[d] = panels[d].reshape(pshape)
        else:
            value = fixed.get(d, float(coords[d][len(coords[d]) // 2]))
            conditions[d] = np.array(value)
            used[d] = value
    # Give every axis its full length so the query shape is (p1, p2, hue, x) even if absent.
    shape = (
        panels[pnames[0]].size if pnames else 1,
        panels[pnames[1]].size if len(pnames) > 1 else 1,
        hue_values.size,
        coords[x].size,
    )
    conditions = {
        d: np.broadcast_to(np.asarray(v, dtype=float), shape) for d, v in conditions.items()
    }
    res = table.interpolate(conditions, variables=[var], out_of_range="clip")
    values = res.values[var]
    holes = res.holes[var]
    clipped = [d for d in used if bool(np.any(res.clipped[d]))]
    out_panels = []
    for i in range(shape[0]):
        for j in range(shape[1]):
            pfixed = {}
            if pnames:
                pfixed[pnames[0]] = float(panels[pnames[0]][i])
            if len(pnames) > 1:
                pfixed[pnames[1]] = float(panels[pnames[1]][j])
            series = [
                {
                    "hue": None if hue is None else float(hue_values[k]),
                    "y": _floats(values[i, j, k]),
                    "holes": _flags(holes[i, j, k]),
                }
                for k in range(shape[2])
            ]
            out_panels.append({"fixed": pfixed, "series": series})
    var_info = entry.describe(var)
    if var in entry.bounds:
        var_info.update(lower=entry.bounds[var].get("lower"), upper=entry.bounds[var].get("upper"))
    return clean(
        {
            "table": entry.name,
            "var": var_info,
            "x": {**entry.describe(x), "values": coords[x]},
            "hue": None if hue is None else {**entry.describe(hue), "values": coords[hue]},
            "panel_conditions": [entry.describe(p) for p in pnames],
            "fixed": used,
            "clipped": clipped,
            "range": entry.info["ranges"].get(var),
            "panels": out_panels,
        }
    )


# ---------------------------------------------------------------------------- forecast
def forecast_conditions(
    entry: TableEntry, forecast: Mapping[str, Sequence[Any]], limits: Limits | None = None
) -> dict[str, Any]:
    """The grid conditions of a forecast, through the problem's parametrization.

    Calls ``lookupmpc.parametrize.conditions_from_forecast(spec, frame)`` with the table's
    problem spec and the forecast as a :class:`pandas.DataFrame` indexed by ``time``
    (dissertation chapter 5: the few grid conditions are computed from the many inputs).

    Raises
    ------
    RequestError
        404 if the table's problem has no parametrization; 422 for a bad forecast; 501 if
        ``lookupmpc.parametrize.conditions_from_forecast`` is not available in this install.
    """
    import pandas as pd

    limits = limits or Limits()
    if entry.parametrization is None:
        raise RequestError(
            ["path", "name"],
            f"table {entry.name!r}: its problem has no parametrization (problem.parametrization"
            " is not set), so there is no forecast to conditions mapping; post the conditions"
            " to /control instead",
            status=404,
        )
    if "time" not in forecast:
        raise RequestError(["body", "forecast", "time"], "missing; expected a list of times")
    lengths = {k: len(v) for k, v in forecast.items()}
    if len(set(lengths.values())) > 1:
        raise RequestError(
            ["body", "forecast"], f"columns of different lengths {lengths}; expected one length"
        )
    n = lengths["time"]
    if n == 0 or n > limits.max_forecast_rows:
        raise RequestError(
            ["body", "forecast", "time"],
            f"{n} time steps; expected 1 to {limits.max_forecast_rows}",
        )
    if not all(isinstance(t, str) for t in forecast["time"]):
        raise RequestError(["body", "forecast", "time"], "expected ISO 8601 strings")
    try:
        index = pd.DatetimeIndex(pd.to_datetime(list(forecast["time"]), format="ISO8601"))
    except (ValueError, TypeError, OverflowError) as exc:
        raise RequestError(
            ["body", "forecast", "time"], f"expected ISO 8601 times, got an unreadable one ({exc})"
        ) from None
    columns: dict[str, np.ndarray] = {}
    for k, v in forecast.items():
        if k == "time":
            continue
        try:
            columns[k] = np.asarray(v, dtype=float)
        except (ValueError, TypeError):
            raise RequestError(["body", "forecast", k], "expected a list of numbers") from None
    frame = pd.DataFrame(columns, index=index)
    frame.index.name = "time"
    try:
        import importlib

        func = importlib.import_module("lookupmpc.parametrize").conditions_from_forecast
    except (ImportError, AttributeError):
        raise RequestError(
            ["path", "name"],
            "forecasts are not supported by this install: lookupmpc.parametrize."
            "conditions_from_forecast is not available",
            status=501,
        ) from None
    try:
        result = func(entry.table.spec, frame)
    except (LookupMPCError, ValueError, TypeError, KeyError) as exc:
        raise RequestError(["body", "forecast"], str(exc)) from None
    if hasattr(result, "to_dict") and hasattr(result, "columns"):  # a DataFrame
        result = {c: result[c].to_numpy() for c in result.columns}
    elif hasattr(result, "to_dict"):  # a Series
        result = result.to_dict()
    conditions = {str(k): _floats(v) for k, v in dict(result).items()}
    return {"table": entry.name, "conditions": conditions, "n": n}


# ---------------------------------------------------------------------------- results
def _var_info(ds: xr.Dataset, name: str) -> dict[str, Any]:
    attrs = ds[name].attrs
    return {
        "name": name,
        "units": str(attrs.get("units", "")),
        "long_name": str(attrs.get("long_name", name)),
    }


def results_info(results: Mapping[str, xr.Dataset]) -> list[dict[str, Any]]:
    """Name, controller, span and time-series variables of every served result."""
    out = []
    for name, ds in results.items():
        times = ds["time"].values
        out.append(
            {
                "name": name,
                "controller": str(ds.attrs.get("controller", name)),
                "n": int(ds.sizes["time"]),
                "start": str(np.datetime_as_string(times[0], unit="m")) if times.size else None,
                "end": str(np.datetime_as_string(times[-1], unit="m")) if times.size else None,
                "variables": [
                    _var_info(ds, str(v)) for v in ds.data_vars if ds[v].dims == ("time",)
                ],
            }
        )
    return out


def results_series(
    ds: xr.Dataset,
    variables: Sequence[str],
    start: str | None = None,
    end: str | None = None,
    limits: Limits | None = None,
) -> dict[str, Any]:
    """Time series of some variables of one result (``None`` where NaN)."""
    limits = limits or Limits()
    names = [str(v) for v in ds.data_vars if ds[v].dims == ("time",)]
    for i, v in enumerate(variables):
        if v not in names:
            raise RequestError(
                ["query", "var", i], f"unknown variable {v!r}; expected one of {names}"
            )
    try:
        sel = ds.sel(time=slice(start, end)) if (start or end) else ds
    except (ValueError, TypeError, KeyError) as exc:
        raise RequestError(["query", "start"], f"unreadable start/end ({exc})") from None
    n = int(sel.sizes["time"])
    if n > limits.max_series_points:
        raise RequestError(
            ["query", "start"],
            f"{n} time steps; at most {limits.max_series_points} (narrow start/end)",
        )
    return clean(
        {
            "time": [str(t) for t in np.datetime_as_string(sel["time"].values, unit="m")],
            "series": {v: _floats(sel[v].values) for v in variables},
            "variables": [_var_info(ds, v) for v in variables],
            "clipped": _flags(sel["clipped"].values.astype(bool)) if "clipped" in sel else None,
        }
    )


def energy(results: Mapping[str, xr.Dataset]) -> dict[str, Any]:
    """Energy by end use per controller (:func:`lookupmpc.plotting.energy_by_end_use`)."""
    from ..plotting import energy_by_end_use

    if not results:
        raise RequestError(["path"], "no closed-loop results are served", status=404)
    try:
        frame = energy_by_end_use(dict(results))
    except (SpecError, ValueError) as exc:
        raise RequestError(["path"], str(exc), status=404) from None
    end_uses = [c for c in frame.columns if c != "hours"]
    units = dict(frame.attrs.get("units", {}))
    return clean(
        {
            "controllers": [str(i) for i in frame.index],
            "end_uses": end_uses,
            "units": {c: str(units.get(c, "")) for c in end_uses},
            "values": {str(i): {c: frame.loc[i, c] for c in end_uses} for i in frame.index},
            "hours": {str(i): frame.loc[i, "hours"] for i in frame.index}
            if "hours" in frame.columns
            else None,
            "span": frame.attrs.get("span"),
        }
    )
