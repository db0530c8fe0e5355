"""Checks of a Dataset built in memory before it reaches an engine: shapes, finiteness and time
order, and units told by magnitude (degrees for radians, g for m/s^2, gauss, uT or nT for tesla),
each failure a DatasetError naming the array and the sample or what was found (readers check
their files)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .dataset import Dataset, DatasetError
from .vectors import row_norms


@dataclass(frozen=True)
class Field:
    """One array of a Dataset: its shape after the rows, whether NaN means "not given", and the
    magnitude beyond which a value cannot be a measurement (a corrupt sample, an overflow)."""
    sensor: str
    name: str
    tail: tuple[int, ...]
    nan_means_missing: bool
    limit: float
    unit: str
    positive: bool = False


MAX_TIME_S = 1e10   # 300 years: beyond it a time is a corrupt number, in any clock

FIELDS = (
    Field("imu", "t_s", (), False, MAX_TIME_S, "s"),
    Field("imu", "gyro_rad_s", (3,), False, 100.0, "rad/s"),
    Field("imu", "accel_m_s2", (3,), False, 2000.0, "m/s^2"),
    Field("gnss", "t_s", (), False, MAX_TIME_S, "s"),
    Field("gnss", "lat_rad", (), False, math.inf, "rad"),      # the range: check_units
    Field("gnss", "lon_rad", (), False, math.inf, "rad"),
    Field("gnss", "height_m", (), False, 1e6, "m"),
    Field("gnss", "vel_ned_m_s", (3,), True, 1e4, "m/s"),
    Field("gnss", "std_ned_m", (3,), True, 1e6, "m", positive=True),
    Field("gnss", "std_vel_m_s", (), True, 1e4, "m/s", positive=True),
    Field("mag", "t_s", (), False, MAX_TIME_S, "s"),
    Field("mag", "field_b_T", (3,), False, 1e-2, "T"),
)


def _check_field(source: str, f: Field, a, n: int | None) -> int:
    """Type, dtype, shape and rows (n: those of the sensor's t_s) of one array; its row count."""
    name = f"{f.sensor}.{f.name}"
    shape = f"(n, {', '.join(map(str, f.tail))})" if f.tail else "(n,)"
    if not isinstance(a, np.ndarray):
        raise DatasetError(f"{source}: {name}: expected a numpy array of shape {shape}, got {type(a).__name__}")
    if a.dtype.kind not in "fiu":
        raise DatasetError(f"{source}: {name}: expected real numbers, got an array of dtype {a.dtype}")
    if a.ndim != 1 + len(f.tail) or a.shape[1:] != f.tail:
        raise DatasetError(f"{source}: {name}: expected an array of shape {shape}, got {a.shape}")
    if n is not None and a.shape[0] != n:
        raise DatasetError(f"{source}: {name}: has {a.shape[0]} rows, {f.sensor}.t_s has {n}")
    return a.shape[0]


def _rows(a: np.ndarray) -> np.ndarray:
    return a.reshape(a.shape[0], int(np.prod(a.shape[1:]))).astype(float, copy=False)   # also with no rows


def _check_finite(source: str, f: Field, a: np.ndarray) -> None:
    """Finite, or NaN where that means "not given"; the first bad sample named."""
    rows = _rows(a)
    ok = np.isfinite(rows) | (np.isnan(rows) if f.nan_means_missing else False)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0]) // ok.shape[1]   # the first bad cell's row (row-major)
        raise DatasetError(f"{source}: {f.sensor}.{f.name}: sample {i} is not finite")


def _check_magnitude(source: str, f: Field, a: np.ndarray) -> None:
    """Within the field's limit, positive where a 1-sigma (NaN, "not given", passes)."""
    rows = _rows(a)
    with np.errstate(invalid="ignore"):
        wild = (np.abs(rows) > f.limit) | ((rows <= 0.0) if f.positive else False)
    if wild.any():
        i = int(np.flatnonzero(wild)[0]) // wild.shape[1]   # the first bad cell's row (row-major)
        v = ", ".join(f"{x:.6g}" for x in rows[i])
        what = "positive values" if f.positive else "magnitudes"
        raise DatasetError(f"{source}: {f.sensor}.{f.name}: sample {i} is ({v}): expected {what} up to "
                           f"{f.limit:g} {f.unit}")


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
    rate = row_norms(ds.imu.gyro_rad_s)
    p99 = float(np.percentile(rate, 99))
    if p99 > MAX_GYRO_RAD_S:
        raise DatasetError(f"{src}: imu.gyro_rad_s: 99th percentile of the rate {p99:.4g} is above any gyro's range "
                           f"({MAX_GYRO_RAD_S:.1f} rad/s = 2000 deg/s): expected rad/s; deg/s given? (times pi/180)")
    force = row_norms(ds.imu.accel_m_s2)
    med = float(np.median(force))
    if 0.7 < med < 1.5 and float(force.max()) < 3.0:
        raise DatasetError(f"{src}: imu.accel_m_s2: the specific force is about {med:.3g} throughout: expected m/s^2 "
                           "(about 9.8 at rest); g given? (times 9.80665)")
    if ds.mag is not None and ds.mag.field_b_T.shape[0]:
        field = float(np.median(row_norms(ds.mag.field_b_T)))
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


MAX_LEVER_ARM_M = 1000.0   # the antenna's offset from the IMU: beyond a ship's length, a corrupt number


def _check_initial(ds: Dataset) -> None:
    """The dataset's initial state and lever arm within what a navigation on the Earth can start
    from; the limits of the GNSS fields (FIELDS) where they apply."""
    src, i = ds.source, ds.initial
    arm = np.asarray(ds.lever_arm_b_m, dtype=float)
    if arm.shape != (3,) or not np.all(np.isfinite(arm)) or np.any(np.abs(arm) > MAX_LEVER_ARM_M):
        raise DatasetError(f"{src}: GNSS lever arm {arm.tolist()} m: expected 3 finite numbers within "
                           f"+-{MAX_LEVER_ARM_M:g} m (body frame, from the IMU to the antenna)")
    if i is None:
        return
    lat, lon = math.degrees(i.lat_rad), math.degrees(i.lon_rad)
    if not abs(lat) < 90.0 or not abs(lon) <= 360.0:
        raise DatasetError(f"{src}: initial state: latitude {lat:.9g}, longitude {lon:.9g} deg: expected a latitude "
                           "strictly within +-90 deg (the NED frame has no north at a pole) and a longitude within "
                           "+-360 deg")
    checks = [("height_m", np.array([i.height_m]), 1, 1e6), ("vel_ned_m_s", np.asarray(i.vel_ned_m_s, float), 3, 1e4),
              ("euler_rad", np.asarray(i.euler_rad, float), 3, 4.0 * math.pi)]     # beyond: degrees given?
    for name, v, size, limit in checks:
        if v.size != size or not np.all(np.isfinite(v)) or np.any(np.abs(v) > limit):
            raise DatasetError(f"{src}: initial state: {name} {v.tolist()}: expected finite values within "
                               f"+-{limit:.4g}")
    for name in ("std_position_m", "std_velocity_m_s", "std_roll_pitch_rad", "std_yaw_rad"):
        sigma = getattr(i, name)
        if sigma is not None and not (math.isfinite(sigma) and sigma > 0.0):
            raise DatasetError(f"{src}: initial state: {name} {sigma}: expected a positive 1-sigma")


def check_dataset(ds: Dataset) -> None:
    """Types, shapes, finiteness, magnitudes and time order of a Dataset built in memory (readers
    check their files); units told by magnitude (check_units) before any sample is called wild."""
    src = ds.source
    fields = [f for f in FIELDS if getattr(ds, f.sensor) is not None]
    rows = {}
    for f in fields:
        a = getattr(getattr(ds, f.sensor), f.name)
        rows[f.sensor] = _check_field(src, f, a, rows.get(f.sensor))
    if rows["imu"] < 2:
        raise DatasetError(f"{src}: imu: expected at least 2 samples, got {rows['imu']}")
    imu = ds.imu
    for name, flags in (("imu.gyro_clipped", imu.gyro_clipped), ("imu.accel_clipped", imu.accel_clipped)):
        if flags is not None and (np.shape(flags) != (rows["imu"], 3) or np.asarray(flags).dtype != bool):
            raise DatasetError(f"{src}: {name}: expected a bool array of shape ({rows['imu']}, 3) or None, got "
                               f"{np.asarray(flags).dtype} {np.shape(flags)}")
    arrays = [(f, getattr(getattr(ds, f.sensor), f.name)) for f in fields]
    for f, a in arrays:
        _check_finite(src, f, a)
    check_units(ds)
    for f, a in arrays:
        _check_magnitude(src, f, a)
    _check_initial(ds)
    steps = np.diff(imu.t_s)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DatasetError(f"{src}: imu.t_s: sample {i} (t = {float(imu.t_s[i]):.9g} s) does not come after "
                           f"sample {i - 1} (t = {float(imu.t_s[i - 1]):.9g} s)")
    for sensor in ("gnss", "mag"):
        part = getattr(ds, sensor)
        if part is not None and np.any(np.diff(part.t_s) < 0):
            i = int(np.flatnonzero(np.diff(part.t_s) < 0)[0]) + 1
            raise DatasetError(f"{src}: {sensor}.t_s: sample {i} (t = {float(part.t_s[i]):.9g} s) comes before "
                               f"sample {i - 1} (t = {float(part.t_s[i - 1]):.9g} s): time goes backwards")
