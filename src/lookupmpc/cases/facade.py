"""Case study 1: active facade, shading + natural ventilation (dissertation chapter 4).

A massless south office zone (:mod:`lookupmpc.cases.facade_model`, equations 8-19) with two
controls, the shading fraction and the natural ventilation fraction, and four disturbances.
The grid is Table 2 of the dissertation: ambient temperature 0-30 °C step 2, direct and diffuse
solar on the window 0-1000 W/m² step 200, internal gains 2-18 W/m² step 4: 2880 points.

Examples
--------
>>> from lookupmpc.cases import facade
>>> facade.problem().n_points
2880
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..optimize.base import OptimizerSettings
from ..problem import Condition, Control, Problem
from ..scenario import Simulation
from .facade_model import FACADE_OUTPUTS, FacadeParameters, facade_model

__all__ = ["FACADE_OUTPUTS", "FacadeParameters", "baseline_rule", "facade_model", "problem"]

MODEL_FUNCTION = "lookupmpc.cases.facade_model:facade_model"


#: Values of the internal-gains axis (2-18 W/m², evenly spaced): Table 2's 5 (step 4,
#: inferred: 2880 = 16 x 6 x 6 x 5) and the 8 that Table 4's grid sizes imply (1152, 2048 and
#: 6272 are 9, 16 and 49 solar combinations times 128 = 16 ambient x 8 gains values).
GAINS_VALUES, GAINS_VALUES_TABLE4 = 5, 8


def conditions(
    direct_step: float = 200.0,
    diffuse_step: float = 200.0,
    solar_max: float = 1000.0,
    gains_values: int = GAINS_VALUES,
) -> tuple[Condition, ...]:
    """The conditions grid (Table 2); the solar axes and the gains axis vary in Table 4's."""
    return (
        Condition.from_range("temp_air", 0, 30, 2, "degC", "Ambient dry-bulb temperature"),
        Condition.from_range(
            "direct_solar",
            0,
            solar_max,
            direct_step,
            "W m-2",
            "Direct solar irradiance on the window",
        ),
        Condition.from_range(
            "diffuse_solar",
            0,
            solar_max,
            diffuse_step,
            "W m-2",
            "Diffuse solar irradiance on the window",
        ),
        Condition(
            "internal_gains",
            tuple(float(v) for v in np.linspace(2.0, 18.0, gains_values)),
            "W m-2",
            "Heat gains from people and plug loads per floor area",
        ),
    )


# Both searches start from the do-nothing position (shades open, window closed). Where a
# control has no effect (shading with no sun) the optimum is not unique and the search stays
# at its start, so the table says "open" at night instead of an arbitrary middle value, and
# interpolation towards dawn starts from there.
CONTROLS = (
    Control(
        "u_shading",
        0.0,
        1.0,
        initial=0.0,
        step=0.1,
        units="1",
        long_name="Shading fraction (solar gain and daylight removed)",
    ),
    Control(
        "u_natvent",
        0.0,
        1.0,
        initial=0.0,
        step=0.1,
        units="1",
        long_name="Natural ventilation fraction (between min and max air changes)",
    ),
)


def problem(
    direct_step: float = 200.0,
    diffuse_step: float = 200.0,
    solar_max: float = 1000.0,
    optimizer: OptimizerSettings | None = None,
    gains_values: int = GAINS_VALUES,
    **parameters: Any,
) -> Problem:
    """The facade lookup-table problem.

    Parameters
    ----------
    direct_step, diffuse_step : float
        Grid spacing of direct and diffuse solar. [W/m²]
    solar_max : float
        Upper end of both solar axes. [W/m²]
    gains_values : int
        Number of evenly spaced values of the internal-gains axis from 2 to 18 W/m²
        (:data:`GAINS_VALUES`: Table 2's 5; :data:`GAINS_VALUES_TABLE4`: Table 4's 8). [-]
    optimizer : OptimizerSettings, optional
        Default: lookupmpc's robust default GPS Hooke-Jeeves (:class:`OptimizerSettings`
        defaults: rotating poll, mesh divider 4, 6 step reductions from the controls' step
        0.1, then the stall search; see :mod:`lookupmpc.optimize`). The
        dissertation used GenOpt's plain algorithm with 5 step reductions (section 4.1.3):
        ``OptimizerSettings(poll="coordinate", mesh_size_divider=2,
        number_of_step_reduction=5)``.
    **parameters
        Overrides of :class:`FacadeParameters` (e.g. ``penalty_weight=0``).
    """
    unknown = set(parameters) - set(FacadeParameters().to_dict())
    if unknown:
        raise TypeError(f"unknown facade parameters {sorted(unknown)}")
    from ..models import PythonModel
    from . import facade_study

    model = PythonModel(
        MODEL_FUNCTION,
        parameters={**FacadeParameters().to_dict(), **parameters},
        vectorized=True,
        outputs={k: units for k, (units, _) in FACADE_OUTPUTS.items()},
    )
    return Problem(
        name="facade",
        description=(
            "Active facade (Coffey 2011, chapter 4): hourly shading and natural ventilation of a"
            " massless south office zone held at 22 °C, minimizing heating + cooling + lighting"
            " energy per floor area."
        ),
        conditions=conditions(direct_step, diffuse_step, solar_max, gains_values),
        controls=CONTROLS,
        model=model,
        objective="total_power",
        outputs=(
            "heating_power",
            "cooling_power",
            "lighting_power",
            "penalty",
            "daylight_illuminance",
        ),
        optimizer=optimizer or OptimizerSettings(),
        simulation=Simulation(
            weather="san_francisco",
            disturbances="lookupmpc.cases.facade_study:disturbances",
            disturbance_parameters={
                "sky_model": facade_study.SKY_MODEL,
                "solar_scale": facade_study.SOLAR_SCALE,
                "iam_b0": facade_study.IAM_B0,
            },
            hours=facade_study.OCCUPIED_HOURS,
            weekdays_only=facade_study.WEEKDAYS_ONLY,
            baseline="lookupmpc.cases.facade:baseline_rule",
            # The "real" plant has M = 0 in eq. 18 (section 4.1.2).
            plant={"parameters": {"penalty_weight": 0.0}},
            kpis={
                "heating": "heating_power",
                "cooling": "cooling_power",
                "lighting": "lighting_power",
            },
        ),
    )


def baseline_rule(temp_air: Any, **_: Any) -> dict[str, Any]:
    """The dissertation's rule-based baseline (section 4.1.5), vectorized.

    ``T <= 12 °C``: no shading, no ventilation; ``12 < T <= 22``: shading ``0.75 (T-12)/10``,
    ventilation ``(T-12)/10``; ``T > 22``: shading 0.75, ventilation 0.
    """
    import numpy as np

    t = np.asarray(temp_air, dtype=float)
    ramp = np.clip((t - 12.0) / 10.0, 0.0, 1.0)
    hot = t > 22.0
    shading = np.where(hot, 0.75, 0.75 * ramp)
    natvent = np.where(hot, 0.0, ramp)
    return {"u_shading": shading, "u_natvent": natvent}
