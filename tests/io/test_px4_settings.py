"""A PX4 log's EKF2 noise parameters as the run's sensor settings (io/px4_settings.py): the
conversions against EKF2's own per-step covariance terms, and `insfusion run` taking them only
when no preset or configuration is given."""
import math

import pytest

from insfusion import Config
from insfusion.io.px4 import read_px4
from insfusion.io.px4_settings import BIAS_TIME_S, settings_from_ekf2


def test_each_parameter_lands_in_its_setting_with_ekf2s_meaning():
    params = {"EKF2_GYR_NOISE": 0.015, "EKF2_ACC_NOISE": 0.35, "EKF2_GYR_B_NOISE": 0.001,
              "EKF2_ACC_B_NOISE": 0.003, "EKF2_GBIAS_INIT": 0.1, "EKF2_ABIAS_INIT": 0.2,
              "EKF2_MAG_NOISE": 0.05, "EKF2_GPS_P_NOISE": 0.5, "EKF2_GPS_V_NOISE": 0.3,
              "EKF2_PREDICT_US": 8000, "EKF2_BARO_NOISE": 3.5, "EKF2_GPS_DELAY": 110.0}
    settings, source = settings_from_ekf2(params)
    imu, mag, gnss = settings["imu"], settings["mag"], settings["gnss"]
    dt = 0.008
    assert imu["rate_hz"] == pytest.approx(125.0)
    # white: EKF2 adds (dt sigma)^2 to each increment per step, i.e. sigma per sample at 1/dt
    assert imu["gyro_white_deg_s"] == pytest.approx(math.degrees(0.015))
    assert imu["accel_white_m_s2"] == pytest.approx(0.35)
    # bias: EKF2 adds (dt q)^2 to the rate bias per step (density q^2 dt); a Gauss-Markov bias
    # has the driving density 2 sigma^2 / tau
    for key, time_key, q, scale in (("gyro_markov_sigma_deg_s", "gyro_markov_time_s", 0.001, 180 / math.pi),
                                    ("accel_markov_sigma_m_s2", "accel_markov_time_s", 0.003, 1.0)):
        sigma = imu[key] / scale
        assert imu[time_key] == BIAS_TIME_S
        assert 2.0 * sigma ** 2 / imu[time_key] == pytest.approx((dt * q) ** 2 / dt)
    assert imu["gyro_bias_deg_s"] == pytest.approx(math.degrees(0.1))
    assert imu["accel_bias_m_s2"] == pytest.approx(0.2)
    assert mag["white_uT"] == pytest.approx(5.0)              # 0.05 gauss
    assert gnss["horizontal_rms_m"] == pytest.approx(0.5 * math.sqrt(2.0))   # per axis -> sqrt(N^2 + E^2)
    assert gnss["vertical_rms_m"] == pytest.approx(0.5)
    assert gnss["velocity_rms_m_s"] == pytest.approx(0.3)
    assert gnss["delay_s"] == pytest.approx(0.110)             # ms -> s: how late a streamed fix may come
    assert "EKF2_MAG_NOISE" in source and "EKF2_BARO_NOISE" not in source
    config = Config.from_dict(settings, base=Config.preset("paper"))   # valid settings, as `run` uses them
    assert config.mag.white_uT == pytest.approx(5.0)
    assert config.gnss.delay_s == pytest.approx(0.110)


def test_a_log_without_ekf2_parameters_has_no_settings():
    assert settings_from_ekf2({"SENS_BOARD_ROT": 0}) == (None, "")
    settings, _ = settings_from_ekf2({"EKF2_MAG_NOISE": 0.05, "EKF2_GYR_NOISE": float("nan")})
    assert settings == {"mag": {"white_uT": pytest.approx(5.0)}}   # a non-finite parameter is left out


def test_run_takes_the_logs_ekf2_settings_unless_a_preset_is_given(fmuv5_ulg, tmp_path):
    from insfusion.cli import main
    ds = read_px4(fmuv5_ulg)
    assert ds.sensor_settings["mag"]["white_uT"] == pytest.approx(5.0, rel=1e-6)   # the log's 0.05 gauss
    assert main(["run", str(fmuv5_ulg), "--out", str(tmp_path / "own")]) == 0
    own = (tmp_path / "own" / "summary.txt").read_text()
    assert "the log's own sensor settings" in own and "EKF2_MAG_NOISE" in own
    assert main(["run", str(fmuv5_ulg), "--out", str(tmp_path / "preset"), "--preset", "paper"]) == 0
    assert "the log's own sensor settings" not in (tmp_path / "preset" / "summary.txt").read_text()
