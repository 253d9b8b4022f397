"""The plant seam: what a controller drives in closed-loop simulation.

The plant is not the optimization problem (dissertation section 3.7): it carries state from one
control step to the next (a slab, a tank, an EnergyPlus or FMU co-simulation) and may differ
from the optimization model (the facade plant has ``M = 0`` in eq. 18). Every plant offers::

    observation = plant.reset(initial_state)          # the states at the start
    observation = plant.step(controls, disturbances)  # outputs and states after one step

``observation`` maps names to floats: every output of the step and every state. A plant that
runs a clock of its own (an EnergyPlus co-simulation over its weather file) may also offer
``set_period(index)``: :func:`~lookupmpc.simulate.simulate` calls it with the simulated steps'
times before ``reset``. A plant whose
``stateless`` is true has no states, so a whole year may be evaluated as one batch
(:meth:`ModelPlant.evaluate_batch`); :func:`lookupmpc.simulate.simulate` uses that path only
for such plants.

:class:`ModelPlant` wraps any model adapter. With ``states``, it is a stateful plant made from
a one-step model: each state is a model input (a condition of the problem, e.g. the floor
temperature at the start of the step) whose next value is a model output (the floor temperature
at its end), e.g. ``states={"temp_slab": "temp_slab_end"}``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .exceptions import SpecError
from .models.base import ModelAdapter

__all__ = ["ModelPlant", "Plant", "StaticPlant"]


@runtime_checkable
class Plant(Protocol):
    """What :func:`lookupmpc.simulate.simulate` needs of a plant."""

    #: True if the plant has no states (then a whole period may run as one batch).
    stateless: bool

    @property
    def outputs(self) -> Mapping[str, str]:
        """Output name -> units of what :meth:`step` returns (states included)."""
        ...

    @property
    def states(self) -> tuple[str, ...]:
        """Names of the plant's states (empty for a stateless plant)."""
        ...

    def reset(self, initial_state: Mapping[str, float] | None = None) -> dict[str, float]:
        """Start a run; returns the states (an empty dict for a stateless plant)."""
        ...

    def step(
        self, controls: Mapping[str, float], disturbances: Mapping[str, float]
    ) -> dict[str, float]:
        """Advance one control step; returns the step's outputs and the new states."""
        ...


class ModelPlant:
    """A plant made of a model adapter evaluated once per control step.

    Parameters
    ----------
    model : ModelAdapter
        The plant model: takes the disturbances (and states) as conditions plus the controls.
    states : mapping of str to str, optional
        State name (a model input) -> model output giving its value at the end of the step.
        Without states the plant is stateless.
    initial_state : mapping of str to float, optional
        Default initial states for :meth:`reset`.
    inputs : sequence of str, optional
        The model's condition inputs (default: whatever the disturbances carry); a model
        adapter receives exactly these from the disturbances and states.
    parametrization : callable, optional
        Applied to the conditions before the model (the problem's parametrization).
    """

    def __init__(
        self,
        model: ModelAdapter,
        states: Mapping[str, str] | None = None,
        initial_state: Mapping[str, float] | None = None,
        inputs: tuple[str, ...] | None = None,
        parametrization: Any = None,
        units: Mapping[str, str] | None = None,
    ) -> None:
        self.model = model
        self._states = dict(states or {})
        outputs = model.outputs
        for state, output in self._states.items():
            if outputs is not None and output not in outputs:
                raise SpecError(
                    f"simulation.plant.states[{state!r}]: {output!r} is not an output of the"
                    f" model; expected one of {sorted(outputs)}"
                )
        self.initial_state = {k: float(v) for k, v in (initial_state or {}).items()}
        self.inputs = inputs
        self.parametrization = parametrization
        self._units = dict(units or {})
        self._current: dict[str, float] = {}
        self.stateless = not self._states

    @property
    def outputs(self) -> dict[str, str]:
        declared = dict(self.model.outputs or {})
        return {**declared, **self._units}

    @property
    def states(self) -> tuple[str, ...]:
        return tuple(self._states)

    def reset(self, initial_state: Mapping[str, float] | None = None) -> dict[str, float]:
        state = {**self.initial_state, **{k: float(v) for k, v in (initial_state or {}).items()}}
        missing = [s for s in self._states if s not in state]
        if missing:
            raise SpecError(
                f"simulation.initial_state: missing {missing}; the plant's states are"
                f" {list(self._states)}"
            )
        self._current = {s: state[s] for s in self._states}
        self.model.setup()
        return dict(self._current)

    def _conditions(self, disturbances: Mapping[str, Any]) -> dict[str, Any]:
        cond = {**disturbances, **self._current}
        if self.inputs is not None:
            missing = [k for k in self.inputs if k not in cond]
            if missing:
                raise SpecError(
                    f"disturbances: missing {missing}; the plant model needs {list(self.inputs)}"
                )
            cond = {k: cond[k] for k in self.inputs}
        if self.parametrization is not None:
            cond = dict(self.parametrization(cond))
        return cond

    def step(
        self, controls: Mapping[str, float], disturbances: Mapping[str, float]
    ) -> dict[str, float]:
        cond = {k: np.array([float(v)]) for k, v in self._conditions(disturbances).items()}
        ctrl = {k: np.array([float(v)]) for k, v in controls.items()}
        ev = self.model.evaluate(cond, ctrl)
        if ev.errors:
            raise RuntimeError(f"plant model failed: {ev.errors[0]}")
        out = {k: float(v[0]) for k, v in ev.outputs.items()}
        for state, output in self._states.items():
            self._current[state] = out[output]
        return {**out, **self._current}

    def evaluate_batch(
        self, disturbances: Mapping[str, NDArray[np.float64]], controls: Mapping[str, Any]
    ) -> dict[str, NDArray[np.float64]]:
        """All steps at once (stateless plants only): arrays of the steps in, arrays out."""
        if not self.stateless:
            raise SpecError("plant: a plant with states cannot be simulated as one batch")
        self.model.setup()
        ev = self.model.evaluate(self._conditions(disturbances), controls)
        return {k: np.asarray(v, dtype=float) for k, v in ev.outputs.items()}

    def close(self) -> None:
        self.model.close()

    def __repr__(self) -> str:
        kind = "stateless" if self.stateless else f"states {list(self._states)}"
        return f"ModelPlant({self.model!r}, {kind})"


def StaticPlant(model: ModelAdapter, **kwargs: Any) -> ModelPlant:
    """A stateless plant of a model adapter (the whole-year batch path is allowed)."""
    if kwargs.get("states"):
        raise SpecError("StaticPlant: a static plant has no states; use ModelPlant(states=...)")
    return ModelPlant(model, **kwargs)
