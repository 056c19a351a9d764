"""ROS bag reader: the Husky ROS1 bag against its CSV conversion; ROS2 bags written here with
rosbags (Imu, NavSatFix, Odometry, TwistStamped) for ROS2, glitches and malformed input."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import rotation
from terranav.core.exceptions import InputError
from terranav.io.rosbag import read_bag

HUSKY = "robot_localization_husky_test1"


@pytest.fixture(scope="module")
def husky():
    from conftest import DATA, require_path
    d = require_path(DATA / HUSKY)
    return d, read_bag(d / "original" / "test1.bag")


def _csv(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def test_husky_topics_and_counts(husky):
    d, b = husky
    assert b.topics == {"imu": "/imu/data", "gnss": "/fix", "odometer": "/husky_velocity_controller/odom"}
    assert b.frames["imu"] == "imu_link" and b.frames["odometer"] == "base_link"
    assert (len(b.imu), len(b.gnss), len(b.odometer), len(b.odom_pose)) == (11865, 989, 3952, 3952)
    assert b.reports["imu"].clean and b.reports["gnss"].clean
    assert b.reports["odometer"].counts == {"gap": 2}
    assert {t for t, _, _ in b.available} == {"/imu/data", "/fix", "/husky_velocity_controller/odom"}
    assert "UNIX" in b.imu.time_base


def test_husky_equals_csv_conversion(husky):
    d, b = husky
    imu = _csv(d / "imu.csv")
    assert np.allclose(b.imu.t, imu["t_header_s"], rtol=0, atol=2e-6)
    assert np.allclose(b.imu.gyro, np.column_stack([imu["w_x_radps"], imu["w_y_radps"], imu["w_z_radps"]]), atol=1e-9)
    assert np.allclose(b.imu.accel, np.column_stack([imu["a_x_mps2"], imu["a_y_mps2"], imu["a_z_mps2"]]), atol=1e-9)
    assert np.allclose(b.imu_orientation, np.column_stack([imu["q_w"], imu["q_x"], imu["q_y"], imu["q_z"]]), atol=1e-9)
    fix = _csv(d / "gps_fix.csv")
    assert np.allclose(np.degrees(b.gnss.lla[:, 0]), fix["lat_deg"], atol=1e-9)
    assert np.allclose(np.degrees(b.gnss.lla[:, 1]), fix["lon_deg"], atol=1e-9)
    assert np.allclose(b.gnss.lla[:, 2], fix["alt_m"], atol=1e-4)
    assert np.allclose(b.gnss.std_ned, np.sqrt(np.column_stack([fix["cov_n_m2"], fix["cov_e_m2"], fix["cov_u_m2"]])))
    od = _csv(d / "wheel_odom.csv")
    assert np.allclose(b.odometer.speed, od["vx_mps"], atol=1e-9)
    assert np.allclose(b.odometer.std, np.sqrt(od["twist_cov_x"]))
    assert np.allclose(b.odom_pose.x, od["x_m"], atol=1e-9) and np.allclose(b.odom_pose.y, od["y_m"], atol=1e-9)
    yaw = 2 * np.arctan2(od["q_z"], od["q_w"])                # the pose is planar (q_x = q_y = 0)
    assert np.allclose(rotation.wrap_angle(b.odom_pose.yaw - yaw), 0.0, atol=1e-9)
    # recording time instead of header stamps
    bt = read_bag(d / "original" / "test1.bag", time="bag", streams=("imu",))
    assert np.allclose(bt.imu.t, imu["t_bag_s"], rtol=0, atol=2e-6)


def test_husky_imu_frame_raw_unless_declared(husky):
    d, b = husky
    still = b.imu.t < b.imu.t[0] + 10.0           # standstill at the start (PROVENANCE)
    assert b.imu.accel[still].mean(axis=0)[1] == pytest.approx(9.79, abs=0.1)       # raw: gravity on +y
    assert any("no rotation applied" in n for n in b.reports["imu"].notes)
    m = read_bag(d / "original" / "test1.bag", streams=("imu",), imu_axes="flu", imu_mount_rpy_deg=[90, 0, -90])
    f = m.imu.accel[still].mean(axis=0)
    assert f[2] == pytest.approx(-9.79, abs=0.1) and np.hypot(f[0], f[1]) < 0.6    # FRD: z down
    # yaw rate about the vertical agrees with the wheel odometry (FRD z down: sign flips)
    w_z = np.interp(b.odometer.t, m.imu.t, m.imu.gyro[:, 2])
    od = _csv(d / "wheel_odom.csv")
    assert np.corrcoef(-w_z, od["wz_radps"])[0, 1] > 0.8
    # the same rotation expressed on the raw frame in FRD terms (config inputs.imu.rotation_deg)
    C = rotation.euler_to_dcm(np.radians([-90.0, 0.0, 90.0]))
    assert np.allclose(b.imu.accel @ C.T, m.imu.accel, atol=1e-12)


def test_topic_selection(husky):
    d, _ = husky
    bag = d / "original" / "test1.bag"
    b = read_bag(bag, topics=["/fix"])
    assert b.gnss is not None and b.imu is None and b.odometer is None and b.topics == {"gnss": "/fix"}
    with pytest.raises(InputError) as e:
        read_bag(bag, imu_topic="/imu/raw")
    assert e.value.field == "imu_topic" and "/imu/data" in e.value.message
    with pytest.raises(InputError) as e:
        read_bag(bag, imu_topic="/fix")
    assert e.value.field == "imu_topic" and "NavSatFix" in e.value.message
    with pytest.raises(InputError):
        read_bag(bag, topics=["/nope"])


# --- ROS2 bags written with rosbags ---------------------------------------------------------
T0 = 1_700_000_000_000_000_000


def _writer(path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    return Writer(path, version=8), get_typestore(Stores.ROS2_HUMBLE)


def _header(ts, t_ns, frame):
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    return H(stamp=T(sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9)), frame_id=frame)


def _imu_msg(ts, t_ns, w, f, frame="imu"):
    V = ts.types["geometry_msgs/msg/Vector3"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    cov = np.zeros(9)
    return ts.types["sensor_msgs/msg/Imu"](
        header=_header(ts, t_ns, frame), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8), angular_velocity=V(x=w[0], y=w[1], z=w[2]),
        angular_velocity_covariance=cov, linear_acceleration=V(x=f[0], y=f[1], z=f[2]),
        linear_acceleration_covariance=cov)


def _fix_msg(ts, t_ns, lat, lon, alt, status=0, cov=(4.0, 1.0, 9.0), cov_type=2):
    S = ts.types["sensor_msgs/msg/NavSatStatus"]
    c = np.zeros(9)
    c[0], c[4], c[8] = cov
    return ts.types["sensor_msgs/msg/NavSatFix"](
        header=_header(ts, t_ns, "gps"), status=S(status=status, service=1), latitude=lat, longitude=lon,
        altitude=alt, position_covariance=c, position_covariance_type=cov_type)


def _odom_msg(ts, t_ns, x, y, yaw, vx):
    V = ts.types["geometry_msgs/msg/Vector3"]
    P = ts.types["geometry_msgs/msg/Point"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    pose = ts.types["geometry_msgs/msg/Pose"](position=P(x=x, y=y, z=0.0),
                                               orientation=Q(x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)))
    tw = ts.types["geometry_msgs/msg/Twist"](linear=V(x=vx, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.1))
    cov = np.zeros(36)
    cov[0] = 0.0025
    return ts.types["nav_msgs/msg/Odometry"](
        header=_header(ts, t_ns, "odom"), child_frame_id="base_link",
        pose=ts.types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=ts.types["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=cov))


def _twist_msg(ts, t_ns, vx):
    V = ts.types["geometry_msgs/msg/Vector3"]
    tw = ts.types["geometry_msgs/msg/Twist"](linear=V(x=vx, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0))
    return ts.types["geometry_msgs/msg/TwistStamped"](header=_header(ts, t_ns, "base_link"), twist=tw)


def write_ros2_bag(path, *, n_imu=200, imu_stamps=None, fixes=None, extra_imu_topic=False, twist=True, odom=True):
    w, ts = _writer(path)
    rng = np.random.default_rng(0)
    with w:
        ci = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=ts)
        cf = w.add_connection("/gps/fix", "sensor_msgs/msg/NavSatFix", typestore=ts)
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts) if odom else None
        ct = w.add_connection("/cmd_twist", "geometry_msgs/msg/TwistStamped", typestore=ts) if twist else None
        c2 = w.add_connection("/imu2", "sensor_msgs/msg/Imu", typestore=ts) if extra_imu_topic else None
        stamps = imu_stamps if imu_stamps is not None else [T0 + k * 10_000_000 for k in range(n_imu)]
        imu_vals = []
        for k, t in enumerate(stamps):
            wv = (0.01 * np.sin(k / 10), 0.02, -0.03 + 1e-3 * rng.standard_normal())
            fv = (0.1, -0.2, 9.81)
            imu_vals.append(wv + fv)
            m = _imu_msg(ts, t, wv, fv)
            w.write(ci, T0 + k * 10_000_000 + 2_000_000, ts.serialize_cdr(m, "sensor_msgs/msg/Imu"))
            if c2 is not None:
                w.write(c2, T0 + k * 10_000_000 + 3_000_000, ts.serialize_cdr(m, "sensor_msgs/msg/Imu"))
        fixes = fixes if fixes is not None else [dict(lat=48.0 + 1e-6 * k, lon=11.0, alt=500.0 + k) for k in range(5)]
        for k, fx in enumerate(fixes):
            t = T0 + k * 400_000_000
            w.write(cf, t, ts.serialize_cdr(_fix_msg(ts, t, **fx), "sensor_msgs/msg/NavSatFix"))
        for k in range(20):
            t = T0 + k * 100_000_000
            if co is not None:
                w.write(co, t, ts.serialize_cdr(_odom_msg(ts, t, 0.1 * k, 0.05 * k, 0.01 * k, 1.0 + 0.01 * k),
                                                "nav_msgs/msg/Odometry"))
            if ct is not None:
                w.write(ct, t, ts.serialize_cdr(_twist_msg(ts, t, -0.5), "geometry_msgs/msg/TwistStamped"))
    return np.array(imu_vals)


def test_ros2_bag_round_trip(tmp_path):
    vals = write_ros2_bag(tmp_path / "bag")
    b = read_bag(tmp_path / "bag")
    assert b.topics == {"imu": "/imu", "gnss": "/gps/fix", "odometer": "/odom"}
    assert len(b.imu) == 200 and np.allclose(b.imu.gyro, vals[:, :3]) and np.allclose(b.imu.accel, vals[:, 3:])
    assert np.allclose(b.imu.t - T0 * 1e-9, np.arange(200) * 0.01, atol=1e-6)
    assert b.imu_orientation is None
    assert np.allclose(np.degrees(b.gnss.lla[:, 0]), 48.0 + 1e-6 * np.arange(5))
    assert np.allclose(b.gnss.std_ned, [1.0, 2.0, 3.0])          # ENU (4, 1, 9) -> N 1, E 2, D 3
    assert np.allclose(b.odometer.speed, 1.0 + 0.01 * np.arange(20)) and np.allclose(b.odometer.std, 0.05)
    assert np.allclose(b.odom_pose.yaw, 0.01 * np.arange(20)) and np.allclose(b.odom_pose.x, 0.1 * np.arange(20))
    tw = read_bag(tmp_path / "bag", twist_topic="/cmd_twist", streams=("odometer",))
    assert np.allclose(tw.odometer.speed, -0.5) and tw.odometer.std is None and tw.odom_pose is None
    # the bag recording time (2 ms after the stamps)
    bt = read_bag(tmp_path / "bag", time="bag", streams=("imu",))
    assert np.allclose(bt.imu.t - b.imu.t, 0.002, atol=1e-6)


def test_ros2_twist_only_and_ambiguous_topics(tmp_path):
    write_ros2_bag(tmp_path / "a", odom=False)
    b = read_bag(tmp_path / "a", streams=("odometer",))
    assert b.topics == {"odometer": "/cmd_twist"}
    write_ros2_bag(tmp_path / "b", extra_imu_topic=True)
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "b")
    assert e.value.field == "imu_topic" and "/imu2" in e.value.message
    assert len(read_bag(tmp_path / "b", imu_topic="/imu2").imu) == 200


def test_ros2_fix_problems_counted(tmp_path):
    fixes = [dict(lat=48.0, lon=11.0, alt=500.0), dict(lat=48.0, lon=11.0, alt=500.0, status=-1),
             dict(lat=48.0, lon=11.0, alt=float("nan")), dict(lat=48.00001, lon=11.0, alt=501.0, cov_type=0),
             dict(lat=48.00002, lon=11.0, alt=502.0)]
    write_ros2_bag(tmp_path / "bag", fixes=fixes)
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "bag", streams=("gnss",))
    assert e.value.line == 4 and e.value.field == "position_covariance_type"
    b = read_bag(tmp_path / "bag", streams=("gnss",), gnss_std_ned=[3.0, 3.0, 6.0])
    r = b.reports["gnss"]
    assert len(b.gnss) == 3 and r.counts["no_fix"] == 1 and r.counts["nan_fix"] == 1
    assert any("message 2" in s for s in r.issues) and any("message 3" in s and "altitude" in s for s in r.issues)
    assert np.allclose(b.gnss.std_ned[1], [3.0, 3.0, 6.0])
    fixes[0] = dict(lat=95.0, lon=11.0, alt=500.0)
    write_ros2_bag(tmp_path / "bad", fixes=fixes)
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "bad", streams=("gnss",))
    assert e.value.line == 1 and e.value.field == "latitude" and "/gps/fix" in e.value.source


def test_ros2_stamp_glitches(tmp_path):
    st = [T0 + k * 10_000_000 for k in range(100)]
    st[40] = st[38]                                   # one stamp out of sequence
    write_ros2_bag(tmp_path / "bag", imu_stamps=st)
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "bag", streams=("imu",))
    assert e.value.line == 41 and e.value.field == "header.stamp" and e.value.source.endswith(":/imu")
    b = read_bag(tmp_path / "bag", streams=("imu",), on_time_error="drop")
    assert len(b.imu) == 99 and b.reports["imu"].counts["out_of_sequence_dropped"] == 1
    assert any("message 41" in s for s in b.reports["imu"].issues)
    st = [T0 + k * 10_000_000 for k in range(100)]
    st = st[:50] + [s - 200_000_000 for s in st[50:]]  # the clock jumps back
    write_ros2_bag(tmp_path / "jump", imu_stamps=st)
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "jump", streams=("imu",), on_time_error="drop")
    assert e.value.line == 51 and "cannot be repaired" in e.value.message
    st = [T0 + k * 10_000_000 for k in range(100)]
    del st[60:70]                                     # a gap is reported
    write_ros2_bag(tmp_path / "gap", imu_stamps=st)
    b = read_bag(tmp_path / "gap", streams=("imu",))
    assert b.reports["imu"].counts["gap"] == 1 and any("message 61" in s for s in b.reports["imu"].issues)


def test_not_a_bag(tmp_path):
    with pytest.raises(InputError):
        read_bag(tmp_path / "missing.bag")
    p = tmp_path / "x.bag"
    p.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 20)
    with pytest.raises(InputError) as e:
        read_bag(p)
    assert "bag" in e.value.message
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError):
        read_bag(tmp_path / "empty")
    with pytest.raises(InputError) as e:
        read_bag(p, time="wall")
    assert e.value.field == "time"


# ----------------------------------------------------------------------------- IMU mounting from /tf_static
def _tf_msg(ts, t_ns, parent, child, xyz, rpy_deg):
    V = ts.types["geometry_msgs/msg/Vector3"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    q = rotation.euler_to_quat(np.radians(np.asarray(rpy_deg, float)))    # w, x, y, z
    tr = ts.types["geometry_msgs/msg/TransformStamped"](
        header=_header(ts, t_ns, parent), child_frame_id=child,
        transform=ts.types["geometry_msgs/msg/Transform"](translation=V(x=xyz[0], y=xyz[1], z=xyz[2]),
                                                         rotation=Q(w=q[0], x=q[1], y=q[2], z=q[3])))
    return ts.types["tf2_msgs/msg/TFMessage"](transforms=[tr])


def write_tf_bag(path, chain):
    """A ROS2 bag with 100 IMU messages in frame ``imu_link`` (specific force 9.8 m/s^2 on the
    IMU's +y, as the Husky's side mount reads) and /tf_static holding ``chain``: (parent, child,
    xyz, rpy_deg) transforms."""
    w, ts = _writer(path)
    with w:
        ci = w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
        ct = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        for parent, child, xyz, rpy in chain:
            w.write(ct, T0, ts.serialize_cdr(_tf_msg(ts, T0, parent, child, xyz, rpy), "tf2_msgs/msg/TFMessage"))
        for k in range(100):
            t = T0 + k * 10_000_000
            m = _imu_msg(ts, t, (0.01, 0.2, -0.03), (0.1, 9.8, 0.2), frame="imu_link")
            w.write(ci, t, ts.serialize_cdr(m, "sensor_msgs/msg/Imu"))


def test_imu_mounting_from_tf_static_matches_the_husky_launch_file(tmp_path):
    """The robot_localization launch file's static transform base_link -> imu_link (x 0, y -0.3,
    z 0.52, yaw -90, pitch 0, roll +90 deg; the Husky bag itself has no /tf or /tf_static) in
    /tf_static, here through an intermediate frame: the reader composes the chain and the run
    uses it when inputs.imu.rotation_deg is absent; the rotation equals the examples'
    rotation_deg = [-90, 0, 90] (and the IMU then reads gravity as -9.8 on the body's z down)."""
    from terranav.pipeline import imu_rotation_from_tf, rotate_imu

    bag = tmp_path / "tf_bag"
    # base_link -> mount (a plate 0.5 m up) -> imu_link (the rest of the launch file's transform)
    write_tf_bag(bag, [("base_link", "mount", (0.0, 0.0, 0.5), (0.0, 0.0, 0.0)),
                       ("mount", "imu_link", (0.0, -0.3, 0.02), (90.0, 0.0, -90.0))])
    res = read_bag(bag)
    assert res.imu_tf is not None and "base_link -> mount -> imu_link" in res.imu_tf[2]
    assert np.allclose(res.imu_tf[1], [0.0, -0.3, 0.52], atol=1e-9)
    rot = imu_rotation_from_tf(res.imu_tf)
    C_tf = rotation.euler_to_dcm(np.radians(rot))
    C_ex = rotation.euler_to_dcm(np.radians([-90.0, 0.0, 90.0]))
    assert np.allclose(C_tf, C_ex, atol=1e-9)
    body = rotate_imu(res.imu, rot)
    assert np.allclose(body.accel[0], C_ex @ np.array([0.1, 9.8, 0.2]), atol=1e-9)
    assert body.accel[0, 2] == pytest.approx(-9.8)       # the IMU's +y is the body's up
    # no chain to base_link: no mounting
    bag2 = tmp_path / "tf_bag2"
    write_tf_bag(bag2, [("odom", "imu_link", (0.0, 0.0, 0.0), (0.0, 0.0, 10.0))])
    assert read_bag(bag2).imu_tf is None


def test_husky_bag_has_no_transforms(husky):
    """The Husky bag carries only /imu/data, /husky_velocity_controller/odom and /fix (no /tf,
    no /tf_static): its mounting comes from the launch file, as inputs.imu.rotation_deg."""
    _, res = husky
    assert {t for t, _, _ in res.available} == {"/imu/data", "/husky_velocity_controller/odom", "/fix"}
    assert res.imu_tf is None


def test_run_takes_the_imu_mounting_from_tf_static(tmp_path):
    """terranav run with a rosbag IMU and no inputs.imu.rotation_deg: the bag's base_link ->
    imu_link transform rotates the IMU (noted in the inputs); with rotation_deg given, that is
    used and its angle to the bag's transform is noted."""
    from terranav.config import load_config
    from terranav.pipeline import load_inputs

    bag = tmp_path / "tf_bag"
    write_tf_bag(bag, [("base_link", "imu_link", (0.0, -0.3, 0.52), (90.0, 0.0, -90.0))])
    for rot, expect in ((None, "rotation_deg = [-90.00, 0.00, 90.00]"), ("[-90.0, 0.0, 80.0]", "10.00 deg from")):
        toml = (f'[run]\nname = "tf"\nmode = "ins"\ninit = "given"\ninit_lat_deg = 42.0\ninit_lon_deg = -71.0\n'
                f'init_heading_deg = 0.0\n\n[inputs.imu]\nformat = "rosbag"\npath = "{bag}"\ntopic = "/imu/data"\n'
                + (f"rotation_deg = {rot}\n" if rot else "") + '\n[imu]\npreset = "mems"\n')
        (tmp_path / "tf.toml").write_text(toml)
        inp = load_inputs(load_config(tmp_path / "tf.toml"))
        assert any(expect in n for n in inp.notes), inp.notes
        if rot is None:
            assert inp.imu.accel[0, 2] == pytest.approx(-9.8)


def test_a_broken_transform_is_refused_with_its_topic(tmp_path):
    """A /tf_static transform whose quaternion is not unit: one InputError naming the topic."""
    bag = tmp_path / "tf_bad"
    w, ts = _writer(bag)
    with w:
        ci = w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
        ct = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        m = _tf_msg(ts, T0, "base_link", "imu_link", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        m.transforms[0].transform.rotation.w = 0.0
        w.write(ct, T0, ts.serialize_cdr(m, "tf2_msgs/msg/TFMessage"))
        for k in range(10):
            t = T0 + k * 10_000_000
            w.write(ci, t, ts.serialize_cdr(_imu_msg(ts, t, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8), frame="imu_link"),
                                            "sensor_msgs/msg/Imu"))
    with pytest.raises(InputError, match="tf_static.*quaternion is not unit|quaternion is not unit"):
        read_bag(bag)
