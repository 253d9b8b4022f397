"""The lookup table: optimal controls over the conditions grid, as a labeled N-D dataset.

Step 3 of the method (dissertation section 3.5): the optima of every grid point are stored as
an N-D table whose dimensions are the conditions; multilinear interpolation over it is the
controller. :class:`LookupTable` wraps an :class:`xarray.Dataset` by composition:

* dims: the condition names, with their grid values as coordinates;
* variables: each control, the objective, the recorded outputs, ``status`` (0 ok, 1 failed,
  2 not solved) and ``nfev`` (model evaluations of that point);
* attrs: ``units``/``long_name`` on every coordinate and variable (CF conventions); on the
  dataset, the problem spec as a JSON string (``spec``), ``objective``, ``controls`` and
  ``outputs`` (JSON lists), ``lookupmpc_format`` (the format version checked by
  :func:`open_table`) and solve statistics.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike, NDArray

from .exceptions import SpecError, TableFormatError
from .interpolate import MultilinearInterpolator, OutOfRange

if TYPE_CHECKING:
    from .problem import Problem

__all__ = ["FORMAT_VERSION", "Interpolated", "LookupTable", "open_table"]

#: Version of the on-disk layout; bumped on incompatible changes, checked by open_table.
FORMAT_VERSION = 1

STATUS_OK, STATUS_FAILED, STATUS_MISSING = 0, 1, 2
STATUS_MEANINGS = "ok failed not_solved"


@dataclass(frozen=True)
class TableOptions:
    """The sub-tables of a table solved with discrete controls (dissertation 7.9.2).

    Attributes
    ----------
    n_options : int
        Number C of combinations of the discrete controls' values.
    objective : ndarray, shape (*grid, C)
        Each combination's optimal objective (NaN where it failed).
    continuous : dict of str to ndarray, shape (*grid, C)
        Each combination's optimal continuous controls.
    continuous_names : list of str
        The continuous controls, in the table's control order.
    discrete_values : dict of str to ndarray, shape (C,)
        The value of each discrete control in each combination.
    """

    n_options: int
    objective: NDArray[np.float64]
    continuous: dict[str, NDArray[np.float64]]
    continuous_names: list[str]
    discrete_values: dict[str, NDArray[np.float64]]


@dataclass(frozen=True)
class Interpolated:
    """Result of :meth:`LookupTable.interpolate`.

    Attributes
    ----------
    values : dict of str to ndarray
        Interpolated value of each requested variable, in the broadcast shape of the query.
        NaN where a hole (failed grid point) has weight in the interpolation, and for
        ``out_of_range="nan"`` outside the grid.
    clipped : dict of str to ndarray of bool
        For each condition, where the query lay outside the grid on that axis.
    holes : dict of str to ndarray of bool
        For each variable, where the result is NaN because of a failed grid point.
    """

    values: dict[str, NDArray[np.float64]]
    clipped: dict[str, NDArray[np.bool_]]
    holes: dict[str, NDArray[np.bool_]]

    @property
    def any_clipped(self) -> NDArray[np.bool_]:
        """Where any condition was clipped."""
        return np.logical_or.reduce(list(self.clipped.values()))

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        return self.values[name]


class LookupTable:
    """A solved lookup table (composition around :class:`xarray.Dataset`).

    Parameters
    ----------
    dataset : xarray.Dataset
        A dataset of the layout described in the module docstring (as written by
        :func:`lookupmpc.solve` or read by :func:`open_table`).

    Raises
    ------
    TableFormatError
        If the dataset lacks the attrs or variables of a lookup table, or has another format
        version.
    """

    def __init__(self, dataset: xr.Dataset) -> None:
        if not isinstance(dataset, xr.Dataset):
            raise TableFormatError(f"dataset: expected an xarray.Dataset, got {type(dataset)}")
        attrs = dataset.attrs
        version = attrs.get("lookupmpc_format")
        if version is None:
            raise TableFormatError("dataset.attrs['lookupmpc_format']: missing; not a lookup table")
        if int(version) != FORMAT_VERSION:
            raise TableFormatError(
                f"dataset.attrs['lookupmpc_format']: this release reads format {FORMAT_VERSION},"
                f" got {version}"
            )
        for key in ("objective", "controls", "outputs"):
            if key not in attrs:
                raise TableFormatError(f"dataset.attrs[{key!r}]: missing")
        for name in (*self._json_list(attrs["controls"]), attrs["objective"], "status"):
            if name not in dataset.data_vars:
                raise TableFormatError(f"dataset: variable {name!r} missing")
        for dim in dataset["status"].dims:
            coord = np.asarray(dataset[dim].values, dtype=float)
            if coord.size > 1 and not np.all(np.diff(coord) > 0):
                raise TableFormatError(f"coordinate {dim!r}: values must be strictly increasing")
        self._ds = dataset

    @classmethod
    def from_arrays(
        cls,
        conditions: Mapping[str, ArrayLike],
        data: Mapping[str, ArrayLike],
        *,
        controls: Sequence[str],
        objective: str,
        outputs: Sequence[str] = (),
        status: ArrayLike | None = None,
        nfev: ArrayLike | None = None,
        units: Mapping[str, str] | None = None,
        long_names: Mapping[str, str] | None = None,
        attrs: Mapping[str, Any] | None = None,
    ) -> LookupTable:
        """Build a table from grid axes and arrays of the grid's shape.

        Parameters
        ----------
        conditions : mapping of str to array_like
            Grid axes in order, name -> strictly increasing values.
        data : mapping of str to array_like
            Every control, the objective and the outputs, each of shape ``(len(axis), ...)``.
        controls, objective, outputs
            Which variables of ``data`` play which role.
        status, nfev : array_like, optional
            Per-point status (0 ok, 1 failed, 2 not solved; default: 1 where the objective is
            NaN, else 0) and evaluation counts.
        units, long_names : mapping of str to str, optional
            CF attrs of conditions and variables.
        attrs : mapping, optional
            Extra dataset attrs (e.g. ``spec``, ``solve_seconds``); dicts and lists are stored
            as JSON strings, booleans as 0/1 (NetCDF attrs cannot hold them).
        """
        units = dict(units or {})
        long_names = dict(long_names or {})
        dims = list(conditions)
        coords = {
            d: (d, np.asarray(v, dtype=float), cls._cf(d, units, long_names))
            for d, v in conditions.items()
        }
        shape = tuple(len(np.atleast_1d(np.asarray(v))) for v in conditions.values())
        variables: dict[str, Any] = {}
        for name in (*controls, objective, *outputs):
            if name not in data:
                raise SpecError(f"data: variable {name!r} missing")
            arr = np.asarray(data[name], dtype=float)
            if arr.shape != shape:
                raise SpecError(f"data[{name!r}]: expected shape {shape}, got {arr.shape}")
            variables[name] = (dims, arr, cls._cf(name, units, long_names))
        if status is None:
            status = np.where(np.isnan(np.asarray(data[objective], dtype=float)), 1, 0)
        variables["status"] = (
            dims,
            np.asarray(status, dtype=np.int8).reshape(shape),
            {
                "long_name": "Optimization status of the grid point",
                "flag_values": np.array([0, 1, 2], dtype=np.int8),
                "flag_meanings": STATUS_MEANINGS,
            },
        )
        if nfev is not None:
            variables["nfev"] = (
                dims,
                np.asarray(nfev, dtype=np.int64).reshape(shape),
                {"long_name": "Model evaluations of the grid point", "units": "1"},
            )
        ds_attrs: dict[str, Any] = {
            "lookupmpc_format": FORMAT_VERSION,
            "objective": objective,
            "controls": json.dumps(list(controls)),
            "outputs": json.dumps(list(outputs)),
            "Conventions": "CF-1.8",
        }
        for key, value in (attrs or {}).items():
            ds_attrs[key] = cls._attr(value)
        return cls(xr.Dataset(variables, coords=coords, attrs=ds_attrs))

    @staticmethod
    def _cf(name: str, units: Mapping[str, str], long_names: Mapping[str, str]) -> dict[str, str]:
        return {"units": units.get(name, ""), "long_name": long_names.get(name, name)}

    @staticmethod
    def _attr(value: Any) -> Any:
        if isinstance(value, bool):
            return int(value)
        if isinstance(value, dict | list | tuple) or value is None:
            return json.dumps(value)
        return value

    @staticmethod
    def _json_list(value: Any) -> list[str]:
        return list(json.loads(value)) if isinstance(value, str) else list(value)

    # ------------------------------------------------------------------ views
    @property
    def dataset(self) -> xr.Dataset:
        """The underlying dataset (do not modify in place)."""
        return self._ds

    @cached_property
    def dims(self) -> tuple[str, ...]:
        """The condition names, in grid order."""
        return tuple(str(d) for d in self._ds["status"].dims)

    @cached_property
    def coords(self) -> dict[str, NDArray[np.float64]]:
        return {d: np.asarray(self._ds[d].values, dtype=float) for d in self.dims}

    @cached_property
    def shape(self) -> tuple[int, ...]:
        return tuple(self._ds.sizes[d] for d in self.dims)

    @cached_property
    def controls(self) -> list[str]:
        return self._json_list(self._ds.attrs["controls"])

    @cached_property
    def objective(self) -> str:
        return str(self._ds.attrs["objective"])

    @cached_property
    def outputs(self) -> list[str]:
        return self._json_list(self._ds.attrs["outputs"])

    @cached_property
    def variables(self) -> list[str]:
        """Interpolable variables: controls, objective, outputs."""
        return [*self.controls, self.objective, *self.outputs]

    @property
    def spec(self) -> dict[str, Any]:
        """The problem spec the table was solved from (plain data)."""
        return dict(json.loads(self._ds.attrs.get("spec", "{}")))

    def problem(self) -> Problem:
        """Rebuild the :class:`~lookupmpc.problem.Problem` (imports the model)."""
        from .problem import Problem

        return Problem.from_dict(self.spec)

    @property
    def status(self) -> NDArray[np.int8]:
        return np.asarray(self._ds["status"].values)

    @property
    def discrete_controls(self) -> list[str]:
        """Controls solved as separate sub-tables, one per value (empty if none)."""
        return self._json_list(self._ds.attrs.get("discrete_controls", "[]"))

    @cached_property
    def options(self) -> TableOptions | None:
        """The per-combination sub-tables of the discrete controls, or None."""
        discrete = self.discrete_controls
        if not discrete or "option" not in self._ds.dims:
            return None
        dims = (*self.dims, "option")
        ds = self._ds
        continuous = [u for u in self.controls if u not in discrete]
        return TableOptions(
            n_options=int(ds.sizes["option"]),
            objective=np.asarray(ds["option_objective"].transpose(*dims).values, dtype=float),
            continuous={
                u: np.asarray(ds[f"option_{u}"].transpose(*dims).values, dtype=float)
                for u in continuous
            },
            continuous_names=continuous,
            discrete_values={
                u: np.asarray(ds[f"option_{u}"].values, dtype=float) for u in discrete
            },
        )

    def __getitem__(self, name: str) -> xr.DataArray:
        """The labelled :class:`xarray.DataArray` of a variable (``table["u_shading"]``)."""
        if name not in self._ds.variables:
            raise KeyError(
                f"{name!r}: not a variable of the table; it has"
                f" {sorted(map(str, self._ds.data_vars))}"
            )
        return self._ds[name]

    def sel(self, **indexers: Any) -> xr.Dataset:
        """Select grid values by label (``table.sel(temp_air=20)``), as ``Dataset.sel``."""
        return self._ds.sel(**indexers)

    def _repr_html_(self) -> str:
        """A short HTML summary for Jupyter."""
        import html

        from .units import format_units

        s = self.summary()
        rows = "".join(
            f"<tr><td>{html.escape(str(self._ds[d].attrs.get('long_name', d)))}"
            f" (<code>{html.escape(d)}</code>)</td><td>{n}</td><td>"
            f"{html.escape(format_units(str(self._ds[d].attrs.get('units', ''))))}</td></tr>"
            for d, n in s["dims"].items()
        )
        return (
            f"<div><b>LookupTable</b> {html.escape(str(self._ds.attrs.get('problem', '')))}: "
            f"{s['points']} points ({s['failed']} failed, {s['not_solved']} not solved); "
            f"controls {html.escape(', '.join(self.controls))}; objective "
            f"{html.escape(self.objective)}<table><tr><th>condition</th><th>values</th>"
            f"<th>units</th></tr>{rows}</table></div>"
        )

    def summary(self) -> dict[str, Any]:
        """Solve statistics: points, failures, missing, evaluations, wall time."""
        status = self.status
        out: dict[str, Any] = {
            "dims": {d: int(n) for d, n in zip(self.dims, self.shape, strict=True)},
            "points": int(status.size),
            "ok": int(np.sum(status == STATUS_OK)),
            "failed": int(np.sum(status == STATUS_FAILED)),
            "not_solved": int(np.sum(status == STATUS_MISSING)),
        }
        if "nfev" in self._ds:
            out["evaluations"] = int(np.nansum(self._ds["nfev"].values))
        for key in ("solve_seconds", "problem_hash", "distinct_points"):
            if key in self._ds.attrs:
                out[key] = self._ds.attrs[key]
        obj = np.asarray(self._ds[self.objective].values, dtype=float)
        if np.isfinite(obj).any():
            out["objective_min"] = float(np.nanmin(obj))
            out["objective_max"] = float(np.nanmax(obj))
            out["objective_mean"] = float(np.nanmean(obj))
        return out

    def failures(self) -> list[dict[str, Any]]:
        """Conditions and error text of every failed grid point."""
        status = self.status
        errors = self._ds["error"].values if "error" in self._ds else None
        out = []
        for idx in zip(*np.nonzero(status == STATUS_FAILED), strict=True):
            item: dict[str, Any] = {
                d: float(self.coords[d][i]) for d, i in zip(self.dims, idx, strict=True)
            }
            if errors is not None:
                item["error"] = str(errors[idx])
            out.append(item)
        return out

    def __repr__(self) -> str:
        s = self.summary()
        grid = " x ".join(f"{d}[{n}]" for d, n in s["dims"].items())
        return (
            f"<LookupTable {grid}: {s['points']} points ({s['failed']} failed,"
            f" {s['not_solved']} not solved); controls {self.controls}; objective"
            f" {self.objective!r}>"
        )

    # ------------------------------------------------------------------ interpolation
    @cached_property
    def _interpolator(self) -> MultilinearInterpolator:
        names = self.variables
        stacked = np.stack(
            [np.asarray(self._ds[v].transpose(*self.dims).values, dtype=float) for v in names],
            axis=-1,
        )
        return MultilinearInterpolator(
            [self.coords[d] for d in self.dims], stacked, names=list(self.dims)
        )

    def query_points(
        self, conditions: Mapping[str, ArrayLike]
    ) -> tuple[NDArray[np.float64], tuple[int, ...]]:
        """Stack a mapping of condition arrays into ``(k, ndim)`` points and the query shape."""
        missing = [d for d in self.dims if d not in conditions]
        if missing:
            raise SpecError(
                f"conditions: missing {missing}; the table's conditions are {list(self.dims)}"
            )
        arrays = [np.asarray(conditions[d], dtype=float) for d in self.dims]
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
        if shape == ():
            return np.array([[float(a) for a in arrays]]), shape
        points = np.stack([np.broadcast_to(a, shape).ravel() for a in arrays], axis=-1)
        return points, shape

    def interpolate(
        self,
        conditions: Mapping[str, ArrayLike],
        variables: Sequence[str] | None = None,
        out_of_range: OutOfRange = "clip",
    ) -> Interpolated:
        """Multilinear interpolation of the table at the given conditions.

        Outside the grid, ``out_of_range`` decides: ``"clip"`` (default) clamps each condition
        to its axis and reports it in ``clipped``; ``"nan"`` returns NaN there; ``"raise"``
        raises ``ValueError`` naming the condition. A failed grid point (a hole) that carries
        weight in the interpolation makes the result NaN and is reported in ``holes``; it is
        never silently filled.

        Parameters
        ----------
        conditions : mapping of str to array_like
            A value or array for every condition of the table (extra keys are ignored);
            arrays broadcast against each other.
        variables : sequence of str, optional
            Variables to return; default all of :attr:`variables`.
        out_of_range : {"clip", "nan", "raise"}
            Policy outside the grid.

        Returns
        -------
        Interpolated
        """
        names = self.variables
        wanted = names if variables is None else list(variables)
        for v in wanted:
            if v not in names:
                raise SpecError(f"variables: unknown {v!r}; expected some of {names}")
        points, shape = self.query_points(conditions)
        res = self._interpolator(points, out_of_range=out_of_range)
        col = {n: i for i, n in enumerate(names)}
        values = {v: res.values[:, col[v]].reshape(shape) for v in wanted}
        holes = {v: res.holes[:, col[v]].reshape(shape) for v in wanted}
        clipped = {d: res.clipped[:, i].reshape(shape) for i, d in enumerate(self.dims)}
        return Interpolated(values, clipped, holes)

    # ------------------------------------------------------------------ I/O
    def to_netcdf(self, path: str | Path) -> Path:
        """Write the table to a NetCDF file (returns the path)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._ds.to_netcdf(path)
        return path

    def to_dataframe(self) -> Any:
        """All grid points as a :class:`pandas.DataFrame` (one row per point)."""
        return self._ds.to_dataframe().reset_index()

    def to_csv(self, path: str | Path) -> Path:
        """Write every grid point as a CSV row (conditions, then variables)."""
        path = Path(path)
        self.to_dataframe().to_csv(path, index=False)
        return path


def open_table(path: str | Path) -> LookupTable:
    """Read a lookup table written by :meth:`LookupTable.to_netcdf`.

    Raises
    ------
    TableFormatError
        If the file is missing, not NetCDF, or not a lookup table of this format version.
    """
    path = Path(path)
    if not path.is_file():
        raise TableFormatError(f"table: no such file {str(path)!r}")
    with path.open("rb") as fh:
        head = fh.read(16)
    if head == b"SQLite format 3\x00":
        raise TableFormatError(
            f"table: {str(path)!r} is an SQLite file (a result store?); expected a lookup table"
            " (NetCDF, .nc, written by lookupmpc solve --out)"
        )
    try:
        with xr.open_dataset(path) as ds:
            loaded = ds.load()
    except (OSError, ValueError) as exc:
        reason = str(exc).split(". ")[0].splitlines()[0] if str(exc) else type(exc).__name__
        raise TableFormatError(
            f"table: {str(path)!r} is not a readable NetCDF file ({reason}); expected a lookup"
            " table (.nc)"
        ) from None
    return LookupTable(loaded)
