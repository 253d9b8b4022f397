"""Issue 8, "Bad input: one clear line, exit 2, nothing lost": every case through the CLI.

Each bad input gives one ``error:`` line naming the field or file, the value and what was
expected, exit status 2, no traceback, and leaves every file as it was (sha256 of every file
of the folder before and after). The model of these tests is a module next to the spec, in
``tmp_path`` only.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lookupmpc import LookupController, ResultStore, SpecError, open_table
from lookupmpc.cli import main

LOOKUPMPC = Path(sys.executable).parent / "lookupmpc"

MODEL = """
import time

import numpy as np


def quad(a, b, x):
    a, b, x = (np.asarray(v, dtype=float) for v in (a, b, x))
    return {"f": (x - a / 10) ** 2 + b, "g": x + 0 * a}


def omits(a, b, x):
    out = {"g": x}
    if a != 2:  # no objective at a = 2
        out["f"] = (x - a / 10) ** 2 + b
    return out


def first_fails(a, b, x):
    if a == 0 and b == 0:
        raise RuntimeError("no convergence at the first point")
    return {"f": (x - a / 10) ** 2 + b, "g": x}


def slow(a, b, x):
    time.sleep(0.02)
    return {"f": (x - a / 10) ** 2 + b, "g": x}
"""

SPEC = """
[problem]
name = "{function}"
objective = "f"
outputs = ["g"]

[model]
type = "python"
function = "usermodel:{function}"
vectorized = {vectorized}
{outputs}

[[conditions]]
name = "a"
units = "degC"
values = [{a_values}]

[[conditions]]
name = "b"
units = "W m-2"
values = [0, 1]

[[controls]]
name = "x"
lower = -1
upper = 1
initial = 0
step = 0.25

[optimizer]
number_of_step_reduction = {reductions}
"""


def write_spec(
    folder: Path,
    function: str = "quad",
    vectorized: bool = True,
    outputs: bool = True,
    a_values: str = "0, 1, 2, 3",
    reductions: int = 2,
) -> Path:
    (folder / "usermodel.py").write_text(MODEL)
    spec = folder / f"{function}.toml"
    spec.write_text(
        SPEC.format(
            function=function,
            vectorized=str(vectorized).lower(),
            outputs='outputs = { f = "W", g = "1" }' if outputs else "",
            a_values=a_values,
            reductions=reductions,
        )
    )
    return spec


def snapshot(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (new, removed and changed files all show)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "__pycache__" not in p.parts
    }


def one_error_line(capsys, *fragments: str) -> str:
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: "), err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    return err


def assert_user_error(capsys, folder: Path, args: list[str], *fragments: str) -> str:
    before = snapshot(folder)
    assert main(args) == 2
    err = one_error_line(capsys, *fragments)
    assert snapshot(folder) == before
    return err


@pytest.fixture
def solved(tmp_path, capsys):
    """A solved quad problem: spec, table and store in tmp_path."""
    spec = write_spec(tmp_path)
    table, store = tmp_path / "quad.nc", tmp_path / "quad.sqlite"
    assert main(["solve", str(spec), "--out", str(table), "--workers", "1", "--no-progress"]) == 0
    capsys.readouterr()
    return spec, table, store


# ---------------------------------------------------------------------------- stores


def _foreign(path: Path) -> None:
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE invoices (id INTEGER, total REAL)")
        conn.execute("INSERT INTO invoices VALUES (1, 99.5)")
    conn.close()


@pytest.mark.parametrize("damage", ["foreign", "truncated", "corrupt"])
def test_a_bad_sqlite_file_given_as_the_store(solved, capsys, damage):
    spec, _table, store = solved
    folder = spec.parent
    bad = folder / "bad.sqlite"
    if damage == "foreign":
        _foreign(bad)
        expected = "an SQLite file of another program (tables ['invoices'])"
    elif damage == "truncated":
        bad.write_bytes(store.read_bytes()[:3000])
        expected = "a corrupt or truncated SQLite file"
    else:
        data = store.read_bytes()
        bad.write_bytes(data[:100] + b"\xa5" * (len(data) - 100))
        expected = "a corrupt or truncated SQLite file"
    args = ["solve", str(spec), "--out", str(folder / "new.nc"), "--store", str(bad)]
    assert_user_error(capsys, folder, [*args, "--no-progress"], f"'{bad}'", expected, "unchanged")
    # `status` opens it read-only, and refuses it the same way.
    assert_user_error(capsys, folder, ["status", str(bad)], f"'{bad}'", expected)


def test_status_of_a_good_store_is_read_only(solved, capsys):
    spec, _table, store = solved
    store.chmod(0o444)
    before = snapshot(spec.parent)
    assert main(["status", str(store), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["points"] == 8 and info["units"]["point_seconds"] == "s"
    assert snapshot(spec.parent) == before


def test_a_table_given_as_the_store_and_a_store_given_as_the_table(solved, capsys):
    spec, table, store = solved
    folder = spec.parent
    args = ["solve", str(spec), "--out", str(folder / "new.nc"), "--store", str(table)]
    assert_user_error(
        capsys, folder, [*args, "--no-progress"], f"'{table}'", "NetCDF/HDF5 file (a lookup table?)"
    )
    assert_user_error(capsys, folder, ["status", str(table)], "NetCDF/HDF5 file")
    assert_user_error(
        capsys,
        folder,
        ["query", str(store), "a=1", "b=0"],
        f"table: '{store}' is an SQLite file (a result store?); expected a lookup table",
    )
    args = ["simulate", "facade", "--controller", "lookup", "--table", str(store)]
    assert_user_error(
        capsys,
        folder,
        [*args, "--out", str(folder / "sim.nc")],
        f"table: '{store}' is an SQLite file (a result store?)",
    )


# ---------------------------------------------------------------------------- specs


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"[problem\nname = 1\n", "invalid TOML (Expected ']'"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "not a TOML text file (not UTF-8 text)"),
        (b"name: quad\nobjective: f\n", "invalid TOML"),
    ],
)
def test_a_spec_file_that_is_not_toml(tmp_path, capsys, content, expected):
    spec = tmp_path / "spec.toml"
    spec.write_bytes(content)
    args = ["solve", str(spec), "--out", str(tmp_path / "t.nc"), "--no-progress"]
    assert_user_error(capsys, tmp_path, args, "SPEC", f"'{spec}'", expected)


def test_a_spec_that_is_a_directory(tmp_path, capsys):
    folder = tmp_path / "spec.toml"
    folder.mkdir()
    args = ["solve", str(folder), "--out", str(tmp_path / "t.nc")]
    assert_user_error(capsys, tmp_path, args, "is a directory; expected a TOML file")


# ---------------------------------------------------------------------------- conditions


@pytest.mark.parametrize(
    ("conditions", "expected"),
    [
        (["a=nan", "b=0"], "CONDITIONS: a: expected a finite number, got 'nan'"),
        (["a=1", "b=inf"], "CONDITIONS: b: expected a finite number, got 'inf'"),
        (["a=1", "b=-inf"], "CONDITIONS: b: expected a finite number, got '-inf'"),
        (["a=1", "a=2", "b=0"], "CONDITIONS: a given twice (1 and 2)"),
        (["a=1"], "conditions: missing ['b']"),
        (["a=1", "b=0", "c=3"], "CONDITIONS: unknown ['c']"),
        (["a:1", "b=0"], "CONDITIONS: expected name=value, got 'a:1'"),
    ],
)
def test_bad_conditions_in_query(solved, capsys, conditions, expected):
    spec, table, _store = solved
    for extra in ([], ["--json"]):
        assert_user_error(capsys, spec.parent, ["query", str(table), *conditions, *extra], expected)


def test_nan_conditions_in_the_controller_raise(solved):
    _spec, table, _store = solved
    ctrl = LookupController(open_table(table))
    for bad in (math.nan, math.inf):
        with pytest.raises(SpecError, match=r"observation\['a'\]: expected a finite number"):
            ctrl.step({"a": bad, "b": 0.0})
        with pytest.raises(SpecError, match=r"observation\['b'\]: expected a finite number"):
            ctrl.step({"a": np.array([1.0, 2.0]), "b": np.array([0.0, bad])})
    u = ctrl.step({"a": 1.0, "b": 0.0})
    assert math.isfinite(u["x"])


# ---------------------------------------------------------------------------- simulate


@pytest.mark.parametrize(
    ("period", "expected"),
    [
        ("2030-03-01:2030-03-02", "is outside the weather data, which covers 2021-01-01"),
        ("2021-13-01:2021-03-02", "--period: expected dates START:END"),
        ("2021-03-01", "--period: expected START:END"),
        ("2021-03-05:2021-03-02", "--period: the end '2021-03-02' is before the start"),
    ],
)
def test_a_bad_period(tmp_path, capsys, period, expected):
    out = tmp_path / "baseline.nc"
    args = ["simulate", "facade", "--controller", "baseline", "--out", str(out)]
    assert_user_error(capsys, tmp_path, [*args, "--period", period], "--period", expected)
    assert not out.exists()


# ---------------------------------------------------------------------------- failing models


def test_a_model_that_omits_its_objective_at_some_points(tmp_path, capsys):
    spec = write_spec(tmp_path, "omits", vectorized=False)
    out = tmp_path / "omits.nc"
    model = (tmp_path / "usermodel.py").read_bytes()
    assert main(["solve", str(spec), "--out", str(out), "--workers", "1", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "failed at a=2, b=0: ValueError: the model returned no value for outputs ['f']" in err
    assert "Traceback" not in err
    table = open_table(out)  # written before the exit status 1
    assert table.dataset["status"].values.tolist() == [[0, 0], [0, 0], [1, 1], [0, 0]]
    assert (tmp_path / "usermodel.py").read_bytes() == model


@pytest.mark.parametrize("declared", [True, False])
def test_a_model_failing_at_the_first_grid_point(tmp_path, capsys, declared):
    spec = write_spec(tmp_path, "first_fails", vectorized=False, outputs=declared)
    out = tmp_path / "first.nc"
    assert main(["solve", str(spec), "--out", str(out), "--workers", "1", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "failed at a=0, b=0: RuntimeError: no convergence at the first point" in err
    table = open_table(out)
    status = table.dataset["status"].values
    assert status[0, 0] == 1 and (status.ravel()[1:] == 0).all()


def test_retry_failed_keeps_the_models_own_error_text(tmp_path, capsys):
    spec = write_spec(tmp_path, "first_fails", vectorized=False)
    out, store = tmp_path / "first.nc", tmp_path / "first.sqlite"
    args = ["solve", str(spec), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(args) == 1
    capsys.readouterr()
    assert main([*args, "--retry-failed"]) == 1
    captured = capsys.readouterr()
    assert "7 from the store" in captured.out
    assert "failed at a=0, b=0: RuntimeError: no convergence at the first point" in captured.err
    with ResultStore(store, read_only=True) as db:
        [failure] = db.status()["first_failures"]
    assert failure["error"] == "RuntimeError: no convergence at the first point"
    assert open_table(out).failures()[0]["error"] == failure["error"]


def test_solve_exits_1_after_writing_the_table_and_json_is_strict(tmp_path, capsys):
    spec = write_spec(tmp_path, "omits", vectorized=False)
    out = tmp_path / "omits.nc"
    args = ["solve", str(spec), "--out", str(out), "--workers", "1", "--no-progress", "--json"]
    assert main(args) == 1
    text = capsys.readouterr().out

    def no_constants(name: str) -> None:
        raise AssertionError(f"not strict JSON: {name}")

    data = json.loads(text, parse_constant=no_constants)
    assert data["failed"] == 2 and data["table"] == str(out) and out.is_file()
    assert data["units"]["solve_seconds"] == "s" and data["units"]["objective_min"] == "W"
    assert data["units"]["a"] == "degC"
    # A query next to the failed points: no value, as null, with the units.
    assert main(["query", str(out), "a=2.5", "b=0", "--json"]) == 0
    answer = json.loads(capsys.readouterr().out, parse_constant=no_constants)
    assert answer["values"]["x"] is None and "x" in answer["holes"]
    assert answer["units"] == {"a": "degC", "b": "W m-2", "x": "", "f": "W", "g": "1"}


# ---------------------------------------------------------------------------- output files


def test_out_that_is_a_directory(tmp_path, capsys):
    spec = write_spec(tmp_path)
    folder = tmp_path / "tables"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    args = ["solve", str(spec), "--out", str(folder), "--no-progress"]
    assert_user_error(capsys, tmp_path, args, f"--out: '{folder}' is a directory")
    args = ["simulate", "facade", "--controller", "baseline", "--out", str(folder)]
    assert_user_error(capsys, tmp_path, args, f"--out: '{folder}' is a directory")


def test_version(capsys):
    from lookupmpc import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"lookupmpc {__version__}"


def test_init_refuses_to_overwrite_an_edited_spec(tmp_path, capsys):
    assert main(["init", "facade", str(tmp_path)]) == 0
    spec = tmp_path / "facade.toml"
    assert main(["init", "facade", str(tmp_path)]) == 0  # an unedited spec: same text
    capsys.readouterr()
    spec.write_text(spec.read_text().replace('name = "facade"', 'name = "my_facade"', 1))
    assert_user_error(
        capsys, tmp_path, ["init", "facade", str(tmp_path)], f"'{spec}'", "use --force"
    )
    assert main(["init", "facade", str(tmp_path), "--force"]) == 0
    assert 'name = "my_facade"' not in spec.read_text()


# ---------------------------------------------------------------------------- Ctrl-C


def _points(store: Path) -> int:
    if not store.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM points").fetchone()[0])
    except sqlite3.OperationalError:
        return 0


def test_ctrl_c_exits_130_and_the_store_keeps_the_finished_points(tmp_path):
    # 24 points of about 0.2 s each: the run is far from its end when the signal arrives
    spec = write_spec(tmp_path, "slow", vectorized=False, a_values=", ".join(map(str, range(12))))
    out, store = tmp_path / "slow.nc", tmp_path / "slow.sqlite"
    cmd = [str(LOOKUPMPC), "solve", str(spec), "--out", str(out), "--store", str(store)]
    cmd += ["--workers", "1", "--chunk-size", "1", "--no-progress"]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        # as from a terminal: a run started in the background of a shell (nohup, `&`) inherits
        # SIGINT ignored, and Python then never raises KeyboardInterrupt
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while _points(store) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr
    done = _points(store)
    assert 2 <= done < 24
    assert f"interrupted after {done} of 24 points; the store '{store}' keeps them" in stderr
    assert not out.exists()
    rerun = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"24 points, 24 ok, 0 failed, {done} from the store" in rerun.stdout
