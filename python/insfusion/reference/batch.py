"""The batch driver over whole arrays (docs/algorithm.md §8, §9) and the fixed-interval
smoother's batch run (§10): the filter's rows and records, then, when asked, the backward pass
(smoother.py) over the nodes the navigator kept, applied to the stored states with the filter's
own feedback (navigator.feedback).
"""
from __future__ import annotations

import numpy as np

from ..params import INNOVATION_COLUMNS, KIND_MAG_HEADING, NAV_COLUMNS, STATUS_USED, FilterParams, InitialState
from . import smoother
from .error_model import ACCEL_BIAS, ATT, GYRO_BIAS, POS, VEL
from .layout import N_BASE_STATES
from .navigator import Navigator, SmootherNodes, feedback
from .rotation import euler_from_dcm


def run_batch(params: FilterParams, init: InitialState, imu: np.ndarray, gnss: np.ndarray,
              mag: np.ndarray, imu_increment_var: np.ndarray | None = None,
              smooth: bool = False) -> dict:
    """Run whole arrays (§8, §9): imu (N, 7), gnss (M, 13), mag (K, 7); gnss or mag may have
    0 rows; imu_increment_var (N, 2) [var_att (rad^2), var_vel ((m/s)^2)] or None (zeros).
    Returns nav (N, 10), std (N, n), cov_blocks (N, 3, 3, 3: position, velocity, attitude),
    bias (N, 6: bg_hat, ba_hat), extra (N, n - 15: the estimates of the optional blocks in
    layout order, bm_hat, en_hat, sg_hat, sa_hat, those present) and innovations (R, 10):
    at most 2 n_gnss + 2 n_mag records (§8; here a list, no fixed capacity).
    smooth: also the fixed-interval smoother (§10), out["smoothed"] with the keys nav, std,
    cov_blocks, bias, extra of the same shapes and meaning: row k is the smoothed state of the
    node current when row k is written (a row whose IMU step was too short to propagate shares
    the node of the row before), its time column the time of IMU sample k; and
    heading_hold_released (bool): True when the filter used a heading-only update (a kind 3
    record with status 1) with its gain held off roll and pitch, and the smoothed rows are then
    those of a forward pass of their own with the hold released (§10 "Heading-only updates").
    The filter's keys are the same with or without smooth. The smoother needs P at every step:
    smooth with params.covariance_interval_s > 0 is a ValueError (§8c, from the Navigator).
    Without smooth and with that interval, std and cov_blocks of row k are those of the last
    covariance propagation or update, at most covariance_interval_s old (§8c)."""
    imu = np.asarray(imu, dtype=float).reshape(-1, 7)
    gnss = np.asarray(gnss, dtype=float).reshape(-1, 13)
    mag = np.asarray(mag, dtype=float).reshape(-1, 7)
    increment_var = _increment_var(imu_increment_var, imu.shape[0])
    nav, out, node_of_row = _forward_pass(params, init, imu, gnss, mag, increment_var,
                                          record_nodes=smooth, heading_holds_tilt=True)
    if smooth:
        released = used_held_heading_update(out["innovations"])
        if released:
            # §10: the smoother's own forward pass, the heading gain not held; its filtered rows
            # are not output (the filter's are those of the pass above)
            del nav
            nav, _, node_of_row = _forward_pass(params, init, imu, gnss, mag, increment_var,
                                                record_nodes=True, heading_holds_tilt=False)
        out["smoothed"] = _smoothed_rows(nav.smoother_nodes(), node_of_row, imu[:, 0].copy())
        out["smoothed"]["heading_hold_released"] = released
    return out


def used_held_heading_update(records: np.ndarray) -> bool:
    """§10 "Heading-only updates": whether the filter's records (§8, (R, 10)) hold a heading-only
    update that was used (kind 3, status 1); the filter's heading gain is always held (§5)."""
    records = np.asarray(records, dtype=float).reshape(-1, len(INNOVATION_COLUMNS))
    return bool(np.any((records[:, 1] == KIND_MAG_HEADING) & (records[:, 2] == STATUS_USED)))


def _forward_pass(params: FilterParams, init: InitialState, imu: np.ndarray, gnss: np.ndarray,
                  mag: np.ndarray, increment_var: np.ndarray, record_nodes: bool,
                  heading_holds_tilt: bool) -> tuple[Navigator, dict, np.ndarray]:
    """The batch driver of §8 over whole arrays: the navigator at the end, the output rows and
    records (run_batch's keys), and the smoother node current at each row (§10 Rows; zeros
    without record_nodes)."""
    n = imu.shape[0]
    tol = params.time_tolerance_s
    nav = Navigator(params, init, t0_s=imu[0, 0], record_nodes=record_nodes,
                    heading_holds_tilt=heading_holds_tilt)
    node_of_row = np.zeros(n, dtype=int)   # §10 Rows: the node current when row k is written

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
        if record_nodes:
            # a step too short to propagate (§8) opens no node: the row shares the node of
            # the row before
            node_of_row[k] = nav.node_index

    # sample 0 sets t_0 and the initial state; measurements within tol of t_0 apply to it
    push_due(imu[0, 0] + tol)
    store(0)
    for k in range(1, n):
        t_k = imu[k, 0]
        push_due(t_k + tol)
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7], *increment_var[k])
        store(k)

    out = {"nav": out_nav, "std": out_std, "cov_blocks": out_cov, "bias": out_bias,
           "extra": out_extra, "innovations": nav.records, "covariance_repairs": nav.covariance_repairs}
    return nav, out, node_of_row


def _smoothed_rows(nodes: SmootherNodes, node_of_row: np.ndarray, t_row_s: np.ndarray) -> dict:
    """§10: the backward pass over the nodes (restarted before every GNSS reset, §10 Resets),
    and the batch rows of the smoothed states (node state with the feedback of §7 applied with
    x = dxs, covariance Ps) in the columns of §8; row k is node node_of_row[k] (rows of one node
    share its state), at the time t_row_s[k] (IMU sample k's)."""
    dxs, Ps = smoother.rts_backward(nodes.P_plus, nodes.Phi, nodes.P_minus, nodes.dx,
                                    nodes.reset)
    n_rows, n = len(node_of_row), Ps.shape[1]
    k0 = GYRO_BIAS.start
    out = {"nav": np.empty((n_rows, len(NAV_COLUMNS))), "std": np.empty((n_rows, n)),
           "cov_blocks": np.empty((n_rows, 3, 3, 3)), "bias": np.empty((n_rows, 6)),
           "extra": np.empty((n_rows, n - N_BASE_STATES))}
    for j in np.unique(node_of_row):
        rows = node_of_row == j
        s, estimates = feedback(nodes.nav[j], nodes.estimates[j], dxs[j])
        P = Ps[j]
        out["nav"][rows] = np.concatenate(([0.0, s.lat_rad, s.lon_rad, s.height_m], s.v_n,
                                           euler_from_dcm(s.C_nb)))
        out["std"][rows] = np.sqrt(np.diag(P))
        out["cov_blocks"][rows] = np.stack([P[POS, POS], P[VEL, VEL], P[ATT, ATT]])
        out["bias"][rows] = estimates[GYRO_BIAS.start - k0:ACCEL_BIAS.stop - k0]
        out["extra"][rows] = estimates[N_BASE_STATES - k0:]
    out["nav"][:, 0] = t_row_s
    return out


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
