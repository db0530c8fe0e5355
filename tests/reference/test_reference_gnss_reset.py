"""GNSS gates and recovery (docs/algorithm.md §8a): a block rejected by its chi-square gate for
gnss_reset_after_s resets its states to the fix (status 4) instead of locking the filter out;
the reset's state and covariance at the record time, the two blocks' runs of rejections kept
apart, isolated outliers and stale fixes leaving the run alone, and the smoother across a reset.

Truth of test_reference_navigator (20 m/s due east along the equator, exact increments, perfect
fixes), with the fixes changed after a time: the antenna's reported position jumps (a new datum,
the antenna moved), or the vehicle's velocity jumps where the IMU saw nothing.
"""
import dataclasses

import numpy as np
import pytest

from insfusion.params import (KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, STATUS_GATED, STATUS_RESET, STATUS_STALE,
                              STATUS_USED)
from insfusion.reference import Navigator, kalman, measurements, run_batch, smoother
from insfusion.reference import error_model as em
from test_reference_navigator import (H0, IMU_DT, LEVER_B, M_EQ, T0, V_N, gnss_times, make_gnss,
                                      make_imu, make_init, make_params, position_error_m)

GATE = 16.27                              # chi-square, 3 dof, 99.9 %
T_RESET_S = 5.0
JUMP_AT_S = T0 + 10.0
JUMP_N_M = 50.0
NO_MAG = np.zeros((0, 7))


def gated_params(**changes):
    return make_params(**{"gnss_pos_nis_gate": GATE, "gnss_vel_nis_gate": GATE,
                          "gnss_reset_after_s": T_RESET_S, **changes})


def position_jump(gnss, at_s=JUMP_AT_S, north_m=JUMP_N_M):
    """The fixes from at_s on report the antenna north_m further north."""
    gnss = gnss.copy()
    gnss[gnss[:, 0] >= at_s, 1] += north_m / (M_EQ + H0)
    return gnss


def velocity_jump(gnss, at_s, dv_n):
    """The vehicle's velocity jumps by dv_n (NED) at at_s, unseen by the IMU: the fixes from
    at_s on report the new velocity and the position it leads to."""
    gnss = gnss.copy()
    later = gnss[:, 0] >= at_s
    dr_m = np.outer(gnss[later, 0] - at_s, dv_n)
    gnss[later, 1] += dr_m[:, 0] / (M_EQ + H0)
    gnss[later, 2] += dr_m[:, 1] / (M_EQ + H0)    # on the equator: N + h = M + h to 1e-3
    gnss[later, 3] -= dr_m[:, 2]
    gnss[later, 4:7] += dv_n
    return gnss


def snapshot(nav):
    """The navigator's P, state (copied) and runs of rejections (§8a), at this moment."""
    s = nav.state
    return {"P": nav.P, "state": dataclasses.replace(s, v_n=s.v_n.copy(), q_nb=s.q_nb.copy()),
            "since": np.array(nav.gnss_rejected_since_s)}


def statuses(records, kind):
    return records[records[:, 1] == kind, 2].astype(int).tolist()


def stream_fixes(params, imu, gnss, record_nodes=False):
    """The navigator over imu with fix i pushed right after the IMU sample at its time (the fix
    times must fall on IMU samples): applied at once (§8), so that P, the state and the smoother's
    nodes can be read at the record time. Returns the navigator and, per fix, a dict: t, the
    records it left, the navigator's P, state and since (the runs of rejections, §8a) before and
    after it, and with record_nodes the index and dx of the node current after it (§10)."""
    nav = Navigator(params, make_init(), t0_s=imu[0, 0], record_nodes=record_nodes)
    fix_at_row = {int(round((g[0] - T0) / IMU_DT)): g for g in gnss}
    steps = []
    for k in range(len(imu)):
        if k > 0:
            nav.push_imu(imu[k, 0], imu[k, 1:4], imu[k, 4:7])
        if k not in fix_at_row:
            continue
        g = fix_at_row[k]
        n_records = len(nav.records)
        before = snapshot(nav)
        nav.push_gnss(imu[k, 0], *g[1:4], g[4:7], g[7:10], g[10:13])
        steps.append({"t": imu[k, 0], "fix": g, "records": nav.records[n_records:],
                      "before": before, "after": snapshot(nav),
                      "node": nav.node_index if record_nodes else None,
                      "dx": nav.smoother_nodes().dx[-1] if record_nodes else None})
    return nav, steps


# ---- (1) a real position jump: rejected for T_r, then one reset, then used again -----------
def test_position_jump_resets_after_the_recovery_time():
    imu = make_imu(30.0)
    gnss = position_jump(make_gnss(gnss_times(30.0)))        # fixes 3.7 ms after IMU samples
    out = run_batch(gated_params(), make_init(), imu, gnss, NO_MAG)
    rec = out["innovations"]
    pos = rec[rec[:, 1] == KIND_GNSS_POSITION]
    # 10 fixes before the jump, the 5 of the first 5 s after it rejected, the one 5 s after the
    # first rejection resets (t_m - since = T_r to rounding: the tolerance of §8a), then used
    assert statuses(rec, KIND_GNSS_POSITION) == [1] * 10 + [0] * 5 + [4] + [1] * 14
    assert np.all(pos[10:16, 9] > GATE)                      # the reset record's nis as computed
    assert pos[15, 0] - pos[10, 0] == pytest.approx(T_RESET_S, abs=1e-9)
    assert statuses(rec, KIND_GNSS_VELOCITY) == [1] * 30     # the velocity block is not touched
    # from the reset on, the position is the new one within the fix's 1-sigma (1, 1, 1.5 m)
    err_m = position_error_m(out["nav"]) - [JUMP_N_M, 0.0, 0.0]
    after = out["nav"][:, 0] > pos[15, 0]
    assert np.all(np.abs(err_m[after]) < gnss[0, 7:10])
    assert np.all(np.abs(position_error_m(out["nav"][~after])) < 1e-4)   # the old one before
    # T_r = 0 (never): locked out for ever, every later fix rejected, the position the old one
    never = run_batch(gated_params(gnss_reset_after_s=0.0), make_init(), imu, gnss, NO_MAG)
    assert statuses(never["innovations"], KIND_GNSS_POSITION) == [1] * 10 + [0] * 20
    assert np.all(np.abs(position_error_m(never["nav"])) < 1e-4)


def test_reset_needs_a_rejection():
    """With the gate off a block is never rejected, so it never resets, however long T_r is
    exceeded: the jump is merely filtered in."""
    imu = make_imu(20.0)
    gnss = position_jump(make_gnss(gnss_times(20.0)))
    out = run_batch(make_params(gnss_reset_after_s=T_RESET_S), make_init(), imu, gnss, NO_MAG)
    assert np.all(out["innovations"][:, 2] == STATUS_USED)


# ---- (2) the state and covariance a position reset leaves, at the record time ---------------
def test_position_reset_state_and_covariance_at_the_record_time():
    imu = make_imu(17.0)
    gnss = position_jump(make_gnss(gnss_times(17.0, offset_s=0.0)))   # on IMU samples
    params = gated_params()
    nav, steps = stream_fixes(params, imu, gnss, record_nodes=True)
    assert [int(s["records"][0, 2]) for s in steps] == [1] * 10 + [0] * 5 + [4, 1]
    reset = steps[15]
    assert reset["t"] == pytest.approx(JUMP_AT_S + T_RESET_S, abs=1e-9)
    (rec_pos, rec_vel), before, after = reset["records"], reset["before"], reset["after"]
    assert (rec_pos[1], rec_pos[2]) == (KIND_GNSS_POSITION, STATUS_RESET)
    assert (rec_vel[1], rec_vel[2]) == (KIND_GNSS_VELOCITY, STATUS_USED)
    # the record: z, S, nis as computed on the state and P before (§6 step 1)
    fix = reset["fix"]
    z, H, R = measurements.gnss_position(before["state"], LEVER_B, *fix[1:4], fix[7:10],
                                         nav.layout)
    S, nis = kalman.innovation_statistics(before["P"], z, H, R)
    np.testing.assert_array_equal(rec_pos[3:6], z)
    np.testing.assert_array_equal(rec_pos[6:9], np.diag(S))
    assert rec_pos[9] == nis > GATE
    assert z[0] == pytest.approx(-JUMP_N_M, abs=1e-6)        # INS minus fix
    # P: the position block the fix's own R, its cross-covariances zero; and the velocity block
    # used after it cannot bring them back (its H has no position columns)
    P, P0 = after["P"], before["P"]
    np.testing.assert_array_equal(P[em.POS, em.POS], R)
    np.testing.assert_array_equal(P[em.POS, 3:], 0.0)
    np.testing.assert_array_equal(P[3:, em.POS], 0.0)
    assert not np.array_equal(P[3:, 3:], P0[3:, 3:])         # the velocity block was used
    # the state: the antenna on the fix (to first order in the lever arm); the velocity block
    # after it (a perfect fix) leaves the velocity on the truth
    z_after, _, _ = measurements.gnss_position(after["state"], LEVER_B, *fix[1:4], fix[7:10],
                                               nav.layout)
    assert np.max(np.abs(z_after)) < 1e-6
    np.testing.assert_allclose(after["state"].v_n, V_N, rtol=0, atol=1e-4)
    # the smoother's dx (§10): the reset's x (x[kPos] = z), plus the velocity block's x (small on
    # a perfect fix), which has no position rows (its gain there is zero)
    assert np.array_equal(reset["dx"][em.POS], z)
    assert np.max(np.abs(reset["dx"][3:])) < 1e-4
    # §10 Resets: the propagation into the reset's node, and it alone, says so
    np.testing.assert_array_equal(np.flatnonzero(nav.smoother_nodes().reset), [reset["node"] - 1])
    # the run is over; the next fix, judged against R and the propagation, is used
    assert np.all(np.isnan(after["since"]))
    assert steps[16]["records"][0, 2] == STATUS_USED


def test_position_reset_without_velocity_changes_nothing_else():
    """A fix without velocity: the reset, and the velocity and accelerometer-bias variances widened
    by what the innovation's growth over the run explains (§8a, computed here from the records);
    a jump grows almost none of it, so the rest of P, the velocity, attitude and biases are those
    before, and dx is the reset's x alone."""
    imu = make_imu(16.0)
    gnss = position_jump(make_gnss(gnss_times(16.0, offset_s=0.0), with_velocity=False))
    nav, steps = stream_fixes(gated_params(), imu, gnss, record_nodes=True)
    first, reset = steps[10], steps[15]
    assert first["records"][0, 2] == STATUS_GATED and steps[9]["records"][0, 2] != STATUS_GATED
    assert reset["records"].shape[0] == 1 and reset["records"][0, 2] == STATUS_RESET
    P, P0 = reset["after"]["P"], reset["before"]["P"]
    dz = reset["records"][0, 3:6] - first["records"][0, 3:6]
    T = reset["t"] - first["t"]
    C_nb = reset["before"]["state"].C_nb
    widened = P0.copy()
    widened[em.VEL, em.VEL] += np.diag((2.0 * dz / T) ** 2)
    widened[em.ACCEL_BIAS, em.ACCEL_BIAS] += C_nb.T @ np.diag((2.0 * dz / T ** 2) ** 2) @ C_nb
    np.testing.assert_allclose(P[3:, 3:], widened[3:, 3:], rtol=1e-13, atol=1e-300)
    assert np.all(np.abs(2.0 * dz / T) < 0.05)          # a jump: the innovation hardly grew
    np.testing.assert_array_equal(P[em.POS, em.POS], np.diag(reset["fix"][7:10] ** 2))
    np.testing.assert_array_equal(P[em.POS, 3:], 0.0)
    s0, s1 = reset["before"]["state"], reset["after"]["state"]
    np.testing.assert_array_equal(s1.v_n, s0.v_n)
    np.testing.assert_allclose(s1.q_nb, s0.q_nb, rtol=0, atol=1e-15)
    x = np.zeros(nav.layout.n)
    x[em.POS] = reset["records"][0, 3:6]
    np.testing.assert_array_equal(reset["dx"], x)
    # lat -= dr_N / Rm (§7): 50 m north
    assert (s1.lat_rad - s0.lat_rad) * (M_EQ + H0) == pytest.approx(JUMP_N_M, abs=1e-3)


# ---- (3) the velocity block resets on its own run, independently of the position's ----------
def test_velocity_jump_resets_the_velocity_block_on_its_own_timer():
    """The velocity jumps by 10 m/s north at a fix time, unseen by the IMU. That fix's position
    still agrees, its velocity does not: the velocity run starts at 10 s, the position run one
    fix later (10 m off by then). Each resets T_r after its own start: the velocity at 15 s (its
    reset leaves the position block alone), the position at 16 s; then both are used."""
    imu = make_imu(22.0)
    dv_n = np.array([10.0, 0.0, 0.0])
    gnss = velocity_jump(make_gnss(gnss_times(22.0, offset_s=0.0)), JUMP_AT_S, dv_n)
    nav, steps = stream_fixes(gated_params(), imu, gnss, record_nodes=True)
    rec = nav.records
    assert statuses(rec, KIND_GNSS_VELOCITY) == [1] * 10 + [0] * 5 + [4] + [1] * 6
    assert statuses(rec, KIND_GNSS_POSITION) == [1] * 11 + [0] * 5 + [4] + [1] * 5
    # (position, velocity) runs after each fix: the velocity's from 10 s, the position's from
    # 11 s, each emptied by its own reset
    t10, t11 = steps[10]["t"], steps[11]["t"]
    since = np.array([s["after"]["since"] for s in steps])
    np.testing.assert_array_equal(since[9:18], [[np.nan, np.nan], [np.nan, t10]]
                                  + [[t11, t10]] * 4 + [[t11, np.nan]] + [[np.nan, np.nan]] * 2)
    # the velocity reset at 15 s: P's velocity block the fix's R, its cross-covariances zero, the
    # position block (rejected at that fix) as it was
    v_reset = steps[15]
    P, P0 = v_reset["after"]["P"], v_reset["before"]["P"]
    np.testing.assert_array_equal(P[em.VEL, em.VEL], np.diag(gnss[15, 10:13] ** 2))
    others = np.r_[0:3, 6:nav.layout.n]
    np.testing.assert_array_equal(P[em.VEL][:, others], 0.0)
    np.testing.assert_array_equal(P[others][:, em.VEL], 0.0)
    np.testing.assert_array_equal(P[np.ix_(others, others)], P0[np.ix_(others, others)])
    # v_new = v_gnss - C_nb (omega_nb_b x l_b): the body barely turns, so the fix's velocity
    np.testing.assert_allclose(v_reset["after"]["state"].v_n, V_N + dv_n, rtol=0, atol=1e-3)
    # each reset marks the propagation into its node for the smoother (§10 Resets)
    np.testing.assert_array_equal(np.flatnonzero(nav.smoother_nodes().reset),
                                  [steps[15]["node"] - 1, steps[16]["node"] - 1])
    # at the end: the new velocity and track within the fixes' 1-sigma
    np.testing.assert_allclose(nav.v_n, V_N + dv_n, rtol=0, atol=0.1)
    assert np.all(np.abs(position_error_m(nav.nav_row()[None])[0]
                         - dv_n * (nav.t_s - JUMP_AT_S)) < gnss[0, 7:10])


# ---- (4) isolated outliers: each run is emptied by the next used fix -------------------------
def test_isolated_outliers_never_reset():
    """An outlier every 3rd fix: 20 rejections over 60 s (far more than T_r in all) but every run
    is one fix long, emptied by the good fix after it, so no reset."""
    imu = make_imu(60.0)
    gnss = make_gnss(gnss_times(60.0))
    gnss[2::3, 1] += 50.0 / (M_EQ + H0)
    out = run_batch(gated_params(), make_init(), imu, gnss, NO_MAG)
    pos = statuses(out["innovations"], KIND_GNSS_POSITION)
    assert pos == [1, 1, 0] * 20
    assert np.all(np.abs(position_error_m(out["nav"])) < 1e-4)
    # the run, as the navigator holds it: started by the outlier, emptied by the next good fix
    gnss = make_gnss(gnss_times(12.0, offset_s=0.0))
    gnss[2::3, 1] += 50.0 / (M_EQ + H0)
    _, steps = stream_fixes(gated_params(), make_imu(12.0), gnss)
    for i, s in enumerate(steps):
        np.testing.assert_array_equal(s["after"]["since"],
                                      [s["t"] if i % 3 == 2 else np.nan, np.nan])
    # two outliers in a row, T_r = 1 s: the second is 1 s into its run and resets
    gnss = make_gnss(gnss_times(8.0))
    gnss[[4, 5], 1] += 50.0 / (M_EQ + H0)
    out = run_batch(gated_params(gnss_reset_after_s=1.0), make_init(), make_imu(8.0), gnss,
                    NO_MAG)
    assert statuses(out["innovations"], KIND_GNSS_POSITION) == [1, 1, 1, 1, 0, 4, 0, 4]


# ---- (5) stale fixes and fixes without velocity leave the runs alone -------------------------
def test_stale_fixes_do_not_touch_the_run():
    """Stale fixes during a run of position rejections, one on the old position (it would be
    used) and one on the new (rejected): status -1, the run's start unchanged, and the reset comes
    at the same fix, with the same state, as without them."""
    imu = make_imu(17.0)
    gnss = position_jump(make_gnss(gnss_times(17.0, offset_s=0.0)))
    params = gated_params()
    stale_good, stale_jumped = make_gnss([T0 + 11.5]), position_jump(make_gnss([T0 + 12.5]),
                                                                     at_s=T0)
    plain = Navigator(params, make_init(), t0_s=T0)
    with_stale = Navigator(params, make_init(), t0_s=T0)
    fix_at_row = {int(round((g[0] - T0) / IMU_DT)): g for g in gnss}
    for k in range(len(imu)):
        for nav in (plain, with_stale):
            if k > 0:
                nav.push_imu(imu[k, 0], imu[k, 1:4], imu[k, 4:7])
            if k in fix_at_row:
                g = fix_at_row[k]
                nav.push_gnss(imu[k, 0], *g[1:4], g[4:7], g[7:10], g[10:13])
        if k in (1300, 1400):                       # at 13 s and 14 s, within the run
            for g in (stale_good, stale_jumped):
                with_stale.push_gnss(*g[0, :4], g[0, 4:7], g[0, 7:10], g[0, 10:13])
                assert with_stale.records[-1, 2] == STATUS_STALE
                np.testing.assert_array_equal(with_stale.gnss_rejected_since_s,
                                              [imu[1000, 0], np.nan])
    rec = with_stale.records
    np.testing.assert_array_equal(rec[rec[:, 2] != STATUS_STALE], plain.records)
    assert np.sum(rec[:, 2] == STATUS_STALE) == 8             # 4 fixes, position and velocity
    np.testing.assert_array_equal(with_stale.nav_row(), plain.nav_row())
    np.testing.assert_array_equal(with_stale.P, plain.P)
    assert statuses(plain.records, KIND_GNSS_POSITION) == [1] * 10 + [0] * 5 + [4, 1]


def test_fix_without_velocity_leaves_the_velocity_run_alone():
    """The velocity fixes are 3 m/s off from 10 s on, the positions right; the fix at 12 s has no
    velocity: the velocity run still starts at 10 s and resets at 15 s (emptied or restarted by
    that fix, it would reset at 17 or 18 s)."""
    imu = make_imu(16.5)
    gnss = make_gnss(gnss_times(16.5, offset_s=0.0))
    gnss[10:, 4] += 3.0
    gnss[12, 4:7] = np.nan
    _, steps = stream_fixes(gated_params(), imu, gnss)
    assert steps[12]["records"].shape[0] == 1                 # position only
    np.testing.assert_array_equal(steps[12]["before"]["since"], [np.nan, steps[10]["t"]])
    np.testing.assert_array_equal(steps[12]["after"]["since"], [np.nan, steps[10]["t"]])
    vel = [int(s["records"][1, 2]) for i, s in enumerate(steps) if i != 12]
    assert vel == [1] * 10 + [0, 0, 0, 0, 4]
    assert all(int(s["records"][0, 2]) == STATUS_USED for s in steps)


def test_navigator_starts_with_empty_runs():
    nav = Navigator(gated_params(), make_init(), t0_s=T0)
    assert np.all(np.isnan(nav.gnss_rejected_since_s))


# ---- (6) the smoother across a reset (§10 Resets) ------------------------------------------
def test_smoother_restarts_at_a_reset():
    """The 50 m jump of (1) is real (the antenna moved; the IMU, on the old track, is right):
    the backward pass restarts at the node before the reset, so the smoothed track before it
    stays on the old track (carried back through the reset's x, it was pulled up to ~50 m
    north), the smoothed sigmas never exceed the filtered ones (the reset's R, above the P- it
    replaces, was carried back into ~12 % larger ones), and the rows after it are smoothed as
    ever."""
    imu = make_imu(25.0)
    gnss = position_jump(make_gnss(gnss_times(25.0)))
    out = run_batch(gated_params(), make_init(), imu, gnss, NO_MAG, smooth=True)
    rec = out["innovations"]
    pos = rec[rec[:, 1] == KIND_GNSS_POSITION]
    assert statuses(rec, KIND_GNSS_POSITION) == [1] * 10 + [0] * 5 + [4] + [1] * 9
    t_reset = pos[15, 0]
    s = out["smoothed"]
    assert s["heading_hold_released"] is False
    for key in ("nav", "std", "cov_blocks", "bias"):
        assert np.all(np.isfinite(s[key])), key
    t = out["nav"][:, 0]
    before = t < t_reset
    # (a) before the reset: the old (true) track, as the filter's (1e-4 m, test (1))
    assert np.max(np.abs(position_error_m(s["nav"][before]))) < 1e-3
    # (b) at every row, the smoothed sigmas within the filtered ones (position and all others)
    assert np.all(s["std"][:, em.POS] <= out["std"][:, em.POS] * (1.0 + 1e-12))
    assert np.all(s["std"] <= out["std"] * (1.0 + 1e-12))
    # the row of the node before the reset (the fix splits the step after it) is where the pass
    # restarts: dxs = 0, Ps = P+, the filter's row; the rows before the last fix used before the
    # jump are smoothed by the fixes up to it
    assert_row_is_the_filters(s, out, np.flatnonzero(before)[-1])
    assert np.all(s["std"][t < pos[9, 0], em.POS] < out["std"][t < pos[9, 0], em.POS])
    # (c) after the reset, up to the last fix, every row is smoothed: its position and sigmas
    # differ from the filter's (after the last fix nothing is ahead to smooth with); the last
    # row is the filter's (dxs_J = 0, Ps_J = P+_J)
    smoothed = (t > t_reset) & (t < gnss[-1, 0])
    assert np.count_nonzero(smoothed) == 900
    assert np.all(np.any(s["nav"][smoothed, 1:4] != out["nav"][smoothed, 1:4], axis=1))
    assert np.all(np.all(s["std"][smoothed, em.POS] < out["std"][smoothed, em.POS], axis=1))
    assert_row_is_the_filters(s, out, -1)
    # the filter's rows are the same with or without the smoother
    plain = run_batch(gated_params(), make_init(), imu, gnss, NO_MAG)
    for key in ("nav", "std", "cov_blocks", "bias", "innovations"):
        assert np.array_equal(plain[key], out[key]), key


def assert_row_is_the_filters(smoothed, filtered, k):
    """Smoothed row k is filter row k (dxs = 0, Ps = P+): exactly but for the Euler angles,
    through a feedback with a zero rotation (§7, to rounding)."""
    for key in ("std", "cov_blocks", "bias", "extra"):
        assert np.array_equal(smoothed[key][k], filtered[key][k]), key
    assert np.array_equal(smoothed["nav"][k, :7], filtered["nav"][k, :7])
    np.testing.assert_allclose(smoothed["nav"][k, 7:], filtered["nav"][k, 7:], rtol=0, atol=1e-15)


def test_smoothed_rows_before_a_reset_are_those_of_a_run_that_ends_there():
    """Nothing after a reset reaches the nodes before it (§10 Resets): the smoothed rows up to the
    node before the reset are, bit for bit, those of the same run cut there (the batch driver is
    causal, so the cut run's nodes are the first ones of the whole)."""
    imu = make_imu(25.0)
    gnss = position_jump(make_gnss(gnss_times(25.0)))
    whole = run_batch(gated_params(), make_init(), imu, gnss, NO_MAG, smooth=True)
    rec = whole["innovations"]
    t_reset = rec[rec[:, 2] == STATUS_RESET, 0]
    assert t_reset.shape == (1,)
    k = np.flatnonzero(imu[:, 0] < t_reset[0])[-1]             # the row before the reset
    cut = run_batch(gated_params(), make_init(), imu[:k + 1], gnss[gnss[:, 0] <= imu[k, 0]],
                    NO_MAG, smooth=True)
    for key in ("nav", "std", "cov_blocks", "bias", "extra"):
        assert np.array_equal(cut["smoothed"][key], whole["smoothed"][key][:k + 1]), key


def random_tape(rng, n_nodes, n=4):
    """A tape of §10 (the arguments of rts_backward) of a linear closed-loop filter: P- = Phi P+
    Phi^T + Q, P+ = (I - K H) P- with a full-state measurement of unit covariance, and random
    corrections dx."""
    P_plus, Phi, P_minus = [np.eye(n)], [], []
    for _ in range(n_nodes - 1):
        F = np.eye(n) + 0.2 * rng.normal(size=(n, n))
        B = rng.normal(size=(n, n))
        P = F @ P_plus[-1] @ F.T + 0.1 * (B @ B.T + np.eye(n))
        Phi.append(F)
        P_minus.append(P)
        P_plus.append(P - P @ np.linalg.solve(P + np.eye(n), P))
    return (np.array(P_plus), np.array(Phi), np.array(P_minus),
            rng.normal(size=(n_nodes, n)))


def test_backward_pass_restarts_before_a_reset():
    """§10 Resets, on the pass alone: with the propagation m -> m+1 marked, dxs_m = 0 and
    Ps_m = P+_m; the nodes up to m are smoothed as if the tape ended at m, those after it as if
    there were no mark; two marks, each restarts; and without the marks the pass differs."""
    rng = np.random.default_rng(11)
    n_nodes, m = 12, 6
    P_plus, Phi, P_minus, dx = random_tape(rng, n_nodes)
    reset = np.zeros(n_nodes - 1, dtype=bool)
    reset[m] = True
    dxs, Ps = smoother.rts_backward(P_plus, Phi, P_minus, dx, reset)
    assert np.array_equal(dxs[m], np.zeros(4)) and np.array_equal(Ps[m], P_plus[m])
    dxs_end, Ps_end = smoother.rts_backward(P_plus[:m + 1], Phi[:m], P_minus[:m], dx[:m + 1])
    assert np.array_equal(dxs[:m + 1], dxs_end) and np.array_equal(Ps[:m + 1], Ps_end)
    dxs_none, Ps_none = smoother.rts_backward(P_plus, Phi, P_minus, dx)
    assert np.array_equal(dxs[m + 1:], dxs_none[m + 1:])
    assert np.array_equal(Ps[m + 1:], Ps_none[m + 1:])
    # not vacuous: without the mark node m and those before it take in the nodes after it
    assert np.all(np.abs(dxs_none[:m + 1] - dxs[:m + 1]).max(axis=1) > 1e-3)
    assert np.all(np.abs(Ps_none[:m + 1] - Ps[:m + 1]).max(axis=(1, 2)) > 1e-6)
    # None is no mark; two marks: the stretch between them is smoothed as a tape of its own
    reset_none = smoother.rts_backward(P_plus, Phi, P_minus, dx, None)
    assert all(np.array_equal(a, b) for a, b in zip(reset_none, (dxs_none, Ps_none)))
    reset[2] = True
    dxs2, Ps2 = smoother.rts_backward(P_plus, Phi, P_minus, dx, reset)
    assert np.array_equal(dxs2[2], np.zeros(4)) and np.array_equal(Ps2[2], P_plus[2])
    dxs_mid, Ps_mid = smoother.rts_backward(P_plus[3:m + 1], Phi[3:m], P_minus[3:m], dx[3:m + 1])
    assert np.array_equal(dxs2[3:m + 1], dxs_mid) and np.array_equal(Ps2[3:m + 1], Ps_mid)
    assert np.array_equal(dxs2[m:], dxs[m:]) and np.array_equal(Ps2[m:], Ps[m:])
    with pytest.raises(ValueError, match="reset"):
        smoother.rts_backward(P_plus, Phi, P_minus, dx, reset[:-1])


def test_reset_at_node_0_marks_no_propagation():
    """A reset at t_0 (T_r below the tolerance: the first rejection resets) is at node 0, which
    no propagation leads to and no node precedes: no mark, and the run smooths as ever."""
    imu = make_imu(5.0)
    gnss = position_jump(make_gnss(gnss_times(5.0, offset_s=0.0)), at_s=T0)
    params = gated_params(gnss_reset_after_s=1e-12)
    nav, steps = stream_fixes(params, imu, gnss, record_nodes=True)
    assert steps[0]["node"] == 0 and steps[0]["records"][0, 2] == STATUS_RESET
    assert [int(st["records"][0, 2]) for st in steps[1:]] == [STATUS_USED] * 4
    assert not np.any(nav.smoother_nodes().reset)
    out = run_batch(params, make_init(), imu, gnss, NO_MAG, smooth=True)
    assert all(np.all(np.isfinite(v)) for k, v in out["smoothed"].items() if k != "extra")
