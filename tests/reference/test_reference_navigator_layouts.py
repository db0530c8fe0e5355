"""The navigator for every state layout (docs/algorithm.md §0.1, §3, §5a, §7, §8): outputs and
records, compensation with the scale estimates, feedback of every estimate, the heading update's
untouched roll and pitch, the auto mode on a field with a direction error, and the magnetometer
blocks learning a hard iron and covering a field-model error.

Truth: a vehicle at rest on the rotating Earth, tilted and turning in yaw at 6 deg/s (one turn a
minute). Its increments are built so that the §3 mechanization reproduces the truth exactly
(the coning and sculling terms inverted step by step), so any error of the INS comes from the
sensor errors a test puts in: the filter is tested, not the mechanization (tested on its own in
test_reference_mechanization).
"""
import dataclasses
from functools import lru_cache

import numpy as np
import pytest

from insfusion.params import (KIND_MAG, KIND_MAG_HEADING,
                              KIND_MAG_MAGNITUDE, MAG_FUSION_AUTO, MAG_FUSION_HEADING,
                              MAG_FUSION_VECTOR, STATUS_GATED, STATUS_GATED_DIP,
                              STATUS_GATED_MAGNITUDE, STATUS_STALE, STATUS_USED, FilterParams,
                              InitialState)
from insfusion.reference import Navigator, earth, run_batch
import turning_truth as truth
from insfusion.reference.layout import ALL_LAYOUTS, LAYOUT_15, Layout
from insfusion.reference.rotation import (dcm_from_euler, quat_from_dcm)
from turning_truth import H, IMU_DT, LAT, LON, M_N_MODEL, T0, dip_rotation, layout_id

# ---- truth ----------------------------------------------------------------------------------
ROLL, PITCH = np.radians(3.0), np.radians(-2.0)
YAW_RATE = 2 * np.pi / 60.0                      # rad/s
FULL = ALL_LAYOUTS[-1]


def C_true(t):
    return truth.C_true(t, YAW_RATE, ROLL, PITCH)


def exact_increments(n):
    return truth.exact_increments(n, YAW_RATE, ROLL, PITCH)


def make_imu(duration_s, rng=None, gyro_noise=0.0, accel_noise=0.0, gyro_bias=np.zeros(3),
             gyro_scale=np.zeros(3), accel_scale=np.zeros(3)):
    """Raw increments of the §0.1 sensor models: (1 + s) ⊙ true + b dt + white noise (rate
    sigma per sample times dt)."""
    n = int(round(duration_s / IMU_DT)) + 1
    t, dtheta, dvel = exact_increments(n)
    imu = np.zeros((n, 7))
    imu[:, 0] = t
    imu[1:, 1:4] = (1 + gyro_scale) * dtheta[1:] + gyro_bias * IMU_DT
    imu[1:, 4:7] = (1 + accel_scale) * dvel[1:]
    if rng is not None:
        imu[1:, 1:4] += gyro_noise * IMU_DT * rng.normal(size=(n - 1, 3))
        imu[1:, 4:7] += accel_noise * IMU_DT * rng.normal(size=(n - 1, 3))
    return imu


def make_gnss(times, rng=None, pos_noise_m=0.5, vel_noise=0.05):
    """Fixes of the vehicle at rest (no lever arm)."""
    M, N = earth.radii(LAT)
    gnss = np.zeros((len(times), 13))
    gnss[:, 0] = times
    err, verr = np.zeros((len(times), 3)), np.zeros((len(times), 3))
    if rng is not None:
        err = pos_noise_m * rng.normal(size=(len(times), 3))
        verr = vel_noise * rng.normal(size=(len(times), 3))
    gnss[:, 1] = LAT + err[:, 0] / (M + H)
    gnss[:, 2] = LON + err[:, 1] / ((N + H) * np.cos(LAT))
    gnss[:, 3] = H - err[:, 2]
    gnss[:, 4:7] = verr
    gnss[:, 7:10] = pos_noise_m
    gnss[:, 10:13] = vel_noise
    return gnss


def make_mag(times, rng=None, noise_T=0.0, field_error_T=np.zeros(3), hard_iron_T=np.zeros(3),
             rotation_of_field=None):
    """§0.1 magnetometer: C_bn (m_model + e_n) + b_m + w; the model column is m_model.
    rotation_of_field(t): an optional rotation applied to the true field (a direction error)."""
    mag = np.zeros((len(times), 7))
    mag[:, 0] = times
    for i, t in enumerate(times):
        m_true = M_N_MODEL + field_error_T
        if rotation_of_field is not None:
            m_true = rotation_of_field(t) @ m_true
        mag[i, 1:4] = C_true(t).T @ m_true + hard_iron_T
    if rng is not None:
        mag[:, 1:4] += noise_T * rng.normal(size=(len(times), 3))
    mag[:, 4:7] = M_N_MODEL
    return mag


def make_params(layout=LAYOUT_15, **changes):
    p = FilterParams(imu_rate_hz=100.0, gyro_white_rad_s=1e-3, accel_white_m_s2=0.02,
                     gyro_markov_sigma_rad_s=1e-4, gyro_markov_time_s=3600.0,
                     accel_markov_sigma_m_s2=1e-3, accel_markov_time_s=3600.0,
                     mag_white_T=0.4e-6, mag_gate_fraction=0.10,
                     mag_bias_states=layout.mag_bias_states,
                     field_error_states=layout.field_error_states,
                     scale_factor_states=layout.scale_factor_states,
                     gyro_scale_sigma=3e-3, accel_scale_sigma=2e-3)
    return dataclasses.replace(p, **changes)


def make_P0(layout, params):
    sig = {"pos": np.full(3, 1.0), "vel": np.full(3, 0.1), "att": np.radians([0.5, 0.5, 3.0]),
           "gyro_bias": np.full(3, 2e-4), "accel_bias": np.full(3, 0.02),
           "mag_bias": np.full(3, params.mag_bias_sigma_T),
           "field_error": np.asarray(params.field_error_sigma_T),
           "gyro_scale": np.full(3, params.gyro_scale_sigma),
           "accel_scale": np.full(3, params.accel_scale_sigma)}
    return np.diag(np.concatenate([sig[b] for b in layout.blocks]) ** 2)


def make_init(layout, params, dyaw_rad=0.0, dtilt_rad=(0.0, 0.0), P0=None, **estimates):
    C0 = dcm_from_euler(dtilt_rad[0], dtilt_rad[1], dyaw_rad) @ C_true(T0)
    return InitialState(lat_rad=LAT, lon_rad=LON, height_m=H, vel_n_m_s=np.zeros(3),
                        q_nb=quat_from_dcm(C0), P0=make_P0(layout, params) if P0 is None else P0,
                        **estimates)


def noisy_inputs(duration_s, seed, **mag_kwargs):
    rng = np.random.default_rng(seed)
    imu = make_imu(duration_s, rng, 1e-3, 0.02)
    gnss = make_gnss(T0 + 0.5 + np.arange(int(duration_s)), rng)
    mag = make_mag(imu[10::10, 0], rng, 0.4e-6, **mag_kwargs)
    return imu, gnss, mag


def stream(params, init, imu, gnss, mag):
    """The batch driver's push order (§8) through the public streaming API."""
    nav = Navigator(params, init, t0_s=imu[0, 0])
    tol = params.time_tolerance_s
    rows, extra, std = [nav.nav_row()], [nav.extra_estimates], [np.sqrt(np.diag(nav.P))]
    i_gnss = i_mag = 0
    for k in range(1, len(imu)):
        t_k = imu[k, 0]
        while i_gnss < len(gnss) and gnss[i_gnss, 0] <= t_k + tol:
            g = gnss[i_gnss]
            nav.push_gnss(g[0], g[1], g[2], g[3], g[4:7], g[7:10], g[10:13])
            i_gnss += 1
        while i_mag < len(mag) and mag[i_mag, 0] <= t_k + tol:
            nav.push_mag(mag[i_mag, 0], mag[i_mag, 1:4], mag[i_mag, 4:7])
            i_mag += 1
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7])
        rows.append(nav.nav_row())
        extra.append(nav.extra_estimates)
        std.append(np.sqrt(np.diag(nav.P)))
    return nav, np.array(rows), np.array(extra), np.array(std)


def yaw_error_rad(nav_rows):
    return truth.yaw_error_rad(nav_rows, YAW_RATE)


# ---- truth check of the scenario ------------------------------------------------------------
def test_the_scenario_is_exact_for_the_mechanization():
    """Free inertial on the exact increments: the INS stays on the truth to rounding over 20 s
    (the unstable vertical channel amplifies rounding by e^(20/570): ~1e-12 m/s)."""
    imu = make_imu(20.0)
    params = make_params()
    out = run_batch(params, make_init(LAYOUT_15, params), imu, np.zeros((0, 13)), np.zeros((0, 7)))
    nav = out["nav"]
    assert np.max(np.abs(nav[:, 1:4] - [LAT, LON, H]) * [1e7, 1e7, 1.0]) < 1e-9
    assert np.max(np.abs(nav[:, 4:7])) < 1e-10
    assert np.max(np.abs(yaw_error_rad(nav))) < 1e-12
    np.testing.assert_allclose(nav[:, 7:9], np.tile([ROLL, PITCH], (len(nav), 1)), atol=1e-12)


# ---- outputs and streaming for every layout ---------------------------------------------------
@pytest.mark.parametrize("fusion", [MAG_FUSION_AUTO, MAG_FUSION_HEADING], ids=["auto", "heading"])
@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_batch_output_and_streaming_for_every_layout(layout, fusion):
    """§8: std (N, n), extra (N, n - 15) in layout order; the batch equals the streaming
    navigator, with samples failing the magnitude and the dip checks. The records of each
    sample (§5a, §8): with kMagBias and its 10 uT prior, first a learning phase of one
    field-strength record per sample (kind 4, step 0, where the dip check does not apply); then
    one record of the mode's kind, or in heading mode with a magnetometer block two (kinds 3
    and 4, step 6), each with the status of the failed check. 18 s: the learning phase of the
    10 uT prior (the sphere fit of §5a step 0, until the horizontal hard-iron sigma is
    0.1 x 23 uT) lasts 14.5 s here (12.3 s with the former fixed 2 deg spacing of the fit)."""
    imu, gnss, mag = noisy_inputs(18.0, seed=21, hard_iron_T=np.array([1e-6, -0.5e-6, 0.3e-6]))
    # magnitude check fails: 3x |m| is beyond the gate even with the 3 sd of a 10 uT bias prior
    # (heading updates hardly reduce it: with 1.4x the mag-bias layouts would pass, rightly)
    mag[7, 1:4] *= 3.0
    # dip: one sample early (while learning with kMagBias), one late (learned in every layout)
    for i in (12, 170):
        mag[i, 1:4] = C_true(mag[i, 0]).T @ dip_rotation(np.radians(12.0)) @ M_N_MODEL
    params = make_params(layout, mag_fusion=fusion, mag_dip_gate_rad=np.radians(8.0),
                         mag_nis_gate=11.34)
    estimates = dict(mag_bias_T=np.array([0.5e-6, 0.0, -0.2e-6]),
                     field_error_T=np.array([20e-9, -10e-9, 5e-9]),
                     gyro_scale=np.array([1e-4, -2e-4, 3e-4]),
                     accel_scale=np.array([-1e-4, 2e-4, 1e-4]))
    init = make_init(layout, params, dyaw_rad=np.radians(1.0), **estimates)
    out = run_batch(params, init, imu, gnss, mag)
    n = len(imu)
    assert out["std"].shape == (n, layout.n)
    assert out["extra"].shape == (n, layout.n - 15)
    assert out["nav"].shape == (n, 10) and out["bias"].shape == (n, 6)
    # row 0 (no measurement within tol of t_0): the initial estimates of the blocks present
    by_name = {"mag_bias": "mag_bias_T", "field_error": "field_error_T",
               "gyro_scale": "gyro_scale", "accel_scale": "accel_scale"}
    np.testing.assert_array_equal(
        out["extra"][0], np.concatenate([np.zeros(0)] + [estimates[by_name[b]]
                                                         for b in layout.extra_blocks]))
    np.testing.assert_array_equal(out["std"][0], np.sqrt(np.diag(init.P0)))

    nav, rows, extra, std = stream(params, init, imu, gnss, mag)
    np.testing.assert_array_equal(rows, out["nav"])
    np.testing.assert_array_equal(extra, out["extra"])
    np.testing.assert_array_equal(std, out["std"])
    np.testing.assert_array_equal(nav.records, out["innovations"])
    # the properties: the blocks present in `extra`, zeros for the others
    for name in ("mag_bias", "field_error", "gyro_scale", "accel_scale"):
        value = getattr(nav, by_name[name])
        if layout.has(name):
            np.testing.assert_array_equal(value, out["extra"][-1, layout[name].start - 15:
                                                               layout[name].stop - 15])
            assert np.any(value != estimates[by_name[name]])       # the filter moved it
        else:
            np.testing.assert_array_equal(value, 0.0)
    rec = out["innovations"]
    assert len(rec) <= 2 * len(gnss) + 2 * len(mag)                        # §8 batch capacity
    mag_rec = rec[rec[:, 1] >= KIND_MAG]
    per_sample = [mag_rec[mag_rec[:, 0] == t] for t in mag[:, 0]]
    assert sum(len(r) for r in per_sample) == len(mag_rec)
    kinds = [tuple(r[:, 1]) for r in per_sample]
    learning = (KIND_MAG_MAGNITUDE,)
    n_learning = kinds.index(next(k for k in kinds if k != learning))
    assert (n_learning > 0) == layout.has("mag_bias")
    assert n_learning < 150                         # the learning phase is over by 15 s
    # the mode's block after it; auto: no switch in 18 s
    if fusion == MAG_FUSION_AUTO:
        after = (KIND_MAG,)
    elif layout.has("mag_bias") or layout.has("field_error"):
        after = (KIND_MAG_HEADING, KIND_MAG_MAGNITUDE)
    else:
        after = (KIND_MAG_HEADING,)
    assert kinds == [learning] * n_learning + [after] * (len(mag) - n_learning)
    # sample 7 fails the magnitude check whatever the block; samples 12 and 170 the dip check,
    # unless one comes while the hard iron is learned (step 0 has check 1 only)
    np.testing.assert_array_equal(per_sample[7][:, 2], STATUS_GATED_MAGNITUDE)
    if n_learning > 12:
        assert np.all(np.isin(per_sample[12][:, 2], [STATUS_USED, STATUS_GATED]))
    else:
        np.testing.assert_array_equal(per_sample[12][:, 2], STATUS_GATED_DIP)
    np.testing.assert_array_equal(per_sample[170][:, 2], STATUS_GATED_DIP)


def test_initial_estimates_of_absent_blocks_are_ignored():
    """§9: the initial estimates of blocks not in the layout are ignored (§0.1: zero)."""
    imu, gnss, mag = noisy_inputs(3.0, seed=2)
    params = make_params()
    plain = run_batch(params, make_init(LAYOUT_15, params), imu, gnss, mag)
    given = run_batch(params, make_init(LAYOUT_15, params, mag_bias_T=np.full(3, 5e-6),
                                        field_error_T=np.full(3, 1e-6),
                                        gyro_scale=np.full(3, 0.01),
                                        accel_scale=np.full(3, 0.01)), imu, gnss, mag)
    for key in plain:
        np.testing.assert_array_equal(given[key], plain[key])
    assert given["extra"].shape == (len(imu), 0)
    nav = Navigator(params, make_init(LAYOUT_15, params, mag_bias_T=np.full(3, 5e-6)), T0)
    np.testing.assert_array_equal(nav.mag_bias_T, 0.0)
    assert nav.layout == LAYOUT_15 and nav.mag_mode == MAG_FUSION_VECTOR


@pytest.mark.parametrize("layout", ALL_LAYOUTS[1:], ids=layout_id)
def test_P0_must_have_the_size_of_the_layout(layout):
    params = make_params(layout)
    with pytest.raises(ValueError, match="P0"):
        Navigator(params, make_init(layout, params, P0=np.eye(15)), T0)
    with pytest.raises(ValueError, match="P0"):
        Navigator(make_params(), make_init(LAYOUT_15, params, P0=np.eye(layout.n)), T0)


@pytest.mark.parametrize("layout", ALL_LAYOUTS[1:], ids=layout_id)
def test_optional_blocks_without_variance_change_nothing(layout):
    """Optional blocks with zero P0, zero driving noise and zero initial estimates never get a
    gain or a coupling (their rows of P stay zero, §4, §6), and the magnitude check's sd is 0:
    the run equals the 15-state run. Not bitwise: the larger matrix products sum in another
    order (and BLAS blocks them differently), ~1e-16 per operation; the closed loop keeps that
    at rounding level."""
    imu, gnss, mag = noisy_inputs(20.0, seed=5, hard_iron_T=np.array([0.4e-6, -0.3e-6, 0.2e-6]))
    base_params = make_params(mag_fusion=MAG_FUSION_AUTO)
    base = run_batch(base_params, make_init(LAYOUT_15, base_params), imu, gnss, mag)
    params = make_params(layout, mag_fusion=MAG_FUSION_AUTO, mag_bias_sigma_T=0.0,
                         field_error_sigma_T=np.zeros(3), gyro_scale_sigma=0.0,
                         accel_scale_sigma=0.0)
    P0 = np.zeros((layout.n, layout.n))
    P0[:15, :15] = make_P0(LAYOUT_15, base_params)
    out = run_batch(params, make_init(layout, params, P0=P0), imu, gnss, mag)
    np.testing.assert_array_equal(out["extra"], 0.0)
    np.testing.assert_array_equal(out["std"][:, 15:], 0.0)
    # observed differences: 0 on position, < 1e-15 on velocity and angles, 2e-15 relative on
    # std, 1e-16 on the biases; the tolerances leave 1000x for other BLAS builds
    nav, nav_base = out["nav"], base["nav"]
    np.testing.assert_array_equal(nav[:, 0], nav_base[:, 0])
    np.testing.assert_allclose(nav[:, 1:3], nav_base[:, 1:3], rtol=0, atol=1e-14)    # rad
    np.testing.assert_allclose(nav[:, 3], nav_base[:, 3], rtol=0, atol=1e-9)         # m
    np.testing.assert_allclose(nav[:, 4:7], nav_base[:, 4:7], rtol=0, atol=1e-12)    # m/s
    np.testing.assert_allclose(nav[:, 7:10], nav_base[:, 7:10], rtol=0, atol=1e-12)  # rad
    np.testing.assert_allclose(out["std"][:, :15], base["std"], rtol=1e-12)
    np.testing.assert_allclose(out["bias"], base["bias"], rtol=0, atol=1e-14)
    rec, rec_base = out["innovations"], base["innovations"]
    np.testing.assert_array_equal(rec[:, :3], rec_base[:, :3])               # t, kind, status
    np.testing.assert_allclose(rec[:, 3:], rec_base[:, 3:], rtol=1e-10, atol=1e-15)
    assert len(set(rec[:, 1])) >= 3                            # GNSS and magnetometer records


# ---- §3: compensation with the scale estimates --------------------------------------------------
def test_increments_are_compensated_with_the_scale_estimates():
    """Raw increments with scale-factor errors and a gyro bias (§0.1 models); the navigator with
    the true scale factors and bias as its estimates (P0 zero on them, no driving noise)
    recovers the exact increments, (raw - b dt) ⊘ (1 + s): free inertial on the truth, to
    rounding (each division 1e-16 relative, over 2000 steps of a 6 deg/s turn: < 1e-11 rad).
    Without the scale blocks the same data drifts in yaw by s_gz x 2 pi x (20 s / 60 s)."""
    s_g, s_a = np.array([2e-3, -1e-3, 3e-3]), np.array([1e-3, 2e-3, -2e-3])
    b_g = np.array([2e-4, -1e-4, 3e-4])
    imu = make_imu(20.0, gyro_bias=b_g, gyro_scale=s_g, accel_scale=s_a)
    layout = Layout(scale_factor_states=True)
    params = make_params(layout, gyro_scale_sigma=0.0, accel_scale_sigma=0.0)
    P0 = make_P0(layout, params)
    init = make_init(layout, params, P0=P0, gyro_bias_rad_s=b_g, gyro_scale=s_g, accel_scale=s_a)
    out = run_batch(params, init, imu, np.zeros((0, 13)), np.zeros((0, 7)))
    assert np.max(np.abs(yaw_error_rad(out["nav"]))) < 1e-11
    np.testing.assert_allclose(out["nav"][:, 7:9], np.tile([ROLL, PITCH], (len(imu), 1)),
                               atol=1e-11)
    assert np.max(np.abs(out["nav"][:, 4:7])) < 1e-9
    np.testing.assert_array_equal(out["extra"][-1], np.r_[s_g, s_a])
    params15 = make_params()
    plain = run_batch(params15, make_init(LAYOUT_15, params15, gyro_bias_rad_s=b_g), imu,
                      np.zeros((0, 13)), np.zeros((0, 7)))
    # the body z axis is 3.6 deg from down: the yaw rate sees ~s_gz of the turn
    assert yaw_error_rad(plain["nav"])[-1] == pytest.approx(s_g[2] * YAW_RATE * 20.0, rel=0.02)


# ---- §7: feedback of every estimate -----------------------------------------------------------
def test_feedback_adds_every_block_to_its_estimate():
    params = make_params(FULL)
    nav = Navigator(params, make_init(FULL, params, mag_bias_T=np.full(3, 1e-6),
                                      gyro_scale=np.full(3, 1e-3)), T0)
    x = np.zeros(FULL.n)
    x[FULL["mag_bias"]] = [1e-7, 2e-7, 3e-7]
    x[FULL["field_error"]] = [-4e-8, 5e-8, -6e-8]
    x[FULL["gyro_scale"]] = [1e-4, -2e-4, 3e-4]
    x[FULL["accel_scale"]] = [-5e-4, 6e-4, 7e-4]
    before = nav.extra_estimates
    nav._feedback(x)
    np.testing.assert_allclose(nav.mag_bias_T, 1e-6 + x[FULL["mag_bias"]], rtol=1e-15)
    np.testing.assert_array_equal(nav.field_error_T, x[FULL["field_error"]])
    np.testing.assert_allclose(nav.gyro_scale, 1e-3 + x[FULL["gyro_scale"]], rtol=1e-15)
    np.testing.assert_array_equal(nav.accel_scale, x[FULL["accel_scale"]])
    np.testing.assert_allclose(nav.extra_estimates - before, x[15:], rtol=1e-12)
    np.testing.assert_array_equal(nav.gyro_bias_rad_s, 0.0)    # x_bg = 0 here
    assert nav.lat_rad == LAT and nav.height_m == H


def euler_changes_at_mag_updates(params, init, imu, gnss, mag_every=10):
    """Stream the run and push a magnetometer sample at every mag_every-th IMU time, applied at
    once (|t_m - t| <= tol, §8); return the navigator and, for every magnetometer block used
    or not, its kind and the roll/pitch/yaw change it made (a sample may be two blocks: the
    heading block and the field-strength block of §5a step 6)."""
    nav = Navigator(params, init, t0_s=imu[0, 0])
    changes = []
    update = nav._update

    def recording_update(t_s, kind, *args, **kwargs):
        before = nav.euler_rad
        used = update(t_s, kind, *args, **kwargs)
        if kind >= KIND_MAG:
            changes.append((kind, nav.euler_rad - before))
        return used

    nav._update = recording_update
    i_gnss = 0
    for k in range(1, len(imu)):
        t_k = imu[k, 0]
        while i_gnss < len(gnss) and gnss[i_gnss, 0] <= t_k:
            g = gnss[i_gnss]
            nav.push_gnss(g[0], g[1], g[2], g[3], g[4:7], g[7:10], g[10:13])
            i_gnss += 1
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7])
        if k % mag_every == 0:
            m = make_mag([t_k])[0]
            n_records = nav.records.shape[0]
            nav.push_mag(t_k, m[1:4], m[4:7])
            assert nav.records.shape[0] > n_records                  # applied at once
    return nav, changes


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_heading_update_never_changes_roll_or_pitch(layout):
    """With tilt and yaw errors and GNSS building correlations between them, every heading
    update (§5: gain zeroed on kAtt+0, kAtt+1) leaves roll and pitch as they were: the
    correction is a rotation about the NED down axis. Tolerance: rounding of the quaternion
    product, normalization, DCM and atan2 on O(1) numbers, a few 1e-16; 1e-14. The hard-iron
    prior is 1 uT, learned from the start (§5a step 0: a horizontal sigma of at most
    0.1 x 23 uT; with a 10 uT prior these noise-free samples would still be learning it after
    the 10 s). The heading
    updates do move the yaw (the first one by 1.9 deg of the 3 deg initial error, 1.2 deg with
    the mag-bias block, which takes part of the innovation), and the vector update on the same
    data moves roll and pitch by far more (so the check can fail).
    The field-strength block of step 6 that follows each heading update in the layouts with a
    magnetometer block is not a heading update: it has no zeroed gain, and through the
    correlations the heading updates build between the tilt and the magnetometer blocks it
    does move roll and pitch a little: up to 2.3e-4 deg an update with the mag-bias block,
    4e-9 deg with the field-error block alone (bound: 1e-3 deg)."""
    imu = make_imu(10.0, np.random.default_rng(3), 1e-3, 0.02)
    gnss = make_gnss(T0 + 0.5 + np.arange(10))
    has_mag_block = layout.has("mag_bias") or layout.has("field_error")
    for fusion in (MAG_FUSION_HEADING, MAG_FUSION_VECTOR):
        params = make_params(layout, mag_fusion=fusion, mag_bias_sigma_T=1e-6)
        init = make_init(layout, params, dyaw_rad=np.radians(3.0),
                         dtilt_rad=np.radians([0.4, -0.3]))
        nav, changes = euler_changes_at_mag_updates(params, init, imu, gnss)
        kinds = np.array([kind for kind, _ in changes])
        delta = np.array([d for _, d in changes])
        if fusion == MAG_FUSION_HEADING:
            heading = delta[kinds == KIND_MAG_HEADING]
            assert len(heading) > 20
            assert np.max(np.abs(heading[:, :2])) < 1e-14
            assert np.abs(heading[0, 2]) > (np.radians(1.0) if layout.has("mag_bias")
                                            else np.radians(1.5))
            if has_mag_block:
                np.testing.assert_array_equal(kinds[0::2], KIND_MAG_HEADING)
                np.testing.assert_array_equal(kinds[1::2], KIND_MAG_MAGNITUDE)
                step6 = delta[1::2]
                assert np.max(np.abs(step6[:, :2])) < np.radians(1e-3)
            else:
                np.testing.assert_array_equal(kinds, KIND_MAG_HEADING)
            rec = nav.records[nav.records[:, 1] >= KIND_MAG]
            assert np.all(rec[:, 2] == STATUS_USED)
        else:
            assert np.max(np.abs(delta[kinds == KIND_MAG][:, :2])) > 1e-5


def test_heading_records_and_statuses():
    """§8: a heading record holds z[0], S[0], NaN in the other two; a failed check is still
    recorded with the heading block's z, S, nis and status 2 or 3; the heading chi-square gate
    gives 0; a stale sample is recorded with the kind of the current mode."""
    params = make_params(mag_fusion=MAG_FUSION_HEADING, mag_dip_gate_rad=np.radians(5.0),
                         mag_heading_nis_gate=6.63)
    imu = make_imu(1.0)
    mag = make_mag(T0 + np.array([-0.5, 0.1, 0.2, 0.3, 0.4]))
    mag[2, 1:4] *= 1.3                                               # magnitude
    mag[3, 1:4] = C_true(mag[3, 0]).T @ dip_rotation(np.radians(8.0)) @ M_N_MODEL   # dip
    yaw_off = dcm_from_euler(0.0, 0.0, np.radians(20.0))            # 20 deg: heading nis gate
    mag[4, 1:4] = C_true(mag[4, 0]).T @ yaw_off @ M_N_MODEL
    out = run_batch(params, make_init(LAYOUT_15, params), imu, np.zeros((0, 13)), mag)
    rec = out["innovations"]
    np.testing.assert_array_equal(rec[:, 1], KIND_MAG_HEADING)
    np.testing.assert_array_equal(rec[:, 2], [STATUS_STALE, STATUS_USED, STATUS_GATED_MAGNITUDE,
                                              STATUS_GATED_DIP, STATUS_GATED])
    assert np.all(np.isnan(rec[0, 3:]))
    assert np.all(np.isnan(rec[1:, [4, 5, 7, 8]]))
    assert np.all(np.isfinite(rec[1:, [3, 6, 9]]))
    # a field turned by +20 deg reads as a vehicle turned by -20 deg: INS yaw minus the
    # field's yaw is +20 deg (§5)
    assert rec[4, 3] == pytest.approx(np.radians(20.0), abs=1e-3)
    assert rec[4, 9] > 6.63
    np.testing.assert_allclose(rec[1:, 9], rec[1:, 3]**2 / rec[1:, 6], rtol=1e-12)
    # in vector mode, the same samples: kind 2, three rows; stale with the kind of that mode
    out = run_batch(make_params(mag_dip_gate_rad=np.radians(5.0)), make_init(LAYOUT_15, params),
                    imu, np.zeros((0, 13)), mag)
    rec = out["innovations"]
    np.testing.assert_array_equal(rec[:, 1], KIND_MAG)
    np.testing.assert_array_equal(rec[:, 2], [STATUS_STALE, STATUS_USED, STATUS_GATED_MAGNITUDE,
                                              STATUS_GATED_DIP, STATUS_USED])
    assert np.all(np.isfinite(rec[1:, 3:]))


# ---- §5a.4: the auto mode on a field with a persistent direction error --------------------------
ERROR_START_S, ERROR_END_S, WINDOW_S = 30.0, 80.0, 10.0


DIRECTION_ERROR = dip_rotation(3e-6 / np.linalg.norm(M_N_MODEL))   # 3 uT across the field


def rotation_during_error(t):
    return DIRECTION_ERROR if T0 + ERROR_START_S <= t < T0 + ERROR_END_S else np.eye(3)


def run_auto(duration_s=140.0, **changes):
    imu, gnss, mag = noisy_inputs(duration_s, seed=9, rotation_of_field=rotation_during_error)
    params = make_params(mag_fusion=MAG_FUSION_AUTO, mag_nis_gate=11.34,
                         mag_auto_window_s=WINDOW_S, **changes)
    nav, rows, _, _ = stream(params, make_init(LAYOUT_15, params), imu, gnss, mag)
    rec = nav.records
    return rows, rec[rec[:, 1] >= KIND_MAG]


@pytest.fixture(scope="module")
def auto_run():
    return run_auto()


def test_auto_mode_switches_to_heading_and_back(auto_run):
    """A 3 uT error across the field (the size stays: the magnitude check passes; no dip check)
    from 30 s to 80 s. The vector nis is far above the 99 % gate (3 uT against 0.4 uT noise), so
    c is clipped to 11.34 / 3 = 3.78 (§5a.4), and a_nis reaches 3 after W ln(2.78 / 0.78) =
    1.27 W = 12.7 s (from a_nis ~ 1: its noise, ~0.05, moves that by < 0.5 s). After the error,
    c ~ 1 (nis / 3 of a consistent filter), and a_nis falls from 3.76 below 1.5 after
    W ln(2.76 / 0.5) = 17 s; c's mean may be off 1 by a few tenths (model mismatch, chi-square
    noise of 0.05 in a_nis): 12 s to 30 s."""
    rows, rec = auto_run
    t = rec[:, 0] - T0
    heading = rec[:, 1] == KIND_MAG_HEADING
    first_heading = t[heading][0]
    assert first_heading == pytest.approx(ERROR_START_S + 1.27 * WINDOW_S, abs=1.0)
    back = t[(t > ERROR_END_S) & ~heading][0]
    assert ERROR_END_S + 12.0 < back < ERROR_END_S + 30.0
    # in between, heading all the time; before and after, vector
    assert np.all(heading[(t >= first_heading) & (t < back)])
    assert not np.any(heading[t < first_heading]) and not np.any(heading[t >= back])
    # in vector mode during the error, every sample was rejected by the chi-square gate (so
    # the attitude was not tilted); in heading mode the samples were used, with z ~ noise
    during = (t >= ERROR_START_S) & (t < ERROR_END_S)
    assert np.all(rec[during & ~heading, 2] == STATUS_GATED)
    assert np.mean(rec[during & heading, 2] == STATUS_USED) > 0.98
    # roll and pitch stayed on the truth: after the first 10 s (the convergence from the
    # initial state, up to 0.33 deg) GNSS and the magnetometer hold them within 0.1 deg before
    # the error; with the error, in either mode, no worse than 0.15 deg
    assert np.max(np.abs(rows[1000:, 7:9] - [ROLL, PITCH])) < np.radians(0.15)


def test_without_auto_the_direction_error_tilts_the_attitude():
    """The same data fused as vectors without a gate: the 3 uT error (3.7 deg of direction)
    pulls roll/pitch during the error by far more than the 0.15 deg auto mode keeps."""
    imu, gnss, mag = noisy_inputs(80.0, seed=9, rotation_of_field=rotation_during_error)
    params = make_params(mag_fusion=MAG_FUSION_VECTOR)
    out = run_batch(params, make_init(LAYOUT_15, params), imu, gnss, mag)
    during = slice(int(ERROR_START_S / IMU_DT), int(ERROR_END_S / IMU_DT))
    assert np.max(np.abs(out["nav"][during, 7:9] - [ROLL, PITCH])) > np.radians(0.5)


def test_samples_failing_a_check_leave_the_auto_mode_alone():
    """§5a.4: with a 2 deg dip check, the 3.7 deg direction error fails check 2 (status 3) and
    neither a_nis nor the mode moves while it lasts."""
    imu, gnss, mag = noisy_inputs(60.0, seed=9, rotation_of_field=rotation_during_error)
    params = make_params(mag_fusion=MAG_FUSION_AUTO, mag_nis_gate=11.34,
                         mag_auto_window_s=WINDOW_S, mag_dip_gate_rad=np.radians(2.0))
    nav = Navigator(params, make_init(LAYOUT_15, params), t0_s=imu[0, 0])
    a_nis, modes, i_gnss, i_mag = [], [], 0, 0
    for k in range(1, len(imu)):
        t_k = imu[k, 0]
        while i_gnss < len(gnss) and gnss[i_gnss, 0] <= t_k:
            nav.push_gnss(gnss[i_gnss, 0], *gnss[i_gnss, 1:4], gnss[i_gnss, 4:7],
                          gnss[i_gnss, 7:10], gnss[i_gnss, 10:13])
            i_gnss += 1
        pushed = 0
        while i_mag < len(mag) and mag[i_mag, 0] <= t_k:
            nav.push_mag(mag[i_mag, 0], mag[i_mag, 1:4], mag[i_mag, 4:7])   # queued to t_k
            i_mag += 1
            pushed += 1
        nav.push_imu(t_k, imu[k, 1:4], imu[k, 4:7])
        assert pushed <= 1                          # 10 Hz samples at 100 Hz IMU times
        if pushed:                                  # the state after the sample was applied
            a_nis.append(nav.mag_a_nis)
            modes.append(nav.mag_mode)
    rec = nav.records
    rec = rec[rec[:, 1] >= KIND_MAG]
    during = (rec[:, 0] - T0 >= ERROR_START_S) & (rec[:, 0] - T0 < ERROR_END_S)
    assert np.all(rec[during, 2] == STATUS_GATED_DIP)
    # outside the error: used, or (about 1 % at the 99 % gate) rejected by the chi-square gate;
    # the dip of the noise (0.4 uT on 46 uT, 0.5 deg) never reaches 2 deg
    assert np.all((rec[~during, 2] == STATUS_USED) | (rec[~during, 2] == STATUS_GATED))
    assert np.mean(rec[~during, 2] == STATUS_USED) > 0.95
    a_nis = np.array(a_nis)
    assert len(a_nis) == len(rec)
    assert np.all(a_nis[during] == a_nis[np.argmax(during) - 1])
    assert np.all(np.diff(a_nis[~during]) != 0.0)          # ... which it does outside
    assert np.all(np.array(modes) == MAG_FUSION_VECTOR)


# ---- the magnetometer blocks on a turning vehicle ---------------------------------------------
HARD_IRON_T = np.array([4.0e-6, -3.0e-6, 2.5e-6])
FIELD_ERROR_T = np.array([150e-9, -100e-9, 120e-9])   # about 1 sigma of the default model


def hard_iron_run(seed=17, **changes):
    layout = Layout(mag_bias_states=True)
    imu, gnss, mag = noisy_inputs(120.0, seed=seed, hard_iron_T=HARD_IRON_T)
    params = make_params(layout, **changes)
    out = run_batch(params, make_init(layout, params, dyaw_rad=np.radians(2.0)), imu, gnss, mag)
    err = out["extra"][-1] - HARD_IRON_T
    sigma = out["std"][-1, layout["mag_bias"]]
    return layout, (imu, gnss, mag), out, err, sigma


def test_mag_bias_block_learns_a_hard_iron():
    """A constant hard iron of 5.6 uT, two turns (120 s), fused by the vector block from the
    first sample (mag_learned_fraction = inf: §5a step 0 never holds; its learning phase is
    tested in test_reference_mag_field_strength): the bias rotates against the field in the
    body frame, which separates it from the attitude (horizontal axes) and, with the model
    field's down component, from the field (z). The estimate ends within 3 sigma of the truth
    (its own 1-sigma), that sigma has fallen from 10 uT to below 0.2 uT (the floor is the yaw
    sigma, 0.2 deg x 46 uT = 0.16 uT), and yaw is right to within 3 sigma; the 15-state filter
    on the same data is pulled by more than 2 deg."""
    layout, (imu, gnss, mag), out, err, sigma = hard_iron_run(mag_learned_fraction=np.inf)
    assert not np.any(out["innovations"][:, 1] == KIND_MAG_MAGNITUDE)
    assert np.all(np.abs(err) <= 3 * sigma), (err, sigma)
    assert np.all(sigma < 0.2e-6)
    assert np.linalg.norm(err) < 0.03 * np.linalg.norm(HARD_IRON_T)
    assert abs(yaw_error_rad(out["nav"][-1:])[0]) <= 3 * out["std"][-1, layout.k_att + 2]
    params15 = make_params()
    plain = run_batch(params15, make_init(LAYOUT_15, params15, dyaw_rad=np.radians(2.0)), imu,
                      gnss, mag)
    assert np.max(np.abs(yaw_error_rad(plain["nav"][3000:]))) > np.radians(2.0)


@lru_cache(maxsize=None)
def learning_phase_run(seed=17):
    """hard_iron_run with the default §5a step 0, once per seed for the tests below."""
    return hard_iron_run(seed=seed)


def learning_switch(out):
    """(t_switch - T0, k): t_switch the time of the first magnetometer sample after the
    learning phase (the run of kind-4 records that opens the magnetometer records), k its IMU
    row. The sample at t_k is applied within step k (§8), so row k - 1 is the state at the end
    of the learning phase, before the first vector sample."""
    rec = out["innovations"]
    mag_rec = rec[rec[:, 1] >= KIND_MAG]
    learning = mag_rec[:, 1] == KIND_MAG_MAGNITUDE
    n_learning = int(np.argmin(learning)) if not np.all(learning) else len(learning)
    assert n_learning > 0 and not np.any(learning[n_learning:])
    t_switch = mag_rec[n_learning, 0] - T0
    return t_switch, int(round(t_switch / IMU_DT))


def test_mag_bias_block_learns_a_hard_iron_after_the_learning_phase():
    """The run of test_mag_bias_block_learns_a_hard_iron with the default §5a step 0 (a 10 uT
    prior: the sphere fit until the horizontal hard-iron sigma is 0.1 x 23 uT = 2.3 uT). At
    120 s the hard iron is within 3 sigma on every axis, its sigma below 0.2 uT, and the yaw
    within 3 sigma. Seed 17: the switch at 10.2 s, 1.6 sigma at 120 s. Seeds 0-19: the switch
    at 10.2-11.8 s; at 120 s the hard iron at most 2.1 sigma and the yaw 2.4, the hard-iron
    sigma 0.04 uT. (Earlier rules of the fit, a sample entering when it was 2 deg, then
    max(2 deg, 8 sigma_mag / |m_b|), from the last that entered, the rest thrown away: seed 17's
    switch at 14.1 s, then 17.3 s; the bins of §5a step 0 keep every sample's information.)"""
    layout, _, out, err, sigma = learning_phase_run()
    t_switch, _ = learning_switch(out)
    assert 9.0 < t_switch < 14.0
    assert np.all(np.abs(err) <= 3 * sigma), (err, sigma)
    assert np.all(sigma < 0.2e-6)
    assert abs(yaw_error_rad(out["nav"][-1:])[0]) <= 3 * out["std"][-1, layout.k_att + 2]


def test_hard_iron_is_consistent_at_the_end_of_the_learning_phase_and_after():
    """At the end of the learning phase (the state before the first vector sample) the hard
    iron learned by the sphere fit of §5a step 0 is within 3 sigma of the truth on every axis,
    and from the first vector sample on, at every IMU row, so are the hard iron and the yaw.
    This was a strict xfail with the field-strength Kalman block of the previous note (seed 17
    3.9 sigma off at the switch; on seeds 0-19 all 20 were 3.6 to 6.3 sigma off there, and the
    yaw then left 3 sigma on 17 of 20, 2.0 to 7.2 sigma). Now (the bins of §5a step 0),
    seed 17: 0.4 sigma at the end of the learning phase, at most 1.8 after it, the yaw at most
    2.4. Seeds 0-19 (worst axis): 0.1-1.8 sigma at the end of the learning phase (none above
    3), the yaw 0.5-0.9; after it, over the 11,000 rows of each run, the hard iron at most
    1.4-2.9 sigma on 19 of 20 and 3.9 on seed 10, the yaw at most 1.6-2.9 on 19 and 3.3 on
    seed 14. The body z component, which a turn about the vertical hardly shows, leans positive
    at the end of the learning phase: its error / sigma is -0.12 to +1.16, positive on 18 of
    20, +0.33 on average (+1.8 when single samples entered the fit at a fixed 2 deg spacing:
    the regressor holds the samples' noise, which the bins' means shrink)."""
    layout, _, out, _, _ = learning_phase_run()
    _, k_switch = learning_switch(out)
    err = out["extra"][:, 0:3] - HARD_IRON_T
    sigma = out["std"][:, layout["mag_bias"]]
    k = k_switch - 1
    assert np.all(np.abs(err[k]) <= 3 * sigma[k]), (err[k] / sigma[k])
    after = slice(k_switch, None)
    assert np.all(np.abs(err[after]) <= 3 * sigma[after]), np.max(np.abs(err / sigma)[after])
    yaw, yaw_sigma = yaw_error_rad(out["nav"]), out["std"][:, layout.k_att + 2]
    assert np.all(np.abs(yaw[after]) <= 3 * yaw_sigma[after]), np.max(np.abs(yaw / yaw_sigma))


@pytest.mark.parametrize("layout", [Layout(field_error_states=True),
                                    Layout(mag_bias_states=True, field_error_states=True)],
                         ids=layout_id)
def test_field_error_block_is_consistent(layout):
    """A field-model error of about 1 sigma (§9 defaults) and, with the mag-bias block, the hard
    iron too: at every second of the 120 s the field-error estimate is within 3 sigma of the
    truth on every axis, and so is the yaw (the east error is a declination error: yaw and e_E
    are not separable, their sigmas stay near the prior - that is consistency, not a bias). The
    north and down components are seen through the field's size and dip: their sigma falls.
    With the mag-bias block this was a strict xfail with the field-strength Kalman block of the
    previous note (seed 23: the hard iron 5.8 sigma off at the switch, the yaw 5.0 sigma; on
    seeds 0-19 it failed on 12 of 20); with the sphere fit of §5a step 0 it passes: seed 23,
    the field error at most 2.0 sigma, the yaw 1.8; seeds 0-19, all 20 pass (the field error
    at most 2.1 sigma, the yaw 2.7; with the former fixed 2 deg spacing of the fit: 2.4 and
    2.4)."""
    hard_iron = HARD_IRON_T if layout.has("mag_bias") else np.zeros(3)
    imu, gnss, mag = noisy_inputs(120.0, seed=23, field_error_T=FIELD_ERROR_T,
                                  hard_iron_T=hard_iron)
    params = make_params(layout)
    out = run_batch(params, make_init(layout, params), imu, gnss, mag)
    every_second = np.arange(100, len(imu), 100)
    fe = layout["field_error"]
    err = out["extra"][every_second, fe.start - 15:fe.stop - 15] - FIELD_ERROR_T
    sigma = out["std"][every_second, fe]
    assert np.all(np.abs(err) <= 3 * sigma), np.max(np.abs(err) / sigma, axis=0)
    yaw_err = yaw_error_rad(out["nav"][every_second])
    assert np.all(np.abs(yaw_err) <= 3 * out["std"][every_second, layout.k_att + 2])
    prior = np.asarray(params.field_error_sigma_T)
    final = out["std"][-1, fe]
    assert final[0] < 0.7 * prior[0]
    if not layout.has("mag_bias"):   # with the bias, e_D and b_z are both "down" when level
        assert final[2] < 0.7 * prior[2]
    assert final[1] > 0.9 * prior[1]
