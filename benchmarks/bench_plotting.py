"""Benchmark: a 4x4 small-multiples figure of a 6-D table of about 10^5 points.

Acceptance criterion (lookup-table visualization, Coffey 2011, sections 3.6 and 9.2.2): with
a 6-D table of 103 680 points (10x6x6x6x6x8, built with ``LookupTable.from_arrays`` from a
synthetic smooth function with a few failed points), each of

* ``plot_lines``: a control against the first condition, one line per value of the last
  (8 lines), in 4x4 panels over two middle conditions (Figure 13's layout), and
* ``plot_surface``: the same control over the first and last conditions, in 4x4 panels,
  with contour lines (Figure 14's layout),

renders to a PNG (100 dpi, in memory) in under 5 s, including the figure construction. Each
case is timed from a fresh call to the finished PNG, best of ``--repeat`` runs (default 3);
the script exits with status 1 if a case misses the target.

Usage::

    .venv/bin/python benchmarks/bench_plotting.py
    .venv/bin/python benchmarks/bench_plotting.py --repeat 1 --save plots  # also write PNGs
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np

from lookupmpc.plotting import plot_lines, plot_surface
from lookupmpc.table import LookupTable

SHAPE = (10, 6, 6, 6, 6, 8)
NAMES = ("temp_air", "direct_solar", "diffuse_solar", "internal_gains", "wind", "hour")
TARGET_S = 5.0


def make_table() -> LookupTable:
    """The 6-D synthetic table (a smooth control in [0, 1], 3 failed points)."""
    axes = {n: np.linspace(0.0, 1.0, k) for n, k in zip(NAMES, SHAPE, strict=True)}
    g = np.meshgrid(*axes.values(), indexing="ij")
    u = np.clip(np.sin(3 * g[0]) * g[1] + g[2] * g[3] - g[4] ** 2 + 0.1 * g[5], 0.0, 1.0)
    cost = (u - 0.5) ** 2 + g[0]
    status = np.zeros(SHAPE, dtype=np.int8)
    for idx in [(1, 1, 2, 3, 2, 4), (5, 3, 2, 3, 2, 0), (7, 5, 4, 3, 2, 7)]:
        status[idx] = 1
        u[idx] = cost[idx] = np.nan
    units = dict.fromkeys(NAMES, "1") | {"u": "1", "cost": "W m-2"}
    return LookupTable.from_arrays(
        conditions=axes,
        data={"u": u, "cost": cost},
        controls=["u"],
        objective="cost",
        status=status,
        units=units,
        long_names={"u": "Synthetic control", "cost": "Synthetic cost"},
    )


def render(make: Callable[[], Any], save: Path | None, name: str) -> float:
    """Seconds from the call to the finished 100-dpi PNG."""
    t0 = time.perf_counter()
    fig = make()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    seconds = time.perf_counter() - t0
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
        (save / f"bench_{name}.png").write_bytes(buf.getvalue())
    return seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per case (best is kept)")
    parser.add_argument("--save", type=Path, default=None, help="directory to write the PNGs")
    args = parser.parse_args()
    table = make_table()
    panels = {"direct_solar": 4, "diffuse_solar": 4}
    cases: dict[str, Callable[[], Any]] = {
        "lines_4x4": lambda: plot_lines(table, "u", "temp_air", hue="hour", panels=panels),
        "surface_4x4": lambda: plot_surface(
            table, "u", "temp_air", "hour", panels=panels, contours=True
        ),
    }
    print(f"table: {' x '.join(map(str, SHAPE))} = {table.status.size} points")
    ok = True
    for name, make in cases.items():
        best = min(render(make, args.save, name) for _ in range(max(1, args.repeat)))
        passed = best < TARGET_S
        ok &= passed
        print(f"{name:12s} {best:6.2f} s  (target < {TARGET_S:g} s)  {'ok' if passed else 'SLOW'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
