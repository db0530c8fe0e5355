"""GNSS fixes that reach the streaming Navigator after the IMU has passed their time
(docs/algorithm.md §8d): with [gnss] delay_s they are fused at their own time, so a stream whose
fixes all come 100 ms late ends where the same stream with the fixes on time ends; without it
they are stale and the INS drifts."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import insfusion
from insfusion.engine import prepare
from insfusion.evaluation.errors import ned_difference


@pytest.fixture(scope="module")
def case():
    config = insfusion.Config.preset("paper")
    ds = insfusion.simulate(config, mode="urban", seed=3, duration_s=60.0)
    return config, ds, prepare(ds, config)


def _stream(config, ds, inputs, delay_s: float, late_s: float):
    """Push the dataset as a real-time loop would, each fix late_s after its time."""
    config = config.replace(gnss=dataclasses.replace(config.gnss, delay_s=delay_s))
    init = inputs.init
    nav = insfusion.Navigator(config, t0_s=ds.imu.t_s[0], lat_rad=init.lat_rad, lon_rad=init.lon_rad,
                              height_m=init.height_m, euler_rad=ds.truth.euler_rad[0],
                              vel_ned_m_s=ds.truth.vel_ned_m_s[0], lever_arm_b_m=ds.lever_arm_b_m,
                              mag_calibrated=ds.mag.calibrated)
    m, t_imu = inputs.mag, ds.imu.t_s
    g = inputs.gnss[inputs.gnss[:, 0] <= t_imu[-1] - 0.1 - 1e-6]   # the fixes that reach it before the end, late or not
    ig = im = reported = 0
    for i in range(1, t_imu.size):
        while ig < len(g) and g[ig, 0] + late_s <= t_imu[i] + 1e-9:
            r = g[ig]
            nav.push_gnss(r[0], r[1], r[2], r[3], vel_ned_m_s=r[4:7], std_ned_m=r[7:10], std_vel_m_s=r[10])
            rec = nav.last_innovations()
            reported += int(np.sum(rec[:, 1] == 0)) if late_s > 0 else 0   # its position record
            ig += 1
        while im < len(m) and m[im, 0] <= t_imu[i]:
            nav.push_mag(m[im, 0], m[im, 1:4], model_n_T=m[im, 4:7])
            im += 1
        nav.push_imu(t_imu[i], ds.imu.gyro_rad_s[i], ds.imu.accel_m_s2[i])
    return nav, reported


def _position_error_m(nav, ds) -> float:
    k = ds.truth.t_s.size - 1
    return float(np.linalg.norm(ned_difference(np.array([nav.lat_rad]), np.array([nav.lon_rad]), np.array([nav.height_m]),
                                               ds.truth.lat_rad[k:], ds.truth.lon_rad[k:], ds.truth.height_m[k:])))


def test_fixes_100_ms_late_end_where_fixes_on_time_end(case):
    config, ds, inputs = case
    on_time, _ = _stream(config, ds, inputs, delay_s=0.11, late_s=0.0)
    late, reported = _stream(config, ds, inputs, delay_s=0.11, late_s=0.10)
    n_fixes = int(np.sum(inputs.gnss[:, 0] <= ds.imu.t_s[-1] - 0.1 - 1e-6))
    assert on_time.late_fixes == 0
    assert late.late_fixes == n_fixes          # every fix, the one at t_0 included
    assert reported == n_fixes                 # each late push returns its fix's record, t_0's too
    assert abs(late.lat_rad - on_time.lat_rad) * 6.4e6 < 1e-6
    assert abs(late.height_m - on_time.height_m) < 1e-6
    np.testing.assert_allclose(late.vel_n_m_s, on_time.vel_n_m_s, atol=1e-9)
    np.testing.assert_allclose(late.euler_rad, on_time.euler_rad, atol=1e-10)
    np.testing.assert_allclose(late.covariance, on_time.covariance, rtol=1e-9, atol=1e-18)


def test_without_the_delay_late_fixes_are_stale_and_the_ins_drifts(case):
    config, ds, inputs = case
    late, _ = _stream(config, ds, inputs, delay_s=0.11, late_s=0.10)
    stale, _ = _stream(config, ds, inputs, delay_s=0.0, late_s=0.10)
    assert stale.late_fixes == 0
    assert _position_error_m(stale, ds) > 3.0 * _position_error_m(late, ds)
