"""The in-memory dataset every reader produces, and the project's own folder format (DESIGN.md §5).

A dataset folder holds `imu.csv`, optionally `gnss.csv`, `mag.csv`, `truth.csv`, and
`dataset.toml`. Units are in the column names on disk; in memory everything is SI and radians.
Every problem in a file is reported as a `DatasetError` naming the file, the line or column and
what was expected.
"""
from __future__ import annotations

import datetime as dt
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .numbers_csv import read_numbers, write_numbers
from .toml_file import decode_text, read_bytes, read_toml


class DatasetError(ValueError):
    """A dataset file is missing, malformed or inconsistent."""


@dataclass
class ImuData:
    """Body-FRD angular rate and specific force; sample k is the mean over (t_{k-1}, t_k].
    The optional clipping flags say, per sample and axis, that the sensor saturated."""
    t_s: np.ndarray            # (N,)
    gyro_rad_s: np.ndarray     # (N, 3)
    accel_m_s2: np.ndarray     # (N, 3)
    gyro_clipped: np.ndarray | None = None    # (N, 3) bool
    accel_clipped: np.ndarray | None = None   # (N, 3) bool


AXIS_BITS = np.array([1, 2, 4])   # clipping bitfields, as PX4 logs them: bit 0 x, bit 1 y, bit 2 z


def clipped_axes(bits: np.ndarray) -> np.ndarray:
    """(n,) integer axis bitfields as (n, 3) bool flags."""
    return (np.asarray(bits, dtype=np.int64)[:, None] & AXIS_BITS) != 0


@dataclass
class GnssData:
    """GNSS fixes: antenna position, optional NED velocity and optional 1-sigma (NaN = absent)."""
    t_s: np.ndarray            # (M,)
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    height_m: np.ndarray
    vel_ned_m_s: np.ndarray    # (M, 3), NaN rows when the receiver gives no velocity
    std_ned_m: np.ndarray      # (M, 3), NaN when not given
    std_vel_m_s: np.ndarray    # (M,), NaN when not given


@dataclass
class MagData:
    """Body-FRD magnetic field."""
    t_s: np.ndarray            # (K,)
    field_b_T: np.ndarray      # (K, 3)
    calibrated: bool = False   # hard and soft iron already removed (an autopilot's, or insfusion magcal)
    hard_iron_sigma_T: np.ndarray | None = None   # (3,) what a calibration left uncertain, when it says


@dataclass
class Trajectory:
    """Navigation states at times t_s: a reference (truth) or a solution."""
    t_s: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    height_m: np.ndarray
    vel_ned_m_s: np.ndarray    # (N, 3)
    euler_rad: np.ndarray      # (N, 3) roll, pitch, yaw (ZYX)


@dataclass
class InitialState:
    """Initial navigation state as given by a dataset; None sigma = use the configuration's."""
    lat_rad: float
    lon_rad: float
    height_m: float
    vel_ned_m_s: np.ndarray
    euler_rad: np.ndarray
    std_position_m: float | None = None
    std_velocity_m_s: float | None = None
    std_roll_pitch_rad: float | None = None
    std_yaw_rad: float | None = None


@dataclass
class AttitudeSeries:
    """An attitude the log itself carries (a device's or another estimator's own solution).

    `q_nb` (w, x, y, z) rotates body-FRD vectors into NED, like the navigator's. It is kept for
    comparison (PX4's EKF2 `vehicle_attitude` is a peer, never used for alignment) or, where a
    reader says so in the notes, for seeding the initial attitude (ROS `sensor_msgs/Imu`)."""
    t_s: np.ndarray            # (N,)
    q_nb: np.ndarray           # (N, 4)
    source: str = ""
    std_rad: np.ndarray | None = None   # (N, 3) 1-sigma about the N, E, D axes, when given

    def euler_rad(self) -> np.ndarray:
        """(N, 3) roll, pitch, yaw (ZYX) of q_nb."""
        w, x, y, z = (self.q_nb[:, i] for i in range(4))
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.column_stack([roll, pitch, yaw])


@dataclass
class PeerSeries:
    """One quantity another estimator logged beside the sensors: (N, 3) values at t_s, NaN where
    the log marks a component invalid, with their (N, 3) 1-sigma when the log gives it."""
    t_s: np.ndarray
    value: np.ndarray
    std: np.ndarray | None = None


@dataclass
class PeerEstimate:
    """Another estimator's solution carried by the log (PX4's EKF2, a ROS robot's wheel
    odometry): a second opinion to compare with, never fused. Each quantity is optional; the
    attitude, when the log has one, is Dataset.orientation."""
    source: str
    position_llh: PeerSeries | None = None        # lat, lon (rad), ellipsoidal height (m); std N, E, D (m)
    velocity_ned_m_s: PeerSeries | None = None
    velocity_body_m_s: PeerSeries | None = None   # body FRD (a wheel odometry's twist)
    gyro_bias_rad_s: PeerSeries | None = None     # body FRD, measured minus true (as ours)
    accel_bias_m_s2: PeerSeries | None = None


@dataclass
class Dataset:
    imu: ImuData
    start_time_utc: dt.datetime
    gnss: GnssData | None = None
    mag: MagData | None = None
    truth: Trajectory | None = None
    lever_arm_b_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    initial: InitialState | None = None
    source: str = "<memory>"
    notes: list[str] = field(default_factory=list)   # what a reader converted or dropped
    # optional, filled by the readers in insfusion.io (not stored in a dataset folder):
    orientation: AttitudeSeries | None = None   # an attitude the log carries (see AttitudeSeries)
    peer: PeerEstimate | None = None            # another estimator's solution in the log (see PeerEstimate)
    C_b_imu: np.ndarray | None = None           # IMU-to-body rotation the reader applied (None: none)
    start_time_assumed: bool = False            # True when the log gave no UTC time (see notes)
    # sensor settings the log itself carries, as configuration tables ({"imu": {...}}), and where
    # each came from: the configuration of a run given no preset or --config (cli.py)
    sensor_settings: dict | None = None
    sensor_settings_source: str = ""


def rows_of(record, rows: np.ndarray):
    """A copy of a per-sample record (ImuData, GnssData, MagData, Trajectory: arrays with one row
    per t_s) holding only `rows` (indices or a bool mask); its other fields as they are."""
    n = np.shape(record.t_s)[0]
    kept = {f.name: getattr(record, f.name)[rows] for f in fields(record)
            if isinstance(getattr(record, f.name), np.ndarray) and getattr(record, f.name).shape[:1] == (n,)}
    return replace(record, **kept)


# --- columns on disk (DESIGN.md §5) ---------------------------------------------------------

IMU_FILE_COLUMNS = ["t_s", "gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s",
                    "accel_x_m_s2", "accel_y_m_s2", "accel_z_m_s2"]
IMU_CLIP_COLUMNS = ["gyro_clipped", "accel_clipped"]   # optional: bit 0 x, bit 1 y, bit 2 z saturated
GNSS_POSITION_COLUMNS = ["t_s", "lat_deg", "lon_deg", "height_m"]
GNSS_VELOCITY_COLUMNS = ["vel_n_m_s", "vel_e_m_s", "vel_d_m_s"]
GNSS_STD_COLUMNS = ["std_n_m", "std_e_m", "std_d_m"]
GNSS_STD_VEL_COLUMN = "std_vel_m_s"
MAG_FILE_COLUMNS = ["t_s", "mag_x_uT", "mag_y_uT", "mag_z_uT"]
TRAJECTORY_COLUMNS = ["t_s", "lat_deg", "lon_deg", "height_m", "vel_n_m_s", "vel_e_m_s",
                      "vel_d_m_s", "roll_deg", "pitch_deg", "yaw_deg"]
DATASET_KEYS = {"start_time_utc", "gnss_lever_arm_m", "mag_calibrated"}
INITIAL_KEYS = {"lat_deg", "lon_deg", "height_m", "vel_n_m_s", "vel_e_m_s", "vel_d_m_s",
                "roll_deg", "pitch_deg", "yaw_deg"}
INITIAL_STD_KEYS = {"std_position_m", "std_velocity_m_s", "std_roll_pitch_deg", "std_yaw_deg"}


def read_csv_columns(path: Path, required: list[str], optional: list[str] = ()) -> dict[str, np.ndarray]:
    """Read a headed CSV of numbers; returns the required and the present optional columns.

    Errors name the file, the line and the column. Empty cells (and nan) read as NaN only in
    optional columns; required columns must hold finite numbers, and no column an infinity."""
    expected = f"a CSV of numbers with a header line {', '.join(required)}"
    raw = read_bytes(path, DatasetError)   # decoded whole only for the line reader below
    if not raw or raw.isspace():           # (neither copies the file, as strip or partition would)
        raise DatasetError(f"{path}: empty file, expected a header line with columns "
                           f"{', '.join(required)}")
    header_end = raw.find(b"\n")
    first_line = decode_text(path, raw if header_end < 0 else raw[:header_end], DatasetError, expected)
    header = [c.strip() for c in first_line.rstrip("\r").removeprefix("\ufeff").split(",")]   # a spreadsheet's BOM
    twice = sorted({c for c in header if header.count(c) > 1})
    if twice:
        raise DatasetError(f"{path}: line 1: column(s) {', '.join(twice)} named more than once; the header has "
                           f"{', '.join(header)}")
    missing = [c for c in required if c not in header]
    if missing:
        raise DatasetError(f"{path}: line 1: missing column(s) {', '.join(missing)}; "
                           f"the header has {', '.join(header)}")
    wanted = list(required) + [c for c in optional if c in header]
    index = [header.index(c) for c in wanted]
    fast = read_numbers(raw, len(header))
    if (fast is not None and np.all(np.isfinite(fast[:, [header.index(c) for c in required]]))
            and not np.any(np.isinf(fast[:, index]))):
        return {col: fast[:, k].copy() for col, k in zip(wanted, index)}
    rows = decode_text(path, raw, DatasetError, expected).splitlines()[1:]
    data = np.empty((len(rows), len(wanted)))
    for i, line in enumerate(rows):
        cells = line.split(",")
        if len(cells) != len(header):
            raise DatasetError(f"{path}: line {i + 2}: expected {len(header)} values, "
                               f"found {len(cells)}")
        for j, (col, k) in enumerate(zip(wanted, index)):
            cell = cells[k].strip()
            if cell == "" and col not in required:
                data[i, j] = math.nan
                continue
            try:
                if "_" in cell:          # Python's float reads 1_0 as 10: not a number in a CSV
                    raise ValueError(cell)
                value = float(cell)
            except ValueError:
                raise DatasetError(f"{path}: line {i + 2}, column {col}: expected a number, "
                                   f"got {cell!r}") from None
            if math.isinf(value) or (math.isnan(value) and col in required):
                raise DatasetError(f"{path}: line {i + 2}, column {col}: expected a finite "
                                   f"number, got {cell!r}")
            data[i, j] = value
    return {col: data[:, j].copy() for j, col in enumerate(wanted)}


def check_times(path: Path | str, t_s: np.ndarray, strictly: bool = True,
                where=lambda i: f"line {i + 2}, column t_s") -> None:
    """Times must increase (strictly for the IMU); names the first offending row by
    `where(row index)` (default: the line of a headed CSV)."""
    steps = np.diff(t_s)
    bad = np.flatnonzero(steps <= 0 if strictly else steps < 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise DatasetError(f"{path}: {where(i)}: time {float(t_s[i]):.9g} does not come after "
                           f"{float(t_s[i - 1]):.9g} on the row before (time must increase)")


def check_lat_lon(path: Path | str, lat_deg: np.ndarray, lon_deg: np.ndarray,
                  where=lambda i: f"line {i + 2}") -> None:
    """Latitudes within +-90 deg and longitudes within +-360 deg (beyond: a corrupt number or not
    degrees); names the first offending row by `where(row index)` (default: a headed CSV's line)."""
    bad = np.flatnonzero((np.abs(lat_deg) > 90.0) | (np.abs(lon_deg) > 360.0))
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"{path}: {where(i)}: latitude {float(lat_deg[i]):.9g}, longitude "
                           f"{float(lon_deg[i]):.9g} deg: expected a latitude within +-90 and a "
                           f"longitude within +-360 deg")


def _column_group(path: Path, c: dict[str, np.ndarray], columns: list[str], m: int) -> np.ndarray:
    """The (m, len(columns)) array of an optional group of columns, NaN when the file has none of
    them; a group given in part is an error (which axis would the others be?)."""
    present = [k for k in columns if k in c]
    if not present:
        return np.full((m, len(columns)), math.nan)
    if len(present) < len(columns):
        missing = [k for k in columns if k not in c]
        raise DatasetError(f"{path}: line 1: missing column(s) {', '.join(missing)}; with "
                           f"{', '.join(present)} the file needs all of {', '.join(columns)}")
    return np.column_stack([c[k] for k in columns])


def _trajectory_from_columns(c: dict[str, np.ndarray]) -> Trajectory:
    return Trajectory(
        t_s=c["t_s"], lat_rad=np.radians(c["lat_deg"]), lon_rad=np.radians(c["lon_deg"]),
        height_m=c["height_m"],
        vel_ned_m_s=np.column_stack([c["vel_n_m_s"], c["vel_e_m_s"], c["vel_d_m_s"]]),
        euler_rad=np.radians(np.column_stack([c["roll_deg"], c["pitch_deg"], c["yaw_deg"]])))


def trajectory_columns(traj: Trajectory) -> list[np.ndarray]:
    """The truth/solution columns (TRAJECTORY_COLUMNS) in order, degrees on disk: each an (N,)
    array, or the (N, 3) velocity, as write_numbers takes them (stacked into rows first, they were
    only transposed back into columns)."""
    return [traj.t_s, np.degrees(traj.lat_rad), np.degrees(traj.lon_rad), traj.height_m, traj.vel_ned_m_s,
            *(np.degrees(traj.euler_rad[:, k]) for k in range(3))]


def read_trajectory(path: str | Path) -> Trajectory:
    """Read a `truth.csv` (or the navigation columns of a `solution.csv`)."""
    path = Path(path)
    c = read_csv_columns(path, TRAJECTORY_COLUMNS)
    check_times(path, c["t_s"])
    return _trajectory_from_columns(c)


def _parse_time(path: Path, text: object) -> dt.datetime:
    if not isinstance(text, (str, dt.datetime)):
        raise DatasetError(f"{path}: [dataset] start_time_utc: expected an ISO 8601 time, "
                           f"got {text!r}")
    try:
        return parse_utc_time(text)
    except ValueError:
        raise DatasetError(f"{path}: [dataset] start_time_utc: expected an ISO 8601 time such "
                           f"as 2026-06-01T09:00:00Z, got {text!r}") from None


def parse_utc_time(text: str | dt.datetime) -> dt.datetime:
    """An ISO 8601 time (a trailing Z allowed, no zone = UTC) as an aware UTC datetime;
    ValueError when it is not one."""
    value = text if isinstance(text, dt.datetime) else dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    if value.tzinfo is None:
        value = value.replace(tzinfo=dt.timezone.utc)
    return value.astimezone(dt.timezone.utc)


def _number(path: Path, where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DatasetError(f"{path}: {where}: expected a finite number, got {value!r}")
    return float(value)


def _read_meta(path: Path) -> tuple[dt.datetime, np.ndarray, bool, InitialState | None]:
    meta = read_toml(path, DatasetError)
    unknown = set(meta) - {"dataset", "initial"}
    if unknown:
        raise DatasetError(f"{path}: unknown table(s) {', '.join(sorted(unknown))}; "
                           f"expected [dataset] and optionally [initial]")
    table = meta.get("dataset")
    if not isinstance(table, dict):
        raise DatasetError(f"{path}: missing table [dataset] with start_time_utc")
    unknown = set(table) - DATASET_KEYS
    if unknown:
        raise DatasetError(f"{path}: [dataset] unknown key(s) {', '.join(sorted(unknown))}; "
                           f"known keys: {', '.join(sorted(DATASET_KEYS))}")
    if "start_time_utc" not in table:
        raise DatasetError(f"{path}: [dataset] start_time_utc is missing (the UTC time of t_s = 0)")
    start = _parse_time(path, table["start_time_utc"])
    lever = table.get("gnss_lever_arm_m", [0.0, 0.0, 0.0])
    if not isinstance(lever, list) or len(lever) != 3:
        raise DatasetError(f"{path}: [dataset] gnss_lever_arm_m: expected [forward, right, down] "
                           f"in metres, got {lever!r}")
    lever_b = np.array([_number(path, "[dataset] gnss_lever_arm_m", v) for v in lever])
    mag_calibrated = table.get("mag_calibrated", False)
    if not isinstance(mag_calibrated, bool):
        raise DatasetError(f"{path}: [dataset] mag_calibrated: expected true (hard and soft iron already removed "
                           f"from mag.csv) or false, got {mag_calibrated!r}")
    initial = None
    if "initial" in meta:
        init = meta["initial"]
        unknown = set(init) - INITIAL_KEYS - INITIAL_STD_KEYS
        if unknown:
            raise DatasetError(f"{path}: [initial] unknown key(s) {', '.join(sorted(unknown))}; "
                               f"known keys: {', '.join(sorted(INITIAL_KEYS | INITIAL_STD_KEYS))}")
        missing = INITIAL_KEYS - set(init)
        if missing:
            raise DatasetError(f"{path}: [initial] missing key(s) {', '.join(sorted(missing))}")
        v = {k: _number(path, f"[initial] {k}", init[k]) for k in init}
        for k in INITIAL_STD_KEYS & set(v):
            if v[k] <= 0:
                raise DatasetError(f"{path}: [initial] {k}: expected a positive 1-sigma, got {v[k]}")
        rp, yaw = v.get("std_roll_pitch_deg"), v.get("std_yaw_deg")
        initial = InitialState(
            lat_rad=math.radians(v["lat_deg"]), lon_rad=math.radians(v["lon_deg"]),
            height_m=v["height_m"], vel_ned_m_s=np.array([v["vel_n_m_s"], v["vel_e_m_s"], v["vel_d_m_s"]]),
            euler_rad=np.radians([v["roll_deg"], v["pitch_deg"], v["yaw_deg"]]),
            std_position_m=v.get("std_position_m"), std_velocity_m_s=v.get("std_velocity_m_s"),
            std_roll_pitch_rad=None if rp is None else math.radians(rp),
            std_yaw_rad=None if yaw is None else math.radians(yaw))
    return start, lever_b, mag_calibrated, initial


def read_dataset(folder: str | Path, read_truth: bool = True) -> Dataset:
    """Read a dataset folder (DESIGN.md §5); without truth.csv when not read_truth (a run does
    not need it)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a dataset folder (expected imu.csv and dataset.toml in it)")
    start, lever_b, mag_calibrated, initial = _read_meta(folder / "dataset.toml")
    c = read_csv_columns(folder / "imu.csv", IMU_FILE_COLUMNS, IMU_CLIP_COLUMNS)
    check_times(folder / "imu.csv", c["t_s"])
    gyro_clip, accel_clip = (_clip_flags(folder / "imu.csv", name, c.get(name)) for name in IMU_CLIP_COLUMNS)
    imu = ImuData(t_s=c["t_s"],
                  gyro_rad_s=np.column_stack([c[k] for k in IMU_FILE_COLUMNS[1:4]]),
                  accel_m_s2=np.column_stack([c[k] for k in IMU_FILE_COLUMNS[4:7]]),
                  gyro_clipped=gyro_clip, accel_clipped=accel_clip)
    gnss = mag = truth = None
    if (folder / "gnss.csv").exists():
        path = folder / "gnss.csv"
        c = read_csv_columns(path, GNSS_POSITION_COLUMNS,
                             GNSS_VELOCITY_COLUMNS + GNSS_STD_COLUMNS + [GNSS_STD_VEL_COLUMN])
        check_times(path, c["t_s"])
        check_lat_lon(path, c["lat_deg"], c["lon_deg"])
        m = len(c["t_s"])
        vel = _column_group(path, c, GNSS_VELOCITY_COLUMNS, m)
        std = _column_group(path, c, GNSS_STD_COLUMNS, m)
        std_vel = _column_group(path, c, [GNSS_STD_VEL_COLUMN], m)
        for columns, a in ((GNSS_STD_COLUMNS, std), ([GNSS_STD_VEL_COLUMN], std_vel)):
            if np.any(a <= 0):
                i = int(np.flatnonzero(np.any(a <= 0, axis=1))[0])
                raise DatasetError(f"{path}: line {i + 2}: {'/'.join(columns)} must be positive")
        gnss = GnssData(t_s=c["t_s"], lat_rad=np.radians(c["lat_deg"]), lon_rad=np.radians(c["lon_deg"]),
                        height_m=c["height_m"], vel_ned_m_s=vel, std_ned_m=std, std_vel_m_s=std_vel[:, 0])
    if (folder / "mag.csv").exists():
        path = folder / "mag.csv"
        c = read_csv_columns(path, MAG_FILE_COLUMNS)
        check_times(path, c["t_s"])
        mag = MagData(t_s=c["t_s"], field_b_T=np.column_stack([c[k] for k in MAG_FILE_COLUMNS[1:]]) * 1e-6,
                      calibrated=mag_calibrated)
    if read_truth and (folder / "truth.csv").exists():
        truth = read_trajectory(folder / "truth.csv")
    return Dataset(imu=imu, start_time_utc=start, gnss=gnss, mag=mag, truth=truth,
                   lever_arm_b_m=lever_b, initial=initial, source=str(folder))


def _clip_flags(path: Path, column: str, bits: np.ndarray | None) -> np.ndarray | None:
    """An imu.csv clipping column (bit 0 x, bit 1 y, bit 2 z; empty = 0) as (n, 3) bool."""
    if bits is None:
        return None
    bits = np.nan_to_num(bits, nan=0.0)
    bad = np.flatnonzero((bits != np.round(bits)) | (bits < 0) | (bits > 7))
    if bad.size:
        raise DatasetError(f"{path}: line {bad[0] + 2}, column {column}: expected an axis bitfield 0..7 "
                           f"(1 x, 2 y, 4 z), got {float(bits[bad[0]]):g}")
    return clipped_axes(bits)


def write_dataset(ds: Dataset, folder: str | Path) -> Path:
    """Write a dataset folder that `read_dataset` reads back to the same numbers. The CSV files
    are written side by side on threads (polars formats without the GIL): 0.13 s instead of 0.2 s
    for a 30-min simulation."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tables = []   # (path, column names, parts): write_numbers' arguments
    imu_columns = list(IMU_FILE_COLUMNS)
    imu_parts = [ds.imu.t_s, ds.imu.gyro_rad_s, ds.imu.accel_m_s2]
    for name, flags in zip(IMU_CLIP_COLUMNS, (ds.imu.gyro_clipped, ds.imu.accel_clipped)):
        if flags is not None:
            imu_columns.append(name)
            imu_parts.append(np.asarray(flags, bool) @ AXIS_BITS)
    tables.append((folder / "imu.csv", imu_columns, imu_parts))
    if ds.gnss is not None:
        g = ds.gnss
        columns = list(GNSS_POSITION_COLUMNS)
        parts = [g.t_s, np.degrees(g.lat_rad), np.degrees(g.lon_rad), g.height_m]
        if np.isfinite(g.vel_ned_m_s).any():
            columns += GNSS_VELOCITY_COLUMNS
            parts.append(g.vel_ned_m_s)
        if np.isfinite(g.std_ned_m).any():
            columns += GNSS_STD_COLUMNS
            parts.append(g.std_ned_m)
        if np.isfinite(g.std_vel_m_s).any():
            columns.append(GNSS_STD_VEL_COLUMN)
            parts.append(g.std_vel_m_s)
        tables.append((folder / "gnss.csv", columns, parts))
    if ds.mag is not None:
        tables.append((folder / "mag.csv", MAG_FILE_COLUMNS, [ds.mag.t_s, ds.mag.field_b_T * 1e6]))
    if ds.truth is not None:
        tables.append((folder / "truth.csv", TRAJECTORY_COLUMNS, trajectory_columns(ds.truth)))
    with ThreadPoolExecutor(max_workers=len(tables)) as pool:
        for done in [pool.submit(write_numbers, *table) for table in tables]:
            done.result()   # a write's error, raised here
    lines = ["[dataset]",
             f'start_time_utc = "{ds.start_time_utc.astimezone(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")}"',
             "gnss_lever_arm_m = [" + ", ".join(repr(float(v)) for v in ds.lever_arm_b_m) + "]"]
    if ds.mag is not None and ds.mag.calibrated:
        lines.append("mag_calibrated = true")
    if ds.initial is not None:
        i = ds.initial
        values = {"lat_deg": math.degrees(i.lat_rad), "lon_deg": math.degrees(i.lon_rad),
                  "height_m": i.height_m, "vel_n_m_s": i.vel_ned_m_s[0], "vel_e_m_s": i.vel_ned_m_s[1],
                  "vel_d_m_s": i.vel_ned_m_s[2], "roll_deg": math.degrees(i.euler_rad[0]),
                  "pitch_deg": math.degrees(i.euler_rad[1]), "yaw_deg": math.degrees(i.euler_rad[2])}
        for key, value in (("std_position_m", i.std_position_m), ("std_velocity_m_s", i.std_velocity_m_s),
                           ("std_roll_pitch_deg", i.std_roll_pitch_rad), ("std_yaw_deg", i.std_yaw_rad)):
            if value is not None:
                values[key] = math.degrees(value) if key.endswith("_deg") else value
        lines += ["", "[initial]"] + [f"{k} = {float(v)!r}" for k, v in values.items()]
    (folder / "dataset.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return folder
