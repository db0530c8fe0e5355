"""The anchored attitude of the magnetometer's Jacobian in the reference (docs/algorithm.md §5b):
held while the vehicle stands still, moved to the estimate otherwise or past the turn angle."""
import numpy as np
import pytest

from insfusion.params import FilterParams
from insfusion.reference.mag_anchor import MagAnchor, rotation_angle_rad
from insfusion.reference.rotation import quat_from_rotvec, quat_multiply

PARAMS = FilterParams(mag_anchor_turn_rad=np.radians(30.0), mag_anchor_still_rate_rad_s=np.radians(2.0),
                      mag_anchor_still_speed_m_s=0.5)
Q0 = quat_from_rotvec(np.radians([3.0, -2.0, 40.0]))
P_VV = np.diag([0.01, 0.01, 0.01]) ** 2      # 1-sigma 0.017 m/s in speed
STILL = (np.zeros(3), P_VV, np.radians([0.5, -0.3, 0.2]))   # v_n, P_vv, omega_ib_b


def _turned(deg, axis=(0.0, 0.0, 1.0)):
    return quat_multiply(quat_from_rotvec(np.radians(deg) * np.asarray(axis)), Q0)


def test_standing_still_the_anchor_is_held_while_the_estimate_moves():
    a = MagAnchor(Q0)
    for deg in (1.0, 5.0, 12.0, 29.0):
        assert np.array_equal(a.follow(_turned(deg), *STILL, PARAMS), Q0)


def test_past_the_turn_angle_it_moves_to_the_estimate():
    a = MagAnchor(Q0)
    q = _turned(31.0, axis=(0.6, 0.0, 0.8))
    assert np.array_equal(a.follow(q, *STILL, PARAMS), q)
    assert np.array_equal(a.follow(_turned(45.0, axis=(0.6, 0.0, 0.8)), *STILL, PARAMS), q)   # 14 deg on


@pytest.mark.parametrize("v_n, omega", [
    (np.array([0.6, 0.0, 0.0]), np.zeros(3)),                    # 0.6 m/s > 0.5 + 3 x 0.017
    (np.zeros(3), np.radians([0.0, 0.0, 2.1])),                  # 2.1 deg/s
], ids=["moving", "turning"])
def test_in_motion_it_follows_the_estimate(v_n, omega):
    a = MagAnchor(Q0)
    q = _turned(2.0)
    assert np.array_equal(a.follow(q, v_n, P_VV, omega, PARAMS), q)


def test_a_speed_inside_three_sigma_of_zero_counts_as_still():
    a = MagAnchor(Q0)
    P_uncertain = np.eye(3) * 0.2**2           # sqrt(tr) = 0.35 m/s: 0.5 + 1.04 m/s allowed
    assert np.array_equal(a.follow(_turned(3.0), np.array([1.2, 0.5, 0.0]), P_uncertain,
                                              np.zeros(3), PARAMS), Q0)


def test_off_it_is_the_estimate():
    a = MagAnchor(Q0)
    off = FilterParams(mag_anchor_turn_rad=0.0)
    q = _turned(3.0)
    assert a.follow(q, *STILL, off) is q


def test_rotation_angle():
    for deg in (0.0, 0.1, 30.0, 179.0):
        assert rotation_angle_rad(quat_from_rotvec(np.radians(deg) * np.array([0.0, 0.6, 0.8]))) == \
            pytest.approx(np.radians(deg), abs=1e-12)
