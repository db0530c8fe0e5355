"""Initial alignment (insfusion.alignment): still-window detection, accuracy against the
simulator's truth and against its own reported 1-sigma."""
import math

import numpy as np
import pytest

import insfusion
from insfusion.alignment import align, find_still_window
from insfusion.config import Config
from insfusion.dataset import Dataset, ImuData
from insfusion.initial_state import BASE_BLOCKS, initial_state
from insfusion.reference.rotation import dcm_from_quat, euler_from_dcm

SEEDS = (1, 2, 3, 4, 5)


def _wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="module")
def sim_runs():
    config = Config.preset("paper")
    out = []
    for seed in SEEDS:
        ds = insfusion.simulate(config, mode="urban", seed=seed, duration_s=120)
        truth = ds.truth
        ds.initial = None
        init, how = initial_state(ds, config, BASE_BLOCKS)
        k = int(np.argmin(np.abs(truth.t_s - ds.imu.t_s[0])))
        est = np.degrees(euler_from_dcm(dcm_from_quat(init.q_nb)))
        err = _wrap_deg(est - np.degrees(truth.euler_rad[k]))
        sd = np.degrees(np.sqrt(np.diag(init.P0)[6:9]))
        out.append((err, sd, how))
    return out


def test_sim_roll_pitch_within_reported_accuracy(sim_runs):
    for err, sd, how in sim_runs:
        assert "static coarse alignment over the still window" in how
        assert np.all(np.abs(err[:2]) <= 3.0 * sd[:2]), (err, sd)
        assert sd[0] < 1.0          # the accelerometer bias budget of the paper IMU: about 0.5 deg


def test_sim_heading_from_magnetometer_within_reported_sigma(sim_runs):
    z = np.array([abs(err[2]) / sd[2] for err, sd, _ in sim_runs])
    for _, _, how in sim_runs:
        assert "heading from the magnetometer" in how and "declination" in how
    assert np.all(z <= 2.0), z
    assert np.sqrt(np.mean(z ** 2)) <= 1.3, z        # consistent with its own sigma over the seeds


def test_sim_heading_from_gnss_velocity_without_magnetometer():
    config = Config.preset("paper")
    ds = insfusion.simulate(config, mode="urban", seed=7, duration_s=120)
    truth = ds.truth
    ds.initial, ds.mag = None, None
    a = align(ds, config, None)
    assert a.heading_source == "gnss velocity"
    err = _wrap_deg(math.degrees(a.euler_rad[2]) - math.degrees(truth.euler_rad[0, 2]))
    assert abs(err) <= 3.0 * math.degrees(a.std_yaw_rad), (err, math.degrees(a.std_yaw_rad))
    assert math.degrees(a.std_yaw_rad) < 10.0


def _synthetic(rest_from_s: float, duration_s: float = 6.0, rate: float = 100.0):
    rng = np.random.default_rng(0)
    t = np.arange(0.0, duration_s, 1.0 / rate)
    gyro = rng.normal(0.0, math.radians(0.1), (t.size, 3))
    accel = rng.normal(0.0, 0.02, (t.size, 3)) + [0.0, 0.0, -9.81]
    moving = t < rest_from_s
    gyro[moving, 2] += math.radians(20.0) * np.sin(2 * np.pi * t[moving])
    accel[moving, 0] += 2.0 * np.sin(3 * np.pi * t[moving])
    import datetime as dt
    return Dataset(imu=ImuData(t, gyro, accel), start_time_utc=dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc))


def test_still_window_found_after_motion():
    win = find_still_window(_synthetic(rest_from_s=2.5))
    assert win is not None
    i0, i1, _, speed = win
    t = np.arange(0.0, 6.0, 0.01)
    assert 2.4 <= t[i0] <= 2.7 and speed == 0.0


def test_still_from_the_first_sample():
    i0, i1, _, _ = find_still_window(_synthetic(rest_from_s=0.0))
    assert i0 == 0 and i1 > 100


def test_no_still_window_when_always_moving():
    assert find_still_window(_synthetic(rest_from_s=10.0)) is None


def test_a_quiet_imu_while_gnss_says_it_descends_is_not_at_rest():
    """A multirotor descending steadily at 0.7 m/s holds a quiet IMU with |f| = g, like a vehicle
    at rest; only the GNSS vertical velocity tells them apart. The window is not taken as rest
    (which would set the velocity to zero and take the gyro bias from it)."""
    config = Config.preset("paper")
    ds = insfusion.simulate(config, mode="urban", seed=2, duration_s=60)
    i0, _, _, speed = find_still_window(ds)
    assert ds.imu.t_s[i0] < 1.0 and speed == 0.0                   # the simulated standstill
    # a receiver's own speed accuracy of 0.05 m/s (PX4's s_variance_m_s in flight): the window's
    # allowance for noise, 3 sigma / sqrt(fixes), stays well below the descent
    ds.gnss.std_vel_m_s[:] = 0.05
    ds.gnss.vel_ned_m_s[:, 2] = np.where(ds.gnss.t_s < 20.0, 0.7, ds.gnss.vel_ned_m_s[:, 2])
    win = find_still_window(ds)
    assert win is not None
    i0, _, crit, speed = win
    assert speed > 0.5 and "GNSS speed" in crit                    # steady motion, not rest
    ds.gnss.vel_ned_m_s[:, 2] = np.nan                             # no vertical velocity (NMEA): as before
    i0, _, _, speed = find_still_window(ds)
    assert ds.imu.t_s[i0] < 1.0 and speed == 0.0
