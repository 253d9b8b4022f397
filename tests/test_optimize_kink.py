"""The kink-line search after GPS (lookupmpc.optimize.kink): thin valleys off the control axes."""

from __future__ import annotations

import numpy as np
import pytest

from lookupmpc.optimize import OptimizerSettings, minimize
from lookupmpc.optimize.base import STATUS_MAX_EVALUATIONS, ControlBounds
from lookupmpc.optimize.expanding import expanding_search
from lookupmpc.optimize.kink import MIN_GAIN, kink_directions, kink_search
from lookupmpc.optimize.multistart import stall_search_of

# A facade-like cost (chapter 4, eqs. 14-19): lighting rises with the shading s, and the load
# L of a zone held at its setpoint falls steeply with s (solar gain) and gently with the
# ventilation v; heating (efficiency 0.7) or cooling (COP 4) of L. The valley floor L = 0 runs
# almost along the v axis: s = 1 - (56 + 4 k) / 110 at v = 1, where the optimum lies.
LIGHT, SOLAR, VENT, COP, EFF = 10.85, 110.0, 6.0, 4.0, 0.7


def valley(x: np.ndarray, point: np.ndarray) -> np.ndarray:
    s, v = x[:, 0], x[:, 1]
    load = SOLAR * (1 - s) - VENT * v - 50.0 - 4.0 * (point % 5)
    return LIGHT * s + np.maximum(load / COP, -load / EFF)


def valley_optimum(point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = 1 - (50.0 + 4.0 * (point % 5) + VENT) / SOLAR
    return np.stack([s, np.ones_like(s)], axis=1), LIGHT * s


BOX = ControlBounds(lower=np.zeros(2), upper=np.ones(2), initial=np.zeros(2), step=np.full(2, 0.1))


def test_a_candidate_descends_on_both_pieces_of_the_kink() -> None:
    # the pieces' gradients per unit of (s, v): cooling side and heating side of L = 0
    cooling = np.array([LIGHT - SOLAR / COP, -VENT / COP])
    heating = np.array([LIGHT + SOLAR / EFF, VENT / EFF])
    # slopes of the failed coordinate poll: + side and - side of each axis
    plus = np.maximum(cooling, heating)[None]
    minus = np.maximum(-cooling, -heating)[None]
    assert np.all(plus > 0) and np.all(minus > 0)  # no coordinate step descends
    cand = kink_directions(plus, minus)[0]
    assert cand.shape == (2, 2)
    rates = np.array([max(cooling @ d, heating @ d) for d in cand])
    best = cand[np.argmin(rates)]
    assert rates.min() < -0.5  # descends on both pieces (along the kink)
    assert best[1] > 0.99 and -0.06 < best[0] < -0.04  # mostly more ventilation, less shade
    np.testing.assert_allclose(np.linalg.norm(cand, axis=1), 1.0)


def test_default_follows_the_valley_that_the_pattern_search_misses() -> None:
    n = 10
    x_star, f_star = valley_optimum(np.arange(n))
    plain = minimize(valley, n, BOX, OptimizerSettings(stall_search="none"))
    assert np.max(plain.fun - f_star) > 0.1  # stops along the floor, far from v = 1
    res = minimize(valley, n, BOX, OptimizerSettings())  # "auto": the kink search
    assert np.all(res.fun <= plain.fun)
    np.testing.assert_allclose(res.fun, f_star, atol=1e-3)
    np.testing.assert_allclose(res.x, x_star, atol=1e-4)
    assert np.all(res.nfev > plain.nfev)
    # the cutting-plane search gets there too, at more evaluations
    cut = minimize(valley, n, BOX, OptimizerSettings(stall_search="bundle"))
    np.testing.assert_allclose(cut.fun, f_star, atol=1e-3)
    assert res.nfev.sum() < cut.nfev.sum()


def test_kink_search_is_independent_of_the_batch() -> None:
    n = 7
    settings = OptimizerSettings(stall_search="kink")
    together = minimize(valley, n, BOX, settings)
    for p in range(n):

        def single(x: np.ndarray, point: np.ndarray, p: int = p) -> np.ndarray:
            return valley(x, point + p)

        alone = minimize(single, 1, BOX, settings)
        np.testing.assert_array_equal(alone.x[0], together.x[p])
        assert alone.nfev[0] == together.nfev[p]


def test_smooth_minima_and_points_on_bounds_are_left_alone() -> None:
    def bowl(x: np.ndarray, point: np.ndarray) -> np.ndarray:
        return (x[:, 0] - 0.3) ** 2 + 2 * (x[:, 1] - 0.6) ** 2 + point

    settings = OptimizerSettings(stall_search="none")
    x = np.array([[0.3, 0.6], [0.0, 0.6], [0.3, 1.0]])
    f = bowl(x, np.arange(3))
    x1, f1, nfev = kink_search(bowl, BOX, settings, expanding_search, x, f)
    np.testing.assert_array_equal(x1, x)
    np.testing.assert_array_equal(f1, f)
    # the interior point: its 2 m poll values and the 2 m one step further (at a symmetric
    # minimum both pairings of the sides have g = 0, so no candidate is tried); on a bound:
    # nothing
    np.testing.assert_array_equal(nfev, [4 * 2, 0, 0])


def test_gains_below_min_gain_are_not_taken() -> None:
    # the same valley scaled so that the whole way along it gains less than MIN_GAIN
    def flat(x: np.ndarray, point: np.ndarray) -> np.ndarray:
        return 1e6 + valley(x, point) * 1e-3

    plain = minimize(flat, 3, BOX, OptimizerSettings(stall_search="none"))
    x1, f1, _ = kink_search(flat, BOX, OptimizerSettings(), expanding_search, plain.x, plain.fun)
    assert np.max(plain.fun - valley_optimum(np.arange(3))[1] * 1e-3 - 1e6) < MIN_GAIN * 1e6
    np.testing.assert_array_equal(x1, plain.x)
    np.testing.assert_array_equal(f1, plain.fun)


def test_three_controls_use_pairs_of_axes() -> None:
    # the valley in (x0, x1) plus a bowl in x2
    def fun(x: np.ndarray, point: np.ndarray) -> np.ndarray:
        return valley(x[:, :2], point) + (x[:, 2] - 0.4) ** 2

    box = ControlBounds(
        lower=np.zeros(3), upper=np.ones(3), initial=np.zeros(3), step=np.full(3, 0.1)
    )
    x_star, f_star = valley_optimum(np.arange(4))
    res = minimize(fun, 4, box, OptimizerSettings(stall_search="kink"))
    np.testing.assert_allclose(res.fun, f_star, atol=1e-3)
    np.testing.assert_allclose(res.x[:, :2], x_star, atol=1e-4)
    assert kink_directions(np.ones((1, 3)), np.ones((1, 3))).shape == (1, 6, 3)


@pytest.mark.parametrize(
    ("settings", "m", "expected"),
    [
        (OptimizerSettings(), 2, "kink"),
        (OptimizerSettings(), 3, "bundle"),
        (OptimizerSettings(), 1, "none"),
        (OptimizerSettings(poll="coordinate"), 2, "none"),  # GenOpt's algorithm, exactly
        (OptimizerSettings(stall_search="kink"), 4, "kink"),
        (OptimizerSettings(stall_search="bundle"), 2, "bundle"),
    ],
)
def test_auto_means_the_kink_search_for_two_controls(settings, m, expected) -> None:
    assert stall_search_of(settings, m) == expected


def test_unknown_stall_search_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"optimizer\.stall_search.*'kink'.*'cut'"):
        stall_search_of(OptimizerSettings(stall_search="cut"), 2)


def _kinked3(x: np.ndarray, point: np.ndarray) -> np.ndarray:
    """``tests/analytic.py`` kinked3 at a = 0.4 + 0.1 k, b = 0.05, c = 1.6, d = 0.5."""
    a = 0.4 + 0.1 * (point % 3)
    x1, x2, x3 = x[:, 0], x[:, 1], x[:, 2]
    return (
        np.abs(x1 - a)
        + 2 * np.abs(x2 - x1 - 0.05)
        + np.abs(x1 + x2 + x3 - 1.6)
        + 0.1 * (x3 - 0.5) ** 2
    )


BOX3 = ControlBounds(
    lower=np.array([0.0, -0.5, -1.5]),
    upper=np.array([1.0, 1.5, 3.0]),
    initial=np.zeros(3),
    step=np.array([0.1, 0.3, 0.05]),
)


@pytest.mark.parametrize(
    ("fun", "box", "search"), [(valley, BOX, "kink"), (_kinked3, BOX3, "bundle")]
)
def test_max_evaluations_caps_the_stall_search_too(fun, box, search) -> None:
    # the most one round of a stall search may spend beyond the budget (measured: 29 for the
    # kink search's poll, candidates, line search and restarted pattern search; 29 for the
    # cutting-plane search's cuts and line search)
    overrun = 32
    n = 6
    plain = minimize(fun, n, box, OptimizerSettings(stall_search="none"))
    free = minimize(fun, n, box, OptimizerSettings(stall_search=search))
    cap = int(plain.nfev.max()) + 10  # room for a little stall search after GPS
    capped = minimize(fun, n, box, OptimizerSettings(stall_search=search, max_evaluations=cap))
    stopped = capped.status == STATUS_MAX_EVALUATIONS
    assert stopped.any()
    assert np.all(free.nfev[stopped] > cap)  # uncapped, these spend more than the cap
    assert np.all(capped.nfev[stopped] >= cap)
    assert np.all(capped.nfev <= cap + overrun)
    assert not capped.success[stopped].any()
    assert all("max_evaluations" in capped.message[i] for i in np.flatnonzero(stopped))
    # the others finished their stall search within the budget, as without it
    np.testing.assert_array_equal(capped.nfev[~stopped], free.nfev[~stopped])
    assert np.all(capped.fun <= plain.fun)  # the stall search's steps so far are kept
