"""Solve time of the two decomposition sub-tables, batched against point by point.

The dissertation needed about 210 h for the cogeneration table (15125 points, GenOpt
multi-start GPS Hooke-Jeeves, 20 starts, TRNSYS; section 6.1.4) and 270 CPU-h for the
chilled-water table (4950 points, GPS Hooke-Jeeves over a gridded Modelica plant; section
7.4.2). Here both models are vectorized NumPy functions and the optimizer runs all points of
a chunk in lockstep, one model call per round.

Both sides in one process:

* **batched**: :func:`lookupmpc.solve` of the full grid in process (``executor=1``);
* **point by point**: the same optimizer on one grid point at a time (a sample of points,
  extrapolated to the grid), which is how a per-point black-box loop calls the model.

Also the online main problems: seconds and evaluations per plan; and section 7.9.2's
extension of the chilled-water case, the 1-chiller sub-table (solved beside the 2-chiller one,
:func:`lookupmpc.cases.chilled_water.solve_chillers`) and the nightly main problem over both
tables (the choice of 1 or 2 chillers at each candidate charge).

Run: ``.venv/bin/python benchmarks/bench_decomposition.py [--sample 40]``; with
``--windows`` it only compares, over 10-day periods of the year, the closed loop of the
2-chiller lookup controller with that of the choice of 1 or 2 chillers (energy, charge,
nights with one chiller, lowest thermocline height, undelivered charge).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import lookupmpc
from lookupmpc.cases import chilled_water as cw
from lookupmpc.cases import chilled_water_study, cogen, cogen_study
from lookupmpc.models.table import TableModel
from lookupmpc.runner import solve_chunk


def _per_point(problem: lookupmpc.Problem, sample: int) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    ids = rng.choice(problem.n_points, size=min(sample, problem.n_points), replace=False)
    cond = problem.grid_conditions(ids)
    values = np.stack([cond[d] for d in problem.dims], axis=-1)
    t0 = time.perf_counter()
    nfev = 0
    for row in values:
        out = solve_chunk(problem, row[None, :])
        nfev += int(out.nfev[0])
    return (time.perf_counter() - t0) / len(ids), nfev / len(ids)


def bench(name: str, problem: lookupmpc.Problem, sample: int, paper: str) -> lookupmpc.LookupTable:
    t0 = time.perf_counter()
    # one chunk: the runner's automatic chunk size takes a model whose single-point call
    # costs over 10 ms (fixed per-call overhead on a loaded machine) for a simulator
    table = lookupmpc.solve(problem, executor=1, chunk_size=problem.n_points, progress=False)
    seconds = time.perf_counter() - t0
    s = table.summary()
    per_point, nfev_point = _per_point(problem, sample)
    print(f"\n{name}: {s['points']} points, {s['failed']} failed; dissertation: {paper}")
    print(
        f"  batched solve        {seconds:8.1f} s   {s['evaluations'] / s['points']:7.1f}"
        " evaluations/point"
    )
    print(
        f"  point by point       {per_point * s['points']:8.1f} s   {nfev_point:7.1f}"
        " evaluations/point"
        f"  (extrapolated from {sample} points, {per_point * 1e3:.1f} ms/point)"
    )
    return table


def windows(start_days: tuple[int, ...] = (0, 60, 120, 150, 180, 210, 240, 300, 330)) -> None:
    """10-day closed loops from a 30 % tank: 2 chillers against the choice of 1 or 2."""
    problem = cw.problem()
    two = lookupmpc.solve(problem, executor=1, chunk_size=problem.n_points, progress=False)
    tables = cw.solve_chillers(two)
    print("start day | energy 2 / 1-or-2 [kWh] | charged 2 / 1-or-2 [kWh] | nights 1 chiller |")
    print("  kWh per kWh charged 2 / 1-or-2 | lowest h 2 / 1-or-2 | undelivered 1-or-2 [kWh]")
    for day in start_days:
        r = chilled_water_study.run_study(
            two, tables, days=10, start_day=day, initial_state={"h": 0.3, "temp_warm": 12.0}
        )
        a, b = r["controllers"]["lookup"], r["controllers"]["lookup_chillers"]
        per = [x["energy"] / x["charged"] if x["charged"] > 0 else float("nan") for x in (a, b)]
        print(
            f"{day:9d} | {a['energy']:8.0f} {b['energy']:8.0f} | {a['charged']:8.0f}"
            f" {b['charged']:8.0f} | {b['nights_one_chiller']:2d} | {per[0]:.4f} {per[1]:.4f}"
            f" | {a['h_min_reached']:.3f} {b['h_min_reached']:.3f} | {b['undelivered']:.0f}",
            flush=True,
        )
    # plans against the plant, night by night, over the period of day 300
    frame = cw.annual_disturbances()
    nights = cw.nightly_conditions(frame)
    period = frame.iloc[24 * 300 : 24 * 310]
    print("nights of the period from day 300 whose plant energy is 5 % off the plan's:")
    for name, sub in (("2 chillers", two), ("1 or 2 chillers", tables)):
        ctrl = cw.decomposed_controller(TableModel(table=sub), 3, 0.1, name=name)
        out = chilled_water_study.closed_loop(
            ctrl, period, nights, cw.PLAN_HOUR, 3, {"h": 0.3, "temp_warm": 12.0}
        )
        actual = out["energy"].groupby(out["night"].to_numpy()).sum()
        for i, (_, plan) in enumerate(ctrl.plans[:-1]):  # the last night is cut by the period
            d = plan.details
            used, planned = float(actual.get(i, 0.0)), float(d["energy"][0])
            if planned > 0 and abs(used / planned - 1) > 0.05:
                night = nights.loc[frame.index[24 * 300 + 22 + 24 * i]]
                hours = out[(out["night"] == i) & (out["charge"] > 0)].index
                print(
                    f"  {name}: night {i} ({frame.index[24 * 300 + 22 + 24 * i]:%b %d}),"
                    f" {d['n_chillers'][0]:.0f} chiller(s), {d['q_charge'][0]:.2f} MWh from"
                    f" {d['t_start'][0]:.2f} h after 10 pm: planned {planned:.0f} kWh, used"
                    f" {used:.0f} kWh; wet bulb while charging"
                    f" {period.loc[hours, 'temp_wetbulb'].round(1).tolist()} °C, the night's"
                    f" minimum {night['temp_wb_min']:.1f} °C and range"
                    f" {night['temp_wb_range']:.1f} K"
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=40, help="points of the per-point loop")
    parser.add_argument(
        "--windows", action="store_true", help="only the 10-day chiller comparisons"
    )
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")
    if args.windows:
        windows()
        print(f"load average at the end: {os.getloadavg()[0]:.1f}")
        return
    table = bench("cogeneration (Table 9)", cogen.problem(), args.sample, "about 210 h sequential")
    demands = cogen_study.annual_demands()
    main_problem = cogen.main_problem(TableModel(table=table))
    times, evals = [], []
    for m in range(1, 13):
        g = demands[demands["month"] == m]
        plan = main_problem.solve({c: g[c].to_numpy() for c in cogen_study._DEMANDS})
        times.append(plan.seconds)
        evals.append(plan.nfev)
    print(
        f"  monthly main problem {np.mean(times):8.3f}"
        f" s/plan {np.mean(evals):6.1f} evaluations/plan"
    )
    cw_table = bench("chilled water (Table 11)", cw.problem(), args.sample, "about 270 CPU-h")
    t0 = time.perf_counter()
    chillers = cw.solve_chillers(cw_table)  # reuses cw_table for 2 chillers: solves 1 chiller
    seconds = time.perf_counter() - t0
    one = chillers.tables[1.0].summary()
    per_point, nfev_point = _per_point(cw.problem(n_chillers=1, charge_required=True), args.sample)
    print(f"  1-chiller table (7.9.2): {one['points']} points, {one['failed']} infeasible")
    print(
        f"  batched solve        {seconds:8.1f} s   {one['evaluations'] / one['points']:7.1f}"
        " evaluations/point"
    )
    print(
        f"  point by point       {per_point * one['points']:8.1f} s   {nfev_point:7.1f}"
        f" evaluations/point  (extrapolated from {args.sample} points)"
    )
    cmp = chilled_water_study.compare_chillers(chillers)
    print(
        f"  1 chiller cheaper at {cmp['cheaper']} of its {cmp['feasible']} feasible points"
        f" ({cmp['share_cheaper']:.0%})"
    )
    frame = cw.annual_disturbances()
    nights = cw.nightly_conditions(frame)
    starts = np.flatnonzero(frame["hour"].to_numpy() == cw.PLAN_HOUR)[::30]
    for label, sub in (("2 chillers", cw_table), ("1 or 2 chillers", chillers)):
        mp = cw.main_problem(TableModel(table=sub), nights=3)
        times, evals = [], []
        for pos in starts:
            state = {"h": 0.3, "temp_warm": 12.0}
            plan = mp.solve(cw.forecast_at(frame, nights, int(pos), 3, state))
            times.append(plan.seconds)
            evals.append(plan.nfev)
        print(
            f"  nightly main problem {np.mean(times):8.3f}"
            f" s/plan {np.mean(evals):6.1f} evaluations/plan (N = 3, {label})"
        )


if __name__ == "__main__":
    main()
