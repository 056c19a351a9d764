"""KITTI OXTS reader: real drives, frame conversions, glitches, malformed inputs, simulators."""

from __future__ import annotations

import shutil
import zipfile

import numpy as np
import pytest

from terranav.core import rotation
from terranav.core.exceptions import InputError
from terranav.io import kitti

EXTRACT = "kitti_raw_2011_10_03_drive_0042_extract"
CITY = "kitti_raw_2011_09_26_drive_0001_extract"
SYNC = "kitti_raw_2011_09_26_drive_0013_sync"


@pytest.fixture(scope="module")
def drive42():
    from conftest import DATA, require_path
    return kitti.read_oxts(require_path(DATA / EXTRACT))


def copy_drive(src, dst):
    shutil.copytree(src / "oxts", dst / "oxts", copy_function=shutil.copyfile)
    return dst


def test_extract_glitches_detected_and_reported(drive42):
    k = drive42
    rep = k.report
    assert rep.n_read == 12194 and rep.n_returned == 12193
    assert rep.counts["duplicate_dropped"] == 1
    assert rep.counts["gap"] == 1
    assert "timestamp_repaired" not in rep.counts
    assert 9991 not in k.frames and 9997 in k.frames
    assert any("frame 9991" in s and "frame 9997" in s for s in rep.issues)
    d = np.diff(k.imu.t)
    assert np.all(d > 0)
    i = int(np.argmax(d))
    assert k.frames[i] == 9990 and k.frames[i + 1] == 9992
    assert d[i] == pytest.approx(0.020, abs=1e-3)
    assert k.variant == "extract"
    assert len(k.imu) == len(k.reference) == 12193


def test_sync_and_city_drives(shared_data):
    s = kitti.read_oxts(shared_data(SYNC))
    assert s.variant == "sync" and len(s.imu) == 144 and s.report.clean
    assert s.imu.dt_median == pytest.approx(0.1, abs=0.002)
    c = kitti.read_oxts(shared_data(CITY))
    assert c.variant == "extract" and len(c.imu) == 1166 and c.report.clean
    assert c.reference.std["pos_horizontal"].min() > 0.02


def test_timestamps_exact_and_time_zone(shared_data):
    path = shared_data(CITY)
    k = kitti.read_oxts(path)
    first = (path / "oxts" / "timestamps.txt").read_text().splitlines()[0]
    assert first == "2011-09-26 13:02:25.594360375"
    ns = kitti.parse_timestamp_ns(first)
    assert ns % 1_000_000_000 == 594360375
    assert int(k.t_ns[0]) == ns
    assert k.imu.t[0] == pytest.approx(1317042145.594360375, abs=1e-6)
    kb = kitti.read_oxts(path, tz="Europe/Berlin")
    assert int(k.t_ns[0] - kb.t_ns[0]) == 7200 * 10**9
    k2 = kitti.read_oxts(path, tz=2.0)
    assert np.array_equal(k2.t_ns, kb.t_ns)
    assert "UTC" in k.imu.time_base


def test_accelerometer_gravity_direction(shared_data):
    k = kitti.read_oxts(shared_data(CITY))
    # near level at the start: z_frd about -9.8
    assert k.imu.accel[:20, 2].mean() == pytest.approx(-9.8, abs=0.3)
    # f_n = C_bn f_b + g_n must equal the reference acceleration dv_n/dt
    C = rotation.euler_to_dcm(k.reference.rpy)
    f_n = np.einsum("nij,nj->ni", C, k.imu.accel)
    a_ref = np.gradient(k.reference.v_n, k.imu.t, axis=0)
    resid = f_n + np.array([0.0, 0.0, 9.81]) - a_ref
    assert np.sqrt(np.mean(resid[:, :2] ** 2)) < 0.25
    assert abs(np.median(resid[:, 2])) < 0.1


def test_level_frame_acceleration_matches_oxts(drive42):
    """OXTS af/al/au = body acceleration rotated by roll and pitch only."""
    k = drive42
    r, p = k.reference.rpy[:, 0], k.reference.rpy[:, 1]
    C_level = rotation.euler_to_dcm(np.column_stack([r, p, np.zeros_like(r)]))
    f_level = np.einsum("nij,nj->ni", C_level, k.imu.accel)
    ix = kitti._IX
    raw = k.raw
    expect = np.column_stack([raw[:, ix["af"]], -raw[:, ix["al"]], -raw[:, ix["au"]]])
    d = f_level - expect
    assert np.sqrt(np.mean(d**2)) < 0.03 and np.max(np.abs(d)) < 0.15
    # with the pitch sign flipped the mismatch would be large
    C_bad = rotation.euler_to_dcm(np.column_stack([r, -p, np.zeros_like(r)]))
    d_bad = np.einsum("nij,nj->ni", C_bad, k.imu.accel) - expect
    assert np.sqrt(np.mean(d_bad**2)) > 0.1


def test_velocity_direction_matches_yaw(drive42):
    k = drive42
    v = k.reference.v_n
    m = np.hypot(v[:, 0], v[:, 1]) > 5.0
    course = np.arctan2(v[m, 1], v[m, 0])
    dyaw = np.degrees(rotation.wrap_angle(course - k.reference.rpy[m, 2]))
    assert abs(np.median(dyaw)) < 1.0 and np.percentile(np.abs(dyaw), 95) < 3.0
    v_b = np.einsum("nji,nj->ni", rotation.euler_to_dcm(k.reference.rpy), v)
    assert np.all(v_b[m, 0] > 5.0)
    assert np.median(np.abs(v_b[m, 2] / v_b[m, 0])) < 0.02   # little climb in body axes: pitch sign right


def test_rpy_conversion_closed_form():
    rng = np.random.default_rng(1)
    rpy_k = np.column_stack([rng.uniform(-1, 1, 200), rng.uniform(-1.2, 1.2, 200), rng.uniform(-np.pi, np.pi, 200)])
    rpy_n = kitti.kitti_rpy_to_ned(rpy_k)
    assert np.allclose(rpy_n[:, 0], rpy_k[:, 0])
    assert np.allclose(rpy_n[:, 1], -rpy_k[:, 1])
    assert np.allclose(rotation.wrap_angle(rpy_n[:, 2] - (np.pi / 2 - rpy_k[:, 2])), 0.0, atol=1e-12)
    assert np.allclose(rotation.wrap_angle(kitti.ned_rpy_to_kitti(rpy_n) - rpy_k), 0.0, atol=1e-12)
    # yaw 0 (east) -> 90 deg in NED; heading north (KITTI 90 deg) -> 0
    assert np.degrees(kitti.kitti_rpy_to_ned([0.0, 0.0, 0.0])[2]) == pytest.approx(90.0)
    assert np.degrees(kitti.kitti_rpy_to_ned([0.0, 0.0, np.pi / 2])[2]) == pytest.approx(0.0, abs=1e-12)


def test_zip_of_drive(shared_data, tmp_path):
    src = shared_data(SYNC)
    zp = tmp_path / "2011_09_26_drive_0013_sync.zip"
    with zipfile.ZipFile(zp, "w") as z:
        for p in sorted((src / "oxts").rglob("*")):
            if p.is_file():
                z.write(p, "2011_09_26/2011_09_26_drive_0013_sync/oxts/" + p.relative_to(src / "oxts").as_posix())
    a = kitti.read_oxts(zp)
    b = kitti.read_oxts(src)
    assert np.array_equal(a.t_ns, b.t_ns) and np.array_equal(a.raw, b.raw)
    assert "!" in a.source


# --- malformed inputs -----------------------------------------------------------------
@pytest.fixture
def sync_copy(shared_data, tmp_path):
    return copy_drive(shared_data(SYNC), tmp_path / "drive")


def _set_field(drive, frame, field, value):
    p = drive / "oxts" / "data" / f"{frame:010d}.txt"
    parts = p.read_text().split()
    parts[kitti._IX[field]] = value
    p.write_text(" ".join(parts) + "\n")


def _err(drive, **kw) -> InputError:
    with pytest.raises(InputError) as e:
        kitti.read_oxts(drive, **kw)
    return e.value


def test_truncated_line(sync_copy):
    p = sync_copy / "oxts" / "data" / "0000000005.txt"
    p.write_text(p.read_text()[:60] + "\n")
    e = _err(sync_copy)
    assert e.source.endswith("data/0000000005.txt") and e.line == 1 and e.field is not None
    assert "0000000005.txt" in str(e) and "line 1" in str(e) and "field" in str(e)


def test_text_and_nan_in_numeric_field(sync_copy):
    _set_field(sync_copy, 7, "vn", "abc")
    e = _err(sync_copy)
    assert e.source.endswith("0000000007.txt") and e.field == "vn" and e.line == 1
    _set_field(sync_copy, 7, "vn", "1.0")
    _set_field(sync_copy, 9, "lat", "NaN")
    e = _err(sync_copy)
    assert e.source.endswith("0000000009.txt") and e.field == "lat"


def test_wrong_field_count_and_units(sync_copy):
    p = sync_copy / "oxts" / "data" / "0000000003.txt"
    p.write_text(p.read_text().strip() + " 1.0\n")
    assert _err(sync_copy).source.endswith("0000000003.txt")
    p.write_text(p.read_text().split(" 1.0\n")[0] + "\n")
    _set_field(sync_copy, 11, "yaw", "175.3")      # degrees instead of radians
    e = _err(sync_copy)
    assert e.field == "yaw" and "degrees" in e.message


def test_missing_file_and_empty_timestamps(sync_copy):
    (sync_copy / "oxts" / "data" / "0000000040.txt").unlink()
    e = _err(sync_copy)
    assert "0000000040.txt" in str(e)
    ts = sync_copy / "oxts" / "timestamps.txt"
    ts.write_text("")
    e = _err(sync_copy)
    assert e.source.endswith("timestamps.txt") and e.line == 1


def test_empty_data_file(sync_copy):
    (sync_copy / "oxts" / "data" / "0000000012.txt").write_text("")
    e = _err(sync_copy)
    assert e.source.endswith("0000000012.txt") and e.line == 1


def test_bad_timestamp_text(sync_copy):
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    lines[20] = "2011-09-26 13:10:5x.000000000"
    ts.write_text("\n".join(lines) + "\n")
    e = _err(sync_copy)
    assert e.source.endswith("timestamps.txt") and e.line == 21 and e.field == "timestamp"


def test_single_bad_timestamp_repaired(sync_copy):
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    orig = lines[50]
    lines[50] = orig[:17] + "%02d" % (int(orig[17:19]) - 1) + orig[19:]     # one second back
    ts.write_text("\n".join(lines) + "\n")
    k = kitti.read_oxts(sync_copy)
    assert k.report.counts["timestamp_repaired"] == 1 and len(k.imu) == 144
    exact = kitti.parse_timestamp_ns(orig)
    mid = (kitti.parse_timestamp_ns(lines[49]) + kitti.parse_timestamp_ns(lines[51])) // 2
    assert int(k.t_ns[50]) == mid and abs(mid - exact) < 20_000_000
    with pytest.raises(InputError) as e:
        kitti.read_oxts(sync_copy, repair_time=False)
    assert e.value.line == 51 and e.value.field == "timestamp"


def test_block_going_backwards_raises(sync_copy):
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    for i in range(60, 70):
        s = lines[i]
        lines[i] = s[:17] + "%02d" % (int(s[17:19]) - 3) + s[19:]
    ts.write_text("\n".join(lines) + "\n")
    e = _err(sync_copy)
    assert e.source.endswith("timestamps.txt") and e.field == "timestamp" and e.line == 61


def test_out_of_sequence_data_not_repaired(sync_copy):
    """Time stamp back one step and the data of a later frame (not an exact copy: one value
    differs): the record fits no place in the time line, so the drive is refused in one line
    naming the file, the lines and why."""
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    lines[30] = lines[28]
    ts.write_text("\n".join(lines) + "\n")
    d = sync_copy / "oxts" / "data"
    (d / "0000000030.txt").write_text((d / "0000000038.txt").read_text())
    _set_field(sync_copy, 30, "ax", "0.123456789")
    e = _err(sync_copy)
    assert e.field == "timestamp" and e.line == 31 and e.source.endswith("timestamps.txt")
    assert "no consistent time line" in e.message and "line 31" in e.message and "\n" not in str(e)


def test_restamped_copy_of_a_later_record_dropped(sync_copy):
    """Time stamp back one step and exactly the values of frame 38: a re-stamped copy. Frame
    38 keeps its place (its position fits its stamp); the copy is dropped and counted."""
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    lines[30] = lines[28]
    ts.write_text("\n".join(lines) + "\n")
    d = sync_copy / "oxts" / "data"
    (d / "0000000030.txt").write_text((d / "0000000038.txt").read_text())
    k = kitti.read_oxts(sync_copy)
    assert k.report.counts["duplicate_dropped"] == 1 and k.report.counts["duplicate_block"] == 1
    assert 30 not in k.frames and 38 in k.frames and len(k.imu) == 143 and k.report.counts["gap"] == 1
    assert any("frame 30" in s and "frame 38" in s and "other time stamps" in s for s in k.report.issues)


def test_exact_duplicate_record_dropped(sync_copy):
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    lines[30] = lines[35]
    ts.write_text("\n".join(lines) + "\n")
    d = sync_copy / "oxts" / "data"
    (d / "0000000030.txt").write_text((d / "0000000035.txt").read_text())
    k = kitti.read_oxts(sync_copy)
    assert k.report.counts["duplicate_dropped"] == 1 and 30 not in k.frames and len(k.imu) == 143
    assert k.report.counts["gap"] == 1


def test_not_a_drive(tmp_path):
    with pytest.raises(InputError):
        kitti.read_oxts(tmp_path)
    with pytest.raises(InputError):
        kitti.read_oxts(tmp_path / "nope")


# --- simulators -------------------------------------------------------------------------
def test_simulate_gnss(drive42):
    ref = drive42.reference
    g = kitti.simulate_gnss(ref, rate_hz=10.0, sigma_h=3.0, sigma_v=5.0, seed=7)
    assert g.simulated and np.allclose(g.std_ned, [3.0, 3.0, 5.0])
    assert np.allclose(np.diff(g.t), 0.1, atol=1e-6)
    from terranav.core import earth
    truth = np.column_stack([np.interp(g.t, ref.t, ref.lla[:, j]) for j in range(3)])
    e = earth.lla_to_local_ne(g.lla, truth[0]) - earth.lla_to_local_ne(truth, truth[0])
    assert np.std(e[:, 0]) == pytest.approx(3.0, rel=0.1) and np.std(e[:, 1]) == pytest.approx(3.0, rel=0.1)
    assert np.std(e[:, 2]) == pytest.approx(5.0, rel=0.1)
    g2 = kitti.simulate_gnss(ref, rate_hz=10.0, sigma_h=3.0, sigma_v=5.0, seed=7)
    assert np.array_equal(g.lla, g2.lla)
    g3 = kitti.simulate_gnss(ref, rate_hz=1.0, seed=8, outages=[(ref.t[0] + 20, ref.t[0] + 40)])
    assert not np.any((g3.t > ref.t[0] + 20) & (g3.t < ref.t[0] + 40)) and 90 < len(g3) < 105
    # lever arm: antenna 1 m forward appears 1 m along the heading
    gl = kitti.simulate_gnss(ref, rate_hz=1.0, sigma_h=1e-9, sigma_v=1e-9, seed=0, lever_arm_b=[1.0, 0, 0])
    g0 = kitti.simulate_gnss(ref, rate_hz=1.0, sigma_h=1e-9, sigma_v=1e-9, seed=0)
    d = earth.lla_to_local_ne(gl.lla, g0.lla[0]) - earth.lla_to_local_ne(g0.lla, g0.lla[0])
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-3)


def test_simulate_odometer(drive42):
    ref = drive42.reference
    v = kitti.forward_speed(ref)
    assert np.all(v > 5.0)
    o = kitti.simulate_odometer(ref, rate_hz=10.0, scale_error=0.01, noise_std=0.0, seed=1)
    assert o.simulated
    assert np.allclose(o.speed / np.interp(o.t, ref.t, v), 1.01)
    q = kitti.simulate_odometer(ref, rate_hz=10.0, noise_std=0.0, tick_size=0.05, seed=1)
    ticks = q.speed * 0.1 / 0.05
    assert np.allclose(ticks, np.round(ticks), atol=1e-6)
    assert abs(np.mean(q.speed) - np.mean(np.interp(q.t, ref.t, v))) < 0.05
    n1 = kitti.simulate_odometer(ref, noise_std=0.1, seed=3)
    n2 = kitti.simulate_odometer(ref, noise_std=0.1, seed=3)
    assert np.array_equal(n1.speed, n2.speed)


# --- more glitches and the downloaded-zip layout ----------------------------------------------
def test_duplicate_time_stamp_with_new_data_repaired(sync_copy):
    """A zero step (the stamp of frame 50 repeats frame 49) with data in sequence: the stamp
    is repaired to the neighbours' midpoint, counted and listed."""
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    exact = kitti.parse_timestamp_ns(lines[50])
    lines[50] = lines[49]
    ts.write_text("\n".join(lines) + "\n")
    k = kitti.read_oxts(sync_copy)
    assert k.report.counts["timestamp_repaired"] == 1 and len(k.imu) == 144
    assert any("frame 50" in s and "line 51" in s for s in k.report.issues)
    assert abs(int(k.t_ns[50]) - exact) < 5_000_000
    assert np.all(np.diff(k.t_ns) > 0)


def test_gap_reported_not_filled(sync_copy):
    ts = sync_copy / "oxts" / "timestamps.txt"
    lines = ts.read_text().splitlines()
    d = sync_copy / "oxts" / "data"
    # remove frames 70..72 and renumber the rest (a recording that lost three packets)
    keep = [i for i in range(len(lines)) if i not in (70, 71, 72)]
    texts = [(d / f"{i:010d}.txt").read_text() for i in keep]
    for p in d.glob("*.txt"):
        p.unlink()
    for j, txt in enumerate(texts):
        (d / f"{j:010d}.txt").write_text(txt)
    ts.write_text("\n".join(lines[i] for i in keep) + "\n")
    k = kitti.read_oxts(sync_copy)
    assert len(k.imu) == 141 and k.report.counts["gap"] == 1
    assert any("line 71 of timestamps.txt" in s and "missing samples: about 3" in s for s in k.report.issues)


def test_downloaded_zip_layout_of_the_extract_drive(drive42, tmp_path):
    """KITTI's download: <date>/<drive>/{image_00,velodyne_points,oxts}/... with several
    timestamps.txt; the reader takes the oxts one and handles the real glitch the same way."""
    from conftest import DATA
    src = DATA / EXTRACT
    zp = tmp_path / "2011_10_03_drive_0042_extract.zip"
    base = "2011_10_03/2011_10_03_drive_0042_extract/"
    with zipfile.ZipFile(zp, "w", compression=zipfile.ZIP_STORED) as z:
        z.writestr(base + "image_00/timestamps.txt", "2011-10-03 14:34:18.000000000\n")
        z.writestr(base + "velodyne_points/timestamps_start.txt", "2011-10-03 14:34:18.000000000\n")
        for p in sorted((src / "oxts").rglob("*")):
            if p.is_file():
                z.write(p, base + "oxts/" + p.relative_to(src / "oxts").as_posix())
    k = kitti.read_oxts(zp)
    assert np.array_equal(k.t_ns, drive42.t_ns) and np.array_equal(k.frames, drive42.frames)
    assert np.array_equal(k.imu.gyro, drive42.imu.gyro)
    assert k.report.counts == drive42.report.counts
    assert any("frame 9991" in s for s in k.report.issues)


def test_zip_with_two_drives_needs_drive(shared_data, tmp_path):
    zp = tmp_path / "two.zip"
    with zipfile.ZipFile(zp, "w") as z:
        for name in (SYNC, CITY):
            src = shared_data(name)
            for p in sorted((src / "oxts").rglob("*")):
                if p.is_file():
                    z.write(p, f"2011_09_26/{name}/oxts/" + p.relative_to(src / "oxts").as_posix())
    with pytest.raises(InputError) as e:
        kitti.read_oxts(zp)
    assert "2 drives" in e.value.message
    k = kitti.read_oxts(zp, drive="0013_sync")
    assert k.variant == "sync" and len(k.imu) == 144
    with pytest.raises(InputError):
        kitti.read_oxts(zp, drive="0099")


def test_windows_line_endings(sync_copy):
    ts = sync_copy / "oxts" / "timestamps.txt"
    ts.write_bytes(ts.read_bytes().replace(b"\n", b"\r\n"))
    p = sync_copy / "oxts" / "data" / "0000000000.txt"
    p.write_bytes(p.read_bytes().replace(b"\n", b"\r\n"))
    k = kitti.read_oxts(sync_copy)
    assert len(k.imu) == 144 and k.report.clean
