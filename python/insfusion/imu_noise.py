"""The IMU's white noise and the vehicle's vibration measured on the data, against the configured.

A real log rarely comes with its sensor's datasheet, and a vehicle adds vibration the datasheet
does not know. For white noise w_k of 1-sigma s per sample on a signal that is smooth at the
sample rate, the second difference x_{k+1} - 2 x_k + x_{k-1} has variance 6 s^2 (the motion adds
only its third derivative times dt^2). The median absolute deviation (times 1.4826, the normal
factor) makes the estimate robust to manoeuvres and shocks that last less than half the samples.

The sensor's own white noise is that estimate over the rest window (the first still stretch
alignment.py finds with the vehicle at rest: disarmed, parked); the vibration is what the motion
outside it adds to the spectrum above the manoeuvres (vibration.py). Without a rest window the two
cannot be told apart: the estimate over the whole log holds both.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .alignment import find_still_window
from .config import Config, ImuSpec
from .dataset import Dataset
from .vibration import SEGMENT_S, Vibration, measure_vibration

MAD_TO_SIGMA = 1.4826
NOISIER_THAN_SPEC = 2.0   # warn when the data are this many times noisier than configured
REST_MIN_S = 1.0          # the shortest rest window (alignment's still window)


@dataclass
class MeasuredNoise:
    """Per axis, 1-sigma per sample at rate_hz; the summary and the filter take the largest axis,
    so that no axis is credited with less."""
    gyro_white_rad_s: np.ndarray    # (3,)
    accel_white_m_s2: np.ndarray    # (3,)
    rate_hz: float
    window_s: tuple[float, float]   # where the white noise was measured: the rest window, else the whole log
    at_rest: bool                   # False: no rest window; the white noise holds any vibration
    vibration: Vibration | None     # None: not measured (no rest window, or no motion outside it)


def white_noise_per_axis(x: np.ndarray) -> np.ndarray:
    """Per-axis white-noise 1-sigma per sample of (N, 3) samples from their second differences."""
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    return MAD_TO_SIGMA * np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0) / math.sqrt(6.0)


def rest_window(ds: Dataset) -> tuple[int, int] | None:
    """IMU samples [i0, i1) of the first still stretch with the vehicle at rest, as long as it
    lasts (the GNSS, when there is one, tells rest from steady straight motion), or None."""
    still = find_still_window(ds, REST_MIN_S, math.inf)
    if still is None or still[3] > 0.0:
        return None
    return still[0], still[1]


def measure_imu_noise(ds: Dataset) -> MeasuredNoise | None:
    """White noise over the rest window and the vibration outside it; without a rest window the
    white noise over the whole log (holding any vibration). None with fewer than 10 samples."""
    imu = ds.imu
    if imu.t_s.size < 10:
        return None
    rate_hz = 1.0 / float(np.median(np.diff(imu.t_s)))
    rest = rest_window(ds)
    i0, i1 = (0, imu.t_s.size) if rest is None else rest
    gyro = white_noise_per_axis(imu.gyro_rad_s[i0:i1])
    accel = white_noise_per_axis(imu.accel_m_s2[i0:i1])
    vibration = None if rest is None else measure_vibration(imu, rest, gyro, accel)
    return MeasuredNoise(gyro, accel, rate_hz, (float(imu.t_s[i0]), float(imu.t_s[i1 - 1])), rest is not None,
                         vibration)


def _density(sigma_per_sample: float, rate_hz: float) -> float:
    """Noise density sigma / sqrt(rate): comparable across sample rates."""
    return sigma_per_sample / math.sqrt(rate_hz)


def _peak_hz(sigma: np.ndarray, peak_hz: np.ndarray) -> float:
    """The peak frequency of the largest axis."""
    return float(peak_hz[int(np.argmax(sigma))])


def _lines(m: MeasuredNoise, spec: ImuSpec) -> list[str]:
    """The summary's two lines: the white noise and where it was measured, the vibration or why not."""
    white = (f"gyro {math.degrees(np.max(m.gyro_white_rad_s)):.3g} deg/s, accel {np.max(m.accel_white_m_s2):.3g} "
             f"m/s^2 per sample at {m.rate_hz:.1f} Hz; configured {spec.gyro_white_deg_s:.3g} deg/s, "
             f"{spec.accel_white_m_s2:.3g} m/s^2 per sample at {spec.rate_hz:g} Hz")
    configured_vibration = (f"configured [imu] vibration_gyro_deg_s {spec.vibration_gyro_deg_s:.3g}, "
                            f"vibration_accel_m_s2 {spec.vibration_accel_m_s2:.3g}")
    t0, t1 = m.window_s
    if not m.at_rest:
        return [f"IMU white noise measured on the data (the whole log, {t1 - t0:.1f} s; robust second differences, "
                f"largest axis): {white}",
                "IMU vibration NOT told apart from the sensor's white noise: no rest window (the vehicle is "
                f"never at rest for {REST_MIN_S:g} s), so the white noise above holds any vibration; "
                + configured_vibration]
    lines = [f"IMU white noise measured on the data (the sensor at rest: the rest window t = {t0:.2f} .. {t1:.2f} s, "
             f"{t1 - t0:.1f} s; robust second differences, largest axis): {white}"]
    v = m.vibration
    if v is None:
        return lines + [f"IMU vibration not measured: outside the rest window no evenly sampled stretch of "
                        f"{SEGMENT_S:g} s (the log is at rest); {configured_vibration}"]
    return lines + [
        f"IMU vibration measured on the data (the {v.motion_s:.1f} s of motion outside the rest window: its "
        f"spectrum in {v.band_hz[0]:.3g}-{v.band_hz[1]:.3g} Hz beyond the white noise, largest axis): gyro "
        f"{math.degrees(np.max(v.gyro_rad_s)):.3g} deg/s (peak at {_peak_hz(v.gyro_rad_s, v.gyro_peak_hz):.0f} Hz), "
        f"accel {np.max(v.accel_m_s2):.3g} m/s^2 (peak at {_peak_hz(v.accel_m_s2, v.accel_peak_hz):.0f} Hz) per "
        f"sample at {v.rate_hz:.1f} Hz; {configured_vibration}"]


def with_measured_noise(config: Config, ds: Dataset, describe: bool = True) -> tuple[Config, list[str]]:
    """The configuration the filter runs with, and what the summary says about the IMU noise.

    With [imu] white_noise_from_data the white noise and the vibration are each the larger of the
    configured and the measured, at the data's rate (the filter adds them in quadrature,
    Config.filter_params); otherwise the configuration stays and the summary warns when the data's
    white noise and vibration together are NOISIER_THAN_SPEC times the configured (the 1-sigma
    would be optimistic). describe=False: for a run whose notes nobody reads, the noise is
    measured only when the filter takes it from the data."""
    if not describe and not config.imu.white_noise_from_data:
        return config, []
    m = measure_imu_noise(ds)
    if m is None:
        return config, []
    spec = config.imu
    vib_gyro = 0.0 if m.vibration is None else float(np.max(m.vibration.gyro_rad_s))
    vib_accel = 0.0 if m.vibration is None else float(np.max(m.vibration.accel_m_s2))
    # densities, per sensor: (white, vibration) measured and configured
    data_gyro = (_density(float(np.max(m.gyro_white_rad_s)), m.rate_hz), _density(vib_gyro, m.rate_hz))
    data_accel = (_density(float(np.max(m.accel_white_m_s2)), m.rate_hz), _density(vib_accel, m.rate_hz))
    conf_gyro = (_density(math.radians(spec.gyro_white_deg_s), spec.rate_hz),
                 _density(math.radians(spec.vibration_gyro_deg_s), spec.rate_hz))
    conf_accel = (_density(spec.accel_white_m_s2, spec.rate_hz), _density(spec.vibration_accel_m_s2, spec.rate_hz))
    notes = _lines(m, spec)
    if not spec.white_noise_from_data:
        noisier = [name for name, d, c in (("gyro", data_gyro, conf_gyro), ("accelerometer", data_accel, conf_accel))
                   if math.hypot(*d) > NOISIER_THAN_SPEC * math.hypot(*c)]
        if noisier:
            notes.append(f"WARNING: the {' and '.join(noisier)} data are more than {NOISIER_THAN_SPEC:g}x noisier "
                         "than configured (white noise and vibration together): the filter's 1-sigma will be "
                         "optimistic; give the sensor's specification and [imu] vibration_gyro_deg_s / "
                         "vibration_accel_m_s2, or set [imu] white_noise_from_data (insfusion run --noise-from-data)")
        return config, notes
    scale = math.sqrt(m.rate_hz)
    gyro_white, gyro_vib = (max(d, c) * scale for d, c in zip(data_gyro, conf_gyro))
    accel_white, accel_vib = (max(d, c) * scale for d, c in zip(data_accel, conf_accel))
    imu_used = dataclasses.replace(spec, rate_hz=m.rate_hz, gyro_white_deg_s=math.degrees(gyro_white),
                                   accel_white_m_s2=accel_white, vibration_gyro_deg_s=math.degrees(gyro_vib),
                                   vibration_accel_m_s2=accel_vib)
    return config.replace(imu=imu_used), notes + [
        f"IMU white noise used ([imu] white_noise_from_data: the larger of measured and configured, each): white "
        f"noise gyro {math.degrees(gyro_white):.3g} deg/s, accel {accel_white:.3g} m/s^2; vibration gyro "
        f"{math.degrees(gyro_vib):.3g} deg/s, accel {accel_vib:.3g} m/s^2; per sample at {m.rate_hz:.1f} Hz, the "
        f"filter's process noise their sum in quadrature (gyro {math.degrees(math.hypot(gyro_white, gyro_vib)):.3g} "
        f"deg/s, accel {math.hypot(accel_white, accel_vib):.3g} m/s^2)"]
