"""ROS 1 (.bag) and ROS 2 (folder with metadata.yaml, .db3 or .mcap) bag reader (via rosbags).

What is read (topics found by message type when not named; see `read_rosbag`):

- `sensor_msgs/Imu`: `angular_velocity` (rad/s), `linear_acceleration` (m/s^2, specific force,
  gravity included) and, when given (`orientation_covariance[0] != -1`), `orientation`.
- `sensor_msgs/NavSatFix`: latitude, longitude (deg), `altitude` (m, above the WGS-84
  ellipsoid by the message definition; many NMEA drivers put the MSL altitude there), and the
  1-sigma from `position_covariance` (ENU, m^2) unless its type is UNKNOWN. Fixes with
  `status.status < 0` (NO_FIX) are dropped.
- `sensor_msgs/MagneticField`: `magnetic_field` (T).
- a GNSS velocity `geometry_msgs/TwistStamped` or `TwistWithCovarianceStamped` (ENU, m/s, as
  nmea_navsat_driver's `vel` and ublox's `fix_velocity`), attached to the nearest fix.
- `nav_msgs/Odometry` (wheel odometry): its twist kept as `Dataset.peer`, for comparison only
  (io/ros_odometry.py).

Conventions converted: ROS bodies are forward-left-up (FLU) and the world east-north-up (REP
103/105); ours are FRD and NED. Vectors: v_FRD = diag(1, -1, -1) v_FLU. Orientation:
C_nb = C_NED_ENU C_ENU_imu C_b_imu^T. Time: header stamps (sensor time), t_s = 0 at the first
IMU sample; ROS time is Unix time, taken as UTC.

Mounting: an IMU not aligned with the vehicle's base frame is rotated into it, from (in order)
`mounting_rpy_deg` (roll, pitch, yaw of the IMU frame in the base frame, degrees, exactly the
angles of a `static_transform_publisher base_link imu_link` call, whose order is yaw pitch
roll), or a `/tf_static` (or `/tf`) transform from `base_frame` to the IMU's `frame_id` found in
the bag. Without either, a note says where gravity points at rest.
"""
from __future__ import annotations

import datetime as dt
import math
import re
from pathlib import Path

import numpy as np

from ..dataset import AttitudeSeries, Dataset, GnssData, ImuData, InitialState, MagData
from ._common import (C_FRD_FLU, C_NED_ENU, UTC, DatasetError, C_from_q, datetime_from_ns,
                      euler_from_C, fmt_vec, mounting_matrix, q_from_C, rate_line)
from .ros_odometry import ODOMETRY_TYPE, odometry_peer, odometry_row

IMU_TYPE = "sensor_msgs/msg/Imu"
FIX_TYPE = "sensor_msgs/msg/NavSatFix"
MAG_TYPE = "sensor_msgs/msg/MagneticField"
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/TwistWithCovarianceStamped")
TF_TYPE = "tf2_msgs/msg/TFMessage"
GNSS_VEL_NAME = re.compile(r"(gps|gnss|fix|navsat|ublox|septentrio|novatel)", re.IGNORECASE)

# The robot_localization test bag test1.bag (our ros1_husky_drive.bag): its launch file
# test_ekf_localization_node_bag1.test publishes the static transform
# "0 -0.3 0.52 -1.570796327 0 1.570796327 base_link imu_link" (x y z yaw pitch roll), i.e. the
# Microstrain IMU is rolled +90 deg then yawed -90 deg: its y axis points up.
HUSKY_TEST1_MOUNTING_RPY_DEG = (90.0, 0.0, -90.0)


def _stamp_ns(msg, bag_ns: int, use_header: bool) -> int:
    if use_header and hasattr(msg, "header"):
        s = msg.header.stamp
        return int(s.sec) * 1_000_000_000 + int(s.nanosec)
    return int(bag_ns)


def _pick(path, connections, types, name, wanted, notes, predicate=None):
    """The connection(s) of the named topic, or of the busiest topic of the given types."""
    cands = [c for c in connections if c.msgtype in types]
    if wanted:
        chosen = [c for c in connections if c.topic == wanted]
        if not chosen:
            have = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in cands})) or "none"
            raise DatasetError(f"{path}: topic {wanted} not found; topics of type "
                               f"{'/'.join(types)}: {have}")
        bad = [c for c in chosen if c.msgtype not in types]
        if bad:
            raise DatasetError(f"{path}: topic {wanted} is {bad[0].msgtype}; expected "
                               f"{' or '.join(types)}")
        return chosen
    if predicate is not None:
        cands = [c for c in cands if predicate(c.topic)]
    if not cands:
        return []
    counts: dict[str, int] = {}
    for c in cands:
        counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    best = sorted(counts, key=lambda t: (-counts[t], t))[0]
    others = [t for t in counts if t != best]
    if others:
        notes.append(f"ros: {name}: using {best} ({counts[best]} messages); also present, not "
                     f"used: {', '.join(others)} (choose with the {name}_topic option)")
    return [c for c in cands if c.topic == best]


def _cov_ok(cov) -> bool:
    return len(cov) > 0 and float(cov[0]) != -1.0


def read_rosbag(path: str | Path, *, imu_topic: str | None = None, fix_topic: str | None = None,
                mag_topic: str | None = None, gnss_velocity_topic: str | None = None,
                odometry_topic: str | None = None,
                mounting_rpy_deg=None, mag_mounting_rpy_deg=None, base_frame: str = "base_link",
                use_header_stamp: bool = True, seed_initial: bool = False,
                start_time_utc: dt.datetime | None = None,
                lever_arm_b_m=None) -> Dataset:
    """Read a ROS 1 `.bag` file or a ROS 2 bag folder into a Dataset.

    Topics default to the busiest topic of each message type (the GNSS velocity twist only if
    its name mentions gps/gnss/fix/navsat/ublox, or it is `<fix namespace>/vel`). mounting_rpy_deg:
    IMU frame in the vehicle (base) frame as roll, pitch, yaw in degrees, FLU convention (for the
    Husky test bag: HUSKY_TEST1_MOUNTING_RPY_DEG = (90, 0, -90)). mag_mounting_rpy_deg: the same
    for a magnetometer in another frame (default: the IMU's rotation when the frame_id matches).
    seed_initial: fill Dataset.initial from the first fix and the IMU's own orientation.
    lever_arm_b_m: GNSS antenna in the body (FRD, m); bags rarely say, default zero. odometry_topic:
    the nav_msgs/Odometry topic kept for comparison (default the busiest)."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file or folder (expected a ROS 1 .bag file or a "
                           f"ROS 2 bag folder)")
    bag = path
    if path.is_file() and path.suffix in (".db3", ".mcap") or path.name == "metadata.yaml":
        bag = path.parent    # a ROS 2 bag is its folder; errors still name the file the caller gave
    notes: list[str] = []
    try:
        reader = AnyReader([bag])
        reader.open()
    except Exception as exc:  # rosbags raises its own errors for bad headers, chunks, versions
        raise DatasetError(f"{path}: not a readable ROS bag: {exc}") from None
    try:
        conns = list(reader.connections)
        kind = "ROS 1" if bag.is_file() else "ROS 2"
        imu_c = _pick(path, conns, (IMU_TYPE,), "imu", imu_topic, notes)
        if not imu_c:
            have = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in conns})) or "none"
            raise DatasetError(f"{path}: no sensor_msgs/Imu topic; the bag has: {have}")
        fix_c = _pick(path, conns, (FIX_TYPE,), "fix", fix_topic, notes)
        mag_c = _pick(path, conns, (MAG_TYPE,), "mag", mag_topic, notes)
        fix_ns = fix_c[0].topic.rsplit("/", 1)[0] if fix_c else None
        vel_c = _pick(path, conns, TWIST_TYPES, "gnss_velocity", gnss_velocity_topic, notes,
                      predicate=lambda t: bool(GNSS_VEL_NAME.search(t)) or
                      (fix_ns is not None and t == f"{fix_ns}/vel"))
        odom_c = _pick(path, conns, (ODOMETRY_TYPE,), "odometry", odometry_topic, notes)
        tf_c = [c for c in conns if c.msgtype == TF_TYPE]
        used = {c.topic for c in imu_c + fix_c + mag_c + vel_c + odom_c + tf_c}
        for topic, mtype, count in sorted({(c.topic, c.msgtype, c.msgcount) for c in conns}):
            if topic not in used:
                notes.append(f"ros: topic {topic} ({mtype}, {count} messages) not used")
        ignored_twists = [c.topic for c in conns if c.msgtype in TWIST_TYPES and c.topic not in used]
        if ignored_twists and not vel_c:
            notes.append(f"ros: twist topic(s) {', '.join(ignored_twists)} not taken as GNSS "
                         f"velocity (name it with gnss_velocity_topic= if one is)")

        imu_rows, fix_rows, mag_rows, vel_rows, odom_rows, transforms = [], [], [], [], [], {}
        frames = {"imu": set(), "mag": set(), "odometry": set()}
        want = imu_c + fix_c + mag_c + vel_c + odom_c + tf_c
        for c, bag_ns, raw in _messages(path, reader, want):
            try:
                msg = reader.deserialize(raw, c.msgtype)
            except Exception as exc:
                raise DatasetError(f"{path}: topic {c.topic}: cannot decode a {c.msgtype} "
                                   f"message at bag time {bag_ns} ns: {exc}") from None
            if c.msgtype == TF_TYPE:
                for tr in msg.transforms:
                    r = tr.transform.rotation
                    key = (tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"))
                    transforms.setdefault(key, (r.w, r.x, r.y, r.z))
                continue
            t_ns = _stamp_ns(msg, bag_ns, use_header_stamp)
            if c in imu_c:
                frames["imu"].add(msg.header.frame_id)
                has_q = _cov_ok(msg.orientation_covariance)
                q = msg.orientation
                cov = msg.orientation_covariance
                imu_rows.append((t_ns, bag_ns, msg.angular_velocity.x, msg.angular_velocity.y,
                                 msg.angular_velocity.z, msg.linear_acceleration.x,
                                 msg.linear_acceleration.y, msg.linear_acceleration.z,
                                 q.w if has_q else math.nan, q.x, q.y, q.z,
                                 cov[0] if has_q else math.nan, cov[4] if has_q else math.nan,
                                 cov[8] if has_q else math.nan,
                                 0.0 if _cov_ok(msg.angular_velocity_covariance) else 1.0,
                                 0.0 if _cov_ok(msg.linear_acceleration_covariance) else 1.0))
            elif c in fix_c:
                cov = msg.position_covariance
                ctype = int(msg.position_covariance_type)
                fix_rows.append((t_ns, bag_ns, msg.latitude, msg.longitude, msg.altitude,
                                 int(msg.status.status), ctype, cov[0], cov[4], cov[8]))
            elif c in odom_c:
                frames["odometry"].add(msg.child_frame_id)
                odom_rows.append(odometry_row(msg, t_ns, bag_ns))
            elif c in mag_c:
                frames["mag"].add(msg.header.frame_id)
                f = msg.magnetic_field
                mag_rows.append((t_ns, bag_ns, f.x, f.y, f.z))
            else:
                tw = msg.twist.twist if hasattr(msg.twist, "twist") else msg.twist
                cov = msg.twist.covariance if hasattr(msg.twist, "covariance") else None
                var = (math.nan if cov is None or not np.all(np.asarray(cov)[[0, 7, 14]] > 0)
                       else float(np.mean(np.asarray(cov)[[0, 7, 14]])))
                vel_rows.append((t_ns, bag_ns, tw.linear.x, tw.linear.y, tw.linear.z, var))
    finally:
        reader.close()

    imu_topic_name = imu_c[0].topic
    if not imu_rows:
        raise DatasetError(f"{path}: topic {imu_topic_name}: no messages")
    t_ns, bag_ns, V, from_header = _stamped_rows(imu_rows, f"ros: {imu_topic_name}", notes)
    if np.all(V[:, 13] == 1.0):
        raise DatasetError(f"{path}: topic {imu_topic_name}: angular_velocity_covariance[0] = -1 "
                           f"in every message: the IMU gives no angular rate")
    if np.all(V[:, 14] == 1.0):
        raise DatasetError(f"{path}: topic {imu_topic_name}: linear_acceleration_covariance[0] = "
                           f"-1 in every message: the IMU gives no specific force")
    if use_header_stamp and from_header:
        lag = (bag_ns - t_ns) * 1e-9
        notes.append(f"ros: {imu_topic_name}: header stamps used; the bag recorded each message "
                     f"{np.median(lag) * 1e3:.3g} ms (median) after its stamp")
    t0_ns = int(t_ns[0]) // 1000 * 1000      # t_s = 0 on a whole microsecond, exact in datetime

    def rel(ns):
        return (np.asarray(ns, dtype=np.int64) - t0_ns) * 1e-9

    gyro_flu, accel_flu = V[:, 0:3], V[:, 3:6]
    imu = ImuData(t_s=rel(t_ns), gyro_rad_s=gyro_flu, accel_m_s2=accel_flu)
    notes.append(f"ros: {kind} bag, IMU from {imu_topic_name} (instantaneous rates and specific "
                 f"force, taken as the sample at the end of each interval)")
    notes.append("ros: " + rate_line(f"IMU ({imu_topic_name})", imu.t_s))

    # --- mounting: C_vehicle_imu in FLU ---
    imu_frame = sorted(frames["imu"])[0].lstrip("/") if frames["imu"] else ""
    if mounting_rpy_deg is not None:
        C_v_imu = mounting_matrix(str(path), mounting_rpy_deg)
        how = f"mounting_rpy_deg = {tuple(float(v) for v in mounting_rpy_deg)} (FLU, IMU in base)"
    elif (base_frame, imu_frame) in transforms:
        C_v_imu = C_from_q(np.array(transforms[(base_frame, imu_frame)]))
        how = f"transform {base_frame} -> {imu_frame} found in the bag's tf"
    else:
        C_v_imu = None
        how = None
    C_b_imu = C_FRD_FLU @ (np.eye(3) if C_v_imu is None else C_v_imu)
    gyro_b = gyro_flu @ C_b_imu.T
    accel_b = accel_flu @ C_b_imu.T
    imu.gyro_rad_s, imu.accel_m_s2 = gyro_b, accel_b
    notes.append("ros: body FLU -> FRD (y and z negated), world ENU -> NED")
    if how:
        notes.append(f"ros: IMU-to-vehicle rotation applied ({how}) to rates, specific force and "
                     f"orientation")
    else:
        notes.append(f"ros: no IMU mounting given and no tf {base_frame} -> {imu_frame or '?'} in "
                     f"the bag: the IMU axes are taken as the vehicle's")
    rest = _rest_mean(imu)
    if rest is not None:
        f_b, n_rest, t_rest = rest
        notes.append(f"ros: in the first still stretch ({n_rest} samples from t = {t_rest:.1f} s) "
                     f"the specific force reads {fmt_vec(f_b, 2)} m/s^2 in body FRD (about "
                     f"(0, 0, -9.8) expected for a level vehicle)")
        if not (f_b[2] < -0.8 * np.linalg.norm(f_b)):
            raw = rest[0] @ C_b_imu  # back to the IMU's own axes (FLU)
            axis = "xyz"[int(np.argmax(np.abs(raw)))]
            sign = "+" if raw[int(np.argmax(np.abs(raw)))] > 0 else "-"
            notes.append(f"ros: WARNING gravity is not along the body's down axis: the IMU's "
                         f"{sign}{axis} axis points up. Pass mounting_rpy_deg (roll, pitch, yaw "
                         f"of the IMU in the base frame, as in the launch file's static "
                         f"transform); for the robot_localization Husky test bag it is "
                         f"{HUSKY_TEST1_MOUNTING_RPY_DEG}")

    # --- orientation ---
    orientation = None
    qmask = np.isfinite(V[:, 6]) & (np.linalg.norm(np.nan_to_num(V[:, 6:10]), axis=1) > 0.5)
    if qmask.any():
        q_enu_imu = V[qmask, 6:10]
        C_enu_imu = C_from_q(q_enu_imu)
        C_nb = C_NED_ENU @ C_enu_imu @ C_b_imu.T
        var_enu = V[qmask, 10:13]
        std = np.sqrt(np.where(var_enu > 0, var_enu, math.nan))[:, [1, 0, 2]]  # ENU -> NED axes
        orientation = AttitudeSeries(t_s=imu.t_s[qmask], q_nb=q_from_C(C_nb),
                                     source=f"ROS {imu_topic_name} orientation (the IMU's own "
                                            f"estimate, converted ENU->NED and to the body)",
                                     std_rad=std)
        notes.append(f"ros: {imu_topic_name} orientation kept as Dataset.orientation "
                     f"({int(qmask.sum())} samples; the device's own estimate, its yaw reference "
                     f"is the device's: magnetic or arbitrary)")
        if (~qmask).any():
            notes.append(f"ros: {int((~qmask).sum())} IMU messages without an orientation "
                         f"(orientation_covariance[0] = -1, or a zero quaternion)")

    # --- GNSS ---
    gnss = None
    if fix_rows:
        ft, _, FV, _ = _stamped_rows(fix_rows, f"ros: {fix_c[0].topic}", notes)
        status, ctype = FV[:, 3], FV[:, 4]
        keep = (status >= 0) & np.isfinite(FV[:, 0]) & np.isfinite(FV[:, 1]) & np.isfinite(FV[:, 2])
        if (~keep).any():
            notes.append(f"ros: {fix_c[0].topic}: {int((~keep).sum())} fixes dropped (status "
                         f"NO_FIX or position not finite)")
        m = int(keep.sum())
        std = np.full((m, 3), math.nan)
        known = ctype[keep] > 0
        cov = FV[keep][:, 5:8]      # ENU variances: east, north, up
        std[known] = np.sqrt(np.where(cov[known] > 0, cov[known], math.nan))[:, [1, 0, 2]]
        types = {0: "UNKNOWN", 1: "APPROXIMATED", 2: "DIAGONAL_KNOWN", 3: "KNOWN"}
        used_types = sorted({types.get(int(x), str(int(x))) for x in ctype[keep]})
        gnss = GnssData(t_s=rel(ft[keep]), lat_rad=np.radians(FV[keep, 0]),
                        lon_rad=np.radians(FV[keep, 1]), height_m=FV[keep, 2].copy(),
                        vel_ned_m_s=np.full((m, 3), math.nan), std_ned_m=std,
                        std_vel_m_s=np.full(m, math.nan))
        notes.append(f"ros: GNSS from {fix_c[0].topic}: lat/lon deg -> rad, altitude taken as "
                     f"ellipsoidal (the NavSatFix definition; an NMEA driver may have put MSL "
                     f"there); 1-sigma from the diagonal of position_covariance (ENU -> NED), "
                     f"covariance type {', '.join(used_types)}")
        notes.append("ros: " + rate_line(f"GNSS ({fix_c[0].topic})", gnss.t_s))
        if vel_rows:
            _attach_velocity(gnss, vel_rows, rel, vel_c[0].topic, notes)
        else:
            notes.append("ros: no GNSS velocity topic: velocity NaN (position-only fixes)")
    else:
        notes.append("ros: no sensor_msgs/NavSatFix topic: no GNSS")

    # --- magnetometer ---
    mag = None
    if mag_rows:
        mt, _, MV, _ = _stamped_rows(mag_rows, f"ros: {mag_c[0].topic}", notes)
        mag_frame = sorted(frames["mag"])[0].lstrip("/") if frames["mag"] else ""
        if mag_mounting_rpy_deg is not None:
            C_v_mag = mounting_matrix(str(path), mag_mounting_rpy_deg)
            mhow = f"mag_mounting_rpy_deg = {tuple(mag_mounting_rpy_deg)}"
        elif mag_frame == imu_frame:
            C_v_mag = np.eye(3) if C_v_imu is None else C_v_imu
            mhow = f"same frame as the IMU ({mag_frame or 'no frame_id'}), same rotation"
        elif (base_frame, mag_frame) in transforms:
            C_v_mag = C_from_q(np.array(transforms[(base_frame, mag_frame)]))
            mhow = f"transform {base_frame} -> {mag_frame} found in the bag's tf"
        else:
            C_v_mag = np.eye(3)
            mhow = (f"frame {mag_frame!r} differs from the IMU's {imu_frame!r} and no tf found: "
                    f"taken as aligned with the vehicle (pass mag_mounting_rpy_deg)")
        C_b_mag = C_FRD_FLU @ C_v_mag
        ok = np.all(np.isfinite(MV), axis=1)
        mag = MagData(t_s=rel(mt[ok]), field_b_T=MV[ok] @ C_b_mag.T)
        notes.append(f"ros: magnetometer from {mag_c[0].topic} (tesla, FLU -> FRD; {mhow})")
        notes.append("ros: " + rate_line(f"magnetometer ({mag_c[0].topic})", mag.t_s))
    else:
        notes.append("ros: no sensor_msgs/MagneticField topic: no magnetometer")

    # --- time, lever arm, initial ---
    assumed = False
    if start_time_utc is not None:
        start = (start_time_utc if start_time_utc.tzinfo else
                 start_time_utc.replace(tzinfo=UTC)).astimezone(UTC)
        notes.append(f"ros: start_time_utc given by the caller: {start.isoformat()}")
    else:
        start = datetime_from_ns(t0_ns)
        if start.year < 2000:
            assumed = True
            notes.append(f"ros: stamps start at {t0_ns * 1e-9:.3f} s: simulated time, not "
                         f"wall-clock UTC; start_time_utc unknown (pass start_time_utc=)")
        else:
            notes.append("ros: start_time_utc from the first IMU stamp (ROS time = Unix time, "
                         "taken as UTC)")
    lever = np.zeros(3) if lever_arm_b_m is None else np.asarray(lever_arm_b_m, dtype=float)
    notes.append(f"ros: GNSS lever arm {fmt_vec(lever)} m (body FRD; "
                 f"{'given by the caller' if lever_arm_b_m is not None else 'the bag does not say'})")
    peer = None
    if odom_rows:
        ot, _, OV, _ = _stamped_rows(odom_rows, f"ros: {odom_c[0].topic}", notes)
        peer = odometry_peer(rel(ot), OV, odom_c[0].topic, frames["odometry"], base_frame, notes)
    ds = Dataset(imu=imu, start_time_utc=start, gnss=gnss, mag=mag, lever_arm_b_m=lever,
                 source=str(bag), notes=notes, orientation=orientation, peer=peer,
                 C_b_imu=None if C_v_imu is None else C_b_imu, start_time_assumed=assumed)
    if seed_initial:
        _seed_initial(ds, imu_topic_name)
    return ds


def _messages(path, reader, connections):
    """reader.messages() of the connections; whatever rosbags raises on a corrupt chunk, index or
    record header (its ReaderError, but also KeyError, AssertionError, UnicodeDecodeError...) is
    a DatasetError naming the bag and the bag time reached."""
    messages = reader.messages(connections=connections)
    last_ns = None
    while True:
        try:
            c, bag_ns, raw = next(messages)
        except StopIteration:
            return
        except Exception as exc:
            where = "before the first message" if last_ns is None else f"after bag time {last_ns} ns"
            raise DatasetError(f"{path}: corrupt bag data {where}: {type(exc).__name__}: {exc}") from None
        last_ns = bag_ns
        yield c, bag_ns, raw


def _stamped_rows(rows, what, notes):
    """Rows (stamp ns, bag receive ns, values...) as int64 stamps, int64 receive times and float
    values, sorted by stamp without repeats, and whether the stamps are the rows' own: all-zero
    header stamps fall back to the receive times."""
    A = np.array(rows, dtype=object)
    t_ns = np.array([int(x) for x in A[:, 0]], dtype=np.int64)
    bag_ns = np.array([int(x) for x in A[:, 1]], dtype=np.int64)
    from_header = bool(np.any(t_ns != 0))
    if not from_header:
        notes.append(f"{what}: header stamps are all zero; using bag receive times")
        t_ns = bag_ns
    t_ns, rows_kept = _sorted_unique(t_ns, np.arange(t_ns.size), what, notes)
    return t_ns, bag_ns[rows_kept], A[rows_kept, 2:].astype(float), from_header


def _sorted_unique(t_ns, V, what, notes):
    order = np.argsort(t_ns, kind="stable")
    if np.any(np.diff(t_ns) < 0):
        notes.append(f"{what}: stamps out of order; sorted")
    t_ns, V = t_ns[order], V[order]
    dup = np.concatenate([[False], np.diff(t_ns) == 0])
    if dup.any():
        notes.append(f"{what}: {int(dup.sum())} message(s) with a repeated stamp dropped")
    return t_ns[~dup], V[~dup]


def _rest_mean(imu: ImuData, min_s: float = 1.0, gyro_max_rad_s: float = 0.02):
    """Mean specific force over the first still stretch (small rates, |f| near g, >= min_s)."""
    n = imu.t_s.size
    if n < 10:
        return None
    # judge stillness on 0.5 s moving means, so that sensor noise does not break a still stretch
    k = max(1, int(round(0.5 / max(float(np.median(np.diff(imu.t_s))), 1e-6))))
    kernel = np.ones(k) / k
    w = np.column_stack([np.convolve(imu.gyro_rad_s[:, i], kernel, mode="same") for i in range(3)])
    f = np.column_stack([np.convolve(imu.accel_m_s2[:, i], kernel, mode="same") for i in range(3)])
    quiet = (np.linalg.norm(w, axis=1) < gyro_max_rad_s) & (np.abs(np.linalg.norm(f, axis=1) - 9.8) < 0.3)
    best = None
    i = 0
    while i < n:
        if not quiet[i]:
            i += 1
            continue
        j = i
        while j < n and quiet[j]:
            j += 1
        if imu.t_s[j - 1] - imu.t_s[i] >= min_s:
            return imu.accel_m_s2[i:j].mean(axis=0), j - i, imu.t_s[i]
        if best is None or j - i > best[1] - best[0]:
            best = (i, j)
        i = j
    if best is None or best[1] - best[0] < 5:
        return None
    i, j = best
    return imu.accel_m_s2[i:j].mean(axis=0), j - i, imu.t_s[i]


def _attach_velocity(gnss: GnssData, vel_rows, rel, topic, notes) -> None:
    W = np.array(vel_rows, dtype=object)
    vt = np.array([int(x) if int(x) else int(y) for x, y in zip(W[:, 0], W[:, 1])], dtype=np.int64)
    WV = W[:, 2:].astype(float)
    tv = rel(vt)
    if gnss.t_s.size == 0 or tv.size == 0:
        return
    period = float(np.median(np.diff(gnss.t_s))) if gnss.t_s.size > 1 else 1.0
    tol = min(0.05, 0.25 * period)
    j = np.clip(np.searchsorted(tv, gnss.t_s), 1, max(tv.size - 1, 1))
    j0 = np.where(np.abs(tv[j - 1] - gnss.t_s) <= np.abs(tv[np.minimum(j, tv.size - 1)] - gnss.t_s), j - 1, np.minimum(j, tv.size - 1))
    close = np.abs(tv[j0] - gnss.t_s) <= tol
    enu = WV[j0, 0:3]
    gnss.vel_ned_m_s[close] = (enu @ C_NED_ENU.T)[close]
    var = WV[j0, 3]
    gnss.std_vel_m_s[close & np.isfinite(var)] = np.sqrt(var[close & np.isfinite(var)])
    notes.append(f"ros: GNSS velocity from {topic} (ENU -> NED), matched to {int(close.sum())} of "
                 f"{gnss.t_s.size} fixes within {tol * 1e3:.3g} ms; {tv.size - int(close.sum())} "
                 f"velocity messages unmatched and not used")


def _seed_initial(ds: Dataset, topic: str) -> None:
    if ds.orientation is None or ds.gnss is None or ds.gnss.t_s.size == 0:
        ds.notes.append("ros: seed_initial asked, but the bag lacks an orientation or a fix: "
                        "no initial state seeded")
        return
    t0 = ds.imu.t_s[0]
    k = int(np.argmin(np.abs(ds.orientation.t_s - t0)))
    i = int(np.argmin(np.abs(ds.gnss.t_s - t0)))
    euler = euler_from_C(C_from_q(ds.orientation.q_nb[k]))
    vel = ds.gnss.vel_ned_m_s[i]
    vel_known = bool(np.all(np.isfinite(vel)))
    std = ds.orientation.std_rad[k] if ds.orientation.std_rad is not None else np.full(3, math.nan)
    rp = float(np.nanmax(std[:2])) if np.any(np.isfinite(std[:2])) else None
    ds.initial = InitialState(
        lat_rad=float(ds.gnss.lat_rad[i]), lon_rad=float(ds.gnss.lon_rad[i]),
        height_m=float(ds.gnss.height_m[i]),
        vel_ned_m_s=vel.copy() if vel_known else np.zeros(3),
        euler_rad=euler, std_position_m=(float(np.nanmax(ds.gnss.std_ned_m[i]))
                                         if np.any(np.isfinite(ds.gnss.std_ned_m[i])) else None),
        std_velocity_m_s=None, std_roll_pitch_rad=rp,
        std_yaw_rad=float(std[2]) if np.isfinite(std[2]) else None)
    ds.notes.append(f"ros: initial state SEEDED from the log: attitude from {topic} orientation at "
                    f"t = {ds.orientation.t_s[k]:.3f} s (roll, pitch, yaw = "
                    f"{fmt_vec(np.degrees(euler), 2)} deg; the yaw is the device's own), position "
                    f"from the fix at t = {ds.gnss.t_s[i]:.3f} s, velocity "
                    f"{'from the GNSS' if vel_known else 'zero (no GNSS velocity)'}")
