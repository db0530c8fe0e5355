"""KF-GINS text formats, both ways: IMU increments, GNSS positions, .nav trajectories, config.

Files (whitespace or comma separated, one record a line, no header; FORMATS.md):

- IMU: `time` (GPS seconds of week), `dtheta_x dtheta_y dtheta_z` (rad), `dvel_x dvel_y dvel_z`
  (m/s), increments over the interval ending at `time`, body forward-right-down; an optional
  8th column (odometer) is ignored. Read into mean rates: increment / interval, the interval
  being the time since the previous record (the first record's: the nominal, median, one), so
  that the engine's rate x interval gives back each increment once, as KF-GINS applies it, also
  after a gap (a record of `max_dt_s`, 0.1 s, or more is noted; what the logger did not record
  there is the increment variance's business, docs/algorithm.md §8). The writer inverts exactly
  that rule.
- GNSS, 7 columns: `time lat lon height std_n std_e std_d` (deg, deg, m ellipsoidal, m).
  13 columns add the NED velocity and its 1-sigma. KF-GINS's own loader takes the position std
  from columns 8-10 of a 13-column line, i.e. `time lat lon h vn ve vd std_n std_e std_d
  std_vn std_ve std_vd`; that is what the writer writes and what the reader assumes, unless the
  numbers say otherwise (velocity columns hold negative values, std columns cannot) or
  `gnss_layout="std_first"` is passed for files with the std before the velocity.
- .nav (result or truth), 11 columns: `week time lat lon height vn ve vd roll pitch yaw`
  (deg, m, m/s, deg; yaw written 0-360).
- IMU-error (13 columns) and state-std (22 columns) outputs: `read_imu_error`, `read_state_std`
  return their columns as arrays, in SI units.
- Configuration (`kf-gins.yaml`): `read_kfgins(config=...)` takes the file paths, the processing
  window (`starttime`, `endtime`), the initial state and its std, and `antlever`;
  `write_kfgins` writes a configuration that runs the written files in KF-GINS.

Time: t_s = 0 is the whole GPS second at or before the first IMU record, so start_time_utc is
exact; the GPS week comes from `gps_week=`, from a .nav file's week column, or is unknown (then
week 0 is assumed and `Dataset.start_time_assumed` is set).
"""
from __future__ import annotations

import datetime as dt
import math
import re
from pathlib import Path

import numpy as np

from ..dataset import Dataset, GnssData, ImuData, InitialState, Trajectory, check_lat_lon, check_times
from ..dataset_checks import MAX_TIME_S
from ..numbers_csv import read_numbers
from ._common import (UTC, DatasetError, empty_imu, fmt_vec, gps_to_utc, rate_line, read_bytes, read_text,
                      utc_to_gps)

MGAL = 1e-5     # m/s^2
PPM = 1e-6


def read_table(path: str | Path, allowed: tuple[int, ...], what: str) -> np.ndarray:
    """Numbers of a whitespace/comma separated file whose lines all have one of `allowed` counts.

    Blank lines and lines starting with # or % are skipped. Errors name the file and line."""
    path = Path(path)
    raw = read_bytes(path, DatasetError)
    first_line = _FIRST_LINE.search(raw)
    first = first_line.group() if first_line else b""
    ncol = len(first.replace(b",", b" ").split())
    if first[:1] not in b"#%" and ncol in allowed:
        data = _read_table_fast(raw, first, ncol)
        if data is not None and np.all(np.isfinite(data)):
            return data
    rows = []
    ncol = None
    for lineno, line in enumerate(raw.decode("utf-8", errors="replace").splitlines(), start=1):
        s = line.strip()
        if not s or s[0] in "#%":
            continue
        cells = s.replace(",", " ").replace("\t", " ").split()
        if ncol is None:
            if len(cells) not in allowed:
                raise DatasetError(f"{path}: line {lineno}: {len(cells)} values; a KF-GINS {what} "
                                   f"file has {' or '.join(map(str, allowed))} per line")
            ncol = len(cells)
        elif len(cells) != ncol:
            raise DatasetError(f"{path}: line {lineno}: {len(cells)} values, expected {ncol} like "
                               f"the lines before (KF-GINS {what} file)")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise DatasetError(f"{path}: line {lineno}: expected numbers, got {bad!r}") from None
    if ncol is None:
        raise DatasetError(f"{path}: no data lines (expected a KF-GINS {what} file)")
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        i = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise DatasetError(f"{path}: data row {i + 1}: not a finite number")
    return data


_FIRST_LINE = re.compile(rb"\S.*")
# what the line reader takes for one separator: a run of spaces, tabs, commas (and a CR)
_SEPARATOR_RUN = re.compile(rb"[ \t,\r]+")
_LINE_EDGE = re.compile(rb" ?\n ?")


def _read_table_fast(raw: bytes, first: bytes, ncol: int) -> np.ndarray | None:
    """The table of a file's bytes `raw` through polars; None for anything it cannot vouch for (a
    comment or blank line, a short or long line, a cell that is not a number), which the line
    reader then names.

    A file split by single spaces (as the writer writes it) is read as it is: any other spacing
    there is an empty cell to polars, or a parse error. Then, or when the first data line `first`
    holds a tab or a comma, the separators are brought to one space each and polars reads that."""
    if b"\t" not in first and b"," not in first:
        data = read_numbers(raw, ncol, separator=" ", header=False)
        if data is not None and np.all(np.isfinite(data)):
            return data
    raw = _LINE_EDGE.sub(b"\n", _SEPARATOR_RUN.sub(b" ", raw)).strip(b" \n")
    return read_numbers(raw, ncol, separator=" ", header=False)


def _is_float(c: str) -> bool:
    try:
        float(c)
        return True
    except ValueError:
        return False


# beyond these a time column holds a corrupt number (and no datetime the date): the limit of
# dataset_checks for times, and the GPS weeks that fit in it
MAX_GPS_WEEK = 16000


def _check_time_column(path, t, strictly=True):
    """Times within +-MAX_TIME_S that increase (strictly for the IMU); names the first bad row."""
    bad = np.flatnonzero(np.abs(t) > MAX_TIME_S)
    if bad.size:
        raise DatasetError(f"{path}: data row {int(bad[0]) + 1}: time {float(t[bad[0]]):.9g} s: expected "
                           f"GPS seconds of week (within +-{MAX_TIME_S:g} s)")
    check_times(path, t, strictly, where=lambda i: f"data row {i + 1}")


def imu_intervals(t: np.ndarray) -> np.ndarray:
    """The interval each IMU record covers (the rule of the reader and the writer): the time since
    the previous record, the nominal (median) one for the first."""
    steps = np.diff(t)
    dt_ = np.empty_like(t)
    dt_[0] = float(np.median(steps)) if steps.size else 0.01
    dt_[1:] = steps
    return dt_


# --- IMU ---------------------------------------------------------------------------------------

def read_imu_file(path: str | Path, max_dt_s: float = 0.1):
    """(sow, gyro_rad_s, accel_m_s2, notes) of a KF-GINS IMU file."""
    path = Path(path)
    d = read_table(path, (7, 8), "IMU")
    t = d[:, 0]
    _check_time_column(path, t)
    if d.shape[0] < 2:
        raise DatasetError(f"{path}: one IMU record; expected a stream")
    dt_ = imu_intervals(t)
    notes = [f"kf-gins: IMU {path.name}: increments / interval -> mean rates (interval = time "
             f"since the previous record; the first record's the nominal {np.median(np.diff(t)) * 1e3:.4g} ms)"]
    if d.shape[1] == 8:
        notes.append(f"kf-gins: IMU {path.name}: 8th column (odometer) ignored")
    long = np.flatnonzero(np.diff(t) >= max_dt_s)
    if long.size:
        notes.append(f"kf-gins: IMU {path.name}: {long.size} interval(s) of {max_dt_s:g} s or "
                     f"more (longest {np.diff(t).max():.3f} s): each such record's increment counts "
                     f"once over its whole interval, as KF-GINS applies it")
    return t, d[:, 1:4] / dt_[:, None], d[:, 4:7] / dt_[:, None], notes


def write_imu_file(path: str | Path, sow: np.ndarray, gyro_rad_s: np.ndarray,
                   accel_m_s2: np.ndarray) -> Path:
    path = Path(path)
    dt_ = imu_intervals(np.asarray(sow, dtype=float))
    table = np.column_stack([sow, gyro_rad_s * dt_[:, None], accel_m_s2 * dt_[:, None]])
    np.savetxt(path, table, fmt="%.17g", delimiter=" ")
    return path


# --- GNSS --------------------------------------------------------------------------------------

def read_gnss_file(path: str | Path, layout: str = "auto"):
    """(sow, lat_rad, lon_rad, h, vel_ned (M,3) or NaN, std_ned (M,3), std_vel (M,), notes)."""
    path = Path(path)
    if layout not in ("auto", "kfgins", "std_first"):
        raise DatasetError(f"{path}: gnss_layout: expected auto, kfgins or std_first, got {layout!r}")
    d = read_table(path, (7, 13), "GNSS")
    t = d[:, 0]
    _check_time_column(path, t)
    m = d.shape[0]
    notes = []
    if d.shape[1] == 7:
        std = d[:, 4:7]
        vel = np.full((m, 3), math.nan)
        std_v = np.full(m, math.nan)
        notes.append(f"kf-gins: GNSS {path.name}: 7 columns (position and its std; no velocity)")
    else:
        a, b = d[:, 4:7], d[:, 7:10]
        if layout == "auto":
            if np.any(a < 0) and not np.any(b < 0):
                layout = "kfgins"
            elif np.any(b < 0) and not np.any(a < 0):
                layout = "std_first"
            else:
                layout = "kfgins"
                notes.append(f"kf-gins: GNSS {path.name}: 13 columns, layout not evident from "
                             f"the signs; assumed KF-GINS's (velocity before the std)")
        vel, std = (a, b) if layout == "kfgins" else (b, a)
        vstd = d[:, 10:13]
        _check_std(path, "velocity", vstd)
        largest = np.max(vstd, axis=1)
        std_v = largest * np.sqrt(np.mean((vstd / largest[:, None]) ** 2, axis=1))   # RMS, no overflow
        if np.any(np.ptp(vstd, axis=1) > 1e-12 * np.maximum(1.0, largest)):
            notes.append(f"kf-gins: GNSS {path.name}: per-axis velocity std differ; kept as their "
                         f"RMS (the dataset has one velocity std)")
        notes.append(f"kf-gins: GNSS {path.name}: 13 columns, layout "
                     f"{'time lat lon h vn ve vd std_n std_e std_d std_v*' if layout == 'kfgins' else 'time lat lon h std_n std_e std_d vn ve vd std_v*'}")
    _check_std(path, "position", std)
    check_lat_lon(path, d[:, 1], d[:, 2], where=lambda i: f"data row {i + 1}")
    return t, np.radians(d[:, 1]), np.radians(d[:, 2]), d[:, 3].copy(), vel, std, std_v, notes


def _check_std(path: Path, what: str, std: np.ndarray) -> None:
    bad = np.flatnonzero(~np.all(std > 0, axis=1))
    if bad.size:
        raise DatasetError(f"{path}: data row {int(bad[0]) + 1}: {what} std must be positive, "
                           f"got {std[bad[0]].tolist()}")


def write_gnss_file(path: str | Path, sow, gnss: GnssData, std_ned_m_default=None) -> Path:
    """7 columns, or 13 (KF-GINS order) when any fix has a velocity."""
    path = Path(path)
    std = gnss.std_ned_m.copy()
    if np.isnan(std).any():
        if std_ned_m_default is None:
            raise DatasetError(f"{path}: the GNSS fixes lack a position std, which a KF-GINS "
                               f"GNSS file must have; pass std_ned_m_default=(n, e, d) in metres")
        std = np.where(np.isnan(std), np.broadcast_to(np.asarray(std_ned_m_default, float), std.shape), std)
    cols = [np.asarray(sow, float), np.degrees(gnss.lat_rad), np.degrees(gnss.lon_rad), gnss.height_m]
    has_vel = np.isfinite(gnss.vel_ned_m_s).all(axis=1)
    if has_vel.any():
        if not has_vel.all():
            raise DatasetError(f"{path}: {int((~has_vel).sum())} fixes have no velocity and the "
                               f"others do; a 13-column KF-GINS file needs it on every line")
        sv = gnss.std_vel_m_s
        if np.isnan(sv).any():
            raise DatasetError(f"{path}: velocity std missing; a 13-column KF-GINS GNSS file needs it")
        table = np.column_stack(cols + [gnss.vel_ned_m_s, std, sv, sv, sv])
    else:
        table = np.column_stack(cols + [std])
    np.savetxt(path, table, fmt="%.17g", delimiter=" ")
    return path


# --- .nav --------------------------------------------------------------------------------------

def read_nav_file(path: str | Path):
    """(week (N,), sow (N,), lat_rad, lon_rad, h, vel_ned, euler_rad) of an 11-column .nav file."""
    path = Path(path)
    d = read_table(path, (11,), ".nav")
    bad = np.flatnonzero((d[:, 0] < 0) | (d[:, 0] > MAX_GPS_WEEK) | (d[:, 0] != np.round(d[:, 0])))
    if bad.size:
        raise DatasetError(f"{path}: data row {int(bad[0]) + 1}: GPS week {float(d[bad[0], 0]):.9g}: "
                           f"expected a whole number 0 to {MAX_GPS_WEEK}")
    _check_time_column(path, d[:, 1], strictly=False)
    euler = np.radians(d[:, 8:11])
    euler[:, 2] = np.angle(np.exp(1j * euler[:, 2]))   # yaw 0..360 on disk -> (-pi, pi]
    return d[:, 0], d[:, 1], np.radians(d[:, 2]), np.radians(d[:, 3]), d[:, 4].copy(), d[:, 5:8].copy(), euler


def write_nav_file(path: str | Path, traj: Trajectory, start_time_utc: dt.datetime,
                   week: int | None = None) -> Path:
    """Write a Trajectory as KF-GINS .nav (week, SOW, deg, m, m/s, deg with yaw 0-360)."""
    path = Path(path)
    w0, sow0 = utc_to_gps(start_time_utc)
    sow = sow0 + traj.t_s
    weeks = np.full(traj.t_s.size, w0 if week is None else week, dtype=float)
    if week is None:
        weeks += np.floor(sow / 604800.0)
    sow = np.mod(sow, 604800.0)
    eul = np.degrees(traj.euler_rad).copy()
    eul[:, 2] = np.mod(eul[:, 2], 360.0)
    table = np.column_stack([weeks, sow, np.degrees(traj.lat_rad), np.degrees(traj.lon_rad),
                             traj.height_m, traj.vel_ned_m_s, eul])
    np.savetxt(path, table, fmt=["%d"] + ["%.17g"] * 10, delimiter=" ")
    return path


def read_nav_trajectory(path: str | Path, t0_sow: float) -> tuple[Trajectory, np.ndarray]:
    week, sow, lat, lon, h, vel, eul = read_nav_file(path)
    return Trajectory(t_s=sow - t0_sow, lat_rad=lat, lon_rad=lon, height_m=h, vel_ned_m_s=vel,
                      euler_rad=eul), week


# --- IMU-error and std outputs -----------------------------------------------------------------

def read_imu_error(path: str | Path) -> dict[str, np.ndarray]:
    """KF-GINS IMU-error output (13 columns) in SI: gyro bias rad/s, accel bias m/s^2, scales."""
    d = read_table(path, (13,), "IMU-error")
    return {"sow": d[:, 0], "gyro_bias_rad_s": np.radians(d[:, 1:4]) / 3600.0,
            "accel_bias_m_s2": d[:, 4:7] * MGAL, "gyro_scale": d[:, 7:10] * PPM,
            "accel_scale": d[:, 10:13] * PPM}


def read_state_std(path: str | Path) -> dict[str, np.ndarray]:
    """KF-GINS state-std output (22 columns) in SI units."""
    d = read_table(path, (22,), "state-std")
    return {"sow": d[:, 0], "std_position_ned_m": d[:, 1:4], "std_velocity_ned_m_s": d[:, 4:7],
            "std_euler_rad": np.radians(d[:, 7:10]), "std_gyro_bias_rad_s": np.radians(d[:, 10:13]) / 3600.0,
            "std_accel_bias_m_s2": d[:, 13:16] * MGAL, "std_gyro_scale": d[:, 16:19] * PPM,
            "std_accel_scale": d[:, 19:22] * PPM}


# --- configuration -----------------------------------------------------------------------------

def _yaml(path: Path) -> dict:
    import yaml
    text = read_text(path, DatasetError, "a KF-GINS YAML configuration")
    try:
        cfg = _load_yaml(yaml, text)
    except yaml.YAMLError as exc:
        raise DatasetError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(cfg, dict) or not cfg.get("imupath"):
        raise DatasetError(f"{path}: not a KF-GINS configuration (no imupath naming the IMU file)")
    return cfg


# YAML 1.2's exponent floats that YAML 1.1 (PyYAML) reads as strings, without a dot or without the
# exponent's sign (6e-1, 1.5e2, 1e7): KF-GINS's yaml-cpp reads them as numbers
_FLOAT_WITHOUT_DOT = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)[eE][-+]?[0-9]+$")


def _loader(yaml, base):
    """`base` (a PyYAML safe loader) that also reads those YAML 1.2 floats as floats."""
    class KfginsLoader(base):
        pass
    KfginsLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_WITHOUT_DOT, list("-+.0123456789"))
    return KfginsLoader


def _load_yaml(yaml, text: str):
    """The document, by libyaml's safe loader where PyYAML has it (its wheels do): 1 ms for a
    KF-GINS configuration against 10 ms in pure Python. A document it refuses is read again in pure
    Python, whose error shows the line and names the character or alias (libyaml's gives only the
    position), and whose reading stands if it accepts the document. Both read 6e-1 as KF-GINS does."""
    fast = getattr(yaml, "CSafeLoader", None)
    if fast is not None:
        try:
            return yaml.load(text, Loader=_loader(yaml, fast))
        except yaml.YAMLError:
            pass
    return yaml.load(text, Loader=_loader(yaml, yaml.SafeLoader))


def _finite(x) -> bool:
    """x is a YAML number (not a boolean) that is a finite float."""
    try:
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
    except OverflowError:       # an integer beyond the float range
        return False


def _cfg_vec(path, cfg, key, n=3):
    v = cfg.get(key)
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != n or not all(_finite(x) for x in v):
        raise DatasetError(f"{path}: {key}: expected a list of {n} finite numbers, got {v!r}")
    return np.asarray(v, dtype=float)


def _resolve(cfg_path: Path, p: str) -> Path:
    q = Path(p)
    if q.is_absolute() or q.exists():
        return q
    for base in (cfg_path.parent, cfg_path.parent.parent):
        if (base / q).exists():
            return base / q
    return cfg_path.parent / q


def _cfg_file(cfg_path: Path, cfg: dict, key: str) -> Path | None:
    """The file that `key` of the configuration names (None when absent or empty); a value that
    is not a file name or names no file is the configuration's error, and says so."""
    value = cfg.get(key)
    if not value:
        return None
    if not isinstance(value, str):
        raise DatasetError(f"{cfg_path}: {key}: expected a file name, got {value!r}")
    file = _resolve(cfg_path, value)
    if not file.is_file():
        raise DatasetError(f"{cfg_path}: {key}: {file}: no such file")
    return file


# --- dataset level -----------------------------------------------------------------------------

def read_kfgins(imu: str | Path | None = None, gnss: str | Path | None = None,
                truth: str | Path | None = None, *, config: str | Path | None = None,
                gps_week: int | None = None, start_time_utc: dt.datetime | None = None,
                lever_arm_b_m=None, gnss_layout: str = "auto", max_dt_s: float = 0.1,
                crop_to_config: bool = True, read_truth: bool = True) -> Dataset:
    """Read KF-GINS files (any of IMU, GNSS, .nav truth; or a configuration naming them; its
    truthpath only when read_truth)."""
    notes: list[str] = []
    initial = None
    window = None
    settings, settings_source = None, ""
    if config is not None:
        cfg_path = Path(config)
        cfg = _yaml(cfg_path)
        imu = imu or _cfg_file(cfg_path, cfg, "imupath")
        if gnss is None:
            gnss = _cfg_file(cfg_path, cfg, "gnsspath")
        if truth is None and read_truth:   # truthpath: insfusion's addition; KF-GINS ignores it
            truth = _cfg_file(cfg_path, cfg, "truthpath")
        if lever_arm_b_m is None and cfg.get("antlever") is not None:
            lever_arm_b_m = _cfg_vec(cfg_path, cfg, "antlever")
            notes.append(f"kf-gins: lever arm {fmt_vec(lever_arm_b_m)} m from {cfg_path.name} antlever")
        st, et = cfg.get("starttime"), cfg.get("endtime")
        if crop_to_config and _finite(st):
            if abs(st) > MAX_TIME_S:
                raise DatasetError(f"{cfg_path}: starttime: {float(st):.9g} s: expected GPS seconds of week "
                                   f"(within +-{MAX_TIME_S:g} s)")
            window = (float(st), float(et) if _finite(et) and et > 0 else math.inf)
        pos, vel, att = (_cfg_vec(cfg_path, cfg, k) for k in ("initpos", "initvel", "initatt"))
        if pos is not None and vel is not None and att is not None:
            ps, vs, as_ = (_cfg_vec(cfg_path, cfg, k) for k in ("initposstd", "initvelstd", "initattstd"))
            initial = InitialState(
                lat_rad=math.radians(pos[0]), lon_rad=math.radians(pos[1]), height_m=float(pos[2]),
                vel_ned_m_s=vel, euler_rad=np.radians(att),
                std_position_m=None if ps is None else float(np.max(ps)),
                std_velocity_m_s=None if vs is None else float(np.max(vs)),
                std_roll_pitch_rad=None if as_ is None else math.radians(float(np.max(as_[:2]))),
                std_yaw_rad=None if as_ is None else math.radians(float(as_[2])))
            notes.append(f"kf-gins: initial state from {cfg_path.name} (initpos/initvel/initatt; "
                         f"per-axis std reduced to their maximum)")
        settings, settings_source = imu_settings_from_kfgins(cfg_path, cfg)
    if imu is None and gnss is None and truth is None:
        raise DatasetError("kf-gins: nothing to read: give imu=, gnss=, truth= or config=")
    sow_imu = gyro = accel = None
    if imu is not None:
        sow_imu, gyro, accel, n = read_imu_file(imu, max_dt_s)
        notes += n
    g = None
    if gnss is not None:
        g = read_gnss_file(gnss, gnss_layout)
        notes += g[-1]
    nav = None
    if truth is not None:
        nav = read_nav_file(truth)
        if gps_week is None and np.any(nav[0] > 0):
            gps_week = int(nav[0][0])
            notes.append(f"kf-gins: GPS week {gps_week} from the .nav file's week column")
    firsts = [x[0] for x in (sow_imu, None if g is None else g[0], None if nav is None else nav[1])
              if x is not None and len(x)]
    t0 = math.floor(window[0] if window else min(firsts))
    if window:
        if sow_imu is not None:
            k = (sow_imu >= window[0]) & (sow_imu <= window[1])
            if (~k).any():
                notes.append(f"kf-gins: {int((~k).sum())} IMU records outside the configuration's "
                             f"window [{window[0]:g}, {window[1]:g}] s dropped")
            sow_imu, gyro, accel = sow_imu[k], gyro[k], accel[k]
        if g is not None:
            k = (g[0] >= window[0]) & (g[0] <= window[1])
            if (~k).any():
                notes.append(f"kf-gins: {int((~k).sum())} GNSS fixes outside the window dropped")
            g = tuple(x[k] if isinstance(x, np.ndarray) else x for x in g)
    if sow_imu is not None:
        imu_data = ImuData(t_s=sow_imu - t0, gyro_rad_s=gyro, accel_m_s2=accel)
        notes.append("kf-gins: " + rate_line("IMU", imu_data.t_s))
    else:
        imu_data = empty_imu()
        notes.append("kf-gins: no IMU file: the dataset has no IMU samples")
    gnss_data = None
    if g is not None:
        sow, lat, lon, h, vel, std, std_v, _ = g
        gnss_data = GnssData(t_s=sow - t0, lat_rad=lat, lon_rad=lon, height_m=h,
                             vel_ned_m_s=vel, std_ned_m=std, std_vel_m_s=std_v)
        notes.append("kf-gins: " + rate_line("GNSS", gnss_data.t_s))
    traj = None
    if nav is not None:
        week, sow, lat, lon, h, vel, eul = nav
        traj = Trajectory(t_s=sow - t0, lat_rad=lat, lon_rad=lon, height_m=h, vel_ned_m_s=vel,
                          euler_rad=eul)
        notes.append(f"kf-gins: truth from {Path(truth).name} ({sow.size} epochs; yaw 0-360 deg "
                     f"on disk -> (-180, 180])")
    assumed = False
    if start_time_utc is not None:
        start = (start_time_utc if start_time_utc.tzinfo else start_time_utc.replace(tzinfo=UTC)).astimezone(UTC)
        notes.append(f"kf-gins: start_time_utc given by the caller: {start.isoformat()}")
    else:
        week = 0 if gps_week is None else int(gps_week)
        start = gps_to_utc(week, t0)
        if gps_week is None:
            assumed = True
            notes.append("kf-gins: times are GPS seconds of week and the week is unknown: GPS week "
                         "0 assumed, start_time_utc is NOT a real date (pass gps_week= or "
                         "start_time_utc= for the magnetic model)")
        else:
            notes.append(f"kf-gins: t_s = 0 is GPS week {week}, {t0:.0f} s (UTC {start.isoformat()})")
    lever = np.zeros(3) if lever_arm_b_m is None else np.asarray(lever_arm_b_m, dtype=float)
    src = str(config if config is not None else imu if imu is not None else gnss if gnss is not None else truth)
    return Dataset(imu=imu_data, start_time_utc=start, gnss=gnss_data, truth=traj,
                   lever_arm_b_m=lever, initial=initial, source=src, notes=notes,
                   start_time_assumed=assumed, sensor_settings=settings, sensor_settings_source=settings_source)


def write_kfgins(ds: Dataset, folder: str | Path, *, imu_name: str = "IMU.txt",
                 gnss_name: str = "GNSS.txt", truth_name: str = "truth.nav",
                 config_name: str = "kf-gins.yaml", std_ned_m_default=None,
                 sensors=None, imunoise: dict | None = None) -> dict[str, Path]:
    """Write a Dataset as KF-GINS files plus a configuration that runs them.

    Times are GPS seconds of week of start_time_utc + t_s. sensors: the insfusion Config whose
    [imu] describes the data (for a simulated dataset, the one it was simulated with); from it
    come KF-GINS's `imunoise` table and the initial bias and scale-factor 1-sigma
    (`kfgins_imu_noise`). imunoise overrides entries of that table (arw deg/sqrt(h), vrw
    m/s/sqrt(h), gbstd deg/h, abstd mGal, gsstd, asstd ppm, corrtime h). With neither, the file
    says that its noise is a placeholder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    week, sow0 = utc_to_gps(ds.start_time_utc)
    out: dict[str, Path] = {}
    if ds.imu.t_s.size:
        if np.any(np.diff(ds.imu.t_s) <= 0):
            raise DatasetError(f"{folder / imu_name}: IMU times must increase")
        out["imu"] = write_imu_file(folder / imu_name, sow0 + ds.imu.t_s, ds.imu.gyro_rad_s,
                                    ds.imu.accel_m_s2)
    if ds.gnss is not None and ds.gnss.t_s.size:
        out["gnss"] = write_gnss_file(folder / gnss_name, sow0 + ds.gnss.t_s, ds.gnss, std_ned_m_default)
    if ds.truth is not None:
        out["truth"] = write_nav_file(folder / truth_name, ds.truth, ds.start_time_utc)
    if "imu" in out:
        out["config"] = _write_config(ds, folder / config_name, out, sow0, sensors, imunoise)
    return out


def imu_settings_from_kfgins(path: Path, cfg: dict) -> tuple[dict | None, str]:
    """The [imu] table of an insfusion configuration from a KF-GINS YAML's `imunoise` and initial
    IMU-error std: the inverse of kfgins_imu_noise (white noise per sample at imudatarate from
    the random walks; the constant bias 1-sigma from the part of initbgstd/initbastd above the
    Gauss-Markov 1-sigma, none when they are absent, KF-GINS's own default). KF-GINS gives each
    axis its own figure; an insfusion [imu] has one per sensor, the largest axis is taken.
    Returns (None, "") without an imunoise table."""
    noise = cfg.get("imunoise")
    if noise is None:
        return None, ""
    if not isinstance(noise, dict):
        raise DatasetError(f"{path}: imunoise: expected a table of arw, vrw, gbstd, abstd, gsstd, asstd, corrtime")
    rate = cfg.get("imudatarate")
    if not _finite(rate) or not rate > 0:
        raise DatasetError(f"{path}: imudatarate: expected a positive number (Hz), got {rate!r}")

    def largest(table, key):
        v = _cfg_vec(path, table, key)
        if v is None:
            raise DatasetError(f"{path}: imunoise: {key}: missing (expected a list of 3 numbers)")
        if np.any(v < 0):
            raise DatasetError(f"{path}: imunoise: {key}: expected values >= 0, got {list(v)}")
        return float(np.max(v))

    corr = noise.get("corrtime")
    if not _finite(corr) or not corr > 0:
        raise DatasetError(f"{path}: imunoise: corrtime: expected a positive number (hours), got {corr!r}")
    gb_deg_h, ab_mgal = largest(noise, "gbstd"), largest(noise, "abstd")
    init_bg = _cfg_vec(path, cfg, "initbgstd")
    init_ba = _cfg_vec(path, cfg, "initbastd")
    constant_bg = 0.0 if init_bg is None else math.sqrt(max(float(np.max(init_bg)) ** 2 - gb_deg_h ** 2, 0.0))
    constant_ba = 0.0 if init_ba is None else math.sqrt(max(float(np.max(init_ba)) ** 2 - ab_mgal ** 2, 0.0))
    root_rate = math.sqrt(float(rate))
    imu = {"rate_hz": float(rate),
           "gyro_white_deg_s": largest(noise, "arw") / 60.0 * root_rate,
           "accel_white_m_s2": largest(noise, "vrw") / 60.0 * root_rate,
           "gyro_markov_sigma_deg_s": gb_deg_h / 3600.0, "accel_markov_sigma_m_s2": ab_mgal * 1e-5,
           "gyro_markov_time_s": float(corr) * 3600.0, "accel_markov_time_s": float(corr) * 3600.0,
           "gyro_bias_deg_s": constant_bg / 3600.0, "accel_bias_m_s2": constant_ba * 1e-5,
           "gyro_scale_ppm": largest(noise, "gsstd"), "accel_scale_ppm": largest(noise, "asstd"),
           "scale_time_s": float(corr) * 3600.0}   # KF-GINS's one corrtime is its scale factors' too
    return {"imu": imu}, (f"{path.name}: [imu] from imunoise (arw, vrw, gbstd, abstd, gsstd, asstd, corrtime) at "
                          f"imudatarate {float(rate):g} Hz" + (", initbgstd/initbastd" if init_bg is not None or
                                                                init_ba is not None else "")
                          + "; the largest axis of each")


def kfgins_imu_noise(imu_spec) -> tuple[dict, dict]:
    """KF-GINS's `imunoise` table and initial IMU-error 1-sigma (initbgstd, initbastd, initsgstd,
    initsastd) in its units from an insfusion [imu] table (config.ImuSpec): random walks are the
    white noise densities, sigma_per_sample / sqrt(rate) (deg/sqrt(s), times 60 for deg/sqrt(h));
    gbstd and abstd the Gauss-Markov drift's stationary 1-sigma; the initial bias 1-sigma adds
    the constant turn-on bias, as the filter's prior does (initial_state.py); the vibration is in
    the random walks in quadrature, as our filter's process noise has it (Config.filter_params).
    KF-GINS has one correlation time for all its Gauss-Markov errors: the gyro's is taken."""
    root_rate = math.sqrt(imu_spec.rate_hz)
    gyro_white = math.hypot(imu_spec.gyro_white_deg_s, imu_spec.vibration_gyro_deg_s)
    accel_white = math.hypot(imu_spec.accel_white_m_s2, imu_spec.vibration_accel_m_s2)
    noise = {"arw": [gyro_white / root_rate * 60.0] * 3,
             "vrw": [accel_white / root_rate * 60.0] * 3,
             "gbstd": [imu_spec.gyro_markov_sigma_deg_s * 3600.0] * 3,
             "abstd": [imu_spec.accel_markov_sigma_m_s2 * 1e5] * 3,
             "gsstd": [imu_spec.gyro_scale_ppm] * 3,
             "asstd": [imu_spec.accel_scale_ppm] * 3,
             "corrtime": imu_spec.gyro_markov_time_s / 3600.0}
    initial = {"initbgstd": [math.hypot(imu_spec.gyro_bias_deg_s, imu_spec.gyro_markov_sigma_deg_s) * 3600.0] * 3,
               "initbastd": [math.hypot(imu_spec.accel_bias_m_s2, imu_spec.accel_markov_sigma_m_s2) * 1e5] * 3,
               "initsgstd": [imu_spec.gyro_scale_ppm] * 3,
               "initsastd": [imu_spec.accel_scale_ppm] * 3}
    return noise, initial


def _write_config(ds, path, files, sow0, sensors, imunoise):
    t = ds.imu.t_s
    rate = int(round(1.0 / float(np.median(np.diff(t))))) if t.size > 1 else 100
    init = ds.initial
    if init is None and ds.truth is not None:
        k = int(np.argmin(np.abs(ds.truth.t_s - t[0])))
        tr = ds.truth
        init = InitialState(lat_rad=float(tr.lat_rad[k]), lon_rad=float(tr.lon_rad[k]),
                            height_m=float(tr.height_m[k]), vel_ned_m_s=tr.vel_ned_m_s[k],
                            euler_rad=tr.euler_rad[k])
    if sensors is not None:
        noise, initial_std = kfgins_imu_noise(sensors.imu)
        noise_source = f"# imunoise and the initial IMU-error std: insfusion configuration {sensors.name} [imu]"
    else:
        noise = {"arw": [0.1] * 3, "vrw": [0.1] * 3, "gbstd": [50.0] * 3, "abstd": [2000.0] * 3,
                 "gsstd": [1000.0] * 3, "asstd": [1000.0] * 3, "corrtime": 1.0}
        initial_std = {}
        noise_source = ("# imunoise: a PLACEHOLDER (write_kfgins was given no sensors=); put the IMU's own "
                        "figures here before a serious run")
    if imunoise:
        noise.update(imunoise)

    def v(x):
        return "[ " + ", ".join(repr(float(a)) for a in x) + " ]"

    lines = ["# KF-GINS configuration written by insfusion (insfusion.io.kfgins.write_kfgins)",
             f'imupath: "{files["imu"].resolve()}"',
             f'gnsspath: "{files["gnss"].resolve() if "gnss" in files else ""}"',
             f'outputpath: "{path.parent.resolve()}"']
    if "truth" in files:
        lines.append(f'truthpath: "{files["truth"].resolve()}"  # read by insfusion, ignored by KF-GINS')
    lines += [
             "imudatalen: 7", f"imudatarate: {rate}",
             f"starttime: {float(sow0 + t[0])!r}", "endtime: -1"]
    if init is not None:
        yaw = math.degrees(init.euler_rad[2]) % 360.0
        lines += [f"initpos: {v([math.degrees(init.lat_rad), math.degrees(init.lon_rad), init.height_m])}",
                  f"initvel: {v(init.vel_ned_m_s)}",
                  f"initatt: {v([math.degrees(init.euler_rad[0]), math.degrees(init.euler_rad[1]), yaw])}"]
        sp = init.std_position_m or 1.0
        sv = init.std_velocity_m_s or 0.1
        srp = math.degrees(init.std_roll_pitch_rad) if init.std_roll_pitch_rad else 0.5
        sy = math.degrees(init.std_yaw_rad) if init.std_yaw_rad else 2.0
        lines += ["initgyrbias: [ 0, 0, 0 ]", "initaccbias: [ 0, 0, 0 ]",
                  "initgyrscale: [ 0, 0, 0 ]", "initaccscale: [ 0, 0, 0 ]",
                  f"initposstd: {v([sp] * 3)}", f"initvelstd: {v([sv] * 3)}",
                  f"initattstd: {v([srp, srp, sy])}"]
    else:
        lines += ["# no initial state in the dataset: fill initpos, initvel, initatt and their std"]
    lines += [noise_source, "imunoise:"]
    lines += [f"  {k}: {v(val) if isinstance(val, (list, tuple, np.ndarray)) else repr(float(val))}"
              for k, val in noise.items()]
    lines += [f"{k}: {v(val)}" for k, val in initial_std.items()]
    lines.append(f"antlever: {v(ds.lever_arm_b_m)}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
