"""Errors of a trajectory against a truth: N, E, D metres from the lat/lon/height differences with
the WGS-84 radii, NED velocity, Euler angles (wrapped) and the attitude error vector phi.

Times are matched exactly: every epoch of the estimate must be an epoch of the truth (up to
`TIME_TOLERANCE_S`, which absorbs decimal printing in CSV files); otherwise `EvaluationError`
names the first epoch that has no truth. The truth may hold more epochs than the estimate.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dataset import Trajectory
from ..reference.earth import WGS84_A_M, WGS84_E2
from ..reference.rotation import dcm_from_euler

TIME_TOLERANCE_S = 1e-6


class EvaluationError(ValueError):
    """The estimate and the truth cannot be compared (times, shapes)."""


@dataclass
class NavErrors:
    """Estimate minus truth at the estimate's epochs."""
    t_s: np.ndarray          # (N,)
    pos_ned_m: np.ndarray    # (N, 3) dN, dE, dD (dD = -(h_hat - h))
    vel_ned_m_s: np.ndarray  # (N, 3)
    euler_rad: np.ndarray    # (N, 3) droll, dpitch, dyaw, each wrapped to (-pi, pi]
    phi_rad: np.ndarray | None = None   # (N, 3) n-frame rotation error: C_hat = exp(-[phi x]) C

    def every(self, step: int) -> "NavErrors":
        """Every step-th epoch (views, no copies)."""
        sl = slice(None, None, step)
        return NavErrors(self.t_s[sl], self.pos_ned_m[sl], self.vel_ned_m_s[sl], self.euler_rad[sl],
                         None if self.phi_rad is None else self.phi_rad[sl])


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]: a - 2 pi round(a / 2 pi), exact for |a| < pi (no detour through
    a + pi), and a third of the time of np.mod."""
    a = np.asarray(a, float)
    w = a - (2.0 * np.pi) * np.rint(a * (0.5 / np.pi))
    # near an odd multiple of pi the rounding of a / 2 pi may land a turn off: back into (-pi, pi]
    return np.where(w <= -np.pi, w + 2.0 * np.pi, np.where(w > np.pi, w - 2.0 * np.pi, w))


def check_truth_times(t_truth: np.ndarray) -> None:
    """EvaluationError unless the truth has epochs at strictly increasing times."""
    if t_truth.size == 0:
        raise EvaluationError("the truth has no epochs")
    if np.any(np.diff(t_truth) <= 0):
        raise EvaluationError("the truth's times are not strictly increasing")


def match_times(t_est: np.ndarray, t_truth: np.ndarray, what: str = "estimate") -> np.ndarray:
    """Index into t_truth of every epoch of t_est; EvaluationError if one has no exact match."""
    t_est, t_truth = np.asarray(t_est, float), np.asarray(t_truth, float)
    check_truth_times(t_truth)
    k = np.clip(np.searchsorted(t_truth, t_est), 0, t_truth.size - 1)
    km = np.clip(k - 1, 0, t_truth.size - 1)
    k = np.where(np.abs(t_truth[km] - t_est) < np.abs(t_truth[k] - t_est), km, k)
    bad = np.flatnonzero(np.abs(t_truth[k] - t_est) > TIME_TOLERANCE_S)
    if bad.size:
        i = int(bad[0])
        raise EvaluationError(
            f"{what} epoch {i} (t = {t_est[i]:.9g} s) has no truth epoch at the same time "
            f"(nearest {t_truth[k[i]]:.9g} s); {bad.size} of {t_est.size} epochs unmatched. Times are "
            f"matched exactly (tolerance {TIME_TOLERANCE_S:g} s), not interpolated: give the truth at "
            f"the estimate's epochs")
    return k


def radii(lat_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """WGS-84 meridian and prime-vertical radii (m), vectorized (docs/algorithm.md §1)."""
    sin_lat = np.sin(lat_rad)
    w2 = 1.0 - WGS84_E2 * (sin_lat * sin_lat)
    w = np.sqrt(w2)
    return WGS84_A_M * (1.0 - WGS84_E2) / (w2 * w), WGS84_A_M / w   # w^3 without pow: a fifth of the time


def ned_difference(lat_hat, lon_hat, h_hat, lat, lon, h) -> np.ndarray:
    """(N, 3) N, E, D metres of (lat_hat, lon_hat, h_hat) relative to (lat, lon, h)."""
    M, N = radii(np.asarray(lat, float))
    d_lon = wrap_pi(np.asarray(lon_hat) - np.asarray(lon))
    return np.column_stack([(np.asarray(lat_hat) - lat) * (M + h), d_lon * (N + h) * np.cos(lat),
                            -(np.asarray(h_hat) - h)])


def dcm_series(euler_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) C_nb from ZYX Euler angles."""
    r, p, y = np.asarray(euler_rad, float).T
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    C = np.empty((r.size, 3, 3))
    C[:, 0, 0], C[:, 0, 1], C[:, 0, 2] = cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy
    C[:, 1, 0], C[:, 1, 1], C[:, 1, 2] = cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy
    C[:, 2, 0], C[:, 2, 1], C[:, 2, 2] = -sp, sr * cp, cr * cp
    return C


def _quat_parts(euler_rad: np.ndarray) -> tuple[np.ndarray, ...]:
    """(w, x, y, z) of q_nb (Hamilton, C_nb = R(q)) from ZYX Euler angles (N, 3): qz(yaw) qy(pitch)
    qx(roll), each component a contiguous (N,) array."""
    half = 0.5 * np.asarray(euler_rad, float).T
    cr, cp, cy = np.cos(half)
    sr, sp, sy = np.sin(half)
    crcp, srsp, srcp, crsp = cr * cp, sr * sp, sr * cp, cr * sp
    return crcp * cy + srsp * sy, srcp * cy - crsp * sy, crsp * cy + srcp * sy, crcp * sy - srsp * cy


def quat_series(euler_rad: np.ndarray) -> np.ndarray:
    """(N, 4) q_nb (w, x, y, z; Hamilton, C_nb = R(q)) from ZYX Euler angles: qz(yaw) qy(pitch) qx(roll)."""
    return np.column_stack(_quat_parts(euler_rad))


def attitude_phi(euler_hat: np.ndarray, euler_true: np.ndarray) -> np.ndarray:
    """phi with C_hat = exp(-[phi x]) C (docs/algorithm.md §0): phi = -log(C_hat C^T), from the
    quaternion d = q_hat q^* (R(d) = C_hat C^T), taken with w >= 0, as -2 atan2(|v|, w) v / |v|."""
    w1, x1, y1, z1 = _quat_parts(euler_hat)
    w2, x2, y2, z2 = _quat_parts(euler_true)
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    vx = w2 * x1 - w1 * x2 - y1 * z2 + z1 * y2
    vy = w2 * y1 - w1 * y2 - z1 * x2 + x1 * z2
    vz = w2 * z1 - w1 * z2 - x1 * y2 + y1 * x2
    sign = np.where(w < 0.0, -1.0, 1.0)
    w *= sign
    norm_v = np.sqrt(vx * vx + vy * vy + vz * vz)
    # -angle / |v| (the sign of d taken with w >= 0), with its limit 2 / w as |v| -> 0
    small = norm_v <= 1e-12
    scale = -sign * np.where(small, 2.0 / w, 2.0 * np.arctan2(norm_v, w) / np.where(small, 1.0, norm_v))
    return np.column_stack([vx * scale, vy * scale, vz * scale])


def nav_errors(est: Trajectory, truth: Trajectory, what: str = "solution", with_phi: bool = True) -> NavErrors:
    """Errors of `est` against `truth` at est's epochs (exact time match); with_phi=False leaves
    out the attitude error vector, which only the NEES needs (a third of the time)."""
    n = np.asarray(est.t_s).size
    if n <= truth.t_s.size and np.array_equal(est.t_s, truth.t_s[:n]):
        check_truth_times(np.asarray(truth.t_s, float))   # as match_times does on the other path
        k = slice(0, n)    # the estimate on the truth's own first n epochs (a run of a simulation): no copies
    else:
        k = match_times(est.t_s, truth.t_s, what)
    lat, lon, h = truth.lat_rad[k], truth.lon_rad[k], truth.height_m[k]
    pos = ned_difference(est.lat_rad, est.lon_rad, est.height_m, lat, lon, h)
    vel = np.asarray(est.vel_ned_m_s) - truth.vel_ned_m_s[k]
    de = wrap_pi(np.asarray(est.euler_rad) - truth.euler_rad[k])
    phi = attitude_phi(est.euler_rad, truth.euler_rad[k]) if with_phi else None
    return NavErrors(t_s=np.asarray(est.t_s, float), pos_ned_m=pos, vel_ned_m_s=vel, euler_rad=de, phi_rad=phi)


__all__ = ["EvaluationError", "NavErrors", "attitude_phi", "dcm_series", "match_times", "nav_errors", "quat_series",
           "ned_difference", "wrap_pi", "dcm_from_euler"]
