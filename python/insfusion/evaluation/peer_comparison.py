"""insfusion against another estimator's solution carried by the same log (Dataset.peer and
Dataset.orientation: PX4's EKF2, a ROS IMU's own orientation, a robot's wheel odometry), for
`insfusion run --report`. Neither is a truth: a difference is both estimators' errors.

Each difference is ours minus the peer's at the peer's sample times inside our run, ours
interpolated linearly between epochs (the yaw unwrapped first), with our own 1-sigma of the same
quantity, so that "within 3 sigma" says how often the peer lies inside our +-3 sigma band. The
GNSS fixes are compared with the same peer (the peer's position moved to the antenna by the
lever arm, at the fix times, where the peer has samples within MAX_PEER_GAP_S): a yardstick for
the position rows."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dataset import Dataset, PeerSeries
from ..solution import RAD_S_TO_DEG_H, Solution
from .errors import dcm_series, ned_difference, wrap_pi

MAX_PEER_GAP_S = 1.0
AXES_NED = ("north", "east", "down")
AXES_BODY = ("x", "y", "z")


@dataclass
class Difference:
    group: str            # "position", "velocity", "attitude", "gyro bias", ... (one figure panel column)
    quantity: str         # "north", "roll", ...
    unit: str
    t_s: np.ndarray
    diff: np.ndarray      # (N,) ours minus the peer's
    sigma: np.ndarray | None = None   # (N,) our 1-sigma of the quantity; None for the GNSS rows

    def row(self) -> dict:
        d = self.diff[np.isfinite(self.diff)]
        within = None
        if self.sigma is not None:
            ok = np.isfinite(self.diff) & np.isfinite(self.sigma)
            within = float(np.mean(np.abs(self.diff[ok]) <= 3.0 * self.sigma[ok])) if ok.any() else None
        return {"group": self.group, "quantity": self.quantity, "unit": self.unit, "samples": int(d.size),
                "mean": float(np.mean(d)) if d.size else None,
                "rms": float(np.sqrt(np.mean(d * d))) if d.size else None,
                "max_abs": float(np.max(np.abs(d))) if d.size else None, "within_3sigma": within}


def _inside(t: np.ndarray, t_ours: np.ndarray) -> np.ndarray:
    return (t >= t_ours[0]) & (t <= t_ours[-1])


def _peer_samples(t_peer: np.ndarray, t_ours: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(mask, times) of the peer's samples inside our run; None when there are none."""
    if t_ours.size < 2:
        return None
    keep = _inside(t_peer, t_ours)
    return (keep, t_peer[keep]) if keep.any() else None


def _at(t: np.ndarray, t_ours: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(M, k) columns of `values` (N, k) interpolated linearly at times t."""
    return np.column_stack([np.interp(t, t_ours, values[:, j]) for j in range(values.shape[1])])


def _rows_of(group, names, unit, t, diff, sigma, scale=1.0) -> list[Difference]:
    return [Difference(group, name, unit, t, diff[:, j] * scale,
                       None if sigma is None else sigma[:, j] * scale) for j, name in enumerate(names)]


def _euler_unwrapped(euler_rad: np.ndarray) -> np.ndarray:
    e = np.array(euler_rad, dtype=float)
    e[:, 2] = np.unwrap(e[:, 2])
    return e


def attitude_differences(solution: Solution, ds: Dataset) -> list[Difference]:
    att, traj = ds.orientation, solution.trajectory
    inside = None if att is None else _peer_samples(att.t_s, traj.t_s)
    if inside is None:
        return []
    keep, t = inside
    ours = _at(t, traj.t_s, _euler_unwrapped(traj.euler_rad))
    sigma = _at(t, traj.t_s, solution.std_euler_rad)
    diff = wrap_pi(ours - att.euler_rad()[keep])
    return _rows_of("attitude", ("roll", "pitch", "heading"), "deg", t, diff, sigma, np.degrees(1.0))


def _series_rows(peer: PeerSeries | None, t_ours, ours, sigma, group, names, unit, scale=1.0):
    inside = None if peer is None else _peer_samples(peer.t_s, t_ours)
    if inside is None:
        return []
    keep, t = inside
    return _rows_of(group, names, unit, t, _at(t, t_ours, ours) - peer.value[keep], _at(t, t_ours, sigma), scale)


def position_differences(solution: Solution, ds: Dataset) -> list[Difference]:
    traj, pos = solution.trajectory, ds.peer.position_llh if ds.peer else None
    inside = None if pos is None else _peer_samples(pos.t_s, traj.t_s)
    if inside is None:
        return []
    keep, t = inside
    ours = _at(t, traj.t_s, np.column_stack([traj.lat_rad, traj.lon_rad, traj.height_m]))
    ref = pos.value[keep]
    diff = ned_difference(ours[:, 0], ours[:, 1], ours[:, 2], ref[:, 0], ref[:, 1], ref[:, 2])
    rows = _rows_of("position", AXES_NED, "m", t, diff, _at(t, traj.t_s, solution.std_ned_m))
    rows.append(Difference("position", "horizontal", "m", t, np.hypot(diff[:, 0], diff[:, 1])))
    return rows


def gnss_differences(ds: Dataset) -> list[Difference]:
    """The fixes minus the peer's position moved to the antenna (module docstring)."""
    pos, g = ds.peer.position_llh if ds.peer else None, ds.gnss
    if pos is None or g is None or pos.t_s.size < 2:
        return []
    k = np.clip(np.searchsorted(pos.t_s, g.t_s), 1, pos.t_s.size - 1)
    near = np.minimum(np.abs(pos.t_s[k] - g.t_s), np.abs(pos.t_s[k - 1] - g.t_s))
    keep = _inside(g.t_s, pos.t_s) & (near <= MAX_PEER_GAP_S)
    t = g.t_s[keep]
    if t.size == 0:
        return []
    ref = _at(t, pos.t_s, pos.value)
    diff = ned_difference(g.lat_rad[keep], g.lon_rad[keep], g.height_m[keep], ref[:, 0], ref[:, 1], ref[:, 2])
    lever = np.asarray(ds.lever_arm_b_m, float)
    if np.any(lever != 0.0) and ds.orientation is not None:
        a = ds.orientation
        j = np.clip(np.searchsorted(a.t_s, t), 0, a.t_s.size - 1)
        diff = diff - dcm_series(a.euler_rad()[j]) @ lever
    rows = _rows_of("GNSS fixes", AXES_NED, "m", t, diff, None)
    rows.append(Difference("GNSS fixes", "horizontal", "m", t, np.hypot(diff[:, 0], diff[:, 1])))
    return rows


def body_velocity_differences(solution: Solution, ds: Dataset) -> list[Difference]:
    """Our velocity in the body, C_bn v_n, against a body-frame velocity (wheel odometry); our
    1-sigma of it from the NED one, sqrt(diag(C_bn diag(sigma_n^2) C_nb))."""
    vb, traj = ds.peer.velocity_body_m_s if ds.peer else None, solution.trajectory
    inside = None if vb is None else _peer_samples(vb.t_s, traj.t_s)
    if inside is None:
        return []
    keep, t = inside
    C_nb = dcm_series(_at(t, traj.t_s, _euler_unwrapped(traj.euler_rad)))
    v_b = np.einsum("nji,nj->ni", C_nb, _at(t, traj.t_s, traj.vel_ned_m_s))
    var_n = _at(t, traj.t_s, solution.std_vel_ned_m_s) ** 2
    sigma_b = np.sqrt(np.einsum("nji,nj->ni", C_nb ** 2, var_n))
    return _rows_of("body velocity", AXES_BODY, "m/s", t, v_b - vb.value[keep], sigma_b)


def peer_differences(solution: Solution, ds: Dataset) -> list[Difference]:
    """Every difference the log's peer estimate allows, in the report's order; [] without one."""
    traj = solution.trajectory
    peer = ds.peer
    rows = position_differences(solution, ds) + gnss_differences(ds)
    if peer is not None:
        rows += _series_rows(peer.velocity_ned_m_s, traj.t_s, traj.vel_ned_m_s, solution.std_vel_ned_m_s,
                             "velocity", AXES_NED, "m/s")
    rows += body_velocity_differences(solution, ds) + attitude_differences(solution, ds)
    if peer is not None:
        rows += _series_rows(peer.gyro_bias_rad_s, traj.t_s, solution.gyro_bias_rad_s,
                             solution.std_gyro_bias_rad_s, "gyro bias", AXES_BODY, "deg/h", RAD_S_TO_DEG_H)
        rows += _series_rows(peer.accel_bias_m_s2, traj.t_s, solution.accel_bias_m_s2,
                             solution.std_accel_bias_m_s2, "accel bias", AXES_BODY, "m/s²")
    return [r for r in rows if np.isfinite(r.diff).any()]
