"""KF-GINS text formats: round trips, column-count checks, layouts, config, clear errors."""
import datetime as dt
import math

import numpy as np
import pytest

from insfusion.dataset import (Dataset, DatasetError, GnssData, ImuData, InitialState, Trajectory)
from insfusion.io import load
from insfusion.io._common import gps_to_utc, utc_to_gps
from insfusion.io.kfgins import (read_gnss_file, read_imu_error, read_imu_file, read_kfgins,
                                 read_nav_file, read_state_std, write_kfgins)

START = dt.datetime(2023, 3, 1, 12, 0, 0, tzinfo=dt.timezone.utc)


def synthetic_dataset(n=400, rate=200.0, with_vel=True):
    rng = np.random.default_rng(1)
    t = 0.25 + np.arange(n) / rate
    imu = ImuData(t_s=t, gyro_rad_s=rng.normal(0, 0.01, (n, 3)),
                  accel_m_s2=rng.normal(0, 0.05, (n, 3)) + [0, 0, -9.8])
    tg = np.arange(1.0, t[-1], 1.0)
    m = tg.size
    gnss = GnssData(t_s=tg, lat_rad=np.radians(30.44 + 1e-6 * np.arange(m)),
                    lon_rad=np.radians(114.47 + 2e-6 * np.arange(m)), height_m=20.0 + 0.1 * np.arange(m),
                    vel_ned_m_s=rng.normal(0, 1, (m, 3)) if with_vel else np.full((m, 3), np.nan),
                    std_ned_m=np.tile([0.01, 0.02, 0.03], (m, 1)),
                    std_vel_m_s=np.full(m, 0.05) if with_vel else np.full(m, np.nan))
    truth = Trajectory(t_s=t[::20].copy(), lat_rad=np.radians(30.44 + np.zeros(t[::20].size)),
                       lon_rad=np.radians(114.47 + np.zeros(t[::20].size)), height_m=np.full(t[::20].size, 20.0),
                       vel_ned_m_s=np.zeros((t[::20].size, 3)),
                       euler_rad=np.radians(np.column_stack([np.full(t[::20].size, 1.0),
                                                             np.full(t[::20].size, -2.0),
                                                             np.linspace(-179, 179, t[::20].size)])))
    init = InitialState(lat_rad=math.radians(30.44), lon_rad=math.radians(114.47), height_m=20.0,
                        vel_ned_m_s=np.zeros(3), euler_rad=np.radians([1.0, -2.0, 185.0 - 360.0]),
                        std_position_m=0.1, std_velocity_m_s=0.05, std_roll_pitch_rad=math.radians(0.1),
                        std_yaw_rad=math.radians(0.5))
    return Dataset(imu=imu, start_time_utc=START, gnss=gnss, truth=truth,
                   lever_arm_b_m=np.array([0.136, -0.301, -0.184]), initial=init)


def test_gps_time_conversions():
    week, sow = utc_to_gps(dt.datetime(2017, 1, 1, tzinfo=dt.timezone.utc))
    assert week == 1930 and sow == 18.0            # Sunday 00:00:18 GPS (18 leap seconds)
    assert gps_to_utc(1930, 18.0) == dt.datetime(2017, 1, 1, tzinfo=dt.timezone.utc)
    assert gps_to_utc(0, 0) == dt.datetime(1980, 1, 6, tzinfo=dt.timezone.utc)
    for t in (START, dt.datetime(2009, 6, 1, 3, 4, 5, 678000, tzinfo=dt.timezone.utc)):
        assert gps_to_utc(*utc_to_gps(t)) == t


@pytest.mark.parametrize("with_vel", [True, False], ids=["13col", "7col"])
def test_round_trip_through_config(tmp_path, with_vel):
    ds = synthetic_dataset(with_vel=with_vel)
    files = write_kfgins(ds, tmp_path)
    assert set(files) == {"imu", "gnss", "truth", "config"}
    # the processing window as KF-GINS's YAML parser reads it: plain numbers, no numpy repr
    window = [line for line in files["config"].read_text().splitlines() if line.startswith(("starttime", "endtime"))]
    assert len(window) == 2 and all(float(line.split(":", 1)[1]) for line in window), window
    ncol = len(files["gnss"].read_text().splitlines()[0].split())
    assert ncol == (13 if with_vel else 7)
    back = read_kfgins(config=files["config"], gps_week=utc_to_gps(START)[0])
    # time base: t_s = 0 is the whole GPS second at or before the first IMU record
    shift = back.imu.t_s[0] - ds.imu.t_s[0]
    assert abs(shift - round(shift)) < 1e-9
    np.testing.assert_allclose(back.imu.t_s - shift, ds.imu.t_s, atol=1e-9)
    np.testing.assert_allclose(back.imu.gyro_rad_s, ds.imu.gyro_rad_s, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(back.imu.accel_m_s2, ds.imu.accel_m_s2, rtol=1e-12)
    g, h = back.gnss, ds.gnss
    np.testing.assert_allclose(g.t_s - shift, h.t_s, atol=1e-9)
    np.testing.assert_allclose(g.lat_rad, h.lat_rad, rtol=1e-14)
    np.testing.assert_allclose(g.lon_rad, h.lon_rad, rtol=1e-14)
    np.testing.assert_allclose(g.height_m, h.height_m)
    np.testing.assert_allclose(g.std_ned_m, h.std_ned_m)
    np.testing.assert_allclose(g.vel_ned_m_s, h.vel_ned_m_s, equal_nan=True)
    np.testing.assert_allclose(g.std_vel_m_s, h.std_vel_m_s, equal_nan=True)
    tr = back.truth
    np.testing.assert_allclose(tr.t_s - shift, ds.truth.t_s, atol=1e-9)
    np.testing.assert_allclose(tr.euler_rad[:, :2], ds.truth.euler_rad[:, :2], rtol=1e-12)
    dyaw = np.angle(np.exp(1j * (tr.euler_rad[:, 2] - ds.truth.euler_rad[:, 2])))
    assert np.max(np.abs(dyaw)) < 1e-12
    # the config carries the lever arm and the initial state
    np.testing.assert_allclose(back.lever_arm_b_m, ds.lever_arm_b_m)
    np.testing.assert_allclose(back.initial.euler_rad[:2], ds.initial.euler_rad[:2], rtol=1e-12)
    assert abs(np.angle(np.exp(1j * (back.initial.euler_rad[2] - ds.initial.euler_rad[2])))) < 1e-12
    assert back.start_time_utc + dt.timedelta(seconds=shift) == START
    assert not back.start_time_assumed


def test_week_unknown_is_flagged_and_nav_week_used(tmp_path):
    ds = synthetic_dataset()
    files = write_kfgins(ds, tmp_path)
    only_imu = read_kfgins(imu=files["imu"])
    assert only_imu.start_time_assumed
    assert any("week is unknown" in n for n in only_imu.notes)
    with_nav = read_kfgins(imu=files["imu"], truth=files["truth"])
    assert not with_nav.start_time_assumed                   # week from the .nav file
    assert abs((with_nav.start_time_utc - START).total_seconds()) < 1.0


def test_kfgins_13_column_layouts(tmp_path):
    p = tmp_path / "g13.txt"
    # KF-GINS order: time lat lon h vn ve vd std_n std_e std_d std_vn std_ve std_vd
    p.write_text("100.0 30.0 114.0 20.0 -1.5 0.5 0.1 0.01 0.02 0.03 0.1 0.1 0.1\n"
                 "101.0 30.0 114.0 20.0 -1.4 0.6 0.1 0.01 0.02 0.03 0.1 0.1 0.1\n")
    t, lat, lon, h, vel, std, sv, notes = read_gnss_file(p)
    np.testing.assert_allclose(vel[0], [-1.5, 0.5, 0.1])
    np.testing.assert_allclose(std[0], [0.01, 0.02, 0.03])
    q = tmp_path / "g13b.txt"
    # std first (the variant that puts the velocity after the position std)
    q.write_text("100.0 30.0 114.0 20.0 0.01 0.02 0.03 -1.5 0.5 0.1 0.1 0.2 0.2\n")
    t, lat, lon, h, vel, std, sv, notes = read_gnss_file(q)
    np.testing.assert_allclose(vel[0], [-1.5, 0.5, 0.1])
    np.testing.assert_allclose(std[0], [0.01, 0.02, 0.03])
    assert abs(sv[0] - math.sqrt((0.01 + 0.04 + 0.04) / 3)) < 1e-12
    assert any("RMS" in n for n in notes)
    with pytest.raises(DatasetError, match="std must be positive"):   # forced the other way
        read_gnss_file(q, layout="kfgins")
    r = tmp_path / "g13c.txt"   # a huge velocity std (no velocity, in effect): its RMS must not overflow to inf
    r.write_text("100.0 30.0 114.0 20.0 -1.5 0.5 0.1 0.01 0.02 0.03 1e200 1e200 2e200\n")
    sv = read_gnss_file(r)[6]
    assert abs(sv[0] / (1e200 * math.sqrt(2.0)) - 1.0) < 1e-12


def test_kfgins_7_column_gnss_and_nav_yaw(tmp_path):
    g = tmp_path / "GNSS-RTK.txt"
    g.write_text("456250.000    30.4447858054   114.4718661162     21.095    0.010    0.009    0.019 \n"
                 "456251.000    30.4447857891   114.4718661133     21.091    0.010    0.009    0.019 \n")
    t, lat, lon, h, vel, std, sv, notes = read_gnss_file(g)
    assert t[0] == 456250.0 and abs(math.degrees(lat[0]) - 30.4447858054) < 1e-12
    assert np.all(np.isnan(vel)) and np.all(np.isnan(sv))
    n = tmp_path / "truth.nav"
    n.write_text("2200 456300.0 30.44 114.47 20.9 0.0 0.0 0.0 0.85 -2.03 185.70\n")
    week, sow, lat, lon, h, vel, eul = read_nav_file(n)
    assert week[0] == 2200
    assert abs(math.degrees(eul[0, 2]) - (185.70 - 360.0)) < 1e-9


def test_imu_interval_rule_and_gap(tmp_path):
    p = tmp_path / "imu.txt"
    lines = []
    t = 100.0
    for k in range(6):
        t = 100.0 + 0.005 * k if k < 5 else 100.5          # a 0.48 s gap before the last record
        lines.append(f"{t:.3f} 0.00005 0.0 0.0 0.0 0.0 -0.049 7.0")
    p.write_text("\n".join(lines) + "\n")
    sow, gyro, accel, notes = read_imu_file(p)
    np.testing.assert_allclose(gyro[:5, 0], 0.01)            # 5e-5 rad / 5 ms
    np.testing.assert_allclose(accel[:5, 2], -9.8)
    # the record after the 0.48 s gap: its increment counts once (rate x interval gives it back),
    # not 96 times as a rate of increment / nominal interval would, times the gap
    dt_gap = sow[5] - sow[4]
    np.testing.assert_allclose(gyro[5, 0] * dt_gap, 5e-5)
    np.testing.assert_allclose(accel[5, 2] * dt_gap, -0.049)
    assert any("odometer" in n for n in notes)
    assert any("1 interval(s) of 0.1 s or more (longest 0.480 s)" in n and "counts once" in n for n in notes)


def test_imu_error_and_std_outputs(tmp_path):
    e = tmp_path / "KF_GINS_IMU_ERR.txt"
    e.write_text("1.0 3600 0 0 1000 0 0 100 0 0 200 0 0\n")
    d = read_imu_error(e)
    assert abs(d["gyro_bias_rad_s"][0, 0] - math.radians(1.0)) < 1e-15     # 3600 deg/h = 1 deg/s
    assert abs(d["accel_bias_m_s2"][0, 0] - 0.01) < 1e-15                  # 1000 mGal
    assert abs(d["accel_scale"][0, 0] - 2e-4) < 1e-15
    s = tmp_path / "KF_GINS_STD.txt"
    s.write_text(" ".join(["1.0"] + ["2.0"] * 21) + "\n")
    d = read_state_std(s)
    assert d["std_position_ned_m"].shape == (1, 3) and abs(d["std_euler_rad"][0, 0] - math.radians(2)) < 1e-15


def test_malformed_files_name_the_line(tmp_path):
    p = tmp_path / "imu.txt"
    p.write_text("1.0 0 0 0 0 0 -0.05\n1.005 0 0 0 0 0\n")
    with pytest.raises(DatasetError, match=r"imu.txt: line 2: 6 values, expected 7"):
        read_imu_file(p)
    q = tmp_path / "g.txt"
    q.write_text("1 2 3 4 5\n")
    with pytest.raises(DatasetError, match=r"g.txt: line 1: 5 values; a KF-GINS GNSS file has 7 or 13"):
        read_gnss_file(q)
    r = tmp_path / "n.nav"
    r.write_text("0 1 30 114 20 0 0 0 0 0 x\n")
    with pytest.raises(DatasetError, match=r"n.nav: line 1: expected numbers, got 'x'"):
        read_nav_file(r)
    s = tmp_path / "bad_std.txt"
    s.write_text("1 30 114 20 0.1 0 0.1\n")
    with pytest.raises(DatasetError, match="std must be positive"):
        read_gnss_file(s)
    t = tmp_path / "back.txt"
    t.write_text("2 0 0 0 0 0 -0.05\n1 0 0 0 0 0 -0.05\n")
    with pytest.raises(DatasetError, match="does not come after"):
        read_imu_file(t)
    ds = synthetic_dataset()
    ds.gnss.std_ned_m[:] = np.nan
    with pytest.raises(DatasetError, match="std_ned_m_default"):
        write_kfgins(ds, tmp_path / "out")


def test_config_window_and_initial(tmp_path):
    ds = synthetic_dataset()
    files = write_kfgins(ds, tmp_path)
    cfg = files["config"].read_text()
    week, sow0 = utc_to_gps(START)
    start = sow0 + 1.0
    cfg = "\n".join(line if not line.startswith("starttime") else f"starttime: {start!r}"
                    for line in cfg.splitlines())
    files["config"].write_text(cfg + "\n")
    back = read_kfgins(config=files["config"], gps_week=week)
    assert back.imu.t_s.size < ds.imu.t_s.size
    assert any("outside the configuration's window" in n for n in back.notes)


def test_load_detects_kfgins_files(tmp_path):
    ds = synthetic_dataset()
    files = write_kfgins(ds, tmp_path)
    a = load(files["imu"])                                    # picks up GNSS.txt and truth.nav
    assert a.gnss is not None and a.truth is not None
    b = load(tmp_path)                                        # the folder, via its config
    assert b.initial is not None
    c = load(files["gnss"])
    assert c.imu.t_s.size == 0 and c.gnss.t_s.size == ds.gnss.t_s.size


# Every key KF-GINS reads from its YAML (its configuration loader), with the shape it expects.
KFGINS_VECTOR_KEYS = ("initpos", "initvel", "initatt", "initposstd", "initvelstd", "initattstd", "initgyrbias",
                      "initaccbias", "initgyrscale", "initaccscale", "initbgstd", "initbastd", "initsgstd",
                      "initsastd", "antlever")
KFGINS_NOISE_KEYS = ("arw", "vrw", "gbstd", "abstd", "gsstd", "asstd")


def test_written_configuration_carries_every_key_kfgins_reads_as_plain_numbers(tmp_path):
    import yaml
    from insfusion import Config
    sensors = Config.preset("paper")
    files = write_kfgins(synthetic_dataset(), tmp_path, sensors=sensors)
    cfg = yaml.safe_load(files["config"].read_text())
    for key in ("imupath", "gnsspath", "outputpath"):
        assert isinstance(cfg[key], str) and cfg[key]
    for key in ("imudatalen", "imudatarate"):
        assert type(cfg[key]) is int
    for key in ("starttime", "endtime"):
        assert type(cfg[key]) in (int, float)
    for key in KFGINS_VECTOR_KEYS:
        assert len(cfg[key]) == 3 and all(type(a) in (int, float) for a in cfg[key]), key
    for key in KFGINS_NOISE_KEYS:
        assert len(cfg["imunoise"][key]) == 3 and all(type(a) is float for a in cfg["imunoise"][key]), key
    assert type(cfg["imunoise"]["corrtime"]) is float
    # the numbers, in KF-GINS's units, from the sensors' specification
    imu = sensors.imu
    density_deg_sqrt_s = imu.gyro_white_deg_s * math.sqrt(1.0 / imu.rate_hz)
    assert cfg["imunoise"]["arw"][0] == pytest.approx(density_deg_sqrt_s * math.sqrt(3600.0))
    assert cfg["imunoise"]["vrw"][0] == pytest.approx(imu.accel_white_m_s2 / math.sqrt(imu.rate_hz) * math.sqrt(3600.0))
    assert cfg["imunoise"]["gbstd"][0] == pytest.approx(imu.gyro_markov_sigma_deg_s * 3600.0)
    assert cfg["imunoise"]["abstd"][0] == pytest.approx(imu.accel_markov_sigma_m_s2 / 1e-5)   # 1 mGal = 1e-5 m/s^2
    assert cfg["imunoise"]["corrtime"] == pytest.approx(imu.gyro_markov_time_s / 3600.0)
    assert cfg["initbgstd"][0] == pytest.approx(math.hypot(imu.gyro_bias_deg_s, imu.gyro_markov_sigma_deg_s) * 3600.0)
    assert cfg["initbastd"][0] == pytest.approx(math.hypot(imu.accel_bias_m_s2, imu.accel_markov_sigma_m_s2) / 1e-5)
    assert cfg["imunoise"]["arw"][0] > 0 and cfg["initbgstd"][0] > 0
    assert "PLACEHOLDER" not in files["config"].read_text()
    # an override of one entry keeps the others
    files = write_kfgins(synthetic_dataset(), tmp_path / "o", sensors=sensors, imunoise={"arw": [0.5] * 3})
    cfg2 = yaml.safe_load(files["config"].read_text())
    assert cfg2["imunoise"]["arw"] == [0.5] * 3 and cfg2["imunoise"]["vrw"] == cfg["imunoise"]["vrw"]


def test_configuration_without_sensors_says_its_noise_is_a_placeholder(tmp_path):
    files = write_kfgins(synthetic_dataset(), tmp_path)
    assert "PLACEHOLDER" in files["config"].read_text()


def test_imunoise_read_back_is_the_sensors_specification(tmp_path):
    from insfusion import Config
    sensors = Config.preset("paper")
    files = write_kfgins(synthetic_dataset(), tmp_path, sensors=sensors)
    back = read_kfgins(config=files["config"])
    imu, spec = back.sensor_settings["imu"], sensors.imu
    assert imu["rate_hz"] == 200.0                      # the data's rate, as the file says
    # the same noise densities (sigma per sample / sqrt(rate)) at the file's rate
    assert imu["gyro_white_deg_s"] / math.sqrt(imu["rate_hz"]) == pytest.approx(
        spec.gyro_white_deg_s / math.sqrt(spec.rate_hz))
    assert imu["accel_white_m_s2"] / math.sqrt(imu["rate_hz"]) == pytest.approx(
        spec.accel_white_m_s2 / math.sqrt(spec.rate_hz))
    for key in ("gyro_markov_sigma_deg_s", "accel_markov_sigma_m_s2", "gyro_markov_time_s", "gyro_bias_deg_s",
                "accel_bias_m_s2", "gyro_scale_ppm", "accel_scale_ppm"):
        assert imu[key] == pytest.approx(getattr(spec, key), rel=1e-9, abs=1e-15), key
    # KF-GINS has one correlation time, its corrtime, for its biases and its scale factors alike
    assert imu["scale_time_s"] == pytest.approx(spec.gyro_markov_time_s, rel=1e-9)
    assert "imunoise" in back.sensor_settings_source


def test_run_takes_the_logs_imunoise_unless_a_preset_is_given(tmp_path):
    from insfusion import Config
    from insfusion.cli import main
    files = write_kfgins(synthetic_dataset(n=2000), tmp_path / "kf", sensors=Config.preset("tactical"))
    assert main(["run", str(files["config"]), "--out", str(tmp_path / "own")]) == 0
    own = (tmp_path / "own" / "summary.txt").read_text()
    assert "the log's own sensor settings" in own and "imunoise" in own
    assert main(["run", str(files["config"]), "--out", str(tmp_path / "preset"), "--preset", "paper"]) == 0
    assert "the log's own sensor settings" not in (tmp_path / "preset" / "summary.txt").read_text()


def test_bad_imunoise_names_the_file_and_the_key(tmp_path):
    files = write_kfgins(synthetic_dataset(), tmp_path)
    text = files["config"].read_text().replace("  corrtime: 1.0", "  corrtime: -2")
    files["config"].write_text(text)
    with pytest.raises(DatasetError, match=r"kf-gins.yaml: imunoise: corrtime: expected a positive number"):
        read_kfgins(config=files["config"])


def test_bad_yaml_names_the_file_line_and_character(tmp_path):
    """A configuration libyaml refuses is read again in pure Python, whose error shows the line and
    names the offending character (libyaml's message gives only the position)."""
    files = write_kfgins(synthetic_dataset(), tmp_path)
    text = files["config"].read_text().replace("imudatarate: 200", "imudatarate: @200")
    assert "@200" in text
    files["config"].write_text(text)
    with pytest.raises(DatasetError, match=r"(?s)kf-gins.yaml: not valid YAML: .*found character '@' that cannot "
                                           r"start any token.*line \d+, column 14:\n *imudatarate: @200"):
        read_kfgins(config=files["config"])


def test_the_fast_yaml_reading_is_the_pure_python_one(tmp_path, monkeypatch):
    import yaml
    from insfusion import Config
    from insfusion.io.kfgins import _load_yaml
    text = write_kfgins(synthetic_dataset(), tmp_path, sensors=Config.preset("paper"))["config"].read_text()
    expected = yaml.safe_load(text)
    assert _load_yaml(yaml, text) == expected
    if getattr(yaml, "CSafeLoader", None) is None:
        pytest.skip("this PyYAML has no libyaml: the pure-Python loader is the only one")

    used, load = [], yaml.load

    def recording(stream, Loader):
        used.append(Loader)
        return load(stream, Loader=Loader)
    monkeypatch.setattr(yaml, "load", recording)
    assert _load_yaml(yaml, text) == expected
    assert len(used) == 1 and issubclass(used[0], yaml.CSafeLoader)     # by libyaml alone


def test_floats_without_a_dot_are_numbers_as_in_kf_gins(tmp_path):
    """yaml-cpp (KF-GINS) reads 6e-1 as 0.6; PyYAML's YAML 1.1 reads it as a string, which made a
    valid KF-GINS configuration fail ("expected a list of 3 finite numbers, got ['6e-1', ...]")."""
    import yaml
    from insfusion.io.kfgins import _load_yaml
    assert _load_yaml(yaml, "arw: [ 6e-1, 6E-1, -1e+7 ]\nx: [1.5e2, 7]") == {"arw": [0.6, 0.6, -1e7], "x": [150.0, 7]}
    files = write_kfgins(synthetic_dataset(), tmp_path)
    text = files["config"].read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("antlever:"))
    files["config"].write_text(text.replace(line, "antlever: [ 1e-1, 0, 0 ]"))
    assert read_kfgins(config=files["config"]).lever_arm_b_m.tolist() == [0.1, 0.0, 0.0]


def test_exported_random_walks_hold_the_vibration_in_quadrature():
    """KF-GINS has no vibration term: its arw/vrw carry ours in quadrature, in deg/sqrt(h) and
    m/s/sqrt(h) (sigma per sample / sqrt(rate) x 60), so both filters get the same process noise."""
    import dataclasses
    from insfusion.config import Config
    from insfusion.io.kfgins import kfgins_imu_noise
    imu = dataclasses.replace(Config.preset("paper").imu, rate_hz=200.0, gyro_white_deg_s=0.3,
                              vibration_gyro_deg_s=0.4, accel_white_m_s2=0.06, vibration_accel_m_s2=0.08)
    noise, _ = kfgins_imu_noise(imu)
    root = 200.0 ** 0.5
    assert noise["arw"] == [pytest.approx(0.5 / root * 60.0)] * 3
    assert noise["vrw"] == [pytest.approx(0.1 / root * 60.0)] * 3
