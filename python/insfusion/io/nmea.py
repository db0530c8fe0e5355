"""NMEA 0183 GNSS input (via pynmea2): GGA, RMC, VTG and, when present, GST.

An epoch is the run of sentences sharing a UTC time of day (VTG, which has none, joins the
epoch it follows). From each epoch:

- position from GGA (latitude, longitude; height = MSL altitude + geoid separation, i.e. above
  the ellipsoid; MSL with a note when the receiver leaves the separation empty); epochs with
  fix quality 0, or with an RMC but no GGA (no height), are dropped with a note;
- horizontal velocity from RMC (speed in knots, true course) or VTG (km/h, true track):
  vel_n = v cos(course), vel_e = v sin(course); NMEA has no vertical velocity, so vel_d is NaN;
- 1-sigma from GST (latitude, longitude, altitude std in m) when present, else NaN;
- the date from RMC (`date=` when there is none; a later midnight is followed).

Sentences with a bad checksum, that cannot be parsed or whose position is out of range are
skipped and counted in the notes.
"""
from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import numpy as np

from ..dataset import Dataset, GnssData
from ._common import UTC, DatasetError, empty_imu, rate_line

KNOT = 1852.0 / 3600.0
KMH = 1000.0 / 3600.0
DEFAULT_DATE = dt.date(2025, 1, 1)


def _f(x):
    """A field as a finite float; NaN (not given) when empty, not a number, or infinite."""
    if x is None or x == "":
        return math.nan
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


def parse_nmea(path: str | Path, *, date: dt.date | None = None):
    """(list of epoch dicts in time order with 'utc' datetimes, notes, date_assumed)."""
    import pynmea2

    path = Path(path)
    try:
        text = path.read_text(encoding="ascii", errors="replace")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read: {exc.strerror}") from None
    notes: list[str] = []
    bad_checksum = unparsed = other = 0
    epochs: list[dict] = []
    cur: dict | None = None
    first_bad = None
    for lineno, line in enumerate(text.splitlines(), start=1):
        k = line.find("$")
        if k < 0:
            continue
        s = line[k:].strip()
        try:
            msg = pynmea2.parse(s, check=False)
        except pynmea2.ChecksumError:
            bad_checksum += 1
            first_bad = first_bad or lineno
            continue
        except (pynmea2.ParseError, ValueError, TypeError, AttributeError):
            unparsed += 1
            first_bad = first_bad or lineno
            continue
        kind = type(msg).__name__
        if kind not in ("GGA", "RMC", "VTG", "GST"):
            other += 1
            continue
        try:
            tod = getattr(msg, "timestamp", None) if kind != "VTG" else None
            if kind != "VTG" and not isinstance(tod, dt.time):
                unparsed += 1       # no time (pynmea2 leaves a garbled one a string): no epoch
                first_bad = first_bad or lineno
                continue
            if kind != "VTG" and (cur is None or cur["tod"] != tod):
                cur = {"tod": tod, "line": lineno}
                epochs.append(cur)
            if cur is None:
                continue
            if kind == "GGA":
                if not (msg.lat and msg.lon):   # empty fields, which pynmea2 reads as 0 deg
                    cur["gga_no_position"] = True
                    continue
                if not (abs(msg.latitude) <= 90.0 and abs(msg.longitude) <= 180.0):
                    raise ValueError("latitude or longitude out of range")     # counted as unparsed
                cur["gga"] = (msg.latitude, msg.longitude, int(msg.gps_qual or 0), _f(msg.altitude),
                              _f(msg.geo_sep), _f(msg.horizontal_dil))
            elif kind == "RMC":
                if msg.datestamp is not None and not isinstance(msg.datestamp, dt.date):
                    raise ValueError("garbled date")       # pynmea2 leaves it a string; counted as unparsed
                cur["rmc"] = (msg.status, _f(msg.spd_over_grnd) * KNOT, _f(msg.true_course),
                              msg.datestamp, msg.latitude, msg.longitude)
            elif kind == "VTG":
                spd = _f(getattr(msg, "spd_over_grnd_kmph", None)) * KMH
                if math.isnan(spd):
                    spd = _f(getattr(msg, "spd_over_grnd_kts", None)) * KNOT
                cur.setdefault("vtg", (spd, _f(msg.true_track)))
            elif kind == "GST":
                std = (_f(msg.std_dev_latitude), _f(msg.std_dev_longitude), _f(msg.std_dev_altitude))
                cur["gst"] = tuple(v if v > 0 else math.nan for v in std)   # a 1-sigma of 0: not given
        except (ValueError, TypeError, AttributeError):
            unparsed += 1
            first_bad = first_bad or lineno
    if bad_checksum or unparsed:
        notes.append(f"nmea: {path.name}: {bad_checksum} sentence(s) with a bad checksum and "
                     f"{unparsed} that could not be parsed were skipped (first at line {first_bad})")
    if other:
        notes.append(f"nmea: {path.name}: {other} sentence(s) of other types (GSA, GSV, ...) not used")
    if not epochs:
        raise DatasetError(f"{path}: no GGA, RMC, VTG or GST sentence with a time found "
                           f"(expected NMEA 0183 text with lines like $GPGGA,...)")
    # dates: from RMC, carried forward; before the first RMC, from the first RMC's date
    assumed = False
    dates = [e["rmc"][3] if "rmc" in e and e["rmc"][3] else None for e in epochs]
    known = [d for d in dates if d]
    day = known[0] if known else (date or DEFAULT_DATE)
    if not known and date is None:
        assumed = True
        notes.append(f"nmea: {path.name}: no RMC date: {DEFAULT_DATE} assumed (pass date=)")
    elif not known:
        notes.append(f"nmea: {path.name}: no RMC date: date {date} given by the caller")
    else:
        notes.append(f"nmea: {path.name}: date from RMC")
    prev = None
    for e, d in zip(epochs, dates):
        tod = e["tod"]
        if d:
            day = d
        elif prev is not None and (dt.datetime.combine(day, tod.replace(tzinfo=None)) <
                                   prev - dt.timedelta(hours=12)):
            day = day + dt.timedelta(days=1)
        utc = dt.datetime.combine(day, tod.replace(tzinfo=None)).replace(tzinfo=UTC)
        e["utc"] = utc
        prev = utc.replace(tzinfo=None)
    return epochs, notes, assumed


def read_nmea_gnss(path: str | Path, *, date: dt.date | None = None,
                   t0_utc: dt.datetime | None = None):
    """(GnssData with t_s from t0_utc (default: the first fix), t0_utc, notes, date_assumed)."""
    path = Path(path)
    epochs, notes, assumed = parse_nmea(path, date=date)
    rows = []
    no_fix = no_gga = no_position = 0
    msl = 0
    for e in epochs:
        if "gga" not in e and e.get("gga_no_position"):
            no_position += 1
            continue
        if "gga" not in e:
            no_gga += 1
            continue
        lat, lon, qual, alt, sep, hdop = e["gga"]
        if qual == 0 or math.isnan(alt):
            no_fix += 1
            continue
        if "rmc" in e and e["rmc"][0] == "V":
            no_fix += 1
            continue
        if math.isnan(sep):
            msl += 1
            h = alt
        else:
            h = alt + sep
        spd, crs = (e["rmc"][1], e["rmc"][2]) if "rmc" in e else e.get("vtg", (math.nan, math.nan))
        if math.isnan(spd) and "vtg" in e:
            spd, crs = e["vtg"]
        if not math.isnan(spd) and math.isnan(crs) and spd == 0.0:
            crs = 0.0
        vn, ve = (spd * math.cos(math.radians(crs)), spd * math.sin(math.radians(crs))) \
            if not (math.isnan(spd) or math.isnan(crs)) else (math.nan, math.nan)
        sn, se, sd = e.get("gst", (math.nan, math.nan, math.nan))
        rows.append((e["utc"], lat, lon, h, vn, ve, sn, se, sd))
    if no_fix:
        notes.append(f"nmea: {path.name}: {no_fix} epoch(s) dropped: no fix (GGA quality 0 or RMC "
                     f"status V)")
    if no_position:
        notes.append(f"nmea: {path.name}: {no_position} epoch(s) dropped: GGA with empty latitude or "
                     f"longitude (no position, whatever its fix quality)")
    if no_gga:
        notes.append(f"nmea: {path.name}: {no_gga} epoch(s) without GGA dropped (no height)")
    if msl:
        notes.append(f"nmea: {path.name}: {msl} fix(es) without a geoid separation: height is the "
                     f"MSL altitude, not ellipsoidal")
    if not rows:
        raise DatasetError(f"{path}: no usable fix (GGA with fix quality > 0)")
    t0 = t0_utc or rows[0][0]
    t = np.array([(r[0] - t0).total_seconds() for r in rows])
    arr = np.array([r[1:] for r in rows], dtype=float)
    order = np.argsort(t, kind="stable")
    t, arr = t[order], arr[order]
    m = t.size
    vel = np.column_stack([arr[:, 3], arr[:, 4], np.full(m, math.nan)])
    gnss = GnssData(t_s=t, lat_rad=np.radians(arr[:, 0]), lon_rad=np.radians(arr[:, 1]),
                    height_m=arr[:, 2], vel_ned_m_s=vel, std_ned_m=arr[:, 5:8],
                    std_vel_m_s=np.full(m, math.nan))
    has_v = np.isfinite(vel[:, 0]).sum()
    notes.append(f"nmea: {path.name}: {m} fixes; horizontal velocity from RMC/VTG on {has_v} "
                 f"(vel_d NaN: NMEA has none); std from GST on "
                 f"{int(np.isfinite(arr[:, 5]).sum())} (NaN elsewhere)")
    notes.append("nmea: " + rate_line("GNSS", gnss.t_s))
    return gnss, t0, notes, assumed


def read_nmea(path: str | Path, *, date: dt.date | None = None) -> Dataset:
    """An NMEA file as a Dataset: GNSS only (the IMU is empty); t_s = 0 at the first fix."""
    gnss, t0, notes, assumed = read_nmea_gnss(path, date=date)
    notes.append("nmea: GNSS only: the dataset has no IMU samples (combine with an IMU log via "
                 "attach_nmea or load(..., nmea=PATH))")
    return Dataset(imu=empty_imu(), start_time_utc=t0, gnss=gnss, source=str(path), notes=notes,
                   start_time_assumed=assumed)


def attach_nmea(ds: Dataset, path: str | Path, *, date: dt.date | None = None) -> Dataset:
    """Replace ds.gnss by the fixes of an NMEA file, placed on ds's clock by their UTC times."""
    if date is None:
        date = ds.start_time_utc.date()
    gnss, _, notes, assumed = read_nmea_gnss(path, date=date, t0_utc=ds.start_time_utc)
    if ds.gnss is not None:
        notes.append(f"nmea: GNSS of {ds.source} ({ds.gnss.t_s.size} fixes) replaced by {Path(path).name}")
    ds.gnss = gnss
    ds.notes += notes
    if ds.imu.t_s.size:
        inside = (gnss.t_s >= ds.imu.t_s[0]) & (gnss.t_s <= ds.imu.t_s[-1])
        if not inside.any():
            ds.notes.append(f"nmea: WARNING none of the {gnss.t_s.size} fixes falls in the IMU's time "
                            f"span: check the dates/clocks (start_time_utc {ds.start_time_utc.isoformat()})")
        elif (~inside).any():
            ds.notes.append(f"nmea: {int((~inside).sum())} fixes fall outside the IMU's time span")
    return ds
