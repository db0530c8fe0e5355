"""PX4's EKF2 solution as a peer estimate (io/px4_estimate.py): the local-to-geodetic inverse
against the forward azimuthal equidistant projection written here from its definition, the
valid flags, the geoid height, the primary-instance choice, and the two real logs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from insfusion.io.px4 import read_px4
from insfusion.io.px4_estimate import PX4_EARTH_RADIUS_M, ekf2_estimate, local_to_geodetic

R = PX4_EARTH_RADIUS_M


def _forward(lat, lon, lat0, lon0):
    """North, east metres of (lat, lon) from (lat0, lon0): distance along the great circle, in
    the direction of the initial bearing (the projection's definition)."""
    d_lon = lon - lon0
    cos_c = np.sin(lat0) * np.sin(lat) + np.cos(lat0) * np.cos(lat) * np.cos(d_lon)
    c = np.arccos(np.clip(cos_c, -1, 1))
    bearing = np.arctan2(np.sin(d_lon) * np.cos(lat),
                         np.cos(lat0) * np.sin(lat) - np.sin(lat0) * np.cos(lat) * np.cos(d_lon))
    return R * c * np.cos(bearing), R * c * np.sin(bearing)


def test_along_a_meridian_and_the_equator_distance_is_kept():
    lat0 = math.radians(63.4)
    lat, lon = local_to_geodetic(np.array([1000.0]), np.array([0.0]), lat0, 0.3)
    assert lat[0] == pytest.approx(lat0 + 1000.0 / R, abs=1e-15) and lon[0] == pytest.approx(0.3, abs=1e-15)
    lat, lon = local_to_geodetic(np.array([0.0]), np.array([-2500.0]), 0.0, 0.3)
    assert lat[0] == pytest.approx(0.0, abs=1e-15) and lon[0] == pytest.approx(0.3 - 2500.0 / R, abs=1e-15)
    lat, lon = local_to_geodetic(np.zeros(1), np.zeros(1), lat0, 0.3)     # the origin itself
    assert (lat[0], lon[0]) == (lat0, 0.3)


def test_inverse_of_the_forward_projection():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-50e3, 50e3, 200), rng.uniform(-50e3, 50e3, 200)
    for lat0 in (math.radians(63.42), math.radians(-33.9), 0.0):
        lat, lon = local_to_geodetic(x, y, lat0, math.radians(10.4))
        xn, ye = _forward(lat, lon, lat0, math.radians(10.4))
        np.testing.assert_allclose(xn, x, atol=1e-6)
        np.testing.assert_allclose(ye, y, atol=1e-6)


def _lpos(t_us, **over):
    n = t_us.size
    d = {"timestamp": t_us, "x": np.linspace(0, 10, n), "y": np.zeros(n), "z": np.full(n, -2.0),
         "vx": np.ones(n), "vy": np.zeros(n), "vz": np.full(n, 0.5), "ref_lat": np.full(n, 63.0),
         "ref_lon": np.full(n, 10.0), "ref_alt": np.full(n, 100.0), "eph": np.full(n, 0.8),
         "epv": np.full(n, 1.2), "evh": np.full(n, 0.2), "evv": np.full(n, 0.3),
         "xy_valid": np.ones(n, np.uint8), "z_valid": np.ones(n, np.uint8), "xy_global": np.ones(n, np.uint8),
         "z_global": np.ones(n, np.uint8), "v_xy_valid": np.ones(n, np.uint8), "v_z_valid": np.ones(n, np.uint8)}
    d.update(over)
    return d


def _run(topics, gps=None):
    notes = []
    peer = ekf2_estimate(topics, lambda d: np.asarray(d["timestamp"], np.int64), lambda us: us * 1e-6, gps, notes)
    return peer, notes


def test_local_position_valid_flags_geoid_and_sigma():
    t = np.arange(10, dtype=np.int64) * 100_000
    xy_global = np.ones(10, np.uint8)
    xy_global[:4] = 0                                      # no origin yet for the first four
    v_xy = np.ones(10, np.uint8)
    v_xy[7:] = 0
    gps = {"alt": np.array([50_000, 50_000]), "alt_ellipsoid": np.array([89_500, 89_700])}   # mm
    peer, notes = _run({("vehicle_local_position", 0): _lpos(t, xy_global=xy_global, v_xy_valid=v_xy)}, gps)
    pos = peer.position_llh
    np.testing.assert_array_equal(pos.t_s, t[4:] * 1e-6)
    np.testing.assert_allclose(pos.value[:, 2], 100.0 + 2.0 + 39.6)          # ref_alt - z + geoid
    np.testing.assert_allclose(pos.std[0], [0.8 / math.sqrt(2), 0.8 / math.sqrt(2), 1.2])
    np.testing.assert_allclose(pos.value[:, 0], np.radians(63.0) + np.linspace(0, 10, 10)[4:] / R, rtol=0, atol=1e-15)
    v = peer.velocity_ned_m_s
    assert np.isnan(v.value[7:, :2]).all() and np.isfinite(v.value[:7]).all() and (v.value[:, 2] == 0.5).all()
    assert any("geoid height 39.60 m" in n for n in notes)


def test_no_global_origin_no_position_said():
    t = np.arange(5, dtype=np.int64) * 100_000
    peer, notes = _run({("vehicle_local_position", 0): _lpos(t, xy_global=np.zeros(5, np.uint8))})
    assert peer.position_llh is None and peer.velocity_ned_m_s is not None
    assert any("no global position" in n for n in notes)


def _bias(t_us, value):
    d = {"timestamp": t_us}
    for s in ("gyro", "accel"):
        for i in range(3):
            d[f"{s}_bias[{i}]"] = np.full(t_us.size, value)
    return d


def test_bias_samples_follow_the_primary_instance():
    t = np.arange(10, dtype=np.int64) * 1_000_000
    selector = {"timestamp": np.array([0, 4_500_000], np.int64), "primary_instance": np.array([0, 1])}
    topics = {("estimator_sensor_bias", 0): _bias(t, 1.0), ("estimator_sensor_bias", 1): _bias(t + 10, 2.0),
              ("estimator_selector_status", 0): selector}
    peer, _ = _run(topics)
    g = peer.gyro_bias_rad_s
    assert g.t_s.size == 10
    np.testing.assert_array_equal(g.value[:, 0], [1.0] * 5 + [2.0] * 5)
    assert g.std is None                                   # no variances logged: no 1-sigma
    peer, _ = _run({k: v for k, v in topics.items() if k[0] != "estimator_selector_status"})
    np.testing.assert_array_equal(peer.gyro_bias_rad_s.value[:, 0], 1.0)   # no selector: instance 0


def test_a_log_without_ekf2_topics_has_no_peer():
    assert _run({})[0] is None


@pytest.mark.parametrize("log", ["cubeorange_ulg", "fmuv5_ulg"])
def test_real_logs_carry_ekf2_velocity_and_biases(log, request):
    """Both test logs are bench logs on which EKF2 never set a global origin: no position, but the
    vertical velocity and the bias estimates are there, in rad/s of the size of a MEMS bias."""
    ds = read_px4(request.getfixturevalue(log))
    assert ds.peer.position_llh is None
    v = ds.peer.velocity_ned_m_s.value
    assert np.isnan(v[:, :2]).all() and np.isfinite(v[:, 2]).all() and np.abs(v[:, 2]).max() < 1.0
    g = ds.peer.gyro_bias_rad_s
    assert g.t_s.size >= 5 and np.all(np.diff(g.t_s) > 0)
    assert np.abs(g.value).max() < math.radians(5.0)
    assert ds.imu.t_s[0] <= g.t_s[0] + 1.0 and g.t_s[-1] <= ds.imu.t_s[-1] + 1.0
