"""IMU and magnetometer measurement models (measured = true + errors, DESIGN.md §2).

IMU, per axis (accelerometer in m/s^2, gyro in rad/s):
    y_k = (1 + s) (mean true output over (t_{k-1}, t_k]) + b + x_k + w_k
with s a random constant scale-factor error (1-sigma *_scale_ppm), b a random constant
(turn-on bias, 1-sigma *_bias_*), x_k a first-order Gauss-Markov
drift at t_k (1-sigma *_markov_sigma_*, correlation time *_markov_time_s; the drift changes by
parts in 1e6 of itself within one sample, so its value at t_k stands for the interval) and w_k
white with the configured per-sample sigma at the IMU rate.

Magnetometer (tesla), per sample at t_k:
    m_b = S C_bn m_n + h + d(t) + w
with m_n the model field at the true position and time, S the soft-iron matrix (diagonal
soft_iron_scale, symmetric off-diagonal soft_iron_offdiag = (xy, xz, yz)), h the hard-iron
offset, d(t) transient disturbances (Poisson arrivals at disturbance_rate_hz, each a random
vector N(0, disturbance_uT^2) per axis in the body frame shaped by a Hann window of
disturbance_duration_s) and w white noise (white_uT per axis).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import ImuSpec, MagSpec
from . import processes

UT = 1e-6


@dataclass
class ImuErrors:
    """The realized IMU errors (n, 3) per component; additive total = bias + markov + white, and
    the scale-factor errors (3,)."""
    gyro_bias: np.ndarray
    gyro_markov: np.ndarray
    gyro_white: np.ndarray
    accel_bias: np.ndarray
    accel_markov: np.ndarray
    accel_white: np.ndarray
    gyro_scale: np.ndarray
    accel_scale: np.ndarray

    @property
    def gyro(self) -> np.ndarray:
        return self.gyro_bias + self.gyro_markov + self.gyro_white

    @property
    def accel(self) -> np.ndarray:
        return self.accel_bias + self.accel_markov + self.accel_white


def imu_errors(spec: ImuSpec, n: int, rng: np.random.Generator, stationary: bool = True) -> ImuErrors:
    """Draw the IMU errors for n samples at spec.rate_hz (gyro in rad/s)."""
    dt = 1.0 / spec.rate_hz
    deg = math.radians(1.0)
    # fixed draw order: gyro (bias, drift, white), then accelerometer
    gb = processes.random_constant(rng, spec.gyro_bias_deg_s * deg)
    gm = processes.gauss_markov(rng, n, dt, spec.gyro_markov_sigma_deg_s * deg, spec.gyro_markov_time_s,
                                stationary=stationary)
    gw = processes.white(rng, n, spec.gyro_white_deg_s * deg)
    ab = processes.random_constant(rng, spec.accel_bias_m_s2)
    am = processes.gauss_markov(rng, n, dt, spec.accel_markov_sigma_m_s2, spec.accel_markov_time_s,
                                stationary=stationary)
    aw = processes.white(rng, n, spec.accel_white_m_s2)
    # drawn last, so that adding them changed none of the draws before
    gs = processes.random_constant(rng, spec.gyro_scale_ppm * 1e-6)
    as_ = processes.random_constant(rng, spec.accel_scale_ppm * 1e-6)
    return ImuErrors(np.broadcast_to(gb, (n, 3)), gm, gw, np.broadcast_to(ab, (n, 3)), am, aw, gs, as_)


def measure_imu(errors: ImuErrors, gyro_rad_s: np.ndarray, accel_m_s2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The measured (gyro, accel) from the true mean outputs: (1 + s) y + b + x + w."""
    return (gyro_rad_s * (1.0 + errors.gyro_scale) + errors.gyro,
            accel_m_s2 * (1.0 + errors.accel_scale) + errors.accel)


def soft_iron_matrix(spec: MagSpec) -> np.ndarray:
    sx, sy, sz = spec.soft_iron_scale
    xy, xz, yz = spec.soft_iron_offdiag
    return np.array([[sx, xy, xz], [xy, sy, yz], [xz, yz, sz]])


def mag_disturbance(spec: MagSpec, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
    """(n, 3) transient disturbances in tesla, or None when there are none."""
    span = float(t_s[-1] - t_s[0]) if t_s.size else 0.0
    count = int(rng.poisson(spec.disturbance_rate_hz * span)) if spec.disturbance_rate_hz > 0 else 0
    starts = t_s[0] + span * rng.random(count)
    vectors = spec.disturbance_uT * UT * rng.standard_normal((count, 3))
    if count == 0:
        return None
    out = np.zeros((t_s.size, 3))
    width = spec.disturbance_duration_s
    for t0, vec in zip(starts, vectors):
        i0, i1 = np.searchsorted(t_s, [t0, t0 + width])
        phase = (t_s[i0:i1] - t0) / width
        out[i0:i1] += 0.5 * (1.0 - np.cos(2.0 * np.pi * phase))[:, None] * vec
    return out


def rotate_to_body(c_nb, field_n_T: np.ndarray) -> np.ndarray:
    """C_bn m_n (n, 3); c_nb is (n, 3, 3) or the 9 row-major component arrays of C_nb."""
    if not isinstance(c_nb, tuple):
        return np.einsum("nji,nj->ni", c_nb, field_n_T)
    c = c_nb
    mn, me, md = (np.ascontiguousarray(field_n_T[:, i]) for i in range(3))
    out = np.empty((mn.size, 3))
    for i in range(3):
        col = c[i] * mn
        col += c[3 + i] * me
        col += c[6 + i] * md
        out[:, i] = col
    return out


def has_iron(spec: MagSpec) -> bool:
    """Whether the simulated magnetometer has a hard or soft iron: without one its samples are, truly,
    calibrated (MagData.calibrated), and a filter may be told so."""
    return any(spec.hard_iron_uT) or not np.array_equal(soft_iron_matrix(spec), np.eye(3))


def measure_mag(spec: MagSpec, t_s: np.ndarray, c_nb, field_n_T: np.ndarray,
                rng: np.random.Generator, error_free: bool = False) -> np.ndarray:
    """Body-frame magnetometer samples (n, 3) in tesla; c_nb is (n, 3, 3) or 9 component arrays."""
    m = rotate_to_body(c_nb, field_n_T)
    # fixed draw order: disturbances, then white noise
    dist = mag_disturbance(spec, t_s, rng)
    noise = processes.white(rng, t_s.size, spec.white_uT * UT)
    if error_free:
        return m
    s = soft_iron_matrix(spec)
    if not np.array_equal(s, np.eye(3)):
        m = m @ s.T
    if any(spec.hard_iron_uT):
        m += np.asarray(spec.hard_iron_uT) * UT
    if dist is not None:
        m += dist
    m += noise
    return m
