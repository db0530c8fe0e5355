"""Format detection, option checking and the summary."""
import datetime as dt

import numpy as np
import pytest

from insfusion.dataset import Dataset, DatasetError, GnssData, ImuData, MagData, write_dataset
from insfusion.io import describe, detect_format, load


def small_dataset():
    t = np.arange(1, 501) * 0.01
    t[300:] += 0.5                                              # a 0.5 s gap
    imu = ImuData(t_s=t, gyro_rad_s=np.zeros((t.size, 3)), accel_m_s2=np.tile([0, 0, -9.8], (t.size, 1)))
    tg = np.arange(0.0, 5.0)
    gnss = GnssData(t_s=tg, lat_rad=np.radians(np.full(5, 63.42)), lon_rad=np.radians(np.full(5, 10.41)),
                    height_m=np.full(5, 100.0), vel_ned_m_s=np.full((5, 3), np.nan),
                    std_ned_m=np.full((5, 3), np.nan), std_vel_m_s=np.full(5, np.nan))
    mag = MagData(t_s=t[::2].copy(), field_b_T=np.tile([15e-6, 1e-6, 50e-6], (t[::2].size, 1)))
    return Dataset(imu=imu, start_time_utc=dt.datetime(2026, 6, 1, 9, tzinfo=dt.timezone.utc),
                   gnss=gnss, mag=mag)


def test_dataset_folder_round_trip_and_describe(tmp_path):
    write_dataset(small_dataset(), tmp_path / "ds")
    assert detect_format(tmp_path / "ds") == "dataset"
    ds = load(tmp_path / "ds")
    text = describe(ds)
    assert "IMU: 500 samples, 100 Hz" in text
    assert "1 gap(s)" in text and "after t = 3.000 s" in text
    assert "|B| 52.21 uT" in text
    assert "GNSS: 5 samples" in text and "velocity no" in text
    assert "not given (the navigator aligns itself)" in text
    with pytest.raises(DatasetError, match="takes no options"):
        load(tmp_path / "ds", mounting_rpy_deg=(0, 0, 0))


def test_a_run_can_leave_the_truth_unread(tmp_path):
    from insfusion.dataset import Trajectory
    ds = small_dataset()
    t = ds.imu.t_s
    ds.truth = Trajectory(t_s=t, lat_rad=np.radians(np.full(t.size, 63.42)), lon_rad=np.radians(np.full(t.size, 10.41)),
                          height_m=np.full(t.size, 100.0), vel_ned_m_s=np.zeros((t.size, 3)),
                          euler_rad=np.zeros((t.size, 3)))
    write_dataset(ds, tmp_path / "ds")
    assert load(tmp_path / "ds").truth.t_s.size == t.size
    assert load(tmp_path / "ds", read_truth=False).truth is None


def test_clipping_flags_round_trip_and_bad_bits_are_named(tmp_path):
    ds = small_dataset()
    clipped = np.zeros((ds.imu.t_s.size, 3), bool)
    clipped[[7, 9], [2, 0]] = True
    ds.imu.accel_clipped = clipped
    write_dataset(ds, tmp_path / "ds")
    back = load(tmp_path / "ds")
    assert np.array_equal(back.imu.accel_clipped, clipped) and back.imu.gyro_clipped is None
    assert "accelerometer clipped in 2 sample(s) (x, y, z: 1, 0, 1)" in describe(back)
    lines = (tmp_path / "ds" / "imu.csv").read_text().splitlines()
    lines[4] = lines[4].rsplit(",", 1)[0] + ",9"
    (tmp_path / "ds" / "imu.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"imu.csv: line 5, column accel_clipped: expected an axis bitfield"):
        load(tmp_path / "ds")


def test_unknown_inputs(tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        load(tmp_path / "missing.ulg")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="folder of no known format"):
        load(tmp_path / "empty")
    p = tmp_path / "notes.txt"
    p.write_text("hello\nworld\n")
    with pytest.raises(DatasetError, match="format not recognised"):
        load(p)
    with pytest.raises(DatasetError, match="format 'xyz' unknown"):
        load(p, format="xyz")


def test_nmea_option_replaces_gnss(tmp_path):
    from functools import reduce

    def s(body):
        return f"${body}*{reduce(lambda a, c: a ^ ord(c), body, 0):02X}"
    nmea = tmp_path / "fixes.nmea"
    nmea.write_text("\n".join([s("GPGGA,090002.00,6325.2000,N,01024.6000,E,1,08,0.9,50.0,M,40.0,M,,"),
                               s("GPRMC,090002.00,A,6325.2000,N,01024.6000,E,0.0,0.0,010626,,,A")]) + "\n")
    write_dataset(small_dataset(), tmp_path / "ds")
    ds = load(tmp_path / "ds", nmea=nmea)
    assert ds.gnss.t_s.tolist() == [2.0]
    assert any("replaced by fixes.nmea" in n for n in ds.notes)
