"""The attitude of the magnetometer's Jacobian (docs/algorithm.md §5b): an anchor q_a, held while
the vehicle stands still, q_J = q_a. After every IMU step and before each magnetometer sample the
anchor moves to the estimate, q_a = q_nb, unless the vehicle is still (|v_n| <= still speed
+ 3 sqrt(tr P_vv) and the compensated body rate |omega_ib_b| <= still rate), and also when the
estimate has turned from the anchor by more than the turn angle, angle(q_a^-1 q_nb) > turn,
angle(q) = 2 atan2(|q_vec|, |q_w|)."""
from __future__ import annotations

import numpy as np

from .rotation import quat_multiply


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def rotation_angle_rad(q: np.ndarray) -> float:
    """The angle of the rotation of a unit quaternion (w, x, y, z), in [0, pi]."""
    return float(2.0 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0])))


class MagAnchor:
    def __init__(self, q_nb: np.ndarray):
        self.q_anchor_nb = np.array(q_nb, dtype=float)

    def follow(self, q_nb: np.ndarray, v_n: np.ndarray, P_vv: np.ndarray, omega_ib_b: np.ndarray,
               params) -> np.ndarray:
        """q_J for the estimate (q_nb, v_n with its covariance P_vv) at the compensated body rate
        omega_ib_b (rad/s); params: FilterParams (mag_anchor_*). mag_anchor_turn_rad = 0: q_nb."""
        if not params.mag_anchor_turn_rad > 0.0:
            return q_nb
        speed_sigma = np.sqrt(max(np.trace(P_vv), 0.0))
        still = (np.linalg.norm(v_n) <= params.mag_anchor_still_speed_m_s + 3.0 * speed_sigma
                 and np.linalg.norm(omega_ib_b) <= params.mag_anchor_still_rate_rad_s)
        turned = rotation_angle_rad(quat_multiply(quat_conjugate(self.q_anchor_nb), q_nb))
        if not still or turned > params.mag_anchor_turn_rad:
            self.q_anchor_nb = np.array(q_nb, dtype=float)
        return self.q_anchor_nb
