"""The subsystems alone, for the side-by-side table.

GNSS alone: the raw fixes against the true *antenna* position and velocity at the fix times
(truth at the IMU reference point moved by the lever arm: r_ant = r + C_nb l_b, v_ant = v_n +
C_nb (omega_nb_b x l_b), omega_nb_b from the truth's attitude by central differences). GNSS gives
no attitude: those rows are absent.
INS alone: free inertial navigation (insfusion.free_inertial, the C++ mechanization without any
update or bias compensation) from the same initial state the filter starts from.
"""
from __future__ import annotations

import numpy as np

from ..config import Config
from ..dataset import Dataset, Trajectory
from .errors import NavErrors, dcm_series, match_times, ned_difference


def _offset_geodetic(lat, lon, h, d_ned):
    from .errors import radii
    M, N = radii(lat)
    return lat + d_ned[:, 0] / (M + h), lon + d_ned[:, 1] / ((N + h) * np.cos(lat)), h - d_ned[:, 2]


def gnss_errors(ds: Dataset, truth: Trajectory | None = None) -> NavErrors | None:
    """Errors of the raw fixes against the antenna truth at the fix times (None without GNSS)."""
    g, truth = ds.gnss, truth or ds.truth
    if g is None or g.t_s.size == 0 or truth is None:
        return None
    k = match_times(g.t_s, truth.t_s, "GNSS fix")
    C = dcm_series(truth.euler_rad[k])
    lever = np.asarray(ds.lever_arm_b_m, float)
    lat, lon, h = truth.lat_rad[k], truth.lon_rad[k], truth.height_m[k]
    vel = truth.vel_ned_m_s[k].copy()
    if np.any(lever != 0):
        lat, lon, h = _offset_geodetic(lat, lon, h, C @ lever)
        # omega_nb_b from C_nb^T dC_nb/dt (skew), central differences on the truth grid
        kp, km = np.clip(k + 1, 0, truth.t_s.size - 1), np.clip(k - 1, 0, truth.t_s.size - 1)
        dt = truth.t_s[kp] - truth.t_s[km]
        dC = (dcm_series(truth.euler_rad[kp]) - dcm_series(truth.euler_rad[km])) / dt[:, None, None]
        W = np.transpose(C, (0, 2, 1)) @ dC
        omega = np.column_stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]]) / 2.0
        vel = vel + np.einsum("nij,nj->ni", C, np.cross(omega, lever))
    pos = ned_difference(g.lat_rad, g.lon_rad, g.height_m, lat, lon, h)
    dv = g.vel_ned_m_s - vel          # NaN rows when the receiver gives no velocity
    nan = np.full_like(pos, np.nan)
    return NavErrors(t_s=g.t_s, pos_ned_m=pos, vel_ned_m_s=dv, euler_rad=nan, phi_rad=None)


def ins_only_trajectory(ds: Dataset, config: Config) -> Trajectory:
    """Free inertial navigation from the filter's own initial state (initial_state.py)."""
    from .. import free_inertial
    from ..initial_state import BASE_BLOCKS, initial_state
    init, _ = initial_state(ds, config, BASE_BLOCKS)
    nav = np.asarray(free_inertial(ds.imu, init.lat_rad, init.lon_rad, init.height_m, init.vel_n_m_s, init.q_nb))
    return Trajectory(t_s=nav[:, 0], lat_rad=nav[:, 1], lon_rad=nav[:, 2], height_m=nav[:, 3],
                      vel_ned_m_s=nav[:, 4:7], euler_rad=nav[:, 7:10])
