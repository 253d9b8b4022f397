"""Pinned headline figures of the facade case (issue 15), through the public API.

The facade study's figures (Tables 3 and 4 of the dissertation, section 4.1.5) depend on the
calibrated parameters (``FacadeParameters``, the gains schedule, the sky model, the solar
scale and the occupancy of ``facade_study``); these tests pin them so that no later change
moves them silently:

* each figure equals the value measured when the calibration was adopted, within a small
  tolerance (``PINNED``; ``benchmarks/calibrate_facade.py --evaluate`` prints them);
* each is within 5 percentage points of the dissertation's (``DISSERTATION``), and the
  periods keep the dissertation's June < March, December; the figures and the order the
  calibration has not reached yet are asserted as they are (``NOT_YET_WITHIN_FIVE``, December
  above March), so closing a gap fails a test and forces the docs to follow;
* the captured share rises strictly as the solar grid spacing shrinks (Table 4);
* the clipped-hours count of the Table 4 study is the number of occupied hours of the
  evaluated period whose irradiance lies beyond the grid's solar axes.

If a deliberate change moves a pinned figure, rerun the calibration, update ``PINNED`` and
docs/results-facade.md together.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from lookupmpc.cases import facade_study

#: Dissertation section 4.1.5 and Tables 3, 4: lookup savings, MPC savings, captured [%];
#: baseline energy over the occupied hours of the year [kWh/m²].
DISSERTATION = {
    "baseline_year": 54.1,
    "lookup_year": 38.2,
    "lookup_mar": 64.1,
    "mpc_mar": 72.2,
    "lookup_jun": 18.1,
    "mpc_jun": 26.6,
    "lookup_dec": 62.4,
    "mpc_dec": 68.2,
    "lookup_six": 49.6,
    "mpc_six": 57.0,
    "captured_six": 87.1,
    "captured_400": 83.0,
    "captured_200": 87.1,
    "captured_100": 93.8,
}

#: Our figures when the calibration was adopted (same units as DISSERTATION).
PINNED = {
    "baseline_year": 54.45,
    "lookup_year": 43.83,
    "lookup_mar": 59.33,
    "mpc_mar": 68.03,
    "lookup_jun": 13.42,
    "mpc_jun": 31.40,
    "lookup_dec": 60.78,
    "mpc_dec": 68.32,
    "lookup_six": 50.38,
    "mpc_six": 60.45,
    "captured_mar": 87.21,
    "captured_jun": 42.73,
    "captured_dec": 88.96,
    "captured_six": 83.34,
    "captured_400": 79.66,
    "captured_200": 82.96,
    "captured_100": 91.92,
}

#: Pinned tolerance: 0.2 percentage points, 0.1 kWh/m² for the baseline energy.
TOLERANCE = 0.2
TOLERANCE_ENERGY = 0.1


@pytest.fixture(scope="module")
def figures() -> dict[str, float]:
    study = facade_study.run_study()
    out = {"baseline_year": float(study.annual.loc["baseline", "ener_tot"])}
    out["lookup_year"] = 100 * float(study.annual.loc["lookup", "savings"])
    tables = {**study.periods, "six": study.six_weeks}
    for key, table in tables.items():
        out[f"lookup_{key}"] = 100 * float(table.loc["lookup", "savings"])
        out[f"mpc_{key}"] = 100 * float(table.loc["mpc", "savings"])
        out[f"captured_{key}"] = 100 * float(table.loc["lookup", "captured"])
    return out


@pytest.fixture(scope="module")
def spacing_rows() -> list[dict[str, float]]:
    return facade_study.grid_spacing_study()


@pytest.fixture(scope="module")
def all_figures(figures, spacing_rows) -> dict[str, float]:
    out = dict(figures)
    for row in spacing_rows:
        out[f"captured_{row['spacing']:.0f}"] = 100 * row["captured"]
    return out


@pytest.mark.parametrize("name", sorted(PINNED))
def test_headline_figure_is_pinned(all_figures, name):
    tol = TOLERANCE_ENERGY if name == "baseline_year" else TOLERANCE
    assert all_figures[name] == pytest.approx(PINNED[name], abs=tol), name


#: Figures the calibration has not brought within 5 points yet (docs/results-facade.md,
#: "Side by side"). Strict: a change that fixes one makes its test fail, so that this set and
#: the docs are updated with it.
NOT_YET_WITHIN_FIVE = {"lookup_year"}


@pytest.mark.parametrize("name", sorted(set(DISSERTATION) - NOT_YET_WITHIN_FIVE))
def test_figure_within_five_points_of_the_dissertation(all_figures, name):
    assert abs(all_figures[name] - DISSERTATION[name]) <= 5.0, (
        f"{name}: ours {all_figures[name]:.1f}, dissertation {DISSERTATION[name]:.1f}"
    )


def test_the_known_gaps_are_exactly_these(all_figures):
    """The figures more than 5 points off are exactly NOT_YET_WITHIN_FIVE (the docs' list).

    A change that closes a gap, or opens a new one, fails here, so that this set, the pinned
    values and docs/results-facade.md are updated together.
    """
    off = {n for n in DISSERTATION if abs(all_figures[n] - DISSERTATION[n]) > 5.0}
    assert off == NOT_YET_WITHIN_FIVE


def test_june_saves_least_as_in_the_dissertation(figures):
    for who in ("lookup", "mpc"):
        assert min(figures[f"{who}_mar"], figures[f"{who}_dec"]) > figures[f"{who}_jun"], who
    # The lookup table never beats online MPC, and captures least in June.
    for key in ("mar", "jun", "dec", "six"):
        assert figures[f"lookup_{key}"] <= figures[f"mpc_{key}"], key
    assert figures["captured_jun"] == min(figures[f"captured_{k}"] for k in ("mar", "jun", "dec"))


def test_the_period_order_gap_is_december_above_march(figures):
    """Known gap (docs/results-facade.md): the dissertation has March >= December; ours has
    December > March for both controllers. This test fails when a calibration fixes it."""
    for who in ("lookup", "mpc"):
        assert figures[f"{who}_dec"] > figures[f"{who}_mar"], who


def test_capture_rises_strictly_as_the_spacing_shrinks(spacing_rows):
    by_spacing = sorted(spacing_rows, key=lambda r: -r["spacing"])
    assert [r["spacing"] for r in by_spacing] == [400.0, 200.0, 100.0]
    captured = [r["captured"] for r in by_spacing]
    assert captured[0] < captured[1] < captured[2], captured
    assert all(0.0 < c < 1.0 for c in captured)


def test_clipped_hours_count_the_evaluated_period(spacing_rows):
    dist = facade_study.annual_disturbances()
    six = pd.concat([dist.loc[slice(*p)] for p in facade_study.PERIODS.values()])
    index = pd.DatetimeIndex(six.index)
    occupied = (index.hour >= facade_study.OCCUPIED_HOURS[0]) & (
        index.hour < facade_study.OCCUPIED_HOURS[1]
    )
    if facade_study.WEEKDAYS_ONLY:
        occupied &= index.day_of_week < 5
    for row in spacing_rows:
        solar_max = 800.0 if row["spacing"] >= 400 else 600.0
        beyond = (six["direct_solar"] > solar_max) | (six["diffuse_solar"] > solar_max)
        # Temperature and gains stay within 0-30 °C and 2-18 W/m² over the six weeks.
        assert six["temp_air"].between(0, 30).all()
        assert six["internal_gains"].between(2, 18).all()
        assert row["clipped_hours"] == int(np.sum(beyond.to_numpy() & occupied)), row
