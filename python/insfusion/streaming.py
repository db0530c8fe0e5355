"""The streaming navigator for real-time loops: push samples as they come, read the state.

Rates in, as in the dataset files: each IMU sample is the mean rate over the interval ending at
its stamp, turned into increments by the core (push_imu_rates). The model field for the magnetometer is taken
from the geomagnetic model at the current position, refreshed every `field_refresh_s`.

A sample with a non-finite value (a sensor glitch, a NaN the driver passed on) is dropped and
counted by reason in `dropped` (a GNSS fix with a non-finite velocity keeps its position); the
next IMU sample then spans the gap, as after a dropout. Time going backwards is the caller's
error and raises ValueError.

A GNSS fix pushed after the IMU has passed its time (the receiver's latency) is fused at its own
time when it is at most [gnss] delay_s late (docs/algorithm.md §8d; `late_fixes` counts them),
else recorded as stale.
"""
from __future__ import annotations

import datetime as dt
import math

import numpy as np

from . import geomag
from .config import Config
from .dataset import ImuData
from .initial_state import BASE_BLOCKS, hard_iron_prior_T, initial_covariance, quat_from_euler
from .params import InitialState


class Navigator:
    """insfusion.Navigator(config, lat_rad=..., lon_rad=..., height_m=..., euler_rad=..., t0_s=...).

    mag_calibrated: the magnetometer samples to come have their hard and soft iron removed already
    (MagData.calibrated): the hard-iron prior is then [mag] calibrated_bias_sigma_uT."""

    def __init__(self, config: Config | None = None, *, t0_s: float, lat_rad: float, lon_rad: float,
                 height_m: float, euler_rad, vel_ned_m_s=(0.0, 0.0, 0.0), lever_arm_b_m=None,
                 start_time_utc: dt.datetime | None = None, field_refresh_s: float = 10.0,
                 std_position_m: float | None = None, std_velocity_m_s: float | None = None,
                 std_roll_pitch_rad: float | None = None, std_yaw_rad: float | None = None,
                 mag_calibrated: bool = False):
        from . import _core
        from .engine import state_blocks
        self.config = config or Config.preset("paper")
        flt = self.config.filter
        lever = None if lever_arm_b_m is None else np.asarray(lever_arm_b_m, float)
        params = self.config.filter_params(lever)
        P0 = initial_covariance(
            self.config, state_blocks(params), std_position_m or flt.std_position_m, std_velocity_m_s or flt.std_velocity_m_s,
            std_roll_pitch_rad or math.radians(flt.std_roll_pitch_deg), std_yaw_rad or math.radians(flt.std_yaw_deg),
            hard_iron_sigma_T=hard_iron_prior_T(self.config, mag_calibrated))
        init = InitialState(lat_rad=lat_rad, lon_rad=lon_rad, height_m=height_m,
                            vel_n_m_s=np.asarray(vel_ned_m_s, float), q_nb=quat_from_euler(np.asarray(euler_rad, float)),
                            P0=P0)
        self._core = _core.Navigator(params, init, float(t0_s), gnss_delay_s=self.config.gnss.delay_s)
        self._push_imu_rates, self._push_mag = self._core.push_imu_rates, self._core.push_mag
        self._start_time_utc = start_time_utc or dt.datetime.now(dt.timezone.utc)
        self._field_refresh_s = field_refresh_s
        self._field_t_s = -math.inf
        self._field_n_T = np.zeros(3)
        self.dropped: dict[str, int] = {}

    def _refused(self, reason: str, args: tuple) -> None:
        """After the core refused args with a ValueError (it changes nothing then): a sample with
        a non-finite number is dropped and counted under reason; any other refusal is raised."""
        if all(np.all(np.isfinite(np.asarray(a, float))) for a in args if a is not None):
            raise
        self._count(reason)

    def _count(self, reason: str) -> None:
        self.dropped[reason] = self.dropped.get(reason, 0) + 1

    def push_imu(self, t_s: float, gyro_rad_s, accel_m_s2, var_att_rad2: float = 0.0,
                 var_vel_m2_s2: float = 0.0) -> None:
        """Mean rates over (previous t, t_s]; the optional variances per axis are what this interval's
        increments may be off by beyond the noise model (docs/algorithm.md §8, e.g. a clipped sample)."""
        try:   # the hot path: one call into the core, nothing else (README, Speed)
            self._push_imu_rates(t_s, gyro_rad_s, accel_m_s2, var_att_rad2, var_vel_m2_s2)
        except ValueError:
            self._refused("imu: a non-finite time, rate or variance", (t_s, gyro_rad_s, accel_m_s2, var_att_rad2,
                                                                       var_vel_m2_s2))

    def push_gnss(self, t_s: float, lat_rad: float, lon_rad: float, height_m: float, vel_ned_m_s=None,
                  std_ned_m=None, std_vel_m_s: float | None = None) -> None:
        spec = self.config.gnss
        std = np.asarray(std_ned_m if std_ned_m is not None else (spec.std_n_m, spec.std_n_m, spec.std_d_m), float)
        vel = None if vel_ned_m_s is None else np.asarray(vel_ned_m_s, float)
        if vel is not None and np.all(np.isnan(vel)):
            vel = None   # all-NaN: the receiver gave no velocity
        std_vel = None if vel is None else np.full(3, std_vel_m_s or spec.velocity_rms_m_s)
        if vel is not None and not (np.all(np.isfinite(vel)) and np.all(np.isfinite(std_vel))):
            self._count("gnss: a non-finite velocity or velocity 1-sigma (the position used)")
            vel = std_vel = None
        args = (t_s, lat_rad, lon_rad, height_m, std, vel, std_vel)
        try:
            self._core.push_gnss(*args)
        except ValueError:
            self._refused("gnss: a non-finite time, position or position 1-sigma", args)

    def push_mag(self, t_s: float, field_b_T, model_n_T=None) -> None:
        if not math.isfinite(t_s):
            self._count("magnetometer: a non-finite time, field or model field")
            return
        if model_n_T is None:
            if t_s - self._field_t_s >= self._field_refresh_s:
                years = geomag.decimal_year(self._start_time_utc) + t_s / (365.25 * 86400.0)
                self._field_n_T = np.asarray(geomag.field_ned_T(self.lat_rad, self.lon_rad, self.height_m, years),
                                             float).reshape(3)
                self._field_t_s = t_s
            model_n_T = self._field_n_T
        try:
            self._push_mag(t_s, field_b_T, model_n_T)
        except ValueError:
            self._refused("magnetometer: a non-finite time, field or model field", (t_s, field_b_T, model_n_T))

    def __getattr__(self, name):
        # time_s, lat_rad, lon_rad, height_m, vel_n_m_s, q_nb, euler_rad, biases, covariance, ...
        return getattr(self._core, name)


def free_inertial(imu: ImuData, lat_rad, lon_rad, height_m, vel_ned_m_s, q_nb) -> np.ndarray:
    from . import _core
    from .increments import imu_increments
    init = InitialState(lat_rad=lat_rad, lon_rad=lon_rad, height_m=height_m, vel_n_m_s=np.asarray(vel_ned_m_s, float),
                        q_nb=np.asarray(q_nb, float), P0=np.eye(BASE_BLOCKS["size"]))
    return _core.free_inertial(init, imu_increments(imu))
