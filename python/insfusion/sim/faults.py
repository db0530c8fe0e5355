"""Faults put into a Dataset after it was simulated, for robustness studies (tools/campaign.py)
and tests: GNSS fixes moved (outliers, biased segments, a real jump), GNSS outages, IMU samples
dropped or written twice. Each returns a new Dataset; the truth is left as it was."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..dataset import Dataset, rows_of
from .earth import radii


def gnss_moved(ds: Dataset, which: np.ndarray, d_ned_m) -> Dataset:
    """The GNSS fixes `which` (indices) moved by d_ned_m ((k, 3) or (3,) metres, NED), to first order
    in the offset (metres over the earth's radius)."""
    g = ds.gnss
    lat, lon, h = g.lat_rad.copy(), g.lon_rad.copy(), g.height_m.copy()
    d = np.broadcast_to(np.asarray(d_ned_m, float), (len(which), 3))
    rm, rn = radii(lat[which])
    lat[which] += d[:, 0] / (rm + h[which])
    lon[which] += d[:, 1] / ((rn + h[which]) * np.cos(lat[which]))
    h[which] -= d[:, 2]
    return dataclasses.replace(ds, gnss=dataclasses.replace(g, lat_rad=lat, lon_rad=lon, height_m=h))


def gnss_outliers(ds: Dataset, rng: np.random.Generator, fraction: float, lo_m: float, hi_m: float) -> Dataset:
    """Each fix, with probability `fraction`, moved lo_m..hi_m (uniform) in a random horizontal direction."""
    which = np.flatnonzero(rng.random(ds.gnss.t_s.size) < fraction)
    r, a = rng.uniform(lo_m, hi_m, which.size), rng.uniform(0.0, 2.0 * math.pi, which.size)
    return gnss_moved(ds, which, np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(which.size)]))


def gnss_fixes_between(ds: Dataset, t0_s: float, t1_s: float) -> np.ndarray:
    """Indices of the fixes in [t0_s, t1_s) after the first IMU sample."""
    t = ds.gnss.t_s - ds.imu.t_s[0]
    return np.flatnonzero((t >= t0_s) & (t < t1_s))


def gnss_outage(ds: Dataset, t0_s: float, t1_s: float) -> Dataset:
    """No fixes in [t0_s, t1_s) after the first IMU sample."""
    m = ds.gnss.t_s.size
    keep = np.setdiff1d(np.arange(m), gnss_fixes_between(ds, t0_s, t1_s))
    return dataclasses.replace(ds, gnss=rows_of(ds.gnss, keep))


def imu_dropouts(ds: Dataset, rng: np.random.Generator, fraction: float, burst: tuple[int, int] = (2, 7)) -> Dataset:
    """Bursts of burst[0]..burst[1] consecutive IMU samples removed until `fraction` of them are gone
    (never the first 1000 or the last 10)."""
    n = ds.imu.t_s.size
    keep = np.ones(n, bool)
    while np.count_nonzero(~keep) < fraction * n:
        k, w = int(rng.integers(1000, n - 10)), int(rng.integers(burst[0], burst[1] + 1))
        keep[k:k + w] = False
    return dataclasses.replace(ds, imu=rows_of(ds.imu, keep))


def imu_repeats(ds: Dataset, rng: np.random.Generator, fraction: float) -> Dataset:
    """`fraction` of the IMU samples written twice (same time, same values), as a logger might."""
    n = ds.imu.t_s.size
    extra = rng.choice(np.arange(1, n), size=int(fraction * n), replace=False)
    return dataclasses.replace(ds, imu=rows_of(ds.imu, np.sort(np.concatenate([np.arange(n), extra]))))
