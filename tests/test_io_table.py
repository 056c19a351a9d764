"""Mapped CSV/Parquet reader: every shared dataset loads from the documented mappings and agrees
with the dedicated readers; units, frames, Parquet, malformed input, spec validation."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from terranav.core import earth, rotation
from terranav.core.exceptions import ConfigError, InputError
from terranav.io import comma2k19, cpet, kfgins, kitti
from terranav.io.table import TableSpec, read_mapped
from terranav.core.types import GnssData, ImuData, OdometerData, Trajectory

DOCS = Path(__file__).resolve().parents[1] / "docs" / "formats.md"
TYPES = {"imu": ImuData, "gnss": GnssData, "odometer": OdometerData, "reference": Trajectory}

KITTI_IMU = {"kind": "imu", "axes": "flu", "columns": {
    "t": "t_s", "gyro_x": "wx_radps", "gyro_y": "wy_radps", "gyro_z": "wz_radps", "accel_x": "ax_mps2",
    "accel_y": "ay_mps2", "accel_z": "az_mps2"}}
KITTI_REF = {"kind": "reference", "attitude_frame": "enu_flu", "columns": {
    "t": "t_s", "lat": "lat_deg", "lon": "lon_deg", "h": "alt_m", "vel_n": "vn_mps", "vel_e": "ve_mps",
    "vel_u": "vu_mps", "roll": "roll_rad", "pitch": "pitch_rad", "yaw": "yaw_rad"},
    "units": {"lat": "deg", "lon": "deg", "roll": "rad", "pitch": "rad", "yaw": "rad"}}
COMMA_IMU = {"kind": "imu", "columns": {
    "t": "t_boot_s", "gyro_x": "gyro_f_radps", "gyro_y": "gyro_r_radps", "gyro_z": "gyro_d_radps",
    "accel_x": "acc_f_mps2", "accel_y": "acc_r_mps2", "accel_z": "acc_d_mps2"}}


def spec(d, **kw) -> TableSpec:
    d = {**d, **kw}
    return TableSpec.from_dict(d)


def documented_mappings():
    """(block title, stream, path, table dict) of every ```toml block of docs/formats.md."""
    out = []
    for block in re.findall(r"```toml\n(.*?)```", DOCS.read_text(), flags=re.S):
        title = block.splitlines()[0]
        assert title.startswith("# mapping:"), title
        cfg = tomllib.loads(block)
        for stream, inp in cfg["inputs"].items():
            assert inp["format"] == "table"
            out.append((title, stream, inp["path"], inp["table"]))
    return out


MAPPINGS = documented_mappings()


@pytest.mark.parametrize("title, stream, path, table", MAPPINGS,
                         ids=[f"{m[2]}:{m[1]}" for m in MAPPINGS])
def test_documented_mappings_load(shared_data, title, stream, path, table):
    p = shared_data(path.split("/")[0]).parent / path
    s = TableSpec.from_dict(table, where=f"inputs.{stream}.table")
    data, rep = read_mapped(p, s)
    assert isinstance(data, TYPES[s.kind])
    assert len(data) == rep.n_returned > 0
    assert rep.n_returned == rep.n_read - rep.counts.get("out_of_sequence_dropped", 0)
    assert any("time base" in n for n in rep.notes)


def test_every_shared_table_is_mapped(shared_data):
    """The goal of issue #4: each converted dataset in shared/data loads from a config file."""
    root = shared_data("comma2k19_example_segment").parent
    mapped = {m[2] for m in MAPPINGS}
    same_as_documented = {"cpet_planetary_rover_run3/derived_navego/" + f for f in
                          ("gnss_planetary_r.csv", "gnss_sparse_planetary.csv", "gnss_planetary_sparse_r.csv")}
    not_streams = {"comma2k19_example_segment/" + f for f in
                   ("gnss_ublox_raw.csv", "gnss_qcom_raw.csv", "magnetometer.csv", "can_steering.csv")}
    csvs = {p.relative_to(root).as_posix() for p in root.rglob("*.csv") if "original" not in p.parts}
    missing = csvs - mapped - same_as_documented - not_streams
    assert not missing, f"no documented mapping for {sorted(missing)}"
    gnss = next(m[3] for m in MAPPINGS if m[2].endswith("derived_navego/gnss_planetary.csv"))
    for f in same_as_documented:
        g, rep = read_mapped(root / f, TableSpec.from_dict(gnss))
        assert len(g) > 5000


# --- agreement with the dedicated readers ------------------------------------------------
@pytest.mark.parametrize("drive", ["kitti_raw_2011_09_26_drive_0001_extract",
                                   "kitti_raw_2011_10_03_drive_0042_extract"])
def test_kitti_csv_equals_oxts_reader(shared_data, drive):
    d = shared_data(drive)
    k = kitti.read_oxts(d)
    imu, rep = read_mapped(d / "oxts.csv", spec(KITTI_IMU, on_time_error="drop"))
    ref, _ = read_mapped(d / "oxts.csv", spec(KITTI_REF, on_time_error="drop"))
    assert len(imu) == len(k.imu)
    assert np.array_equal(imu.gyro, k.imu.gyro) and np.array_equal(imu.accel, k.imu.accel)
    assert np.allclose(imu.t - imu.t[0], k.imu.t - k.imu.t[0], atol=2e-6)
    assert np.allclose(ref.lla, k.reference.lla, rtol=0, atol=1e-12)
    assert np.allclose(ref.v_n, k.reference.v_n, atol=1e-12)
    assert np.allclose(rotation.wrap_angle(ref.rpy - k.reference.rpy), 0.0, atol=1e-12)
    frames = ref.extra["line"].astype(int) - 2          # header is line 1, frame 0 is line 2
    assert np.array_equal(frames, k.frames)
    if drive.endswith("0042_extract"):
        assert rep.counts["out_of_sequence_dropped"] == 1 and 9991 not in frames
        assert any("line 9993" in s for s in rep.issues)
        with pytest.raises(InputError) as e:
            read_mapped(d / "oxts.csv", spec(KITTI_IMU))
        assert e.value.line == 9994 and e.value.field == "t_s" and "backwards" in e.value.message


def test_comma2k19_ecef_quaternion_equals_derived_columns(shared_data):
    d = shared_data("comma2k19_example_segment")
    ecef = next(m[3] for m in MAPPINGS if m[2].endswith("ground_truth_pose.csv") and "ecef_x" in m[3]["columns"])
    eul = next(m[3] for m in MAPPINGS if m[2].endswith("ground_truth_pose.csv") and "roll" in m[3]["columns"])
    a, _ = read_mapped(d / "ground_truth_pose.csv", TableSpec.from_dict(ecef))
    b, _ = read_mapped(d / "ground_truth_pose.csv", TableSpec.from_dict(eul))
    from terranav.core import earth
    ne = earth.lla_to_local_ne(a.lla, b.lla[0]) - earth.lla_to_local_ne(b.lla, b.lla[0])
    assert np.max(np.abs(ne[:, :2])) < 2e-4 and np.max(np.abs(ne[:, 2])) < 3e-4   # CSV rounding (ECEF to 0.1 mm)
    assert np.max(np.abs(a.v_n - b.v_n)) < 1e-5
    assert np.degrees(np.max(np.abs(rotation.wrap_angle(a.rpy - b.rpy)))) < 1e-5
    # GPS week + seconds of week, and the dedicated reader
    tow = np.genfromtxt(d / "ground_truth_pose.csv", delimiter=",", names=True)
    assert np.allclose(b.t, tow["gps_week"] * 604800.0 + tow["gps_tow_s"], rtol=0, atol=1e-6)
    c, _ = comma2k19.read_ground_truth(d / "ground_truth_pose.csv")
    assert np.allclose(a.lla, c.lla, rtol=0, atol=1e-9) and np.allclose(a.rpy, c.rpy, atol=1e-9)


def test_comma2k19_gnss_speed_course(shared_data):
    d = shared_data("comma2k19_example_segment")
    m = next(m[3] for m in MAPPINGS if m[2].endswith("gnss_ublox_fix.csv"))
    g, rep = read_mapped(d / "gnss_ublox_fix.csv", TableSpec.from_dict(m))
    v = np.genfromtxt(d / "gnss_ublox_fix.csv", delimiter=",", names=True)
    b = np.radians(v["bearing_deg"])
    assert np.allclose(g.vel_n[:, 0], v["speed_mps"] * np.cos(b))
    assert np.allclose(g.vel_n[:, 1], v["speed_mps"] * np.sin(b))
    assert np.all(g.vel_n[:, 2] == 0) and np.allclose(g.vel_std, [0.2, 0.2, 1.0])
    assert np.allclose(g.std_ned, [1.5, 1.5, 3])
    assert rep.counts["gap"] == 19
    ref, _ = comma2k19.read_gnss_fix(d / "gnss_ublox_fix.csv")
    assert np.array_equal(ref.lla, g.lla) and np.array_equal(ref.t, g.t)


def test_comma2k19_wheel_average(shared_data):
    d = shared_data("comma2k19_example_segment")
    o, rep = read_mapped(d / "can_speed.csv", spec({"kind": "odometer", "columns": {
        "t": "t_boot_s", "speed": ["wheel_rl_mps", "wheel_rr_mps"]}}, speed_std=0.1, gap_factor=5.0))
    v = np.genfromtxt(d / "can_speed.csv", delimiter=",", names=True)
    assert np.allclose(o.speed, 0.5 * (v["wheel_rl_mps"] + v["wheel_rr_mps"])) and np.allclose(o.std, 0.1)
    assert any("mean of" in n for n in rep.notes)


def test_cpet_ground_truth_equals_cpet_reader(shared_data):
    d = shared_data("cpet_planetary_rover_run3")
    ref, _ = cpet.read_ground_truth(d / "ground_truth_pose.csv")
    q = next(m[3] for m in MAPPINGS if m[2] == "cpet_planetary_rover_run3/ground_truth_pose.csv")
    a, rep = read_mapped(d / "ground_truth_pose.csv", TableSpec.from_dict(q))
    assert np.max(np.abs(rotation.wrap_angle(a.rpy - ref.rpy))) < 1e-9
    assert np.allclose(a.v_n, ref.v_n, atol=1e-9) and np.allclose(a.lla, ref.lla, atol=1e-12)
    assert any("grid north" in n for n in rep.notes)
    # Euler columns (deg, rounded to 1e-5 deg) give the same attitude; without the grid
    # correction the heading is off by the 1.15 deg convergence
    e = {**q, "columns": {"t": "t_unix_s", "lat": "lat_deg", "lon": "lon_deg", "h": "z_up_m", "roll": "roll_deg",
                          "pitch": "pitch_deg", "yaw": "yaw_enu_deg"},
         "units": {"lat": "deg", "lon": "deg", "roll": "deg", "pitch": "deg", "yaw": "deg"}}
    b, _ = read_mapped(d / "ground_truth_pose.csv", TableSpec.from_dict(e))
    assert np.degrees(np.max(np.abs(rotation.wrap_angle(b.rpy - ref.rpy)))) < 2e-5
    grid = TableSpec.from_dict({**q, "yaw_reference": "true", "utm_zone": None})
    c, _ = read_mapped(d / "ground_truth_pose.csv", grid)
    dyaw = np.degrees(rotation.wrap_angle(c.rpy[:, 2] - ref.rpy[:, 2]))
    assert np.allclose(dyaw, -np.degrees(ref.extra["convergence_rad"]), atol=1e-6)
    assert abs(np.mean(dyaw) + 1.15) < 0.02


def test_cpet_imu_time_offset(shared_data):
    d = shared_data("cpet_planetary_rover_run3")
    m = next(m[3] for m in MAPPINGS if m[2] == "cpet_planetary_rover_run3/imu.csv")
    a, rep = read_mapped(d / "imu.csv", TableSpec.from_dict(m))
    b, _ = cpet.read_imu(d / "imu.csv", t0_unix="estimate")
    assert np.array_equal(a.t, b.t) and np.array_equal(a.gyro, b.gyro) and np.array_equal(a.accel, b.accel)
    assert "1536097406.15" in a.time_base


def test_husky_mounting_and_covariances(shared_data):
    d = shared_data("robot_localization_husky_test1")
    m = next(m[3] for m in MAPPINGS if m[2].endswith("husky_test1/imu.csv"))
    a, rep = read_mapped(d / "imu.csv", TableSpec.from_dict(m))
    # standstill at the start (PROVENANCE: 11 s): specific force straight up = -g on FRD z
    f0 = a.accel[a.t < a.t[0] + 10].mean(axis=0)
    assert abs(f0[2] + 9.79) < 0.1 and np.hypot(f0[0], f0[1]) < 0.6
    raw, _ = read_mapped(d / "imu.csv", TableSpec.from_dict({k: v for k, v in m.items()
                                                              if k not in ("axes", "mount_rpy_deg")}))
    assert abs(raw.accel[raw.t < raw.t[0] + 10].mean(axis=0)[1] - 9.7) < 0.2    # raw frame kept by default
    frd, _ = read_mapped(d / "imu.csv", TableSpec.from_dict({**m, "axes": "frd", "mount_rpy_deg": [-90, 0, 90]}))
    assert np.allclose(frd.accel, a.accel, atol=1e-12) and np.allclose(frd.gyro, a.gyro, atol=1e-12)
    # wheel yaw rate vs IMU yaw rate (FRD z down: turning left is negative)
    g = next(m[3] for m in MAPPINGS if m[2].endswith("gps_fix.csv"))
    fix, _ = read_mapped(d / "gps_fix.csv", TableSpec.from_dict(g))
    assert np.allclose(fix.std_ned[0], [0.9, 0.9, 1.8])
    o = next(m[3] for m in MAPPINGS if m[2].endswith("wheel_odom.csv"))
    od, _ = read_mapped(d / "wheel_odom.csv", TableSpec.from_dict(o))
    assert np.allclose(od.std[0], math.sqrt(0.001)) and od.speed.max() < 1.1


def test_katwijk_text_status(shared_data, tmp_path):
    d = shared_data("katwijk_beach_rover_navego")
    m = next(m[3] for m in MAPPINGS if m[2].endswith("gps_rtk.csv"))
    g, rep = read_mapped(d / "gps_rtk.csv", TableSpec.from_dict(m))
    assert len(g) == 101 and rep.clean
    lines = (d / "gps_rtk.csv").read_text().splitlines()
    lines[5] = lines[5].replace("RTK_FIXED", "RTK_FLOAT")
    p = tmp_path / "gps.csv"
    p.write_text("\n".join(lines) + "\n")
    g, rep = read_mapped(p, TableSpec.from_dict(m))
    assert len(g) == 100 and rep.counts["status_rejected"] == 1 and any("line 6" in s for s in rep.issues)


# --- units, layouts, Parquet ----------------------------------------------------------------
@pytest.fixture
def comma_imu(shared_data):
    p = shared_data("comma2k19_example_segment") / "imu.csv"
    return p, read_mapped(p, spec(COMMA_IMU))[0]


def _write_csv(path, header, cols, fmt="%.12g", delimiter=","):
    with open(path, "w") as f:
        if header is not None:
            f.write(delimiter.join(header) + "\n")
        for row in zip(*cols):
            f.write(delimiter.join(fmt % x if isinstance(x, float) else str(x) for x in row) + "\n")
    return path


def test_units_convert_to_si(comma_imu, tmp_path):
    _, ref = comma_imu
    t_ms = ref.t * 1e3
    g = np.degrees(ref.gyro)
    a = ref.accel / 9.80665
    p = _write_csv(tmp_path / "imu.csv", ["time_ms", "gx_dps", "gy_dps", "gz_dps", "ax_g", "ay_g", "az_mg"],
                   [t_ms, g[:, 0], g[:, 1], g[:, 2], a[:, 0], a[:, 1], a[:, 2] * 1e3], fmt="%.17g")
    s = spec({"kind": "imu", "columns": {"t": "time_ms", "gyro_x": "gx_dps", "gyro_y": "gy_dps", "gyro_z": "gz_dps",
                                         "accel_x": "ax_g", "accel_y": "ay_g", "accel_z": "az_mg"},
              "units": {"t": "ms", "gyro_x": "deg/s", "gyro_y": "dps", "gyro_z": "deg/sec", "accel_x": "g",
                        "accel_y": "g", "accel_z": "mg"}})
    imu, _ = read_mapped(p, s)
    assert np.allclose(imu.t, ref.t, rtol=0, atol=1e-9)
    assert np.allclose(imu.gyro, ref.gyro, rtol=1e-14, atol=1e-17)
    assert np.allclose(imu.accel, ref.accel, rtol=1e-14, atol=1e-15)
    # the same file with the units left at their SI defaults is rejected with the evidence
    with pytest.raises(InputError) as e:
        read_mapped(p, spec({**s.__dict__, "units": {"t": "ms"}} | {"columns": s.columns, "kind": "imu"}))
    assert e.value.field == "az_mg" and e.value.line == 2 and "wrong unit" in e.value.message


def test_odometer_kmh_and_wrong_unit(tmp_path):
    t = np.arange(0, 10, 0.1)
    v = 50.0 + 10 * np.sin(t)                       # km/h
    p = _write_csv(tmp_path / "odo.csv", ["t", "v_kmh"], [t, v])
    o, _ = read_mapped(p, spec({"kind": "odometer", "columns": {"t": "t", "speed": "v_kmh"},
                                "units": {"speed": "km/h"}}))
    assert np.allclose(o.speed, v / 3.6)
    p2 = _write_csv(tmp_path / "odo2.csv", ["t", "v"], [t, v * 3.6])       # far too fast for m/s
    with pytest.raises(InputError) as e:
        read_mapped(p2, spec({"kind": "odometer", "columns": {"t": "t", "speed": "v"}}))
    assert e.value.field == "v" and e.value.line >= 2 and "km/h" in e.value.message


def test_parquet_equals_csv(comma_imu, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    p, ref = comma_imu
    v = np.genfromtxt(p, delimiter=",", names=True)
    tab = pa.table({n: v[n] for n in v.dtype.names})
    pq.write_table(tab, tmp_path / "imu.parquet")
    imu, rep = read_mapped(tmp_path / "imu.parquet", spec(COMMA_IMU))
    assert np.array_equal(imu.t, ref.t) and np.array_equal(imu.gyro, ref.gyro) and np.array_equal(imu.accel, ref.accel)
    # native timestamps with time unit iso8601
    ts = pa.array((v["t_boot_s"] * 1e9).astype("int64") + 1_500_000_000 * 10**9, pa.timestamp("ns"))
    pq.write_table(tab.append_column("stamp", ts), tmp_path / "imu_ts.parquet")
    s_ts = spec({**COMMA_IMU, "columns": {**COMMA_IMU["columns"], "t": "stamp"}}, units={"t": "iso8601"})
    imu2, _ = read_mapped(tmp_path / "imu_ts.parquet", s_ts)
    assert np.allclose(imu2.t - 1.5e9, ref.t, atol=2e-6)
    # a text value in a numeric column and a null: row (1-based) and column named
    col = [str(x) for x in v["gyro_r_radps"]]
    col[41] = "abc"
    bad = tab.set_column(tab.schema.get_field_index("gyro_r_radps"), "gyro_r_radps", pa.array(col))
    pq.write_table(bad, tmp_path / "bad.parquet")
    with pytest.raises(InputError) as e:
        read_mapped(tmp_path / "bad.parquet", spec(COMMA_IMU))
    assert e.value.line == 42 and e.value.field == "gyro_r_radps" and "not a number" in e.value.message
    col = list(v["acc_f_mps2"])
    col[9] = None
    bad = tab.set_column(tab.schema.get_field_index("acc_f_mps2"), "acc_f_mps2", pa.array(col, pa.float64()))
    pq.write_table(bad, tmp_path / "null.parquet")
    with pytest.raises(InputError) as e:
        read_mapped(tmp_path / "null.parquet", spec(COMMA_IMU))
    assert e.value.line == 10 and e.value.field == "acc_f_mps2"
    with pytest.raises(InputError) as e:
        read_mapped(tmp_path / "imu.parquet", spec({**COMMA_IMU, "columns": {**COMMA_IMU["columns"], "t": "time"}}))
    assert e.value.field == "time" and "t_boot_s" in e.value.message
    (tmp_path / "junk.parquet").write_text("not parquet")
    with pytest.raises(InputError):
        read_mapped(tmp_path / "junk.parquet", spec(COMMA_IMU))


def test_iso_times_headerless_whitespace_comments(tmp_path):
    txt = ("# exported by some logger\n# second comment\n"
           "2015-05-21T19:11:38.100 42.3758 -71.1474 7.3\n"
           "2015-05-21T19:11:38.500 42.3759 -71.1475 7.2\n"
           "# a comment inside the data\n"
           "2015-05-21T19:11:38.900Z 42.3760 -71.1476 7.1\n")
    p = tmp_path / "fix.txt"
    p.write_text(txt)
    s = spec({"kind": "gnss", "header": False, "delimiter": "whitespace",
              "columns": {"t": 0, "lat": 1, "lon": 2, "h": 3}, "units": {"t": "iso8601", "lat": "deg", "lon": "deg"}})
    g, rep = read_mapped(p, s)
    assert np.allclose(g.t - 1432235498.1, [0.0, 0.4, 0.8], atol=1e-6)
    assert g.std_ned is None and any("gnss_sigma_ned" in n for n in rep.notes)
    p.write_text(txt.replace("19:11:38.900Z", "19:11:3x.900"))
    with pytest.raises(InputError) as e:
        read_mapped(p, s)
    assert e.value.line == 6 and e.value.field == "0" and "ISO 8601" in e.value.message
    p.write_text("junk line\n" + txt)
    s1 = TableSpec.from_dict({**s.__dict__, "skip_rows": 1, "units": {"t": "iso8601", "lat": "deg", "lon": "deg"}})
    g, _ = read_mapped(p, s1)
    assert len(g) == 3


def test_increments_like_kfgins(bench_dir, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "kf"
    subprocess.run([sys.executable, str(bench_dir / "gen_kfgins_data.py"), "--duration", "5", "--outdir", str(out)],
                   check=True, capture_output=True)
    a, _ = kfgins.read_imu(out / "imu.txt")
    s = spec({"kind": "imu", "imu_kind": "increment", "header": False, "delimiter": "whitespace",
              "columns": {"t": 0, "gyro_x": 1, "gyro_y": 2, "gyro_z": 3, "accel_x": 4, "accel_y": 5, "accel_z": 6},
              "units": {"gyro_x": "rad", "gyro_y": "rad", "gyro_z": "rad"}})
    b, _ = read_mapped(out / "imu.txt", s)
    assert b.kind == "increment" and np.array_equal(a.gyro, b.gyro) and np.array_equal(a.accel, b.accel)
    with pytest.raises(InputError) as e:          # increments declared as rates
        read_mapped(out / "imu.txt", spec({**s.__dict__, "imu_kind": "rate", "units": {}}))
    assert "specific force" in e.value.message


# --- malformed CSV ------------------------------------------------------------------------
GNSS = {"kind": "gnss", "columns": {"t": "t", "lat": "lat_deg", "lon": "lon_deg", "h": "h_m", "std_h": "sh",
                                    "std_v": "sv"}, "units": {"lat": "deg", "lon": "deg"}}
ROWS = ["t,lat_deg,lon_deg,h_m,sh,sv,note"] + [f"{100 + 0.2 * k:.1f},49.0{k:02d},8.4{k:02d},116.{k},1.5,3.0,ok"
                                             for k in range(20)]


def _csv(tmp_path, rows, name="g.csv"):
    p = tmp_path / name
    p.write_text("\n".join(rows) + "\n")
    return p


def _err(tmp_path, rows, **kw) -> InputError:
    with pytest.raises(InputError) as e:
        read_mapped(_csv(tmp_path, rows), spec(GNSS, **kw))
    return e.value


def test_good_gnss_table(tmp_path):
    g, rep = read_mapped(_csv(tmp_path, ROWS), spec(GNSS))
    assert len(g) == 20 and rep.clean and np.allclose(g.std_ned, [1.5, 1.5, 3.0])
    assert np.degrees(g.lla[3, 0]) == pytest.approx(49.003)


@pytest.mark.parametrize("row, value, field, words", [
    (5, "100.6,49.05,8.45", "h_m", "truncated"),                       # truncated line
    (5, ROWS[6] + ",extra", None, "expected 7 fields"),               # too many fields
    (7, "101.2,49.07,abc,116.6,1.5,3.0,ok", "lon_deg", "not a number"),
    (7, "101.2,49.07,nan,116.6,1.5,3.0,ok", "lon_deg", "non-finite"),
    (7, "101.2,49.07,inf,116.6,1.5,3.0,ok", "lon_deg", "non-finite"),
    (7, "101.2,49.07,,116.6,1.5,3.0,ok", "lon_deg", "empty"),
    (9, "101.6,0.857,8.49,116.8,1.5,-3.0,ok", "sv", "plausible"),        # negative sigma
    (9, "101.6,94.0,8.49,116.8,1.5,3.0,ok", "lat_deg", "latitude"),
    (9, "", None, "empty line"),
])
def test_malformed_rows(tmp_path, row, value, field, words):
    rows = list(ROWS)
    rows[row] = value
    e = _err(tmp_path, rows)
    assert e.line == row + 1 and e.field == field and words in e.message, str(e)
    assert e.source.endswith("g.csv") and f"line {row + 1}" in str(e)
    # on_bad_row = "drop": the row is dropped, counted and listed
    g, rep = read_mapped(_csv(tmp_path, rows), spec(GNSS, on_bad_row="drop"))
    assert len(g) == 19 and rep.counts["bad_row_dropped"] == 1 and any(f"line {row + 1}" in s for s in rep.issues)


def test_time_errors(tmp_path):
    rows = list(ROWS)
    rows[8], rows[9] = rows[9], rows[8]                                  # swapped pair
    e = _err(tmp_path, rows)
    assert e.line == 10 and e.field == "t" and "backwards" in e.message
    g, rep = read_mapped(_csv(tmp_path, rows), spec(GNSS, on_time_error="drop"))
    assert len(g) == 19 and rep.counts["out_of_sequence_dropped"] == 1
    rows = list(ROWS)
    rows.insert(6, rows[5])                                               # exact duplicate row
    e = _err(tmp_path, rows)
    assert e.line == 7 and "duplicate" in e.message
    g, rep = read_mapped(_csv(tmp_path, rows), spec(GNSS, on_time_error="drop"))
    assert len(g) == 20 and rep.counts["duplicate_dropped"] == 1 and any("line 7" in s for s in rep.issues)
    rows = ROWS[:10] + [r.replace(r.split(",")[0], f"{float(r.split(',')[0]) - 1.5:.1f}", 1) for r in ROWS[10:]]
    e = _err(tmp_path, rows, on_time_error="drop")                       # a block going back
    assert e.line == 11 and "cannot be repaired" in e.message
    rows = ROWS[:12] + ROWS[14:]                                          # a gap is only reported
    g, rep = read_mapped(_csv(tmp_path, rows), spec(GNSS))
    assert len(g) == 18 and rep.counts["gap"] == 1 and any("line 13" in s for s in rep.issues)


def test_empty_and_header_problems(tmp_path):
    e = _err(tmp_path, [""])
    assert "empty" in e.message
    e = _err(tmp_path, ROWS[:1])
    assert "no data rows" in e.message
    rows = [ROWS[0].replace("lon_deg", "longitude")] + ROWS[1:]
    e = _err(tmp_path, rows)
    assert e.line == 1 and e.field == "lon_deg" and "longitude" in e.message
    rows = [ROWS[0] + ",lat_deg"] + [r + ",1" for r in ROWS[1:]]
    assert "appears 2 times" in _err(tmp_path, rows).message
    with pytest.raises(InputError):
        read_mapped(tmp_path / "missing.csv", spec(GNSS))
    (tmp_path / "bin.csv").write_bytes(b"t,lat\n\xff\xfe\n")
    with pytest.raises(InputError) as e:
        read_mapped(tmp_path / "bin.csv", spec(GNSS))
    assert e.value.line == 2


def test_wrong_units_detected(tmp_path):
    rows = [r if k == 0 else r.replace("49.0", "0.855", 1) for k, r in enumerate(ROWS)]
    g, _ = read_mapped(_csv(tmp_path, rows), spec(GNSS, units={"lat": "rad", "lon": "deg"}))
    assert np.allclose(g.lla[:, 0], 0.855, atol=1e-3)
    e = _err(tmp_path, ROWS, units={"lat": "rad", "lon": "deg"})        # degrees declared as radians
    assert e.line == 2 and e.field == "lat_deg" and "wrong unit" in e.message
    t = np.arange(0, 5, 0.01)
    gyro = np.degrees(np.column_stack([0.9 * np.sin(t), 0.0 * t, 0.7 * np.cos(t)]))
    p = _write_csv(tmp_path / "imu.csv", ["t", "gx", "gy", "gz", "ax", "ay", "az"],
                   [t, gyro[:, 0], gyro[:, 1], gyro[:, 2], 0 * t, 0 * t, -9.8 + 0 * t])
    s = {"kind": "imu", "columns": {"t": "t", "gyro_x": "gx", "gyro_y": "gy", "gyro_z": "gz", "accel_x": "ax",
                                    "accel_y": "ay", "accel_z": "az"}}
    with pytest.raises(InputError) as e:                                 # deg/s declared rad/s
        read_mapped(p, spec(s))
    assert e.value.field == "gz" and "deg/s" in e.value.message and e.value.line == 2
    imu, _ = read_mapped(p, spec(s, units={"gyro_x": "deg/s", "gyro_y": "deg/s", "gyro_z": "deg/s"}))
    assert np.allclose(imu.gyro[:, 0], 0.9 * np.sin(t))


def test_bad_quaternion(tmp_path):
    rows = ["t,lat,lon,h,qw,qx,qy,qz"] + [f"{k},49.0,8.4,100.0,1.0,0.0,0.0,0.0" for k in range(5)]
    rows[3] = "2,49.0,8.4,100.0,0.7,0.0,0.0,0.0"
    p = _csv(tmp_path, rows, "q.csv")
    s = spec({"kind": "reference", "columns": {"t": "t", "lat": "lat", "lon": "lon", "h": "h", "q_w": "qw",
                                                "q_x": "qx", "q_y": "qy", "q_z": "qz"},
              "units": {"lat": "deg", "lon": "deg"}})
    with pytest.raises(InputError) as e:
        read_mapped(p, s)
    assert e.value.line == 4 and e.value.field == "qw" and "norm" in e.value.message


# --- spec validation ---------------------------------------------------------------------
@pytest.mark.parametrize("change, key", [
    ({"colour": 1}, "inputs.gnss.table.colour"),
    ({"kind": "lidar"}, "inputs.gnss.table.kind"),
    ({"columns": {**GNSS["columns"], "speed_x": "v"}}, "inputs.gnss.table.columns.speed_x"),
    ({"units": {"lat": "deg", "lon": "furlong"}}, "inputs.gnss.table.units.lon"),
    ({"units": {"lat": "deg", "lon": "deg", "h": "deg"}}, "inputs.gnss.table.units.h"),
    ({"units": {"lat": "deg"}}, "inputs.gnss.table.units.lon"),
    ({"units": {"lat": "deg", "lon": "deg", "course": "deg"}}, "inputs.gnss.table.units.course"),
    ({"columns": {k: v for k, v in GNSS["columns"].items() if k != "h"}}, "inputs.gnss.table.columns.lat"),
    ({"columns": {**GNSS["columns"], "status": "q"}}, "inputs.gnss.table.status_valid"),
    ({"columns": {**GNSS["columns"], "vel_n": "vn", "vel_e": "ve"}}, "inputs.gnss.table.columns.vel_n"),
    ({"on_bad_row": "ignore"}, "inputs.gnss.table.on_bad_row"),
    ({"delimiter": ";;"}, "inputs.gnss.table.delimiter"),
    ({"std_ned": [1, 1]}, "inputs.gnss.table.std_ned"),
    ({"skip_rows": -1}, "inputs.gnss.table.skip_rows"),
    ({"yaw_reference": "utm_grid"}, "inputs.gnss.table.utm_zone"),
    ({"columns": {**GNSS["columns"], "t": 3}}, "inputs.gnss.table.columns.t"),
    ({"mount_rpy_deg": [0, 0, 90]}, "inputs.gnss.table.mount_rpy_deg"),
])
def test_spec_errors_name_the_key(change, key):
    d = {**GNSS, **change}
    with pytest.raises(ConfigError) as e:
        TableSpec.from_dict(d, where="inputs.gnss.table")
    assert e.value.key == key and str(e.value).startswith(key), str(e.value)


def test_spec_required_keys_and_types():
    with pytest.raises(ConfigError) as e:
        TableSpec.from_dict({"columns": {}}, where="x")
    assert e.value.key == "x.kind"
    with pytest.raises(ConfigError) as e:
        TableSpec.from_dict([1, 2], where="x")
    assert e.value.key == "x"
    s = TableSpec.from_dict({**GNSS, "units": {"lat": "Degrees", "lon": "°", "std_h": "cm"}})
    assert s.units["lat"] == "deg" and s.units["lon"] == "deg" and s.units["std_h"] == "cm"


def test_utm_columns_give_the_recorded_geodetic_positions(shared_data):
    """CPET records its rover GPS in both lat/lon and UTM 18T, and its ground truth in UTM
    (the lat/lon columns were derived by the dataset's converter): mapped either way, the
    positions agree to well under a millimetre."""
    d = shared_data("cpet_planetary_rover_run3")
    ll = {"kind": "gnss", "columns": {"t": "t_unix_s", "lat": "lat_deg", "lon": "lon_deg", "h": "alt_m"},
          "units": {"lat": "deg", "lon": "deg"}, "std_ned": [1.0, 1.0, 2.0], "gap_factor": 3.0}
    grid = {**ll, "columns": {"t": "t_unix_s", "utm_e": "utm18t_easting_m", "utm_n": "utm18t_northing_m",
                              "h": "alt_m"}, "units": {}, "utm_zone": 18}
    a, _ = read_mapped(d / "gps.csv", TableSpec.from_dict(ll))
    b, rep = read_mapped(d / "gps.csv", TableSpec.from_dict(grid))
    ned = earth.lla_to_local_ne(b.lla, a.lla[0]) - earth.lla_to_local_ne(a.lla, a.lla[0])
    assert np.max(np.abs(ned[:, :2])) < 1e-3 and np.array_equal(a.lla[:, 2], b.lla[:, 2])
    assert any("UTM zone 18N" in n for n in rep.notes)
    ref, _ = cpet.read_ground_truth(d / "ground_truth_pose.csv")
    q = next(m[3] for m in MAPPINGS if m[0].endswith("(ground truth from its UTM 18T columns)"))
    g, _ = read_mapped(d / "ground_truth_pose.csv", TableSpec.from_dict(q))
    ned = earth.lla_to_local_ne(g.lla, ref.lla[0]) - earth.lla_to_local_ne(ref.lla, ref.lla[0])
    assert np.max(np.abs(ned[:, :2])) < 1e-3
    assert np.degrees(np.max(np.abs(rotation.wrap_angle(g.rpy - ref.rpy)))) < 1e-6


@pytest.mark.parametrize("change, key", [
    ({"columns": {"t": "t", "utm_e": "e", "utm_n": "n", "h": "h"}}, "inputs.gnss.table.utm_zone"),
    ({"columns": {"t": "t", "utm_e": "e", "h": "h"}, "utm_zone": 18}, "inputs.gnss.table.columns.utm_e"),
    ({"columns": {"t": "t", "utm_e": "e", "utm_n": "n", "lat": "la", "h": "h"}, "utm_zone": 18,
      "units": {"lat": "deg"}},
     "inputs.gnss.table.columns.lat"),
    ({"utm_south": True}, "inputs.gnss.table.utm_south"),
    ({"columns": {"t": "t", "utm_e": "e", "utm_n": "n", "h": "h"}, "utm_zone": 18, "utm_south": "yes"},
     "inputs.gnss.table.utm_south"),
])
def test_utm_spec_errors_name_the_key(change, key):
    with pytest.raises(ConfigError) as e:
        TableSpec.from_dict({**GNSS, "units": {}, **change}, where="inputs.gnss.table")
    assert e.value.key == key, str(e.value)


def test_utm_rows_out_of_range_name_the_line():
    text = "t,e,n,h\n1.0,625483.6,5041727.2,25.0\n2.0,625483.6,504172720.0,25.0\n"
    spec = TableSpec.from_dict({"kind": "gnss", "columns": {"t": "t", "utm_e": "e", "utm_n": "n", "h": "h"},
                                "utm_zone": 18, "std_ned": [1.0, 1.0, 2.0]})
    with pytest.raises(InputError) as e:
        read_mapped("fix.csv", spec, text=text)
    assert e.value.line == 3 and e.value.field == "n", e.value
    south = TableSpec.from_dict({"kind": "gnss", "columns": {"t": "t", "utm_e": "e", "utm_n": "n", "h": "h"},
                                 "utm_zone": 56, "utm_south": True, "std_ned": [1.0, 1.0, 2.0]})
    g, _ = read_mapped("fix.csv", south, text="t,e,n,h\n1.0,334786.0,6252080.0,40.0\n2.0,334787.0,6252080.0,40.0\n")
    assert -34.0 < np.degrees(g.lla[0, 0]) < -33.8 and 151.1 < np.degrees(g.lla[0, 1]) < 151.3   # Sydney
