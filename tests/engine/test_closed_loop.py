"""The navigator end to end on simulated data: error-free data keep it on the truth, the
streaming API equals the batch API, and both engines give the same answer through insfusion.run."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion.dataset import InitialState
from insfusion.engine import prepare, run_engine



def _true_start(ds, std_position_m=0.1, std_velocity_m_s=0.01, std_roll_pitch_rad=1e-3, std_yaw_rad=2e-3):
    tr = ds.truth
    return InitialState(lat_rad=tr.lat_rad[0], lon_rad=tr.lon_rad[0], height_m=tr.height_m[0],
                        vel_ned_m_s=tr.vel_ned_m_s[0].copy(), euler_rad=tr.euler_rad[0].copy(),
                        std_position_m=std_position_m, std_velocity_m_s=std_velocity_m_s,
                        std_roll_pitch_rad=std_roll_pitch_rad, std_yaw_rad=std_yaw_rad)


def _errors(solution, truth):
    traj = solution.trajectory
    assert np.array_equal(traj.t_s, truth.t_s)
    north = (traj.lat_rad - truth.lat_rad) * 6.37e6
    east = (traj.lon_rad - truth.lon_rad) * 6.37e6 * np.cos(truth.lat_rad)
    up = traj.height_m - truth.height_m
    dyaw = np.angle(np.exp(1j * (traj.euler_rad[:, 2] - truth.euler_rad[:, 2])))
    return np.sqrt(north**2 + east**2 + up**2), np.abs(traj.vel_ned_m_s - truth.vel_ned_m_s).max(axis=1), \
        np.abs(traj.euler_rad[:, :2] - truth.euler_rad[:, :2]).max(axis=1), np.abs(dyaw)


@pytest.mark.parametrize("mode", ["urban", "winding"])
def test_error_free_data_keep_the_closed_loop_on_the_truth(mode):
    config = insfusion.Config.preset("ideal")
    ds = insfusion.simulate(config, mode=mode, seed=3, duration_s=300.0)
    ds.initial = _true_start(ds)
    solution = insfusion.run(ds, config)
    pos, vel, tilt, yaw = _errors(solution, ds.truth)
    # Perfect GNSS and magnetometer, error-free IMU: what is left is the mechanization's own
    # O(dt^2) error (centimetres over 30 min free-inertial) pulled back by every fix.
    assert pos.max() < 0.05
    assert vel.max() < 0.01
    assert np.degrees(tilt.max()) < 0.01
    assert np.degrees(yaw.max()) < 0.02
    # The bias estimates stay near zero: there is nothing to estimate.
    assert np.degrees(np.abs(solution.gyro_bias_rad_s).max()) * 3600 < 20.0
    assert np.abs(solution.accel_bias_m_s2).max() < 5e-3


def test_an_initial_error_is_corrected_and_covered_by_its_sigma():
    config = insfusion.Config.preset("ideal")
    ds = insfusion.simulate(config, mode="urban", seed=4, duration_s=300.0)
    start = _true_start(ds, std_position_m=5.0, std_velocity_m_s=0.5, std_roll_pitch_rad=np.radians(2),
                        std_yaw_rad=np.radians(5))
    start.lat_rad += 4.0 / 6.37e6
    start.euler_rad = start.euler_rad + np.radians([1.0, -1.0, 4.0])
    ds.initial = start
    solution = insfusion.run(ds, config)
    pos, vel, tilt, yaw = _errors(solution, ds.truth)
    # Row 0 already holds the updates at t = 0; the position error is still metres there.
    assert pos[0] > 0.5
    assert pos[-6000:].max() < 0.3 and np.degrees(yaw[-6000:].max()) < 0.1
    assert np.all(np.degrees(yaw[:200]) < 3.0 * np.degrees(solution.std_euler_rad[:200, 2]))


@pytest.mark.parametrize("with_var", [False, True], ids=["plain", "increment-variance"])
def test_streaming_navigator_equals_the_batch_run(with_var):
    config = insfusion.Config.preset("paper")
    ds = insfusion.simulate(config, mode="urban", seed=5, duration_s=60.0)
    ds.initial = _true_start(ds, 3.0, 0.3, np.radians(1.0), np.radians(3.0))
    inputs = prepare(ds, config)
    var = np.zeros((ds.imu.t_s.size, 2))
    if with_var:   # as if samples were dropped or clipped here and there
        var[::7] = np.random.default_rng(3).uniform(0.0, [1e-8, 1e-5], (var[::7].shape[0], 2))
        inputs.imu_increment_var = var
    batch = run_engine(inputs, "cpp")
    init = ds.initial
    nav = insfusion.Navigator(config, t0_s=ds.imu.t_s[0], lat_rad=init.lat_rad, lon_rad=init.lon_rad,
                              height_m=init.height_m, euler_rad=init.euler_rad, vel_ned_m_s=init.vel_ned_m_s,
                              lever_arm_b_m=ds.lever_arm_b_m, std_position_m=3.0, std_velocity_m_s=0.3,
                              std_roll_pitch_rad=np.radians(1.0), std_yaw_rad=np.radians(3.0),
                              mag_calibrated=ds.mag.calibrated)
    gnss, mag = inputs.gnss, inputs.mag
    ig = im = 0
    last = None
    records = 0
    for k, t in enumerate(ds.imu.t_s):
        while ig < len(gnss) and gnss[ig, 0] <= t + 1e-6:
            g = gnss[ig]
            nav.push_gnss(g[0], g[1], g[2], g[3], vel_ned_m_s=g[4:7], std_ned_m=g[7:10], std_vel_m_s=g[10])
            records += len(nav.last_innovations())
            ig += 1
        while im < len(mag) and mag[im, 0] <= t + 1e-6:
            nav.push_mag(mag[im, 0], mag[im, 1:4], model_n_T=mag[im, 4:7])
            records += len(nav.last_innovations())
            im += 1
        if k > 0:
            nav.push_imu(t, ds.imu.gyro_rad_s[k], ds.imu.accel_m_s2[k], *var[k])
            records += len(nav.last_innovations())
        last = k
    row = batch["nav"][last]
    assert records == len(batch["innovations"])
    # The wrapper multiplies rates by dt itself: same increments to rounding.
    assert abs(nav.lat_rad - row[1]) * 6.37e6 < 1e-6
    np.testing.assert_allclose(nav.vel_n_m_s, row[4:7], atol=1e-9)
    np.testing.assert_allclose(nav.euler_rad, row[7:10], atol=1e-10)
    np.testing.assert_allclose(np.sqrt(np.diag(nav.covariance)), batch["std"][last], rtol=1e-9)


def test_both_engines_agree_through_the_public_api():
    config = insfusion.Config.preset("paper")
    ds = insfusion.simulate(config, mode="winding", seed=6, duration_s=8.0)
    cpp = insfusion.run(ds, config, engine="cpp")
    ref = insfusion.run(ds, config, engine="reference")
    np.testing.assert_allclose(cpp.trajectory.lat_rad * 6.37e6, ref.trajectory.lat_rad * 6.37e6, rtol=0, atol=1e-6)
    np.testing.assert_allclose(cpp.trajectory.vel_ned_m_s, ref.trajectory.vel_ned_m_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cpp.std_euler_rad, ref.std_euler_rad, rtol=1e-9)
    np.testing.assert_allclose(cpp.innovations, ref.innovations, rtol=1e-9, atol=1e-15, equal_nan=True)
    assert cpp.notes == ref.notes


def test_without_magnetometer_the_summary_says_so_and_heading_sigma_grows():
    config = insfusion.Config.preset("paper")
    ds = insfusion.simulate(config, mode="static", seed=7, duration_s=60.0)
    ds_no_mag = dataclasses.replace(ds, mag=None)
    without = insfusion.run(ds_no_mag, config)
    assert any("no magnetometer" in line for line in without.notes)
    # At rest heading is observable only through the magnetometer, once its hard iron is known:
    # a calibrated magnetometer (1 uT prior; the simulator's, which adds no iron here, says it is)
    # steers the heading from the first sample, down to what the hard iron's prior allows at rest
    # (1 uT across 17.6 uT of horizontal field: 3.3 deg, docs/algorithm.md §5b; 3.0 deg with the
    # initial prior) against 11.7 deg without it. The factor was 5 while the Jacobian at the
    # estimate let the 1-sigma fall below that bound (1.5 deg).
    assert ds.mag.calibrated
    calibrated = insfusion.run(ds, config)
    assert without.std_euler_rad[-1, 2] > 3.0 * calibrated.std_euler_rad[-1, 2]
    # ... an uncalibrated one (10 uT prior) never leaves the learning phase at rest (docs/algorithm.md
    # §5a step 0: a vehicle at rest tells nothing of its hard iron), and says so
    uncalibrated = insfusion.run(dataclasses.replace(ds, mag=dataclasses.replace(ds.mag, calibrated=False)), config)
    np.testing.assert_allclose(uncalibrated.std_euler_rad[-1, 2], without.std_euler_rad[-1, 2], rtol=0.01)
    assert any("the attitude never used it" in line for line in uncalibrated.notes)
