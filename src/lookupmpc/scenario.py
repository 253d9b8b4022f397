"""The ``[simulation]`` section of a spec: what a closed-loop study of a problem needs.

Step 6 of the method (dissertation sections 3.7 and 4.1.5): test the table in closed loop on a
"real" plant over a year of weather, against a rule-based baseline and online MPC. Any problem
whose spec has a ``[simulation]`` table simulates from the CLI (``lookupmpc simulate SPEC.toml
--table T.nc --controller lookup|baseline|mpc``) and from Python
(:func:`lookupmpc.simulate.simulate_problem`); the built-in cases go through the same path.

TOML layout (every key optional but ``kpis`` for comparisons)::

    [simulation]
    weather = "san_francisco"       # bundled name, or EPW/TMY2/TMY3 path relative to the spec
    disturbances = "room:disturbances"   # "module:function"(weather, **parameters) -> DataFrame
    period = ["2021-01-01", "2021-12-31"]   # inclusive days
    hours = [8, 18]                 # hours counted by the KPIs, first <= hour < last
    weekdays_only = false
    baseline = "room:thermostat"    # rule: "module:function"(**observation) -> controls
    observation = "room:observe"    # optional: (forecast, history, states, **) -> conditions
    forecast_steps = 1              # rows of the disturbances the observation function sees
    history_steps = 0
    initial_state = {temp_room = 20.0}

    [simulation.plant]              # default: the problem's own model, stateless
    parameters = {penalty_weight = 0.0}     # overrides of the model's parameters
    states = {temp_room = "temp_room_end"}  # state condition -> output of its next value
    # class = "module:Class"        # or a Plant class of your own, built with parameters

    [simulation.kpis]               # KPI name -> plant output (units from the model)
    heating = "heating_power"

Relative paths and ``module:function`` references resolve against the spec's folder.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .exceptions import SpecError

if TYPE_CHECKING:
    import pandas as pd

    from .control import Controller
    from .plant import Plant
    from .problem import Problem
    from .table import LookupTable

__all__ = ["CONTROLLER_KINDS", "Simulation"]

#: ``--controller`` choices of a simulation.
CONTROLLER_KINDS = ("lookup", "baseline", "mpc")

_KEYS = {
    "weather",
    "disturbances",
    "disturbance_parameters",
    "period",
    "hours",
    "weekdays_only",
    "baseline",
    "observation",
    "observation_parameters",
    "forecast_steps",
    "history_steps",
    "initial_state",
    "plant",
    "kpis",
    "savings_kpi",
}
_PLANT_KEYS = {"parameters", "states", "class", "model", "initial_state"}


def _ref(value: Any, where: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or value.count(":") != 1:
        raise SpecError(f"{where}: expected 'module:function', got {value!r}")
    return value


def _pair(value: Any, where: str, kind: type) -> tuple[Any, Any] | None:
    if value is None:
        return None
    if (
        not isinstance(value, Sequence)
        or isinstance(value, str)
        or len(value) != 2
        or not all(isinstance(v, kind) and not isinstance(v, bool) for v in value)
    ):
        raise SpecError(f"{where}: expected a pair [first, last] of {kind.__name__}, got {value!r}")
    return (value[0], value[1])


def _int(value: Any, where: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SpecError(f"{where}: expected an integer >= {minimum}, got {value!r}")
    return value


def _table(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise SpecError(f"{where}: expected a table, got {value!r}")
    return dict(value)


@dataclass(frozen=True)
class Simulation:
    """The ``[simulation]`` section, validated and frozen (see the module docstring).

    Attributes
    ----------
    weather : str
        Bundled weather name, or the path (relative to the spec's folder) of an EPW
        (``.epw``, ``.epw.gz``), TMY2 (``.tm2``) or TMY3 CSV (``.csv``) file.
    disturbances : str, optional
        ``"module:function"``: ``function(weather, **disturbance_parameters) -> DataFrame`` of
        the plant's disturbances over time (default: the weather's own columns, ``temp_air``
        [°C], ``ghi``/``dni``/``dhi`` [W/m²], ...).
    period : (str, str), optional
        Inclusive days simulated by default.
    hours : (int, int), optional
        KPI hours ``first <= hour < last`` (None: all hours).
    weekdays_only : bool
        Count Monday-Friday only in the KPIs.
    baseline : str, optional
        ``"module:function"`` of the rule-based baseline controller.
    observation : str, optional
        ``"module:function"``: ``function(forecast=..., history=..., states=..., **params)``
        -> the controller's conditions (conditions parametrization of a forecast); default:
        each condition from the plant's states or the disturbances at the current step.
    forecast_steps, history_steps : int
        Rows of the disturbances the observation function gets ahead and behind.
    initial_state : dict
        The plant's initial states.
    plant : dict
        ``parameters`` (model parameter overrides), ``states`` (state -> output),
        ``class`` (a custom Plant, ``"module:Class"``), ``model`` (another ``[model]`` table).
    kpis : dict
        KPI name -> plant output; the units of the output decide the KPI
        (:mod:`lookupmpc.metrics`).
    savings_kpi : str, optional
        The KPI of ``savings`` and ``captured`` (default: ``ener_tot``, else ``cost_tot``).
    """

    weather: str = "san_francisco"
    disturbances: str | None = None
    disturbance_parameters: dict[str, Any] = field(default_factory=dict)
    period: tuple[str, str] | None = None
    hours: tuple[int, int] | None = None
    weekdays_only: bool = False
    baseline: str | None = None
    observation: str | None = None
    observation_parameters: dict[str, Any] = field(default_factory=dict)
    forecast_steps: int = 1
    history_steps: int = 0
    initial_state: dict[str, float] = field(default_factory=dict)
    plant: dict[str, Any] = field(default_factory=dict)
    kpis: dict[str, str] = field(default_factory=dict)
    savings_kpi: str | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.weather, str):
            raise SpecError(f"simulation.weather: expected a name or a path, got {self.weather!r}")
        set_(self, "disturbances", _ref(self.disturbances, "simulation.disturbances"))
        set_(self, "baseline", _ref(self.baseline, "simulation.baseline"))
        set_(self, "observation", _ref(self.observation, "simulation.observation"))
        set_(self, "period", _pair(self.period, "simulation.period", str))
        hours = _pair(self.hours, "simulation.hours", int)
        if hours is not None and not 0 <= hours[0] < hours[1] <= 24:
            raise SpecError(f"simulation.hours: expected 0 <= first < last <= 24, got {hours}")
        set_(self, "hours", hours)
        if not isinstance(self.weekdays_only, bool):
            raise SpecError(
                f"simulation.weekdays_only: expected true or false, got {self.weekdays_only!r}"
            )
        set_(self, "forecast_steps", _int(self.forecast_steps, "simulation.forecast_steps", 1))
        set_(self, "history_steps", _int(self.history_steps, "simulation.history_steps", 0))
        set_(
            self,
            "disturbance_parameters",
            _table(self.disturbance_parameters, "simulation.disturbance_parameters"),
        )
        set_(
            self,
            "observation_parameters",
            _table(self.observation_parameters, "simulation.observation_parameters"),
        )
        state = _table(self.initial_state, "simulation.initial_state")
        for k, v in state.items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise SpecError(f"simulation.initial_state.{k}: expected a number, got {v!r}")
        set_(self, "initial_state", {k: float(v) for k, v in state.items()})
        plant = _table(self.plant, "simulation.plant")
        for key in plant:
            if key not in _PLANT_KEYS:
                raise SpecError(
                    f"simulation.plant: unknown key {key!r}; expected one of {sorted(_PLANT_KEYS)}"
                )
        if "class" in plant:
            _ref(plant["class"], "simulation.plant.class")
        set_(self, "plant", plant)
        kpis = _table(self.kpis, "simulation.kpis")
        for k, v in kpis.items():
            if not isinstance(v, str):
                raise SpecError(f"simulation.kpis.{k}: expected an output name, got {v!r}")
        set_(self, "kpis", kpis)

    # ------------------------------------------------------------------ spec I/O
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"weather": self.weather, "weekdays_only": self.weekdays_only}
        for key in ("disturbances", "baseline", "observation", "savings_kpi"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        for key in ("period", "hours"):
            if getattr(self, key) is not None:
                out[key] = list(getattr(self, key))
        if self.forecast_steps != 1:
            out["forecast_steps"] = self.forecast_steps
        if self.history_steps:
            out["history_steps"] = self.history_steps
        for key in (
            "disturbance_parameters",
            "observation_parameters",
            "initial_state",
            "plant",
            "kpis",
        ):
            if getattr(self, key):
                out[key] = dict(getattr(self, key))
        return out

    @classmethod
    def from_dict(cls, table: Mapping[str, Any]) -> Simulation:
        if not isinstance(table, Mapping):
            raise SpecError(f"simulation: expected a table, got {table!r}")
        for key in table:
            if key not in _KEYS:
                raise SpecError(f"simulation: unknown key {key!r}; expected one of {sorted(_KEYS)}")
        return cls(**dict(table))

    # ------------------------------------------------------------------ building the study
    def weather_source(self, base_dir: Path | None) -> str:
        """The weather as :func:`lookupmpc.weather.read_weather` takes it (bundled or a path)."""
        from .weather import bundled_weather

        if self.weather in bundled_weather():
            return self.weather
        path = Path(self.weather)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if not path.is_file():
            raise SpecError(
                f"simulation.weather: no such file {self.weather!r} and no bundled weather of"
                f" that name; bundled are {list(bundled_weather())}"
            )
        return str(path)

    def load_disturbances(self, base_dir: Path | None = None) -> pd.DataFrame:
        """The disturbance time series of the study (from the weather)."""
        from .models.python import resolve_reference
        from .weather import read_weather

        source = self.weather_source(base_dir)
        try:
            weather = read_weather(source)
        except ValueError as exc:
            raise SpecError(f"simulation.weather: {exc}") from exc
        if self.disturbances is None:
            return weather.data.copy()
        func = resolve_reference(self.disturbances, "simulation.disturbances", base_dir)
        return func(weather, **self.disturbance_parameters)

    def build_plant(self, problem: Problem) -> Plant:
        """The plant: the problem's model (with overrides), or a Plant class of the spec."""
        from .models import model_from_spec
        from .models.python import resolve_reference
        from .plant import ModelPlant

        spec = dict(self.plant)
        if "class" in spec:
            cls = resolve_reference(spec["class"], "simulation.plant.class", problem.base_dir)
            try:
                return cls(**spec.get("parameters", {}))
            except TypeError as exc:
                raise SpecError(f"simulation.plant.parameters: {exc}") from None
        if "model" in spec:
            model = model_from_spec(spec["model"], problem.base_dir)
        elif spec.get("parameters"):
            model = problem.with_model_parameters(**spec["parameters"]).model
        else:
            model = problem.model
        return ModelPlant(
            model,
            states=spec.get("states"),
            inputs=None if "model" in spec else problem.dims,
            initial_state={**self.initial_state, **spec.get("initial_state", {})},
            parametrization=_parametrization(problem),
            units=problem.units,
        )

    def controller(
        self, kind: str, problem: Problem, table: LookupTable | None = None
    ) -> Controller:
        """A controller of the study: ``lookup`` (needs ``table``), ``baseline`` or ``mpc``."""
        from .control import LookupController, OnlineMPC, RuleController

        if kind == "lookup":
            if table is None:
                raise SpecError("--table: a lookup table is needed for --controller lookup")
            return LookupController(table)
        if kind == "baseline":
            if self.baseline is None:
                raise SpecError(
                    "simulation.baseline: the spec names no baseline rule ('module:function')"
                )
            from .models.python import resolve_reference

            rule = resolve_reference(self.baseline, "simulation.baseline", problem.base_dir)
            return RuleController(rule, name="baseline")
        if kind == "mpc":
            return OnlineMPC(problem, name="mpc")
        raise SpecError(f"--controller: expected one of {list(CONTROLLER_KINDS)}, got {kind!r}")

    def observation_builder(self, problem: Problem) -> Any:
        from .models.python import resolve_reference
        from .simulate import ObservationBuilder

        func = (
            None
            if self.observation is None
            else resolve_reference(self.observation, "simulation.observation", problem.base_dir)
        )
        return ObservationBuilder(
            problem.dims,
            function=func,
            forecast_steps=self.forecast_steps,
            history_steps=self.history_steps,
            parameters=self.observation_parameters,
        )


def _parametrization(problem: Problem) -> Any:
    if problem.parametrization is None:
        return None

    def apply(conditions: Mapping[str, Any]) -> dict[str, Any]:
        return problem.model_inputs(dict(conditions))

    return apply
