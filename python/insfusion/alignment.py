"""Initial state when the dataset gives none (docs/algorithm.md §0).

1. Find a still window: the first stretch of at least `min_still_s` where the gyro and the
   accelerometer vary no more than their noise floor allows (per-axis standard deviation at most
   `STILL_STD_FACTOR` times the quietest windows of the log, or below an absolute vibration
   allowance), the mean rate is small, |f| is near g and, when GNSS is there, the fixes do not move.
2. Roll and pitch from the mean specific force over that window; the gyro bias from its mean rate
   (minus the earth rate).
3. Heading from the levelled magnetometer against the model field (declination from the model),
   if the magnetometer is usable over the window: |m| within the filter's gate of |model| and its
   dip within `MAG_DIP_TOLERANCE_DEG` of the model's. Otherwise in-motion heading from GNSS: the
   GNSS velocity's course, or the track between successive fixes when the receiver gives no
   velocity, each carried back to the window by the gyros (vehicle assumed to move along its x axis).
4. The attitude is carried from the window to the first IMU sample by the gyros (bias removed), so
   the filter runs over the whole log; when the window starts at the first sample this is a no-op.

Every accuracy is the alignment's own: the tilt from the accelerometer bias specification and the
noise of the mean, the heading from the tilt error through the field's inclination and the
magnetometer noise, or from the scatter of the GNSS courses, plus the gyro drift over the time the
attitude was carried. They become the initial covariance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config import Config
from .dataset import Dataset
from .model_field import mag_fused
from .vectors import row_norms

STILL_STD_FACTOR = 3.0          # window std <= factor x the log's quiet-window std ...
STILL_GYRO_STD_DEG_S = 0.5      # ... or below this vibration allowance
STILL_ACCEL_STD_M_S2 = 0.1
STILL_GYRO_STD_CAP_DEG_S = 5.0  # ... but never above these (noisy ground-robot IMUs reach ~4)
STILL_ACCEL_STD_CAP_M_S2 = 1.5
STILL_MEAN_RATE_DEG_S = 1.5     # |mean rate| (a turn in place shows here)
STILL_G_TOLERANCE_M_S2 = 0.5    # | |mean f| - g |
STILL_GNSS_SPEED_M_S = 0.3      # GNSS speed (velocity or displacement over the window)
MAG_DIP_TOLERANCE_DEG = 10.0
GNSS_MIN_SPEED_M_S = 0.5        # courses below this speed are too noisy for a heading
GNSS_HEADING_EPOCHS = 10        # courses averaged for the heading
GNSS_HEADING_SPAN_S = 60.0      # ... taken within this time after the window
TRACK_BASELINE_S = 3.0       # chord length in time for a GNSS track course
SIDESLIP_DEG = 2.0              # heading floor from GNSS course: the vehicle's own sideslip
OMEGA_E = 7.292115e-5


@dataclass
class Alignment:
    euler_rad: np.ndarray          # roll, pitch, yaw at t_s (the first IMU sample)
    std_roll_pitch_rad: float
    std_yaw_rad: float
    method: str                    # what was used, for the run summary
    t_s: float = 0.0
    still: tuple[float, float] | None = None     # the still window, seconds
    heading_source: str = "none"   # magnetometer | gnss velocity | gnss track | none
    gyro_bias_rad_s: np.ndarray | None = None
    std_gyro_bias_rad_s: float | None = None
    vel_ned_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    std_vel_m_s: float | None = None
    mag_usable: bool | None = None  # None: no magnetometer or not used
    notes: list[str] = field(default_factory=list)


def _rotation_level(roll: float, pitch: float) -> np.ndarray:
    """Ry(pitch) Rx(roll): body vectors into the level (yaw-free) frame."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return Ry @ Rx


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _euler(C: np.ndarray) -> np.ndarray:
    return np.array([math.atan2(C[2, 1], C[2, 2]), -math.asin(max(-1.0, min(1.0, C[2, 0]))),
                     math.atan2(C[1, 0], C[0, 0])])


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def _window_stats(t: np.ndarray, x: np.ndarray, width_s: float):
    """Mean and per-column std of x (N, k) over [t_i, t_i + width_s) for every start i, from
    cumulative sums: (ok, end, mean, std), ok where the window holds 3 samples and fits the log."""
    end = np.searchsorted(t, t + width_s, side="left")
    i = np.arange(t.size)
    count = end - i
    n = np.maximum(count, 1).astype(float)[:, None]
    c1 = np.zeros((t.size + 1, x.shape[1]))
    np.cumsum(x, axis=0, out=c1[1:])
    mean = (c1[end] - c1[:-1]) / n
    c1[1:] = x * x       # reused for the squares
    np.cumsum(c1[1:], axis=0, out=c1[1:])
    var = (c1[end] - c1[:-1]) / n - mean ** 2
    return (count >= 3) & (t + width_s <= t[-1] + 1e-9), end, mean, np.sqrt(np.clip(var, 0.0, None, out=var))


def _gnss_motion(ds: Dataset, t0: float, t1: float) -> tuple[float, float]:
    """(speed, speed change) over [t0, t1] from GNSS: velocity (3-D where the receiver gives the
    vertical: a multirotor climbing or descending in place is not at rest), else horizontal
    displacement over a baseline of at least 2 s; (0, 0) without GNSS."""
    g = ds.gnss
    if g is None or g.t_s.size == 0:
        return 0.0, 0.0
    mid, half = 0.5 * (t0 + t1), max(0.5 * (t1 - t0), 1.0)
    m = (g.t_s >= mid - half - 0.01) & (g.t_s <= mid + half + 0.01)
    v = g.vel_ned_m_s[m]
    good = np.isfinite(v[:, :2]).all(axis=1)
    if good.any():
        # the mean velocity, less what the receiver's own noise could make of a standstill
        sv = g.std_vel_m_s[m][good]
        sv = float(np.nanmean(sv)) if np.isfinite(sv).any() else 0.2
        noise = 3.0 * sv / math.sqrt(good.sum())
        v_known = np.nan_to_num(v[good], nan=0.0)      # a fix without vertical velocity counts its horizontal
        sp = np.linalg.norm(v_known, axis=1)
        mean = float(np.linalg.norm(v_known.mean(axis=0)))
        return max(mean - noise, 0.0), max(float(np.ptp(sp)) - 2.0 * noise, 0.0)
    k = np.flatnonzero(m)
    if k.size < 3:
        return 0.0, 0.0
    dn, de = _ne_offset(g, k[0], k[-1])
    spread = float(np.nanmax(g.std_ned_m[k, :2])) if np.isfinite(g.std_ned_m[k, :2]).any() else 1.0
    dist = math.hypot(dn, de)
    span = float(g.t_s[k[-1]] - g.t_s[k[0]])
    if dist < spread:
        return 0.0, 0.0
    h = k.size // 2
    d1 = math.hypot(*_ne_offset(g, k[0], k[h])) / max(g.t_s[k[h]] - g.t_s[k[0]], 1e-3)
    d2 = math.hypot(*_ne_offset(g, k[h], k[-1])) / max(g.t_s[k[-1]] - g.t_s[k[h]], 1e-3)
    return dist / span, abs(d2 - d1)


def _ne_offset(g, i: int, j: int) -> tuple[float, float]:
    R = 6378137.0
    dn = (g.lat_rad[j] - g.lat_rad[i]) * (R + g.height_m[i])
    de = (g.lon_rad[j] - g.lon_rad[i]) * (R + g.height_m[i]) * math.cos(g.lat_rad[i])
    return float(dn), float(de)


def find_still_window(ds: Dataset, min_s: float = 1.0, max_s: float = 5.0):
    """(i0, i1, criteria, speed) of the first still stretch of the IMU (samples i0..i1-1); when
    GNSS shows the vehicle moving everywhere the IMU is quiet, the first stretch of steady straight
    motion (speed > 0: the specific force is still -g, but the vehicle is not at rest); or None."""
    imu = ds.imu
    t, w, f = imu.t_s, imu.gyro_rad_s, imu.accel_m_s2
    if t[-1] - t[0] < min_s:
        return None
    ok, end, mean, std = _window_stats(t, np.hstack([w, f]), min_s)   # gyro, then accelerometer columns
    wm, fm, ws, fs = mean[:, :3], mean[:, 3:], std[:, :3], std[:, 3:]
    if not ok.any():
        return None
    floor_w = np.percentile(ws[ok], 10, axis=0)
    floor_f = np.percentile(fs[ok], 10, axis=0)
    # a log that never stops has no quiet floor: the floor-relative limits are capped
    lim_w = np.maximum(np.minimum(STILL_STD_FACTOR * floor_w, math.radians(STILL_GYRO_STD_CAP_DEG_S)),
                       math.radians(STILL_GYRO_STD_DEG_S))
    lim_f = np.maximum(np.minimum(STILL_STD_FACTOR * floor_f, STILL_ACCEL_STD_CAP_M_S2), STILL_ACCEL_STD_M_S2)
    g0 = 9.81
    quiet = ok.copy()     # column by column: a tenth of the time of reductions along the rows
    for k in range(3):
        quiet &= (ws[:, k] <= lim_w[k]) & (fs[:, k] <= lim_f[k])
    still = (quiet & (np.einsum("ij,ij->i", wm, wm) <= math.radians(STILL_MEAN_RATE_DEG_S) ** 2)
             & (np.abs(row_norms(fm) - g0) <= STILL_G_TOLERANCE_M_S2))
    crit = (f"gyro std <= {fmt3(np.degrees(lim_w))} deg/s, accel std <= {fmt3(lim_f)} m/s^2, "
            f"|mean rate| <= {STILL_MEAN_RATE_DEG_S:g} deg/s")
    for i0 in np.flatnonzero(still):
        i1 = int(end[i0])
        speed, dspeed = _gnss_motion(ds, t[i0], t[i1 - 1])
        if speed > STILL_GNSS_SPEED_M_S:
            if dspeed <= STILL_GNSS_SPEED_M_S:
                return (int(i0), i1, crit + f", GNSS speed {speed:.2f} m/s steady within {dspeed:.2f} m/s", speed)
            continue
        # extend while the next windows stay still, up to max_s
        j = i0
        while j + 1 < t.size and still[j + 1] and t[int(end[j + 1]) - 1] - t[i0] <= max_s:
            j += 1
        if _gnss_motion(ds, t[i0], t[int(end[j]) - 1])[0] <= STILL_GNSS_SPEED_M_S:
            i1 = int(end[j])
        return int(i0), i1, crit, 0.0
    return None


def fmt3(v) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"


def _attitude_track(imu, i_from: int, i_to: int, bias: np.ndarray) -> np.ndarray:
    """(n, 3, 3) C_b(i_from)_b(k) for k = i_from .. i_to (bias-corrected gyro, earth rate ignored:
    15 deg/h, negligible over the seconds this carries the attitude)."""
    from .reference.rotation import dcm_from_quat, quat_from_rotvec, quat_multiply
    t, w = imu.t_s, imu.gyro_rad_s
    out = np.empty((i_to - i_from + 1, 3, 3))
    q = np.array([1.0, 0.0, 0.0, 0.0])
    out[0] = np.eye(3)
    for n, k in enumerate(range(i_from + 1, i_to + 1), start=1):
        q = quat_multiply(q, quat_from_rotvec((w[k] - bias) * (t[k] - t[k - 1])))
        out[n] = dcm_from_quat(q)
    return out


def mag_check(field_b_T: np.ndarray, roll: float, pitch: float, field_n_T: np.ndarray,
              gate: float) -> tuple[bool, float, float, float, str]:
    """(usable, |m|/|model|, dip measured, dip model, why) for a mean body field."""
    ratio = float(np.linalg.norm(field_b_T) / np.linalg.norm(field_n_T))
    m_level = _rotation_level(roll, pitch) @ field_b_T
    dip = math.degrees(math.atan2(m_level[2], math.hypot(m_level[0], m_level[1])))
    dip_model = math.degrees(math.atan2(field_n_T[2], math.hypot(field_n_T[0], field_n_T[1])))
    why = []
    if abs(ratio - 1.0) > gate:
        why.append(f"|m|/|model| = {ratio:.2f}, outside the +-{gate * 100:.0f} % gate")
    if abs(dip - dip_model) > MAG_DIP_TOLERANCE_DEG:
        why.append(f"dip {dip:.1f} deg against the model's {dip_model:.1f} deg "
                   f"(more than {MAG_DIP_TOLERANCE_DEG:g} deg off: wrong direction)")
    return not why, ratio, dip, dip_model, "; ".join(why)


def _gnss_courses(ds: Dataset, t_after: float):
    """(t, course, sigma, kind) of GNSS courses at speed after t_after: velocity, else track."""
    g = ds.gnss
    if g is None or g.t_s.size < 2:
        return None
    vel_ok = np.isfinite(g.vel_ned_m_s[:, :2]).all(axis=1)
    sel = vel_ok & (g.t_s >= t_after) & (g.t_s <= t_after + GNSS_HEADING_SPAN_S)
    if sel.any():
        v = g.vel_ned_m_s[sel]
        speed = np.hypot(v[:, 0], v[:, 1])
        keep = speed >= GNSS_MIN_SPEED_M_S
        if keep.any():
            sv = np.where(np.isfinite(g.std_vel_m_s[sel]), g.std_vel_m_s[sel], 0.2)[keep]
            return (g.t_s[sel][keep], np.arctan2(v[keep, 1], v[keep, 0]), sv / speed[keep], "gnss velocity")
    # track from the fixes: chords over a baseline of at least TRACK_BASELINE_S (the relative
    # noise of nearby fixes is far below their absolute 1-sigma, but not known: take that)
    ts, crs, sig = [], [], []
    idx = np.flatnonzero((g.t_s >= t_after) & (g.t_s <= t_after + GNSS_HEADING_SPAN_S))
    for a in idx:
        later = idx[g.t_s[idx] >= g.t_s[a] + TRACK_BASELINE_S]
        if not later.size:
            break
        b = int(later[0])
        dt_ = g.t_s[b] - g.t_s[a]
        if dt_ > 2.0 * TRACK_BASELINE_S:
            continue
        dn, de = _ne_offset(g, a, b)
        dist = math.hypot(dn, de)
        sp = g.std_ned_m[[a, b], :2]
        sp = float(np.nanmax(sp)) if np.isfinite(sp).any() else 1.0
        if dist / dt_ < GNSS_MIN_SPEED_M_S or dist < 2.0 * sp:
            continue
        ts.append(0.5 * (g.t_s[a] + g.t_s[b]))
        crs.append(math.atan2(de, dn))
        sig.append(math.sqrt(2.0) * sp / dist)
    if ts:
        return np.array(ts), np.array(crs), np.array(sig), "gnss track"
    return None




def align(ds: Dataset, config: Config, field_n_T: np.ndarray | None = None,
          min_still_s: float = 1.0, max_still_s: float = 5.0) -> Alignment:
    """Coarse alignment of the attitude at the first IMU sample (see the module docstring)."""
    imu = ds.imu
    t = imu.t_s
    spec = config.imu
    notes: list[str] = []
    win = find_still_window(ds, min_still_s, max_still_s)
    if win is not None:
        i0, i1, crit, moving_speed = win
        still = (float(t[i0]), float(t[i1 - 1]))
    else:
        moving_speed = 0.0
        i0 = 0
        i1 = int(np.searchsorted(t, t[0] + min_still_s)) + 1
        i1 = max(min(i1, t.size), 2)
        still = None
    n = i1 - i0
    f_b = imu.accel_m_s2[i0:i1].mean(axis=0)
    g = float(np.linalg.norm(f_b))
    roll = math.atan2(-f_b[1], -f_b[2])
    pitch = math.atan2(f_b[0], math.hypot(f_b[1], f_b[2]))
    accel_sigma = math.hypot(spec.accel_bias_m_s2, spec.accel_markov_sigma_m_s2)
    noise_f = float(np.max(imu.accel_m_s2[i0:i1].std(axis=0))) / math.sqrt(n)
    std_tilt = math.hypot(accel_sigma, noise_f) / max(g, 1.0)
    if still is None:
        # moving from the start: the mean specific force includes the vehicle's acceleration
        wobble = float(np.max(imu.accel_m_s2[i0:i1].std(axis=0)))
        std_tilt = max(std_tilt, math.radians(5.0), wobble / max(g, 1.0))
    std_tilt = max(std_tilt, math.radians(0.05))

    lat = float(ds.gnss.lat_rad[0]) if ds.gnss is not None and ds.gnss.t_s.size else \
        (ds.initial.lat_rad if ds.initial is not None else 0.0)
    bias = np.zeros(3)
    std_bias = None
    at_rest = still is not None and moving_speed == 0.0
    if at_rest:
        bias = imu.gyro_rad_s[i0:i1].mean(axis=0)     # earth rate removed below, once yaw is known
        std_bias = float(np.max(imu.gyro_rad_s[i0:i1].std(axis=0))) / math.sqrt(n)
    C_level = _rotation_level(roll, pitch)

    # --- heading ---
    yaw, std_yaw, source, heading_text = 0.0, math.pi / math.sqrt(3.0), "none", ""
    mag_usable = None
    mag = ds.mag
    if mag_fused(ds, config) and field_n_T is not None:
        t_lo, t_hi = t[i0], t[i1 - 1]
        mwin = (mag.t_s >= t_lo) & (mag.t_s <= t_hi)
        if mwin.sum() < 1:
            k = int(np.argmin(np.abs(mag.t_s - 0.5 * (t_lo + t_hi))))
            mwin = np.zeros(mag.t_s.size, bool)
            mwin[k] = True
        m_b = mag.field_b_T[mwin].mean(axis=0)
        ok, ratio, dip, dip_model, why = mag_check(m_b, roll, pitch, field_n_T, config.filter.mag_gate_fraction)
        mag_usable = ok
        if ok:
            m_level = C_level @ m_b
            yaw = float(_wrap(math.atan2(field_n_T[1], field_n_T[0]) - math.atan2(m_level[1], m_level[0])))
            horizontal = math.hypot(field_n_T[0], field_n_T[1])
            tan_incl = abs(field_n_T[2]) / max(horizontal, 1e-9)
            noise = config.mag.white_uT * 1e-6 / math.sqrt(int(mwin.sum())) / horizontal
            # a hard iron the filter estimates is not known yet: its prior turns the field's horizontal
            # direction by up to its 1-sigma over the horizontal field (capped at a uniform heading)
            hard_iron = config.mag.bias_sigma_uT * 1e-6 / horizontal if config.filter.mag_bias_states else 0.0
            std_yaw = min(math.sqrt((std_tilt * tan_incl) ** 2 + noise**2 + math.atan(hard_iron) ** 2),
                          math.pi / math.sqrt(3.0))
            source = "magnetometer"
            decl = math.degrees(math.atan2(field_n_T[1], field_n_T[0]))
            heading_text = (f"heading from the magnetometer over {int(mwin.sum())} samples "
                            f"(|m|/|model| = {ratio:.2f}, dip {dip:.1f} deg vs model {dip_model:.1f} deg, "
                            f"declination {decl:.2f} deg from the model)")
        else:
            notes.append(f"magnetometer NOT USABLE for the heading: {why}; the filter's checks decide sample by "
                         "sample (the magnetometer line of the summary)")
    if source == "none":
        courses = _gnss_courses(ds, float(t[i0]))
        if courses is not None:
            tc, crs, sig, kind = courses
            tc, crs, sig = tc[:GNSS_HEADING_EPOCHS], crs[:GNSS_HEADING_EPOCHS], sig[:GNSS_HEADING_EPOCHS]
            k_last = min(int(np.searchsorted(t, tc[-1])), t.size - 1)
            track = _attitude_track(imu, i0, k_last, bias)
            offsets = []
            for tk, ck in zip(tc, crs):
                k = min(int(np.searchsorted(t, tk)), t.size - 1) - i0
                # C_nb(tk) = Rz(yaw0) C_level C_rel: its yaw is yaw0 + yaw(C_level C_rel)
                offsets.append(ck - _euler(C_level @ track[k])[2])
            offsets = np.array(offsets)
            yaw = float(math.atan2(np.sin(offsets).mean(), np.cos(offsets).mean()))
            scatter = float(np.std(_wrap(offsets - yaw))) if offsets.size > 1 else 0.0
            arw = math.radians(spec.gyro_white_deg_s) / math.sqrt(spec.rate_hz)   # rad/sqrt(s)
            span = float(tc[-1] - t[i0])
            drift = math.hypot(arw * math.sqrt(span), (std_bias or math.radians(spec.gyro_bias_deg_s)) * span)
            std_yaw = math.sqrt(scatter ** 2 / offsets.size + np.mean(sig ** 2) / offsets.size
                                + math.radians(SIDESLIP_DEG) ** 2 + drift ** 2)
            source = kind
            heading_text = (f"in-motion heading from the {kind} course ({offsets.size} epochs at speed from "
                            f"t = {tc[0]:.2f} to {tc[-1]:.2f} s, scatter {math.degrees(scatter):.1f} deg), "
                            f"carried back by the gyros; assumes the vehicle moves along its x axis")
        else:
            heading_text = ("heading unknown: no usable magnetometer and no GNSS motion; yaw 0 with the "
                            "1-sigma of a uniform heading (104 deg)")
    if at_rest:
        # earth rate out of the gyro bias, now that the attitude is known
        C_nb = _rz(yaw) @ C_level
        bias = bias - C_nb.T @ (OMEGA_E * np.array([math.cos(lat), 0.0, -math.sin(lat)]))

    # --- carry the attitude to the first IMU sample ---
    C_nb_win = _rz(yaw) @ C_level
    if i0 > 0:
        back = _attitude_track(imu, 0, i0, bias)[-1]        # C_b(0)_b(i0)
        C_nb0 = C_nb_win @ back.T
        arw = math.radians(spec.gyro_white_deg_s) / math.sqrt(spec.rate_hz)
        span = float(t[i0] - t[0])
        bias_sigma = std_bias if std_bias is not None else math.radians(
            math.hypot(spec.gyro_bias_deg_s, spec.gyro_markov_sigma_deg_s))
        carry = math.hypot(arw * math.sqrt(span), bias_sigma * span)
        std_tilt, std_yaw = math.hypot(std_tilt, carry), math.hypot(std_yaw, carry)
        notes.append(f"attitude carried back by the gyros from t = {t[i0]:.2f} s to the first IMU sample "
                     f"t = {t[0]:.2f} s ({span:.2f} s, +{math.degrees(carry):.2f} deg 1-sigma)")
    else:
        C_nb0 = C_nb_win
    euler = _euler(C_nb0)
    std_yaw = max(std_yaw, math.radians(0.2))

    if still is not None and not at_rest:
        where = (f"coarse alignment over a window of steady straight motion t = {still[0]:.2f} .. "
                 f"{still[1]:.2f} s (no still window; {n} IMU samples; {crit})")
    elif still is not None:
        where = (f"static coarse alignment over the still window t = {still[0]:.2f} .. {still[1]:.2f} s "
                 f"({n} IMU samples; {crit})")
        if i0 == 0:
            where += ", the log's first sample"
    else:
        where = (f"NO STILL WINDOW found (moving from the start): roll/pitch from the mean specific force "
                 f"of the first {min_still_s:g} s, 1-sigma raised to {math.degrees(std_tilt):.1f} deg")
    method = (f"alignment: {where}; roll/pitch from the accelerometer ({math.degrees(roll):.2f}, "
              f"{math.degrees(pitch):.2f} deg, 1-sigma {math.degrees(std_tilt):.2f} deg); {heading_text} "
              f"(yaw {math.degrees(euler[2]):.2f} deg, 1-sigma {math.degrees(std_yaw):.2f} deg)")
    if at_rest:
        method += (f"; gyro bias from the still window {fmt3(np.degrees(bias))} deg/s "
                   f"(1-sigma {math.degrees(std_bias):.3f} deg/s)")
    vel = np.zeros(3)
    std_vel = 0.1 if (at_rest and i0 == 0) else None
    return Alignment(euler_rad=euler, std_roll_pitch_rad=std_tilt, std_yaw_rad=std_yaw, method=method,
                     t_s=float(t[0]), still=still if at_rest else None, heading_source=source,
                     gyro_bias_rad_s=bias if at_rest else None, std_gyro_bias_rad_s=std_bias,
                     vel_ned_m_s=vel, std_vel_m_s=std_vel, mag_usable=mag_usable, notes=notes)
