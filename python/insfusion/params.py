"""The numbers both engines take: filter parameters and the initial state (docs/algorithm.md §9).

Everything is SI and radians; conversion from the user's units happens in `config.py`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Columns of the arrays handed to the engines (docs/algorithm.md §9).
IMU_COLUMNS = ("t_s", "dtheta_x_rad", "dtheta_y_rad", "dtheta_z_rad",
               "dvel_x_m_s", "dvel_y_m_s", "dvel_z_m_s")
GNSS_COLUMNS = ("t_s", "lat_rad", "lon_rad", "height_m", "vel_n_m_s", "vel_e_m_s", "vel_d_m_s",
                "std_n_m", "std_e_m", "std_d_m", "std_vel_n_m_s", "std_vel_e_m_s", "std_vel_d_m_s")
MAG_COLUMNS = ("t_s", "mag_x_T", "mag_y_T", "mag_z_T", "field_n_T", "field_e_T", "field_d_T")

# Measurements each engine holds ahead of the IMU (docs/algorithm.md §8; navigator.hpp kQueueCapacity).
QUEUE_CAPACITY = 64

# Columns of the per-update records both engines return (docs/algorithm.md §8).
INNOVATION_COLUMNS = ("t_s", "kind", "status", "z0", "z1", "z2", "s0", "s1", "s2", "nis")
KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG, KIND_MAG_HEADING, KIND_MAG_MAGNITUDE = 0, 1, 2, 3, 4
STATUS_USED, STATUS_GATED, STATUS_STALE = 1, 0, -1
STATUS_GATED_MAGNITUDE, STATUS_GATED_DIP = 2, 3     # magnetometer checks (docs/algorithm.md §5a)
STATUS_RESET = 4                                    # GNSS block reset after a run of rejections (§8a)

# Magnetometer fusion modes (docs/algorithm.md §5a)
MAG_FUSION_VECTOR, MAG_FUSION_HEADING, MAG_FUSION_AUTO = 0, 1, 2

# Columns of the navigation output, one row per IMU epoch.
NAV_COLUMNS = ("t_s", "lat_rad", "lon_rad", "height_m", "vel_n_m_s", "vel_e_m_s", "vel_d_m_s",
               "roll_rad", "pitch_rad", "yaw_rad")


@dataclass
class FilterParams:
    imu_rate_hz: float = 100.0
    gyro_white_rad_s: float = 0.0          # per-sample 1-sigma at imu_rate_hz
    accel_white_m_s2: float = 0.0          # per-sample 1-sigma at imu_rate_hz
    gyro_markov_sigma_rad_s: float = 0.0
    gyro_markov_time_s: float = 3600.0
    accel_markov_sigma_m_s2: float = 0.0
    accel_markov_time_s: float = 3600.0
    mag_white_T: float = 0.4e-6
    mag_gate_fraction: float = 0.10
    gnss_pos_nis_gate: float = 0.0         # chi-square threshold, 0 = off
    gnss_vel_nis_gate: float = 0.0         # chi-square threshold, 0 = off
    mag_nis_gate: float = 0.0              # chi-square threshold, 0 = off
    gnss_reset_after_s: float = 0.0        # reset to the fix after this long of rejections, 0 = never (§8a)
    lever_arm_b_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    second_order_phi: bool = False
    covariance_interval_s: float = 0.0     # P propagated and magnetometer means fused once per interval, 0 = every step (§8c)
    time_tolerance_s: float = 1e-6
    use_mag: bool = True
    # State layout (docs/algorithm.md §0.1): the optional blocks
    mag_bias_states: bool = False
    field_error_states: bool = False
    scale_factor_states: bool = False
    # Gauss-Markov models of the optional blocks (§4)
    mag_bias_sigma_T: float = 10e-6
    mag_bias_time_s: float = 1e7
    field_error_sigma_T: np.ndarray = field(default_factory=lambda: np.array([137e-9, 89e-9, 141e-9]))
    field_error_time_s: float = 3e4
    gyro_scale_sigma: float = 0.0
    accel_scale_sigma: float = 0.0
    scale_time_s: float = 3600.0
    # Magnetometer fusion (§5a)
    mag_fusion: int = MAG_FUSION_VECTOR
    mag_dip_gate_rad: float = 0.0          # 0 = off
    mag_heading_nis_gate: float = 0.0      # chi-square threshold (1 dof), 0 = off
    mag_auto_window_s: float = 10.0
    mag_learned_fraction: float = 0.1     # horizontal hard-iron 1-sigma / horizontal field below which it is learned
    # §5b: the magnetometer's H at an anchored attitude while the vehicle stands still (speed and
    # compensated body rate at most these), until the estimate turns this far from it (0 = off)
    mag_anchor_turn_rad: float = 0.0
    mag_anchor_still_rate_rad_s: float = 0.035
    mag_anchor_still_speed_m_s: float = 0.5


@dataclass
class InitialState:
    lat_rad: float
    lon_rad: float
    height_m: float
    vel_n_m_s: np.ndarray                  # (3,) NED
    q_nb: np.ndarray                       # (4,) scalar first, body FRD -> NED
    P0: np.ndarray                         # (n, n) for the layout of the FilterParams (§0.1)
    gyro_bias_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_bias_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    # initial estimates of the optional blocks (ignored when the layout has no such block)
    mag_bias_T: np.ndarray = field(default_factory=lambda: np.zeros(3))        # body FRD
    field_error_T: np.ndarray = field(default_factory=lambda: np.zeros(3))     # NED
    gyro_scale: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_scale: np.ndarray = field(default_factory=lambda: np.zeros(3))
