"""ROS 2 (issue #17 point 4): the Husky ROS 1 bag converted to ROS 2 (sqlite3 and mcap) by
rosbags' own converter reads through the same run configuration to the same streams and the
same solution; a solution exported as a ROS 2 bag (Odometry + NavSatFix) reads back."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from terranav.config import load_config
from terranav.io.ros2bag import FIX_TOPIC, ODOMETRY_TOPIC, UNKNOWN_VARIANCE, write_ros2_bag
from terranav.io.rosbag import read_bag

from test_report import scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
HUSKY = "robot_localization_husky_test1"


def _convert(bag: Path, dst: Path, storage: str, compress: str | None = None) -> Path:
    from rosbags.convert import convert

    convert([bag], dst, dst_storage=storage, dst_version=8, compress=compress, compress_mode="storage",
            default_typestore=None, typestore=None, exclude_topics=(), include_topics=(), exclude_msgtypes=(),
            include_msgtypes=())
    return dst


def _config_on(bag_path, tmp_path, name, extra=""):
    text = (EXAMPLES / "husky_rosbag.toml").read_text()
    text = text.replace("../../shared/data/robot_localization_husky_test1/original/test1.bag", str(bag_path))
    p = tmp_path / f"{name}.toml"
    p.write_text(text + extra)
    return load_config(p)


@pytest.fixture(scope="module")
def husky_ros2(tmp_path_factory):
    from conftest import DATA, require_path

    bag = require_path(DATA / HUSKY) / "original" / "test1.bag"
    d = tmp_path_factory.mktemp("husky_ros2")
    bags = {s: _convert(bag, d / f"test1_{s}", s) for s in ("sqlite3", "mcap")}
    for comp in ("zstd",):                # zstd MCAP chunks (rosbags writes no lz4 ROS 2 bags): bounded inflation
        bags[f"mcap_{comp}"] = _convert(bag, d / f"test1_mcap_{comp}", "mcap", comp)
    return bag, bags


def test_converted_ros2_bag_gives_the_ros1_streams(husky_ros2, tmp_path):
    from terranav.pipeline import load_inputs

    bag, ros2 = husky_ros2
    one = load_inputs(_config_on(bag, tmp_path, "ros1"))
    for storage, folder in ros2.items():
        assert (folder / f"{folder.name}.db3" if storage == "sqlite3" else folder / f"{folder.name}.mcap").is_file()
        if storage.startswith("mcap_"):
            assert (folder / f"{folder.name}.mcap").stat().st_size < 0.3 * (ros2["mcap"] / "test1_mcap.mcap").stat().st_size
        two = load_inputs(_config_on(folder, tmp_path, storage))
        for a, b in ((one.imu, two.imu), (one.gnss, two.gnss), (one.odometer, two.odometer)):
            assert len(a.t) == len(b.t) > 900
            np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(one.imu.gyro, two.imu.gyro)
        np.testing.assert_array_equal(one.imu.accel, two.imu.accel)
        np.testing.assert_array_equal(one.gnss.lla, two.gnss.lla)
        np.testing.assert_array_equal(one.gnss.std_ned, two.gnss.std_ned)
        np.testing.assert_array_equal(one.odometer.speed, two.odometer.speed)


def _solution(out):
    with open(out / "solution.csv") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.slow
def test_converted_ros2_bag_gives_the_ros1_solution_and_exports_it(husky_ros2, tmp_path):
    from terranav.pipeline import run_config

    bag, ros2 = husky_ros2
    run_config(_config_on(bag, tmp_path, "ros1"), tmp_path / "ros1")
    h1, s1 = _solution(tmp_path / "ros1")
    res = run_config(_config_on(ros2["mcap"], tmp_path, "mcap", '\n[output]\nformats = ["csv", "ros2"]\n'),
                     tmp_path / "mcap")
    h2, s2 = _solution(tmp_path / "mcap")
    assert h1 == h2 and s1.shape == s2.shape and len(s1) > 10000
    np.testing.assert_allclose(s2, s1, rtol=0, atol=1e-9)
    back = read_bag(tmp_path / "mcap" / "solution_ros2")      # terranav's own reader on the export
    # stamps in whole ns; UNIX seconds near 1.4e9 resolve 2.4e-7 s in float64
    np.testing.assert_allclose(back.gnss.t, res.solution.t, atol=5e-7, rtol=0)
    assert len(back.gnss.t) == len(res.solution)
    np.testing.assert_allclose(back.gnss.lla, res.solution.lla, atol=1e-12, rtol=0)


def _read_all(folder):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = {}
    with AnyReader([Path(folder)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        for c, t_ns, raw in r.messages():
            out.setdefault(c.topic, []).append((t_ns, r.deserialize(raw, c.msgtype)))
    return counts, out


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_exported_ros2_bag_reads_back(storage, tmp_path):
    _, sols, _, _, _ = scenario()
    sol = dataclasses.replace(sols["fused"], std={**sols["fused"].std, "att": np.full((len(sols["fused"]), 3),
                                                                                      [0.001, 0.002, 0.004])})
    write_ros2_bag(tmp_path / "b", sol, storage=storage)
    counts, msgs = _read_all(tmp_path / "b")
    n = len(sol)
    assert counts == {ODOMETRY_TOPIC: n, FIX_TOPIC: n}
    ns = np.round(sol.t * 1e9).astype(np.int64)
    odo, fix = msgs[ODOMETRY_TOPIC], msgs[FIX_TOPIC]
    assert [t for t, _ in odo] == ns.tolist() == [t for t, _ in fix]
    k = 777
    m = odo[k][1]
    assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == ns[k]
    assert m.header.frame_id == "map" and m.child_frame_id == "base_link"
    sp, sv = sol.std["pos"][k], sol.std["vel"][k]
    cov = m.pose.covariance.reshape(6, 6)
    np.testing.assert_allclose(np.diag(cov), [sp[1] ** 2, sp[0] ** 2, sp[2] ** 2, 0.002 ** 2, 0.001 ** 2, 0.004 ** 2],
                               rtol=1e-12)
    tw = m.twist.covariance.reshape(6, 6)
    # the NED velocity sigmas are equal here (0.05 m/s): the rotated block is 0.05^2 I
    np.testing.assert_allclose(tw[:3, :3], np.eye(3) * sv[0] ** 2, atol=1e-15)
    np.testing.assert_allclose(np.diag(tw)[3:], UNKNOWN_VARIANCE)
    # pose in the ENU map frame of the first epoch; speed along base_link x; yaw: ENU heading
    from terranav.core.earth import lla_to_ned

    ned = lla_to_ned(sol.lla[k], sol.lla[0])
    p = m.pose.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], [ned[1], ned[0], -ned[2]], atol=1e-6)
    v = m.twist.twist.linear
    assert v.x == pytest.approx(np.linalg.norm(sol.v_n[k]), abs=0.05) and abs(v.y) < 0.05
    q = m.pose.pose.orientation
    yaw_enu = np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2))
    assert np.angle(np.exp(1j * (yaw_enu - (np.pi / 2 - sol.rpy[k, 2])))) == pytest.approx(0.0, abs=1e-9)
    f = fix[k][1]
    assert (f.latitude, f.longitude, f.altitude) == pytest.approx(
        (np.degrees(sol.lla[k, 0]), np.degrees(sol.lla[k, 1]), sol.lla[k, 2]), abs=1e-12)
    assert f.position_covariance_type == 2
    np.testing.assert_allclose(f.position_covariance[[0, 4, 8]], [sp[1] ** 2, sp[0] ** 2, sp[2] ** 2], rtol=1e-12)
    # terranav's ROS reader takes the export back: fixes and their sigmas
    back = read_bag(tmp_path / "b")
    np.testing.assert_allclose(back.gnss.lla, sol.lla, atol=1e-12, rtol=0)
    np.testing.assert_allclose(back.gnss.std_ned, sol.std["pos"], rtol=1e-12)
    # a second write replaces the bag whole; nothing is left beside it
    write_ros2_bag(tmp_path / "b", sol.slice(slice(0, 10)), storage=storage)
    assert _read_all(tmp_path / "b")[0] == {ODOMETRY_TOPIC: 10, FIX_TOPIC: 10}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["b"]


def test_mcap_chunk_decompressors_stop_at_the_declared_size():
    import lz4.frame

    from terranav.core.exceptions import InputError
    from terranav.io.rosbag import _bounded_mcap

    try:
        from compression import zstd
    except ImportError:
        from backports import zstd
    a, b = b"x" * 5000, b"y" * 7000
    for comp, pack in (("zstd", zstd.compress), ("lz4", lz4.frame.compress)):
        data = pack(a) + pack(b)                       # two frames in one chunk
        assert _bounded_mcap(comp)(data, 12000) == a + b
        with pytest.raises(InputError, match="inflates beyond its declared 11999 bytes"):
            _bounded_mcap(comp)(data, 11999)
        with pytest.raises(InputError, match="damaged"):
            _bounded_mcap(comp)(data[:-3], 12000)


@pytest.mark.parametrize("suffix,storage", [(".db3", "sqlite3"), (".mcap", "mcap")])
def test_convert_writes_a_solution_file_as_a_ros2_bag(suffix, storage, tmp_path):
    """`terranav convert sol.csv out.db3 / out.mcap` (issue #17 point 4): a ROS 2 bag folder
    `out/` with the storage file inside; rosbags reads back both topics, one message per epoch,
    and the pose and its covariance of the solution as read from the CSV."""
    from typer.testing import CliRunner

    from terranav.cli.main import app
    from terranav.io.ros2bag import odometry_arrays
    from terranav.io.writers import write_solution
    from terranav.cli._trajectories import read_trajectory

    _, sols, _, _, _ = scenario()
    s0 = sols["fused"]                  # the sigma names of a navigator's solution (solution.csv columns)
    sol = dataclasses.replace(s0, std={"pos_ned": s0.std["pos"], "vel_ned": s0.std["vel"],
                                       "att": np.full((len(s0), 3), [0.001, 0.002, 0.004])})
    write_solution(tmp_path / "sol.csv", sol)
    res = CliRunner().invoke(app, ["convert", str(tmp_path / "sol.csv"), str(tmp_path / "out" / f"run{suffix}"),
                                   "--json"])
    assert res.exit_code == 0, res.output
    bag = tmp_path / "out" / "run"
    assert (bag / f"run{suffix}").is_file() and (bag / "metadata.yaml").is_file()
    counts, msgs = _read_all(bag)
    n = len(sol)
    assert counts == {ODOMETRY_TOPIC: n, FIX_TOPIC: n}
    traj = read_trajectory(tmp_path / "sol.csv", "auto")
    arr = odometry_arrays(traj)
    k = 500
    m = msgs[ODOMETRY_TOPIC][k][1]
    p, q = m.pose.pose.position, m.pose.pose.orientation
    assert [p.x, p.y, p.z] == arr["p_map"][k].tolist()
    assert [q.x, q.y, q.z, q.w] == arr["q_xyzw"][k].tolist()
    assert m.pose.covariance.tolist() == arr["pose_cov"][k].tolist()
    assert m.twist.covariance.tolist() == arr["twist_cov"][k].tolist()
    sp = sol.std["pos_ned"][k]                              # and they are the solution's
    np.testing.assert_allclose(np.diag(m.pose.covariance.reshape(6, 6)),
                               [sp[1] ** 2, sp[0] ** 2, sp[2] ** 2, 0.002 ** 2, 0.001 ** 2, 0.004 ** 2], rtol=1e-6)
    assert np.all(np.diag(m.twist.covariance.reshape(6, 6))[:3] > 0)
    f = msgs[FIX_TOPIC][k][1]
    assert (f.latitude, f.longitude) == pytest.approx(tuple(np.degrees(sol.lla[k, :2])), abs=1e-9)
    with open(bag / "metadata.yaml") as fh:
        assert f"storage_identifier: {storage}" in fh.read()
