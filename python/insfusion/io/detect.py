"""Format detection (`load`) and a short human summary of a dataset (`describe`)."""
from __future__ import annotations

import inspect
import math
from pathlib import Path

import numpy as np

from ..dataset import Dataset, DatasetError, read_dataset
from ._common import find_gaps, fmt_vec

FORMATS = ("dataset", "px4", "rosbag", "kfgins", "gnssinssim", "nmea")


def _text_head(path: Path, n: int = 20) -> list[str]:
    try:
        with open(path, "r", encoding="ascii", errors="replace") as f:
            out = []
            for line in f:
                if line.strip():
                    out.append(line.strip())
                if len(out) >= n:
                    break
            return out
    except OSError:
        return []


def _numeric_rows(lines: list[str]) -> list[list[float]] | None:
    rows = []
    for s in lines:
        if s[0] in "#%":
            continue
        try:
            rows.append([float(c) for c in s.replace(",", " ").split()])
        except ValueError:
            return None
    return rows or None


def classify_kfgins_text(path: Path) -> str | None:
    """'imu', 'gnss', 'nav' for a KF-GINS text file judged by its column count and values."""
    rows = _numeric_rows(_text_head(path, 50))
    if not rows or len({len(r) for r in rows}) != 1:
        return None
    a = np.array(rows)
    n = a.shape[1]
    if n == 11:
        return "nav"
    if n == 13:
        return "gnss"
    if n in (7, 8):
        step = np.median(np.diff(a[:, 0])) if a.shape[0] > 1 else math.nan
        small = np.all(np.abs(a[:, 1:4]) < 0.5) and np.all(np.abs(a[:, 4:7]) < 5.0)
        latlon = np.all(np.abs(a[:, 1]) <= 90) and np.all(np.abs(a[:, 2]) <= 360) and np.all(a[:, 4:7] > 0)
        if n == 8 or (small and not (latlon and step >= 0.2)):
            return "imu"
        if latlon:
            return "gnss"
    return None


def detect_format(path: str | Path) -> str:
    """One of FORMATS for a path, or a DatasetError saying what was looked for."""
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"{p}: no such file or folder")
    if p.is_dir():
        if (p / "dataset.toml").exists():
            return "dataset"
        if (p / "metadata.yaml").exists() or any(p.glob("*.db3")) or any(p.glob("*.mcap")):
            return "rosbag"
        if (p / "time.csv").exists() and any(p.glob("gyro-*.csv")):
            return "gnssinssim"
        if _kfgins_config_in(p) or _kfgins_files_in(p).get("imu"):
            return "kfgins"
        raise DatasetError(f"{p}: folder of no known format: expected dataset.toml (insfusion), "
                           f"metadata.yaml/.db3/.mcap (ROS 2 bag), time.csv + gyro-N.csv "
                           f"(gnss-ins-sim), or a KF-GINS configuration / IMU text file")
    suffix = p.suffix.lower()
    if suffix == ".ulg":
        return "px4"
    if suffix in (".bag", ".db3", ".mcap") or p.name == "metadata.yaml":
        return "rosbag"
    if suffix in (".yaml", ".yml"):
        return "kfgins"
    head = _text_head(p, 20)
    if suffix == ".nmea" or any(s.lstrip().startswith(("$G", "$B")) for s in head[:20]):
        return "nmea"
    if classify_kfgins_text(p):
        return "kfgins"
    raise DatasetError(f"{p}: format not recognised: expected a .ulg (PX4), .bag (ROS 1), NMEA "
                       f"text ($G... sentences), a KF-GINS text file (7/8, 13 or 11 numeric "
                       f"columns) or a dataset folder")


def _kfgins_config_in(folder: Path) -> Path | None:
    for y in sorted(folder.glob("*.y*ml")):
        try:
            text = y.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        if "imupath" in text:
            return y
    return None


def _kfgins_files_in(folder: Path) -> dict[str, Path]:
    found: dict[str, Path] = {}
    for f in sorted(list(folder.glob("*.txt")) + list(folder.glob("*.nav")) + list(folder.glob("*.pos"))):
        kind = classify_kfgins_text(f)
        if kind and kind not in found:
            found[kind] = f
    return found


def _call(reader, where: str, *args, **options):
    params = inspect.signature(reader).parameters
    known = {k for k, v in params.items() if v.kind in (inspect.Parameter.KEYWORD_ONLY,
                                                       inspect.Parameter.POSITIONAL_OR_KEYWORD)}
    if args:
        known -= set(list(params)[:len(args)])
    unknown = sorted(set(options) - known)
    if unknown:
        raise DatasetError(f"{where}: option(s) {', '.join(unknown)} not understood by the "
                           f"{reader.__module__.rsplit('.', 1)[-1]} reader; it takes "
                           f"{', '.join(sorted(known)) or 'none'}")
    return reader(*args, **options)


def load(path: str | Path, *, format: str | None = None, nmea: str | Path | None = None,
         read_truth: bool = True, force: bool = False, **options) -> Dataset:
    """Read any supported input into a Dataset, detecting the format unless `format` is given.

    options go to the format's reader (e.g. mounting_rpy_deg for a ROS bag, gps_week for
    KF-GINS); an option the reader does not take is an error. nmea: a file of NMEA sentences
    whose fixes replace the dataset's GNSS (placed by their UTC times). read_truth=False skips
    a truth that comes beside the data (a dataset's truth.csv, a KF-GINS .nav found beside the
    IMU file or named by truthpath), which a run does not need. force: the PX4 reader's refusals of
    data that cannot be navigated become warnings in the notes (io/px4.py `refuse`); the other
    readers have none of that kind."""
    p = Path(path)
    fmt = format or detect_format(p)
    if fmt not in FORMATS:
        raise DatasetError(f"{p}: format {fmt!r} unknown; expected one of {', '.join(FORMATS)}")
    if fmt == "dataset":
        if options:
            raise DatasetError(f"{p}: a dataset folder takes no options (got {', '.join(sorted(options))})")
        ds = read_dataset(p, read_truth)
    elif fmt == "px4":
        from .px4 import read_px4
        ds = _call(read_px4, str(p), p, force=force, **options)
    elif fmt == "rosbag":
        from .rosbag import read_rosbag
        ds = _call(read_rosbag, str(p), p, **options)
    elif fmt == "gnssinssim":
        from .gnssinssim import read_gnssinssim
        ds = _call(read_gnssinssim, str(p), p, **options)
    elif fmt == "nmea":
        from .nmea import read_nmea
        ds = _call(read_nmea, str(p), p, **options)
    else:
        from .kfgins import read_kfgins
        if p.is_dir():
            cfg = _kfgins_config_in(p)
            if cfg is not None:
                ds = _call(read_kfgins, str(p), config=cfg, read_truth=read_truth, **options)
            else:
                files = _kfgins_files_in(p)
                ds = _call(read_kfgins, str(p), imu=files.get("imu"), gnss=files.get("gnss"),
                           truth=files.get("nav") if read_truth else None, **options)
        elif p.suffix.lower() in (".yaml", ".yml"):
            ds = _call(read_kfgins, str(p), config=p, read_truth=read_truth, **options)
        else:
            kind = classify_kfgins_text(p)
            key = {"imu": "imu", "gnss": "gnss", "nav": "truth"}[kind]
            extra = {}
            if kind == "imu":
                # pick up a GNSS and a .nav file next to it, as KF-GINS datasets ship them
                sib = _kfgins_files_in(p.parent)
                if "gnss" in sib and "gnss" not in options:
                    extra["gnss"] = sib["gnss"]
                if "nav" in sib and "truth" not in options and read_truth:
                    extra["truth"] = sib["nav"]
            args = {key: p, **extra, **options}
            ds = _call(read_kfgins, str(p), **args)
            if extra:
                ds.notes.append(f"kf-gins: also read {', '.join(str(v.name) for v in extra.values())} "
                                f"found next to {p.name}")
    if nmea is not None:
        from .nmea import attach_nmea
        attach_nmea(ds, nmea)
    if not ds.notes or not ds.notes[0].startswith("format:"):
        ds.notes.insert(0, f"format: {fmt} ({p})")
    return ds


def _rate(t: np.ndarray) -> str:
    if t.size < 2:
        return f"{t.size} sample(s)"
    g = find_gaps(t)
    nominal = g.nominal_dt_s if not math.isnan(g.nominal_dt_s) else float(np.mean(np.diff(t)))
    rate = 1 / nominal if nominal > 0 else math.nan     # nan: all stamps the same
    text = (f"{t.size} samples, {rate:.4g} Hz (median interval {nominal * 1e3:.4g} ms), "
            f"t = {t[0]:.3f} .. {t[-1]:.3f} s")
    if g.count:
        k = int(np.argmax(g.lengths_s))
        text += (f"; {g.count} gap(s) > 1.5x nominal, longest {g.lengths_s[k]:.3f} s after "
                 f"t = {g.starts_s[k]:.3f} s")
    else:
        text += "; no gaps"
    return text


def describe(ds: Dataset) -> str:
    """A short summary: source, time span and UTC, rates and gaps per sensor, what was dropped
    and why (the readers' notes), and the orientation / mounting / lever arm / initial state."""
    lines = [f"source: {ds.source}",
             f"start (UTC of t = 0): {ds.start_time_utc.isoformat()}"
             + ("  [ASSUMED: the input carries no date]" if ds.start_time_assumed else "")]
    spans = [x.t_s for x in (ds.imu, ds.gnss, ds.mag) if x is not None and x.t_s.size]
    if spans:
        lo = min(float(s[0]) for s in spans)
        hi = max(float(s[-1]) for s in spans)
        lines.append(f"time span: {lo:.3f} .. {hi:.3f} s ({hi - lo:.3f} s)")
    imu = ds.imu
    if imu.t_s.size:
        lines.append(f"IMU: {_rate(imu.t_s)}")
        n = min(imu.t_s.size, max(10, int(np.searchsorted(imu.t_s, imu.t_s[0] + 1.0))))
        f0 = imu.accel_m_s2[:n].mean(axis=0)
        w0 = imu.gyro_rad_s[:n].mean(axis=0)
        lines.append(f"     first {n} samples: mean specific force {fmt_vec(f0, 3)} m/s^2 "
                     f"(|f| {np.linalg.norm(f0):.3f}), mean rate {fmt_vec(np.degrees(w0), 3)} deg/s")
        for sensor, flags in (("gyro", imu.gyro_clipped), ("accelerometer", imu.accel_clipped)):
            if flags is not None and np.any(flags):
                lines.append(f"     {sensor} clipped in {int(np.any(flags, axis=1).sum())} sample(s) "
                             f"(x, y, z: {', '.join(str(int(n)) for n in np.sum(flags, axis=0))})")
    else:
        lines.append("IMU: none")
    if ds.gnss is not None and ds.gnss.t_s.size:
        g = ds.gnss
        parts = [_rate(g.t_s)]
        parts.append("velocity " + ("yes" if np.isfinite(g.vel_ned_m_s).any() else "no"))
        parts.append("std " + ("yes" if np.isfinite(g.std_ned_m).any() else "no"))
        lines.append("GNSS: " + "; ".join(parts))
        lines.append(f"     first fix {math.degrees(g.lat_rad[0]):.6f} N {math.degrees(g.lon_rad[0]):.6f} E "
                     f"{g.height_m[0]:.1f} m; height {np.min(g.height_m):.1f} .. {np.max(g.height_m):.1f} m")
    else:
        lines.append("GNSS: none")
    if ds.mag is not None and ds.mag.t_s.size:
        b = np.linalg.norm(ds.mag.field_b_T, axis=1) * 1e6
        lines.append(f"magnetometer: {_rate(ds.mag.t_s)}; |B| {np.mean(b):.2f} uT "
                     f"({np.min(b):.2f} .. {np.max(b):.2f})")
    else:
        lines.append("magnetometer: none")
    if ds.truth is not None and ds.truth.t_s.size:
        lines.append(f"truth: {ds.truth.t_s.size} epochs, t = {ds.truth.t_s[0]:.3f} .. {ds.truth.t_s[-1]:.3f} s")
    elif ds.truth is not None:
        lines.append("truth: no epochs")
    if ds.orientation is not None:
        lines.append(f"orientation from the log: {ds.orientation.t_s.size} samples, {ds.orientation.source}")
    if ds.C_b_imu is not None:
        lines.append("IMU-to-body rotation applied: " + "; ".join(fmt_vec(r, 4) for r in ds.C_b_imu))
    lines.append(f"GNSS lever arm (body FRD): {fmt_vec(ds.lever_arm_b_m)} m")
    if ds.initial is not None:
        i = ds.initial
        lines.append(f"initial state given: {math.degrees(i.lat_rad):.6f} N {math.degrees(i.lon_rad):.6f} E "
                     f"{i.height_m:.1f} m, roll/pitch/yaw {fmt_vec(np.degrees(i.euler_rad), 2)} deg")
    else:
        lines.append("initial state: not given (the navigator aligns itself)")
    if ds.notes:
        lines.append("notes:")
        lines += [f"  - {n}" for n in ds.notes]
    return "\n".join(lines)
