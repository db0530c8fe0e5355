"""GNSS integrity with default settings (docs/algorithm.md §8a): the gates reject outliers, a
real jump is followed by a reset and said in the notes, and the covariance grown in an outage
carries the first fix after it through. Also: IMU records written twice are dropped and counted.

The data have white GNSS errors (gnss.correlated_fraction = 0, the filter's defaults otherwise):
with the paper's slow Gauss-Markov GNSS error (about 3 m N/E, 1-sigma, hours of correlation) one
15-minute run's clean RMS is that error's draw (1.9 m for seed 5, 5.8 m for seed 4) and hides
what the faults do. tools/campaign.py measures the same cases with the paper's GNSS errors."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

import insfusion
from insfusion.dataset import rows_of
from insfusion.evaluation.errors import nav_errors
from insfusion.params import KIND_GNSS_POSITION, STATUS_RESET, STATUS_USED
from insfusion.sim import faults, simulate

DURATION_S = 900.0


def _horizontal(sol, ds):
    e = nav_errors(sol.trajectory, ds.truth).pos_ned_m
    return np.hypot(e[:, 0], e[:, 1])


def _rms(x):
    return float(np.sqrt(np.mean(x ** 2)))


@pytest.fixture(scope="module")
def highway():
    paper = insfusion.Config.preset("paper")
    config = paper.replace(gnss=dataclasses.replace(paper.gnss, correlated_fraction=0.0))
    ds = simulate(config, mode="highway", seed=4, duration_s=DURATION_S)
    return config, ds, insfusion.run(ds, config)


def test_gate_settings_are_the_chi_square_points_they_name():
    config = insfusion.Config.preset("paper")
    params = config.filter_params()
    five_sigma = stats.chi2.isf(2.0 * stats.norm.sf(5.0), 3)      # the 1-dof tail of 5 sigma, at 3 dof
    assert params.gnss_pos_nis_gate == pytest.approx(five_sigma, rel=1e-9)
    assert params.gnss_vel_nis_gate == pytest.approx(five_sigma, rel=1e-9)
    assert params.gnss_reset_after_s == 5.0
    by_p = config.replace(filter=dataclasses.replace(config.filter, gnss_gate_probability=1e-4))
    assert by_p.filter_params().gnss_pos_nis_gate == pytest.approx(stats.chi2.isf(1e-4, 3), rel=1e-9)
    off = config.replace(filter=dataclasses.replace(config.filter, gnss_gate_sigma=0.0))
    assert off.filter_params().gnss_pos_nis_gate == 0.0


def test_outliers_of_40_to_100_m_cost_at_most_a_fifth_of_the_clean_rms(highway):
    config, ds, clean = highway
    faulty = faults.gnss_outliers(ds, np.random.default_rng(5), 0.05, 40.0, 100.0)
    with_gates = _rms(_horizontal(insfusion.run(faulty, config), ds))
    assert with_gates <= 1.2 * _rms(_horizontal(clean, ds))      # the target
    # the same data without the gates: the outliers drag the track (so the gates are what helps)
    no_gates = config.replace(filter=dataclasses.replace(config.filter, gnss_gate_sigma=0.0))
    assert _rms(_horizontal(insfusion.run(faulty, no_gates), ds)) > 2.0 * with_gates   # 3.9 m against 1.0


def test_a_real_50_m_jump_is_followed_within_10_s_and_reported(highway):
    config, ds, _ = highway
    jump_at = 400.0
    sol = insfusion.run(faults.gnss_moved(ds, faults.gnss_fixes_between(ds, jump_at, math.inf), [50.0, 0.0, 0.0]),
                        config)
    e = nav_errors(sol.trajectory, ds.truth).pos_ned_m
    t = sol.trajectory.t_s - ds.imu.t_s[0]
    after = t >= jump_at + 10.0
    assert np.hypot(e[after, 0] - 50.0, e[after, 1]).max() < 5.0
    rec = sol.innovations[sol.innovations[:, 1] == KIND_GNSS_POSITION]
    resets = rec[rec[:, 2] == STATUS_RESET, 0] - ds.imu.t_s[0]
    assert resets.size == 1 and jump_at + 4.5 < resets[0] < jump_at + 6.5
    assert any("1 reset to the fix after a run of rejections" in n for n in sol.notes)


def test_after_a_60_s_outage_the_error_is_within_its_sigma_and_the_first_fix_used():
    """10 highway runs (30 m/s, mostly straight), GNSS lost at 500-560 s. One run's error beyond
    2x its 1-sigma happens to a consistent filter (1 in 20 measured), so the test is on the set:
    at most 2 of 10 beyond 2 sigma, the mean 2-D NEES inside its 99 % chi-square interval (20 dof
    over 10 runs; measured 1.5), the covariance grown so that every first fix is used."""
    paper = insfusion.Config.preset("paper")
    config = paper.replace(gnss=dataclasses.replace(paper.gnss, correlated_fraction=0.0))
    start, length, runs = 500.0, 60.0, 10
    ratio, nees2 = [], []
    for seed in range(1, runs + 1):
        ds = simulate(config, mode="highway", seed=seed, duration_s=600.0)
        sol = insfusion.run(faults.gnss_outage(ds, start, start + length), config)
        t = sol.trajectory.t_s - ds.imu.t_s[0]
        k = int(np.searchsorted(t, start + length)) - 1
        k0 = int(np.searchsorted(t, start)) - 1
        assert math.hypot(*sol.std_ned_m[k, :2]) > 3.0 * math.hypot(*sol.std_ned_m[k0, :2])   # it grew
        e = nav_errors(sol.trajectory, ds.truth).pos_ned_m[k, :2]
        ratio.append(math.hypot(*e) / math.hypot(*sol.std_ned_m[k, :2]))
        nees2.append(float(e @ np.linalg.solve(sol.cov_blocks[k, 0, :2, :2], e)))
        rec = sol.innovations[sol.innovations[:, 1] == KIND_GNSS_POSITION]
        first = rec[rec[:, 0] - ds.imu.t_s[0] >= start + length - 1e-6][0]
        assert first[2] == STATUS_USED, seed
    assert sum(r > 2.0 for r in ratio) <= 2, np.round(ratio, 2)
    lo, hi = stats.chi2.ppf([0.005, 0.995], 2 * runs) / runs
    assert lo < np.mean(nees2) < hi, (np.mean(nees2), lo, hi)


def test_imu_records_written_twice_are_dropped_and_counted(highway):
    config, ds, clean = highway
    short = dataclasses.replace(ds, imu=rows_of(ds.imu, np.arange(20000)))
    twice = faults.imu_repeats(short, np.random.default_rng(2), 0.001)
    assert twice.imu.t_s.size == 20020
    sol = insfusion.run(twice, config)
    assert sol.trajectory.t_s.size == 20000
    assert any(n.startswith("imu: 20 samples were repeats") for n in sol.notes)
    np.testing.assert_array_equal(sol.trajectory.lat_rad, insfusion.run(short, config).trajectory.lat_rad)


def test_two_different_imu_samples_at_one_time_are_refused(highway):
    config, ds, _ = highway
    imu = rows_of(ds.imu, np.r_[np.arange(5000), 4999, np.arange(5000, 6000)])
    imu.gyro_rad_s[5000] += 0.01
    with pytest.raises(insfusion.DatasetError, match=r"imu.t_s: sample 5000 \(t = .* s\) does not come after"):
        insfusion.run(dataclasses.replace(ds, imu=imu), config)
