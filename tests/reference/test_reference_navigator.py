"""The navigator (docs/algorithm.md §7-8): closed loop on perfect data, streaming = batch,
measurements applied at their own time, and the stale / tolerance / gating rules."""
import dataclasses

import numpy as np
import pytest

from insfusion.params import (GNSS_COLUMNS, IMU_COLUMNS, INNOVATION_COLUMNS, KIND_GNSS_POSITION,
                              KIND_GNSS_VELOCITY, KIND_MAG, MAG_COLUMNS, NAV_COLUMNS,
                              STATUS_GATED, STATUS_GATED_MAGNITUDE, STATUS_STALE, STATUS_USED,
                              FilterParams, InitialState)
from insfusion.reference import Navigator, earth, run_batch
from insfusion.reference import error_model as em
from insfusion.reference.navigator import PENDING_CAPACITY
from insfusion.reference.rotation import dcm_from_euler, quat_from_dcm

# ---- truth: constant speed due east along the equator, level, heading east --------------------
# (derived in test_reference_mechanization: omega_ib_b = C_bn [omega_e + u/(N+h), 0, 0],
#  f_n = [0, 0, (2 omega_e + u/(N+h)) u - gamma]; the increments are exact)
U, H0, LON0, T0 = 20.0, 100.0, 0.5, 1000.0
N_EQ = earth.radii(0.0)[1]
M_EQ = earth.radii(0.0)[0]
C_NB = dcm_from_euler(0.0, 0.0, np.pi / 2)
V_N = np.array([0.0, U, 0.0])
OMEGA_IB_B = C_NB.T @ np.array([earth.OMEGA_E_RAD_S + U / (N_EQ + H0), 0.0, 0.0])
F_B = C_NB.T @ np.array([0.0, 0.0, (2 * earth.OMEGA_E_RAD_S + U / (N_EQ + H0)) * U
                         - earth.gravity(0.0, H0)])
LEVER_B = np.array([0.5, -0.2, -1.0])
M_N = np.array([28e-6, -1e-6, 12e-6])
IMU_DT = 0.01


def true_lon(t):
    return LON0 + U * (t - T0) / (N_EQ + H0)


def make_imu(duration_s, rng=None, gyro_noise=0.0, accel_noise=0.0):
    t = T0 + IMU_DT * np.arange(int(round(duration_s / IMU_DT)) + 1)
    imu = np.zeros((len(t), 7))
    imu[:, 0] = t
    imu[1:, 1:4] = OMEGA_IB_B * IMU_DT
    imu[1:, 4:7] = F_B * IMU_DT
    if rng is not None:
        imu[1:, 1:4] += gyro_noise * IMU_DT * rng.normal(size=(len(t) - 1, 3))
        imu[1:, 4:7] += accel_noise * IMU_DT * rng.normal(size=(len(t) - 1, 3))
    return imu


def make_gnss(times, rng=None, pos_noise_m=0.0, vel_noise=0.0, with_velocity=True):
    """Antenna fixes: truth moved by C_nb l_b (NED metres, first order); the body does not turn
    relative to NED, so the antenna velocity is v_n."""
    lever_n = C_NB @ LEVER_B
    gnss = np.zeros((len(times), 13))
    gnss[:, 0] = times
    err = np.zeros((len(times), 3))
    if rng is not None:
        err = pos_noise_m * rng.normal(size=(len(times), 3))
    gnss[:, 1] = (lever_n[0] + err[:, 0]) / (M_EQ + H0)
    gnss[:, 2] = true_lon(np.asarray(times)) + (lever_n[1] + err[:, 1]) / (N_EQ + H0)
    gnss[:, 3] = H0 - lever_n[2] - err[:, 2]
    gnss[:, 4:7] = V_N if with_velocity else np.nan
    if rng is not None and with_velocity:
        gnss[:, 4:7] += vel_noise * rng.normal(size=(len(times), 3))
    gnss[:, 7:10] = [1.0, 1.0, 1.5]
    gnss[:, 10:13] = 0.1
    return gnss


def make_mag(times, rng=None, noise_T=0.0):
    mag = np.zeros((len(times), 7))
    mag[:, 0] = times
    mag[:, 1:4] = C_NB.T @ M_N
    if rng is not None:
        mag[:, 1:4] += noise_T * rng.normal(size=(len(times), 3))
    mag[:, 4:7] = M_N
    return mag


def make_params(**changes):
    p = FilterParams(imu_rate_hz=100.0, gyro_white_rad_s=np.radians(0.1),
                     accel_white_m_s2=0.05, gyro_markov_sigma_rad_s=np.radians(0.04),
                     gyro_markov_time_s=3600.0, accel_markov_sigma_m_s2=0.03,
                     accel_markov_time_s=3600.0, mag_white_T=0.4e-6, mag_gate_fraction=0.10,
                     lever_arm_b_m=LEVER_B.copy())
    return dataclasses.replace(p, **changes)


def make_init(dr_ned_m=(0.0, 0.0, 0.0), dv_n=(0.0, 0.0, 0.0), dyaw_rad=0.0):
    """Initial state = truth at T0 perturbed by the §0 error (dr, dv, a yaw error)."""
    sig = np.concatenate([np.full(3, 3.0), np.full(3, 0.3), np.radians([1.0, 1.0, 3.0]),
                          np.full(3, np.radians(0.2)), np.full(3, 0.08)])
    dr = np.asarray(dr_ned_m, dtype=float)
    return InitialState(lat_rad=dr[0] / (M_EQ + H0), lon_rad=LON0 + dr[1] / (N_EQ + H0),
                        height_m=H0 - dr[2], vel_n_m_s=V_N + np.asarray(dv_n),
                        q_nb=quat_from_dcm(dcm_from_euler(0.0, 0.0, np.pi / 2 + dyaw_rad)),
                        P0=np.diag(sig**2))


def position_error_m(nav):
    """NED error (m) of nav rows against the truth."""
    return np.column_stack([nav[:, 1] * (M_EQ + H0),
                            (nav[:, 2] - true_lon(nav[:, 0])) * (N_EQ + H0),
                            -(nav[:, 3] - H0)])


def gnss_times(duration_s, offset_s=0.0037):
    return T0 + offset_s + np.arange(int(duration_s))


# ---- closed loop on perfect data ------------------------------------------------------------
def test_perfect_data_stays_on_truth():
    imu = make_imu(60.0)
    gnss = make_gnss(gnss_times(60.0))
    mag = make_mag(imu[::10, 0])
    out = run_batch(make_params(), make_init(), imu, gnss, mag)
    nav = out["nav"]
    assert nav.shape == (len(imu), len(NAV_COLUMNS))
    np.testing.assert_array_equal(nav[:, 0], imu[:, 0])
    # the lever arm is modelled to first order: z = O(|l|^2 / R) ~ 1e-7 m at truth
    assert np.max(np.abs(position_error_m(nav))) < 1e-5
    assert np.max(np.abs(nav[:, 4:7] - V_N)) < 1e-6
    assert np.max(np.abs(nav[:, 7:10] - [0.0, 0.0, np.pi / 2])) < 1e-8
    np.testing.assert_allclose(out["bias"], 0.0, atol=1e-8)
    rec = out["innovations"]
    assert np.all(rec[:, 2] == STATUS_USED)
    assert np.sum(rec[:, 1] == KIND_GNSS_POSITION) == 60 == np.sum(rec[:, 1] == KIND_GNSS_VELOCITY)
    assert np.sum(rec[:, 1] == KIND_MAG) == len(mag)
    assert np.max(np.abs(rec[:, 3:6])) < 1e-5


def test_closed_loop_corrects_initial_errors():
    """Feedback signs (§7): an initial error of 8 m, 0.5 m/s and 2 deg of yaw is removed by
    perfect GNSS and magnetometer data."""
    imu = make_imu(120.0)
    out = run_batch(make_params(), make_init(dr_ned_m=(6.0, -5.0, 3.0), dv_n=(0.3, -0.4, 0.1),
                                             dyaw_rad=np.radians(2.0)),
                    imu, make_gnss(gnss_times(120.0)), make_mag(imu[::10, 0]))
    nav = out["nav"]
    err0 = position_error_m(nav[:1])[0]
    assert np.linalg.norm(err0) == pytest.approx(np.sqrt(36 + 25 + 9), rel=1e-9)
    assert np.max(np.abs(position_error_m(nav[-500:]))) < 0.05
    assert np.max(np.abs(nav[-500:, 4:7] - V_N)) < 0.01
    assert np.max(np.abs(nav[-500:, 9] - np.pi / 2)) < np.radians(0.05)
    # the filter's own 1-sigma has shrunk with it
    assert np.all(out["std"][-1, em.POS] < 0.5)


# ---- batch output layout --------------------------------------------------------------------
def test_batch_output_layout():
    rng = np.random.default_rng(5)
    imu = make_imu(5.0, rng, 0.01, 0.05)
    out = run_batch(make_params(), make_init(), imu, make_gnss(gnss_times(5.0), rng, 1.0, 0.1),
                    make_mag(imu[::10, 0], rng, 0.4e-6))
    n = len(imu)
    assert out["std"].shape == (n, 15)
    assert out["cov_blocks"].shape == (n, 3, 3, 3)
    assert out["bias"].shape == (n, 6)
    assert out["innovations"].shape[1] == len(INNOVATION_COLUMNS)
    for block, idx in enumerate([em.POS, em.VEL, em.ATT]):
        block_diag = np.diagonal(out["cov_blocks"][:, block], axis1=1, axis2=2)
        np.testing.assert_allclose(np.sqrt(block_diag), out["std"][:, idx], rtol=1e-15)
    assert len(IMU_COLUMNS) == imu.shape[1] and len(GNSS_COLUMNS) == 13 and len(MAG_COLUMNS) == 7
    # empty measurement arrays are accepted
    out = run_batch(make_params(), make_init(), imu, np.zeros((0, 13)), np.zeros((0, 7)))
    assert out["innovations"].shape == (0, len(INNOVATION_COLUMNS))
    # free inertial: the covariance grows
    assert np.all(out["std"][-1, em.POS] > out["std"][0, em.POS])


# ---- streaming = batch ----------------------------------------------------------------------
def test_streaming_equals_batch():
    rng = np.random.default_rng(11)
    imu = make_imu(20.0, rng, 0.02, 0.05)
    gnss = make_gnss(gnss_times(20.0), rng, 1.0, 0.1)
    gnss[3, 4:7] = np.nan  # one fix without velocity
    mag = make_mag(imu[::10, 0] + 0.004, rng, 0.4e-6)
    params = make_params()
    init = make_init(dr_ned_m=(2.0, -1.0, 1.0))
    out = run_batch(params, init, imu, gnss, mag)

    # Stream with the GNSS fixes pushed 3 s ahead of time (they wait in the pending queue) and
    # the magnetometer samples just before the IMU sample that covers them.
    nav = Navigator(params, init, t0_s=imu[0, 0])
    rows = [nav.nav_row()]
    i_gnss = i_mag = 0
    for k in range(1, len(imu)):
        t_k = imu[k, 0]
        while i_gnss < len(gnss) and gnss[i_gnss, 0] <= t_k + 3.0:
            g = gnss[i_gnss]
            nav.push_gnss(g[0], g[1], g[2], g[3], g[4:7], g[7:10], g[10:13])
            i_gnss += 1
        while i_mag < len(mag) and mag[i_mag, 0] <= t_k + params.time_tolerance_s:
            nav.push_mag(mag[i_mag, 0], mag[i_mag, 1:4], mag[i_mag, 4:7])
            i_mag += 1
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7])
        rows.append(nav.nav_row())
    np.testing.assert_array_equal(np.array(rows), out["nav"])
    np.testing.assert_array_equal(nav.records, out["innovations"])
    np.testing.assert_array_equal(np.sqrt(np.diag(nav.P)), out["std"][-1])
    np.testing.assert_array_equal(np.concatenate([nav.gyro_bias_rad_s, nav.accel_bias_m_s2]),
                                  out["bias"][-1])
    rec = out["innovations"]
    assert np.sum(rec[:, 1] == KIND_GNSS_VELOCITY) == len(gnss) - 1


# ---- a measurement between two IMU samples is applied at its own time -----------------------
def test_gnss_between_samples_is_applied_at_its_own_time():
    imu = make_imu(3.0)
    imu[1:, 4] += 0.02 * IMU_DT  # a small accelerometer error, so that the fix corrects something
    init = make_init(dr_ned_m=(2.0, 3.0, -1.0), dv_n=(0.2, -0.3, 0.05))
    params = make_params()
    k = 150                                  # the fix falls inside (t_k, t_k+1]
    t_m = imu[k, 0] + 0.4 * IMU_DT
    fix = make_gnss([t_m])[0]

    def run(fix_time, split_at=None):
        nav = Navigator(params, init, t0_s=imu[0, 0])
        for j in range(1, len(imu)):
            if j == k + 1 and split_at is not None:
                lam = (split_at - imu[k, 0]) / (imu[k + 1, 0] - imu[k, 0])
                nav.push_imu(split_at, lam * imu[j, 1:4], lam * imu[j, 4:7])
                nav.push_gnss(fix_time, *fix[1:4], fix[4:7], fix[7:10], fix[10:13])
                nav.push_imu(imu[j, 0], (1 - lam) * imu[j, 1:4], (1 - lam) * imu[j, 4:7])
                continue
            if j == k + 1:
                nav.push_gnss(fix_time, *fix[1:4], fix[4:7], fix[7:10], fix[10:13])
            nav.push_imu(imu[j, 0], imu[j, 1:4], imu[j, 4:7])
        return nav

    at_own_time = run(t_m)
    split_by_hand = run(t_m, split_at=t_m)
    at_next_sample = run(imu[k + 1, 0])
    for a, b in [(at_own_time.nav_row(), split_by_hand.nav_row()),
                 (at_own_time.P, split_by_hand.P),
                 (at_own_time.records, split_by_hand.records)]:
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)
    assert at_own_time.records[0, 0] == t_m
    # applied 6 ms late, the 20 m/s vehicle is 0.12 m further on: a clearly different result
    diff_m = np.abs(at_own_time.nav_row()[2] - at_next_sample.nav_row()[2]) * (N_EQ + H0)
    assert diff_m > 0.01
    assert np.max(np.abs(at_own_time.P - at_next_sample.P)) > 1e-6


def test_measurement_at_an_imu_time_is_not_split():
    """A fix within tol of an IMU time applies at that sample: same result as pushing it after
    the sample."""
    imu = make_imu(2.0)
    params = make_params()
    init = make_init(dr_ned_m=(2.0, 3.0, -1.0))
    k = 100
    fix = make_gnss([imu[k, 0] + 0.5e-6])[0]
    a = Navigator(params, init, t0_s=imu[0, 0])
    b = Navigator(params, init, t0_s=imu[0, 0])
    for j in range(1, len(imu)):
        if j == k:
            a.push_gnss(*fix[:4], fix[4:7], fix[7:10], fix[10:13])  # queued, due at this sample
        a.push_imu(imu[j, 0], imu[j, 1:4], imu[j, 4:7])
        b.push_imu(imu[j, 0], imu[j, 1:4], imu[j, 4:7])
        if j == k:
            b.push_gnss(*fix[:4], fix[4:7], fix[7:10], fix[10:13])  # |t_m - t| <= tol: at once
    np.testing.assert_array_equal(a.nav_row(), b.nav_row())
    np.testing.assert_array_equal(a.records, b.records)


# ---- stale, gating and the other rules of §8 -------------------------------------------------
def test_stale_and_late_measurements():
    imu = make_imu(3.0)
    tol = make_params().time_tolerance_s
    gnss = make_gnss([T0 - 1.0, T0, T0 + 1.5, T0 + 3.0 + 0.5 * tol, T0 + 3.5])
    gnss[0, 4:7] = np.nan
    mag = make_mag([T0 - 0.2, T0 + 0.5e-6, T0 + 1.0])
    out = run_batch(make_params(), make_init(), imu, gnss, mag)
    rec = out["innovations"]
    kinds_status = [(int(r[1]), int(r[2])) for r in rec]
    assert kinds_status == [
        (KIND_GNSS_POSITION, STATUS_STALE),                                  # T0 - 1, no velocity
        (KIND_GNSS_POSITION, STATUS_USED), (KIND_GNSS_VELOCITY, STATUS_USED),  # T0: at once
        (KIND_MAG, STATUS_STALE),                                            # T0 - 0.2
        (KIND_MAG, STATUS_USED),                                             # T0 + tol/2
        (KIND_MAG, STATUS_USED),                                             # T0 + 1.0
        (KIND_GNSS_POSITION, STATUS_USED), (KIND_GNSS_VELOCITY, STATUS_USED),  # T0 + 1.5
        (KIND_GNSS_POSITION, STATUS_USED), (KIND_GNSS_VELOCITY, STATUS_USED),  # last IMU + tol/2
    ]                                                                        # T0 + 3.5: dropped
    assert np.all(np.isnan(rec[[0, 3], 3:]))
    np.testing.assert_array_equal(rec[:, 0], [T0 - 1.0, T0, T0, T0 - 0.2, T0 + 0.5e-6, T0 + 1.0,
                                              T0 + 1.5, T0 + 1.5, gnss[3, 0], gnss[3, 0]])


def test_magnetometer_magnitude_gate_and_use_mag():
    imu = make_imu(1.0)
    mag = make_mag(T0 + np.array([0.1, 0.2, 0.3]))
    mag[1, 1:4] *= 1.2                        # 20 % too strong: rejected, still recorded
    out = run_batch(make_params(), make_init(), imu, np.zeros((0, 13)), mag)
    rec = out["innovations"]
    # §5a.5, §8: status 2 for the magnitude check (it was 0, "rejected by a gate", before §5a)
    np.testing.assert_array_equal(rec[:, 2], [STATUS_USED, STATUS_GATED_MAGNITUDE, STATUS_USED])
    np.testing.assert_allclose(rec[1, 3:6], -0.2 * C_NB.T @ M_N, rtol=1e-6)
    assert np.all(np.isfinite(rec[1, 6:10])) and rec[1, 9] > 0
    out = run_batch(make_params(use_mag=False), make_init(), imu, np.zeros((0, 13)), mag)
    assert out["innovations"].shape[0] == 0


def test_gnss_nis_gate():
    imu = make_imu(2.0)
    gnss = make_gnss([T0 + 0.5, T0 + 1.5])
    gnss[0, 1] += 50.0 / (M_EQ + H0)         # a 50 m outlier
    params = make_params(gnss_pos_nis_gate=16.27, gnss_vel_nis_gate=16.27)
    init = make_init()
    gated = run_batch(params, init, imu, gnss, np.zeros((0, 7)))
    rec = gated["innovations"]
    np.testing.assert_array_equal(rec[:, 2], [STATUS_GATED, STATUS_USED, STATUS_USED, STATUS_USED])
    assert rec[0, 9] > 16.27
    # the rejected block left the state alone: same as without that fix's position block
    reference = run_batch(params, init, imu, gnss[1:], np.zeros((0, 7)))
    ungated = run_batch(make_params(), init, imu, gnss, np.zeros((0, 7)))
    assert np.max(np.abs(position_error_m(gated["nav"]))) < 1e-4
    assert np.max(np.abs(position_error_m(ungated["nav"]))) > 1.0
    assert np.max(np.abs(position_error_m(reference["nav"]))) < 1e-4


def test_input_errors():
    nav = Navigator(make_params(), make_init(), t0_s=T0)
    with pytest.raises(ValueError):
        nav.push_imu(T0, np.zeros(3), np.zeros(3))
    fix = make_gnss([T0 + 1.0])[0]
    for i in range(PENDING_CAPACITY):
        nav.push_gnss(T0 + 1.0 + i, *fix[1:4], fix[4:7], fix[7:10], fix[10:13])
    with pytest.raises(RuntimeError):
        nav.push_mag(T0 + 0.5, C_NB.T @ M_N, M_N)


# ---- increment variance (§8) -----------------------------------------------------------------
VAR_ATT, VAR_VEL = 1e-6, 1e-4          # rad^2, (m/s)^2
SHORT_DT = 1e-3                        # one short IMU step: F dt is small (|F_vphi| dt ~ 1e-2)


def _p_after_short_step(var_att, var_vel, fix_at=None):
    """P after one IMU step of SHORT_DT from T0 along the truth, with a GNSS fix of 100 km sigma
    (it changes P by ~1e-9 relative) queued at fix_at so that the step is split there."""
    nav = Navigator(make_params(), make_init(), t0_s=T0)
    if fix_at is not None:
        fix = make_gnss([fix_at], with_velocity=False)[0]
        nav.push_gnss(*fix[:4], fix[4:7], [1e5, 1e5, 1e5], fix[10:13])
    nav.push_imu(T0 + SHORT_DT, OMEGA_IB_B * SHORT_DT, F_B * SHORT_DT, var_att=var_att,
                 var_vel=var_vel)
    if fix_at is not None:
        assert nav.records.shape[0] == 1 and nav.records[0, 0] == fix_at
    return nav.P


@pytest.mark.parametrize("fix_at", [None, T0 + 0.37 * SHORT_DT, T0 + 0.5e-6,
                                    T0 + SHORT_DT - 0.5e-6],
                         ids=["one-step", "split", "fix-within-tol-of-t", "fix-within-tol-of-t_k"])
def test_increment_variance_adds_var_to_the_attitude_and_velocity_diagonal(fix_at):
    """§8: over one short step the increment variance adds var_att to each attitude and var_vel
    to each velocity variance (the rest of Q goes through Phi: second order in F dt), however
    the step is split by a measurement; the other states get it only through F dt."""
    growth = _p_after_short_step(VAR_ATT, VAR_VEL, fix_at) - _p_after_short_step(0.0, 0.0, fix_at)
    np.testing.assert_allclose(np.diag(growth)[em.ATT], VAR_ATT, rtol=1e-6)
    np.testing.assert_allclose(np.diag(growth)[em.VEL], VAR_VEL, rtol=1e-6)
    # position picks up the velocity variance over the step only through Phi: between
    # var_vel dt^2 / 2 (one step, trapezoid) and var_vel dt^2
    assert np.all((np.diag(growth)[em.POS] > 0.3 * VAR_VEL * SHORT_DT**2)
                  & (np.diag(growth)[em.POS] < VAR_VEL * SHORT_DT**2))
    assert np.all(np.abs(np.diag(growth)[9:]) < 1e-20)
    assert np.allclose(growth, growth.T, rtol=0.0, atol=0.0)


def test_increment_variance_split_equals_one_step():
    """The whole interval adds var_att and var_vel however it is split (§8)."""
    one = _p_after_short_step(VAR_ATT, VAR_VEL) - _p_after_short_step(0.0, 0.0)
    t_m = T0 + 0.37 * SHORT_DT
    split = _p_after_short_step(VAR_ATT, VAR_VEL, t_m) - _p_after_short_step(0.0, 0.0, t_m)
    for block, var in ((em.ATT, VAR_ATT), (em.VEL, VAR_VEL)):
        np.testing.assert_allclose(split[block, block], one[block, block], rtol=0.0,
                                   atol=1e-6 * var)


def test_increment_variance_of_a_skipped_sliver_adds_nothing():
    """A step of at most tol is not propagated (§8): its variance is dropped with it."""
    nav = Navigator(make_params(), make_init(), t0_s=T0)
    nav.push_imu(T0 + 0.01, OMEGA_IB_B * 0.01, F_B * 0.01)
    P = nav.P
    nav.push_imu(T0 + 0.01 + 0.5e-6, OMEGA_IB_B * 0.5e-6, F_B * 0.5e-6, var_att=1.0, var_vel=1.0)
    np.testing.assert_array_equal(nav.P, P)


def test_batch_increment_variance():
    """§8-9: row k goes to push_imu of sample k, row 0 is ignored, all zeros = None exactly."""
    rng = np.random.default_rng(3)
    imu = make_imu(3.0, rng, 0.02, 0.05)
    gnss = make_gnss(gnss_times(3.0), rng, 1.0, 0.1)
    mag = make_mag(imu[::10, 0] + 0.004, rng, 0.4e-6)
    params, init = make_params(), make_init(dr_ned_m=(2.0, -1.0, 1.0))
    var = np.column_stack([rng.exponential(1e-7, len(imu)), rng.exponential(1e-5, len(imu))])
    var[rng.random(len(imu)) < 0.4] = 0.0
    var[0] = [0.5, 3.0]                                   # ignored: nothing is pushed for row 0
    out = run_batch(params, init, imu, gnss, mag, imu_increment_var=var)

    nav = Navigator(params, init, t0_s=imu[0, 0])
    rows, i_gnss, i_mag = [nav.nav_row()], 0, 0
    for k in range(1, len(imu)):
        t_k = imu[k, 0]
        while i_gnss < len(gnss) and gnss[i_gnss, 0] <= t_k + params.time_tolerance_s:
            nav.push_gnss(gnss[i_gnss, 0], *gnss[i_gnss, 1:4], gnss[i_gnss, 4:7],
                          gnss[i_gnss, 7:10], gnss[i_gnss, 10:13])
            i_gnss += 1
        while i_mag < len(mag) and mag[i_mag, 0] <= t_k + params.time_tolerance_s:
            nav.push_mag(mag[i_mag, 0], mag[i_mag, 1:4], mag[i_mag, 4:7])
            i_mag += 1
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7], *var[k])
        rows.append(nav.nav_row())
    np.testing.assert_array_equal(np.array(rows), out["nav"])
    np.testing.assert_array_equal(np.sqrt(np.diag(nav.P)), out["std"][-1])
    np.testing.assert_array_equal(nav.records, out["innovations"])

    plain = run_batch(params, init, imu, gnss, mag)
    zeros = run_batch(params, init, imu, gnss, mag, imu_increment_var=np.zeros((len(imu), 2)))
    for key in plain:
        np.testing.assert_array_equal(zeros[key], plain[key])
    assert np.all(out["std"][-1, em.ATT] > plain["std"][-1, em.ATT])
    assert np.all(out["std"][-1, em.VEL] > plain["std"][-1, em.VEL])


def test_increment_variance_input_errors():
    nav = Navigator(make_params(), make_init(), t0_s=T0)
    for kwargs, name in (({"var_att": -1e-12}, "var_att"), ({"var_vel": np.nan}, "var_vel"),
                         ({"var_att": np.inf}, "var_att"), ({"var_vel": -np.inf}, "var_vel")):
        with pytest.raises(ValueError, match=name):
            nav.push_imu(T0 + 0.01, np.zeros(3), np.zeros(3), **kwargs)
    assert nav.t_s == T0                                  # rejected before anything changed
    imu = make_imu(0.1)
    args = (make_params(), make_init(), imu, np.zeros((0, 13)), np.zeros((0, 7)))
    var = np.zeros((len(imu), 2))
    for bad, match in ((np.zeros((len(imu) - 1, 2)), r"imu_increment_var: shape"),
                       (np.zeros((len(imu), 3)), r"imu_increment_var: shape"),
                       (np.zeros(len(imu)), r"imu_increment_var: shape"),
                       (_with(var, (4, 1), -1e-9), r"imu_increment_var: row 4, column 1"),
                       (_with(var, (7, 0), np.nan), r"imu_increment_var: row 7, column 0"),
                       (_with(var, (0, 0), np.inf), r"imu_increment_var: row 0, column 0")):
        with pytest.raises(ValueError, match=match):
            run_batch(*args, imu_increment_var=bad)


def _with(a, index, value):
    a = a.copy()
    a[index] = value
    return a
