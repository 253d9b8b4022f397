"""Tests of the TMY2 and TMY3 readers of lookupmpc.weather, on the real files pvlib ships.

``12839.tm2`` is the TMY2 file of Miami (FL), ``723170TYA.CSV`` the TMY3 file of Greensboro (NC).
Both are hour-ending files in local standard time (UTC-5); the readers must give the same
hour-beginning :class:`~lookupmpc.weather.Weather` as :func:`~lookupmpc.weather.read_epw`.
"""

from __future__ import annotations

import csv
import shutil
from datetime import datetime, timedelta, timezone
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pvlib = pytest.importorskip("pvlib")
iotools = pytest.importorskip("pvlib.iotools")

from lookupmpc.weather import (  # noqa: E402
    BUNDLED_EPW,
    WEATHER_COLUMNS,
    Weather,
    facade_disturbances,
    read_epw,
    read_tmy2,
    read_tmy3,
    read_weather,
    solar_on_surface,
)

PVLIB_DATA = Path(pvlib.__file__).parent / "data"
TM2 = PVLIB_DATA / "12839.tm2"
TMY3 = PVLIB_DATA / "723170TYA.CSV"
YEAR = 2021

# Character span of the dry-bulb field in a TMY2 data row (TMY2 manual table 3-2): a leading
# blank, then year/month/day/hour (4 x 2), ETR and ETRN (2 x 4), seven irradiance and
# illuminance fields (7 x (4 + 2 flags)), total and opaque sky cover (2 x (2 + 2 flags)).
TM2_DRY_BULB = slice(1 + 8 + 8 + 7 * 6 + 2 * 4, 1 + 8 + 8 + 7 * 6 + 2 * 4 + 4)


@pytest.fixture(scope="module")
def miami() -> Weather:
    return read_tmy2(TM2, year=YEAR)


@pytest.fixture(scope="module")
def greensboro() -> Weather:
    return read_tmy3(TMY3, year=YEAR)


@pytest.fixture(scope="module")
def raw2() -> pd.DataFrame:
    return iotools.read_tmy2(str(TM2))[0]


@pytest.fixture(scope="module")
def raw3() -> pd.DataFrame:
    return iotools.read_tmy3(TMY3, map_variables=True)[0]


@pytest.fixture(scope="module", params=["tmy2", "tmy3"])
def weather(request: pytest.FixtureRequest, miami: Weather, greensboro: Weather) -> Weather:
    return miami if request.param == "tmy2" else greensboro


def _tm2_header() -> dict[str, float | str]:
    """Parse the TMY2 header line here (independently of pvlib)."""
    wban, city, state, tz, ns, lat_d, lat_m, ew, lon_d, lon_m, elev = (
        TM2.read_text().splitlines()[0].split()
    )
    return {
        "station_id": wban,
        "name": city,
        "state": state,
        "tz": float(tz),
        "latitude": (float(lat_d) + float(lat_m) / 60) * (1 if ns == "N" else -1),
        "longitude": (float(lon_d) + float(lon_m) / 60) * (1 if ew == "E" else -1),
        "altitude": float(elev),
    }


def _tmy3_header() -> list[str]:
    with TMY3.open(newline="") as handle:
        return next(csv.reader(handle))


def _tmy3_rows() -> list[list[str]]:
    with TMY3.open(newline="") as handle:
        return list(csv.reader(handle))


# ------------------------------------------------------------------------------ time index


def test_hourly_index_in_standard_time(weather: Weather) -> None:
    index = weather.index
    tz = timezone(timedelta(hours=weather.location.tz_offset))
    assert len(weather) == 8760
    assert tuple(weather.data.columns) == WEATHER_COLUMNS
    assert index.is_monotonic_increasing and index.is_unique
    assert ((index[1:] - index[:-1]) == pd.Timedelta(hours=1)).all()
    assert index.freq == pd.Timedelta(hours=1)
    assert {ts.utcoffset() for ts in index[[0, 4000, -1]]} == {timedelta(hours=-5)}
    assert index[0] == pd.Timestamp(datetime(YEAR, 1, 1, 0, tzinfo=tz))
    assert index[-1] == pd.Timestamp(datetime(YEAR, 12, 31, 23, tzinfo=tz))
    assert weather.source_year.index.equals(index)
    assert weather.filled.shape == weather.data.shape


def test_year_relabels_the_index() -> None:
    other = read_tmy3(TMY3, year=2019)
    assert other.index[0].year == 2019 and other.index[-1] == pd.Timestamp(
        "2019-12-31 23:00", tz=other.location.tz
    )
    with pytest.raises(ValueError, match="leap year"):
        read_tmy3(TMY3, year=2020)


def test_tmy2_location_matches_header(miami: Weather) -> None:
    head = _tm2_header()
    loc = miami.location
    assert loc.name == head["name"] == "MIAMI"
    assert loc.state == head["state"] and loc.station_id == head["station_id"] == "12839"
    assert loc.latitude == pytest.approx(head["latitude"]) and loc.latitude > 0
    assert loc.longitude == pytest.approx(head["longitude"]) and loc.longitude < 0
    assert loc.altitude == head["altitude"]
    assert loc.tz_offset == head["tz"] == -5.0
    assert loc.data_type == "TMY2"


def test_tmy3_location_matches_header(greensboro: Weather) -> None:
    usaf, name, state, tz, lat, lon, alt = _tmy3_header()
    loc = greensboro.location
    assert loc.name == name == "GREENSBORO PIEDMONT TRIAD INT"
    assert loc.state == state and loc.station_id == usaf
    assert (loc.latitude, loc.longitude, loc.altitude) == (float(lat), float(lon), float(alt))
    assert loc.tz_offset == float(tz) == -5.0
    assert loc.data_type == "TMY3"


# ---------------------------------------------------------------------- values and units


@pytest.mark.parametrize(
    ("month", "day", "hour"), [(1, 1, 1), (3, 10, 9), (7, 15, 13), (12, 31, 24)]
)
def test_tmy2_values_are_pvlib_raw_values_at_hour_start(
    miami: Weather, raw2: pd.DataFrame, month: int, day: int, hour: int
) -> None:
    row = raw2[(raw2["month"] == month) & (raw2["day"] == day) & (raw2["hour"] == hour)]
    assert len(row) == 1
    record = row.iloc[0]
    # The record stamped hour h (hour ending) is the hour starting at h-1.
    ours = miami.data.loc[pd.Timestamp(datetime(YEAR, month, day, hour - 1), tz=miami.location.tz)]
    assert ours["temp_air"] == pytest.approx(record["DryBulb"] / 10)
    assert ours["temp_dew"] == pytest.approx(record["DewPoint"] / 10)
    assert ours["wind_speed"] == pytest.approx(record["Wspd"] / 10)
    assert ours["atmospheric_pressure"] == pytest.approx(record["Pressure"] * 100)
    for ours_name, raw_name in [("ghi", "GHI"), ("dni", "DNI"), ("dhi", "DHI")]:
        assert ours[ours_name] == record[raw_name]
    assert ours["relative_humidity"] == record["RHum"]
    assert ours["total_sky_cover"] == record["TotCld"]
    stamp = pd.Timestamp(datetime(YEAR, month, day, hour - 1), tz=miami.location.tz)
    assert miami.source_year.loc[stamp] == 1900 + int(record["year"])


@pytest.mark.parametrize(
    ("date", "time"),
    [
        ("01/01/1988", "01:00"),
        ("07/15/", "13:00"),  # stamped 13:00 -> our 12:00 (any source year)
        ("02/28/1996", "24:00"),  # leap source year: pvlib's index puts it on 1 March
        ("12/31/1980", "24:00"),  # the last record: 23:00 of 31 December, not next year
    ],
)
def test_tmy3_values_are_file_values_at_hour_start(
    greensboro: Weather, date: str, time: str
) -> None:
    rows = _tmy3_rows()
    names = rows[1]
    matches = [r for r in rows[2:] if r[0].startswith(date) and r[1] == time]
    assert len(matches) == 1, f"{date} {time} is not a record of the file"
    record = dict(zip(names, matches[0], strict=True))
    month, day, source_year = (int(part) for part in record["Date (MM/DD/YYYY)"].split("/"))
    start = datetime(YEAR, month, day) + timedelta(hours=int(time[:2]) - 1)
    stamp = pd.Timestamp(start, tz=greensboro.location.tz)
    ours = greensboro.data.loc[stamp]
    assert ours["temp_air"] == pytest.approx(float(record["Dry-bulb (C)"]))
    assert ours["temp_dew"] == pytest.approx(float(record["Dew-point (C)"]))
    assert ours["atmospheric_pressure"] == pytest.approx(float(record["Pressure (mbar)"]) * 100)
    assert ours["wind_speed"] == pytest.approx(float(record["Wspd (m/s)"]))
    assert ours["ghi"] == float(record["GHI (W/m^2)"])
    assert ours["dni"] == float(record["DNI (W/m^2)"])
    assert ours["opaque_sky_cover"] == float(record["OpqCld (tenths)"])
    assert greensboro.source_year.loc[stamp] == source_year


def test_tmy3_midday_values_match_pvlib(greensboro: Weather, raw3: pd.DataFrame) -> None:
    # pvlib stamps by the end of the hour: its 13:00 of 15 July is our 12:00.
    raw_stamps = pd.DatetimeIndex(raw3.index)
    at_13 = raw3[(raw_stamps.month == 7) & (raw_stamps.day == 15) & (raw_stamps.hour == 13)]
    ours = greensboro.data.loc[pd.Timestamp(f"{YEAR}-07-15 12:00", tz=greensboro.location.tz)]
    assert ours["ghi"] == at_13["ghi"].iloc[0] and ours["ghi"] > 0
    assert ours["temp_air"] == at_13["temp_air"].iloc[0]


def test_plausible_ranges(weather: Weather) -> None:
    data = weather.data
    assert data["ghi_infrared"].isna().all()  # not in TMY2/TMY3
    assert not weather.filled["ghi_infrared"].any()
    others = data.drop(columns="ghi_infrared")
    assert not others.isna().to_numpy().any()  # neither file has missing values
    assert data["temp_air"].between(-30, 45).all()
    assert data["temp_dew"].le(data["temp_air"] + 0.05).all()
    assert data["relative_humidity"].between(0, 100).all()
    assert data["atmospheric_pressure"].between(8.0e4, 1.1e5).all()  # [Pa], not mbar
    assert data["wind_speed"].between(0, 40).all()
    assert data["wind_direction"].between(0, 360).all()
    for name in ("ghi", "dni", "dhi"):
        assert data[name].between(0, 1400).all()
    assert data["ghi"].max() > 900 and data["dni"].max() > 900
    assert (data["ghi"] == 0).mean() == pytest.approx(0.5, abs=0.06)  # about half are nights


def test_midday_peak_is_in_the_hour_of_solar_noon(weather: Weather) -> None:
    """Mean GHI by hour of day peaks in the hour that contains the mean solar noon."""
    loc = weather.location
    by_hour = weather.data["ghi"].groupby(weather.index.hour).mean()
    peak = int(by_hour.idxmax())
    # Mean solar noon in local standard time (equation of time averages out over a year).
    noon = 12.0 - (loc.longitude - 15.0 * loc.tz_offset) / 15.0
    assert peak <= noon < peak + 1
    # Symmetry: the hours either side of the peak carry similar means.
    assert by_hour[peak - 1] == pytest.approx(by_hour[peak + 1], rel=0.2)


# ------------------------------------------------------------------------ solar on surfaces


def test_solar_on_south_window(weather: Weather) -> None:
    solar = solar_on_surface(weather, surface_tilt=90, surface_azimuth=180)
    night = solar["solar_zenith"] > 90
    assert night.mean() == pytest.approx(0.5, abs=0.06)
    assert (solar.loc[night, "poa_direct"] == 0).all()
    # Diffuse light can reach a window in an hour whose midpoint is just after sunset; not when
    # the sun is well below the horizon all hour.
    deep_night = solar["solar_zenith"] > 100
    assert (solar.loc[deep_night, "poa_diffuse"] == 0).all()
    assert (weather.data.loc[deep_night, "ghi"] == 0).all()
    noon = solar[weather.index.hour == 12]
    sunny_noon = weather.data.loc[noon.index, "dni"] > 0
    assert sunny_noon.mean() > 0.5
    assert (noon.loc[sunny_noon, "poa_direct"] > 0).all()
    assert noon["poa_direct"].max() > 300  # winter noon sun on a south facade [W/m²]
    north = solar_on_surface(weather, surface_tilt=90, surface_azimuth=0)
    assert north["poa_direct"].sum() < 0.1 * solar["poa_direct"].sum()


def test_facade_disturbances(weather: Weather) -> None:
    facade = facade_disturbances(weather)
    solar = solar_on_surface(weather, surface_tilt=90, surface_azimuth=180)
    assert facade.index.equals(weather.index)
    np.testing.assert_array_equal(facade["direct_solar"], solar["poa_direct"])
    np.testing.assert_array_equal(facade["temp_air"], weather.data["temp_air"])
    assert np.isfinite(facade.to_numpy()).all()
    assert (facade[["direct_solar", "diffuse_solar"]] >= 0).all().all()


# ------------------------------------------------------------------------ missing values


def test_tmy2_missing_codes_and_gap_filling(tmp_path: Path, raw2: pd.DataFrame) -> None:
    lines = TM2.read_text().splitlines(keepends=True)
    first_record = lines[1]
    assert float(first_record[TM2_DRY_BULB]) == raw2["DryBulb"].iloc[0]  # field located
    short = range(100, 102)  # 2 h gap: filled
    long = range(200, 208)  # 8 h gap: stays NaN with max_gap=6
    for row in (*short, *long):
        line = lines[1 + row]
        lines[1 + row] = line[: TM2_DRY_BULB.start] + "9999" + line[TM2_DRY_BULB.stop :]
    path = tmp_path / "gaps.tm2"
    path.write_text("".join(lines))
    weather = read_tmy2(path, year=YEAR, max_gap=6)
    temp = weather.data["temp_air"].to_numpy()
    filled = weather.filled["temp_air"].to_numpy()
    assert np.isnan(temp[list(long)]).all() and not filled[list(long)].any()
    assert filled[list(short)].all() and filled.sum() == len(short)
    before, after = temp[short.start - 1], temp[short.stop]
    expected = np.interp([1, 2], [0, 3], [before, after])
    np.testing.assert_allclose(temp[list(short)], expected)
    assert before == raw2["DryBulb"].iloc[short.start - 1] / 10
    unfilled = read_tmy2(path, year=YEAR, max_gap=0)
    assert np.isnan(unfilled.data["temp_air"].to_numpy()[list(short)]).all()


def test_tmy3_missing_code(tmp_path: Path) -> None:
    rows = _tmy3_rows()
    column = rows[1].index("Dry-bulb (C)")
    for row in (500, 501, 502):
        rows[2 + row][column] = "-9900"
    path = tmp_path / "gaps.csv"
    with path.open("w", newline="") as handle:
        csv.writer(handle, lineterminator="\n").writerows(rows)
    weather = read_tmy3(path, year=YEAR, max_gap=2)
    temp = weather.data["temp_air"].to_numpy()
    assert np.isnan(temp[500:503]).all()
    assert not weather.filled["temp_air"].any()
    filled = read_tmy3(path, year=YEAR, max_gap=3)
    assert filled.filled["temp_air"].sum() == 3
    assert np.isfinite(filled.data["temp_air"].to_numpy()).all()


# ------------------------------------------------------------------------------ dispatch


def _same(a: Weather, b: Weather) -> None:
    pd.testing.assert_frame_equal(a.data, b.data)
    pd.testing.assert_series_equal(a.source_year, b.source_year)
    pd.testing.assert_frame_equal(a.filled, b.filled)
    assert a.location == b.location


def test_read_weather_dispatches_by_suffix(
    tmp_path: Path, miami: Weather, greensboro: Weather
) -> None:
    _same(read_weather(TM2), miami)
    _same(read_weather(str(TMY3)), greensboro)
    upper = tmp_path / "12839.TM2"  # NREL's own spelling of TMY2 names
    shutil.copyfile(TM2, upper)
    _same(read_weather(upper), miami)
    lower = tmp_path / "723170tya.csv"
    shutil.copyfile(TMY3, lower)
    _same(read_weather(lower, year=2019), read_tmy3(TMY3, year=2019))


def test_read_weather_epw(tmp_path: Path) -> None:
    _same(read_weather("chicago"), read_epw("chicago"))
    gz = tmp_path / BUNDLED_EPW["san_francisco"]
    with resources.as_file(resources.files("lookupmpc") / "data" / gz.name) as source:
        shutil.copyfile(source, gz)
    assert gz.name.endswith(".epw.gz")
    _same(read_weather(gz, max_gap=0), read_epw("san_francisco", max_gap=0))


@pytest.mark.parametrize(
    ("name", "suffix"), [("weather.txt", ".txt"), ("weather.tm2.gz", ".tm2.gz"), ("wx.dat", ".dat")]
)
def test_read_weather_bad_suffix(tmp_path: Path, name: str, suffix: str) -> None:
    path = tmp_path / name
    path.write_text("not weather\n")
    with pytest.raises(ValueError, match=r"suffix '[^']+'") as info:
        read_weather(path)
    message = str(info.value)
    assert repr(suffix) in message and str(path) in message
    assert ".epw" in message and ".tm2" in message and ".csv" in message


def test_read_weather_unknown_name_and_type() -> None:
    with pytest.raises(ValueError, match="'\\(none\\)'"):
        read_weather("paris")
    with pytest.raises(TypeError, match="path_or_name"):
        read_weather(42)  # type: ignore[arg-type]


def test_missing_file_and_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="TMY2 file not found"):
        read_tmy2(tmp_path / "absent.tm2")
    with pytest.raises(FileNotFoundError, match="TMY3 file not found"):
        read_weather(tmp_path / "absent.csv")
    with pytest.raises(ValueError, match="max_gap"):
        read_tmy3(TMY3, max_gap=-1)
    with pytest.raises(TypeError, match="year"):
        read_tmy2(TM2, year=2021.0)  # type: ignore[arg-type]
    broken = tmp_path / "broken.tm2"
    broken.write_text(TM2.read_text().splitlines()[0] + "\n 62010101 garbage\n")
    with pytest.raises(ValueError, match="cannot read TMY2 file"):
        read_tmy2(broken)
