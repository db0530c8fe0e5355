"""The initial state handed to the engines and its covariance, for any state layout: from the
dataset's [initial] table, or from an alignment on the data (alignment.py) with the position and
velocity from GNSS; and an initial state seeded with the roll and pitch a log carries.

P0 is diagonal: position, velocity and attitude from the dataset or the alignment's own error
budget, every bias, scale-factor and magnetometer block from the configuration (docs/algorithm.md
§0.1); a gyro bias the still window measured better than the specification knows replaces it."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .alignment import Alignment, align
from .config import Config
from .dataset import Dataset, DatasetError
from .dataset import InitialState as DatasetInitialState
from .model_field import mag_fused, model_field_at
from .params import InitialState
from .reference.rotation import dcm_from_euler, dcm_from_quat, euler_from_dcm, quat_from_dcm

# The 15-state layout's blocks (docs/algorithm.md §0), for what is decided before a layout is chosen.
BASE_BLOCKS = {"size": 15, "pos": 0, "vel": 3, "att": 6, "gyro_bias": 9, "accel_bias": 12}


def quat_from_euler(euler_rad: np.ndarray) -> np.ndarray:
    return quat_from_dcm(dcm_from_euler(*euler_rad))


def hard_iron_prior_T(config: Config, calibrated: bool = False, calibration_sigma_T=None) -> np.ndarray:
    """The hard-iron block's prior 1-sigma (3,): [mag] bias_sigma_uT for raw samples; for calibrated
    ones (MagData.calibrated) calibrated_bias_sigma_uT, or what the calibration left uncertain when
    it says (calibration_sigma_T, MagData.hard_iron_sigma_T: an axis the motion did not observe),
    never more than the raw prior."""
    raw = config.mag.bias_sigma_uT * 1e-6
    if not calibrated:
        return np.full(3, raw)
    sigma = np.full(3, config.mag.calibrated_bias_sigma_uT * 1e-6)
    if calibration_sigma_T is not None:
        sigma = np.maximum(sigma, np.asarray(calibration_sigma_T, float))
    return np.minimum(sigma, raw)


def dataset_hard_iron_prior_T(config: Config, ds: Dataset) -> np.ndarray:
    """hard_iron_prior_T for a dataset's magnetometer samples, as they say they are."""
    mag = ds.mag
    return hard_iron_prior_T(config, mag is not None and mag.calibrated, None if mag is None else mag.hard_iron_sigma_T)


def block_sigmas(config: Config, hard_iron_sigma_T=None) -> dict[str, np.ndarray]:
    """The prior 1-sigma (3,) of every bias, scale-factor and magnetometer block, SI (§0.1): IMU
    biases constant part plus Gauss-Markov part; the hard iron hard_iron_sigma_T (hard_iron_prior_T;
    None: the raw samples' prior); the others their Gauss-Markov 1-sigma. A block with no specified
    uncertainty still gets a tiny one, so that P0 stays positive definite."""
    imu, mag = config.imu, config.mag
    sigmas = {
        "gyro_bias": math.radians(math.hypot(imu.gyro_bias_deg_s, imu.gyro_markov_sigma_deg_s)),
        "accel_bias": math.hypot(imu.accel_bias_m_s2, imu.accel_markov_sigma_m_s2),
        "mag_bias": hard_iron_prior_T(config) if hard_iron_sigma_T is None else hard_iron_sigma_T,
        "field_error": np.asarray(mag.field_error_sigma_nT, float) * 1e-9,
        "gyro_scale": imu.gyro_scale_ppm * 1e-6,
        "accel_scale": imu.accel_scale_ppm * 1e-6,
    }
    return {name: np.maximum(np.broadcast_to(np.asarray(s, float), 3), 1e-12) for name, s in sigmas.items()}


def initial_covariance(config: Config, blocks: dict[str, int], std_pos_m: float, std_vel_m_s: float,
                       std_rp_rad: float, std_yaw_rad: float, hard_iron_sigma_T=None) -> np.ndarray:
    """Diagonal P0 for the layout `blocks` ({"size": n, block name: offset}, engine.state_blocks);
    hard_iron_sigma_T as for block_sigmas."""
    sig = np.zeros(blocks["size"])
    sig[blocks["pos"]:blocks["pos"] + 3] = std_pos_m
    sig[blocks["vel"]:blocks["vel"] + 3] = std_vel_m_s
    sig[blocks["att"]:blocks["att"] + 3] = [std_rp_rad, std_rp_rad, std_yaw_rad]
    for name, s in block_sigmas(config, hard_iron_sigma_T).items():
        if name in blocks:
            sig[blocks[name]:blocks[name] + 3] = s
    return np.diag(np.square(sig))


def initial_state(ds: Dataset, config: Config, blocks: dict[str, int]) -> tuple[InitialState, str]:
    """The initial state and its covariance for the layout `blocks`, and how it was found: the
    dataset's [initial] table, or an alignment on the data."""
    flt = config.filter
    if ds.initial is not None:
        i = ds.initial
        pick = lambda given, default: default if given is None else given  # noqa: E731
        P0 = initial_covariance(config, blocks, pick(i.std_position_m, flt.std_position_m),
                                pick(i.std_velocity_m_s, flt.std_velocity_m_s),
                                pick(i.std_roll_pitch_rad, math.radians(flt.std_roll_pitch_deg)),
                                pick(i.std_yaw_rad, math.radians(flt.std_yaw_deg)),
                                dataset_hard_iron_prior_T(config, ds))
        init = InitialState(lat_rad=i.lat_rad, lon_rad=i.lon_rad, height_m=i.height_m,
                            vel_n_m_s=np.asarray(i.vel_ned_m_s, float), q_nb=quat_from_euler(i.euler_rad), P0=P0)
        return init, "initial state from the dataset"
    if ds.gnss is None or ds.gnss.t_s.size == 0:
        raise DatasetError(f"{ds.source}: no initial state and no GNSS fix to start from: "
                           "give [initial] in dataset.toml")
    g = ds.gnss
    t0 = ds.imu.t_s[0]
    k = int(np.argmin(np.abs(g.t_s - t0)))
    field_n = model_field_at(ds, np.array([t0]))[0] if mag_fused(ds, config) else None
    alignment = align(ds, config, field_n, min_still_s=1.0)
    vel, std_vel, vel_how = _initial_velocity(ds, config, alignment, k)
    std_pos = float(np.nanmax(np.r_[g.std_ned_m[k], config.gnss.std_d_m]))
    P0 = initial_covariance(config, blocks, std_pos, std_vel, alignment.std_roll_pitch_rad, alignment.std_yaw_rad,
                            dataset_hard_iron_prior_T(config, ds))
    bias = np.zeros(3)
    if alignment.gyro_bias_rad_s is not None and alignment.std_gyro_bias_rad_s is not None:
        prior = math.radians(math.hypot(config.imu.gyro_bias_deg_s, config.imu.gyro_markov_sigma_deg_s))
        if alignment.std_gyro_bias_rad_s < prior:
            # the still window measured the bias better than the specification knows it
            bias = np.asarray(alignment.gyro_bias_rad_s, float)
            for i in range(blocks["gyro_bias"], blocks["gyro_bias"] + 3):
                P0[i, i] = max(alignment.std_gyro_bias_rad_s, 1e-9) ** 2 + math.radians(
                    config.imu.gyro_markov_sigma_deg_s) ** 2
    init = InitialState(lat_rad=float(g.lat_rad[k]), lon_rad=float(g.lon_rad[k]), height_m=float(g.height_m[k]),
                        vel_n_m_s=vel, q_nb=quat_from_euler(alignment.euler_rad), P0=P0, gyro_bias_rad_s=bias)
    how = "; ".join(alignment.notes + [alignment.method, vel_how,
                                   f"position from the GNSS fix at t = {g.t_s[k]:.3f} s (1-sigma {std_pos:.2f} m)"])
    if np.any(bias):
        how += "; gyro bias seeded from the still window"
    return init, how


def _initial_velocity(ds: Dataset, config: Config, alignment: Alignment, k: int) -> tuple[np.ndarray, float, str]:
    """Velocity at the first IMU sample and its 1-sigma: zero when the alignment found the vehicle
    still there, else the GNSS velocity, else the displacement between the fixes around it."""
    flt, g = config.filter, ds.gnss
    if alignment.std_vel_m_s is not None:
        return np.zeros(3), alignment.std_vel_m_s, (f"velocity zero (still at the start, 1-sigma "
                                                    f"{alignment.std_vel_m_s:g} m/s)")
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


def with_roll_pitch_from_log(ds: Dataset, config: Config, std_roll_pitch_deg: float | None = None) -> Dataset:
    """A copy of ds whose initial state takes roll and pitch from the log's own orientation
    (Dataset.orientation, e.g. ROS sensor_msgs/Imu) at the first IMU sample, and everything else
    (heading, position, velocity, their 1-sigma) from `align`; says so in the notes.

    Refused for a peer estimator's attitude (PX4's EKF2 vehicle_attitude is the yardstick)."""
    o = ds.orientation
    if o is None or o.t_s.size == 0:
        raise DatasetError(f"{ds.source}: roll/pitch from the log asked, but the log carries no orientation")
    if "peer" in o.source or "vehicle_attitude" in o.source:
        raise DatasetError(f"{ds.source}: {o.source} is another estimator's solution kept for comparison; "
                           "it is never used to align (align from the IMU instead)")
    t0 = float(ds.imu.t_s[0])
    k = int(np.argmin(np.abs(o.t_s - t0)))
    if abs(o.t_s[k] - t0) > 1.0:
        raise DatasetError(f"{ds.source}: the log's orientation starts at t = {o.t_s[0]:.2f} s, "
                           f"more than 1 s from the first IMU sample")
    rp = o.euler_rad()[k, :2]
    init, how = initial_state(ds, config, BASE_BLOCKS)
    yaw = euler_from_dcm(dcm_from_quat(init.q_nb))[2]
    std_yaw = math.sqrt(init.P0[BASE_BLOCKS["att"] + 2, BASE_BLOCKS["att"] + 2])
    if std_roll_pitch_deg is None:
        std_rp = (float(np.nanmax(o.std_rad[k, :2])) if o.std_rad is not None
                  and np.isfinite(o.std_rad[k, :2]).any() else math.radians(1.0))
    else:
        std_rp = math.radians(std_roll_pitch_deg)
    new = dataclasses.replace(ds, notes=list(ds.notes))
    new.initial = DatasetInitialState(lat_rad=init.lat_rad, lon_rad=init.lon_rad, height_m=init.height_m,
                               vel_ned_m_s=np.array(init.vel_n_m_s, float), euler_rad=np.array([rp[0], rp[1], yaw]),
                               std_position_m=math.sqrt(init.P0[0, 0]), std_velocity_m_s=math.sqrt(init.P0[3, 3]),
                               std_roll_pitch_rad=std_rp, std_yaw_rad=std_yaw)
    new.notes.append(f"initial roll/pitch SEEDED from the log's orientation ({o.source}) at t = {o.t_s[k]:.3f} s: "
                     f"{math.degrees(rp[0]):.2f}, {math.degrees(rp[1]):.2f} deg (1-sigma {math.degrees(std_rp):.2f} "
                     f"deg), as asked; heading, position and velocity from the alignment: {how}")
    return new
