"""Helpers shared by the readers: rotations, frame constants, GPS time, rate and gap analysis.

Kept inside `insfusion.io` on purpose: the readers do not import the navigator's or the NumPy
reference's rotation code, so a convention mistake there is not silently copied into the data.
"""
from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import numpy as np

from ..dataset import Dataset, DatasetError, ImuData
from ..toml_file import read_bytes, read_text

__all__ = ["DatasetError", "C_NED_ENU", "C_FRD_FLU", "rot_rpy", "q_from_C", "C_from_q",
           "q_normalize", "euler_from_C", "gps_to_utc", "utc_to_gps", "find_gaps",
           "rate_line", "empty_imu", "UTC", "GPS_EPOCH", "datetime_from_ns",
           "check_known_options", "read_bytes", "read_text"]

UTC = dt.timezone.utc
GPS_EPOCH = dt.datetime(1980, 1, 6, tzinfo=UTC)

# NED <- ENU: swap the first two axes and flip the vertical (REP 103 world to ours).
C_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# FRD <- FLU: a half turn about the forward axis (REP 103 body to ours).
C_FRD_FLU = np.diag([1.0, -1.0, -1.0])


# --- rotations --------------------------------------------------------------------------------

def rot_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """C = Rz(yaw) Ry(pitch) Rx(roll): the ZYX (yaw, pitch, roll) rotation, angles in radians.

    Used both for q_nb from Euler angles and for a mounting given as roll, pitch, yaw of the IMU
    relative to the vehicle (the convention of a ROS static transform): v_vehicle = C v_imu."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def q_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with a non-negative scalar part (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def C_from_q(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of Hamilton quaternions (..., 4), scalar first."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    C = np.empty(q.shape[:-1] + (3, 3))
    C[..., 0, 0] = 1 - 2 * (y * y + z * z)
    C[..., 0, 1] = 2 * (x * y - w * z)
    C[..., 0, 2] = 2 * (x * z + w * y)
    C[..., 1, 0] = 2 * (x * y + w * z)
    C[..., 1, 1] = 1 - 2 * (x * x + z * z)
    C[..., 1, 2] = 2 * (y * z - w * x)
    C[..., 2, 0] = 2 * (x * z - w * y)
    C[..., 2, 1] = 2 * (y * z + w * x)
    C[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return C


def q_from_C(C: np.ndarray) -> np.ndarray:
    """Hamilton quaternions (..., 4), scalar first and non-negative, of rotation matrices."""
    C = np.asarray(C, dtype=float)
    flat = C.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, m in enumerate(flat):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        # pick the largest of 4w^2, 4x^2, 4y^2, 4z^2 for a well-conditioned square root
        cand = [tr, m[0, 0], m[1, 1], m[2, 2]]
        k = int(np.argmax(cand))
        if k == 0:
            s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
            q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif k == 1:
            s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
            q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif k == 2:
            s = 2.0 * math.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
            q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = 2.0 * math.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
            q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
        out[i] = q
    return q_normalize(out).reshape(C.shape[:-2] + (4,))


def euler_from_C(C: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw (ZYX) of C_nb matrices."""
    C = np.asarray(C, dtype=float)
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    pitch = np.arcsin(np.clip(-C[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(C[..., 1, 0], C[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


# --- time -------------------------------------------------------------------------------------

# UTC dates from which GPS time is ahead of UTC by one more second (IERS Bulletin C); the offset
# has been 18 s since 2017-01-01 and no leap second is announced after it.
_LEAP_DATES = [dt.datetime(y, m, 1, tzinfo=UTC) for y, m in (
    (1981, 7), (1982, 7), (1983, 7), (1985, 7), (1988, 1), (1990, 1), (1991, 1), (1992, 7),
    (1993, 7), (1994, 7), (1996, 1), (1997, 7), (1999, 1), (2006, 1), (2009, 1), (2012, 7),
    (2015, 7), (2017, 1))]


def _gps_minus_utc_at_utc(t: dt.datetime) -> int:
    return sum(1 for d in _LEAP_DATES if t >= d)


def gps_to_utc(week: int, sow: float) -> dt.datetime:
    """UTC of a GPS week and seconds of week (leap seconds applied; microsecond resolution)."""
    gps = GPS_EPOCH + dt.timedelta(weeks=int(week), seconds=float(sow))
    # GPS - UTC is looked up at the approximate UTC; exact except within seconds of a leap
    leap = _gps_minus_utc_at_utc(gps - dt.timedelta(seconds=_gps_minus_utc_at_utc(gps)))
    return gps - dt.timedelta(seconds=leap)


def utc_to_gps(t: dt.datetime) -> tuple[int, float]:
    """GPS week and seconds of week of a UTC time."""
    t = t.astimezone(UTC)
    gps = t + dt.timedelta(seconds=_gps_minus_utc_at_utc(t))
    delta = gps - GPS_EPOCH
    total_us = (delta.days * 86400 + delta.seconds) * 1_000_000 + delta.microseconds
    week, rest_us = divmod(total_us, 7 * 86400 * 1_000_000)
    return int(week), rest_us / 1e6


def datetime_from_ns(ns: int) -> dt.datetime:
    """UTC datetime of integer nanoseconds since the Unix epoch (truncated to microseconds)."""
    return dt.datetime(1970, 1, 1, tzinfo=UTC) + dt.timedelta(microseconds=int(ns) // 1000)


# --- rates and gaps ---------------------------------------------------------------------------

@dataclass
class Gaps:
    nominal_dt_s: float
    starts_s: np.ndarray    # time of the sample before each gap
    lengths_s: np.ndarray   # interval across each gap

    @property
    def count(self) -> int:
        return int(self.starts_s.size)


def find_gaps(t_s: np.ndarray, factor: float = 1.5) -> Gaps:
    """Intervals longer than `factor` times the median interval."""
    t_s = np.asarray(t_s, dtype=float)
    if t_s.size < 3:
        return Gaps(math.nan, np.zeros(0), np.zeros(0))
    steps = np.diff(t_s)
    nominal = float(np.median(steps))
    if not nominal > 0:     # mostly repeated stamps: no nominal rate to measure gaps against
        return Gaps(math.nan, np.zeros(0), np.zeros(0))
    idx = np.flatnonzero(steps > factor * nominal)
    return Gaps(nominal, t_s[idx], steps[idx])


def rate_line(name: str, t_s: np.ndarray, factor: float = 1.5) -> str:
    """One summary line: count, nominal rate, span and gaps of a time series."""
    n = int(np.size(t_s))
    if n == 0:
        return f"{name}: no samples"
    if n == 1:
        return f"{name}: 1 sample at t = {float(t_s[0]):.3f} s"
    g = find_gaps(t_s, factor)
    span = float(t_s[-1] - t_s[0])
    if math.isnan(g.nominal_dt_s):
        rate = (n - 1) / span if span > 0 else math.nan
        text = f"{name}: {n} samples, {rate:.3g} Hz over {span:.3f} s"
    else:
        text = (f"{name}: {n} samples, {1.0 / g.nominal_dt_s:.4g} Hz nominal (median interval "
                f"{g.nominal_dt_s * 1e3:.4g} ms), t = {float(t_s[0]):.3f} .. {float(t_s[-1]):.3f} s "
                f"({span:.3f} s)")
    if g.count:
        k = int(np.argmax(g.lengths_s))
        text += (f"; {g.count} gap(s) longer than {factor:g}x nominal, longest "
                 f"{g.lengths_s[k] * 1e3:.4g} ms after t = {g.starts_s[k]:.3f} s, "
                 f"{float(np.sum(g.lengths_s - g.nominal_dt_s)):.3f} s missing in all")
    else:
        text += "; no gaps"
    return text


def empty_imu() -> ImuData:
    return ImuData(t_s=np.zeros(0), gyro_rad_s=np.zeros((0, 3)), accel_m_s2=np.zeros((0, 3)))


def check_known_options(reader: str, options: dict, known: set[str]) -> None:
    unknown = sorted(set(options) - known)
    if unknown:
        raise DatasetError(f"{reader}: unknown option(s) {', '.join(unknown)}; it takes "
                           f"{', '.join(sorted(known))}")


def mounting_matrix(where: str, mounting_rpy_deg) -> np.ndarray:
    """C_vehicle_imu of a (roll, pitch, yaw) mounting in degrees, with a clear error."""
    try:
        values = [float(v) for v in mounting_rpy_deg]
    except (TypeError, ValueError):
        raise DatasetError(f"{where}: mounting_rpy_deg: expected three angles (roll, pitch, yaw) "
                           f"in degrees, got {mounting_rpy_deg!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise DatasetError(f"{where}: mounting_rpy_deg: expected three finite angles (roll, "
                           f"pitch, yaw) in degrees, got {mounting_rpy_deg!r}")
    return rot_rpy(*np.radians(values))


def fmt_vec(v, digits: int = 3) -> str:
    return "(" + ", ".join(f"{float(x):.{digits}f}" for x in v) + ")"


def apply_mounting(ds: Dataset, C_b_imu: np.ndarray, tag: str, how: str) -> None:
    """Rotate the IMU (and magnetometer, and the log's orientation) from IMU axes into the body.

    v_b = C_b_imu v_imu for rates, specific force and field; C_nb = C_n_imu C_b_imu^T."""
    ds.imu.gyro_rad_s = ds.imu.gyro_rad_s @ C_b_imu.T
    ds.imu.accel_m_s2 = ds.imu.accel_m_s2 @ C_b_imu.T
    if ds.mag is not None:
        ds.mag.field_b_T = ds.mag.field_b_T @ C_b_imu.T
    if ds.orientation is not None:
        C_n_imu = C_from_q(ds.orientation.q_nb)
        ds.orientation.q_nb = q_from_C(C_n_imu @ C_b_imu.T)
    ds.C_b_imu = C_b_imu if ds.C_b_imu is None else C_b_imu @ ds.C_b_imu
    ds.notes.append(f"{tag}: IMU-to-body rotation applied ({how}) to rates, specific force, "
                    f"magnetic field and the log's orientation")
