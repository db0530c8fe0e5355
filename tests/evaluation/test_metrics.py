import math

import numpy as np
import pytest

from insfusion.dataset import Trajectory
from insfusion.evaluation.errors import EvaluationError, NavErrors, match_times, nav_errors, radii, wrap_pi
from insfusion.evaluation.metrics import average_runs, metrics_from_errors


def _errors(n=1000, pos=None, vel=None, euler=None):
    z = np.zeros((n, 3))
    return NavErrors(t_s=np.arange(n) * 0.01, pos_ned_m=z if pos is None else pos,
                     vel_ned_m_s=z if vel is None else vel, euler_rad=z if euler is None else euler)


def test_constructed_rms_max_p95():
    n = 1000
    pos = np.zeros((n, 3))
    pos[:, 0], pos[:, 1], pos[:, 2] = 3.0, 4.0, np.where(np.arange(n) % 2, 2.0, -2.0)
    vel = np.tile([0.1, 0.2, 0.2], (n, 1))
    euler = np.radians(np.tile([0.3, 0.4, 0.0], (n, 1)))
    m = metrics_from_errors(_errors(n, pos, vel, euler))
    assert m["horizontal_position_m"]["rms"] == pytest.approx(5.0)
    assert m["vertical_position_m"]["rms"] == pytest.approx(2.0)
    assert m["velocity_m_s"]["rms"] == pytest.approx(0.3)
    assert m["roll_pitch_deg"]["rms"] == pytest.approx(math.sqrt((0.09 + 0.16) / 2))
    e = np.linspace(0, 10, n)
    pos = np.column_stack([e, np.zeros(n), np.zeros(n)])
    m = metrics_from_errors(_errors(n, pos))["horizontal_position_m"]
    assert m["max"] == pytest.approx(10.0)
    assert m["p95"] == pytest.approx(np.percentile(e, 95))
    assert m["rms"] == pytest.approx(math.sqrt(np.mean(e ** 2)))


def _traj(t, lat, lon, h, yaw_deg):
    n = t.size
    euler = np.column_stack([np.zeros(n), np.zeros(n), np.radians(yaw_deg)])
    return Trajectory(t_s=t, lat_rad=lat, lon_rad=lon, height_m=h, vel_ned_m_s=np.zeros((n, 3)), euler_rad=euler)


def test_heading_wraps_across_180_and_metres_from_lat_lon():
    t = np.arange(200) * 0.01
    lat0, lon0 = math.radians(53.9), math.radians(27.56)
    M, N = radii(np.array(lat0))
    truth = _traj(t, np.full(200, lat0), np.full(200, lon0), np.full(200, 200.0), np.full(200, 179.5))
    est = _traj(t, np.full(200, lat0 + 3.0 / (M + 200.0)), np.full(200, lon0 + 4.0 / ((N + 200.0) * math.cos(lat0))),
                np.full(200, 199.0), np.full(200, -179.5))   # 1 deg across the wrap
    m = metrics_from_errors(nav_errors(est, truth))
    assert m["heading_deg"]["rms"] == pytest.approx(1.0, abs=1e-9)
    assert m["horizontal_position_m"]["rms"] == pytest.approx(5.0, rel=1e-6)
    assert m["vertical_position_m"]["rms"] == pytest.approx(1.0, rel=1e-9)


def test_times_must_match_exactly():
    t = np.arange(10.0)
    assert np.array_equal(match_times(t[2:5], t), [2, 3, 4])
    with pytest.raises(EvaluationError, match="no truth epoch"):
        match_times(np.array([1.0, 2.5]), t)


def test_wrap_pi_is_half_open_and_exact_inside():
    pi = math.pi
    assert np.array_equal(wrap_pi(np.array([pi, -pi, 3 * pi, -3 * pi, 0.0, -0.0])), [pi, pi, pi, pi, 0.0, 0.0])
    inside = np.array([1e-20, -1e-17, 0.3, -3.1415])
    assert np.array_equal(wrap_pi(inside), inside)    # no rounding through a + pi
    a = np.random.default_rng(4).uniform(-1e4, 1e4, 10000)
    w = wrap_pi(a)
    assert np.all((w > -pi) & (w <= pi))
    turns = (a - w) / (2 * pi)   # a whole number of turns taken off
    assert np.max(np.abs(turns - np.round(turns))) < 1e-9
    odd = (2 * np.arange(-1000, 1000) + 1) * pi   # a / 2 pi rounds either way near k + 1/2
    w = wrap_pi(odd)
    assert np.all((w > -pi) & (w <= pi)) and np.allclose(np.abs(w), pi)


def test_estimate_on_a_prefix_of_the_truth_or_a_subset_gives_the_same_errors():
    n = 300
    rng = np.random.default_rng(5)
    t = np.arange(n) * 0.01
    truth = _traj(t, 0.9 + 1e-6 * rng.standard_normal(n), 0.5 + 1e-6 * rng.standard_normal(n),
                  100.0 + rng.standard_normal(n), rng.uniform(-180, 180, n))
    est = _traj(t, truth.lat_rad + 1e-7, truth.lon_rad - 1e-7, truth.height_m + 0.5, np.degrees(truth.euler_rad[:, 2]) + 2.0)
    prefix = nav_errors(_traj(*(getattr(est, f)[:200] for f in ("t_s", "lat_rad", "lon_rad", "height_m")),
                              np.degrees(est.euler_rad[:200, 2])), truth)   # est = the truth's first 200 epochs
    subset = nav_errors(_traj(*(getattr(est, f)[100:200] for f in ("t_s", "lat_rad", "lon_rad", "height_m")),
                              np.degrees(est.euler_rad[100:200, 2])), truth)   # matched by searching
    for a, b in ((prefix.pos_ned_m, subset.pos_ned_m), (prefix.euler_rad, subset.euler_rad),
                 (prefix.phi_rad, subset.phi_rad)):
        assert np.array_equal(a[100:200], b)
    assert np.allclose(prefix.euler_rad[:, 2], math.radians(2.0)) and np.allclose(prefix.pos_ned_m[:, 2], -0.5)
    without = nav_errors(_traj(*(getattr(est, f)[:200] for f in ("t_s", "lat_rad", "lon_rad", "height_m")),
                               np.degrees(est.euler_rad[:200, 2])), truth, with_phi=False)
    assert without.phi_rad is None and prefix.phi_rad is not None
    every = prefix.every(7)   # the NEES epochs of a Monte Carlo run: views of every 7th epoch
    assert np.array_equal(every.t_s, prefix.t_s[::7]) and np.array_equal(every.phi_rad, prefix.phi_rad[::7])
    assert np.array_equal(every.pos_ned_m, prefix.pos_ned_m[::7]) and without.every(7).phi_rad is None
    assert np.array_equal(without.euler_rad, prefix.euler_rad) and np.array_equal(without.pos_ned_m, prefix.pos_ned_m)


def test_a_bad_truth_is_refused_on_the_prefix_path_too():
    t = np.arange(4.0)
    good = _traj(t, np.full(4, 0.9), np.full(4, 0.5), np.zeros(4), np.zeros(4))
    for bad_t, why in ((np.array([0.0, 1.0, 1.0, 2.0]), "not strictly increasing"),
                       (np.array([2.0, 1.0, 3.0, 4.0]), "not strictly increasing")):
        truth = _traj(bad_t, np.full(4, 0.9), np.full(4, 0.5), np.zeros(4), np.zeros(4))
        est = _traj(bad_t[:3], np.full(3, 0.9), np.full(3, 0.5), np.zeros(3), np.zeros(3))   # the truth's own prefix
        with pytest.raises(EvaluationError, match=why):
            nav_errors(est, truth)
    empty = _traj(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    with pytest.raises(EvaluationError, match="no epochs"):
        nav_errors(empty, empty)
    assert nav_errors(good, good).t_s.size == 4


def test_average_over_runs():
    a = {"horizontal_position_m": {"rms": 1.0, "max": 2.0, "p95": 1.5, "ms": 1.0}}
    b = {"horizontal_position_m": {"rms": 3.0, "max": 5.0, "p95": 2.5, "ms": 9.0}}
    avg = average_runs([a, b])["horizontal_position_m"]
    assert avg["rms"] == pytest.approx(2.0) and avg["max"] == 5.0 and avg["p95"] == pytest.approx(2.0)
    assert avg["pooled_rms"] == pytest.approx(math.sqrt(5.0))
