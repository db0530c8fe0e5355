"""Bad input gets a clear error naming the file, line or field — never a traceback from deep
inside or a crash of the extension."""
from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import insfusion
from insfusion import cli
from insfusion.config import Config, ConfigError
from insfusion.dataset import DatasetError, ImuData, read_dataset, write_dataset


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    ds = insfusion.simulate(Config.preset("paper"), mode="urban", seed=2, duration_s=5.0)
    return write_dataset(ds, tmp_path_factory.mktemp("ds") / "urban")


def _copy(folder, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(folder, out)
    return out


def _set_cell(path, line_index, column_index, text):
    lines = path.read_text().splitlines()
    cells = lines[line_index].split(",")
    cells[column_index] = text
    lines[line_index] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def test_the_written_dataset_reads_back_to_the_same_numbers(folder):
    ds = insfusion.simulate(Config.preset("paper"), mode="urban", seed=2, duration_s=5.0)
    back = read_dataset(folder)
    np.testing.assert_array_equal(back.imu.gyro_rad_s, ds.imu.gyro_rad_s)
    np.testing.assert_allclose(back.gnss.lat_rad, ds.gnss.lat_rad, rtol=1e-15)  # via degrees on disk
    np.testing.assert_allclose(back.mag.field_b_T, ds.mag.field_b_T, rtol=1e-15)
    np.testing.assert_allclose(back.truth.euler_rad, ds.truth.euler_rad, rtol=1e-15, atol=1e-18)
    assert back.start_time_utc == ds.start_time_utc
    np.testing.assert_allclose(back.initial.euler_rad, ds.initial.euler_rad, rtol=1e-14)


def test_missing_column_names_file_and_column(folder, tmp_path):
    f = _copy(folder, tmp_path)
    text = (f / "imu.csv").read_text().replace("gyro_y_rad_s", "gyro_yy", 1)
    (f / "imu.csv").write_text(text)
    with pytest.raises(DatasetError, match=r"imu\.csv: line 1: missing column\(s\) gyro_y_rad_s"):
        read_dataset(f)


def test_bad_number_names_line_and_column(folder, tmp_path):
    f = _copy(folder, tmp_path)
    for cell in ("north", "1_0"):      # Python's float reads 1_0 as 10: not a number in a CSV
        _set_cell(f / "gnss.csv", 3, 1, cell)
        with pytest.raises(DatasetError, match=rf"gnss\.csv: line 4, column lat_deg: expected a number, got '{cell}'"):
            read_dataset(f)


def test_time_going_backwards_names_the_line(folder, tmp_path):
    f = _copy(folder, tmp_path)
    lines = (f / "imu.csv").read_text().splitlines()
    lines[10], lines[11] = lines[11], lines[10]
    (f / "imu.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"imu\.csv: line 12, column t_s: .*time must increase") as err:
        read_dataset(f)
    # plain numbers for people, not numpy's repr: "time 0.09 does not come after 0.1"
    t10, t11 = float(lines[10].split(",")[0]), float(lines[11].split(",")[0])
    assert f"time {t11:.9g} does not come after {t10:.9g}" in str(err.value)
    assert "np." not in str(err.value)


def test_a_binary_file_names_the_file_and_line(folder, tmp_path):
    f = _copy(folder, tmp_path)
    text = (f / "imu.csv").read_bytes()
    (f / "imu.csv").write_bytes(text[:200] + b"\xef\x01\xff garbage" + text[200:])
    line = text[:200].count(b"\n") + 1
    with pytest.raises(DatasetError, match=rf"imu\.csv: line {line}: not text \(byte 0xef at offset 200 is not "
                                           r"UTF-8\); expected a CSV of numbers"):
        read_dataset(f)


def test_mag_calibrated_must_be_a_boolean(folder, tmp_path):
    f = _copy(folder, tmp_path)
    toml = (f / "dataset.toml").read_text()
    assert "mag_calibrated = true" in toml          # the simulator's magnetometer has no iron
    (f / "dataset.toml").write_text(toml.replace("mag_calibrated = true", 'mag_calibrated = "yes"'))
    with pytest.raises(DatasetError, match=r"dataset\.toml: \[dataset\] mag_calibrated: expected true .* or false, "
                                           r"got 'yes'"):
        read_dataset(f)


def test_non_finite_required_value_is_rejected(folder, tmp_path):
    f = _copy(folder, tmp_path)
    _set_cell(f / "mag.csv", 5, 2, "nan")
    with pytest.raises(DatasetError, match=r"mag\.csv: line 6, column mag_y_uT: expected a finite number"):
        read_dataset(f)


def test_unknown_key_in_dataset_toml(folder, tmp_path):
    f = _copy(folder, tmp_path)
    text = (f / "dataset.toml").read_text().replace("[dataset]", "[dataset]\nlever_arm = [0, 0, 0]")
    (f / "dataset.toml").write_text(text)
    with pytest.raises(DatasetError, match=r"dataset\.toml: \[dataset\] unknown key\(s\) lever_arm"):
        read_dataset(f)


def test_config_errors_name_table_key_and_range(tmp_path):
    path = tmp_path / "my.toml"
    path.write_text("[imu]\ngyro_white_deg_s = -0.1\n")
    with pytest.raises(ConfigError, match=r"my\.toml: \[imu\] gyro_white_deg_s: expected a number in \[0"):
        Config.from_toml(path)
    path.write_text("[imu]\ngyro_noise = 0.1\n")
    with pytest.raises(ConfigError, match=r"\[imu\] unknown key 'gyro_noise'"):
        Config.from_toml(path)
    path.write_text("[filters]\n")
    with pytest.raises(ConfigError, match=r"unknown table \[filters\]"):
        Config.from_toml(path)
    with pytest.raises(ConfigError, match="unknown preset 'papr'; known presets: .*paper"):
        Config.preset("papr")


def test_a_toml_file_can_start_from_a_preset(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[preset]\nname = "paper"\n\n[filter]\nmag_gate_fraction = 0.2\n')
    config = Config.from_toml(path)
    assert config.filter.mag_gate_fraction == 0.2
    assert config.imu.gyro_bias_deg_s == Config.preset("paper").imu.gyro_bias_deg_s


def test_the_report_filter_preset_is_paper_with_the_reports_filter(tmp_path):
    """paper15 starts from paper ([preset] inside a preset) and changes only the filter's
    magnetometer settings; a wrong value of the new keys names table and key."""
    paper, report = Config.preset("paper"), Config.preset("paper15")
    assert report.imu == paper.imu and report.mag == paper.mag and report.gnss == paper.gnss
    assert (report.filter.mag_fusion, report.filter.mag_bias_states, report.filter.field_error_states) == \
        ("vector", False, False)
    assert (paper.filter.mag_fusion, paper.filter.mag_bias_states, paper.filter.field_error_states) == \
        ("auto", True, True)
    p = report.filter_params()
    assert (p.mag_fusion, p.mag_dip_gate_rad, p.mag_nis_gate, p.mag_heading_nis_gate) == (0, 0.0, 0.0, 0.0)
    path = tmp_path / "bad.toml"
    path.write_text('[filter]\nmag_fusion = "both"\n')
    with pytest.raises(ConfigError, match=r"\[filter\] mag_fusion: expected one of auto, vector, heading"):
        Config.from_toml(path)
    path.write_text("[mag]\nfield_error_sigma_nT = [137, 89]\n")
    with pytest.raises(ConfigError, match=r"\[mag\] field_error_sigma_nT: expected a list of 3"):
        Config.from_toml(path)


def test_in_memory_dataset_with_bad_arrays_is_rejected_before_the_engine(folder):
    ds = read_dataset(folder)
    ds.imu = ImuData(ds.imu.t_s, ds.imu.gyro_rad_s[:, :2], ds.imu.accel_m_s2)
    with pytest.raises(DatasetError, match=r"imu\.gyro_rad_s: expected an array of shape \(n, 3\)"):
        insfusion.run(ds)
    ds = read_dataset(folder)
    ds.imu.accel_m_s2[7, 1] = math.inf
    with pytest.raises(DatasetError, match=r"imu\.accel_m_s2: sample 7 is not finite"):
        insfusion.run(ds)


def test_cli_reports_errors_without_a_traceback(folder, tmp_path, capsys):
    f = _copy(folder, tmp_path)
    (f / "imu.csv").write_text("t_s,gyro_x_rad_s\n0,0\n")
    code = cli.main(["run", str(f), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert "imu.csv: line 1: missing column(s)" in err
    assert "Traceback" not in err


def test_cli_run_writes_the_solution(folder, tmp_path):
    assert cli.main(["run", str(folder), "--out", str(tmp_path / "out"), "--preset", "paper"]) == 0
    header = (tmp_path / "out" / "solution.csv").read_text().splitlines()[0].split(",")
    for column in ("t_s", "lat_deg", "yaw_deg", "std_roll_deg", "std_yaw_deg", "gyro_bias_z_deg_h",
                   "std_accel_bias_x_m_s2"):
        assert column in header
    assert "GNSS position" in (tmp_path / "out" / "summary.txt").read_text()


def test_horizontal_only_gnss_velocity_is_used_with_an_uninformative_vertical(folder):
    """NMEA gives north/east velocity only: the update must use them and learn nothing vertical."""
    from insfusion.gnss_noise import UNKNOWN_VELOCITY_STD_M_S, gnss_array
    ds = read_dataset(folder)
    ds.gnss.vel_ned_m_s[:, 2] = np.nan
    rows = gnss_array(ds, Config.preset("paper"))
    np.testing.assert_array_equal(rows[:, 4:6], ds.gnss.vel_ned_m_s[:, :2])
    assert np.all(rows[:, 6] == 0.0) and np.all(rows[:, 12] == UNKNOWN_VELOCITY_STD_M_S)
    solution = insfusion.run(ds, Config.preset("paper"))
    velocity_records = solution.innovations[solution.innovations[:, 1] == 1]
    assert len(velocity_records) == len(ds.gnss.t_s) and np.all(velocity_records[:, 2] == 1)


def test_white_noise_may_be_given_as_a_density():
    # 0.6 deg/sqrt(h) = 0.01 deg/sqrt(s): at 100 Hz that is 0.1 deg/s per sample (the paper's).
    config = Config.from_dict({"imu": {"rate_hz": 100.0, "gyro_arw_deg_rt_h": 0.6, "accel_vrw_m_s_rt_h": 0.3}})
    assert config.imu.gyro_white_deg_s == pytest.approx(0.1, rel=1e-12)
    assert config.imu.accel_white_m_s2 == pytest.approx(0.05, rel=1e-12)
    with pytest.raises(ConfigError, match="give gyro_arw_deg_rt_h or gyro_white_deg_s, not both"):
        Config.from_dict({"imu": {"gyro_arw_deg_rt_h": 0.6, "gyro_white_deg_s": 0.1}})
    with pytest.raises(ConfigError, match=r"\[imu\] accel_vrw_m_s_rt_h: expected a number >= 0"):
        Config.from_dict({"imu": {"accel_vrw_m_s_rt_h": -1}})


@pytest.mark.parametrize("what, change, message", [
    # a platform turning at 1 rad/s, its rates given in deg/s (slow turns in deg/s pass as data)
    ("gyro in deg/s", lambda ds: setattr(ds.imu, "gyro_rad_s", np.degrees(ds.imu.gyro_rad_s + [0.0, 0.0, 1.0])),
     r"imu.gyro_rad_s: .*above any gyro's range .*deg/s given"),
    ("accel in g", lambda ds: setattr(ds.imu, "accel_m_s2", ds.imu.accel_m_s2 / 9.80665),
     r"imu.accel_m_s2: the specific force is about 1 throughout.*g given"),
    ("field in uT", lambda ds: setattr(ds.mag, "field_b_T", ds.mag.field_b_T * 1e6),
     r"mag.field_b_T: median field strength .*expected tesla.*uT given"),
    ("field in gauss", lambda ds: setattr(ds.mag, "field_b_T", ds.mag.field_b_T * 1e4),
     r"mag.field_b_T: .*gauss given"),
    ("field in nT", lambda ds: setattr(ds.mag, "field_b_T", ds.mag.field_b_T * 1e9),
     r"mag.field_b_T: .*nT given"),
    ("latitude in degrees", lambda ds: setattr(ds.gnss, "lat_rad", np.degrees(ds.gnss.lat_rad)),
     r"gnss.lat_rad: .*beyond \+-1.5708: expected radians; degrees given"),
])
def test_a_wrong_unit_is_told_by_its_magnitude(what, change, message):
    from insfusion.dataset_checks import check_dataset
    ds = insfusion.simulate(Config.preset("paper"), mode="urban", seed=2, duration_s=20.0)
    check_dataset(ds)   # the right units pass
    change(ds)
    with pytest.raises(DatasetError, match=message):
        insfusion.run(ds)


@pytest.mark.parametrize("key,value,message", [
    ("lat_deg", 90.0, r"initial state: latitude 90, .*strictly within \+-90 deg \(the NED frame has no north at a pole\)"),
    ("lat_deg", 91.0, r"initial state: latitude 91, "),
    ("lon_deg", 1000.0, r"longitude 1000 deg"),
    ("height_m", -1e7, r"initial state: height_m \[-10000000.0\]: expected finite values within \+-1e\+06"),
    ("vel_n_m_s", 1e6, r"initial state: vel_ned_m_s \[1000000.0, "),
    ("yaw_deg", 1e9, r"initial state: euler_rad \[.*\]: expected finite values within \+-12.57"),
])
def test_an_initial_state_off_the_earth_is_refused_by_field(folder, tmp_path, key, value, message):
    """These ran before: latitude 90 gave longitudes of 2451 deg and 3e6 m/s with exit 0."""
    import tomllib
    out = _copy(folder, tmp_path)
    meta = tomllib.loads((out / "dataset.toml").read_text())
    assert key in meta["initial"]
    text = (out / "dataset.toml").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith(f"{key} = "))
    (out / "dataset.toml").write_text(text.replace(line, f"{key} = {value!r}"))
    with pytest.raises(DatasetError, match=message):
        insfusion.run(read_dataset(out), Config.preset("paper"))


def test_a_lever_arm_beyond_a_ship_is_refused(folder):
    import dataclasses
    ds = dataclasses.replace(read_dataset(folder), lever_arm_b_m=np.array([1e7, 0.0, 0.0]))
    with pytest.raises(DatasetError, match=r"GNSS lever arm \[10000000.0, 0.0, 0.0\] m: expected 3 finite numbers "
                                           r"within \+-1000 m"):
        insfusion.run(ds, Config.preset("paper"))


def test_a_spreadsheets_byte_order_mark_is_read_past(folder, tmp_path):
    f = _copy(folder, tmp_path)
    (f / "imu.csv").write_bytes(b"\xef\xbb\xbf" + (f / "imu.csv").read_bytes())
    np.testing.assert_array_equal(read_dataset(f).imu.t_s, read_dataset(folder).imu.t_s)


def test_a_column_named_twice_is_refused(folder, tmp_path):
    """Before, the first of the two was used without a word."""
    f = _copy(folder, tmp_path)
    lines = (f / "imu.csv").read_text().splitlines()
    lines = [lines[0] + ",gyro_x_rad_s"] + [ln + ",999" for ln in lines[1:]]
    (f / "imu.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"imu\.csv: line 1: column\(s\) gyro_x_rad_s named more than once"):
        read_dataset(f)


def test_out_naming_a_file_is_refused_before_the_run(folder, tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("x")
    assert cli.main(["run", str(folder), "--out", str(target)]) == 2
    assert f"--out {target}: a file; expected a folder" in capsys.readouterr().err
    assert target.read_text() == "x"
