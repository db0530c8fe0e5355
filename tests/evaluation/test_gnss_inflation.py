import dataclasses
import math

import numpy as np
import pytest

from insfusion import Config, simulate
from insfusion.config import ConfigError
from insfusion.gnss_noise import correlated_inflation, gnss_array
from insfusion.evaluation.subsystems import gnss_errors


def test_inflation_limits():
    assert correlated_inflation(0.0, 2000.0, 1.0, 1e9) == 1.0
    assert correlated_inflation(0.92, 2000.0, 1.0, 0.0) == 1.0
    # W >> T: equivalent white noise 2 T / dt
    assert correlated_inflation(1.0, 2000.0, 1.0, 1e9) == pytest.approx(4000.0, rel=1e-5)
    # W << T: the correlated part does not average, n = W / dt
    assert correlated_inflation(1.0, 2000.0, 1.0, 2.0) == pytest.approx(2.0, rel=1e-3)
    f = 0.5
    assert correlated_inflation(f, 60.0, 1.0, 1e9) == pytest.approx((1 - f) + f * 120.0, rel=1e-6)


def test_gnss_array_scales_std_from_the_spec_only():
    cfg = Config.preset("paper")
    cfg = cfg.replace(filter=dataclasses.replace(cfg.filter, gnss_correlated_error="inflate"))
    ds = simulate(cfg, mode="static", seed=2, duration_s=10)
    off = cfg.replace(filter=dataclasses.replace(cfg.filter, gnss_correlation_window_s=0.0))
    a, b = gnss_array(ds, off), gnss_array(ds, cfg)
    k = math.sqrt(correlated_inflation(0.92, 2000.0, 1.0, 1e9))
    assert np.allclose(b[:, 7:10], a[:, 7:10] * k)
    assert np.allclose(b[:, 10:13], a[:, 10:13])          # velocity: white in the preset
    with pytest.raises(ConfigError, match="gnss_correlation_window_s"):
        Config.from_dict({"filter": {"gnss_correlation_window_s": -1.0}})


def test_considered_gnss_error_is_in_the_reported_position_sigma():
    """'consider' (the default): the filter follows the GNSS, and the reported position 1-sigma
    carries the Gauss-Markov GNSS error it cannot estimate, so its NEES over the truth is ~3."""
    from insfusion import run
    cfg = Config.preset("paper")
    ignore = cfg.replace(filter=dataclasses.replace(cfg.filter, gnss_correlated_error="ignore"))
    ds = simulate(cfg, mode="urban", seed=8, duration_s=120)
    considered, ignored = run(ds, cfg), run(ds, ignore)
    sigma_c = math.sqrt(cfg.gnss.correlated_fraction) * np.array([cfg.gnss.std_n_m, cfg.gnss.std_n_m, cfg.gnss.std_d_m])
    # Same estimates (the filter is unchanged), larger reported sigma: sqrt(P + sigma_c^2).
    np.testing.assert_array_equal(considered.trajectory.lat_rad, ignored.trajectory.lat_rad)
    np.testing.assert_allclose(considered.std_ned_m ** 2, ignored.std_ned_m ** 2 + sigma_c ** 2, rtol=1e-12)
    np.testing.assert_allclose(considered.cov_blocks[:, 0].diagonal(axis1=1, axis2=2),
                               ignored.cov_blocks[:, 0].diagonal(axis1=1, axis2=2) + sigma_c ** 2, rtol=1e-12)
    assert any("cannot be estimated" in n for n in considered.notes)


def test_gnss_only_errors_account_for_lever_arm():
    cfg = Config.preset("ideal")
    cfg = cfg.replace(gnss=dataclasses.replace(cfg.gnss, lever_arm_m=(1.0, 0.5, -1.2)),
                      sim=dataclasses.replace(cfg.sim, error_free=True))
    ds = simulate(cfg, mode="urban", seed=3, duration_s=60)
    e = gnss_errors(ds)
    assert np.max(np.abs(e.pos_ned_m)) < 1e-6
    assert np.max(np.abs(e.vel_ned_m_s)) < 0.02
