"""Phi-angle INS error model in NED and its discretization (docs/algorithm.md §4;
Shin 2005 ch. 2-3).

    x' = F x + G w,   x = [dr (m, NED), dv (m/s), phi (rad), x_bg (rad/s), x_ba (m/s^2),
                           the optional blocks of the layout (§0.1): x_mb (T, body), x_fe (T, NED),
                           x_sg, x_sa (1)]
    w = [w_gyro, w_accel, w_bg, w_ba, one driving noise per optional block] with density Qc
    d omega = x_bg + diag(omega_ib_b) x_sg,  d f = x_ba + diag(f_b) x_sa   (compensated outputs)
    Phi = I + F dt (+ (F dt)^2 / 2),   Qd = (Phi Q Phi^T + Q) / 2 with Q = G Qc G^T dt
"""
from __future__ import annotations

import numpy as np

from . import earth
from .layout import LAYOUT_15, Layout, layout_of
from .rotation import I3, skew

# Error-state indices of the five blocks every layout has (§0); the sizes of the 15-state layout
# (the optional blocks and the sizes of the others: layout.py)
K_POS = 0
K_VEL = 3
K_ATT = 6
K_GYRO_BIAS = 9
K_ACCEL_BIAS = 12
N_STATES = 15

# Noise-input indices (§4)
W_GYRO = 0
W_ACCEL = 3
W_GYRO_BIAS = 6
W_ACCEL_BIAS = 9
N_NOISES = 12

POS = slice(K_POS, K_POS + 3)
VEL = slice(K_VEL, K_VEL + 3)
ATT = slice(K_ATT, K_ATT + 3)
GYRO_BIAS = slice(K_GYRO_BIAS, K_GYRO_BIAS + 3)
ACCEL_BIAS = slice(K_ACCEL_BIAS, K_ACCEL_BIAS + 3)


def system_matrix(lat_rad: float, height_m: float, v_n: np.ndarray, C_nb: np.ndarray,
                  f_b: np.ndarray, gyro_markov_time_s: float, accel_markov_time_s: float,
                  layout: Layout = LAYOUT_15, omega_ib_b: np.ndarray | None = None, *,
                  mag_bias_time_s: float | None = None, field_error_time_s: float | None = None,
                  scale_time_s: float | None = None) -> np.ndarray:
    """Continuous-time F (n x n for the layout) at the state after the mechanization step (§4).

    f_b and omega_ib_b are the compensated specific force dvel/dt (m/s^2) and body rate
    dtheta/dt (rad/s) of that step. omega_ib_b and the correlation times of the optional blocks
    are needed only by the layouts that have those blocks (a missing one raises ValueError)."""
    M_m, N_m = earth.radii(lat_rad)
    Rm, Rn = M_m + height_m, N_m + height_m
    v_north, v_east = v_n[0], v_n[1]
    sin_lat, cos_lat, tan_lat = np.sin(lat_rad), np.cos(lat_rad), np.tan(lat_rad)
    gamma = earth.gravity(lat_rad, height_m)
    omega_ie_n = earth.omega_ie_n(lat_rad)
    omega_en_n = earth.omega_en_n(lat_rad, height_m, v_n)
    f_n = C_nb @ f_b
    v_x = skew(v_n)

    # Perturbations (§4): dtheta = Dtheta dr, d omega_ie = Die dr, d omega_en = Den_r dr + Den_v dv
    Dtheta = np.array([[0.0, 1.0 / Rn, 0.0],
                       [-1.0 / Rm, 0.0, 0.0],
                       [0.0, -tan_lat / Rn, 0.0]])
    Die = earth.OMEGA_E_RAD_S / Rm * np.array([[-sin_lat, 0.0, 0.0],
                                               [0.0, 0.0, 0.0],
                                               [-cos_lat, 0.0, 0.0]])
    Den_r = np.array([[0.0, 0.0, v_east / Rn**2],
                      [0.0, 0.0, -v_north / Rm**2],
                      [-v_east / (Rm * Rn * cos_lat**2), 0.0, -v_east * tan_lat / Rn**2]])
    Den_v = Dtheta.copy()  # §4 writes the same matrix for Den_v
    dg_dr = np.diag([0.0, 0.0, 2.0 * gamma / (np.sqrt(M_m * N_m) + height_m)])

    F = np.zeros((layout.n, layout.n))
    # position error
    F[POS, POS] = -skew(omega_en_n) - v_x @ Dtheta
    F[POS, VEL] = I3
    # velocity error
    F[VEL, POS] = v_x @ (2.0 * Die + Den_r) + dg_dr
    F[VEL, VEL] = v_x @ Den_v - skew(2.0 * omega_ie_n + omega_en_n)
    F[VEL, ATT] = skew(f_n)
    F[VEL, ACCEL_BIAS] = C_nb
    # attitude error
    F[ATT, POS] = Die + Den_r
    F[ATT, VEL] = Den_v
    F[ATT, ATT] = -skew(omega_ie_n + omega_en_n)
    F[ATT, GYRO_BIAS] = -C_nb
    # residual biases, first-order Gauss-Markov
    F[GYRO_BIAS, GYRO_BIAS] = -I3 / gyro_markov_time_s
    F[ACCEL_BIAS, ACCEL_BIAS] = -I3 / accel_markov_time_s
    # scale factors (§4): d f = diag(f_b) x_sa enters like x_ba, d omega = diag(omega_ib_b) x_sg
    # like x_bg; Gauss-Markov with the shared scale_time_s
    if layout.has("gyro_scale"):
        omega_ib_b = _required(omega_ib_b, "omega_ib_b", "the scale blocks")
        T_scale = _required(scale_time_s, "scale_time_s", "the scale blocks")
        F[VEL, layout["accel_scale"]] = C_nb @ np.diag(f_b)
        F[ATT, layout["gyro_scale"]] = -C_nb @ np.diag(omega_ib_b)
        F[layout["gyro_scale"], layout["gyro_scale"]] = -I3 / T_scale
        F[layout["accel_scale"], layout["accel_scale"]] = -I3 / T_scale
    # magnetometer blocks (§4): Gauss-Markov, coupled to nothing else in F
    if layout.has("mag_bias"):
        T_mag_bias = _required(mag_bias_time_s, "mag_bias_time_s", "the mag_bias block")
        F[layout["mag_bias"], layout["mag_bias"]] = -I3 / T_mag_bias
    if layout.has("field_error"):
        T_field = _required(field_error_time_s, "field_error_time_s", "the field_error block")
        F[layout["field_error"], layout["field_error"]] = -I3 / T_field
    return F


def system_matrix_for(params, layout: Layout, lat_rad: float, height_m: float, v_n: np.ndarray,
                      C_nb: np.ndarray, f_b: np.ndarray, omega_ib_b: np.ndarray) -> np.ndarray:
    """system_matrix with the correlation times of FilterParams (§4, §9)."""
    return system_matrix(lat_rad, height_m, v_n, C_nb, f_b, params.gyro_markov_time_s,
                         params.accel_markov_time_s, layout, omega_ib_b,
                         mag_bias_time_s=params.mag_bias_time_s,
                         field_error_time_s=params.field_error_time_s,
                         scale_time_s=params.scale_time_s)


def _required(value, name: str, what: str):
    if value is None:
        raise ValueError(f"system_matrix: {name} is needed for {what} of the layout")
    return value


def noise_input_matrix(C_nb: np.ndarray, layout: Layout = LAYOUT_15) -> np.ndarray:
    """G (n x (n - 3)) for the noise order [w_gyro, w_accel, w_bg, w_ba, then one driving
    noise per optional block in layout order] (§4)."""
    G = np.zeros((layout.n, layout.n_noises))
    G[VEL, W_ACCEL:W_ACCEL + 3] = C_nb
    G[ATT, W_GYRO:W_GYRO + 3] = -C_nb
    G[GYRO_BIAS, W_GYRO_BIAS:W_GYRO_BIAS + 3] = I3
    G[ACCEL_BIAS, W_ACCEL_BIAS:W_ACCEL_BIAS + 3] = I3
    for name in layout.extra_blocks:
        G[layout[name], layout.noise_slice(name)] = I3
    return G


def noise_density(params, layout: Layout | None = None) -> np.ndarray:
    """Qc ((n - 3) x (n - 3)) from FilterParams for its layout (§4; or the layout given): white
    sigma per sample at fs -> sigma^2 / fs; Gauss-Markov driving noise 2 sigma^2 / T per axis."""
    layout = layout_of(params) if layout is None else layout
    fs = params.imu_rate_hz
    parts = [
        np.full(3, params.gyro_white_rad_s**2 / fs),
        np.full(3, params.accel_white_m_s2**2 / fs),
        np.full(3, 2.0 * params.gyro_markov_sigma_rad_s**2 / params.gyro_markov_time_s),
        np.full(3, 2.0 * params.accel_markov_sigma_m_s2**2 / params.accel_markov_time_s),
    ]
    # one 3-vector of sigma and its time per optional block, in layout order (§4, §9)
    markov = {
        "mag_bias": (np.full(3, params.mag_bias_sigma_T), params.mag_bias_time_s),
        "field_error": (np.asarray(params.field_error_sigma_T, dtype=float).reshape(3),
                        params.field_error_time_s),
        "gyro_scale": (np.full(3, params.gyro_scale_sigma), params.scale_time_s),
        "accel_scale": (np.full(3, params.accel_scale_sigma), params.scale_time_s),
    }
    for name in layout.extra_blocks:
        sigma, time_s = markov[name]
        parts.append(2.0 * sigma**2 / time_s)
    return np.diag(np.concatenate(parts))


def transition_matrix(F: np.ndarray, dt_s: float, second_order: bool) -> np.ndarray:
    """Phi = I + F dt (+ (F dt)^2 / 2 when second_order) (§4)."""
    F_dt = F * dt_s
    Phi = np.eye(F.shape[0]) + F_dt
    if second_order:
        Phi += 0.5 * F_dt @ F_dt
    return Phi


def discrete_noise(Phi: np.ndarray, G: np.ndarray, Qc: np.ndarray, dt_s: float) -> np.ndarray:
    """Trapezoidal Qd = (Phi Q Phi^T + Q) / 2, Q = G Qc G^T dt (§4)."""
    Q = G @ Qc @ G.T * dt_s
    return 0.5 * (Phi @ Q @ Phi.T + Q)


def propagate_covariance(P: np.ndarray, Phi: np.ndarray, Qd: np.ndarray) -> np.ndarray:
    """P = Phi P Phi^T + Qd, symmetrized (§4)."""
    P = Phi @ P @ Phi.T + Qd
    return 0.5 * (P + P.T)


def van_loan(F: np.ndarray, G: np.ndarray, Qc: np.ndarray,
             dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (Phi, Qd) for constant F, G, Qc over dt (Van Loan 1978). Test reference only;
    the navigator uses transition_matrix and discrete_noise."""
    n = F.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, :n] = -F
    A[:n, n:] = G @ Qc @ G.T
    A[n:, n:] = F.T
    B = expm(A * dt_s)
    Phi = B[n:, n:].T
    Qd = Phi @ B[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def expm(A: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (for van_loan)."""
    norm = np.linalg.norm(A, 1)
    squarings = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    A_scaled = A / 2.0**squarings
    result = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for k in range(1, 20):  # |A_scaled| <= 1/4: the remainder is below 4^-20 / 20!
        term = term @ A_scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result
