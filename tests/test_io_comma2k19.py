"""comma2k19 reader on the shared segment and the packaged demo copy; malformed inputs."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import rotation
from terranav.core.exceptions import InputError
from terranav.io import comma2k19 as c2k

SEG = "comma2k19_example_segment"


@pytest.fixture(scope="module")
def seg():
    from conftest import DATA, require_path
    return c2k.load_segment(require_path(DATA / SEG))


def test_streams(seg):
    assert len(seg.imu) == 6256 and len(seg.odometer) == 4974 and len(seg.gnss) == 579 and len(seg.reference) == 1200
    assert seg.imu.kind == "rate"
    # already FRD: gravity reaction on -z
    assert np.allclose(seg.imu.accel.mean(axis=0), [-0.57, -0.13, -9.66], atol=0.05)
    assert seg.report.n_dropped == 0
    assert seg.reports["gnss"].counts["gap"] == 19          # 0.15-0.2 s steps: one fix missing each
    assert any("no accuracy column" in n for n in seg.reports["gnss"].notes)
    for s in (seg.imu, seg.odometer, seg.gnss, seg.reference):
        assert s.time_base == c2k.TIME_BASE


def test_reference_camera_frame_consistent(seg):
    ref = seg.reference
    v = ref.v_n
    course = np.arctan2(v[:, 1], v[:, 0])
    d = np.degrees(rotation.wrap_angle(ref.rpy[:, 2] - course))
    assert np.median(d) == pytest.approx(-0.89, abs=0.1)     # PROVENANCE: yaw - course median -0.89 deg
    assert np.degrees(np.mean(ref.rpy[:, 1])) == pytest.approx(-3.2, abs=0.5)
    speed = np.hypot(v[:, 0], v[:, 1])
    odo_ref = np.interp(seg.odometer.t, ref.t, speed)
    assert np.mean(seg.odometer.speed) / np.mean(odo_ref) == pytest.approx(0.991, abs=0.005)


def test_gnss_velocity_from_speed_and_bearing(seg):
    g, ref = seg.gnss, seg.reference
    vref = np.column_stack([np.interp(g.t, ref.t, ref.v_n[:, j]) for j in range(3)])
    err = np.linalg.norm(g.vel_n[:, :2] - vref[:, :2], axis=1)
    assert np.median(err) < 0.5
    assert np.allclose(g.std_ned, [c2k.DEFAULT_SIGMA_H, c2k.DEFAULT_SIGMA_H, c2k.DEFAULT_SIGMA_V])
    assert np.all(g.vel_std[:, 2] == c2k.DEFAULT_VEL_SIGMA_V)
    gu, rep = c2k.read_gnss_fix(seg.gnss.source, time="utc")
    assert gu.t[0] > 1.5e9 and "UTC" in gu.time_base


def test_demo_copy_equals_shared(seg):
    d = c2k.load_demo()
    assert np.array_equal(d.imu.accel, seg.imu.accel) and np.array_equal(d.reference.lla, seg.reference.lla)
    assert np.array_equal(d.odometer.speed, seg.odometer.speed) and np.array_equal(d.gnss.lla, seg.gnss.lla)
    base = c2k.demo_files()
    assert base.joinpath("LICENSE").read_text().startswith("MIT License")
    assert "comma.ai" in base.joinpath("LICENSE").read_text()
    assert base.joinpath("PROVENANCE.md").is_file()


def _copy(shared_data, tmp_path, name):
    p = tmp_path / name
    p.write_text((shared_data(SEG) / name).read_text())
    return p


def _edit(p, line_no, fn):
    lines = p.read_text().splitlines()
    lines[line_no - 1] = fn(lines[line_no - 1])
    p.write_text("\n".join(lines) + "\n")


def _set(col):
    return lambda value: (lambda s: ",".join(value if i == col else x for i, x in enumerate(s.split(","))))


READERS = {"imu.csv": c2k.read_imu, "can_speed.csv": c2k.read_can_speed, "gnss_ublox_fix.csv": c2k.read_gnss_fix,
           "ground_truth_pose.csv": c2k.read_ground_truth}


@pytest.mark.parametrize("name, line, edit, field", [
    ("imu.csv", 1, lambda s: s.replace("acc_f_mps2", "acc_f_g"), "acc_f_mps2"),          # wrong units in header
    ("imu.csv", 50, lambda s: s[: len(s) // 2], None),                                  # truncated line
    ("imu.csv", 50, _set(2)("x1.0"), "acc_r_mps2"),                                     # text
    ("imu.csv", 50, _set(4)("nan"), "gyro_f_radps"),                                    # NaN
    ("imu.csv", 50, _set(5)("57.3"), "gyro_r_radps"),                                   # degrees
    ("imu.csv", 50, _set(0)("46408.0"), "t_boot_s"),                                    # time backwards
    ("can_speed.csv", 20, _set(1)("-3.0"), "speed_mps"),
    ("can_speed.csv", 20, lambda s: s + ",1.0", None),                                  # wrong field count
    ("gnss_ublox_fix.csv", 30, _set(6)("400.0"), "bearing_deg"),
    ("gnss_ublox_fix.csv", 30, _set(1)("inf"), "lat_deg"),
    ("ground_truth_pose.csv", 40, _set(13)("37.7300000000"), "lat_deg"),               # derived column disagrees
    ("ground_truth_pose.csv", 40, _set(9)("0.5"), "q_w"),                              # not a unit quaternion
])
def test_malformed(shared_data, tmp_path, name, line, edit, field):
    p = _copy(shared_data, tmp_path, name)
    _edit(p, line, edit)
    with pytest.raises(InputError) as e:
        READERS[name](p)
    err = e.value
    assert err.source == str(p) and err.line == line, str(err)
    if field:
        assert err.field == field, str(err)
    assert str(p) in str(err) and f"line {line}" in str(err)


def test_empty_and_header_only(tmp_path):
    p = tmp_path / "imu.csv"
    p.write_text("")
    with pytest.raises(InputError, match="empty"):
        c2k.read_imu(p)
    p.write_text(",".join(c2k.IMU_COLUMNS) + "\n")
    with pytest.raises(InputError, match="empty"):
        c2k.read_imu(p)


def test_accel_in_g(shared_data, tmp_path):
    p = _copy(shared_data, tmp_path, "imu.csv")
    lines = p.read_text().splitlines()
    out = [lines[0]]
    for s in lines[1:]:
        x = s.split(",")
        x[1:4] = [repr(float(v) / 9.80665) for v in x[1:4]]
        out.append(",".join(x))
    p.write_text("\n".join(out) + "\n")
    with pytest.raises(InputError) as e:
        c2k.read_imu(p)
    assert "in g" in str(e.value) and e.value.field == "acc_d_mps2"
