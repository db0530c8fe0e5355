"""The sensor settings a PX4 log carries: its EKF2 noise parameters as insfusion configuration
tables ([imu], [mag], [gnss]), for `insfusion run LOG.ulg` without a preset or configuration.

EKF2 predicts its covariance every 10 ms (EKF2_PREDICT_US on the releases that have it) and adds
per step (dt the step):
- to the delta angle and delta velocity, the variances (dt EKF2_GYR_NOISE)^2 and
  (dt EKF2_ACC_NOISE)^2: white noise of 1-sigma EKF2_GYR_NOISE (rad/s) and EKF2_ACC_NOISE
  (m/s^2) per sample at 1/dt, which is what [imu] gyro_white_deg_s and accel_white_m_s2 at
  rate_hz = 1/dt mean;
- to the rate biases, (dt EKF2_GYR_B_NOISE)^2 and (dt EKF2_ACC_B_NOISE)^2: a random walk of
  density q^2 dt. insfusion's biases are Gauss-Markov; over times shorter than its correlation
  time tau a Gauss-Markov process of stationary 1-sigma sqrt(q^2 dt tau / 2) has that density
  (the driving density 2 sigma^2 / tau), so the markov sigmas are that, with tau = BIAS_TIME_S;
- the turn-on bias 1-sigma EKF2_GBIAS_INIT (rad/s) and EKF2_ABIAS_INIT (m/s^2).
A magnetometer sample has 1-sigma EKF2_MAG_NOISE (gauss) per axis: [mag] white_uT. A fix without
its receiver's own accuracy (eph, epv, s_variance_m_s: those stay each fix's 1-sigma, io/px4.py)
takes EKF2_GPS_P_NOISE (m, per axis) and EKF2_GPS_V_NOISE (m/s): [gnss] horizontal_rms_m,
vertical_rms_m, velocity_rms_m_s. EKF2_GPS_DELAY (ms) is [gnss] delay_s, how late a fix may reach
the streaming Navigator (the reader has already put each fix at its measurement time, io/px4.py;
batch runs fuse every fix there anyway). The lever arm and board rotation are the reader's.
Everything not named here keeps the preset's value."""
from __future__ import annotations

import math

EKF2_STEP_S = 0.01          # EKF2's covariance prediction period without EKF2_PREDICT_US
BIAS_TIME_S = 3600.0        # the Gauss-Markov time standing for EKF2's bias random walks
GAUSS_TO_UT = 100.0


def settings_from_ekf2(params: dict) -> tuple[dict | None, str]:
    """({"imu": ..., "mag": ..., "gnss": ...}, where each value came from) from a ULog's initial
    parameters; (None, "") when the log has none of EKF2's noise parameters."""
    def value(name: str) -> float | None:
        v = params.get(name)
        return float(v) if v is not None and math.isfinite(float(v)) and float(v) >= 0.0 else None

    step_us = value("EKF2_PREDICT_US")
    step_s = step_us * 1e-6 if step_us else EKF2_STEP_S
    imu: dict[str, float] = {}
    mag: dict[str, float] = {}
    gnss: dict[str, float] = {}
    taken: list[str] = []

    def take(table: dict, key: str, name: str, convert) -> None:
        v = value(name)
        if v is not None:
            table[key] = convert(v)
            taken.append(name)

    take(imu, "gyro_white_deg_s", "EKF2_GYR_NOISE", math.degrees)
    take(imu, "accel_white_m_s2", "EKF2_ACC_NOISE", float)
    def random_walk_sigma(q: float) -> float:   # the Gauss-Markov sigma of EKF2's density q^2 dt
        return math.sqrt(q * q * step_s * BIAS_TIME_S / 2.0)

    take(imu, "gyro_markov_sigma_deg_s", "EKF2_GYR_B_NOISE", lambda q: math.degrees(random_walk_sigma(q)))
    take(imu, "accel_markov_sigma_m_s2", "EKF2_ACC_B_NOISE", random_walk_sigma)
    take(imu, "gyro_bias_deg_s", "EKF2_GBIAS_INIT", math.degrees)
    take(imu, "accel_bias_m_s2", "EKF2_ABIAS_INIT", float)
    take(mag, "white_uT", "EKF2_MAG_NOISE", lambda g: g * GAUSS_TO_UT)
    take(gnss, "horizontal_rms_m", "EKF2_GPS_P_NOISE", lambda s: s * math.sqrt(2.0))
    take(gnss, "vertical_rms_m", "EKF2_GPS_P_NOISE", float)
    take(gnss, "velocity_rms_m_s", "EKF2_GPS_V_NOISE", float)
    take(gnss, "delay_s", "EKF2_GPS_DELAY", lambda ms: ms * 1e-3)
    if not imu and not mag and not gnss:
        return None, ""
    if imu:
        imu["rate_hz"] = 1.0 / step_s
        if "gyro_markov_sigma_deg_s" in imu:
            imu["gyro_markov_time_s"] = BIAS_TIME_S
        if "accel_markov_sigma_m_s2" in imu:
            imu["accel_markov_time_s"] = BIAS_TIME_S
    settings = {name: table for name, table in (("imu", imu), ("mag", mag), ("gnss", gnss)) if table}
    names = ", ".join(dict.fromkeys(taken))
    return settings, (f"the log's EKF2 parameters {names}: white noise per sample at EKF2's "
                      f"{1.0 / step_s:g} Hz step, its bias random walks as Gauss-Markov over "
                      f"{BIAS_TIME_S:g} s (io/px4_settings.py)")
