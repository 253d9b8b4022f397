"""The HTTP control API (lookupmpc.web): numbers, flags, errors, limits, no NaN, no 5xx.

The table is analytic: every variable is linear (or bilinear) in the conditions, so
multilinear interpolation must reproduce it exactly away from the one failed grid point.
"""

from __future__ import annotations

import datetime
import json
import math
import subprocess
import sys
import types
import warnings
from typing import Any

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lookupmpc import LookupTable
from lookupmpc.cli import main
from lookupmpc.web import Limits, create_app

with warnings.catch_warnings():
    # Starlette 1.x deprecates httpx in its TestClient in favour of httpx2 (not installed);
    # the warning is raised on import only and says nothing about this code.
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

A = np.arange(5.0)
B = np.array([0.0, 10.0, 20.0, 30.0])
C = np.array([-1.0, 0.0, 1.0])
HOLE = (4, 3, 2)  # a = 4, b = 30, c = 1 failed


def u_of(a: Any, b: Any, c: Any) -> Any:
    return 0.1 + 0.1 * np.asarray(a) + 0.01 * np.asarray(b) + 0.05 * np.asarray(c)


def v_of(a: Any, b: Any, c: Any) -> Any:
    return 0.5 - 0.05 * np.asarray(a) + 0.1 * np.asarray(c) + 0 * np.asarray(b)


def f_of(a: Any, b: Any, c: Any) -> Any:
    return np.asarray(a) + 2 * np.asarray(b) - np.asarray(c)


def g_of(a: Any, b: Any, c: Any) -> Any:
    return np.asarray(a) * np.asarray(b) + 0 * np.asarray(c)


EXACT = {"u": u_of, "v": v_of, "f": f_of, "g": g_of}


def linear_table(parametrization: str | None = None) -> LookupTable:
    """A 5 x 4 x 3 table of linear/bilinear variables with one failed point (HOLE)."""
    grid = np.meshgrid(A, B, C, indexing="ij")
    data = {k: np.asarray(fn(*grid), dtype=float) for k, fn in EXACT.items()}
    status = np.zeros(grid[0].shape, dtype=np.int8)
    status[HOLE] = 1
    for arr in data.values():
        arr[HOLE] = np.nan
    head: dict[str, Any] = {"name": "lin", "objective": "f", "outputs": ["g"]}
    if parametrization:
        head["parametrization"] = parametrization
    spec = {
        "problem": head,
        "controls": [
            {"name": "u", "lower": 0.0, "upper": 1.0, "units": "1"},
            {"name": "v", "lower": 0.0, "upper": 1.0, "units": "1"},
        ],
    }
    return LookupTable.from_arrays(
        {"a": A, "b": B, "c": C},
        data,
        controls=["u", "v"],
        objective="f",
        outputs=["g"],
        status=status,
        units={"a": "degC", "b": "W m-2", "c": "1", "u": "1", "v": "1", "f": "W", "g": "W m-2"},
        long_names={
            "a": "Ambient temperature",
            "b": "Solar irradiance",
            "c": "Load index",
            "u": "Shading fraction",
            "v": "Ventilation fraction",
        },
        attrs={"spec": spec},
    )


WEATHER_AXES = {
    "day1_max": np.array([10.0, 15.0, 20.0, 25.0, 30.0]),
    "day1_range": np.array([4.0, 9.0, 14.0]),
    "day2_max": np.array([10.0, 15.0, 20.0, 25.0, 30.0]),
    "day2_range": np.array([4.0, 9.0, 14.0]),
}


def charge_of(day1_max: Any, day1_range: Any, day2_max: Any, day2_range: Any) -> Any:
    return (
        0.02 * np.asarray(day1_max)
        + 0.01 * np.asarray(day2_max)
        - 0.005 * (np.asarray(day1_range) + np.asarray(day2_range))
    )


def weather_table() -> LookupTable:
    """A table over the two-day weather parametrization of lookupmpc.parametrize."""
    grid = np.meshgrid(*WEATHER_AXES.values(), indexing="ij")
    charge = charge_of(*grid)
    spec = {
        "problem": {
            "name": "weather",
            "objective": "cost",
            "parametrization": "lookupmpc.parametrize:san_francisco",
        },
        "conditions": [{"name": n, "units": "degC"} for n in WEATHER_AXES],
        "controls": [{"name": "charge", "lower": 0.0, "upper": 1.0, "units": "1"}],
    }
    return LookupTable.from_arrays(
        WEATHER_AXES,
        {"charge": charge, "cost": 1 - charge},
        controls=["charge"],
        objective="cost",
        units={**{n: "degC" for n in WEATHER_AXES}, "charge": "1", "cost": "1"},
        attrs={"spec": spec},
    )


def two_day_forecast() -> dict[str, list[Any]]:
    """48 hourly temperatures: day 1 between 10 and 20 °C, day 2 two degrees warmer."""
    time = pd.date_range("2021-07-01", periods=48, freq="h")
    hours = np.arange(48)
    temp = 15 + 5 * np.sin(2 * np.pi * (hours - 9) / 24) + 2.0 * (hours >= 24)
    return {"time": [t.isoformat() for t in time], "temp_air": temp.round(6).tolist()}


KPIS = {"heating": "heating_power", "cooling": "cooling_power", "lighting": "lighting_power"}


def results_pair() -> dict[str, xr.Dataset]:
    """Two closed-loop results of the layout of lookupmpc.simulate.simulate."""
    time = pd.date_range("2021-03-01", periods=48, freq="h")
    hours = np.arange(48)
    out = {}
    for name, k in (("baseline", 1.5), ("lookup", 1.0)):
        temp = 10 + 5 * np.sin(2 * np.pi * hours / 24)
        heating = k * np.maximum(0, 12 - temp)
        heating[5] = np.nan  # a missing hour must come back as null
        ds = xr.Dataset(
            {
                "temp_air": ("time", temp, {"units": "degC", "long_name": "Ambient"}),
                "heating_power": ("time", heating, {"units": "W m-2", "long_name": "heating"}),
                "cooling_power": ("time", k * np.maximum(0, temp - 12), {"units": "W m-2"}),
                "lighting_power": ("time", np.full(48, k), {"units": "W m-2"}),
            },
            coords={"time": time},
            attrs={"controller": name, "kpis": json.dumps(KPIS)},
        )
        out[name] = ds
    return out


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app({"lin": linear_table()}, results_pair()))


def post(client: TestClient, conditions: Any, **extra: Any) -> Any:
    return client.post("/api/tables/lin/control", json={"conditions": conditions, **extra})


def strict_json(text: str) -> Any:
    """Parse JSON, failing on NaN/Infinity (which json.loads would accept)."""

    def bad(token: str) -> Any:
        raise AssertionError(f"non-finite number {token} in a response")

    return json.loads(text, parse_constant=bad)


# ---------------------------------------------------------------------------- basics
def test_healthz_and_table_list(client: TestClient) -> None:
    assert client.get("/healthz").json()["status"] == "ok"
    assert client.get("/api/tables").json() == {"tables": ["lin"]}


def test_table_info_has_grid_units_bounds_and_statistics(client: TestClient) -> None:
    info = client.get("/api/tables/lin").json()
    conds = {c["name"]: c for c in info["conditions"]}
    assert list(conds) == ["a", "b", "c"]
    assert conds["b"]["values"] == B.tolist()
    assert conds["a"]["units"] == "degC"
    assert conds["a"]["long_name"] == "Ambient temperature"
    controls = {u["name"]: u for u in info["controls"]}
    assert controls["u"]["lower"] == 0.0 and controls["u"]["upper"] == 1.0
    assert controls["v"]["units"] == "1"
    assert info["objective"] == {"name": "f", "units": "W", "long_name": "f"}
    assert [o["name"] for o in info["outputs"]] == ["g"]
    assert info["summary"]["points"] == 60
    assert info["summary"]["failed"] == 1
    assert info["failures"] == [{"a": 4.0, "b": 30.0, "c": 1.0}]
    assert info["parametrization"] is None
    assert client.get("/api/tables/nope").status_code == 404


# ---------------------------------------------------------------------------- control
def test_single_control_is_the_exact_interpolation(client: TestClient) -> None:
    obs = {"a": 1.5, "b": 12.0, "c": 0.25}
    body = post(client, obs).json()
    assert body["batch"] is False
    for var, fn in EXACT.items():
        assert body["values"][var] == pytest.approx(float(fn(**obs)), abs=1e-12)
    assert body["controls"]["u"]["value"] == body["values"]["u"]
    assert body["controls"]["u"]["units"] == "1"
    assert body["controls"]["v"]["lower"] == 0.0
    assert body["units"]["f"] == "W"
    assert body["any_clipped"] is False and body["any_hole"] is False
    assert body["warnings"] == []


def test_control_equals_lookupmpc_query(tmp_path: Any, capsys: Any) -> None:
    path = linear_table().to_netcdf(tmp_path / "lin.nc")
    api = TestClient(create_app([path]))
    assert api.get("/api/tables/lin").json()["path"] == "lin.nc"  # no server paths
    for obs in ({"a": 0.3, "b": 27.0, "c": -0.6}, {"a": 7.0, "b": 5.0, "c": 0.0}):
        assert main(["query", str(path), *(f"{k}={v}" for k, v in obs.items()), "--json"]) == 0
        cli = json.loads(capsys.readouterr().out)
        body = api.post("/api/tables/lin/control", json={"conditions": obs}).json()
        assert body["values"] == cli["values"]
        assert [d for d, flag in body["clipped"].items() if flag] == cli["clipped"]
        assert [v for v, flag in body["holes"].items() if flag] == cli["holes"]


@pytest.mark.parametrize("policy", ["clip", "nan"])
def test_control_equals_lookuptable_interpolate(client: TestClient, policy: str) -> None:
    """The API's kernel call must give LookupTable.interpolate's numbers and flags exactly."""
    rng = np.random.default_rng(7)
    conds = {
        "a": rng.uniform(-1.0, 5.0, 300),
        "b": rng.uniform(-5.0, 35.0, 300),
        "c": rng.uniform(-1.2, 1.2, 300),
    }
    ref = linear_table().interpolate(conds, out_of_range=policy)  # type: ignore[arg-type]
    body = strict_json(
        post(client, {k: v.tolist() for k, v in conds.items()}, out_of_range=policy).text
    )
    for var, values in ref.values.items():
        expected = [None if math.isnan(x) else x for x in values.tolist()]
        assert body["values"][var] == expected
        assert body["holes"][var] == ref.holes[var].tolist()
    for d, flags in ref.clipped.items():
        assert body["clipped"][d] == flags.tolist()
    for i in range(0, 300, 37):  # single observations take the kernel's one-point path
        one = {k: float(v[i]) for k, v in conds.items()}
        single = strict_json(post(client, one, out_of_range=policy).text)
        for var, values in ref.values.items():
            x = float(values[i])
            assert single["values"][var] == (None if math.isnan(x) else x)


def test_batch_equals_single_queries_and_broadcasts_numbers(client: TestClient) -> None:
    a = [0.0, 1.5, 3.2, 9.0]
    c = [-1.0, 0.5, 0.0, 0.9]
    batch = post(client, {"a": a, "b": 12.0, "c": c}).json()
    assert batch["batch"] is True and batch["n"] == 4
    assert batch["conditions"]["b"] == [12.0] * 4
    for i in range(4):
        single = post(client, {"a": a[i], "b": 12.0, "c": c[i]}).json()
        for var in EXACT:
            assert batch["values"][var][i] == single["values"][var]
        assert batch["clipped"]["a"][i] == single["clipped"]["a"]
    assert batch["clipped"]["a"] == [False, False, False, True]
    assert batch["any_clipped"] == [False, False, False, True]
    assert batch["warnings"] == ["a: 1 of 4 observations outside the grid [0, 4] degC"]


def test_outside_the_grid_is_clipped_and_said(client: TestClient) -> None:
    body = post(client, {"a": -3.0, "b": 45.0, "c": 0.0}).json()
    assert body["clipped"] == {"a": True, "b": True, "c": False}
    assert body["values"]["u"] == pytest.approx(float(u_of(0.0, 30.0, 0.0)))
    assert any("b = 45 W m-2 is outside the grid [0, 30] W m-2" in w for w in body["warnings"])
    nan = post(client, {"a": -3.0, "b": 10.0, "c": 0.0}, out_of_range="nan")
    assert nan.status_code == 200
    body = strict_json(nan.text)
    assert body["values"]["u"] is None and body["clipped"]["a"] is True
    assert body["warnings"] == [
        "a = -3 degC is outside the grid [0, 4] degC; no value (out_of_range 'nan')"
    ]
    raised = post(client, {"a": -3.0, "b": 10.0, "c": 0.0}, out_of_range="raise")
    assert raised.status_code == 422
    assert raised.json()["detail"][0]["loc"][:2] == ["body", "conditions"]


def test_a_failed_grid_point_gives_null_and_a_hole_flag(client: TestClient) -> None:
    near = post(client, {"a": 3.5, "b": 25.0, "c": 0.5})
    assert "NaN" not in near.text
    body = strict_json(near.text)
    assert body["values"] == {"u": None, "v": None, "f": None, "g": None}
    assert body["controls"]["u"]["hole"] is True and body["any_hole"] is True
    assert any("failed grid point" in w for w in body["warnings"])
    # One cell away the hole has no weight: exact values again.
    far = post(client, {"a": 2.5, "b": 25.0, "c": 0.5}).json()
    assert far["values"]["u"] == pytest.approx(float(u_of(2.5, 25.0, 0.5)))
    assert far["any_hole"] is False
    batch = strict_json(post(client, {"a": [3.5, 2.5], "b": 25.0, "c": 0.5}).text)
    assert batch["values"]["u"][0] is None and batch["holes"]["u"] == [True, False]


@pytest.mark.parametrize(
    ("body", "loc_part"),
    [
        ({"conditions": {"a": 1, "b": 1, "zz": 1}}, "zz"),
        ({"conditions": {"a": 1, "b": 1}}, "conditions"),
        ({"conditions": {"a": "warm", "b": 1, "c": 0}}, "a"),
        ({"conditions": {"a": True, "b": 1, "c": 0}}, "a"),
        ({"conditions": {"a": [1, 2], "b": [1, 2, 3], "c": 0}}, "conditions"),
        ({"conditions": {"a": 1, "b": 1, "c": 0}, "out_of_range": "wrap"}, "out_of_range"),
        ({"conditions": {"a": 1, "b": 1, "c": 0}, "extra": 1}, "extra"),
        ({"observations": {}}, "conditions"),
    ],
)
def test_bad_bodies_get_422_naming_the_field(client: TestClient, body: Any, loc_part: str) -> None:
    r = client.post("/api/tables/lin/control", json=body)
    assert r.status_code == 422
    locs = [e["loc"] for e in r.json()["detail"]]
    assert any(loc_part in loc for loc in locs), locs


def test_non_finite_and_malformed_json_get_422(client: TestClient) -> None:
    for raw in (b'{"conditions": {"a": NaN, "b": 1, "c": 0}}', b'{"conditions": {"a": 1e999,'):
        r = client.post(
            "/api/tables/lin/control", content=raw, headers={"content-type": "application/json"}
        )
        assert r.status_code == 422
        strict_json(r.text)


def test_body_and_batch_limits() -> None:
    small = TestClient(create_app({"lin": linear_table()}, limits=Limits(max_body_bytes=300)))
    big = {"conditions": {"a": [1.0] * 100, "b": 1.0, "c": 0.0}}
    r = small.post("/api/tables/lin/control", json=big)
    assert r.status_code == 413
    assert r.json()["detail"][0]["loc"] == ["body"]

    def chunks() -> Any:  # no Content-Length: the limit counts streamed bytes
        yield json.dumps(big).encode()

    r = small.post(
        "/api/tables/lin/control", content=chunks(), headers={"content-type": "application/json"}
    )
    assert r.status_code == 413
    ok = small.post("/api/tables/lin/control", json={"conditions": {"a": 1, "b": 1, "c": 0}})
    assert ok.status_code == 200
    few = TestClient(create_app({"lin": linear_table()}, limits=Limits(max_batch=3)))
    r = few.post("/api/tables/lin/control", json={"conditions": {"a": [1.0] * 4, "b": 1, "c": 0}})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "conditions", "a"]
    assert "at most 3" in r.json()["detail"][0]["msg"]


def test_the_largest_batch_fits_the_default_body_limit(client: TestClient) -> None:
    n = Limits().max_batch
    rng = np.random.default_rng(3)
    conds = {"a": rng.uniform(0, 4, n), "b": rng.uniform(0, 30, n), "c": rng.uniform(-1, 1, n)}
    r = post(client, {k: v.tolist() for k, v in conds.items()})
    assert r.status_code == 200
    assert len(r.json()["values"]["u"]) == n


def test_read_only(client: TestClient) -> None:
    assert client.put("/api/tables/lin/control", json={}).status_code == 405
    assert client.delete("/api/tables/lin").status_code == 405


# ---------------------------------------------------------------------------- slice
def test_slice_is_the_table_along_x_per_hue(client: TestClient) -> None:
    r = client.get(
        "/api/tables/lin/slice", params={"var": "u", "x": "a", "hue": "b", "fix": "c:0.3"}
    )
    data = r.json()
    assert data["x"]["values"] == A.tolist() and data["x"]["units"] == "degC"
    assert data["hue"]["values"] == B.tolist()
    assert data["fixed"] == {"c": 0.3}
    assert data["var"]["lower"] == 0.0 and data["var"]["upper"] == 1.0
    (panel,) = data["panels"]
    assert [s["hue"] for s in panel["series"]] == B.tolist()
    for s in panel["series"]:
        exact = u_of(A, s["hue"], 0.3).tolist()
        if s["hue"] == 30.0:  # c = 0.3 gives the failed point (a=4, b=30, c=1) weight
            assert s["y"][4] is None and s["holes"] == [False] * 4 + [True]
            s["y"], exact = s["y"][:4], exact[:4]
        assert s["y"] == pytest.approx(exact)


def test_slice_defaults_panels_clipping_and_holes(client: TestClient) -> None:
    data = client.get("/api/tables/lin/slice", params={"var": "g", "x": "b"}).json()
    assert data["hue"] is None
    assert data["fixed"] == {"a": 2.0, "c": 0.0}  # the middle grid values
    data = client.get(
        "/api/tables/lin/slice",
        params={"var": "f", "x": "a", "panel": ["c", "b:0,30"], "fix": []},
    ).json()
    assert [p["fixed"] for p in data["panels"]] == [
        {"c": c, "b": b} for c in C.tolist() for b in (0.0, 30.0)
    ]
    last = data["panels"][-1]["series"][0]  # c = 1, b = 30: the failed point at a = 4
    assert last["y"][:4] == pytest.approx(f_of(A[:4], 30.0, 1.0).tolist())
    assert last["y"][4] is None and last["holes"] == [False] * 4 + [True]
    clip = client.get("/api/tables/lin/slice", params={"var": "v", "x": "a", "fix": "c:7"}).json()
    assert clip["clipped"] == ["c"]
    assert clip["panels"][0]["series"][0]["y"] == pytest.approx(v_of(A, 0, 1.0).tolist())


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"var": "nope", "x": "a"}, "var"),
        ({"var": "u", "x": "nope"}, "x"),
        ({"var": "u", "x": "a", "hue": "a"}, "hue"),
        ({"var": "u", "x": "a", "fix": "a:1"}, "fix"),
        ({"var": "u", "x": "a", "fix": "c"}, "fix"),
        ({"var": "u", "x": "a", "fix": "c:warm"}, "fix"),
        ({"var": "u", "x": "a", "panel": ["b", "c", "b"]}, "panel"),
        ({"var": "u"}, "x"),
    ],
)
def test_bad_slices_get_422_naming_the_parameter(
    client: TestClient, params: Any, field: str
) -> None:
    r = client.get("/api/tables/lin/slice", params=params)
    assert r.status_code == 422
    assert any(field in e["loc"] for e in r.json()["detail"])


# ---------------------------------------------------------------------------- forecast
FORECAST = {"time": ["2021-07-01T00:00", "2021-07-01T01:00"], "t_out": [10.0, 14.0]}


def test_forecast_without_parametrization_is_404(client: TestClient) -> None:
    r = client.post("/api/tables/lin/forecast", json={"forecast": FORECAST})
    assert r.status_code == 404
    assert "no parametrization" in r.json()["detail"][0]["msg"]


def test_forecast_goes_through_the_parametrize_module(monkeypatch: Any) -> None:
    seen: dict[str, Any] = {}

    def conditions_from_forecast(spec: Any, frame: pd.DataFrame) -> dict[str, float]:
        seen["spec"], seen["frame"] = spec, frame
        return {"a": float(frame["t_out"].max()) / 7, "b": 20.0, "c": float("nan")}

    fake = types.ModuleType("lookupmpc.parametrize")
    fake.conditions_from_forecast = conditions_from_forecast  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "lookupmpc.parametrize", fake)
    api = TestClient(create_app({"p": linear_table("analytic:quadratic")}))
    r = api.post("/api/tables/p/forecast", json={"forecast": FORECAST})
    assert r.status_code == 200
    assert strict_json(r.text)["conditions"] == {"a": 2.0, "b": 20.0, "c": None}
    assert seen["spec"]["problem"]["parametrization"] == "analytic:quadratic"
    assert list(seen["frame"].index) == list(pd.to_datetime(FORECAST["time"]))
    bad_time = api.post(
        "/api/tables/p/forecast", json={"forecast": {**FORECAST, "time": ["x", "y"]}}
    )
    assert bad_time.status_code == 422 and bad_time.json()["detail"][0]["loc"][-1] == "time"
    ragged = api.post("/api/tables/p/forecast", json={"forecast": {**FORECAST, "t_out": [1.0]}})
    assert ragged.status_code == 422


def test_forecast_through_the_real_weather_parametrization() -> None:
    from lookupmpc.parametrize import conditions_from_forecast

    table = weather_table()
    api = TestClient(create_app({"weather": table}))
    info = api.get("/api/tables/weather").json()
    assert info["parametrization"] == "lookupmpc.parametrize:san_francisco"
    forecast = two_day_forecast()
    r = api.post("/api/tables/weather/forecast", json={"forecast": forecast})
    assert r.status_code == 200, r.text
    conditions = r.json()["conditions"]
    frame = pd.DataFrame({"temp_air": forecast["temp_air"]}, index=pd.to_datetime(forecast["time"]))
    assert conditions == pytest.approx(conditions_from_forecast(table.spec, frame))
    assert conditions["day2_max"] == pytest.approx(conditions["day1_max"] + 2, abs=0.01)
    ctrl = api.post("/api/tables/weather/control", json={"conditions": conditions}).json()
    assert ctrl["values"]["charge"] == pytest.approx(float(charge_of(**conditions)))
    short = {k: v[:12] for k, v in forecast.items()}  # does not cover the two-day horizon
    r = api.post("/api/tables/weather/forecast", json={"forecast": short})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "forecast"]


@pytest.mark.parametrize("module", [None, types.ModuleType("lookupmpc.parametrize")])
def test_forecast_without_the_parametrize_function_is_501(monkeypatch: Any, module: Any) -> None:
    # None in sys.modules makes the import fail; an empty module lacks the function.
    monkeypatch.setitem(sys.modules, "lookupmpc.parametrize", module)
    api = TestClient(create_app({"p": linear_table("analytic:quadratic")}))
    r = api.post("/api/tables/p/forecast", json={"forecast": FORECAST})
    assert r.status_code == 501
    assert "conditions_from_forecast" in r.json()["detail"][0]["msg"]


# ---------------------------------------------------------------------------- results
def test_results_series_and_energy(client: TestClient) -> None:
    from lookupmpc.plotting import energy_by_end_use

    listing = client.get("/api/results").json()["results"]
    assert [r["name"] for r in listing] == ["baseline", "lookup"]
    assert listing[0]["n"] == 48 and listing[0]["start"] == "2021-03-01T00:00"
    r = client.get(
        "/api/results/lookup/series",
        params={"var": ["heating_power", "temp_air"], "start": "2021-03-02"},
    )
    data = strict_json(r.text)
    assert len(data["time"]) == 24 and data["time"][0] == "2021-03-02T00:00"
    expected = results_pair()["lookup"].sel(time=slice("2021-03-02", None))
    assert data["series"]["temp_air"] == pytest.approx(expected["temp_air"].values.tolist())
    full = strict_json(
        client.get("/api/results/lookup/series", params={"var": "heating_power"}).text
    )
    assert full["series"]["heating_power"][5] is None
    assert client.get("/api/results/lookup/series", params={"var": "nope"}).status_code == 422
    assert client.get("/api/results/nope/series", params={"var": "temp_air"}).status_code == 404
    energy = client.get("/api/results-energy").json()
    frame = energy_by_end_use(results_pair())
    assert energy["controllers"] == ["baseline", "lookup"]
    assert energy["end_uses"] == list(KPIS.values())
    for ctrl in energy["controllers"]:
        for use in energy["end_uses"]:
            assert energy["values"][ctrl][use] == pytest.approx(frame.loc[ctrl, use])


# ---------------------------------------------------------------------------- offline, lazy
def test_docs_and_console_load_nothing_from_outside(client: TestClient) -> None:
    import re

    for page in ("/docs", "/"):
        r = client.get(page)
        assert r.status_code == 200
        refs = re.findall(r'(?:src|href)="([^"]+)"', r.text)
        assert refs, page
        assert all(ref.startswith(("/", "#", "data:")) for ref in refs), refs
        assert "connect-src 'self'" in r.headers["content-security-policy"]
    for asset in ("/static/console.js", "/static/plot.js", "/static/console.css"):
        r = client.get(asset)
        assert r.status_code == 200
        assert "https://" not in r.text and "//cdn" not in r.text
    assert client.get("/static/vendor/swagger-ui/LICENSE").status_code == 200
    assert client.get("/openapi.json").json()["paths"]["/api/tables/{name}/control"]


def test_import_lookupmpc_does_not_import_the_web_stack() -> None:
    code = (
        "import sys, lookupmpc, lookupmpc.web, lookupmpc.cli;"
        "bad = [m for m in ('fastapi', 'uvicorn', 'starlette') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_lookupmpc_serve_answers_for_a_solved_facade_table(tmp_path: Any, capsys: Any) -> None:
    """The real command on a real solved table: its answers are query's and the controller's."""
    import socket
    import time
    import urllib.request

    import lookupmpc
    from lookupmpc.cases import facade

    table = lookupmpc.solve(facade.problem())
    path = table.to_netcdf(tmp_path / "facade.nc")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    cmd = [sys.executable, "-m", "lookupmpc.cli", "serve", str(path), "--port", str(port)]
    log = tmp_path / "serve.log"
    with log.open("wb") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"{base}/healthz", timeout=2) as r:
                    assert json.load(r)["status"] == "ok"
                break
            except OSError:
                assert proc.poll() is None, log.read_text()
                assert time.monotonic() < deadline, "lookupmpc serve did not start in 60 s"
                time.sleep(0.2)
        obs = {
            "temp_air": 17.3,
            "direct_solar": 310.0,
            "diffuse_solar": 95.0,
            "internal_gains": 9.0,
        }
        req = urllib.request.Request(
            f"{base}/api/tables/facade/control",
            data=json.dumps({"conditions": obs}).encode(),
            headers={"content-type": "application/json"},
        )
        with urllib.request.urlopen(req, timeout=10) as r:
            body = strict_json(r.read().decode())
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert main(["query", str(path), *(f"{k}={v}" for k, v in obs.items()), "--json"]) == 0
    assert body["values"] == json.loads(capsys.readouterr().out)["values"]
    step = lookupmpc.LookupController(lookupmpc.open_table(path)).step(obs)
    assert {u: c["value"] for u, c in body["controls"].items()} == step
    assert 0.0 <= body["controls"]["u_shading"]["value"] <= 1.0
    assert body["controls"]["u_shading"]["units"] == "1"


def test_serve_rejects_a_missing_table_in_one_line(tmp_path: Any, capsys: Any) -> None:
    assert main(["serve", str(tmp_path / "missing.nc"), "--port", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such file" in err[0]


# ---------------------------------------------------------------------------- property
NAMES = st.sampled_from(["a", "b", "c", "conditions", "zz", "", "time", "t_out", "out_of_range"])
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=8),
)
JSON = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.dictionaries(st.one_of(NAMES, st.text(max_size=5)), inner, max_size=5),
    ),
    max_leaves=25,
)
BODIES = st.one_of(
    JSON,
    st.fixed_dictionaries({"conditions": JSON}),
    st.fixed_dictionaries(
        {"conditions": st.dictionaries(NAMES, st.one_of(SCALARS, st.lists(SCALARS, max_size=4)))},
        optional={"out_of_range": st.sampled_from(["clip", "nan", "raise", "x"])},
    ),
    st.fixed_dictionaries({"forecast": st.dictionaries(NAMES, st.lists(SCALARS, max_size=4))}),
)


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    body=BODIES, path=st.sampled_from(["control", "forecast"]), table=st.sampled_from(["lin", "p"])
)
def test_random_bodies_never_give_5xx_or_nan(body: Any, path: str, table: str) -> None:
    r = PROPERTY_CLIENT.post(f"/api/tables/{table}/{path}", json=body)
    assert r.status_code < 500, (r.status_code, r.text)
    strict_json(r.text)


@settings(max_examples=100, deadline=None)
@given(
    params=st.dictionaries(
        st.sampled_from(["var", "x", "hue", "fix", "panel"]),
        st.one_of(
            st.sampled_from(["a", "b", "c", "u", "f", "g", "a:1", "c:-0.5", "b:0,10", "zz:1"]),
            st.text(max_size=10),
            st.lists(st.sampled_from(["a", "b:1", "c:nan", "c:1e400", "b:", ":"]), max_size=3),
        ),
        max_size=5,
    )
)
def test_random_slice_queries_never_give_5xx_or_nan(params: Any) -> None:
    r = PROPERTY_CLIENT.get("/api/tables/lin/slice", params=params)
    assert r.status_code < 500, (r.status_code, r.text)
    strict_json(r.text)


@settings(max_examples=60, deadline=None)
@given(
    start=st.datetimes(
        min_value=datetime.datetime(1990, 1, 1), max_value=datetime.datetime(2100, 1, 1)
    ),
    step_minutes=st.sampled_from([-60, 1, 30, 60, 61, 180, 1440]),
    temps=st.lists(
        st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=1, max_size=80
    ),
    extra=st.booleans(),
)
def test_random_forecasts_never_give_5xx_or_nan(
    start: Any, step_minutes: int, temps: list[float], extra: bool
) -> None:
    times = pd.date_range(start, periods=len(temps), freq=pd.Timedelta(minutes=step_minutes))
    forecast: dict[str, Any] = {"time": [t.isoformat() for t in times], "temp_air": temps}
    if extra:
        forecast["rel_humidity"] = [50.0] * len(temps)
    r = PROPERTY_CLIENT.post("/api/tables/weather/forecast", json={"forecast": forecast})
    assert r.status_code in (200, 422), (r.status_code, r.text)
    body = strict_json(r.text)
    if r.status_code == 200:
        assert set(body["conditions"]) == set(WEATHER_AXES)


PROPERTY_CLIENT = TestClient(
    create_app(
        {"lin": linear_table(), "p": linear_table("analytic:quadratic"), "weather": weather_table()}
    )
)


def test_finite_everywhere_on_the_grid(client: TestClient) -> None:
    """Every grid node away from the hole is exact; NaN never leaks at any node."""
    grid = np.meshgrid(A, B, C, indexing="ij")
    conds = {
        "a": grid[0].ravel().tolist(),
        "b": grid[1].ravel().tolist(),
        "c": grid[2].ravel().tolist(),
    }
    body = strict_json(post(client, conds).text)
    u = body["values"]["u"]
    for i, value in enumerate(u):
        point = (conds["a"][i], conds["b"][i], conds["c"][i])
        if point == (4.0, 30.0, 1.0):
            assert value is None
        else:
            assert math.isclose(value, float(u_of(*point)), abs_tol=1e-12)


def test_negative_zero_is_answered_as_zero():
    from lookupmpc.web.core import _floats, clean

    assert str(clean({"x": -0.0})["x"]) == "0.0"
    assert str(_floats(np.float64(-0.0))) == "0.0"
    assert [str(v) for v in _floats(np.array([-0.0, 1.0]))] == ["0.0", "1.0"]
