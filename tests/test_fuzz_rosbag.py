"""Fuzzing of the ROS bag reader (issue #7): ROS2 bags (sqlite3 and mcap) are written here
with rosbags, then (a) their storage file is damaged byte-wise (bit flips, truncation) and
(b) message fields are mutated before writing (NaN/inf values, other frame ids, zero,
duplicate and backward stamps, no-fix status, unknown or bad covariances, zero
quaternions). Every bag must load into valid streams -- with every dropped message counted
in the report -- or raise InputError naming the bag (and topic/message where one is at
fault)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from terranav.core.exceptions import ConfigError, InputError
from terranav.io.rosbag import read_bag
from test_io_rosbag import T0, _fix_msg, _imu_msg, _odom_msg

FUZZ = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
N_IMU, N_FIX, N_ODOM = 20, 6, 10
DROP_KINDS = ("duplicate_dropped", "out_of_sequence_dropped", "no_fix", "nan_fix")


def _write_bag(path, storage="sqlite3", muts=()):
    """A small bag; ``muts`` is a list of (stream, index, what, value) applied to the
    message arguments before serialisation."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    args = {"imu": [dict(t_ns=T0 + k * 10_000_000, w=[0.01 * k, 0.02, -0.03], f=[0.1, -0.2, 9.81], frame="imu")
                    for k in range(N_IMU)],
            "gnss": [dict(t_ns=T0 + k * 400_000_000, lat=48.0 + 1e-6 * k, lon=11.0, alt=500.0 + k, status=0,
                          cov=[4.0, 1.0, 9.0], cov_type=2) for k in range(N_FIX)],
            "odom": [dict(t_ns=T0 + k * 100_000_000, x=0.1 * k, y=0.0, yaw=0.01 * k, vx=1.0 + 0.01 * k)
                     for k in range(N_ODOM)]}
    for stream, i, what, value in muts:
        a = args[stream][i % len(args[stream])]
        if what in ("w", "f", "cov"):
            a[what] = list(a[what])
            a[what][int(abs(value[0])) % 3] = value[1]
        elif what == "t_ns_from":
            a["t_ns"] = args[stream][value % len(args[stream])]["t_ns"]
        elif what == "t_ns_shift":
            a["t_ns"] = a["t_ns"] + value
        else:
            a[what] = value
    w = Writer(path, version=8, storage_plugin=plugin)
    with w:
        ci = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=ts)
        cf = w.add_connection("/gps/fix", "sensor_msgs/msg/NavSatFix", typestore=ts)
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for k, a in enumerate(args["imu"]):
            a = dict(a)
            t = a.pop("t_ns")
            w.write(ci, T0 + k * 10_000_000 + 2_000_000, ts.serialize_cdr(_imu_msg(ts, t, **a), "sensor_msgs/msg/Imu"))
        for k, a in enumerate(args["gnss"]):
            a = dict(a)
            t = a.pop("t_ns")
            w.write(cf, T0 + k * 400_000_000, ts.serialize_cdr(_fix_msg(ts, t, **a), "sensor_msgs/msg/NavSatFix"))
        for k, a in enumerate(args["odom"]):
            a = dict(a)
            t = a.pop("t_ns")
            frame = a.pop("frame", None)
            q0 = a.pop("q_zero", False)
            m = _odom_msg(ts, t, **a)
            if frame is not None:
                m.child_frame_id = frame
            if q0:
                o = m.pose.pose.orientation
                o.x = o.y = o.z = o.w = 0.0
            w.write(co, T0 + k * 100_000_000, ts.serialize_cdr(m, "nav_msgs/msg/Odometry"))
    return args


def _storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))


def _read(bag, root, **kw):
    try:
        b = read_bag(bag, **kw)
    except (InputError, ConfigError) as e:
        assert isinstance(e, InputError) and e.message, e
        assert e.source and e.source.startswith(str(root)), e
        if ":/" in e.source and e.field not in ("topic",):
            assert e.line is not None and e.line >= 1, e
        event(f"InputError {e.field}")
        return None
    event("loaded" + (" with drops" if b.report.n_dropped else ""))
    _check(b)
    return b


def _check(b):
    for name, rep in b.reports.items():
        s = getattr(b, name)
        assert rep.n_returned == len(s) and rep.n_read >= len(s)
        # nothing silently dropped: every missing message is counted under a drop kind
        assert rep.n_read - rep.n_returned == sum(rep.counts[k] for k in DROP_KINDS), (name, rep.counts)
        assert np.all(np.isfinite(s.t)) and np.all(np.diff(s.t) > 0)
    if b.imu is not None:
        assert b.imu.gyro.shape == b.imu.accel.shape == (len(b.imu), 3)
        assert np.all(np.isfinite(b.imu.gyro)) and np.all(np.isfinite(b.imu.accel))
        assert "," not in b.frames["imu"]
    if b.gnss is not None:
        assert np.all(np.isfinite(b.gnss.lla)) and np.all(b.gnss.std_ned > 0)
        assert np.all(np.abs(b.gnss.lla[:, :2]) <= np.pi)
    if b.odometer is not None:
        assert np.all(np.isfinite(b.odometer.speed))
        assert np.all(np.isfinite(b.odom_pose.yaw)) and np.allclose(np.linalg.norm(b.odom_pose.q_xyzw, axis=1), 1)


@pytest.fixture(scope="module")
def clean_bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for storage in ("sqlite3", "mcap"):
        _write_bag(root / storage, storage)
        out[storage] = root / storage
    return out


@FUZZ
@given(st.sampled_from(["sqlite3", "mcap"]), st.booleans(),
       st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=8),
       st.sampled_from(["raise", "drop"]))
def test_bag_storage_damaged(clean_bags, storage, truncate, flips, on_time_error):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        bag = root / "bag"
        shutil.copytree(clean_bags[storage], bag)
        f = _storage_file(bag)
        b = bytearray(f.read_bytes())
        if truncate:
            b = b[:int(flips[0][0] * len(b))]
        else:
            for pos, x in flips:
                b[int(pos * len(b))] ^= x
        f.write_bytes(bytes(b))
        _read(bag, root, on_time_error=on_time_error, gnss_std_ned=[2.0, 2.0, 4.0])


VALUES = st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e300, 0.0, -1.0, 1e6, 95.0, 400.0, -2000.0])


@st.composite
def field_mutations(draw):
    muts = []
    for _ in range(draw(st.integers(1, 3))):
        stream = draw(st.sampled_from(["imu", "gnss", "odom"]))
        i = draw(st.integers(0, 30))
        if stream == "imu":
            what = draw(st.sampled_from(["w", "f", "frame", "t_ns", "t_ns_from", "t_ns_shift"]))
        elif stream == "gnss":
            what = draw(st.sampled_from(["lat", "lon", "alt", "status", "cov", "cov_type", "t_ns", "t_ns_from"]))
        else:
            what = draw(st.sampled_from(["vx", "x", "yaw", "frame", "q_zero", "t_ns", "t_ns_from", "t_ns_shift"]))
        if what in ("w", "f", "cov"):
            value = (draw(st.integers(0, 2)), draw(VALUES))
        elif what == "frame":
            value = draw(st.sampled_from(["", "base_link", "imu_link", "map"]))
        elif what == "t_ns":
            value = draw(st.sampled_from([0, 1, T0]))
        elif what in ("t_ns_from",):
            value = draw(st.integers(0, 30))
        elif what == "t_ns_shift":
            value = draw(st.sampled_from([-25_000_000, -5_000_000, 1, 3_000_000, 10**9]))
        elif what == "status":
            value = draw(st.sampled_from([-1, 0, 2]))
        elif what == "cov_type":
            value = draw(st.sampled_from([0, 1, 3]))
        elif what == "q_zero":
            value = True
        else:
            value = draw(VALUES)
        muts.append((stream, i, what, value))
    return muts


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")   # sin(inf) in the test's writer
@FUZZ
@given(field_mutations(), st.sampled_from(["sqlite3", "mcap"]), st.sampled_from(["raise", "drop"]),
       st.sampled_from(["header", "bag"]), st.booleans())
def test_bag_message_fields_mutated(muts, storage, on_time_error, time, std_given):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        _write_bag(root / "bag", storage, muts)
        _read(root / "bag", root, on_time_error=on_time_error, time=time,
              gnss_std_ned=[2.0, 2.0, 4.0] if std_given else None)


def test_clean_bags_read(clean_bags):
    for storage, bag in clean_bags.items():
        b = read_bag(bag)
        assert (len(b.imu), len(b.gnss), len(b.odometer)) == (N_IMU, N_FIX, N_ODOM), storage
        _check(b)


# --- regressions of bugs the fuzzing found --------------------------------------------------
def test_damaged_sqlite_pages_are_input_error(clean_bags, tmp_path):
    """A damaged db3 page surfaced as apsw.CorruptError while the messages were iterated."""
    bag = tmp_path / "bag"
    shutil.copytree(clean_bags["sqlite3"], bag)
    f = _storage_file(bag)
    b = bytearray(f.read_bytes())
    page = 4096
    for off in range(2 * page, len(b), page):       # break the b-tree page headers of the data pages
        b[off:off + 8] = b"\xff" * 8
    f.write_bytes(bytes(b))
    with pytest.raises(InputError) as e:
        read_bag(bag)
    assert e.value.source.startswith(str(bag))


def test_mixed_frames_and_zero_quaternion_raise(tmp_path):
    """IMU/odometry messages of one topic in different frames were concatenated silently
    (the vectors are then in mixed frames); a zero pose quaternion gave NaN yaw."""
    _write_bag(tmp_path / "a", muts=[("imu", 7, "frame", "base_link")])
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "a", streams=("imu",))
    assert (e.value.line, e.value.field) == (8, "header.frame_id") and e.value.source.endswith(":/imu")
    _write_bag(tmp_path / "b", muts=[("odom", 4, "frame", "wheel")])
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "b", streams=("odometer",))
    assert (e.value.line, e.value.field) == (5, "child_frame_id")
    _write_bag(tmp_path / "c", muts=[("odom", 3, "q_zero", True)])
    with pytest.raises(InputError) as e:
        read_bag(tmp_path / "c", streams=("odometer",))
    assert (e.value.line, e.value.field) == (4, "pose.orientation")
