"""Massless-zone model of the active facade case (dissertation chapter 4, equations 8-19).

A single south-facing office zone held at its heating/cooling setpoint, with automated exterior
shading and automated natural ventilation. The model is vectorized: every argument may be an
array, and all outputs broadcast to their common shape.

The dissertation's Table 1 (parameter values) is lost from the text; the values of
:class:`FacadeParameters` are calibrated, within physical ranges for a small south perimeter
office, to all the figures the dissertation publishes (section 4.1.5, Tables 3 and 4) by
``benchmarks/calibrate_facade.py``; the ranges, their sources and the fit are in
``docs/results-facade.md`` (section "Calibration").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FACADE_OUTPUTS", "FacadeParameters", "facade_model"]

#: Output name -> (units, long name). Energies are rates per floor area: averaged over an
#: hour, W/m² equals Wh/m² of that hour.
FACADE_OUTPUTS: dict[str, tuple[str, str]] = {
    "total_power": ("W m-2", "Heating + cooling + lighting energy use rate plus penalty (eq. 19)"),
    "heating_power": ("W m-2", "Heating energy use rate per floor area (eq. 15)"),
    "cooling_power": ("W m-2", "Cooling electricity use rate per floor area (eq. 16)"),
    "lighting_power": ("W m-2", "Lighting electricity use rate per floor area (eq. 17)"),
    "penalty": ("W m-2", "Multiple-solution penalty M*max(daylight-setpoint,0)*u_natvent (eq. 18)"),
    "thermal_load": ("W m-2", "Net thermal load on the zone at setpoint, + = cooling (eq. 14)"),
    "daylight_illuminance": ("lx", "Daylight illuminance at the reference point (eq. 11)"),
}


@dataclass(frozen=True)
class FacadeParameters:
    """Table 1 of the facade case, calibrated (the dissertation's values are lost).

    Calibrated fields (range of the search in brackets after the description) were fitted to
    the dissertation's published figures by ``benchmarks/calibrate_facade.py``; the others are
    fixed by the text or by convention.

    Attributes
    ----------
    floor_area : float
        Zone floor area, 4 m wide x 5 m deep. [m²]
    ceiling_height : float
        Floor-to-ceiling height. [m]
    window_area : float
        South window area: 80 % of the 4 m x 3 m facade (calibrated, 20-80 %; at the upper
        bound). [m²]
    wall_area : float
        Opaque south wall area (the rest of the facade); the other surfaces are
        adiabatic. [m²]
    u_wall : float
        Opaque wall U-value, an uninsulated older wall (calibrated, 0.3-2.0). [W/(m² K)]
    u_window : float
        Window U-value, single or poor double glazing in metal frames (calibrated,
        1.6-5.8). [W/(m² K)]
    shgc : float
        Solar heat gain coefficient of the glazing (calibrated, 0.25-0.85). [-]
    infil_min, infil_max : float
        Air changes at ``u_natvent = 0`` (infiltration of a leaky older facade; calibrated,
        0.2-1.5, at the upper bound) and at ``u_natvent = 1`` (single-sided ventilation
        through the operable window; calibrated, 2-10, at the lower bound). [1/h]
    rho_air, cp_air : float
        Air density [kg/m³] and specific heat [J/(kg K)].
    temp_zone : float
        Zone temperature setpoint. [°C]
    beta_direct, beta_diffuse : float
        Daylight illuminance at the reference point per unit direct / diffuse irradiance on
        the window (eq. 11; calibrated, 0.5-10 and 1-10; the fit puts beam near the upper and
        diffuse at the lower bound of its range). The irradiance is weighted by the glazing's
        incidence-angle modifier (``facade_study.IAM_B0``), so both refer to normal
        incidence, as the SHGC does. [lx/(W/m²)]
    light_setpoint : float
        Illuminance setpoint of the dimmable lights (calibrated, 300-750). [lx]
    lighting_power_density : float
        Lighting electric power at full output (calibrated, 5-16). [W/m² floor]
    lighting_heat_fraction : float
        Share of the lighting power that becomes heat in the zone: ``Q_lightGainMax`` of
        eq. 13 is ``lighting_heat_fraction * lighting_power_density``. Eqs. 13 and 17 have
        separate parameters in the lost Table 1; 1 (the default) ties them, lower values
        stand for luminaires vented to a return-air plenum (0.6-0.8 is common). Not
        calibrated: ``benchmarks/calibrate_facade.py --structural`` shows its effect. [-]
    heating_efficiency : float
        Heating system efficiency ``mu_heating``, an older gas furnace (calibrated,
        0.70-0.95; at the lower bound). [-]
    cooling_cop : float
        Cooling system coefficient of performance ``mu_cooling``, fans included (calibrated,
        2-4; at the upper bound). [-]
    penalty_weight : float
        ``M`` of eq. 18: large during optimization and in the online MPC model, 0 in the
        "real" plant of annual simulations (section 4.1.2). [W/(m² lx)]
    """

    floor_area: float = 20.0
    ceiling_height: float = 3.0
    # Calibrated: .venv/bin/python benchmarks/calibrate_facade.py (docs/results-facade.md).
    window_area: float = 9.6
    wall_area: float = 2.4
    u_wall: float = 1.17
    u_window: float = 4.03
    shgc: float = 0.574
    infil_min: float = 1.5
    infil_max: float = 2.0
    rho_air: float = 1.2
    cp_air: float = 1005.0
    temp_zone: float = 22.0
    beta_direct: float = 9.28
    beta_diffuse: float = 1.02
    light_setpoint: float = 411.0
    lighting_power_density: float = 11.03
    lighting_heat_fraction: float = 1.0
    heating_efficiency: float = 0.7
    cooling_cop: float = 4.0
    penalty_weight: float = 1.0

    def to_dict(self) -> dict[str, float]:
        """Return the parameters as a plain dict (for specs and NetCDF attrs)."""
        return asdict(self)


def facade_model(
    temp_air: ArrayLike,
    direct_solar: ArrayLike,
    diffuse_solar: ArrayLike,
    internal_gains: ArrayLike,
    u_shading: ArrayLike,
    u_natvent: ArrayLike,
    **parameters: float,
) -> dict[str, NDArray[np.float64]]:
    """Evaluate the massless facade zone (equations 8-19), vectorized.

    Parameters
    ----------
    temp_air : array_like
        Ambient dry-bulb temperature. [°C]
    direct_solar : array_like
        Direct (beam) irradiance on the window. [W/m² window]
    diffuse_solar : array_like
        Diffuse irradiance on the window (sky + ground reflected). [W/m² window]
    internal_gains : array_like
        Heat gains from people and plug loads. [W/m² floor]
    u_shading : array_like
        Shading fraction: the fraction of solar gain *and* daylight removed. [0-1]
    u_natvent : array_like
        Natural ventilation fraction between ``infil_min`` and ``infil_max``. [0-1]
    **parameters
        Overrides of :class:`FacadeParameters` fields (e.g. ``penalty_weight=0``).

    Returns
    -------
    dict of str to ndarray
        The outputs of :data:`FACADE_OUTPUTS`, broadcast to the inputs' common shape.

    Notes
    -----
    All heat flows are divided by the floor area, so energies are per m² of floor. Lighting
    energy (eq. 17) is written as ``(alpha_artificial / alpha_setpoint) * lighting_power_density``,
    i.e. eq. 17 with ``mu_lighting = light_setpoint / (lighting_power_density * floor_area)``,
    the same lights whose heat enters eq. 13.

    Examples
    --------
    >>> out = facade_model(5.0, 0.0, 0.0, 10.0, 0.0, 0.0)
    >>> bool(out["lighting_power"] == FacadeParameters().lighting_power_density)  # dark
    True
    """
    p = FacadeParameters(**parameters)
    t_amb = np.asarray(temp_air, dtype=float)
    q_dir = np.asarray(direct_solar, dtype=float)
    q_dif = np.asarray(diffuse_solar, dtype=float)
    gains = np.asarray(internal_gains, dtype=float)
    shade = np.asarray(u_shading, dtype=float)
    vent = np.asarray(u_natvent, dtype=float)

    dt = t_amb - p.temp_zone
    q_conduction = dt * (p.u_wall * p.wall_area + p.u_window * p.window_area)  # eq. 8 [W]
    ach = p.infil_min + vent * (p.infil_max - p.infil_min)
    volume = p.floor_area * p.ceiling_height
    q_infil = dt * ach / 3600.0 * volume * p.rho_air * p.cp_air  # eq. 9 [W]
    transmitted = 1.0 - shade
    q_solar = (q_dir + q_dif) * p.window_area * p.shgc * transmitted  # eq. 10 [W]
    daylight = (p.beta_direct * q_dir + p.beta_diffuse * q_dif) * transmitted  # eq. 11 [lx]
    artificial = np.maximum(p.light_setpoint - daylight, 0.0)  # eq. 12 [lx]
    light_fraction = artificial / p.light_setpoint
    q_light = light_fraction * p.lighting_heat_fraction * p.lighting_power_density
    q_internal = (q_light + gains) * p.floor_area  # eq. 13 [W]
    load = (q_conduction + q_infil + q_solar + q_internal) / p.floor_area  # eq. 14 [W/m²]
    heating = -np.minimum(load, 0.0) / p.heating_efficiency  # eq. 15
    cooling = np.maximum(load, 0.0) / p.cooling_cop  # eq. 16
    lighting = light_fraction * p.lighting_power_density  # eq. 17
    penalty = p.penalty_weight * np.maximum(daylight - p.light_setpoint, 0.0) * vent  # eq. 18
    total = heating + cooling + lighting + penalty  # eq. 19
    shape = np.broadcast_shapes(
        t_amb.shape, q_dir.shape, q_dif.shape, gains.shape, shade.shape, vent.shape
    )
    out = {
        "total_power": total,
        "heating_power": heating,
        "cooling_power": cooling,
        "lighting_power": lighting,
        "penalty": penalty,
        "thermal_load": load,
        "daylight_illuminance": daylight,
    }
    return {k: v if v.shape == shape else np.broadcast_to(v, shape) for k, v in out.items()}
