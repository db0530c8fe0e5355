"""Sensor white noise told from vibration (imu_noise.py, vibration.py): on simulated driving with a
known white noise, a rest at the start and a vibration of known 1-sigma from the first motion on,
the rest window gives the white noise and the motion's spectrum the vibration; without a rest
window the summary says the two cannot be told apart; the filter adds the vibration to its
process noise in quadrature."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import insfusion
from insfusion.dataset import GnssData, ImuData
from insfusion.imu_noise import measure_imu_noise, with_measured_noise

# the consumer preset with a small gyro turn-on bias: its 0.5 deg/s can put the mean rate of the
# standstill above the still detector's 1.5 deg/s, and the test is about noise, not alignment
BASE = insfusion.Config.preset("consumer")
CONFIG = BASE.replace(imu=dataclasses.replace(BASE.imu, gyro_bias_deg_s=0.1))
WHITE_GYRO_RAD_S = math.radians(CONFIG.imu.gyro_white_deg_s)
WHITE_ACCEL_M_S2 = CONFIG.imu.accel_white_m_s2
VIB_GYRO_RAD_S = np.radians([0.5, 0.3, 0.15])    # 1-sigma per sample, x y z
VIB_ACCEL_M_S2 = np.array([0.15, 0.3, 0.24])


def _vibrate(imu: ImuData, t_on_s: float, gyro_rad_s: np.ndarray, accel_m_s2: np.ndarray, seed: int) -> ImuData:
    """imu plus, from t_on_s on, a vibration of these 1-sigma per axis: on the gyro a tone wandering
    over 35.5-38.5 Hz (a motor's), on the accelerometer a 130 Hz blade-pass tone point-sampled at
    100 Hz (seen at its 30 Hz alias); a random phase per axis."""
    rng = np.random.default_rng(seed)
    t = imu.t_s
    on = (t >= t_on_s)[:, None]
    gyro_hz = 37.0 + 1.5 * np.sin(2.0 * np.pi * t / 20.0)
    gyro_phase = 2.0 * np.pi * np.cumsum(gyro_hz) * float(np.median(np.diff(t)))
    gyro = math.sqrt(2.0) * gyro_rad_s * np.sin(gyro_phase[:, None] + rng.uniform(0, 2 * np.pi, 3))
    accel = math.sqrt(2.0) * accel_m_s2 * np.sin(2.0 * np.pi * 130.0 * t[:, None] + rng.uniform(0, 2 * np.pi, 3))
    return ImuData(t, imu.gyro_rad_s + on * gyro, imu.accel_m_s2 + on * accel)


def _urban_with_vibration(gyro_rad_s: np.ndarray, accel_m_s2: np.ndarray, seed: int):
    """150 s of urban driving, its 30 s standstill first, the vibration from the first motion on."""
    ds = insfusion.simulate(CONFIG, mode="urban", seed=seed, duration_s=150.0)
    speed = np.hypot(ds.truth.vel_ned_m_s[:, 0], ds.truth.vel_ned_m_s[:, 1])
    t_move_s = float(ds.truth.t_s[np.argmax(speed > 0.01)])
    return ds, _vibrate(ds.imu, t_move_s, gyro_rad_s, accel_m_s2, seed), t_move_s


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("gyro_vib,accel_vib,tol", [
    (VIB_GYRO_RAD_S, VIB_ACCEL_M_S2, 0.05),                                      # 2-17x the white noise
    (np.full(3, WHITE_GYRO_RAD_S), np.full(3, WHITE_ACCEL_M_S2), 0.10)])         # equal to it
def test_rest_window_gives_the_white_noise_and_the_motion_the_vibration(seed, gyro_vib, accel_vib, tol):
    """Tolerances. White noise: 3000 samples of rest; the MAD of the correlated second differences
    spreads by ~3 % (1-sigma): 10 % is 3.4 sigma. Vibration: the estimate subtracts the white
    noise's share of the band, 0.8 s_w^2, so an error e of the white noise moves s_vib by
    0.8 e s_w^2 / (2 s_vib^2): under 0.5 % with a vibration 2x the white noise or more (5 % leaves
    room for what the rest window's last fraction of a second holds), ~2.5 % (1-sigma) with one
    equal to it (10 %)."""
    ds, imu, t_move_s = _urban_with_vibration(gyro_vib, accel_vib, seed)
    m = measure_imu_noise(dataclasses.replace(ds, imu=imu))
    assert m.at_rest and m.window_s[0] == 0.0 and abs(m.window_s[1] - t_move_s) < 0.5
    assert np.all(m.gyro_white_rad_s == pytest.approx(WHITE_GYRO_RAD_S, rel=0.10))
    assert np.all(m.accel_white_m_s2 == pytest.approx(WHITE_ACCEL_M_S2, rel=0.10))
    v = m.vibration
    assert v.band_hz == pytest.approx((10.0, 50.0)) and v.motion_s > 115.0
    assert np.all(v.gyro_rad_s == pytest.approx(gyro_vib, rel=tol)), np.degrees(v.gyro_rad_s)
    assert np.all(v.accel_m_s2 == pytest.approx(accel_vib, rel=tol)), v.accel_m_s2
    assert np.all(np.abs(v.gyro_peak_hz - 37.0) <= 2.0) and np.all(np.abs(v.accel_peak_hz - 30.0) <= 1.0)


def test_no_vibration_measures_none():
    """The same drive without vibration: what is left is the estimate's floor, set by the white
    noise's error e (3 % 1-sigma, above): sqrt(0.8 x 2 e) s_w, 0.38 s_w at 3 sigma; the car's own
    motion adds nothing measurable above 10 Hz."""
    ds = insfusion.simulate(CONFIG, mode="urban", seed=1, duration_s=150.0)
    v = measure_imu_noise(ds).vibration
    assert np.all(v.gyro_rad_s < 0.4 * WHITE_GYRO_RAD_S) and np.all(v.accel_m_s2 < 0.4 * WHITE_ACCEL_M_S2)


def test_the_summary_gives_each_with_where_it_was_measured_and_the_flag_uses_both():
    ds, imu, _ = _urban_with_vibration(VIB_GYRO_RAD_S, VIB_ACCEL_M_S2, 1)
    same, notes = with_measured_noise(CONFIG, dataclasses.replace(ds, imu=imu))
    assert same is CONFIG
    assert "the sensor at rest: the rest window t = 0.00 .. 30." in notes[0] and "gyro 0.07" in notes[0]
    assert notes[1].startswith("IMU vibration measured on the data (the 119.")
    assert "s of motion outside the rest window: its spectrum in 10-50 Hz beyond the white noise" in notes[1]
    assert "gyro 0.5 deg/s (peak at 3" in notes[1] and "accel 0.3 m/s^2 (peak at 30 Hz)" in notes[1]
    assert notes[2].startswith("WARNING: the gyro and accelerometer data are more than 2x noisier")
    flag = CONFIG.replace(imu=dataclasses.replace(CONFIG.imu, white_noise_from_data=True))
    used, notes = with_measured_noise(flag, dataclasses.replace(ds, imu=imu))
    assert used.imu.gyro_white_deg_s == pytest.approx(0.07, rel=0.10)
    assert used.imu.accel_white_m_s2 == pytest.approx(0.018, rel=0.10)
    assert used.imu.vibration_gyro_deg_s == pytest.approx(0.5, rel=0.05)
    assert used.imu.vibration_accel_m_s2 == pytest.approx(0.3, rel=0.05)
    assert "IMU white noise used" in notes[2] and "vibration gyro 0.5" in notes[2]
    params = used.filter_params()
    assert params.gyro_white_rad_s == pytest.approx(math.radians(math.hypot(used.imu.gyro_white_deg_s,
                                                                            used.imu.vibration_gyro_deg_s)))


def _after(ds, t0_s: float) -> tuple[ImuData, GnssData]:
    """The log from t0_s on: a recording that starts in motion."""
    i, g = ds.imu.t_s >= t0_s, ds.gnss.t_s >= t0_s
    gnss = ds.gnss
    return (ImuData(ds.imu.t_s[i], ds.imu.gyro_rad_s[i], ds.imu.accel_m_s2[i]),
            GnssData(gnss.t_s[g], gnss.lat_rad[g], gnss.lon_rad[g], gnss.height_m[g], gnss.vel_ned_m_s[g],
                     gnss.std_ned_m[g], gnss.std_vel_m_s[g]))


def test_without_a_rest_window_it_says_it_cannot_tell_them_apart():
    """Highway driving (no stops) recorded from 40 s on, with the vibration throughout: GNSS shows
    every quiet stretch moving, so there is no rest window; the white noise is the whole log's and
    holds the vibration, the summary says so, and the flag keeps the configured vibration."""
    ds = insfusion.simulate(CONFIG, mode="highway", seed=3, duration_s=160.0)
    imu, gnss = _after(dataclasses.replace(ds, imu=_vibrate(ds.imu, 0.0, VIB_GYRO_RAD_S, VIB_ACCEL_M_S2, 3)), 40.0)
    m = measure_imu_noise(dataclasses.replace(ds, imu=imu, gnss=gnss))
    assert not m.at_rest and m.vibration is None and m.window_s == (imu.t_s[0], imu.t_s[-1])
    assert np.max(m.gyro_white_rad_s) > 2.0 * WHITE_GYRO_RAD_S        # the vibration taken for white noise
    flag = CONFIG.replace(imu=dataclasses.replace(CONFIG.imu, white_noise_from_data=True, vibration_gyro_deg_s=0.2))
    used, notes = with_measured_noise(flag, dataclasses.replace(ds, imu=imu, gnss=gnss))
    assert "the whole log, 120.0 s" in notes[0]
    assert notes[1].startswith("IMU vibration NOT told apart from the sensor's white noise: no rest window")
    assert used.imu.vibration_gyro_deg_s == pytest.approx(0.2) and used.imu.vibration_accel_m_s2 == 0.0


def test_filter_params_add_vibration_to_white_noise_in_quadrature():
    imu = dataclasses.replace(CONFIG.imu, gyro_white_deg_s=0.07, vibration_gyro_deg_s=0.24,
                              accel_white_m_s2=0.03, vibration_accel_m_s2=0.04)
    params = CONFIG.replace(imu=imu).filter_params()
    assert params.gyro_white_rad_s == pytest.approx(math.radians(0.25))
    assert params.accel_white_m_s2 == pytest.approx(0.05)
    assert insfusion.Config.from_dict({"imu": {"vibration_gyro_deg_s": 4.0}}).imu.vibration_gyro_deg_s == 4.0
