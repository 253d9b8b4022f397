"""Slab case (dissertation ch. 5, Tables 6-7): the full Table 5 table and the closed loops.

In one process:

1. with ``--store``: solves the full Table 5 grid (``slab.solve_table(slab.problem())``: the
   320 distinct points, copied along day 2) into that result store (a solve resumes from it;
   a finished store is only read), prints wall time, evaluations per distinct point and how
   well the initial states were hit, and writes the table next to the store (``.nc``);
2. runs the closed-loop comparison (``slab_study.run_study``) of the chosen controllers over
   the period on the EnergyPlus co-simulation plant and prints one row per controller (mean
   occupied PPD of the East zone, wall time) and the shares of the possible improvement
   (basecase1 minus MPC3, the dissertation's reference);
3. ``--json OUT`` writes the rows; ``--with EARLIER.json`` merges the rows of earlier runs of
   the same period first (to split the controllers over processes and still get the shares).

Examples::

    .venv/bin/python benchmarks/slab_summer.py --store slab.sqlite --period 07-12 07-18
    .venv/bin/python benchmarks/slab_summer.py --period 06-01 09-30 --controllers mpc1 mpc2 mpc3 \\
        --json summer_mpc.json
    .venv/bin/python benchmarks/slab_summer.py --store slab.sqlite --period 06-01 09-30 \\
        --controllers basecase1 basecase2 lookup full_charge no_charge --with summer_mpc.json

The lookup needs ``--store``, ``--table`` (a solved table, e.g. the ``.nc`` a ``--store`` run
wrote) or ``$LOOKUPMPC_SLAB_TABLE``; ``--controllers`` with no name only solves.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from lookupmpc.cases import slab, slab_study

ALL = ("basecase1", "basecase2", "lookup", "mpc1", "mpc2", "mpc3", "full_charge", "no_charge")


def solve(store: Path, retry_failed: bool = False) -> Any:
    print(f"1. Full Table 5 grid into {store} (load {os.getloadavg()[0]:.1f})", flush=True)
    t, c = time.perf_counter(), time.process_time()
    table = slab.solve_table(
        slab.problem(), executor=2, store=str(store), progress=False, retry_failed=retry_failed
    )
    wall = time.perf_counter() - t
    ds = table.dataset
    nfev = ds["nfev"].values[..., 0, 0]  # the distinct points (first day-2 values)
    target = ds["temp_floor"].values.reshape(-1, 1, 1, 1, 1, 1)
    floor = np.abs(ds["temp_floor_achieved"].values - target)
    print(f"   {ds.attrs['points']} points, {ds.attrs['distinct_points']} distinct, wall"
          f" {wall:.0f} s (driver CPU {time.process_time() - c:.0f} s), load after"
          f" {os.getloadavg()[0]:.1f}; failures {len(table.failures())}")  # fmt: skip
    print(f"   evaluations per distinct point: mean {nfev.mean():.1f}, median"
          f" {np.median(nfev):.0f}, max {nfev.max()}, total {nfev.sum()}; floor miss max"
          f" {np.nanmax(floor):.4f} K")  # fmt: skip
    table.to_netcdf(store.with_suffix(".nc"))
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, help="result store of the full table (solved here)")
    ap.add_argument("--retry-failed", action="store_true", help="solve failed points again")
    ap.add_argument("--table", type=Path, help="a solved table (the .nc a --store run writes)")
    ap.add_argument("--period", nargs=2, default=("07-12", "07-18"), metavar=("FIRST", "LAST"))
    ap.add_argument("--controllers", nargs="*", default=list(ALL), choices=ALL,
                    help="none: only solve")  # fmt: skip
    ap.add_argument("--json", type=Path, help="write the rows here")
    ap.add_argument("--with", dest="earlier", type=Path, nargs="*", default=[],
                    help="rows of earlier runs of the same period to merge")  # fmt: skip
    args = ap.parse_args()
    table = solve(args.store, args.retry_failed) if args.store is not None else None
    if args.table is not None:
        from lookupmpc.table import open_table

        table = open_table(args.table)
    if not args.controllers:
        return
    period = tuple(args.period)
    print(f"2. Closed loop {period[0]}..{period[1]}: {' '.join(args.controllers)}"
          f" (load {os.getloadavg()[0]:.1f})", flush=True)  # fmt: skip
    rows: dict[str, dict[str, Any]] = {}
    for name in args.controllers:  # one at a time: each row is printed when it is done
        res = slab_study.run_study(table, period=period, controllers=(name,))
        row = res["rows"][0]
        row["load_after"] = os.getloadavg()[0]
        rows[name] = row
        print(f"   {name:12s} mean PPD {row['mean_ppd']:6.2f} %  (dissertation"
              f" {row['dissertation_mean_ppd']})  mean length"
              f" {row.get('mean_length_h', 0):.1f} h  wall {row['seconds']:.0f} s"
              f"  load {row['load_after']:.1f}", flush=True)  # fmt: skip
        if "state_miss_floor" in row:  # MPC3's model against the plant at 21:00
            print(
                f"   {'':12s} model - plant at the decisions: floor within"
                f" {row['state_miss_floor']:.4f} K, air within {row['state_miss_zone']:.4f} K"
            )
    for path in args.earlier:
        for row in json.loads(path.read_text()):
            if row["period"] == f"{period[0]}..{period[1]}":
                rows.setdefault(row["controller"], row)
    base = rows.get("basecase1", {}).get("mean_ppd")
    ref = "mpc3" if "mpc3" in rows else min(
        (m for m in ("mpc1", "mpc2") if m in rows), key=lambda m: rows[m]["mean_ppd"], default=None
    )  # fmt: skip
    print(f"3. Shares of the possible improvement (basecase1 - {ref})")
    if base is not None and ref is not None and base > rows[ref]["mean_ppd"]:
        gap = base - rows[ref]["mean_ppd"]
        for name, row in rows.items():
            share = 100.0 * (base - row["mean_ppd"]) / gap
            print(f"   {name:12s} {row['mean_ppd']:6.2f} %  share {share:5.0f} %")
    else:
        print("   (needs basecase1 and an online MPC above it)")
    if args.json is not None:
        out = [{"controller": n, **{k: v for k, v in r.items() if k != "controller"}}
               for n, r in rows.items()]  # fmt: skip
        args.json.write_text(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
