"""Hourly weather from EPW, TMY2 and TMY3 files, and solar irradiance on a surface.

The closed-loop simulations of the lookup-table controllers are driven by a typical
meteorological year (TMY). This module reads EnergyPlus weather files (EPW, plain or
gzip-compressed; :func:`read_epw`), NREL TMY2 files (``.tm2``, the format of the TRNSYS-era
studies, e.g. the San Francisco TMY of the dissertation's chapter 4; :func:`read_tmy2`) and NREL
TMY3 CSV files (:func:`read_tmy3`) into the same :class:`Weather` object, with a clean,
monotonic, time-zone aware hourly index; :func:`read_weather` picks the reader from the file
name. The horizontal irradiance of the file is turned into beam and diffuse irradiance on a
tilted surface, e.g. a vertical south-facing window (``surface_tilt=90``,
``surface_azimuth=180``).

Time convention
---------------
An EPW record with ``hour = h`` (1-24) holds the values for the hour *ending* at ``h:00`` local
standard time, i.e. the interval ``[h-1, h)``; TMY2 and TMY3 records are stamped the same way
(hour 1 = 00:00-01:00, hour 24 = 23:00-24:00). Irradiance values are energy totals over that
interval [Wh/m²], read here as mean power [W/m²]. This module labels every record by the
**start** of its interval ("hour-beginning"): EPW hour 1 of 1 January becomes ``00:00`` and
EPW hour 24 of 31 December becomes ``23:00`` of 31 December, so the "hour 24" of a day never
rolls over into the next day (or year). Sun positions, which must represent the whole
interval, are computed at the interval **midpoint** (start + 30 min).

Timestamps are in the file's local *standard* time, as a fixed UTC offset
(``datetime.timezone``), never with daylight-saving shifts.

A TMY is stitched together from months of different calendar years. All records are re-labelled
onto a single year (``year=2021`` by default), so an annual file gives a monotonic index of
8760 hours. The original year of every record is kept in :attr:`Weather.source_year`.

Missing values
--------------
EPW marks missing values with codes of nines (99.9 for temperatures, 999 for relative humidity,
wind and wind direction, 9999 for irradiance, 999999 for pressure, ...; see
:data:`MISSING_CODES`). TMY2 fills a missing field with nines over its whole width (e.g. 9999
for the four-digit dry-bulb field, 999 for relative humidity), TMY3 writes -9900. Any such
value is replaced by NaN; gaps of at most ``max_gap`` consecutive hours that lie between two
valid values are filled by linear interpolation in time. Longer gaps and gaps at the start or
end of the file stay NaN. A column the format does not have (horizontal infrared in TMY2 and
TMY3) is NaN throughout.

The solar functions need the optional dependency pvlib (``pip install lookupmpc[weather]``).
"""

from __future__ import annotations

import calendar
import gzip
import io
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import timedelta, timezone
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import IO, Any, Final

import numpy as np
import pandas as pd

__all__ = [
    "BUNDLED_EPW",
    "MISSING_CODES",
    "WEATHER_COLUMNS",
    "Location",
    "Weather",
    "bundled_weather",
    "facade_disturbances",
    "glazing_transmitted",
    "read_epw",
    "read_tmy2",
    "read_tmy3",
    "read_weather",
    "solar_on_surface",
    "sun_position",
]

#: Short names of the EPW files shipped in ``lookupmpc/data`` (see ``PROVENANCE.md`` there).
BUNDLED_EPW: Final[dict[str, str]] = {
    "san_francisco": "USA_CA_San.Francisco.Intl.AP.724940_TMY3.epw.gz",
    "chicago": "USA_IL_Chicago-OHare.Intl.AP.725300_TMY3.epw.gz",
}

#: EPW missing-value codes of the kept fields: a value ``>=`` the code is missing.
MISSING_CODES: Final[dict[str, float]] = {
    "temp_air": 99.9,  # [°C]
    "temp_dew": 99.9,  # [°C]
    "relative_humidity": 999.0,  # [%]
    "atmospheric_pressure": 999999.0,  # [Pa]
    "ghi": 9999.0,  # [W/m²]
    "dni": 9999.0,  # [W/m²]
    "dhi": 9999.0,  # [W/m²]
    "ghi_infrared": 9999.0,  # [W/m²]
    "wind_direction": 999.0,  # [°]
    "wind_speed": 999.0,  # [m/s]
    "total_sky_cover": 99.0,  # [tenths]
    "opaque_sky_cover": 99.0,  # [tenths]
}

#: Columns of :attr:`Weather.data`, in order.
WEATHER_COLUMNS: Final[tuple[str, ...]] = tuple(MISSING_CODES)

_IRRADIANCE_MODELS: Final[tuple[str, ...]] = (
    "isotropic",
    "perez",
    "haydavies",
    "reindl",
    "klucher",
)
_HALF_HOUR: Final[pd.Timedelta] = pd.Timedelta(minutes=30)

#: TMY2 fields (pvlib.iotools.read_tmy2 names) of the :data:`WEATHER_COLUMNS`: column, factor
#: to this module's unit, and the missing-value code on the raw field (a value >= it is missing;
#: nines over the field width, TMY2 manual table 3-2). TMY2 has no horizontal infrared.
_TMY2_FIELDS: Final[dict[str, tuple[str, float, float]]] = {
    "temp_air": ("DryBulb", 0.1, 9999.0),  # [0.1 °C] -> [°C]
    "temp_dew": ("DewPoint", 0.1, 9999.0),  # [0.1 °C] -> [°C]
    "relative_humidity": ("RHum", 1.0, 999.0),  # [%]
    "atmospheric_pressure": ("Pressure", 100.0, 9999.0),  # [mbar] -> [Pa]
    "ghi": ("GHI", 1.0, 9999.0),  # [Wh/m² in the hour] = mean [W/m²]
    "dni": ("DNI", 1.0, 9999.0),
    "dhi": ("DHI", 1.0, 9999.0),
    "wind_direction": ("Wdir", 1.0, 999.0),  # [°]
    "wind_speed": ("Wspd", 0.1, 9999.0),  # [0.1 m/s] -> [m/s]
    "total_sky_cover": ("TotCld", 1.0, 99.0),  # [tenths]
    "opaque_sky_cover": ("OpqCld", 1.0, 99.0),  # [tenths]
}

#: TMY3 fields (pvlib.iotools.read_tmy3 names, ``map_variables=True``) of the
#: :data:`WEATHER_COLUMNS`, and the factor to this module's unit. TMY3 has no horizontal
#: infrared.
_TMY3_FIELDS: Final[dict[str, tuple[str, float]]] = {
    "temp_air": ("temp_air", 1.0),  # [°C]
    "temp_dew": ("temp_dew", 1.0),  # [°C]
    "relative_humidity": ("relative_humidity", 1.0),  # [%]
    "atmospheric_pressure": ("pressure", 100.0),  # [mbar] -> [Pa]
    "ghi": ("ghi", 1.0),  # [Wh/m² in the hour] = mean [W/m²]
    "dni": ("dni", 1.0),
    "dhi": ("dhi", 1.0),
    "wind_direction": ("wind_direction", 1.0),  # [°]
    "wind_speed": ("wind_speed", 1.0),  # [m/s]
    "total_sky_cover": ("TotCld (tenths)", 1.0),  # [tenths]
    "opaque_sky_cover": ("OpqCld (tenths)", 1.0),  # [tenths]
}
#: TMY3 missing-value code: a value <= it is missing.
_TMY3_MISSING: Final[float] = -9900.0

#: File-name endings :func:`read_weather` accepts (lower case) and the reader they go to.
_WEATHER_SUFFIXES: Final[tuple[tuple[str, str], ...]] = (
    (".epw", "EPW"),
    (".epw.gz", "EPW, gzip-compressed"),
    (".tm2", "TMY2"),
    (".csv", "TMY3"),
)


@dataclass(frozen=True)
class Location:
    """Site metadata from the header of a weather file (EPW ``LOCATION`` line, TMY2/TMY3 header).

    Attributes
    ----------
    name : str
        Station or city name.
    latitude : float
        Latitude, north positive. [°]
    longitude : float
        Longitude, east positive. [°]
    altitude : float
        Elevation above sea level. [m]
    tz_offset : float
        Offset of local standard time from UTC, e.g. -8 for US Pacific. [h]
    state : str
        State, province or region ("" when absent).
    country : str
        Country code ("" for TMY2/TMY3, whose header has none).
    station_id : str
        WMO station number (EPW), WBAN number (TMY2) or USAF number (TMY3).
    data_type : str
        Source of the data, e.g. "TMY3" (EPW header), "TMY2" or "TMY3" (TMY readers).
    """

    name: str
    latitude: float
    longitude: float
    altitude: float
    tz_offset: float
    state: str = ""
    country: str = ""
    station_id: str = ""
    data_type: str = ""

    @property
    def tz(self) -> timezone:
        """Local standard time as a fixed-offset time zone."""
        return timezone(timedelta(hours=self.tz_offset))


@dataclass(frozen=True, eq=False)
class Weather:
    """Hourly weather of one site.

    Attributes
    ----------
    data : pandas.DataFrame
        Hourly values indexed by the *start* of each hour (tz-aware, fixed offset, local
        standard time), with the columns of :data:`WEATHER_COLUMNS`: ``temp_air`` [°C],
        ``temp_dew`` [°C], ``relative_humidity`` [%], ``atmospheric_pressure`` [Pa],
        ``ghi``, ``dni``, ``dhi`` (hourly means of global horizontal, direct normal and diffuse
        horizontal irradiance) [W/m²], ``ghi_infrared`` (horizontal infrared from the sky)
        [W/m²], ``wind_direction`` [°, from north, clockwise], ``wind_speed`` [m/s],
        ``total_sky_cover`` and ``opaque_sky_cover`` [tenths].
    location : Location
        Site metadata.
    source_year : pandas.Series
        Calendar year each record was taken from (TMY files mix years), same index as ``data``.
    filled : pandas.DataFrame
        Boolean mask, same shape as ``data``: True where a missing value was interpolated.
    """

    data: pd.DataFrame
    location: Location
    source_year: pd.Series
    filled: pd.DataFrame

    @property
    def index(self) -> pd.DatetimeIndex:
        """Start of every hourly interval (tz-aware)."""
        return pd.DatetimeIndex(self.data.index)

    @property
    def midpoints(self) -> pd.DatetimeIndex:
        """Midpoint of every hourly interval (start + 30 min), where the sun is evaluated."""
        return self.index + _HALF_HOUR

    def __len__(self) -> int:
        return len(self.data)


def bundled_weather() -> tuple[str, ...]:
    """Short names of the bundled weather files, accepted by :func:`read_epw`.

    Returns
    -------
    tuple of str
        Sorted names, e.g. ``("chicago", "san_francisco")``.
    """
    return tuple(sorted(BUNDLED_EPW))


def read_epw(
    path_or_name: str | os.PathLike[str],
    year: int = 2021,
    max_gap: int = 6,
) -> Weather:
    """Read an hourly EPW weather file.

    Parameters
    ----------
    path_or_name : str or path-like
        Path to an ``.epw`` file (or a gzip-compressed ``.epw.gz``), or the short name of a
        bundled file (see :func:`bundled_weather`): ``"san_francisco"`` or ``"chicago"``.
    year : int, default 2021
        Calendar year onto which all records are re-labelled. Must be a leap year exactly when
        the file has 29 February. [-]
    max_gap : int, default 6
        Longest run of consecutive missing values that is filled by linear interpolation; longer
        gaps stay NaN. 0 disables filling. [h]

    Returns
    -------
    Weather
        Hourly data indexed by the start of each hour, see :class:`Weather` and the module
        documentation for the time and missing-value conventions.

    Raises
    ------
    ValueError
        For an unknown bundled name, an invalid ``year``/``max_gap``, a file that is not hourly
        or has duplicate hours, or a leap-day mismatch between the file and ``year``.
    TypeError
        For arguments of the wrong type.
    FileNotFoundError
        If the path does not exist.
    ImportError
        If pvlib is not installed.
    """
    year, max_gap = _check_year_and_gap(year, max_gap)
    pvlib = _require_pvlib("reading EPW files")

    with _open_epw(path_or_name) as handle:
        raw, meta = pvlib.iotools.read_epw(handle)

    location = Location(
        name=str(meta["city"]).strip(),
        latitude=float(meta["latitude"]),
        longitude=float(meta["longitude"]),
        altitude=float(meta["altitude"]),
        tz_offset=float(meta["TZ"]),
        state=str(meta.get("state-prov", "")).strip(),
        country=str(meta.get("country", "")).strip(),
        station_id=str(meta.get("WMO_code", "")).strip(),
        data_type=str(meta.get("data_type", "")).strip(),
    )
    values = {}
    for name, code in MISSING_CODES.items():
        column = raw[name].to_numpy(dtype=float)
        with np.errstate(invalid="ignore"):
            values[name] = np.where(column < code, column, np.nan)
    return _assemble(
        raw[["month", "day", "hour"]],
        values,
        raw["year"].to_numpy(dtype=int),
        location,
        year,
        max_gap,
        kind="EPW",
    )


def read_tmy2(
    path: str | os.PathLike[str],
    year: int = 2021,
    max_gap: int = 6,
) -> Weather:
    """Read an NREL TMY2 weather file (``.tm2``).

    TMY2 is the 1961-1990 NSRDB typical meteorological year (Marion and Urban, *User's Manual
    for TMY2s*, NREL 1995) that TRNSYS-era studies used, e.g. ``23234.tm2`` for San Francisco
    (the "TMY data for San Francisco" of the dissertation's chapter 4). The file is parsed by
    :func:`pvlib.iotools.read_tmy2`; this function converts units, marks missing values and
    applies the time convention of the module (see the module documentation), so the result is
    interchangeable with :func:`read_epw`'s.

    Parameters
    ----------
    path : str or path-like
        Path to the ``.tm2`` file (plain text; the name's case does not matter).
    year : int, default 2021
        Calendar year onto which all records are re-labelled. [-]
    max_gap : int, default 6
        Longest run of consecutive missing values that is filled by linear interpolation; longer
        gaps stay NaN. 0 disables filling. [h]

    Returns
    -------
    Weather
        Hourly data indexed by the start of each hour in local standard time, with the columns
        of :data:`WEATHER_COLUMNS`. Units are converted from the file's: dry-bulb and dew-point
        temperature from [0.1 °C] to [°C], wind speed from [0.1 m/s] to [m/s], pressure from
        [mbar] to [Pa]; irradiance [Wh/m² in the hour] is read as mean power [W/m²]. TMY2 has
        no horizontal infrared radiation: ``ghi_infrared`` is NaN throughout (and never
        filled). ``source_year`` is the four-digit year of every record (the file's two-digit
        year + 1900). ``location`` comes from the header: city (underscores as spaces),
        state, WBAN number as ``station_id``, latitude, longitude, elevation and time zone;
        ``data_type`` is ``"TMY2"``.

    Raises
    ------
    ValueError
        For an invalid ``year``/``max_gap``, a file pvlib cannot parse, duplicate hours, or a
        leap-day mismatch between the file and ``year``.
    TypeError
        For arguments of the wrong type.
    FileNotFoundError
        If the path does not exist.
    ImportError
        If pvlib is not installed.

    Notes
    -----
    pvlib stamps the records with the year of the *first* record and ``hour - 1``; this
    function ignores that index and builds its own from the month, day and hour fields.
    """
    year, max_gap = _check_year_and_gap(year, max_gap)
    file = _existing_file(path, "TMY2")
    pvlib = _require_pvlib("reading TMY2 files")
    try:
        raw, meta = pvlib.iotools.read_tmy2(str(file))
    except (ValueError, IndexError, NameError) as exc:
        # NameError: pvlib's parser leaves its row list unbound for a file without records.
        raise ValueError(f"cannot read TMY2 file {os.fspath(path)!r}: {exc}") from exc

    location = Location(
        name=str(meta["City"]).strip().replace("_", " "),
        latitude=float(meta["latitude"]),
        longitude=float(meta["longitude"]),
        altitude=float(meta["altitude"]),
        tz_offset=float(meta["TZ"]),
        state=str(meta.get("State", "")).strip(),
        station_id=str(meta.get("WBAN", "")).strip(),
        data_type="TMY2",
    )
    fields = {name: spec[:2] for name, spec in _TMY2_FIELDS.items()}
    values = _converted(raw, fields, lambda field, name: field < _TMY2_FIELDS[name][2])
    return _assemble(
        raw[["month", "day", "hour"]],
        values,
        1900 + raw["year"].to_numpy(dtype=int),
        location,
        year,
        max_gap,
        kind="TMY2",
    )


def read_tmy3(
    path: str | os.PathLike[str],
    year: int = 2021,
    max_gap: int = 6,
) -> Weather:
    """Read an NREL TMY3 weather file (CSV).

    TMY3 is the 1991-2005 NSRDB typical meteorological year (Wilcox and Marion, *Users Manual
    for TMY3 Data Sets*, NREL/TP-581-43156, 2008), e.g. ``724940TYA.CSV`` for San Francisco.
    The file is parsed by :func:`pvlib.iotools.read_tmy3`; this function converts units, marks
    missing values and applies the time convention of the module (see the module
    documentation), so the result is interchangeable with :func:`read_epw`'s.

    Parameters
    ----------
    path : str or path-like
        Path to the TMY3 ``.csv`` file (UTF-8 with or without byte-order mark, or Latin-1).
    year : int, default 2021
        Calendar year onto which all records are re-labelled. Must be a leap year exactly when
        the file has 29 February (NREL's TMY3 files have none). [-]
    max_gap : int, default 6
        Longest run of consecutive missing values that is filled by linear interpolation; longer
        gaps stay NaN. 0 disables filling. [h]

    Returns
    -------
    Weather
        Hourly data indexed by the start of each hour in local standard time, with the columns
        of :data:`WEATHER_COLUMNS`. Pressure is converted from [mbar] to [Pa]; the other
        fields are already in this module's units; irradiance [Wh/m² in the hour] is read as
        mean power [W/m²]. TMY3 has no horizontal infrared radiation: ``ghi_infrared`` is NaN
        throughout (and never filled). ``source_year`` is the year of every record's date.
        ``location`` comes from the header: station name, state, USAF number as
        ``station_id``, latitude, longitude, elevation and time zone; ``data_type`` is
        ``"TMY3"``.

    Raises
    ------
    ValueError
        For an invalid ``year``/``max_gap``, a file pvlib cannot parse, records that are not
        on the hour, duplicate hours, or a leap-day mismatch between the file and ``year``.
    TypeError
        For arguments of the wrong type.
    FileNotFoundError
        If the path does not exist.
    ImportError
        If pvlib is not installed.

    Notes
    -----
    pvlib's index labels every record by the *end* of its hour (``24:00`` of 31 December
    becomes 00:00 of the next year), and it moves every 29 February onto 1 March, which also
    puts the ``24:00`` record of 28 February of a leap source year (e.g. Greensboro's
    February 1996) one day late. This function therefore takes the hours from the file's own
    ``Date (MM/DD/YYYY)`` and ``Time (HH:MM)`` columns, which pvlib passes through: the
    record's start is date + time - 1 h.
    """
    year, max_gap = _check_year_and_gap(year, max_gap)
    file = _existing_file(path, "TMY3")
    pvlib = _require_pvlib("reading TMY3 files")
    try:
        try:
            raw, meta = pvlib.iotools.read_tmy3(file, map_variables=True, encoding="utf-8-sig")
        except UnicodeDecodeError:
            raw, meta = pvlib.iotools.read_tmy3(file, map_variables=True, encoding="latin-1")
    except (ValueError, KeyError, IndexError) as exc:
        raise ValueError(f"cannot read TMY3 file {os.fspath(path)!r}: {exc}") from exc
    if len(raw) == 0:
        raise ValueError(f"TMY3 file {os.fspath(path)!r} has no data rows")
    start = _tmy3_hour_start(raw, os.fspath(path))
    location = Location(
        name=str(meta["Name"]).strip().strip('"').strip(),
        latitude=float(meta["latitude"]),
        longitude=float(meta["longitude"]),
        altitude=float(meta["altitude"]),
        tz_offset=float(meta["TZ"]),
        state=str(meta.get("State", "")).strip(),
        station_id=str(meta.get("USAF", "")).strip(),
        data_type="TMY3",
    )
    values = _converted(raw, _TMY3_FIELDS, lambda field, name: field > _TMY3_MISSING)
    times = pd.DataFrame({"month": start.month, "day": start.day, "hour": start.hour + 1})
    return _assemble(
        times,
        values,
        np.asarray(start.year, dtype=int),
        location,
        year,
        max_gap,
        kind="TMY3",
    )


def read_weather(
    path_or_name: str | os.PathLike[str],
    year: int = 2021,
    max_gap: int = 6,
) -> Weather:
    """Read a weather file with the reader its name calls for.

    Parameters
    ----------
    path_or_name : str or path-like
        A bundled name (see :func:`bundled_weather`) or a path ending (in any case) in
        ``.epw`` or ``.epw.gz`` (:func:`read_epw`), ``.tm2`` (TMY2, :func:`read_tmy2`) or
        ``.csv`` (TMY3, :func:`read_tmy3`).
    year : int, default 2021
        Calendar year onto which all records are re-labelled. [-]
    max_gap : int, default 6
        Longest run of missing values that is filled by linear interpolation. [h]

    Returns
    -------
    Weather
        As the chosen reader returns it (hour-beginning index in local standard time, the
        columns of :data:`WEATHER_COLUMNS`).

    Raises
    ------
    ValueError
        For a name that is neither bundled nor ends in an accepted suffix (the message names
        the path, its suffix and the accepted ones), or as the chosen reader raises.
    TypeError
        If ``path_or_name`` is not a str or path-like.
    """
    if not isinstance(path_or_name, str | os.PathLike):
        raise TypeError(
            "path_or_name must be a str or path-like, got "
            f"{type(path_or_name).__name__} {path_or_name!r}"
        )
    if isinstance(path_or_name, str) and _bundled_name(path_or_name):
        return read_epw(path_or_name, year=year, max_gap=max_gap)
    text = os.fspath(path_or_name)
    name = Path(text).name.lower()
    if name.endswith((".epw", ".epw.gz")):
        return read_epw(path_or_name, year=year, max_gap=max_gap)
    if name.endswith(".tm2"):
        return read_tmy2(path_or_name, year=year, max_gap=max_gap)
    if name.endswith(".csv"):
        return read_tmy3(path_or_name, year=year, max_gap=max_gap)
    suffixes = Path(name).suffixes
    suffix = "".join(suffixes[-2:]) if name.endswith(".gz") else "".join(suffixes[-1:])
    accepted = ", ".join(f"{end} ({kind})" for end, kind in _WEATHER_SUFFIXES)
    raise ValueError(
        f"weather file {text!r} has suffix {suffix or '(none)'!r}; expected one of {accepted}, "
        f"or a bundled name {bundled_weather()}"
    )


def sun_position(weather: Weather) -> pd.DataFrame:
    """Sun position at the midpoint of every hourly interval.

    Parameters
    ----------
    weather : Weather
        Weather of the site, see :func:`read_epw`.

    Returns
    -------
    pandas.DataFrame
        Indexed like ``weather.data`` (interval start), with the columns of
        :func:`pvlib.solarposition.get_solarposition` evaluated at start + 30 min:
        ``apparent_zenith``, ``zenith``, ``apparent_elevation``, ``elevation``, ``azimuth``
        [°, from north, clockwise] and ``equation_of_time`` [min]. The file's hourly pressure
        and air temperature are used for the refraction correction.
    """
    _check_weather(weather)
    pvlib = _require_pvlib("computing sun positions")
    loc = weather.location
    pressure = weather.data["atmospheric_pressure"]
    default_pressure = float(pvlib.atmosphere.alt2pres(loc.altitude))
    temperature = weather.data["temp_air"]
    position = pvlib.solarposition.get_solarposition(
        weather.midpoints,
        loc.latitude,
        loc.longitude,
        altitude=loc.altitude,
        pressure=pressure.fillna(default_pressure).to_numpy(),
        temperature=temperature.fillna(12.0).to_numpy(),
    )
    result = pd.DataFrame(position)
    result.index = weather.index
    return result


def solar_on_surface(
    weather: Weather,
    surface_tilt: float,
    surface_azimuth: float,
    albedo: float = 0.2,
    model: str = "isotropic",
) -> pd.DataFrame:
    """Beam and diffuse irradiance on a tilted plane, hour by hour.

    The horizontal irradiance of the file (``ghi``, ``dni``, ``dhi``) is transposed with
    :func:`pvlib.irradiance.get_total_irradiance`, the sun being placed at the midpoint of
    each hour (see :func:`sun_position`, apparent zenith).

    Parameters
    ----------
    weather : Weather
        Weather of the site, see :func:`read_epw`.
    surface_tilt : float
        Tilt of the surface from horizontal: 0 faces up, 90 is vertical. [°]
    surface_azimuth : float
        Direction the surface faces, from north, clockwise: 180 is south. [°]
    albedo : float, default 0.2
        Ground reflectance for the ground-reflected diffuse component. [-]
    model : str, default "isotropic"
        Sky-diffuse model: ``"isotropic"`` (uniform sky; simple and robust, the default),
        ``"perez"`` (circumsolar and horizon brightening, the most accurate for vertical
        surfaces; uses extraterrestrial DNI and relative air mass), or ``"haydavies"``,
        ``"reindl"``, ``"klucher"``.

    Returns
    -------
    pandas.DataFrame
        Indexed like ``weather.data``, columns:

        - ``poa_direct``: beam irradiance on the plane, ``dni * cos(aoi)`` [W/m² of surface]
        - ``poa_diffuse``: sky diffuse + ground-reflected irradiance [W/m² of surface]
        - ``poa_sky_diffuse``, ``poa_ground_diffuse``: the two parts of ``poa_diffuse``
          [W/m² of surface]
        - ``poa_global``: ``poa_direct + poa_diffuse`` [W/m² of surface]
        - ``solar_zenith`` (apparent), ``solar_azimuth``, ``aoi`` (angle of incidence on the
          plane) [°]

        Irradiance is clipped at 0; ``poa_direct`` is 0 when the sun is behind the plane or
        below the horizon at the hour's midpoint. Hours with missing input irradiance are NaN.

    Raises
    ------
    ValueError
        For a tilt outside 0-180°, an azimuth outside 0-360°, an albedo outside 0-1 or an
        unknown model.
    ImportError
        If pvlib is not installed.
    """
    _check_weather(weather)
    tilt = _check_range("surface_tilt", surface_tilt, 0.0, 180.0, "°")
    azimuth = _check_range("surface_azimuth", surface_azimuth, 0.0, 360.0, "°")
    rho = _check_range("albedo", albedo, 0.0, 1.0, "-")
    if not isinstance(model, str) or model not in _IRRADIANCE_MODELS:
        raise ValueError(f"model must be one of {_IRRADIANCE_MODELS}, got {model!r}")
    pvlib = _require_pvlib("computing solar irradiance on a surface")

    sun = sun_position(weather)
    zenith = sun["apparent_zenith"]
    sun_azimuth = sun["azimuth"]
    data = weather.data
    dni, ghi, dhi = data["dni"], data["ghi"], data["dhi"]
    # Day of year (UTC) as numbers: pvlib's DatetimeIndex path uses a deprecated pandas API.
    day_of_year = weather.midpoints.tz_convert("UTC").day_of_year.to_numpy(dtype=float)
    dni_extra = pd.Series(
        np.asarray(pvlib.irradiance.get_extra_radiation(day_of_year), dtype=float),
        index=data.index,
    )
    airmass = None
    if model == "perez":
        airmass = pd.Series(
            np.asarray(
                pvlib.atmosphere.get_relative_airmass(zenith.to_numpy()),
                dtype=float,
            ),
            index=data.index,
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        total = pvlib.irradiance.get_total_irradiance(
            tilt,
            azimuth,
            zenith,
            sun_azimuth,
            dni.fillna(0.0),
            ghi.fillna(0.0),
            dhi.fillna(0.0),
            dni_extra=dni_extra,
            airmass=airmass,
            albedo=rho,
            model=model,
        )
        aoi = pvlib.irradiance.aoi(tilt, azimuth, zenith, sun_azimuth)
    total = pd.DataFrame(total)

    sun_up = zenith.to_numpy() < 90.0
    facing = np.asarray(aoi, dtype=float) < 90.0
    direct = np.where(sun_up & facing, total["poa_direct"].to_numpy(dtype=float), 0.0)
    sky = np.nan_to_num(total["poa_sky_diffuse"].to_numpy(dtype=float), nan=0.0)
    ground = np.nan_to_num(total["poa_ground_diffuse"].to_numpy(dtype=float), nan=0.0)
    direct = np.clip(np.nan_to_num(direct, nan=0.0), 0.0, None)
    sky = np.clip(sky, 0.0, None)
    ground = np.clip(ground, 0.0, None)

    invalid = (dni.isna() | ghi.isna() | dhi.isna()).to_numpy()
    direct[invalid] = np.nan
    sky[invalid] = np.nan
    ground[invalid] = np.nan
    return pd.DataFrame(
        {
            "poa_direct": direct,
            "poa_diffuse": sky + ground,
            "poa_sky_diffuse": sky,
            "poa_ground_diffuse": ground,
            "poa_global": direct + sky + ground,
            "solar_zenith": zenith.to_numpy(dtype=float),
            "solar_azimuth": sun_azimuth.to_numpy(dtype=float),
            "aoi": np.asarray(aoi, dtype=float),
        },
        index=data.index,
    )


def facade_disturbances(
    weather: Weather,
    surface_azimuth: float = 180.0,
    surface_tilt: float = 90.0,
    albedo: float = 0.2,
    model: str = "isotropic",
    iam_b0: float = 0.0,
) -> pd.DataFrame:
    """Disturbances of a window: ambient temperature and solar irradiance on the glass.

    Parameters
    ----------
    weather : Weather
        Weather of the site, see :func:`read_epw`.
    surface_azimuth : float, default 180
        Direction the window faces, from north, clockwise (180 = south). [°]
    surface_tilt : float, default 90
        Tilt of the window from horizontal (90 = vertical). [°]
    albedo : float, default 0.2
        Ground reflectance. [-]
    model : str, default "isotropic"
        Sky-diffuse model, see :func:`solar_on_surface`.
    iam_b0 : float, default 0
        ASHRAE incidence-angle coefficient of the glazing, see :func:`glazing_transmitted`;
        0 gives the irradiance incident on the glass (no angle dependence). [-]

    Returns
    -------
    pandas.DataFrame
        Indexed like ``weather.data``, columns ``temp_air`` [°C], ``direct_solar`` and
        ``diffuse_solar`` [W/m² of window]: incident on the glass, or with ``iam_b0 > 0``
        weighted by the glazing's transmission relative to normal incidence.
    """
    solar = solar_on_surface(weather, surface_tilt, surface_azimuth, albedo=albedo, model=model)
    direct, diffuse = glazing_transmitted(solar, iam_b0, surface_tilt)
    return pd.DataFrame(
        {
            "temp_air": weather.data["temp_air"],
            "direct_solar": direct,
            "diffuse_solar": diffuse,
        },
        index=weather.data.index,
    )


def glazing_transmitted(
    solar: pd.DataFrame, iam_b0: float, surface_tilt: float = 90.0
) -> tuple[np.ndarray, np.ndarray]:
    """Beam and diffuse irradiance weighted by the glazing's incidence-angle dependence.

    A window's solar heat gain coefficient and visible transmittance are rated at normal
    incidence and fall as the angle of incidence grows (ASHRAE Handbook of Fundamentals,
    ch. 15, angular SHGC of glazings). With the ASHRAE incidence-angle modifier
    ``K(aoi) = 1 - b0 (1/cos(aoi) - 1)`` (:func:`pvlib.iam.ashrae`, 0 beyond its root), the
    beam becomes ``poa_direct * K(aoi)``; the sky and ground diffuse parts are multiplied by
    the hemispherical averages of ``K`` (:func:`pvlib.iam.marion_diffuse`). The result is the
    irradiance that, multiplied by the normal-incidence SHGC (eq. 10) or daylight coefficient
    (eq. 11), gives the gain through the real glazing.

    Parameters
    ----------
    solar : pandas.DataFrame
        Output of :func:`solar_on_surface` (``poa_direct``, ``poa_sky_diffuse``,
        ``poa_ground_diffuse``, ``aoi``).
    iam_b0 : float
        ASHRAE coefficient ``b0``: 0 = no angle dependence; about 0.1 fits clear single and
        0.15-0.2 clear double glazing's angular SHGC. [-]
    surface_tilt : float, default 90
        Tilt of the window (for the diffuse averages). [°]

    Returns
    -------
    tuple of ndarray
        Weighted beam and diffuse irradiance [W/m² of window].
    """
    _check_range("iam_b0", iam_b0, 0.0, 1.0, "-")
    direct = solar["poa_direct"].to_numpy(dtype=float)
    sky = solar["poa_sky_diffuse"].to_numpy(dtype=float)
    ground = solar["poa_ground_diffuse"].to_numpy(dtype=float)
    if iam_b0 == 0.0:
        return direct, sky + ground
    pvlib = _require_pvlib("the glazing's incidence-angle modifier")
    aoi = np.clip(solar["aoi"].to_numpy(dtype=float), 0.0, 90.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.nan_to_num(np.asarray(pvlib.iam.ashrae(aoi, b=iam_b0), dtype=float), nan=0.0)
    diffuse = pvlib.iam.marion_diffuse("ashrae", surface_tilt, b=iam_b0)
    return direct * k, sky * float(diffuse["sky"]) + ground * float(diffuse["ground"])


# --------------------------------------------------------------------------- helpers


def _converted(
    raw: pd.DataFrame,
    fields: dict[str, tuple[str, float]],
    valid: Callable[[np.ndarray, str], np.ndarray],
) -> dict[str, np.ndarray]:
    """The :data:`WEATHER_COLUMNS` of a parsed TMY file, in this module's units.

    ``fields`` maps a column to its field of ``raw`` and the factor to this module's unit;
    values where ``valid(field, column)`` is false (missing codes) and the columns the format
    lacks are NaN.
    """
    values = {}
    for name in WEATHER_COLUMNS:
        if name not in fields:
            values[name] = np.full(len(raw), np.nan)
            continue
        column, factor = fields[name]
        field = raw[column].to_numpy(dtype=float)
        with np.errstate(invalid="ignore"):
            values[name] = np.where(valid(field, name), field * factor, np.nan)
    return values


def _require_pvlib(purpose: str) -> ModuleType:
    """Import pvlib lazily (optional extra ``weather``)."""
    try:
        import pvlib
        import pvlib.iotools
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"pvlib is needed for {purpose}; install lookupmpc[weather]") from exc
    return pvlib


def _check_year_and_gap(year: int, max_gap: int) -> tuple[int, int]:
    """Validate the ``year`` and ``max_gap`` arguments of the readers."""
    if isinstance(year, bool) or not isinstance(year, int | np.integer):
        raise TypeError(f"year must be an int, got {type(year).__name__} {year!r}")
    if not 1 <= int(year) <= 9999:
        raise ValueError(f"year must be in 1..9999, got {year!r}")
    if isinstance(max_gap, bool) or not isinstance(max_gap, int | np.integer):
        raise TypeError(f"max_gap must be an int [h], got {type(max_gap).__name__} {max_gap!r}")
    if max_gap < 0:
        raise ValueError(f"max_gap must be >= 0 [h], got {max_gap!r}")
    return int(year), int(max_gap)


def _existing_file(path: str | os.PathLike[str], kind: str) -> Path:
    """Check that ``path`` names an existing file of format ``kind``."""
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or path-like, got {type(path).__name__} {path!r}")
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"{kind} file not found: {os.fspath(path)!r}")
    return file


def _assemble(
    times: pd.DataFrame,
    values: dict[str, np.ndarray],
    source_year: np.ndarray,
    location: Location,
    year: int,
    max_gap: int,
    kind: str,
) -> Weather:
    """Build a :class:`Weather` from per-record values (missing already NaN), in file order.

    ``times`` has the records' ``month``, ``day`` and hour-ending ``hour`` (1-24).
    """
    index = _hour_beginning_index(times, year, location.tz, kind=kind)
    data = pd.DataFrame({name: values[name] for name in WEATHER_COLUMNS}, index=index)
    years = pd.Series(np.asarray(source_year, dtype=int), index=index, name="source_year")
    order = np.argsort(index.asi8, kind="stable")
    data = data.iloc[order]
    years = years.iloc[order]
    data.index = pd.DatetimeIndex(data.index, freq="infer")
    years.index = data.index
    missing = data.isna()
    data = _fill_short_gaps(data, max_gap)
    filled = missing & data.notna()
    return Weather(data=data, location=location, source_year=years, filled=filled)


def _tmy3_hour_start(raw: pd.DataFrame, path: str) -> pd.DatetimeIndex:
    """Start of the hour of every TMY3 record (naive, local standard time).

    Built from the file's date and hour-ending time columns (``24:00`` and, in SolarAnywhere
    files, ``00:00`` end the day), not from pvlib's index (see :func:`read_tmy3`).
    """
    try:
        date = pd.to_datetime(raw["Date (MM/DD/YYYY)"].astype(str).str.strip(), format="%m/%d/%Y")
        clock = raw["Time (HH:MM)"].astype(str).str.strip().str.split(":", n=1, expand=True)
        hours = clock[0].astype(int).to_numpy()
        minutes = clock[1].astype(int).to_numpy()
    except (KeyError, ValueError) as exc:
        raise ValueError(f"TMY3 file {path!r} has an invalid date or time: {exc}") from exc
    off_hour = np.flatnonzero(minutes != 0)
    if len(off_hour):
        first = int(off_hour[0])
        raise ValueError(
            f"TMY3 file {path!r} has a record at {raw['Date (MM/DD/YYYY)'].iloc[first]} "
            f"{raw['Time (HH:MM)'].iloc[first]} that is not on the hour; only hourly files "
            "are supported"
        )
    stamp = pd.DatetimeIndex(date) + pd.to_timedelta(hours, unit="h")
    return stamp - pd.Timedelta(hours=1)


def _bundled_name(text: str) -> str:
    """File name of the bundled weather file ``text`` names, or "" if it names none."""
    key = text.strip().lower().replace(" ", "_").replace("-", "_")
    return BUNDLED_EPW.get(key, "")


def _resolve(path_or_name: str | os.PathLike[str]) -> tuple[Path | None, str]:
    """Return (filesystem path or None, bundled file name or "") for ``path_or_name``."""
    if not isinstance(path_or_name, str | os.PathLike):
        raise TypeError(
            "path_or_name must be a str or path-like, got "
            f"{type(path_or_name).__name__} {path_or_name!r}"
        )
    if isinstance(path_or_name, str) and _bundled_name(path_or_name):
        return None, _bundled_name(path_or_name)
    path = Path(path_or_name)
    if path.exists():
        return path, ""
    text = os.fspath(path_or_name)
    looks_like_name = isinstance(path_or_name, str) and not (
        os.sep in text or "/" in text or "." in text
    )
    if looks_like_name:
        raise ValueError(
            f"path_or_name {path_or_name!r} is neither a file nor a bundled weather name; "
            f"expected a path to an .epw/.epw.gz file or one of {bundled_weather()}"
        )
    raise FileNotFoundError(f"EPW file not found: {text!r}")


@contextmanager
def _open_epw(path_or_name: str | os.PathLike[str]) -> Iterator[IO[str]]:
    """Open an EPW file (plain or gzip, on disk or bundled) as text."""
    path, bundled = _resolve(path_or_name)
    if path is None:
        resource = resources.files("lookupmpc") / "data" / bundled
        with resource.open("rb") as raw, _text(raw, gzipped=True) as handle:
            yield handle
        return
    with path.open("rb") as raw:
        magic = raw.read(2)
        raw.seek(0)
        with _text(raw, gzipped=magic == b"\x1f\x8b") as handle:
            yield handle


@contextmanager
def _text(raw: IO[bytes], gzipped: bool) -> Iterator[IO[str]]:
    # EPW files are ASCII in practice; latin-1 never fails on stray bytes in comments.
    if gzipped:
        with (
            gzip.GzipFile(fileobj=raw, mode="rb") as unzipped,
            io.TextIOWrapper(unzipped, encoding="latin-1") as text,
        ):
            yield text
    else:
        with io.TextIOWrapper(raw, encoding="latin-1") as text:
            yield text


def _hour_beginning_index(
    raw: pd.DataFrame, year: int, tz: timezone, kind: str = "EPW"
) -> pd.DatetimeIndex:
    """Build the hour-beginning index of hour-ending records, all re-labelled onto ``year``.

    ``raw`` has the ``month``, ``day`` and ``hour`` (1-24, hour ending) of every record;
    ``kind`` names the file format in error messages.
    """
    month = raw["month"].to_numpy(dtype=int)
    day = raw["day"].to_numpy(dtype=int)
    hour = raw["hour"].to_numpy(dtype=int)
    if len(hour) == 0:
        raise ValueError(f"{kind} file has no data rows")
    bad = (hour < 1) | (hour > 24)
    if bad.any():
        raise ValueError(f"{kind} field hour must be in 1..24, got {int(hour[bad][0])}")
    leap_rows = (month == 2) & (day == 29)
    if leap_rows.any() and not calendar.isleap(year):
        raise ValueError(
            f"year={year} is not a leap year but the {kind} file has 29 February; "
            "choose a leap year (e.g. 2020)"
        )
    spans_leap_day = ((month == 2) & (day == 28)).any() and ((month == 3) & (day == 1)).any()
    if calendar.isleap(year) and not leap_rows.any() and spans_leap_day:
        raise ValueError(
            f"year={year} is a leap year but the {kind} file has no 29 February, which would "
            "leave a 24 h hole in the index; choose a non-leap year (e.g. 2021)"
        )
    try:
        naive = pd.to_datetime(
            pd.DataFrame({"year": year, "month": month, "day": day, "hour": hour - 1})
        )
    except ValueError as exc:
        raise ValueError(f"{kind} file has an invalid month/day for year={year}: {exc}") from exc
    index = pd.DatetimeIndex(naive).tz_localize(tz)
    if index.has_duplicates:
        first = index[index.duplicated()][0]
        raise ValueError(
            f"{kind} file has more than one record for {first} (hour-beginning); only hourly "
            "files are supported"
        )
    return index


def _fill_short_gaps(data: pd.DataFrame, max_gap: int) -> pd.DataFrame:
    """Linearly interpolate runs of at most ``max_gap`` NaN between two valid values."""
    if max_gap == 0 or not data.isna().to_numpy().any():
        return data
    out = data.copy()
    hours = (data.index - data.index[0]) / pd.Timedelta(hours=1)
    x = np.asarray(hours, dtype=float)
    for name in data.columns:
        values = data[name].to_numpy(dtype=float)
        isnan = np.isnan(values)
        if not isnan.any() or isnan.all():
            continue
        fill = np.zeros(len(values), dtype=bool)
        for start, stop in _nan_runs(isnan):
            inside = start > 0 and stop < len(values)
            if inside and stop - start <= max_gap:
                fill[start:stop] = True
        if fill.any():
            valid = ~isnan
            values = values.copy()
            values[fill] = np.interp(x[fill], x[valid], values[valid])
            out[name] = values
    return out


def _nan_runs(isnan: np.ndarray[Any, np.dtype[np.bool_]]) -> list[tuple[int, int]]:
    """Half-open [start, stop) index ranges of consecutive True values."""
    padded = np.concatenate(([False], isnan, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _check_range(name: str, value: float, low: float, high: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number [{unit}], got {type(value).__name__} {value!r}")
    number = float(value)
    if not low <= number <= high:
        raise ValueError(f"{name} must be in [{low:g}, {high:g}] [{unit}], got {value!r}")
    return number


def _check_weather(weather: Weather) -> None:
    if not isinstance(weather, Weather):
        raise TypeError(f"weather must be a Weather (see read_epw), got {type(weather).__name__}")
