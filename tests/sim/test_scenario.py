"""simulate(): determinism by seed, the dataset's structure, the initial state, configuration."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from insfusion import Config, ConfigError, read_dataset, write_dataset
from insfusion.sim import route as R
from insfusion.sim import simulate


def _arrays(ds):
    return [ds.imu.t_s, ds.imu.gyro_rad_s, ds.imu.accel_m_s2, ds.gnss.t_s, ds.gnss.lat_rad, ds.gnss.lon_rad,
            ds.gnss.height_m, ds.gnss.vel_ned_m_s, ds.mag.field_b_T, ds.truth.lat_rad, ds.truth.euler_rad,
            ds.truth.vel_ned_m_s, np.array([ds.initial.lat_rad, ds.initial.height_m]), ds.initial.euler_rad]


def test_same_seed_same_dataset_other_seed_other_dataset():
    cfg = Config.preset("paper")
    a = simulate(cfg, mode="urban", seed=11, duration_s=300.0)
    b = simulate(cfg, mode="urban", seed=11, duration_s=300.0)
    for x, y in zip(_arrays(a), _arrays(b)):
        np.testing.assert_array_equal(x, y)
    c = simulate(cfg, mode="urban", seed=12, duration_s=300.0)
    assert not np.array_equal(a.imu.gyro_rad_s, c.imu.gyro_rad_s)
    assert not np.array_equal(a.truth.lat_rad, c.truth.lat_rad)          # random route
    fixed = cfg.replace(sim=dataclasses.replace(cfg.sim, random_route=False))
    d, e = (simulate(fixed, mode="urban", seed=s, duration_s=300.0) for s in (11, 12))
    np.testing.assert_array_equal(d.truth.lat_rad, e.truth.lat_rad)     # one route, other noise
    assert not np.array_equal(d.imu.gyro_rad_s, e.imu.gyro_rad_s)


def test_changing_one_sensor_leaves_the_others_noise():
    cfg = Config.preset("paper")
    other = cfg.replace(mag=dataclasses.replace(cfg.mag, white_uT=1.0))
    a, b = (simulate(c, mode="highway", seed=3, duration_s=100.0) for c in (cfg, other))
    np.testing.assert_array_equal(a.imu.gyro_rad_s, b.imu.gyro_rad_s)
    np.testing.assert_array_equal(a.gnss.lat_rad, b.gnss.lat_rad)
    assert not np.array_equal(a.mag.field_b_T, b.mag.field_b_T)


def test_dataset_structure():
    cfg = Config.preset("paper")
    ds = simulate(cfg, mode="highway", seed=1)
    n = 180_001
    assert ds.imu.t_s.shape == (n,) and ds.imu.gyro_rad_s.shape == (n, 3)
    assert ds.imu.t_s[0] == 0.0 and ds.imu.t_s[-1] == 1800.0
    assert np.all(np.diff(ds.imu.t_s) > 0)
    assert ds.gnss.t_s.shape == (1801,) and ds.mag.t_s.shape == (n,)
    assert ds.truth.t_s.shape == (n,)
    assert ds.start_time_utc.isoformat() == "2026-06-01T09:00:00+00:00"
    # at rest, level, at the start: the accelerometer reads about -g on z
    assert ds.imu.accel_m_s2[:100, 2].mean() == pytest.approx(-9.81, abs=0.4)
    assert np.all(np.abs(ds.truth.euler_rad[:, 2]) <= math.pi)
    assert ds.initial.std_position_m == cfg.filter.std_position_m
    assert ds.initial.std_yaw_rad == pytest.approx(math.radians(cfg.filter.std_yaw_deg))
    assert "mode highway" in ds.notes[0]


def test_initial_state_is_truth_perturbed_by_the_initial_sigmas():
    cfg = Config.preset("paper")
    cfg = cfg.replace(filter=dataclasses.replace(cfg.filter, std_position_m=3.0, std_velocity_m_s=0.2,
                                                 std_roll_pitch_deg=1.0, std_yaw_deg=5.0),
                      sim=dataclasses.replace(cfg.sim, start_yaw_deg=40.0))
    dp, dv, phi = [], [], []
    for seed in range(300):
        ds = simulate(cfg, mode="static", seed=seed, duration_s=0.05)
        tr, ini = ds.truth, ds.initial
        dp.append([(ini.lat_rad - tr.lat_rad[0]) * 6364e3,
                   (ini.lon_rad - tr.lon_rad[0]) * 6390e3 * math.cos(tr.lat_rad[0]),
                   -(ini.height_m - tr.height_m[0])])
        dv.append(ini.vel_ned_m_s - tr.vel_ned_m_s[0])
        # phi from C_nb_hat = exp(-[phi x]) C_nb, small angles: C_hat C^T = I - [phi x]
        c_hat, c = (_dcm(*e) for e in (ini.euler_rad, tr.euler_rad[0]))
        d = c_hat @ c.T
        phi.append([-(d[2, 1] - d[1, 2]) / 2, -(d[0, 2] - d[2, 0]) / 2, -(d[1, 0] - d[0, 1]) / 2])
    assert np.std(dp, axis=0) == pytest.approx([3.0, 3.0, 3.0], rel=0.12)
    assert np.std(dv, axis=0) == pytest.approx([0.2] * 3, rel=0.12)
    assert np.std(np.degrees(phi), axis=0) == pytest.approx([1.0, 1.0, 5.0], rel=0.12)


def _dcm(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy], [-sp, sr * cp, cr * cp]])


def test_written_and_read_back(tmp_path):
    ds = simulate(Config.preset("paper"), mode="winding", seed=2, duration_s=20.0)
    back = read_dataset(write_dataset(ds, tmp_path / "run"))
    np.testing.assert_array_equal(back.imu.accel_m_s2, ds.imu.accel_m_s2)
    np.testing.assert_allclose(back.mag.field_b_T, ds.mag.field_b_T, rtol=1e-15)
    np.testing.assert_allclose(back.truth.lat_rad, ds.truth.lat_rad, rtol=1e-15)
    np.testing.assert_allclose(back.initial.euler_rad, ds.initial.euler_rad, rtol=1e-14)
    assert back.start_time_utc == ds.start_time_utc
    assert back.mag.calibrated and ds.mag.calibrated


@pytest.mark.parametrize("iron, calibrated", [({}, True), ({"hard_iron_uT": (0.0, 2.0, 0.0)}, False),
                                              ({"soft_iron_scale": (1.0, 1.02, 1.0)}, False),
                                              ({"soft_iron_offdiag": (0.0, 0.0, 0.01)}, False)])
def test_the_magnetometer_is_calibrated_exactly_when_no_iron_is_simulated(tmp_path, iron, calibrated):
    """Without hard or soft iron the samples are calibrated, and say so (the filter then takes the
    calibrated hard-iron prior); with either they are raw; a written dataset keeps the flag."""
    config = Config.preset("paper")
    config = config.replace(mag=dataclasses.replace(config.mag, **iron))
    ds = simulate(config, mode="winding", seed=2, duration_s=5.0)
    assert ds.mag.calibrated is calibrated
    folder = write_dataset(ds, tmp_path / "run")
    assert ("mag_calibrated = true" in (folder / "dataset.toml").read_text()) is calibrated
    assert read_dataset(folder).mag.calibrated is calibrated


def test_routes_from_python_and_from_a_file(tmp_path):
    cfg = Config.preset("paper")
    segs = [R.stop(5.0), R.accelerate(12.0, 2.0), R.turn(90.0, radius_m=30.0), R.cruise(30.0)]
    ds = simulate(cfg, route=segs, seed=1, duration_s=50.0)
    assert math.degrees(ds.truth.euler_rad[-1, 2]) == pytest.approx(90.0, abs=1e-6)
    path = tmp_path / "r.toml"
    path.write_text("[[segment]]\nduration_s = 5\n[[segment]]\nspeed_to_m_s = 12\naccel_m_s2 = 2\nramp_s = 1.0\n"
                    "[[segment]]\nturn_deg = 90\nradius_m = 30\n[[segment]]\nduration_s = 30\n")
    from_file = cfg.replace(sim=dataclasses.replace(cfg.sim, route_file=str(path)))
    ds2 = simulate(from_file, seed=1, duration_s=50.0)
    np.testing.assert_array_equal(ds.truth.lat_rad, ds2.truth.lat_rad)


def test_configuration_errors():
    cfg = Config.preset("paper")
    with pytest.raises(ConfigError, match="mode"):
        simulate(cfg, mode="offroad", duration_s=10.0)
    bad = cfg.replace(sim=dataclasses.replace(cfg.sim, start_time_utc="yesterday"))
    with pytest.raises(ConfigError, match=r"\[sim\] start_time_utc"):
        simulate(bad, duration_s=10.0)
    with pytest.raises(ConfigError, match=r"\[gnss\] correlated_fraction"):
        Config.from_dict({"gnss": {"correlated_fraction": 1.5}})
    with pytest.raises(ConfigError, match=r"\[sim\] initial_standstill_s"):
        Config.from_dict({"sim": {"initial_standstill_s": -1}})


def test_presets_load_and_paper_gnss_split():
    names = Config.preset_names()
    for name in ("paper", "ideal", "consumer", "tactical"):
        assert name in names
        Config.preset(name)
    g = Config.preset("paper").gnss
    assert g.horizontal_rms_m == 4.38 and g.vertical_rms_m == 5.93 and g.velocity_rms_m_s == 0.2
    assert 0.0 < g.correlated_fraction < 1.0 and g.markov_time_s > 0
    assert Config.preset("ideal").sim.error_free


@pytest.mark.parametrize("duration_s", [0.0, -5.0, float("nan"), float("inf"), 1e12, 86400.5])
def test_a_duration_beyond_a_day_or_not_positive_is_refused_before_anything_runs(duration_s):
    """inf and 1e12 s used to loop without end in the route builder; a day at 100 Hz is the most
    the simulator takes (8.6 million samples of each stream)."""
    with pytest.raises(ConfigError, match=r"duration_s: expected a positive number of seconds up to 86400 \(one day\)"):
        simulate(Config.preset("paper"), duration_s=duration_s)
    with pytest.raises(ConfigError, match="duration_s"):
        Config.from_dict({"sim": {"duration_s": duration_s}})
