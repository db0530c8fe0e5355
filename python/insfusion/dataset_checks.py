"""Checks of a Dataset built in memory before it reaches an engine: shapes, finiteness and time
order, each failure a DatasetError naming the array and the sample (readers check their files)."""
from __future__ import annotations

import numpy as np

from .dataset import Dataset, DatasetError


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
