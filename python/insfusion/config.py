"""Configuration: sensor specification, filter options and simulation settings.

A `Config` is read from TOML (`Config.from_toml`) or a named preset (`Config.preset`), one table
per section below. Every key is declared here with its unit in its name and its valid range;
an unknown key, a wrong type or a value out of range is an error that names the file, the
table, the key and what was expected. Units at this edge are the user's (deg, uT, hours are
spelled out in the names); `filter_params()` converts to the SI numbers the engines take.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .chi_square import gate_for_probability, same_tail_gate
from .params import MAG_FUSION_AUTO, MAG_FUSION_HEADING, MAG_FUSION_VECTOR, FilterParams
from .toml_file import read_toml

MAG_FUSION_MODES = {"vector": MAG_FUSION_VECTOR, "heading": MAG_FUSION_HEADING, "auto": MAG_FUSION_AUTO}


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def _num(default: float, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
         doc: str = "") -> Any:
    """A float field with its valid range [lo, hi] (or (lo, hi] with lo_open)."""
    return field(default=default, metadata={"kind": "number", "lo": lo, "hi": hi,
                                            "lo_open": lo_open, "doc": doc})


def _vec3(default: tuple[float, float, float], doc: str = "") -> Any:
    return field(default=default, metadata={"kind": "vec3", "doc": doc})


def _flag(default: bool, doc: str = "") -> Any:
    return field(default=default, metadata={"kind": "bool", "doc": doc})


def _text(default: str, choices: tuple[str, ...] | None = None, doc: str = "") -> Any:
    return field(default=default, metadata={"kind": "text", "choices": choices, "doc": doc})


@dataclass(frozen=True)
class ImuSpec:
    """Accelerometer and gyro errors per axis: constant bias + Gauss-Markov drift + white noise."""
    rate_hz: float = _num(100.0, 0.0, 10000.0, lo_open=True)
    accel_bias_m_s2: float = _num(0.0, 0.0, doc="constant (turn-on) bias, 1-sigma")
    accel_markov_sigma_m_s2: float = _num(0.0, 0.0, doc="Gauss-Markov drift, stationary 1-sigma")
    accel_markov_time_s: float = _num(3600.0, 0.0, lo_open=True, doc="correlation time")
    accel_white_m_s2: float = _num(0.0, 0.0, doc="white noise, 1-sigma per sample at rate_hz")
    gyro_bias_deg_s: float = _num(0.0, 0.0)
    gyro_markov_sigma_deg_s: float = _num(0.0, 0.0)
    gyro_markov_time_s: float = _num(3600.0, 0.0, lo_open=True)
    gyro_white_deg_s: float = _num(0.0, 0.0, doc="white noise, 1-sigma per sample at rate_hz")
    gyro_scale_ppm: float = _num(0.0, 0.0, 1e5, doc="scale-factor error per axis, 1-sigma (the simulator draws a "
                                 "constant; the filter's scale blocks take it as their Gauss-Markov 1-sigma)")
    accel_scale_ppm: float = _num(0.0, 0.0, 1e5)
    scale_time_s: float = _num(3600.0, 0.0, lo_open=True, doc="filter only: correlation time of the scale blocks")
    vibration_gyro_deg_s: float = _num(0.0, 0.0, doc="filter only: the vehicle's vibration as the gyro samples hold "
                                       "it, 1-sigma per sample at rate_hz; added in quadrature to gyro_white_deg_s "
                                       "in the process noise (filter_params; docs/algorithm.md §9a)")
    vibration_accel_m_s2: float = _num(0.0, 0.0, doc="filter only: the same for the accelerometer, added to "
                                       "accel_white_m_s2")
    white_noise_from_data: bool = _flag(False, "filter only: run with the white noise measured in the log's rest "
                                        "window and the vibration measured in its motion, each the larger of "
                                        "configured and measured, at the data's rate (imu_noise.py)")


@dataclass(frozen=True)
class MagSpec:
    """Three-axis magnetometer: white noise, the residual hard iron and field-model error the
    filter allows for, and (for the simulator) iron effects and a field-model error."""
    rate_hz: float = _num(100.0, 0.0, 10000.0, lo_open=True)
    white_uT: float = _num(0.4, 0.0, lo_open=True, doc="white noise, 1-sigma per axis")
    bias_sigma_uT: float = _num(10.0, 0.0, 1000.0, doc="filter: residual hard iron per axis, 1-sigma (prior and "
                                "Gauss-Markov); an uncalibrated installation")
    calibrated_bias_sigma_uT: float = _num(1.0, 0.0, 1000.0, doc="filter: the same for data whose hard and soft "
                                           "iron were removed (an autopilot's calibrated topic, insfusion magcal)")
    bias_time_s: float = _num(1e7, 0.0, lo_open=True, doc="filter: correlation time of the hard iron (1e7 s: "
                              "it drifts by 1.3 uT a day)")
    field_error_sigma_nT: tuple[float, float, float] = _vec3(
        (137.0, 89.0, 141.0), "the geomagnetic model's error N, E, D, 1-sigma: WMM2025's published global "
        "uncertainty (the filter's prior; the simulator's draw with field_error_draw)")
    field_error_time_s: float = _num(3e4, 0.0, lo_open=True, doc="filter: correlation time of the model error "
                                     "along the route (3e4 s: 47 nT of change in 30 min)")
    field_error_nT: tuple[float, float, float] = _vec3((0.0, 0.0, 0.0), "simulator: the true field minus the "
                                                       "model's, NED (a constant offset)")
    field_error_draw: bool = _flag(False, "simulator: draw the offset from field_error_sigma_nT (per seed) and "
                                   "add it to field_error_nT")
    hard_iron_uT: tuple[float, float, float] = _vec3((0.0, 0.0, 0.0), "constant offset, body FRD")
    soft_iron_scale: tuple[float, float, float] = _vec3((1.0, 1.0, 1.0), "per-axis scale factor")
    soft_iron_offdiag: tuple[float, float, float] = _vec3(
        (0.0, 0.0, 0.0), "symmetric off-diagonal soft-iron terms (xy, xz, yz)")
    disturbance_rate_hz: float = _num(0.0, 0.0, doc="mean rate of transient disturbances")
    disturbance_uT: float = _num(0.0, 0.0, doc="1-sigma per axis of a transient disturbance")
    disturbance_duration_s: float = _num(2.0, 0.0, lo_open=True)


@dataclass(frozen=True)
class GnssSpec:
    """GNSS position and velocity errors: total RMS split into Gauss-Markov and white parts."""
    rate_hz: float = _num(1.0, 0.0, 100.0, lo_open=True)
    horizontal_rms_m: float = _num(4.38, 0.0, lo_open=True,
                                   doc="total horizontal RMS, sqrt(N^2+E^2)")
    vertical_rms_m: float = _num(5.93, 0.0, lo_open=True)
    velocity_rms_m_s: float = _num(0.2, 0.0, lo_open=True, doc="per axis")
    correlated_fraction: float = _num(0.0, 0.0, 1.0,
                                      doc="share of the error variance in the Gauss-Markov part")
    markov_time_s: float = _num(60.0, 0.0, lo_open=True, doc="correlation time of that part")
    lever_arm_m: tuple[float, float, float] = _vec3((0.0, 0.0, 0.0), "antenna in body FRD")
    outage_every_s: float = _num(0.0, 0.0, doc="simulated outage period, 0 = none")
    outage_duration_s: float = _num(0.0, 0.0)
    outlier_probability: float = _num(0.0, 0.0, 1.0)
    outlier_m: float = _num(30.0, 0.0, doc="1-sigma of an outlier's position jump")
    outlier_velocity_m_s: float = _num(0.0, 0.0, doc="1-sigma of an outlier's velocity jump")
    velocity_correlated_fraction: float = _num(
        0.0, 0.0, 1.0, doc="share of the velocity error variance in a Gauss-Markov part")
    velocity_markov_time_s: float = _num(60.0, 0.0, lo_open=True,
                                         doc="correlation time of that part")
    output_velocity: bool = _flag(True, "the receiver reports a velocity with each fix")
    delay_s: float = _num(0.0, 0.0, 1.0, doc="streaming Navigator: a fix may arrive this long after its measurement "
                          "time and is still fused at that time (docs/algorithm.md §8d); batch runs fuse every fix "
                          "at its time anyway")

    @property
    def std_n_m(self) -> float:
        return self.horizontal_rms_m / math.sqrt(2.0)

    @property
    def std_d_m(self) -> float:
        return self.vertical_rms_m


@dataclass(frozen=True)
class FilterSpec:
    """Navigator options that are not sensor properties."""
    use_mag: bool = _flag(True, "fuse the magnetometer")
    mag_fusion: str = _text("auto", ("auto", "vector", "heading"),
                            doc="3-axis ('vector'), heading only, or 'auto': vector while the 3-axis innovations "
                                "are consistent with their covariance, heading only while they are not "
                                "(docs/algorithm.md §5a)")
    mag_bias_states: bool = _flag(True, "estimate the magnetometer's hard iron (3 states)")
    field_error_states: bool = _flag(True, "estimate the geomagnetic model's error along the route (3 states)")
    scale_factor_states: bool = _flag(False, "estimate gyro and accelerometer scale factors (6 states)")
    mag_gate_fraction: float = _num(0.10, 0.0, 1.0, lo_open=True,
                                    doc="use a sample only within this fraction of |m_n| (plus 3 sigma of the "
                                        "magnetometer states' uncertainty)")
    mag_dip_gate_deg: float = _num(10.0, 0.0, 90.0, doc="reject a sample whose dip differs from the model's by more, "
                                   "0 = off")
    mag_auto_window_s: float = _num(10.0, 0.0, lo_open=True, doc="averaging time of the auto mode's NIS")
    mag_learned_fraction: float = _num(0.1, 0.0, 1.0, doc="the attitude learns from the magnetometer once the hard "
                                       "iron's 1-sigma is down to this fraction of the horizontal field; until then "
                                       "only the field strength is fused (docs/algorithm.md §5a)")
    mag_anchor_turn_deg: float = _num(30.0, 0.0, 180.0, doc="while the vehicle stands still, evaluate the "
                                      "magnetometer's attitude Jacobian at an anchored attitude, re-anchored when the "
                                      "estimate has turned this far from it (docs/algorithm.md §5b); 0 = always at "
                                      "the estimate")
    mag_anchor_still_rate_deg_s: float = _num(2.0, 0.0, doc="standing still, for mag_anchor_turn_deg: the compensated "
                                              "body rate at most this")
    mag_anchor_still_speed_m_s: float = _num(0.5, 0.0, doc="standing still, for mag_anchor_turn_deg: the speed at "
                                             "most this")
    gnss_gate_sigma: float = _num(5.0, 0.0, doc="reject a GNSS position or velocity fix whose NIS is as unlikely, "
                                  "for consistent data, as a deviation of this many sigma of one normal variable "
                                  "(5: p = 5.7e-7, NIS > 31.8 at 3 dof), 0 = off")
    gnss_gate_probability: float = _num(0.0, 0.0, 0.5, doc="the gate as a probability instead: reject a consistent "
                                        "fix with this probability (1e-6: NIS > 30.7 at 3 dof); 0 = use "
                                        "gnss_gate_sigma")
    gnss_reset_after_s: float = _num(5.0, 0.0, doc="once GNSS position (or velocity) fixes have been rejected for "
                                     "this long, reset it to the fix with the fix's own 1-sigma instead of "
                                     "rejecting it (docs/algorithm.md §8a), 0 = never")
    mag_nis_gate: float = _num(30.0, 0.0, doc="chi-square gate on the magnetometer NIS (3 dof: "
                                            "p = 1.4e-6 for consistent data), 0 = off")
    imu_gap_noise: bool = _flag(True, "an IMU interval longer than 1.5x the median (samples not logged) adds "
                                "the variance of the motion it misses (increment_variance.py)")
    imu_clip_noise: bool = _flag(True, "a sample flagged as clipped adds the variance of the increment it "
                                 "may have lost (increment_variance.py)")
    second_order_phi: bool = _flag(False, "Phi = I + F dt + (F dt)^2/2")
    covariance_interval_s: float = _num(0.1, 0.0, 1.0, doc="propagate the covariance once per interval of this "
                                        "length and fuse the magnetometer samples of each interval as their mean, "
                                        "once the attitude is known to 1 deg (docs/algorithm.md §8c; the accuracy "
                                        "it costs, none measurable: README, Speed); 0 = at every IMU step, as the "
                                        "report does (preset paper15)")
    time_tolerance_s: float = _num(1e-6, 0.0, 1.0)
    std_position_m: float = _num(5.0, 0.0, lo_open=True, doc="initial 1-sigma when not given")
    std_velocity_m_s: float = _num(0.5, 0.0, lo_open=True)
    std_roll_pitch_deg: float = _num(2.0, 0.0, lo_open=True)
    std_yaw_deg: float = _num(10.0, 0.0, lo_open=True)
    gnss_correlated_error: str = _text(
        "consider", ("consider", "inflate", "ignore"),
        doc="how the filter treats the Gauss-Markov GNSS error its 15 states cannot estimate: "
            "'consider' adds its variance to the reported position covariance (the filter follows "
            "the GNSS, honestly); 'inflate' de-weights the fixes by gnss_correlation_window_s; "
            "'ignore' treats the whole GNSS variance as white (over-confident when it is correlated)")
    gnss_correlation_window_s: float = _num(
        1e9, 0.0, 1e9, doc="with gnss_correlated_error = 'inflate': horizon W over which the filter's GNSS 1-sigma is made honest about the "
        "correlated (Gauss-Markov) GNSS error it cannot estimate: R = white + correlated variance "
        "times the fixes in W over the independent ones (gnss_noise.gnss_array); 1e9 = for any horizon "
        "(the equivalent white noise 2 T / dt), 0 = off (the whole variance treated as white)")


@dataclass(frozen=True)
class SimSpec:
    """Scenario settings for the simulator."""
    start_lat_deg: float = _num(53.9, -89.0, 89.0)
    start_lon_deg: float = _num(27.56, -180.0, 360.0)
    start_height_m: float = _num(220.0, -500.0, 10000.0)
    start_yaw_deg: float = _num(0.0, -360.0, 360.0)
    start_time_utc: str = _text("2026-06-01T09:00:00Z")
    duration_s: float = _num(1800.0, 0.0, 86400.0, lo_open=True, doc="seconds simulated, at most a day (memory grows with it)")
    mode: str = _text("urban", ("urban", "highway", "winding", "hilly", "figure8", "static"))
    initial_standstill_s: float = _num(30.0, 0.0, 3600.0, doc="standstill at the start of a mode")
    random_route: bool = _flag(True, "draw the mode's route from the seed (false: one fixed "
                                     "route per mode, only the sensor errors change with the seed)")
    route_file: str = _text("", doc="TOML file of [[segment]] tables; replaces the mode")
    markov_start_stationary: bool = _flag(True, "Gauss-Markov errors start from their stationary "
                                                "distribution (false: from zero)")
    error_free: bool = _flag(False, "simulate perfect sensors (the specification stays for the filter)")
    body_roll_deg_per_m_s2: float = _num(0.5, 0.0, 10.0,
                                         doc="body roll out of a turn per m/s^2 of lateral acceleration")
    body_pitch_deg_per_m_s2: float = _num(0.2, 0.0, 10.0,
                                          doc="body pitch (squat/dive) per m/s^2 of acceleration")


SECTIONS: dict[str, type] = {"imu": ImuSpec, "mag": MagSpec, "gnss": GnssSpec,
                             "filter": FilterSpec, "sim": SimSpec}


def _check_value(where: str, f: dataclasses.Field, value: Any) -> Any:
    meta = f.metadata
    kind = meta["kind"]
    if kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        value = float(value)
        lo, hi = meta["lo"], meta["hi"]
        too_low = value <= lo if meta["lo_open"] else value < lo
        if not math.isfinite(value) or too_low or value > hi:
            left = "(" if meta["lo_open"] else "["
            raise ConfigError(f"{where}: expected a number in {left}{lo:g}, {hi:g}], got {value!r}")
        return value
    if kind == "vec3":
        if (not isinstance(value, (list, tuple)) or len(value) != 3
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                       for v in value)):
            raise ConfigError(f"{where}: expected a list of 3 finite numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if kind == "text":
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        if meta["choices"] and value not in meta["choices"]:
            raise ConfigError(f"{where}: expected one of {', '.join(meta['choices'])}, got {value!r}")
        return value
    raise AssertionError(kind)


# White noise may be given as a density (random walk) instead of a per-sample sigma:
# sigma per sample = density * sqrt(rate_hz), with 1/sqrt(h) = 1/60 per sqrt(s).
WHITE_NOISE_DENSITY_KEYS = {"gyro_arw_deg_rt_h": "gyro_white_deg_s", "accel_vrw_m_s_rt_h": "accel_white_m_s2"}


def _densities_to_per_sample(source: str, table: dict, base: "ImuSpec") -> dict:
    """[imu] gyro_arw_deg_rt_h / accel_vrw_m_s_rt_h -> the per-sample sigma at rate_hz."""
    table = dict(table)
    rate_hz = table.get("rate_hz", base.rate_hz)
    for density_key, sigma_key in WHITE_NOISE_DENSITY_KEYS.items():
        if density_key not in table:
            continue
        if sigma_key in table:
            raise ConfigError(f"{source}: [imu] give {density_key} or {sigma_key}, not both")
        density = table.pop(density_key)
        if isinstance(density, bool) or not isinstance(density, (int, float)) or not density >= 0:
            raise ConfigError(f"{source}: [imu] {density_key}: expected a number >= 0, got {density!r}")
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not rate_hz > 0:
            raise ConfigError(f"{source}: [imu] rate_hz: expected a positive number, got {rate_hz!r}")
        table[sigma_key] = density / 60.0 * math.sqrt(rate_hz)
    return table


def _section_from_table(source: str, name: str, table: Any, base: Any) -> Any:
    cls = SECTIONS[name]
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{name}] must be a table")
    if name == "imu":
        table = _densities_to_per_sample(source, table, base)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in table.items():
        if key not in fields:
            raise ConfigError(f"{source}: [{name}] unknown key '{key}'; "
                              f"known keys: {', '.join(fields)}")
        values[key] = _check_value(f"{source}: [{name}] {key}", fields[key], value)
    return dataclasses.replace(base, **values)


@dataclass(frozen=True)
class Config:
    imu: ImuSpec = field(default_factory=ImuSpec)
    mag: MagSpec = field(default_factory=MagSpec)
    gnss: GnssSpec = field(default_factory=GnssSpec)
    filter: FilterSpec = field(default_factory=FilterSpec)
    sim: SimSpec = field(default_factory=SimSpec)
    name: str = "default"

    @classmethod
    def from_dict(cls, data: dict, source: str = "<config>", base: "Config | None" = None) -> "Config":
        """Build from nested tables; keys not given keep the values of `base` (or the defaults).

        A table `[preset] name = "..."` starts from that preset instead (a preset may do so too)."""
        data = dict(data)
        preset = data.pop("preset", None)
        if preset is not None:
            if not isinstance(preset, dict) or set(preset) != {"name"}:
                raise ConfigError(f"{source}: [preset] must hold exactly one key, name")
            if preset["name"] not in cls.preset_names():
                raise ConfigError(f"{source}: [preset] name: expected one of "
                                  f"{', '.join(cls.preset_names())}, got {preset['name']!r}")
            base = cls.preset(preset["name"])
        elif base is None:
            base = cls()
        sections = {}
        for name, table in data.items():
            if name not in SECTIONS:
                raise ConfigError(f"{source}: unknown table [{name}]; "
                                  f"known tables: {', '.join(SECTIONS)}, preset")
            sections[name] = _section_from_table(source, name, table, getattr(base, name))
        return dataclasses.replace(base, name=Path(source).stem if source != "<config>" else base.name,
                                   **sections)

    @classmethod
    def from_toml(cls, path: str | Path) -> "Config":
        path = Path(path)
        return cls.from_dict(read_toml(path, ConfigError, " the configuration"), source=str(path))

    @classmethod
    def preset(cls, name: str) -> "Config":
        """A named preset shipped with the package (python/insfusion/presets/NAME.toml)."""
        names = cls.preset_names()
        if name not in names:
            raise ConfigError(f"unknown preset '{name}'; known presets: {', '.join(names)}")
        text = resources.files("insfusion.presets").joinpath(f"{name}.toml").read_text("utf-8")
        config = cls.from_dict(tomllib.loads(text), source=f"preset:{name}")
        return dataclasses.replace(config, name=name)

    @staticmethod
    def preset_names() -> list[str]:
        folder = resources.files("insfusion.presets")
        return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))

    def replace(self, **sections: Any) -> "Config":
        return dataclasses.replace(self, **sections)

    def to_dict(self) -> dict:
        return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}

    def gnss_nis_gate(self) -> float:
        """The chi-square threshold (3 dof) of the GNSS position and velocity gates, 0 = off."""
        flt = self.filter
        if flt.gnss_gate_probability > 0.0:
            return gate_for_probability(flt.gnss_gate_probability, 3)
        return same_tail_gate(flt.gnss_gate_sigma ** 2, 1, 3)

    def filter_params(self, lever_arm_b_m: np.ndarray | None = None) -> FilterParams:
        """SI parameters for the engines (docs/algorithm.md §9).

        The dataset's lever arm wins over the configuration's when given."""
        imu, flt, mag = self.imu, self.filter, self.mag
        lever = self.gnss.lever_arm_m if lever_arm_b_m is None else lever_arm_b_m
        gnss_gate = self.gnss_nis_gate()
        return FilterParams(
            imu_rate_hz=imu.rate_hz,
            # the process noise's white part: sensor white noise and vibration in quadrature (§9a)
            gyro_white_rad_s=math.radians(math.hypot(imu.gyro_white_deg_s, imu.vibration_gyro_deg_s)),
            accel_white_m_s2=math.hypot(imu.accel_white_m_s2, imu.vibration_accel_m_s2),
            gyro_markov_sigma_rad_s=math.radians(imu.gyro_markov_sigma_deg_s),
            gyro_markov_time_s=imu.gyro_markov_time_s,
            accel_markov_sigma_m_s2=imu.accel_markov_sigma_m_s2,
            accel_markov_time_s=imu.accel_markov_time_s,
            mag_white_T=mag.white_uT * 1e-6,
            mag_gate_fraction=flt.mag_gate_fraction,
            gnss_pos_nis_gate=gnss_gate,
            gnss_vel_nis_gate=gnss_gate,
            gnss_reset_after_s=flt.gnss_reset_after_s,
            mag_nis_gate=flt.mag_nis_gate,
            lever_arm_b_m=np.array(lever, dtype=float),
            second_order_phi=flt.second_order_phi,
            covariance_interval_s=flt.covariance_interval_s,
            time_tolerance_s=flt.time_tolerance_s,
            use_mag=flt.use_mag,
            mag_bias_states=flt.mag_bias_states,
            field_error_states=flt.field_error_states,
            scale_factor_states=flt.scale_factor_states,
            mag_bias_sigma_T=mag.bias_sigma_uT * 1e-6,
            mag_bias_time_s=mag.bias_time_s,
            field_error_sigma_T=np.array(mag.field_error_sigma_nT, dtype=float) * 1e-9,
            field_error_time_s=mag.field_error_time_s,
            gyro_scale_sigma=imu.gyro_scale_ppm * 1e-6,
            accel_scale_sigma=imu.accel_scale_ppm * 1e-6,
            scale_time_s=imu.scale_time_s,
            mag_fusion=MAG_FUSION_MODES[flt.mag_fusion],
            mag_dip_gate_rad=math.radians(flt.mag_dip_gate_deg),
            mag_heading_nis_gate=same_tail_gate(flt.mag_nis_gate, 3, 1),
            mag_auto_window_s=flt.mag_auto_window_s,
            mag_learned_fraction=flt.mag_learned_fraction,
            mag_anchor_turn_rad=math.radians(flt.mag_anchor_turn_deg),
            mag_anchor_still_rate_rad_s=math.radians(flt.mag_anchor_still_rate_deg_s),
            mag_anchor_still_speed_m_s=flt.mag_anchor_still_speed_m_s,
        )
