"""The GNSS 1-sigma the filter is given, and the GNSS error it cannot estimate.

The receiver's own 1-sigma where the data have them, else the configuration's specification;
with [filter] gnss_correlated_error = 'inflate', scaled for the Gauss-Markov part of the error
that the filter's states do not model; with 'consider', that part's variance is added to the
reported position covariance instead (engine.run)."""
from __future__ import annotations

import math

import numpy as np

from .config import Config
from .dataset import Dataset

UNKNOWN_VELOCITY_STD_M_S = 1e4   # 1-sigma of a velocity component the receiver does not give


def correlated_inflation(fraction: float, markov_time_s: float, interval_s: float, window_s: float) -> float:
    """Variance factor for fixes whose error is a white part (1 - f) plus a first-order Gauss-Markov
    part f with correlation time T, fused by a filter that treats them as white.

    The mean of the correlated part over a window W holds the variance f s^2 g(W/T) with
    g(x) = 2/x (1 - (1 - e^-x)/x) (n = W/dt fixes, but fewer independent ones), whereas a filter
    that treats every fix as white with variance R credits the mean with R/n. Equating the two:
    R = s^2 ((1 - f) + f n g(W/T)). n g grows with W from n (W << T: the correlated part does not
    average at all) to 2 T/dt (W >> T: the equivalent white noise, the process's PSD at zero
    frequency) and never exceeds it, so W = 1e9 s gives a 1-sigma that is not optimistic for any
    averaging horizon. Depends only on the GNSS specification and the fix interval."""
    if fraction <= 0.0 or window_s <= 0.0:
        return 1.0
    x = window_s / markov_time_s
    n = window_s / interval_s
    if x < 1e-6:
        ng = n
    else:
        ng = n * 2.0 / x * (1.0 - (1.0 - math.exp(-x)) / x)
    return (1.0 - fraction) + fraction * max(ng, 1.0)


def gnss_array(ds: Dataset, config: Config) -> np.ndarray:
    """(M, 13) engine rows; missing 1-sigma take the configuration's GNSS specification.

    The 1-sigma handed to the filter are then scaled by sqrt(correlated_inflation(...)) for
    position (correlated_fraction, markov_time_s) and velocity (velocity_correlated_fraction,
    velocity_markov_time_s) with W = [filter] gnss_correlation_window_s: the 15-state filter has no
    state for the correlated GNSS error, so it must not average it down as if it were white."""
    g = ds.gnss
    if g is None:
        return np.zeros((0, 13))
    spec = config.gnss
    std = np.where(np.isfinite(g.std_ned_m), g.std_ned_m, [spec.std_n_m, spec.std_n_m, spec.std_d_m])
    std_vel = np.where(np.isfinite(g.std_vel_m_s), g.std_vel_m_s, spec.velocity_rms_m_s)
    window = config.filter.gnss_correlation_window_s if config.filter.gnss_correlated_error == "inflate" else 0.0
    steps = np.diff(g.t_s)
    steps = steps[steps > 0]
    interval = float(np.median(steps)) if steps.size else 1.0 / spec.rate_hz
    std = std * math.sqrt(correlated_inflation(spec.correlated_fraction, spec.markov_time_s, interval, window))
    std_vel = std_vel * math.sqrt(correlated_inflation(spec.velocity_correlated_fraction,
                                                       spec.velocity_markov_time_s, interval, window))
    vel = np.where(np.isfinite(g.vel_ned_m_s).all(axis=1, keepdims=True), g.vel_ned_m_s, np.nan)
    std_vel_ned = np.repeat(std_vel[:, None], 3, axis=1)
    # A receiver that gives only the horizontal velocity (NMEA RMC/VTG): the vertical component is
    # unknown, which the update expresses as a zero measurement with a 1-sigma so large that it
    # carries no information.
    horizontal_only = np.isfinite(g.vel_ned_m_s[:, :2]).all(axis=1) & ~np.isfinite(g.vel_ned_m_s[:, 2])
    vel[horizontal_only] = np.column_stack([g.vel_ned_m_s[horizontal_only, :2], np.zeros(horizontal_only.sum())])
    std_vel_ned[horizontal_only, 2] = UNKNOWN_VELOCITY_STD_M_S
    return np.ascontiguousarray(np.column_stack([g.t_s, g.lat_rad, g.lon_rad, g.height_m, vel, std, std_vel_ned]))


def unestimated_gnss_position_variance(config: Config, gnss: np.ndarray) -> np.ndarray:
    """Per-axis NED variance of the Gauss-Markov GNSS position error with
    gnss_correlated_error = 'consider' (else zero): the share correlated_fraction of the fixes'
    variance (their median: the receiver's own 1-sigma where the data give it, else the
    specification's). The 15 states have no state for it, the filter follows it, so it belongs in
    the reported position covariance as a considered, never-estimated error (its variance is
    stationary: the process starts and stays there)."""
    spec = config.gnss
    if config.filter.gnss_correlated_error != "consider" or spec.correlated_fraction <= 0.0 or not len(gnss):
        return np.zeros(3)
    return spec.correlated_fraction * np.median(gnss[:, 7:10] ** 2, axis=0)


def consider_unestimated_errors(out: dict, config: Config, gnss: np.ndarray) -> None:
    """Add the considered GNSS position variance to the engine's reported position covariance."""
    var_ned = unestimated_gnss_position_variance(config, gnss)
    if not np.any(var_ned):
        return
    # axis by axis: numpy's loops over rows of three made this 21 ms over 30 min, 11 ms now
    for i in range(3):
        out["cov_blocks"][:, 0, i, i] += var_ned[i]
        std = out["std"][:, i]
        np.sqrt(std * std + var_ned[i], out=std)
