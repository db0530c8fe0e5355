"""Measurements the IMU does not carry the filter to (imu_coverage.py): an IMU gap holding more
measurements than the engines queue ahead of the IMU keeps the last QUEUE_CAPACITY of them and
says how many it dropped (before, both engines stopped with "queue full"); measurements after the
last IMU sample are left out and counted; a run with nothing but the IMU is free inertial."""
import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion import Config
from insfusion.dataset import GnssData, ImuData, MagData
from insfusion.imu_coverage import within_imu_coverage
from insfusion.params import QUEUE_CAPACITY

TOL = 1e-6


def _dataset(t_imu, t_gnss, t_mag):
    n, m, k = len(t_imu), len(t_gnss), len(t_mag)
    imu = ImuData(np.asarray(t_imu, float), np.zeros((n, 3)), np.zeros((n, 3)))
    gnss = GnssData(np.asarray(t_gnss, float), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros((m, 3)),
                    np.ones((m, 3)), np.ones(m))
    mag = MagData(np.asarray(t_mag, float), np.ones((k, 3)))
    return insfusion.Dataset(imu=imu, start_time_utc=None, gnss=gnss, mag=mag)


def test_a_crowded_interval_keeps_its_last_measurements_and_the_others_stay():
    t_imu = [0.0, 0.01, 0.02, 2.02, 2.03]               # a 2 s gap between 0.02 and 2.02
    t_mag = list(np.arange(1, 204) * 0.01)              # 0.01 .. 2.03 at 100 Hz: 200 inside the gap
    t_gnss = [1.0, 2.0]
    ds, notes = within_imu_coverage(_dataset(t_imu, t_gnss, t_mag), fuse_mag=True, tol_s=TOL)
    in_gap = lambda t: (t > 0.02 + TOL) & (t <= 2.02 + TOL)
    assert np.count_nonzero(in_gap(ds.mag.t_s)) + np.count_nonzero(in_gap(ds.gnss.t_s)) == QUEUE_CAPACITY
    kept = np.sort(np.r_[ds.mag.t_s[in_gap(ds.mag.t_s)], ds.gnss.t_s[in_gap(ds.gnss.t_s)]])
    assert kept[0] > 1.38 and kept[-1] == pytest.approx(2.02)     # the last 64: 1.39 .. 2.02 (and 2.0)
    assert ds.gnss.t_s.tolist() == [2.0]                          # the fix at 1.0 s was among the earlier ones
    outside = [t for t in t_mag if not in_gap(np.array(t))]
    assert set(outside) <= set(ds.mag.t_s.tolist())               # outside the gap nothing is touched
    assert any(n.startswith("IMU gaps: 1 GNSS fixes, 137 magnetometer samples dropped") for n in notes), notes


def test_exactly_the_capacity_is_kept_whole():
    t_imu = [0.0, 0.01, 1.0]
    t_mag = list(0.01 + np.arange(1, QUEUE_CAPACITY + 1) * 0.01)   # 64 samples in (0.01, 0.65]
    ds, notes = within_imu_coverage(_dataset(t_imu, [], t_mag), fuse_mag=True, tol_s=TOL)
    assert ds.mag.t_s.size == QUEUE_CAPACITY and notes == []


def test_measurements_after_the_imu_are_left_out_and_counted():
    ds, notes = within_imu_coverage(_dataset([0.0, 0.01, 0.02], [0.02, 5.0, 6.0], [0.01, 7.0]), fuse_mag=True,
                                    tol_s=TOL)
    assert ds.gnss.t_s.tolist() == [0.02] and ds.mag.t_s.tolist() == [0.01]
    assert "GNSS: 2 fixes after the last IMU sample (t = 0.020 s), not used" in notes
    assert "magnetometer: 1 samples after the last IMU sample (t = 0.020 s), not used" in notes
    everything_late, _ = within_imu_coverage(_dataset([0.0, 0.01], [5.0], [7.0]), fuse_mag=True, tol_s=TOL)
    assert everything_late.gnss is None and everything_late.mag is None


@pytest.fixture(scope="module")
def short_run():
    config = Config.preset("paper")
    return config, insfusion.simulate(config, mode="urban", seed=2, duration_s=20.0)


@pytest.mark.parametrize("engine", ["cpp", "reference"])
def test_an_imu_gap_of_a_second_with_a_100_hz_magnetometer_runs(short_run, engine):
    config, ds = short_run
    keep = (ds.imu.t_s < 10.0) | (ds.imu.t_s > 11.0)          # 1 s of IMU samples not logged
    imu = ImuData(ds.imu.t_s[keep], ds.imu.gyro_rad_s[keep], ds.imu.accel_m_s2[keep])
    sol = insfusion.run(dataclasses.replace(ds, imu=imu), config, engine=engine)
    assert np.all(np.isfinite(sol.trajectory.lat_rad)) and np.all(np.isfinite(sol.std_ned_m))
    assert any(n.startswith("IMU gaps: ") and "magnetometer samples dropped" in n for n in sol.notes)


def test_imu_alone_is_free_inertial_and_written_whole(short_run, tmp_path):
    config, ds = short_run
    sol = insfusion.run(dataclasses.replace(ds, gnss=None, mag=None), config)
    sol.write(tmp_path)
    for name in ("solution.csv", "innovations.csv", "summary.txt"):
        assert (tmp_path / name).is_file()
    assert (tmp_path / "innovations.csv").read_text().strip() == "t_s,kind,status,z0,z1,z2,s0,s1,s2,nis"
    assert any(n.startswith("no GNSS fix within the IMU's time: position and velocity from the IMU alone")
               for n in sol.notes)
    assert sol.std_ned_m[-1, 0] > sol.std_ned_m[0, 0]          # the position 1-sigma grows


def test_gnss_all_after_the_imu_is_named_not_silently_lost(short_run):
    config, ds = short_run
    late = dataclasses.replace(ds.gnss, t_s=ds.gnss.t_s + 1000.0)
    sol = insfusion.run(dataclasses.replace(ds, gnss=late), config)
    assert f"GNSS: {late.t_s.size} fixes after the last IMU sample (t = {ds.imu.t_s[-1]:.3f} s), not used" in sol.notes
    assert not any(n.startswith("GNSS: the Gauss-Markov part") for n in sol.notes)
