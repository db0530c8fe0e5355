"""Realized statistics of every simulated sensor error against its configuration."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from insfusion import Config
from insfusion.config import GnssSpec, ImuSpec, MagSpec
from insfusion.sim import gnss as G
from insfusion.sim import simulate
from insfusion.sim.sensors import imu_errors, mag_disturbance, measure_mag

DEG = math.pi / 180


def _autocorr(x, lag):
    x = x - x.mean(axis=0)
    return float(np.sum(x[:-lag] * x[lag:]) / np.sum(x * x))


def _sim(config, error_free=False, **kw):
    cfg = config.replace(sim=dataclasses.replace(config.sim, error_free=error_free))
    return simulate(cfg, **kw)


def test_imu_error_components_match_the_paper_specification():
    """Over many seeds: constant bias sigma; per run: white sigma and the drift's sigma."""
    spec = Config.preset("paper").imu
    gb, ab = [], []
    for seed in range(600):
        e = imu_errors(spec, 2, np.random.default_rng(seed))
        gb.append(e.gyro_bias[0])
        ab.append(e.accel_bias[0])
    assert np.std(gb, axis=0) == pytest.approx([0.2 * DEG] * 3, rel=0.1)
    assert np.std(ab, axis=0) == pytest.approx([0.08] * 3, rel=0.1)
    e = imu_errors(spec, 100_000, np.random.default_rng(1))
    assert e.gyro_white.std(axis=0) == pytest.approx([0.1 * DEG] * 3, rel=0.02)
    assert e.accel_white.std(axis=0) == pytest.approx([0.05] * 3, rel=0.02)
    assert np.all(e.gyro_bias == e.gyro_bias[0])                        # constant over the run
    # the drift with T = 1 h barely moves over 1000 s: its initial value is the stationary draw
    g0 = np.array([imu_errors(spec, 1, np.random.default_rng(s)).gyro_markov[0] for s in range(600)])
    assert g0.std(axis=0) == pytest.approx([0.04 * DEG] * 3, rel=0.1)


def test_imu_gauss_markov_autocorrelation_at_T():
    spec = dataclasses.replace(ImuSpec(), rate_hz=100.0, gyro_markov_sigma_deg_s=0.04, gyro_markov_time_s=2.0,
                               accel_markov_sigma_m_s2=0.03, accel_markov_time_s=2.0)
    e = imu_errors(spec, 400_000, np.random.default_rng(2))
    for x, sigma in ((e.gyro_markov, 0.04 * DEG), (e.accel_markov, 0.03)):
        assert np.mean([_autocorr(x[:, i], 200) for i in range(3)]) == pytest.approx(math.exp(-1), abs=0.03)
        assert x.std(axis=0) == pytest.approx([sigma] * 3, rel=0.05)


def test_simulated_imu_is_truth_plus_errors():
    """End to end: measured - error-free = the configured white noise when only that is set."""
    cfg = Config.preset("paper")
    white_only = cfg.replace(imu=dataclasses.replace(cfg.imu, gyro_bias_deg_s=0.0, gyro_markov_sigma_deg_s=0.0,
                                                     accel_bias_m_s2=0.0, accel_markov_sigma_m_s2=0.0))
    ds = _sim(white_only, mode="urban", seed=4, duration_s=120.0)
    ref = _sim(white_only, True, mode="urban", seed=4, duration_s=120.0)
    dg = ds.imu.gyro_rad_s - ref.imu.gyro_rad_s
    da = ds.imu.accel_m_s2 - ref.imu.accel_m_s2
    assert dg.std(axis=0) == pytest.approx([0.1 * DEG] * 3, rel=0.04)
    assert da.std(axis=0) == pytest.approx([0.05] * 3, rel=0.04)
    assert abs(_autocorr(da[:, 0], 1)) < 0.03
    np.testing.assert_array_equal(ds.truth.lat_rad, ref.truth.lat_rad)
    # with the full specification the error is bias + drift + white: its mean over a run is the
    # (constant + slowly drifting) bias, within the white noise's standard error
    full = _sim(cfg, mode="static", seed=4, duration_s=120.0)
    still = _sim(cfg, True, mode="static", seed=4, duration_s=120.0)
    mean = (full.imu.accel_m_s2 - still.imu.accel_m_s2).mean(axis=0)
    assert np.all(np.abs(mean) < 5 * math.hypot(0.08, 0.03))


def test_magnetometer_white_noise_and_iron():
    cfg = Config.preset("paper")
    spec = dataclasses.replace(cfg.mag, hard_iron_uT=(5.0, -3.0, 1.0), soft_iron_scale=(1.02, 0.97, 1.0),
                               soft_iron_offdiag=(0.01, 0.0, -0.02))
    t = np.arange(50_000) / 100.0
    rng = np.random.default_rng(5)
    c_nb = np.broadcast_to(np.eye(3), (t.size, 3, 3))
    m_n = np.broadcast_to([17e-6, 2e-6, 48e-6], (t.size, 3))
    m = measure_mag(spec, t, c_nb, m_n, rng)
    s = np.array([[1.02, 0.01, 0.0], [0.01, 0.97, -0.02], [0.0, -0.02, 1.0]])
    expected = s @ np.array([17e-6, 2e-6, 48e-6]) + np.array([5.0, -3.0, 1.0]) * 1e-6
    assert m.mean(axis=0) == pytest.approx(expected, abs=3 * 0.4e-6 / math.sqrt(t.size))
    assert m.std(axis=0) == pytest.approx([0.4e-6] * 3, rel=0.02)
    # the simulated dataset: the error-free magnitude is the WMM's, about 50 uT at Minsk
    ds = _sim(cfg, True, mode="figure8", seed=1, duration_s=60.0)
    mag = np.linalg.norm(ds.mag.field_b_T, axis=1)
    assert 45e-6 < mag.mean() < 55e-6 and mag.std() < 1e-9


def test_magnetometer_disturbances():
    spec = dataclasses.replace(MagSpec(), disturbance_rate_hz=0.02, disturbance_uT=10.0, disturbance_duration_s=2.0)
    t = np.arange(2_000_000) / 100.0                          # 20000 s: about 400 events
    d = mag_disturbance(spec, t, np.random.default_rng(6))
    active = np.any(d != 0.0, axis=1)
    starts = np.count_nonzero(active[1:] & ~active[:-1])
    assert starts == pytest.approx(400, rel=0.2)               # Poisson, minus overlaps
    peak = np.abs(d).max()
    assert 20e-6 < peak < 80e-6


def test_gnss_error_split_and_correlation():
    spec = dataclasses.replace(GnssSpec(), correlated_fraction=0.6, markov_time_s=20.0,
                               velocity_correlated_fraction=0.3, velocity_markov_time_s=10.0)
    t = np.arange(200_000, dtype=float)
    e = G.gnss_errors(spec, t, np.random.default_rng(7))
    sig = np.array([4.38 / math.sqrt(2), 4.38 / math.sqrt(2), 5.93])
    assert e.pos.std(axis=0) == pytest.approx(sig, rel=0.03)
    assert math.sqrt(np.mean(e.pos[:, 0] ** 2 + e.pos[:, 1] ** 2)) == pytest.approx(4.38, rel=0.03)
    assert e.pos_markov.std(axis=0) == pytest.approx(sig * math.sqrt(0.6), rel=0.03)
    assert e.pos_white.std(axis=0) == pytest.approx(sig * math.sqrt(0.4), rel=0.02)
    # total autocorrelation at lag T: f / e; at lag 1: f exp(-1/T)
    for i in range(3):
        assert _autocorr(e.pos[:, i], 20) == pytest.approx(0.6 * math.exp(-1), abs=0.03)
        assert _autocorr(e.pos[:, i], 1) == pytest.approx(0.6 * math.exp(-1 / 20), abs=0.03)
    assert e.vel.std(axis=0) == pytest.approx([0.2] * 3, rel=0.03)
    assert _autocorr(e.vel[:, 0], 10) == pytest.approx(0.3 * math.exp(-1), abs=0.03)


def test_gnss_outages_outliers_lever_arm_and_reported_sigma():
    cfg = Config.preset("paper")
    gspec = dataclasses.replace(cfg.gnss, outage_every_s=100.0, outage_duration_s=20.0,
                                outlier_probability=0.05, outlier_m=50.0, lever_arm_m=(1.0, 0.5, -1.2))
    cfg = cfg.replace(gnss=gspec)
    ds = _sim(cfg, mode="winding", seed=3, duration_s=600.0)
    t = ds.gnss.t_s
    assert not np.any((t >= 100.0) & (np.mod(t, 100.0) < 20.0))
    assert t.size == 601 - 5 * 20 - 1          # outages at 100..500 s, and the one starting at 600 s
    np.testing.assert_allclose(ds.gnss.std_ned_m, [[4.38 / math.sqrt(2), 4.38 / math.sqrt(2), 5.93]] * t.size)
    np.testing.assert_allclose(ds.gnss.std_vel_m_s, 0.2)
    np.testing.assert_array_equal(ds.lever_arm_b_m, [1.0, 0.5, -1.2])
    # error-free: the fixes are the antenna, r + C_nb l, and v + C_nb (omega_nb_b x l)
    ref = _sim(cfg, True, mode="winding", seed=3, duration_s=600.0)
    k = np.rint(ref.gnss.t_s * 100).astype(int)
    tr = ref.truth
    lat, lon, h = tr.lat_rad[k], tr.lon_rad[k], tr.height_m[k]
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    w = 1 - e2 * np.sin(lat) ** 2
    m, n = a * (1 - e2) / w ** 1.5, a / np.sqrt(w)
    d_ned = np.column_stack([(ref.gnss.lat_rad - lat) * (m + h), (ref.gnss.lon_rad - lon) * (n + h) * np.cos(lat),
                             -(ref.gnss.height_m - h)])
    r, p, y = tr.euler_rad[k].T
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    c_nb = np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]]).transpose(2, 0, 1)
    np.testing.assert_allclose(d_ned, c_nb @ np.array([1.0, 0.5, -1.2]), atol=1e-6)
    assert np.abs(ref.gnss.vel_ned_m_s - tr.vel_ned_m_s[k]).max() < 0.5     # the lever-arm term, turning
    # outliers: about 5 % of the fixes are far off
    err = np.hypot((ds.gnss.lat_rad - ref.gnss.lat_rad) * 6.37e6,
                   (ds.gnss.lon_rad - ref.gnss.lon_rad) * 6.39e6 * np.cos(lat))
    assert 0.01 < np.mean(err > 30.0) < 0.1


def test_scale_factor_errors_scale_the_true_output_and_change_no_other_draw():
    spec = dataclasses.replace(Config.preset("paper").imu, gyro_scale_ppm=500.0, accel_scale_ppm=800.0)
    scales = np.array([imu_errors(spec, 2, np.random.default_rng(s)).gyro_scale for s in range(800)])
    assert np.std(scales, axis=0) == pytest.approx([500e-6] * 3, rel=0.1)
    from insfusion.sim.sensors import measure_imu
    e = imu_errors(spec, 3, np.random.default_rng(9))
    gyro, accel = measure_imu(e, np.full((3, 3), 0.5), np.full((3, 3), -9.8))
    assert np.allclose(gyro, 0.5 * (1 + e.gyro_scale) + e.gyro)
    assert np.allclose(accel, -9.8 * (1 + e.accel_scale) + e.accel)
    # drawn after the others: the additive errors of a seed are those without scale factors
    plain = imu_errors(Config.preset("paper").imu, 3, np.random.default_rng(9))
    assert np.array_equal(plain.gyro, e.gyro) and np.array_equal(plain.accel_white, e.accel_white)


def test_field_model_error_offsets_the_simulated_field():
    """[mag] field_error_nT adds a fixed NED offset to the model's field; field_error_draw adds a
    draw from field_error_sigma_nT per seed (and leaves the other sensors' noise as it was)."""
    base = Config.preset("paper")
    clean = _sim(base, error_free=True, mode="static", seed=3, duration_s=2.0)
    off = base.replace(mag=dataclasses.replace(base.mag, field_error_nT=(0.0, 0.0, 300.0)))
    shifted = _sim(off, error_free=True, mode="static", seed=3, duration_s=2.0)
    # static and level: body z is down, so the whole offset shows on z
    d = shifted.mag.field_b_T - clean.mag.field_b_T
    assert np.allclose(d, [0.0, 0.0, 300e-9], atol=2e-10)
    assert any("differs from the geomagnetic model" in n for n in shifted.notes)
    drawn = base.replace(mag=dataclasses.replace(base.mag, field_error_draw=True))
    offsets = []
    for seed in range(200):
        ds = _sim(drawn, error_free=True, mode="static", seed=seed, duration_s=0.02)
        ref = _sim(base, error_free=True, mode="static", seed=seed, duration_s=0.02)
        offsets.append(ds.mag.field_b_T[0] - ref.mag.field_b_T[0])
    sd = np.std(offsets, axis=0)
    # level at rest, body x along the start yaw (north): (N, E, D) -> (x, y, z)
    assert sd == pytest.approx([137e-9, 89e-9, 141e-9], rel=0.15)
    ds = _sim(drawn, mode="urban", seed=5, duration_s=5.0)
    ref = _sim(base, mode="urban", seed=5, duration_s=5.0)
    assert np.array_equal(ds.imu.gyro_rad_s, ref.imu.gyro_rad_s)
    assert np.array_equal(ds.gnss.lat_rad, ref.gnss.lat_rad)
