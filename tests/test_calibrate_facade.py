"""The objectives of ``benchmarks/calibrate_facade.py`` (issue 15): the SSE loss and the
feasibility objective that asks whether every figure can be within 5 points at once."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "calibrate_facade.py"


@pytest.fixture(scope="module")
def cal():
    spec = importlib.util.spec_from_file_location("calibrate_facade", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("calibrate_facade", module)
    spec.loader.exec_module(module)
    return module


def _published(cal) -> dict[str, float]:
    return {name: target for name, (target, _) in cal.TARGETS.items()}


def test_both_objectives_vanish_at_the_published_figures(cal) -> None:
    fig = _published(cal)
    assert cal.loss(fig) == 0.0
    assert cal.feasibility_loss(fig) == 0.0


def test_feasibility_counts_only_the_excess_beyond_the_band(cal) -> None:
    fig = _published(cal)
    fig["lookup_year"] += 4.4  # inside the 4.5-point band: only the tie-breaking term
    assert cal.feasibility_loss(fig) == pytest.approx(cal.FEASIBLE_SSE_WEIGHT * 4.4**2)
    fig["lookup_year"] += 1.6  # 6.0 points off: 1.5 beyond the band
    expected = cal.FEASIBLE_WEIGHT * 1.5**2 + cal.FEASIBLE_SSE_WEIGHT * 6.0**2
    assert cal.feasibility_loss(fig) == pytest.approx(expected)
    # the SSE loss weighs the same miss by its square and its excess beyond BAND
    assert cal.loss(fig) == pytest.approx(6.0**2 + cal.BAND_WEIGHT * (6.0 - cal.BAND) ** 2)


def test_feasibility_penalizes_the_period_order_with_its_margin(cal) -> None:
    fig = _published(cal)
    fig["mpc_mar"] = fig["mpc_dec"] + 0.2  # order kept, but by less than ORDER_MARGIN
    short = cal.ORDER_MARGIN - 0.2
    sse = cal.FEASIBLE_SSE_WEIGHT * (fig["mpc_mar"] - 72.2) ** 2
    assert cal.feasibility_loss(fig) == pytest.approx(cal.FEASIBLE_WEIGHT * short**2 + sse)
    assert cal.OBJECTIVES["feasibility"] is cal.feasibility_loss
