"""The filter on the real logs in tests/data/logs (issue 5 deliverable 5).

Each log is read, aligned without a given initial state and run; numbers are compared with
the references the logs carry: PX4's own vehicle_attitude (EKF2, a peer: never used to align)
and the Husky IMU's own orientation. Skipped when the shared data folder is missing."""
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import insfusion
from insfusion.alignment import align
from insfusion.config import Config
from insfusion.params import (KIND_GNSS_POSITION, KIND_MAG, KIND_MAG_HEADING, KIND_MAG_MAGNITUDE, STATUS_USED)

ROOT = Path(__file__).resolve().parents[2]
LOGS = ROOT / "tests" / "data" / "logs"
CUBE = LOGS / "px4_cubeorange_stationary.ulg"
FMU = LOGS / "px4_fmuv5_stationary.ulg"
HUSKY = LOGS / "ros1_husky_drive.bag"

def _need(path):
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: the real logs are part of the repository")


def _load(path, **options):
    from insfusion.io import load
    return load(path, **options)


def _config(use_mag=True):
    c = Config.preset("consumer")
    return c.replace(filter=dataclasses.replace(c.filter, use_mag=use_mag))


def _rp_diff_deg(sol, orientation, t_from=-math.inf):
    t = sol.trajectory.t_s
    oe = orientation.euler_rad()
    m = (t >= max(orientation.t_s[0], t_from)) & (t <= orientation.t_s[-1])
    ref = np.column_stack([np.interp(t[m], orientation.t_s, np.unwrap(oe[:, i])) for i in range(2)])
    return np.degrees(sol.trajectory.euler_rad[m, :2] - ref), t[m]


def _inside_gnss_scatter(sol, gnss):
    """Horizontal solution inside the fixes' own scatter (their spread plus 3 sigma)."""
    R = 6378137.0
    lat0, lon0 = np.mean(gnss.lat_rad), np.mean(gnss.lon_rad)
    def ne(lat, lon):
        return (lat - lat0) * R, (lon - lon0) * R * math.cos(lat0)
    gn, ge = ne(gnss.lat_rad, gnss.lon_rad)
    sn, se = ne(sol.trajectory.lat_rad, sol.trajectory.lon_rad)
    radius = np.max(np.hypot(gn, ge)) + 3.0 * np.nanmax(gnss.std_ned_m[:, 0])
    return float(np.max(np.hypot(sn, se))), float(radius)


# --- CubeOrange: stationary, magnetometer 0.86 of the model and pointing wrong ---------------

@pytest.fixture(scope="module")
def cube():
    _need(CUBE)
    return _load(CUBE)


def test_cubeorange_alignment_rejects_magnetometer(cube):
    config = _config()
    from insfusion.model_field import model_field_at
    a = align(cube, config, model_field_at(cube, cube.imu.t_s[:1])[0])
    assert a.mag_usable is False and a.heading_source == "none"
    assert any("NOT USABLE" in n and "gate" in n for n in a.notes)
    assert a.still is not None and a.still[0] == cube.imu.t_s[0]
    # roll/pitch of the alignment against PX4's own estimate at the same time
    ref = np.degrees(cube.orientation.euler_rad()[0, :2])
    assert np.all(np.abs(np.degrees(a.euler_rad[:2]) - ref) < 1.0), (np.degrees(a.euler_rad[:2]), ref)


def test_cubeorange_magnetometer_never_steers_the_attitude_and_said(cube):
    """0.86 of the model's strength and its dip 80 deg off. PX4's vehicle_magnetometer is
    calibrated, so the hard-iron prior is small and the checks apply from the start: the
    magnitude check and the dip check reject every sample, none reaches the attitude, and the
    summary says so."""
    sol = insfusion.run(cube, _config())
    inn = sol.innovations
    mag = np.isin(inn[:, 1], [KIND_MAG, KIND_MAG_HEADING, KIND_MAG_MAGNITUDE])
    assert mag.sum() >= 300
    steering = np.isin(inn[:, 1], [KIND_MAG, KIND_MAG_HEADING]) & (inn[:, 2] == STATUS_USED)
    assert not steering.any()
    text = "\n".join(sol.notes)
    assert "NOT USABLE" in text and "0.86" in text
    assert "the attitude never used it (every sample failed the checks above)" in text
    assert "305 by the dip check" in text    # its dip is 80 deg off the model's


def test_cubeorange_roll_pitch_without_magnetometer(cube):
    sol = insfusion.run(cube, _config(use_mag=False))
    d, _ = _rp_diff_deg(sol, cube.orientation)
    assert np.max(np.abs(d)) < 1.0, np.max(np.abs(d), axis=0)
    far, radius = _inside_gnss_scatter(sol, cube.gnss)
    assert far < radius


def test_cubeorange_roll_pitch_default_run(cube):
    """The samples that pass the +-10 % magnitude check point ~80 deg off the model's dip; the
    dip check ([filter] mag_dip_gate_deg) rejects them (used, they pull roll/pitch by tens of
    degrees), and roll/pitch stay within 1 deg of PX4's."""
    sol = insfusion.run(cube, _config())
    d, _ = _rp_diff_deg(sol, cube.orientation)
    assert np.max(np.abs(d)) < 1.0
    mag = sol.innovations[np.isin(sol.innovations[:, 1], [KIND_MAG, KIND_MAG_HEADING])]
    assert np.sum(mag[:, 2] == STATUS_USED) == 0, "no CubeOrange magnetometer sample may be used"


# --- FMU-v5: still 0 .. 1.2 s, moved and shaken to 7.6 s, still after; PX4 attitude from 3.4 s --

@pytest.fixture(scope="module")
def fmu():
    _need(FMU)
    return _load(FMU)


def test_fmuv5_aligns_on_the_first_still_stretch(fmu):
    from insfusion.model_field import model_field_at
    a = align(fmu, _config(), model_field_at(fmu, fmu.imu.t_s[:1])[0])
    assert a.still is not None and a.still[0] == fmu.imu.t_s[0] and a.still[1] < 1.6
    assert a.heading_source == "magnetometer" and a.mag_usable


def test_fmuv5_alignment_on_final_rest_matches_px4(fmu):
    """The detector on the part where PX4's attitude exists finds the rest after the shaking; the
    accelerometer's roll/pitch there agree with vehicle_attitude within 1 deg."""
    from insfusion.alignment import find_still_window
    from insfusion.dataset import ImuData
    cut = fmu.imu.t_s >= fmu.orientation.t_s[0]
    part = dataclasses.replace(fmu, imu=ImuData(fmu.imu.t_s[cut], fmu.imu.gyro_rad_s[cut], fmu.imu.accel_m_s2[cut]))
    i0, i1, _, speed = find_still_window(part)
    assert speed == 0.0 and part.imu.t_s[i0] > 7.0
    k = np.searchsorted(fmu.orientation.t_s, part.imu.t_s[i0])
    ref = np.degrees(fmu.orientation.euler_rad()[k:, :2].mean(axis=0))
    # the still window's tilt (what the alignment takes) against PX4's at the same rest
    f = part.imu.accel_m_s2[i0:i1].mean(axis=0)
    rp = np.degrees([math.atan2(-f[1], -f[2]), math.atan2(f[0], math.hypot(f[1], f[2]))])
    assert np.all(np.abs(rp - ref) < 1.0), (rp, ref)


def test_fmuv5_run_follows_px4_and_gnss(fmu, capsys):
    """The shaking (1.2-7.6 s, to 14 rad/s) falls where the logger dropped 0.41 s of IMU samples
    and two samples clip: the filter is told what that costs (increment_variance.py), so the few
    GNSS velocities of the rest pull roll and pitch back to within 1 deg of PX4's (which ran on all
    the samples)."""
    sol = insfusion.run(fmu, _config())
    d, t = _rp_diff_deg(sol, fmu.orientation)
    rest = t >= 7.6
    with capsys.disabled():
        print(f"\nFMU-v5: roll/pitch minus PX4's at the final rest: max |d| "
              f"{np.max(np.abs(d[rest]), axis=0).round(2)} deg, filter 1-sigma "
              f"{np.degrees(sol.std_euler_rad[-1, :2]).round(2)} deg")
    assert np.max(np.abs(d[rest])) < 1.0, np.max(np.abs(d[rest]), axis=0)
    assert np.max(np.abs(d)) < 5.0            # through the shaking
    # and the filter knows it: our 1-sigma alone covers the difference to PX4 (whose own error
    # adds to it) within 3.5 sigma from the first PX4 attitude on (12 sigma without the gap noise)
    sigma = np.degrees(sol.std_euler_rad[np.searchsorted(sol.trajectory.t_s, t), :2])
    assert np.max(np.abs(d) / sigma) < 3.5, np.max(np.abs(d) / sigma, axis=0)
    assert "interval(s) with unlogged samples" in "\n".join(sol.notes)
    # PX4's clipping bitfield, read per axis: sample at 2.298 s on y, at 2.325 s on z
    clipped = np.flatnonzero(fmu.imu.accel_clipped.any(axis=1))
    assert np.allclose(fmu.imu.t_s[clipped], [2.298, 2.325], atol=2e-3)
    assert fmu.imu.accel_clipped[clipped].tolist() == [[False, True, False], [False, False, True]]
    far, radius = _inside_gnss_scatter(sol, fmu.gnss)
    assert far < radius
    inn = sol.innovations
    # every GNSS epoch and every magnetometer sample used once, at its own time (clocks and rates)
    pos = inn[inn[:, 1] == KIND_GNSS_POSITION]
    assert pos.shape[0] == fmu.gnss.t_s.size and np.allclose(pos[:, 0], fmu.gnss.t_s)
    mag = inn[inn[:, 1] == KIND_MAG]
    assert mag.shape[0] == fmu.mag.t_s.size and np.allclose(mag[:, 0], fmu.mag.t_s)


# --- Husky: driving, position-only GNSS at 2.5 Hz, no magnetometer, IMU y axis up --------------

@pytest.fixture(scope="module")
def husky():
    _need(HUSKY)
    from insfusion.io.rosbag import HUSKY_TEST1_MOUNTING_RPY_DEG
    return _load(HUSKY, mounting_rpy_deg=HUSKY_TEST1_MOUNTING_RPY_DEG)


def test_husky_heading_from_gnss_track(husky):
    a = align(husky, _config(), None)
    assert a.heading_source == "gnss track"
    assert "steady straight motion" in a.method or "still window" in a.method


def _husky_config():
    """The consumer preset with the white noise measured on the log itself ([imu]
    white_noise_from_data: about 1.1 deg/s and 0.5 m/s^2 per sample at 30 Hz, far above a datasheet
    consumer IMU), and its fixes taken as white (a 2.5 Hz track, not a long-correlated standalone
    receiver)."""
    c = _config()
    return c.replace(imu=dataclasses.replace(c.imu, white_noise_from_data=True),
                     gnss=dataclasses.replace(c.gnss, correlated_fraction=0.0))


def test_husky_run(husky, capsys):
    sol = insfusion.run(husky, _husky_config())
    d, _ = _rp_diff_deg(sol, husky.orientation)
    med = np.median(np.abs(d), axis=0)
    inn = sol.innovations
    pos = inn[(inn[:, 1] == KIND_GNSS_POSITION) & (inn[:, 2] == STATUS_USED)]
    rms = np.sqrt(np.mean(pos[:, 3:5] ** 2, axis=0))
    with capsys.disabled():
        print(f"\nHusky: roll/pitch vs the IMU's own orientation: median |d| {med.round(2)} deg, "
              f"max {np.max(np.abs(d), axis=0).round(2)} deg; GNSS position innovation RMS N, E "
              f"{rms.round(2)} m over {pos.shape[0]} fixes")
    assert np.all(np.max(np.abs(d), axis=0) < 2.0)
    assert np.all(rms < 1.0)
    assert "gnss track" in "\n".join(sol.notes)


# --- insfusion run on each log ------------------------------------------------------------------

@pytest.mark.parametrize("name,extra", [(CUBE, []), (FMU, []),
                                        (HUSKY, ["--mounting-rpy-deg", "90", "0", "-90", "--noise-from-data"])])
def test_cli_run_writes_solution_and_summary(tmp_path, name, extra):
    _need(name)
    from insfusion.cli import main
    out = tmp_path / "out"
    report = tmp_path / "report"
    assert main(["run", str(name), "--out", str(out), "--preset", "consumer", "--report", str(report), *extra]) == 0
    text = (report / "report.md").read_text()
    for figure in ("track.png", "attitude_biases.png", "innovations.png"):
        assert figure in text and (report / figure).stat().st_size > 10_000
    header = (out / "solution.csv").read_text().splitlines()[0]
    assert header.startswith("t_s,lat_deg,lon_deg")
    summary = (out / "summary.txt").read_text()
    assert "IMU:" in summary and "Hz" in summary and "alignment:" in summary
    assert "GNSS position:" in summary
    assert "IMU white noise measured on the data" in summary
    # the log's own second opinion: EKF2's attitude, vertical velocity and biases (these bench
    # logs have no EKF2 global position), the Husky's wheel odometry and its IMU's orientation
    peer = {(r["group"], r["quantity"]): r
            for r in json.loads((report / "peer_comparison.json").read_text())["rows"]}
    assert "Against the log's own estimate" in text and (report / "peer.png").stat().st_size > 10_000
    if name in (CUBE, FMU):
        assert {("velocity", "down"), ("gyro bias", "z"), ("accel bias", "x")} <= set(peer)
        # roll and pitch agree with EKF2's to its own sub-degree level on a still or hand-shaken board
        assert peer[("attitude", "roll")]["rms"] < 1.0 and peer[("attitude", "pitch")]["rms"] < 1.0
    if name == HUSKY:
        assert peer[("body velocity", "x")]["samples"] > 3000 and ("attitude", "roll") in peer
        # the consumer preset's IMU is ~15x quieter than this one: the measured noise is used
        assert "IMU white noise used" in summary and "WARNING" not in summary
    if name == CUBE:
        assert "the attitude never used it" in summary and "NOT USABLE" in summary


def test_husky_forward_speed_against_its_wheel_odometry(husky_bag):
    """The Husky drives at about 1 m/s; with the default preset our velocity in the body agrees
    with the wheel odometry's forward speed to a few tenths of a m/s on average and the lateral
    one stays small (a heading error would turn forward speed into lateral)."""
    from insfusion.evaluation.peer_comparison import peer_differences
    from insfusion.io.rosbag import HUSKY_TEST1_MOUNTING_RPY_DEG, read_rosbag
    ds = read_rosbag(husky_bag, mounting_rpy_deg=HUSKY_TEST1_MOUNTING_RPY_DEG)
    rows = {(d.group, d.quantity): d.row() for d in peer_differences(insfusion.run(ds), ds)}
    assert np.mean(ds.peer.velocity_body_m_s.value[:, 0]) > 0.5          # it does drive forward
    assert abs(rows[("body velocity", "x")]["mean"]) < 0.3
    assert rows[("body velocity", "y")]["rms"] < 0.6
