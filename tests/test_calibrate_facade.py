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


def test_screen_summary_counts_the_ordered_samples(cal) -> None:
    names = list(cal.RANGES)

    def record(i: int, mar: float, dec: float, jun_mpc: float) -> dict:
        fig = _published(cal)
        fig.update(lookup_mar=mar, lookup_dec=dec, mpc_mar=mar + 8, mpc_dec=dec + 6)
        fig["mpc_jun"] = jun_mpc
        values = {n: float(i + k % 3) for k, n in enumerate(names)}
        return {"figures": fig, "values": values}

    records = [
        record(0, 64.0, 62.0, 40.0),  # ordered, June MPC 13.4 points off
        record(1, 64.0, 62.0, 28.0),  # ordered and June within 5 points: the one to count
        record(2, 58.0, 62.0, 27.0),  # December above March
        record(3, 60.0, 66.0, 30.0),
        {"figures": {}, "values": {}},  # a failed sample: not counted
    ]
    summary = cal.screen_summary(records)
    assert summary["samples"] == 4
    assert summary["March >= December, lookup"] == 0.5
    assert summary["March >= December, both"] == 0.5
    assert summary["ordered, lowest June MPC savings"] == 28.0
    assert summary["ordered and June MPC within 5 points"] == 1
    assert summary["their best March lookup savings"] == 64.0
    # sample 1: every figure within 5 points (June's MPC 28 is 1.4 off the published 26.6)
    assert summary["most figures within 5 points, ordered samples"] == len(cal.TARGETS)
