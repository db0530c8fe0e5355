"""insfusion magcal: the hard and soft iron from the field strength alone (magcal.py)."""
import numpy as np
import pytest

from insfusion.magcal import (CalibrationError, apply_calibration, calibrate, calibrate_dataset, read_calibration)
from insfusion.reference.rotation import dcm_from_euler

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
    ("[mag_calibration]\nhard_iron_uT = [1, 2, 3]\nsoft_iron = [[1,0.5,0],[0,1,0],[0,0,1]]\n", "symmetric"),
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
