"""The IMU white noise measured on the data (imu_noise.py): it recovers the simulator's white
noise in motion, and running with it keeps the filter honest when the configured sensor is far
quieter than the data (its split from vibration: test_vibration.py)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import insfusion
from insfusion.evaluation.consistency import nees, nees_bounds
from insfusion.evaluation.errors import nav_errors
from insfusion.imu_noise import white_noise_per_axis, with_measured_noise


def _noisy(config, factor):
    imu = config.imu
    return config.replace(imu=dataclasses.replace(imu, gyro_white_deg_s=imu.gyro_white_deg_s * factor,
                                                  accel_white_m_s2=imu.accel_white_m_s2 * factor))


def _from_data(config, on=True):
    return config.replace(imu=dataclasses.replace(config.imu, white_noise_from_data=on))


@pytest.mark.parametrize("mode", ["urban", "winding"])
def test_measured_white_noise_is_the_simulated_one(mode):
    config = insfusion.Config.preset("consumer")
    ds = insfusion.simulate(config, mode=mode, seed=5, duration_s=300.0)
    # over the whole log, standstill and driving: 30 000 samples, the MAD estimate's own spread is
    # ~1 %; the driving adds far less
    gyro = np.max(white_noise_per_axis(ds.imu.gyro_rad_s))
    accel = np.max(white_noise_per_axis(ds.imu.accel_m_s2))
    assert math.degrees(gyro) == pytest.approx(config.imu.gyro_white_deg_s, rel=0.03)
    assert accel == pytest.approx(config.imu.accel_white_m_s2, rel=0.03)


def test_a_shock_shorter_than_half_the_log_does_not_move_the_estimate():
    rng = np.random.default_rng(2)
    x = 0.01 * rng.standard_normal((4000, 3))
    shocked = x.copy()
    shocked[1000:1600] += 5.0 * rng.standard_normal((600, 3))      # 15 % of the log shaken hard
    assert np.all(white_noise_per_axis(x) == pytest.approx(0.01, rel=0.05))
    assert np.all(white_noise_per_axis(shocked) < 1.3 * white_noise_per_axis(x))


def test_the_summary_warns_and_the_flag_takes_the_larger_noise():
    """Data 3x noisier than the consumer preset (its gyro turn-on bias made small, so that its 30 s
    standstill is the rest window: 3000 samples, the white noise within 10 %, test_vibration.py)."""
    quiet = insfusion.Config.preset("tactical")
    data = _noisy(insfusion.Config.preset("consumer"), 3.0)
    data = data.replace(imu=dataclasses.replace(data.imu, gyro_bias_deg_s=0.1))
    ds = insfusion.simulate(data, mode="urban", seed=1, duration_s=60.0)
    same, notes = with_measured_noise(quiet, ds)
    assert same is quiet and "WARNING: the gyro and accelerometer data are more than 2x noisier" in notes[2]
    used, notes = with_measured_noise(_from_data(quiet), ds)
    assert used.imu.gyro_white_deg_s == pytest.approx(3 * 0.07, rel=0.10) and "IMU white noise used" in notes[2]
    # a data set quieter than the configuration keeps the configuration's (larger) noise
    loud = _from_data(_noisy(quiet, 1000.0))
    kept, _ = with_measured_noise(loud, ds)
    assert kept.imu.gyro_white_deg_s == pytest.approx(loud.imu.gyro_white_deg_s)


def _final_attitude_velocity_nees(data_config, filter_config, seed):
    ds = insfusion.simulate(data_config, mode="winding", seed=seed, duration_s=240.0)
    sol = insfusion.run(ds, filter_config)
    q = nees(nav_errors(sol.trajectory, ds.truth), sol.cov_blocks)
    late = sol.trajectory.t_s >= 120.0
    return np.mean(q["velocity"][late]), np.mean(q["attitude"][late])


def test_running_with_the_measured_noise_keeps_the_filter_honest():
    """Data from an IMU 10x noisier than the consumer preset says: with the preset the filter is
    over-confident; with the measured noise its NEES is consistent again."""
    base = insfusion.Config.preset("consumer")
    data = _noisy(base, 10.0)
    runs = 8
    told = np.mean([_final_attitude_velocity_nees(data, base, s) for s in range(runs)], axis=0)
    measured = np.mean([_final_attitude_velocity_nees(data, _from_data(base), s) for s in range(runs)], axis=0)
    lo, hi = nees_bounds(runs)
    print(f"\nvelocity, attitude NEES (t >= 120 s, {runs} runs), IMU 10x noisier than configured: "
          f"configured noise {told.round(2)}, measured noise {measured.round(2)} (95 % bounds {lo:.2f}-{hi:.2f})")
    assert np.all(told > hi) and told[1] > 5 * hi
    assert np.all((measured > lo) & (measured < hi))


@pytest.mark.parametrize("from_data", [False, True])
def test_describe_false_gives_the_same_solution_without_the_noise_notes(from_data):
    """A Monte Carlo run (describe=False) skips measuring the noise for the notes alone, but not
    when the filter takes its noise from the data: the solution is the same either way."""
    data = _noisy(insfusion.Config.preset("consumer"), 3.0)
    ds = insfusion.simulate(data, mode="urban", seed=3, duration_s=120.0)
    config = _from_data(insfusion.Config.preset("consumer"), from_data)
    from insfusion.engine import run
    described = run(ds, config)
    quiet = run(ds, config, describe=False)
    np.testing.assert_array_equal(quiet.std_euler_rad, described.std_euler_rad)
    np.testing.assert_array_equal(quiet.trajectory.euler_rad, described.trajectory.euler_rad)
    assert any("white noise measured" in n for n in described.notes)
    assert any("white noise measured" in n for n in quiet.notes) == from_data
    # run() measures the notes' noise beside the engine: the same notes, in the place prepare gives them
    from insfusion.engine import prepare
    prepared = prepare(ds, config).notes
    assert described.notes[len(ds.notes):len(ds.notes) + len(prepared)] == prepared


def test_a_dataset_prepare_refuses_is_not_measured_beside_the_engine(monkeypatch):
    """run() measures the notes' noise on a second thread; on data that prepare refuses, that thread
    measures nothing and the error is prepare's."""
    from insfusion import engine
    from insfusion.dataset import DatasetError
    measured = []
    real = engine.with_measured_noise
    monkeypatch.setattr(engine, "with_measured_noise", lambda *a, **k: measured.append(a) or real(*a, **k))
    config = insfusion.Config.preset("paper")
    ds = insfusion.simulate(config, mode="urban", seed=3, duration_s=30.0)
    assert any("white noise measured" in n for n in engine.run(ds, config).notes)
    assert measured
    measured.clear()
    ds.imu.gyro_rad_s[100, 0] = np.nan
    with pytest.raises(DatasetError, match="sample 100 is not finite"):
        engine.run(ds, config)
    assert measured == []
