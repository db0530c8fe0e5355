"""One strapdown step on compensated increments (docs/algorithm.md §3).

    v_n(k) = v_n(k-1) + (I - 1/2 [zeta x]) C_nb(k-1) dv_rot_scul_b
             + (g_n - (2 omega_ie_n + omega_en_n) x v_n(k-1)) dt
    position: trapezoidal in h, then lat, then lon
    q_nb(k) = q(-zeta_mid) * q_nb(k-1) * q(dtheta + 1/12 dtheta_prev x dtheta)
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import earth
from .rotation import (I3, cross, dcm_from_quat, quat_from_rotvec, quat_multiply, quat_normalize,
                       skew)


@dataclass(frozen=True)
class NavState:
    """The INS solution: geodetic position, NED velocity and attitude q_nb. Frozen: a step or a
    correction makes a new state, so C_nb is computed once per state (7 uses per IMU step)."""
    lat_rad: float
    lon_rad: float
    height_m: float
    v_n: np.ndarray    # (3,) m/s, NED
    q_nb: np.ndarray   # (4,) scalar first, body FRD -> NED

    @cached_property
    def C_nb(self) -> np.ndarray:
        return dcm_from_quat(self.q_nb)


def strapdown_step(state: NavState, dtheta_b: np.ndarray, dvel_b: np.ndarray,
                   dtheta_prev_b: np.ndarray, dvel_prev_b: np.ndarray, dt_s: float) -> NavState:
    """Mechanize one step of length dt_s on the compensated increments dtheta_b (rad), dvel_b
    (m/s) and the previous step's compensated increments (§3). Returns the new state."""
    lat0, h0, v0_n = state.lat_rad, state.height_m, state.v_n

    # §3.1 Earth quantities at the old state
    omega_ie_n = earth.omega_ie_n(lat0)
    omega_en_n = earth.omega_en_n(lat0, h0, v0_n)
    g_n = earth.gravity_n(lat0, h0)

    # §3.2 velocity
    dv_rot_scul_b = (dvel_b + 0.5 * cross(dtheta_b, dvel_b)
                     + (cross(dtheta_prev_b, dvel_b) + cross(dvel_prev_b, dtheta_b)) / 12.0)
    zeta_n = (omega_ie_n + omega_en_n) * dt_s
    dv_f_n = (I3 - 0.5 * skew(zeta_n)) @ state.C_nb @ dv_rot_scul_b
    dv_g_n = (g_n - cross(2.0 * omega_ie_n + omega_en_n, v0_n)) * dt_s
    v1_n = v0_n + dv_f_n + dv_g_n

    # §3.3 position, trapezoidal
    h1 = h0 - 0.5 * (v0_n[2] + v1_n[2]) * dt_s
    h_mid = 0.5 * (h0 + h1)
    M0_m, _ = earth.radii(lat0)
    lat1 = lat0 + 0.5 * (v0_n[0] + v1_n[0]) * dt_s / (M0_m + h_mid)
    lat_mid = 0.5 * (lat0 + lat1)
    _, N_mid_m = earth.radii(lat_mid)
    lon1 = state.lon_rad + 0.5 * (v0_n[1] + v1_n[1]) * dt_s / ((N_mid_m + h_mid) * np.cos(lat_mid))

    # §3.4 attitude
    v_mid_n = 0.5 * (v0_n + v1_n)
    zeta_mid_n = (earth.omega_ie_n(lat_mid) + earth.omega_en_n(lat_mid, h_mid, v_mid_n)) * dt_s
    phi_b = dtheta_b + cross(dtheta_prev_b, dtheta_b) / 12.0
    q1_nb = quat_multiply(quat_multiply(quat_from_rotvec(-zeta_mid_n), state.q_nb),
                          quat_from_rotvec(phi_b))

    return NavState(lat_rad=float(lat1), lon_rad=float(lon1), height_m=float(h1), v_n=v1_n,
                    q_nb=quat_normalize(q1_nb))
