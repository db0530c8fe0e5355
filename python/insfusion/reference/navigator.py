"""The navigator: strapdown INS + closed-loop error-state EKF, streaming (docs/algorithm.md
§7-8; the batch driver over whole arrays is batch.py).

Every IMU step compensates the increments with the bias and scale estimates (§3), mechanizes
them (§3) and propagates P (§4); GNSS and magnetometer measurements are applied at their own
time by splitting the IMU step that contains them (§8); each measurement block is a Kalman update
(§5, §6) followed by feedback into the INS and the estimates and a reset of x (§7); a GNSS
block whose fixes its chi-square gate has rejected for gnss_reset_after_s resets its states to
the fix instead (§8a). A magnetometer sample goes through §5a: while the hard iron is not
learned (layouts with kMagBias, step 0) it goes to the sphere fit of the hard iron alone (and
leaves a field-strength record); otherwise the checks and the mode decide between the vector
and the heading block, and in heading mode with a magnetometer block the field-strength block
follows the heading one (step 6). The error state has the layout of the FilterParams (§0.1,
layout.py).

With a covariance interval Tc = covariance_interval_s > 0 (§8c) the state is still mechanized at
every step and split at every measurement, but P is propagated once per interval, on the sums of
the compensated increments and of the increment variances since t_P (the time P refers to), and
the magnetometer samples of an interval wait in sums and are fused as one mean sample (white noise
mag_white_T / sqrt(n_m)): both before every GNSS fix, and at the end of the push_imu that ends
an interval (t - t_P >= Tc - tol).

When asked (record_nodes, batch.run_batch(smooth=True)) the navigator also keeps the nodes of
the fixed-interval smoother (§10): before every propagation the node's state and P+, after it
Phi and P-, at every feedback its x, and on the propagation into a node where a GNSS block reset
its states (§8a) the mark that restarts the backward pass there (§10 Resets); run_batch then runs
the backward pass (smoother.py) and applies the smoothed errors to the stored states with the
same feedback as the filter's (`feedback`). The nodes need P at every step: refused with a
covariance interval (§8c).
The heading block's gain is held off roll and pitch (§5, heading_holds_tilt, default true); when
the filter used such an update, run_batch smooths the nodes of a forward pass of its own with the
hold released (heading_holds_tilt = False: the full Kalman gain of §6), §10 "Heading-only
updates".
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..params import (INNOVATION_COLUMNS, KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG,
                      KIND_MAG_HEADING, KIND_MAG_MAGNITUDE, MAG_FUSION_AUTO, STATUS_GATED,
                      STATUS_RESET, STATUS_STALE, STATUS_USED, FilterParams, InitialState)
from . import earth, error_model, kalman, magnetometer, measurements
from .error_model import ACCEL_BIAS, ATT, GYRO_BIAS, K_ATT, POS, VEL
from .covariance_health import check_finite, repair_covariance
from .layout import Layout, layout_of
from .mag_anchor import MagAnchor
from .mechanization import NavState, strapdown_step
from .rotation import (I3, dcm_from_quat, euler_from_dcm, quat_from_rotvec, quat_multiply,
                       quat_normalize)

PENDING_CAPACITY = 64  # §8

# §5, §6.2: the heading block gets no gain on the north and east tilt (while the hold is on,
# Navigator(heading_holds_tilt=True), the default)
HEADING_ZERO_GAIN_ROWS = (K_ATT + 0, K_ATT + 1)
# §8c: magnetometer samples are summed into interval means only once every attitude variance is
# below (1 deg)^2
MEAN_MAX_ATTITUDE_VAR_RAD2 = np.radians(1.0) ** 2

# §8a: the states a GNSS block resets to the fix, by record kind
GNSS_RESET_BLOCKS = {KIND_GNSS_POSITION: POS, KIND_GNSS_VELOCITY: VEL}


def _increment_input(layout: Layout) -> np.ndarray:
    """Input of the increment variance (§8) to the error state: [attitude (3), velocity (3)]."""
    B = np.zeros((layout.n, 6))
    B[ATT, 0:3] = I3
    B[VEL, 3:6] = I3
    return B


def _covariance_interval_s(params: FilterParams, record_nodes: bool) -> float:
    """Tc = covariance_interval_s (§8c, §9), finite and >= 0; refused (> 0) with the smoother's
    nodes, which need the covariance at every step (§8c, §10)."""
    Tc_s = float(params.covariance_interval_s)
    if not (np.isfinite(Tc_s) and Tc_s >= 0.0):
        raise ValueError(f"covariance_interval_s = {Tc_s!r}: must be finite and >= 0 (§8c)")
    if record_nodes and Tc_s > 0.0:
        raise ValueError(f"covariance_interval_s = {Tc_s:g} s: the fixed-interval smoother (§10) "
                         "needs the covariance at every step, so it runs with "
                         "covariance_interval_s = 0 only (§8c)")
    return Tc_s


def _initial_estimate(layout: Layout, name: str, value) -> np.ndarray:
    """The initial estimate of an optional block (§9), zero when the layout has no such block
    (§0.1: its estimate is zero throughout)."""
    if not layout.has(name):
        return np.zeros(3)
    return np.asarray(value, dtype=float).reshape(3).copy()


def feedback(state: NavState, estimates: np.ndarray,
             x: np.ndarray) -> tuple[NavState, np.ndarray]:
    """§7 on a state: correct the INS state and the estimates with the error vector x (n).
    `estimates` (n - 9) are bg_hat, ba_hat and the estimates of the optional blocks in layout
    order, the order of x[9:] (§0.1), every one of them corrected by `+= x[block]`:

        lat -= dr_N / Rm,  lon -= dr_E / (Rn cos lat),  h += dr_D  (Rm, Rn, lat before it)
        v_n -= dv,  q_nb = quat_from_rotvec(phi) * q_nb (normalized),  estimates += x[9:]

    The filter's own feedback (Navigator._feedback) and the smoothed state of §10 (a stored
    node with x = dxs) both go through here. Returns the new state and estimates."""
    M_m, N_m = earth.radii(state.lat_rad)
    Rm, Rn = M_m + state.height_m, N_m + state.height_m
    dr = x[POS]
    corrected = NavState(
        lat_rad=state.lat_rad - dr[0] / Rm,
        lon_rad=state.lon_rad - dr[1] / (Rn * np.cos(state.lat_rad)),
        height_m=state.height_m + dr[2],
        v_n=state.v_n - x[VEL],
        q_nb=quat_normalize(quat_multiply(quat_from_rotvec(x[ATT]), state.q_nb)))
    return corrected, estimates + x[GYRO_BIAS.start:]


@dataclass
class SmootherNodes:
    """The nodes of the fixed-interval smoother (§10), J + 1 of them: node j is the filter's
    state at t_j after every update there and before the propagation that leaves t_j.
    Per node: t_s (J+1,), nav (J+1 NavState), estimates (J+1, n - 9: as in `feedback`),
    P_plus (J+1, n, n), dx (J+1, n: the sum of the x fed back at the node, with the hard-iron
    fit's bm_new - bm_old in kMagBias). Per propagation j -> j+1: Phi (J, n, n),
    P_minus (J, n, n), P_minus[j] = P-_{j+1}, and reset (J,) bool, reset[j]: a GNSS block reset
    its states at node j+1 (§8a, §10 Resets). The arguments of smoother.rts_backward."""
    t_s: np.ndarray
    nav: list[NavState]
    estimates: np.ndarray
    P_plus: np.ndarray
    Phi: np.ndarray
    P_minus: np.ndarray
    dx: np.ndarray
    reset: np.ndarray


class _NodeRecorder:
    """Keeps the nodes of §10 as the navigator runs: `close` stores the current node's state and
    P+ before a propagation, `open_next` that propagation's Phi and P- and opens the next node;
    `add_correction` adds an error vector to the current node's dx; `mark_reset` marks the
    propagation into the current node (a GNSS reset there, §10 Resets)."""

    def __init__(self, n: int):
        self._t_s: list[float] = []
        self._nav: list[NavState] = []
        self._estimates: list[np.ndarray] = []
        self._P_plus: list[np.ndarray] = []
        self._Phi: list[np.ndarray] = []
        self._P_minus: list[np.ndarray] = []
        self._reset: list[bool] = []
        self._dx: list[np.ndarray] = [np.zeros(n)]      # node 0 is open

    @property
    def current(self) -> int:
        """Index of the current (open) node."""
        return len(self._dx) - 1

    def add_correction(self, x: np.ndarray) -> None:
        self._dx[-1] = self._dx[-1] + x

    def mark_reset(self) -> None:
        """A GNSS block reset its states at the current node (§8a): the propagation into it says
        so (§10 Resets). Node 0 has none, and no node before it to restart."""
        if self._reset:
            self._reset[-1] = True

    def close(self, t_s: float, state: NavState, estimates: np.ndarray, P: np.ndarray) -> None:
        """The current node's state, before the propagation that leaves it."""
        self._t_s.append(t_s)
        self._nav.append(_copy_state(state))
        self._estimates.append(estimates.copy())
        self._P_plus.append(P.copy())

    def open_next(self, Phi: np.ndarray, P_minus: np.ndarray) -> None:
        """The propagation from the node just closed: its Phi and P-; the next node opens."""
        self._Phi.append(Phi.copy())
        self._P_minus.append(P_minus.copy())
        self._reset.append(False)
        self._dx.append(np.zeros_like(self._dx[-1]))

    def nodes(self, t_s: float, state: NavState, estimates: np.ndarray,
              P: np.ndarray) -> SmootherNodes:
        """Every node, the current one as the last with the given state (the state now)."""
        n = P.shape[0]
        return SmootherNodes(
            t_s=np.array(self._t_s + [t_s]),
            nav=self._nav + [_copy_state(state)],
            estimates=np.array(self._estimates + [estimates]).reshape(-1, n - GYRO_BIAS.start),
            P_plus=np.array(self._P_plus + [P]),
            Phi=np.array(self._Phi).reshape(-1, n, n),
            P_minus=np.array(self._P_minus).reshape(-1, n, n),
            dx=np.array(self._dx),
            reset=np.array(self._reset, dtype=bool))


def _copy_state(s: NavState) -> NavState:
    return NavState(s.lat_rad, s.lon_rad, s.height_m, s.v_n.copy(), s.q_nb.copy())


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
    sigma_T: float           # its white noise: mag_white_T, or mag_white_T / sqrt(n_m) (§8c)


@dataclass
class _IncrementSums:
    """§8c: the sums since t_P of the compensated increments (body, as mechanized, §3) and of
    the increment variances (§8) of every mechanization; zero after each propagation."""
    dtheta_b_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dvel_b_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    var_att_rad2: float = 0.0
    var_vel_m2_s2: float = 0.0

    def add(self, dtheta_b_rad: np.ndarray, dvel_b_m_s: np.ndarray, var_att_rad2: float,
            var_vel_m2_s2: float) -> None:
        self.dtheta_b_rad = self.dtheta_b_rad + dtheta_b_rad
        self.dvel_b_m_s = self.dvel_b_m_s + dvel_b_m_s
        self.var_att_rad2 += var_att_rad2
        self.var_vel_m2_s2 += var_vel_m2_s2


@dataclass
class _MagSums:
    """§8c: the magnetometer samples since the last mean, S_mn (the sum of C_nb (m_b - bm_hat),
    T, NED), S_model (the sum of the model field m_n, T, NED) and their count n_m."""
    used_n_T: np.ndarray = field(default_factory=lambda: np.zeros(3))
    model_n_T: np.ndarray = field(default_factory=lambda: np.zeros(3))
    count: int = 0

    def add(self, used_n_T: np.ndarray, model_n_T: np.ndarray) -> None:
        self.used_n_T = self.used_n_T + used_n_T
        self.model_n_T = self.model_n_T + model_n_T
        self.count += 1


@dataclass
class _Pending:
    t_s: float
    seq: int                 # push order, breaks ties in time
    measurement: object      # _GnssFix or _MagSample


class Navigator:
    """Streaming engine (§8). t0_s is the time of the initial state (the batch driver passes
    the time of IMU sample 0)."""

    def __init__(self, params: FilterParams, init: InitialState, t0_s: float = 0.0,
                 record_nodes: bool = False, heading_holds_tilt: bool = True):
        """record_nodes: keep the nodes of the fixed-interval smoother (§10, smoother_nodes);
        off by default (it stores three n x n matrices per propagation); a ValueError with
        covariance_interval_s > 0 (§8c: the smoother needs P at every step).
        heading_holds_tilt: the heading block's gain is zeroed on the north and east tilt
        (§5, the filter's, default); False releases it, the full Kalman gain of §6: the forward
        pass the smoother runs on when the filter used a held heading update (§10 "Heading-only
        updates"). Not a FilterParams field: the filter always holds."""
        self.params = params
        self._heading_holds_tilt = bool(heading_holds_tilt)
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
        # §8c: the covariance interval (0: P at every step and every magnetometer sample fused,
        # §8), t_P (the time P refers to) and the sums since t_P and since the last mean
        self._covariance_interval_s = _covariance_interval_s(params, record_nodes)
        self._t_P_s = self._t_s
        self._increment_sums = _IncrementSums()
        self._mag_sums = _MagSums()
        self._mag_mode = magnetometer.initial_mode(params, self._t_s)   # §5a.4
        # §5a step 0, §8: the hard-iron sphere fit of the learning phase under way and its open
        # bin (None: no phase)
        self._hard_iron_fit: magnetometer.HardIronFit | None = None
        # §5b: the attitude of the magnetometer's Jacobian, anchored at the initial state
        self._mag_anchor = MagAnchor(self._state.q_nb)
        # §8a: per GNSS block (by record kind), the time of the first fix of its current run of
        # rejections, NaN when the run is empty
        self._gnss_since_s = {kind: np.nan for kind in GNSS_RESET_BLOCKS}
        self._gnss_first_z = {kind: np.zeros(3) for kind in GNSS_RESET_BLOCKS}   # z of the run's first fix
        self._covariance_repairs = 0
        self._dtheta_prev_b = np.zeros(3)
        self._dvel_prev_b = np.zeros(3)
        self._omega_ib_b = np.zeros(3)
        self._pending: list[_Pending] = []
        self._push_count = 0
        self._records: list[list[float]] = []
        self._nodes = _NodeRecorder(L.n) if record_nodes else None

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
    def heading_holds_tilt(self) -> bool:
        """Whether the heading block's gain is held off roll and pitch (§5; §10)."""
        return self._heading_holds_tilt

    @property
    def node_index(self) -> int:
        """Index of the current smoother node (§10): the number of propagations so far. Needs
        record_nodes."""
        return self._recorder().current

    def smoother_nodes(self) -> SmootherNodes:
        """The smoother's nodes so far (§10), the current node (the state now) last. Needs
        record_nodes."""
        return self._recorder().nodes(self._t_s, self._state, self._estimate_vector(), self._P)

    def _recorder(self) -> _NodeRecorder:
        if self._nodes is None:
            raise RuntimeError("the navigator does not record the smoother's nodes "
                               "(Navigator(..., record_nodes=True))")
        return self._nodes

    def _estimate_vector(self) -> np.ndarray:
        """bg_hat, ba_hat and the optional blocks' estimates in layout order: the order of
        x[9:] (§0.1, `feedback`)."""
        return np.concatenate([self._bg_hat_rad_s, self._ba_hat_m_s2, self.extra_estimates])

    def _set_estimate_vector(self, estimates: np.ndarray) -> None:
        L = self._layout
        k0 = GYRO_BIAS.start
        self._bg_hat_rad_s = estimates[GYRO_BIAS.start - k0:GYRO_BIAS.stop - k0].copy()
        self._ba_hat_m_s2 = estimates[ACCEL_BIAS.start - k0:ACCEL_BIAS.stop - k0].copy()
        for name, attr in (("mag_bias", "_bm_hat_T"), ("field_error", "_en_hat_T"),
                           ("gyro_scale", "_sg_hat"), ("accel_scale", "_sa_hat")):
            if L.has(name):
                block = L[name]
                setattr(self, attr, estimates[block.start - k0:block.stop - k0].copy())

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
    def gnss_rejected_since_s(self) -> tuple[float, float]:
        """(position, velocity): the time of the first fix of each GNSS block's current run of
        rejections, NaN when the run is empty (§8a)."""
        return (self._gnss_since_s[KIND_GNSS_POSITION], self._gnss_since_s[KIND_GNSS_VELOCITY])

    @property
    def covariance_repairs(self) -> int:
        """Fixes after which P had to be repaired (§8b)."""
        return self._covariance_repairs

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
        if (self._covariance_interval_s > 0.0
                and t_s - self._t_P_s >= self._covariance_interval_s - tol):
            self._end_interval()   # §8c (2): the interval is over
        self._check_health(whole_P=False)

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
                            np.asarray(m_n_T, dtype=float).copy(), self.params.mag_white_T)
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
        this step's share of the increment variance (§8). With a covariance interval (§8c) P is
        not touched: the compensated increments and the variances add to the interval's sums."""
        dt_s = t_new_s - self._t_s
        if self._nodes is not None:   # §10: the node this propagation leaves
            self._nodes.close(self._t_s, self._state, self._estimate_vector(), self._P)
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
        self._follow_mag_anchor()
        if self._covariance_interval_s > 0.0:
            # §8c: P waits for the end of the interval (_propagate_interval)
            self._increment_sums.add(dtheta_b, dvel_b, var_att, var_vel)
        else:
            Phi = self._propagate_covariance(dt_s, dvel_b / dt_s, self._omega_ib_b, var_att,
                                             var_vel, self.params.second_order_phi)
            if self._nodes is not None:   # §10: Phi_j and P-_{j+1}
                self._nodes.open_next(Phi, self._P)
        self._t_s = t_new_s

    def _follow_mag_anchor(self) -> np.ndarray:
        """§5b: the anchor after this IMU step or before this magnetometer sample; returns q_J."""
        return self._mag_anchor.follow(self._state.q_nb, self._state.v_n, self._P[VEL, VEL],
                                       self._omega_ib_b, self.params)

    def _propagate_covariance(self, dt_s: float, f_b: np.ndarray, omega_ib_b: np.ndarray,
                              var_att: float, var_vel: float, second_order: bool) -> np.ndarray:
        """P over dt_s (§4) with F and G at the current state and the rates f_b (m/s^2),
        omega_ib_b (rad/s), the increment variances var_att (rad^2), var_vel ((m/s)^2) added to
        Q (§8): over an IMU step or part of one, or over a covariance interval (§8c).
        Returns Phi."""
        s = self._state
        C_nb = s.C_nb
        F = error_model.system_matrix_for(self.params, self._layout, s.lat_rad, s.height_m, s.v_n,
                                          C_nb, f_b, omega_ib_b)
        G = error_model.noise_input_matrix(C_nb, self._layout)
        Phi = error_model.transition_matrix(F, dt_s, second_order)
        # The increment variance is added to Q = G Qc G^T dt before the discretization (§8): as
        # a white input of density var / dt over the step, Qd = (Phi Q Phi^T + Q) / 2 being
        # linear in Q
        Qc_increment = np.diag([var_att] * 3 + [var_vel] * 3) / dt_s
        Qd = (error_model.discrete_noise(Phi, G, self._Qc, dt_s)
              + error_model.discrete_noise(Phi, self._increment_input, Qc_increment, dt_s))
        self._P = error_model.propagate_covariance(self._P, Phi, Qd)
        return Phi

    def _end_interval(self) -> None:
        """§8c, before a GNSS fix and at the end of the push_imu that ends an interval: the
        covariance propagation, then the magnetometer mean."""
        self._propagate_interval()
        self._fuse_mag_mean()

    def _propagate_interval(self) -> None:
        """§8c: P from t_P to the state time t when T = t - t_P > tol, with F and G at the
        current state, the interval's mean rates omega_ib_b = S_dtheta / T, f_b = S_dvel / T,
        Phi of second order whatever second_order_phi says, and S_var_att, S_var_vel added to
        Q; then t_P = t and the increment sums are zeroed. omega_ib_b of the navigator (the GNSS
        velocity lever arm's) stays the last step's."""
        T_s = self._t_s - self._t_P_s
        if not T_s > self.params.time_tolerance_s:
            return
        sums = self._increment_sums
        self._propagate_covariance(T_s, sums.dvel_b_m_s / T_s, sums.dtheta_b_rad / T_s,
                                   sums.var_att_rad2, sums.var_vel_m2_s2, second_order=True)
        self._t_P_s = self._t_s
        self._increment_sums = _IncrementSums()

    def _fuse_mag_mean(self) -> None:
        """§8c: the samples since the last mean (when there are any, n_m > 0) as one sample at
        the state time, m_b = C_nb^T S_mn / n_m + bm_hat, m_n = S_model / n_m (C_nb, bm_hat now),
        white noise mag_white_T / sqrt(n_m), applied as any sample (§5a); the sums are zeroed."""
        sums = self._mag_sums
        n_m = sums.count
        if n_m == 0:
            return
        self._mag_sums = _MagSums()
        mean = _MagSample(self._state.C_nb.T @ sums.used_n_T / n_m + self._bm_hat_T,
                          sums.model_n_T / n_m, self.params.mag_white_T / np.sqrt(n_m))
        self._apply_mag(self._t_s, mean)

    def _apply(self, t_s: float, measurement) -> None:
        """Apply a measurement at the current state time (§8): GNSS position then velocity,
        or the magnetometer (§5a). With a covariance interval (§8c) a fix comes after the
        interval's end (P and the magnetometer mean brought to it), and a magnetometer sample
        waits in the sums for the mean once the attitude is known to 1 deg (before: after the
        interval's end, alone)."""
        p, L = self.params, self._layout
        interval = self._covariance_interval_s > 0.0
        if isinstance(measurement, _GnssFix):
            if interval:
                self._end_interval()   # §8c (1)
            z, H, R = measurements.gnss_position(self._state, self._lever_b, measurement.lat_rad,
                                                 measurement.lon_rad, measurement.height_m,
                                                 measurement.std_pos_ned_m, L)
            has_velocity = bool(np.all(np.isfinite(measurement.v_n)))
            self._gnss_update(t_s, KIND_GNSS_POSITION, z, H, R, p.gnss_pos_nis_gate,
                              unchecked_motion=not has_velocity)
            if has_velocity:
                z, H, R = measurements.gnss_velocity(self._state, self._lever_b, self._omega_ib_b,
                                                     measurement.v_n, measurement.std_vel_ned_m_s,
                                                     L)
                self._gnss_update(t_s, KIND_GNSS_VELOCITY, z, H, R, p.gnss_vel_nis_gate)
            self._check_health(whole_P=True)
            self._P, repaired = repair_covariance(self._P)
            self._covariance_repairs += int(repaired)
        elif interval and np.max(np.diag(self._P)[ATT]) <= MEAN_MAX_ATTITUDE_VAR_RAD2:
            # §8c: with C_nb and bm_hat now; no record
            self._mag_sums.add(self._state.C_nb @ (measurement.m_b_T - self._bm_hat_T),
                               measurement.m_n_T)
        else:
            if interval:
                self._end_interval()   # §8c: the attitude not known to 1 deg, the sample alone
            self._apply_mag(t_s, measurement)

    def _check_health(self, whole_P: bool) -> None:
        s = self._state
        nav = np.concatenate(([s.lat_rad, s.lon_rad, s.height_m], s.v_n, s.q_nb))
        check_finite(self._t_s, nav, self._P, whole_P)

    def _apply_mag(self, t_s: float, sample: _MagSample) -> None:
        """§5a for one sample: step 0 (learning the hard iron: the sphere fit); else the checks,
        the vector block's nis, the mode, the block of the sample's mode, and in heading mode
        with a magnetometer block the field-strength block after it (step 6). sigma_mag of
        §5 and §5a is the sample's own white noise (§8c: a mean's is mag_white_T / sqrt(n_m))."""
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
        # §5b: H's attitude-dependent columns at the anchored attitude
        C_nb_jacobian = dcm_from_quat(self._follow_mag_anchor())
        vector_block = measurements.magnetometer_vector(self._state, m_used_b_T, m_n_hat_T,
                                                        sample.sigma_T, L, C_nb_jacobian)
        if p.mag_fusion == MAG_FUSION_AUTO and failed_check is None:
            _, nis_vector = kalman.innovation_statistics(self._P, *vector_block)
            self._mag_mode = magnetometer.next_mode(self._mag_mode, p, t_s, nis_vector)
        # §5a.5: the block of the sample's mode
        if self._mag_mode.mode == magnetometer.MODE_VECTOR:
            self._mag_block(t_s, KIND_MAG, *vector_block, p.mag_nis_gate, failed_check)
            return
        z, H, R = measurements.magnetometer_heading(self._state, m_used_b_T, m_n_hat_T,
                                                    sample.sigma_T, p.field_error_sigma_T, L,
                                                    C_nb_jacobian)
        self._mag_block(t_s, KIND_MAG_HEADING, z, H, R, p.mag_heading_nis_gate, failed_check,
                        HEADING_ZERO_GAIN_ROWS if self._heading_holds_tilt else ())
        if self._has_mag_block:
            # step 6: the field-strength block at the estimates and the P after the heading
            # block (whatever became of it), with the status of checks 1 and 2, else the heading
            # chi-square gate
            z, H, R = measurements.magnetometer_field_strength(sample.m_b_T - self._bm_hat_T,
                                                               sample.m_n_T + self._en_hat_T,
                                                               sample.sigma_T, L, self._P)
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
        z, H, R = measurements.magnetometer_field_strength(m_used_b_T, m_n_hat_T, sample.sigma_T,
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
                self._hard_iron_fit, sample.m_b_T, F_T, sample.sigma_T)
            if entered:
                bm_hat_T, P_mb = magnetometer.hard_iron_fit_solution(self._hard_iron_fit)
                if self._nodes is not None:
                    # §10: the feedback that would have made the same change
                    x = np.zeros(L.n)
                    x[mb] = bm_hat_T - self._bm_hat_T
                    self._nodes.add_correction(x)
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

    def _gnss_update(self, t_s: float, kind: int, z: np.ndarray, H: np.ndarray, R: np.ndarray,
                     nis_gate: float, unchecked_motion: bool = False) -> None:
        """One GNSS block (§8a): within its chi-square gate the Kalman block of §6 with feedback
        (§7), and the block's run of rejections is emptied; beyond it the run starts at this fix
        if empty, and once the run has lasted gnss_reset_after_s (> 0, to within tol) the block
        resets its states to the fix (status 4) instead of being rejected (status 0, nothing
        changes). unchecked_motion: the position block of a fix without velocity, whose reset
        also widens the velocity and the accelerometer bias that moved the position (§8a)."""
        p = self.params
        since_s = self._gnss_since_s
        result = kalman.update_block(self._P, z, H, R, nis_gate)
        if result.accepted:
            self._record(t_s, kind, STATUS_USED, z, result.S_diag, result.nis)
            self._P = result.P
            self._feedback(result.x)
            since_s[kind] = np.nan
            return
        if np.isnan(since_s[kind]):
            since_s[kind] = t_s
            self._gnss_first_z[kind] = z.copy()
        reset_after_s = p.gnss_reset_after_s
        if not (reset_after_s > 0.0 and t_s - since_s[kind] >= reset_after_s - p.time_tolerance_s):
            self._record(t_s, kind, STATUS_GATED, z, result.S_diag, result.nis)
            return
        # §8a reset: x = 0 but x[b..b+2] = z; rows and columns b..b+2 of P zeroed, then its block
        # the fix's own covariance R (§5); the feedback of §7 with x (the smoother's dx, §10),
        # and the smoother's backward pass restarts before this node (§10 Resets)
        self._record(t_s, kind, STATUS_RESET, z, result.S_diag, result.nis)
        b = GNSS_RESET_BLOCKS[kind]
        x = np.zeros(self._layout.n)
        x[b] = z
        P = self._P.copy()
        P[b, :] = 0.0
        P[:, b] = 0.0
        P[b, b] = R
        if unchecked_motion:
            # §8a: the velocity and accelerometer bias that moved the position by dz (the
            # innovation's growth over the run of rejections) in T, as a constant acceleration
            # error would: P_vv += diag((2 dz / T)^2), P_ba += C_bn diag((2 dz / T^2)^2) C_nb
            run_s = max(t_s - since_s[kind], reset_after_s)
            dz = z - self._gnss_first_z[kind]
            C_nb = self._state.C_nb
            P[VEL, VEL] += np.diag((2.0 * dz / run_s) ** 2)
            P[ACCEL_BIAS, ACCEL_BIAS] += C_nb.T @ np.diag((2.0 * dz / run_s ** 2) ** 2) @ C_nb
        self._P = P
        self._feedback(x)
        if self._nodes is not None:
            self._nodes.mark_reset()
        since_s[kind] = np.nan

    def _feedback(self, x: np.ndarray) -> None:
        """Correct the INS and the estimates with x (§7, `feedback`); x is then implicitly
        reset. With the smoother's nodes, x adds to the current node's dx (§10)."""
        self._state, estimates = feedback(self._state, self._estimate_vector(), x)
        self._set_estimate_vector(estimates)
        if self._nodes is not None:
            self._nodes.add_correction(x)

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

