"""simulate(config, mode, seed, duration_s, route) -> Dataset: one scenario, truth included.

Steps: the route (a built-in mode drawn from the seed, a route file, or segments given in
Python) -> the true trajectory and the exact true IMU outputs on the IMU grid (trajectory.py)
-> IMU errors (sensors.py) -> the WMM field along the true trajectory at the scenario's date, plus
the field-model error of [mag] field_error_nT / field_error_draw, and the magnetometer
(geomag.py, sensors.py) -> GNSS fixes of the antenna (gnss.py) -> the
initial state handed to the filter: the truth at t = 0 perturbed by one draw of the
configuration's initial 1-sigma (position and velocity per NED axis, attitude as a rotation
vector phi in NED with 1-sigma (roll_pitch, roll_pitch, yaw): C_nb_hat = exp(-[phi x]) C_nb),
so the filter's initial error is consistent with its initial covariance.

Random streams: numpy.random.SeedSequence(seed) spawns one independent Generator per part
(route, IMU, magnetometer, GNSS, initial state), so the same seed gives an identical dataset
and changing one sensor's settings does not change the others' noise.
"""
from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import numpy as np

from .. import geomag
from ..config import Config, ConfigError
from ..dataset import Dataset, ImuData, InitialState, MagData, Trajectory, parse_utc_time
from . import earth
from .gnss import measure_gnss
from .modes import MODES, build_route
from .rotations import dcm_from_euler, dcm_from_rotvec, euler_from_dcm
from .route import Route, Segment, compile_route, read_route
from .sensors import has_iron, imu_errors, measure_imu, measure_mag
from .trajectory import Truth, Vehicle, generate_truth

STREAMS = ("route", "imu", "mag", "gnss", "initial", "field")  # a new stream goes last: the others stay
FIELD_STEP_S = 1.0    # the WMM field is evaluated along the route every FIELD_STEP_S, then interpolated


def _streams(seed: int) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(int(seed)).spawn(len(STREAMS))
    return {name: np.random.default_rng(ss) for name, ss in zip(STREAMS, children)}


def start_time(config: Config) -> dt.datetime:
    text = config.sim.start_time_utc
    try:
        return parse_utc_time(text)
    except ValueError:
        raise ConfigError(f"[sim] start_time_utc: expected an ISO 8601 time such as "
                          f"2026-06-01T09:00:00Z, got {text!r}") from None


def make_route(config: Config, mode: str | None, seed: int, duration_s: float,
               route: list[Segment] | Route | None = None) -> tuple[Route, str]:
    """The compiled route and a description of where it came from."""
    sim = config.sim
    grid_hz = config.imu.rate_hz
    yaw0 = math.radians(sim.start_yaw_deg)
    if isinstance(route, Route):
        return route, "route given"
    if route is not None:
        return compile_route(list(route), yaw0, grid_hz), "route given"
    if mode is None and sim.route_file:
        return compile_route(read_route(Path(sim.route_file)), yaw0, grid_hz), f"route file {sim.route_file}"
    mode = mode or sim.mode
    if mode not in MODES:
        raise ConfigError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    rng = _streams(seed if sim.random_route else 0)["route"]
    return build_route(mode, rng, duration_s, sim.initial_standstill_s, yaw0, grid_hz), f"mode {mode}"


def field_along(truth: Truth, t_s: np.ndarray, start: dt.datetime) -> np.ndarray:
    """WMM field (n, 3) NED tesla along the true trajectory at times t_s: evaluated every
    FIELD_STEP_S and linearly interpolated (the field changes by < 0.2 nT/s at highway speed,
    so the interpolation error is far below 0.01 nT)."""
    t0, t1 = float(t_s[0]), float(t_s[-1])
    knots = np.linspace(t0, t1, max(2, int(math.ceil((t1 - t0) / FIELD_STEP_S)) + 1))
    lat, lon, h = truth.position_at(knots)
    years = geomag.decimal_years_after(start, knots)
    field = geomag.field_ned_T(lat, lon, h, years)
    return np.column_stack([np.interp(t_s, knots, field[:, i]) for i in range(3)])


def field_model_error(config: Config, rng: np.random.Generator) -> np.ndarray:
    """The true field minus the model's (3,) NED tesla: [mag] field_error_nT, plus a draw from
    field_error_sigma_nT (the model's published uncertainty) with field_error_draw."""
    mag = config.mag
    error = np.asarray(mag.field_error_nT, float) * 1e-9
    draw = rng.standard_normal(3) * np.asarray(mag.field_error_sigma_nT, float) * 1e-9
    return error + draw if mag.field_error_draw else error


def _initial_state(config: Config, truth: Truth, rng: np.random.Generator) -> InitialState:
    f = config.filter
    sp, sv = f.std_position_m, f.std_velocity_m_s
    srp, syaw = math.radians(f.std_roll_pitch_deg), math.radians(f.std_yaw_deg)
    dr = sp * rng.standard_normal(3)
    dv = sv * rng.standard_normal(3)
    phi = np.array([srp, srp, syaw]) * rng.standard_normal(3)
    lat, lon, h = earth.ned_offset_to_geodetic(truth.lat_rad[0], truth.lon_rad[0], truth.height_m[0], dr)
    c_hat = dcm_from_rotvec(-phi) @ dcm_from_euler(*truth.euler_rad[0])
    return InitialState(lat_rad=float(lat), lon_rad=float(lon), height_m=float(h),
                        vel_ned_m_s=truth.vel_ned_m_s[0] + dv, euler_rad=euler_from_dcm(c_hat),
                        std_position_m=sp, std_velocity_m_s=sv, std_roll_pitch_rad=srp, std_yaw_rad=syaw)


MAX_DURATION_S = 86400.0   # a day at 100 Hz is 8.6 million samples of every stream and the truth


def simulate(config: Config, mode: str | None = None, seed: int = 0, duration_s: float | None = None,
             route: list[Segment] | Route | None = None) -> Dataset:
    """One scenario: IMU, GNSS and magnetometer data with their truth and a perturbed initial
    state. `mode` (a built-in driving mode) or `route` (segments) override config.sim."""
    sim = config.sim
    duration = float(sim.duration_s if duration_s is None else duration_s)
    if not 0 < duration <= MAX_DURATION_S:    # also refuses NaN and inf
        raise ConfigError(f"duration_s: expected a positive number of seconds up to {MAX_DURATION_S:g} (one day), "
                          f"got {duration_s!r}")
    start = start_time(config)
    streams = _streams(seed)
    the_route, origin = make_route(config, mode, seed, duration, route)

    fs = config.imu.rate_hz
    n = int(round(duration * fs)) + 1
    vehicle = Vehicle(math.radians(sim.body_roll_deg_per_m_s2), math.radians(sim.body_pitch_deg_per_m_s2))
    truth = generate_truth(the_route, vehicle, math.radians(sim.start_lat_deg), math.radians(sim.start_lon_deg),
                           sim.start_height_m, fs, n)

    errors = imu_errors(config.imu, n, streams["imu"], sim.markov_start_stationary)
    gyro, accel = truth.gyro_rad_s, truth.accel_m_s2
    if not sim.error_free:
        gyro, accel = measure_imu(errors, gyro, accel)
    imu = ImuData(t_s=truth.t_s, gyro_rad_s=gyro, accel_m_s2=accel)

    mag_t = np.arange(int(math.floor(duration * config.mag.rate_hz + 1e-9)) + 1) / config.mag.rate_hz
    _, _, _, kin = truth.state_at(mag_t)
    field_error_n = field_model_error(config, streams["field"])
    field_n = field_along(truth, mag_t, start) + field_error_n
    mag = MagData(t_s=mag_t, field_b_T=measure_mag(config.mag, mag_t, kin.c_nb, field_n, streams["mag"],
                                                   sim.error_free),
                  calibrated=sim.error_free or not has_iron(config.mag))

    lever = np.array(config.gnss.lever_arm_m, dtype=float)
    gnss, _ = measure_gnss(config.gnss, truth, lever, duration, streams["gnss"],
                           sim.markov_start_stationary, sim.error_free)

    reference = Trajectory(t_s=truth.t_s, lat_rad=truth.lat_rad, lon_rad=truth.lon_rad, height_m=truth.height_m,
                           vel_ned_m_s=truth.vel_ned_m_s, euler_rad=truth.euler_rad)
    initial = _initial_state(config, truth, streams["initial"])
    notes = [f"simulated: {origin}, seed {seed}, {duration:g} s, IMU {fs:g} Hz, GNSS {config.gnss.rate_hz:g} Hz, "
             f"magnetometer {config.mag.rate_hz:g} Hz, preset {config.name}"
             + (", error-free sensors" if sim.error_free else "")]
    if np.any(field_error_n):
        notes.append("simulated field differs from the geomagnetic model by "
                     f"({', '.join(f'{v * 1e9:.0f}' for v in field_error_n)}) nT N, E, D")
    return Dataset(imu=imu, start_time_utc=start, gnss=gnss, mag=mag, truth=reference, lever_arm_b_m=lever,
                   initial=initial, source=f"simulate:{origin.replace(' ', '=')}:seed={seed}", notes=notes)
