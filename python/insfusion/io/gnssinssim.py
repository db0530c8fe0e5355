"""gnss-ins-sim output folders, both ways.

A folder holds one CSV per quantity with one header line whose column names carry the unit in
brackets (`gyro_x (deg/s)`); the units are read from the header (deg, rad, deg/s, rad/s, m,
m/s, m/s^2, uT, sec) rather than assumed.

- IMU (100 Hz usually): `time.csv`, `gyro-N.csv`, `accel-N.csv` (N = run index, option `run`),
  optional `mag-N.csv`. Body FRD. gnss-ins-sim's sample k holds the rate and specific force
  over [t_k, t_k+1] (its reference is integrated forward with them), so sample k is stamped
  t_k+1 here: the interval ending at its stamp, our convention. The magnetometer sample k is the
  field at the attitude of t_k and keeps that stamp.
- GNSS (1 Hz): `gps_time.csv`, `gps-N.csv` (lat, lon, alt, vN, vE, vD), `gps_visibility.csv`
  (1 usable, 0 outage; the fixes in an outage are still written and are dropped here). No std
  is written by the simulator: std NaN. No lever arm.
- Truth: `ref_pos.csv` (lat, lon, alt), `ref_vel.csv` (NED), `ref_att_euler.csv` (yaw, pitch,
  roll) or `ref_att_quat.csv`, at the `time.csv` instants.
- Not supported: the simulator's virtual-inertial-frame output (`ref_frame=1`, positions in m).
"""
from __future__ import annotations

import datetime as dt
import math
import re
from pathlib import Path

import numpy as np

from ..dataset import (Dataset, GnssData, ImuData, InitialState, MagData, Trajectory, check_lat_lon,
                       check_times)
from ._common import (UTC, DatasetError, C_from_q, euler_from_C, rate_line, read_text, rot_rpy,
                      q_from_C)

_UNIT = re.compile(r"^\s*(?P<name>[^()]*?)\s*(\((?P<unit>[^()]*)\))?\s*$")
_SCALE = {"deg": math.pi / 180.0, "rad": 1.0, "deg/s": math.pi / 180.0, "rad/s": 1.0,
          "deg/hr": math.pi / 180.0 / 3600.0, "m": 1.0, "m/s": 1.0, "m/s^2": 1.0, "m/s2": 1.0,
          "ut": 1e-6, "t": 1.0, "nt": 1e-9, "sec": 1.0, "s": 1.0, "": 1.0}
DEFAULT_START = dt.datetime(2025, 1, 1, tzinfo=UTC)


def read_csv_si(path: Path, ncols: int, units: tuple[set[str], ...] | None = None) -> tuple[np.ndarray, list[str]]:
    """(data converted to SI by the header units, column names); every value a finite number.
    Errors name file and line."""
    lines = read_text(path, DatasetError, f"a gnss-ins-sim CSV of {ncols} column(s)").splitlines()
    if not lines:
        raise DatasetError(f"{path}: empty file (expected a header and {ncols} column(s))")
    header = [h.strip() for h in lines[0].split(",")]
    if len(header) != ncols:
        raise DatasetError(f"{path}: line 1: {len(header)} columns in the header, expected {ncols}")
    names, scales = [], []
    for j, h in enumerate(header):
        m = _UNIT.match(h)
        unit = (m.group("unit") or "").strip() if m else ""
        key = unit.lower()
        if key not in _SCALE:
            raise DatasetError(f"{path}: line 1, column {h!r}: unknown unit {unit!r}")
        if units is not None and key not in units[j]:
            raise DatasetError(f"{path}: line 1, column {h!r}: unit {unit!r}, expected one of "
                               f"{', '.join(sorted(units[j]))}")
        names.append(m.group("name") if m else h)
        scales.append(_SCALE[key])
    rows = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != ncols:
            raise DatasetError(f"{path}: line {lineno}: {len(cells)} values, expected {ncols}")
        try:
            values = [float(c) for c in cells]
        except ValueError:
            raise DatasetError(f"{path}: line {lineno}: expected numbers, got {line.strip()!r}") from None
        if not all(map(math.isfinite, values)):
            raise DatasetError(f"{path}: line {lineno}: expected finite numbers, got {line.strip()!r}")
        rows.append(values)
    data = np.array(rows, dtype=float).reshape(-1, ncols) * np.array(scales)
    return data, names


ANGLE = {"deg", "rad"}
RATE = {"deg/s", "rad/s"}
METRE = {"m"}
SPEED = {"m/s"}
ACCEL = {"m/s^2", "m/s2"}
FIELD = {"ut", "nt", "t"}
SECONDS = {"sec", "s", ""}


def read_gnssinssim(folder: str | Path, *, run: int = 0, start_time_utc: dt.datetime | None = None,
                    initial_from_truth: bool = False) -> Dataset:
    """Read a gnss-ins-sim output folder (see the module docstring)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a folder (expected a gnss-ins-sim output folder)")
    notes: list[str] = []
    for name in ("time.csv", f"gyro-{run}.csv", f"accel-{run}.csv"):
        if not (folder / name).exists():
            have = ", ".join(sorted(p.name for p in folder.glob("*.csv"))) or "no CSV files"
            raise DatasetError(f"{folder}: {name} missing (a gnss-ins-sim folder needs time.csv, "
                               f"gyro-N.csv and accel-N.csv; it has {have})")
    t, _ = read_csv_si(folder / "time.csv", 1, (SECONDS,))
    t = t[:, 0]
    if t.size < 2:
        raise DatasetError(f"{folder / 'time.csv'}: {t.size} sample(s); expected a stream")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DatasetError(f"{folder / 'time.csv'}: line {i + 2}: time does not increase")
    dt_s = float(np.median(steps))
    if np.max(np.abs(steps - dt_s)) > 1e-6 * dt_s + 1e-9:
        notes.append(f"gnss-ins-sim: time.csv is not uniform (intervals {steps.min():.6g} .. "
                     f"{steps.max():.6g} s); each sample is still stamped at the next time")
    gyro, _ = read_csv_si(folder / f"gyro-{run}.csv", 3, (RATE,) * 3)
    accel, _ = read_csv_si(folder / f"accel-{run}.csv", 3, (ACCEL,) * 3)
    for name, arr in ((f"gyro-{run}.csv", gyro), (f"accel-{run}.csv", accel)):
        if arr.shape[0] != t.size:
            raise DatasetError(f"{folder / name}: {arr.shape[0]} rows, expected {t.size} like time.csv")
    t_end = np.append(t[1:], t[-1] + dt_s)
    imu = ImuData(t_s=t_end, gyro_rad_s=gyro, accel_m_s2=accel)
    notes.append(f"gnss-ins-sim: sample k holds the rate and specific force over [t_k, t_k+1]: "
                 f"stamped t_k+1 (shifted {dt_s * 1e3:.4g} ms later than time.csv), so it is the "
                 f"interval ending at its stamp; deg/s -> rad/s, body FRD")
    notes.append("gnss-ins-sim: " + rate_line("IMU", imu.t_s))

    mag = None
    if (folder / f"mag-{run}.csv").exists():
        field, _ = read_csv_si(folder / f"mag-{run}.csv", 3, (FIELD,) * 3)
        if field.shape[0] != t.size:
            raise DatasetError(f"{folder / f'mag-{run}.csv'}: {field.shape[0]} rows, expected {t.size}")
        mag = MagData(t_s=t.copy(), field_b_T=field)
        notes.append("gnss-ins-sim: magnetometer uT -> T, body FRD, stamped at time.csv (the field "
                     "at the attitude of t_k)")

    gnss = None
    gps_file = folder / f"gps-{run}.csv"
    if gps_file.exists():
        gps, names = read_csv_si(gps_file, 6, (ANGLE, ANGLE, METRE, SPEED, SPEED, SPEED))
        if names[0].endswith("_x"):
            raise DatasetError(f"{gps_file}: positions in a local frame (virtual inertial frame, "
                               f"ref_frame=1) are not supported; simulate in NED (ref_frame=0)")
        check_lat_lon(gps_file, np.degrees(gps[:, 0]), np.degrees(gps[:, 1]),
                      where=lambda i: f"data row {i + 1}")
        if (folder / "gps_time.csv").exists():
            tg, _ = read_csv_si(folder / "gps_time.csv", 1, (SECONDS,))
            tg = tg[:, 0]
            check_times(folder / "gps_time.csv", tg, strictly=False, where=lambda i: f"data row {i + 1}")
            if tg.size != gps.shape[0]:
                raise DatasetError(f"{folder / 'gps_time.csv'}: {tg.size} rows, expected "
                                   f"{gps.shape[0]} like {gps_file.name}")
        else:
            step = (t[-1] - t[0] + dt_s) / gps.shape[0]
            tg = t[0] + step * np.arange(gps.shape[0])
            notes.append(f"gnss-ins-sim: no gps_time.csv: fixes spaced {step:.6g} s from t = {t[0]:g}")
        keep = np.ones(tg.size, dtype=bool)
        vis_file = folder / "gps_visibility.csv"
        if vis_file.exists():
            vis, _ = read_csv_si(vis_file, 1)
            vis = vis[:, 0]
            if vis.size == tg.size:
                keep = vis > 0.5
            elif vis.size == t.size:
                idx = np.clip(np.searchsorted(t, tg - 0.5 * dt_s), 0, t.size - 1)
                keep = vis[idx] > 0.5
                notes.append("gnss-ins-sim: gps_visibility is at the IMU rate; sampled at the fixes")
            else:
                raise DatasetError(f"{vis_file}: {vis.size} rows; expected {tg.size} (one per fix) "
                                   f"or {t.size} (one per IMU sample)")
            if (~keep).any():
                notes.append(f"gnss-ins-sim: {int((~keep).sum())} fixes dropped where "
                             f"gps_visibility = 0")
        else:
            notes.append("gnss-ins-sim: no gps_visibility.csv: every fix used")
        m = int(keep.sum())
        gnss = GnssData(t_s=tg[keep], lat_rad=gps[keep, 0], lon_rad=gps[keep, 1],
                        height_m=gps[keep, 2], vel_ned_m_s=gps[keep, 3:6],
                        std_ned_m=np.full((m, 3), math.nan), std_vel_m_s=np.full(m, math.nan))
        notes.append("gnss-ins-sim: GNSS lat/lon deg -> rad, NED velocity; the simulator writes no "
                     "std (NaN: the configuration's GNSS errors apply); no lever arm")
        notes.append("gnss-ins-sim: " + rate_line("GNSS", gnss.t_s))

    truth = None
    if (folder / "ref_pos.csv").exists():
        pos, names = read_csv_si(folder / "ref_pos.csv", 3, (ANGLE | METRE, ANGLE | METRE, METRE))
        if names[0].endswith("_x"):
            raise DatasetError(f"{folder / 'ref_pos.csv'}: positions in a local frame (ref_frame=1) "
                               f"are not supported; simulate in NED (ref_frame=0)")
        vel = read_csv_si(folder / "ref_vel.csv", 3, (SPEED,) * 3)[0] if (folder / "ref_vel.csv").exists() else None
        att = next((n for n in ("ref_att_euler.csv", "ref_att_quat.csv") if (folder / n).exists()), None)
        if att == "ref_att_euler.csv":
            ypr, _ = read_csv_si(folder / att, 3, (ANGLE,) * 3)
            euler = ypr[:, ::-1].copy()          # yaw, pitch, roll on disk -> roll, pitch, yaw
        elif att == "ref_att_quat.csv":
            q, _ = read_csv_si(folder / att, 4)
            euler = euler_from_C(C_from_q(q))
        else:
            euler = None
        if vel is None or euler is None:
            notes.append("gnss-ins-sim: ref_pos.csv without ref_vel.csv or ref_att_*: no truth")
        else:
            n = pos.shape[0]
            for what, arr in (("ref_vel.csv", vel), (att, euler)):
                if arr.shape[0] != n:
                    raise DatasetError(f"{folder / what}: {arr.shape[0]} rows, expected {n} like ref_pos.csv")
            if n != t.size:
                raise DatasetError(f"{folder / 'ref_pos.csv'}: {n} rows, expected {t.size} like time.csv")
            truth = Trajectory(t_s=t.copy(), lat_rad=pos[:, 0], lon_rad=pos[:, 1], height_m=pos[:, 2],
                               vel_ned_m_s=vel, euler_rad=euler)
            notes.append("gnss-ins-sim: truth from ref_pos, ref_vel, ref_att_* at time.csv instants "
                         "(yaw, pitch, roll on disk); first-order integrated by the simulator")

    if start_time_utc is None:
        start, assumed = DEFAULT_START, True
        notes.append(f"gnss-ins-sim: the output carries no date: start_time_utc set to "
                     f"{DEFAULT_START.date()} (pass start_time_utc= for the magnetic model's date)")
    else:
        start = (start_time_utc if start_time_utc.tzinfo else start_time_utc.replace(tzinfo=UTC)).astimezone(UTC)
        assumed = False
    initial = None
    if initial_from_truth and truth is not None:
        initial = InitialState(lat_rad=float(truth.lat_rad[0]), lon_rad=float(truth.lon_rad[0]),
                               height_m=float(truth.height_m[0]), vel_ned_m_s=truth.vel_ned_m_s[0].copy(),
                               euler_rad=truth.euler_rad[0].copy())
        notes.append("gnss-ins-sim: initial state taken from the truth at t = 0")
    return Dataset(imu=imu, start_time_utc=start, gnss=gnss, mag=mag, truth=truth,
                   source=str(folder), notes=notes, initial=initial, start_time_assumed=assumed)


def _save(path: Path, header: list[str], data: np.ndarray) -> None:
    np.savetxt(path, np.atleast_2d(data).reshape(len(data), -1), header=",".join(header),
               delimiter=",", comments="", fmt="%.18e")


def write_gnssinssim(ds: Dataset, folder: str | Path, run: int = 0) -> Path:
    """Write a Dataset in gnss-ins-sim's layout (units and headers as the simulator writes them).

    Needs a uniform IMU rate; time.csv is the IMU stamps less one interval (the inverse of the
    reader's shift). The magnetometer and truth are written when they share time.csv's
    instants. Dropped fixes are not restored: gps_visibility is all ones."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t = ds.imu.t_s
    steps = np.diff(t)
    dt_s = float(np.median(steps))
    if t.size < 2 or np.max(np.abs(steps - dt_s)) > 1e-6 * dt_s:
        raise DatasetError(f"{folder}: gnss-ins-sim output needs a uniform IMU rate")
    t_start = t - dt_s
    _save(folder / "time.csv", ["time (sec)"], t_start)
    _save(folder / f"gyro-{run}.csv", ["gyro_x (deg/s)", "gyro_y (deg/s)", "gyro_z (deg/s)"],
          np.degrees(ds.imu.gyro_rad_s))
    _save(folder / f"accel-{run}.csv", ["accel_x (m/s^2)", "accel_y (m/s^2)", "accel_z (m/s^2)"],
          ds.imu.accel_m_s2)
    if ds.mag is not None:
        if ds.mag.t_s.size != t.size or np.max(np.abs(ds.mag.t_s - t_start)) > 1e-9:
            raise DatasetError(f"{folder}: the magnetometer must be sampled at the IMU instants "
                               f"for gnss-ins-sim output")
        _save(folder / f"mag-{run}.csv", ["mag_x (uT)", "mag_y (uT)", "mag_z (uT)"], ds.mag.field_b_T * 1e6)
    if ds.gnss is not None:
        g = ds.gnss
        _save(folder / "gps_time.csv", ["gps_time (sec)"], g.t_s)
        _save(folder / f"gps-{run}.csv", ["gps_lat (deg)", "gps_lon (deg)", "gps_alt (m)",
                                          "gps_vN (m/s)", "gps_vE (m/s)", "gps_vD (m/s)"],
              np.column_stack([np.degrees(g.lat_rad), np.degrees(g.lon_rad), g.height_m, g.vel_ned_m_s]))
        _save(folder / "gps_visibility.csv", ["gps_visibility ()"], np.ones(g.t_s.size))
    if ds.truth is not None:
        tr = ds.truth
        if tr.t_s.size != t.size or np.max(np.abs(tr.t_s - t_start)) > 1e-9:
            raise DatasetError(f"{folder}: the truth must be at the IMU instants less one interval "
                               f"for gnss-ins-sim output")
        _save(folder / "ref_pos.csv", ["ref_pos_lat (deg)", "ref_pos_lon (deg)", "ref_pos_alt (m)"],
              np.column_stack([np.degrees(tr.lat_rad), np.degrees(tr.lon_rad), tr.height_m]))
        _save(folder / "ref_vel.csv", ["ref_vel_x (m/s)", "ref_vel_y (m/s)", "ref_vel_z (m/s)"], tr.vel_ned_m_s)
        _save(folder / "ref_att_euler.csv", ["ref_Yaw (deg)", "ref_Pitch (deg)", "ref_Roll (deg)"],
              np.degrees(tr.euler_rad[:, ::-1]))
        q = q_from_C(np.array([rot_rpy(*e) for e in tr.euler_rad]))
        _save(folder / "ref_att_quat.csv", ["q0 ()", "q1 ()", "q2 ()", "q3 ()"], q)
    return folder
