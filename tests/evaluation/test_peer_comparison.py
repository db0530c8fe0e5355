"""insfusion against a peer estimate carried by the log (evaluation/peer_comparison.py): on a
simulated run whose 'peer' is the truth with known offsets, every difference must equal the
solution's own error (computed independently by nav_errors at the same epochs) minus the offset."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import insfusion
from insfusion.dataset import AttitudeSeries, PeerEstimate, PeerSeries
from insfusion.evaluation.errors import dcm_series, nav_errors, ned_difference
from insfusion.evaluation.peer_comparison import peer_differences
from insfusion.io._common import q_from_C

NORTH_OFFSET_M = 2.0
EAST_VELOCITY_OFFSET_M_S = 0.1
HEADING_OFFSET_DEG = 1.5
GYRO_BIAS_OFFSET_RAD_S = math.radians(0.01)


@pytest.fixture(scope="module")
def run():
    config = insfusion.Config.preset("paper")
    ds = insfusion.simulate(config, mode="urban", seed=5, duration_s=90.0)
    return ds, insfusion.run(ds, config)


def _peer_from_truth(ds, step=7):
    """The truth every `step` epochs, shifted by the known offsets."""
    tr = ds.truth
    k = np.arange(0, tr.t_s.size, step)
    t = tr.t_s[k]
    M = 6378137.0 * (1 - 6.69437999014e-3) / (1 - 6.69437999014e-3 * np.sin(tr.lat_rad[k]) ** 2) ** 1.5
    lat = tr.lat_rad[k] + NORTH_OFFSET_M / (M + tr.height_m[k])
    vel = tr.vel_ned_m_s[k] + np.array([0.0, EAST_VELOCITY_OFFSET_M_S, 0.0])
    euler = tr.euler_rad[k] + np.array([0.0, 0.0, math.radians(HEADING_OFFSET_DEG)])
    gyro = np.full((k.size, 3), GYRO_BIAS_OFFSET_RAD_S)
    peer = PeerEstimate(source="test", position_llh=PeerSeries(t, np.column_stack([lat, tr.lon_rad[k], tr.height_m[k]])),
                        velocity_ned_m_s=PeerSeries(t, vel), gyro_bias_rad_s=PeerSeries(t, gyro))
    orientation = AttitudeSeries(t_s=t, q_nb=q_from_C(dcm_series(euler)))
    return dataclasses.replace(ds, peer=peer, orientation=orientation), k


def _row(rows, group, quantity):
    return next(r for r in rows if r.group == group and r.quantity == quantity)


def test_differences_are_the_solution_error_minus_the_offset(run):
    ds, sol = run
    ds_peer, k = _peer_from_truth(ds)
    rows = peer_differences(sol, ds_peer)
    err = nav_errors(sol.trajectory, ds.truth)      # solution minus truth at every epoch
    idx = np.searchsorted(sol.trajectory.t_s, ds.truth.t_s[k])
    north = _row(rows, "position", "north")
    np.testing.assert_allclose(north.diff, err.pos_ned_m[idx, 0] - NORTH_OFFSET_M, atol=1e-6)
    east_v = _row(rows, "velocity", "east")
    np.testing.assert_allclose(east_v.diff, err.vel_ned_m_s[idx, 1] - EAST_VELOCITY_OFFSET_M_S, atol=1e-9)
    heading = _row(rows, "attitude", "heading")
    np.testing.assert_allclose(heading.diff, np.degrees(err.euler_rad[idx, 2]) - HEADING_OFFSET_DEG, atol=1e-6)
    bias = _row(rows, "gyro bias", "z")
    np.testing.assert_allclose(bias.diff, (sol.gyro_bias_rad_s[idx, 2] - GYRO_BIAS_OFFSET_RAD_S) * 180 / math.pi * 3600,
                               atol=1e-9)
    # our own 1-sigma travels with each row: the share inside 3 sigma is that of |diff| <= 3 sigma
    np.testing.assert_allclose(north.sigma, sol.std_ned_m[idx, 0])
    r = north.row()
    assert r["within_3sigma"] == pytest.approx(np.mean(np.abs(north.diff) <= 3 * north.sigma))
    assert r["rms"] == pytest.approx(math.sqrt(np.mean(north.diff ** 2)))


def test_heading_difference_wraps_across_180_degrees(run):
    ds, sol = run
    tr = ds.truth
    k = np.arange(0, tr.t_s.size, 11)
    euler = sol.trajectory.euler_rad[np.searchsorted(sol.trajectory.t_s, tr.t_s[k])] + np.array([0, 0, math.pi - 0.01])
    ds_peer = dataclasses.replace(ds, peer=None, orientation=AttitudeSeries(t_s=tr.t_s[k], q_nb=q_from_C(dcm_series(euler))))
    heading = _row(peer_differences(sol, ds_peer), "attitude", "heading")
    np.testing.assert_allclose(np.abs(heading.diff), 180.0 - math.degrees(0.01), atol=1e-6)


def test_gnss_rows_put_the_peer_at_the_antenna():
    """Fixes simulated at an antenna 1 m forward and 0.5 m up, the peer the truth at the IMU:
    each GNSS row is the fix minus the truth moved to the antenna, C_nb l added (computed here
    from the truth's attitude), not the fix minus the IMU's position."""
    config = insfusion.Config.preset("paper")
    lever = np.array([1.0, 0.0, -0.5])
    config = config.replace(gnss=dataclasses.replace(config.gnss, lever_arm_m=tuple(lever)))
    ds = insfusion.simulate(config, mode="urban", seed=6, duration_s=60.0)
    assert np.allclose(ds.lever_arm_b_m, lever)
    sol = insfusion.run(ds, config)
    tr = ds.truth
    peer = PeerEstimate(source="truth", position_llh=PeerSeries(tr.t_s, np.column_stack([tr.lat_rad, tr.lon_rad, tr.height_m])))
    ds_peer = dataclasses.replace(ds, peer=peer, orientation=AttitudeSeries(t_s=tr.t_s, q_nb=q_from_C(dcm_series(tr.euler_rad))))
    rows = peer_differences(sol, ds_peer)
    g = ds.gnss
    j = np.searchsorted(tr.t_s, g.t_s)
    assert np.allclose(tr.t_s[j], g.t_s)                    # fixes at truth epochs: no interpolation here
    raw = ned_difference(g.lat_rad, g.lon_rad, g.height_m, tr.lat_rad[j], tr.lon_rad[j], tr.height_m[j])
    expected = raw - dcm_series(tr.euler_rad[j]) @ lever
    got = np.column_stack([_row(rows, "GNSS fixes", a).diff for a in ("north", "east", "down")])
    np.testing.assert_allclose(got, expected, atol=1e-6)
    assert np.max(np.abs(got - raw)) > 0.9                  # the lever arm is not negligible here


def test_body_velocity_against_a_wheel_odometry(run):
    """A peer body velocity C_bn v_n of the truth, forward speed 3 % low (a worn wheel): the
    forward difference is our error plus 3 % of the speed, the lateral one our error only."""
    ds, sol = run
    tr = ds.truth
    v_b = np.einsum("nji,nj->ni", dcm_series(tr.euler_rad), tr.vel_ned_m_s)
    odo = v_b * np.array([0.97, 1.0, 1.0])
    ds_peer = dataclasses.replace(ds, orientation=None, peer=PeerEstimate(source="odo", velocity_body_m_s=PeerSeries(tr.t_s, odo)))
    rows = peer_differences(sol, ds_peer)
    fwd, lat = _row(rows, "body velocity", "x"), _row(rows, "body velocity", "y")
    moving = v_b[:, 0] > 5.0
    assert np.median(fwd.diff[moving] / v_b[moving, 0]) == pytest.approx(0.03, abs=0.005)
    est = sol.trajectory
    i = np.searchsorted(est.t_s, tr.t_s)
    assert np.allclose(est.t_s[i], tr.t_s)                  # one solution epoch per truth epoch
    ours_b = np.einsum("nji,nj->ni", dcm_series(est.euler_rad[i]), est.vel_ned_m_s[i])
    np.testing.assert_allclose(lat.diff, ours_b[:, 1] - odo[:, 1], atol=1e-9)
    assert np.median(np.abs(lat.diff)) < 0.1                 # the lateral row holds no 3 % term


def test_no_peer_no_rows(run):
    ds, sol = run
    assert peer_differences(sol, dataclasses.replace(ds, peer=None, orientation=None)) == []
