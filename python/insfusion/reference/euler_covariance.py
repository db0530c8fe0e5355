"""The Euler angles' 1-sigma from the covariance of phi (euler_covariance.hpp, whose comment has
the derivation): the NumPy reference of _core.euler_std, which solution.csv's std_roll_deg,
std_pitch_deg and std_yaw_deg come from."""
from __future__ import annotations

import numpy as np


def euler_std(euler_rad: np.ndarray, P_att: np.ndarray) -> np.ndarray:
    """1-sigma of (roll, pitch, yaw), (N, 3), from the covariance of phi (n-frame), (N, 3, 3):
    the variance of angle i is r P r^T for its row r of
    E^-1 = [[cy/cp, sy/cp, 0], [-sy, cy, 0], [cy tp, sy tp, 1]], over the symmetric part of P."""
    _, pitch, yaw = np.asarray(euler_rad, dtype=float).T
    P_att = np.asarray(P_att, dtype=float)
    cy, sy, cp, tp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.tan(pitch)
    P00, P11, P22 = P_att[:, 0, 0], P_att[:, 1, 1], P_att[:, 2, 2]
    P01, P02, P12 = [0.5 * (P_att[:, i, j] + P_att[:, j, i]) for i, j in ((0, 1), (0, 2), (1, 2))]

    def horizontal(a, b):   # r P r^T for r = (a, b, 0)
        return a * a * P00 + b * b * P11 + 2.0 * a * b * P01

    a, b = cy * tp, sy * tp   # the yaw row, r = (a, b, 1)
    var = np.column_stack([horizontal(cy / cp, sy / cp), horizontal(-sy, cy),
                           horizontal(a, b) + P22 + 2.0 * (a * P02 + b * P12)])
    return np.sqrt(np.clip(var, 0.0, None))
