"""The control problem: conditions grid, controls, model, objective, optimizer settings.

This is step 1 of the method (dissertation section 3.2): at every point of a rectilinear grid
of *conditions* (current and forecast disturbances, initial states) find the controls that
minimize one output of a black-box simulation *model*. A :class:`Problem` is built in Python or
loaded from TOML (:meth:`Problem.from_toml`), with the same validation either way, and is
frozen once built. Every validation error is a :class:`~lookupmpc.exceptions.SpecError` whose
message names the field, the value and what was expected.

TOML layout::

    [problem]
    name = "facade"
    objective = "total_power"           # one model output, minimized
    outputs = ["heating_power"]         # other outputs recorded at the optimum

    [model]
    type = "python"
    function = "lookupmpc.cases.facade_model:facade_model"
    [model.parameters]
    penalty_weight = 1.0

    [[conditions]]
    name = "temp_air"
    units = "degC"
    long_name = "Ambient dry-bulb temperature"
    start = 0
    stop = 30
    step = 2                            # or: values = [0, 2, 4]
    # affects_optimum = false           # e.g. a forecast beyond the objective's window:
                                        # solved at the first value, copied along the axis

    [[controls]]
    name = "u_shading"
    lower = 0
    upper = 1
    initial = 0.5
    step = 0.25                         # or: values = [0, 1] for a discrete control

    [optimizer]
    method = "hooke_jeeves"
    number_of_step_reduction = 5
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import ArrayLike, NDArray

from .exceptions import SpecError
from .models import ModelAdapter, model_from_spec
from .models.python import resolve_reference
from .optimize.base import ControlBounds, OptimizerSettings
from .scenario import Simulation

__all__ = ["Condition", "Control", "Problem"]

SPEC_VERSION = 1


def _check_keys(table: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    if not isinstance(table, Mapping):
        raise SpecError(f"{where}: expected a table, got {type(table).__name__}")
    allowed = set(allowed)
    for key in table:
        if key not in allowed:
            raise SpecError(f"{where}: unknown key {key!r}; expected one of {sorted(allowed)}")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise SpecError(f"{where}: expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise SpecError(f"{where}: expected a finite number, got {value!r}")
    return x


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise SpecError(f"{where}: expected a string, got {value!r}")
    return value


def _name(value: Any, where: str) -> str:
    name = _string(value, where)
    if not name.isidentifier():
        raise SpecError(f"{where}: expected an identifier (letters, digits, _), got {name!r}")
    return name


def _increasing(values: Any, where: str) -> tuple[float, ...]:
    if isinstance(values, str) or not isinstance(values, Sequence | np.ndarray):
        raise SpecError(f"{where}: expected a list of numbers, got {values!r}")
    out = tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(values))
    if not out:
        raise SpecError(f"{where}: expected at least one value, got an empty list")
    for i in range(1, len(out)):
        if not out[i] > out[i - 1]:
            raise SpecError(
                f"{where}: values must be strictly increasing, but [{i - 1}] = {out[i - 1]:g}"
                f" and [{i}] = {out[i]:g}"
            )
    return out


def _arange(start: float, stop: float, step: float, where: str) -> tuple[float, ...]:
    if step <= 0:
        raise SpecError(f"{where}.step: expected a positive number, got {step:g}")
    if stop < start:
        raise SpecError(f"{where}.stop: expected >= start ({start:g}), got {stop:g}")
    count = math.floor((stop - start) / step + 1e-9) + 1
    # Round to the step's decimals so 0.1-steps give 0.3, not 0.30000000000000004.
    return tuple(float(np.round(start + i * step, 12)) for i in range(count))


@dataclass(frozen=True)
class Condition:
    """One axis of the conditions grid.

    Parameters
    ----------
    name : str
        Identifier, passed to the model (or parametrization) as a keyword argument.
    values : sequence of float
        Grid values, strictly increasing.
    units : str
        CF-style units, e.g. ``"degC"``, ``"W m-2"``.
    long_name : str
        Human-readable description for plots and NetCDF attrs.
    affects_optimum : bool
        ``False`` declares that the optimum cannot depend on this condition, e.g. a forecast
        of weather after the objective's window ends (the slab case's day 2, dissertation
        Table 5): :func:`lookupmpc.solve` optimizes only at the axis's first value and copies
        the optima along the axis, which stays in the table as a condition (its copies have
        ``nfev`` 0). Declaring it wrongly gives a wrong table: check it once with
        ``affects_optimum = true`` on a small grid.
    """

    name: str
    values: tuple[float, ...]
    units: str = ""
    long_name: str = ""
    affects_optimum: bool = True

    def __post_init__(self) -> None:
        where = f"conditions[{self.name!r}]" if isinstance(self.name, str) else "conditions"
        object.__setattr__(self, "name", _name(self.name, f"{where}.name"))
        object.__setattr__(self, "values", _increasing(self.values, f"{where}.values"))
        object.__setattr__(self, "units", _string(self.units, f"{where}.units"))
        object.__setattr__(self, "long_name", _string(self.long_name, f"{where}.long_name"))
        if not isinstance(self.affects_optimum, bool):
            raise SpecError(
                f"{where}.affects_optimum: expected true or false, got {self.affects_optimum!r}"
            )

    @classmethod
    def from_range(
        cls,
        name: str,
        start: float,
        stop: float,
        step: float,
        units: str = "",
        long_name: str = "",
        affects_optimum: bool = True,
    ) -> Condition:
        """Grid ``start, start + step, ..., <= stop`` (``stop`` included when on the step)."""
        where = f"conditions[{name!r}]"
        values = _arange(
            _number(start, f"{where}.start"),
            _number(stop, f"{where}.stop"),
            _number(step, f"{where}.step"),
            where,
        )
        return cls(name, values, units, long_name, affects_optimum)

    @property
    def array(self) -> NDArray[np.float64]:
        return np.asarray(self.values, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "units": self.units,
            "long_name": self.long_name,
            "values": list(self.values),
        }
        if not self.affects_optimum:  # written only when set: other specs keep their hash
            out["affects_optimum"] = False
        return out

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], index: int = 0) -> Condition:
        where = f"conditions[{index}]"
        _check_keys(
            table,
            {"name", "units", "long_name", "values", "start", "stop", "step", "affects_optimum"},
            where,
        )
        if "name" not in table:
            raise SpecError(f"{where}.name: missing")
        name = _name(table["name"], f"{where}.name")
        where = f"conditions[{name!r}]"
        extra = {
            "units": table.get("units", ""),
            "long_name": table.get("long_name", ""),
            "affects_optimum": table.get("affects_optimum", True),
        }
        has_range = any(k in table for k in ("start", "stop", "step"))
        if "values" in table and has_range:
            raise SpecError(f"{where}: give either values or start/stop/step, not both")
        if "values" in table:
            return cls(name, table["values"], **extra)
        missing = [k for k in ("start", "stop", "step") if k not in table]
        if missing:
            raise SpecError(f"{where}: missing {', '.join(missing)} (or give values)")
        return cls.from_range(name, table["start"], table["stop"], table["step"], **extra)


@dataclass(frozen=True)
class Control:
    """A control variable to optimize.

    Parameters
    ----------
    name : str
        Identifier, passed to the model as a keyword argument.
    lower, upper : float
        Bounds, ``lower < upper``. For a discrete control they default to its values' range.
    initial : float, optional
        Start of the search (GenOpt ``Ini``); defaults to the middle of the bounds.
    step : float, optional
        GenOpt's ``Step``: the search mesh spacing at mesh size 1; defaults to a quarter of
        the range.
    values : sequence of float, optional
        If given, the control is discrete and takes only these values (enumerated).
    units, long_name : str
        CF-style units (``"1"`` for a fraction) and a description.
    """

    name: str
    lower: float | None = None
    upper: float | None = None
    initial: float | None = None
    step: float | None = None
    values: tuple[float, ...] | None = None
    units: str = ""
    long_name: str = ""

    def __post_init__(self) -> None:
        where = f"controls[{self.name!r}]" if isinstance(self.name, str) else "controls"
        set_ = object.__setattr__
        set_(self, "name", _name(self.name, f"{where}.name"))
        set_(self, "units", _string(self.units, f"{where}.units"))
        set_(self, "long_name", _string(self.long_name, f"{where}.long_name"))
        if self.values is not None:
            values = _increasing(self.values, f"{where}.values")
            set_(self, "values", values)
            lower = values[0] if self.lower is None else _number(self.lower, f"{where}.lower")
            upper = values[-1] if self.upper is None else _number(self.upper, f"{where}.upper")
            if values[0] < lower or values[-1] > upper:
                raise SpecError(f"{where}.values: must lie within [{lower:g}, {upper:g}]")
            set_(self, "lower", lower)
            set_(self, "upper", upper)
            set_(self, "initial", values[0] if self.initial is None else self.initial)
            set_(self, "step", 1.0 if self.step is None else self.step)
            if self.initial not in values:
                raise SpecError(
                    f"{where}.initial: expected one of {list(values)}, got {self.initial!r}"
                )
            return
        if self.lower is None or self.upper is None:
            raise SpecError(f"{where}: a continuous control needs lower and upper")
        lower = _number(self.lower, f"{where}.lower")
        upper = _number(self.upper, f"{where}.upper")
        if not lower < upper:
            raise SpecError(f"{where}: lower ({lower:g}) must be < upper ({upper:g})")
        initial = (
            (lower + upper) / 2
            if self.initial is None
            else _number(self.initial, f"{where}.initial")
        )
        if not lower <= initial <= upper:
            raise SpecError(
                f"{where}.initial: expected a value in [{lower:g}, {upper:g}], got {initial:g}"
            )
        step = (upper - lower) / 4 if self.step is None else _number(self.step, f"{where}.step")
        if step <= 0:
            raise SpecError(f"{where}.step: expected a positive number, got {step:g}")
        set_(self, "lower", lower)
        set_(self, "upper", upper)
        set_(self, "initial", initial)
        set_(self, "step", step)

    @property
    def discrete(self) -> bool:
        return self.values is not None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "units": self.units, "long_name": self.long_name}
        if self.values is not None:
            out["values"] = list(self.values)
        out.update(lower=self.lower, upper=self.upper, initial=self.initial, step=self.step)
        return out

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], index: int = 0) -> Control:
        where = f"controls[{index}]"
        fields = {f.name for f in dataclasses.fields(cls)}
        _check_keys(table, fields, where)
        if "name" not in table:
            raise SpecError(f"{where}.name: missing")
        return cls(**table)


_OPTIMIZER_FIELDS = {f.name: f for f in dataclasses.fields(OptimizerSettings)}


def _optimizer_from_dict(table: Mapping[str, Any]) -> OptimizerSettings:
    _check_keys(table, _OPTIMIZER_FIELDS, "optimizer")
    kwargs: dict[str, Any] = {}
    defaults = OptimizerSettings()
    for key, value in table.items():
        where = f"optimizer.{key}"
        default = getattr(defaults, key)
        if key == "max_evaluations":
            ok = value is None or (isinstance(value, int) and not isinstance(value, bool))
        elif isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(default, float):
            ok = isinstance(value, int | float) and not isinstance(value, bool)
        elif isinstance(default, str):
            ok = isinstance(value, str)
        else:
            ok = isinstance(value, Mapping)
        if not ok:
            raise SpecError(f"{where}: expected {type(default).__name__}, got {value!r}")
        kwargs[key] = dict(value) if isinstance(value, Mapping) else value
    return _validated_optimizer(OptimizerSettings(**kwargs))


def _validated_optimizer(settings: OptimizerSettings) -> OptimizerSettings:
    """Validate the settings once, through the method's own check in the registry."""
    from .optimize import METHODS, POLLS

    if settings.method not in METHODS:
        raise SpecError(
            f"optimizer.method: unknown {settings.method!r}; expected one of {sorted(METHODS)}"
        )
    if settings.poll not in POLLS:
        raise SpecError(
            f"optimizer.poll: unknown {settings.poll!r}; expected one of {sorted(POLLS)}"
        )
    checks = {
        "mesh_size_divider": (settings.mesh_size_divider, 2),
        "initial_mesh_size_exponent": (settings.initial_mesh_size_exponent, 0),
        "mesh_size_exponent_increment": (settings.mesh_size_exponent_increment, 1),
        "number_of_step_reduction": (settings.number_of_step_reduction, 0),
        "n_starts": (settings.n_starts, 1),
        "max_iterations": (settings.max_iterations, 1),
        "exhaustive_points": (settings.exhaustive_points, 2),
    }
    for key, (value, minimum) in checks.items():
        if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
            raise SpecError(f"optimizer.{key}: expected an integer >= {minimum}, got {value!r}")
    try:
        METHODS[settings.method].validate(settings, settings.method)
    except ValueError as exc:
        text = str(exc)
        raise SpecError(text if text.startswith("optimizer") else f"optimizer: {text}") from None
    return settings


def _optimizer_to_dict(settings: OptimizerSettings) -> dict[str, Any]:
    return {k: getattr(settings, k) for k in _OPTIMIZER_FIELDS}


@dataclass(frozen=True)
class Problem:
    """A lookup-table control problem, validated and frozen.

    Parameters
    ----------
    name : str
        Short identifier of the problem (used in file names and reports).
    conditions : sequence of Condition
        The grid axes, in order; the grid is their Cartesian product.
    controls : sequence of Control
        The controls to optimize at every grid point.
    model : ModelAdapter
        The black-box model; see :mod:`lookupmpc.models`.
    objective : str
        The model output to minimize.
    outputs : sequence of str
        Other model outputs recorded at the optimum.
    optimizer : OptimizerSettings
        Optimizer choice and settings.
    parametrization : str, optional
        ``"module:function"`` mapping the grid conditions (keyword arrays) to the model's
        inputs (a dict of arrays): conditions parametrization, dissertation chapter 5.
    description : str
        Free text for reports.
    units : mapping of str to str
        Units of model outputs (if the model adapter does not declare them).
    simulation : Simulation, optional
        The ``[simulation]`` section: what a closed-loop study of this problem needs (plant,
        weather, period, baseline, KPI outputs); see :mod:`lookupmpc.scenario`.
    base_dir : path, optional
        Folder of the spec file: relative paths and model modules next to the spec resolve
        against it (set by :meth:`from_toml`).

    Raises
    ------
    SpecError
        On any invalid field (names the field, the value and what was expected).
    """

    name: str
    conditions: tuple[Condition, ...]
    controls: tuple[Control, ...]
    model: ModelAdapter
    objective: str
    outputs: tuple[str, ...] = ()
    optimizer: OptimizerSettings = field(default_factory=OptimizerSettings)
    parametrization: str | None = None
    description: str = ""
    units: Mapping[str, str] = field(default_factory=dict)
    simulation: Simulation | None = None
    base_dir: Path | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.base_dir is not None:
            set_(self, "base_dir", Path(self.base_dir).resolve())
        if self.simulation is not None and not isinstance(self.simulation, Simulation):
            raise SpecError(f"simulation: expected a Simulation, got {self.simulation!r}")
        set_(self, "name", _name(self.name, "problem.name"))
        set_(self, "description", _string(self.description, "problem.description"))
        conditions = tuple(self.conditions)
        controls = tuple(self.controls)
        if not conditions:
            raise SpecError("conditions: the grid is empty; expected at least one condition")
        if not controls:
            raise SpecError("controls: expected at least one control")
        for i, c in enumerate(conditions):
            if not isinstance(c, Condition):
                raise SpecError(f"conditions[{i}]: expected a Condition, got {c!r}")
        for i, u in enumerate(controls):
            if not isinstance(u, Control):
                raise SpecError(f"controls[{i}]: expected a Control, got {u!r}")
        seen: dict[str, str] = {}
        for kind, items in (("conditions", conditions), ("controls", controls)):
            for item in items:
                if item.name in seen:
                    raise SpecError(
                        f"{kind}[{item.name!r}]: name already used by {seen[item.name]}"
                    )
                seen[item.name] = kind
        set_(self, "conditions", conditions)
        set_(self, "controls", controls)
        if not isinstance(self.model, ModelAdapter):
            raise SpecError(f"model: expected a model adapter, got {self.model!r}")
        if not isinstance(self.optimizer, OptimizerSettings):
            raise SpecError(f"optimizer: expected OptimizerSettings, got {self.optimizer!r}")
        _validated_optimizer(self.optimizer)
        if self.parametrization is not None:
            resolve_reference(self.parametrization, "problem.parametrization", self.base_dir)
        set_(self, "objective", _string(self.objective, "problem.objective"))
        outputs = tuple(_string(o, f"problem.outputs[{i}]") for i, o in enumerate(self.outputs))
        set_(self, "outputs", tuple(o for o in outputs if o != self.objective))
        set_(self, "units", dict(self.units))
        available = self.model_outputs()
        for where, name in [("problem.objective", self.objective)] + [
            (f"problem.outputs[{i}]", o) for i, o in enumerate(self.outputs)
        ]:
            if name not in available:
                raise SpecError(
                    f"{where}: {name!r} is not an output of the model; "
                    f"expected one of {sorted(available)}"
                )

    # ------------------------------------------------------------------ grid
    @property
    def dims(self) -> tuple[str, ...]:
        """Names of the grid axes, in order."""
        return tuple(c.name for c in self.conditions)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values of each grid axis."""
        return tuple(len(c.values) for c in self.conditions)

    @property
    def n_points(self) -> int:
        """Number of grid points."""
        return math.prod(self.shape)

    @property
    def copied_dims(self) -> tuple[str, ...]:
        """Conditions declared ``affects_optimum = false`` (solved once, copied along)."""
        return tuple(c.name for c in self.conditions if not c.affects_optimum)

    def distinct_problem(self) -> Problem:
        """The problem over the points that are optimized: copied axes at their first value.

        The problem itself when no condition is declared ``affects_optimum = false``.
        """
        if not self.copied_dims:
            return self
        conditions = tuple(
            c if c.affects_optimum else dataclasses.replace(c, values=c.values[:1])
            for c in self.conditions
        )
        return dataclasses.replace(self, conditions=conditions)

    @property
    def control_names(self) -> tuple[str, ...]:
        return tuple(u.name for u in self.controls)

    def grid_conditions(self, point_ids: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Condition values of grid points given by flat (C-order) ids."""
        ids = np.asarray(point_ids, dtype=np.intp)
        idx = np.unravel_index(ids, self.shape)
        return {c.name: c.array[i] for c, i in zip(self.conditions, idx, strict=True)}

    def bounds(self) -> ControlBounds:
        """Bounds, initial point and steps of the controls, for the optimizers."""

        def arr(attr: str) -> NDArray[np.float64]:
            return np.array([float(getattr(u, attr)) for u in self.controls])

        return ControlBounds(arr("lower"), arr("upper"), arr("initial"), arr("step"))

    def discrete_values(self) -> list[tuple[float, ...] | None]:
        return [u.values for u in self.controls]

    # ------------------------------------------------------------------ model
    def model_inputs(self, conditions: Mapping[str, ArrayLike]) -> dict[str, Any]:
        """Apply the parametrization (if any) to condition arrays."""
        if self.parametrization is None:
            return dict(conditions)
        func = resolve_reference(self.parametrization, "problem.parametrization", self.base_dir)
        return dict(func(**conditions))

    def evaluate(
        self, conditions: Mapping[str, ArrayLike], controls: Mapping[str, ArrayLike]
    ) -> dict[str, NDArray[np.float64]]:
        """Evaluate the model, broadcasting conditions and controls against each other.

        Parameters
        ----------
        conditions : mapping of str to array_like
            A value (or array) for every condition of the grid.
        controls : mapping of str to array_like
            A value (or array) for every control.

        Returns
        -------
        dict of str to ndarray
            Every model output, in the broadcast shape of the inputs. NaN where the model
            failed.
        """
        self._check_names(conditions, self.dims, "conditions")
        self._check_names(controls, self.control_names, "controls")
        arrays = [np.asarray(v, dtype=float) for v in (*conditions.values(), *controls.values())]
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
        flat = [np.broadcast_to(a, shape).ravel() for a in arrays]
        names = [*conditions, *controls]
        cond = {n: a for n, a in zip(names, flat, strict=True) if n in conditions}
        ctrl = {n: a for n, a in zip(names, flat, strict=True) if n in controls}
        ev = self.model.evaluate(self.model_inputs(cond), ctrl)
        return {k: np.asarray(v, dtype=float).reshape(shape) for k, v in ev.outputs.items()}

    @staticmethod
    def _check_names(given: Mapping[str, Any], expected: Sequence[str], where: str) -> None:
        missing = [n for n in expected if n not in given]
        extra = [n for n in given if n not in expected]
        if missing or extra:
            raise SpecError(
                f"{where}: expected exactly {list(expected)}; missing {missing}, unknown {extra}"
            )

    def model_outputs(self) -> dict[str, str]:
        """Output name -> units; probes the model once at the first grid point if needed."""
        declared = self.model.outputs
        if declared is not None:
            return {**dict(declared), **dict(self.units)}
        if getattr(self.model, "kind", "python") != "python":
            raise SpecError(
                f"model.outputs: required for a {self.model.kind} model (name = units);"
                " simulators are never probe-run"
            )
        # The first grid point, then (if the model fails there) a few more across the grid: a
        # model failing at some points is data for the solve, not a reason to refuse it.
        more = np.linspace(0, self.n_points - 1, min(self.n_points, 16)).astype(np.intp)
        first_error = ""
        for ids in (np.array([0], dtype=np.intp), np.unique(more[more > 0])):
            if ids.size == 0:
                continue
            cond = self.grid_conditions(ids)
            ctrl = {u.name: np.full(ids.size, float(u.initial)) for u in self.controls}  # type: ignore[arg-type]
            try:
                ev = self.model.evaluate(self.model_inputs(cond), ctrl)
            except Exception as exc:
                raise SpecError(
                    f"model: probe evaluation at the first grid point failed: {exc}"
                ) from exc
            if len(ev.errors) < ids.size and ev.outputs:
                return {name: self.units.get(name, "") for name in ev.outputs}
            first_error = first_error or next(iter(ev.errors.values()), "no outputs")
        raise SpecError(
            f"model: probe evaluation failed at every probed grid point (the first and up to 15"
            f" more): {first_error}; declare model.outputs to solve anyway"
        )

    # ------------------------------------------------------------------ spec I/O
    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (the TOML layout of the module docstring)."""
        problem: dict[str, Any] = {
            "name": self.name,
            "objective": self.objective,
            "outputs": list(self.outputs),
            "description": self.description,
        }
        if self.parametrization is not None:
            problem["parametrization"] = self.parametrization
        if self.units:
            problem["units"] = dict(self.units)
        if self.base_dir is not None:
            problem["base_dir"] = str(self.base_dir)
        out = {
            "spec_version": SPEC_VERSION,
            "problem": problem,
            "model": self.model.to_spec(),
            "conditions": [c.to_dict() for c in self.conditions],
            "controls": [u.to_dict() for u in self.controls],
            "optimizer": _optimizer_to_dict(self.optimizer),
        }
        if self.simulation is not None:
            out["simulation"] = self.simulation.to_dict()
        return out

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], base_dir: str | Path | None = None) -> Problem:
        """Build and validate a problem from plain data (parsed TOML or JSON).

        Parameters
        ----------
        spec : mapping
            The spec (the TOML layout of the module docstring).
        base_dir : path, optional
            Folder against which relative paths resolve (default: the spec's own
            ``problem.base_dir`` if it has one, else the working directory).
        """
        _check_keys(
            spec,
            {
                "spec_version",
                "problem",
                "model",
                "conditions",
                "controls",
                "optimizer",
                "simulation",
            },
            "spec",
        )
        version = spec.get("spec_version", SPEC_VERSION)
        if version != SPEC_VERSION:
            raise SpecError(f"spec_version: expected {SPEC_VERSION}, got {version!r}")
        for key in ("problem", "model", "conditions", "controls"):
            if key not in spec:
                raise SpecError(f"{key}: missing section")
        head = spec["problem"]
        _check_keys(
            head,
            {"name", "objective", "outputs", "description", "parametrization", "units", "base_dir"},
            "problem",
        )
        if base_dir is None and head.get("base_dir") is not None:
            base_dir = head["base_dir"]
        folder = None if base_dir is None else Path(base_dir)
        for key in ("name", "objective"):
            if key not in head:
                raise SpecError(f"problem.{key}: missing")
        for key in ("conditions", "controls"):
            if not isinstance(spec[key], list):
                raise SpecError(
                    f"{key}: expected an array of tables ([[{key}]]), got {spec[key]!r}"
                )
        outputs = head.get("outputs", [])
        if not isinstance(outputs, list):
            raise SpecError(f"problem.outputs: expected a list of output names, got {outputs!r}")
        return cls(
            name=head["name"],
            conditions=tuple(Condition.from_dict(t, i) for i, t in enumerate(spec["conditions"])),
            controls=tuple(Control.from_dict(t, i) for i, t in enumerate(spec["controls"])),
            model=model_from_spec(spec["model"], folder),
            objective=head["objective"],
            outputs=tuple(outputs),
            optimizer=_optimizer_from_dict(spec.get("optimizer", {})),
            parametrization=head.get("parametrization"),
            description=head.get("description", ""),
            units=head.get("units", {}),
            simulation=(
                None if spec.get("simulation") is None else Simulation.from_dict(spec["simulation"])
            ),
            base_dir=folder,
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Problem:
        return cls.from_dict(json.loads(text))

    def to_toml(self, path: str | Path | None = None) -> str:
        """Serialize to TOML (and write it to ``path`` if given)."""
        data = self.to_dict()
        data["problem"].pop("base_dir", None)  # the file's own folder is its base
        for table in data["controls"]:  # TOML has no null
            for key in [k for k, v in table.items() if v is None]:
                del table[key]
        data["optimizer"] = {k: v for k, v in data["optimizer"].items() if v is not None}
        text = tomli_w.dumps(data)
        if path is not None:
            Path(path).write_text(text, encoding="utf-8")
        return text

    @classmethod
    def from_toml(cls, source: str | Path) -> Problem:
        """Load a problem from a TOML file path (or TOML text containing a newline)."""
        base_dir: Path | None = None
        if isinstance(source, Path) or "\n" not in source:
            path = Path(source)
            if path.is_dir():
                raise SpecError(f"SPEC: {str(path)!r} is a directory; expected a TOML file")
            if not path.is_file():
                raise SpecError(f"spec: no such file {str(path)!r}")
            try:
                text = path.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                raise SpecError(
                    f"SPEC: {str(path)!r} is not a TOML text file (not UTF-8 text)"
                ) from None
            base_dir = path.resolve().parent
            where = f"SPEC {str(path)!r}"
        else:
            text = source
            where = "spec"
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{where}: invalid TOML ({exc})") from None
        return cls.from_dict(data, base_dir=base_dir)

    def hash(self) -> str:
        """SHA-256 of the canonical spec: what makes two runs' results interchangeable.

        The model, the objective and outputs, the controls, the optimizer settings and the
        names of the conditions are part of it; the condition *values* and the description are
        not, so a refined grid of the same problem reuses the points it shares with an earlier
        grid (the store keys points by their condition values).
        """
        spec = self.to_dict()
        spec["problem"].pop("description", None)
        spec["problem"].pop("base_dir", None)
        spec.pop("simulation", None)  # how the table is tested does not change its optima
        for table in spec["conditions"]:
            table.pop("values")  # refined grids share points: the store keys them by values
            table.pop("long_name")
        # What defines the model: its files' contents, the source of a Python model's module
        # (an edited model must never reuse stale stored optima).
        spec["model_fingerprint"] = self.model.fingerprint()
        if self.parametrization is not None:
            func = resolve_reference(self.parametrization, "problem.parametrization", self.base_dir)
            from .models.python import PythonModel

            spec["parametrization_fingerprint"] = PythonModel(func).fingerprint()
        return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()

    def replace(self, **changes: Any) -> Problem:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_model_parameters(self, **parameters: Any) -> Problem:
        """Return a copy whose model spec has some parameters changed (e.g. ``M = 0``)."""
        spec = self.to_dict()
        spec["model"].setdefault("parameters", {}).update(parameters)
        return Problem.from_dict(spec, base_dir=self.base_dir)
