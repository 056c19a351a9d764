"""Hostile inputs to every reader (issue #13: unbounded memory from small inputs, unsafe
file kinds, zip/bz2/lz4/Parquet bombs, over-long tokens, the UTF-8 byte-order mark).

Every input is generated here in ``tmp_path``: sparse files (no disk blocks), zip members
and bag chunks built from repeated compressed blocks (a few MB that inflate to GiB), a
Parquet file of constant columns. A refusal is checked in a bounded child process
(:mod:`_harness`): exit 2, one line on stderr, no traceback, peak RSS <= 500 MB, <= 10 s.
To keep the suite fast, several cases share one child (:func:`refuse_all`): each case must
raise a terranav error within the per-case time bound, its message must be one line of at
most ``MAX_MSG`` characters, and the child's peak memory covers all of them.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from _harness import MAX_WALL_S, assert_refused, run_cli, run_python

sys.path.insert(0, str(Path(__file__).parent))
import _ros1_forge as forge  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("TERRANAV_SHARED", REPO.parent / "shared")) / "data"
SYNC = SHARED / "kitti_raw_2011_09_26_drive_0013_sync"
COMMA = SHARED / "comma2k19_example_segment"
MAX_MSG = 400          #: longest acceptable error line of one case [characters]
GIB = 1 << 30

pytestmark = pytest.mark.skipif(not SYNC.is_dir() or not COMMA.is_dir(), reason="shared data missing")

_DRIVER = r'''
import json, sys, time
from terranav.core.exceptions import TerranavError
cases = json.loads(sys.argv[1])
out = []
for name, code in cases:
    t0 = time.monotonic()
    try:
        exec(code, {})
    except TerranavError as e:
        out.append([name, str(e), time.monotonic() - t0])
        continue
    out.append([name, None, time.monotonic() - t0])
print(json.dumps(out))
last = out[-1][1] or "no error"
sys.stderr.write("terranav: error: " + last.replace("\n", " ") + "\n")
sys.exit(2)
'''


def refuse_all(cases: list[tuple[str, str, str]], cwd) -> dict:
    """Run ``(name, python code, expected substring)`` cases in one bounded child; every
    case must raise a terranav error. Returns {name: message}."""

    from _harness import _env, _wait4_run

    payload = json.dumps([[n, c] for n, c, _ in cases])
    o = _wait4_run([sys.executable, "-c", _DRIVER, payload], cwd, _env())
    assert_refused(o)
    res = {n: (m, dt) for n, m, dt in json.loads(o.stdout)}
    msgs = {}
    for name, _, want in cases:
        msg, dt = res[name]
        assert msg is not None, f"{name}: no error raised"
        assert "\n" not in msg and len(msg) <= MAX_MSG, f"{name}: message of {len(msg)} characters: {msg[:500]}"
        assert dt <= MAX_WALL_S, f"{name}: {dt:.1f} s"
        assert want.lower() in msg.lower(), f"{name}: {want!r} not in {msg!r}"
        msgs[name] = msg
    return msgs


def sparse(path: Path, head: bytes, size: int, tail: bytes = b"") -> Path:
    """A file of ``size`` bytes: ``head``, a hole of NUL bytes (no disk blocks), ``tail``."""
    with open(path, "wb") as f:
        f.write(head)
        f.truncate(size - len(tail))
        f.seek(size - len(tail))
        f.write(tail)
    assert os.stat(path).st_blocks * 512 < len(head) + len(tail) + (1 << 20)    # really sparse
    return path


def kitti_copy(tmp_path: Path) -> Path:
    d = tmp_path / "drive"
    shutil.copytree(SYNC / "oxts", d / "oxts")
    return d


def _call(expr: str) -> str:
    return f"from terranav.io import kitti, nmea, table, comma2k19, cpet, kfgins, rosbag, writers\n{expr}\n"


NMEA_GGA = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\n"


# --- unbounded memory from small text inputs -----------------------------------------------
def test_sparse_files_and_nul_tokens(tmp_path):
    """1 GiB sparse timestamps.txt ("2011-" then NULs), 256 MiB NUL tokens in a KITTI, NMEA
    and CSV field, a 1 GiB sparse KF-GINS file: before, 23.7 GB / 6.6 GB and a 1 GB stderr
    line; now refused after reading at most one 1 MiB chunk."""
    d1 = kitti_copy(tmp_path / "a")
    sparse(d1 / "oxts" / "timestamps.txt", b"2011-", GIB)
    d2 = kitti_copy(tmp_path / "b")
    line = (d2 / "oxts/data/0000000007.txt").read_bytes()
    cut = line.index(b" ") + 1
    sparse(d2 / "oxts/data/0000000007.txt", line[:cut], 256 << 20, line[cut:])
    nm = sparse(tmp_path / "log.nmea", NMEA_GGA.encode() + b"$GPGGA,123520,", 256 << 20, b",N*00\n")
    imu = (COMMA / "imu.csv").read_bytes()
    k = imu.index(b"\n", 2000) + 1
    csv = sparse(tmp_path / "imu.csv", imu[:k] + b"1.0,", 256 << 20, imu[k:])
    tab = sparse(tmp_path / "odo.csv", b"t,v\n0.0,1.0\n0.1,", 256 << 20, b"\n")
    kf = sparse(tmp_path / "imu.txt", b"", GIB)
    msgs = refuse_all([
        ("kitti_ts", _call(f"kitti.read_oxts({str(d1)!r})"), "exceeds the limit"),
        ("kitti_token", _call(f"kitti.read_oxts({str(d2)!r})"), "0000000007.txt"),
        ("nmea_token", _call(f"nmea.read_nmea({str(nm)!r})"), "NUL byte"),
        ("comma_token", _call(f"comma2k19.read_imu({str(csv)!r})"), "NUL byte"),
        ("table_token", _call(f"table.read_mapped({str(tab)!r}, table.TableSpec(kind='odometer', "
                              "columns={'t': 't', 'speed': 'v'}))"), "NUL byte"),
        ("kfgins_sparse", _call(f"kfgins.read_imu({str(kf)!r})"), "NUL byte"),
    ], tmp_path)
    assert "line 3" in msgs["table_token"] and "line 2" in msgs["nmea_token"]


def test_long_tokens_quoted_at_most_80_characters(tmp_path):
    """A 100 000-character bad token in a KITTI, NMEA, CSV and mapped-table field is quoted
    with at most 80 of its characters (before: repr() of the whole token)."""
    from terranav.core.exceptions import InputError
    from terranav.io import comma2k19, kitti, nmea, table

    tok = "x" * 100_000
    d = kitti_copy(tmp_path)
    p = d / "oxts/data/0000000002.txt"
    parts = p.read_text().split()
    parts[4] = tok[:10_000]                               # the data-file cap is 16 KiB
    p.write_text(" ".join(parts) + "\n")
    imu = (COMMA / "imu.csv").read_text().splitlines()
    imu[5] = tok + imu[5][imu[5].index(","):]
    tab = f"t,v\n0.0,1.0\n0.1,{tok}\n"
    body = f"GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,{'9' * 2000},M,46.9,M,,"
    calls = [
        (lambda: kitti.read_oxts(d), "(10000 characters)"),
        (lambda: nmea.read_nmea("x.nmea", text=nmea.make_sentence(body) + "\n"), "(2000 characters)"),
        (lambda: comma2k19.read_imu("imu.csv", text="\n".join(imu) + "\n"), "(100000 characters)"),
        (lambda: table.read_mapped("t.csv", table.TableSpec(kind="odometer", columns={"t": "t", "speed": "v"}),
                                   text=tab), "not a number"),
    ]
    for call, want in calls:
        with pytest.raises(InputError) as ei:
            call()
        msg = str(ei.value)
        assert want in msg and len(msg) < 300, msg
        assert "x" * 81 not in msg and "9" * 81 not in msg, msg


def test_line_longer_than_the_limit_names_its_line(tmp_path):
    """The bounded line reader: a 300 KiB line in the middle of a table is refused at its
    line number with an excerpt; lines up to the limit still read."""
    from terranav.core.exceptions import InputError
    from terranav.io import _common, comma2k19

    imu = (COMMA / "imu.csv").read_bytes().splitlines(keepends=True)
    bad = imu[:40] + [b"1.0," + b"7" * (300 << 10) + b"\n"] + imu[40:]
    p = tmp_path / "imu.csv"
    p.write_bytes(b"".join(bad))
    with pytest.raises(InputError, match=r"line 41: line longer than 262144 bytes \(starts '1\.0,7777") as ei:
        comma2k19.read_imu(p)
    assert len(str(ei.value)) < 300
    ok = b"a" * (_common.MAX_LINE_BYTES - 1) + b"\nb\n"
    assert _common.read_text("ok.txt", ok)[0].endswith("\nb\n")
    with pytest.raises(InputError, match="line 2: line longer"):
        _common.read_text("bad.txt", b"a\n" + b"b" * (_common.MAX_LINE_BYTES + 1))


# --- zip bombs ---------------------------------------------------------------------------------
def _deflate_bomb(n_mib: int) -> bytes:
    """Raw deflate data inflating to ``n_mib`` MiB of zeros, about 1 KB per MiB: one
    full-flushed block of 1 MiB (the window is reset, so the same bytes can repeat)."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    blk = c.compress(b"\0" * (1 << 20)) + c.flush(zlib.Z_FULL_FLUSH)
    return blk * n_mib + b"\x03\x00"                    # an empty final block


def _write_zip(path: Path, members: list) -> None:
    """A zip of ``(name, stored bytes, method, declared uncompressed size)`` members (CRC 0
    for the bombs: they are refused before the end where the CRC is checked)."""
    out = bytearray()
    central = bytearray()
    for name, data, method, size in members:
        nb = name.encode()
        crc = zlib.crc32(data) if method == 0 else 0
        off = len(out)
        out += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, crc, len(data), size, len(nb), 0)
        out += nb + data
        central += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, method, 0, 0x21, crc, len(data), size,
                               len(nb), 0, 0, 0, 0, 0, off) + nb
    cd_off = len(out)
    out += central
    out += struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(central), cd_off, 0)
    path.write_bytes(bytes(out))


def _drive_members(prefix="2011_09_26/2011_09_26_drive_0013_sync/oxts/"):
    mem = [(prefix + "timestamps.txt", (SYNC / "oxts/timestamps.txt").read_bytes())]
    for p in sorted((SYNC / "oxts/data").glob("*.txt")):
        mem.append((prefix + "data/" + p.name, p.read_bytes()))
    return [(n, b, 0, len(b)) for n, b in mem]


def test_kitti_zip_bombs(tmp_path):
    """2 MB -> 2 GiB data member (declared), 6 MB -> 6 GiB member declaring 250 bytes, 1 MB ->
    1 GiB timestamps.txt: before 4.3-13.5 GB and a MemoryError traceback; now refused by
    the declared size, or -- a member lying about its size -- after inflating at most its
    declared size (zipfile stops there; the CRC then fails)."""
    base = _drive_members()
    z = {}
    for key, idx, n_mib, declared in (("data_2g", 5, 2048, 2 * GIB - 1), ("data_6g_lie", 9, 6144, 250),
                                      ("ts_1g", 0, 1024, GIB)):
        mem = list(base)
        mem[idx] = (mem[idx][0], _deflate_bomb(n_mib), 8, declared)
        z[key] = tmp_path / f"{key}.zip"
        _write_zip(z[key], mem)
    assert z["data_6g_lie"].stat().st_size < 7 << 20
    ok = tmp_path / "ok.zip"
    _write_zip(ok, base)
    from terranav.io import kitti

    assert len(kitti.read_oxts(ok).t_ns) == 144              # the forged zip itself is readable
    refuse_all([
        ("data_2g", _call(f"kitti.read_oxts({str(z['data_2g'])!r})"), "declares 2147483647 bytes"),
        ("data_6g_lie", _call(f"kitti.read_oxts({str(z['data_6g_lie'])!r})"), "damaged zip member"),
        ("ts_1g", _call(f"kitti.read_oxts({str(z['ts_1g'])!r})"), "timestamps.txt"),
    ], tmp_path)


# --- ROS 1 bags ----------------------------------------------------------------------------------
def test_ros1_bag_bombs(tmp_path):
    """An 11 KB bz2 bag whose frame_id inflates to 1 GiB (declared honestly, and declaring
    4 KiB), and a million IMU messages in 20 MB of lz4 chunks: before 10.5 GB and 2.6 GB;
    now refused from the index before anything is inflated, or when a chunk inflates past
    its declared size."""
    ts, msgdef, md5 = forge.imu_typeinfo()
    honest, lying, many = tmp_path / "bomb.bag", tmp_path / "bomb_lie.bag", tmp_path / "many.bag"
    forge.frame_id_bomb(ts, honest, GIB)
    forge.frame_id_bomb(ts, lying, GIB, declared_size=4096)
    forge.many_messages(ts, many)
    assert honest.stat().st_size < 16 << 10 and many.stat().st_size < 24 << 20
    ok = tmp_path / "ok.bag"                                   # the forge writes readable bags
    t = 1_600_000_000 * 10**9 + np.arange(300) * 10_000_000
    forge.write_bag(ok, [forge.imu_chunk(ts, t[:100]), forge.imu_chunk(ts, t[100:200], "lz4"),
                         forge.imu_chunk(ts, t[200:], "none")], msgdef=msgdef, md5=md5)
    from terranav.io import rosbag

    got = rosbag.read_bag(ok).imu                              # through the bounded decompressors
    assert len(got.t) == 300 and np.allclose(got.t - got.t[0], np.arange(300) * 0.01)
    refuse_all([
        ("frame_id_1g", _call(f"rosbag.read_bag({str(honest)!r})"), "more than the limit of 268435456"),
        ("frame_id_lie", _call(f"rosbag.read_bag({str(lying)!r})"), "inflates beyond its declared 4096"),
        ("million", _call(f"rosbag.read_bag({str(many)!r})"), "compression bomb"),
    ], tmp_path)


def _mcap_zstd_bomb(dst: Path, src_bag: Path, inflated: int, declared: int) -> Path:
    """A ROS 2 bag folder: ``src_bag``'s metadata.yaml and an MCAP file holding one zstd
    chunk that inflates to ``inflated`` bytes and declares ``declared``."""
    try:
        from compression import zstd
    except ImportError:
        from backports import zstd
    dst.mkdir()
    shutil.copy(src_bag / "metadata.yaml", dst / "metadata.yaml")
    name = next(p.name for p in src_bag.iterdir() if p.suffix == ".mcap")
    c = zstd.ZstdCompressor()
    block = b"\0" * (1 << 20)
    data = b"".join(c.compress(block) for _ in range(inflated >> 20)) + c.flush()

    def rec(op, body):
        return struct.pack("<BQ", op, len(body)) + body

    def s(x):
        return struct.pack("<I", len(x)) + x

    chunk = struct.pack("<QQQI", 0, 1, declared, 0) + s(b"zstd") + struct.pack("<Q", len(data)) + data
    magic = b"\x89MCAP0\r\n"
    (dst / name).write_bytes(magic + rec(0x01, s(b"ros2") + s(b"forge")) + rec(0x06, chunk)
                             + rec(0x0F, struct.pack("<I", 0)) + rec(0x02, struct.pack("<QQI", 0, 0, 0)) + magic)
    return dst


def test_ros2_mcap_bombs(tmp_path):
    """A 33 KB MCAP bag whose zstd chunk inflates to 1 GiB, declared honestly and declaring
    4 KiB: before, rosbags inflated it whole (peak RSS 2289 MB, then 'Chunk size mismatch');
    now refused from the chunk header, or when the chunk inflates past its declared size."""
    sys.path.insert(0, str(Path(__file__).parents[1]))
    from test_fuzz_rosbag import _write_bag

    ok = tmp_path / "ok_bag"
    _write_bag(ok, "mcap")
    from terranav.io import rosbag

    assert len(rosbag.read_bag(ok).imu.t) > 0                 # a real MCAP bag reads as before
    honest = _mcap_zstd_bomb(tmp_path / "honest", ok, GIB, GIB)
    lying = _mcap_zstd_bomb(tmp_path / "lying", ok, GIB, 4096)
    assert sum(p.stat().st_size for p in lying.iterdir()) < 64 << 10
    refuse_all([
        ("mcap_1g", _call(f"rosbag.read_bag({str(honest)!r})"), "more than the limit of 268435456"),
        ("mcap_lie", _call(f"rosbag.read_bag({str(lying)!r})"), "inflates beyond its declared 4096"),
    ], tmp_path)


def test_ros1_bag_messages_kept_as_columns(tmp_path):
    """Memory per message: 40 000 distinct IMU messages (uncompressed chunks, a 15 MB bag)
    add at most 50 MB to the peak RSS of the child over reading a 300-message bag (measured
    before the change: about 2.5 KB per message, i.e. ~100 MB; now ~0.5 KB)."""
    ts, msgdef, md5 = forge.imu_typeinfo()
    n = 40_000
    t = 1_600_000_000 * 10**9 + np.arange(n, dtype=np.int64) * 5_000_000
    p = forge.imu_message(ts, int(t[0]))
    rec = forge.message_record(0, int(t[0]), len(p)) + p
    L = len(rec)
    tpos = rec.index(struct.pack("<II", int(t[0]) // 10**9, 0))       # the record header's time
    spos = len(rec) - len(p) + 4                                       # header.stamp in the payload
    chunks = []
    for part in np.array_split(t, 8):
        raw = np.tile(np.frombuffer(rec, np.uint8), len(part)).reshape(len(part), L)
        for pos in (tpos, spos):
            raw[:, pos:pos + 4] = (part // 10**9).astype("<u4").view(np.uint8).reshape(-1, 4)
            raw[:, pos + 4:pos + 8] = (part % 10**9).astype("<u4").view(np.uint8).reshape(-1, 4)
        idx = np.column_stack([part // 10**9, part % 10**9, np.arange(len(part)) * L]).astype("<u4")
        chunks.append({"data": raw.tobytes(), "compression": "none", "size": raw.size, "index": idx})
    big, small = tmp_path / "long.bag", tmp_path / "short.bag"
    forge.write_bag(big, chunks, msgdef=msgdef, md5=md5)
    forge.write_bag(small, [forge.imu_chunk(ts, t[:300], "none")], msgdef=msgdef, md5=md5)
    o = run_python("import resource\nfrom terranav.io import rosbag\n"
                   f"a = rosbag.read_bag({str(small)!r})\n"
                   "r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
                   f"b = rosbag.read_bag({str(big)!r})\n"
                   "r1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
                   "print(len(a.imu.t), len(b.imu.t), b.imu.t[-1] - b.imu.t[0], (r1 - r0) / 1024)", tmp_path)
    assert o.returncode == 0, o.describe()
    n_a, n_b, span, extra_mb = o.stdout.split()
    assert (int(n_a), int(n_b)) == (300, n) and abs(float(span) - (n - 1) * 0.005) < 1e-6
    assert float(extra_mb) < 50.0, o.describe()


# --- Parquet -----------------------------------------------------------------------------------
def test_parquet_bombs(tmp_path):
    """A 1 MB Parquet file declaring 1e8 rows (before: 8.9 GB) and a timestamp in year 9999
    (before: an ArrowInvalid traceback)."""
    import datetime as dt

    import pyarrow as pa
    import pyarrow.parquet as pq

    big = tmp_path / "big.parquet"
    b = pa.table({"t": pa.array(np.zeros(10_000_000)), "v": pa.array(np.zeros(10_000_000))})
    with pq.ParquetWriter(big, b.schema, use_dictionary=False, compression="zstd") as w:
        for _ in range(10):
            w.write_table(b)
    assert big.stat().st_size < 2 << 20 and pq.ParquetFile(big).metadata.num_rows == 100_000_000
    y = tmp_path / "y9999.parquet"
    stamps = pa.array([dt.datetime(2020, 1, 1), dt.datetime(2020, 1, 1, 0, 0, 1), dt.datetime(9999, 1, 1)],
                      type=pa.timestamp("us"))
    pq.write_table(pa.table({"t": stamps, "v": pa.array([1.0, 2.0, 3.0])}), y)
    spec = "table.TableSpec(kind='odometer', columns={'t': 't', 'speed': 'v'}"
    refuse_all([
        ("rows_1e8", _call(f"table.read_mapped({str(big)!r}, {spec}))"), "declare 100000000 rows"),
        ("year_9999", _call(f"table.read_mapped({str(y)!r}, {spec}, units={{'t': 'iso8601'}}))"),
         "line 3, field 't': time stamp outside the years 1678..2262"),
    ], tmp_path)


# --- file kinds: devices, FIFOs, loops, links ------------------------------------------------------
def test_devices_fifos_loops_and_links(tmp_path):
    """Symlinks to /dev/zero and /dev/urandom (before: 4.9 GB then MemoryError), a FIFO
    (before: hung forever), a symlink loop (before: an OSError traceback): refused up front
    without opening them. A symlink to /etc/passwd is refused without echoing its text."""
    d = kitti_copy(tmp_path / "k")
    (d / "oxts/data/0000000004.txt").unlink()
    (d / "oxts/data/0000000004.txt").symlink_to("/dev/zero")
    zero_csv = tmp_path / "zero.csv"
    zero_csv.symlink_to("/dev/zero")
    rnd = tmp_path / "rnd.nmea"
    rnd.symlink_to("/dev/urandom")
    fifo_csv, fifo_bag, fifo_nmea = tmp_path / "fifo.csv", tmp_path / "fifo.bag", tmp_path / "fifo.nmea"
    ros2 = tmp_path / "ros2_bag"
    ros2.mkdir()
    for f in (fifo_csv, fifo_bag, fifo_nmea, ros2 / "metadata.yaml"):
        os.mkfifo(f)
    loop = tmp_path / "loop.csv"
    loop.symlink_to(loop)
    dl = kitti_copy(tmp_path / "l")
    (dl / "oxts/timestamps.txt").unlink()
    (dl / "oxts/timestamps.txt").symlink_to(dl / "oxts/timestamps.txt")
    pw = {}
    for name in ("pw.csv", "pw.nmea", "pw.txt"):
        pw[name] = tmp_path / name
        pw[name].symlink_to("/etc/passwd")
    dp = kitti_copy(tmp_path / "p")
    (dp / "oxts/timestamps.txt").unlink()
    (dp / "oxts/timestamps.txt").symlink_to("/etc/passwd")
    odo = "table.TableSpec(kind='odometer', columns={'t': 't', 'speed': 'v'})"
    msgs = refuse_all([
        ("kitti_devzero", _call(f"kitti.read_oxts({str(d)!r})"), "is a device"),
        ("csv_devzero", _call(f"comma2k19.read_imu({str(zero_csv)!r})"), "is a device"),
        ("nmea_urandom", _call(f"nmea.read_nmea({str(rnd)!r})"), "is a device"),
        ("fifo_table", _call(f"table.read_mapped({str(fifo_csv)!r}, {odo})"), "FIFO"),
        ("fifo_bag", _call(f"rosbag.read_bag({str(fifo_bag)!r})"), "FIFO"),
        ("fifo_nmea", _call(f"nmea.read_nmea({str(fifo_nmea)!r})"), "FIFO"),
        ("fifo_ros2", _call(f"rosbag.read_bag({str(ros2)!r})"), "metadata.yaml: is a FIFO"),
        ("loop_csv", _call(f"cpet.read_imu({str(loop)!r})"), "symbolic link loop"),
        ("loop_kitti", _call(f"kitti.read_oxts({str(dl)!r})"), "symbolic link loop"),
        ("pw_comma", _call(f"comma2k19.read_ground_truth({str(pw['pw.csv'])!r})"), "not the expected header"),
        ("pw_table", _call(f"table.read_mapped({str(pw['pw.csv'])!r}, {odo})"), "not this table's header"),
        ("pw_nmea", _call(f"nmea.read_nmea({str(pw['pw.nmea'])!r})"), "not an NMEA sentence"),
        ("pw_kfgins", _call(f"kfgins.read_gnss({str(pw['pw.txt'])!r})"), "line 1"),
        ("pw_kitti", _call(f"kitti.read_oxts({str(dp)!r})"), "timestamps.txt, line 1"),
        ("pw_solution", _call(f"writers.read_csv({str(pw['pw.csv'])!r})"), "header must start with"),
    ], tmp_path)
    secret = Path("/etc/passwd").read_text().splitlines()[0]
    for name in ("pw_comma", "pw_table", "pw_nmea", "pw_kfgins", "pw_kitti", "pw_solution"):
        assert secret[:12] not in msgs[name], msgs[name]


def test_cli_refuses_a_sparse_timestamps_file(tmp_path):
    """End to end through the command line: the 1 GiB sparse timestamps.txt of a drive to
    convert (the FIFO, device and loop cases above go through the same readers)."""
    d = kitti_copy(tmp_path)
    sparse(d / "oxts" / "timestamps.txt", b"2011-", GIB)
    line = assert_refused(run_cli(["convert", str(d), str(tmp_path / "o.csv")], tmp_path),
                          contains="exceeds the limit")
    assert line.startswith("terranav: error:") and "timestamps.txt" in line
    assert not (tmp_path / "o.csv").exists()


# --- the UTF-8 byte-order mark -----------------------------------------------------------------
def test_utf8_bom_accepted_by_every_text_reader(tmp_path):
    """Before: accepted by the table and KF-GINS readers, refused by KITTI, NMEA, comma2k19
    and CPET. Now every text reader reads a file with a BOM exactly like the file without."""
    from terranav.io import comma2k19, cpet, kfgins, kitti, nmea, table

    bom = b"\xef\xbb\xbf"

    def with_bom(src: Path, name: str) -> Path:
        p = tmp_path / name
        p.write_bytes(bom + src.read_bytes())
        return p

    d = kitti_copy(tmp_path)
    for rel in ("timestamps.txt", "data/0000000000.txt"):
        f = d / "oxts" / rel
        f.write_bytes(bom + f.read_bytes())
    a, b = kitti.read_oxts(SYNC), kitti.read_oxts(d)
    assert np.array_equal(a.raw, b.raw) and np.array_equal(a.t_ns, b.t_ns)
    a, _ = comma2k19.read_imu(COMMA / "imu.csv")
    b, _ = comma2k19.read_imu(with_bom(COMMA / "imu.csv", "imu.csv"))
    assert np.array_equal(a.accel, b.accel) and np.array_equal(a.t, b.t)
    cp = SHARED / "cpet_planetary_rover_run3" / "gps.csv"
    a, _ = cpet.read_gps(cp)
    b, _ = cpet.read_gps(with_bom(cp, "gps.csv"))
    assert np.array_equal(a.lla, b.lla)
    text = "".join(nmea.make_sentence(f"GPGGA,1235{s:02d},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") + "\n"
                   for s in range(10))
    a = nmea.read_nmea("a.nmea", text=text)
    (tmp_path / "b.nmea").write_bytes(bom + text.encode())
    b = nmea.read_nmea(tmp_path / "b.nmea")
    assert np.array_equal(a.gnss.lla, b.gnss.lla) and np.array_equal(a.gnss.t, b.gnss.t)
    tab = "t,v\n0.0,1.0\n0.1,1.5\n0.2,2.0\n"
    spec = table.TableSpec(kind="odometer", columns={"t": "t", "speed": "v"})
    (tmp_path / "o.csv").write_bytes(bom + tab.encode())
    assert np.array_equal(table.read_mapped(tmp_path / "o.csv", spec)[0].speed,
                          table.read_mapped("o.csv", spec, text=tab)[0].speed)
    g = "".join(f"{100.0 + k} 30.5 114.3 20.0 1.0 1.0 2.0\n" for k in range(5))
    (tmp_path / "g.txt").write_bytes(bom + g.encode())
    assert np.array_equal(kfgins.read_gnss(tmp_path / "g.txt")[0].lla, kfgins.read_gnss("g.txt", text=g)[0].lla)
