"""CLI of the closed-loop studies, plots and the report, on the facade case."""

from __future__ import annotations

import json

import pytest

from lookupmpc.cli import main


@pytest.fixture(scope="module")
def facade_table(tmp_path_factory):
    out = tmp_path_factory.mktemp("facade") / "facade.nc"
    assert main(["solve", "facade", "--out", str(out), "--no-progress"]) == 0
    return out


def test_simulate_compare_and_report(facade_table, tmp_path, capsys):
    paths = []
    for c in ("baseline", "lookup", "mpc"):
        path = tmp_path / f"{c}.nc"
        args = ["simulate", "facade", "--controller", c, "--out", str(path)]
        args += ["--table", str(facade_table), "--period", "2021-03-01:2021-03-14"]
        assert main(args) == 0
        paths.append(str(path))
    capsys.readouterr()
    assert main(["compare", *paths, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["units"]["ener_tot"] == "kWh m-2"
    table = data["controllers"]
    assert set(table) == {"baseline", "lookup", "mpc"}
    assert table["mpc"]["ener_tot"] < table["lookup"]["ener_tot"] < table["baseline"]["ener_tot"]
    assert 0 < table["lookup"]["captured"] < 1
    assert main(["compare", *paths]) == 0
    text = capsys.readouterr().out
    assert "captured" in text and "[kWh/m²]" in text
    report = tmp_path / "report.html"
    assert main(["report", str(facade_table), *paths, "--out", str(report)]) == 0
    html = report.read_text()
    assert html.count("data:image/png;base64,") >= 3 and "2880" in html


def test_simulate_errors(facade_table, tmp_path, capsys):
    out = str(tmp_path / "x.nc")
    assert main(["simulate", "facade", "--controller", "lookup", "--out", out]) == 2
    assert "--table: a lookup table is needed" in capsys.readouterr().err
    assert main(["simulate", "facade", "--controller", "fuzzy", "--out", out]) == 2
    assert "--controller: expected one of" in capsys.readouterr().err
    args = ["simulate", "facade", "--controller", "baseline", "--out", out, "--period", "2021"]
    assert main(args) == 2
    assert "--period: expected START:END" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [
        [
            "lines",
            "u_shading",
            "--x",
            "temp_air",
            "--hue",
            "internal_gains",
            "--fix",
            "direct_solar=400",
            "--fix",
            "diffuse_solar=200",
        ],
        [
            "lines",
            "u_natvent",
            "--x",
            "temp_air",
            "--hue",
            "internal_gains",
            "--panels",
            "direct_solar=0,400,800",
            "--panels",
            "diffuse_solar=0,200",
        ],
        [
            "surface",
            "u_shading",
            "--x",
            "direct_solar",
            "--y",
            "diffuse_solar",
            "--fix",
            "temp_air=24",
            "--fix",
            "internal_gains=10",
            "--contours",
        ],
        ["scatter", "u_shading", "--x", "temp_air", "--color", "total_power"],
    ],
)
def test_plot_commands_write_images(facade_table, tmp_path, capsys, args):
    out = tmp_path / "plot.png"
    kind, var, *rest = args
    assert main(["plot", kind, str(facade_table), var, *rest, "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 10_000


def test_plot_errors_are_one_line(facade_table, tmp_path, capsys):
    args = ["plot", "lines", str(facade_table), "u_shading", "--x", "nothing"]
    assert main([*args, "--out", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "nothing" in err and len(err.splitlines()) == 1
    args = ["plot", "lines", str(facade_table), "u_shading", "--x", "temp_air"]
    assert main([*args, "--out", str(tmp_path / "p.gif")]) == 2
    assert "expected a .png, .svg or .pdf" in capsys.readouterr().err


def test_grid_spacing_study_json(capsys):
    assert main(["study", "facade-grid-spacing", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["spacing"] for r in rows] == [400.0, 200.0, 100.0]
    for r in rows:
        assert {"spacing", "points", "solve_seconds", "savings", "captured"} <= set(r)
        assert 0 < r["captured"] <= 1 and 0 < r["savings"] < 1
    assert [r["points"] for r in rows] == [16 * 3 * 3 * 5, 16 * 4 * 4 * 5, 16 * 7 * 7 * 5]


def test_study_options_a_study_does_not_take_are_errors(capsys):
    from lookupmpc.cli import main

    assert main(["study", "cogen", "--controllers", "lookup"]) == 2
    err = capsys.readouterr().err
    assert "--controllers: the study 'cogen' does not take it; it takes" in err
    assert main(["study", "slab-summer", "--controllers", "lookup,mpc9"]) == 2
    assert "controllers: unknown ['mpc9']; expected some of" in capsys.readouterr().err
    assert main(["study", "slab-summer", "--controllers", " , "]) == 2
    assert "--controllers: expected names separated by commas" in capsys.readouterr().err
