"""insfusion magcal: the hard and soft iron from the field strength alone, or against the
attitude of an INS/GNSS run (magcal.py)."""
import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion.magcal import (CalibrationError, apply_calibration, calibrate, calibrate_dataset,
                              calibrate_with_attitude, read_calibration)
from insfusion.reference.rotation import dcm_from_euler, dcm_from_quat, quat_from_rotvec

FIELD_N_T = np.array([17e-6, 1e-6, 48e-6])
SOFT = np.array([[1.03, 0.02, 0.01], [0.02, 0.98, -0.015], [0.01, -0.015, 1.01]])
HARD_T = np.array([3e-6, -3.5e-6, 2e-6])


def _samples(euler, soft=SOFT, hard=HARD_T, seed=1):
    rng = np.random.default_rng(seed)
    m = np.array([soft @ dcm_from_euler(*e).T @ FIELD_N_T + hard for e in euler])
    return m + 0.4e-6 * rng.standard_normal(m.shape)


def _strength(n):
    return np.full(n, np.linalg.norm(FIELD_N_T))


def test_orientations_over_the_sphere_recover_hard_and_soft_iron():
    rng = np.random.default_rng(3)
    euler = np.column_stack([rng.uniform(-np.pi, np.pi, 3000), rng.uniform(-1.4, 1.4, 3000),
                             rng.uniform(-np.pi, np.pi, 3000)])
    cal = calibrate(_samples(euler), _strength(3000), source="sphere")
    assert cal.undetermined == []
    assert np.max(np.abs(cal.hard_iron_T - HARD_T)) < 0.3e-6            # the 0.3 uT
    assert np.max(np.abs(cal.soft_iron - SOFT)) < 0.01                  # and 1 %
    assert cal.coverage > 0.9
    # the calibrated samples have the model's strength to the noise
    m_cal = cal.apply_T(_samples(euler, seed=4))
    assert np.std(np.linalg.norm(m_cal, axis=1) - np.linalg.norm(FIELD_N_T)) < 0.5e-6
    assert cal.residual_rms_T < 0.5e-6 < cal.raw_residual_rms_T


def test_a_car_turning_flat_cannot_tell_the_vertical_parameters():
    """Yaw only: m_z never changes, so b_z, S_zz and the z couplings trade with one another."""
    rng = np.random.default_rng(5)
    euler = np.column_stack([np.radians(rng.normal(0.0, 0.5, 3000)), np.radians(rng.normal(0.0, 0.5, 3000)),
                             np.linspace(0.0, 6 * np.pi, 3000)])
    cal = calibrate(_samples(euler), _strength(3000), source="car")
    for name in ("hard_iron_z", "soft_iron_zz", "soft_iron_xz", "soft_iron_yz"):
        assert name in cal.undetermined
    assert "soft_iron_xy" in cal.determined
    text = "\n".join(cal.summary())
    assert "NOT determined by this motion" in text and "hard_iron_z" in text
    # what it fitted still explains the samples: the field strength is the model's to the noise
    assert cal.residual_rms_T < 0.6e-6 < cal.raw_residual_rms_T


def test_a_log_at_rest_is_refused_with_a_reason():
    with pytest.raises(CalibrationError, match="determine none.*at rest"):
        calibrate(_samples(np.zeros((500, 3))), _strength(500), source="rest")
    with pytest.raises(CalibrationError, match="at least 50"):
        calibrate(_samples(np.zeros((10, 3))), _strength(10), source="few")


def test_the_calibration_file_round_trips_and_applies(tmp_path):
    rng = np.random.default_rng(6)
    euler = np.column_stack([rng.uniform(-np.pi, np.pi, 2000), rng.uniform(-1.4, 1.4, 2000),
                             rng.uniform(-np.pi, np.pi, 2000)])
    cal = calibrate(_samples(euler), _strength(2000), source="sphere")
    path = tmp_path / "cal.toml"
    path.write_text(cal.to_toml())
    back = read_calibration(path)
    assert np.allclose(back.hard_iron_T, cal.hard_iron_T, rtol=1e-5, atol=1e-12)
    assert np.allclose(back.soft_iron, cal.soft_iron, rtol=1e-8)
    assert np.allclose(back.hard_iron_std_T, cal.hard_iron_std_T, rtol=1e-5)
    m = _samples(euler[:5])
    assert np.allclose(back.apply_T(m), cal.apply_T(m), rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize("text, match", [
    ("[mag_calibration]\nsoft_iron = [[1,0,0],[0,1,0],[0,0,1]]\n", "hard_iron_uT"),
    ("[mag_calibration]\nhard_iron_uT = [1, 2]\n", "hard_iron_uT"),
    ("[mag_calibration]\nhard_iron_uT = [1, 2, 3]\nsoft_iron = [[1,0,0],[0,1,0],[0,0,-1]]\n", "positive determinant"),
    ("[mag_calibration]\nhard_iron_uT = [1, 2, 3]\nsoft_iron = [[3,0,0],[0,1,0],[0,0,1]]\n", "between 0.5 and 2"),
    ("[mag_calibration]\nhard_iron_uT = [1, 2, 3]\ncolour = 1\n", "unknown key"),
    ("[calibration]\nhard_iron_uT = [1, 2, 3]\n", r"\[mag_calibration\]"),
])
def test_a_bad_calibration_file_names_file_and_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as err:
        read_calibration(path)
    assert str(path) in str(err.value)


def test_magcal_and_run_with_the_calibration_from_the_command_line(tmp_path, capsys):
    """A simulated drive with 5 uT of hard iron and 3 % soft iron: magcal writes CAL.toml, run
    applies it; the calibrated samples are closer to the model's strength than the raw ones."""
    import dataclasses
    import insfusion
    from insfusion.cli import main
    from insfusion.dataset import write_dataset
    c = insfusion.Config.preset("paper")
    c = c.replace(mag=dataclasses.replace(c.mag, hard_iron_uT=(3.0, -3.5, 2.0), soft_iron_scale=(1.03, 0.98, 1.01)))
    ds = insfusion.simulate(c, mode="figure8", seed=2, duration_s=240)
    write_dataset(ds, tmp_path / "ds")
    assert main(["magcal", str(tmp_path / "ds"), "--out", str(tmp_path / "cal.toml")]) == 0
    assert "hard iron" in capsys.readouterr().out
    cal = read_calibration(tmp_path / "cal.toml")
    assert np.max(np.abs(cal.hard_iron_T[:2] - [3e-6, -3.5e-6])) < 1.5e-6
    calibrated = apply_calibration(ds, cal)
    from insfusion.model_field import model_field_at
    strength = np.linalg.norm(model_field_at(ds, ds.mag.t_s), axis=1)
    rms = lambda m: np.sqrt(np.mean((np.linalg.norm(m, axis=1) - strength) ** 2))  # noqa: E731
    assert rms(calibrated.mag.field_b_T) < 0.6e-6 < 2.0e-6 < rms(ds.mag.field_b_T)   # to the 0.4 uT noise
    assert calibrated.mag.calibrated and calibrated.mag.hard_iron_sigma_T.shape == (3,)
    assert main(["run", str(tmp_path / "ds"), "--out", str(tmp_path / "out"), "--mag-calibration",
                 str(tmp_path / "cal.toml")]) == 0
    summary = (tmp_path / "out" / "summary.txt").read_text()
    assert "magnetometer calibrated" in summary and "residual hard-iron prior" in summary


def test_calibrate_dataset_without_a_magnetometer_is_a_clear_error():
    import dataclasses
    import insfusion
    ds = insfusion.simulate(insfusion.Config.preset("paper"), mode="urban", seed=1, duration_s=5)
    with pytest.raises(CalibrationError, match="no magnetometer"):
        calibrate_dataset(dataclasses.replace(ds, mag=None))


# ---- the attitude fit ---------------------------------------------------------------------------
# a soft iron with a 1.5 deg mounting rotation in it: not symmetric, which the attitude fit takes
MOUNTED = SOFT @ dcm_from_quat(quat_from_rotvec(np.radians([0.5, -0.8, 1.2])))


def _attitude_inputs(euler, soft=MOUNTED, sigma_att_rad=np.radians(0.1), seed=2):
    """Samples of soft @ C_bn m_n + b + noise and the model field by an attitude with errors of
    sigma_att_rad, the same error for 60 s at a time (as an INS/GNSS attitude's)."""
    rng = np.random.default_rng(seed)
    n = len(euler)
    errors = np.repeat(sigma_att_rad * rng.standard_normal((n // 6000 + 1, 3)), 6000, axis=0)[:n]
    m = _samples(euler, soft=soft, seed=seed)
    x = np.array([dcm_from_euler(*(e + d)).T @ FIELD_N_T for e, d in zip(euler, errors)])
    return m, x, np.full(n, sigma_att_rad)


def test_the_attitude_fit_recovers_any_soft_iron_over_the_sphere():
    rng = np.random.default_rng(3)
    n = 30000
    euler = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.4, 1.4, n), rng.uniform(-np.pi, np.pi, n)])
    cal = calibrate_with_attitude(*_attitude_inputs(euler), rate_hz=100.0, source="sphere")
    assert cal.method == "attitude" and cal.undetermined == []
    assert np.max(np.abs(cal.hard_iron_T - HARD_T)) < 0.3e-6             # the 0.3 uT
    assert np.max(np.abs(cal.soft_iron - MOUNTED)) < 0.01                # and 1 %, rotation included
    # a symmetric fit cannot take the rotation: the strength fit is off by it
    strength = calibrate(_samples(euler, soft=MOUNTED), _strength(n), source="sphere")
    assert np.max(np.abs(strength.soft_iron - MOUNTED)) > 0.01


def test_the_attitude_fit_on_a_car_puts_the_vertical_column_into_the_hard_iron():
    """Yaw only: the body z field is constant, so S's third column and b are one offset; the fit
    holds the column at no iron and b takes b + (S - I) e_z Z. Every other entry is recovered."""
    n = 30000
    euler = np.column_stack([np.zeros(n), np.zeros(n), np.linspace(0.0, 6 * np.pi, n)])
    cal = calibrate_with_attitude(*_attitude_inputs(euler), rate_hz=100.0, source="car")
    for name in ("soft_iron_xz", "soft_iron_yz", "soft_iron_zz"):
        assert name in cal.undetermined
    np.testing.assert_array_equal(cal.soft_iron[:, 2], [0.0, 0.0, 1.0])
    assert np.max(np.abs(cal.soft_iron[:, :2] - MOUNTED[:, :2])) < 0.01
    effective = HARD_T + (MOUNTED - np.eye(3))[:, 2] * FIELD_N_T[2]
    assert np.max(np.abs(cal.hard_iron_T - effective)) < 0.3e-6
    assert cal.residual_rms_T < 0.5e-6 < cal.raw_residual_rms_T
    text = "\n".join(cal.summary())
    assert "the hard iron is the effective offset for this motion" in text
    assert "soft_iron_xz, soft_iron_yz, soft_iron_zz" in text


def test_the_attitude_fit_refuses_a_vehicle_at_rest():
    with pytest.raises(CalibrationError, match="observe none"):
        calibrate_with_attitude(*_attitude_inputs(np.zeros((20000, 3))), rate_hz=100.0, source="rest")
    m, x, s = _attitude_inputs(np.zeros((600, 3)))
    s[40:] = np.nan                                                     # the heading unknown
    with pytest.raises(CalibrationError, match="at least 50"):
        calibrate_with_attitude(m, x, s, rate_hz=100.0, source="few")


def test_calibrate_dataset_against_the_attitude_on_a_simulated_drive():
    """A figure-eight with 5 uT of hard iron and 3 % soft iron: method auto picks the attitude fit
    (the log has GNSS); the soft iron a level car observes within 1 %, the effective hard iron
    within 0.3 uT; then the default filter's heading after 2 min is within 60 % of the same drive's
    without iron."""
    from insfusion.evaluation.errors import nav_errors
    from insfusion.sim.sensors import soft_iron_matrix
    clean_config = insfusion.Config.preset("paper")
    config = clean_config.replace(mag=dataclasses.replace(clean_config.mag, hard_iron_uT=(3.0, -3.5, 2.0),
                                                          soft_iron_scale=(1.03, 0.98, 1.01),
                                                          soft_iron_offdiag=(0.02, -0.01, 0.015)))
    ds = insfusion.simulate(config, mode="figure8", seed=2, duration_s=600)
    cal = calibrate_dataset(ds)
    assert cal.method == "attitude"
    S = soft_iron_matrix(config.mag)
    assert np.max(np.abs(cal.soft_iron[:, :2] - S[:, :2])) < 0.01
    from insfusion.model_field import model_field_at
    vertical_T = np.mean(model_field_at(ds, ds.mag.t_s)[:, 2])
    effective = np.array([3.0e-6, -3.5e-6, 2.0e-6]) + (S - np.eye(3))[:, 2] * vertical_T
    assert np.max(np.abs(cal.hard_iron_T - effective)) < 0.3e-6

    def heading_rms_deg(data, cfg):
        err = nav_errors(insfusion.run(data, cfg).trajectory, data.truth)
        return np.degrees(np.sqrt(np.mean(err.euler_rad[err.t_s >= err.t_s[0] + 120.0, 2] ** 2)))
    clean = heading_rms_deg(insfusion.simulate(clean_config, mode="figure8", seed=2, duration_s=600), clean_config)
    assert heading_rms_deg(apply_calibration(ds, cal), config) < 1.6 * clean


GOOD_CALIBRATION = "[mag_calibration]\nhard_iron_uT = [1.0, -2.0, 0.5]\nsoft_iron = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n"


@pytest.mark.parametrize("edit,message", [
    ("hard_iron_uT = [true, false, true]", r"hard_iron_uT: expected \[x, y, z\] in uT: 3 finite numbers"),
    ("hard_iron_uT = [1e5, 0, 0]", r"hard_iron_uT \[100000.0, 0.0, 0.0\]: expected offsets within \+-1000 uT"),
    ("hard_iron_uT = [1.0, -2.0, 0.5]\nhard_iron_std_uT = [nan, 1, 1]", r"hard_iron_std_uT: expected"),
    ("hard_iron_uT = [1.0, -2.0, 0.5]\nhard_iron_std_uT = [-1, 1, 1]", r"hard_iron_std_uT \[-1.0, 1.0, 1.0\]: "
                                                                       r"expected positive 1-sigma"),
    ("hard_iron_uT = [1.0, -2.0, 0.5]\ndetermined = 5", r"determined: expected a list of parameter names, got 5"),
    ("hard_iron_uT = [1.0, -2.0, 0.5]\n[other]\nx = 1", r"unknown table\(s\) or key\(s\) other; expected "
                                                         r"\[mag_calibration\] only"),
])
def test_a_calibration_file_is_checked_entry_by_entry(tmp_path, edit, message):
    """Each of these was taken before: booleans as 1 and 0, a 0.1 T offset (then blamed on the
    dataset), a NaN or negative 1-sigma (NaN failed later without naming the file), an integer
    for a list (a TypeError), an unrelated table."""
    path = tmp_path / "cal.toml"
    path.write_text(GOOD_CALIBRATION.replace("hard_iron_uT = [1.0, -2.0, 0.5]", edit))
    with pytest.raises(ValueError, match=rf"cal.toml: (\[mag_calibration\] )?{message}"):
        read_calibration(path)
    path.write_text(GOOD_CALIBRATION)
    assert read_calibration(path).hard_iron_T.tolist() == pytest.approx([1e-6, -2e-6, 0.5e-6])


@pytest.fixture(scope="module")
def figure8():
    config = insfusion.Config.preset("paper")
    return insfusion.simulate(config, mode="figure8", seed=4, duration_s=150.0)


@pytest.mark.parametrize("reading,message", [
    ("zero", r"the magnetometer reads no field \(\|m\| at most 0 uT in all \d+ samples\): nothing to fit"),
    ("stuck", r"the fit is no calibration a real installation has \(soft_iron must be .* between 0.5 and 2"),
    ("one axis", r"the fit is no calibration a real installation has|support no fit|determine none"),
])
def test_a_dead_or_stuck_magnetometer_is_refused_with_a_reason(figure8, reading, message):
    """magcal wrote a calibration that `run --mag-calibration` then refused (a stuck sensor), or
    stopped with numpy's "Eigenvalues did not converge" (all zeros): now one reason, before writing."""
    field = np.zeros_like(figure8.mag.field_b_T)
    if reading == "stuck":
        field[:] = [17e-6, 2e-6, 49e-6]
    elif reading == "one axis":
        field[:, 0] = np.where(np.arange(len(field)) % 2, 1e-3, -1e-3)
    ds = dataclasses.replace(figure8, mag=dataclasses.replace(figure8.mag, field_b_T=field))
    with pytest.raises(CalibrationError, match=message):
        calibrate_dataset(ds)
