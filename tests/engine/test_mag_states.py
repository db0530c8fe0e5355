"""The magnetometer against a field that is not the model's (docs/algorithm.md §0.1, §5a): the
default filter (hard-iron and field-error states, learning phase, auto fusion) against the
report's 15-state filter (preset paper15), on simulated data whose field departs from the model
as the real one does. Short runs; the 30-minute Monte Carlo is tools/mag_study.py (README)."""
import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion import Config
from insfusion.evaluation.consistency import nees
from insfusion.evaluation.errors import nav_errors
from insfusion.params import KIND_MAG, KIND_MAG_MAGNITUDE, STATUS_USED
from insfusion.solution import OPTIONAL_BLOCK_COLUMNS

SKIP_S = 300.0


def _simulate(seed, duration_s=900.0, **mag):
    c = Config.preset("paper")
    return insfusion.simulate(c.replace(mag=dataclasses.replace(c.mag, **mag)), mode="urban", seed=seed,
                              duration_s=duration_s)


def _late_attitude_nees(ds, preset):
    sol = insfusion.run(ds, Config.preset(preset))
    err = nav_errors(sol.trajectory, ds.truth)
    late = err.t_s >= err.t_s[0] + SKIP_S
    return float(np.mean(nees(err, sol.cov_blocks)["attitude"][late])), sol, err


@pytest.fixture(scope="module")
def vertical_offset_runs():
    return [_simulate(seed, field_error_nT=(0.0, 0.0, 300.0)) for seed in (1, 2)]


def test_a_vertical_field_error_makes_the_report_filter_overconfident_not_the_default(vertical_offset_runs):
    """0.3 uT down (2 sigma of WMM's vertical error): the 15-state filter forces it into the tilt
    and claims a 1-sigma that does not cover it; the default estimates the model's error."""
    report = [_late_attitude_nees(ds, "paper15")[0] for ds in vertical_offset_runs]
    default = [_late_attitude_nees(ds, "paper")[0] for ds in vertical_offset_runs]
    # 3 dof: a consistent filter averages 3 (2 runs x 600 epochs/s of correlated errors: a wide margin)
    assert np.mean(default) < 4.5, default
    assert np.mean(report) > 8.0, report


def test_the_field_error_block_follows_the_offset(vertical_offset_runs):
    sol = insfusion.run(vertical_offset_runs[0], Config.preset("paper"))
    est, sd = sol.block_estimates["field_error"][-1], sol.block_std["field_error"][-1]
    # the vertical model error and a z hard iron are one for a car that stays level: the down
    # estimate is allowed the z hard iron's 1-sigma as well as its own
    assert abs(est[2] - 300e-9) < 3.0 * sd[2] + 3.0 * sol.block_std["mag_bias"][-1, 2]
    assert np.all(np.abs(est[:2]) < 3.0 * sd[:2])


def test_a_5_uT_hard_iron_is_learned_and_the_magnetometer_used():
    ds = _simulate(3, hard_iron_uT=(3.0, -3.5, 2.0))
    sol = insfusion.run(ds, Config.preset("paper"))
    inn = sol.innovations
    late = inn[:, 0] >= SKIP_S
    vector = late & (inn[:, 1] == KIND_MAG)
    assert np.mean(inn[vector, 2] == STATUS_USED) > 0.95
    # used throughout: in at least 90 % of the seconds after SKIP_S (a record per sample, or per
    # 0.1 s interval's mean, docs/algorithm.md §8c)
    seconds = np.arange(np.ceil(SKIP_S), np.floor(ds.mag.t_s[-1]))
    used_seconds = np.floor(inn[vector & (inn[:, 2] == STATUS_USED), 0])
    assert np.isin(seconds, used_seconds).mean() > 0.9
    # it learned from the field strength first, then steered the attitude
    assert np.any((inn[:, 1] == KIND_MAG_MAGNITUDE) & (inn[:, 2] == STATUS_USED))
    b, sd = sol.block_estimates["mag_bias"][-1], sol.block_std["mag_bias"][-1]
    # x and y turn with the car and are learned; z is one with the vertical model error for a car
    assert np.all(np.abs(b[:2] - [3e-6, -3.5e-6]) < 3.0 * sd[:2])
    assert np.all(sd[:2] < 0.3e-6)
    # the heading after the learning is as good as without the hard iron (same seed)
    clean = insfusion.run(_simulate(3), Config.preset("paper"))
    def late_heading(s):
        e = nav_errors(s.trajectory, ds.truth)
        k = e.t_s >= SKIP_S
        return np.sqrt(np.mean(np.degrees(e.euler_rad[k, 2]) ** 2))
    assert late_heading(sol) < 1.3 * late_heading(clean) + 0.02


def _calibrated(ds):
    """ds with its magnetometer said to be calibrated: the simulator calls any iron raw."""
    return dataclasses.replace(ds, mag=dataclasses.replace(ds.mag, calibrated=True))


def test_what_a_calibration_leaves_is_the_hard_iron_blocks_job():
    """A 1 uT hard iron on samples said to be calibrated (the calibrated prior's 1-sigma): the
    default's roll/pitch stay where the same seed puts them without it, within their 1-sigma;
    without the hard-iron block, or in the report's filter, the residual goes into the tilt."""
    seed = 5
    residual = _calibrated(_simulate(seed, hard_iron_uT=(0.6, -0.6, 0.5)))
    clean = _simulate(seed)
    assert clean.mag.calibrated
    no_block = Config.preset("paper")
    no_block = no_block.replace(filter=dataclasses.replace(no_block.filter, mag_bias_states=False))

    def late_roll_pitch_rms_deg(ds, config):
        sol = insfusion.run(ds, config)
        e = nav_errors(sol.trajectory, ds.truth)
        k = e.t_s >= SKIP_S
        return float(np.sqrt(np.mean(np.degrees(e.euler_rad[k, :2]) ** 2))), sol

    default, sol = late_roll_pitch_rms_deg(residual, Config.preset("paper"))
    default_clean, _ = late_roll_pitch_rms_deg(clean, Config.preset("paper"))
    assert default < 1.3 * default_clean + 0.005, (default, default_clean)
    b, sd = sol.block_estimates["mag_bias"][-1], sol.block_std["mag_bias"][-1]
    assert np.all(np.abs(b[:2] - [0.6e-6, -0.6e-6]) < 3.0 * sd[:2])   # x, y turn with the car
    # without the block (README, "What the exact field costs": 13x over 30 min), the report's 12x
    assert late_roll_pitch_rms_deg(residual, no_block)[0] > 4.0 * default
    assert late_roll_pitch_rms_deg(residual, Config.preset("paper15"))[0] > 4.0 * default


def test_solution_csv_carries_the_optional_blocks_with_their_sigma(tmp_path):
    ds = _simulate(4, duration_s=60.0)
    sol = insfusion.run(ds, Config.preset("paper"))
    sol.write(tmp_path)
    header = (tmp_path / "solution.csv").read_text().splitlines()[0].split(",")
    for name in ("mag_bias", "field_error"):
        for col in OPTIONAL_BLOCK_COLUMNS[name][0]:
            assert col in header and "std_" + col in header
    assert "gyro_scale_x_ppm" not in header
    data = np.loadtxt(tmp_path / "solution.csv", delimiter=",", skiprows=1)
    k = header.index("std_field_error_d_nT")
    assert 100.0 < data[0, k] < 142.0          # the prior: WMM2025's 141 nT down, shrinking
    summary = (tmp_path / "summary.txt").read_text()
    assert "magnetometer:" in summary and "field strength only" in summary


def test_the_report_filter_has_15_states_and_no_extra_columns(tmp_path):
    ds = _simulate(4, duration_s=30.0)
    sol = insfusion.run(ds, Config.preset("paper15"))
    assert sol.block_estimates == {}
    sol.write(tmp_path)
    assert "mag_bias_x_uT" not in (tmp_path / "solution.csv").read_text().splitlines()[0]


@pytest.mark.parametrize("why", ["no magnetometer data", "no magnetometer samples", "the magnetometer not used"])
def test_without_magnetometer_samples_the_blocks_are_left_out_and_change_nothing(why):
    """No sample reaches the hard-iron and field-error blocks and nothing couples them to the other
    states, so they are left out (15 states); kept, they would give the same forward navigation to
    the last bit (the engine run with them on the same inputs), the same smoothed one up to
    rounding (the backward pass sums over more columns), and only carry their prior."""
    from insfusion import _core
    from insfusion.engine import prepare, state_blocks
    from insfusion.initial_state import initial_state
    ds = _simulate(5, duration_s=120.0)
    config = Config.preset("paper")
    if why == "no magnetometer data":
        ds = dataclasses.replace(ds, mag=None)
    elif why == "no magnetometer samples":
        ds = dataclasses.replace(ds, mag=dataclasses.replace(ds.mag, t_s=ds.mag.t_s[:0], field_b_T=ds.mag.field_b_T[:0]))
    else:
        config = config.replace(filter=dataclasses.replace(config.filter, use_mag=False))
    sol = insfusion.run(ds, config)
    assert sol.block_estimates == {} and sol.cov_blocks.shape[0] == ds.imu.t_s.size
    assert "state: no magnetometer sample to fuse, so the hard-iron and field-error blocks left out " \
           "(nothing would move them from the prior)" in sol.notes
    assert not any("magnetometer fused as the mean" in n for n in sol.notes)
    assert ("no magnetometer data: heading is observable only through GNSS in motion" in sol.notes) == (
        why != "the magnetometer not used")
    inputs = prepare(ds, config)
    assert state_blocks(inputs.params)["size"] == 15
    kept = dataclasses.replace(inputs.params, mag_bias_states=True, field_error_states=True)
    kept_init, _ = initial_state(ds, config, state_blocks(kept))
    with_blocks = _core.run_batch(kept, kept_init, inputs.imu, inputs.gnss, inputs.mag, inputs.imu_increment_var)
    without = _core.run_batch(inputs.params, inputs.init, inputs.imu, inputs.gnss, inputs.mag, inputs.imu_increment_var)
    assert with_blocks["std"].shape[1] == 21
    for key in ("nav", "cov_blocks", "bias"):
        np.testing.assert_array_equal(with_blocks[key], without[key])
    np.testing.assert_array_equal(with_blocks["std"][:, :15], without["std"])
    np.testing.assert_array_equal(with_blocks["innovations"], without["innovations"])
    args = (inputs.imu, inputs.gnss, inputs.mag, inputs.imu_increment_var)
    every_step = {"covariance_interval_s": 0.0}   # what the smoother needs (§8c)
    smoothed_with = _core.run_batch(dataclasses.replace(kept, **every_step), kept_init, *args, smooth=True)["smoothed"]
    smoothed = _core.run_batch(dataclasses.replace(inputs.params, **every_step), inputs.init, *args,
                               smooth=True)["smoothed"]
    for key in ("nav", "cov_blocks", "bias"):   # measured: 3e-14 in nav, 6e-13 in cov_blocks
        np.testing.assert_allclose(smoothed_with[key], smoothed[key], rtol=1e-9, atol=1e-11)
