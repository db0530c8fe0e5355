"""The fixed-interval smoother (docs/algorithm.md §10) end to end through insfusion.run: it
stays on the truth on perfect data, never reports more uncertainty than the filter, is
consistent over Monte Carlo runs, bridges GNSS outages, and its checkpoints change nothing."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion.dataset import InitialState
from insfusion.engine import prepare
from insfusion.evaluation.consistency import nees, nees_bounds
from insfusion.evaluation.errors import nav_errors
from insfusion.sim import simulate


def _horizontal(err):
    return np.hypot(err.pos_ned_m[:, 0], err.pos_ned_m[:, 1])


def test_perfect_data_keep_the_smoother_on_the_truth():
    config = insfusion.Config.preset("ideal")
    ds = simulate(config, mode="urban", seed=3, duration_s=300.0)
    tr = ds.truth   # started on the truth, as the filter's own test on error-free data
    ds.initial = InitialState(lat_rad=tr.lat_rad[0], lon_rad=tr.lon_rad[0], height_m=tr.height_m[0],
                              vel_ned_m_s=tr.vel_ned_m_s[0].copy(), euler_rad=tr.euler_rad[0].copy(),
                              std_position_m=0.1, std_velocity_m_s=0.01, std_roll_pitch_rad=1e-3, std_yaw_rad=2e-3)
    filtered, smoothed = insfusion.run(ds, config, smooth=True)
    err = nav_errors(smoothed.trajectory, ds.truth)
    # the same bounds as the filter's own on error-free data (tests/engine/test_closed_loop.py)
    assert np.linalg.norm(err.pos_ned_m, axis=1).max() < 0.05
    assert np.abs(err.vel_ned_m_s).max() < 0.01
    assert np.degrees(np.abs(err.phi_rad).max()) < 0.02
    assert np.array_equal(smoothed.trajectory.t_s, filtered.trajectory.t_s)


@pytest.fixture(scope="module")
def urban_run():
    config = insfusion.Config.preset("paper")
    ds = simulate(config, mode="urban", seed=5, duration_s=240.0)
    return config, ds, insfusion.run(ds, config, smooth=True)


def test_smoothed_covariance_is_never_larger_and_ends_on_the_filter(urban_run):
    _, _, (filtered, smoothed) = urban_run
    for block in range(3):   # position, velocity, attitude: P_filter - P_smoothed >= 0
        diff = filtered.cov_blocks[:, block] - smoothed.cov_blocks[:, block]
        scale = np.trace(filtered.cov_blocks[:, block], axis1=1, axis2=2)
        assert (np.linalg.eigvalsh(diff).min(axis=1) >= -1e-9 * scale).all()
    # and it does shrink them where the future observes the past (the start)
    assert smoothed.std_vel_ned_m_s[0].max() < 0.7 * filtered.std_vel_ned_m_s[0].max()
    assert np.allclose(smoothed.trajectory.euler_rad[-1], filtered.trajectory.euler_rad[-1], rtol=0, atol=1e-12)
    assert np.allclose(smoothed.std_ned_m[-1], filtered.std_ned_m[-1], rtol=1e-12)
    assert smoothed.innovations is filtered.innovations


def test_smoothed_velocity_and_attitude_errors_are_smaller_than_the_filters(urban_run):
    _, ds, (filtered, smoothed) = urban_run
    ef, es = nav_errors(filtered.trajectory, ds.truth), nav_errors(smoothed.trajectory, ds.truth)
    rms = lambda a: float(np.sqrt(np.mean(np.sum(a**2, axis=1))))  # noqa: E731
    assert rms(es.vel_ned_m_s) < 0.8 * rms(ef.vel_ned_m_s)
    assert rms(es.phi_rad) < 0.8 * rms(ef.phi_rad)


def test_checkpoints_change_nothing(urban_run):
    from insfusion import _core
    config, ds, _ = urban_run
    inp = prepare(ds, config)
    params = dataclasses.replace(inp.params, covariance_interval_s=0.0)   # the smoother's (§8c)
    args = (params, inp.init, inp.imu[:3000], inp.gnss, inp.mag, None)
    whole = _core.run_batch(*args, smooth=True, checkpoint_rows=10**6)["smoothed"]
    pieces = _core.run_batch(*args, smooth=True, checkpoint_rows=7)["smoothed"]
    for key in ("nav", "std", "cov_blocks", "bias", "extra"):
        assert np.array_equal(whole[key], pieces[key]), key
    with pytest.raises(ValueError, match="checkpoint_rows"):
        _core.run_batch(*args, smooth=True, checkpoint_rows=0)


def test_smoothed_nees_is_inside_the_95_percent_bounds_over_monte_carlo_runs():
    config = insfusion.Config.preset("paper")
    runs = 8
    per_run = []
    for seed in range(runs):
        ds = simulate(config, mode="urban", seed=100 + seed, duration_s=180.0)
        _, smoothed = insfusion.run(ds, config, smooth=True)
        per_run.append(nees(nav_errors(smoothed.trajectory, ds.truth), smoothed.cov_blocks))
    lo, hi = nees_bounds(runs)
    for block in ("position", "velocity", "attitude"):
        avg = np.mean([r[block][::100] for r in per_run], axis=0)   # at the GNSS rate
        assert lo < avg.mean() < hi, (block, avg.mean(), (lo, hi))


def test_the_smoother_bridges_a_60_s_gnss_outage():
    config = insfusion.Config.preset("paper")
    config = config.replace(gnss=dataclasses.replace(config.gnss, outage_every_s=150.0, outage_duration_s=60.0))
    ds = simulate(config, mode="highway", seed=2, duration_s=260.0)
    filtered, smoothed = insfusion.run(ds, config, smooth=True)
    t = filtered.trajectory.t_s - filtered.trajectory.t_s[0]
    out = (t >= 150.0) & (t < 210.0)
    worst_f = _horizontal(nav_errors(filtered.trajectory, ds.truth))[out].max()
    worst_s = _horizontal(nav_errors(smoothed.trajectory, ds.truth))[out].max()
    assert worst_f > 2.0           # the outage did hurt the filter
    assert worst_s < 0.5 * worst_f  # the target: at most half of the filter's


def test_reference_engine_smooths_too():
    config = insfusion.Config.preset("paper")
    ds = simulate(config, mode="urban", seed=7, duration_s=8.0)
    _, cpp = insfusion.run(ds, config, smooth=True)
    _, ref = insfusion.run(ds, config, engine="reference", smooth=True)
    assert ref.engine == "reference"
    np.testing.assert_allclose(ref.trajectory.vel_ned_m_s, cpp.trajectory.vel_ned_m_s, rtol=0, atol=1e-9)


def test_heading_only_fusion_is_smoothed_on_a_pass_without_the_tilt_hold():
    config = insfusion.Config.preset("paper")
    # white GNSS errors, so that position can be compared too (a slowly varying GNSS error is
    # followed by filter and smoother alike, and cannot be smoothed away)
    config = config.replace(filter=dataclasses.replace(config.filter, mag_fusion="heading"),
                            gnss=dataclasses.replace(config.gnss, correlated_fraction=0.0))
    ds = simulate(config, mode="urban", seed=6, duration_s=240.0)
    filtered, smoothed = insfusion.run(ds, config, smooth=True)
    assert any("full gain" in n for n in smoothed.notes)
    assert not any("full gain" in n for n in filtered.notes)
    ef, es = nav_errors(filtered.trajectory, ds.truth), nav_errors(smoothed.trajectory, ds.truth)
    rms = lambda a: float(np.sqrt(np.mean(np.sum(a**2, axis=1))))  # noqa: E731
    for f, s in ((ef.pos_ned_m, es.pos_ned_m), (ef.vel_ned_m_s, es.vel_ned_m_s), (ef.phi_rad, es.phi_rad)):
        assert rms(s) < rms(f)
    # and in vector mode (the default here) the smoother runs on the filter's own pass
    _, vector = insfusion.run(ds, insfusion.Config.preset("paper"), smooth=True)
    assert not any("full gain" in n for n in vector.notes)
