"""From a Dataset and a Config to the engines' arrays, and back to a Solution.

`prepare` does everything at the edge (rates to increments, default GNSS sigmas, the model
magnetic field along the route, the initial state and its covariance); `run` hands the result
to the C++ core or the NumPy reference (same inputs, same outputs: docs/algorithm.md §9).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .alignment import static_alignment
from .config import Config
from .dataset import Dataset, DatasetError
from .imu_noise import with_measured_noise
from .increment_variance import increment_variance
from .params import KIND_MAG, STATUS_GATED, STATUS_STALE, STATUS_USED, FilterParams, InitialState
from .reference.rotation import dcm_from_euler, quat_from_dcm
from .solution import Solution

ENGINES = ("cpp", "reference")
UNKNOWN_VELOCITY_STD_M_S = 1e4   # 1-sigma of a velocity component the receiver does not give


@dataclass
class EngineInputs:
    params: FilterParams
    init: InitialState
    imu: np.ndarray     # (N, 7) increments
    gnss: np.ndarray    # (M, 13)
    mag: np.ndarray     # (K, 7)
    notes: list[str] = field(default_factory=list)
    imu_increment_var: np.ndarray | None = None   # (N, 2), None: zeros


def _check_array(source: str, name: str, a: np.ndarray, shape_tail: tuple[int, ...]) -> None:
    if not isinstance(a, np.ndarray) or a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        got = getattr(a, "shape", type(a).__name__)
        expected = f"an array of shape (n, {', '.join(map(str, shape_tail))})" if shape_tail else "a 1-D array"
        raise DatasetError(f"{source}: {name}: expected {expected}, got {got}")


def check_dataset(ds: Dataset) -> None:
    """Shapes, finiteness and time order of a Dataset built in memory (readers check their files)."""
    src = ds.source
    imu = ds.imu
    _check_array(src, "imu.t_s", imu.t_s, ())
    n = imu.t_s.shape[0]
    for name, a in (("imu.gyro_rad_s", imu.gyro_rad_s), ("imu.accel_m_s2", imu.accel_m_s2)):
        _check_array(src, name, a, (3,))
        if a.shape[0] != n:
            raise DatasetError(f"{src}: {name}: has {a.shape[0]} rows, imu.t_s has {n}")
    if n < 2:
        raise DatasetError(f"{src}: imu: expected at least 2 samples, got {n}")
    for name, a in (("imu.t_s", imu.t_s), ("imu.gyro_rad_s", imu.gyro_rad_s), ("imu.accel_m_s2", imu.accel_m_s2)):
        bad = np.flatnonzero(~np.isfinite(np.asarray(a, dtype=float)).reshape(n, -1).all(axis=1))
        if bad.size:
            raise DatasetError(f"{src}: {name}: sample {bad[0]} is not finite")
    for name, flags in (("imu.gyro_clipped", imu.gyro_clipped), ("imu.accel_clipped", imu.accel_clipped)):
        if flags is not None and (np.shape(flags) != (n, 3) or np.asarray(flags).dtype != bool):
            raise DatasetError(f"{src}: {name}: expected a bool array of shape ({n}, 3) or None, got "
                               f"{np.asarray(flags).dtype} {np.shape(flags)}")
    steps = np.diff(imu.t_s)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DatasetError(f"{src}: imu.t_s: sample {i} (t = {imu.t_s[i]!r}) does not come after sample {i - 1}")
    if ds.gnss is not None:
        g = ds.gnss
        m = g.t_s.shape[0]
        for name, a in (("gnss.lat_rad", g.lat_rad), ("gnss.lon_rad", g.lon_rad), ("gnss.height_m", g.height_m),
                        ("gnss.t_s", g.t_s)):
            _check_array(src, name, a, ())
            if a.shape[0] != m or not np.all(np.isfinite(a)):
                raise DatasetError(f"{src}: {name}: expected {m} finite values")
        if np.any(np.diff(g.t_s) < 0):
            raise DatasetError(f"{src}: gnss.t_s: time goes backwards")
    if ds.mag is not None:
        _check_array(src, "mag.field_b_T", ds.mag.field_b_T, (3,))
        if ds.mag.field_b_T.shape[0] != ds.mag.t_s.shape[0] or not np.all(np.isfinite(ds.mag.field_b_T)):
            raise DatasetError(f"{src}: mag: expected finite field rows, one per time")
        if np.any(np.diff(ds.mag.t_s) < 0):
            raise DatasetError(f"{src}: mag.t_s: time goes backwards")


def rates_to_increments(t_s: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Sample k is the mean over (t_{k-1}, t_k]: increment = rate * dt; row 0 has none."""
    inc = np.zeros_like(rate)
    inc[1:] = rate[1:] * np.diff(t_s)[:, None]
    return inc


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


def _route(ds: Dataset, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Approximate position at times t_s for the model field: GNSS fixes interpolated, else the start."""
    if ds.gnss is not None and ds.gnss.t_s.size:
        g = ds.gnss
        return (np.interp(t_s, g.t_s, g.lat_rad), np.interp(t_s, g.t_s, g.lon_rad),
                np.interp(t_s, g.t_s, g.height_m))
    if ds.initial is not None:
        one = np.ones_like(t_s)
        return ds.initial.lat_rad * one, ds.initial.lon_rad * one, ds.initial.height_m * one
    raise DatasetError(f"{ds.source}: the magnetometer needs a position for the model field: "
                       "give GNSS fixes or an [initial] position")


def model_field_at(ds: Dataset, t_s: np.ndarray, step_s: float = 10.0) -> np.ndarray:
    """Model field (K, 3) NED tesla at times t_s along the route, evaluated every step_s and
    interpolated (the field changes by well under 1 nT over the distance covered in step_s)."""
    from . import geomag
    if t_s.size == 0:
        return np.zeros((0, 3))
    knots = np.arange(t_s[0], t_s[-1] + step_s, step_s)
    lat, lon, h = _route(ds, knots)
    years = geomag.decimal_year(ds.start_time_utc) + knots / (365.25 * 86400.0)
    field_knots = np.atleast_2d(geomag.field_ned_T(lat, lon, h, years))
    return np.column_stack([np.interp(t_s, knots, field_knots[:, i]) for i in range(3)])


def mag_array(ds: Dataset, config: Config) -> np.ndarray:
    if ds.mag is None or not config.filter.use_mag:
        return np.zeros((0, 7))
    return np.ascontiguousarray(np.column_stack([ds.mag.t_s, ds.mag.field_b_T, model_field_at(ds, ds.mag.t_s)]))


def quat_from_euler(euler_rad: np.ndarray) -> np.ndarray:
    return quat_from_dcm(dcm_from_euler(*euler_rad))


def initial_covariance(config: Config, std_pos_m: float, std_vel_m_s: float, std_rp_rad: float,
                       std_yaw_rad: float) -> np.ndarray:
    """Diagonal P0; bias variances from the specification: constant part plus Gauss-Markov part."""
    imu = config.imu
    gyro = math.radians(math.hypot(imu.gyro_bias_deg_s, imu.gyro_markov_sigma_deg_s))
    accel = math.hypot(imu.accel_bias_m_s2, imu.accel_markov_sigma_m_s2)
    # A bias with no specified uncertainty still gets a tiny variance so that P0 stays positive definite.
    gyro, accel = max(gyro, 1e-9), max(accel, 1e-9)
    sig = [std_pos_m] * 3 + [std_vel_m_s] * 3 + [std_rp_rad, std_rp_rad, std_yaw_rad] + [gyro] * 3 + [accel] * 3
    return np.diag(np.square(sig))


def initial_state(ds: Dataset, config: Config) -> tuple[InitialState, str]:
    flt = config.filter
    if ds.initial is not None:
        i = ds.initial
        pick = lambda given, default: default if given is None else given  # noqa: E731
        P0 = initial_covariance(config, pick(i.std_position_m, flt.std_position_m),
                                pick(i.std_velocity_m_s, flt.std_velocity_m_s),
                                pick(i.std_roll_pitch_rad, math.radians(flt.std_roll_pitch_deg)),
                                pick(i.std_yaw_rad, math.radians(flt.std_yaw_deg)))
        init = InitialState(lat_rad=i.lat_rad, lon_rad=i.lon_rad, height_m=i.height_m,
                            vel_n_m_s=np.asarray(i.vel_ned_m_s, float), q_nb=quat_from_euler(i.euler_rad), P0=P0)
        return init, "initial state from the dataset"
    if ds.gnss is None or ds.gnss.t_s.size == 0:
        raise DatasetError(f"{ds.source}: no initial state and no GNSS fix to start from: "
                           "give [initial] in dataset.toml")
    g = ds.gnss
    t0 = ds.imu.t_s[0]
    k = int(np.argmin(np.abs(g.t_s - t0)))
    field_n = model_field_at(ds, np.array([t0]))[0] if ds.mag is not None and flt.use_mag else None
    align = static_alignment(ds, config, field_n)
    vel, std_vel, vel_how = _initial_velocity(ds, config, align, k)
    std_pos = float(np.nanmax(np.r_[g.std_ned_m[k], config.gnss.std_d_m]))
    P0 = initial_covariance(config, std_pos, std_vel, align.std_roll_pitch_rad, align.std_yaw_rad)
    bias = np.zeros(3)
    if align.gyro_bias_rad_s is not None and align.std_gyro_bias_rad_s is not None:
        prior = math.radians(math.hypot(config.imu.gyro_bias_deg_s, config.imu.gyro_markov_sigma_deg_s))
        if align.std_gyro_bias_rad_s < prior:
            # the still window measured the bias better than the specification knows it
            bias = np.asarray(align.gyro_bias_rad_s, float)
            for i in (9, 10, 11):
                P0[i, i] = max(align.std_gyro_bias_rad_s, 1e-9) ** 2 + math.radians(
                    config.imu.gyro_markov_sigma_deg_s) ** 2
    init = InitialState(lat_rad=float(g.lat_rad[k]), lon_rad=float(g.lon_rad[k]), height_m=float(g.height_m[k]),
                        vel_n_m_s=vel, q_nb=quat_from_euler(align.euler_rad), P0=P0, gyro_bias_rad_s=bias)
    how = "; ".join(align.notes + [align.method, vel_how,
                                   f"position from the GNSS fix at t = {g.t_s[k]:.3f} s (1-sigma {std_pos:.2f} m)"])
    if np.any(bias):
        how += "; gyro bias seeded from the still window"
    return init, how


def _initial_velocity(ds: Dataset, config: Config, align, k: int) -> tuple[np.ndarray, float, str]:
    """Velocity at the first IMU sample and its 1-sigma: zero when the alignment found the vehicle
    still there, else the GNSS velocity, else the displacement between the fixes around it."""
    flt, g = config.filter, ds.gnss
    if align.std_vel_m_s is not None:
        return np.zeros(3), align.std_vel_m_s, f"velocity zero (still at the start, 1-sigma {align.std_vel_m_s:g} m/s)"
    if np.all(np.isfinite(g.vel_ned_m_s[k])):
        s = g.std_vel_m_s[k] if np.isfinite(g.std_vel_m_s[k]) else config.gnss.velocity_rms_m_s
        return np.array(g.vel_ned_m_s[k], float), max(float(s), 0.05), f"velocity from the GNSS fix at t = {g.t_s[k]:.3f} s"
    if g.t_s.size >= 2:
        a = max(min(k, g.t_s.size - 2), 0)
        later = np.flatnonzero(g.t_s >= g.t_s[a] + 2.0)   # a baseline of 2 s or more
        b = int(later[0]) if later.size else a + 1
        dt_ = float(g.t_s[b] - g.t_s[a])
        if 0 < dt_ <= 5.0:
            from .reference.earth import radii
            M, N = radii(float(g.lat_rad[a]))
            v = np.array([(g.lat_rad[b] - g.lat_rad[a]) * (M + g.height_m[a]),
                          (g.lon_rad[b] - g.lon_rad[a]) * (N + g.height_m[a]) * math.cos(g.lat_rad[a]),
                          -(g.height_m[b] - g.height_m[a])]) / dt_
            sp = g.std_ned_m[[a, b]]
            sp = float(np.nanmax(sp)) if np.isfinite(sp).any() else config.gnss.std_n_m
            std = max(math.sqrt(2.0) * sp / dt_, flt.std_velocity_m_s)
            v[2] = 0.0   # the height difference is too noisy over one interval
            return v, std, (f"velocity from the displacement between the fixes at t = {g.t_s[a]:.2f} and "
                            f"{g.t_s[b]:.2f} s (1-sigma {std:.2f} m/s; no GNSS velocity)")
    return np.zeros(3), max(flt.std_velocity_m_s, config.gnss.velocity_rms_m_s), "velocity zero (unknown)"


def prepare(ds: Dataset, config: Config) -> EngineInputs:
    check_dataset(ds)
    imu = ds.imu
    config, noise_notes = with_measured_noise(config, imu)
    inc = np.ascontiguousarray(np.column_stack([imu.t_s, rates_to_increments(imu.t_s, imu.gyro_rad_s),
                                                rates_to_increments(imu.t_s, imu.accel_m_s2)]))
    init, how = initial_state(ds, config)
    params = config.filter_params(ds.lever_arm_b_m)
    notes = [how] + noise_notes
    rate_hz = 1.0 / float(np.median(np.diff(imu.t_s)))
    if abs(rate_hz / config.imu.rate_hz - 1.0) > 0.1:
        notes.append(f"IMU data at {rate_hz:.1f} Hz but [imu] rate_hz = {config.imu.rate_hz:g}: the white-noise "
                     f"sigmas are per sample at {config.imu.rate_hz:g} Hz (density sigma^2 / rate_hz); set rate_hz "
                     "to the rate at which they were specified")
    extra = increment_variance(imu, config)
    extra_note = extra.note()
    if extra_note:
        notes.append(extra_note)
    return EngineInputs(params=params, init=init, imu=inc, gnss=gnss_array(ds, config), mag=mag_array(ds, config),
                        notes=notes, imu_increment_var=extra.var if np.any(extra.var) else None)


def run_engine(inputs: EngineInputs, engine: str = "cpp") -> dict:
    if engine == "cpp":
        from . import _core
        return _core.run_batch(inputs.params, inputs.init, inputs.imu, inputs.gnss, inputs.mag,
                               inputs.imu_increment_var)
    if engine == "reference":
        from .reference.navigator import run_batch
        return run_batch(inputs.params, inputs.init, inputs.imu, inputs.gnss, inputs.mag, inputs.imu_increment_var)
    raise ValueError(f"unknown engine '{engine}'; expected one of {', '.join(ENGINES)}")


def summarize_updates(innovations: np.ndarray) -> list[str]:
    names = {0: "GNSS position", 1: "GNSS velocity"}
    lines = []
    for kind, name in names.items():
        rows = innovations[innovations[:, 1] == kind]
        if not rows.size:
            continue
        used = int(np.sum(rows[:, 2] == STATUS_USED))
        gated = int(np.sum(rows[:, 2] == STATUS_GATED))
        stale = int(np.sum(rows[:, 2] == STATUS_STALE))
        line = f"{name}: {rows.shape[0]} updates, {used} used, {gated} rejected by the NIS gate"
        if stale:
            line += f", {stale} before the first IMU sample"
        lines.append(line)
    return lines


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
    out["cov_blocks"][:, 0] += np.diag(var_ned)
    out["std"][:, 0:3] = np.sqrt(out["std"][:, 0:3] ** 2 + var_ned)


def magnetometer_gate_counts(mag: np.ndarray, innovations: np.ndarray, gate_fraction: float) -> str | None:
    """Which gate rejected the magnetometer samples: magnitude (recomputed here) or NIS."""
    rows = innovations[innovations[:, 1] == KIND_MAG]
    if not rows.size:
        return None
    ratio = np.linalg.norm(mag[:, 1:4], axis=1) / np.linalg.norm(mag[:, 4:7], axis=1)
    off_size = int(np.sum(np.abs(ratio - 1.0) > gate_fraction))
    gated = int(np.sum(rows[:, 2] == STATUS_GATED))
    return (f"magnetometer: {rows.shape[0]} samples, {int(np.sum(rows[:, 2] == STATUS_USED))} used, "
            f"{off_size} outside the +-{gate_fraction:.0%} magnitude gate (|m|/|model| from "
            f"{ratio.min():.2f} to {ratio.max():.2f}), {gated - off_size} rejected by the NIS gate")


def run(ds: Dataset, config: Config | None = None, engine: str = "cpp") -> Solution:
    """Run the navigator on a dataset; returns the Solution (states, 1-sigma, biases, innovations)."""
    config = config or Config.preset("paper")
    inputs = prepare(ds, config)
    out = run_engine(inputs, engine)
    consider_unestimated_errors(out, config, inputs.gnss)
    notes = list(ds.notes) + inputs.notes + summarize_updates(out["innovations"])
    mag_line = magnetometer_gate_counts(inputs.mag, out["innovations"], config.filter.mag_gate_fraction)
    if mag_line:
        notes.append(mag_line)
    considered = unestimated_gnss_position_variance(config, inputs.gnss)
    if np.any(considered):
        notes.append(f"GNSS: the Gauss-Markov part of its error ({np.sqrt(considered[0]):.2f} m N/E, "
                     f"{np.sqrt(considered[2]):.2f} m D, 1-sigma) cannot be estimated by the filter and "
                     "is included in the reported position 1-sigma")
    if ds.mag is not None and not config.filter.use_mag:
        notes.append("magnetometer present but not used (filter.use_mag = false)")
    if ds.mag is None:
        notes.append("no magnetometer data: heading is observable only through GNSS in motion")
    return Solution.from_engine(out, notes=notes, engine=engine)
