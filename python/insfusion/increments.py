"""IMU rates to the engines' increments (docs/algorithm.md §9): sample k is the mean rate over
(t_{k-1}, t_k], so its increment is rate_k (t_k - t_{k-1}); row 0 carries none."""
from __future__ import annotations

import numpy as np

from .dataset import ImuData


def rates_to_increments(t_s: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Sample k is the mean over (t_{k-1}, t_k]: increment = rate * dt; row 0 has none."""
    inc = np.zeros_like(rate)
    inc[1:] = rate[1:] * np.diff(t_s)[:, None]
    return inc


def imu_increments(imu: ImuData) -> np.ndarray:
    """(N, 7) engine rows [t, dtheta xyz, dvel xyz] of the IMU samples."""
    return np.ascontiguousarray(np.column_stack([imu.t_s, rates_to_increments(imu.t_s, imu.gyro_rad_s),
                                                 rates_to_increments(imu.t_s, imu.accel_m_s2)]))
