"""ROS bag reader: the real Husky bag (ROS 1) and small synthetic ROS 1 / ROS 2 bags."""
import math

import numpy as np
import pytest

from insfusion.dataset import DatasetError
from insfusion.io import describe, load
from insfusion.io._common import rot_rpy, q_from_C
from insfusion.io.rosbag import HUSKY_TEST1_MOUNTING_RPY_DEG, read_rosbag


# --- the real Husky bag ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def husky(husky_bag):
    return read_rosbag(husky_bag, mounting_rpy_deg=HUSKY_TEST1_MOUNTING_RPY_DEG)


@pytest.fixture(scope="module")
def husky_raw(husky_bag):
    return read_rosbag(husky_bag)


def quiet_mask(ds, max_rate=0.03):
    return np.linalg.norm(ds.imu.gyro_rad_s, axis=1) < max_rate


def test_husky_rates_and_span(husky):
    assert 29 < 1 / np.median(np.diff(husky.imu.t_s)) < 31
    assert 390 < husky.imu.t_s[-1] < 400
    assert husky.gnss.t_s.size == 989
    assert 2.4 < 1 / np.median(np.diff(husky.gnss.t_s)) < 2.6
    assert husky.mag is None
    assert husky.start_time_utc.year == 2015 and not husky.start_time_assumed


def test_husky_without_mounting_gravity_on_y_and_warned(husky_raw):
    f = husky_raw.imu.accel_m_s2[quiet_mask(husky_raw)].mean(axis=0)
    assert f[1] < -9.5                       # FLU +y up -> FRD -y
    assert any("WARNING gravity" in n and "+y axis points up" in n for n in husky_raw.notes)


def test_husky_after_mounting_accel_at_rest_points_down(husky):
    f = husky.imu.accel_m_s2[quiet_mask(husky)].mean(axis=0)
    assert abs(f[2] + 9.8) < 0.2
    assert np.hypot(f[0], f[1]) < 0.4
    assert not any("WARNING gravity" in n for n in husky.notes)


def test_husky_navsatfix_converted(husky):
    g = husky.gnss
    assert np.all(np.abs(np.degrees(g.lat_rad) - 42.3758) < 0.005)
    assert np.all(np.abs(np.degrees(g.lon_rad) + 71.1474) < 0.005)
    assert np.all(np.isnan(g.vel_ned_m_s))
    np.testing.assert_allclose(g.std_ned_m[0], [0.9, 0.9, 1.8])   # sqrt of 0.81, 0.81, 3.24
    assert np.all(g.std_ned_m[:, 2] == 2 * g.std_ned_m[:, 0])


def test_husky_orientation_tilt_agrees_with_accelerometer(husky):
    q = quiet_mask(husky)
    a = husky.imu.accel_m_s2[q]
    roll = np.degrees(np.arctan2(-a[:, 1], -a[:, 2]))
    pitch = np.degrees(np.arctan2(a[:, 0], np.hypot(a[:, 1], a[:, 2])))
    e = np.degrees(husky.orientation.euler_rad()[q])
    assert q.sum() > 1000
    assert abs(np.median(roll - e[:, 0])) < 1.0
    assert abs(np.median(pitch - e[:, 1])) < 1.0


def test_husky_heading_changes_agree_with_gyro_and_gnss_track(husky):
    # the yaw rate of the log's orientation and the body-z gyro agree (frames converted)
    o = husky.orientation
    yaw = np.unwrap(o.euler_rad()[:, 2])
    rate = np.gradient(yaw, o.t_s)
    gz = np.interp(o.t_s, husky.imu.t_s, husky.imu.gyro_rad_s[:, 2])
    k = 15
    smooth = lambda x: np.convolve(x, np.ones(k) / k, mode="valid")
    assert np.corrcoef(smooth(rate), smooth(gz))[0, 1] > 0.8
    # the gyro-integrated heading follows the GNSS course (right-handed about down, NED)
    g = husky.gnss
    n = (g.lat_rad - g.lat_rad[0]) * 6.378e6
    e = (g.lon_rad - g.lon_rad[0]) * 6.378e6 * math.cos(g.lat_rad[0])
    s = 5
    course = np.arctan2(e[s:] - e[:-s], n[s:] - n[:-s])
    speed = np.hypot(e[s:] - e[:-s], n[s:] - n[:-s]) / (g.t_s[s:] - g.t_s[:-s])
    tm = 0.5 * (g.t_s[s:] + g.t_s[:-s])
    t = husky.imu.t_s
    psi = np.concatenate([[0.0], np.cumsum(husky.imu.gyro_rad_s[1:, 2] * np.diff(t))])
    d = np.angle(np.exp(1j * (course - np.interp(tm, t, psi))))[speed > 0.6]
    spread = np.percentile(np.degrees(np.angle(np.exp(1j * (d - np.median(d))))), [25, 75])
    assert spread[1] - spread[0] < 30       # a constant offset (the unknown initial heading)


def test_husky_seed_initial(husky_bag):
    ds = read_rosbag(husky_bag, mounting_rpy_deg=HUSKY_TEST1_MOUNTING_RPY_DEG, seed_initial=True)
    assert ds.initial is not None
    assert abs(math.degrees(ds.initial.lat_rad) - 42.3758) < 0.001
    assert abs(ds.initial.euler_rad[0]) < math.radians(3) and abs(ds.initial.euler_rad[1]) < math.radians(3)
    assert any("SEEDED" in n for n in ds.notes)
    assert "initial state given" in describe(ds)


def test_husky_topic_errors(husky_bag):
    with pytest.raises(DatasetError, match="/imu/data"):
        read_rosbag(husky_bag, imu_topic="/imu/missing")
    with pytest.raises(DatasetError, match="expected sensor_msgs/msg/NavSatFix"):
        read_rosbag(husky_bag, fix_topic="/imu/data")


# --- synthetic bags: every conversion checked against numbers known by construction -------------

def _write_bag(path, version):
    from rosbags.typesys import Stores, get_typestore
    ros1 = version == 1
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:     # the ROS 1 store lacks it: register it
        from rosbags.typesys import get_types_from_msg
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                       "tf2_msgs/msg/TFMessage"))
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    V3 = T["geometry_msgs/msg/Vector3"]
    Q = T["geometry_msgs/msg/Quaternion"]

    def header(sec, frame):
        stamp = Time(sec=int(sec), nanosec=int(round((sec % 1) * 1e9)))
        return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame) if ros1 else \
            T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    # IMU mounted rolled +90 deg about x (y up), vehicle level, vehicle x east (ENU yaw 0)
    C_v_imu = rot_rpy(math.radians(90), 0, 0)
    q_enu_imu = q_from_C(C_v_imu)                 # world ENU <- imu when the vehicle is level, x east
    f_imu = C_v_imu.T @ [0, 0, 9.81]
    w_imu = C_v_imu.T @ [0.001, 0.002, 0.003]        # FLU vehicle rates (rad/s)
    b_imu = C_v_imu.T @ [20e-6, 5e-6, -40e-6]     # FLU vehicle field (T)
    cov3 = np.diag([0.01, 0.01, 0.02]).ravel()
    msgs = []
    t0 = 1_700_000_000.0
    for k in range(200):                          # 100 Hz, 2 s
        t = t0 + 0.01 * (k + 1)
        m = T["sensor_msgs/msg/Imu"](header=header(t, "imu_link"),
                                     orientation=Q(x=q_enu_imu[1], y=q_enu_imu[2], z=q_enu_imu[3], w=q_enu_imu[0]),
                                     orientation_covariance=cov3.copy(),
                                     angular_velocity=V3(x=w_imu[0], y=w_imu[1], z=w_imu[2]),
                                     angular_velocity_covariance=np.zeros(9),
                                     linear_acceleration=V3(x=f_imu[0], y=f_imu[1], z=f_imu[2]),
                                     linear_acceleration_covariance=np.zeros(9))
        msgs.append(("/imu/data_raw", "sensor_msgs/msg/Imu", t, m))
        if k % 4 == 0:
            mf = T["sensor_msgs/msg/MagneticField"](header=header(t, "imu_link"),
                                                    magnetic_field=V3(x=b_imu[0], y=b_imu[1], z=b_imu[2]),
                                                    magnetic_field_covariance=np.zeros(9))
            msgs.append(("/imu/mag", "sensor_msgs/msg/MagneticField", t, mf))
    St = T["sensor_msgs/msg/NavSatStatus"]
    for k in range(4):
        t = t0 + 0.5 * k + 0.005
        fix = T["sensor_msgs/msg/NavSatFix"](header=header(t, "gps"),
                                             status=St(status=-1 if k == 2 else 0, service=1),
                                             latitude=63.42, longitude=10.41, altitude=100.0 + k,
                                             position_covariance=np.diag([4.0, 9.0, 16.0]).ravel(),
                                             position_covariance_type=2)
        msgs.append(("/gps/fix", "sensor_msgs/msg/NavSatFix", t, fix))
        tw = T["geometry_msgs/msg/Twist"](linear=V3(x=1.0, y=2.0, z=3.0), angular=V3(x=0.0, y=0.0, z=0.0))
        cov6 = np.zeros(36)
        cov6[[0, 7, 14]] = 0.04
        twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=cov6)
        vel = T["geometry_msgs/msg/TwistWithCovarianceStamped"](header=header(t + 0.002, "gps"), twist=twc)
        msgs.append(("/gps/fix_velocity", "geometry_msgs/msg/TwistWithCovarianceStamped", t + 0.002, vel))
        cmd = T["geometry_msgs/msg/TwistStamped"](header=header(t, "base_link"), twist=tw)
        msgs.append(("/cmd_vel", "geometry_msgs/msg/TwistStamped", t, cmd))
    # the mounting as a static transform base_link -> imu_link
    TS = T["geometry_msgs/msg/TransformStamped"]
    tr = T["geometry_msgs/msg/Transform"](translation=V3(x=0.0, y=0.0, z=0.3),
                                          rotation=Q(x=q_enu_imu[1], y=q_enu_imu[2], z=q_enu_imu[3], w=q_enu_imu[0]))
    tf = T["tf2_msgs/msg/TFMessage"](transforms=[TS(header=header(t0, "base_link"), child_frame_id="imu_link", transform=tr)])
    msgs.append(("/tf_static", "tf2_msgs/msg/TFMessage", t0, tf))
    msgs.sort(key=lambda m: m[2])
    if ros1:
        from rosbags.rosbag1 import Writer
        w = Writer(path)
    else:
        from rosbags.rosbag2 import Writer
        w = Writer(path, version=9)
    with w:
        conns = {}
        for topic, mtype, t, m in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, mtype, typestore=ts)
            data = ts.serialize_ros1(m, mtype) if ros1 else ts.serialize_cdr(m, mtype)
            w.write(conns[topic], int(t * 1e9) + 1000, data)
    return path


@pytest.fixture(scope="module", params=[1, 2], ids=["ros1", "ros2"])
def synthetic(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(f"bag{request.param}")
    path = _write_bag(d / ("s.bag" if request.param == 1 else "s_ros2"), request.param)
    return path, read_rosbag(path)


def test_synthetic_mounting_from_tf_static_and_frames(synthetic):
    path, ds = synthetic
    assert any("found in the bag's tf" in n for n in ds.notes)
    np.testing.assert_allclose(ds.imu.accel_m_s2.mean(axis=0), [0, 0, -9.81], atol=1e-9)
    np.testing.assert_allclose(ds.imu.gyro_rad_s[0], [0.001, -0.002, -0.003], atol=1e-12)   # FLU -> FRD
    np.testing.assert_allclose(ds.mag.field_b_T[0], [20e-6, -5e-6, 40e-6], atol=1e-15)
    # vehicle level, its x axis east: NED roll 0, pitch 0, yaw +90 deg
    np.testing.assert_allclose(np.degrees(ds.orientation.euler_rad()[0]), [0, 0, 90], atol=1e-9)
    np.testing.assert_allclose(ds.orientation.std_rad[0], np.sqrt([0.01, 0.01, 0.02]))
    assert 0.0 <= ds.imu.t_s[0] < 1e-6 and abs(ds.imu.t_s[1] - ds.imu.t_s[0] - 0.01) < 1e-6
    assert abs(ds.start_time_utc.timestamp() - 1_700_000_000.01) < 1e-5


def test_synthetic_gnss_fix_velocity_and_drops(synthetic):
    _, ds = synthetic
    g = ds.gnss
    assert g.t_s.size == 3                                   # the NO_FIX one dropped
    assert any("NO_FIX" in n for n in ds.notes)
    np.testing.assert_allclose(g.std_ned_m[0], [3.0, 2.0, 4.0])   # ENU var (4, 9, 16) -> N, E, D
    np.testing.assert_allclose(g.vel_ned_m_s, np.tile([2.0, 1.0, -3.0], (3, 1)))  # ENU -> NED
    np.testing.assert_allclose(g.std_vel_m_s, 0.2)
    np.testing.assert_allclose(g.height_m, [100.0, 101.0, 103.0])
    assert any("/cmd_vel" in n and "not used" in n for n in ds.notes)   # a command, not GNSS


def test_synthetic_explicit_mounting_overrides_tf(synthetic):
    path, _ = synthetic
    ds = read_rosbag(path, mounting_rpy_deg=(0, 0, 0))
    np.testing.assert_allclose(ds.imu.accel_m_s2.mean(axis=0), [0, -9.81, 0], atol=1e-9)
    assert any("WARNING gravity" in n for n in ds.notes)


def test_load_detects_ros2_folder_and_ros1_file(synthetic):
    path, _ = synthetic
    ds = load(path)
    assert ds.imu.t_s.size == 200
    assert ds.notes[0].startswith("format: rosbag")


def test_not_a_bag(tmp_path):
    p = tmp_path / "x.bag"
    p.write_bytes(b"#ROSBAG V9.9\nnonsense")
    with pytest.raises(DatasetError, match="x.bag"):
        read_rosbag(p)


def test_husky_wheel_odometry_kept_as_peer(husky):
    """/husky_velocity_controller/odom: twist in base_link (REP 105), FLU -> FRD, 1-sigma from
    its covariance (0.001 m^2/s^2 on x and y in this bag), never fused."""
    v = husky.peer.velocity_body_m_s
    assert 3900 <= v.t_s.size <= 3952 and np.all(np.diff(v.t_s) > 0)
    assert 0.5 < np.mean(v.value[:, 0]) < 1.5                     # forward, about 1 m/s
    np.testing.assert_allclose(v.std[:, 0], math.sqrt(0.001))
    assert any("wheel odometry kept as Dataset.peer" in n for n in husky.notes)


def test_odometry_in_another_frame_is_not_compared():
    from insfusion.io.ros_odometry import odometry_peer
    notes = []
    V = np.array([[1.0, 0.2, 0.0, 0.01, 0.01, 0.01]])
    assert odometry_peer(np.zeros(1), V, "/odom", {"wheel_frame"}, "base_link", notes) is None
    assert "not base_link" in notes[0]
    peer = odometry_peer(np.zeros(1), V, "/odom", {"/base_link"}, "base_link", notes)
    np.testing.assert_allclose(peer.velocity_body_m_s.value, [[1.0, -0.2, 0.0]])   # FLU y -> FRD -y
