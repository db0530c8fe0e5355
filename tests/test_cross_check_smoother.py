"""Cross-check of the fixed-interval smoother (docs/algorithm.md §10):
insfusion._core.run_batch(..., smooth=True)["smoothed"] against the NumPy reference's
run_batch(..., smooth=True)["smoothed"], key by key, on the whole-run scenario of
test_cross_check.py (its builders and fixtures, imported): a manoeuvring vehicle, 100 Hz IMU
with biases and noise, 1 Hz GNSS 3.7 ms after IMU samples (split steps) with a lever arm, fixes
on and within tol of an IMU sample, fixes without velocity, a stale fix, the magnetometer at
every IMU epoch.

Cases: 15 states (plain, second-order Phi, an increment variance, chi-square gates over the
whole 40 s with its outlier fixes, the same with GNSS resets after a jump of the fixes and a
velocity fault (the smoother restarts at each), heading mode), 21 states with the magnetometer blocks (3-axis;
the hard iron learned by the sphere fit of §5a step 0 in the first 1.7 s; heading mode), 21 with
the scale factors, 27 (all); most on the first 12 s (1201 rows), two on the whole 4001. In the
two heading-mode cases the filter uses heading-only updates with the gain held off roll and
pitch, so both engines smooth a forward pass of their own with the hold released (§10
"Heading-only updates", out["smoothed"]["heading_hold_released"] True; False in every other
case), at the same tolerance.

How differences are measured (as in test_cross_check): |C++ - reference| <= 1e-9 * scale, the
scale the largest |reference| of the quantity compared: smoothed position as NED metres against
the trajectory's extent, velocity (3 columns together), roll, pitch and yaw each (wrapped
difference), std one column at a time, cov_blocks one block (position, velocity, attitude) at a
time, bias one column at a time, extra one 3-block at a time. The time column must be equal.

Until the C++ core has the smoother, these fail with a TypeError on the `smooth` keyword.
"""
from __future__ import annotations

import numpy as np
import pytest

from insfusion.params import MAG_FUSION_HEADING
from insfusion.reference import run_batch as ref_run_batch
from insfusion.reference.rotation import dcm_from_euler, dcm_from_quat, rotvec_from_dcm
from test_cross_check import (RUN_RTOL, _ned_m, _state_labels, _truth_and_increments,
                              _variant_args, _wrap, _write_report, check, core,
                              scenario)  # noqa: F401 (fixtures)

SHORT_ROWS = 1201            # 12 s: 12 split fixes, the fixes on and within tol of a sample
FULL_ROWS = None             # the whole scenario (4001 rows)

# case -> (variant of test_cross_check, rows)
SMOOTH_CASES = {
    "plain": ("plain", SHORT_ROWS),
    "plain_full": ("plain", FULL_ROWS),
    "second_order_phi": ("second_order_phi", SHORT_ROWS),
    "increment_var": ("increment_var", SHORT_ROWS),
    "nis_gates_full": ("nis_gates", FULL_ROWS),
    "gnss_reset_full": ("gnss_reset", FULL_ROWS),
    "mag_blocks_vector": ("mag_blocks_vector", SHORT_ROWS),
    "mag_blocks_learning": ("mag_blocks_learning", SHORT_ROWS),
    "mag_heading": ("mag_heading", SHORT_ROWS),
    "heading_15": ("heading_15", SHORT_ROWS),
    "scale_factors": ("scale_factors", SHORT_ROWS),
    "all_27": ("all_27", SHORT_ROWS),
}
SMOOTHED_KEYS = ("nav", "std", "cov_blocks", "bias", "extra")
RELEASED = "heading_hold_released"       # §10 Heading-only updates
HEADING_CASES = [c for c, (variant, _) in SMOOTH_CASES.items()
                 if variant in ("mag_heading", "heading_15")]


def _case_args(scenario, case):
    """(params, run_batch positional arguments, keyword arguments) of a case: the variant's,
    the IMU (and the increment variance) cut to the case's rows."""
    variant, rows = SMOOTH_CASES[case]
    params, args, kwargs = _variant_args(scenario, variant)
    if rows is not None:
        args = (args[0], args[1], args[2][:rows], args[3], args[4])
        kwargs = {k: v[:rows] for k, v in kwargs.items()}
    return params, args, kwargs


@pytest.fixture(scope="module")
def _smooth_cache():
    return {}


def _smooth_run(scenario, cache, case):
    """(case, params, C++ result, reference result) with smooth=True, once per module."""
    if case not in cache:
        params, args, kwargs = _case_args(scenario, case)
        c = core.run_batch(*args, **kwargs, smooth=True)
        r = ref_run_batch(*args, **kwargs, smooth=True)
        cache[case] = (case, params, c, r)
    return cache[case]


@pytest.fixture(scope="module", params=list(SMOOTH_CASES))
def smooth_runs(request, scenario, _smooth_cache):
    return _smooth_run(scenario, _smooth_cache, request.param)


def compare_rows(name: str, c: dict, r: dict, key_prefix: str) -> None:
    """The §8 columns of two row sets (nav, std, cov_blocks, bias, extra), C++ c against the
    reference r, each quantity with its own scale (see the module docstring)."""
    for key in SMOOTHED_KEYS:
        assert key in c, f"{name}: C++ has no {key!r}"
        assert c[key].shape == r[key].shape, f"{name}.{key}: C++ {c[key].shape}, reference {r[key].shape}"
    a, b = c["nav"], r["nav"]
    assert np.array_equal(a[:, 0], b[:, 0]), f"{name}: the time column differs"
    diff_m, rel_m = _ned_m(a, b)
    extent = max(float(np.abs(rel_m).max()), 1.0)
    check(f"{name}.nav.position_m", diff_m, np.zeros_like(diff_m), RUN_RTOL, scale=extent,
          key=f"{key_prefix}.nav.position_m")
    check(f"{name}.nav.vel_n", a[:, 4:7], b[:, 4:7], RUN_RTOL, key=f"{key_prefix}.nav.vel_n")
    for j, label in ((7, "roll"), (8, "pitch"), (9, "yaw")):
        d = _wrap(a[:, j] - b[:, j])
        check(f"{name}.nav.{label}", d, np.zeros_like(d), RUN_RTOL,
              scale=float(np.abs(b[:, j]).max()), key=f"{key_prefix}.nav.{label}")
    for j, label in enumerate(_state_labels(r["std"].shape[1])):
        check(f"{name}.std.{label}", c["std"][:, j], r["std"][:, j], RUN_RTOL,
              key=f"{key_prefix}.std")
    for blk, label in enumerate(("position", "velocity", "attitude")):
        check(f"{name}.cov_blocks.{label}", c["cov_blocks"][:, blk], r["cov_blocks"][:, blk],
              RUN_RTOL, key=f"{key_prefix}.cov_blocks")
    for j, label in enumerate(("bgx", "bgy", "bgz", "bax", "bay", "baz")):
        check(f"{name}.bias.{label}", c["bias"][:, j], r["bias"][:, j], RUN_RTOL,
              key=f"{key_prefix}.bias")
    for j in range(0, r["extra"].shape[1], 3):
        check(f"{name}.extra[{j}:{j + 3}]", c["extra"][:, j:j + 3], r["extra"][:, j:j + 3],
              RUN_RTOL, key=f"{key_prefix}.extra")


def test_smoothed_rows(smooth_runs):
    """C++ smoothed rows = reference smoothed rows, key by key, to 1e-9 relative; and the two
    engines agree on whether the hold of the heading gain was released (§10)."""
    case, _, c, r = smooth_runs
    assert "smoothed" in c, f"{case}: the C++ result has no 'smoothed'"
    assert set(c["smoothed"]) >= set(SMOOTHED_KEYS) | {RELEASED}, sorted(c["smoothed"])
    c_released, r_released = c["smoothed"][RELEASED], r["smoothed"][RELEASED]
    assert type(c_released) is bool, f"{case}: C++ {RELEASED} is {type(c_released)}"
    assert type(r_released) is bool
    assert bool(c_released) == r_released == (case in HEADING_CASES), (
        f"{case}: {RELEASED} C++ {c_released}, reference {r_released}")
    compare_rows(f"smooth[{case}]", c["smoothed"], r["smoothed"], f"smooth[{case}]")


def test_filter_rows_unchanged_by_smoothing(smooth_runs, scenario):
    """The filter's own outputs with smooth=True are those without it (§10: the smoother
    repeats the filter's arithmetic), in both engines, and still agree with each other."""
    case, _, c, r = smooth_runs
    _, args, kwargs = _case_args(scenario, case)
    c_plain = core.run_batch(*args, **kwargs)
    for key, value in c_plain.items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(c[key], value, equal_nan=True), f"{case}: C++ {key} changed"
        else:
            assert c[key] == value, f"{case}: C++ {key} changed"
    assert "smoothed" not in c_plain
    compare_rows(f"smooth[{case}].filter", c, r, f"smooth.filter[{case}]")


def test_last_smoothed_row_is_the_filter_row(smooth_runs):
    """§10 Rows: the last smoothed row is the filter's, in the C++ too (its attitude through
    the renormalization of q_nb: to rounding); except when the heading hold was released: the
    last row is then the released pass's, not the filter's (in both engines)."""
    case, _, c, r = smooth_runs
    s = c["smoothed"]
    if r["smoothed"][RELEASED]:
        for engine, out in (("C++", c), ("reference", r)):
            last, filt = out["smoothed"]["nav"][-1], out["nav"][-1]
            assert np.abs(_wrap(last[7:10] - filt[7:10])).max() > 1e-6, f"{case}: {engine}"
            assert not np.array_equal(out["smoothed"]["std"][-1], out["std"][-1]), case
        return
    for key in ("std", "cov_blocks", "bias", "extra"):
        np.testing.assert_array_equal(s[key][-1], c[key][-1], err_msg=f"{case}: {key}")
    np.testing.assert_array_equal(s["nav"][-1, :7], c["nav"][-1, :7], err_msg=case)
    np.testing.assert_allclose(s["nav"][-1, 7:], c["nav"][-1, 7:], rtol=0, atol=1e-14,
                               err_msg=case)


def test_cases_exercise_what_they_are_there_for(smooth_runs, scenario):
    """On the reference (the C++ is shown equal above): the smoother does move the rows by far
    more than the tolerance, the runs hold split steps, the learning case learns the hard iron
    by the sphere fit inside the run, the gated case rejects blocks, the heading cases use
    heading-only updates. The smoothed sigmas are below the filter's; in heading mode those of
    the released pass (§10), whose filtered covariance is not the filter's: measured below it
    too on these runs (max ratio 0.99999), asserted with a slack of 1e-6."""
    case, params, _, r = smooth_runs
    s, rec = r["smoothed"], r["innovations"]
    n = len(r["nav"])
    if params.mag_fusion == MAG_FUSION_HEADING:
        assert s[RELEASED] is True
        assert np.sum((rec[:, 1] == 3) & (rec[:, 2] == 1)) >= 1000
        assert np.all(s["std"] <= r["std"] * (1 + 1e-6))
    else:
        assert s[RELEASED] is False
        assert np.all(s["std"] <= r["std"] * (1 + 1e-12))
    assert np.all(s["std"][0, :9] < 0.8 * r["std"][0, :9])
    assert np.abs(_wrap(s["nav"][:n // 2, 9] - r["nav"][:n // 2, 9])).max() > 1e-4
    assert np.sum(scenario["split_rows"] < n) >= 10
    variant = SMOOTH_CASES[case][0]
    if variant == "mag_blocks_learning":
        t_learning = rec[rec[:, 1] == 4, 0]
        assert t_learning.size >= 20 and t_learning.max() < r["nav"][-1, 0] - 5.0
        # the fit moved the hard iron during the phase
        rows = r["nav"][:, 0] <= t_learning.max()
        assert np.abs(np.diff(r["extra"][rows, :3], axis=0)).max() > 1e-8
    if variant in ("nis_gates", "gnss_reset"):
        assert np.any(rec[:, 2] == 0)
    if variant == "gnss_reset":
        assert np.sum(rec[:, 2] == 4) >= 2   # the smoother restarts at each reset (§10 Resets)
    if variant == "second_order_phi":
        assert params.second_order_phi
    assert np.linalg.norm(params.lever_arm_b_m) > 1.0


def test_smoothed_single_imu_row(scenario):
    """One IMU row: one node, the smoothed row is the initial state after the measurements at
    t_0, in both engines."""
    args = (scenario["params"], scenario["init"], scenario["imu"][:1].copy(), scenario["gnss"],
            scenario["mag"])
    c, r = core.run_batch(*args, smooth=True), ref_run_batch(*args, smooth=True)
    compare_rows("smooth[single row]", c["smoothed"], r["smoothed"], "smooth.single_row")


def test_smoothed_imu_step_shorter_than_tolerance(scenario):
    """An IMU step of 0.4 us (< tol) is skipped (§8): no propagation, so rows 150 and 151 are
    one node (§10 Rows). Its smoothed row 150 takes that node's state; its time column is the
    row's own (t_150), as in the filter's rows."""
    n = 301
    imu = np.insert(scenario["imu"][:n], 151, scenario["imu"][150], axis=0)
    imu[151, 0] = imu[150, 0] + 0.4e-6
    imu[151, 1:] *= 0.4e-6 / 0.01
    gnss = scenario["gnss"][scenario["gnss"][:, 0] <= imu[-1, 0]]
    mag = scenario["mag"][scenario["mag"][:, 0] <= imu[-1, 0]]
    args = (scenario["params"], scenario["init"], imu, gnss, mag)
    c, r = core.run_batch(*args, smooth=True), ref_run_batch(*args, smooth=True)
    s = r["smoothed"]
    assert np.array_equal(s["std"][150], s["std"][151])
    assert s["nav"][150, 0] == imu[150, 0]
    compare_rows("smooth[short step]", c["smoothed"], s, "smooth.short_imu_step")


@pytest.fixture(scope="module")
def truth_q_nb(scenario):
    """The scenario's true attitude (q_nb per IMU row): its truth built again from the seed of
    test_cross_check's scenario (which keeps the position and velocity only), checked against
    it."""
    nav, quat, _ = _truth_and_increments(np.random.default_rng(20240601))
    assert np.array_equal(nav, scenario["truth"]), "the truth was not rebuilt: the seed changed?"
    return quat


def _truth_rms(rows, truth_nav, truth_q):
    """RMS (of the vector norm) of position (NED m), velocity (m/s), attitude (rad) errors."""
    n = len(rows)
    pos_m, _ = _ned_m(rows, truth_nav[:n])
    vel = rows[:, 4:7] - truth_nav[:n, 4:7]
    att = np.array([rotvec_from_dcm(dcm_from_euler(*row[7:10]) @ dcm_from_quat(q).T)
                    for row, q in zip(rows, truth_q[:n])])
    return [float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) for e in (pos_m, vel, att)]


@pytest.mark.parametrize("case", HEADING_CASES)
def test_heading_mode_smoothed_track_nearer_the_truth(case, scenario, _smooth_cache, truth_q_nb):
    """The scenario on which the backward pass over the held filter made the track worse
    (smoothed position RMS 3.16 m against the filter's 1.97 m, its sigmas up to 12-13x the
    filter's): with the hold released (§10) the smoothed position, velocity and attitude are
    nearer the truth than the filter's (measured: mag_heading 1.46 m, 0.16 m/s, 0.33 deg against
    1.97 m, 0.40 m/s, 2.10 deg; heading_15 1.46 m, 0.17 m/s, 0.33 deg against 1.97 m,
    0.40 m/s, 1.94 deg). The reference's (the C++ is shown equal above) and the C++'s."""
    _, _, c, r = _smooth_run(scenario, _smooth_cache, case)
    for engine, out in (("reference", r), ("C++", c)):
        f = _truth_rms(out["nav"], scenario["truth"], truth_q_nb)
        s = _truth_rms(out["smoothed"]["nav"], scenario["truth"], truth_q_nb)
        for label, a, b, gain in zip(("position", "velocity", "attitude"), s, f, (0.8, 0.5, 0.3)):
            assert a < gain * b, f"{case} {engine}: smoothed {label} RMS {a:.4g}, filter {b:.4g}"
