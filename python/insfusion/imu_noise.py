"""The IMU's white noise measured on the data, against the configured one.

A real log rarely comes with its sensor's datasheet, and a vehicle adds vibration the datasheet
does not know. For white noise w_k of 1-sigma s per sample on a signal that is smooth at the
sample rate, the second difference x_{k+1} - 2 x_k + x_{k-1} has variance 6 s^2 (the motion adds
only its third derivative times dt^2). The median absolute deviation (times 1.4826, the normal
factor) makes the estimate robust to manoeuvres and shocks that last less than half the log.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .config import Config
from .dataset import ImuData

MAD_TO_SIGMA = 1.4826
NOISIER_THAN_SPEC = 2.0   # warn when the data are this many times noisier than configured


@dataclass
class MeasuredNoise:
    gyro_white_rad_s: float    # per sample at rate_hz, the largest axis
    accel_white_m_s2: float
    rate_hz: float


def white_noise_per_axis(x: np.ndarray) -> np.ndarray:
    """Per-axis white-noise 1-sigma per sample of (N, 3) samples from their second differences."""
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    return MAD_TO_SIGMA * np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0) / math.sqrt(6.0)


def measure_white_noise(imu: ImuData) -> MeasuredNoise | None:
    """The data's white noise (largest axis, so that no axis is credited with less), or None with
    fewer than 10 samples."""
    if imu.t_s.size < 10:
        return None
    return MeasuredNoise(gyro_white_rad_s=float(np.max(white_noise_per_axis(imu.gyro_rad_s))),
                         accel_white_m_s2=float(np.max(white_noise_per_axis(imu.accel_m_s2))),
                         rate_hz=1.0 / float(np.median(np.diff(imu.t_s))))


def _density(sigma_per_sample: float, rate_hz: float) -> float:
    """Noise density sigma / sqrt(rate): comparable across sample rates."""
    return sigma_per_sample / math.sqrt(rate_hz)


def with_measured_noise(config: Config, imu: ImuData) -> tuple[Config, list[str]]:
    """The configuration the filter runs with, and what the summary says about the IMU noise.

    With [imu] white_noise_from_data the white noise is the larger of the configured and the
    measured, per sensor, at the data's rate; otherwise the configuration stays and the summary
    warns when the data are NOISIER_THAN_SPEC times noisier than it (the 1-sigma would be
    optimistic)."""
    measured = measure_white_noise(imu)
    if measured is None:
        return config, []
    spec = config.imu
    conf_gyro = _density(math.radians(spec.gyro_white_deg_s), spec.rate_hz)
    conf_accel = _density(spec.accel_white_m_s2, spec.rate_hz)
    data_gyro = _density(measured.gyro_white_rad_s, measured.rate_hz)
    data_accel = _density(measured.accel_white_m_s2, measured.rate_hz)
    line = (f"IMU white noise measured on the data (robust second differences, largest axis): gyro "
            f"{math.degrees(measured.gyro_white_rad_s):.3g} deg/s, accel {measured.accel_white_m_s2:.3g} m/s^2 "
            f"per sample at {measured.rate_hz:.1f} Hz; configured {spec.gyro_white_deg_s:.3g} deg/s, "
            f"{spec.accel_white_m_s2:.3g} m/s^2 per sample at {spec.rate_hz:g} Hz")
    if not spec.white_noise_from_data:
        notes = [line]
        noisier = [name for name, d, c in (("gyro", data_gyro, conf_gyro), ("accelerometer", data_accel, conf_accel))
                   if d > NOISIER_THAN_SPEC * c]
        if noisier:
            notes.append(f"WARNING: the {' and '.join(noisier)} data are more than {NOISIER_THAN_SPEC:g}x noisier "
                         "than configured: the filter's 1-sigma will be optimistic; give the sensor's "
                         "specification or set [imu] white_noise_from_data (insfusion run --noise-from-data)")
        return config, notes
    scale = math.sqrt(measured.rate_hz)
    gyro = max(data_gyro, conf_gyro) * scale
    accel = max(data_accel, conf_accel) * scale
    imu_used = dataclasses.replace(spec, rate_hz=measured.rate_hz, gyro_white_deg_s=math.degrees(gyro),
                                   accel_white_m_s2=accel)
    return config.replace(imu=imu_used), [
        line, f"IMU white noise used ([imu] white_noise_from_data: the larger of measured and configured): "
              f"gyro {math.degrees(gyro):.3g} deg/s, accel {accel:.3g} m/s^2 per sample at {measured.rate_hz:.1f} Hz"]
