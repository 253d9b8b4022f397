"""The dissertation's case studies as ready-made problems.

Each case module offers ``problem(**overrides) -> Problem`` and uses only lookupmpc's public
API, as a user would. :data:`CASES` maps case names to their modules' ``problem`` functions
and drives ``lookupmpc cases`` and ``lookupmpc init``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..exceptions import SpecError
from . import facade, rc_tank

__all__ = ["CASES", "STUDIES", "get_case", "run_named_study"]

#: Study name -> ("module:function", one-line description). Each function returns plain data
#: (JSON-able, units in the keys or a "units" entry); ``lookupmpc study NAME`` runs it.
STUDIES: dict[str, tuple[str, str]] = {
    "facade-annual": (
        "lookupmpc.cases.facade_study:annual_summary",
        "Facade: baseline, lookup and online MPC over the San Francisco year and three periods",
    ),
    "facade-grid-spacing": (
        "lookupmpc.cases.facade_study:grid_spacing_study",
        "Facade: share of MPC savings captured against the solar grid spacing (Table 4)",
    ),
    "facade-adaptive": (
        "lookupmpc.cases.facade_adaptive:run_study",
        "Facade: adaptive grids of growing budgets against the uniform grids of Table 4",
    ),
    "cogen": (
        "lookupmpc.cases.cogen_study:run_study",
        "Cogeneration dispatch, Chicago year: no cogeneration, base rule, lookup (Table 10)",
    ),
    "chilled-water": (
        "lookupmpc.cases.chilled_water_study:run_study",
        "Chilled-water storage: base case, decomposed lookup, 2 chillers or 1-2 (ch. 7)",
    ),
    "office": (
        "lookupmpc.cases.office:study",
        "EnergyPlus small office: the IDF's own control, lookup and online MPC",
    ),
    "slab-summer": (
        "lookupmpc.cases.slab_study:run_study",
        "EnergyPlus radiant slab (ch. 5): basecases, lookup, MPC1-3 mean occupied PPD",
    ),
}


#: Options every study may ignore (the CLI passes them to all).
_COMMON_OPTIONS = {"weather"}


def run_named_study(name: str, **options: Any) -> Any:
    """Run the study ``name`` of :data:`STUDIES` with the ``options`` that are not None.

    A common option (``weather``) a study does not take is dropped; any other one is an
    error naming the options the study takes.
    """
    import inspect

    from ..models.python import resolve_reference

    if name not in STUDIES:
        raise SpecError(f"NAME: unknown study {name!r}; expected one of {sorted(STUDIES)}")
    func = resolve_reference(STUDIES[name][0], f"study {name!r}")
    accepted = inspect.signature(func).parameters
    given = {k: v for k, v in options.items() if v is not None}
    unknown = sorted(k for k in given if k not in accepted and k not in _COMMON_OPTIONS)
    if unknown:
        raise SpecError(
            f"--{unknown[0]}: the study {name!r} does not take it; it takes {sorted(accepted)}"
        )
    return func(**{k: v for k, v in given.items() if k in accepted})


#: Case name -> (problem factory, one-line description).
CASES: dict[str, tuple[Callable[..., Any], str]] = {
    "facade": (
        facade.problem,
        "Active facade: shading + natural ventilation of a south office (ch. 4, 2880 points)",
    ),
    "rc_tank": (
        rc_tank.problem,
        "RC zone + heat-pump storage tank as a real FMU (FMI 2.0, built at first use; 9 points)",
    ),
    "office": (
        __import__(f"{__name__}.office", fromlist=["problem"]).problem,
        "DOE small office in EnergyPlus: TOU pre-cooling setpoints (12 points, needs [energyplus])",
    ),
    "slab": (
        __import__(f"{__name__}.slab", fromlist=["problem"]).problem,
        "Radiant slab pre-cooling in EnergyPlus, 6 parametrized conditions (ch. 5, 2880 points)",
    ),
    "cogen": (
        __import__(f"{__name__}.cogen", fromlist=["problem"]).problem,
        "Cogeneration dispatch sub-problem of a monthly threshold (ch. 6, Table 9: 15125 points)",
    ),
    "chilled_water": (
        __import__(f"{__name__}.chilled_water", fromlist=["problem"]).problem,
        "Chilled-water storage night sub-problem for a nightly MPC (ch. 7, Table 11: 4950 points)",
    ),
}


def get_case(name: str, **overrides: Any) -> Any:
    """The Problem of case ``name``."""
    if name not in CASES:
        raise SpecError(f"case: unknown {name!r}; expected one of {sorted(CASES)}")
    return CASES[name][0](**overrides)
