"""Measurement models: innovation z (computed minus measured), H (m x n for the layout, zero on
every block not named) and diagonal R (docs/algorithm.md §5). The INS state is the 'hat' state
of §0, so z ~= H x + noise.

    GNSS position:  z = r_ins - r_gnss (NED m) + C_nb l_b,       H = [I, 0, [(C_nb l_b) x], 0, 0]
    GNSS velocity:  z = v_n + C_nb (omega_nb_b x l_b) - v_gnss,  H = [0, I, H_att, H_bg, 0]
                    (+ H_sg = H_bg diag(omega_ib_b) with the scale blocks)
    magnetometer, vector (3 rows), m_used = m_b - bm_hat, m_n_hat = m_n_model + en_hat:
                    z = C_nb^T m_n_hat - m_used,
                    H_att = -C_nb^T [m_n_hat x], H_mb = -I, H_fe = -C_nb^T
    magnetometer, heading (1 row), u = C_nb m_used, J = [-m_E, m_N, 0] / (m_N^2 + m_E^2):
                    z = wrap(azimuth(u) - azimuth(m_n_hat)),
                    H_att = J [m_n_hat x], H_mb = J C_nb, H_fe = J
    magnetometer, field strength (1 row), free of the attitude, with the Gaussian second-order
                    terms of both norms (u_b = m_used / |m_used|, u_n = m_n_hat / |m_n_hat|,
                    A_b = (I - u_b u_b^T) / |m_used|, A_n = (I - u_n u_n^T) / |m_n_hat|,
                    P_mb, P_fe the blocks' covariances, zero terms for an absent block):
                    z = |m_n_hat| + tr(A_n P_fe) / 2 - |m_used| - tr(A_b P_mb) / 2,
                    H_mb = -u_b^T, H_fe = -u_n^T,
                    R = sigma^2 + tr(A_b P_mb A_b P_mb) / 2 + tr(A_n P_fe A_n P_fe) / 2
"""
from __future__ import annotations

import numpy as np

from . import earth
from .error_model import ATT, GYRO_BIAS, POS, VEL
from .layout import LAYOUT_15, Layout
from .mechanization import NavState
from .rotation import I3, cross, skew


def gnss_position(state: NavState, lever_b: np.ndarray, lat_gnss_rad: float, lon_gnss_rad: float,
                  height_gnss_m: float, std_ned_m: np.ndarray, layout: Layout = LAYOUT_15):
    """GNSS antenna position fix with lever arm lever_b (body FRD, m) (§5)."""
    M_m, N_m = earth.radii(state.lat_rad)
    Rm, Rn = M_m + state.height_m, N_m + state.height_m
    lever_n = state.C_nb @ lever_b
    z = np.array([(state.lat_rad - lat_gnss_rad) * Rm,
                  (state.lon_rad - lon_gnss_rad) * Rn * np.cos(state.lat_rad),
                  -(state.height_m - height_gnss_m)]) + lever_n
    H = np.zeros((3, layout.n))
    H[:, POS] = I3
    H[:, ATT] = skew(lever_n)  # (I - [phi x]) C_nb l_b = C_nb l_b + [(C_nb l_b) x] phi
    R = np.diag(np.asarray(std_ned_m, dtype=float) ** 2)
    return z, H, R


def gnss_velocity(state: NavState, lever_b: np.ndarray, omega_ib_b: np.ndarray,
                  v_gnss_n: np.ndarray, std_vel_ned_m_s: np.ndarray,
                  layout: Layout = LAYOUT_15):
    """GNSS antenna velocity with lever arm; omega_ib_b is the compensated body rate (§5)."""
    C_nb = state.C_nb
    omega_in_n = earth.omega_in_n(state.lat_rad, state.height_m, state.v_n)
    omega_nb_b = omega_ib_b - C_nb.T @ omega_in_n
    lever_rate_n = C_nb @ cross(omega_nb_b, lever_b)
    z = state.v_n + lever_rate_n - v_gnss_n
    H = np.zeros((3, layout.n))
    H[:, VEL] = I3
    H[:, ATT] = skew(lever_rate_n) - C_nb @ skew(lever_b) @ C_nb.T @ skew(omega_in_n)
    H[:, GYRO_BIAS] = -C_nb @ skew(lever_b)
    if layout.has("gyro_scale"):
        # d omega = diag(omega_ib_b) x_sg enters like x_bg (§4, §5)
        H[:, layout["gyro_scale"]] = -C_nb @ skew(lever_b) @ np.diag(omega_ib_b)
    R = np.diag(np.asarray(std_vel_ned_m_s, dtype=float) ** 2)
    return z, H, R


def magnetometer_vector(state: NavState, m_used_b_T: np.ndarray, m_n_hat_T: np.ndarray,
                        sigma_T: float, layout: Layout = LAYOUT_15,
                        C_nb_jacobian: np.ndarray | None = None):
    """3-axis magnetometer (§5): the compensated sample m_used = m_b - bm_hat (body, T) against
    the filter's field m_n_hat = m_n_model + en_hat (NED, T). From
    m_used = C_bn (m_n_hat + x_fe) + x_mb + w and C_nb_hat^T = C_nb^T (I + [phi x]).
    z at the state's attitude; H's attitude-dependent columns at C_nb_jacobian (§5b; None: the
    state's)."""
    C_nb = state.C_nb
    C_J = C_nb if C_nb_jacobian is None else C_nb_jacobian
    z = C_nb.T @ m_n_hat_T - m_used_b_T
    H = np.zeros((3, layout.n))
    H[:, ATT] = -C_J.T @ skew(m_n_hat_T)
    if layout.has("mag_bias"):
        H[:, layout["mag_bias"]] = -I3
    if layout.has("field_error"):
        H[:, layout["field_error"]] = -C_J.T
    R = sigma_T**2 * I3
    return z, H, R


# The 15-state name of the vector model (with bm_hat = en_hat = 0: m_used = m_b, m_n_hat = m_n)
magnetometer = magnetometer_vector


def azimuth_rad(v_n: np.ndarray) -> float:
    """atan2(v_E, v_N) of a NED vector (§5)."""
    return float(np.arctan2(v_n[1], v_n[0]))


def wrap_pi(angle_rad: float) -> float:
    """The angle moved by whole turns into (-pi, pi] (§5); unchanged when already there."""
    angle_rad = float(angle_rad)
    while angle_rad > np.pi:
        angle_rad -= 2.0 * np.pi
    while angle_rad <= -np.pi:
        angle_rad += 2.0 * np.pi
    return angle_rad


def magnetometer_heading(state: NavState, m_used_b_T: np.ndarray, m_n_hat_T: np.ndarray,
                         sigma_T: float, field_error_sigma_T: np.ndarray,
                         layout: Layout = LAYOUT_15, C_nb_jacobian: np.ndarray | None = None):
    """Heading-only magnetometer, 1 row (§5): the azimuth of the sample put in NED by the INS
    attitude, u = C_nb m_used, minus the azimuth of the filter's field m_n_hat. To first order
    u = m_n_hat + x_fe + [m_n_hat x] phi + C_nb x_mb and z = J (u - m_n_hat).
    R = sigma^2 / mh2, plus the declination variance J diag(field_error_sigma^2) J^T of the
    field model when the layout has no field-error block (§5). The hard iron's column at
    C_nb_jacobian (§5b; None: the state's attitude)."""
    C_nb = state.C_nb
    u_n = C_nb @ m_used_b_T
    z = np.array([wrap_pi(azimuth_rad(u_n) - azimuth_rad(m_n_hat_T))])
    m_north, m_east = m_n_hat_T[0], m_n_hat_T[1]
    mh2 = m_north**2 + m_east**2
    J = np.array([-m_east, m_north, 0.0]) / mh2   # gradient of the azimuth at m_n_hat
    H = np.zeros((1, layout.n))
    H[0, ATT] = J @ skew(m_n_hat_T)               # = [m_D m_N / mh2, m_D m_E / mh2, -1]
    if layout.has("mag_bias"):
        H[0, layout["mag_bias"]] = J @ (C_nb if C_nb_jacobian is None else C_nb_jacobian)
    if layout.has("field_error"):
        H[0, layout["field_error"]] = J
    r = sigma_T**2 / mh2
    if not layout.has("field_error"):
        # a constant model error treated as white (§5)
        r += J @ np.diag(np.asarray(field_error_sigma_T, dtype=float) ** 2) @ J
    R = np.array([[r]])
    return z, H, R


def _norm_curvature(v: np.ndarray) -> np.ndarray:
    """A = (I - u u^T) / |v|, u = v / |v|: the Hessian of |v| (§5), so that
    |v + x| = |v| + u . x + x^T A x / 2 + O(|x|^3 / |v|^2)."""
    norm = np.linalg.norm(v)
    u = v / norm
    return (I3 - np.outer(u, u)) / norm


def _second_order_terms(A: np.ndarray, P_block: np.ndarray) -> tuple[float, float]:
    """For x ~ N(0, P_block): the mean of x^T A x / 2, tr(A P) / 2, and its variance,
    tr(A P A P) / 2 (§5)."""
    AP = A @ P_block
    return 0.5 * float(np.trace(AP)), 0.5 * float(np.trace(AP @ AP))


def magnetometer_field_strength(m_used_b_T: np.ndarray, m_n_hat_T: np.ndarray, sigma_T: float,
                                layout: Layout = LAYOUT_15, P: np.ndarray | None = None):
    """Field-strength-only magnetometer, 1 row (§5): the size of the filter's field minus the
    size of the compensated sample, with the Gaussian second-order terms of both norms.

    To first order |m_used| = |m_true| + u_b . x_mb (u_b = m_used / |m_used|) and
    |m_n_hat| = |m_true| - u_n . x_fe (u_n = m_n_hat / |m_n_hat|), so H_mb = -u_b^T,
    H_fe = -u_n^T and zero elsewhere: no attitude column (the INS state does not enter, hence
    no `state` argument). The norms are curved, A_b = (I - u_b u_b^T) / |m_used| and
    A_n = (I - u_n u_n^T) / |m_n_hat| their Hessians; with P_mb = P[kMagBias, kMagBias] and
    P_fe = P[kFieldError, kFieldError] (a term is zero when its block is absent):
        z = |m_n_hat| + tr(A_n P_fe) / 2 - |m_used| - tr(A_b P_mb) / 2,
        R = sigma^2 + tr(A_b P_mb A_b P_mb) / 2 + tr(A_n P_fe A_n P_fe) / 2.
    P (n x n for the layout) is the covariance when the block is built, before its update; it
    is required when the layout has kMagBias or kFieldError, and not read otherwise."""
    m_used_b_T = np.asarray(m_used_b_T, dtype=float)
    m_n_hat_T = np.asarray(m_n_hat_T, dtype=float)
    norm_used = np.linalg.norm(m_used_b_T)
    norm_n = np.linalg.norm(m_n_hat_T)
    has_mb, has_fe = layout.has("mag_bias"), layout.has("field_error")
    if has_mb or has_fe:
        if P is None:
            present = [b for b in ("mag_bias", "field_error") if layout.has(b)]
            raise ValueError("magnetometer_field_strength: P is required when the layout has a "
                             f"magnetometer block (here {', '.join(present)}): the second-order "
                             "terms of §5 are taken on its covariance")
        P = np.asarray(P, dtype=float)
        if P.shape != (layout.n, layout.n):
            raise ValueError(f"magnetometer_field_strength: P has shape {P.shape}, expected "
                             f"({layout.n}, {layout.n}) for the layout")
    mean_b = var_b = mean_n = var_n = 0.0
    H = np.zeros((1, layout.n))
    if has_mb:
        mb = layout["mag_bias"]
        H[0, mb] = -m_used_b_T / norm_used
        mean_b, var_b = _second_order_terms(_norm_curvature(m_used_b_T), P[mb, mb])
    if has_fe:
        fe = layout["field_error"]
        H[0, fe] = -m_n_hat_T / norm_n
        mean_n, var_n = _second_order_terms(_norm_curvature(m_n_hat_T), P[fe, fe])
    z = np.array([(norm_n + mean_n) - (norm_used + mean_b)])
    R = np.array([[sigma_T**2 + var_b + var_n]])
    return z, H, R


def magnitude_gate_passes(m_b_T: np.ndarray, m_n_T: np.ndarray, gate_fraction: float) -> bool:
    """| |m_b| - |m_n| | <= gate_fraction |m_n|: the magnitude check of §5a without the
    magnetometer blocks (sd = 0); the navigator uses magnetometer.magnitude_check."""
    norm_n = np.linalg.norm(m_n_T)
    return bool(abs(np.linalg.norm(m_b_T) - norm_n) <= gate_fraction * norm_n)
