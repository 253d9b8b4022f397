"""The ``lookupmpc`` command: a thin shell over the Python API.

User errors print one line on stderr and exit with status 2; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from .exceptions import LookupMPCError


def _flags_as_flags() -> None:
    """Render boolean flags as flags in ``--help`` (``--json``, not ``--json <bool>``)."""
    from typer.core import TyperOption

    shown = TyperOption.display_type_rich
    if getattr(shown, "_lookupmpc", False):
        return

    def display_type_rich(self: TyperOption, ctx: Any) -> str | None:
        return None if self.is_flag else shown(self, ctx)

    display_type_rich._lookupmpc = True  # type: ignore[attr-defined]
    TyperOption.display_type_rich = display_type_rich  # type: ignore[method-assign]


_flags_as_flags()

app = typer.Typer(
    name="lookupmpc",
    rich_markup_mode="markdown",
    help="Offline MPC as lookup tables: solve a problem over a grid of conditions, query it,"
    " simulate it in closed loop, plot it.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version_callback(value: bool) -> None:
    if value:
        from . import __version__

        typer.echo(f"lookupmpc {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show tracebacks of errors (accepted anywhere).")
    ] = False,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version_callback, is_eager=True, help="Print the version."
        ),
    ] = False,
) -> None:
    """lookupmpc: supervisory control from building simulation models (Coffey, 2011)."""


def _strict(data: Any) -> Any:
    """JSON-safe data: NaN and infinities become null (strict JSON)."""
    import math

    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {str(k): _strict(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [_strict(v) for v in data]
    if hasattr(data, "item") and callable(data.item):  # numpy scalars
        return _strict(data.item())
    return data


def _echo_json(data: Any) -> None:
    typer.echo(json.dumps(_strict(data), indent=2, allow_nan=False, default=str))


def _load_problem(spec: str) -> Any:
    from .cases import CASES, get_case
    from .problem import Problem

    path = Path(spec)
    if path.suffix == ".toml" or path.exists():
        return Problem.from_toml(path)
    if spec in CASES:
        return get_case(spec)
    raise LookupMPCError(
        f"SPEC: {spec!r} is neither a TOML file nor a case; cases are {sorted(CASES)}"
    )


def _check_out(out: Path, option: str, suffixes: tuple[str, ...]) -> None:
    if out.is_dir():
        raise LookupMPCError(f"{option}: {str(out)!r} is a directory; expected a file name")
    if out.suffix.lower() not in suffixes:
        raise LookupMPCError(f"{option}: expected a {' or '.join(suffixes)} file, got {str(out)!r}")


@app.command()
def cases() -> None:
    """List the built-in case studies.

    Example: `lookupmpc cases`
    """
    from .cases import CASES

    for name, (_factory, text) in CASES.items():
        typer.echo(f"{name:14s} {text}")


@app.command()
def init(
    case: Annotated[str, typer.Argument(metavar="CASE", help="Case name (see `lookupmpc cases`).")],
    directory: Annotated[
        Path, typer.Argument(metavar="DIRECTORY", help="Directory to write CASE.toml into.")
    ],
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing spec that was edited.")
    ] = False,
) -> None:
    """Write the TOML spec of a case study, to edit and solve.

    Example: `lookupmpc init facade work/` writes ``work/facade.toml``.
    """
    from .cases import get_case

    problem = get_case(case)
    if directory.exists() and not directory.is_dir():
        raise LookupMPCError(f"DIRECTORY: {str(directory)!r} is a file; expected a directory")
    path = directory / f"{case}.toml"
    text = problem.to_toml()
    if path.exists() and not force and path.read_text(encoding="utf-8") != text:
        raise LookupMPCError(
            f"DIRECTORY: {str(path)!r} exists and differs from the case's spec (edited?);"
            " it was left unchanged; use --force to overwrite it"
        )
    directory.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    typer.echo(str(path))


@app.command()
def solve(
    spec: Annotated[str, typer.Argument(metavar="SPEC", help="TOML spec file or case name.")],
    out: Annotated[Path, typer.Option("--out", help="Lookup table to write (.nc, NetCDF).")],
    store: Annotated[
        Path | None,
        typer.Option("--store", help="SQLite result store, resumable (default: OUT with .sqlite)."),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            help="Worker processes, >= 1 (1 = in-process; default: chosen from the measured"
            " cost of one model evaluation).",
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Address of a running Dask scheduler (tcp://host:port)."),
    ] = None,
    chunk_size: Annotated[
        int | None,
        typer.Option("--chunk-size", help="Grid points per task, >= 1 (default: automatic)."),
    ] = None,
    restart: Annotated[
        bool, typer.Option("--restart", help="Discard the stored results first.")
    ] = False,
    retry_failed: Annotated[
        bool, typer.Option("--retry-failed", help="Solve the failed points again.")
    ] = False,
    keep_runs: Annotated[
        bool,
        typer.Option("--keep-runs", help="Keep each simulation's run folder (for debugging)."),
    ] = False,
    progress: Annotated[
        bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")
    ] = True,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Solve a problem over its grid (resumable) and write the lookup table.

    Example: `lookupmpc solve work/facade.toml --out work/facade.nc`. Exits 1 (after
    writing the table) when some points failed; Ctrl-C exits 130 and the store keeps every
    finished point.
    """
    import os

    from .runner import SolveInterrupted
    from .runner import solve as run_solve

    _check_out(out, "--out", (".nc",))
    if workers is not None and workers < 1:
        raise LookupMPCError(f"--workers: expected a number >= 1 (1 = in-process), got {workers}")
    if chunk_size is not None and chunk_size < 1:
        raise LookupMPCError(f"--chunk-size: expected a number >= 1, got {chunk_size}")
    if workers is not None and scheduler is not None:
        raise LookupMPCError("--workers: give either --workers or --scheduler, not both")
    problem = _load_problem(spec)
    store_path = store if store is not None else out.with_suffix(".sqlite")
    if store_path.resolve() == out.resolve():
        raise LookupMPCError(f"--store: {str(store_path)!r} is the table file --out")
    previous = os.environ.get("LOOKUPMPC_KEEP_RUNS")
    if keep_runs:  # read by the simulator adapters in this process and in its workers
        os.environ["LOOKUPMPC_KEEP_RUNS"] = "1"
    executor: Any = scheduler if scheduler is not None else workers
    try:
        table = run_solve(
            problem,
            executor=executor,
            store=store_path,
            chunk_size=chunk_size,
            restart=restart,
            retry_failed=retry_failed,
            progress=progress,
        )
    except SolveInterrupted as exc:
        typer.echo(str(exc), err=True)  # "interrupted after N of M points; the store ..."
        raise typer.Exit(130) from None
    finally:
        if keep_runs:
            if previous is None:
                os.environ.pop("LOOKUPMPC_KEEP_RUNS", None)
            else:
                os.environ["LOOKUPMPC_KEEP_RUNS"] = previous
    table.to_netcdf(out)
    s = table.summary()
    failures = table.failures()
    if as_json:
        _echo_json(
            {
                "table": str(out),
                "store": str(store_path),
                **s,
                "from_store": int(table.dataset.attrs.get("from_store", 0)),
                "failures": failures[:20],
                "units": {
                    "solve_seconds": "s",
                    **dict.fromkeys(
                        ("objective_min", "objective_max", "objective_mean"),
                        str(table.dataset[table.objective].attrs.get("units", "")),
                    ),
                    **{d: str(table.dataset[d].attrs.get("units", "")) for d in table.dims},
                },
            }
        )
    else:
        distinct = (
            f" ({s['distinct_points']} optimized, copied along the conditions declared"
            " affects_optimum = false)"
            if "distinct_points" in s
            else ""
        )
        typer.echo(
            f"{out}: {s['points']} points{distinct}, {s['ok']} ok, {s['failed']} failed,"
            f" {table.dataset.attrs.get('from_store', 0)} from the store,"
            f" {s.get('evaluations', 0)} evaluations, {s['solve_seconds']:.2f} s"
        )
        for item in failures[:5]:
            where = ", ".join(f"{k}={v:g}" for k, v in item.items() if k != "error")
            text = str(item.get("error", "")).splitlines()
            typer.echo(f"failed at {where}: {text[-1] if text else ''}", err=True)
        if len(failures) > 5:
            typer.echo(
                f"... and {len(failures) - 5} more failed points (lookupmpc status)", err=True
            )
    if failures:
        raise typer.Exit(1)


@app.command()
def status(
    store: Annotated[Path, typer.Argument(metavar="STORE", help="SQLite result store of a solve.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    watch: Annotated[
        bool, typer.Option("--watch", help="Refresh every 2 s until the grid is done (Ctrl-C).")
    ] = False,
) -> None:
    """Progress of a (possibly running or killed) solve, from its store (read-only).

    Example: `lookupmpc status work/facade.sqlite`
    """
    import time

    from .store import ResultStore

    if not store.is_file():
        raise LookupMPCError(f"STORE: no such file {str(store)!r}")
    last_count = -1
    while True:
        with ResultStore(store, read_only=True) as db:
            info = db.status()
        if as_json:
            _echo_json({**info, "units": _STATUS_UNITS})
        else:
            _print_status(info)
        total = info.get("grid_points")
        # A store shared by several grids (refinement) holds points of the other grids too:
        # stop once the spec's grid is complete and the count stopped changing.
        done = bool(total) and info["grid_points_done"] >= total and info["points"] == last_count
        if not watch or done:
            return
        last_count = info["points"]
        time.sleep(2.0)


#: Units of the numbers of ``lookupmpc status --json``.
_STATUS_UNITS = {
    "point_seconds": "s",
    "elapsed_seconds": "s",
    "points_per_second": "s-1",
    "eta_seconds": "s",
    "last_finished_at": "s since 1970-01-01 00:00:00 UTC",
}


def _print_status(info: dict[str, Any]) -> None:
    total = info.get("grid_points")
    on_grid = info.get("grid_points_done", info["points"])
    done = f"{on_grid}" + (f" of {total}" if total else "")
    other = info["points"] - on_grid
    typer.echo(f"problem: {info.get('problem')}  hash: {str(info['problem_hash'])[:12]}")
    typer.echo(
        f"points done: {done} ({info['ok']} ok, {info['failed']} failed"
        + (f"; {other} more of other grids in the store" if other > 0 else "")
        + ")"
    )
    rate = info.get("points_per_second")
    eta = info.get("eta_seconds")
    typer.echo(
        f"evaluations: {info['evaluations']}  point time: {info['point_seconds']:.2f} s"
        + (f"  rate: {rate:.2f} points/s" if rate else "")
        + (f"  ETA: {eta:.0f} s" if eta else "")
    )
    for item in info["first_failures"]:
        typer.echo(f"failed at {item['conditions']}: {item['error']}")


def _parse_assignments(items: list[str], what: str) -> dict[str, float]:
    import math

    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise LookupMPCError(f"{what}: expected name=value, got {item!r}")
        if name in out:
            raise LookupMPCError(f"{what}: {name} given twice ({out[name]:g} and {value})")
        try:
            number = float(value)
        except ValueError:
            raise LookupMPCError(f"{what}: {name}: expected a number, got {value!r}") from None
        if not math.isfinite(number):
            raise LookupMPCError(f"{what}: {name}: expected a finite number, got {value!r}")
        out[name] = number
    return out


@app.command()
def query(
    table_path: Annotated[Path, typer.Argument(metavar="TABLE", help="Lookup table (NetCDF).")],
    conditions: Annotated[
        list[str],
        typer.Argument(metavar="CONDITIONS", help="name=value, one per condition of the table."),
    ],
    out_of_range: Annotated[
        str,
        typer.Option("--out-of-range", help="Outside the grid: clip (default), nan or raise."),
    ] = "clip",
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Interpolate the table: the controls (and objective, outputs) at given conditions.

    Example: `lookupmpc query facade.nc temp_air=19 direct_solar=500 diffuse_solar=150
    internal_gains=12`
    """
    from .table import open_table
    from .units import format_units

    if out_of_range not in ("clip", "nan", "raise"):
        raise LookupMPCError(f"--out-of-range: expected clip, nan or raise, got {out_of_range!r}")
    table = open_table(table_path)
    given = _parse_assignments(conditions, "CONDITIONS")
    unknown = [k for k in given if k not in table.dims]
    if unknown:
        raise LookupMPCError(f"CONDITIONS: unknown {unknown}; the table's are {list(table.dims)}")
    res = table.interpolate(given, out_of_range=out_of_range)  # type: ignore[arg-type]
    values = {k: float(v) for k, v in res.values.items()}
    clipped = [d for d, flag in res.clipped.items() if bool(flag)]
    holes = [v for v, flag in res.holes.items() if bool(flag)]
    units = {k: str(table.dataset[k].attrs.get("units", "")) for k in [*given, *values]}
    if as_json:
        _echo_json(
            {
                "conditions": given,
                "values": values,
                "units": units,
                "clipped": clipped,
                "holes": holes,
            }
        )
        return
    for name, value in values.items():
        shown = "n/a" if value != value else f"{value + 0.0:12.5g}"
        typer.echo(f"{name:24s} {shown:>12s} {format_units(units[name])}")
    if clipped:
        typer.echo(f"clipped to the grid: {', '.join(clipped)}")
    if holes:
        typer.echo(f"failed grid points nearby, no value for: {', '.join(holes)}")


def _parse_period(period: str | None) -> tuple[str, str] | None:
    if period is None:
        return None
    import pandas as pd

    start, sep, end = period.partition(":")
    if not sep or not start or not end:
        raise LookupMPCError(
            f"--period: expected START:END (e.g. 2021-03-01:2021-03-14), got {period!r}"
        )
    try:
        first, last = pd.Timestamp(start), pd.Timestamp(end)
    except ValueError:
        raise LookupMPCError(
            f"--period: expected dates START:END (e.g. 2021-03-01:2021-03-14), got {period!r}"
        ) from None
    if last < first:
        raise LookupMPCError(f"--period: the end {end!r} is before the start {start!r}")
    return start, end


@app.command()
def simulate(
    spec: Annotated[
        str,
        typer.Argument(metavar="SPEC", help="TOML spec with a [simulation] section, or a case."),
    ],
    out: Annotated[Path, typer.Option("--out", help="Result to write (.nc, NetCDF).")],
    controller: Annotated[
        str, typer.Option("--controller", help="lookup (needs --table), baseline or mpc.")
    ] = "lookup",
    table_path: Annotated[
        Path | None,
        typer.Option("--table", metavar="TABLE", help="Lookup table for --controller lookup."),
    ] = None,
    period: Annotated[
        str | None,
        typer.Option("--period", help="START:END days, e.g. 2021-03-01:2021-03-14 (inclusive)."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the KPIs as JSON.")] = False,
) -> None:
    """Closed-loop simulation of one controller on the plant of a spec's [simulation] section.

    Example: `lookupmpc simulate work/facade.toml --table work/facade.nc --controller lookup
    --out lookup.nc`
    """
    from .metrics import compare as run_compare
    from .scenario import CONTROLLER_KINDS
    from .simulate import simulate_problem
    from .table import open_table

    _check_out(out, "--out", (".nc",))
    if controller not in CONTROLLER_KINDS:
        raise LookupMPCError(
            f"--controller: expected one of {list(CONTROLLER_KINDS)}, got {controller!r}"
        )
    if controller == "lookup" and table_path is None:
        raise LookupMPCError("--table: a lookup table is needed for --controller lookup")
    problem = _load_problem(spec)
    table = open_table(table_path) if table_path is not None else None
    result = simulate_problem(problem, controller, table, period=_parse_period(period))
    out.parent.mkdir(parents=True, exist_ok=True)
    result.to_netcdf(out)
    row = run_compare({controller: result}, reference=controller, best=controller)
    kpi = row.iloc[0].to_dict()
    if as_json:
        _echo_json(
            {
                "result": str(out),
                "steps": int(result.sizes["time"]),
                "kpis": kpi,
                "units": row.attrs.get("units", {}),
            }
        )
        return
    from .units import format_units

    units = row.attrs.get("units", {})
    shown = ", ".join(
        f"{k} {v:.4g} {format_units(units.get(k, ''))}".rstrip()
        for k, v in kpi.items()
        if k not in ("savings", "captured", "hours", "time_rat")
    )
    typer.echo(f"{out}: {result.sizes['time']} steps, {controller}: {shown}")


@app.command()
def compare(
    results: Annotated[
        list[Path], typer.Argument(metavar="RESULTS", help="Simulation results (NetCDF).")
    ],
    reference: Annotated[
        str, typer.Option("--reference", help="Name of the baseline result.")
    ] = "baseline",
    best: Annotated[str, typer.Option("--best", help="Name of the online-MPC result.")] = "mpc",
    period: Annotated[
        str | None, typer.Option("--period", help="START:END days (inclusive).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """KPI table of simulation results: energy, savings, share of MPC savings captured.

    Example: `lookupmpc compare baseline.nc lookup.nc mpc.nc --period 2021-03-01:2021-03-14`
    """
    from .metrics import compare as run_compare

    resolved = [p.resolve() for p in results]
    if len(set(resolved)) < len(resolved):
        raise LookupMPCError("RESULTS: the same file is given twice")
    loaded = _load_results(results)
    table = run_compare(loaded, reference=reference, best=best, period=_parse_period(period))
    if as_json:
        _echo_json(
            {
                "controllers": json.loads(table.to_json(orient="index")),
                "units": table.attrs.get("units", {}),
                "note": table.attrs.get("note", ""),
            }
        )
        return
    typer.echo(_format_comparison(table))
    typer.echo(table.attrs.get("note", ""))


def _format_comparison(table: Any) -> str:
    """The KPI table as text: totals first, then each KPI, then savings and captured [%]."""
    from .units import format_units

    units = table.attrs.get("units", {})
    kinds = ("ener_", "cost_", "tdis_", "mean_")
    kpi_cols = [c for c in table.columns if str(c).startswith(kinds)]
    totals = [c for c in kpi_cols if str(c).endswith("_tot")]
    cols = totals + [c for c in kpi_cols if c not in totals]
    width = max([12, *(len(str(c)) + 2 for c in cols)])
    head = f"{'controller':12s}" + "".join(f"{c:>{width}s}" for c in cols)
    head += f"{'savings':>10s}{'captured':>10s}"
    unit_row = f"{'':12s}" + "".join(
        f"{'[' + format_units(units.get(c, '')) + ']':>{width}s}" for c in cols
    )
    lines = [head, unit_row + f"{'[%]':>10s}{'[%]':>10s}"]

    def pct(v: float) -> str:
        return f"{'–':>10s}" if v != v else f"{100 * v:10.1f}"

    for name, row in table.iterrows():
        cells = "".join(f"{row[c]:{width}.2f}" for c in cols)
        lines.append(f"{name!s:12s}{cells}{pct(row['savings'])}{pct(row['captured'])}")
    return "\n".join(lines)


@app.command()
def study(
    name: Annotated[
        str, typer.Argument(metavar="NAME", help="A study of `lookupmpc study --list`.")
    ] = "",
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    weather: Annotated[
        str | None,
        typer.Option(
            "--weather",
            help="Bundled weather name, or an EPW, TMY2 (.tm2) or TMY3 (.csv) file"
            " (default: the study's).",
        ),
    ] = None,
    controllers: Annotated[
        str | None,
        typer.Option(
            "--controllers",
            help="Comma-separated controllers to run, for studies that take them (slab-summer).",
        ),
    ] = None,
    list_: Annotated[bool, typer.Option("--list", help="List the studies.")] = False,
) -> None:
    """Run a named study of the dissertation's case studies and print its results.

    Example: `lookupmpc study facade-annual --json`, `lookupmpc study slab-summer
    --controllers basecase1,lookup`
    """
    from .cases import STUDIES, run_named_study

    if list_ or not name:
        for key, (_ref, text) in STUDIES.items():
            typer.echo(f"{key:22s} {text}")
        return
    chosen = None
    if controllers is not None:
        chosen = tuple(c.strip() for c in controllers.split(",") if c.strip())
        if not chosen:
            raise LookupMPCError(
                f"--controllers: expected names separated by commas, got {controllers!r}"
            )
    data = run_named_study(name, weather=weather, controllers=chosen)
    if hasattr(data, "to_dict") and not isinstance(data, dict):
        data = data.to_dict()
    if as_json:
        _echo_json(data)
        return
    typer.echo(_format_data(_strict(data)))


def _format_data(data: Any, indent: str = "") -> str:
    """Plain text of a study's result: tables for lists of rows and controller -> KPI maps."""
    from .units import format_units

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return "–" if v is None else str(v)

    def is_row(v: Any) -> bool:
        return isinstance(v, dict) and all(not isinstance(x, dict | list) for x in v.values())

    if isinstance(data, list) and data and all(is_row(r) for r in data):
        cols = list(dict.fromkeys(k for r in data for k in r))
        lines = [indent + "".join(f"{c:>14s}" for c in cols)]
        lines += [indent + "".join(f"{cell(r.get(c)):>14s}" for c in cols) for r in data]
        return "\n".join(lines)
    if isinstance(data, dict) and data and all(is_row(v) for v in data.values()):
        cols = list(dict.fromkeys(k for r in data.values() for k in r))
        lines = [indent + f"{'':14s}" + "".join(f"{c:>14s}" for c in cols)]
        lines += [
            indent + f"{k:14s}" + "".join(f"{cell(r.get(c)):>14s}" for c in cols)
            for k, r in data.items()
        ]
        return "\n".join(lines)
    if isinstance(data, dict):
        parts = []
        for k, v in data.items():
            if k == "units" and isinstance(v, dict):
                text = ", ".join(f"{a} [{format_units(str(u))}]" for a, u in v.items())
                parts.append(f"{indent}units: {text}")
            elif isinstance(v, dict | list):
                parts.append(f"{indent}{k}:\n{_format_data(v, indent + '  ')}")
            else:
                parts.append(f"{indent}{k}: {cell(v)}")
        return "\n".join(parts)
    return indent + cell(data)


plot_app = typer.Typer(help="Plot a slice of a lookup table.", no_args_is_help=True)
app.add_typer(plot_app, name="plot")


def _parse_panels(items: list[str] | None) -> dict[str, list[float]] | None:
    if not items:
        return None
    out: dict[str, list[float]] = {}
    for item in items:
        name, sep, values = item.partition("=")
        if not sep or not name or not values:
            raise LookupMPCError(f"--panels: expected name=v1,v2,..., got {item!r}")
        try:
            out[name] = [float(v) for v in values.split(",")]
        except ValueError:
            raise LookupMPCError(f"--panels: {name}: expected numbers, got {values!r}") from None
    return out


def _save(fig: Any, out: Path) -> None:
    if out.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise LookupMPCError(f"--out: expected a .png, .svg or .pdf file, got {str(out)!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    typer.echo(str(out))


TableArg = Annotated[Path, typer.Argument(metavar="TABLE", help="Lookup table (NetCDF).")]
VarArg = Annotated[
    str, typer.Argument(metavar="VAR", help="A control, the objective or an output.")
]
OutOpt = Annotated[Path, typer.Option("--out", help="Image file (.png, .svg or .pdf).")]
FixOpt = Annotated[
    list[str] | None, typer.Option("--fix", help="name=value: a condition held fixed.")
]
PanelsOpt = Annotated[
    list[str] | None, typer.Option("--panels", help="name=v1,v2: small multiples over values.")
]


@plot_app.command("lines")
def plot_lines_cmd(
    table_path: TableArg,
    var: VarArg,
    x: Annotated[str, typer.Option("--x", help="Condition on the horizontal axis.")],
    out: OutOpt,
    hue: Annotated[str | None, typer.Option("--hue", help="One line per value of it.")] = None,
    fix: FixOpt = None,
    panels: PanelsOpt = None,
) -> None:
    """A variable against one condition, one line per value of another condition.

    Example: `lookupmpc plot lines facade.nc u_shading --x temp_air --hue internal_gains
    --fix direct_solar=400 --fix diffuse_solar=200 --out lines.png`
    """
    from .plotting import plot_lines
    from .table import open_table

    table = open_table(table_path)
    fixed = _parse_assignments(fix or [], "--fix")
    _save(plot_lines(table, var, x=x, hue=hue, fixed=fixed, panels=_parse_panels(panels)), out)


@plot_app.command("surface")
def plot_surface_cmd(
    table_path: TableArg,
    var: VarArg,
    x: Annotated[str, typer.Option("--x", help="Condition on the horizontal axis.")],
    y: Annotated[str, typer.Option("--y", help="Condition on the vertical axis.")],
    out: OutOpt,
    fix: FixOpt = None,
    panels: PanelsOpt = None,
    contours: Annotated[bool, typer.Option(help="Draw contour lines.")] = False,
) -> None:
    """A heat map of a variable over two conditions, shaded as the controller interpolates.

    Example: `lookupmpc plot surface facade.nc u_shading --x direct_solar --y diffuse_solar
    --fix temp_air=20 --fix internal_gains=10 --out surface.png`
    """
    from .plotting import plot_surface
    from .table import open_table

    table = open_table(table_path)
    fixed = _parse_assignments(fix or [], "--fix")
    fig = plot_surface(
        table, var, x=x, y=y, fixed=fixed, panels=_parse_panels(panels), contours=contours
    )
    _save(fig, out)


@plot_app.command("scatter")
def plot_scatter_cmd(
    table_path: TableArg,
    var: VarArg,
    x: Annotated[str, typer.Option("--x", help="Condition or variable on the horizontal axis.")],
    out: OutOpt,
    color: Annotated[str | None, typer.Option("--color", help="Colour points by it.")] = None,
) -> None:
    """Every grid point: one variable against another, optionally coloured by a third.

    Example: `lookupmpc plot scatter facade.nc u_natvent --x temp_air --color u_shading
    --out scatter.png`
    """
    from .plotting import plot_scatter
    from .table import open_table

    _save(plot_scatter(open_table(table_path), x=x, y=var, color=color), out)


def _load_results(paths: list[Path]) -> dict[str, Any]:
    import xarray as xr

    loaded: dict[str, Any] = {}
    for path in paths:
        if not path.is_file():
            raise LookupMPCError(f"RESULTS: no such file {str(path)!r}")
        with xr.open_dataset(path) as ds:
            loaded[str(ds.attrs.get("controller", path.stem))] = ds.load()
    return loaded


@app.command()
def report(
    table_path: TableArg,
    results: Annotated[
        list[Path] | None, typer.Argument(help="Simulation results (NetCDF) to include.")
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="HTML file to write.")] = Path("report.html"),
) -> None:
    """One self-contained HTML report: problem, solve statistics, slices, comparisons.

    Example: `lookupmpc report facade.nc baseline.nc lookup.nc mpc.nc --out report.html`
    """
    from .report import write_report
    from .simulate import compare as run_compare
    from .table import open_table

    _check_out(out, "--out", (".html", ".htm"))
    table = open_table(table_path)
    loaded = _load_results(results or [])
    comparison = run_compare(loaded) if "baseline" in loaded else None
    typer.echo(str(write_report(table, loaded or None, out=out, comparison=comparison)))


@app.command("export")
def export_cmd(
    table_path: Annotated[Path, typer.Argument(metavar="TABLE", help="Lookup table (NetCDF).")],
    format: Annotated[str, typer.Option("--format", help="csv, json, c, energyplus, modelica.")],
    out: Annotated[Path, typer.Option("--out", help="File to write.")],
    name: Annotated[
        str | None, typer.Option("--name", help="Identifier prefix (default: problem name).")
    ] = None,
    variables: Annotated[
        str | None, typer.Option("--variables", help="Comma-separated variables to export.")
    ] = None,
    sensor: Annotated[
        list[str] | None,
        typer.Option("--sensor", help="energyplus: CONDITION=KEY,OUTPUT VARIABLE (repeat)."),
    ] = None,
    actuator: Annotated[
        list[str] | None,
        typer.Option("--actuator", help="energyplus: CONTROL=NAME,TYPE,CONTROL TYPE (repeat)."),
    ] = None,
    calling_point: Annotated[
        str | None, typer.Option("--calling-point", help="energyplus: EMS calling point.")
    ] = None,
) -> None:
    """Export the table for building automation (layouts in docs/export.md).

    Example: `lookupmpc export facade.nc --format c --out facade_table.h`
    """
    from .exceptions import SpecError
    from .export import check_format, check_out, export
    from .table import open_table

    check_format(format, "--format")
    check_out(out, "--out")
    options: dict[str, Any] = {}
    for flag, items, key in (
        ("--sensor", sensor, "sensors"),
        ("--actuator", actuator, "actuators"),
    ):
        if items:
            pairs = [item.partition("=") for item in items]
            if any(not sep or not k for k, sep, _ in pairs):
                raise SpecError(f"{flag}: expected NAME=FIELDS, got {items}")
            options[key] = {k.strip(): v for k, _, v in pairs}
    if calling_point is not None:
        options["calling_point"] = calling_point
    try:
        path = export(
            open_table(table_path), format, out, name=name, variables=variables, **options
        )
    except SpecError as exc:
        # The Python API names its parameters; name the CLI's options instead.
        text = str(exc)
        labels = {
            "out": "--out",
            "variables": "--variables",
            "format": "--format",
            "sensors": "--sensor",
            "actuators": "--actuator",
            "calling_point": "--calling-point",
            "options": "--sensor/--actuator/--calling-point",
        }
        for label, option in labels.items():
            if text.startswith(f"{label}:") or text.startswith(f"{label}["):
                raise SpecError(option + text[len(label) :]) from None
        raise
    typer.echo(str(path))


@app.command()
def serve(
    tables: Annotated[
        list[Path], typer.Argument(metavar="TABLE", help="Lookup tables (NetCDF) to serve.")
    ],
    host: Annotated[
        str, typer.Option("--host", help="Address to bind (loopback unless told otherwise).")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="TCP port.")] = 8000,
    results: Annotated[
        list[Path] | None,
        typer.Option("--results", help="Closed-loop result (NetCDF) for the console; repeat."),
    ] = None,
) -> None:
    """Serve the tables: read-only HTTP API (/docs) and web console (/).

    Example: `lookupmpc serve facade.nc --port 8000`, then open http://127.0.0.1:8000/
    """
    from .web import serve as run_serve

    run_serve(tables, host=host, port=port, results=results or [])


@app.command()
def parametrize(
    weather: Annotated[str, typer.Argument(help="EPW file or bundled name (san_francisco).")],
    out: Annotated[Path, typer.Option("--out", help="HTML report to write.")] = Path(
        "parametrize.html"
    ),
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the fitted coefficients, R² and errors.")
    ] = False,
    save: Annotated[
        Path | None, typer.Option("--save", help="Also write the parametrization (JSON).")
    ] = None,
    days: Annotated[int, typer.Option("--days", help="Days of the forecast horizon.")] = 2,
    solar: Annotated[str, typer.Option("--solar", help="clearsky or fields.")] = "clearsky",
    profile: Annotated[str, typer.Option("--profile", help="annual or monthly.")] = "annual",
    min_r2: Annotated[float, typer.Option("--min-r2", help="Smallest useful R².")] = 0.1,
) -> None:
    """Fit the weather parametrization of an EPW (daily max + range -> hourly weather).

    Example: `lookupmpc parametrize san_francisco --out parametrize.html`
    """
    from .parametrize.report import write_parametrize_report

    path, fitted, info = write_parametrize_report(
        weather, out, n_days=days, min_r2=min_r2, solar=solar, profile=profile
    )
    if save is not None:
        save.write_text(fitted.to_json(), encoding="utf-8")
    if as_json:
        _echo_json({"report": str(path), **info})
    else:
        typer.echo(str(path))


@app.command("refine")
def refine_cmd(
    spec: Annotated[str, typer.Argument(metavar="SPEC", help="TOML spec file or case name.")],
    budget: Annotated[int, typer.Option("--budget", help="Most points of the refined table.")],
    out: Annotated[Path, typer.Option("--out", help="Refined lookup table to write (.nc).")],
    store: Annotated[
        Path | None,
        typer.Option(
            "--store",
            help="SQLite result store, shared by every grid (default: OUT"
            " with .sqlite); points solved earlier are reused.",
        ),
    ] = None,
    criterion: Annotated[
        str,
        typer.Option(
            "--criterion",
            help="loss (objective at the table's controls, default), plant (the spec's static"
            " plant KPIs: closed-loop loss) or objective (interpolation error).",
        ),
    ] = "loss",
    samples: Annotated[
        int, typer.Option("--samples", help="Midpoint samples per candidate line.")
    ] = 16,
    observed: Annotated[
        Path | None,
        typer.Option(
            "--observed",
            help="CSV of conditions the controller will see (a column"
            " per condition) to weight the cells by.",
        ),
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Worker processes (1 = in-process).")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Address of a Dask scheduler.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the steps as JSON.")] = False,
) -> None:
    """Grow the grid line by line where the table loses most, up to a budget of points.

    Example: ``lookupmpc refine work/facade.toml --store work/facade.sqlite --budget 1500
    --out work/facade-adaptive.nc``
    """
    from .refine import observed_from_csv, refine, refine_table_attrs
    from .table import LookupTable

    _check_out(out, "--out", (".nc",))
    if workers is not None and scheduler is not None:
        raise LookupMPCError("--workers: give either --workers or --scheduler, not both")
    problem = _load_problem(spec)
    store_path = store if store is not None else out.with_suffix(".sqlite")
    if store_path.resolve() == out.resolve():
        raise LookupMPCError(f"--store: {str(store_path)!r} is the table file --out")
    obs = None if observed is None else observed_from_csv(observed, problem.dims)
    result = refine(
        problem,
        budget,
        store=store_path,
        executor=scheduler if scheduler is not None else workers,
        criterion=criterion,
        samples=samples,
        observed=obs,
    )
    ds = result.table.dataset
    LookupTable(ds.assign_attrs(refine_table_attrs(result))).to_netcdf(out)
    steps = [s.to_dict() for s in result.history]
    if as_json:
        _echo_json({"table": str(out), "store": str(store_path), "steps": steps})
        return
    for s in steps:
        line = s["added"]
        what = "start" if line is None else f"+ {line['axis']} = {line['value']:g}"
        typer.echo(f"{what:28s}{s['points']:8d} points{s['solved']:8d} solved")
    typer.echo(str(out))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    if debug:  # accepted anywhere on the line: it is an option of the root command
        args = ["--debug", *[a for a in args if a != "--debug"]]
    try:
        # Without standalone mode, click returns the code of a ``typer.Exit`` raised inside a
        # command (``solve`` exits 1 when points failed, 130 on Ctrl-C) instead of raising it.
        code = app(args=args, prog_name="lookupmpc", standalone_mode=False)
        if isinstance(code, int) and not isinstance(code, bool):
            return code
    except typer.Exit as exc:
        return int(getattr(exc, "exit_code", 0) or 0)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("interrupted", err=True)
        return 130
    except typer.TyperException as exc:  # usage errors: click's own one-line message
        show = getattr(exc, "show", None)
        if callable(show):
            show()
        else:
            typer.echo(f"error: {exc}", err=True)
        return int(getattr(exc, "exit_code", 2))
    except (LookupMPCError, ValueError, TypeError, OSError, ImportError) as exc:
        if debug:
            raise
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        typer.echo(f"error: {message}", err=True)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
