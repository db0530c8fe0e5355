"""Checks of a Dataset built in memory before it reaches an engine: shapes, finiteness and time
order, and units told by magnitude (degrees for radians, g for m/s^2, gauss, uT or nT for tesla),
each failure a DatasetError naming the array and the sample or what was found (readers check
their files)."""
from __future__ import annotations

import math

import numpy as np

from .dataset import Dataset, DatasetError


def _check_array(source: str, name: str, a: np.ndarray, shape_tail: tuple[int, ...]) -> None:
    if not isinstance(a, np.ndarray) or a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        got = getattr(a, "shape", type(a).__name__)
        expected = f"an array of shape (n, {', '.join(map(str, shape_tail))})" if shape_tail else "a 1-D array"
        raise DatasetError(f"{source}: {name}: expected {expected}, got {got}")


MAX_GYRO_RAD_S = math.radians(2000.0)    # the widest range of a MEMS gyro
MAX_FIELD_T = 1e-3                        # 1 mT: twenty times the Earth's field, iron and all
# the Earth's field (25-65 uT) written in another unit, by its magnitude: (low, high, unit, factor to T)
FIELD_UNITS = ((0.1, 1.0, "gauss", 1e-4), (10.0, 100.0, "uT", 1e-6), (1e4, 1e5, "nT", 1e-9))


def check_units(ds: Dataset) -> None:
    """Units told by magnitude, where a wrong one cannot be mistaken for data: angular rate above
    any gyro's range (deg/s given for rad/s), a specific force that is about 1 throughout (g for
    m/s^2), a field above 1 mT (gauss, uT or nT for T), latitude or longitude beyond +-pi
    (degrees for radians)."""
    src = ds.source
    rate = np.linalg.norm(ds.imu.gyro_rad_s, axis=1)
    p99 = float(np.percentile(rate, 99))
    if p99 > MAX_GYRO_RAD_S:
        raise DatasetError(f"{src}: imu.gyro_rad_s: 99th percentile of the rate {p99:.4g} is above any gyro's range "
                           f"({MAX_GYRO_RAD_S:.1f} rad/s = 2000 deg/s): expected rad/s; deg/s given? (times pi/180)")
    force = np.linalg.norm(ds.imu.accel_m_s2, axis=1)
    med = float(np.median(force))
    if 0.7 < med < 1.5 and float(force.max()) < 3.0:
        raise DatasetError(f"{src}: imu.accel_m_s2: the specific force is about {med:.3g} throughout: expected m/s^2 "
                           "(about 9.8 at rest); g given? (times 9.80665)")
    if ds.mag is not None and ds.mag.field_b_T.shape[0]:
        field = float(np.median(np.linalg.norm(ds.mag.field_b_T, axis=1)))
        if field > MAX_FIELD_T:
            guess = next((f"; {unit} given? (times {k:g})" for lo, hi, unit, k in FIELD_UNITS if lo <= field <= hi), "")
            raise DatasetError(f"{src}: mag.field_b_T: median field strength {field:.4g}: expected tesla (the Earth's "
                               f"field is 25e-6 to 65e-6 T){guess}")
    if ds.gnss is not None and ds.gnss.t_s.size:
        for name, a, limit in (("gnss.lat_rad", ds.gnss.lat_rad, math.pi / 2), ("gnss.lon_rad", ds.gnss.lon_rad, math.pi)):
            worst = float(np.max(np.abs(a)))
            if worst > limit + 1e-9:
                raise DatasetError(f"{src}: {name}: {worst:.6g} is beyond +-{limit:.4f}: expected radians; degrees "
                                   "given? (times pi/180)")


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
        raise DatasetError(f"{src}: imu.t_s: sample {i} (t = {float(imu.t_s[i]):.9g} s) does not come after "
                           f"sample {i - 1} (t = {float(imu.t_s[i - 1]):.9g} s)")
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
    check_units(ds)
