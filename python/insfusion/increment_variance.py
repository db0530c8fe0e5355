"""Variance of IMU increments that the noise model does not hold (docs/algorithm.md §8,
"Increment variance"): intervals whose samples the logger dropped, and clipped samples.

Sample k stands for the mean rate over (t_{k-1}, t_k] (increments.rates_to_increments), so an
interval longer than the sensor's own carries the next sample's rate over time it did not
measure, and a saturated sample reads less than the motion. Both errors are unknown but not
small when the vehicle is shaken; the filter is told their size instead of trusting the data.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Config
from .dataset import ImuData

GAP_FACTOR = 1.5   # an interval longer than this times the median has samples missing


@dataclass
class IncrementVariance:
    var: np.ndarray           # (N, 2) [attitude rad^2, velocity (m/s)^2] per axis, row 0 zero
    n_gaps: int
    missing_s: float
    longest_gap_s: float
    n_clipped: int
    max_std_att_rad: float
    max_std_vel_m_s: float

    def note(self) -> str | None:
        if not (self.n_gaps or self.n_clipped):
            return None
        parts = []
        if self.n_gaps:
            parts.append(f"{self.n_gaps} interval(s) with unlogged samples ({self.missing_s:.3f} s missing, "
                         f"the longest {self.longest_gap_s:.3f} s)")
        if self.n_clipped:
            parts.append(f"{self.n_clipped} clipped sample(s)")
        return (f"IMU: {' and '.join(parts)} add process noise for the motion the data do not hold: "
                f"up to {np.degrees(self.max_std_att_rad):.3g} deg attitude and {self.max_std_vel_m_s:.3g} m/s "
                "velocity (1-sigma per axis, [filter] imu_gap_noise / imu_clip_noise)")


def unlogged_motion_std(t_s: np.ndarray, rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma (N,) of the increment error over intervals with samples missing, and the missing time.

    An interval k longer than GAP_FACTOR x the median interval dt misses T = (t_k - t_{k-1}) - dt
    of data, filled with sample k's rate. If the rate changed linearly from sample k-1 to k across
    the interval, the filled increment is off by |rate_k - rate_{k-1}| T / 2; that is taken as the
    1-sigma on each axis (the norm of the change, so no axis is credited with less). A long gap in
    which the rate comes back to where it was is beyond this model: the summary gives the longest."""
    steps = np.diff(t_s)
    nominal = float(np.median(steps))
    k = np.flatnonzero(steps > GAP_FACTOR * nominal) + 1   # the samples after an interval with samples missing
    missing, std = np.zeros(t_s.size), np.zeros(t_s.size)
    missing[k] = steps[k - 1] - nominal
    std[k] = np.linalg.norm(rate[k] - rate[k - 1], axis=1) * missing[k] / 2.0
    return std, missing


def clipped_std(t_s: np.ndarray, rate: np.ndarray, clipped: np.ndarray | None) -> np.ndarray:
    """1-sigma (N,) of the increment lost by a clipped sample: on a saturated axis the part that was
    not measured is taken as large as the part that was, |rate_axis| dt (the largest clipped axis)."""
    std = np.zeros(t_s.size)
    if clipped is None:
        return std
    dt = np.zeros(t_s.size)
    dt[1:] = np.diff(t_s)
    std[:] = np.max(np.where(clipped, np.abs(rate), 0.0), axis=1) * dt
    std[0] = 0.0
    return std


def increment_variance(imu: ImuData, config: Config) -> IncrementVariance:
    """The engines' imu_increment_var (N, 2) from the gaps and clipping flags of imu."""
    flt = config.filter
    n = imu.t_s.size
    std_att, std_vel = np.zeros(n), np.zeros(n)
    n_gaps, missing_s, longest_gap_s, n_clipped = 0, 0.0, 0.0, 0
    if flt.imu_gap_noise and n > 2:
        gap_att, missing = unlogged_motion_std(imu.t_s, imu.gyro_rad_s)
        gap_vel, _ = unlogged_motion_std(imu.t_s, imu.accel_m_s2)
        std_att, std_vel = gap_att, gap_vel
        n_gaps, missing_s, longest_gap_s = int(np.count_nonzero(missing)), float(missing.sum()), float(missing.max())
    if flt.imu_clip_noise:
        if imu.gyro_clipped is not None:
            std_att = np.hypot(std_att, clipped_std(imu.t_s, imu.gyro_rad_s, imu.gyro_clipped))
        if imu.accel_clipped is not None:
            std_vel = np.hypot(std_vel, clipped_std(imu.t_s, imu.accel_m_s2, imu.accel_clipped))
        flags = [np.any(c, axis=1) for c in (imu.gyro_clipped, imu.accel_clipped) if c is not None]
        n_clipped = int(np.count_nonzero(np.logical_or.reduce(flags))) if flags else 0
    var = np.ascontiguousarray(np.column_stack([std_att ** 2, std_vel ** 2]))
    return IncrementVariance(var=var, n_gaps=n_gaps, missing_s=missing_s, longest_gap_s=longest_gap_s,
                             n_clipped=n_clipped,
                             max_std_att_rad=float(std_att.max(initial=0.0)),
                             max_std_vel_m_s=float(std_vel.max(initial=0.0)))
