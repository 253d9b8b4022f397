"""Stateful plants of the chilled-water case: the stratified tank with its plant, and the campus.

Both follow :class:`lookupmpc.plant.Plant` (``reset(initial_state)``, ``step(controls,
disturbances)``, ``states``, ``outputs``, ``stateless = False``) and step one hour:

* :class:`TankPlant` - the two-node stratified tank (thermocline height ``h``, warm-node
  temperature ``temp_warm``) charged by the chiller + tower plant and discharged by the campus,
  whose flow and return temperature come from the return-temperature model (appendix A.3);
  when the tank is empty the chillers serve the campus directly (counted in ``energy``);
* :class:`CampusLoadPlant` - the campus cooling load, the RC model of appendix A.2 (two mass
  temperatures as states).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .chilled_water_model import (
    PLANT_KEYS,
    CampusParameters,
    ChilledWaterParameters,
    campus_gains,
    campus_load_step,
    campus_return,
    plant_power,
    tank_energy,
    tank_substep,
)

__all__ = ["CampusLoadPlant", "TankPlant"]


class TankPlant:
    """Tank + chiller plant + campus return, stepped hourly.

    Controls: ``charge`` (share of the hour the chillers run at their fixed full flow, in
    [0, 1]), ``temp_cws`` (condenser water setpoint [°C]) and optionally ``n_chillers``, the
    chillers that charge (1 or 2, default ``parameters.n_chillers``; each runs at
    ``chiller_flow``, so one chiller charges at half the rate, section 7.9.2). Disturbances:
    ``temp_wetbulb`` [°C], ``temp_air`` [°C] and ``campus_load`` [kW]. Direct cooling of the
    campus from an empty tank runs ``parameters.n_chillers`` chillers.

    Parameters
    ----------
    parameters : ChilledWaterParameters, optional
    substeps : int
        Tank sub-steps per hour.
    direct_temp_cws : float
        Condenser setpoint when the chillers serve the campus directly (tank empty). [°C]
    buildings : float
        Coils of the return-temperature model's campus (see
        :func:`~lookupmpc.cases.chilled_water_model.campus_return`).
    """

    stateless = False

    def __init__(
        self,
        parameters: ChilledWaterParameters | None = None,
        substeps: int = 4,
        direct_temp_cws: float = 18.0,
        buildings: float = 5.0,
    ) -> None:
        self.parameters = parameters or ChilledWaterParameters()
        self.substeps = int(substeps)
        self.direct_temp_cws = float(direct_temp_cws)
        self.buildings = float(buildings)
        self._state: dict[str, float] = {}

    @property
    def states(self) -> tuple[str, ...]:
        return ("h", "temp_warm")

    @property
    def outputs(self) -> dict[str, str]:
        return {
            "energy": "kWh",
            "charge_energy": "kWh",
            "direct_energy": "kWh",
            "charged": "kWh",
            "campus_from_tank": "kWh",
            "direct_cooling": "kWh",
            "campus_flow": "kg s-1",
            "temp_return": "degC",
            "temp_chwr": "degC",
            "chiller_run": "1",
            "chillers_charging": "1",
            "h": "1",
            "temp_warm": "degC",
        }

    def reset(self, initial_state: Mapping[str, float] | None = None) -> dict[str, float]:
        """Start a run; default state: half charged, warm node at 14 °C."""
        state = {"h": 0.5, "temp_warm": 14.0, **dict(initial_state or {})}
        self._state = {"h": float(state["h"]), "temp_warm": float(state["temp_warm"])}
        return dict(self._state)

    def energy_stored(self) -> float:
        """Tank enthalpy above the supply temperature. [kWh]"""
        p = self.parameters
        return float(
            tank_energy(self._state["h"], self._state["temp_warm"], p.tank_volume, p.temp_supply)
        )

    def step(
        self, controls: Mapping[str, float], disturbances: Mapping[str, float]
    ) -> dict[str, float]:
        p = self.parameters
        charge = float(np.clip(controls.get("charge", 0.0), 0.0, 1.0))
        tcws = float(controls.get("temp_cws", self.direct_temp_cws))
        n_charge = controls.get("n_chillers", p.n_chillers)
        if n_charge not in (1, 2):
            raise ValueError(f"controls.n_chillers: expected 1 or 2 chillers, got {n_charge!r}")
        n_charge = int(n_charge)
        twb = float(disturbances["temp_wetbulb"])
        ret = campus_return(
            float(disturbances["campus_load"]) * 1000.0,
            float(disturbances["temp_air"]),
            p.temp_supply,
            self.buildings,
        )
        m_campus = float(ret["flow"])
        t_ret = float(ret["temp_return"])
        m_max = n_charge * p.chiller_flow
        dt = 3600.0 / self.substeps
        h, ta = self._state["h"], self._state["temp_warm"]
        totals = dict.fromkeys(
            (
                "charge_energy",
                "charged",
                "campus_from_tank",
                "direct_cooling",
                "direct_energy",
                "run",
                "chwr",
            ),
            0.0,
        )
        for _ in range(self.substeps):
            s = tank_substep(
                h, ta, m_max * charge, m_campus, t_ret, dt, p.tank_volume, p.temp_supply
            )
            ran = float(s["chiller_flow"]) / m_max if m_max > 0 else 0.0
            if ran > 0:
                pw = plant_power(
                    twb, tcws, ta, m_max, p.temp_supply, n_charge, **_plant_parameters(p)
                )
                totals["charge_energy"] += float(pw["power"]) * ran * dt / 3600.0
                totals["chwr"] += ta * ran
            direct = float(s["direct_cooling"])
            if direct > 0:
                flow = direct * 3.6e6 / (4186.0 * max(t_ret - p.temp_supply, 0.1) * dt)
                pw = plant_power(
                    twb,
                    self.direct_temp_cws,
                    t_ret,
                    flow,
                    p.temp_supply,
                    p.n_chillers,
                    **_plant_parameters(p),
                )
                totals["direct_energy"] += float(pw["power"]) * dt / 3600.0
            totals["charged"] += float(s["charged"])
            totals["campus_from_tank"] += float(s["campus_from_tank"])
            totals["direct_cooling"] += direct
            totals["run"] += ran / self.substeps
            h, ta = float(s["h"]), float(s["temp_warm"])
        self._state = {"h": h, "temp_warm": ta}
        chwr = totals["chwr"] / (totals["run"] * self.substeps) if totals["run"] > 0 else ta
        return {
            "energy": totals["charge_energy"] + totals["direct_energy"],
            "charge_energy": totals["charge_energy"],
            "direct_energy": totals["direct_energy"],
            "charged": totals["charged"],
            "campus_from_tank": totals["campus_from_tank"],
            "direct_cooling": totals["direct_cooling"],
            "campus_flow": m_campus,
            "temp_return": t_ret,
            "temp_chwr": chwr,
            "chiller_run": totals["run"],
            "chillers_charging": float(n_charge) if totals["run"] > 0 else 0.0,
            "h": h,
            "temp_warm": ta,
        }


def _plant_parameters(p: ChilledWaterParameters) -> dict[str, float]:
    return {k: float(getattr(p, k)) for k in PLANT_KEYS}


class CampusLoadPlant:
    """The campus cooling load (appendix A.2), stepped hourly.

    Disturbances: ``temp_air`` [°C], ``hour`` (start of the hour, 0-23), ``day_of_week``
    (0 = Monday), ``day_of_year`` (1-366), ``sky_cover`` (opaque, tenths). No controls.
    Outputs: ``campus_load`` [kW] (mean over the hour) and the two mass temperatures.
    """

    stateless = False

    def __init__(self, parameters: CampusParameters | None = None) -> None:
        self.parameters = parameters or CampusParameters()
        self._state: dict[str, float] = {}

    @property
    def states(self) -> tuple[str, ...]:
        return ("temp_mass_in", "temp_mass_out")

    @property
    def outputs(self) -> dict[str, str]:
        return {"campus_load": "kW", "temp_mass_in": "degC", "temp_mass_out": "degC"}

    def reset(self, initial_state: Mapping[str, float] | None = None) -> dict[str, float]:
        """Start a run; default masses at the zone setpoint."""
        tz = self.parameters.temp_zone
        state = {"temp_mass_in": tz, "temp_mass_out": tz, **dict(initial_state or {})}
        self._state = {k: float(state[k]) for k in self.states}
        return dict(self._state)

    def step(
        self, controls: Mapping[str, Any], disturbances: Mapping[str, float]
    ) -> dict[str, float]:
        d = disturbances
        gains = campus_gains(
            d["hour"] + 0.5, d["day_of_week"], d["day_of_year"], d["sky_cover"], self.parameters
        )
        out = campus_load_step(
            self._state["temp_mass_in"],
            self._state["temp_mass_out"],
            d["temp_air"],
            gains["solar_outside"],
            gains["solar_inside"],
            gains["internal"],
            params=self.parameters,
        )
        self._state = {
            "temp_mass_in": float(out["temp_mass_in"]),
            "temp_mass_out": float(out["temp_mass_out"]),
        }
        return {"campus_load": float(out["load"]) / 1000.0, **self._state}
