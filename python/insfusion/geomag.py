"""Geomagnetic field from the World Magnetic Model, through the `pygeomag` package.

pygeomag ships the WMM coefficients of 2010, 2015 (v2), 2020 and 2025; the model is chosen by
the date (each is valid for five years from its epoch; 2030.0 still belongs to WMM2025).

    field_ned_T(lat_rad, lon_rad, height_m, when) -> (..., 3) field in NED, tesla
    decimal_year(datetime) -> float
    decimal_years_after(datetime, seconds) -> decimal years of the times that many seconds later

`when` is a datetime (naive = UTC), a date, a decimal year, or an array of decimal years that
broadcasts with the positions. Heights are above the WGS-84 ellipsoid.

Speed: pygeomag evaluates one point at a time (about 0.1 ms). Up to DIRECT_MAX points, or when
the points are spread too widely for a small grid, every point is evaluated exactly. Otherwise
the field is evaluated on a grid over the points' bounding box - spacing GRID_STEP_DEG in
latitude and longitude, GRID_STEP_HEIGHT_M in height, at the earliest and latest date of each
model - and interpolated: trilinearly in position, linearly in time. Time interpolation is exact
(the WMM's Gauss coefficients are linear in time within a model); the position interpolation
error is below 0.05 nT at this spacing (the main field's shortest wavelength is thousands of km;
tests/sim/test_geomag.py measures it against the exact evaluation).
"""
from __future__ import annotations

import datetime as dt
import math
from functools import lru_cache

import numpy as np

DIRECT_MAX = 16               # up to this many points (the smallest grid's nodes): every one evaluated
GRID_STEP_DEG = 0.1
GRID_STEP_HEIGHT_M = 1000.0
MODEL_EPOCHS = (2010, 2015, 2020, 2025)
_COEFFICIENT_FILES = {2010: "wmm/WMM_2010.COF", 2015: "wmm/WMM_2015v2.COF",
                      2020: "wmm/WMM_2020.COF", 2025: "wmm/WMM_2025.COF"}
NT = 1e-9
# The filter's time scale from a run's start (the batch engine's model field along the route and
# the streaming navigator's): decimal year = decimal_year(start) + t_s / JULIAN_YEAR_S.
JULIAN_YEAR_S = 365.25 * 86400.0


def _naive_utc(when: dt.datetime | dt.date) -> dt.datetime:
    """A UTC time as a naive datetime (naive datetimes are taken as UTC; a date as its midnight)."""
    if isinstance(when, dt.datetime):
        return when.astimezone(dt.timezone.utc).replace(tzinfo=None) if when.tzinfo is not None else when
    if isinstance(when, dt.date):
        return dt.datetime(when.year, when.month, when.day)
    raise TypeError(f"decimal_year: expected a datetime or date, got {type(when).__name__}")


def _year_span(year: int) -> tuple[dt.datetime, float]:
    """The start of a year and its length in seconds."""
    start = dt.datetime(year, 1, 1)
    return start, (dt.datetime(year + 1, 1, 1) - start).total_seconds()


def decimal_year(when: dt.datetime | dt.date) -> float:
    """Decimal year of a UTC time (naive datetimes are taken as UTC), e.g. 2025-07-02T12:00 ->
    2025.5: the year plus the elapsed fraction of it, to the second."""
    when = _naive_utc(when)
    start, length_s = _year_span(when.year)
    return when.year + (when - start).total_seconds() / length_s


def decimal_years_after(when: dt.datetime | dt.date, seconds) -> np.ndarray:
    """The decimal year of the UTC times `seconds` (any shape, finite) of elapsed time after
    `when`: at once within when's year, the times outside it one by one."""
    when = _naive_utc(when)
    seconds = np.asarray(seconds, dtype=float)
    if not np.all(np.isfinite(seconds)):
        raise ValueError("decimal_years_after: expected finite seconds")
    start, length_s = _year_span(when.year)
    into_s = (when - start).total_seconds() + seconds
    years = np.asarray(when.year + into_s / length_s, dtype=float)
    for i in np.flatnonzero((into_s < 0.0) | (into_s >= length_s)):
        years.flat[i] = decimal_year(when + dt.timedelta(seconds=float(seconds.flat[i])))
    return years


def model_epoch(year: float) -> int:
    """Epoch of the WMM that covers a decimal year (ValueError outside 2010.0-2030.0)."""
    if not (2010.0 <= year <= 2030.0) or not math.isfinite(year):
        raise ValueError(f"geomagnetic model: no WMM for the date {year:.3f}; pygeomag covers "
                         "2010.0 to 2030.0")
    return min(int(year // 5) * 5, 2025)


@lru_cache(maxsize=None)
def _model(epoch: int):
    from pygeomag import GeoMag
    return GeoMag(coefficients_file=_COEFFICIENT_FILES[epoch])


def _direct_nT(epoch: int, lat_deg, lon_deg, alt_km, years) -> np.ndarray:
    model = _model(epoch)
    out = np.empty((len(lat_deg), 3))
    for i, (la, lo, h, y) in enumerate(zip(lat_deg, lon_deg, alt_km, years)):
        r = model.calculate(glat=float(la), glon=float(lo), alt=float(h), time=float(y),
                            allow_date_outside_lifespan=True)
        out[i] = (r.x, r.y, r.z)
    return out


def _wrap_lon_deg(lon):
    return (np.asarray(lon) + 180.0) % 360.0 - 180.0


def _grid_axis(values, step):
    lo, hi = float(values.min()), float(values.max())
    n = max(2, int(math.ceil((hi - lo) / step - 1e-9)) + 1)
    if hi == lo:
        hi = lo + step
    return np.linspace(lo, hi, n)


def _axis_weights(axis, values):
    i = np.clip(np.searchsorted(axis, values, side="right") - 1, 0, axis.size - 2)
    w = (values - axis[i]) / (axis[i + 1] - axis[i])
    return i, w


def _interpolated_nT(epoch: int, lat_deg, lon_deg, alt_km, years) -> np.ndarray | None:
    """Grid evaluation and interpolation, or None when the grid would not be smaller."""
    lon_ref = float(lon_deg[0])
    lon_u = lon_ref + _wrap_lon_deg(lon_deg - lon_ref)        # unwrapped around the first point
    lat_ax = _grid_axis(lat_deg, GRID_STEP_DEG)
    lon_ax = _grid_axis(lon_u, GRID_STEP_DEG)
    h_ax = _grid_axis(alt_km, GRID_STEP_HEIGHT_M / 1000.0)
    t_nodes = np.unique([years.min(), years.max()])
    n_grid = lat_ax.size * lon_ax.size * h_ax.size * t_nodes.size
    if n_grid >= lat_deg.size:
        return None
    la, lo, hh = np.meshgrid(lat_ax, lon_ax, h_ax, indexing="ij")
    shape = la.shape
    grids = [_direct_nT(epoch, la.ravel(), _wrap_lon_deg(lo.ravel()), hh.ravel(),
                        np.full(la.size, t)).reshape(shape + (3,)) for t in t_nodes]
    (i, wi), (j, wj), (k, wk) = (_axis_weights(lat_ax, lat_deg), _axis_weights(lon_ax, lon_u),
                                 _axis_weights(h_ax, alt_km))

    def trilinear(g):
        out = np.zeros((lat_deg.size, 3))
        for di, fi in ((0, 1.0 - wi), (1, wi)):
            for dj, fj in ((0, 1.0 - wj), (1, wj)):
                for dk, fk in ((0, 1.0 - wk), (1, wk)):
                    out += (fi * fj * fk)[:, None] * g[i + di, j + dj, k + dk]
        return out

    if t_nodes.size == 1:
        return trilinear(grids[0])
    f0, f1 = trilinear(grids[0]), trilinear(grids[1])
    s = ((years - t_nodes[0]) / (t_nodes[1] - t_nodes[0]))[:, None]
    return f0 + s * (f1 - f0)


def _years(when) -> np.ndarray:
    if isinstance(when, (dt.datetime, dt.date)):
        return np.asarray(decimal_year(when))
    if isinstance(when, (list, tuple)) and when and isinstance(when[0], (dt.datetime, dt.date)):
        return np.array([decimal_year(w) for w in when])
    years = np.asarray(when, dtype=float)
    return years


def field_ned_T(lat_rad, lon_rad, height_m, when) -> np.ndarray:
    """WMM main field in NED (tesla), shape broadcast(lat, lon, h, when) + (3,)."""
    lat, lon, h, years = np.broadcast_arrays(np.asarray(lat_rad, dtype=float),
                                             np.asarray(lon_rad, dtype=float),
                                             np.asarray(height_m, dtype=float), _years(when))
    shape = lat.shape
    lat_deg = np.degrees(lat).ravel()
    lon_deg = _wrap_lon_deg(np.degrees(lon).ravel())
    alt_km = h.ravel() / 1000.0
    years = years.ravel()
    for name, a in (("lat_rad", lat_deg), ("lon_rad", lon_deg), ("height_m", alt_km), ("time", years)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"geomagnetic model: {name} has non-finite values")
    if np.any(np.abs(lat_deg) > 90.0):
        raise ValueError("geomagnetic model: latitude outside [-pi/2, pi/2]")
    epochs = np.array([model_epoch(y) for y in np.unique(years)])
    out = np.empty((lat_deg.size, 3))
    if epochs.size == 1:
        groups = [(int(epochs[0]), slice(None))]
    else:
        per_point = np.minimum((years // 5).astype(int) * 5, 2025)
        groups = [(int(e), per_point == e) for e in np.unique(per_point)]
    for epoch, sel in groups:
        args = (lat_deg[sel], lon_deg[sel], alt_km[sel], years[sel])
        result = None
        if args[0].size > DIRECT_MAX:
            result = _interpolated_nT(epoch, *args)
        out[sel] = _direct_nT(epoch, *args) if result is None else result
    return (out * NT).reshape(shape + (3,))
