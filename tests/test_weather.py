"""Tests of lookupmpc.weather: EPW reading conventions and irradiance on a surface."""

from __future__ import annotations

import gzip
import sys
from datetime import timedelta, timezone
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("pvlib")

from lookupmpc.weather import (
    WEATHER_COLUMNS,
    Weather,
    bundled_weather,
    facade_disturbances,
    glazing_transmitted,
    read_epw,
    solar_on_surface,
    sun_position,
)

DATA = Path(__file__).parent / "data"
SF_3DAYS = DATA / "USA_CA_San.Francisco.Intl.AP.724940_TMY3_3days.epw"
PST = timezone(timedelta(hours=-8))

# EPW field positions (0-based) in a data row.
TEMP_AIR_FIELD = 6
DNI_FIELD = 14


@pytest.fixture(scope="module")
def sf() -> Weather:
    return read_epw("san_francisco")


@pytest.fixture(scope="module")
def sf_window(sf: Weather) -> pd.DataFrame:
    return solar_on_surface(sf, surface_tilt=90, surface_azimuth=180)


def _edit_rows(source: Path, target: Path, edits: dict[int, dict[int, str]]) -> Path:
    """Copy an EPW file, replacing fields: edits = {data row: {field: text}}."""
    lines = source.read_text().splitlines()
    header, rows = lines[:8], lines[8:]
    for row, fields in edits.items():
        parts = rows[row].split(",")
        for field, text in fields.items():
            parts[field] = text
        rows[row] = ",".join(parts)
    target.write_text("\n".join([*header, *rows]) + "\n")
    return target


# ----------------------------------------------------------------------------- reading


def test_read_trimmed_file() -> None:
    weather = read_epw(SF_3DAYS)
    data = weather.data
    assert len(weather) == 72
    assert tuple(data.columns) == WEATHER_COLUMNS
    for name in ("temp_air", "temp_dew", "relative_humidity", "ghi", "dni", "dhi"):
        assert name in data.columns
    assert {"wind_speed", "wind_direction"} <= set(data.columns)
    index = weather.index
    assert index.tz is not None
    assert index[0].utcoffset() == timedelta(hours=-8)
    # EPW hour 1 (00:00-01:00) is labelled by its start, on the default year 2021.
    assert index[0] == pd.Timestamp(2021, 1, 1, 0, tz=PST)
    # EPW hour 24 of 3 January stays on 3 January (23:00), no rollover.
    assert index[-1] == pd.Timestamp(2021, 1, 3, 23, tz=PST)
    assert index.freqstr == "h"
    assert (weather.midpoints - index == pd.Timedelta(minutes=30)).all()
    assert (weather.source_year == 1999).all()
    assert data["temp_air"].iloc[0] == pytest.approx(7.2)
    assert data["relative_humidity"].iloc[0] == pytest.approx(90.0)
    assert not data.isna().to_numpy().any()
    assert not weather.filled.to_numpy().any()

    loc = weather.location
    assert loc.name == "San Francisco Intl Ap"
    assert (loc.latitude, loc.longitude, loc.altitude) == (37.62, -122.40, 2.0)
    assert loc.tz_offset == -8.0
    assert loc.tz == PST
    assert loc.station_id == "724940"


def test_read_gzip_and_year(tmp_path: Path) -> None:
    packed = tmp_path / "sf.epw.gz"
    packed.write_bytes(gzip.compress(SF_3DAYS.read_bytes()))
    weather = read_epw(packed, year=2019)
    plain = read_epw(SF_3DAYS, year=2019)
    assert weather.index[0] == pd.Timestamp(2019, 1, 1, tz=PST)
    pd.testing.assert_frame_equal(weather.data, plain.data)


def test_missing_codes_interpolated(tmp_path: Path) -> None:
    edited = _edit_rows(
        SF_3DAYS,
        tmp_path / "missing.epw",
        {10: {TEMP_AIR_FIELD: "999"}, 12: {DNI_FIELD: "9999"}, 13: {DNI_FIELD: "9999"}},
    )
    original = read_epw(SF_3DAYS).data
    weather = read_epw(edited)
    data = weather.data
    assert not data.isna().to_numpy().any()
    expected_temp = (original["temp_air"].iloc[9] + original["temp_air"].iloc[11]) / 2
    assert data["temp_air"].iloc[10] == pytest.approx(expected_temp)
    dni_11, dni_14 = original["dni"].iloc[11], original["dni"].iloc[14]
    assert data["dni"].iloc[12] == pytest.approx(dni_11 + (dni_14 - dni_11) / 3)
    assert data["dni"].iloc[13] == pytest.approx(dni_11 + 2 * (dni_14 - dni_11) / 3)
    assert weather.filled["temp_air"].sum() == 1
    assert weather.filled["dni"].sum() == 2
    assert weather.filled.to_numpy().sum() == 3

    unfilled = read_epw(edited, max_gap=0).data
    assert np.isnan(unfilled["temp_air"].iloc[10])
    assert unfilled["dni"].iloc[12:14].isna().all()
    assert unfilled.isna().to_numpy().sum() == 3
    # Missing irradiance propagates as NaN, not as zero.
    solar = solar_on_surface(read_epw(edited, max_gap=0), 90, 180)
    assert solar["poa_direct"].iloc[12:14].isna().all()
    assert solar["poa_direct"].drop(solar.index[12:14]).notna().all()


def test_long_and_edge_gaps_stay_missing(tmp_path: Path) -> None:
    edits = {row: {TEMP_AIR_FIELD: "99.9"} for row in range(20, 28)}  # 8 h gap
    edits[0] = {TEMP_AIR_FIELD: "99.9"}  # gap at the start of the file
    weather = read_epw(_edit_rows(SF_3DAYS, tmp_path / "gaps.epw", edits), max_gap=6)
    temp = weather.data["temp_air"]
    assert temp.iloc[20:28].isna().all()
    assert np.isnan(temp.iloc[0])
    assert temp.isna().sum() == 9
    assert not weather.filled.to_numpy().any()


def test_bundled_year_relabelled(sf: Weather) -> None:
    index = sf.index
    assert len(index) == 8760
    assert index.is_monotonic_increasing
    assert index.is_unique
    assert index.freqstr == "h"
    assert (index.year == 2021).all()
    assert index[0] == pd.Timestamp(2021, 1, 1, 0, tz=PST)
    assert index[-1] == pd.Timestamp(2021, 12, 31, 23, tz=PST)
    # A TMY is assembled from different years.
    assert sf.source_year.nunique() > 1
    assert not sf.data.isna().to_numpy().any()
    assert -5.0 < sf.data["temp_air"].min() < sf.data["temp_air"].max() < 45.0


def test_leap_year_mismatch(sf: Weather) -> None:
    with pytest.raises(ValueError, match="leap year"):
        read_epw("san_francisco", year=2020)
    # A short excerpt that does not span 29 February may go onto a leap year.
    assert read_epw(SF_3DAYS, year=2020).index[0].year == 2020


def test_registry() -> None:
    assert bundled_weather() == ("chicago", "san_francisco")
    chicago = read_epw("chicago")
    assert len(chicago) == 8760
    assert chicago.location.tz_offset == -6.0
    assert chicago.location.latitude == pytest.approx(41.98)
    assert read_epw("San Francisco").location.station_id == "724940"
    with pytest.raises(ValueError, match=r"'atlantis'.*chicago.*san_francisco"):
        read_epw("atlantis")
    with pytest.raises(FileNotFoundError, match=r"nowhere\.epw"):
        read_epw("nowhere.epw")
    with pytest.raises(TypeError, match="path_or_name"):
        read_epw(42)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="year"):
        read_epw(SF_3DAYS, year=2021.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_gap"):
        read_epw(SF_3DAYS, max_gap=-1)


def test_missing_pvlib(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pvlib", None)
    with pytest.raises(ImportError, match=r"install lookupmpc\[weather\]"):
        read_epw(SF_3DAYS)


# ----------------------------------------------------------------------------- solar


def test_sun_at_interval_midpoint() -> None:
    import pvlib

    weather = read_epw(SF_3DAYS)
    sun = sun_position(weather)
    assert sun.index.equals(weather.index)
    loc = weather.location
    direct = pvlib.solarposition.get_solarposition(
        weather.index + pd.Timedelta(minutes=30), loc.latitude, loc.longitude, loc.altitude
    )
    np.testing.assert_allclose(sun["zenith"], direct["zenith"], atol=1e-9)
    np.testing.assert_allclose(sun["azimuth"], direct["azimuth"], atol=1e-9)


def test_zero_at_night(sf: Weather, sf_window: pd.DataFrame) -> None:
    # Sun below the horizon for the whole hour (the midpoint zenith alone is not enough: an
    # hour with a sunset 10 min after its start still has a little irradiance).
    night = sf_window["solar_zenith"] > 100.0
    assert night.sum() > 3000
    for name in ("poa_direct", "poa_diffuse", "poa_global"):
        assert (sf_window.loc[night, name] == 0.0).all()
    dark = sf.data["ghi"] == 0.0
    assert (sf_window.loc[dark, "poa_diffuse"] == 0.0).all()


def test_south_window_winter_noon(sf: Weather, sf_window: pd.DataFrame) -> None:
    # Sun south of the window at (near) solar noon on the winter solstice, beam on the glass.
    noon = pd.Timestamp(2021, 12, 21, 12, tz=PST)
    row = sf_window.loc[noon]
    assert 150.0 < row["solar_azimuth"] < 210.0
    assert row["aoi"] < 35.0
    assert row["poa_direct"] > 300.0

    # Low winter sun: a vertical south window gets more beam at noon in December than in June.
    index = pd.DatetimeIndex(sf_window.index)
    noon_hours = index.hour.isin([11, 12])
    december = sf_window.loc[noon_hours & (index.month == 12)]
    june = sf_window.loc[noon_hours & (index.month == 6)]
    assert december["poa_direct"].sum() > 2.0 * june["poa_direct"].sum()
    assert np.cos(np.radians(december["aoi"])).mean() > 0.8
    assert np.cos(np.radians(june["aoi"])).mean() < 0.3
    # SF latitude 37.6 N: noon zenith ~61° in December, ~16° in June.
    assert december["solar_zenith"].mean() == pytest.approx(61.0, abs=3.0)
    assert june["solar_zenith"].mean() == pytest.approx(16.0, abs=3.0)


def test_beam_bounded_by_dni(sf: Weather, sf_window: pd.DataFrame) -> None:
    assert (sf_window["poa_direct"] <= sf.data["dni"] + 1e-9).all()
    columns = ["poa_direct", "poa_diffuse", "poa_sky_diffuse", "poa_ground_diffuse"]
    assert (sf_window[columns] >= 0.0).all().all()
    np.testing.assert_allclose(
        sf_window["poa_diffuse"], sf_window["poa_sky_diffuse"] + sf_window["poa_ground_diffuse"]
    )


def test_horizontal_surface_recovers_ghi(sf: Weather) -> None:
    flat = solar_on_surface(sf, surface_tilt=0, surface_azimuth=180)
    assert flat["poa_ground_diffuse"].abs().max() < 1e-9
    assert flat["poa_global"].sum() == pytest.approx(sf.data["ghi"].sum(), rel=1e-3)


@pytest.mark.parametrize("model", ["isotropic", "perez"])
@pytest.mark.parametrize("name", ["san_francisco", "chicago"])
def test_annual_energy_south_window(name: str, model: str) -> None:
    weather = read_epw(name)
    solar = solar_on_surface(weather, surface_tilt=90, surface_azimuth=180, model=model)
    assert not solar.isna().to_numpy().any()
    annual = solar[["poa_direct", "poa_diffuse"]].sum() / 1000.0  # [kWh/m²/yr], 1 h steps
    assert 500.0 < annual.sum() < 1500.0
    assert 200.0 < annual["poa_direct"] < 1000.0
    assert 200.0 < annual["poa_diffuse"] < 800.0


def test_perez_more_diffuse_than_isotropic(sf: Weather, sf_window: pd.DataFrame) -> None:
    perez = solar_on_surface(sf, 90, 180, model="perez")
    np.testing.assert_allclose(perez["poa_direct"], sf_window["poa_direct"])
    assert perez["poa_diffuse"].sum() > sf_window["poa_diffuse"].sum()


def test_facade_disturbances(sf: Weather, sf_window: pd.DataFrame) -> None:
    disturbances = facade_disturbances(sf)
    assert list(disturbances.columns) == ["temp_air", "direct_solar", "diffuse_solar"]
    assert disturbances.index.equals(sf.index)
    np.testing.assert_allclose(disturbances["direct_solar"], sf_window["poa_direct"])
    np.testing.assert_allclose(disturbances["diffuse_solar"], sf_window["poa_diffuse"])


def test_glazing_incidence_modifier(sf: Weather, sf_window: pd.DataFrame) -> None:
    direct0, diffuse0 = glazing_transmitted(sf_window, 0.0)
    np.testing.assert_allclose(direct0, sf_window["poa_direct"])
    np.testing.assert_allclose(diffuse0, sf_window["poa_diffuse"])
    direct, diffuse = glazing_transmitted(sf_window, 0.1)
    aoi = np.radians(sf_window["aoi"].to_numpy())
    lit = sf_window["poa_direct"].to_numpy() > 50.0
    # ASHRAE modifier 1 - b0 (1/cos(aoi) - 1), by hand, where the beam is lit.
    expected = sf_window["poa_direct"].to_numpy() * np.maximum(1 - 0.1 * (1 / np.cos(aoi) - 1), 0)
    np.testing.assert_allclose(direct[lit], expected[lit], rtol=1e-9)
    # Diffuse: one hemispherical factor below 1 (about 0.91 for b0 = 0.1 on a vertical pane).
    ratio = diffuse[diffuse0 > 1.0] / diffuse0[diffuse0 > 1.0]
    assert 0.85 < ratio.min() <= ratio.max() < 0.95
    # The south window's summer beam (high incidence) loses far more than the winter beam.
    month = pd.DatetimeIndex(sf_window.index).month
    june = direct[month == 6].sum() / direct0[month == 6].sum()
    december = direct[month == 12].sum() / direct0[month == 12].sum()
    assert june < 0.6 < 0.9 < december
    via = facade_disturbances(sf, iam_b0=0.1)
    np.testing.assert_allclose(via["direct_solar"], direct)
    with pytest.raises(ValueError, match="iam_b0"):
        glazing_transmitted(sf_window, -0.1)


def test_solar_argument_errors() -> None:
    weather = read_epw(SF_3DAYS)
    with pytest.raises(ValueError, match="surface_tilt"):
        solar_on_surface(weather, 200, 180)
    with pytest.raises(ValueError, match="surface_azimuth"):
        solar_on_surface(weather, 90, -10)
    with pytest.raises(ValueError, match="albedo"):
        solar_on_surface(weather, 90, 180, albedo=1.5)
    with pytest.raises(ValueError, match=r"model.*'sunny'"):
        solar_on_surface(weather, 90, 180, model="sunny")
    with pytest.raises(TypeError, match="surface_tilt"):
        solar_on_surface(weather, "90", 180)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="weather"):
        solar_on_surface(weather.data, 90, 180)  # type: ignore[arg-type]
