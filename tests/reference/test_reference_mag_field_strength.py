"""The field-strength magnetometer block in the navigator (docs/algorithm.md §5a steps 0 and 6,
§8): learning the hard iron, heading mode with magnetometer blocks, stale samples.

(b) step 0: with kMagBias and a hard iron not yet learned (its horizontal 1-sigma, the largest
    eigenvalue of the north-east block of C_nb P_mb C_nb^T, above mag_learned_fraction times
    the horizontal field; a large vertical uncertainty alone does not keep it learning), the
    hard iron is learned by the linear sphere fit: a sample that passes check 1 enters when it
    is the phase's first or more than max(2 deg, 8 sigma_mag / |m_b|) in direction from the
    last that entered, and bm_hat and P[kMagBias] are then those of a batch weighted least
    squares of the prior and the entered samples, written out here in microtesla (to 1e-9),
    the block's cross-covariances zero; the spacing boundary, where 8 sigma_mag / |m_b| is above
    2 deg and where it is below; at rest only the first sample enters (at 0.2 uT and at the
    scenarios' 0.4 uT of noise, seeds 0-19); a new phase
    restarts the fit; every learning sample leaves the field-strength record (kind 4) on the
    estimates before it, status 2 or 1, no chi-square gate; nothing else moves (the attitude
    not at all); the mode and a_nis are left alone and t_prev becomes the sample's time, so
    that the first 3-axis sample after the learning gets the ordinary alpha; the switch to the
    vector block happens at exactly the first sample that meets the rule; layouts without
    kMagBias never learn so;
(c) heading mode with a magnetometer block: two records per sample, the heading block (kind 3)
    and then the field-strength block (kind 4) built at the estimates and the P after the
    heading update,
    with the status of checks 1 and 2 or else the heading chi-square gate; one record without
    magnetometer blocks;
(d) a vehicle turning in yaw at 10 deg/s on level ground, GNSS position and velocity at 1 Hz, a
    5 uT hard iron, a 10 uT prior: up to the switch the INS is that of the run without the
    magnetometer; the hard iron is within 3 sigma at the end of the learning phase, and the
    hard iron and the yaw at every row after it;
(e) a stale sample is recorded with the kind of the block it would be fused as now.
The expectations are built from the documented operations (the §5 models, the sphere fit of
§5a step 0 as one batch least squares, the Joseph update of §6.2, the feedback of §7), not from
the navigator's code.
"""
import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from insfusion.params import (KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG, KIND_MAG_HEADING,
                              KIND_MAG_MAGNITUDE, MAG_FUSION_AUTO, MAG_FUSION_HEADING,
                              MAG_FUSION_VECTOR, STATUS_GATED, STATUS_GATED_DIP,
                              STATUS_GATED_MAGNITUDE, STATUS_STALE, STATUS_USED, FilterParams,
                              InitialState)
from insfusion.reference import Navigator, earth, magnetometer, measurements, run_batch
from insfusion.reference.error_model import ACCEL_BIAS, ATT, GYRO_BIAS, K_ATT, POS, VEL
import turning_truth as truth
from insfusion.reference.layout import ALL_LAYOUTS, Layout
from insfusion.reference.mechanization import NavState
from insfusion.reference.rotation import (dcm_from_euler, quat_from_dcm, quat_from_rotvec,
                                          quat_multiply, quat_normalize, skew)
from turning_truth import H, IMU_DT, LAT, LON, M_N_MODEL, T0, dip_rotation, layout_id

# ---- truth: level ground, turning in yaw at 10 deg/s, at rest on the rotating Earth -----------
YAW_RATE = np.radians(10.0)
SIGMA_MAG_T = 0.4e-6
HARD_IRON_T = np.array([3.0e-6, -3.2e-6, 2.4e-6])  # |b| = 5 uT
PRIOR_HARD_IRON_T = 10e-6

MB_LAYOUTS = tuple(L for L in ALL_LAYOUTS if L.mag_bias_states)
NO_MB_LAYOUTS = tuple(L for L in ALL_LAYOUTS if not L.mag_bias_states)
MAG_LAYOUTS = tuple(L for L in ALL_LAYOUTS if L.mag_bias_states or L.field_error_states)
NO_MAG_LAYOUTS = tuple(L for L in ALL_LAYOUTS if L not in MAG_LAYOUTS)
MB = Layout(mag_bias_states=True)
BOTH = Layout(mag_bias_states=True, field_error_states=True)


def C_true(t, roll=0.0, pitch=0.0):
    return truth.C_true(t, YAW_RATE, roll, pitch)


def yaw_error_rad(nav_rows):
    return truth.yaw_error_rad(nav_rows, YAW_RATE)


def exact_increments(n):
    return truth.exact_increments(n, YAW_RATE)


def turning_inputs(duration_s, seed, hard_iron_T=HARD_IRON_T):
    """IMU at 100 Hz (white noise 1e-3 rad/s, 0.02 m/s^2 per sample), GNSS position and velocity
    at 1 Hz (0.5 m, 0.05 m/s), magnetometer at 10 Hz (0.4 uT, the model field exact, the hard
    iron of the §0.1 model m_b = C_bn m_n + b_m + w)."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / IMU_DT)) + 1
    t, dtheta, dvel = exact_increments(n)
    imu = np.zeros((n, 7))
    imu[:, 0] = t
    imu[1:, 1:4] = dtheta[1:] + 1e-3 * IMU_DT * rng.normal(size=(n - 1, 3))
    imu[1:, 4:7] = dvel[1:] + 0.02 * IMU_DT * rng.normal(size=(n - 1, 3))
    t_gnss = T0 + 0.5 + np.arange(int(duration_s))
    M, N = earth.radii(LAT)
    gnss = np.zeros((len(t_gnss), 13))
    gnss[:, 0] = t_gnss
    err = 0.5 * rng.normal(size=(len(t_gnss), 3))
    gnss[:, 1] = LAT + err[:, 0] / (M + H)
    gnss[:, 2] = LON + err[:, 1] / ((N + H) * np.cos(LAT))
    gnss[:, 3] = H - err[:, 2]
    gnss[:, 4:7] = 0.05 * rng.normal(size=(len(t_gnss), 3))
    gnss[:, 7:10], gnss[:, 10:13] = 0.5, 0.05
    t_mag = t[10::10]
    mag = np.zeros((len(t_mag), 7))
    mag[:, 0] = t_mag
    mag[:, 1:4] = np.array([C_true(ti).T @ M_N_MODEL for ti in t_mag]) + hard_iron_T
    mag[:, 1:4] += SIGMA_MAG_T * rng.normal(size=(len(t_mag), 3))
    mag[:, 4:7] = M_N_MODEL
    return imu, gnss, mag


def make_params(layout, **changes):
    p = FilterParams(imu_rate_hz=100.0, gyro_white_rad_s=1e-3, accel_white_m_s2=0.02,
                     gyro_markov_sigma_rad_s=1e-4, gyro_markov_time_s=3600.0,
                     accel_markov_sigma_m_s2=1e-3, accel_markov_time_s=3600.0,
                     mag_white_T=SIGMA_MAG_T, mag_gate_fraction=0.10,
                     mag_bias_states=layout.mag_bias_states,
                     field_error_states=layout.field_error_states,
                     scale_factor_states=layout.scale_factor_states,
                     gyro_scale_sigma=3e-3, accel_scale_sigma=2e-3)
    return dataclasses.replace(p, **changes)


def block_sigmas(layout, params, hard_iron_sigma_T=PRIOR_HARD_IRON_T):
    sig = {"pos": np.full(3, 1.0), "vel": np.full(3, 0.1), "att": np.radians([0.5, 0.5, 3.0]),
           "gyro_bias": np.full(3, 2e-4), "accel_bias": np.full(3, 0.02),
           "mag_bias": np.full(3, hard_iron_sigma_T),
           "field_error": np.asarray(params.field_error_sigma_T),
           "gyro_scale": np.full(3, params.gyro_scale_sigma),
           "accel_scale": np.full(3, params.accel_scale_sigma)}
    return np.concatenate([sig[b] for b in layout.blocks])


def mag_mask(layout):
    """(n,) True on the magnetometer blocks present."""
    mask = np.zeros(layout.n, dtype=bool)
    for b in ("mag_bias", "field_error"):
        if layout.has(b):
            mask[layout[b]] = True
    return mask


def correlated_P0(layout, params, hard_iron_sigma_T, seed=4, cross_mag=True):
    """Block sigmas with correlations between every pair of states; cross_mag=False: none
    between the magnetometer blocks and the other states (the other correlations kept)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(layout.n, layout.n))
    G = A @ A.T
    d = np.sqrt(np.diag(G))
    corr = 0.5 * np.eye(layout.n) + 0.5 * G / np.outer(d, d)
    if not cross_mag:
        m = mag_mask(layout)
        corr[np.ix_(m, ~m)] = corr[np.ix_(~m, m)] = 0.0
    sig = block_sigmas(layout, params, hard_iron_sigma_T)
    return corr * np.outer(sig, sig)


INIT_ESTIMATES = dict(mag_bias_T=np.array([0.5e-6, -0.3e-6, 0.2e-6]),
                      field_error_T=np.array([20e-9, -10e-9, 5e-9]),
                      gyro_scale=np.array([1e-4, -2e-4, 3e-4]),
                      accel_scale=np.array([-1e-4, 2e-4, 1e-4]))
TILT_ROLL, TILT_PITCH = np.radians(3.0), np.radians(-2.0)
C_TILTED = C_true(T0, TILT_ROLL, TILT_PITCH)


def make_init(layout, params, P0, dyaw_rad=np.radians(2.0), dtilt_rad=(0.3, -0.2), C0=C_TILTED):
    C_ins = dcm_from_euler(np.radians(dtilt_rad[0]), np.radians(dtilt_rad[1]), dyaw_rad) @ C0
    return InitialState(lat_rad=LAT, lon_rad=LON, height_m=H,
                        vel_n_m_s=np.array([0.01, -0.02, 0.0]), q_nb=quat_from_dcm(C_ins),
                        gyro_bias_rad_s=np.array([1e-5, -2e-5, 3e-5]),
                        accel_bias_m_s2=np.array([1e-3, 2e-3, -1e-3]), P0=P0, **INIT_ESTIMATES)


def sample_of(field_rotation=np.eye(3), hard_iron_T=np.array([1.5e-6, -1.0e-6, 2.0e-6]),
              field_error_T=np.array([100e-9, -60e-9, 120e-9]), C=C_TILTED, scale=1.0):
    """§0.1: m_b = C_bn (m_model + e_n) + b_m, the field optionally turned (a direction error)
    or scaled (a size error)."""
    return scale * C.T @ field_rotation @ (M_N_MODEL + field_error_T) + hard_iron_T


def learned_threshold_T(params, m_n_hat_T=M_N_MODEL):
    return params.mag_learned_fraction * np.sqrt(m_n_hat_T[0] ** 2 + m_n_hat_T[1] ** 2)


# ---- the expectation, from the documented operations ------------------------------------------
def estimates_of(nav):
    return {"lat": nav.lat_rad, "lon": nav.lon_rad, "h": nav.height_m, "v": nav.v_n,
            "q": nav.q_nb, "bg": nav.gyro_bias_rad_s, "ba": nav.accel_bias_m_s2,
            "bm": nav.mag_bias_T, "en": nav.field_error_T, "sg": nav.gyro_scale,
            "sa": nav.accel_scale}


def joseph(P, z, H, R, no_gain=()):
    """§6.2 in the textbook form: row by row K = P h^T / s, K[no_gain] = 0, x += K (z_i - h x),
    P = (I - K h) P (I - K h)^T + r K K^T, symmetrized."""
    n = P.shape[0]
    x = np.zeros(n)
    for h, z_i, r in zip(H, z, np.diag(R)):
        K = P @ h / (h @ P @ h + r)
        K[list(no_gain)] = 0.0
        x = x + K * (z_i - h @ x)
        I_Kh = np.eye(n) - np.outer(K, h)
        P = I_Kh @ P @ I_Kh.T + r * np.outer(K, K)
        P = 0.5 * (P + P.T)
    return x, P


def feedback(est, x, layout):
    """§7 on a dict of estimates."""
    M, N = earth.radii(est["lat"])
    Rm, Rn = M + est["h"], N + est["h"]
    out = dict(est)
    out["lat"] = est["lat"] - x[POS][0] / Rm
    out["lon"] = est["lon"] - x[POS][1] / (Rn * np.cos(est["lat"]))
    out["h"] = est["h"] + x[POS][2]
    out["v"] = est["v"] - x[VEL]
    out["q"] = quat_normalize(quat_multiply(quat_from_rotvec(x[ATT]), est["q"]))
    out["bg"] = est["bg"] + x[GYRO_BIAS]
    out["ba"] = est["ba"] + x[ACCEL_BIAS]
    for key, block in (("bm", "mag_bias"), ("en", "field_error"), ("sg", "gyro_scale"),
                       ("sa", "accel_scale")):
        if layout.has(block):
            out[key] = est[key] + x[layout[block]]
    return out


def nav_state(est):
    return NavState(lat_rad=est["lat"], lon_rad=est["lon"], height_m=est["h"], v_n=est["v"],
                    q_nb=est["q"])


def field_strength_block(est, m_b, m_n, layout, P):
    """§5 written out, at the estimates est and the covariance P (the layout's) when the block
    is built: u_b = m_used / |m_used|, u_n = m_n_hat / |m_n_hat|, H_mb = -u_b^T, H_fe = -u_n^T;
    with Q = I - u u^T and A = Q / |m| for either norm,
    z = |m_n_hat| + tr(A_n P_fe) / 2 - |m_used| - tr(A_b P_mb) / 2,
    R = sigma^2 + tr(A_b P_mb A_b P_mb) / 2 + tr(A_n P_fe A_n P_fe) / 2."""
    m_used, m_n_hat = m_b - est["bm"], m_n + est["en"]
    z, r = np.linalg.norm(m_n_hat) - np.linalg.norm(m_used), SIGMA_MAG_T**2
    H_ = np.zeros((1, layout.n))
    for block, v, sign in (("mag_bias", m_used, -1.0), ("field_error", m_n_hat, 1.0)):
        if layout.has(block):
            norm = np.linalg.norm(v)
            H_[0, layout[block]] = -v / norm
            A = (np.eye(3) - np.outer(v, v) / norm**2) / norm
            AP = A @ P[layout[block], layout[block]]
            z += sign * np.trace(AP) / 2
            r += np.trace(AP @ AP) / 2
    return np.array([z]), H_, np.array([[r]])


def statistics(P, z, H_, R):
    S = H_ @ P @ H_.T + R
    return np.diag(S), float(z @ np.linalg.solve(S, z))


def assert_estimates_close(nav, est, rtol=1e-12):
    got = estimates_of(nav)
    for key in est:
        np.testing.assert_allclose(got[key], est[key], rtol=rtol, atol=0, err_msg=key)


def assert_covariance_close(P, P_expected, sig, atol=1e-12):
    """As correlations (P spans 1 m^2 to 1e-14 T^2)."""
    np.testing.assert_allclose(P / np.outer(sig, sig), P_expected / np.outer(sig, sig),
                               rtol=0, atol=atol)


def assert_record(rec, t_s, kind, status, z, S_diag, nis):
    """A 1-row record (§8): z[0], S[0], NaN in the other two."""
    assert rec[0] == t_s and rec[1] == kind and rec[2] == status, rec[:3]
    np.testing.assert_allclose(rec[3], z[0], rtol=1e-9, atol=1e-12 * np.linalg.norm(M_N_MODEL))
    np.testing.assert_allclose(rec[6], S_diag[0], rtol=1e-12)
    np.testing.assert_allclose(rec[9], nis, rtol=1e-8)
    assert np.all(np.isnan(rec[[4, 5, 7, 8]]))


# ---- (b) step 0: the expectation of the fit, from the note's model ----------------------------
UT = 1e6                               # the batch fit below runs in microtesla
MIN_RADIUS_RAD = np.radians(2.0)       # the floor of a bin's radius (§5a step 0)


def radius_rad(m_b, sigma_T):
    """§5a step 0: a bin takes a sample m_b (raw, the sample at hand) whose direction is within
    max(2 deg, 8 sigma_mag / |m_b|) of that of the bin's first sample."""
    return max(MIN_RADIUS_RAD, 8.0 * sigma_T / np.linalg.norm(m_b))


def horizontal_sigma_T(P, C_nb, layout):
    """sh of §5a step 0 by an eigen-solver: sqrt(largest eigenvalue of the north-east 2x2 block
    of C_nb P[kMagBias] C_nb^T)."""
    mb = layout["mag_bias"]
    return float(np.sqrt(np.max(np.linalg.eigvalsh((C_nb @ P[mb, mb] @ C_nb.T)[:2, :2]))))


def learning_rule(P, C_nb, m_n_hat_T, layout, fraction):
    """§5a step 0: True while the hard iron is not learned."""
    return not horizontal_sigma_T(P, C_nb, layout) <= fraction * np.hypot(*m_n_hat_T[:2])


def angle_between_rad(u, v):
    """atan2(|u x v|, u . v) (§5a step 0), for vectors of any size."""
    u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
    return float(np.arctan2(np.linalg.norm(np.cross(u, v)), u @ v))


def bin_of(samples):
    """A closed bin as it enters the fit: (m = mean(m_b), F = mean(F), n) of its samples
    [(m_b, F), ...]."""
    return (np.mean([m_b for m_b, _ in samples], axis=0), float(np.mean([F for _, F in samples])),
            len(samples))


def gather_bins(samples, sigma_T):
    """The bins of §5a step 0 written out, on the samples [(m_b, F), ...] of one phase that
    passed check 1: a bin opens with a sample and takes each next one within
    radius_rad(that sample) of its first sample's direction; the first beyond closes it and
    opens the next. Returns (the closed bins, as bin_of, in order; the samples of the open
    one)."""
    closed, open_bin = [], []
    for m_b, F in samples:
        if open_bin and angle_between_rad(m_b, open_bin[0][0]) > radius_rad(m_b, sigma_T):
            closed.append(bin_of(open_bin))
            open_bin = []
        open_bin.append((m_b, F))
    return closed, open_bin


def sphere_fit_wls(bm0_T, P_mb0_T2, F0_T, bins, sigma_T=SIGMA_MAG_T):
    """The hard-iron fit of §5a step 0 as one batch weighted least-squares problem, in microtesla
    (neither the note's units of F0 nor its information form): theta = [b (uT), c (uT^2)];
    prior rows b = bm0 with covariance P_mb0 and c = |bm0|^2 with 1-sigma
    2 (|bm0| + 3 sqrt(max diag P_mb0)) F0 (the note's sc, which is in units of F0^2); one row
    per closed bin (m, F, n) (bin_of: the mean raw sample, the mean F = |m_n_hat|, the count):
    m . m - F^2 = [2 m, -1] . theta with variance 4 (sigma^2 / n) |m|^2 + 6 (sigma^2 / n)^2.
    The rows whitened and stacked, solved by lstsq, the covariance from the R of a QR of the
    stack. Returns (b (T), P_b (T^2))."""
    b0, P0, F0, s = bm0_T * UT, P_mb0_T2 * UT**2, F0_T * UT, sigma_T * UT
    sc = 2.0 * (np.linalg.norm(b0) + 3.0 * np.sqrt(np.max(np.diag(P0)))) * F0
    G_inv = np.linalg.inv(np.linalg.cholesky(P0))          # P0 = G G^T
    A = [np.c_[G_inv, np.zeros(3)], np.array([[0.0, 0.0, 0.0, 1.0 / sc]])]
    y = [G_inv @ b0, [b0 @ b0 / sc]]
    for m_T, F_T, n in bins:
        m, F, s2_n = np.asarray(m_T) * UT, F_T * UT, s**2 / n
        sy = np.sqrt(4.0 * s2_n * (m @ m) + 6.0 * s2_n**2)
        A.append((np.r_[2.0 * m, -1.0] / sy)[None, :])
        y.append([(m @ m - F**2) / sy])
    A, y = np.vstack(A), np.concatenate(y)
    theta = np.linalg.lstsq(A, y, rcond=None)[0]
    R_inv = np.linalg.inv(np.linalg.qr(A, mode="r"))
    cov = R_inv @ R_inv.T
    return theta[:3] / UT, cov[:3, :3] / UT**2


def assert_fit(nav, layout, expected, rtol=1e-9):
    """bm_hat and P[kMagBias] against (b, P_b) of sphere_fit_wls, to rtol (P as correlations and
    sigmas), and the block's cross-covariances exactly zero."""
    b, P_b = expected
    mb = layout["mag_bias"]
    np.testing.assert_allclose(nav.mag_bias_T, b, rtol=0, atol=rtol * np.linalg.norm(b))
    sig = np.sqrt(np.diag(P_b))
    np.testing.assert_allclose(np.sqrt(np.diag(nav.P)[mb]), sig, rtol=rtol)
    np.testing.assert_allclose(nav.P[mb, mb] / np.outer(sig, sig), P_b / np.outer(sig, sig),
                               rtol=0, atol=rtol)
    other = np.ones(layout.n, dtype=bool)
    other[mb] = False
    np.testing.assert_array_equal(nav.P[mb][:, other], 0.0)
    np.testing.assert_array_equal(nav.P[other][:, mb], 0.0)


def assert_open_bin(nav, samples):
    """The navigator's open bin (§8) is that of the samples [(m_b, F), ...] (None when empty):
    the first one's direction, the sums of m_b and F, the count."""
    open_bin = nav.hard_iron_fit.open_bin
    if not samples:
        assert open_bin is None
        return
    assert open_bin.count == len(samples)
    first = samples[0][0]
    np.testing.assert_allclose(open_bin.first_direction_b, first / np.linalg.norm(first),
                               rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(open_bin.sum_m_b_T, np.sum([m for m, _ in samples], axis=0),
                               rtol=1e-14)
    np.testing.assert_allclose(open_bin.sum_F_T, np.sum([F for _, F in samples]), rtol=1e-14)


# ---- (b) step 0: the rule ----------------------------------------------------------------------
def test_learning_rule_boundary():
    """Learned when sh = sqrt(largest eigenvalue of the north-east block of C_nb P_mb C_nb^T) <=
    mag_learned_fraction sqrt(m_N^2 + m_E^2) of m_n_hat (default fraction 0.1): at equality
    learned, 1e-12 above not, on the north and on the east axis; the down axis does not count
    (10 uT of it, learned); the largest eigenvalue counts, not the largest diagonal element
    (north and east correlated 0.5: learned at sigma 0.99 thr / sqrt(1.5), not at
    1.01 thr / sqrt(1.5)); C_nb takes the body block to north-east-down (rolled 90 deg, the
    body z uncertainty is horizontal); the field's down component does not enter; without
    kMagBias never."""
    params = make_params(MB)
    assert params.mag_learned_fraction == 0.1
    thr = learned_threshold_T(params)
    assert np.sqrt(thr**2) == thr                 # so that P = thr^2 is exactly at the boundary
    k, f = MB.k_mag_bias, params.mag_learned_fraction
    level = np.eye(3)
    for sigma_axis, learning in ((thr, False), (thr * (1 + 1e-12), True),
                                 (thr * (1 - 1e-12), False), (100 * thr, True)):
        for axis in range(2):
            P = np.eye(MB.n) * 1e-30
            P[k + axis, k + axis] = sigma_axis**2
            assert magnetometer.learning_hard_iron(P, level, M_N_MODEL, MB, f) is learning
        P = np.eye(MB.n) * 1e-30
        P[k + 2, k + 2] = sigma_axis**2
        assert not magnetometer.learning_hard_iron(P, level, M_N_MODEL, MB, f)
    # correlated north and east: eigenvalue sigma^2 (1 + 0.5)
    for scale, learning in ((0.99, False), (1.01, True)):
        s = scale * thr / np.sqrt(1.5)
        P = np.eye(MB.n)
        P[MB["mag_bias"], MB["mag_bias"]] = s**2 * np.array([[1.0, 0.5, 0.0], [0.5, 1.0, 0.0],
                                                             [0.0, 0.0, 1e-6]])
        assert s < thr
        assert magnetometer.learning_hard_iron(P, level, M_N_MODEL, MB, f) is learning
    # the body z axis made horizontal by a 90 deg roll
    P = np.eye(MB.n)
    P[MB["mag_bias"], MB["mag_bias"]] = np.diag([0.1 * thr, 0.1 * thr, 10 * thr]) ** 2
    assert not magnetometer.learning_hard_iron(P, level, M_N_MODEL, MB, f)
    assert magnetometer.learning_hard_iron(P, dcm_from_euler(np.pi / 2, 0.0, 0.3), M_N_MODEL,
                                           MB, f)
    # the sh of the module against an eigen-solver, on a general P and attitude
    rng = np.random.default_rng(8)
    for _ in range(20):
        A = rng.normal(size=(MB.n, MB.n)) * 1e-6
        C = dcm_from_euler(*rng.uniform(-np.pi, np.pi, 3))
        np.testing.assert_allclose(magnetometer.horizontal_hard_iron_sigma_T(A @ A.T, C, MB),
                                   horizontal_sigma_T(A @ A.T, C, MB), rtol=1e-12)
    P = np.eye(MB.n)
    P[MB["mag_bias"], MB["mag_bias"]] = np.eye(3) * (0.9 * thr) ** 2
    # a field with the same horizontal part and another down component: the same answer; half
    # the horizontal part: learning
    assert not magnetometer.learning_hard_iron(P, level, M_N_MODEL * [1, 1, 3], MB, f)
    assert magnetometer.learning_hard_iron(P, level, M_N_MODEL * [0.5, 0.5, 1], MB, f)
    # without kMagBias: never, whatever P holds
    for layout in NO_MB_LAYOUTS:
        assert not magnetometer.learning_hard_iron(np.eye(layout.n), level, M_N_MODEL, layout,
                                                   f)


# ---- (b) step 0: one sample ----------------------------------------------------------------------
def push_one(params, init, m_b, t_s=T0, m_n=M_N_MODEL):
    """A navigator at T0 and one magnetometer sample at t_s (T0: applied at once; before T0:
    stale, §8)."""
    nav = Navigator(params, init, t0_s=T0)
    nav.push_mag(t_s, m_b, m_n)
    return nav


def push_one_later(params, init, m_b, dt_s=1.0):
    """A navigator at T0, one IMU step of dt_s (no rotation, the specific force of gravity
    at the initial attitude), then one sample at T0 + dt_s, applied at once."""
    nav = Navigator(params, init, t0_s=T0)
    f_b = nav.C_nb.T @ -earth.gravity_n(LAT, H)
    nav.push_imu(T0 + dt_s, np.zeros(3), f_b * dt_s)
    nav.push_mag(T0 + dt_s, m_b, M_N_MODEL)
    return nav


YAW_TURNED = dcm_from_euler(0.0, 0.0, np.radians(40.0))   # the right size, a wrong azimuth
FIELD_17_UT = np.array([17.0e-6, 0.0, 44.0e-6])           # horizontal 17 uT


def test_level_vehicle_with_a_large_vertical_uncertainty_is_learned():
    """The horizontal criterion: a level vehicle, P_mb = diag(0.1, 0.1, 10)^2 uT^2, a field of
    17 uT horizontal, mag_learned_fraction 0.1 (threshold 1.7 uT): sh = 0.1 uT, learned; the
    sample is fused by the vector block (kind 2), although the largest hard-iron 1-sigma, 10 uT,
    is far above 1.7 uT (the previous rule, sqrt(max diag P_mb), would have kept it learning).
    The same P rolled 90 deg (the 10 uT axis horizontal): learning (kind 4)."""
    params = make_params(MB)
    for roll, kind in ((0.0, KIND_MAG), (np.pi / 2, KIND_MAG_MAGNITUDE)):
        C0 = dcm_from_euler(roll, 0.0, 0.3)
        P0 = np.diag(block_sigmas(MB, params, 1.0) ** 2)
        P0[MB["mag_bias"], MB["mag_bias"]] = np.diag([0.1e-6, 0.1e-6, 10e-6]) ** 2
        init = make_init(MB, params, P0, dyaw_rad=0.0, dtilt_rad=(0.0, 0.0), C0=C0)
        nav = Navigator(params, init, t0_s=T0)
        sh = horizontal_sigma_T(P0, nav.C_nb, MB)
        assert sh == pytest.approx(0.1e-6 if roll == 0.0 else 10e-6, rel=1e-9)
        nav.push_mag(T0, C0.T @ FIELD_17_UT + INIT_ESTIMATES["mag_bias_T"], FIELD_17_UT)
        assert list(nav.records[:, 1]) == [kind]
        assert np.sqrt(np.max(np.diag(P0)[MB["mag_bias"]])) > 0.1 * 17e-6


@pytest.mark.parametrize("layout", MB_LAYOUTS, ids=layout_id)
@pytest.mark.parametrize("cross_mag", [False, True], ids=["no-cross", "cross"])
def test_learning_samples_gather_in_bins_and_touch_nothing_else(layout, cross_mag):
    """A 10 uT hard-iron prior, correlations between the other states (and, 'cross', between
    the magnetometer blocks and the rest). A sample 40 deg off in azimuth and 12 deg off in dip
    (a 5 deg dip check), auto mode: one record, kind 4, status 1 (no dip check in step 0), with
    the z, S, nis of the §5 block (second-order terms) on the estimates and P before it. It is
    the phase's first: it opens a bin (its direction, the sums of m_b and F, count 1) and
    changes nothing else - P and every estimate exactly as they were (the fit only starts: L
    and eta those of the block's prior). A second sample in the model field's azimuth and dip
    (its direction 19 deg from the first's in the body): its record on the same estimates, and it closes the bin: the bin of one sample
    enters, bm_hat and P[kMagBias] are the batch weighted least squares of the prior and that
    sample (to 1e-9), the block's cross-covariances zero, and it opens the next bin. Every other
    estimate is exactly as it was (the attitude too, even with cross-covariance: no gain reaches
    it), and so is P outside the block's rows and columns; the mode and a_nis are those of the
    start. Learned (mag_learned_fraction = inf), the first sample fails the dip check; without
    it the vector nis moves a_nis and t_prev."""
    params = make_params(layout, mag_fusion=MAG_FUSION_AUTO, mag_dip_gate_rad=np.radians(5.0))
    P0 = correlated_P0(layout, params, PRIOR_HARD_IRON_T, cross_mag=cross_mag)
    init = make_init(layout, params, P0)
    m_b = sample_of(field_rotation=YAW_TURNED @ dip_rotation(np.radians(12.0)))
    nav = push_one(params, init, m_b)
    est0 = estimates_of(Navigator(params, init, t0_s=T0))
    z, H_, R = field_strength_block(est0, m_b, M_N_MODEL, layout, P0)
    S_diag, nis = statistics(P0, z, H_, R)
    assert nav.records.shape == (1, 10)
    assert_record(nav.records[0], T0, KIND_MAG_MAGNITUDE, STATUS_USED, z, S_diag, nis)
    mb = layout["mag_bias"]
    F0 = np.linalg.norm(M_N_MODEL + est0["en"])
    np.testing.assert_array_equal(nav.P, P0)
    assert_estimates_close(nav, est0, rtol=0)
    fit = nav.hard_iron_fit
    assert fit.F0_T == F0
    start = magnetometer.start_hard_iron_fit(est0["bm"], P0[mb, mb], F0)
    np.testing.assert_array_equal(fit.L, start.L)
    np.testing.assert_array_equal(fit.eta, start.eta)
    assert_open_bin(nav, [(m_b, F0)])

    m_2 = sample_of()
    assert angle_between_rad(m_2, m_b) > np.radians(15.0)
    nav.push_mag(T0, m_2, M_N_MODEL)
    z, H_, R = field_strength_block(est0, m_2, M_N_MODEL, layout, P0)
    assert_record(nav.records[1], T0, KIND_MAG_MAGNITUDE, STATUS_USED, z, *statistics(P0, z, H_, R))
    assert_fit(nav, layout, sphere_fit_wls(est0["bm"], P0[mb, mb], F0, [(m_b, F0, 1)]))
    assert_open_bin(nav, [(m_2, F0)])
    got = estimates_of(nav)
    for key in ("lat", "lon", "h", "v", "q", "bg", "ba", "en", "sg", "sa"):
        np.testing.assert_array_equal(got[key], est0[key], err_msg=key)
    assert np.any(got["bm"] != est0["bm"])
    other = np.ones(layout.n, dtype=bool)
    other[mb] = False
    np.testing.assert_array_equal(nav.P[np.ix_(other, other)], P0[np.ix_(other, other)])
    assert nav.mag_mode == MAG_FUSION_VECTOR and nav.mag_a_nis == 1.0

    # the mode, a_nis and t_prev, on the first sample 1 s after the initial state (at T0 itself
    # alpha = 0 and a_nis could not move anyway), with a 1 s window
    params = dataclasses.replace(params, mag_auto_window_s=1.0)
    nav = push_one_later(params, init, m_b)
    assert list(nav.records[:, 1:3].ravel()) == [KIND_MAG_MAGNITUDE, STATUS_USED]
    assert nav._mag_mode == dataclasses.replace(magnetometer.initial_mode(params, T0),
                                                t_prev_s=T0 + 1.0)
    learned = dataclasses.replace(params, mag_learned_fraction=np.inf)
    rec = push_one_later(learned, init, m_b).records
    assert list(rec[:, 1:3].ravel()) == [KIND_MAG, STATUS_GATED_DIP]
    nav = push_one_later(dataclasses.replace(learned, mag_dip_gate_rad=0.0), init, m_b)
    assert nav.mag_a_nis != 1.0 and nav._mag_mode.t_prev_s == T0 + 1.0
    assert nav.hard_iron_fit is None


def test_learning_sample_statuses():
    """Step 0 on check 1 only, no chi-square gate: a sample three times too large is status 2
    (z, S, nis still recorded), changes nothing and opens no bin, although the phase has begun
    with it (F0 its |m_n_hat|, L from the block, no open bin). The next sample that passes
    check 1 opens the first bin, though its direction is that of the failed one. Samples that
    fail check 1 neither join the open bin (one in its direction) nor close it (one 40 deg
    off in azimuth, 19 deg in the body): the bin keeps its one sample, nothing changes. The
    latter at the right size passes and closes it: the fit of the prior and that one sample. With chi-square gates far below the
    nis (mag_heading_nis_gate and mag_nis_gate 1e-9) the samples are still status 1 and the
    bin enters all the same."""
    layout = BOTH
    params = make_params(layout)
    P0 = correlated_P0(layout, params, PRIOR_HARD_IRON_T, cross_mag=False)
    init = make_init(layout, params, P0)
    est0 = estimates_of(Navigator(params, init, t0_s=T0))
    m_big = sample_of(scale=3.0)
    nav = push_one(params, init, m_big)
    z, H_, R = field_strength_block(est0, m_big, M_N_MODEL, layout, P0)
    assert_record(nav.records[0], T0, KIND_MAG_MAGNITUDE, STATUS_GATED_MAGNITUDE, z,
                  *statistics(P0, z, H_, R))
    np.testing.assert_array_equal(nav.P, P0)
    assert_estimates_close(nav, est0, rtol=0)
    F0 = np.linalg.norm(M_N_MODEL + est0["en"])
    fit = nav.hard_iron_fit
    assert fit.F0_T == F0 and fit.open_bin is None
    # the first bin, in the direction of the failed sample (scale 1.02)
    m_b = sample_of(scale=1.02)
    nav.push_mag(T0, m_b, M_N_MODEL)
    assert_open_bin(nav, [(m_b, F0)])
    m_far = sample_of(field_rotation=YAW_TURNED)
    for m_failing in (3.0 * m_b, 3.0 * m_far):
        nav.push_mag(T0, m_failing, M_N_MODEL)
        assert nav.records[-1, 2] == STATUS_GATED_MAGNITUDE
        assert_open_bin(nav, [(m_b, F0)])
    np.testing.assert_array_equal(nav.P, P0)
    assert_estimates_close(nav, est0, rtol=0)
    nav.push_mag(T0, m_far, M_N_MODEL)
    assert list(nav.records[:, 2]) == [STATUS_GATED_MAGNITUDE, STATUS_USED,
                                       STATUS_GATED_MAGNITUDE, STATUS_GATED_MAGNITUDE,
                                       STATUS_USED]
    mb = layout["mag_bias"]
    assert_fit(nav, layout, sphere_fit_wls(est0["bm"], P0[mb, mb], F0, [(m_b, F0, 1)]))
    assert_open_bin(nav, [(m_far, F0)])

    z, H_, R = field_strength_block(est0, m_b, M_N_MODEL, layout, P0)
    _, nis = statistics(P0, z, H_, R)
    assert nis > 1e-6
    nav = push_one(dataclasses.replace(params, mag_heading_nis_gate=1e-9, mag_nis_gate=1e-9),
                   init, m_b)
    nav.push_mag(T0, m_far, M_N_MODEL)
    np.testing.assert_array_equal(nav.records[:, 1:3], [[KIND_MAG_MAGNITUDE, STATUS_USED]] * 2)
    assert_fit(nav, layout, sphere_fit_wls(est0["bm"], P0[mb, mb], F0, [(m_b, F0, 1)]))


def rotated(v, axis, angle_rad):
    axis = np.asarray(axis, dtype=float)
    return expm(skew(angle_rad * axis / np.linalg.norm(axis))) @ v


OPENS, JOINS, CLOSES, FAILS = "opens", "joins", "closes", "fails"


@pytest.mark.parametrize("sigma_T", [SIGMA_MAG_T, 0.1e-6], ids=["8sigma-above-2deg",
                                                                  "8sigma-below-2deg"])
def test_bin_closing_at_the_boundary(sigma_T):
    """A bin takes a sample that passes check 1 when its direction m_b / |m_b| is within
    max(2 deg, 8 sigma_mag / |m_b|) of that of the bin's first sample (m_b the raw sample at
    hand, sigma_mag = mag_white_T); the first sample beyond closes the bin, which enters the
    fit as one, and opens the next. With |m_b| = 48.9 uT: at 0.4 uT 8 sigma / |m_b| = 3.75 deg
    is the radius r; at 0.1 uT 0.94 deg, and r is 2 deg. All at T0, one phase (every record
    kind 4, status 1 but the 3x one), r the radius of s1 (the rotations keep |m_b|):
    s1 opens bin A; s2 at r (1 - 1e-9) from s1 joins it (just inside); s3 at r (1 + 1e-9) from
    s1 closes it (just outside: A of s1, s2 enters) and opens B; s4 at r (1 - 1e-9) from s3
    (2 r from s1) joins B; s5, s3's direction 5 % larger (within the magnitude check), joins B:
    the direction counts, not the size; s6, r (1 + 1e-9) from s3 but three times too large,
    fails check 1 and neither joins nor closes B; s7, s6's direction at the right size, closes
    B (s3, s4, s5: three samples, their mean) and opens C; s8 at r (1 - 1e-9) from s7 joins C,
    and s9, as far again (2 r (1 - 1e-9) from s7, within r of s8) closes it: the reference is
    the bin's first sample, not its last, and opens D. Then the size of the sample's own |m_b|
    (not of the bin's first): at 0.4 uT, d10 at 8 sigma / (1.04 |s9|) (1 + 1e-6) from s9
    joins D at |s9|, and closes it when 4 % larger (opening E with it, s10); d11 at
    8 sigma / (0.96 |s10|) (1 - 1e-6) from s10 joins E when 4 % smaller and closes it at |s10|.
    At 0.1 uT the size does not matter there (r = 2 deg for either): 2 deg (1 - 1e-9) from s9 at
    1.04 |s9| joins D, 2 deg (1 + 1e-9) at 0.96 |s9| closes it. After each sample that closes a
    bin, bm_hat and P[kMagBias] are the batch least squares of the prior and the bins closed so
    far, each with its mean m_b, mean F and the variance over n (to 1e-9); a sample that does
    not close one changes neither, and the open bin (its first direction, its sums, its count)
    is that of the samples it took. The last bin stays open and never enters. The bins of the
    independent gather_bins of the test are the same."""
    layout = MB
    params = make_params(layout, mag_white_T=sigma_T)
    P0 = np.diag(block_sigmas(layout, params) ** 2)
    init = make_init(layout, params, P0)
    nav = Navigator(params, init, t0_s=T0)
    est0 = estimates_of(nav)
    s1 = sample_of()
    r = radius_rad(s1, sigma_T)
    noise_radius = 8.0 * sigma_T / np.linalg.norm(s1)
    if sigma_T == SIGMA_MAG_T:
        assert noise_radius > 1.8 * MIN_RADIUS_RAD and r == noise_radius
    else:
        assert noise_radius < 0.5 * MIN_RADIUS_RAD and r == MIN_RADIUS_RAD
    np.testing.assert_allclose(magnetometer.hard_iron_bin_radius_rad(s1, sigma_T), r,
                               rtol=1e-15)
    axis = np.cross(s1, [0.3, -1.0, 0.2])
    below, above = r * (1 - 1e-9), r * (1 + 1e-9)
    s3 = rotated(s1, axis, above)
    s4 = rotated(s3, axis, below)
    s7 = rotated(s3, np.cross(s3, [1.0, 0.4, 0.0]), above)
    axis8 = np.cross(s7, [-0.2, 0.5, 1.0])
    s8, s9 = rotated(s7, axis8, below), rotated(s7, axis8, 2 * below)
    samples = [(s1, OPENS), (rotated(s1, axis, below), JOINS), (s3, CLOSES), (s4, JOINS),
               (1.05 * s3, JOINS), (3.0 * s7, FAILS), (s7, CLOSES), (s8, JOINS), (s9, CLOSES)]
    assert angle_between_rad(s4, s1) > 2 * r * 0.999
    assert angle_between_rad(s9, s8) < r and angle_between_rad(s9, s7) > 1.999 * r
    for m_b in (s3, s4, s7, s8, s9):
        np.testing.assert_allclose(np.linalg.norm(m_b), np.linalg.norm(s1), rtol=1e-14)
    axis10 = np.cross(s9, [0.7, 0.1, -0.3])
    if sigma_T == SIGMA_MAG_T:
        a10 = radius_rad(1.04 * s9, sigma_T) * (1 + 1e-6)
        assert a10 < r * (1 - 1e-3)
        d10 = rotated(s9, axis10, a10)
        s10 = 1.04 * d10
        axis11 = np.cross(s10, [0.1, -0.6, 0.4])
        a11 = radius_rad(0.96 * s10, sigma_T) * (1 - 1e-6)
        assert a11 > radius_rad(s10, sigma_T) * (1 + 1e-3)
        d11 = rotated(s10, axis11, a11)
        samples += [(d10, JOINS), (s10, CLOSES), (0.96 * d11, JOINS), (d11, CLOSES)]
    else:
        samples += [(1.04 * rotated(s9, axis10, below), JOINS),
                    (0.96 * rotated(s9, axis10, above), CLOSES)]
    F0 = np.linalg.norm(M_N_MODEL)
    mb = layout["mag_bias"]
    closed, open_bin, passed = [], [], []
    for i, (m_b, what) in enumerate(samples):
        b_before, P_before = nav.mag_bias_T, nav.P
        nav.push_mag(T0, m_b, M_N_MODEL)
        assert nav.records[-1, 1] == KIND_MAG_MAGNITUDE, i
        assert nav.records[-1, 2] == (STATUS_GATED_MAGNITUDE if what == FAILS else STATUS_USED), i
        if what != FAILS:
            passed.append((m_b, F0))
        if what == CLOSES:
            closed.append(bin_of(open_bin))
            open_bin = []
            assert_fit(nav, layout, sphere_fit_wls(est0["bm"], P0[mb, mb], F0, closed, sigma_T))
        else:
            np.testing.assert_array_equal(nav.mag_bias_T, b_before, err_msg=str(i))
            np.testing.assert_array_equal(nav.P, P_before, err_msg=str(i))
        if what != FAILS:
            open_bin.append((m_b, F0))
        assert_open_bin(nav, open_bin)
    assert [n for _, _, n in closed] == ([2, 3, 2, 2, 2] if sigma_T == SIGMA_MAG_T
                                         else [2, 3, 2, 2])
    expected_closed, expected_open = gather_bins(passed, sigma_T)
    assert len(expected_closed) == len(closed) and len(expected_open) == len(open_bin) == 1
    for got, expected in zip(closed, expected_closed):
        np.testing.assert_array_equal(got[0], expected[0])
        assert got[1:] == expected[1:]

    # the module's rule on its own
    bin_1 = magnetometer.new_hard_iron_bin(s1, F0)
    assert magnetometer.in_hard_iron_bin(bin_1, rotated(s1, axis, below), sigma_T)
    assert not magnetometer.in_hard_iron_bin(bin_1, rotated(s1, axis, above), sigma_T)
    assert magnetometer.in_hard_iron_bin(bin_1, 0.5 * s1, sigma_T)
    # sigma_mag 10 % larger: a wider radius where 8 sigma / |m_b| is above 2 deg, the same
    # (2 deg) where it stays below; sigma_mag 0: 2 deg, the floor
    assert magnetometer.in_hard_iron_bin(bin_1, rotated(s1, axis, above), 1.1 * sigma_T) == (
        sigma_T == SIGMA_MAG_T)
    assert not magnetometer.in_hard_iron_bin(
        bin_1, rotated(s1, axis, MIN_RADIUS_RAD * (1 + 1e-9)), 0.0)
    assert magnetometer.in_hard_iron_bin(bin_1, rotated(s1, axis, MIN_RADIUS_RAD * (1 - 1e-9)),
                                         0.0)
    # gather_in_hard_iron_fit: no open bin: it opens one; within: the bin takes the sample;
    # beyond: the bin enters (add_bin_to_hard_iron_fit) and the sample opens the next
    fit0 = magnetometer.start_hard_iron_fit(np.zeros(3), np.eye(3) * 1e-10, F0)
    fit1, entered = magnetometer.gather_in_hard_iron_fit(fit0, s1, F0, sigma_T)
    assert not entered and fit1.open_bin.count == 1
    np.testing.assert_array_equal(fit1.L, fit0.L)
    s2 = rotated(s1, axis, below)
    fit2, entered = magnetometer.gather_in_hard_iron_fit(fit1, s2, 1.01 * F0, sigma_T)
    assert not entered and fit2.open_bin.count == 2
    np.testing.assert_array_equal(fit2.L, fit0.L)
    np.testing.assert_array_equal(fit2.open_bin.first_direction_b, fit1.open_bin.first_direction_b)
    fit3, entered = magnetometer.gather_in_hard_iron_fit(fit2, s3, F0, sigma_T)
    assert entered and fit3.open_bin.count == 1
    by_hand = magnetometer.add_bin_to_hard_iron_fit(fit0, fit2.open_bin, sigma_T)
    np.testing.assert_array_equal(fit3.L, by_hand.L)
    np.testing.assert_array_equal(fit3.eta, by_hand.eta)


def test_a_bin_enters_as_its_mean_with_the_variance_over_n():
    """A closed bin of n samples enters as one: m = mean(m_b), F = mean(F), y = m . m - F^2,
    a = [2 m, -1], vy = 4 (sigma^2 / n) |m|^2 + 6 (sigma^2 / n)^2, in units of F0
    (add_bin_to_hard_iron_fit): L and eta grow by a a^T / vy and a y / vy (to 1e-12), about n
    times what one sample m would add. In the navigator: five samples of one direction (0.3 uT
    apart, well within the radius) each with its own model field (F 0.2 % apart), then one
    40 deg off in azimuth (19 deg in the body): the bin of five enters, the fit is the batch least squares of the prior and
    (mean m_b, mean F, 5) (to 1e-9), its L and eta those of add_bin_to_hard_iron_fit - not
    that of the mean with the variance of one sample (different by far more than the 1e-9),
    nor that of the five samples as five rows, which fits their noise."""
    layout = MB
    params = make_params(layout)
    P0 = np.diag(block_sigmas(layout, params) ** 2)
    init = make_init(layout, params, P0)
    nav = Navigator(params, init, t0_s=T0)
    est0 = estimates_of(nav)
    rng = np.random.default_rng(12)
    m_ns = [M_N_MODEL * (1.0 + 0.002 * k) for k in range(5)]
    samples = [(sample_of() + 0.3e-6 * rng.normal(size=3), m_n) for m_n in m_ns]
    for m_b, _ in samples:
        assert angle_between_rad(m_b, samples[0][0]) < 0.5 * radius_rad(m_b, SIGMA_MAG_T)
    F0 = np.linalg.norm(m_ns[0])
    with_F = [(m_b, float(np.linalg.norm(m_n))) for m_b, m_n in samples]
    for m_b, m_n in samples:
        nav.push_mag(T0, m_b, m_n)
    np.testing.assert_array_equal(nav.P, P0)
    assert_open_bin(nav, with_F)
    open_bin = nav.hard_iron_fit.open_bin
    np.testing.assert_allclose(open_bin.mean_m_b_T, bin_of(with_F)[0], rtol=1e-14)
    np.testing.assert_allclose(open_bin.mean_F_T, bin_of(with_F)[1], rtol=1e-14)

    # the module: the increment of L and eta, in units of F0
    fit = nav.hard_iron_fit
    entered = magnetometer.add_bin_to_hard_iron_fit(fit, open_bin, SIGMA_MAG_T)
    m, F, n = bin_of(with_F)
    m_u, F_u, s2 = m / F0, F / F0, (SIGMA_MAG_T / F0) ** 2
    a = np.r_[2 * m_u, -1.0]
    vy = 4 * (s2 / n) * (m_u @ m_u) + 6 * (s2 / n) ** 2
    np.testing.assert_allclose(entered.L - fit.L, np.outer(a, a) / vy, rtol=1e-12)
    np.testing.assert_allclose(entered.eta - fit.eta, a * (m_u @ m_u - F_u**2) / vy, rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(a * (m_u @ m_u - F_u**2) / vy)))
    vy_1 = 4 * s2 * (m_u @ m_u) + 6 * s2**2
    assert vy_1 / vy == pytest.approx(n, rel=1e-3)

    # the navigator: the bin enters as add_bin_to_hard_iron_fit has it, and the fit is that of
    # the batch least squares with the bin's row
    m_far = sample_of(field_rotation=YAW_TURNED)
    nav.push_mag(T0, m_far, M_N_MODEL)
    np.testing.assert_array_equal(nav.hard_iron_fit.L, entered.L)
    np.testing.assert_array_equal(nav.hard_iron_fit.eta, entered.eta)
    mb = layout["mag_bias"]
    as_bin = sphere_fit_wls(est0["bm"], P0[mb, mb], F0, [bin_of(with_F)])
    assert_fit(nav, layout, as_bin)
    assert_open_bin(nav, [(m_far, np.linalg.norm(M_N_MODEL))])
    # one direction teaches the hard iron little (c is free), but far more than the 1e-9 of
    # assert_fit tells the bin's row from the mean with the variance of one sample; the five
    # samples as five rows would fit their noise (bm_hat 5.7 uT from the prior, not 0.2)
    sig, b = np.sqrt(np.diag(as_bin[1])), as_bin[0]
    b_1, P_1 = sphere_fit_wls(est0["bm"], P0[mb, mb], F0, [(m, F, 1)])
    assert np.max(np.abs(np.sqrt(np.diag(P_1)) / sig - 1.0)) > 1e-6
    assert np.linalg.norm(b_1 - b) > 1e4 * 1e-9 * np.linalg.norm(b)
    b_5 = sphere_fit_wls(est0["bm"], P0[mb, mb], F0, [(m_b, F, 1) for m_b, F in with_F])[0]
    assert np.linalg.norm(b_5 - est0["bm"]) > 10 * np.linalg.norm(b - est0["bm"])


def test_fit_restarts_when_the_hard_iron_becomes_unlearned_again():
    """A hard-iron sigma of 1.6 uT: learned against the model field (threshold 2.3 uT), not
    against a weak one of 10 uT horizontal (1.0 uT). Samples at T0: w1, w2 (weak field, 90 deg
    apart): a phase (F0 = |weak|); w1 opens a bin, w2 closes it (w1 enters) and opens the
    next. Then a sample with the model field, learned (three times too large: it fails check 1
    and changes nothing, but it finds the hard iron learned, and the phase is over: its open
    bin of w2 never enters); then w2's raw sample again with another weak field
    (F0' = |weak'|): a new phase, its fit started afresh from the block's estimate and
    covariance now (the result of w1) and F0', with no open bin: w2 opens one, and changes
    nothing; w1's raw sample closes it: the expectation is the batch least squares of that
    prior and (w2, F0', 1) alone. Without the learned sample in between, the second w2
    continues the first phase and joins the open bin of the first (n = 2, F the mean of F0 and
    F0'), and w1 closes it: the fit of the first phase's prior, (w1, F0, 1) and
    (w2, (F0 + F0') / 2, 2)."""
    layout = MB
    params = make_params(layout)
    P0 = np.diag(block_sigmas(layout, params, SIGMA_BETWEEN_T) ** 2)
    init = make_init(layout, params, P0)
    weak2 = np.array([0.0, 10.0e-6, 44.0e-6])
    C = Navigator(params, init, t0_s=T0).C_nb
    hi = np.array([1.5e-6, -1.0e-6, 2.0e-6])
    w1 = C.T @ WEAK_FIELD_T + hi
    w2 = C.T @ dcm_from_euler(0.0, 0.0, np.pi / 2) @ WEAK_FIELD_T + hi
    est0 = estimates_of(Navigator(params, init, t0_s=T0))
    mb = layout["mag_bias"]
    F0, F0b = np.linalg.norm(WEAK_FIELD_T), np.linalg.norm(weak2)
    assert abs(F0b / F0 - 1.0) > 0.01

    def run(with_learned_sample):
        nav = Navigator(params, init, t0_s=T0)
        for m_b, m_n in ((w1, WEAK_FIELD_T), (w2, WEAK_FIELD_T)):
            assert learning_rule(nav.P, nav.C_nb, m_n, layout, params.mag_learned_fraction)
            nav.push_mag(T0, m_b, m_n)
        assert_fit(nav, layout, sphere_fit_wls(est0["bm"], P0[mb, mb], F0, [(w1, F0, 1)]))
        assert_open_bin(nav, [(w2, F0)])
        b1, P1 = nav.mag_bias_T, nav.P
        if with_learned_sample:
            assert not learning_rule(nav.P, nav.C_nb, M_N_MODEL, layout,
                                     params.mag_learned_fraction)
            nav.push_mag(T0, 3.0 * sample_of(C=C), M_N_MODEL)
            assert list(nav.records[-1, 1:3]) == [KIND_MAG, STATUS_GATED_MAGNITUDE]
            assert nav.hard_iron_fit is None
            np.testing.assert_array_equal(nav.P, P1)
        assert learning_rule(nav.P, nav.C_nb, weak2, layout, params.mag_learned_fraction)
        nav.push_mag(T0, w2, weak2)
        assert list(nav.records[-1, 1:3]) == [KIND_MAG_MAGNITUDE, STATUS_USED]
        np.testing.assert_array_equal(nav.mag_bias_T, b1)
        np.testing.assert_array_equal(nav.P, P1)
        fit_before = nav.hard_iron_fit
        nav.push_mag(T0, w1, weak2)
        assert list(nav.records[-1, 1:3]) == [KIND_MAG_MAGNITUDE, STATUS_USED]
        assert_open_bin(nav, [(w1, F0b)])
        return nav, fit_before, b1, P1

    nav, fit_before, b1, P1 = run(with_learned_sample=True)
    assert fit_before.F0_T == F0b
    assert_open_bin_of = fit_before.open_bin
    assert assert_open_bin_of.count == 1 and assert_open_bin_of.sum_F_T == F0b
    assert nav.hard_iron_fit.F0_T == F0b
    assert_fit(nav, layout, sphere_fit_wls(b1, P1[mb, mb], F0b, [(w2, F0b, 1)]))
    nav, fit_before, b1, P1 = run(with_learned_sample=False)
    assert fit_before.F0_T == F0 and fit_before.open_bin.count == 2
    assert nav.hard_iron_fit.F0_T == F0
    assert_fit(nav, layout, sphere_fit_wls(est0["bm"], P0[mb, mb], F0,
                                           [(w1, F0, 1), (w2, 0.5 * (F0 + F0b), 2)]))


def rest_run(sigma_T, seed, n_samples=1000):
    """A level vehicle at rest (IMU steps of 0.1 s, no rotation, gravity at the INS attitude),
    a 10 uT prior, n_samples magnetometer samples at 10 Hz of a fixed body field (the model
    field and a 5 uT hard iron) with white noise sigma_T; the filter's sigma_mag is sigma_T.
    Returns the navigator, the samples, bm_hat and P[kMagBias] after each sample, and the
    number of samples after which the fit's L changed (a bin entered)."""
    layout = MB
    params = make_params(layout, mag_white_T=sigma_T)
    init = make_init(layout, params, np.diag(block_sigmas(layout, params) ** 2),
                     dtilt_rad=(0.0, 0.0), C0=C_true(T0))
    nav = Navigator(params, init, t0_s=T0)
    rng = np.random.default_rng(seed)
    m_true = C_true(T0).T @ M_N_MODEL + HARD_IRON_T
    mb = layout["mag_bias"]
    samples, bm, P_mb, n_entered, fit = [], [], [], 0, None
    for i in range(1, n_samples + 1):
        step_to(nav, T0 + 0.1 * i)
        m_b = m_true + sigma_T * rng.normal(size=3)
        nav.push_mag(nav.t_s, m_b, M_N_MODEL)
        new_fit = nav.hard_iron_fit
        n_entered += fit is not None and not np.array_equal(new_fit.L, fit.L)
        fit = new_fit
        samples.append(m_b)
        bm.append(nav.mag_bias_T)
        P_mb.append(nav.P[mb, mb])
    return nav, np.array(samples), np.array(bm), np.array(P_mb), n_entered


def assert_at_rest_the_estimate_never_moves(sigma_T, seed):
    """rest_run: every record kind 4, status 1; no bin closes: bm_hat is the initial estimate
    after every sample, exactly, P[kMagBias] only propagates (§4, to 1e-9), the fit's L never
    changes, and the one open bin holds all the samples. Returns the largest angle of a sample
    from the first over the bin's radius."""
    nav, samples, bm, P_mb, n_entered = rest_run(sigma_T, seed)
    n = len(samples)
    np.testing.assert_array_equal(nav.records[:, 1:3],
                                  np.tile([KIND_MAG_MAGNITUDE, STATUS_USED], (n, 1)))
    assert n_entered == 0, seed
    np.testing.assert_array_equal(bm, np.tile(INIT_ESTIMATES["mag_bias_T"], (n, 1)))
    params = make_params(MB, mag_white_T=sigma_T)
    P = np.diag(block_sigmas(MB, params)[MB["mag_bias"]] ** 2)
    for k in range(n):
        P = propagate_mag_blocks(P, Layout(mag_bias_states=True), params, 0.1)
        np.testing.assert_allclose(P_mb[k], P, rtol=1e-9, atol=1e-9 * P[0, 0])
    F = np.linalg.norm(M_N_MODEL)
    open_bin = nav.hard_iron_fit.open_bin
    assert open_bin.count == n
    np.testing.assert_allclose(open_bin.sum_m_b_T, samples.sum(axis=0), rtol=1e-12)
    np.testing.assert_allclose(open_bin.sum_F_T, n * F, rtol=1e-12)
    np.testing.assert_array_equal(open_bin.first_direction_b,
                                  samples[0] / np.linalg.norm(samples[0]))
    return max(angle_between_rad(m_b, samples[0]) / radius_rad(m_b, sigma_T) for m_b in samples)


def test_at_rest_the_estimate_never_moves():
    """1000 samples (100 s) at rest, 0.2 uT of noise on |m_b| = 50.2 uT: the direction of a
    sample differs from the first's by its noise alone, sqrt(2) 0.2 / 50.2 rad = 0.32 deg rms
    per axis, far from the bin's radius (2 deg: 8 sigma / |m_b| = 1.8 deg is below it;
    P = exp(-(2 / 0.32)^2 / 2) ~ 5e-9 a sample). All 1000 are learning samples (kind 4,
    status 1) in one open bin, which never enters: bm_hat is the initial estimate after every
    one of them (it does not wander), the fit's L and eta do not change, and P[kMagBias] only
    propagates. (With the rule of the previous note the first sample entered on its own.)"""
    assert assert_at_rest_the_estimate_never_moves(0.2e-6, seed=1) < 1.0


def test_at_rest_the_estimate_never_moves_at_0p4_uT():
    """test_at_rest_the_estimate_never_moves at the scenarios' noise, 0.4 uT, seeds 0-19. The
    radius is 8 sigma / |m_b| = 3.65 deg (above 2 deg), against a direction difference of
    sqrt(2) 0.4 / 50.2 rad = 0.65 deg rms per axis from the first sample: a bin closes by
    noise alone with a chance of exp(-(8 / sqrt(2))^2 / 2) = 1.1e-7 a sample. Observed: on
    every seed the one bin stays open and bm_hat does not move at all over the 1000 samples;
    the largest angle of a sample from the first is 0.49-0.90 of the radius."""
    worst = [assert_at_rest_the_estimate_never_moves(SIGMA_MAG_T, seed) for seed in range(20)]
    assert max(worst) < 1.0


# ---- (b) step 0: t_prev of the auto mode -------------------------------------------------------
WEAK_FIELD_T = np.array([10.0e-6, 0.0, np.sqrt(np.sum(M_N_MODEL**2) - 10.0e-6**2)])
SIGMA_BETWEEN_T = 1.6e-6   # learned against M_N_MODEL (2.3 uT), not against WEAK_FIELD_T (1.0 uT)


def auto_navigator(window_s=4.0, fusion=MAG_FUSION_AUTO, **changes):
    """Auto mode, no chi-square gate (c = nis / 3 unclipped), no dip check; the hard-iron sigma
    between the two thresholds: a sample with the weak model field (the same size as
    M_N_MODEL, 10 uT horizontal) is fused by step 0, one with M_N_MODEL by steps 1-6."""
    layout = MB
    params = make_params(layout, mag_fusion=fusion, mag_auto_window_s=window_s, **changes)
    P0 = correlated_P0(layout, params, SIGMA_BETWEEN_T, cross_mag=False)
    init = make_init(layout, params, P0)
    nav = Navigator(params, init, t0_s=T0)
    sh = horizontal_sigma_T(P0, nav.C_nb, layout)
    assert learned_threshold_T(params, WEAK_FIELD_T) < sh < learned_threshold_T(params)
    return params, nav


def step_to(nav, t_s):
    """One IMU step at rest (the specific force of gravity at the INS attitude) up to t_s."""
    dt = t_s - nav.t_s
    f_b = nav.C_nb.T @ -earth.gravity_n(LAT, H)
    nav.push_imu(t_s, np.zeros(3), f_b * dt)


@pytest.mark.parametrize("first_status", [STATUS_USED, STATUS_GATED_MAGNITUDE],
                         ids=["used", "magnitude-check-failed"])
def test_learning_sets_t_prev_and_the_next_vector_sample_gets_the_ordinary_alpha(first_status):
    """§5a step 0: a learning sample at T0 + 1 leaves a_nis = 1 and the vector mode, and sets
    t_prev = T0 + 1, whatever its status (here used, or failing the magnitude check: step 0 puts
    no condition on it, and step 4's 'a sample that failed check 1 or 2 leaves t_prev' is for
    the samples that reach step 4). The next sample, at T0 + 2 and learned, moves a_nis with
    alpha = (2 - 1) / 4 (t_prev the learning sample's time), not 2 / 4 (from the initial state):
    a_nis = 1 + alpha (nis / 3 - 1), with nis the vector block's (§6.1) on the state and P before
    it. Fixed modes keep their mode state (t_prev has no use there, and a learning sample
    changes nothing of it, as a vector sample does not)."""
    params, nav = auto_navigator()
    step_to(nav, T0 + 1.0)
    m_first = sample_of(scale=3.0 if first_status == STATUS_GATED_MAGNITUDE else 1.0)
    nav.push_mag(T0 + 1.0, m_first, WEAK_FIELD_T)
    assert list(nav.records[-1, 1:3]) == [KIND_MAG_MAGNITUDE, first_status]
    assert nav._mag_mode == magnetometer.ModeState(magnetometer.MODE_VECTOR, 1.0, T0 + 1.0)

    step_to(nav, T0 + 2.0)
    m_b = sample_of(field_rotation=dcm_from_euler(0.0, 0.0, np.radians(3.0)))
    state, P = nav.state, nav.P
    z, H_, R = measurements.magnetometer_vector(state, m_b - nav.mag_bias_T,
                                                M_N_MODEL + nav.field_error_T, SIGMA_MAG_T, MB)
    S = H_ @ P @ H_.T + R
    nis = float(z @ np.linalg.solve(S, z))
    nav.push_mag(T0 + 2.0, m_b, M_N_MODEL)
    assert nav.records[-1, 1] == KIND_MAG
    np.testing.assert_allclose(nav.records[-1, 9], nis, rtol=1e-9)
    alpha = (2.0 - 1.0) / 4.0
    np.testing.assert_allclose(nav.mag_a_nis, 1.0 + alpha * (nis / 3.0 - 1.0), rtol=1e-12)
    assert abs(nav.mag_a_nis - (1.0 + 0.5 * (nis / 3.0 - 1.0))) > 1e-3 * abs(nis / 3.0 - 1.0)
    assert nav._mag_mode.t_prev_s == T0 + 2.0

    for fusion in (MAG_FUSION_VECTOR, MAG_FUSION_HEADING):
        params, nav = auto_navigator(fusion=fusion)
        step_to(nav, T0 + 1.0)
        nav.push_mag(T0 + 1.0, m_first, WEAK_FIELD_T)
        assert nav.records[-1, 1] == KIND_MAG_MAGNITUDE
        assert nav._mag_mode == magnetometer.initial_mode(params, T0)


def test_learning_sample_mode_state_unit():
    """magnetometer.learning_sample: auto mode, t_prev the sample's time, a_nis and the mode as
    they were (heading too); fixed modes unchanged."""
    auto = make_params(MB, mag_fusion=MAG_FUSION_AUTO)
    state = magnetometer.ModeState(magnetometer.MODE_HEADING, 2.7, 10.0)
    assert (magnetometer.learning_sample(state, auto, 12.5)
            == magnetometer.ModeState(magnetometer.MODE_HEADING, 2.7, 12.5))
    for fusion in (MAG_FUSION_VECTOR, MAG_FUSION_HEADING):
        fixed = make_params(MB, mag_fusion=fusion)
        assert magnetometer.learning_sample(state, fixed, 12.5) == state


# ---- (b) step 0: a run --------------------------------------------------------------------------
def propagate_mag_blocks(P, layout, params, dt_s):
    """§4 on the magnetometer blocks alone: Phi = I - dt / T, Q = 2 sigma^2 / T dt,
    Qd = (Phi Q Phi^T + Q) / 2 (they are coupled to nothing while P has no cross-covariance)."""
    time_s, sigma = [], []
    if layout.has("mag_bias"):
        time_s += [params.mag_bias_time_s] * 3
        sigma += [params.mag_bias_sigma_T] * 3
    if layout.has("field_error"):
        time_s += [params.field_error_time_s] * 3
        sigma += list(params.field_error_sigma_T)
    time_s, sigma = np.array(time_s), np.array(sigma)
    Phi = np.diag(1.0 - dt_s / time_s)
    Q = np.diag(2 * sigma**2 / time_s * dt_s)
    P = Phi @ P @ Phi.T + 0.5 * (Phi @ Q @ Phi.T + Q)
    return 0.5 * (P + P.T)


@pytest.mark.parametrize("layout", [MB, BOTH], ids=layout_id)
def test_learning_run_and_the_switch(layout):
    """20 s of the turning scenario, vector mode, samples pushed at the IMU times (applied at
    once), one of them (the 25th) three times too large. Every sample is kind 4 exactly when
    the horizontal rule holds on the P and C_nb before it (and the sample's m_n_hat); there is
    one learning phase and then vector samples only. During the learning phase, at every
    sample: its record is the §5 block on the estimates and P before it (status 1, 2 for the
    large one); the samples passing check 1 are gathered in bins (a bin closes at the first
    sample more than max(2 deg, 8 sigma_mag / |m_b|) from its first one: 3.6-3.8 deg here, and
    10 deg/s of yaw turn the sample by 0.46 deg a sample: about one bin in eight samples, 12 of
    the 97 learning samples); at each bin that closes, bm_hat and P[kMagBias] are the batch
    weighted least squares of the prior at the phase's first sample and the bins closed so far
    (to 1e-9) and the block's cross-covariances are zero; a sample that closes no bin changes
    nothing; no sample changes the attitude, en_hat, or P outside the block's
    rows and columns. The field-error block (BOTH) meanwhile only propagates (§4)."""
    params = make_params(layout)
    P0 = np.diag(block_sigmas(layout, params) ** 2)
    init = make_init(layout, params, P0, C0=C_true(T0))
    imu, gnss, mag = turning_inputs(20.0, seed=3)
    mag[24, 1:4] *= 3.0
    nav = Navigator(params, init, t0_s=T0)
    mb = layout["mag_bias"]
    other = np.ones(layout.n, dtype=bool)
    other[mb] = False
    has_fe = layout.has("field_error")
    P_fe = P0[layout["field_error"], layout["field_error"]] if has_fe else None
    en0 = nav.field_error_T
    kinds, rule_holds, entered, open_bin, prior = [], [], [], [], None
    i_gnss, i_mag, learning = 0, 0, True
    for k in range(1, len(imu)):
        t_k = imu[k, 0]
        while i_gnss < len(gnss) and gnss[i_gnss, 0] <= t_k:
            g = gnss[i_gnss]
            nav.push_gnss(g[0], g[1], g[2], g[3], g[4:7], g[7:10], g[10:13])
            i_gnss += 1
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7])
        if has_fe:
            P_fe = propagate_mag_blocks(P_fe, Layout(field_error_states=True), params, IMU_DT)
        if not (i_mag < len(mag) and abs(mag[i_mag, 0] - t_k) < 1e-9):
            continue
        m_b, m_n = mag[i_mag, 1:4], mag[i_mag, 4:7]
        i_mag += 1
        est, P_before = estimates_of(nav), nav.P
        m_n_hat = m_n + est["en"]
        rule = learning_rule(P_before, nav.C_nb, m_n_hat, layout, params.mag_learned_fraction)
        nav.push_mag(t_k, m_b, m_n)
        kinds.append(nav.records[-1, 1])
        rule_holds.append(rule)
        if not rule:
            learning = False
            continue
        assert learning, "the rule held again after the switch"
        F = np.linalg.norm(m_n_hat)
        if prior is None:
            prior = (est["bm"], P_before[mb, mb], F)
        z, H_, R = field_strength_block(est, m_b, m_n, layout, P_before)
        passes = abs(np.linalg.norm(m_b - est["bm"]) - F) <= 0.1 * F + 3 * np.sqrt(
            H_ @ P_before @ H_.T)[0, 0]
        assert passes == (i_mag != 25)
        assert_record(nav.records[-1], t_k, KIND_MAG_MAGNITUDE,
                      STATUS_USED if passes else STATUS_GATED_MAGNITUDE, z,
                      *statistics(P_before, z, H_, R))
        got = estimates_of(nav)
        for key in ("lat", "lon", "h", "v", "q", "bg", "ba", "en"):
            np.testing.assert_array_equal(got[key], est[key], err_msg=key)
        np.testing.assert_array_equal(got["en"], en0)
        np.testing.assert_array_equal(nav.P[np.ix_(other, other)],
                                      P_before[np.ix_(other, other)])
        closes = (passes and open_bin
                  and angle_between_rad(m_b, open_bin[0][0]) > radius_rad(m_b, params.mag_white_T))
        if closes:
            entered.append(bin_of(open_bin))
            open_bin = []
        if passes:
            open_bin.append((m_b, F))
        if closes:
            assert_fit(nav, layout, sphere_fit_wls(prior[0], prior[1], prior[2], entered))
        else:
            np.testing.assert_array_equal(nav.P, P_before)
            np.testing.assert_array_equal(got["bm"], est["bm"])
        if has_fe:
            fe = layout["field_error"]
            np.testing.assert_allclose(nav.P[fe, fe], P_fe, rtol=1e-9)
    kinds, rule_holds = np.array(kinds), np.array(rule_holds)
    assert len(kinds) == len(mag)
    np.testing.assert_array_equal(kinds == KIND_MAG_MAGNITUDE, rule_holds)
    np.testing.assert_array_equal(kinds[~rule_holds], KIND_MAG)
    n_learning = int(np.sum(rule_holds))
    assert 30 <= n_learning < len(kinds) - 50              # a phase, then vector samples
    assert np.all(rule_holds[:n_learning])                 # one switch, no way back
    assert 0.08 * n_learning < len(entered) < 0.2 * n_learning


@pytest.mark.parametrize("layout", NO_MB_LAYOUTS, ids=layout_id)
@pytest.mark.parametrize("fusion", [MAG_FUSION_VECTOR, MAG_FUSION_HEADING],
                         ids=["vector", "heading"])
def test_layouts_without_mag_bias_never_learn(layout, fusion):
    """No kMagBias: no step 0, even with a field-error block of 10 uT: the first sample is the
    block of the mode (2 or 3), followed in heading mode by the field-strength block of step 6
    when the layout has the field-error block; a stale sample takes the mode's kind."""
    params = make_params(layout, mag_fusion=fusion, field_error_sigma_T=np.full(3, 10e-6))
    P0 = np.diag(block_sigmas(layout, params) ** 2)
    init = make_init(layout, params, P0)
    nav = push_one(params, init, sample_of(hard_iron_T=np.zeros(3)))
    kinds = list(nav.records[:, 1])
    if fusion == MAG_FUSION_VECTOR:
        assert kinds == [KIND_MAG]
    elif layout.has("field_error"):
        assert kinds == [KIND_MAG_HEADING, KIND_MAG_MAGNITUDE]
    else:
        assert kinds == [KIND_MAG_HEADING]
    stale = push_one(params, init, sample_of(), t_s=T0 - 1.0).records
    assert stale.shape == (1, 10) and stale[0, 2] == STATUS_STALE
    assert stale[0, 1] == (KIND_MAG if fusion == MAG_FUSION_VECTOR else KIND_MAG_HEADING)


# ---- (c) heading mode with magnetometer blocks ---------------------------------------------------
LEARNED_SIGMA_T = 0.5e-6          # below 0.1 x 23 uT = 2.3 uT: learned


@pytest.mark.parametrize("layout", MAG_LAYOUTS, ids=layout_id)
def test_heading_mode_leaves_two_records(layout):
    """A learned hard iron (0.5 uT), correlations between every pair of states, yaw and tilt
    errors, a hard iron and a field error the estimates do not hold. One sample in heading
    mode: records kind 3 then kind 4, both status 1, at the sample's time. The first is the
    heading block at the estimates before (K = 0 on kAtt+0, kAtt+1), the second the
    field-strength block at the estimates after the heading update and its feedback; the
    result is the two Joseph updates in turn, to rounding. Built at the estimates before, the
    second block's z would differ by far more than the tolerance."""
    params = make_params(layout, mag_fusion=MAG_FUSION_HEADING)
    P0 = correlated_P0(layout, params, LEARNED_SIGMA_T)
    init = make_init(layout, params, P0)
    m_b = sample_of()
    nav = push_one(params, init, m_b)
    rec = nav.records
    assert rec.shape == (2, 10)

    est0 = estimates_of(Navigator(params, init, t0_s=T0))
    z, H_, R = measurements.magnetometer_heading(nav_state(est0), m_b - est0["bm"],
                                                 M_N_MODEL + est0["en"], params.mag_white_T,
                                                 params.field_error_sigma_T, layout)
    assert_record(rec[0], T0, KIND_MAG_HEADING, STATUS_USED, z, *statistics(P0, z, H_, R))
    x, P1 = joseph(P0, z, H_, R, no_gain=(K_ATT + 0, K_ATT + 1))
    est1 = feedback(est0, x, layout)
    z1, H1, R1 = field_strength_block(est1, m_b, M_N_MODEL, layout, P1)
    assert_record(rec[1], T0, KIND_MAG_MAGNITUDE, STATUS_USED, z1, *statistics(P1, z1, H1, R1))
    x, P2 = joseph(P1, z1, H1, R1)
    assert_estimates_close(nav, feedback(est1, x, layout))
    assert_covariance_close(nav.P, P2, np.sqrt(np.diag(P0)))
    z_before = field_strength_block(est0, m_b, M_N_MODEL, layout, P0)[0]
    assert abs(z_before[0] - z1[0]) > 1e4 * 1e-12 * np.linalg.norm(M_N_MODEL)


@pytest.mark.parametrize("layout", NO_MAG_LAYOUTS, ids=layout_id)
def test_heading_mode_without_mag_blocks_leaves_one_record(layout):
    params = make_params(layout, mag_fusion=MAG_FUSION_HEADING)
    init = make_init(layout, params, correlated_P0(layout, params, LEARNED_SIGMA_T))
    rec = push_one(params, init, sample_of(hard_iron_T=np.zeros(3))).records
    assert rec.shape == (1, 10) and rec[0, 1] == KIND_MAG_HEADING and rec[0, 2] == STATUS_USED


@pytest.mark.parametrize("layout", MAG_LAYOUTS, ids=layout_id)
def test_vector_mode_leaves_one_record(layout):
    params = make_params(layout, mag_fusion=MAG_FUSION_VECTOR)
    init = make_init(layout, params, correlated_P0(layout, params, LEARNED_SIGMA_T))
    rec = push_one(params, init, sample_of()).records
    assert rec.shape == (1, 10) and rec[0, 1] == KIND_MAG and rec[0, 2] == STATUS_USED


def test_heading_mode_statuses_of_the_two_blocks():
    """Step 6's status: that of checks 1 and 2 (2 or 3 when they failed: both records, nothing
    changes), else the chi-square gate mag_heading_nis_gate of each block on its own. A heading
    block rejected by its gate is still followed by the field-strength block, built at the
    unchanged estimates and used; a field-strength block over the gate is rejected after a
    used heading block; mag_nis_gate does not gate either."""
    layout = BOTH
    params = make_params(layout, mag_fusion=MAG_FUSION_HEADING, mag_dip_gate_rad=np.radians(5.0))
    P0 = correlated_P0(layout, params, LEARNED_SIGMA_T)
    init = make_init(layout, params, P0)
    est0 = estimates_of(Navigator(params, init, t0_s=T0))
    for m_b, status in ((sample_of(scale=1.3), STATUS_GATED_MAGNITUDE),
                        (sample_of(field_rotation=dip_rotation(np.radians(8.0))),
                         STATUS_GATED_DIP)):
        nav = push_one(params, init, m_b)
        rec = nav.records
        assert list(rec[:, 1]) == [KIND_MAG_HEADING, KIND_MAG_MAGNITUDE]
        assert list(rec[:, 2]) == [status, status]
        z, H_, R = field_strength_block(est0, m_b, M_N_MODEL, layout, P0)
        assert_record(rec[1], T0, KIND_MAG_MAGNITUDE, status, z, *statistics(P0, z, H_, R))
        np.testing.assert_array_equal(nav.P, P0)
        assert_estimates_close(nav, est0, rtol=0)

    gate = 6.63
    # 20 deg of azimuth: the heading nis far above the gate; with the hard iron and the field
    # error the estimates hold, the field strength at its noise
    held = dict(hard_iron_T=INIT_ESTIMATES["mag_bias_T"],
                field_error_T=INIT_ESTIMATES["field_error_T"])
    m_b = sample_of(field_rotation=dcm_from_euler(0.0, 0.0, np.radians(20.0)), **held)
    for changes in (dict(mag_heading_nis_gate=gate), dict(mag_heading_nis_gate=gate,
                                                          mag_nis_gate=1e-9)):
        nav = push_one(dataclasses.replace(params, **changes), init, m_b)
        rec = nav.records
        assert list(rec[:, 1]) == [KIND_MAG_HEADING, KIND_MAG_MAGNITUDE]
        assert list(rec[:, 2]) == [STATUS_GATED, STATUS_USED]
        assert rec[0, 9] > gate and rec[1, 9] < 0.1
        z, H_, R = field_strength_block(est0, m_b, M_N_MODEL, layout, P0)
        assert_record(rec[1], T0, KIND_MAG_MAGNITUDE, STATUS_USED, z, *statistics(P0, z, H_, R))
        x, P1 = joseph(P0, z, H_, R)
        assert_estimates_close(nav, feedback(est0, x, layout))
    # 6 % too large (within the 10 % magnitude check), the right azimuth: the field-strength
    # nis over the gate, the heading nis under it
    m_b = sample_of(scale=1.06, **held)
    nav = push_one(dataclasses.replace(params, mag_heading_nis_gate=gate), init, m_b)
    rec = nav.records
    assert list(rec[:, 2]) == [STATUS_USED, STATUS_GATED]
    assert rec[0, 9] < gate < rec[1, 9]


def test_heading_mode_batch_records():
    """A batch run in heading mode with both magnetometer blocks (14 s of the turning
    scenario; the learning phase, the sphere fit of §5a step 0, takes about 10 s): per
    sample one record (kind 4) while learning, then two (kinds 3, 4, in this order, at the
    sample's time); the innovations fit the 2 n_gnss + 2 n_mag of §8."""
    layout = BOTH
    params = make_params(layout, mag_fusion=MAG_FUSION_HEADING)
    imu, gnss, mag = turning_inputs(14.0, seed=5)
    init = make_init(layout, params, np.diag(block_sigmas(layout, params) ** 2), C0=C_true(T0))
    rec = run_batch(params, init, imu, gnss, mag)["innovations"]
    assert len(rec) <= 2 * len(gnss) + 2 * len(mag)
    n_gnss_rec = np.sum(np.isin(rec[:, 1], [KIND_GNSS_POSITION, KIND_GNSS_VELOCITY]))
    assert n_gnss_rec == 2 * len(gnss)
    mag_rec = rec[rec[:, 1] >= KIND_MAG]
    per_sample = [tuple(mag_rec[mag_rec[:, 0] == t, 1]) for t in mag[:, 0]]
    learning = (KIND_MAG_MAGNITUDE,)
    heading = (KIND_MAG_HEADING, KIND_MAG_MAGNITUDE)
    n_learning = per_sample.index(heading)
    assert n_learning > 0 and set(per_sample[:n_learning]) == {learning}
    assert set(per_sample[n_learning:]) == {heading} and len(mag) - n_learning >= 20
    assert len(rec) == n_gnss_rec + n_learning + 2 * (len(mag) - n_learning)


# ---- (d) the scenario ----------------------------------------------------------------------------
def test_turning_vehicle_learns_the_hard_iron_and_the_heading():
    """Level ground, 10 deg/s in yaw, GNSS position and velocity at 1 Hz, magnetometer at 10 Hz
    (0.4 uT), a 5 uT hard iron against a 10 uT prior, yaw 2 deg off (3 deg prior), 60 s,
    vector mode. The learning phase (the sphere fit of §5a step 0, a sample entering every
    3.6-3.8 deg of direction, max(2 deg, 8 sigma_mag / |m_b|)) takes the first 9.5 s here; no
    magnetometer information reaches the INS during it: up to the switch the navigation is
    that of the same run without the magnetometer (use_mag = False), exactly (the yaw drifts
    there only as INS/GNSS make it), and the first vector sample moves it (by 0.28 deg here).
    At the end of the learning phase (the state just before the first vector sample) the hard
    iron is within 3 sigma of the truth on every axis; from then on, at every IMU row, the hard
    iron and the yaw are within 3 sigma; at the end the hard-iron sigma has fallen below 0.1 uT
    and the yaw sigma below 0.2 deg.
    Observed on seeds 0-19 (worst |error| / sigma over the three axes): the switch at
    9.2-10.2 s; the first vector sample moves the yaw by 0.01-5.4 deg (median 1.5); at the
    switch the hard iron 0.4-2.0 sigma (none above 3; with the field-strength Kalman block of
    an earlier note 2.8-5.6, above 3 on 19 of 20) and the yaw 0.4-0.8; after the switch the
    hard iron at most 2.8 and the yaw at most 2.6 sigma (none above 3; that earlier note: all
    20 and 17 of 20 left 3 sigma, up to 5.6 and 4.8); at 60 s the hard iron at most 1.5, the
    yaw 1.7, the sigmas 0.039 uT and 0.095 deg. The vertical (body z) hard iron, which a level
    turn hardly shows, is biased at the switch: its error / sigma is positive on all 20 seeds,
    +0.04 to +1.8, +0.8 on average (+1.7 with the former fixed 2 deg spacing; the regressor a
    holds the sample's noise, which correlates with y; see the report on §5a step 0); the
    horizontal axes are not."""
    layout = MB
    params = make_params(layout)
    imu, gnss, mag = turning_inputs(60.0, seed=0)
    init = make_init(layout, params, np.diag(block_sigmas(layout, params) ** 2),
                     dtilt_rad=(0.0, 0.0), C0=C_true(T0))
    out = run_batch(params, init, imu, gnss, mag)
    rec = out["innovations"]
    mag_rec = rec[rec[:, 1] >= KIND_MAG]
    assert len(mag_rec) == len(mag)
    learning = mag_rec[:, 1] == KIND_MAG_MAGNITUDE
    n_learning = int(np.sum(learning))
    assert np.all(learning[:n_learning]) and not np.any(learning[n_learning:])
    t_switch = mag_rec[n_learning, 0] - T0
    assert 7.0 < t_switch < 12.0
    k_switch = int(round(t_switch / IMU_DT))     # the row of the first vector sample
    no_mag = run_batch(dataclasses.replace(params, use_mag=False), init, imu, gnss, mag)
    np.testing.assert_array_equal(out["nav"][:k_switch], no_mag["nav"][:k_switch])
    np.testing.assert_array_equal(out["bias"][:k_switch], no_mag["bias"][:k_switch])
    assert abs(out["nav"][k_switch, 9] - no_mag["nav"][k_switch, 9]) > np.radians(0.1)
    err = out["extra"] - HARD_IRON_T
    sigma = out["std"][:, layout["mag_bias"]]
    yaw, yaw_sigma = yaw_error_rad(out["nav"]), out["std"][:, layout.k_att + 2]
    assert np.all(np.abs(err[k_switch - 1]) <= 3 * sigma[k_switch - 1]), (
        err[k_switch - 1] / sigma[k_switch - 1])
    after = slice(k_switch, None)
    assert np.all(np.abs(err[after]) <= 3 * sigma[after]), np.max(np.abs(err / sigma)[after])
    assert np.all(np.abs(yaw[after]) <= 3 * yaw_sigma[after]), np.max(np.abs(yaw / yaw_sigma))
    assert np.all(sigma[-1] < 0.1e-6)
    assert yaw_sigma[-1] < np.radians(0.2)


# ---- (e) stale samples ---------------------------------------------------------------------------
@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
@pytest.mark.parametrize("fusion", [MAG_FUSION_VECTOR, MAG_FUSION_HEADING, MAG_FUSION_AUTO],
                         ids=["vector", "heading", "auto"])
def test_stale_sample_has_the_kind_of_its_first_block_now(layout, fusion):
    """§8: one record, status -1, z, S, nis NaN; kind 4 while the hard iron is not learned
    (10 uT prior, layouts with kMagBias), else 3 in heading mode, else 2 (auto starts in
    vector) - one record even where a sample now would leave two."""
    params = make_params(layout, mag_fusion=fusion)
    for sigma_T in (PRIOR_HARD_IRON_T, LEARNED_SIGMA_T):
        init = make_init(layout, params, np.diag(block_sigmas(layout, params, sigma_T) ** 2))
        rec = push_one(params, init, sample_of(), t_s=T0 - 0.5).records
        assert rec.shape == (1, 10) and rec[0, 0] == T0 - 0.5 and rec[0, 2] == STATUS_STALE
        assert np.all(np.isnan(rec[0, 3:]))
        if layout.has("mag_bias") and sigma_T == PRIOR_HARD_IRON_T:
            assert rec[0, 1] == KIND_MAG_MAGNITUDE
        elif fusion == MAG_FUSION_HEADING:
            assert rec[0, 1] == KIND_MAG_HEADING
        else:
            assert rec[0, 1] == KIND_MAG


def test_stale_kind_follows_the_state_now():
    """The kind is decided on the state when the stale sample arrives: the P now (kind 4 in a
    run before the switch, 2 after it), the mode now (auto: 3 once the mode is heading), and
    the stale sample's own m_n_hat (its model field plus en_hat now): with a hard-iron sigma of
    1.6 uT, learned against a 23 uT horizontal field (threshold 2.3 uT) but not against 10 uT
    (threshold 1.0 uT). A stale sample touches no fit: the fused samples' records are those
    of the same run without the stale ones."""
    layout = MB
    params = make_params(layout)
    init = make_init(layout, params, np.diag(block_sigmas(layout, params) ** 2), C0=C_true(T0))
    imu, gnss, mag = turning_inputs(12.0, seed=3)
    nav = Navigator(params, init, t0_s=T0)
    kinds_stale, expected = [], []
    i_mag = 0
    for k in range(1, len(imu)):
        t_k = imu[k, 0]
        while i_mag < len(mag) and mag[i_mag, 0] <= t_k:
            nav.push_mag(mag[i_mag, 0], mag[i_mag, 1:4], mag[i_mag, 4:7])
            i_mag += 1
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7])
        if k % 10 == 5:
            rule = learning_rule(nav.P, nav.C_nb, mag[0, 4:7], layout,
                                 params.mag_learned_fraction)
            expected.append(KIND_MAG_MAGNITUDE if rule else KIND_MAG)
            nav.push_mag(t_k - 0.05, mag[0, 1:4], mag[0, 4:7])          # stale
            assert nav.records[-1, 2] == STATUS_STALE
            kinds_stale.append(nav.records[-1, 1])
    np.testing.assert_array_equal(kinds_stale, expected)
    assert set(kinds_stale) == {KIND_MAG_MAGNITUDE, KIND_MAG}
    # and the stale samples changed nothing: the kinds of the fused samples are those of the
    # same run without them
    fused = nav.records[nav.records[:, 2] != STATUS_STALE]
    plain = run_batch(params, init, imu, np.zeros((0, 13)), mag)["innovations"]
    np.testing.assert_array_equal(fused, plain)

    # the sample's own field
    sigma = SIGMA_BETWEEN_T
    init = make_init(layout, params, np.diag(block_sigmas(layout, params, sigma) ** 2))
    weak = np.array([10.0e-6, 0.0, 50.0e-6])
    assert learned_threshold_T(params, weak) < sigma < learned_threshold_T(params)
    assert push_one(params, init, sample_of(), t_s=T0 - 1.0).records[0, 1] == KIND_MAG
    rec = push_one(params, init, sample_of(), t_s=T0 - 1.0, m_n=weak).records
    assert rec[0, 1] == KIND_MAG_MAGNITUDE

    # the mode now: auto, taken to heading by a sample 40 deg off in azimuth (1 s after the
    # initial state, a 1 s window: alpha = 1)
    auto = make_params(layout, mag_fusion=MAG_FUSION_AUTO, mag_auto_window_s=1.0)
    init = make_init(layout, auto, np.diag(block_sigmas(layout, auto, LEARNED_SIGMA_T) ** 2))
    nav = push_one_later(auto, init, sample_of(field_rotation=YAW_TURNED))
    assert nav.mag_mode == MAG_FUSION_HEADING
    nav.push_mag(T0, sample_of(), M_N_MODEL)
    assert nav.records[-1, 1] == KIND_MAG_HEADING and nav.records[-1, 2] == STATUS_STALE
