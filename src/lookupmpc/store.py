"""SQLite result store: every finished grid point, the moment its chunk finishes.

A run is resumable because results are written as they arrive (WAL journal, one transaction
per chunk) and a rerun of the same problem skips points already stored. Points are keyed by
their condition *values*, not their grid index, so a refined grid of the same problem reuses
the points it shares with an earlier grid (dissertation section 9.2: most of the gain came from
one added grid line). A problem hash (:meth:`lookupmpc.problem.Problem.hash`) stored in the
file refuses results of a different problem.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .exceptions import SpecError, StoreMismatchError

__all__ = ["PointResult", "ResultStore", "point_key"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS points (
    key TEXT PRIMARY KEY,          -- JSON list of the condition values
    status TEXT NOT NULL,          -- 'ok' or 'failed'
    objective REAL,
    controls TEXT NOT NULL,        -- JSON object control -> value
    outputs TEXT NOT NULL,         -- JSON object output -> value
    nfev INTEGER NOT NULL,
    nit INTEGER NOT NULL,
    wall_time REAL NOT NULL,       -- seconds, the chunk's wall time shared over its points
    error TEXT,
    finished_at REAL NOT NULL,     -- Unix time
    solver_status INTEGER,         -- lookupmpc.optimize.SOLVER_STATUS code
    message TEXT,                  -- why the search stopped
    options TEXT                   -- JSON: optimum of each discrete combination, or NULL
);
"""

#: Columns added after the first release, with their types (old files are migrated).
_ADDED_COLUMNS = {"solver_status": "INTEGER", "message": "TEXT", "options": "TEXT"}
_SQLITE_MAGIC = b"SQLite format 3\x00"


def point_key(values: Iterable[float]) -> str:
    """Canonical key of a grid point from its condition values (``repr`` of each float)."""
    return json.dumps([float(v) for v in values])


@dataclass(frozen=True)
class PointResult:
    """One finished grid point as stored."""

    key: str
    status: str
    objective: float | None
    controls: dict[str, float | None]
    outputs: dict[str, float | None]
    nfev: int
    nit: int
    wall_time: float
    error: str | None = None
    solver_status: int | None = None
    message: str | None = None
    options: dict[str, Any] | None = None


def _read_only_uri(path: Path | str) -> str:
    """SQLite URI that reads ``path`` without creating or changing any file.

    Without a ``-wal`` file beside it the database is complete and no writer is live, so it is
    opened ``immutable`` (SQLite then creates no ``-wal``/``-shm`` files next to it, which a
    read-only open of a WAL-mode file otherwise does). With one, a solve is running or was
    killed, and the write-ahead log must be read too.
    """
    path = Path(path)
    wal = path.with_name(path.name + "-wal")
    return f"file:{path}?mode=ro" + ("" if wal.exists() else "&immutable=1")


def check_store_file(path: Path) -> None:
    """Refuse a file that is not a lookupmpc store, before anything is written to it.

    Raises
    ------
    StoreMismatchError
        If ``path`` exists and is a directory, not an SQLite file (e.g. a NetCDF lookup table),
        a truncated or corrupt SQLite file, or an SQLite file of another program.
    """
    if not path.exists():
        return
    if path.is_dir():
        raise StoreMismatchError(f"--store: {str(path)!r} is a directory; expected a store file")
    size = path.stat().st_size
    if size == 0:
        return
    with path.open("rb") as fh:
        head = fh.read(16)
    if head != _SQLITE_MAGIC:
        kind = (
            "a NetCDF/HDF5 file (a lookup table?)"
            if head[:4] in (b"\x89HDF", b"CDF\x01", b"CDF\x02")
            else ("not an SQLite file")
        )
        raise StoreMismatchError(
            f"store: {str(path)!r} is {kind}; expected a lookupmpc result store (.sqlite);"
            " it was left unchanged"
        )
    try:
        conn = sqlite3.connect(_read_only_uri(path), uri=True)
        try:
            tables = {
                r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
            conn.execute("PRAGMA quick_check").fetchone()
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise StoreMismatchError(
            f"store: {str(path)!r} is a corrupt or truncated SQLite file ({exc}); it was left"
            " unchanged"
        ) from None
    if tables and not {"meta", "points"} <= tables:
        raise StoreMismatchError(
            f"store: {str(path)!r} is an SQLite file of another program (tables"
            f" {sorted(tables)}); expected a lookupmpc result store; it was left unchanged"
        )


def _finite_or_none(x: float) -> float | None:
    return None if x != x or x in (float("inf"), float("-inf")) else float(x)


class ResultStore:
    """An SQLite file of finished grid points for one problem.

    Parameters
    ----------
    path : str or Path
        The database file (created if missing); ``":memory:"`` for a throw-away store.
    problem_hash : str
        Hash of the problem; a file holding another problem's hash raises
        :class:`~lookupmpc.exceptions.StoreMismatchError` (use ``restart=True`` to wipe it).
    spec_json : str, optional
        The problem spec, kept in the file for ``lookupmpc status``.
    restart : bool
        Delete all stored points (and the hash) first.
    read_only : bool
        Open an existing store without writing anything (``lookupmpc status``).

    Raises
    ------
    StoreMismatchError
        If the file is not a lookupmpc store (:func:`check_store_file`) or holds another
        problem's results. Nothing is written to such a file.
    """

    def __init__(
        self,
        path: str | Path,
        problem_hash: str | None = None,
        spec_json: str | None = None,
        restart: bool = False,
        read_only: bool = False,
    ) -> None:
        self.path = str(path)
        self.read_only = read_only
        if self.path != ":memory:":
            check_store_file(Path(self.path))
        if read_only:
            if not Path(self.path).is_file():
                raise SpecError(f"STORE: no such file {self.path!r}")
            self._conn = sqlite3.connect(_read_only_uri(self.path), uri=True, timeout=60.0)
            self._columns = {r[1] for r in self._conn.execute("PRAGMA table_info(points)")}
            if not self._columns:
                raise StoreMismatchError(
                    f"store: {self.path!r} is an empty SQLite file, not a lookupmpc store"
                )
            return
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._conn = sqlite3.connect(self.path, timeout=60.0)
        self._conn.execute("PRAGMA journal_mode=WAL")
        self._conn.execute("PRAGMA synchronous=NORMAL")
        self._conn.executescript(_SCHEMA)
        self._columns = {r[1] for r in self._conn.execute("PRAGMA table_info(points)")}
        with self._conn:
            for column, kind in _ADDED_COLUMNS.items():
                if column not in self._columns:
                    self._conn.execute(f"ALTER TABLE points ADD COLUMN {column} {kind}")
        self._columns = {r[1] for r in self._conn.execute("PRAGMA table_info(points)")}
        if restart:
            with self._conn:
                self._conn.execute("DELETE FROM points")
                self._conn.execute("DELETE FROM meta")
        stored = self.meta("problem_hash")
        if problem_hash is not None:
            if stored is not None and stored != problem_hash:
                raise StoreMismatchError(
                    f"store: {self.path!r} holds results of another problem (hash"
                    f" {stored[:12]}, this problem {problem_hash[:12]}); use another store"
                    " file or restart"
                )
            with self._conn:
                self._conn.execute(
                    "INSERT OR IGNORE INTO meta VALUES ('problem_hash', ?)", (problem_hash,)
                )
                self._conn.execute(
                    "INSERT OR IGNORE INTO meta VALUES ('created', ?)", (str(time.time()),)
                )
                if spec_json is not None:
                    self._conn.execute(
                        "INSERT OR REPLACE INTO meta VALUES ('spec', ?)", (spec_json,)
                    )

    def meta(self, key: str) -> str | None:
        row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else str(row[0])

    def write(self, results: Sequence[PointResult]) -> None:
        """Store finished points in one transaction (replacing earlier results of a key)."""
        now = time.time()
        rows = [
            (
                r.key,
                r.status,
                None if r.objective is None else _finite_or_none(r.objective),
                json.dumps(r.controls),
                json.dumps(r.outputs),
                int(r.nfev),
                int(r.nit),
                float(r.wall_time),
                r.error,
                now,
                r.solver_status,
                r.message,
                None if r.options is None else json.dumps(r.options),
            )
            for r in results
        ]
        with self._conn:
            self._conn.executemany(
                "INSERT OR REPLACE INTO points (key, status, objective, controls, outputs, nfev,"
                " nit, wall_time, error, finished_at, solver_status, message, options)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                rows,
            )

    def read(self, keys: Iterable[str] | None = None) -> dict[str, PointResult]:
        """Stored points by key (all, or those of ``keys``)."""
        extra = [c for c in _ADDED_COLUMNS if c in self._columns]
        cur = self._conn.execute(
            "SELECT key, status, objective, controls, outputs, nfev, nit, wall_time, error"
            + "".join(f", {c}" for c in extra)
            + " FROM points"
        )
        wanted = None if keys is None else set(keys)
        out: dict[str, PointResult] = {}
        for row in cur:
            key, status, obj, controls, outputs, nfev, nit, wall, error = row[:9]
            more = dict(zip(extra, row[9:], strict=True))
            if wanted is not None and key not in wanted:
                continue
            options = more.get("options")
            out[key] = PointResult(
                key,
                status,
                obj,
                json.loads(controls),
                json.loads(outputs),
                nfev,
                nit,
                wall,
                error,
                more.get("solver_status"),
                more.get("message"),
                None if options is None else json.loads(options),
            )
        return out

    def status(self) -> dict[str, Any]:
        """Counts and totals for ``lookupmpc status``."""
        row = self._conn.execute(
            "SELECT COUNT(*), SUM(status = 'ok'), SUM(status = 'failed'), SUM(nfev),"
            " SUM(wall_time), MIN(finished_at), MAX(finished_at) FROM points"
        ).fetchone()
        count, ok, failed, nfev, wall, first, last = row
        out: dict[str, Any] = {
            "store": self.path,
            "points": int(count or 0),
            "ok": int(ok or 0),
            "failed": int(failed or 0),
            "evaluations": int(nfev or 0),
            "point_seconds": float(wall or 0.0),
            "elapsed_seconds": float((last or 0.0) - (first or 0.0)),
            "problem_hash": self.meta("problem_hash"),
        }
        spec = self.meta("spec")
        dims: list[str] = []
        out["grid_points_done"] = out["points"]
        if spec is not None:
            data = json.loads(spec)
            out["problem"] = data.get("problem", {}).get("name")
            axes: list[set[float]] = []
            for c in data.get("conditions", []):
                values = [float(v) for v in c.get("values", [])]
                # an axis the optimum does not depend on is solved at its first value only
                axes.append(set(values if c.get("affects_optimum", True) else values[:1]))
                dims.append(str(c.get("name")))
            out["grid_points"] = math.prod(len(a) for a in axes)
            # a store shared by refined grids also holds points of other grids
            out["grid_points_done"] = sum(
                1
                for (key,) in self._conn.execute("SELECT key FROM points")
                if _on_grid(json.loads(key), axes)
            )
        elapsed = out["elapsed_seconds"]
        out["points_per_second"] = out["points"] / elapsed if elapsed > 0 else None
        total = out.get("grid_points")
        done = out["grid_points_done"]
        rate = out["points_per_second"]
        out["eta_seconds"] = (total - done) / rate if total and rate and total > done else None
        out["last_finished_at"] = last
        errors = self._conn.execute(
            "SELECT key, error FROM points WHERE status = 'failed' LIMIT 5"
        ).fetchall()
        out["first_failures"] = [
            {
                "conditions": (
                    dict(zip(dims, json.loads(k), strict=True))
                    if len(dims) == len(json.loads(k))
                    else json.loads(k)
                ),
                "error": e,
            }
            for k, e in errors
        ]
        return out

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _on_grid(values: list[float], axes: list[set[float]]) -> bool:
    """True if the condition values of a stored point lie on the grid of ``axes``."""
    return len(values) == len(axes) and all(
        float(v) in a for v, a in zip(values, axes, strict=True)
    )
