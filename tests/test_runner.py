"""solve(): analytic optima, independence of workers and chunks, store, resume, failures."""

from __future__ import annotations

import numpy as np
import pytest

import lookupmpc
from lookupmpc import Problem, PythonModel, ResultStore, StoreMismatchError
from lookupmpc.runner import choose_workers


def _expected(problem: Problem):
    a, b = np.meshgrid(problem.conditions[0].array, problem.conditions[1].array, indexing="ij")
    return a / 10, b / 20


def test_solve_finds_the_analytic_argmin(quad_problem):
    table = lookupmpc.solve(quad_problem, executor=1)
    x_star, y_star = _expected(quad_problem)
    ds = table.dataset
    np.testing.assert_allclose(ds["x"].values, x_star, atol=0.5 / 2**8)
    np.testing.assert_allclose(ds["y"].values, y_star, atol=0.5 / 2**8)
    assert np.all(ds["f"].values < 1e-4)
    np.testing.assert_allclose(ds["g"].values, ds["x"].values + ds["y"].values)
    assert (ds["status"].values == 0).all()
    assert (ds["nfev"].values > 0).all()
    assert ds["x"].attrs["units"] == "1" and ds["a"].attrs["long_name"] == "first condition"


@pytest.mark.parametrize(("executor", "chunk_size"), [(1, 7), (1, 50), (2, 3), (2, 16)])
def test_results_independent_of_workers_and_chunks(quad_problem, executor, chunk_size):
    reference = lookupmpc.solve(quad_problem, executor=1, chunk_size=1).dataset
    ds = lookupmpc.solve(quad_problem, executor=executor, chunk_size=chunk_size).dataset
    for var in ("x", "y", "f", "g", "nfev", "status"):
        np.testing.assert_array_equal(ds[var].values, reference[var].values)


def test_multistart_results_independent_of_chunks(quad_problem):
    from lookupmpc import OptimizerSettings

    p = quad_problem.replace(optimizer=OptimizerSettings(n_starts=4, number_of_step_reduction=4))
    one = lookupmpc.solve(p, executor=1, chunk_size=50).dataset
    many = lookupmpc.solve(p, executor=1, chunk_size=3).dataset
    for var in ("x", "y", "f", "nfev"):
        np.testing.assert_array_equal(one[var].values, many[var].values)


def test_store_records_every_point_and_rerun_skips_them(quad_problem, tmp_path, monkeypatch):
    path = tmp_path / "run.sqlite"
    first = lookupmpc.solve(quad_problem, executor=1, store=path, chunk_size=10)
    with ResultStore(path) as db:
        info = db.status()
    assert info["points"] == 50 and info["ok"] == 50
    assert info["evaluations"] == int(first.dataset["nfev"].sum())

    # A rerun evaluates nothing: a model that would crash proves it.
    def boom(self, conditions, controls):
        raise AssertionError("the rerun evaluated the model")

    monkeypatch.setattr(PythonModel, "evaluate", boom)
    again = lookupmpc.solve(quad_problem, executor=1, store=path)
    np.testing.assert_array_equal(again.dataset["x"].values, first.dataset["x"].values)


def test_store_refuses_another_problem(quad_problem, tmp_path):
    path = tmp_path / "run.sqlite"
    lookupmpc.solve(quad_problem, executor=1, store=path)
    other = quad_problem.with_model_parameters(offset=1.0)
    with pytest.raises(StoreMismatchError, match="holds results of another problem"):
        lookupmpc.solve(other, executor=1, store=path)
    table = lookupmpc.solve(other, executor=1, store=path, restart=True)
    assert np.all(table.dataset["f"].values >= 1.0)


def test_refined_grid_reuses_shared_points(quad_problem, tmp_path, capsys):
    from lookupmpc import Condition

    path = tmp_path / "run.sqlite"
    coarse = quad_problem.replace(
        conditions=(Condition("a", (0, 2, 4, 6, 8), "1"), quad_problem.conditions[1])
    )
    lookupmpc.solve(coarse, executor=1, store=path)
    with ResultStore(path) as db:
        assert db.status()["points"] == 25
    fine = lookupmpc.solve(quad_problem, executor=1, store=path)
    with ResultStore(path) as db:
        assert db.status()["points"] == 50  # 25 reused, 25 new
    again = lookupmpc.solve(coarse, executor=1, store=path)  # all from the store
    assert again.dataset.attrs["from_store"] == 25
    with ResultStore(path) as db:
        info = db.status()
    # the store's spec is the last grid solved, the coarse one: all 25 of its points are
    # done, and 25 more of the finer grid are in the store
    assert info["points"] == 50
    assert info["grid_points"] == 25 and info["grid_points_done"] == 25
    assert info["eta_seconds"] is None
    assert fine.summary()["ok"] == 50

    from lookupmpc.cli import _print_status

    _print_status(info)
    assert "points done: 25 of 25 (50 ok, 0 failed; 25 more of other grids in the store)" in (
        capsys.readouterr().out
    )


def test_failed_points_are_recorded_and_the_run_goes_on(quad_problem, tmp_path):
    p = quad_problem.replace(
        model=PythonModel(
            "analytic:quadratic_scalar", vectorized=False, outputs={"f": "1", "g": "1"}
        )
    )
    table = lookupmpc.solve(p, executor=1, store=tmp_path / "s.sqlite")
    status = table.dataset["status"].values
    assert (status[3, :] == 1).all()  # a = 3 crashes at every evaluation
    assert (np.delete(status, 3, axis=0) == 0).all()
    assert np.isnan(table.dataset["x"].values[3]).all()
    failures = table.failures()
    assert len(failures) == 5 and all("simulated crash at a=3" in f["error"] for f in failures)
    with ResultStore(tmp_path / "s.sqlite") as db:
        info = db.status()
    assert info["failed"] == 5 and "simulated crash" in info["first_failures"][0]["error"]


def test_automatic_executor_keeps_cheap_models_in_process(quad_problem):
    workers, per_eval = choose_workers(quad_problem)
    assert workers == 1
    assert per_eval < 1e-3


def test_automatic_executor_fans_out_slow_models(quad_problem):
    slow = quad_problem.replace(
        model=PythonModel(
            "analytic:slow_quadratic", parameters={"delay": 0.05}, outputs={"f": "1", "g": "1"}
        ),
        outputs=(),
    )
    workers, per_eval = choose_workers(slow, sample=1)
    assert per_eval >= 0.05
    assert workers == lookupmpc.executors.cpu_count()


def test_process_pool_really_uses_other_processes(quad_problem):
    import os

    p = quad_problem.replace(
        model=PythonModel("analytic:pid_quadratic", outputs={"f": "1", "g": "1", "pid": "1"}),
        outputs=("pid",),
    )
    table = lookupmpc.solve(p, executor=2, chunk_size=5)
    pids = set(np.unique(table.dataset["pid"].values).astype(int))
    assert os.getpid() not in pids and len(pids) >= 1


def test_caller_executor_is_not_shut_down(quad_problem):
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=2) as pool:
        lookupmpc.solve(quad_problem, executor=pool, chunk_size=10)
        assert pool.submit(sum, [1, 2]).result() == 3  # still usable


def test_automatic_chunks_bound_what_a_kill_loses(quad_problem):
    from lookupmpc.runner import CHUNK_SECONDS, MAX_CHUNK, _chunk_size_for

    assert _chunk_size_for(1e-7, quad_problem) == MAX_CHUNK  # cheap: the whole grid
    slow = _chunk_size_for(0.5, quad_problem)  # a 0.5 s simulation
    assert slow == max(1, int(CHUNK_SECONDS // (0.5 * 100)))
    assert _chunk_size_for(60.0, quad_problem) == 1


def _forecast_problem(affects_optimum: bool) -> Problem:
    from lookupmpc import Condition, Control, OptimizerSettings

    return Problem(
        name="forecast",
        conditions=(
            Condition("a", tuple(range(4)), "1"),
            Condition("later", (0.0, 5.0, 10.0), "degC", affects_optimum=affects_optimum),
            Condition("b", tuple(range(3)), "1"),
        ),
        controls=(
            Control("x", -1.0, 2.0, initial=0.5, step=0.5, units="1"),
            Control("y", -1.0, 1.0, initial=0.0, step=0.5, units="1"),
        ),
        model=PythonModel(
            "analytic:quadratic_forecast", outputs={"f": "1", "g": "1", "later_seen": "degC"}
        ),
        objective="f",
        outputs=("g", "later_seen"),
        optimizer=OptimizerSettings(number_of_step_reduction=6),
    )


def test_condition_without_effect_is_solved_once_and_copied(tmp_path):
    """affects_optimum = false: optimized at the axis's first value only, copied along it."""
    every = lookupmpc.solve(_forecast_problem(True), executor=1).dataset
    path = tmp_path / "copied.sqlite"
    problem = _forecast_problem(False)
    copied = lookupmpc.solve(problem, executor=1, store=path).dataset
    assert copied.sizes == every.sizes  # the axis stays in the table
    np.testing.assert_array_equal(copied["later"].values, [0.0, 5.0, 10.0])
    for var in ("x", "y", "f", "g", "status"):
        np.testing.assert_array_equal(copied[var].values, every[var].values)
    # the model only ever saw the first value; the copies cost no evaluation
    assert np.all(copied["later_seen"].values == 0.0)
    assert (copied["nfev"].isel(later=0).values > 0).all()
    assert (copied["nfev"].isel(later=slice(1, None)).values == 0).all()
    assert copied.attrs["distinct_points"] == 12 and copied.attrs["problem_hash"] == problem.hash()
    with ResultStore(path, read_only=True) as db:
        info = db.status()
    assert info["points"] == 12 and info["grid_points"] == 12 and info["eta_seconds"] is None
    # a rerun reads every distinct point from the store
    again = lookupmpc.solve(problem, executor=1, store=path)
    assert again.dataset.attrs["from_store"] == 12
    np.testing.assert_array_equal(again.dataset["x"].values, copied["x"].values)


def test_affects_optimum_is_in_the_spec_and_the_hash_of_other_specs_is_unchanged():
    on, off = _forecast_problem(True), _forecast_problem(False)
    assert "affects_optimum" not in on.to_json()
    assert on.hash() != off.hash()
    back = Problem.from_dict(off.to_dict())
    assert back.copied_dims == ("later",) and back.hash() == off.hash()
    from lookupmpc import SpecError

    spec = off.to_dict()
    spec["conditions"][1]["affects_optimum"] = "no"
    with pytest.raises(SpecError, match=r"conditions\['later'\]\.affects_optimum: expected true"):
        Problem.from_dict(spec)


def test_cli_solve_says_how_many_points_were_optimized(tmp_path, capsys):
    from lookupmpc.cli import main

    spec = tmp_path / "forecast.toml"
    spec.write_text(_forecast_problem(False).to_toml(), encoding="utf-8")
    assert main(["solve", str(spec), "--out", str(tmp_path / "t.nc"), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "36 points (12 optimized, copied along the conditions declared" in printed


def test_a_point_that_kills_its_worker_fails_alone_and_the_solve_goes_on(quad_problem, tmp_path):
    """A crash (os._exit in the worker) breaks the process pool: the pool is replaced, the
    chunks in flight are re-run point by point, and only the crashing points are failed."""
    import os

    model = PythonModel(
        "analytic:crash_at", parameters={"driver": os.getpid()}, outputs={"f": "1", "g": "1"}
    )
    problem = quad_problem.replace(model=model)
    path = tmp_path / "crash.sqlite"
    table = lookupmpc.solve(problem, executor=2, chunk_size=4, store=path)
    ds = table.dataset
    crashed = ds["a"].values == 3
    status = ds["status"].values
    assert (status[crashed] == 1).all() and (status[~crashed] == 0).all()
    errors = ds["error"].values[crashed]
    expected = "the worker process died 2 times while it solved this point alone"
    assert all(expected in str(e) for e in errors), errors
    x_star, y_star = _expected(problem)
    ok = ~crashed
    np.testing.assert_allclose(ds["x"].values[ok], x_star[ok], atol=0.5 / 2**8)
    np.testing.assert_allclose(ds["y"].values[ok], y_star[ok], atol=0.5 / 2**8)
    with ResultStore(path, read_only=True) as db:
        info = db.status()
    assert info["points"] == 50 and info["failed"] == 5
