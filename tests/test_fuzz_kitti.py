"""Fuzzing of the KITTI OXTS reader (issue #7): a small real sync drive (the first frames of
2011_09_26_drive_0013, copied from ../shared) is mutated -- lines truncated, fields dropped,
duplicated or replaced by NaN/inf/text, time stamps shuffled, duplicated, reversed or
damaged, files emptied or removed, CRLF line ends, frames duplicated -- and written as a
folder or a zip (which is also damaged byte-wise). Every input must load into valid
streams whose rows are the files' rows, or raise the documented InputError naming the
file (and the line for the text files); drops are counted in the report."""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from conftest import DATA
from terranav.core.exceptions import ConfigError, InputError
from terranav.io import kitti

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

DRIVE = DATA / "kitti_raw_2011_09_26_drive_0013_sync" / "oxts"
N_FRAMES = 8


def _sample():
    if not (DRIVE / "timestamps.txt").exists():
        return None
    ts = (DRIVE / "timestamps.txt").read_text().splitlines()[:N_FRAMES]
    data = [(DRIVE / "data" / f"{i:010d}.txt").read_text().strip() for i in range(N_FRAMES)]
    return ts, data


SAMPLE = _sample()
needs_sample = pytest.mark.skipif(SAMPLE is None, reason=f"KITTI sample missing: {DRIVE}")
TOKENS = ["nan", "NaN", "inf", "-inf", "1e309", "abc", "", "1,5", "0x10", "--1", "1e-400", "999", "-999",
          "57.29", "1.0.0", "\x00", "é", "٣"]
TS_TOKENS = ["", "2011-09-26", "2011-09-26 13:02:25", "2011-13-26 13:02:25.1", "2011-09-26 25:02:25.1",
             "9999-09-26 13:02:25.594360375", "0001-01-01 00:00:00.0", "2011-09-26T13:02:25.5943603751",
             "nan", "2011-02-30 13:02:25.0", " 2011-09-26 13:02:25.594360375 "]


@st.composite
def mutated_drive(draw):
    ts, data = list(SAMPLE[0]), list(SAMPLE[1])
    extra = {"crlf": False, "drop_file": None, "extra_file": False, "empty_ts": False}
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["ts_shift", "ts_shift", "frame_dup", "frame_dup", "crlf", "field", "field", "drop_field", "dup_field", "truncate", "empty_data",
                                   "second_line", "ts_swap", "ts_dup", "ts_reverse", "ts_token", "ts_truncate",
                                   "ts_delete", "ts_blank", "frame_dup", "frame_swap", "crlf", "drop_file",
                                   "extra_file", "empty_ts", "ts_shift"]))
        i = draw(st.integers(0, len(data) - 1))
        j = draw(st.integers(0, len(data) - 1))
        parts = data[i].split()
        if op == "field" and parts:
            parts[draw(st.integers(0, len(parts) - 1))] = draw(st.sampled_from(TOKENS) | st.text(max_size=5))
            data[i] = " ".join(parts)
        elif op == "drop_field" and parts:
            del parts[draw(st.integers(0, len(parts) - 1))]
            data[i] = " ".join(parts)
        elif op == "dup_field" and parts:
            k = draw(st.integers(0, len(parts) - 1))
            parts.insert(k, parts[k])
            data[i] = " ".join(parts)
        elif op == "truncate":
            data[i] = data[i][:draw(st.integers(0, len(data[i])))]
        elif op == "empty_data":
            data[i] = ""
        elif op == "second_line":
            data[i] = data[i] + "\n" + data[j]
        elif op == "ts_swap" and i < len(ts) and j < len(ts):
            ts[i], ts[j] = ts[j], ts[i]
        elif op == "ts_dup" and i < len(ts):
            ts[i] = ts[j] if j < len(ts) else ts[i]
        elif op == "ts_reverse":
            ts = ts[::-1]
        elif op == "ts_token" and i < len(ts):
            ts[i] = draw(st.sampled_from(TS_TOKENS) | st.text(max_size=12))
        elif op == "ts_truncate" and i < len(ts):
            ts[i] = ts[i][:draw(st.integers(0, len(ts[i])))]
        elif op == "ts_delete" and ts:
            del ts[min(i, len(ts) - 1)]
        elif op == "ts_blank":
            ts.insert(min(i, len(ts)), "")
        elif op == "ts_shift" and i < len(ts):
            # move one stamp by a few ms (out of sequence or into a gap)
            head, frac = ts[i].rsplit(".", 1) if "." in ts[i] else (ts[i], "0")
            if frac.isdigit():
                v = int(frac.ljust(9, "0")[:9]) + draw(st.sampled_from([-200, -105, -50, -1, 1, 50, 150])) * 10**6
                if 0 <= v < 10**9:
                    ts[i] = f"{head}.{v:09d}"
        elif op == "frame_dup" and i < len(ts):
            # an exact copy of frame i inserted at j (time stamp and data)
            ts.insert(j, ts[i])
            data.insert(j, data[i])
        elif op == "frame_swap" and i < len(ts) and j < len(ts):
            data[i], data[j] = data[j], data[i]
        elif op in extra and op != "drop_file":
            extra[op] = True
        elif op == "drop_file":
            extra["drop_file"] = i
    return ts, data, extra, draw(st.sampled_from(["folder", "oxts_folder", "zip", "zip_damaged"])), \
        draw(st.integers(0, 2**31 - 1))


def _write(root: Path, ts, data, extra, layout, seed):
    sep = "\r\n" if extra["crlf"] else "\n"
    files = {"timestamps.txt": "" if extra["empty_ts"] else sep.join(ts) + sep}
    for k, d in enumerate(data):
        if extra["drop_file"] != k:
            files[f"data/{k:010d}.txt"] = d.replace("\n", sep) + sep
    if extra["extra_file"]:
        files[f"data/{len(data) + 3:010d}.txt"] = data[0] + sep
    if layout.startswith("zip"):
        zp = root / "drive.zip"
        with zipfile.ZipFile(zp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for rel, txt in files.items():
                z.writestr(f"2011_09_26/2011_09_26_drive_0013_sync/oxts/{rel}", txt.encode("utf-8", "surrogatepass"))
        if layout == "zip_damaged":
            b = bytearray(zp.read_bytes())
            rng = np.random.default_rng(seed)
            if rng.random() < 0.5:
                for off in rng.integers(0, len(b), size=rng.integers(1, 4)):
                    b[off] ^= int(rng.integers(1, 256))
            else:
                b = b[:int(rng.integers(0, len(b)))]
            zp.write_bytes(bytes(b))
        return zp
    oxts = root / "drive" / "oxts"
    (oxts / "data").mkdir(parents=True)
    for rel, txt in files.items():
        (oxts / rel).write_bytes(txt.encode("utf-8", "surrogatepass"))
    return oxts if layout == "oxts_folder" else root / "drive"


def _check_loaded(k, ts, data, extra, root):
    r = k.report
    n = len(k.imu)
    assert n >= 2 and r.n_returned == n == len(k.reference) == len(k.t_ns) == len(k.frames) == len(k.raw)
    # counts add up: every frame read is returned or counted as dropped
    assert r.n_read == len(ts) and r.n_read - r.n_returned == sum(r.counts[k] for k in kitti.DROPPED_KINDS)
    assert np.all(np.diff(k.t_ns) > 0) and np.all(np.diff(k.imu.t) > 0) and np.all(np.isfinite(k.imu.t))
    assert k.imu.gyro.shape == k.imu.accel.shape == (n, 3) and k.reference.lla.shape == (n, 3)
    for a in (k.imu.gyro, k.imu.accel, k.reference.lla, k.reference.v_n, k.reference.rpy, k.raw):
        assert np.all(np.isfinite(a))
    assert np.all(np.abs(k.reference.lla[:, :2]) <= np.pi)
    # the rows are the files' rows (original frame numbers), converted FLU -> FRD
    for row, f in zip(k.raw, k.frames):
        assert np.array_equal(row, np.array(data[f].split(), dtype=float))
    ix = kitti._IX
    assert np.array_equal(k.imu.accel, k.raw[:, [ix["ax"], ix["ay"], ix["az"]]] * [1, -1, -1])
    assert np.array_equal(k.imu.gyro, k.raw[:, [ix["wx"], ix["wy"], ix["wz"]]] * [1, -1, -1])
    # time stamps are the file's, except the ones the report says were repaired
    orig = np.array([kitti.parse_timestamp_ns(ts[f]) for f in k.frames])
    assert np.count_nonzero(orig != k.t_ns) <= r.counts["timestamp_repaired"]
    assert np.allclose(k.imu.t, k.t_ns * 1e-9, rtol=0, atol=1e-6)


def _read(path, root):
    try:
        k = kitti.read_oxts(path)
        event("loaded" + (" (repaired/dropped)" if k.report.counts else ""))
        return k
    except (InputError, ConfigError) as e:
        event(f"InputError field={e.field}")
        assert isinstance(e, InputError) and e.message
        assert e.source and str(root) in e.source, e
        rel = e.source.rsplit("/", 1)[-1]
        if rel.endswith(".txt") and "missing" not in e.message and "no time stamp" not in e.message \
                and "damaged zip" not in e.message:
            assert e.line is not None and e.line >= 1, e
        return None


@needs_sample
@FUZZ
@given(mutated_drive())
def test_kitti_mutated(case):
    ts, data, extra, layout, seed = case
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        path = _write(root, ts, data, extra, layout, seed)
        k = _read(path, root)
        if k is not None:
            _check_loaded(k, ts, data, extra, root)


@needs_sample
@FUZZ
@given(st.binary(max_size=400), st.sampled_from(["timestamps.txt", "data/0000000003.txt", "zip"]))
def test_kitti_random_bytes(blob, where):
    ts, data = SAMPLE
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if where == "zip":
            path = root / "drive.zip"
            path.write_bytes(b"PK\x03\x04" + blob)
        else:
            path = _write(root, ts, data, {"crlf": False, "drop_file": None, "extra_file": False,
                                           "empty_ts": False}, "folder", 0)
            (path / "oxts" / where).write_bytes(blob)
        _read(path, root)


@needs_sample
def test_kitti_unmutated_sample_reads():
    ts, data = SAMPLE
    with tempfile.TemporaryDirectory() as tmp:
        for layout in ("folder", "zip"):
            root = Path(tmp) / layout
            root.mkdir()
            ext = {"crlf": layout == "zip", "drop_file": None, "extra_file": False, "empty_ts": False}
            k = kitti.read_oxts(_write(root, ts, data, ext, layout, 0))
            assert len(k.imu) == N_FRAMES and k.report.counts == {} and k.variant == "sync"
            _check_loaded(k, ts, data, ext, root)


# --- regressions of bugs the fuzzing found --------------------------------------------------
@needs_sample
def test_timestamp_beyond_int64_nanoseconds_is_input_error(tmp_path):
    """Year 9999 overflowed the int64 nanosecond array (OverflowError, not InputError)."""
    ts, data = list(SAMPLE[0]), SAMPLE[1]
    ts[3] = "9999-09-26 13:02:25.594360375"
    p = _write(tmp_path, ts, data, {"crlf": False, "drop_file": None, "extra_file": False, "empty_ts": False},
               "folder", 0)
    with pytest.raises(InputError) as e:
        kitti.read_oxts(p)
    assert e.value.line == 4 and e.value.field == "timestamp" and e.value.source.endswith("timestamps.txt")


@needs_sample
@pytest.mark.parametrize("damage", ["crc", "name", "central_directory"])
def test_damaged_zip_is_input_error(tmp_path, damage):
    """A zip with a bad CRC, a local header that disagrees with the directory, or a broken
    central directory raised zipfile.BadZipFile."""
    ts, data = SAMPLE
    zp = _write(tmp_path, ts, data, {"crlf": False, "drop_file": None, "extra_file": False, "empty_ts": False},
                "zip", 0)
    b = bytearray(zp.read_bytes())
    with zipfile.ZipFile(zp) as z:
        info = z.infolist()[1]
    if damage == "crc":
        b[info.header_offset + 30 + len(info.filename) + 2] ^= 0xFF          # compressed payload
    elif damage == "name":
        b[info.header_offset + 30 + 3] ^= 0x01                              # local file name
    else:
        b = b[:200] + b[-300:]
    zp.write_bytes(bytes(b))
    with pytest.raises(InputError) as e:
        kitti.read_oxts(zp)
    assert str(zp) in e.value.source and "damaged zip" in e.value.message
