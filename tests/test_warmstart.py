"""Warm starts from solved neighbours (:mod:`lookupmpc.warmstart`) and their runner phases."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import lookupmpc
from lookupmpc import OptimizerSettings, Problem
from lookupmpc import warmstart as ws
from lookupmpc.optimize.expanding import expanding_search
from lookupmpc.optimize.hooke_jeeves import hooke_jeeves_batch
from lookupmpc.optimum import optimize_points


def warm(problem: Problem, **options: bool) -> Problem:
    settings = problem.optimizer
    return problem.replace(
        optimizer=dataclasses.replace(
            settings, options={**settings.options, "warm_start": True, **options}
        )
    )


def test_coarse_mask_takes_every_second_index_and_the_last() -> None:
    mask = ws.coarse_mask((5, 4)).reshape(5, 4)
    assert np.flatnonzero(mask[:, 0]).tolist() == [0, 2, 4]
    assert np.flatnonzero(mask[0, :]).tolist() == [0, 2, 3]
    assert mask.sum() == 9
    assert ws.coarse_mask((1,)).tolist() == [True]


def test_phases_cover_the_grid_once_with_neighbours_solved_first() -> None:
    shape = (9, 6, 5, 3)
    n = int(np.prod(shape))
    assert ws.strides(shape) == (8, 4, 2)  # 8 >= 9 - 1: the coarsest is {0, last} per axis
    phases = ws.phases(shape, (4, 2))
    ids = np.concatenate([ph.points for ph in phases])
    assert np.array_equal(np.sort(ids), np.arange(n))  # every point exactly once
    assert phases[0].coarser == 0 and all(ph.coarser > 0 for ph in phases[1:])
    np.testing.assert_array_equal(phases[0].points, np.flatnonzero(ws.coarse_mask(shape, 4)))
    # the stride-2 level comes before the rest, each grouped by its number of odd axes (the
    # axis of 3 values is {0, 2} on both sub-grids: at most 3 odd axes on the stride-2 level)
    assert [ph.coarser for ph in phases[1:]] == [4] * 3 + [2] * 4
    idx = np.stack(np.unravel_index(np.arange(n), shape), axis=1).astype(float)
    truth = np.stack([0.1 * idx[:, 0] - 0.05 * idx[:, 1], 0.2 * idx[:, 2] + 0.01 * idx[:, 3]], 1)
    solved = np.full_like(truth, np.nan)
    solved[phases[0].points] = truth[phases[0].points]
    for ph in phases[1:]:
        # only the points of earlier phases are known: each start is found, and exact for an
        # optimum linear in the grid indices
        x0, found = ws.warm_starts(
            shape, solved, ph.points, np.full(2, -9.0), np.full(2, 9.0), ph.coarser
        )
        assert found.all()
        np.testing.assert_allclose(x0, truth[ph.points], atol=1e-12)
        solved[ph.points] = truth[ph.points]


def test_warm_starts_interpolate_in_the_axis_values_of_an_irregular_grid() -> None:
    axis = np.array([0.0, 1.0, 4.0, 5.0, 6.0])  # a refined axis: index 1 is near index 0
    solved = np.full((5, 1), np.nan)
    solved[[0, 2, 4], 0] = 2.0 * axis[[0, 2, 4]]  # an optimum linear in the condition
    x0, found = ws.warm_starts(
        (5,), solved, np.array([1, 3]), np.zeros(1), np.full(1, 99.0), 2, [axis]
    )
    assert found.all()
    np.testing.assert_allclose(x0[:, 0], 2.0 * axis[[1, 3]])  # in indices: 4.0 and 10.0
    x0_idx, _ = ws.warm_starts((5,), solved, np.array([1, 3]), np.zeros(1), np.full(1, 99.0), 2)
    np.testing.assert_allclose(x0_idx[:, 0], [4.0, 10.0])


def test_warm_starts_leave_failed_neighbours_out() -> None:
    shape = (5, 3)
    solved = np.full((15, 1), np.nan)
    at = {(0, 0): 1.0, (2, 0): 3.0, (0, 1): 5.0, (2, 1): np.nan}
    for (i, j), v in at.items():
        solved[np.ravel_multi_index((i, j), shape)] = v
    point = np.array([np.ravel_multi_index((1, 0), shape), np.ravel_multi_index((1, 1), shape)])
    x0, found = ws.warm_starts(shape, solved, point, np.zeros(1), np.full(1, 9.0), 2)
    assert found.all()
    np.testing.assert_allclose(x0[:, 0], [2.0, 5.0])  # (1, 1): its only solved neighbour
    solved[np.ravel_multi_index((0, 1), shape)] = np.nan
    x0, found = ws.warm_starts(shape, solved, point[1:], np.zeros(1), np.full(1, 9.0), 2)
    assert not found.any() and np.isnan(x0).all()


def test_snap_to_mesh_stays_on_the_lattice_and_in_the_box() -> None:
    lower, upper = np.array([0.0, -1.0]), np.array([1.0, 1.0])
    x = ws.snap_to_mesh(
        np.array([[0.337, 0.999], [0.0, -1.0]]), np.zeros(2), np.array([0.1, 0.3]), lower, upper
    )
    np.testing.assert_allclose(x, [[0.3, 0.9], [0.0, -0.9]])
    assert np.all(x >= lower) and np.all(x <= upper)


def test_warm_settings_start_finer_and_keep_one_reduction() -> None:
    s = ws.warm_settings(OptimizerSettings(), 3)  # with the stall search
    assert s.initial_mesh_size_exponent == 6 - ws.WARM_STALL_KEEP
    assert s.number_of_step_reduction == ws.WARM_STALL_KEEP
    assert s.poll == ws.WARM_POLL and s.stall_search == "bundle"
    assert s.options["mesh_expansion"] is True
    two = ws.warm_settings(OptimizerSettings(), 2)  # "auto": the kink search for 2 controls
    assert two.initial_mesh_size_exponent == ws.WARM_LEVELS
    assert two.number_of_step_reduction == 6 - ws.WARM_LEVELS - ws.WARM_DROP
    assert two.poll == "coordinate" and two.stall_search == "kink"
    forced = ws.warm_settings(OptimizerSettings(stall_search="bundle"), 2)  # two controls
    assert forced.stall_search == "bundle"
    assert forced.initial_mesh_size_exponent == two.initial_mesh_size_exponent
    assert forced.number_of_step_reduction == two.number_of_step_reduction
    genopt = ws.warm_settings(OptimizerSettings(poll="coordinate", number_of_step_reduction=2), 3)
    assert genopt.initial_mesh_size_exponent == 1 and genopt.number_of_step_reduction == 1
    assert genopt.poll == "coordinate" and genopt.stall_search == "none"
    # the settings the solve gets are valid settings of the method
    lookupmpc.optimize.METHODS["hooke_jeeves"].validate(two, "hooke_jeeves")


def test_warm_solve_finds_the_argmin_with_fewer_evaluations(quad_problem) -> None:
    cold = quad_problem.replace(
        optimizer=dataclasses.replace(quad_problem.optimizer, options={"cache": True})
    )
    hot = warm(cold)
    assert ws.uses_warm_starts(hot) and not ws.uses_warm_starts(cold)
    a, b = np.meshgrid(
        quad_problem.conditions[0].array, quad_problem.conditions[1].array, indexing="ij"
    )
    ds_cold = lookupmpc.solve(cold, executor=1).dataset
    ds = lookupmpc.solve(hot, executor=1).dataset
    # two controls: the kink search finds no kink at this smooth minimum; warm points stop at
    # mesh step / 4**7, finer than this
    np.testing.assert_allclose(ds["x"].values, a / 10, atol=0.5 / 4**6)
    np.testing.assert_allclose(ds["y"].values, b / 20, atol=0.5 / 4**6)
    others = ~ws.coarse_mask(hot.shape, ws.strides(hot.shape)[0]).reshape(hot.shape)
    assert ds["nfev"].values[others].mean() < 0.7 * ds_cold["nfev"].values[others].mean()
    # the coarse points are solved exactly as cold ones
    coarse = ~others
    np.testing.assert_array_equal(ds["nfev"].values[coarse], ds_cold["nfev"].values[coarse])


@pytest.mark.parametrize(("executor", "chunk_size"), [(1, 1), (1, 7), (2, 4)])
def test_warm_results_independent_of_workers_and_chunks(quad_problem, executor, chunk_size):
    hot = warm(quad_problem)
    reference = lookupmpc.solve(hot, executor=1).dataset
    ds = lookupmpc.solve(hot, executor=executor, chunk_size=chunk_size).dataset
    for var in ("x", "y", "f", "g", "nfev", "status"):
        np.testing.assert_array_equal(ds[var].values, reference[var].values)


def test_resumed_warm_run_uses_the_stored_coarse_points(quad_problem, tmp_path, monkeypatch):
    hot = warm(quad_problem)
    reference = lookupmpc.solve(hot, executor=1).dataset
    path = tmp_path / "warm.sqlite"

    def killed(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(ws, "warm_starts", killed)  # killed between the two phases
        with pytest.raises(KeyboardInterrupt):
            lookupmpc.solve(hot, executor=1, store=path)
    resumed = lookupmpc.solve(hot, executor=1, store=path)
    assert resumed.dataset.attrs["from_store"] == int(
        ws.coarse_mask(hot.shape, ws.strides(hot.shape)[0]).sum()
    )
    for var in ("x", "y", "f", "nfev"):
        np.testing.assert_array_equal(resumed.dataset[var].values, reference[var].values)


def test_optimize_points_reads_starts_from_extra_columns(quad_problem) -> None:
    values = np.array([[3.0, 2.0], [7.0, 1.0]])
    target = np.array([[0.3, 0.1], [0.7, 0.05]])
    out = optimize_points(quad_problem, ws.with_starts(values, target))
    # started at the optimum: every trial of the first exploration fails, then the finer ones
    np.testing.assert_allclose(out.x, target, atol=1e-12)
    explicit = optimize_points(
        quad_problem, values, x0=target, settings=ws.warm_settings(quad_problem.optimizer, 2)
    )
    np.testing.assert_array_equal(out.nfev, explicit.nfev)
    cold = optimize_points(quad_problem, values)
    assert np.all(out.nfev < cold.nfev)


def _separable(x: np.ndarray, point: np.ndarray) -> np.ndarray:
    """A kinked separable objective, its optimum (0.3 + 0.05 p, 0.8 - 0.1 p) for problem p."""
    c = np.stack([0.3 + 0.05 * point, 0.8 - 0.1 * point], axis=1)
    return np.abs(x[:, 0] - c[:, 0]) + 3.0 * (x[:, 1] - c[:, 1]) ** 2


def _bounds() -> lookupmpc.optimize.ControlBounds:
    return lookupmpc.optimize.ControlBounds(
        lower=np.zeros(2), upper=np.ones(2), initial=np.zeros(2), step=np.full(2, 0.1)
    )


def test_mesh_expansion_travels_to_a_far_optimum_in_fewer_evaluations() -> None:
    settings = OptimizerSettings(
        poll="coordinate", initial_mesh_size_exponent=3, number_of_step_reduction=2
    )
    x0 = np.zeros((4, 2))  # far from every optimum, on the finest mesh step / 4**5
    out = expanding_search(_separable, 4, _bounds(), settings, x0=x0)
    truth = np.stack([0.3 + 0.05 * np.arange(4), 0.8 - 0.1 * np.arange(4)], axis=1)
    assert np.all(out.success)
    np.testing.assert_allclose(out.x[:, 0], truth[:, 0], atol=0.1 / 4**5)
    np.testing.assert_allclose(out.x[:, 1], truth[:, 1], atol=0.02)  # a flat quadratic
    hj = hooke_jeeves_batch(_separable, 4, _bounds(), settings, x0=x0)
    assert np.all(out.fun <= hj.fun + 1e-9)
    assert out.nfev.sum() < 0.6 * hj.nfev.sum()  # GenOpt's step grows by one mesh step


def test_mesh_expansion_each_problem_as_alone_and_the_cache_counts_distinct_points() -> None:
    settings = OptimizerSettings(initial_mesh_size_exponent=2, number_of_step_reduction=3)
    x0 = np.array([[0.0, 0.0], [1.0, 0.5], [0.5, 1.0]])
    batch = expanding_search(_separable, 3, _bounds(), settings, x0=x0)
    for p in range(3):

        def alone(x: np.ndarray, point: np.ndarray, p: int = p) -> np.ndarray:
            return _separable(x, point + p)

        one = expanding_search(alone, 1, _bounds(), settings, x0=x0[p : p + 1])
        np.testing.assert_array_equal(one.x[0], batch.x[p])
        assert one.nfev[0] == batch.nfev[p]
    calls: list[tuple[int, float, float]] = []

    def counted(x: np.ndarray, point: np.ndarray) -> np.ndarray:
        calls.extend(zip(point.tolist(), x[:, 0].tolist(), x[:, 1].tolist(), strict=True))
        return _separable(x, point)

    expanding_search(counted, 3, _bounds(), settings, x0=x0)
    assert len(calls) == len(set(calls)) == batch.nfev.sum()  # never a point twice
    no_cache = dataclasses.replace(settings, options={"cache": False})
    raw = expanding_search(_separable, 3, _bounds(), no_cache, x0=x0)
    np.testing.assert_array_equal(raw.x, batch.x)
    assert np.all(raw.nfev > batch.nfev)
    capped = expanding_search(
        _separable, 3, _bounds(), dataclasses.replace(settings, max_evaluations=5), x0=x0
    )
    assert np.all(capped.nfev <= 5) and np.all(capped.status == 2)


@pytest.fixture(scope="module")
def facade_runs():
    """The facade case cold, warm, and warm with the stall search forced (cache on), and the
    exhaustive optimum of every 7th point."""
    from lookupmpc.cases import facade
    from lookupmpc.optimize import exhaustive_search

    base = facade.problem()
    base = base.replace(optimizer=dataclasses.replace(base.optimizer, options={"cache": True}))
    cold = lookupmpc.solve(base, executor=1).dataset
    hot = lookupmpc.solve(warm(base), executor=1).dataset
    stall = base.replace(optimizer=dataclasses.replace(base.optimizer, stall_search="bundle"))
    hot_stall = lookupmpc.solve(warm(stall), executor=1).dataset
    sample = np.arange(0, base.n_points, 7)
    grid = base.grid_conditions(sample)

    def objective(x: np.ndarray, point: np.ndarray) -> np.ndarray:
        cond = {d: np.asarray(grid[d])[point] for d in base.dims}
        ctrl = {c: x[:, i] for i, c in enumerate(base.control_names)}
        return base.model.evaluate(cond, ctrl).outputs[base.objective]

    ex = exhaustive_search(
        objective,
        sample.size,
        base.bounds(),
        OptimizerSettings(method="exhaustive", exhaustive_points=101),
    )
    return base, cold, hot, hot_stall, sample, ex.fun


def within(f: np.ndarray, ref: np.ndarray, mean: float) -> np.ndarray:
    """The tolerance of ``benchmarks/bench_solve.py``: 0.5 %, or 0.1 % of the mean optimum."""
    return f <= ref + np.maximum(0.005 * np.abs(ref), 0.001 * mean)


def test_facade_warm_starts_cut_evaluations_and_keep_the_accuracy(facade_runs) -> None:
    base, cold, hot, hot_stall, sample, best = facade_runs
    mean = float(np.mean(best))
    nfev_hot = hot["nfev"].values.ravel()
    nfev_cold = cold["nfev"].values.ravel()
    # issue 13: at most 30 distinct evaluations per point (the coarse cold points included)
    assert nfev_hot.mean() <= 30.0 < nfev_cold.mean()
    # within the benchmark's tolerance of the exhaustive optimum (101 x 101 controls; every
    # 7th grid point): issue 13 asks >= 99 %. The calibrated facade has thin off-axis kink
    # valleys (natural ventilation up to its bound as shading eases) that the pattern
    # searches alone miss at 2.5 % of the points; the default's kink search
    # (lookupmpc.optimize.kink) follows them, cold and warm
    share = {
        name: within(ds[base.objective].values.ravel()[sample], best, mean).mean()
        for name, ds in (("cold", cold), ("warm", hot), ("warm+stall", hot_stall))
    }
    assert share["cold"] >= 0.99 and share["warm"] >= 0.99
    # the cutting-plane stall search reaches them too, at more evaluations than the kink search
    assert share["warm+stall"] >= 0.99
    assert nfev_hot.mean() < hot_stall["nfev"].values.mean() < nfev_cold.mean()
    # the coarse sub-grid is the cold search's
    coarse = ws.coarse_mask(base.shape, ws.strides(base.shape)[0])
    np.testing.assert_array_equal(nfev_hot[coarse], nfev_cold[coarse])


def test_mesh_expansion_polls_the_extra_directions_of_settings_poll() -> None:
    """On the valley floor of ``|x1 - x2| + 0.1 |x1 + x2 - 1|`` no coordinate step descends."""

    def valley(x: np.ndarray, point: np.ndarray) -> np.ndarray:
        return np.abs(x[:, 0] - x[:, 1]) + 0.1 * np.abs(x[:, 0] + x[:, 1] - 1.0)

    start = np.zeros((1, 2))
    found = {}
    for poll in ("coordinate", "diagonal", "rotating"):
        settings = OptimizerSettings(poll=poll, number_of_step_reduction=4)
        found[poll] = expanding_search(valley, 1, _bounds(), settings, x0=start)
    np.testing.assert_array_equal(found["coordinate"].x, start)  # stalled at the start
    for poll in ("diagonal", "rotating"):
        np.testing.assert_allclose(found[poll].x[0], [0.5, 0.5], atol=0.1 / 4**4)
        assert found[poll].fun[0] < 1e-3 < found["coordinate"].fun[0]


def test_mesh_expansion_through_minimize_with_several_starts() -> None:
    from lookupmpc.optimize import minimize

    one = OptimizerSettings(poll="coordinate", options={"mesh_expansion": True})
    three = dataclasses.replace(one, n_starts=3, seed=4)
    single = minimize(_separable, 4, _bounds(), one)
    multi = minimize(_separable, 4, _bounds(), three)
    direct = expanding_search(_separable, 4, _bounds(), one)
    np.testing.assert_array_equal(single.x, direct.x)  # the option selects this search
    assert np.all(multi.fun <= single.fun) and np.all(multi.nfev > single.nfev)
    for bad in (2, "maybe"):  # checked with the settings, before any evaluation
        with pytest.raises(ValueError, match=r"optimizer\.options\.mesh_expansion: expected true"):
            minimize(
                _separable, 1, _bounds(), dataclasses.replace(one, options={"mesh_expansion": bad})
            )


@pytest.mark.parametrize(("executor", "chunk_size"), [(1, 8), (2, 5)])
def test_warm_kinked3_with_the_stall_search_independent_of_chunks(executor, chunk_size):
    """Three controls: the warm search, then the stall search; exact optimum known."""
    import analytic

    axes = {"a": np.linspace(0.2, 0.8, 5), "b": (-0.2, 0.0, 0.2), "c": (1.0, 2.5), "d": (0.5,)}
    settings = OptimizerSettings(options={"cache": True, "warm_start": True})
    problem = analytic.kinked_problem("kinked3", axes, settings)
    assert ws.uses_warm_starts(problem)
    reference = lookupmpc.solve(problem, executor=1).dataset
    ds = lookupmpc.solve(problem, executor=executor, chunk_size=chunk_size).dataset
    for var in ("x1", "x2", "x3", "f", "nfev", "status"):
        np.testing.assert_array_equal(ds[var].values, reference[var].values)
    best = analytic.kinked_optimum(problem)
    f = ds["f"].values.ravel()
    assert np.all(np.abs(f - best) <= 1e-3 * (1 + np.abs(best)))
