"""Magnetometer fusion: the learning of the hard iron, the checks of a sample, the auto mode and
the status (docs/algorithm.md §5a).

    learned:    (layouts with kMagBias only) sh = sqrt(largest eigenvalue of the north-east 2x2
                block of C_nb P[kMagBias] C_nb^T) <= mag_learned_fraction sqrt(m_N^2 + m_E^2)
                of m_n_hat, on the P and C_nb before the sample (step 0, learning_hard_iron)
    learning:   until then the hard iron is learned by a linear least-squares sphere fit of the
                raw samples, |m_b - b|^2 = F^2, F = |m_n_hat|: y = a . theta,
                y = m . m - F^2, a = [2 m, -1], theta = [b, c], in units of F0 (F at the
                start of the phase); information L (4x4) and vector eta (4) started from the
                block's estimate and covariance when a phase begins (HardIronFit). The samples
                that pass check 1 are gathered in bins of one direction (HardIronBin): a bin
                starts with a sample and takes the samples whose direction is within
                max(2 deg, 8 sigma_mag / |m_b|) (hard_iron_bin_radius_rad, m_b the sample at
                hand) of its first sample's, the angle as atan2(|u x v|, u . v); the first
                sample beyond closes it and starts the next (gather_in_hard_iron_fit). A closed
                bin of n samples enters as one (add_bin_to_hard_iron_fit): m = mean(m_b),
                F = mean(F), vy = 4 (sigma^2 / n) |m|^2 + 6 (sigma^2 / n)^2; its entry sets
                bm_hat and P[kMagBias] (cross-covariances zero). The open bin at the end of a
                phase never enters; a phase's start clears it. Every
                learning sample leaves the field-strength record (kind 4, status 2 or 1, no
                chi-square gate); the mode and a_nis are left alone and t_prev becomes the
                sample's time (learning_sample)
    magnitude:  d = |m_used| - |m_n_hat|, sd^2 = a P a^T with a[kMagBias] = m_used^T / |m_used|,
                a[kFieldError] = m_n_hat^T / |m_n_hat| (zero elsewhere, and for absent blocks);
                passes if |d| <= gate_fraction |m_n_hat| + 3 sd
    dip:        dip(v) = atan2(v_D, sqrt(v_N^2 + v_E^2)); passes if
                |dip(C_nb m_used) - dip(m_n_hat)| <= mag_dip_gate_rad (no check when the gate is 0)
    auto mode:  over the samples that pass both checks, a_nis += alpha (c - a_nis),
                c = nis_vector / 3 (clipped to mag_nis_gate / 3 when that gate is on),
                alpha = min(1, (t - t_prev) / mag_auto_window_s); then vector -> heading when
                a_nis > 3, heading -> vector when a_nis < 1.5
    status:     2 magnitude check failed, else 3 dip check failed, else the chi-square gate of the
                block: 0 rejected, 1 used (learning: 2, else 1)
    blocks:     learning: the field-strength record (kind 4); else vector (kind 2) or heading
                (kind 3) by the mode, and in heading mode with a magnetometer block the
                field-strength block after the heading one (kind 4, step 6)
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..params import (MAG_FUSION_AUTO, MAG_FUSION_HEADING, MAG_FUSION_VECTOR, STATUS_GATED_DIP,
                      STATUS_GATED_MAGNITUDE)
from .layout import Layout

MODE_VECTOR, MODE_HEADING = MAG_FUSION_VECTOR, MAG_FUSION_HEADING   # the mode of a sample (§5a)

# §5a.4 hysteresis of the auto mode, on a_nis (nis per degree of freedom)
A_NIS_START = 1.0
A_NIS_TO_HEADING = 3.0     # vector -> heading when a_nis > this
A_NIS_TO_VECTOR = 1.5      # heading -> vector when a_nis < this
VECTOR_DOF = 3


# §5a step 0: a bin of the sphere fit takes the samples whose direction is within
# max(HARD_IRON_BIN_MIN_RADIUS_RAD, HARD_IRON_BIN_NOISE_RADIUS sigma_mag / |m_b|) of its first
# sample's (hard_iron_bin_radius_rad, m_b the sample at hand)
HARD_IRON_BIN_MIN_RADIUS_RAD = float(np.radians(2.0))
HARD_IRON_BIN_NOISE_RADIUS = 8.0


def horizontal_strength_T(m_n_hat_T: np.ndarray) -> float:
    """sqrt(m_N^2 + m_E^2) of the filter's field (§5a step 0)."""
    return float(np.sqrt(m_n_hat_T[0] ** 2 + m_n_hat_T[1] ** 2))


def horizontal_hard_iron_sigma_T(P: np.ndarray, C_nb: np.ndarray, layout: Layout) -> float:
    """sh = sqrt(largest eigenvalue of the north-east 2x2 block of C_nb P[kMagBias] C_nb^T)
    (§5a step 0): the hard iron's 1-sigma in the horizontal plane, along its worst direction.
    The layout must have kMagBias. The 2x2 eigenvalue in closed form,
    (p + q) / 2 + hypot((p - q) / 2, r) for [[p, r], [r, q]] (exact for a diagonal block)."""
    mb = layout["mag_bias"]
    P_n = C_nb @ P[mb, mb] @ C_nb.T
    p, q, r = P_n[0, 0], P_n[1, 1], 0.5 * (P_n[0, 1] + P_n[1, 0])
    lam = 0.5 * (p + q) + np.hypot(0.5 * (p - q), r)
    return float(np.sqrt(max(lam, 0.0)))


def learning_hard_iron(P: np.ndarray, C_nb: np.ndarray, m_n_hat_T: np.ndarray, layout: Layout,
                       learned_fraction: float) -> bool:
    """§5a step 0: True while the hard iron is not learned, i.e. the layout has kMagBias and
    sh > mag_learned_fraction * sqrt(m_N^2 + m_E^2) of m_n_hat (horizontal_hard_iron_sigma_T;
    on the P and C_nb before the sample). Always False without kMagBias. Evaluated afresh for
    every sample."""
    if not layout.has("mag_bias"):
        return False
    return not (horizontal_hard_iron_sigma_T(P, C_nb, layout)
                <= learned_fraction * horizontal_strength_T(m_n_hat_T))


@dataclass(frozen=True)
class HardIronBin:
    """The open bin of the sphere fit (§5a step 0, §8): the direction m_b / |m_b| of its first
    sample, the sums of the raw samples m_b (T) and of their strengths F = |m_n_hat| (T), and
    its count n (>= 1)."""
    first_direction_b: np.ndarray
    sum_m_b_T: np.ndarray
    sum_F_T: float
    count: int

    @property
    def mean_m_b_T(self) -> np.ndarray:
        """m = mean(m_b) = the sum over n."""
        return self.sum_m_b_T / self.count

    @property
    def mean_F_T(self) -> float:
        """F = mean(F) = the sum over n."""
        return self.sum_F_T / self.count


@dataclass(frozen=True)
class HardIronFit:
    """The sphere fit of a learning phase (§5a step 0, §8), in units of F0:
    theta = [b / F0, c / F0^2], L (4x4) its information, eta (4) = L theta;
    open_bin: the bin being gathered (None: none yet in this phase)."""
    F0_T: float
    L: np.ndarray
    eta: np.ndarray
    open_bin: HardIronBin | None = None


def start_hard_iron_fit(bm_hat_T: np.ndarray, P_mb: np.ndarray, F0_T: float) -> HardIronFit:
    """§5a step 0, the start of a learning phase, from the block's estimate and covariance:
    L = blkdiag((P_mb / F0^2)^-1, 1 / sc^2), eta = L [bm_hat / F0, |bm_hat / F0|^2],
    sc = 2 (|bm_hat| + 3 sqrt(max diag P_mb)) / F0; no open bin."""
    F0 = float(F0_T)
    b0 = np.asarray(bm_hat_T, dtype=float) / F0
    P_mb = np.asarray(P_mb, dtype=float)
    sc = 2.0 * (np.linalg.norm(bm_hat_T) + 3.0 * np.sqrt(np.max(np.diag(P_mb)))) / F0
    L = np.zeros((4, 4))
    L[:3, :3] = np.linalg.inv(P_mb / F0**2)
    L[:3, :3] = 0.5 * (L[:3, :3] + L[:3, :3].T)
    L[3, 3] = 1.0 / sc**2
    eta = L @ np.r_[b0, b0 @ b0]
    return HardIronFit(F0, L, eta, None)


def direction_angle_rad(u: np.ndarray, v: np.ndarray) -> float:
    """The angle between two directions, atan2(|u x v|, u . v) (accurate near 0)."""
    return float(np.arctan2(np.linalg.norm(np.cross(u, v)), float(u @ v)))


def hard_iron_bin_radius_rad(m_b_T: np.ndarray, sigma_T: float) -> float:
    """§5a step 0: a bin takes a sample whose direction is within max(2 deg, 8 sigma_mag / |m_b|)
    of its first sample's, m_b the raw sample at hand and sigma_mag its white noise (mag_white_T,
    or mag_white_T / sqrt(n_m) for a magnetometer mean, §8c). (Two samples of one direction
    differ by about sqrt(2) sigma_mag / |m_b| rad per axis: at 8 sigma_mag / |m_b| a bin closes
    by noise alone with a chance of about 1e-7 a sample.)"""
    return max(HARD_IRON_BIN_MIN_RADIUS_RAD,
               HARD_IRON_BIN_NOISE_RADIUS * float(sigma_T)
               / float(np.linalg.norm(np.asarray(m_b_T, dtype=float))))


def in_hard_iron_bin(bin_: HardIronBin, m_b_T: np.ndarray, sigma_T: float) -> bool:
    """§5a step 0: True when the direction of the raw sample m_b is within
    max(2 deg, 8 sigma_mag / |m_b|) (hard_iron_bin_radius_rad) of the bin's first sample's,
    the angle as atan2(|u x v|, u . v); at the radius exactly it is within."""
    m_b = np.asarray(m_b_T, dtype=float)
    u = m_b / np.linalg.norm(m_b)
    return direction_angle_rad(u, bin_.first_direction_b) <= hard_iron_bin_radius_rad(m_b,
                                                                                       sigma_T)


def new_hard_iron_bin(m_b_T: np.ndarray, F_T: float) -> HardIronBin:
    """A bin started by the raw sample m_b with its strength F."""
    m_b = np.asarray(m_b_T, dtype=float).copy()
    return HardIronBin(m_b / np.linalg.norm(m_b), m_b, float(F_T), 1)


def add_to_hard_iron_bin(bin_: HardIronBin, m_b_T: np.ndarray, F_T: float) -> HardIronBin:
    """A sample taken by the bin: its m_b and F added to the sums, the count one more; the
    first direction stays."""
    return HardIronBin(bin_.first_direction_b, bin_.sum_m_b_T + np.asarray(m_b_T, dtype=float),
                       bin_.sum_F_T + float(F_T), bin_.count + 1)


def add_bin_to_hard_iron_fit(fit: HardIronFit, bin_: HardIronBin,
                             sigma_T: float) -> HardIronFit:
    """§5a step 0, a closed bin of n samples entering as one: with m = mean(m_b),
    F = mean(F), in units of F0: y = (m . m - F^2) / F0^2, a = [2 m / F0, -1],
    vy = 4 (s^2 / n) |m / F0|^2 + 6 (s^2 / n)^2 with s = sigma_mag / F0;
    L += a a^T / vy, eta += a y / vy. The fit's open bin is left as it was."""
    F0 = fit.F0_T
    m_F0 = bin_.mean_m_b_T / F0
    y = m_F0 @ m_F0 - (bin_.mean_F_T / F0) ** 2
    a = np.r_[2.0 * m_F0, -1.0]
    s2_n = (sigma_T / F0) ** 2 / bin_.count
    vy = 4.0 * s2_n * (m_F0 @ m_F0) + 6.0 * s2_n**2
    return replace(fit, L=fit.L + np.outer(a, a) / vy, eta=fit.eta + a * (y / vy))


def gather_in_hard_iron_fit(fit: HardIronFit, m_b_T: np.ndarray, F_T: float,
                            sigma_T: float) -> tuple[HardIronFit, bool]:
    """§5a step 0, a learning sample that passed check 1 (raw m_b, F = |m_n_hat|): with no open
    bin it starts one; within the open bin's radius (in_hard_iron_bin) the bin takes it; beyond
    it the open bin closes and enters the fit (add_bin_to_hard_iron_fit) and the sample starts
    the next. sigma_T is the sample's white noise (§8c: that of a mean), for its radius and for
    the vy of the bin it closes. Returns the fit and whether a bin entered (the hard-iron block
    is then to be set from the fit, hard_iron_fit_solution)."""
    bin_ = fit.open_bin
    if bin_ is None:
        return replace(fit, open_bin=new_hard_iron_bin(m_b_T, F_T)), False
    if in_hard_iron_bin(bin_, m_b_T, sigma_T):
        return replace(fit, open_bin=add_to_hard_iron_bin(bin_, m_b_T, F_T)), False
    fit = add_bin_to_hard_iron_fit(fit, bin_, sigma_T)
    return replace(fit, open_bin=new_hard_iron_bin(m_b_T, F_T)), True


def hard_iron_fit_solution(fit: HardIronFit) -> tuple[np.ndarray, np.ndarray]:
    """theta = L^-1 eta: (bm_hat = F0 theta[0:3], P_mb = F0^2 (L^-1)[0:3, 0:3]) (§5a step 0)."""
    L_inv = np.linalg.inv(fit.L)
    L_inv = 0.5 * (L_inv + L_inv.T)
    theta = np.linalg.solve(fit.L, fit.eta)
    return fit.F0_T * theta[:3], fit.F0_T**2 * L_inv[:3, :3]


@dataclass(frozen=True)
class MagnitudeCheck:
    passes: bool
    d_T: float       # |m_used| - |m_n_hat|
    sd_T: float      # its 1-sigma from P (0 without the magnetometer blocks)


def magnitude_check(m_used_b_T: np.ndarray, m_n_hat_T: np.ndarray, P: np.ndarray,
                    layout: Layout, gate_fraction: float) -> MagnitudeCheck:
    """§5a.1 on the compensated sample against the filter's field, with the 1-sigma of d from
    the uncertainty of the magnetometer blocks present."""
    norm_used = np.linalg.norm(m_used_b_T)
    norm_n = np.linalg.norm(m_n_hat_T)
    d = norm_used - norm_n
    sd = 0.0
    if layout.has("mag_bias") or layout.has("field_error"):
        a = np.zeros(layout.n)
        if layout.has("mag_bias"):
            a[layout["mag_bias"]] = m_used_b_T / norm_used
        if layout.has("field_error"):
            a[layout["field_error"]] = m_n_hat_T / norm_n
        sd = float(np.sqrt(a @ P @ a))
    return MagnitudeCheck(bool(abs(d) <= gate_fraction * norm_n + 3.0 * sd), float(d), sd)


def dip_rad(v_n: np.ndarray) -> float:
    """Inclination of a NED vector, positive down (§5a.2)."""
    return float(np.arctan2(v_n[2], np.hypot(v_n[0], v_n[1])))


def dip_check(u_n_T: np.ndarray, m_n_hat_T: np.ndarray, dip_gate_rad: float) -> bool:
    """§5a.2: u = C_nb m_used against m_n_hat; always passes when the gate is 0 (off)."""
    if dip_gate_rad <= 0.0:
        return True
    return bool(abs(dip_rad(u_n_T) - dip_rad(m_n_hat_T)) <= dip_gate_rad)


@dataclass(frozen=True)
class ModeState:
    """The magnetometer mode, the running mean a_nis and the time of its last update
    (§5a.4, §8)."""
    mode: int
    a_nis: float
    t_prev_s: float


def initial_mode(params, t0_s: float) -> ModeState:
    """§5a.4 start: a_nis = 1, t_prev = the time of the initial state; vector in auto mode,
    otherwise the fixed mode of mag_fusion."""
    if params.mag_fusion not in (MAG_FUSION_VECTOR, MAG_FUSION_HEADING, MAG_FUSION_AUTO):
        raise ValueError(f"mag_fusion = {params.mag_fusion!r}: 0 (vector), 1 (heading) or 2 (auto)")
    mode = MODE_VECTOR if params.mag_fusion == MAG_FUSION_AUTO else int(params.mag_fusion)
    return ModeState(mode=mode, a_nis=A_NIS_START, t_prev_s=float(t0_s))


def next_mode(state: ModeState, params, t_s: float, nis_vector: float) -> ModeState:
    """§5a.4 for a sample at t_s that passed checks 1 and 2, with the vector block's nis:
    update a_nis, then switch with hysteresis. Fixed modes (mag_fusion 0 or 1) do not change."""
    if params.mag_fusion != MAG_FUSION_AUTO:
        return state
    c = nis_vector / VECTOR_DOF
    if params.mag_nis_gate > 0.0:
        c = min(c, params.mag_nis_gate / VECTOR_DOF)
    window_s = params.mag_auto_window_s
    # min(1, dt / window); a window of 0 (or less) reads as alpha = 1: a_nis is the last c
    alpha = min(1.0, (t_s - state.t_prev_s) / window_s) if window_s > 0.0 else 1.0
    a_nis = state.a_nis + alpha * (c - state.a_nis)
    mode = state.mode
    if mode == MODE_VECTOR and a_nis > A_NIS_TO_HEADING:
        mode = MODE_HEADING
    elif mode == MODE_HEADING and a_nis < A_NIS_TO_VECTOR:
        mode = MODE_VECTOR
    return replace(state, mode=mode, a_nis=float(a_nis), t_prev_s=float(t_s))


def learning_sample(state: ModeState, params, t_s: float) -> ModeState:
    """§5a step 0 for a sample at t_s fused while the hard iron is being learned: the auto
    mode's a_nis and mode stay as they are and t_prev becomes the sample's time, so that the
    first 3-axis sample after the learning gets an ordinary alpha (the gap since the previous
    sample, not since the initial state). Whatever the sample's status (the note puts no
    condition on it: step 0 has no step 4). Fixed modes (mag_fusion 0 or 1) keep no auto
    state that matters and do not change, as in next_mode."""
    if params.mag_fusion != MAG_FUSION_AUTO:
        return state
    return replace(state, t_prev_s=float(t_s))


def check_status(magnitude_passes: bool, dip_passes: bool = True) -> int | None:
    """§5a.5: 2 when the magnitude check failed, else 3 when the dip check failed; None when
    both passed, and the chi-square gate of the block (§6) then gives 0 or 1. While the hard
    iron is being learned (step 0) only check 1 applies and there is no chi-square gate: the
    navigator records 2, or 1 for None."""
    if not magnitude_passes:
        return STATUS_GATED_MAGNITUDE
    if not dip_passes:
        return STATUS_GATED_DIP
    return None
