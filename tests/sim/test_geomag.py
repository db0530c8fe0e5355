"""The geomagnetic model against both official WMM2025 test tables, and its interpolation."""
from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from insfusion import geomag


def _table(path):
    rows = [[float(x) for x in line.split()] for line in path.read_text().splitlines()
            if line.strip() and not line.startswith("#")]
    return np.array(rows)


def _field_nT(rows):
    return geomag.field_ned_T(np.radians(rows[:, 2]), np.radians(rows[:, 3]), rows[:, 1] * 1000.0,
                              rows[:, 0]) / 1e-9


def test_official_table_12_points_at_0p1_nT(wmm_dir):
    rows = _table(wmm_dir / "WMM2025_TEST_VALUES.txt")
    assert rows.shape[0] == 12
    f = _field_nT(rows)
    # X, Y, Z and H, F as published, rounded to 0.1 nT
    h = np.hypot(f[:, 0], f[:, 1])
    total = np.linalg.norm(f, axis=1)
    got = np.column_stack([f, h, total])
    np.testing.assert_array_less(np.abs(got - rows[:, 4:9]), 0.05 + 1e-6)
    # inclination and declination to 0.01 deg
    incl = np.degrees(np.arctan2(f[:, 2], h))
    decl = np.degrees(np.arctan2(f[:, 1], f[:, 0]))
    np.testing.assert_array_less(np.abs(incl - rows[:, 9]), 0.005 + 1e-9)
    np.testing.assert_array_less(np.abs(decl - rows[:, 10]), 0.005 + 1e-9)


def test_official_table_100_points(wmm_dir):
    rows = _table(wmm_dir / "WMM2025_TestValues_100.txt")
    assert rows.shape[0] == 100
    f = _field_nT(rows)
    np.testing.assert_array_less(np.abs(f - rows[:, 4:7]), 2e-3)     # values given to 1e-6 nT


def test_one_point_and_datetime_input():
    when = dt.datetime(2027, 7, 2, 12, 0, tzinfo=dt.timezone.utc)     # 2027.5
    one = geomag.field_ned_T(np.radians(-80.0), np.radians(240.0), 100e3, when)
    assert one.shape == (3,)
    # row 12 of the official table: 2027.5, 100 km, 80 S, 240 E
    np.testing.assert_allclose(one / 1e-9, [5984.0, 14760.1, -49317.7], atol=0.05 + 1e-6)


def test_decimal_year():
    assert geomag.decimal_year(dt.datetime(2025, 7, 2, 12)) == 2025.5
    assert geomag.decimal_year(dt.datetime(2024, 1, 1)) == 2024.0
    assert geomag.decimal_year(dt.date(2026, 1, 1)) == 2026.0
    # leap year: 2024-07-02T00:00 is day 183 of 366
    assert geomag.decimal_year(dt.datetime(2024, 7, 2, tzinfo=dt.timezone.utc)) == pytest.approx(2024.5)
    # time zones are converted to UTC
    plus3 = dt.timezone(dt.timedelta(hours=3))
    assert geomag.decimal_year(dt.datetime(2025, 1, 1, 3, tzinfo=plus3)) == 2025.0


def test_decimal_years_after_a_time_equal_decimal_year_of_each_time():
    plus3 = dt.timezone(dt.timedelta(hours=3))
    for start in (dt.datetime(2025, 7, 2, 12), dt.datetime(2024, 12, 31, 23, 59, 0),   # the second crosses New Year
                  dt.datetime(2025, 1, 1, 2, 59, 30, tzinfo=plus3)):                    # and this one back into 2024
        seconds = np.array([-40.0, 0.0, 0.25, 59.5, 60.0, 3600.0, 1800.123456])
        years = geomag.decimal_years_after(start, seconds)
        one_by_one = [geomag.decimal_year(start + dt.timedelta(seconds=float(t))) for t in seconds]
        np.testing.assert_allclose(years, one_by_one, rtol=0, atol=1e-12)   # a microsecond is 3e-14 yr
    assert geomag.decimal_years_after(dt.datetime(2024, 12, 31, 23, 59), np.array([60.0]))[0] == 2025.0
    start = dt.datetime(2024, 12, 31, 23, 59)
    grid = geomag.decimal_years_after(start, np.array([[0.0, 60.0], [30.0, 120.0]]))   # any shape
    assert grid.shape == (2, 2) and grid[0, 1] == 2025.0 and grid[1, 1] > 2025.0 > grid[1, 0]
    assert float(geomag.decimal_years_after(start, 60.0)) == 2025.0
    with pytest.raises(ValueError, match="finite"):
        geomag.decimal_years_after(start, np.array([0.0, np.nan]))


def test_model_chosen_by_date():
    assert geomag.model_epoch(2014.99) == 2010
    assert geomag.model_epoch(2017.0) == 2015
    assert geomag.model_epoch(2024.5) == 2020
    assert geomag.model_epoch(2030.0) == 2025
    with pytest.raises(ValueError, match="2010.0 to 2030.0"):
        geomag.field_ned_T(0.0, 0.0, 0.0, 2031.0)
    # the field at one place differs between models' epochs by the secular variation (tens of nT/yr)
    a = geomag.field_ned_T(0.9, 0.5, 0.0, 2024.99)
    b = geomag.field_ned_T(0.9, 0.5, 0.0, 2025.0)
    assert np.linalg.norm(a - b) < 500e-9


def test_interpolated_path_matches_exact_evaluation():
    """Large arrays go through the grid interpolation: its error stays below 0.05 nT."""
    rng = np.random.default_rng(3)
    n = 3000
    lat = np.radians(53.9 + rng.uniform(-0.4, 0.4, n))
    lon = np.radians(27.5 + rng.uniform(-0.6, 0.6, n))
    h = rng.uniform(-100.0, 3000.0, n)
    years = 2026.4 + rng.uniform(0.0, 0.02, n)
    fast = geomag.field_ned_T(lat, lon, h, years)
    idx = rng.choice(n, 120, replace=False)
    exact = np.array([geomag.field_ned_T(lat[i], lon[i], h[i], years[i]) for i in idx])
    assert np.abs(fast[idx] - exact).max() < 0.05e-9


def test_broadcasting_and_shape():
    lat = np.radians(np.linspace(50, 51, 6)).reshape(2, 3)
    out = geomag.field_ned_T(lat, 0.4, 200.0, 2026.0)
    assert out.shape == (2, 3, 3)
    assert np.all(np.isfinite(out))
    with pytest.raises(ValueError, match="non-finite"):
        geomag.field_ned_T(np.nan, 0.0, 0.0, 2026.0)
