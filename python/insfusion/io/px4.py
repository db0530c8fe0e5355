"""PX4 ULog reader (via pyulog).

What is read, and how it is converted:

- IMU: `sensor_combined` (`gyro_rad[i]`, rad/s, and `accelerometer_m_s2[i]`, m/s^2, each the mean
  over its `gyro_integral_dt` / `accelerometer_integral_dt` interval ending at `timestamp`) or,
  when it is logged at the full rate, `vehicle_imu` (`delta_angle`, `delta_velocity` over
  `delta_angle_dt`, `delta_velocity_dt`, microseconds, ending at `timestamp_sample`), divided by
  their intervals. PX4 has already rotated both into the vehicle body frame FRD
  (`SENS_BOARD_ROT`), so no rotation is applied unless `mounting_rpy_deg` is given.
- GNSS: `vehicle_gps_position` (the fix EKF2 uses), else `sensor_gps`. Latitude/longitude
  in 1e-7 deg (`lat`, `lon`) or degrees (`latitude_deg`, `longitude_deg` in newer PX4);
  height above the ellipsoid `alt_ellipsoid` (mm) or `altitude_ellipsoid_m`, else the MSL
  altitude with a note; NED velocity `vel_n_m_s`... when `vel_ned_valid`; 1-sigma from `eph`
  (each horizontal axis), `epv` (down) and `s_variance_m_s` (speed). Fixes below
  `min_fix_type` (3 = 3-D) and repeated fixes are dropped.
- Magnetometer: `vehicle_magnetometer` (calibrated, body FRD, gauss -> tesla), the instance
  PX4 selected (`sensor_selection.mag_device_id`) when it can be told, else instance 0; failing
  that the raw `sensor_mag` (uncalibrated) with a note.
- `vehicle_attitude` (EKF2's `q`, Hamilton w-x-y-z, FRD body to NED) is kept as
  `Dataset.orientation`: a peer's estimate to compare with, never used for alignment; EKF2's
  position, velocity and biases as `Dataset.peer` (io/px4_estimate.py).
- Time: PX4 stamps are microseconds since boot. t_s = 0 is the first IMU sample; the UTC of
  boot comes from the GNSS `time_utc_usec` (the median over the fixes of `time_utc_usec -
  timestamp - timestamp_time_relative`), so `start_time_utc` is good to the receiver's
  latency (milliseconds).
- Lever arm: `EKF2_GPS_POS_XYZ - EKF2_IMU_POS_XYZ` (body FRD, m) from the log's parameters.
- Sensor settings: EKF2's noise parameters as `Dataset.sensor_settings` (io/px4_settings.py),
  which `insfusion run` uses when no preset or configuration is given.
"""
from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import numpy as np

from ..dataset import AttitudeSeries, Dataset, GnssData, ImuData, MagData, clipped_axes
from ._common import (UTC, DatasetError, apply_mounting, fmt_vec, mounting_matrix,
                      q_normalize, rate_line)
from .px4_estimate import ekf2_estimate
from .px4_settings import settings_from_ekf2

TOPICS = ["sensor_combined", "vehicle_imu", "vehicle_gps_position", "sensor_gps",
          "vehicle_magnetometer", "sensor_mag", "vehicle_attitude", "sensor_selection",
          "vehicle_local_position", "estimator_sensor_bias", "estimator_selector_status"]
GAUSS_TO_TESLA = 1e-4
RELATIVE_TIMESTAMP_INVALID = 2147483647   # PX4's marker for "no accelerometer sample"


def _topics(ulog) -> dict[tuple[str, int], dict[str, np.ndarray]]:
    return {(d.name, d.multi_id): d.data for d in ulog.data_list}


def _vec(data: dict, prefix: str) -> np.ndarray:
    return np.column_stack([np.asarray(data[f"{prefix}[{i}]"], dtype=float) for i in range(3)])


def _stamp_us(data: dict, topic: str = "", notes: list | None = None) -> np.ndarray:
    """A topic's sample times: timestamp_sample where the driver fills it (some leave it 0 in
    every message: PX4 v1.15's GNSS driver), else the publication timestamp, said in notes."""
    stamp = np.asarray(data["timestamp"], dtype=np.int64)
    if "timestamp_sample" not in data:
        return stamp
    sample = np.asarray(data["timestamp_sample"], dtype=np.int64)
    if sample.size and np.all(sample > 0) and np.all(np.diff(sample) >= 0):
        return sample
    if notes is not None:
        notes.append(f"px4: {topic}.timestamp_sample is not a time ({int(np.sum(sample <= 0))} of {sample.size} "
                     "zero, or going backwards): its samples are stamped at their publication time (timestamp)")
    return stamp


def _require(path: Path, topic: str, data: dict, fields: list[str]) -> None:
    missing = [f for f in fields if f not in data]
    if missing:
        raise DatasetError(f"{path}: topic {topic}: missing field(s) {', '.join(missing)}; "
                           f"it has {', '.join(sorted(data))}")


def _median_rate(t_us: np.ndarray) -> float:
    if t_us.size < 3:
        return 0.0
    return 1e6 / float(np.median(np.diff(t_us)))


def _integral_dt_s(values: np.ndarray) -> np.ndarray:
    """PX4 logs the integration interval in microseconds (uint32); very old logs in seconds."""
    v = np.asarray(values, dtype=float)
    if np.issubdtype(np.asarray(values).dtype, np.floating) and np.nanmedian(v) < 1.0:
        return v
    return v * 1e-6


def _read_sensor_combined(path, d, notes, force):
    _require(path, "sensor_combined", d, ["timestamp", "gyro_rad[0]", "accelerometer_m_s2[0]"])
    t_us = np.asarray(d["timestamp"], dtype=np.int64)
    gyro = _vec(d, "gyro_rad")
    accel = _vec(d, "accelerometer_m_s2")
    keep = np.ones(t_us.size, dtype=bool)
    if "accelerometer_timestamp_relative" in d:
        rel = np.asarray(d["accelerometer_timestamp_relative"], dtype=np.int64)
        invalid = rel == RELATIVE_TIMESTAMP_INVALID
        if invalid.any():
            keep &= ~invalid
            notes.append(f"px4: {int(invalid.sum())} sensor_combined samples dropped: no "
                         f"accelerometer sample (accelerometer_timestamp_relative invalid)")
        valid_rel = rel[~invalid]
        if valid_rel.size and np.any(valid_rel != 0):
            notes.append(f"px4: sensor_combined accelerometer stamped up to "
                         f"{np.max(np.abs(valid_rel)) / 1e3:.3g} ms from the gyro; both are used "
                         f"at the gyro's timestamp")
    if "gyro_integral_dt" in d:
        idt = _integral_dt_s(d["gyro_integral_dt"])
        zero = idt <= 0
        if zero.any():
            keep &= ~zero
            notes.append(f"px4: {int(zero.sum())} sensor_combined samples dropped: "
                         f"gyro_integral_dt = 0")
        _check_coverage(path, "sensor_combined", t_us[~zero], idt[~zero], force, notes)
        _note_interval_coverage("sensor_combined", "gyro_integral_dt", t_us, idt, notes)
    gyro_clip = _clip_axes(d, "gyro_clipping", "sensor_combined", "gyro", notes)
    accel_clip = _clip_axes(d, "accelerometer_clipping", "sensor_combined", "accelerometer", notes)
    return (t_us[keep], gyro[keep], accel[keep], _rows(gyro_clip, keep), _rows(accel_clip, keep),
            "sensor_combined")


def _note_interval_coverage(topic: str, field: str, t_us: np.ndarray, integral_dt_s: np.ndarray,
                            notes: list[str]) -> None:
    """Notes on the long intervals (README "Conventions common to all readers"): an interval over
    1.5x the integration time of the sample closing it lost samples, and that sample's mean rate
    fills the rest; one over 1.5x the median that the sample integrates whole counts once."""
    steps_s = np.diff(t_us) * 1e-6
    if steps_s.size == 0:
        return   # one sample: no interval (read_px4 refuses it)
    own_s = integral_dt_s[1:]
    lost = np.flatnonzero(steps_s > 1.5 * own_s)
    if lost.size:
        nominal = float(np.median(integral_dt_s))
        missing = float(np.sum(steps_s[lost] - own_s[lost]))
        notes.append(f"px4: {topic}: {lost.size} interval(s) longer than the sample's "
                     f"own {field}: about {missing / nominal:.0f} samples "
                     f"({missing:.3f} s) were not logged; the rate of the next sample stands "
                     f"for the whole interval")
    whole = np.flatnonzero((steps_s > 1.5 * np.median(steps_s)) & (steps_s <= 1.5 * own_s))
    if whole.size:
        notes.append(f"px4: {topic}: {whole.size} interval(s) longer than 1.5x the median integrated "
                     f"whole by the sample that closes them ({field} the interval, longest "
                     f"{float(steps_s[whole].max()) * 1e3:.4g} ms): each increment counts once; nothing "
                     f"was lost there")


MIN_IMU_COVERAGE = 0.5   # the share of the logged time the IMU samples must integrate over


def refuse(message: str, force: bool, notes: list[str], forced: str) -> None:
    """Data that cannot be navigated: a DatasetError, or with force (insfusion run --force) a
    warning the summary puts first, saying what the run does instead (forced)."""
    if not force:
        raise DatasetError(message)
    notes.append(f"WARNING (--force): {message}. Forced: {forced}")


def _check_coverage(path, topic: str, t_us: np.ndarray, integral_dt_s: np.ndarray, force: bool,
                    notes: list[str]) -> None:
    """A strapdown INS needs the motion: when the samples integrate over less than
    MIN_IMU_COVERAGE of the time they span (a topic logged at a fraction of the sensor's rate,
    each sample holding only its own few milliseconds), the data cannot carry one."""
    span = (t_us[-1] - t_us[0]) * 1e-6 if t_us.size > 1 else 0.0
    covered = float(np.sum(integral_dt_s[1:]))
    if span > 0 and covered < MIN_IMU_COVERAGE * span:
        rate = (t_us.size - 1) / span
        refuse(
            f"{path}: topic {topic}: {t_us.size} samples at {rate:.3g} Hz integrate over {covered:.3g} s of the "
            f"{span:.3g} s they span ({100 * covered / span:.0f} %; median {np.median(integral_dt_s) * 1e3:.3g} ms "
            f"each): {100 - 100 * covered / span:.0f} % of the motion is not in the log, and no INS can run on it. "
            f"Expected the IMU at the sensor's rate (PX4: SDLOG_PROFILE with high-rate sensor_combined)",
            force, notes, "the run goes on, and its attitude and velocity are not to be trusted")


WILD_STAMP_S = 60.0   # no IMU sample lies this far from the stamps around it


def stamps_near_their_neighbours(t_us: np.ndarray) -> np.ndarray:
    """Which stamps lie within WILD_STAMP_S of the stamp before or the one after: an IMU stream is
    dense, so a sample far from both is a corrupt stamp, while each side of a real gap keeps a
    near neighbour on its own side."""
    t = t_us.astype(float)
    step = np.abs(np.diff(t))
    inf = np.array([np.inf])
    return np.minimum(np.concatenate([inf, step]), np.concatenate([step, inf])) <= WILD_STAMP_S * 1e6


def _rows(flags, index):
    """Optional per-sample flags taken at index (None stays None)."""
    return None if flags is None else flags[index]


def _clip_axes(d, field, topic, sensor, notes):
    """PX4's clipping bitfield (bit 0 x, bit 1 y, bit 2 z: any raw sample in the interval at the
    range limit) as (n, 3) bool, or None when the topic does not log it."""
    if field not in d:
        return None
    clipped = clipped_axes(d[field])
    if clipped.any():
        notes.append(f"px4: {int(clipped.any(axis=1).sum())} {topic} samples flag {sensor} clipping (kept; "
                     "the increment they may have lost is added to the process noise)")
    return clipped


def _read_vehicle_imu(path, d, notes, force):
    _require(path, "vehicle_imu", d, ["delta_angle[0]", "delta_velocity[0]", "delta_angle_dt",
                                      "delta_velocity_dt"])
    t_us = _stamp_us(d, "vehicle_imu", notes)
    dang_dt = np.asarray(d["delta_angle_dt"], dtype=float) * 1e-6
    dvel_dt = np.asarray(d["delta_velocity_dt"], dtype=float) * 1e-6
    keep = (dang_dt > 0) & (dvel_dt > 0)
    if not keep.all():
        notes.append(f"px4: {int((~keep).sum())} vehicle_imu samples dropped: zero "
                     f"integration interval")
    _check_coverage(path, "vehicle_imu", t_us[keep], dang_dt[keep], force, notes)
    _note_interval_coverage("vehicle_imu", "delta_angle_dt", t_us[keep], dang_dt[keep], notes)
    gyro = _vec(d, "delta_angle") / np.where(keep, dang_dt, 1.0)[:, None]
    accel = _vec(d, "delta_velocity") / np.where(keep, dvel_dt, 1.0)[:, None]
    gyro_clip = _clip_axes(d, "delta_angle_clipping", "vehicle_imu", "gyro", notes)
    accel_clip = _clip_axes(d, "delta_velocity_clipping", "vehicle_imu", "accelerometer", notes)
    notes.append("px4: IMU from vehicle_imu delta_angle / delta_angle_dt and delta_velocity / "
                 "delta_velocity_dt (mean rates over each interval, stamped at timestamp_sample)")
    return (t_us[keep], gyro[keep], accel[keep], _rows(gyro_clip, keep), _rows(accel_clip, keep),
            "vehicle_imu")


def _pick_instance(topics, name, device_id=None):
    """The instance whose device_id matches (when both are known), else the lowest instance."""
    instances = sorted(i for (n, i) in topics if n == name)
    if not instances:
        return None, instances
    if device_id:
        for i in instances:
            d = topics[(name, i)]
            for key in ("device_id", "accel_device_id"):
                if key in d and len(d[key]) and int(d[key][0]) == int(device_id):
                    return i, instances
    return instances[0], instances


def read_px4(path: str | Path, *, imu_topic: str = "auto", gps_topic: str = "auto",
             mag_topic: str = "auto", mag_instance: int | None = None,
             min_fix_type: int = 3, mounting_rpy_deg=None,
             start_time_utc: dt.datetime | None = None, gps_delay_s: float | None = None,
             force: bool = False) -> Dataset:
    """Read a PX4 `.ulg` log into a Dataset (see the module docstring for the conversions).

    imu_topic: "auto" (vehicle_imu if it is logged at sensor_combined's rate, else
    sensor_combined), "sensor_combined" or "vehicle_imu". gps_topic: "auto",
    "vehicle_gps_position" or "sensor_gps". mag_topic: "auto", "vehicle_magnetometer",
    "sensor_mag" or "none". mounting_rpy_deg: an extra IMU-to-body rotation (roll, pitch, yaw
    of the IMU in the FRD body, degrees) for a board mounted other than PX4 was told. gps_delay_s:
    the receiver's latency, subtracted from the fixes' stamps (None: the log's EKF2_GPS_DELAY).
    force: data that cannot be navigated (an IMU covering less than half of its time, a GNSS or
    magnetometer topic with nothing usable) become a warning in the notes instead of an error;
    the topic with nothing usable is left out."""
    from pyulog import ULog

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file (expected a PX4 .ulg log)")
    try:
        ulog = ULog(str(path), TOPICS)
    except Exception as exc:  # pyulog raises bare Exceptions on a bad header or truncation
        raise DatasetError(f"{path}: not a readable PX4 ULog file: {exc}") from None
    topics = _topics(ulog)
    notes: list[str] = []
    names = {n for (n, _) in topics}
    sw = ulog.msg_info_dict.get("ver_sw_branch") or ulog.msg_info_dict.get("ver_sw", "?")
    notes.append(f"px4: {ulog.msg_info_dict.get('ver_hw', '?')} log, PX4 {sw}; body FRD and "
                 f"NED as logged (PX4 applied SENS_BOARD_ROT = "
                 f"{ulog.initial_parameters.get('SENS_BOARD_ROT', '?')} itself)")

    # --- IMU ---
    choices = {"auto", "sensor_combined", "vehicle_imu"}
    if imu_topic not in choices:
        raise DatasetError(f"{path}: imu_topic: expected one of {', '.join(sorted(choices))}, "
                           f"got {imu_topic!r}")
    selection = topics.get(("sensor_selection", 0), {})
    accel_dev = int(selection["accel_device_id"][-1]) if "accel_device_id" in selection and len(selection["accel_device_id"]) else None
    vi_inst, _ = _pick_instance(topics, "vehicle_imu", accel_dev)
    sc = topics.get(("sensor_combined", 0))
    vi = topics.get(("vehicle_imu", vi_inst)) if vi_inst is not None else None
    if imu_topic == "auto":
        if sc is None and vi is None:
            raise DatasetError(f"{path}: no IMU topic: expected sensor_combined or vehicle_imu; "
                               f"the log has {', '.join(sorted(names)) or 'no data topics'}")
        use_vi = vi is not None and (sc is None or _median_rate(_stamp_us(vi)) >=
                                     0.9 * _median_rate(np.asarray(sc["timestamp"], np.int64)))
        if vi is not None and not use_vi:
            notes.append(f"px4: vehicle_imu is logged at only "
                         f"{_median_rate(_stamp_us(vi)):.3g} Hz (subsampled by the logger); "
                         f"using sensor_combined at "
                         f"{_median_rate(np.asarray(sc['timestamp'], np.int64)):.4g} Hz")
    else:
        use_vi = imu_topic == "vehicle_imu"
        if (vi if use_vi else sc) is None:
            raise DatasetError(f"{path}: topic {imu_topic} is not in the log")
    if use_vi:
        t_us, gyro, accel, gyro_clip, accel_clip, imu_name = _read_vehicle_imu(path, vi, notes, force)
        imu_name = f"vehicle_imu instance {vi_inst}"
    else:
        t_us, gyro, accel, gyro_clip, accel_clip, imu_name = _read_sensor_combined(path, sc, notes, force)
    keep = stamps_near_their_neighbours(t_us)
    if not keep.all():
        notes.append(f"px4: {imu_name}: {int(np.sum(~keep))} sample(s) stamped more than {WILD_STAMP_S:g} s from "
                     f"their neighbours (a corrupt stamp, e.g. a flipped high byte), dropped; the first at "
                     f"sample {int(np.flatnonzero(~keep)[0])}")
        t_us, gyro, accel = t_us[keep], gyro[keep], accel[keep]
        gyro_clip, accel_clip = _rows(gyro_clip, keep), _rows(accel_clip, keep)
    if t_us.size < 2:
        raise DatasetError(f"{path}: topic {imu_name}: {t_us.size} sample(s); expected an IMU stream")
    order = np.argsort(t_us, kind="stable")
    if np.any(np.diff(t_us) <= 0):
        t_sorted = t_us[order]
        dup = np.concatenate([[False], np.diff(t_sorted) == 0])
        notes.append(f"px4: {imu_name}: timestamps out of order or repeated; sorted, "
                     f"{int(dup.sum())} repeated sample(s) dropped")
        order = order[~dup]
    t_us, gyro, accel = t_us[order], gyro[order], accel[order]
    t0_us = int(t_us[0])

    def rel(t):
        return (np.asarray(t, dtype=np.int64) - t0_us) * 1e-6

    imu = ImuData(t_s=rel(t_us), gyro_rad_s=gyro, accel_m_s2=accel,
                  gyro_clipped=_rows(gyro_clip, order), accel_clipped=_rows(accel_clip, order))
    notes.append("px4: " + rate_line(f"IMU ({imu_name})", imu.t_s))

    # --- GNSS ---
    gnss = None
    utc_boot_us = None
    gps_choices = {"auto", "vehicle_gps_position", "sensor_gps", "none"}
    if gps_topic not in gps_choices:
        raise DatasetError(f"{path}: gps_topic: expected one of {', '.join(sorted(gps_choices))}, "
                           f"got {gps_topic!r}")
    if gps_topic == "auto":
        gps_name = next((n for n in ("vehicle_gps_position", "sensor_gps") if (n, 0) in topics), None)
    else:
        gps_name = None if gps_topic == "none" else gps_topic
        if gps_name and (gps_name, 0) not in topics:
            raise DatasetError(f"{path}: topic {gps_name} is not in the log")
    if gps_name:
        if gps_delay_s is None:
            gps_delay_s = float(ulog.initial_parameters.get("EKF2_GPS_DELAY", 0.0)) * 1e-3
            source = "the log's EKF2_GPS_DELAY"
        else:
            source = "gps_delay_s"
        if gps_delay_s:
            notes.append(f"px4: GNSS fixes taken as measured {gps_delay_s * 1e3:.0f} ms before their stamps ({source}: "
                         "the receiver's latency, as the log's own EKF2 fuses them)")
        gnss, utc_boot_us = _read_gps(path, gps_name, topics[(gps_name, 0)], min_fix_type, rel, gps_delay_s, notes,
                                      force)
    else:
        notes.append("px4: no GNSS topic (vehicle_gps_position / sensor_gps) in the log")

    # --- magnetometer ---
    mag = None
    mag_choices = {"auto", "vehicle_magnetometer", "sensor_mag", "none"}
    if mag_topic not in mag_choices:
        raise DatasetError(f"{path}: mag_topic: expected one of {', '.join(sorted(mag_choices))}, "
                           f"got {mag_topic!r}")
    mag_dev = int(selection["mag_device_id"][-1]) if "mag_device_id" in selection and len(selection["mag_device_id"]) else None
    for name in (("vehicle_magnetometer", "sensor_mag") if mag_topic == "auto" else (mag_topic,)):
        if name == "none":
            break
        inst, instances = _pick_instance(topics, name, mag_dev)
        if mag_instance is not None:
            if mag_instance not in instances:
                raise DatasetError(f"{path}: topic {name} has no instance {mag_instance}; it has "
                                   f"{instances}")
            inst = mag_instance
        if inst is None:
            if mag_topic != "auto":
                raise DatasetError(f"{path}: topic {name} is not in the log")
            continue
        d = topics[(name, inst)]
        if name == "vehicle_magnetometer":
            _require(path, name, d, ["magnetometer_ga[0]"])
            field_ga = _vec(d, "magnetometer_ga")
            notes.append(f"px4: magnetometer from vehicle_magnetometer instance {inst} "
                         f"(calibrated by PX4, body FRD), gauss -> tesla"
                         + (f"; other instance(s) {[i for i in instances if i != inst]} not used"
                            if len(instances) > 1 else ""))
        else:
            _require(path, name, d, ["x", "y", "z"])
            field_ga = np.column_stack([np.asarray(d[k], dtype=float) for k in "xyz"])
            notes.append(f"px4: magnetometer from raw sensor_mag instance {inst}: NOT calibrated "
                         f"(no hard/soft-iron correction), gauss -> tesla; expect a magnitude off "
                         f"the model's")
        if mag_dev:
            ext = [bool(topics[("sensor_mag", i)]["is_external"][0]) for (n, i) in topics
                   if n == "sensor_mag" and "device_id" in topics[(n, i)]
                   and len(topics[(n, i)]["device_id"]) and int(topics[(n, i)]["device_id"][0]) == mag_dev
                   and "is_external" in topics[(n, i)]]
            notes.append(f"px4: PX4 selected magnetometer device {mag_dev}"
                         + ((" (external)" if ext[0] else " (internal)") if ext else ""))
        tm = _stamp_us(d, name, notes)
        ok = np.all(np.isfinite(field_ga), axis=1)
        if not ok.any():
            refuse(f"{path}: topic {name}: none of its {ok.size} samples is finite; "
                   f"mag_topic=\"none\" runs without the magnetometer", force, notes,
                   "the run goes without the magnetometer")
            break
        if not ok.all():
            notes.append(f"px4: {int((~ok).sum())} {name} samples dropped: not finite")
        order = np.argsort(tm[ok], kind="stable")
        mag = MagData(t_s=rel(tm[ok][order]), field_b_T=field_ga[ok][order] * GAUSS_TO_TESLA,
                      calibrated=name == "vehicle_magnetometer")
        notes.append("px4: " + rate_line(f"magnetometer ({name})", mag.t_s))
        break
    if mag is None and mag_topic != "none":
        notes.append("px4: no magnetometer topic (vehicle_magnetometer / sensor_mag) in the log")

    # --- PX4's own attitude (peer reference) ---
    orientation = None
    if ("vehicle_attitude", 0) in topics:
        d = topics[("vehicle_attitude", 0)]
        _require(path, "vehicle_attitude", d, ["q[0]", "q[1]", "q[2]", "q[3]"])
        q = np.column_stack([np.asarray(d[f"q[{i}]"], dtype=float) for i in range(4)])
        ok = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.5)
        ta = _stamp_us(d)[ok]
        orientation = AttitudeSeries(t_s=rel(ta), q_nb=q_normalize(q[ok]),
                                     source="PX4 vehicle_attitude (EKF2 estimate; a peer "
                                            "reference, not used for alignment)")
        notes.append("px4: vehicle_attitude kept as Dataset.orientation (PX4's own estimate, "
                     "for comparison only)")

    # --- time ---
    assumed = False
    if start_time_utc is not None:
        start = start_time_utc if start_time_utc.tzinfo else start_time_utc.replace(tzinfo=UTC)
        start = start.astimezone(UTC)
        notes.append(f"px4: start_time_utc given by the caller: {start.isoformat()}")
    elif utc_boot_us is not None:
        try:
            start = dt.datetime(1970, 1, 1, tzinfo=UTC) + dt.timedelta(microseconds=utc_boot_us + t0_us)
        except OverflowError:   # a corrupt stamp puts the first sample beyond any date
            raise DatasetError(f"{path}: the first IMU stamp ({t0_us} us of the boot clock) plus the GNSS "
                               f"time_utc_usec offset ({utc_boot_us} us) is no date: expected microseconds "
                               f"since 1970 within datetime's years 1 to 9999") from None
    else:
        start = dt.datetime(1970, 1, 1, tzinfo=UTC)
        assumed = True
        notes.append("px4: no GNSS UTC time in the log (time_utc_usec): start_time_utc unknown, "
                     "set to 1970-01-01 (pass start_time_utc=)")

    # --- lever arm ---
    params = ulog.initial_parameters
    gps_pos = np.array([float(params.get(f"EKF2_GPS_POS_{a}", 0.0)) for a in "XYZ"])
    imu_pos = np.array([float(params.get(f"EKF2_IMU_POS_{a}", 0.0)) for a in "XYZ"])
    lever = gps_pos - imu_pos
    notes.append(f"px4: GNSS lever arm {fmt_vec(lever)} m (EKF2_GPS_POS - EKF2_IMU_POS, body FRD)")

    # --- extras ---
    dropouts = getattr(ulog, "dropouts", [])
    if dropouts:
        total = sum(getattr(x, "duration", 0) for x in dropouts)
        notes.append(f"px4: the logger reports {len(dropouts)} dropout(s), {total} ms in all")
    for m in list(getattr(ulog, "logged_messages", []))[:10]:
        notes.append(f"px4: log message at t = {(m.timestamp - t0_us) * 1e-6:.3f} s: "
                     f"{m.log_level_str()} {m.message}")

    peer = ekf2_estimate(topics, _stamp_us, rel, topics.get((gps_name, 0)) if gps_name else None, notes)
    settings, settings_source = settings_from_ekf2(params)
    ds = Dataset(imu=imu, start_time_utc=start, gnss=gnss, mag=mag, lever_arm_b_m=lever,
                 source=str(path), notes=notes, orientation=orientation, peer=peer,
                 start_time_assumed=assumed, sensor_settings=settings, sensor_settings_source=settings_source)
    if mounting_rpy_deg is not None:
        apply_mounting(ds, mounting_matrix(f"{path}", mounting_rpy_deg), "px4",
                       f"mounting_rpy_deg = {tuple(mounting_rpy_deg)}")
    return ds


def _read_gps(path, name, d, min_fix_type, rel, delay_s, notes, force):
    if "latitude_deg" in d:
        lat = np.asarray(d["latitude_deg"], dtype=float)
        lon = np.asarray(d["longitude_deg"], dtype=float)
        unit = "degrees"
    else:
        _require(path, name, d, ["lat", "lon"])
        lat = np.asarray(d["lat"], dtype=float) * 1e-7
        lon = np.asarray(d["lon"], dtype=float) * 1e-7
        unit = "1e-7 degrees"
    height = None
    for key, scale in (("altitude_ellipsoid_m", 1.0), ("alt_ellipsoid", 1e-3)):
        if key in d and np.any(np.asarray(d[key]) != 0):
            height = np.asarray(d[key], dtype=float) * scale
            hnote = f"height above the ellipsoid from {key}"
            break
    if height is None:
        for key, scale in (("altitude_msl_m", 1.0), ("alt", 1e-3)):
            if key in d:
                height = np.asarray(d[key], dtype=float) * scale
                hnote = (f"height from {key}: MEAN SEA LEVEL, not ellipsoidal (the log has no "
                         f"ellipsoid height; off by the geoid undulation)")
                break
    if height is None:
        raise DatasetError(f"{path}: topic {name}: no altitude field (alt_ellipsoid, alt, "
                           f"altitude_ellipsoid_m or altitude_msl_m)")
    m = lat.size
    t_us = _stamp_us(d, name, notes)
    keep = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(height)
    why = []
    if "fix_type" in d:
        low = np.asarray(d["fix_type"]) < min_fix_type
        if (low & keep).any():
            why.append(f"{int((low & keep).sum())} with fix_type < {min_fix_type}")
        keep &= ~low
    if "time_utc_usec" in d:
        utc = np.asarray(d["time_utc_usec"], dtype=np.int64)
        rep = np.zeros(m, dtype=bool)
        rep[1:] = (utc[1:] == utc[:-1]) & (utc[1:] > 0)
        if (rep & keep).any():
            why.append(f"{int((rep & keep).sum())} repeating the previous fix (same time_utc_usec)")
        keep &= ~rep
    else:
        utc = None
    if not keep.any():   # a GNSS topic with nothing to navigate by is the log's problem, not a quiet INS-only run
        refuse(f"{path}: topic {name}: none of its {m} fixes is usable ("
               + ("; ".join(why) if why else "no finite latitude, longitude and height")
               + f"); min_fix_type= (now {min_fix_type}) admits weaker fixes", force, notes, "the run goes without GNSS")
        return None, None
    if why:
        notes.append(f"px4: {name}: fixes dropped: " + "; ".join(why))
    vel = np.full((m, 3), math.nan)
    if "vel_n_m_s" in d:
        vel = np.column_stack([np.asarray(d[k], dtype=float) for k in ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")])
        if "vel_ned_valid" in d:
            bad = np.asarray(d["vel_ned_valid"]) == 0
            if (bad & keep).any():
                notes.append(f"px4: {name}: {int((bad & keep).sum())} fixes without a valid NED "
                             f"velocity (vel_ned_valid = 0): velocity NaN there")
            vel[bad] = math.nan
    std = np.full((m, 3), math.nan)
    if "eph" in d and "epv" in d:
        eph = np.asarray(d["eph"], dtype=float)
        epv = np.asarray(d["epv"], dtype=float)
        std = np.column_stack([eph, eph, epv])
        std[~(std > 0)] = math.nan
    std_vel = np.asarray(d["s_variance_m_s"], dtype=float).copy() if "s_variance_m_s" in d else np.full(m, math.nan)
    std_vel[~(std_vel > 0)] = math.nan
    order = np.flatnonzero(keep)
    order = order[np.argsort(t_us[order], kind="stable")]
    gnss = GnssData(t_s=rel(t_us[order]) - delay_s, lat_rad=np.radians(lat[order]), lon_rad=np.radians(lon[order]),
                    height_m=height[order], vel_ned_m_s=vel[order], std_ned_m=std[order],
                    std_vel_m_s=std_vel[order])
    notes.append(f"px4: GNSS from {name}: lat/lon in {unit}, {hnote}; std N = std E = eph, "
                 f"std D = epv, std_vel = s_variance_m_s (PX4's accuracy estimates, used as 1-sigma)")
    notes.append("px4: " + rate_line(f"GNSS ({name})", gnss.t_s))
    utc_boot_us = None
    if utc is not None:
        valid = keep & (utc > 0)
        if valid.any():
            rel_us = np.asarray(d.get("timestamp_time_relative", np.zeros(m)), dtype=np.int64)
            stamp = np.asarray(d["timestamp"], dtype=np.int64) + rel_us
            offsets = utc[valid] - stamp[valid]
            utc_boot_us = int(np.median(offsets))
            spread = (offsets.max() - offsets.min()) * 1e-3
            notes.append(f"px4: start_time_utc from {name}.time_utc_usec over {int(valid.sum())} "
                         f"fixes (UTC - boot clock spread {spread:.3g} ms)")
    return gnss, utc_boot_us

