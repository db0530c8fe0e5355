"""PX4 ULog reader on the two real stationary logs: units, frames, clocks, peer attitude."""
import datetime as dt
import math

import numpy as np
import pygeomag
import pytest

from insfusion.dataset import DatasetError
from insfusion.io import describe, load
from insfusion.io.px4 import read_px4


@pytest.fixture(scope="module")
def cube(cubeorange_ulg):
    return read_px4(cubeorange_ulg)


@pytest.fixture(scope="module")
def fmu(fmuv5_ulg):
    return read_px4(fmuv5_ulg)


def tilt_deg(f):
    """Roll and pitch (deg) of a body-FRD specific force at rest: f = C_bn (0, 0, -g)."""
    roll = math.degrees(math.atan2(-f[1], -f[2]))
    pitch = math.degrees(math.atan2(f[0], math.hypot(f[1], f[2])))
    return roll, pitch


def still(ds, t0, t1):
    s = (ds.imu.t_s >= t0) & (ds.imu.t_s <= t1)
    return ds.imu.accel_m_s2[s], ds.imu.gyro_rad_s[s]


def test_cubeorange_rates_and_span(cube):
    t = cube.imu.t_s
    assert t[0] == 0.0
    assert 6.0 < t[-1] < 7.0                      # about 6.5 s of data
    assert 190 < 1 / np.median(np.diff(t)) < 215  # sensor_combined about 200 Hz
    assert 4.5 < 1 / np.median(np.diff(cube.gnss.t_s)) < 5.5
    assert 45 < 1 / np.median(np.diff(cube.mag.t_s)) < 55
    assert any("161" in n and "gap" in n for n in cube.notes)   # the logger's 161 ms hole


def test_cubeorange_at_rest_accel_points_down_gyro_zero(cube):
    a, g = still(cube, 0.0, 10.0)
    f = a.mean(axis=0)
    assert abs(np.linalg.norm(f) - 9.8) < 0.3
    assert f[2] < -9.4 and np.hypot(f[0], f[1]) < 0.5      # FRD: specific force up = -z
    assert np.linalg.norm(g.mean(axis=0)) < 0.01            # rad/s
    assert np.std(a, axis=0).max() < 0.2


def test_cubeorange_gnss_position_units(cube):
    g = cube.gnss
    assert np.all(np.abs(np.degrees(g.lat_rad) - 63.417) < 0.01)
    assert np.all(np.abs(np.degrees(g.lon_rad) - 10.408) < 0.01)
    assert np.all((g.height_m > 90) & (g.height_m < 120))   # ellipsoidal (MSL 63-67 m + ~40 m)
    assert np.all(np.linalg.norm(g.vel_ned_m_s, axis=1) < 0.5)
    assert np.all((g.std_ned_m > 0.5) & (g.std_ned_m < 20))
    assert np.all(g.std_ned_m[:, 0] == g.std_ned_m[:, 1])   # eph for N and E


def test_cubeorange_start_time_from_gps(cube):
    t = cube.start_time_utc
    assert t.tzinfo is not None and t.utcoffset() == dt.timedelta(0)
    assert t.date() == dt.date(2021, 4, 21)
    assert not cube.start_time_assumed


def test_cubeorange_magnetometer_reads_087_of_model(cube):
    b = np.linalg.norm(cube.mag.field_b_T, axis=1).mean()
    assert 40e-6 < b < 50e-6                                  # tesla, not gauss
    model = pygeomag.GeoMag(coefficients_file="wmm/WMM_2020.COF").calculate(
        glat=63.417, glon=10.408, alt=0.1, time=2021.30)
    ratio = b / (model.f * 1e-9)
    assert 0.84 < ratio < 0.90                                # the README's "about 0.87"


def test_fmuv5_magnetometer_matches_model(fmu):
    b = np.linalg.norm(fmu.mag.field_b_T, axis=1).mean()
    model = pygeomag.GeoMag(coefficients_file="wmm/WMM_2020.COF").calculate(
        glat=31.7534, glon=119.9146, alt=0.0, time=2023.83)
    assert 0.97 < b / (model.f * 1e-9) < 1.05


def test_cubeorange_roll_pitch_agree_with_px4_attitude(cube):
    roll, pitch = tilt_deg(still(cube, 0.0, 10.0)[0].mean(axis=0))
    e = np.degrees(cube.orientation.euler_rad())
    assert abs(roll - np.mean(e[:, 0])) < 1.0
    assert abs(pitch - np.mean(e[:, 1])) < 1.0
    assert "peer" in cube.orientation.source


def test_fmuv5_still_windows_and_attitude(fmu):
    # this log is handled between about 1.4 s and 7.2 s (rates up to 14 rad/s): only the ends
    # are still; PX4's attitude is logged from about 3.4 s on
    for t0, t1 in ((0.0, 1.2), (7.6, 9.0)):
        a, g = still(fmu, t0, t1)
        f = a.mean(axis=0)
        assert abs(np.linalg.norm(f) - 9.8) < 0.2 and f[2] < -9.6
        assert np.linalg.norm(g.mean(axis=0)) < 0.01
    roll, pitch = tilt_deg(still(fmu, 7.6, 9.0)[0].mean(axis=0))
    o = fmu.orientation
    e = np.degrees(o.euler_rad()[(o.t_s >= 7.6) & (o.t_s <= 9.0)])
    assert e.shape[0] > 10
    assert abs(roll - e[:, 0].mean()) < 1.0 and abs(pitch - e[:, 1].mean()) < 1.0
    assert np.max(np.abs(fmu.imu.gyro_rad_s)) > 5.0        # the handling is there, not filtered
    assert any("clipping" in n for n in fmu.notes)


def test_fmuv5_gnss_and_second_magnetometer_noted(fmu):
    assert np.all(np.abs(np.degrees(fmu.gnss.lat_rad) - 31.7534) < 0.01)
    assert np.all(np.abs(np.degrees(fmu.gnss.lon_rad) - 119.9146) < 0.01)
    assert fmu.start_time_utc.date() == dt.date(2023, 10, 31)
    assert any("other instance" in n for n in fmu.notes)


def test_vehicle_imu_path(cubeorange_ulg, cube, monkeypatch):
    # logged at 2 Hz in this log, each message holding its own 5 ms: refused as an INS input ...
    with pytest.raises(DatasetError, match=r"topic vehicle_imu: 12 samples at 2 Hz .* 99 % of the motion"):
        read_px4(cubeorange_ulg, imu_topic="vehicle_imu")
    # ... while its conversion (delta / delta_dt, units, axes) agrees with sensor_combined's
    import insfusion.io.px4 as px4
    monkeypatch.setattr(px4, "MIN_IMU_COVERAGE", 0.0)
    vi = read_px4(cubeorange_ulg, imu_topic="vehicle_imu")
    assert vi.imu.t_s.size < 20
    assert np.allclose(vi.imu.accel_m_s2.mean(axis=0), cube.imu.accel_m_s2.mean(axis=0), atol=0.1)
    assert np.allclose(vi.imu.gyro_rad_s.mean(axis=0), cube.imu.gyro_rad_s.mean(axis=0), atol=0.005)


def test_mounting_rotation_applied_to_everything(cubeorange_ulg, cube):
    flipped = read_px4(cubeorange_ulg, mounting_rpy_deg=(180.0, 0.0, 0.0))
    assert np.allclose(flipped.imu.accel_m_s2[:, 2], -cube.imu.accel_m_s2[:, 2])
    assert np.allclose(flipped.imu.accel_m_s2[:, 1], -cube.imu.accel_m_s2[:, 1])
    assert np.allclose(flipped.mag.field_b_T[:, 0], cube.mag.field_b_T[:, 0])
    # the body is now upside down relative to the IMU: roll differs by 180 deg
    d = np.degrees(flipped.orientation.euler_rad()[:, 0] - cube.orientation.euler_rad()[:, 0])
    assert np.allclose(np.abs((d + 180) % 360 - 180), 180, atol=1e-6)
    assert flipped.C_b_imu is not None


def test_load_detects_and_describe_summarises(cubeorange_ulg):
    ds = load(cubeorange_ulg)
    text = describe(ds)
    for word in ("IMU:", "GNSS:", "magnetometer:", "Hz", "gap", "notes:", "2021-04-21"):
        assert word in text


def test_errors_are_dataset_errors(tmp_path, cubeorange_ulg):
    bad = tmp_path / "broken.ulg"
    bad.write_bytes(b"not a ulog at all" * 10)
    with pytest.raises(DatasetError, match="broken.ulg"):
        read_px4(bad)
    with pytest.raises(DatasetError, match="imu_topic"):
        read_px4(cubeorange_ulg, imu_topic="sensor_accel")
    with pytest.raises(DatasetError, match="not understood"):
        load(cubeorange_ulg, mountng_rpy_deg=(0, 0, 0))
    with pytest.raises(DatasetError, match="mounting_rpy_deg"):
        read_px4(cubeorange_ulg, mounting_rpy_deg=(1, 2))


def test_a_timestamp_sample_of_zero_falls_back_to_the_publication_time(cubeorange_ulg, monkeypatch):
    """PX4 v1.15's GNSS driver logs vehicle_gps_position.timestamp_sample = 0 in every message:
    every fix at one time (a ZeroDivisionError downstream). The reader stamps them at their
    publication time instead and says so."""
    import insfusion.io.px4 as px4
    topics = px4._topics

    def zeroed(ulog):
        out = topics(ulog)
        for (name, _), data in out.items():
            if name in ("vehicle_gps_position", "sensor_gps"):
                data["timestamp_sample"] = np.zeros_like(np.asarray(data["timestamp"]))
        return out
    monkeypatch.setattr(px4, "_topics", zeroed)
    ds = read_px4(cubeorange_ulg)
    assert ds.gnss.t_s.size == 32 and np.all(np.diff(ds.gnss.t_s) > 0.1)     # 5 Hz, in order
    assert any("timestamp_sample is not a time (32 of 32 zero" in n for n in ds.notes), ds.notes


def test_an_imu_logged_at_a_fraction_of_its_rate_is_refused(cubeorange_ulg, monkeypatch):
    """Every 20th sensor_combined sample, each still integrating its own 5 ms (a topic logged at
    10 Hz of a 200 Hz sensor): 95 % of the motion is missing, an INS cannot run on it, and the
    reader says so instead of giving 30-130 deg attitude errors later."""
    import insfusion.io.px4 as px4
    topics = px4._topics

    def thinned(ulog):
        out = topics(ulog)
        for (name, _), data in out.items():
            if name == "sensor_combined":
                for key in list(data):
                    data[key] = np.asarray(data[key])[::20]
        return out
    monkeypatch.setattr(px4, "_topics", thinned)
    with pytest.raises(DatasetError, match=r"topic sensor_combined: 65 samples at 9.98 Hz integrate over .* "
                                           r"9[0-9] % of the motion is not in the log"):
        read_px4(cubeorange_ulg)
    forced = read_px4(cubeorange_ulg, force=True)          # --force: the same words, as a warning
    assert forced.imu.t_s.size == 65
    warning = [n for n in forced.notes if n.startswith("WARNING (--force)")]
    assert len(warning) == 1 and "95 % of the motion is not in the log" in warning[0]
    assert "not to be trusted" in warning[0]


def test_gnss_fixes_are_taken_at_the_logs_ekf2_gps_delay(cubeorange_ulg, cube):
    """EKF2 fuses a fix EKF2_GPS_DELAY (110 ms in this log) before its stamp; so does the reader,
    says so, and gps_delay_s overrides it."""
    stamped = read_px4(cubeorange_ulg, gps_delay_s=0.0)
    np.testing.assert_allclose(stamped.gnss.t_s - cube.gnss.t_s, 0.110, atol=1e-9)
    assert any("110 ms before their stamps (the log's EKF2_GPS_DELAY" in n for n in cube.notes)
    assert not any("before their stamps" in n for n in stamped.notes)
    np.testing.assert_array_equal(stamped.gnss.lat_rad, cube.gnss.lat_rad)
    assert stamped.start_time_utc == cube.start_time_utc            # the clock is the receiver's, untouched


def test_a_corrupt_imu_stamp_is_found_by_its_neighbours():
    """A flipped high byte (2^40 us later, or far before boot) marks that sample alone; a real
    gap of 10 min between two dense stretches marks nothing."""
    from insfusion.io.px4 import stamps_near_their_neighbours
    t = np.arange(2000, dtype=np.int64) * 4000 + 10_000_000
    t[1000:] += 600_000_000                      # a real 10 min gap
    bad = t.copy()
    bad[500] += 2 ** 40
    bad[1500] -= 2 ** 50
    keep = stamps_near_their_neighbours(bad)
    assert np.flatnonzero(~keep).tolist() == [500, 1500]
    assert stamps_near_their_neighbours(t).all()
    bad[0] += 2 ** 40                            # at the ends too
    assert not stamps_near_their_neighbours(bad)[0]


def test_a_gnss_topic_with_no_usable_fix_is_an_error_naming_it(fmuv5_ulg):
    with pytest.raises(DatasetError, match=r"topic vehicle_gps_position: none of its 19 fixes is usable "
                                           r"\(19 with fix_type < 9\); min_fix_type="):
        read_px4(fmuv5_ulg, min_fix_type=9)
    forced = read_px4(fmuv5_ulg, min_fix_type=9, force=True)
    assert forced.gnss is None and forced.mag is not None
    assert any(n.startswith("WARNING (--force)") and "none of its 19 fixes" in n and "without GNSS" in n
               for n in forced.notes)


def test_run_force_puts_the_warning_at_the_top_of_the_summary(fmuv5_ulg, tmp_path, monkeypatch, capsys):
    """A magnetometer topic with no finite sample: refused (exit status 2, one line naming the
    topic); with --force the run goes without it and the summary's first line says why."""
    import insfusion.io.px4 as px4
    from insfusion.cli import main
    topics = px4._topics

    def no_field(ulog):
        out = topics(ulog)
        for (name, _), data in out.items():
            if name == "vehicle_magnetometer":
                for i in range(3):
                    data[f"magnetometer_ga[{i}]"] = np.full(len(data["timestamp"]), np.nan)
        return out
    monkeypatch.setattr(px4, "_topics", no_field)
    assert main(["run", str(fmuv5_ulg), "--out", str(tmp_path / "a")]) == 2
    assert "topic vehicle_magnetometer: none of its" in capsys.readouterr().err
    assert main(["run", str(fmuv5_ulg), "--out", str(tmp_path / "b"), "--force"]) == 0
    first = (tmp_path / "b" / "summary.txt").read_text().splitlines()[0]
    assert first.startswith("WARNING (--force)") and "vehicle_magnetometer" in first
    assert "without the magnetometer" in first


def test_an_empty_gnss_in_memory_gets_a_clear_error_not_a_crash(fmu):
    """No fix at all and no initial state: said so (the checks used to fail reshaping 0 rows)."""
    import dataclasses
    import insfusion
    g = fmu.gnss
    empty = dataclasses.replace(g, **{f.name: getattr(g, f.name)[:0] for f in dataclasses.fields(g)
                                      if isinstance(getattr(g, f.name), np.ndarray)})
    with pytest.raises(DatasetError, match="no initial state and no GNSS fix to start from"):
        insfusion.run(dataclasses.replace(fmu, gnss=empty))
