"""The navigator: strapdown INS + closed-loop error-state EKF, streaming and batch
(docs/algorithm.md §7-8).

Every IMU step mechanizes (§3) and propagates P (§4); GNSS and magnetometer measurements are
applied at their own time by splitting the IMU step that contains them (§8); each measurement
block is a Kalman update (§5, §6) followed by feedback into the INS and a reset of x (§7).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import (INNOVATION_COLUMNS, KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG,
                      NAV_COLUMNS, STATUS_GATED, STATUS_STALE, STATUS_USED, FilterParams,
                      InitialState)
from . import earth, error_model, kalman, measurements
from .error_model import ACCEL_BIAS, ATT, GYRO_BIAS, POS, VEL
from .mechanization import NavState, strapdown_step
from .rotation import euler_from_dcm, quat_from_rotvec, quat_multiply, quat_normalize

PENDING_CAPACITY = 64  # §8

# Input of the increment variance (§8) to the error state: [attitude (3), velocity (3)]
_INCREMENT_INPUT = np.zeros((error_model.N_STATES, 6))
_INCREMENT_INPUT[ATT, 0:3] = np.eye(3)
_INCREMENT_INPUT[VEL, 3:6] = np.eye(3)


@dataclass
class _GnssFix:
    lat_rad: float
    lon_rad: float
    height_m: float
    v_n: np.ndarray          # (3,) NaN when absent
    std_pos_ned_m: np.ndarray
    std_vel_ned_m_s: np.ndarray


@dataclass
class _MagSample:
    m_b_T: np.ndarray
    m_n_T: np.ndarray


@dataclass
class _Pending:
    t_s: float
    seq: int                 # push order, breaks ties in time
    measurement: object      # _GnssFix or _MagSample


class Navigator:
    """Streaming engine (§8). t0_s is the time of the initial state (the batch driver passes
    the time of IMU sample 0)."""

    def __init__(self, params: FilterParams, init: InitialState, t0_s: float = 0.0):
        self.params = params
        self._lever_b = np.asarray(params.lever_arm_b_m, dtype=float).copy()
        self._Qc = error_model.noise_density(params)
        self._state = NavState(lat_rad=float(init.lat_rad), lon_rad=float(init.lon_rad),
                               height_m=float(init.height_m),
                               v_n=np.asarray(init.vel_n_m_s, dtype=float).copy(),
                               q_nb=quat_normalize(np.asarray(init.q_nb, dtype=float)))
        self._bg_hat_rad_s = np.asarray(init.gyro_bias_rad_s, dtype=float).copy()
        self._ba_hat_m_s2 = np.asarray(init.accel_bias_m_s2, dtype=float).copy()
        self._P = np.asarray(init.P0, dtype=float).copy()
        self._t_s = float(t0_s)
        self._dtheta_prev_b = np.zeros(3)
        self._dvel_prev_b = np.zeros(3)
        self._omega_ib_b = np.zeros(3)
        self._pending: list[_Pending] = []
        self._push_count = 0
        self._records: list[list[float]] = []

    # ---- state accessors ------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self._t_s

    @property
    def state(self) -> NavState:
        return self._state

    @property
    def lat_rad(self) -> float:
        return self._state.lat_rad

    @property
    def lon_rad(self) -> float:
        return self._state.lon_rad

    @property
    def height_m(self) -> float:
        return self._state.height_m

    @property
    def v_n(self) -> np.ndarray:
        return self._state.v_n.copy()

    @property
    def q_nb(self) -> np.ndarray:
        return self._state.q_nb.copy()

    @property
    def C_nb(self) -> np.ndarray:
        return self._state.C_nb

    @property
    def euler_rad(self) -> np.ndarray:
        """[roll, pitch, yaw] (rad)."""
        return euler_from_dcm(self._state.C_nb)

    @property
    def gyro_bias_rad_s(self) -> np.ndarray:
        return self._bg_hat_rad_s.copy()

    @property
    def accel_bias_m_s2(self) -> np.ndarray:
        return self._ba_hat_m_s2.copy()

    @property
    def omega_ib_b(self) -> np.ndarray:
        return self._omega_ib_b.copy()

    @property
    def P(self) -> np.ndarray:
        return self._P.copy()

    @property
    def records(self) -> np.ndarray:
        """(R, 10) measurement records per INNOVATION_COLUMNS, in creation order (§8)."""
        return np.array(self._records, dtype=float).reshape(-1, len(INNOVATION_COLUMNS))

    def nav_row(self) -> np.ndarray:
        """One row per NAV_COLUMNS: t, lat, lon, h, v_n, roll, pitch, yaw."""
        s = self._state
        return np.concatenate(([self._t_s, s.lat_rad, s.lon_rad, s.height_m], s.v_n,
                               self.euler_rad))

    # ---- inputs ---------------------------------------------------------------------------
    def push_imu(self, t_s: float, dtheta_raw_b: np.ndarray, dvel_raw_b: np.ndarray,
                 var_att: float = 0.0, var_vel: float = 0.0) -> None:
        """Raw increments over (t, t_s] (§8); var_att (rad^2) and var_vel ((m/s)^2) are the
        per-axis variances of an error in them that the noise model does not hold (§8)."""
        if not t_s > self._t_s:
            raise ValueError(f"IMU time {t_s} is not after the state time {self._t_s}")
        for name, value in (("var_att", var_att), ("var_vel", var_vel)):
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} = {value}: must be finite and >= 0")
        tol = self.params.time_tolerance_s
        dtheta_rest_b = np.asarray(dtheta_raw_b, dtype=float).copy()
        dvel_rest_b = np.asarray(dvel_raw_b, dtype=float).copy()
        # the increment variance is split like the increments (§8)
        var_att_rest, var_vel_rest = float(var_att), float(var_vel)
        while True:
            due = [p for p in self._pending if p.t_s <= t_s + tol]
            if not due:
                break
            first = min(due, key=lambda p: (p.t_s, p.seq))
            self._pending.remove(first)
            if first.t_s - self._t_s > tol and t_s - first.t_s > tol:
                # split the step at the measurement time
                lam = (first.t_s - self._t_s) / (t_s - self._t_s)
                self._step(first.t_s, lam * dtheta_rest_b, lam * dvel_rest_b,
                           lam * var_att_rest, lam * var_vel_rest)
                dtheta_rest_b *= 1.0 - lam
                dvel_rest_b *= 1.0 - lam
                var_att_rest *= 1.0 - lam
                var_vel_rest *= 1.0 - lam
            elif t_s - first.t_s <= tol and t_s - self._t_s > tol:
                # the measurement is at t_k to within tol: finish the step first, so that no
                # sliver of the increments is dropped or counted twice (§8)
                self._step(t_s, dtheta_rest_b, dvel_rest_b, var_att_rest, var_vel_rest)
                dtheta_rest_b = np.zeros(3)
                dvel_rest_b = np.zeros(3)
                var_att_rest = var_vel_rest = 0.0
            self._apply(first.t_s, first.measurement)
        if t_s - self._t_s > tol:
            self._step(t_s, dtheta_rest_b, dvel_rest_b, var_att_rest, var_vel_rest)
        self._t_s = t_s  # the state is at t_k even when a step shorter than tol was skipped (§8)

    def push_gnss(self, t_s: float, lat_rad: float, lon_rad: float, height_m: float,
                  vel_n_m_s: np.ndarray, std_pos_ned_m: np.ndarray,
                  std_vel_ned_m_s: np.ndarray) -> None:
        """A GNSS fix of the antenna; vel_n_m_s NaN when the receiver gives no velocity (§8)."""
        fix = _GnssFix(float(lat_rad), float(lon_rad), float(height_m),
                       np.asarray(vel_n_m_s, dtype=float).copy(),
                       np.asarray(std_pos_ned_m, dtype=float).copy(),
                       np.asarray(std_vel_ned_m_s, dtype=float).copy())
        self._push(float(t_s), fix)

    def push_mag(self, t_s: float, m_b_T: np.ndarray, m_n_T: np.ndarray) -> None:
        """A magnetometer sample m_b (body, T) with the model field m_n (NED, T) (§8)."""
        if not self.params.use_mag:
            return
        sample = _MagSample(np.asarray(m_b_T, dtype=float).copy(),
                            np.asarray(m_n_T, dtype=float).copy())
        self._push(float(t_s), sample)

    # ---- internals ------------------------------------------------------------------------
    def _push(self, t_s: float, measurement) -> None:
        tol = self.params.time_tolerance_s
        if t_s < self._t_s - tol:
            self._record_stale(t_s, measurement)
        elif abs(t_s - self._t_s) <= tol:
            self._apply(t_s, measurement)
        else:
            if len(self._pending) >= PENDING_CAPACITY:
                raise RuntimeError(f"pending measurement queue full ({PENDING_CAPACITY})")
            self._pending.append(_Pending(t_s, self._push_count, measurement))
        self._push_count += 1

    def _step(self, t_new_s: float, dtheta_raw_b: np.ndarray, dvel_raw_b: np.ndarray,
              var_att: float, var_vel: float) -> None:
        """Mechanize (§3) and propagate P (§4) from the state time to t_new_s; var_att, var_vel:
        this step's share of the increment variance (§8)."""
        dt_s = t_new_s - self._t_s
        dtheta_b = dtheta_raw_b - self._bg_hat_rad_s * dt_s
        dvel_b = dvel_raw_b - self._ba_hat_m_s2 * dt_s
        self._state = strapdown_step(self._state, dtheta_b, dvel_b, self._dtheta_prev_b,
                                     self._dvel_prev_b, dt_s)
        self._dtheta_prev_b = dtheta_b
        self._dvel_prev_b = dvel_b
        self._omega_ib_b = dtheta_b / dt_s
        f_b = dvel_b / dt_s

        s = self._state
        C_nb = s.C_nb
        F = error_model.system_matrix(s.lat_rad, s.height_m, s.v_n, C_nb, f_b,
                                      self.params.gyro_markov_time_s,
                                      self.params.accel_markov_time_s)
        G = error_model.noise_input_matrix(C_nb)
        Phi = error_model.transition_matrix(F, dt_s, self.params.second_order_phi)
        # The increment variance is added to Q = G Qc G^T dt before the discretization (§8): as
        # a white input of density var / dt over the step, Qd = (Phi Q Phi^T + Q) / 2 being
        # linear in Q
        Qc_increment = np.diag(np.r_[np.full(3, var_att), np.full(3, var_vel)]) / dt_s
        Qd = (error_model.discrete_noise(Phi, G, self._Qc, dt_s)
              + error_model.discrete_noise(Phi, _INCREMENT_INPUT, Qc_increment, dt_s))
        self._P = error_model.propagate_covariance(self._P, Phi, Qd)
        self._t_s = t_new_s

    def _apply(self, t_s: float, measurement) -> None:
        """Apply a measurement at the current state time (§8): GNSS position then velocity,
        or the magnetometer."""
        p = self.params
        if isinstance(measurement, _GnssFix):
            z, H, R = measurements.gnss_position(self._state, self._lever_b, measurement.lat_rad,
                                                 measurement.lon_rad, measurement.height_m,
                                                 measurement.std_pos_ned_m)
            self._update(t_s, KIND_GNSS_POSITION, z, H, R, p.gnss_pos_nis_gate)
            if np.all(np.isfinite(measurement.v_n)):
                z, H, R = measurements.gnss_velocity(self._state, self._lever_b, self._omega_ib_b,
                                                     measurement.v_n, measurement.std_vel_ned_m_s)
                self._update(t_s, KIND_GNSS_VELOCITY, z, H, R, p.gnss_vel_nis_gate)
        else:
            z, H, R = measurements.magnetometer(self._state, measurement.m_b_T,
                                                measurement.m_n_T, p.mag_white_T)
            if measurements.magnitude_gate_passes(measurement.m_b_T, measurement.m_n_T,
                                                  p.mag_gate_fraction):
                self._update(t_s, KIND_MAG, z, H, R, nis_gate=p.mag_nis_gate)
            else:
                S, nis = kalman.innovation_statistics(self._P, z, H, R)
                self._record(t_s, KIND_MAG, STATUS_GATED, z, np.diag(S), nis)

    def _update(self, t_s: float, kind: int, z: np.ndarray, H: np.ndarray, R: np.ndarray,
                nis_gate: float) -> None:
        """One Kalman block (§6), its record, and feedback with reset (§7)."""
        result = kalman.update_block(self._P, z, H, R, nis_gate)
        self._record(t_s, kind, STATUS_USED if result.accepted else STATUS_GATED, z,
                     result.S_diag, result.nis)
        if result.accepted:
            self._P = result.P
            self._feedback(result.x)

    def _feedback(self, x: np.ndarray) -> None:
        """Correct the INS and the bias estimates with x; x is then implicitly reset (§7)."""
        s = self._state
        M_m, N_m = earth.radii(s.lat_rad)
        Rm, Rn = M_m + s.height_m, N_m + s.height_m
        dr = x[POS]
        self._state = NavState(
            lat_rad=s.lat_rad - dr[0] / Rm,
            lon_rad=s.lon_rad - dr[1] / (Rn * np.cos(s.lat_rad)),
            height_m=s.height_m + dr[2],
            v_n=s.v_n - x[VEL],
            q_nb=quat_normalize(quat_multiply(quat_from_rotvec(x[ATT]), s.q_nb)))
        self._bg_hat_rad_s = self._bg_hat_rad_s + x[GYRO_BIAS]
        self._ba_hat_m_s2 = self._ba_hat_m_s2 + x[ACCEL_BIAS]

    def _record_stale(self, t_s: float, measurement) -> None:
        """A measurement older than the state: one status -1 record per block it would have
        made (GNSS: position, and velocity if present), z and S NaN (§8)."""
        nan3 = np.full(3, np.nan)
        if isinstance(measurement, _GnssFix):
            self._record(t_s, KIND_GNSS_POSITION, STATUS_STALE, nan3, nan3, np.nan)
            if np.all(np.isfinite(measurement.v_n)):
                self._record(t_s, KIND_GNSS_VELOCITY, STATUS_STALE, nan3, nan3, np.nan)
        else:
            self._record(t_s, KIND_MAG, STATUS_STALE, nan3, nan3, np.nan)

    def _record(self, t_s: float, kind: int, status: int, z: np.ndarray, S_diag: np.ndarray,
                nis: float) -> None:
        self._records.append([t_s, kind, status, *z, *S_diag, nis])


def run_batch(params: FilterParams, init: InitialState, imu: np.ndarray, gnss: np.ndarray,
              mag: np.ndarray, imu_increment_var: np.ndarray | None = None) -> dict:
    """Run whole arrays (§8, §9): imu (N, 7), gnss (M, 13), mag (K, 7); gnss or mag may have
    0 rows; imu_increment_var (N, 2) [var_att (rad^2), var_vel ((m/s)^2)] or None (zeros).
    Returns nav (N, 10), std (N, 15), cov_blocks (N, 3, 3, 3: position, velocity, attitude),
    bias (N, 6: bg_hat, ba_hat) and innovations (R, 10)."""
    imu = np.asarray(imu, dtype=float).reshape(-1, 7)
    gnss = np.asarray(gnss, dtype=float).reshape(-1, 13)
    mag = np.asarray(mag, dtype=float).reshape(-1, 7)
    n = imu.shape[0]
    increment_var = _increment_var(imu_increment_var, n)
    tol = params.time_tolerance_s
    nav = Navigator(params, init, t0_s=imu[0, 0])

    gnss_queue = _DueInArrayOrder(gnss[:, 0])
    mag_queue = _DueInArrayOrder(mag[:, 0])

    def push_due(t_limit_s: float) -> None:
        for i in gnss_queue.take_due(t_limit_s):
            row = gnss[i]
            nav.push_gnss(row[0], row[1], row[2], row[3], row[4:7], row[7:10], row[10:13])
        for i in mag_queue.take_due(t_limit_s):
            row = mag[i]
            nav.push_mag(row[0], row[1:4], row[4:7])

    out_nav = np.empty((n, len(NAV_COLUMNS)))
    out_std = np.empty((n, error_model.N_STATES))
    out_cov = np.empty((n, 3, 3, 3))
    out_bias = np.empty((n, 6))

    def store(k: int) -> None:
        P = nav.P
        out_nav[k] = nav.nav_row()
        out_std[k] = np.sqrt(np.diag(P))
        out_cov[k, 0], out_cov[k, 1], out_cov[k, 2] = P[POS, POS], P[VEL, VEL], P[ATT, ATT]
        out_bias[k, :3] = nav.gyro_bias_rad_s
        out_bias[k, 3:] = nav.accel_bias_m_s2

    # sample 0 sets t_0 and the initial state; measurements within tol of t_0 apply to it
    push_due(imu[0, 0] + tol)
    store(0)
    for k in range(1, n):
        t_k = imu[k, 0]
        push_due(t_k + tol)
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7], *increment_var[k])
        store(k)

    return {"nav": out_nav, "std": out_std, "cov_blocks": out_cov, "bias": out_bias,
            "innovations": nav.records}


def _increment_var(imu_increment_var: np.ndarray | None, n: int) -> np.ndarray:
    """The batch driver's (N, 2) increment variances (§8, §9), zeros when absent; row 0 is
    ignored by the driver but must be valid all the same."""
    if imu_increment_var is None:
        return np.zeros((n, 2))
    var = np.asarray(imu_increment_var, dtype=float)
    if var.shape != (n, 2):
        raise ValueError(f"imu_increment_var: shape {var.shape}, expected ({n}, 2) (one row per "
                         "IMU sample)")
    bad = np.argwhere(~(np.isfinite(var) & (var >= 0.0)))
    if bad.size:
        row, col = (int(i) for i in bad[0])
        raise ValueError(f"imu_increment_var: row {row}, column {col} is {var[row, col]!r}: "
                         "must be finite and >= 0")
    return var


class _DueInArrayOrder:
    """Hands out, in array order, the indices not yet taken whose time is <= a limit that
    only grows (§8: 'push every fix with t_m <= t_k + tol not yet pushed')."""

    def __init__(self, t_s: np.ndarray):
        self._by_time = np.argsort(t_s, kind="stable")
        self._t_sorted_s = t_s[self._by_time]
        self._next = 0

    def take_due(self, t_limit_s: float) -> np.ndarray:
        end = max(self._next, int(np.searchsorted(self._t_sorted_s, t_limit_s, side="right")))
        due = np.sort(self._by_time[self._next:end])
        self._next = end
        return due
