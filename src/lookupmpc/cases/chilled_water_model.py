"""Models of the UC Merced-like chilled-water plant with storage (dissertation chapter 7, appendix).

Pure, vectorized functions (the physics layer):

* :func:`plant_power` - the steady-state chiller + cooling-tower plant, eq. 22:
  ``P = plant(T_wb, T_cws, T_chwr, T_chws, m, n_chillers)``, for 1 or 2 chillers running;
* :func:`tank_substep` - the two-node stratified tank (thermocline height ``h``, warm-node
  temperature ``Ta``; the cold node is at the chillers' supply temperature), section 7.1.4;
* :func:`extraterrestrial_horizontal`, :func:`campus_gains`, :func:`campus_load_step` - the
  campus load model, eqs. 26-33 with Table 19's parameters;
* :func:`campus_return` - the campus return-temperature model, the counterflow coil of eqs.
  34-42 with the calibrated gamma, alpha1, alpha2, beta;
* :func:`night_charge` - the sub-problem of eq. 23-24: one night's charging from a start time
  at a condenser setpoint, with the night's wet-bulb profile parametrized by its minimum and
  range (section 7.3) and the warm node's overnight drift from average campus returns.

The text does not give the plant's sizes and curves (a Modelica model gridded into a table,
section 7.4.2); :class:`ChilledWaterParameters` holds our documented choices.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CHILLED_WATER_OUTPUTS",
    "CP_WATER",
    "CampusParameters",
    "ChilledWaterParameters",
    "campus_gains",
    "campus_load_step",
    "campus_return",
    "extraterrestrial_horizontal",
    "night_charge",
    "night_charge_model",
    "plant_power",
    "tank_substep",
    "wet_bulb",
]

#: Specific heat of water. [J/(kg K)]
CP_WATER = 4186.0
#: Specific heat of air. [J/(kg K)]
CP_AIR = 1005.0
_K = 273.15
#: Hours of the night window, 10 pm to 8 am (section 7.2). [h]
NIGHT_HOURS = 10
#: Shortfall of a delivered charge still counted as delivered (``charge_required``). [kWh]
SHORTFALL_TOLERANCE = 1.0

#: Parameters of :func:`plant_power` among :class:`ChilledWaterParameters`.
PLANT_KEYS = (
    "chiller_capacity",
    "carnot_fraction",
    "evaporator_approach",
    "condenser_lift",
    "standby_fraction",
    "tower_approach",
    "tower_design_rejection",
    "tower_fan_power",
    "pump_power",
    "chiller_flow",
)

CHILLED_WATER_OUTPUTS: dict[str, tuple[str, str]] = {
    "objective": ("kWh", "Overnight plant energy plus the penalty for charge not delivered"),
    "energy": ("kWh", "Overnight plant electricity (chillers, towers, pumps)"),
    "q_delivered": ("kWh", "Cooling charged into the tank overnight"),
    "shortfall": ("kWh", "Requested charge not delivered by 8 am"),
    "t_stop": ("h", "Charging stop time, hours after 10 pm"),
    "cop": ("1", "Overnight plant COP (charge / electricity)"),
    "temp_chwr_mean": ("degC", "Mean chiller return (tank warm-node) temperature while charging"),
}


@dataclass(frozen=True)
class ChilledWaterParameters:
    """Plant and tank parameters (assumptions where the text is silent, reasons given).

    Attributes
    ----------
    tank_volume : float
        Two million gallons (section 7.1.1). [m³]
    temp_supply : float
        Chilled-water supply temperature, held at 4 °C (section 7.1.4). [°C]
    n_chillers : int
        Chillers running while charging: fixed at 2 in the dissertation's study (section
        7.1.4, the default); 1 or 2 in the extension of section 7.9.2, where each value has
        its own sub-table (:func:`lookupmpc.cases.chilled_water.solve_chillers`).
    chiller_flow : float
        Flow through each chiller when charging, fixed at its maximum (section 7.1.4;
        assumption: 90 kg/s, so two chillers charge about 7.5 MW at a 14 °C warm node and the
        tank's ~90 MWh in a long night, matching Table 11's 10-90 MWh). [kg/s]
    chiller_capacity : float
        Cooling capacity of one chiller (assumption, above what the fixed flow asks at a 16 °C
        warm node, so the 4 °C supply is always met). [kW]
    carnot_fraction : float
        Chiller COP at full load as a fraction of the Carnot COP between the evaporating and
        condensing temperatures (assumption; 6.4 at a 16 °C condenser setpoint). [-]
    evaporator_approach, condenser_lift : float
        Evaporating temperature below the supply, condensing temperature above the condenser
        water supply. [K]
    standby_fraction : float
        Part-load curve of a chiller: ``P = Q/COP * (1 - c + c/PLR)`` (a constant share ``c``
        of the full-load power, assumption). [-]
    tower_approach : float
        Tower approach at design heat rejection and full fan speed (assumption). [K]
    tower_design_rejection : float
        Design heat rejection of the towers, shared by the running chillers (assumption:
        every tower cell runs whatever the number of chillers, so one chiller rejects its heat
        at a smaller approach or a lower fan speed). [kW]
    tower_fan_power : float
        Fan power of the towers at full speed (cube law in speed; minimum speed 0.25). [kW]
    pump_power : float
        Condenser- and primary chilled-water pumps of one running chiller at its charging
        flow (constant flow; each chiller has its own pair, assumption). [kW]
    night_h : float
        Thermocline height assumed at 10 pm by the sub-problem (section 7.3: "by assuming a
        value for h10pm"). [-]
    shortfall_penalty : float
        Sub-problem penalty per kWh of requested charge not delivered. [kWh/kWh]
    charge_required : bool
        If true, an evaluation that does not deliver the requested charge by 8 am (more than
        :data:`SHORTFALL_TOLERANCE` short) is infeasible: its objective is NaN, which the
        optimizer never accepts, so a grid point where no start time delivers the charge
        fails (a hole: the charge is beyond the running chillers' night capacity). False
        (default, the dissertation's study): the shortfall is only penalized.
    wetbulb_profile : tuple of 10 floats
        Normalized overnight wet-bulb curve, 10 pm ... 7 am (0 at the minimum, 1 at the
        maximum), from the TMY file (section 7.3, Figure 62); see :func:`night_profiles`.
    night_return_temp, night_campus_flow : tuple of 10 floats
        Average campus return temperature [°C] and flow [kg/s] by night hour (Figure 63).
    """

    tank_volume: float = 7570.0
    temp_supply: float = 4.0
    n_chillers: int = 2
    chiller_flow: float = 90.0
    chiller_capacity: float = 5000.0
    carnot_fraction: float = 0.45
    evaporator_approach: float = 1.5
    condenser_lift: float = 6.0
    standby_fraction: float = 0.15
    tower_approach: float = 4.0
    tower_design_rejection: float = 12000.0
    tower_fan_power: float = 150.0
    pump_power: float = 120.0
    night_h: float = 0.2
    shortfall_penalty: float = 1.0
    charge_required: bool = False
    wetbulb_profile: tuple[float, ...] = (0.93, 0.82, 0.7, 0.57, 0.45, 0.33, 0.22, 0.11, 0.02, 0.0)
    night_return_temp: tuple[float, ...] = (12.0,) * NIGHT_HOURS
    night_campus_flow: tuple[float, ...] = (10.0,) * NIGHT_HOURS

    def to_dict(self) -> dict[str, float | list[float]]:
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

    @property
    def tank_capacity_per_kelvin(self) -> float:
        """Tank heat capacity. [kWh/K]"""
        return 1000.0 * self.tank_volume * CP_WATER / 3.6e6


def wet_bulb(temp_air: ArrayLike, relative_humidity: ArrayLike) -> NDArray[np.float64]:
    """Wet-bulb temperature from dry bulb and relative humidity (Stull 2011). [°C]

    Accurate to about 0.3 K for 5-99 % RH at sea-level pressure (the EPW files give dry bulb
    and RH; Merced and San Francisco are near sea level).
    """
    t = np.asarray(temp_air, dtype=float)
    rh = np.clip(np.asarray(relative_humidity, dtype=float), 1.0, 100.0)
    return (
        t * np.arctan(0.151977 * np.sqrt(rh + 8.313659))
        + np.arctan(t + rh)
        - np.arctan(rh - 1.676331)
        + 0.00391838 * rh**1.5 * np.arctan(0.023101 * rh)
        - 4.686035
    )


# ---------------------------------------------------------------------------- plant (eq. 22)
def plant_power(
    temp_wetbulb: ArrayLike,
    temp_cws: ArrayLike,
    temp_chwr: ArrayLike,
    flow: ArrayLike,
    temp_chws: float = 4.0,
    n_chillers: ArrayLike = 2,
    **parameters: float,
) -> dict[str, NDArray[np.float64]]:
    """Steady-state chiller + tower plant (eq. 22), vectorized.

    The chillers cool ``flow`` from ``temp_chwr`` to ``temp_chws`` (up to their capacity) with
    a full-load COP that is a fraction of Carnot between the evaporating
    (``T_chws - evaporator_approach``) and condensing (``T_cws + condenser_lift``)
    temperatures, and a part-load curve ``P = Q/COP (1 - c + c/PLR)``. The towers reach
    ``T_cws = max(setpoint, T_wb + a_min)`` with ``a_min = tower_approach * rejection /
    tower_design_rejection`` at full fan; the fan runs at the speed ``s`` whose approach
    ``a_min / s^0.7`` meets the setpoint (``0.25 <= s <= 1``), drawing ``tower_fan_power * s^3``.
    The heat rejected is estimated in one fixed-point pass (``Q (1 + 1/COP)`` from a first
    guess of 6.5). The towers are shared: their design rejection does not depend on the
    number of chillers running. Each running chiller's pumps draw ``pump_power`` in
    proportion to the flow (all of it at the fixed charging flow of ``chiller_flow`` per
    chiller); below 20 % part load the chillers cycle (the part-load factor of 20 % applies
    and the fans run for that duty).

    Parameters
    ----------
    temp_wetbulb : array_like
        Outdoor wet-bulb temperature. [°C]
    temp_cws : array_like
        Condenser water supply setpoint. [°C]
    temp_chwr : array_like
        Chilled water return to the chillers (the tank's warm node). [°C]
    flow : array_like
        Total chilled-water flow through the chillers (0 when off). [kg/s]
    temp_chws : float
        Chilled water supply. [°C]
    n_chillers : array_like
        Chillers running (1 or 2; broadcast with the other inputs).
    **parameters
        Overrides of the plant entries of :class:`ChilledWaterParameters` (:data:`PLANT_KEYS`).

    Returns
    -------
    dict
        ``cooling`` [kW], ``power`` (chillers + fans + pumps) [kW], ``chiller_power``,
        ``fan_power`` [kW], ``temp_cws`` (achieved) [°C], ``cop`` [-].
    """
    d = ChilledWaterParameters()
    k = {key: float(parameters.get(key, getattr(d, key))) for key in PLANT_KEYS}
    twb = np.asarray(temp_wetbulb, dtype=float)
    tsp = np.asarray(temp_cws, dtype=float)
    tr = np.asarray(temp_chwr, dtype=float)
    m = np.asarray(flow, dtype=float)
    n = np.asarray(n_chillers, dtype=float)
    cap_n = n * k["chiller_capacity"]
    cooling = np.clip(m * (CP_WATER / 1000.0) * (tr - temp_chws), 0.0, cap_n)
    on = cooling > 0
    t_evap_k = temp_chws - k["evaporator_approach"] + _K
    c = k["standby_fraction"]
    plr = cooling / cap_n
    duty = np.clip(plr / 0.2, 0.0, 1.0)  # below 20 % part load the chillers cycle
    load_factor = 1 - c + c / np.maximum(plr, 0.2)
    a_per_kw = k["tower_approach"] / k["tower_design_rejection"]
    a_min = a_per_kw * cooling * (1 + load_factor / 6.5)
    tcws = np.maximum(tsp, twb + a_min)
    cop_full = k["carnot_fraction"] * t_evap_k / (tcws + k["condenser_lift"] + _K - t_evap_k)
    chiller = cooling / cop_full * load_factor
    speed = np.clip((a_min / np.maximum(tcws - twb, 1e-6)) ** (1 / 0.7), 0.25, 1.0)
    fan = np.where(on, k["tower_fan_power"] * speed**3 * duty, 0.0)
    pumps = np.where(on, k["pump_power"] * n * np.clip(m / (n * k["chiller_flow"]), 0, 1), 0.0)
    power = chiller + fan + pumps
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = np.where(on, cooling / power, 0.0)
    return {
        "cooling": cooling,
        "power": power,
        "chiller_power": chiller,
        "fan_power": fan,
        "temp_cws": np.where(on, tcws, tsp),
        "cop": cop,
    }


# ---------------------------------------------------------------------------- tank
def tank_substep(
    h: ArrayLike,
    temp_warm: ArrayLike,
    chiller_flow: ArrayLike,
    campus_flow: ArrayLike,
    temp_return: ArrayLike,
    dt: float,
    tank_volume: float = 7570.0,
    temp_supply: float = 4.0,
) -> dict[str, NDArray[np.float64]]:
    """One sub-step of the two-node stratified tank (section 7.1.4), energy-conserving.

    Two well-mixed volumes with a sharp thermocline at height ``h`` (fraction of the tank
    volume that is cold, at ``temp_supply``); no wall losses (section 7.1.4). In one step the
    chillers draw ``chiller_flow`` from the warm node and return it at ``temp_supply`` to the
    cold node; the campus draws ``campus_flow`` from the cold node and returns it at
    ``temp_return`` to the warm node (mixed in). Flows are limited by the volumes available:
    charging stops when the tank is full; when the cold node is empty the campus takes the
    rest directly from the chillers (``direct_cooling``).

    Returns
    -------
    dict
        ``h`` [-], ``temp_warm`` [°C] after the step; ``charged`` (cooling put into the tank by
        the chillers), ``campus_from_tank`` and ``direct_cooling`` (campus load the tank could
        not supply) over the step [kWh]; ``chiller_flow`` actually run [kg/s] and
        ``temp_chwr`` (chiller return temperature) [°C].
    """
    rho = 1000.0
    h_ = np.asarray(h, dtype=float)
    ta = np.asarray(temp_warm, dtype=float)
    mch = np.asarray(chiller_flow, dtype=float)
    mc = np.asarray(campus_flow, dtype=float)
    tr = np.asarray(temp_return, dtype=float)
    v_cold = h_ * tank_volume
    v_warm = tank_volume - v_cold
    # chillers: warm -> cold, limited by the warm volume (tank full)
    v_ch = np.minimum(mch * dt / rho, v_warm)
    charged = v_ch * rho * CP_WATER * (ta - temp_supply) / 3.6e6
    v_cold = v_cold + v_ch
    v_warm = v_warm - v_ch
    # campus: cold -> warm at temp_return, limited by the cold volume (tank empty)
    v_c = np.minimum(mc * dt / rho, v_cold)
    v_direct = mc * dt / rho - v_c
    from_tank = v_c * rho * CP_WATER * (tr - temp_supply) / 3.6e6
    direct = v_direct * rho * CP_WATER * (tr - temp_supply) / 3.6e6
    v_cold = v_cold - v_c
    new_warm = v_warm + v_c
    with np.errstate(divide="ignore", invalid="ignore"):
        ta_new = np.where(new_warm > 1e-9, (v_warm * ta + v_c * tr) / new_warm, ta)
    return {
        "h": v_cold / tank_volume + 0.0 * ta_new,
        "temp_warm": ta_new,
        "charged": charged,
        "campus_from_tank": from_tank,
        "direct_cooling": direct,
        "chiller_flow": v_ch * rho / dt,
        "temp_chwr": ta,
    }


def tank_energy(
    h: ArrayLike, temp_warm: ArrayLike, tank_volume: float = 7570.0, temp_reference: float = 4.0
) -> NDArray[np.float64]:
    """Enthalpy of the tank above ``temp_reference`` (the cold node's temperature). [kWh]"""
    hv = np.asarray(h, dtype=float)
    return (
        (1 - hv)
        * tank_volume
        * 1000.0
        * CP_WATER
        * (np.asarray(temp_warm) - temp_reference)
        / 3.6e6
    )


# ---------------------------------------------------------------------------- campus load
@dataclass(frozen=True)
class CampusParameters:
    """Campus load model parameters: Table 19 (calibrated), and the text's constants.

    Attributes
    ----------
    cloud_cover : tuple of 4 floats
        Table 19's ``cloudCover`` values for few, scattered, broken clouds and overcast. We read
        them as the fraction of clear-sky solar gain removed (the factor applied is ``1 -
        value``; clear sky keeps all): taken literally as multipliers, an overcast hour would
        get 4.6 times the solar gain of a hour with few clouds.
    solar_outside, solar_inside : float
        ``bldgSolarOutside/InsideQperExtratHoriz`` [W per unit of normalized extraterrestrial
        horizontal radiation].
    occupied_weekday, occupied_saturday, occupied_sunday, baseline : float
        ``QintOccupied``, ``QintOccupiedSaturday``, ``QintOccupiedSunday``, ``QintBaseline``;
        the occupied gains are added to the baseline during occupied hours (assumption). [W]
    occupied_start, occupied_end : float
        ``occDayStart`` (missing from Table 19: 7 h assumed) and ``occDayEnd`` (20 h). [h]
    ua_inst, ua_outside, ua_inside, ua_middle : float
        ``UA_inst = 1/R1``, ``UAcOut = 1/R2``, ``UAcIn = 1/R4``, ``UAcMiddle = 1/R3``. [W/K]
    cap_inside, cap_outside : float
        ``WallCapInside``, ``WallCapOutside`` read as the heat capacities of the inside and
        outside masses. [J/K]
    temp_zone : float
        Indoor setpoint (assumption: the return-air temperature of the coil model, 296.66 K).
        [°C]
    latitude : float
        Site latitude (Merced). [deg]
    """

    cloud_cover: tuple[float, ...] = (0.175, 0.4, 0.6, 0.8)
    solar_outside: float = 400000.0
    solar_inside: float = 400000.0
    occupied_weekday: float = 500000.0
    occupied_saturday: float = 250000.0
    occupied_sunday: float = 125000.0
    baseline: float = 527000.0
    occupied_start: float = 7.0
    occupied_end: float = 20.0
    ua_inst: float = 66200.0
    ua_outside: float = 100000.0
    ua_inside: float = 100000.0
    ua_middle: float = 99600.0
    cap_inside: float = 5000012800.0
    cap_outside: float = 500000000.0
    temp_zone: float = 296.66 - _K
    latitude: float = 37.37


def extraterrestrial_horizontal(
    hour: ArrayLike, day_of_year: ArrayLike, latitude: float
) -> NDArray[np.float64]:
    """Normalized extraterrestrial horizontal radiation, eqs. 26-28 (cosine of the zenith, >= 0)."""
    solar_hour = np.radians((np.asarray(hour, dtype=float) - 12.0) * 15.0)
    dec = np.radians(-23.45 * np.cos(np.radians(360.0 * (np.asarray(day_of_year) + 10) / 365.0)))
    lat = np.radians(latitude)
    return np.maximum(
        0.0, np.cos(solar_hour) * np.cos(dec) * np.cos(lat) + np.sin(dec) * np.sin(lat)
    )


def campus_gains(
    hour: ArrayLike,
    day_of_week: ArrayLike,
    day_of_year: ArrayLike,
    sky_cover: ArrayLike,
    params: CampusParameters | None = None,
) -> dict[str, NDArray[np.float64]]:
    """The Gains component: solar (eqs. 29-30) and scheduled internal gains. [W]

    ``sky_cover`` is the EPW opaque sky cover [tenths]: 0-1 clear, 2-3 few, 4-5 scattered,
    6-8 broken, 9-10 overcast (our mapping to the four categories of Table 19).
    """
    p = params or CampusParameters()
    sky = np.asarray(sky_cover, dtype=float)
    removed = np.select(
        [sky < 1.5, sky < 3.5, sky < 5.5, sky < 8.5], [0.0, *p.cloud_cover[:3]], p.cloud_cover[3]
    )
    extra = extraterrestrial_horizontal(hour, day_of_year, p.latitude)
    hr = np.asarray(hour, dtype=float)
    dow = np.asarray(day_of_week)
    occupied = (hr >= p.occupied_start) & (hr < p.occupied_end)
    adder = np.select(
        [dow < 5, dow == 5], [p.occupied_weekday, p.occupied_saturday], p.occupied_sunday
    )
    return {
        "solar_outside": (1 - removed) * extra * p.solar_outside,
        "solar_inside": (1 - removed) * extra * p.solar_inside,
        "internal": p.baseline + np.where(occupied, adder, 0.0),
    }


def campus_load_step(
    temp_mass_in: ArrayLike,
    temp_mass_out: ArrayLike,
    temp_air: ArrayLike,
    solar_outside: ArrayLike,
    solar_inside: ArrayLike,
    internal: ArrayLike,
    dt: float = 3600.0,
    substeps: int = 12,
    params: CampusParameters | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Advance the RC model (eqs. 31-33) by ``dt`` and return the mean cooling load.

    Explicit Euler over ``substeps`` (the fastest time constant, the outside mass, is about
    2500 s; 300 s sub-steps are stable and accurate). Returns the new mass temperatures [°C]
    and the mean load over the step ``load`` [W].
    """
    p = params or CampusParameters()
    tin = np.asarray(temp_mass_in, dtype=float)
    tout = np.asarray(temp_mass_out, dtype=float)
    ta = np.asarray(temp_air, dtype=float)
    tz = p.temp_zone
    internal = np.asarray(internal, dtype=float)
    solar_inside = np.asarray(solar_inside, dtype=float)
    solar_outside = np.asarray(solar_outside, dtype=float)
    h = dt / substeps
    load = np.zeros(np.broadcast_shapes(tin.shape, ta.shape))
    for _ in range(substeps):
        q = np.maximum(0.0, internal + p.ua_inside * (tin - tz) + p.ua_inst * (ta - tz))
        load = load + q / substeps
        d_in = (solar_inside + p.ua_middle * (tout - tin) + p.ua_inside * (tz - tin)) / p.cap_inside
        d_out = (
            solar_outside + p.ua_outside * (ta - tout) + p.ua_middle * (tin - tout)
        ) / p.cap_outside
        tin = tin + h * d_in
        tout = tout + h * d_out
    return {"temp_mass_in": tin, "temp_mass_out": tout, "load": load}


# ---------------------------------------------------------------------------- return temperature
#: Calibrated return-temperature model constants (appendix A.3.2).
RETURN_MODEL = {
    "temp_air_return": 296.66,
    "temp_air_out": 284.84,
    "gamma": 0.1355,
    "alpha1": 7.3443e-05,
    "alpha2": 1.5464e-04,
    "beta": 56.025,
}


def campus_return(
    load: ArrayLike,
    temp_air: ArrayLike,
    temp_supply: ArrayLike = 4.0,
    buildings: float = 5.0,
    min_delta_t: float = 3.0,
    flow_max: float = 1000.0,
    iterations: int = 60,
) -> dict[str, NDArray[np.float64]]:
    """Campus chilled-water flow and return temperature, the counterflow coil (eqs. 34-42).

    Solves ``Q = m_w c_w (T_wo - T_wi)`` (34) and ``Q = UA dT_m`` (35) with the LMTD (36),
    entering air ``T_ai = T_airReturn + gamma (T_amb - T_airReturn)`` (37), ``UA = zeta (alpha1
    m_w^-0.85 + alpha2 m_a^-0.85)^-1`` (38, 40), ``m_a = Q / (c_pa (T_ai - T_ao))`` (39),
    ``zeta = 1 / (1 + beta xi^2)`` (41) and the C&O building's ``xi`` (42), by bisection on
    ``log m_w`` (the residual ``UA dT_m - Q`` increases with ``m_w``). Where no flow up to
    ``flow_max`` meets the load (footnote 3 of the appendix), the flow is ``flow_max``; loads
    below 1 kW give no flow.

    The calibrated constants and eq. 42 are those of the C&O building (a single air handler,
    loads of 0.1-0.6 MW: ``xi`` crosses zero at 0.57 MW), which the dissertation "extrapolated to
    the campus level". We extrapolate by treating the campus as ``buildings`` identical
    C&O-like coils sharing the load (assumption): each sees ``Q / buildings``; the flows add.
    The water temperature rise is at least ``min_delta_t`` [K] (valves throttle at low loads;
    without the floor the model returns supply-temperature water at huge flows there).

    Parameters
    ----------
    load : array_like
        Campus cooling load. [W]
    temp_air : array_like
        Outdoor dry-bulb temperature. [°C]
    temp_supply : array_like
        Chilled-water supply temperature. [°C]

    Returns
    -------
    dict
        ``flow`` [kg/s] (campus total), ``temp_return`` [°C], ``converged`` (bool).
    """
    c = RETURN_MODEL
    q, tamb, twi = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (load, temp_air, temp_supply))
    )
    q = q / buildings
    twi_k = twi + _K
    t_ai = c["temp_air_return"] + c["gamma"] * (tamb + _K - c["temp_air_return"])
    t_ao = c["temp_air_out"]
    active = q > 1000.0
    qa = np.where(active, q, 1000.0)
    m_a = qa / (CP_AIR * np.maximum(t_ai - t_ao, 0.1))
    xi = (-0.9074 * np.log(1 + qa) + 12.329 - 0.3) / (12.329 - 0.3)
    zeta = 1.0 / (1.0 + c["beta"] * xi**2)

    def residual(m_w: NDArray[np.float64]) -> NDArray[np.float64]:
        t_wo = twi_k + qa / (m_w * CP_WATER)
        d1 = t_ai - t_wo
        d2 = t_ao - twi_k
        with np.errstate(divide="ignore", invalid="ignore"):
            lmtd = np.where(
                np.abs(d1 - d2) > 1e-9, (d1 - d2) / np.log(np.maximum(d1, 1e-12) / d2), d2
            )
        lmtd = np.where(d1 > 0, lmtd, 0.0)
        ua = zeta / (c["alpha1"] * m_w**-0.85 + c["alpha2"] * m_a**-0.85)
        return ua * lmtd - qa

    # lowest flow: return water at the entering air temperature
    lo = np.log(qa / (CP_WATER * np.maximum(t_ai - twi_k, 0.1)) * 1.0001)
    hi = np.full_like(lo, np.log(flow_max))
    converged = residual(np.exp(hi)) >= 0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        pos = residual(np.exp(mid)) >= 0
        hi = np.where(pos, mid, hi)
        lo = np.where(pos, lo, mid)
    m_w = np.where(converged, np.exp(hi), flow_max)
    # at low loads the coil model returns water barely warmer than the supply (and does not
    # converge below ~20 kW per coil); buildings' valves throttle instead: a floor on the
    # water temperature rise keeps the flow finite (assumption, min_delta_t)
    t_wo = np.maximum(twi_k + qa / (m_w * CP_WATER), twi_k + min_delta_t) - _K
    m_w = qa / (CP_WATER * (t_wo + _K - twi_k))
    return {
        "flow": np.where(active, m_w * buildings, 0.0),
        "temp_return": np.where(active, t_wo, twi),
        "converged": converged | ~active,
    }


# ---------------------------------------------------------------------------- sub-problem
def night_charge(
    q_charge: ArrayLike,
    temp_wb_min: ArrayLike,
    temp_wb_range: ArrayLike,
    temp_warm_10pm: ArrayLike,
    t_start: ArrayLike,
    temp_cws: ArrayLike,
    substeps_per_hour: int = 2,
    **parameters: Any,
) -> dict[str, NDArray[np.float64]]:
    """One night's charging (eq. 23): start at ``t_start``, charge ``q_charge``, report energy.

    From 10 pm (``t = 0``) to 8 am (``t = 10`` h), in sub-steps: the wet bulb follows
    ``T_wbMin + T_wbRange * profile(t)`` (section 7.3); the chillers run at their fixed
    maximum flow from ``t_start`` until the requested charge is delivered (the last sub-step
    partly) or 8 am; the warm node starts at ``T_a10pm`` with the assumed height ``night_h``
    and drifts with the average overnight campus return (Figure 63's approximation).
    ``n_chillers`` chillers run (a parameter, or an array broadcast with the inputs), each at
    ``chiller_flow``: one chiller charges at half the rate of two, so charges beyond its night
    capacity fall short (infeasible with ``charge_required``, section 7.9.2's 1-chiller table).

    Parameters
    ----------
    q_charge : array_like
        Requested charge. [MWh]
    temp_wb_min, temp_wb_range : array_like
        Night's minimum wet bulb and its range. [°C], [K]
    temp_warm_10pm : array_like
        Warm-node temperature at 10 pm. [°C]
    t_start : array_like
        Start of charging, hours after 10 pm, in [0, 10]. [h]
    temp_cws : array_like
        Condenser water supply setpoint for the night. [°C]

    Returns
    -------
    dict
        The outputs of :data:`CHILLED_WATER_OUTPUTS`.
    """
    p: dict[str, Any] = {**ChilledWaterParameters().to_dict(), **parameters}
    q_req, twb_min, twb_rng, ta, ts, tcws = np.broadcast_arrays(
        *(
            np.asarray(a, dtype=float)
            for a in (q_charge, temp_wb_min, temp_wb_range, temp_warm_10pm, t_start, temp_cws)
        )
    )
    q_req = q_req * 1000.0  # kWh
    profile = np.asarray(p["wetbulb_profile"], dtype=float)
    t_ret = np.asarray(p["night_return_temp"], dtype=float)
    m_campus = np.asarray(p["night_campus_flow"], dtype=float)
    n_ch = np.broadcast_to(np.asarray(p["n_chillers"], dtype=float), q_req.shape)
    if np.any(n_ch < 1):
        raise ValueError(f"n_chillers: expected at least 1 chiller, got {p['n_chillers']!r}")
    m_max = n_ch * float(p["chiller_flow"])
    volume = float(p["tank_volume"])
    t_sup = float(p["temp_supply"])
    plant_kw = {k: float(p[k]) for k in PLANT_KEYS}
    dt_h = 1.0 / substeps_per_hour
    h = np.full(q_req.shape, float(p["night_h"]))
    energy = np.zeros(q_req.shape)
    delivered = np.zeros(q_req.shape)
    t_stop = np.full(q_req.shape, float(NIGHT_HOURS))
    chwr_sum = np.zeros(q_req.shape)
    run_sum = np.zeros(q_req.shape)
    hours = np.arange(NIGHT_HOURS, dtype=float)
    for j in range(NIGHT_HOURS * substeps_per_hour):
        t0 = j * dt_h
        tm = t0 + dt_h / 2
        prof = np.interp(tm - 0.5, hours, profile)
        twb = twb_min + twb_rng * prof
        hour = min(int(t0), NIGHT_HOURS - 1)
        on = np.clip((t0 + dt_h - ts) / dt_h, 0.0, 1.0)  # share of the sub-step after t_start
        # full-flow charge of this sub-step, limited to what is still requested
        full = m_max * CP_WATER * (ta - t_sup) / 1000.0 * dt_h * on  # kWh
        remaining = np.maximum(q_req - delivered, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            share = np.where(full > 0, np.clip(remaining / full, 0.0, 1.0), 0.0)
        run = on * share  # share of the sub-step with the chillers at full flow
        pw = plant_power(twb, tcws, ta, m_max, t_sup, n_ch, **plant_kw)
        step = tank_substep(
            h, ta, m_max * run, m_campus[hour], t_ret[hour], dt_h * 3600.0, volume, t_sup
        )
        ran = step["chiller_flow"] / m_max  # after the tank-full limit
        energy = energy + pw["power"] * ran * dt_h
        before = delivered
        delivered = delivered + step["charged"]
        chwr_sum = chwr_sum + ta * ran
        run_sum = run_sum + ran
        done = (before < q_req - 1e-6) & (delivered >= q_req - 1e-6)
        t_stop = np.where(done, np.maximum(t0, ts) + ran * dt_h, t_stop)
        h = step["h"]
        ta = step["temp_warm"]
    shortfall = np.maximum(q_req - delivered, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = np.where(energy > 0, delivered / energy, 0.0)
        chwr = np.where(run_sum > 0, chwr_sum / run_sum, np.nan)
    penalty = float(p["shortfall_penalty"]) * shortfall
    objective = energy + penalty
    if bool(p.get("charge_required", False)):
        objective = np.where(shortfall > SHORTFALL_TOLERANCE, np.nan, objective)
    return {
        "objective": objective,
        "energy": energy,
        "q_delivered": delivered,
        "shortfall": shortfall,
        "t_stop": t_stop,
        "cop": cop,
        "temp_chwr_mean": np.where(np.isfinite(chwr), chwr, ta),
    }


def night_charge_model(
    q_charge: ArrayLike,
    temp_wb_min: ArrayLike,
    temp_wb_range: ArrayLike,
    temp_warm_10pm: ArrayLike,
    t_start: ArrayLike,
    temp_cws: ArrayLike,
    **parameters: Any,
) -> dict[str, NDArray[np.float64]]:
    """The sub-problem model for :class:`lookupmpc.PythonModel` (see :func:`night_charge`)."""
    return night_charge(
        q_charge, temp_wb_min, temp_wb_range, temp_warm_10pm, t_start, temp_cws, **parameters
    )
