"""Unlogged and clipped IMU samples: the variance the filter is told (increment_variance.py) against
an analytic case, and its effect on the filter's honesty when samples are dropped while the
vehicle turns hard (attitude NEES over Monte Carlo runs)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion.dataset import DatasetError, ImuData
from insfusion.engine import prepare
from insfusion.increments import rates_to_increments
from insfusion.evaluation.consistency import nees_bounds, quadratic_form
from insfusion.evaluation.errors import attitude_phi
from insfusion.increment_variance import clipped_std, increment_variance, unlogged_motion_std
from insfusion.sim import route

DT = 0.005


def _window_means(t_s, rate_of_t, width_s):
    """Sample k = mean of rate over (t_k - width, t_k], by 64-point Gauss-Legendre (exact for the
    polynomials used here)."""
    x, w = np.polynomial.legendre.leggauss(64)
    a, b = t_s - width_s, t_s
    tau = (b - a)[:, None] / 2 * x[None, :] + (a + b)[:, None] / 2
    return (rate_of_t(tau) * w).sum(axis=1)[:, None] / 2 * np.ones(3)


def test_a_gap_in_a_linear_rate_ramp_costs_exactly_the_stated_sigma():
    """With the rate a linear ramp, filling a gap of T with the next sample's rate is off by exactly
    |rate_k - rate_{k-1}| T / 2 (derived independently here by integrating the true rate)."""
    ramp = lambda t: 0.4 + 30.0 * t   # noqa: E731, rad/s: 30 rad/s^2, a hard shake
    t_all = np.arange(0, 41) * DT
    keep = np.ones(t_all.size, bool)
    keep[20:26] = False                       # six samples not logged: a gap of 7 DT
    t = t_all[keep]
    rate = _window_means(t, ramp, DT)         # each sample measures only its own DT
    std, missing = unlogged_motion_std(t, rate)
    k = int(np.flatnonzero(missing)[0])
    assert t[k] - t[k - 1] == pytest.approx(7 * DT) and missing[k] == pytest.approx(6 * DT)
    true_increment = 0.4 * (t[k] - t[k - 1]) + 15.0 * (t[k] ** 2 - t[k - 1] ** 2)
    filled = rates_to_increments(t, rate)[k, 0]
    assert abs(filled - true_increment) == pytest.approx(std[k] / np.sqrt(3), rel=1e-9)  # norm over 3 axes
    assert np.count_nonzero(std) == 1         # the regular intervals cost nothing


def test_a_gap_at_constant_rate_costs_nothing_and_jitter_is_not_a_gap():
    rng = np.random.default_rng(1)
    t = np.cumsum(DT * (1 + 0.2 * rng.uniform(-1, 1, 200)))   # +-20 % jitter, below the 1.5x threshold
    t = np.delete(t, [50, 51, 52])
    rate = np.tile([0.3, -0.2, 1.0], (t.size, 1))
    std, missing = unlogged_motion_std(t, rate)
    assert np.count_nonzero(missing) == 1 and np.all(std == 0.0)


def test_a_clipped_axis_costs_what_it_read():
    t = np.arange(5) * DT
    accel = np.tile([1.0, -2.0, -150.0], (5, 1))
    clipped = np.zeros((5, 3), bool)
    clipped[3, 2] = True
    std = clipped_std(t, accel, clipped)
    assert std[3] == pytest.approx(150.0 * DT) and np.count_nonzero(std) == 1
    assert np.all(clipped_std(t, accel, None) == 0.0)


def test_increment_variance_follows_the_switches_and_says_so():
    config = insfusion.Config.preset("consumer")
    t = np.delete(np.arange(100) * DT, [40, 41])
    gyro = np.column_stack([np.sin(40 * t), np.zeros_like(t), np.zeros_like(t)])
    accel = np.tile([0.0, 0.0, -9.8], (t.size, 1))
    clip = np.zeros((t.size, 3), bool)
    clip[10, 2] = True
    imu = ImuData(t, gyro, accel, accel_clipped=clip)
    both = increment_variance(imu, config)
    assert both.n_gaps == 1 and both.n_clipped == 1
    assert both.var[40, 0] > 0 and both.var[10, 1] == pytest.approx((9.8 * DT) ** 2)
    assert "1 interval(s) with unlogged samples" in both.note() and "1 clipped sample(s)" in both.note()
    off = config.replace(filter=dataclasses.replace(config.filter, imu_gap_noise=False, imu_clip_noise=False))
    none = increment_variance(imu, off)
    assert not np.any(none.var) and none.note() is None


def test_clipping_flags_of_the_wrong_shape_are_an_error():
    config = insfusion.Config.preset("consumer")
    ds = insfusion.simulate(config, mode="urban", seed=1, duration_s=5.0)
    ds.imu.accel_clipped = np.zeros((3, 3), bool)
    with pytest.raises(DatasetError, match=r"imu.accel_clipped: expected a bool array of shape"):
        prepare(ds, config)


# --- honesty when samples are dropped during hard turns --------------------------------------

CONSUMER = insfusion.Config.preset("consumer")
SPINS = [route.stop(20), route.accelerate(1.0, 1.0)]
for _ in range(6):
    SPINS += [route.turn(270, turn_rate_deg_s=300, ramp_s=0.3), route.cruise(2),
              route.turn(-270, turn_rate_deg_s=300, ramp_s=0.3), route.cruise(2)]
SPINS += [route.accelerate(0.0, 1.0), route.stop(10)]
CHECK_TIMES_S = (30.0, 45.0, 60.0, 69.0)


def _attitude_nees_with_dropped_samples(seed: int, gap_noise: bool) -> np.ndarray:
    """300-deg/s turns, 60 bursts of 2-7 samples not logged after the first 20 s."""
    ds = insfusion.simulate(CONSUMER, seed=seed, route=SPINS, duration_s=70.0)
    rng = np.random.default_rng(1000 + seed)
    n = ds.imu.t_s.size
    keep = np.ones(n, bool)
    for start in rng.choice(np.arange(2000, n - 500), 60, replace=False):
        keep[start:start + rng.integers(2, 8)] = False
    ds.imu = ImuData(ds.imu.t_s[keep], ds.imu.gyro_rad_s[keep], ds.imu.accel_m_s2[keep])
    # the report's 15 states: the hard-iron learning phase of the default filter would leave the
    # heading to its wide prior over the first 30 s, whose NEES then says nothing of the gaps
    config = CONSUMER.replace(filter=dataclasses.replace(CONSUMER.filter, imu_gap_noise=gap_noise,
                                                         mag_bias_states=False, field_error_states=False))
    sol = insfusion.run(ds, config)
    t = sol.trajectory.t_s
    k = np.searchsorted(t, CHECK_TIMES_S)
    i = np.searchsorted(ds.truth.t_s, t[k])
    phi = attitude_phi(sol.trajectory.euler_rad[k], ds.truth.euler_rad[i])
    return quadratic_form(phi, sol.cov_blocks[k, 2])


def test_dropped_samples_in_hard_turns_keep_the_attitude_nees_consistent():
    runs = 16
    honest = np.mean([_attitude_nees_with_dropped_samples(s, True) for s in range(runs)], axis=0)
    blind = np.mean([_attitude_nees_with_dropped_samples(s, False) for s in range(runs)], axis=0)
    lo, hi = nees_bounds(runs)
    print(f"\nattitude NEES at {CHECK_TIMES_S} s over {runs} runs with dropped samples: with the gap "
          f"noise {honest.round(2)}, without {blind.round(2)} (95 % bounds {lo:.2f}-{hi:.2f})")
    assert np.all(honest < hi) and np.all(honest > lo)
    assert np.all(blind > 3 * hi)   # the same data without it: the filter is far over-confident
