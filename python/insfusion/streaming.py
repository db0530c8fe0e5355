"""The streaming navigator for real-time loops: push samples as they come, read the state.

Rates in, as in the dataset files: each IMU sample is the mean rate over the interval ending at
its stamp, turned into increments by the core. The model field for the magnetometer is taken
from the geomagnetic model at the current position, refreshed every `field_refresh_s`.

A sample with a non-finite value (a sensor glitch, a NaN the driver passed on) is dropped and
counted by reason in `dropped` (a GNSS fix with a non-finite velocity keeps its position); the
next IMU sample then spans the gap, as after a dropout. Time going backwards is the caller's
error and raises ValueError.

A GNSS fix pushed after the IMU has passed its time (the receiver's latency) is fused at its own
time when it is at most [gnss] delay_s late (docs/algorithm.md §8d; `late_fixes` counts them),
else recorded as stale.

push_imu and push_mag are the core's own (_core.SampleNavigator): one call into C++ per sample,
no Python in between (README, Speed).
"""
from __future__ import annotations

import datetime as dt
import functools
import math

import numpy as np

from . import _core, geomag
from .config import Config
from .dataset import ImuData
from .initial_state import BASE_BLOCKS, hard_iron_prior_T, initial_covariance, quat_from_euler
from .params import InitialState


def _model_field_T(start_years: float, t_s: float, lat_rad: float, lon_rad: float, height_m: float) -> np.ndarray:
    """The geomagnetic model's field (NED, T) at a position, t_s seconds after the start."""
    return np.asarray(geomag.field_ned_T(lat_rad, lon_rad, height_m, start_years + t_s / geomag.JULIAN_YEAR_S),
                      float).reshape(3)


class Navigator(_core.SampleNavigator):
    """insfusion.Navigator(config, lat_rad=..., lon_rad=..., height_m=..., euler_rad=..., t0_s=...).

    push_imu(t_s, gyro_rad_s, accel_m_s2, var_att_rad2=0, var_vel_m2_s2=0): the sample's mean
    rates over (previous t, t_s]; the optional variances per axis are what this interval's
    increments may be off by beyond the noise model (docs/algorithm.md §8, e.g. a clipped sample).
    push_mag(t_s, field_b_T, model_n_T=None); push_gnss(t_s, lat_rad, lon_rad, height_m, ...).

    mag_calibrated: the magnetometer samples to come have their hard and soft iron removed already
    (MagData.calibrated): the hard-iron prior is then [mag] calibrated_bias_sigma_uT."""

    def __init__(self, config: Config | None = None, *, t0_s: float, lat_rad: float, lon_rad: float,
                 height_m: float, euler_rad, vel_ned_m_s=(0.0, 0.0, 0.0), lever_arm_b_m=None,
                 start_time_utc: dt.datetime | None = None, field_refresh_s: float = 10.0,
                 std_position_m: float | None = None, std_velocity_m_s: float | None = None,
                 std_roll_pitch_rad: float | None = None, std_yaw_rad: float | None = None,
                 mag_calibrated: bool = False):
        from .engine import state_blocks
        config = config or Config.preset("paper")
        flt = config.filter
        lever = None if lever_arm_b_m is None else np.asarray(lever_arm_b_m, float)
        params = config.filter_params(lever)
        P0 = initial_covariance(
            config, state_blocks(params), std_position_m or flt.std_position_m, std_velocity_m_s or flt.std_velocity_m_s,
            std_roll_pitch_rad or math.radians(flt.std_roll_pitch_deg), std_yaw_rad or math.radians(flt.std_yaw_deg),
            hard_iron_sigma_T=hard_iron_prior_T(config, mag_calibrated))
        init = InitialState(lat_rad=lat_rad, lon_rad=lon_rad, height_m=height_m,
                            vel_n_m_s=np.asarray(vel_ned_m_s, float), q_nb=quat_from_euler(np.asarray(euler_rad, float)),
                            P0=P0)
        start_years = geomag.decimal_year(start_time_utc or dt.datetime.now(dt.timezone.utc))
        super().__init__(params, init, float(t0_s), gnss_delay_s=config.gnss.delay_s,
                         model_field=functools.partial(_model_field_T, start_years), field_refresh_s=field_refresh_s)
        self.config = config
        self._velocity_drops = 0

    def push_gnss(self, t_s: float, lat_rad: float, lon_rad: float, height_m: float, vel_ned_m_s=None,
                  std_ned_m=None, std_vel_m_s: float | None = None) -> None:
        spec = self.config.gnss
        std = np.asarray(std_ned_m if std_ned_m is not None else (spec.std_n_m, spec.std_n_m, spec.std_d_m), float)
        vel = None if vel_ned_m_s is None else np.asarray(vel_ned_m_s, float)
        if vel is not None and np.all(np.isnan(vel)):
            vel = None   # all-NaN: the receiver gave no velocity
        std_vel = None if vel is None else np.full(3, std_vel_m_s or spec.velocity_rms_m_s)
        if vel is not None and not (np.all(np.isfinite(vel)) and np.all(np.isfinite(std_vel))):
            self._velocity_drops += 1
            vel = std_vel = None
        super().push_gnss(t_s, lat_rad, lon_rad, height_m, std, vel, std_vel)

    @property
    def dropped(self) -> dict[str, int]:
        """The samples dropped for a non-finite number so far, by reason (a GNSS fix's velocity alone
        too): a new dict at each call."""
        out = dict(super().dropped)
        if self._velocity_drops:
            out["gnss: a non-finite velocity or velocity 1-sigma (the position used)"] = self._velocity_drops
        return out


def free_inertial(imu: ImuData, lat_rad, lon_rad, height_m, vel_ned_m_s, q_nb) -> np.ndarray:
    from .increments import imu_increments
    init = InitialState(lat_rad=lat_rad, lon_rad=lon_rad, height_m=height_m, vel_n_m_s=np.asarray(vel_ned_m_s, float),
                        q_nb=np.asarray(q_nb, float), P0=np.eye(BASE_BLOCKS["size"]))
    return _core.free_inertial(init, imu_increments(imu))
