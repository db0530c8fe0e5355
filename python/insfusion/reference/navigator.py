"""The navigator: strapdown INS + closed-loop error-state EKF, streaming and batch
(docs/algorithm.md §7-8).

Every IMU step compensates the increments with the bias and scale estimates (§3), mechanizes
them (§3) and propagates P (§4); GNSS and magnetometer measurements are applied at their own
time by splitting the IMU step that contains them (§8); each measurement block is a Kalman update
(§5, §6) followed by feedback into the INS and the estimates and a reset of x (§7). A
magnetometer sample goes through §5a: while the hard iron is not learned (layouts with kMagBias,
step 0) it goes to the sphere fit of the hard iron alone (and leaves a field-strength record);
otherwise the checks and the mode decide
between the vector and the heading block, and in heading mode with a magnetometer block the
field-strength block follows the heading one (step 6). The error state has the layout of the
FilterParams (§0.1, layout.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import (INNOVATION_COLUMNS, KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG,
                      KIND_MAG_HEADING, KIND_MAG_MAGNITUDE, MAG_FUSION_AUTO, NAV_COLUMNS,
                      STATUS_GATED, STATUS_STALE, STATUS_USED, FilterParams, InitialState)
from . import earth, error_model, kalman, magnetometer, measurements
from .error_model import ACCEL_BIAS, ATT, GYRO_BIAS, K_ATT, POS, VEL
from .layout import Layout, layout_of
from .mechanization import NavState, strapdown_step
from .rotation import euler_from_dcm, quat_from_rotvec, quat_multiply, quat_normalize

PENDING_CAPACITY = 64  # §8

# §5, §6.2: the heading block gets no gain on the north and east tilt
HEADING_ZERO_GAIN_ROWS = (K_ATT + 0, K_ATT + 1)


def _increment_input(layout: Layout) -> np.ndarray:
    """Input of the increment variance (§8) to the error state: [attitude (3), velocity (3)]."""
    B = np.zeros((layout.n, 6))
    B[ATT, 0:3] = np.eye(3)
    B[VEL, 3:6] = np.eye(3)
    return B


def _initial_estimate(layout: Layout, name: str, value) -> np.ndarray:
    """The initial estimate of an optional block (§9), zero when the layout has no such block
    (§0.1: its estimate is zero throughout)."""
    if not layout.has(name):
        return np.zeros(3)
    return np.asarray(value, dtype=float).reshape(3).copy()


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
        self._layout = layout_of(params)
        L = self._layout
        self._lever_b = np.asarray(params.lever_arm_b_m, dtype=float).copy()
        self._Qc = error_model.noise_density(params, L)
        self._increment_input = _increment_input(L)
        # §5a step 6: the field-strength block after the heading block
        self._has_mag_block = L.has("mag_bias") or L.has("field_error")
        self._P = np.asarray(init.P0, dtype=float).copy()
        if self._P.shape != (L.n, L.n):
            raise ValueError(f"P0: shape {self._P.shape}, expected ({L.n}, {L.n}) for the layout "
                             f"({', '.join(L.blocks)})")
        self._state = NavState(lat_rad=float(init.lat_rad), lon_rad=float(init.lon_rad),
                               height_m=float(init.height_m),
                               v_n=np.asarray(init.vel_n_m_s, dtype=float).copy(),
                               q_nb=quat_normalize(np.asarray(init.q_nb, dtype=float)))
        self._bg_hat_rad_s = np.asarray(init.gyro_bias_rad_s, dtype=float).copy()
        self._ba_hat_m_s2 = np.asarray(init.accel_bias_m_s2, dtype=float).copy()
        # estimates of the optional blocks (§0.1, §9)
        self._bm_hat_T = _initial_estimate(L, "mag_bias", init.mag_bias_T)
        self._en_hat_T = _initial_estimate(L, "field_error", init.field_error_T)
        self._sg_hat = _initial_estimate(L, "gyro_scale", init.gyro_scale)
        self._sa_hat = _initial_estimate(L, "accel_scale", init.accel_scale)
        self._t_s = float(t0_s)
        self._mag_mode = magnetometer.initial_mode(params, self._t_s)   # §5a.4
        # §5a step 0, §8: the hard-iron sphere fit of the learning phase under way and its open
        # bin (None: no phase)
        self._hard_iron_fit: magnetometer.HardIronFit | None = None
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
    def mag_bias_T(self) -> np.ndarray:
        """bm_hat (T, body FRD); zeros without the mag_bias block."""
        return self._bm_hat_T.copy()

    @property
    def field_error_T(self) -> np.ndarray:
        """en_hat (T, NED); zeros without the field_error block."""
        return self._en_hat_T.copy()

    @property
    def gyro_scale(self) -> np.ndarray:
        """sg_hat (1, per body axis); zeros without the scale blocks."""
        return self._sg_hat.copy()

    @property
    def accel_scale(self) -> np.ndarray:
        """sa_hat (1, per body axis); zeros without the scale blocks."""
        return self._sa_hat.copy()

    @property
    def extra_estimates(self) -> np.ndarray:
        """(n - 15,) estimates of the optional blocks in layout order (§8 `extra`)."""
        by_name = {"mag_bias": self._bm_hat_T, "field_error": self._en_hat_T,
                   "gyro_scale": self._sg_hat, "accel_scale": self._sa_hat}
        return np.concatenate([np.zeros(0)] + [by_name[b] for b in self._layout.extra_blocks])

    @property
    def mag_mode(self) -> int:
        """The magnetometer mode (§5a): 0 vector, 1 heading."""
        return self._mag_mode.mode

    @property
    def mag_a_nis(self) -> float:
        """The running mean of the vector nis per degree of freedom of the auto mode (§5a.4)."""
        return self._mag_mode.a_nis

    @property
    def layout(self) -> Layout:
        return self._layout

    @property
    def omega_ib_b(self) -> np.ndarray:
        return self._omega_ib_b.copy()

    @property
    def hard_iron_fit(self) -> magnetometer.HardIronFit | None:
        """The sphere fit of the learning phase under way (§5a step 0), with its open bin; None
        when no phase is (before the first learning sample, or since a sample found the hard
        iron learned)."""
        fit = self._hard_iron_fit
        if fit is None:
            return None
        b = fit.open_bin
        if b is not None:
            b = magnetometer.HardIronBin(b.first_direction_b.copy(), b.sum_m_b_T.copy(),
                                         b.sum_F_T, b.count)
        return magnetometer.HardIronFit(fit.F0_T, fit.L.copy(), fit.eta.copy(), b)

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
        # §3 compensation; without the scale blocks the division is skipped (same numbers)
        dtheta_b = dtheta_raw_b - self._bg_hat_rad_s * dt_s
        dvel_b = dvel_raw_b - self._ba_hat_m_s2 * dt_s
        if self._layout.has("gyro_scale"):
            dtheta_b = dtheta_b / (1.0 + self._sg_hat)
            dvel_b = dvel_b / (1.0 + self._sa_hat)
        self._state = strapdown_step(self._state, dtheta_b, dvel_b, self._dtheta_prev_b,
                                     self._dvel_prev_b, dt_s)
        self._dtheta_prev_b = dtheta_b
        self._dvel_prev_b = dvel_b
        self._omega_ib_b = dtheta_b / dt_s
        f_b = dvel_b / dt_s

        s = self._state
        C_nb = s.C_nb
        F = error_model.system_matrix_for(self.params, self._layout, s.lat_rad, s.height_m, s.v_n,
                                          C_nb, f_b, self._omega_ib_b)
        G = error_model.noise_input_matrix(C_nb, self._layout)
        Phi = error_model.transition_matrix(F, dt_s, self.params.second_order_phi)
        # The increment variance is added to Q = G Qc G^T dt before the discretization (§8): as
        # a white input of density var / dt over the step, Qd = (Phi Q Phi^T + Q) / 2 being
        # linear in Q
        Qc_increment = np.diag(np.r_[np.full(3, var_att), np.full(3, var_vel)]) / dt_s
        Qd = (error_model.discrete_noise(Phi, G, self._Qc, dt_s)
              + error_model.discrete_noise(Phi, self._increment_input, Qc_increment, dt_s))
        self._P = error_model.propagate_covariance(self._P, Phi, Qd)
        self._t_s = t_new_s

    def _apply(self, t_s: float, measurement) -> None:
        """Apply a measurement at the current state time (§8): GNSS position then velocity,
        or the magnetometer (§5a)."""
        p, L = self.params, self._layout
        if isinstance(measurement, _GnssFix):
            z, H, R = measurements.gnss_position(self._state, self._lever_b, measurement.lat_rad,
                                                 measurement.lon_rad, measurement.height_m,
                                                 measurement.std_pos_ned_m, L)
            self._update(t_s, KIND_GNSS_POSITION, z, H, R, p.gnss_pos_nis_gate)
            if np.all(np.isfinite(measurement.v_n)):
                z, H, R = measurements.gnss_velocity(self._state, self._lever_b, self._omega_ib_b,
                                                     measurement.v_n, measurement.std_vel_ned_m_s,
                                                     L)
                self._update(t_s, KIND_GNSS_VELOCITY, z, H, R, p.gnss_vel_nis_gate)
        else:
            self._apply_mag(t_s, measurement)

    def _apply_mag(self, t_s: float, sample: _MagSample) -> None:
        """§5a for one sample: step 0 (learning the hard iron: the sphere fit); else the checks,
        the vector block's nis, the mode, the block of the sample's mode, and in heading mode
        with a magnetometer block the field-strength block after it (step 6)."""
        p, L = self.params, self._layout
        # §5: the compensated sample and the filter's field
        m_used_b_T = sample.m_b_T - self._bm_hat_T
        m_n_hat_T = sample.m_n_T + self._en_hat_T
        magnitude = magnetometer.magnitude_check(m_used_b_T, m_n_hat_T, self._P, L,
                                                 p.mag_gate_fraction)
        if magnetometer.learning_hard_iron(self._P, self._state.C_nb, m_n_hat_T, L,
                                           p.mag_learned_fraction):
            self._learning_sample(t_s, sample, m_used_b_T, m_n_hat_T, magnitude.passes)
            return
        # learned: the learning phase, if one was under way, is over (its open bin never
        # enters); a later learning sample starts a new fit with no open bin (§5a step 0)
        self._hard_iron_fit = None
        u_n_T = self._state.C_nb @ m_used_b_T
        dip_passes = magnetometer.dip_check(u_n_T, m_n_hat_T, p.mag_dip_gate_rad)
        failed_check = magnetometer.check_status(magnitude.passes, dip_passes)
        # §5a.3-4: the vector block and its nis, which the auto mode follows over the samples
        # that passed both checks (elsewhere its statistics have no use but the vector record)
        vector_block = measurements.magnetometer_vector(self._state, m_used_b_T, m_n_hat_T,
                                                        p.mag_white_T, L)
        if p.mag_fusion == MAG_FUSION_AUTO and failed_check is None:
            _, nis_vector = kalman.innovation_statistics(self._P, *vector_block)
            self._mag_mode = magnetometer.next_mode(self._mag_mode, p, t_s, nis_vector)
        # §5a.5: the block of the sample's mode
        if self._mag_mode.mode == magnetometer.MODE_VECTOR:
            self._mag_block(t_s, KIND_MAG, *vector_block, p.mag_nis_gate, failed_check)
            return
        z, H, R = measurements.magnetometer_heading(self._state, m_used_b_T, m_n_hat_T,
                                                    p.mag_white_T, p.field_error_sigma_T, L)
        self._mag_block(t_s, KIND_MAG_HEADING, z, H, R, p.mag_heading_nis_gate, failed_check,
                        HEADING_ZERO_GAIN_ROWS)
        if self._has_mag_block:
            # step 6: the field-strength block at the estimates and the P after the heading
            # block (whatever became of it), with the status of checks 1 and 2, else the heading
            # chi-square gate
            z, H, R = measurements.magnetometer_field_strength(sample.m_b_T - self._bm_hat_T,
                                                               sample.m_n_T + self._en_hat_T,
                                                               p.mag_white_T, L, self._P)
            self._mag_block(t_s, KIND_MAG_MAGNITUDE, z, H, R, p.mag_heading_nis_gate,
                            failed_check)

    def _learning_sample(self, t_s: float, sample: _MagSample, m_used_b_T: np.ndarray,
                         m_n_hat_T: np.ndarray, passes_magnitude: bool) -> None:
        """§5a step 0, a sample while the hard iron is not learned. Its record: the
        field-strength block (§5, with its second-order terms) on the estimates and P before it,
        status 2 (check 1 failed) or 1, no chi-square gate. The fit: started at the first
        sample of a phase from the block's estimate and covariance (F0 = |m_n_hat| of that
        sample), with no open bin; a sample that passes check 1 is gathered in the open bin
        when its direction is within max(2 deg, 8 sigma_mag / |m_b|) of the bin's first
        sample's (m_b the raw sample at hand), else it closes the bin - whose mean enters the
        fit as one, and the fit's solution becomes bm_hat and P[kMagBias], the block's
        cross-covariances zeroed - and starts the next. Nothing else changes; steps 2-6 are
        skipped: the mode and a_nis stay, t_prev becomes the sample's time."""
        p, L = self.params, self._layout
        z, H, R = measurements.magnetometer_field_strength(m_used_b_T, m_n_hat_T, p.mag_white_T,
                                                           L, self._P)
        S, nis = kalman.innovation_statistics(self._P, z, H, R)
        status = STATUS_USED if passes_magnitude else magnetometer.check_status(False)
        self._record(t_s, KIND_MAG_MAGNITUDE, status, z, np.diag(S), nis)
        mb = L["mag_bias"]
        F_T = float(np.linalg.norm(m_n_hat_T))
        if self._hard_iron_fit is None:
            self._hard_iron_fit = magnetometer.start_hard_iron_fit(self._bm_hat_T,
                                                                   self._P[mb, mb], F_T)
        if passes_magnitude:
            self._hard_iron_fit, entered = magnetometer.gather_in_hard_iron_fit(
                self._hard_iron_fit, sample.m_b_T, F_T, p.mag_white_T)
            if entered:
                bm_hat_T, P_mb = magnetometer.hard_iron_fit_solution(self._hard_iron_fit)
                self._bm_hat_T = bm_hat_T
                P = self._P.copy()
                P[mb, :] = 0.0
                P[:, mb] = 0.0
                P[mb, mb] = P_mb
                self._P = P
        self._mag_mode = magnetometer.learning_sample(self._mag_mode, p, t_s)

    def _mag_block(self, t_s: float, kind: int, z: np.ndarray, H: np.ndarray, R: np.ndarray,
                   nis_gate: float, failed_check: int | None,
                   zero_gain_rows: kalman.ZeroGainRows = ()) -> None:
        """One magnetometer block (§5a.5): with a failed check (status 2 or 3) only its record,
        with z, S and nis computed all the same (§8); else the Kalman block of §6 with its
        chi-square gate and feedback (§7)."""
        if failed_check is None:
            self._update(t_s, kind, z, H, R, nis_gate, zero_gain_rows)
        else:
            S, nis = kalman.innovation_statistics(self._P, z, H, R)
            self._record(t_s, kind, failed_check, z, np.diag(S), nis)

    def _update(self, t_s: float, kind: int, z: np.ndarray, H: np.ndarray, R: np.ndarray,
                nis_gate: float, zero_gain_rows: kalman.ZeroGainRows = ()) -> bool:
        """One Kalman block (§6), its record, and feedback with reset (§7); True when the block
        was used (not rejected by its chi-square gate)."""
        result = kalman.update_block(self._P, z, H, R, nis_gate, zero_gain_rows)
        self._record(t_s, kind, STATUS_USED if result.accepted else STATUS_GATED, z,
                     result.S_diag, result.nis)
        if result.accepted:
            self._P = result.P
            self._feedback(result.x)
        return result.accepted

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
        L = self._layout
        if L.has("mag_bias"):
            self._bm_hat_T = self._bm_hat_T + x[L["mag_bias"]]
        if L.has("field_error"):
            self._en_hat_T = self._en_hat_T + x[L["field_error"]]
        if L.has("gyro_scale"):
            self._sg_hat = self._sg_hat + x[L["gyro_scale"]]
            self._sa_hat = self._sa_hat + x[L["accel_scale"]]

    def _record_stale(self, t_s: float, measurement) -> None:
        """A measurement older than the state: one status -1 record per block it would have
        made (GNSS: position, and velocity if present), z and S NaN (§8)."""
        nan3 = np.full(3, np.nan)
        if isinstance(measurement, _GnssFix):
            self._record(t_s, KIND_GNSS_POSITION, STATUS_STALE, nan3, nan3, np.nan)
            if np.all(np.isfinite(measurement.v_n)):
                self._record(t_s, KIND_GNSS_VELOCITY, STATUS_STALE, nan3, nan3, np.nan)
        else:
            # §8: one record, of the kind its first block would have now: 4 while the hard iron
            # is not learned (step 0, on the P and C_nb now and the sample's m_n_hat with en_hat
            # now; the fit is not touched: a stale sample neither starts nor ends a phase),
            # else that of the current mode
            m_n_hat_T = measurement.m_n_T + self._en_hat_T
            if magnetometer.learning_hard_iron(self._P, self._state.C_nb, m_n_hat_T,
                                               self._layout, self.params.mag_learned_fraction):
                kind = KIND_MAG_MAGNITUDE
            elif self._mag_mode.mode == magnetometer.MODE_VECTOR:
                kind = KIND_MAG
            else:
                kind = KIND_MAG_HEADING
            self._record(t_s, kind, STATUS_STALE, nan3, nan3, np.nan)

    def _record(self, t_s: float, kind: int, status: int, z: np.ndarray, S_diag: np.ndarray,
                nis: float) -> None:
        """One record (§8); a 1-row block (heading, field strength) fills z[0], S[0] and NaN
        the other two."""
        z3, S3 = np.full(3, np.nan), np.full(3, np.nan)
        z3[:len(z)], S3[:len(S_diag)] = z, S_diag
        self._records.append([t_s, kind, status, *z3, *S3, nis])


def run_batch(params: FilterParams, init: InitialState, imu: np.ndarray, gnss: np.ndarray,
              mag: np.ndarray, imu_increment_var: np.ndarray | None = None) -> dict:
    """Run whole arrays (§8, §9): imu (N, 7), gnss (M, 13), mag (K, 7); gnss or mag may have
    0 rows; imu_increment_var (N, 2) [var_att (rad^2), var_vel ((m/s)^2)] or None (zeros).
    Returns nav (N, 10), std (N, n), cov_blocks (N, 3, 3, 3: position, velocity, attitude),
    bias (N, 6: bg_hat, ba_hat), extra (N, n - 15: the estimates of the optional blocks in
    layout order, bm_hat, en_hat, sg_hat, sa_hat, those present) and innovations (R, 10):
    at most 2 n_gnss + 2 n_mag records (§8; here a list, no fixed capacity)."""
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
    layout = nav.layout
    out_std = np.empty((n, layout.n))
    out_cov = np.empty((n, 3, 3, 3))
    out_bias = np.empty((n, 6))
    out_extra = np.empty((n, layout.n_extra))

    def store(k: int) -> None:
        P = nav.P
        out_nav[k] = nav.nav_row()
        out_std[k] = np.sqrt(np.diag(P))
        out_cov[k, 0], out_cov[k, 1], out_cov[k, 2] = P[POS, POS], P[VEL, VEL], P[ATT, ATT]
        out_bias[k, :3] = nav.gyro_bias_rad_s
        out_bias[k, 3:] = nav.accel_bias_m_s2
        out_extra[k] = nav.extra_estimates

    # sample 0 sets t_0 and the initial state; measurements within tol of t_0 apply to it
    push_due(imu[0, 0] + tol)
    store(0)
    for k in range(1, n):
        t_k = imu[k, 0]
        push_due(t_k + tol)
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7], *increment_var[k])
        store(k)

    return {"nav": out_nav, "std": out_std, "cov_blocks": out_cov, "bias": out_bias,
            "extra": out_extra, "innovations": nav.records}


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
