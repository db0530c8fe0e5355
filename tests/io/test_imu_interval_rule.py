"""One rule for IMU samples over irregular intervals, in every reader and the engine.

The sample at t_k stands for (t_{k-1}, t_k]: its rate is the increment the log holds for that
interval over the interval's length, and the engine integrates rate_k (t_k - t_{k-1}). A record
that integrates less than its interval (the logger lost the records before it) fills the rest with
its own mean rate, and the gap noise says so; a record that integrates the whole interval (it
spans a gap) counts once. Each reader gets a file with lost records and one with a record that
spans a gap, made from a motion whose integral is known, and what a run hands the engine
(engine.prepare) is summed and compared with that integral.

Tolerance, TOL: the data and the truth differ only by float64 rounding (sums of at most 2000
increments of at most 0.02 rad or 0.1 m/s: about 1e-13). 1e-9 is far below the smallest error a
wrong rule makes in these files: one lost 5 ms record at 0.5 rad/s is 2.5e-3 rad.
"""
import dataclasses
import datetime as dt
import math
import re

import numpy as np

import insfusion.io.px4 as px4
from insfusion.config import Config
from insfusion.dataset import Dataset, ImuData, InitialState, read_dataset, write_dataset
from insfusion.engine import prepare
from insfusion.io.gnssinssim import read_gnssinssim
from insfusion.io.kfgins import read_kfgins
from insfusion.io.rosbag import read_rosbag

TOL = 1e-9                     # rad and m/s (module docstring)
START = dt.datetime(2024, 5, 6, 7, 8, 9, tzinfo=dt.timezone.utc)
AXIS_B = np.array([1.0, 2.0, 2.0]) / 3.0     # a fixed rotation axis: the integral is the rotation vector


@dataclasses.dataclass(frozen=True)
class Linear:
    """A body-FRD vector changing linearly in time (t in s from the file's first stamp)."""
    at_zero: np.ndarray
    slope_per_s: np.ndarray

    def mean(self, t1_s, t2_s):
        """Mean over [t1, t2]: for a linear function, its value at the midpoint."""
        mid_s = (np.asarray(t1_s, float) + np.asarray(t2_s, float)) / 2.0
        return self.at_zero + np.multiply.outer(mid_s, self.slope_per_s)

    def at(self, t_s):
        return self.mean(t_s, t_s)

    def integral(self, t1_s, t2_s):
        return self.mean(t1_s, t2_s) * (np.asarray(t2_s, float) - np.asarray(t1_s, float))[..., None]


TURN_STEADY = Linear(0.5 * AXIS_B, 0.0 * AXIS_B)                      # rad/s
TURN_SPEEDING_UP = Linear(0.5 * AXIS_B, 0.2 * AXIS_B)                 # rad/s, rad/s^2
FORCE_STEADY = Linear(np.array([0.4, -0.3, -9.8]), np.zeros(3))       # m/s^2
FORCE_CHANGING = Linear(np.array([0.4, -0.3, -9.8]), np.array([0.2, 0.1, 0.05]))   # m/s^2, m/s^3
AT_REST_HERE = InitialState(lat_rad=math.radians(47.4), lon_rad=math.radians(8.5), height_m=400.0,
                            vel_ned_m_s=np.zeros(3), euler_rad=np.zeros(3))


def engine_inputs(ds: Dataset):
    """What a run hands the engine (engine.prepare): increments (N, 7) and the run's notes."""
    if ds.initial is None:
        ds = dataclasses.replace(ds, initial=AT_REST_HERE)
    return prepare(ds, Config.preset("paper"), "reference")


def integrated(inputs):
    """The angle and velocity the engine integrates over the file: the sums of its increments."""
    return inputs.imu[1:, 1:4].sum(axis=0), inputs.imu[1:, 4:7].sum(axis=0)


def gap_note(inputs) -> str:
    """The run's note on intervals with samples the log does not hold (increment variance)."""
    found = [n for n in inputs.notes if "interval(s) with unlogged samples" in n]
    assert len(found) == 1, inputs.notes
    return found[0]


def seconds_in(note: str, pattern: str) -> float:
    match = re.search(pattern, note)
    assert match, note
    return float(match.group(1))


def groups(*spans) -> np.ndarray:
    """Record indices of several runs [first, last)."""
    return np.concatenate([np.arange(a, b) for a, b in spans])


# --- KF-GINS IMU text file: increments over the time since the previous line -------------------

SOW0 = 356400.0     # GPS seconds of week of the first line


def kfgins_file(path, t_s, dtheta, dvel):
    lines = [f"{SOW0 + t:.17g} " + " ".join(f"{v:.17g}" for v in (*a, *b)) for t, a, b in zip(t_s, dtheta, dvel)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_kfgins_lost_lines_take_their_increments_with_them(tmp_path):
    """Lines lost from a KF-GINS file: the line after the gap holds only its own 5 ms, and the
    format says each increment covers the time since the previous line, so it counts once (as
    KF-GINS applies it). The motion of the lost lines is not in the file: the engine integrates
    the truth less exactly their increments, and the run reports the gap."""
    t = 0.005 * np.arange(400)
    own = (t - 0.005, t)
    lost = groups((101, 106), (250, 276))                 # 25 ms, and 130 ms (past max_dt_s 0.1 s)
    kept = np.setdiff1d(np.arange(t.size), lost)
    path = kfgins_file(tmp_path / "IMU.txt", t[kept], TURN_SPEEDING_UP.integral(*own)[kept],
                       FORCE_CHANGING.integral(*own)[kept])
    inputs = engine_inputs(read_kfgins(imu=path, gps_week=2300))
    angle, dvel = integrated(inputs)
    lost_angle = TURN_SPEEDING_UP.integral(t[lost] - 0.005, t[lost]).sum(axis=0)
    lost_dvel = FORCE_CHANGING.integral(t[lost] - 0.005, t[lost]).sum(axis=0)
    np.testing.assert_allclose(angle, TURN_SPEEDING_UP.integral(0.0, t[-1]) - lost_angle, rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_CHANGING.integral(0.0, t[-1]) - lost_dvel, rtol=0, atol=TOL)
    note = gap_note(inputs)
    assert "2 interval(s)" in note and abs(seconds_in(note, r"\(([\d.]+) s missing") - 0.005 * lost.size) < 1e-6


def test_kfgins_a_line_spanning_a_gap_counts_once(tmp_path):
    """A logger that kept integrating while it did not write: the line after the gap holds the
    increment over the whole gap, and the engine integrates exactly the motion."""
    t = 0.005 * np.arange(400)
    kept = np.setdiff1d(np.arange(t.size), groups((101, 106), (250, 276)))
    tk = t[kept]
    since = np.concatenate([[tk[0] - 0.005], tk[:-1]])   # each line covers the time since the one before
    path = kfgins_file(tmp_path / "IMU.txt", tk, TURN_SPEEDING_UP.integral(since, tk),
                       FORCE_CHANGING.integral(since, tk))
    ds = read_kfgins(imu=path, gps_week=2300)
    angle, dvel = integrated(engine_inputs(ds))
    np.testing.assert_allclose(angle, TURN_SPEEDING_UP.integral(0.0, t[-1]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_CHANGING.integral(0.0, t[-1]), rtol=0, atol=TOL)
    assert any("1 interval(s) of 0.1 s or more" in n and "counts once" in n for n in ds.notes), ds.notes


# --- PX4: the shipped logs' own clocks and integration times, their rates replaced --------------

def read_px4_edited(monkeypatch, ulg, edit, **options):
    """read_px4 of a shipped log whose topics went through edit(topics) first; returns the
    Dataset and what edit said about the records it wrote."""
    facts = {}
    original = px4._topics

    def edited(ulog):
        topics = original(ulog)
        facts.update(edit(topics))
        return topics
    monkeypatch.setattr(px4, "_topics", edited)
    return px4.read_px4(ulg, **options), facts


def without(d: dict, drop: np.ndarray) -> dict:
    keep = np.ones(len(d["timestamp"]), bool)
    keep[drop] = False
    return {key: np.asarray(value)[keep] for key, value in d.items()}


def set_vec(d: dict, prefix: str, values: np.ndarray) -> None:
    for i in range(3):
        d[f"{prefix}[{i}]"] = values[:, i].copy()


def clock_facts(t_us: np.ndarray, own_us: np.ndarray) -> dict:
    """Sample times (s from the first), each record's integration time (s), the span, and the time
    no record integrates: span less the records' own times (the first record's lies before t = 0)."""
    t_s = (t_us - t_us[0]) * 1e-6
    own_s = own_us * 1e-6
    return {"t_s": t_s, "own_s": own_s, "span_s": float(t_s[-1]), "unlogged_s": float(t_s[-1] - own_s[1:].sum())}


# CubeOrange: 1298 sensor_combined records 4.888 ms apart, each integrating the time since the
# one before, except the log's own loss of 32 records before record 1
CUBE_LOST = groups((200, 205), (600, 602), (900, 910))     # 17 records removed here, 83 ms


def sensor_combined_moving(d: dict, drop, turn, force, spans: bool):
    """The log's sensor_combined without records `drop`; each record's rates the means of turn and
    force over its own gyro_integral_dt (PX4's rule for this topic) or, with spans, over the whole
    interval since the record before (a record that spans the gap: gyro_integral_dt = the interval)."""
    d = without(d, drop)
    t_us = np.asarray(d["timestamp"], np.int64)
    if spans:
        d["gyro_integral_dt"][1:] = np.diff(t_us)
    d["accelerometer_integral_dt"] = d["gyro_integral_dt"].copy()
    facts = clock_facts(t_us, np.asarray(d["gyro_integral_dt"], np.int64))
    t_s, own_s = facts["t_s"], facts["own_s"]
    set_vec(d, "gyro_rad", turn.mean(t_s - own_s, t_s))
    set_vec(d, "accelerometer_m_s2", force.mean(t_s - own_s, t_s))
    return d, facts


def moving_sensor_combined(turn, force, spans):
    def edit(topics):
        topics[("sensor_combined", 0)], facts = sensor_combined_moving(topics[("sensor_combined", 0)], CUBE_LOST,
                                                                       turn, force, spans)
        return facts
    return edit


def test_px4_sensor_combined_lost_records_filled_with_the_next_records_rate(cubeorange_ulg, monkeypatch):
    """Records removed from the CubeOrange log's sensor_combined (which lost 32 itself before its
    second record): the record after each gap integrates its own 4.9 ms, its mean rate fills the
    rest of the interval, and at a steady turn that is the motion; the reader and the run report
    the gaps and the time the log does not hold."""
    ds, facts = read_px4_edited(monkeypatch, cubeorange_ulg, moving_sensor_combined(TURN_STEADY, FORCE_STEADY, False))
    inputs = engine_inputs(ds)
    angle, dvel = integrated(inputs)
    assert abs(facts["span_s"] - 6.496152) < 1e-9             # the log's first and last records are kept
    np.testing.assert_allclose(angle, TURN_STEADY.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_STEADY.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    assert abs(facts["unlogged_s"] - (0.083 + 0.156)) < 2e-3      # the 17 removed and the log's 32
    note = next(n for n in ds.notes if "own gyro_integral_dt" in n)
    assert note.startswith("px4: sensor_combined: 4 interval(s)"), note
    assert abs(seconds_in(note, r"\(([\d.]+) s\) were not logged") - facts["unlogged_s"]) < 1e-3
    run = gap_note(inputs)
    assert "4 interval(s)" in run and abs(seconds_in(run, r"\(([\d.]+) s missing") - facts["unlogged_s"]) < 1e-3


def test_px4_sensor_combined_record_spanning_a_gap_counts_once(cubeorange_ulg, monkeypatch):
    """The same gaps, each closed by a record whose gyro_integral_dt is the whole interval (the
    FMU-v5 log has one, 9.0 ms over a 9.0 ms step): its mean rate times the interval is its
    increment, once, and the engine integrates the accelerating turn exactly."""
    ds, facts = read_px4_edited(monkeypatch, cubeorange_ulg,
                                moving_sensor_combined(TURN_SPEEDING_UP, FORCE_CHANGING, True))
    angle, dvel = integrated(engine_inputs(ds))
    np.testing.assert_allclose(angle, TURN_SPEEDING_UP.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_CHANGING.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    assert not any("were not logged" in n for n in ds.notes), ds.notes
    assert any(n.startswith("px4: sensor_combined: 4 interval(s)") and "counts once" in n for n in ds.notes)


def test_px4_lost_records_leave_the_error_the_gap_noise_gives(cubeorange_ulg, monkeypatch):
    """While the turn speeds up (alpha = 0.2 rad/s^2) the rate that fills a lost stretch is off.
    Filling an interval of length S with the mean over its last `own` errs by alpha S (S - own) / 2
    (the mean is taken (S - own) / 2 later than the interval's). The gap noise the run adds there,
    (rate change) x (time lost) / 2 (README "Unlogged and clipped IMU samples"), is that number
    when the records around the gap integrate the median 4.888 ms; this log's differ by up to 50
    us, 1 %."""
    ds, facts = read_px4_edited(monkeypatch, cubeorange_ulg,
                                moving_sensor_combined(TURN_SPEEDING_UP, FORCE_CHANGING, False))
    inputs = engine_inputs(ds)
    t_s, own_s = facts["t_s"], facts["own_s"]
    step_s = np.diff(t_s)
    gaps = np.flatnonzero(step_s > 1.5 * own_s[1:]) + 1
    assert gaps.size == 4
    error = inputs.imu[gaps, 1:4] - TURN_SPEEDING_UP.integral(t_s[gaps - 1], t_s[gaps])
    expected = 0.2 * step_s[gaps - 1] * (step_s[gaps - 1] - own_s[gaps]) / 2.0
    np.testing.assert_allclose(error, expected[:, None] * AXIS_B, rtol=1e-6, atol=0)
    np.testing.assert_allclose(np.sqrt(inputs.imu_increment_var[gaps, 0]), expected, rtol=0.02)


# vehicle_imu on the same clock from record 1 on: the 161 ms before it does not fit in
# delta_angle_dt (uint16 microseconds)
CUBE_LOST_FROM_1 = np.concatenate([[0], CUBE_LOST])


def vehicle_imu_on_clock(sc: dict, turn, force, spans: bool):
    """A full-rate vehicle_imu on the log's own sensor_combined clock (the shipped logs hold
    vehicle_imu at 2 Hz only): timestamp_sample the log's sample times, records CUBE_LOST_FROM_1
    removed, delta_angle_dt each record's own integration time (gyro_integral_dt) or, with spans,
    the whole interval since the record before; delta_angle, delta_velocity the integrals over it."""
    sc = without(sc, CUBE_LOST_FROM_1)
    t_us = np.asarray(sc["timestamp"], np.int64)
    own_us = np.asarray(sc["gyro_integral_dt"], np.int64)
    if spans:
        own_us[1:] = np.diff(t_us)
    assert own_us.max() < 2 ** 16
    facts = clock_facts(t_us, own_us)
    t_s, own_s = facts["t_s"], facts["own_s"]
    d = {"timestamp": t_us + 300, "timestamp_sample": t_us, "delta_angle_dt": own_us.astype(np.uint16),
         "delta_velocity_dt": own_us.astype(np.uint16), "delta_velocity_clipping": np.zeros(t_us.size, np.uint8)}
    set_vec(d, "delta_angle", turn.integral(t_s - own_s, t_s))
    set_vec(d, "delta_velocity", force.integral(t_s - own_s, t_s))
    return d, facts


def only_vehicle_imu(topics: dict, d: dict) -> None:
    for key in [k for k in topics if k[0] == "vehicle_imu"]:
        del topics[key]
    topics[("vehicle_imu", 0)] = d


def moving_vehicle_imu(turn, force, spans):
    def edit(topics):
        d, facts = vehicle_imu_on_clock(topics[("sensor_combined", 0)], turn, force, spans)
        only_vehicle_imu(topics, d)
        return facts
    return edit


def test_px4_vehicle_imu_lost_records_divided_by_their_own_delta_angle_dt(cubeorange_ulg, monkeypatch):
    """delta_angle_dt shorter than the stamp step: the records before were not logged. The increment
    over delta_angle_dt gives the record's mean rate, which fills the rest of the interval (over the
    step it would leave the lost time still): at a steady turn the engine gets the motion."""
    ds, facts = read_px4_edited(monkeypatch, cubeorange_ulg, moving_vehicle_imu(TURN_STEADY, FORCE_STEADY, False),
                                imu_topic="vehicle_imu")
    inputs = engine_inputs(ds)
    angle, dvel = integrated(inputs)
    np.testing.assert_allclose(angle, TURN_STEADY.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_STEADY.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    assert abs(facts["unlogged_s"] - 0.083) < 1e-3
    note = next((n for n in ds.notes if "own delta_angle_dt" in n), "")
    assert note.startswith("px4: vehicle_imu: 3 interval(s)"), ds.notes
    assert abs(seconds_in(note, r"\(([\d.]+) s\) were not logged") - facts["unlogged_s"]) < 1e-3
    assert "3 interval(s)" in gap_note(inputs)


def test_px4_vehicle_imu_record_spanning_a_gap_counts_once(cubeorange_ulg, monkeypatch):
    """delta_angle_dt equal to the stamp step after a gap: the record integrated the whole gap, and
    its increment counts once (over the nominal 4.9 ms it would count up to 11 times)."""
    ds, facts = read_px4_edited(monkeypatch, cubeorange_ulg,
                                moving_vehicle_imu(TURN_SPEEDING_UP, FORCE_CHANGING, True), imu_topic="vehicle_imu")
    angle, dvel = integrated(engine_inputs(ds))
    np.testing.assert_allclose(angle, TURN_SPEEDING_UP.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_CHANGING.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    assert not any("were not logged" in n for n in ds.notes), ds.notes
    assert any(n.startswith("px4: vehicle_imu: 3 interval(s)") and "counts once" in n for n in ds.notes)


def test_px4_vehicle_imu_as_logged_at_2_hz_is_lost_records(fmuv5_ulg, monkeypatch):
    """The FMU-v5 log's own vehicle_imu: 19 records about 0.5 s apart (two of them 5 ms apart), each
    over its own 5 ms. Its stamps and delta_angle_dt as logged, a steady turn written into
    delta_angle: each record's rate fills its interval, the engine gets the turn, and the reader
    says the 17 long intervals were not logged (the run is forced: no INS should run on 1 % of the
    motion)."""
    def edit(topics):
        d = dict(topics[("vehicle_imu", 0)])
        facts = clock_facts(np.asarray(d["timestamp_sample"], np.int64), np.asarray(d["delta_angle_dt"], np.int64))
        t_s, own_s = facts["t_s"], facts["own_s"]
        set_vec(d, "delta_angle", TURN_STEADY.integral(t_s - own_s, t_s))
        set_vec(d, "delta_velocity", FORCE_STEADY.integral(t_s - own_s, t_s))
        d["delta_velocity_dt"] = np.asarray(d["delta_angle_dt"]).copy()
        only_vehicle_imu(topics, d)
        return facts
    ds, facts = read_px4_edited(monkeypatch, fmuv5_ulg, edit, imu_topic="vehicle_imu", force=True)
    angle, dvel = integrated(engine_inputs(ds))
    assert 8.4 < facts["span_s"] < 8.6
    np.testing.assert_allclose(angle, TURN_STEADY.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_STEADY.integral(0.0, facts["span_s"]), rtol=0, atol=TOL)
    assert any(n.startswith("px4: vehicle_imu: 17 interval(s) longer than the sample's own delta_angle_dt")
               for n in ds.notes), ds.notes


# --- ROS 1 bag: instantaneous samples, each taken as the one at the end of its interval ---------

FLU_FROM_FRD = np.diag([1.0, -1.0, -1.0])
ROS_T0_NS = 1_700_000_000_000_000_000


def ros1_imu_bag(path, t_s, gyro_frd, accel_frd):
    """A ROS 1 bag holding one sensor_msgs/Imu topic (body FLU) stamped t_s after ROS_T0_NS."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    imu_type = "sensor_msgs/msg/Imu"
    with Writer(path) as w:
        conn = w.add_connection("/imu/data", imu_type, typestore=ts)
        for t, g, a in zip(t_s, gyro_frd @ FLU_FROM_FRD, accel_frd @ FLU_FROM_FRD):
            ns = ROS_T0_NS + int(round(t * 1e9))
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            msg = T[imu_type](header=T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="imu_link"),
                              orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                              orientation_covariance=np.r_[-1.0, np.zeros(8)],
                              angular_velocity=T["geometry_msgs/msg/Vector3"](x=g[0], y=g[1], z=g[2]),
                              angular_velocity_covariance=np.zeros(9),
                              linear_acceleration=T["geometry_msgs/msg/Vector3"](x=a[0], y=a[1], z=a[2]),
                              linear_acceleration_covariance=np.zeros(9))
            w.write(conn, ns + 2_000_000, ts.serialize_ros1(msg, imu_type))
    return path


ROS_LOST = groups((50, 55), (120, 140))      # 50 ms and 200 ms of a 100 Hz IMU


def test_ros1_lost_messages_filled_with_the_next_sample(tmp_path):
    """Messages missing from a 100 Hz IMU topic: the sample after each gap stands for the whole
    interval; at a steady turn that is the motion, and the reader and the run report the gaps."""
    t = 0.01 * np.arange(300)
    kept = np.setdiff1d(np.arange(t.size), ROS_LOST)
    bag = ros1_imu_bag(tmp_path / "lost.bag", t[kept], TURN_STEADY.at(t[kept]), FORCE_STEADY.at(t[kept]))
    ds = read_rosbag(bag)
    inputs = engine_inputs(ds)
    angle, dvel = integrated(inputs)
    np.testing.assert_allclose(angle, TURN_STEADY.integral(0.0, t[-1]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_STEADY.integral(0.0, t[-1]), rtol=0, atol=TOL)
    line = next(n for n in ds.notes if n.startswith("ros: IMU (/imu/data)"))
    assert "2 gap(s)" in line and abs(seconds_in(line, r"([\d.]+) s missing in all") - 0.25) < 1e-6
    run = gap_note(inputs)
    assert "2 interval(s)" in run and abs(seconds_in(run, r"\(([\d.]+) s missing") - 0.25) < 1e-6


def test_ros1_the_sample_after_a_gap_stands_for_the_interval_it_closes(tmp_path):
    """A ROS message holds the rate at its stamp, not an increment, so no message spans a gap: the
    one after it is the only sample of the whole interval and counts once over it. While the turn
    speeds up, the value at the end of an interval exceeds the interval's mean by alpha step / 2,
    so the engine integrates the turn plus alpha step^2 / 2 per interval, and nothing else."""
    t = 0.01 * np.arange(300)
    kept = np.setdiff1d(np.arange(t.size), ROS_LOST)
    tk = t[kept]
    bag = ros1_imu_bag(tmp_path / "turn.bag", tk, TURN_SPEEDING_UP.at(tk), FORCE_CHANGING.at(tk))
    angle, dvel = integrated(engine_inputs(read_rosbag(bag)))
    step = np.diff(tk)
    lag = np.sum(step ** 2) / 2.0                  # s^2: the end-point values' excess, per unit slope
    np.testing.assert_allclose(angle, TURN_SPEEDING_UP.integral(0.0, t[-1]) + 0.2 * AXIS_B * lag, rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_CHANGING.integral(0.0, t[-1]) + FORCE_CHANGING.slope_per_s * lag,
                               rtol=0, atol=TOL)


# --- dataset folder: imu.csv rows are mean rates since the row before --------------------------

def dataset_folder(folder, t_s, gyro, accel):
    return write_dataset(Dataset(imu=ImuData(t_s=t_s, gyro_rad_s=gyro, accel_m_s2=accel), start_time_utc=START,
                                 initial=AT_REST_HERE), folder)


def test_dataset_rows_dropped_from_imu_csv_are_filled_and_reported(tmp_path):
    """Rows deleted from a written imu.csv: the row after each gap stands for the whole interval;
    at a steady turn that is the motion, and the run reports the gaps."""
    t = 0.01 * np.arange(300)
    folder = dataset_folder(tmp_path / "ds", t, TURN_STEADY.at(t), FORCE_STEADY.at(t))
    header, *rows = (folder / "imu.csv").read_text().splitlines()
    kept_rows = np.delete(np.array(rows, dtype=object), ROS_LOST)
    (folder / "imu.csv").write_text("\n".join([header, *kept_rows]) + "\n")
    ds = read_dataset(folder)
    assert ds.imu.t_s.size == 300 - ROS_LOST.size
    inputs = engine_inputs(ds)
    angle, dvel = integrated(inputs)
    np.testing.assert_allclose(angle, TURN_STEADY.integral(0.0, t[-1]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_STEADY.integral(0.0, t[-1]), rtol=0, atol=TOL)
    run = gap_note(inputs)
    assert "2 interval(s)" in run and abs(seconds_in(run, r"\(([\d.]+) s missing") - 0.25) < 1e-6


def test_dataset_a_row_spanning_a_gap_counts_once(tmp_path):
    """A row whose rate is the mean over the whole gap before it: rate x interval is the gap's
    motion, once, and the engine integrates the accelerating turn exactly."""
    t = 0.01 * np.arange(300)
    tk = t[np.setdiff1d(np.arange(t.size), ROS_LOST)]
    since = np.concatenate([[tk[0] - 0.01], tk[:-1]])
    folder = dataset_folder(tmp_path / "ds", tk, TURN_SPEEDING_UP.mean(since, tk), FORCE_CHANGING.mean(since, tk))
    angle, dvel = integrated(engine_inputs(read_dataset(folder)))
    np.testing.assert_allclose(angle, TURN_SPEEDING_UP.integral(0.0, t[-1]), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_CHANGING.integral(0.0, t[-1]), rtol=0, atol=TOL)


# --- gnss-ins-sim: row k holds the rate over [t_k, t_k+1], stamped t_k+1 ------------------------

def gnssinssim_folder(folder, t_s, gyro_rad_s, accel_m_s2):
    folder.mkdir()
    (folder / "time.csv").write_text("time (sec)\n" + "".join(f"{float(v)!r}\n" for v in t_s))
    for name, header, values in (("gyro-0.csv", "gyro_{} (deg/s)", np.degrees(gyro_rad_s)),
                                 ("accel-0.csv", "accel_{} (m/s^2)", accel_m_s2)):
        rows = "".join(",".join(repr(float(v)) for v in row) + "\n" for row in values)
        (folder / name).write_text(",".join(header.format(a) for a in "xyz") + "\n" + rows)
    return folder


def test_gnssinssim_lost_rows_filled_with_the_rate_before(tmp_path):
    """Rows removed from every file: the row before a gap now reaches the next time written, and
    its rate fills the rest; at a steady turn that is the motion. The reader reports the gaps."""
    t = 0.01 * np.arange(300)
    tk = t[np.setdiff1d(np.arange(t.size), ROS_LOST)]
    folder = gnssinssim_folder(tmp_path / "sim", tk, TURN_STEADY.at(tk), FORCE_STEADY.at(tk))
    ds = read_gnssinssim(folder)
    angle, dvel = integrated(engine_inputs(ds))
    # stamped at the end of each row's interval: from the second row's time to the last's + 10 ms
    np.testing.assert_allclose(angle, TURN_STEADY.integral(tk[1], tk[-1] + 0.01), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_STEADY.integral(tk[1], tk[-1] + 0.01), rtol=0, atol=TOL)
    assert any("time.csv is not uniform" in n for n in ds.notes)
    line = next(n for n in ds.notes if n.startswith("gnss-ins-sim: IMU:"))
    assert "2 gap(s)" in line and abs(seconds_in(line, r"([\d.]+) s missing in all") - 0.25) < 1e-6


def test_gnssinssim_a_row_spanning_a_gap_counts_once(tmp_path):
    """A row whose rate holds over a long step of time.csv (the simulator integrates its reference
    forward with it to the next time): stamped at that next time, it counts once over the gap."""
    t = 0.01 * np.arange(300)
    tk = t[np.setdiff1d(np.arange(t.size), ROS_LOST)]
    until = np.append(tk[1:], tk[-1] + 0.01)
    folder = gnssinssim_folder(tmp_path / "sim", tk, TURN_SPEEDING_UP.mean(tk, until),
                               FORCE_CHANGING.mean(tk, until))
    angle, dvel = integrated(engine_inputs(read_gnssinssim(folder)))
    np.testing.assert_allclose(angle, TURN_SPEEDING_UP.integral(tk[1], tk[-1] + 0.01), rtol=0, atol=TOL)
    np.testing.assert_allclose(dvel, FORCE_CHANGING.integral(tk[1], tk[-1] + 0.01), rtol=0, atol=TOL)
