"""Vibration in the IMU samples: what the vehicle in motion adds to the spectrum above its own
manoeuvres, beyond the sensor's white noise measured at rest.

The second difference d_k = x_{k+1} - 2 x_k + x_{k-1} (gain |H(f)|^2 = 16 sin^4(pi f / fs)) takes
the slow, large manoeuvres out before the spectrum, so that they do not leak into the band. The
mean of Hann-windowed periodograms of d (Welch), divided by |H(f)|^2, is the one-sided density
S(f) of the samples themselves: white noise of 1-sigma s per sample is flat at 2 s^2 / fs,
vibration shows as peaks or a raised band. The vibration is the variance the motion holds in the
band [f_lo, fs/2] beyond that of the sensor's white noise s_w:

    s_vib^2 = sum over f_lo <= f <= fs/2 of S_motion(f) df  -  s_w^2 (fs/2 - f_lo) / (fs/2)

the variance per sample of the vibration as the samples hold it (a sinusoid of amplitude A in
the band gives A^2 / 2; a propeller above fs/2 is seen at its alias). Below f_lo, vibration and
the vehicle's own motion cannot be told apart and are not counted. The spectrum needs evenly
spaced samples: the motion is cut at every interval outside [0.5, 1.5] x the median.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .dataset import ImuData

SEGMENT_S = 1.0            # Welch segment: 1 Hz resolution
MIN_SEGMENT_SAMPLES = 16
MOTION_TOP_HZ = 10.0       # f_lo: a vehicle's manoeuvres (and a hand's shaking) stay below ...
MOTION_TOP_OF_RATE = 0.25  # ... or below fs/4 when the IMU is slower than 4 f_lo
REGULAR_INTERVAL = (0.5, 1.5)   # x the median interval: a spectrum's run of evenly spaced samples


@dataclass
class Vibration:
    """Per axis, 1-sigma per sample at rate_hz, and the frequency where the excess density peaks."""
    gyro_rad_s: np.ndarray     # (3,)
    accel_m_s2: np.ndarray     # (3,)
    gyro_peak_hz: np.ndarray   # (3,)
    accel_peak_hz: np.ndarray  # (3,)
    rate_hz: float
    band_hz: tuple[float, float]
    motion_s: float            # the evenly sampled motion the spectrum was taken over


def band_low_hz(rate_hz: float) -> float:
    """f_lo: the lowest frequency counted as vibration."""
    return min(MOTION_TOP_HZ, MOTION_TOP_OF_RATE * rate_hz)


def regular_runs(t_s: np.ndarray, i0: int, i1: int, min_n: int) -> list[tuple[int, int]]:
    """[a, b) runs of samples within [i0, i1) evenly spaced to REGULAR_INTERVAL, at least min_n long."""
    dt = np.diff(t_s[i0:i1])
    median = float(np.median(np.diff(t_s)))
    cuts = np.flatnonzero((dt < REGULAR_INTERVAL[0] * median) | (dt > REGULAR_INTERVAL[1] * median)) + 1
    edges = np.concatenate([[0], cuts, [i1 - i0]]) + i0
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b - a >= min_n]


def sample_density(x: np.ndarray, runs: list[tuple[int, int]], segment_n: int,
                   rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(f_hz, S (nf, 3), one_sided (nf,), segments): the one-sided density of the (N, 3) samples x
    (unit^2 / Hz), Welch over the half-overlapping segments of segment_n second differences in the
    runs [a, b); one_sided is 2 for the bins that stand for both halves of the spectrum, else 1."""
    window = np.hanning(segment_n)
    f_hz = np.fft.rfftfreq(segment_n, 1.0 / rate_hz)
    one_sided = np.full(f_hz.size, 2.0)
    one_sided[0] = 1.0
    if segment_n % 2 == 0:
        one_sided[-1] = 1.0                                            # the Nyquist bin
    power = np.zeros((f_hz.size, 3))
    segments = 0
    for a, b in runs:
        d2 = x[a + 2:b] - 2.0 * x[a + 1:b - 1] + x[a:b - 2]
        if d2.shape[0] < segment_n:
            continue
        # (segments, 3, segment_n): every half-overlapping segment of the run at once
        seg = np.lib.stride_tricks.sliding_window_view(d2, segment_n, axis=0)[::segment_n // 2]
        seg = seg - seg.mean(axis=2, keepdims=True)
        power += np.sum(np.abs(np.fft.rfft(window * seg, axis=2)) ** 2, axis=0).T
        segments += seg.shape[0]
    # Welch's scale 1 / (fs sum w^2), then the density of x: divide by |H(f)|^2 (zero at DC)
    density_d2 = one_sided[:, None] * power / (max(segments, 1) * rate_hz * float(np.sum(window ** 2)))
    gain = 16.0 * np.sin(math.pi * f_hz / rate_hz) ** 4
    density = np.zeros_like(density_d2)
    density[1:] = density_d2[1:] / gain[1:, None]
    return f_hz, density, one_sided, segments


def _excess(x: np.ndarray, runs: list[tuple[int, int]], white: np.ndarray, segment_n: int,
            rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(s_vib, peak frequency) per axis: the module docstring's equation over the runs of x."""
    f_hz, density, one_sided, _ = sample_density(x, runs, segment_n, rate_hz)
    band = f_hz >= band_low_hz(rate_hz)
    white_density = one_sided[:, None] * white[None, :] ** 2 / rate_hz     # flat: 2 s_w^2 / fs one-sided
    excess = (density - white_density)[band]
    df_hz = rate_hz / segment_n
    return np.sqrt(np.maximum(excess.sum(axis=0) * df_hz, 0.0)), f_hz[band][np.argmax(excess, axis=0)]


def measure_vibration(imu: ImuData, rest: tuple[int, int], white_gyro_rad_s: np.ndarray,
                      white_accel_m_s2: np.ndarray) -> Vibration | None:
    """The vibration of the samples outside the rest window [i0, i1), over the per-axis white noise
    measured in it; None when no evenly sampled stretch of the motion is a segment long."""
    rate_hz = 1.0 / float(np.median(np.diff(imu.t_s)))
    segment_n = max(int(round(SEGMENT_S * rate_hz)), MIN_SEGMENT_SAMPLES)
    i0, i1 = rest
    runs = regular_runs(imu.t_s, 0, i0, segment_n + 2) + regular_runs(imu.t_s, i1, imu.t_s.size, segment_n + 2)
    if not runs:
        return None
    gyro, gyro_peak = _excess(imu.gyro_rad_s, runs, white_gyro_rad_s, segment_n, rate_hz)
    accel, accel_peak = _excess(imu.accel_m_s2, runs, white_accel_m_s2, segment_n, rate_hz)
    return Vibration(gyro_rad_s=gyro, accel_m_s2=accel, gyro_peak_hz=gyro_peak, accel_peak_hz=accel_peak,
                     rate_hz=rate_hz, band_hz=(band_low_hz(rate_hz), 0.5 * rate_hz),
                     motion_s=sum(b - a for a, b in runs) / rate_hz)
