"""The solution PX4's EKF2 logged beside the sensors, as a PeerEstimate (a second opinion for
`insfusion run LOG.ulg --report DIR`; never fused).

- Position and velocity: `vehicle_local_position`, north/east/down metres `x, y, z` from the
  origin `ref_lat, ref_lon` (deg), `ref_alt` (m above mean sea level), and NED velocity `vx, vy,
  vz`. PX4 maps latitude/longitude to x, y by the azimuthal equidistant projection on a sphere of
  radius 6371 km; its inverse (Snyder, Map Projections, eqs. 25-15 and 25-16 with c = rho / R):
      lat = asin(cos c sin lat0 + x sin c cos lat0 / rho)
      lon = lon0 + atan2(y sin c, rho cos lat0 cos c - x sin lat0 sin c),   rho = sqrt(x^2 + y^2)
  gives back the latitude/longitude EKF2 means. Height = ref_alt - z plus the receiver's geoid
  height (`alt_ellipsoid - alt` of the fixes, median), so that it is ellipsoidal as ours. Only
  samples with `xy_valid`, `xy_global`, `z_valid`, `z_global` are positions; a velocity
  component counts where `v_xy_valid` / `v_z_valid`. 1-sigma: `eph` is the radial horizontal
  one (sqrt of the two axes' variances), so eph / sqrt(2) per axis; `epv`; `evh`, `evv` likewise.
- Biases: `estimator_sensor_bias` (`gyro_bias` rad/s, `accel_bias` m/s^2, body FRD, measured
  minus true; 1-sigma from `*_bias_variance` where logged). With several EKF2 instances, each
  sample is taken from the instance `estimator_selector_status.primary_instance` names at its
  time (instance 0 without a selector).
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..dataset import PeerEstimate, PeerSeries

PX4_EARTH_RADIUS_M = 6371000.0


def local_to_geodetic(x_n_m, y_e_m, lat0_rad, lon0_rad) -> tuple[np.ndarray, np.ndarray]:
    """Latitude and longitude (rad) of PX4 local north/east metres from the origin (module
    docstring: the inverse azimuthal equidistant projection on PX4's sphere)."""
    x, y = np.asarray(x_n_m, float), np.asarray(y_e_m, float)
    lat0, lon0 = np.asarray(lat0_rad, float), np.asarray(lon0_rad, float)
    rho = np.hypot(x, y)
    c = rho / PX4_EARTH_RADIUS_M
    sin_c, cos_c = np.sin(c), np.cos(c)
    at_origin = rho == 0.0
    rho_safe = np.where(at_origin, 1.0, rho)
    lat = np.arcsin(np.clip(cos_c * np.sin(lat0) + x * sin_c * np.cos(lat0) / rho_safe, -1.0, 1.0))
    lon = lon0 + np.arctan2(y * sin_c, rho * np.cos(lat0) * cos_c - x * np.sin(lat0) * sin_c)
    return np.where(at_origin, lat0, lat), np.where(at_origin, lon0, lon)


def geoid_height_m(gps: dict | None) -> float | None:
    """The receiver's geoid height (ellipsoidal minus mean-sea-level altitude, median over the
    fixes, m), or None when the GNSS topic does not log both altitudes."""
    if gps is None:
        return None
    for ellipsoid, msl, scale in (("alt_ellipsoid", "alt", 1e-3),
                                  ("altitude_ellipsoid_m", "altitude_msl_m", 1.0)):
        if ellipsoid in gps and msl in gps:
            n = (np.asarray(gps[ellipsoid], float) - np.asarray(gps[msl], float)) * scale
            n = n[np.isfinite(n)]
            return float(np.median(n)) if n.size else None
    return None


def _flag(d: dict, name: str, n: int) -> np.ndarray:
    return np.asarray(d[name], dtype=bool) if name in d else np.zeros(n, dtype=bool)


def _local_position(d: dict, t_s: np.ndarray, geoid_m: float | None, notes: list[str]):
    n = t_s.size
    x, y, z = (np.asarray(d[k], float) for k in ("x", "y", "z"))
    ok = (_flag(d, "xy_valid", n) & _flag(d, "xy_global", n) & _flag(d, "z_valid", n) &
          _flag(d, "z_global", n) & np.isfinite(x) & np.isfinite(y) & np.isfinite(z) &
          np.isfinite(np.asarray(d["ref_lat"], float)))
    position = None
    if ok.any():
        lat, lon = local_to_geodetic(x[ok], y[ok], np.radians(np.asarray(d["ref_lat"], float)[ok]),
                                     np.radians(np.asarray(d["ref_lon"], float)[ok]))
        height = np.asarray(d["ref_alt"], float)[ok] - z[ok] + (geoid_m or 0.0)
        eph, epv = np.asarray(d["eph"], float)[ok], np.asarray(d["epv"], float)[ok]
        position = PeerSeries(t_s=t_s[ok], value=np.column_stack([lat, lon, height]),
                              std=np.column_stack([eph / math.sqrt(2.0), eph / math.sqrt(2.0), epv]))
        notes.append(f"px4: EKF2 position from vehicle_local_position ({int(ok.sum())} of {n} samples with a "
                     f"global origin), height ref_alt - z "
                     + (f"+ the receiver's geoid height {geoid_m:.2f} m" if geoid_m is not None
                        else "(mean sea level: the receiver logs no geoid height)"))
    else:
        notes.append("px4: EKF2 had no global position in this log (vehicle_local_position xy_global / "
                     "z_global never set): positions not compared")
    v = np.column_stack([np.asarray(d[k], float) for k in ("vx", "vy", "vz")])
    v[~_flag(d, "v_xy_valid", n), 0:2] = np.nan
    v[~_flag(d, "v_z_valid", n), 2] = np.nan
    has = np.isfinite(v).any(axis=1)
    velocity = None
    if has.any():
        evh, evv = np.asarray(d["evh"], float), np.asarray(d["evv"], float)
        velocity = PeerSeries(t_s=t_s[has], value=v[has],
                              std=np.column_stack([evh / math.sqrt(2.0), evh / math.sqrt(2.0), evv])[has])
        notes.append(f"px4: EKF2 velocity from vehicle_local_position: horizontal valid in "
                     f"{int(np.isfinite(v[:, 0]).sum())}, vertical in {int(np.isfinite(v[:, 2]).sum())} of {n} samples")
    return position, velocity


def _primary_rows(topics: dict, name: str, times_us: Callable) -> tuple[dict, np.ndarray] | None:
    """The samples of topic `name` from the EKF2 instance that was primary at their time, as
    (fields, stamps in us), ordered by time."""
    instances = sorted(i for (n, i) in topics if n == name)
    if not instances:
        return None
    selector = topics.get(("estimator_selector_status", 0))
    parts = []
    for i in instances:
        d = topics[(name, i)]
        t = times_us(d)
        if selector is not None and "primary_instance" in selector:
            ts = times_us(selector)
            k = np.searchsorted(ts, t, side="right") - 1
            primary = np.asarray(selector["primary_instance"], int)[np.clip(k, 0, ts.size - 1)]
            keep = np.where(k >= 0, primary == i, i == instances[0])
        else:
            keep = np.full(t.size, i == instances[0])
        parts.append((d, t, keep))
    fields = [f for f in parts[0][0] if all(f in d for d, _, _ in parts)]
    merged = {f: np.concatenate([np.asarray(d[f])[keep] for d, _, keep in parts]) for f in fields}
    t = np.concatenate([t[keep] for _, t, keep in parts])
    order = np.argsort(t, kind="stable")
    return {f: v[order] for f, v in merged.items()}, t[order]


def _bias(d: dict, prefix: str, t_s: np.ndarray) -> PeerSeries:
    value = np.column_stack([np.asarray(d[f"{prefix}_bias[{i}]"], float) for i in range(3)])
    std = None
    if all(f"{prefix}_bias_variance[{i}]" in d for i in range(3)):
        var = np.column_stack([np.asarray(d[f"{prefix}_bias_variance[{i}]"], float) for i in range(3)])
        std = np.sqrt(np.where(var >= 0.0, var, np.nan))
    return PeerSeries(t_s=t_s, value=value, std=std)


def ekf2_estimate(topics: dict, stamp_us: Callable, rel: Callable, gps: dict | None,
                  notes: list[str]) -> PeerEstimate | None:
    """EKF2's logged solution (module docstring), or None when the log has none of its topics.
    stamp_us(data): a topic's sample stamps (us of the boot clock); rel(us): seconds from the
    first IMU sample; gps: the GNSS topic the fixes came from (for the geoid height)."""
    peer = PeerEstimate(source="PX4 EKF2 (vehicle_local_position, estimator_sensor_bias)")
    lpos = topics.get(("vehicle_local_position", 0))
    if lpos is not None and all(k in lpos for k in ("x", "y", "z", "vx", "vy", "vz", "ref_lat", "ref_lon",
                                                    "ref_alt", "eph", "epv", "evh", "evv")):
        peer.position_llh, peer.velocity_ned_m_s = _local_position(lpos, rel(stamp_us(lpos)),
                                                                   geoid_height_m(gps), notes)
    rows = _primary_rows(topics, "estimator_sensor_bias", stamp_us)
    if rows is not None and all(f"{s}_bias[{i}]" in rows[0] for s in ("gyro", "accel") for i in range(3)):
        d, t_us = rows
        t_s = rel(t_us)
        peer.gyro_bias_rad_s = _bias(d, "gyro", t_s)
        peer.accel_bias_m_s2 = _bias(d, "accel", t_s)
        notes.append(f"px4: EKF2 bias estimates from estimator_sensor_bias ({t_s.size} samples, the primary "
                     f"instance's at each time)")
    if all(getattr(peer, k) is None for k in ("position_llh", "velocity_ned_m_s", "gyro_bias_rad_s")):
        return None
    return peer
