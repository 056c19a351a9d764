"""ROS1 (``.bag``) and ROS2 (bag folder, sqlite3 or mcap) recordings -> terranav streams,
read with the :mod:`rosbags` package (no ROS installation needed).

Supported message types (ROS1 and ROS2 names are the same after rosbags' normalisation):

=============================================  ===============================================
``sensor_msgs/msg/Imu``                        :attr:`BagStreams.imu` (``ImuData``, rates) and
                                               ``imu_orientation`` (the sensor's own estimate)
``sensor_msgs/msg/NavSatFix``                  :attr:`BagStreams.gnss` (``GnssData``)
``nav_msgs/msg/Odometry``                      :attr:`BagStreams.odometer` (forward speed =
                                               ``twist.twist.linear.x``) and ``odom_pose``
``geometry_msgs/msg/TwistStamped``,            :attr:`BagStreams.odometer` (``linear.x``)
``geometry_msgs/msg/TwistWithCovarianceStamped``
=============================================  ===============================================

Topics are chosen by message type when not given; two topics of the same type are
ambiguous and raise an InputError listing them (give ``imu_topic=`` etc.).

Frames (ROS REP 103 / REP 145)
------------------------------
* The IMU data stay in the **message's own frame** (``header.frame_id``, e.g. ``imu_link``)
  unless a conversion is asked for: ``imu_mount_rpy_deg`` rotates sensor vectors into the
  body frame (``v_body = Rz(yaw) Ry(pitch) Rx(roll) v_sensor``, the
  ``static_transform_publisher ... yaw pitch roll`` of the sensor in ``base_link``) and
  ``imu_axes = "flu"`` then converts the ROS body convention (x forward, y left, z up) to
  terranav's FRD with ``(x, -y, -z)``. Nothing is rotated silently: the report says which
  frame the returned vectors are in. (The run configuration's ``inputs.imu.rotation_deg``
  does the same job on the raw frame in FRD terms.)
* NavSatFix ``position_covariance`` is row-major ENU [m^2] (REP 145): ``std_ned =
  sqrt(diag)[(1, 0, 2)]``. ``altitude`` is defined as height above the WGS-84 ellipsoid by
  the message, but drivers fed by NMEA GGA often publish the MSL altitude; the bag cannot
  tell, the report notes it. Fixes with ``status.status < 0`` (no fix) or a NaN field are
  dropped and counted; ``position_covariance_type = 0`` (unknown) needs ``gnss_std_ned``.
* ``odom_pose`` is the odometry pose in the ``odom`` frame (x, y, z [m], yaw [rad] about z
  *up*, counter-clockwise, ROS convention) -- a dead-reckoning output for comparisons, not
  a terranav navigation frame.

Time: ``time="header"`` (default) stamps each message with ``header.stamp`` (the sensor's
time); ``"bag"`` with the recording (receive) time. Both are UNIX seconds on a live system
(simulated clocks start near 0). Non-increasing stamps raise, unless ``on_time_error =
"drop"`` (exact duplicates and single out-of-sequence messages dropped, counted and listed).
Error messages name ``<bag>:<topic>``, the 1-based message index on that topic ("line")
and the message field. The IMU and odometry vectors of one topic must all be in one frame
(``header.frame_id``, and ``child_frame_id`` of Odometry): a message in another frame raises.
"""

from __future__ import annotations

import math
import os
import stat
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core import rotation
from ..core.exceptions import InputError
from ..core.types import GnssData, ImuData, OdometerData
from ._common import (ReadReport, _os_reason, check_regular, clip, enforce_increasing, excerpt, open_regular,
                      report_gaps)

IMU_TYPES = ("sensor_msgs/msg/Imu",)
GNSS_TYPES = ("sensor_msgs/msg/NavSatFix",)
ODOM_TYPES = ("nav_msgs/msg/Odometry",)
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/TwistWithCovarianceStamped")
TF_TYPES = ("tf2_msgs/msg/TFMessage",)
#: the topics whose transforms give the IMU's mounting (the static ones first)
TF_TOPICS = ("/tf_static", "/tf")
#: the vehicle frame of ROS (REP-105): x forward, y left, z up
BASE_FRAME = "base_link"


@dataclass
class OdomPose:
    """Odometry pose in its own frame (``frame_id``, e.g. ``odom``; x, y, z [m]; ``yaw``
    [rad], counter-clockwise about z up; ``q_xyzw`` as in the message)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    q_xyzw: np.ndarray
    frame_id: str = ""
    child_frame_id: str = ""
    source: str = ""
    time_base: str = ""

    def __len__(self):
        return len(self.t)


@dataclass
class BagStreams:
    """What :func:`read_bag` found. Streams not in the bag (or not asked for) are None.

    ``reports`` maps "imu"/"gnss"/"odometer" to their :class:`ReadReport`; ``topics`` and
    ``frames`` map them to the topic and ``header.frame_id`` used; ``imu_orientation``
    (N, 4, scalar first) is the IMU's own orientation estimate in its frame (None when the
    messages mark it absent, covariance[0] = -1); ``available`` lists every topic of the bag
    with its type and message count.
    """

    imu: ImuData | None = None
    gnss: GnssData | None = None
    odometer: OdometerData | None = None
    odom_pose: OdomPose | None = None
    imu_orientation: np.ndarray | None = None
    reports: dict = field(default_factory=dict)
    topics: dict = field(default_factory=dict)
    frames: dict = field(default_factory=dict)
    available: list = field(default_factory=list)
    source: str = ""
    #: the IMU frame in ``base_link`` from the bag's /tf_static (or /tf) when it holds the chain
    #: (:func:`imu_mount_from_tf`): ``(C_base_imu, r_base_imu_m, note)``, else None
    imu_tf: tuple | None = None

    @property
    def report(self) -> ReadReport:
        """All stream reports merged into one."""
        r = ReadReport(self.source, n_read=sum(x.n_read for x in self.reports.values()),
                       n_returned=sum(x.n_returned for x in self.reports.values()))
        for x in self.reports.values():
            r.merge(x)
        return r


#: the chunks of a ROS1 bag may inflate to at most this many times their compressed size ...
BAG_EXPANSION = 32
#: ... or to this many bytes in all (small bags of constant messages compress very well)
BAG_MIN_INFLATED_BYTES = 64 << 20
#: no single chunk may inflate beyond this (rosbag's default chunk is 768 KiB)
BAG_MAX_CHUNK_BYTES = 256 << 20
#: the smallest possible ROS1 message-data record (header fields op, conn, time, plus lengths)
_ROS1_MIN_RECORD = 46


def _bounded(compression: str, limit: int, src: str, pos: int):
    """A chunk decompressor that inflates at most ``limit`` bytes and refuses more (the
    chunk's declared size may lie). Concatenated bz2 streams / lz4 frames are inflated in
    turn, as :func:`bz2.decompress` and ``lz4.frame.decompress`` do."""
    import bz2

    def new_decompressor():
        if compression == "bz2":
            return bz2.BZ2Decompressor()
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor()

    def run(data: bytes) -> bytes:
        if compression == "none":
            return bytes(data)
        out = bytearray()
        rest = bytes(data)
        try:
            while rest:
                d = new_decompressor()
                out += d.decompress(rest, max_length=limit + 1 - len(out))
                if len(out) > limit:
                    raise InputError(f"{compression} chunk at byte {pos} inflates beyond its declared {limit} bytes",
                                     src)
                if not d.eof:
                    if d.needs_input:
                        raise EOFError("compressed data end before the end-of-stream marker")
                    raise InputError(f"{compression} chunk at byte {pos} inflates beyond its declared {limit} "
                                     "bytes", src)
                rest = d.unused_data or b""
        except (OSError, ValueError, EOFError, RuntimeError) as e:
            if isinstance(e, InputError):
                raise
            raise InputError(f"damaged {compression} chunk at byte {pos} ({type(e).__name__}: {excerpt(e)})",
                             src) from None
        return bytes(out)

    return run


_MAX_RECORD_HEADER = 1 << 20     #: bytes of one ROS1 record header (its "name=value" fields)


def _ros1_record_header(f, src: str) -> dict:
    """The fields of the ROS1 record header at the current position (then its data length)."""
    b = f.read(4)
    if len(b) < 4:
        raise InputError("not a readable ROS1 bag (truncated record header)", src)
    (n,) = struct.unpack("<I", b)
    if n > _MAX_RECORD_HEADER:
        raise InputError(f"not a readable ROS1 bag (record header of {n} bytes at byte {f.tell() - 4})", src)
    h = f.read(n)
    if len(h) < n:
        raise InputError("not a readable ROS1 bag (truncated record header)", src)
    out = {}
    i = 0
    while i + 4 <= n:
        (k,) = struct.unpack_from("<I", h, i)
        name, _, val = h[i + 4:i + 4 + k].partition(b"=")
        out[name] = val
        i += 4 + k
    return out


def _field(hdr: dict, name: bytes, fmt: str, src: str, where: int):
    v = hdr.get(name)
    if v is None or len(v) != struct.calcsize(fmt):
        raise InputError(f"not a readable ROS1 bag (record at byte {where}: field {name.decode()} missing)", src)
    return struct.unpack("<" + fmt, v)[0]


def _check_chunk_sizes(pos: int, plain: bool, size: int, stored: int, src: str) -> None:
    """A chunk's declared uncompressed ``size`` at most ``BAG_MAX_CHUNK_BYTES``, and equal to
    its ``stored`` bytes when it is not compressed (``plain``)."""
    if size > BAG_MAX_CHUNK_BYTES:
        raise InputError(f"chunk at byte {pos} declares {size} bytes uncompressed, more than the limit of "
                         f"{BAG_MAX_CHUNK_BYTES} bytes", src)
    if plain and size != stored:
        raise InputError(f"uncompressed chunk at byte {pos} declares {size} bytes but holds {stored}", src)


def _check_expansion(declared: int, compressed: int, src: str) -> None:
    """All chunks together declare at most ``max(BAG_EXPANSION * compressed,
    BAG_MIN_INFLATED_BYTES)`` uncompressed bytes (else: a compression bomb)."""
    limit = max(BAG_EXPANSION * compressed, BAG_MIN_INFLATED_BYTES)
    if declared > limit:
        raise InputError(f"the chunks declare {declared} bytes uncompressed from {compressed} compressed bytes, "
                         f"more than the limit of {limit} bytes ({BAG_EXPANSION} x, at least "
                         f"{BAG_MIN_INFLATED_BYTES}): a compression bomb?", src)


def _prescan_ros1(f, src: str) -> dict:
    """Read a ROS1 bag's index before rosbags does, and refuse what cannot be a real bag.

    From the bag header, the chunk-info records, every chunk's record header and the index
    records after it (nothing is inflated): each chunk may declare at most
    ``BAG_MAX_CHUNK_BYTES`` uncompressed, all chunks together at most ``max(BAG_EXPANSION *
    their compressed bytes, BAG_MIN_INFLATED_BYTES)``, and the messages that the chunk infos
    and the index list must fit into the declared sizes (``_ROS1_MIN_RECORD`` bytes each).
    Returns ``{chunk position: (compression, declared size)}``; a file that is not a ROS1
    2.0 bag returns ``{}`` (rosbags reports it)."""
    if f.readline(64) != b"#ROSBAG V2.0\n":
        return {}
    start = f.tell()
    hdr = _ros1_record_header(f, src)
    if hdr.get(b"op") != b"\x03":
        return {}
    index_pos = _field(hdr, b"index_pos", "Q", src, start)
    conn_count = _field(hdr, b"conn_count", "I", src, start)
    chunk_count = _field(hdr, b"chunk_count", "I", src, start)
    if index_pos == 0 or chunk_count == 0:
        return {}
    f.seek(index_pos)
    for _ in range(conn_count):
        _ros1_record_header(f, src)
        (dlen,) = struct.unpack("<I", f.read(4).ljust(4, b"\0"))
        f.seek(dlen, os.SEEK_CUR)
    infos = []
    n_info_msgs = 0
    for _ in range(chunk_count):
        where = f.tell()
        hdr = _ros1_record_header(f, src)
        pos = _field(hdr, b"chunk_pos", "Q", src, where)
        count = _field(hdr, b"count", "I", src, where)
        (dlen,) = struct.unpack("<I", f.read(4).ljust(4, b"\0"))
        data = f.read(min(dlen, 8 * count))
        if len(data) < 8 * count:
            raise InputError(f"not a readable ROS1 bag (truncated chunk info at byte {where})", src)
        n_info_msgs += sum(struct.unpack(f"<{2 * count}I", data)[1::2])
        infos.append((pos, count))
    declared = compressed = n_index = 0
    out = {}
    for pos, count in infos:
        f.seek(pos)
        hdr = _ros1_record_header(f, src)
        comp = hdr.get(b"compression", b"").decode("ascii", "replace")
        size = _field(hdr, b"size", "I", src, pos)
        (datasize,) = struct.unpack("<I", f.read(4).ljust(4, b"\0"))
        if comp not in ("none", "bz2", "lz4"):
            raise InputError(f"chunk at byte {pos}: unsupported compression {excerpt(comp)}", src)
        _check_chunk_sizes(pos, comp == "none", size, datasize, src)
        declared += size
        compressed += datasize
        out[pos] = (comp, size)
        f.seek(datasize, os.SEEK_CUR)
        n_chunk_index = 0
        for _ in range(count):                  # the index records of the chunk follow it
            where = f.tell()
            ih = _ros1_record_header(f, src)
            n_chunk_index += _field(ih, b"count", "I", src, where)
            (dlen,) = struct.unpack("<I", f.read(4).ljust(4, b"\0"))
            f.seek(dlen, os.SEEK_CUR)
        if n_chunk_index * _ROS1_MIN_RECORD > size:
            raise InputError(f"chunk at byte {pos} indexes {n_chunk_index} messages, more than its declared {size} "
                             "bytes can hold", src)
        n_index += n_chunk_index
    _check_expansion(declared, compressed, src)
    n = max(n_index, n_info_msgs)
    if n * _ROS1_MIN_RECORD > declared:
        raise InputError(f"the index lists {n} messages, more than the chunks' {declared} bytes can hold", src)
    return out


_MCAP_MAGIC = b"\x89MCAP0\r\n"
_MCAP_CHUNK, _MCAP_FOOTER, _MCAP_DATA_END = 0x06, 0x02, 0x0F


def _prescan_mcap(f, src: str) -> dict:
    """Walk an MCAP file's top-level records before rosbags does (nothing is inflated) and
    refuse what cannot be a real bag: each chunk may declare at most ``BAG_MAX_CHUNK_BYTES``
    uncompressed, all chunks together at most ``max(BAG_EXPANSION * their compressed bytes,
    BAG_MIN_INFLATED_BYTES)``, compression "" / "lz4" / "zstd", and every record must lie
    inside the file. Returns ``{chunk position: (compression, declared size)}``."""
    size = os.fstat(f.fileno()).st_size
    if f.read(8) != _MCAP_MAGIC:
        raise InputError("not an MCAP file (no MCAP magic)", src)
    pos = 8
    out = {}
    declared = compressed = 0
    while pos + 9 <= size:
        f.seek(pos)
        op, length = struct.unpack("<BQ", f.read(9))
        body = pos + 9
        if body + length > size:
            raise InputError(f"MCAP record at byte {pos} ({length} bytes) runs past the end of the file", src)
        if op == _MCAP_CHUNK:
            head = f.read(28 + 4)
            if length < 40 or len(head) < 32:
                raise InputError(f"MCAP chunk at byte {pos} is too short", src)
            usize, = struct.unpack_from("<Q", head, 16)
            nlen, = struct.unpack_from("<I", head, 28)
            if nlen > 16 or 32 + nlen + 8 > length:
                raise InputError(f"MCAP chunk at byte {pos}: bad compression name length {nlen}", src)
            comp = f.read(nlen).decode("ascii", "replace")
            csize, = struct.unpack("<Q", f.read(8))
            if comp not in ("", "lz4", "zstd"):
                raise InputError(f"MCAP chunk at byte {pos}: unsupported compression {excerpt(comp)}", src)
            if 32 + nlen + 8 + csize > length:
                raise InputError(f"MCAP chunk at byte {pos}: compressed data exceed the record", src)
            _check_chunk_sizes(pos, comp == "", usize, csize, src)
            declared += usize
            compressed += csize
            out[pos] = (comp, usize)
        elif op in (_MCAP_FOOTER, _MCAP_DATA_END):
            break
        pos = body + length
    _check_expansion(declared, compressed, src)
    return out


def _bounded_mcap(compression: str):
    """rosbags' MCAP chunk decompressor for ``compression``, made to stop at the chunk's
    declared size (which :func:`_prescan_mcap` has capped): a lying size cannot inflate further."""
    def new_decompressor():
        if compression == "zstd":
            try:
                from compression import zstd
            except ImportError:
                from backports import zstd
            return zstd.ZstdDecompressor()
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor()

    def run(data: bytes, size: int) -> bytes:
        out = bytearray()
        rest = bytes(data)
        try:
            while rest:                  # concatenated frames are inflated in turn
                d = new_decompressor()
                out += d.decompress(rest, max_length=size + 1 - len(out))
                if len(out) > size or not d.eof:
                    if not d.eof and d.needs_input:
                        raise EOFError("compressed data end before the end-of-frame marker")
                    raise InputError(f"{compression} chunk inflates beyond its declared {size} bytes")
                rest = d.unused_data or b""
        except InputError:
            raise
        except Exception as e:  # zstd.ZstdError, lz4's RuntimeError, EOFError: a damaged chunk
            raise InputError(f"damaged {compression} chunk ({type(e).__name__}: {excerpt(e)})") from None
        return bytes(out)

    return run


def _guard_mcap() -> None:
    """Give rosbags' MCAP reader the bounded chunk decompressors (:func:`_bounded_mcap`). They
    inflate a valid chunk exactly as the originals (its declared size) and refuse more."""
    from rosbags.rosbag2 import storage_mcap

    for comp in ("lz4", "zstd"):
        if not getattr(storage_mcap.DECOMPRESSORS.get(comp), "_terranav_bounded", False):
            fn = _bounded_mcap(comp)
            fn._terranav_bounded = True
            storage_mcap.DECOMPRESSORS[comp] = fn


def _guard_ros1(bag, src: str, declared: dict) -> None:
    """Give every chunk of an opened rosbags ROS1 reader a decompressor that stops at the
    chunk's declared size (:func:`_bounded`): a lying header cannot inflate further."""
    from rosbags.rosbag1.reader import Chunk

    for pos, ch in list(bag.chunks.items()):
        if pos not in declared:
            raise InputError(f"chunk at byte {pos} is not in the pre-checked index", src)
        comp, size = declared[pos]
        bag.chunks[pos] = Chunk(ch.datasize, ch.datapos, _bounded(comp, size, src, pos))


def _open(path):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError("file or folder not found", str(p)) from None
    except OSError as e:
        raise InputError(_os_reason(e), str(p)) from None
    declared = {}
    if stat.S_ISDIR(st.st_mode):           # a ROS2 bag folder: its metadata and storage files
        try:
            entries = sorted(p.iterdir())
        except OSError as e:
            raise InputError(_os_reason(e), str(p)) from None
        for e in entries:
            if e.name == "metadata.yaml" or e.suffix in (".db3", ".mcap", ".yaml", ".zstd"):
                check_regular(e, "bag file")   # a FIFO would block rosbags forever
        for e in entries:
            if e.suffix == ".mcap":            # chunk sizes checked before anything is inflated
                f, _ = open_regular(e, max_bytes=None, what="bag file")
                with f:
                    try:
                        _prescan_mcap(f, str(e))
                    except (OSError, struct.error, OverflowError) as exc:
                        raise InputError(f"not a readable MCAP file ({type(exc).__name__}: {excerpt(exc)})",
                                         str(e)) from None
                _guard_mcap()
    else:
        f, _ = open_regular(p, max_bytes=None, what="bag file")   # FIFOs, devices, sockets refused unopened
        with f:
            try:
                declared = _prescan_ros1(f, str(p))
            except (OSError, struct.error, OverflowError) as e:
                raise InputError(f"not a readable ROS1 bag ({type(e).__name__}: {excerpt(e)})", str(p)) from None
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as e:  # rosbags raises its own reader errors (AnyReaderError, ReaderError, ...)
        if isinstance(e, InputError):          # a bounded decompressor refused a chunk
            raise InputError(e.message, str(p)) from None
        raise InputError(f"not a readable ROS1/ROS2 bag ({type(e).__name__}: {excerpt(e)})", str(p)) from None
    try:
        for bag in getattr(reader, "readers", ()):
            if isinstance(bag, Reader1) and bag.chunks:
                _guard_ros1(bag, str(p), declared)
    except BaseException:
        reader.close()
        raise
    return reader


def _choose(reader, types, given, stream, src):
    conns = [c for c in reader.connections if c.msgtype in types]
    if given is not None:
        sel = [c for c in reader.connections if c.topic == given]
        if not sel:
            raise InputError(f"topic {excerpt(given)} not in the bag; topics: "
                             + clip(", ".join(sorted({c.topic for c in reader.connections})), 300), src,
                             field=f"{stream}_topic")
        if sel[0].msgtype not in types:
            raise InputError(f"topic {given!r} is {sel[0].msgtype}, expected {' or '.join(types)}", src,
                             field=f"{stream}_topic")
        return sel
    topics = sorted({c.topic for c in conns})
    if len(topics) > 1:
        raise InputError(f"{len(topics)} {stream} topics ({', '.join(topics)}): choose one with {stream}_topic=", src,
                         field=f"{stream}_topic")
    return conns


class _Rows:
    """Growing columns of one topic's messages, filled one message at a time: the values a
    reader needs (float64), the header stamp and bag time (int64 ns) and frame ids (codes
    into a table of the distinct ids). At most ``BLOCK`` rows are held as Python tuples
    before they are packed into arrays: about 100 bytes per message instead of the
    deserialised message objects (a few KB each)."""

    BLOCK = 8192

    def __init__(self, width: int, n_ids: int):
        self.width = width
        self.n_ids = n_ids
        self.blocks: list = []
        self.ids: dict = {}
        self.rows: list = []
        self.times: list = []
        self.codes: list = []

    def add(self, values, stamp_ns: int, bag_ns: int, ids) -> None:
        self.rows.append(values)
        self.times.append((stamp_ns, bag_ns))
        get = self.ids.setdefault
        self.codes.append(tuple(get(f, len(self.ids)) for f in ids))
        if len(self.rows) == self.BLOCK:
            self._pack()

    def _pack(self) -> None:
        if self.rows:
            self.blocks.append((np.array(self.rows, dtype=np.float64).reshape(-1, self.width),
                                np.array(self.times, dtype=np.int64).reshape(-1, 2),
                                np.array(self.codes, dtype=np.int32).reshape(-1, self.n_ids)))
        self.rows, self.times, self.codes = [], [], []

    def finish(self):
        """``(values (N, width), stamp_ns (N,), bag_ns (N,), codes (N, n_ids), names)``."""
        self._pack()
        parts = self.blocks or [(np.empty((0, self.width)), np.empty((0, 2), np.int64),
                                 np.empty((0, self.n_ids), np.int32))]
        v = np.concatenate([x[0] for x in parts])
        ns = np.concatenate([x[1] for x in parts])
        c = np.concatenate([x[2] for x in parts])
        self.blocks = []
        return v, ns[:, 0].copy(), ns[:, 1].copy(), c, list(self.ids)


def _messages(reader, conns, src_topic, extract, width: int, n_ids: int) -> _Rows:
    """Read the messages of the connections (one topic) one at a time, keeping only
    ``extract(msg) -> (values, stamp_ns, ids)`` of each (no message objects are kept)."""
    rows = _Rows(width, n_ids)
    it = iter(reader.messages(connections=conns))
    k = 0
    while True:
        try:
            item = next(it)
        except StopIteration:
            break
        except Exception as e:  # a damaged storage file (sqlite3/apsw CorruptError, mcap record errors, ...)
            if isinstance(e, InputError):
                raise InputError(e.message, src_topic, line=k + 1) from None
            raise InputError(f"cannot read the bag storage after {k} messages ({type(e).__name__}: {excerpt(e)})",
                             src_topic, line=k + 1) from None
        conn, t_bag, raw = item
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as e:  # corrupt payloads surface as various rosbags/struct errors
            raise InputError(f"cannot deserialize the message ({type(e).__name__}: {excerpt(e)})", src_topic,
                             line=k + 1) from None
        values, stamp, ids = extract(msg)
        rows.add(values, stamp, t_bag, ids)
        k += 1
    return rows


def _stamp(msg) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _times(stamp_ns, bag_ns, time, src, report):
    ns = stamp_ns if time == "header" else bag_ns
    if time == "header" and np.any(ns == 0):
        i = int(np.argmax(ns == 0))
        raise InputError("header.stamp is zero (not set by the driver): use time='bag'", src, line=i + 1,
                         field="header.stamp")
    t = (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000).astype(np.float64) * 1e-9
    if time == "header":
        lat = (bag_ns - ns) * 1e-9
        report.note(f"time: header.stamp; recording time - stamp: median {np.median(lat) * 1e3:.1f} ms, "
                    f"range {lat.min() * 1e3:.1f}..{lat.max() * 1e3:.1f} ms")
    return t


def _time_base(t, time):
    what = "header.stamp" if time == "header" else "bag recording time"
    if t[0] > 946684800.0:
        return f"UNIX seconds ({what})"
    return f"{what} seconds (not UNIX: a simulated or boot clock)"


def _vec(v):
    return (float(v.x), float(v.y), float(v.z))


def _check_finite(arr, names, src, first_msg_line):
    bad = ~np.isfinite(arr)
    if bad.any():
        r, j = (int(x) for x in np.argwhere(bad)[0])
        raise InputError(f"non-finite value {arr[r, j]!r}", src, line=first_msg_line[r], field=names[j])


def _one_frame(codes, names, s, field):
    """Raise at the first message whose frame id differs from the first message's: the
    vectors of one stream must be in one frame (the reader cannot rotate between frames)."""
    bad = np.nonzero(codes != codes[0])[0]
    if len(bad):
        k = int(bad[0])
        raise InputError(f"frame id {excerpt(names[codes[k]])} differs from {excerpt(names[codes[0]])} of message 1: "
                         "the vectors of one topic must be in one frame", s, line=k + 1, field=field)


def _frames(codes, names) -> list:
    return sorted({names[c] for c in np.unique(codes)})


class _Topic:
    """One topic's messages as columns (:class:`_Rows`), their times and report."""

    def __init__(self, reader, conns, src, time, what: str, at_least: int, extract, width: int, n_ids: int = 1):
        self.s = f"{src}:{conns[0].topic}"
        self.rep = ReadReport(self.s)
        rows = _messages(reader, conns, self.s, extract, width, n_ids)
        self.v, self.stamp_ns, self.bag_ns, self.codes, self.names = rows.finish()
        self.n = len(self.v)
        self.rep.n_read = self.n
        if self.n < at_least:
            raise InputError(f"no {what} messages" if not self.n else
                             f"{self.n} {what} messages, need at least {at_least}", self.s, field="topic")
        self.t = _times(self.stamp_ns, self.bag_ns, time, self.s, self.rep)


def _imu_row(m):
    w, f, o = m.angular_velocity, m.linear_acceleration, m.orientation
    return ((w.x, w.y, w.z, f.x, f.y, f.z, o.w, o.x, o.y, o.z, m.angular_velocity_covariance[0],
             m.linear_acceleration_covariance[0], m.orientation_covariance[0]), _stamp(m), (m.header.frame_id,))


def _read_imu(reader, conns, src, time, axes, mount, on_time_error, gap_factor):
    tp = _Topic(reader, conns, src, time, "IMU", 2, _imu_row, 13)
    s, rep, t, v = tp.s, tp.rep, tp.t, tp.v
    gyro = v[:, 0:3].copy()
    accel = v[:, 3:6].copy()
    q = v[:, 6:10].copy()
    gcov0, acov0, ocov0 = v[:, 10], v[:, 11], v[:, 12]
    lines = np.arange(1, tp.n + 1)
    for arr, name in ((gcov0, "angular_velocity"), (acov0, "linear_acceleration")):
        if np.any(arr == -1.0):
            i = int(np.argmax(arr == -1.0))
            raise InputError(f"{name}_covariance[0] = -1: the message says {name} is not provided", s, line=i + 1,
                             field=f"{name}_covariance")
    _check_finite(np.column_stack([gyro, accel]), ["angular_velocity.x", "angular_velocity.y", "angular_velocity.z",
                                                   "linear_acceleration.x", "linear_acceleration.y",
                                                   "linear_acceleration.z"], s, lines)
    _one_frame(tp.codes[:, 0], tp.names, s, "header.frame_id")
    big = np.abs(gyro) > 35.0
    if big.any():
        r, j = (int(x) for x in np.argwhere(big)[0])
        raise InputError(f"angular rate {gyro[r, j]!r} above 35 rad/s: deg/s where rad/s is expected?", s,
                         line=int(lines[r]), field="angular_velocity." + "xyz"[j])
    frames = _frames(tp.codes[:, 0], tp.names)
    vals = {"gyro": gyro, "accel": accel, "q": q}
    t, vals, lines = enforce_increasing(t, vals, lines, on_time_error, s, "header.stamp" if time == "header"
                                        else "bag time", rep, what_line="message")
    gyro, accel, q = vals["gyro"], vals["accel"], vals["q"]
    frame_desc = f"the message frame {', '.join(frames)!s} as recorded (no rotation applied)"
    if mount is not None:
        R = rotation.euler_to_dcm(np.radians(np.asarray(mount, float)))
        gyro, accel = gyro @ R.T, accel @ R.T
        frame_desc = f"body frame ({axes.upper()}) after imu_mount_rpy_deg = {list(mount)}"
    if axes == "flu":
        gyro = gyro * np.array([1.0, -1.0, -1.0])
        accel = accel * np.array([1.0, -1.0, -1.0])
        frame_desc += "; ROS FLU converted to FRD (x, -y, -z)"
    rep.note(f"IMU vectors in {frame_desc}")
    if np.all(ocov0 == -1.0):
        q = None
        rep.note("IMU orientation absent (orientation_covariance[0] = -1)")
    else:
        rep.note("imu_orientation: the sensor's own estimate (quaternion, message frame), not used by the filter")
    tb = _time_base(t, time)
    rep.note(f"time base: {tb}")
    rep.n_returned = len(t)
    report_gaps(t, rep, factor=gap_factor, line_of=lambda i: int(lines[i]), what="message")
    imu = ImuData(t, gyro, accel, kind="rate", source=s, time_base=tb)
    return imu, q, rep, ",".join(frames)


def _tf_rows(reader, src):
    """The transforms of the bag's /tf_static and /tf topics: ``{child: (parent, t_xyz, q_wxyz)}``,
    the first one seen per child (a mounting is static; /tf_static wins over /tf)."""
    out = {}
    for topic in TF_TOPICS:
        conns = [c for c in reader.connections if c.topic == topic and c.msgtype in TF_TYPES]
        if not conns:
            continue
        s = f"{src}:{topic}"
        it = iter(reader.messages(connections=conns))
        k = -1
        while True:
            k += 1
            try:
                item = next(it)
            except StopIteration:
                break
            except Exception as e:  # a damaged storage file (as in _messages)
                if isinstance(e, InputError):
                    raise InputError(e.message, s, line=k + 1) from None
                raise InputError(f"cannot read the bag storage after {k} messages ({type(e).__name__}: "
                                 f"{excerpt(e)})", s, line=k + 1) from None
            conn, _, raw = item
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as e:  # corrupt payloads surface as various rosbags/struct errors
                raise InputError(f"cannot deserialize the message ({type(e).__name__}: {excerpt(e)})", s,
                                 line=k + 1) from None
            for tr in msg.transforms:
                child = tr.child_frame_id.lstrip("/")
                if child in out:
                    continue
                t, q = tr.transform.translation, tr.transform.rotation
                v = np.array([t.x, t.y, t.z, q.w, q.x, q.y, q.z], float)
                if not np.all(np.isfinite(v)) or abs(np.linalg.norm(v[3:]) - 1.0) > 1e-3:
                    raise InputError(f"transform {excerpt(tr.header.frame_id)} -> {excerpt(child)} is not finite or "
                                     "its quaternion is not unit", s, line=k + 1, field="transforms")
                out[child] = (tr.header.frame_id.lstrip("/"), v[:3], v[3:] / np.linalg.norm(v[3:]))
            if k >= 10_000:            # a mounting is in the first messages; /tf can be long
                break
    return out


def imu_mount_from_tf(tf: dict, imu_frame: str, base: str = BASE_FRAME):
    """The IMU frame in the vehicle frame from a transform tree (:func:`_tf_rows`):
    ``(C_base_imu, r_base_imu_m, note)`` with ``x_base = C_base_imu x_imu + r``, composed along
    the chain ``imu_frame -> ... -> base``; None when the tree does not connect them.

    ROS transforms (geometry_msgs/Transform of ``parent -> child``) give the child frame's pose in
    the parent: ``x_parent = R(q) x_child + t``.
    """
    frame = imu_frame.lstrip("/")
    C = np.eye(3)
    r = np.zeros(3)
    chain = [frame]
    while frame != base:
        if frame not in tf or len(chain) > 32:
            return None
        parent, t, q = tf[frame]
        R = rotation.quat_to_dcm(np.asarray(q, float))
        C, r = R @ C, R @ r + t
        frame = parent
        chain.append(frame)
    return C, r, f"IMU mounting from the bag's transforms {' -> '.join(reversed(chain))}"


def _fix_row(m):
    c = m.position_covariance
    return ((m.status.status, m.latitude, m.longitude, m.altitude, m.position_covariance_type, c[0], c[4], c[8]),
            _stamp(m), (m.header.frame_id,))


def _read_gnss(reader, conns, src, time, gnss_std_ned, on_time_error, gap_factor):
    tp = _Topic(reader, conns, src, time, "NavSatFix", 1, _fix_row, 8)
    s, rep, t_all = tp.s, tp.rep, tp.t
    keep, lat, lon, alt, std = [], [], [], [], []
    n_nofix = n_nan = 0
    n_unknown_cov = 0
    for k, row in enumerate(tp.v):
        status = int(row[0])
        if status < 0:
            n_nofix += 1
            if n_nofix <= 20:
                rep.issues.append(f"no_fix: message {k + 1}: status {status} (no fix); dropped")
            continue
        vals = (float(row[1]), float(row[2]), float(row[3]))
        if not all(math.isfinite(v) for v in vals):
            n_nan += 1
            if n_nan <= 20:
                bad = ("latitude", "longitude", "altitude")[[math.isfinite(v) for v in vals].index(False)]
                rep.issues.append(f"nan_fix: message {k + 1}: {bad} is NaN; dropped")
            continue
        if not (-90.0 <= vals[0] <= 90.0):
            raise InputError(f"latitude {vals[0]!r} outside +-90 deg", s, line=k + 1, field="latitude")
        if not (-180.0 <= vals[1] <= 360.0):
            raise InputError(f"longitude {vals[1]!r} outside -180..360 deg", s, line=k + 1, field="longitude")
        if not (-1000.0 <= vals[2] <= 1e5):
            raise InputError(f"altitude {vals[2]!r} m implausible", s, line=k + 1, field="altitude")
        ctype = int(row[4])
        if ctype == 0:
            n_unknown_cov += 1
            if gnss_std_ned is None:
                raise InputError("position_covariance_type 0 (unknown): give gnss_std_ned for such fixes", s,
                                 line=k + 1, field="position_covariance_type")
            sd = tuple(float(x) for x in gnss_std_ned)
        else:
            dg = row[5:8]
            if not (np.all(np.isfinite(dg)) and np.all(dg > 0)):
                raise InputError(f"position covariance diagonal {dg.tolist()} must be positive", s, line=k + 1,
                                 field="position_covariance")
            sd = (math.sqrt(dg[1]), math.sqrt(dg[0]), math.sqrt(dg[2]))     # ENU -> N, E, D
        keep.append(k)
        lat.append(vals[0])
        lon.append(vals[1] - 360.0 if vals[1] > 180.0 else vals[1])
        alt.append(vals[2])
        std.append(sd)
    for name, n in (("no_fix", n_nofix), ("nan_fix", n_nan)):
        if n:
            rep.counts[name] += n
            if n > 20:
                rep.issues.append(f"{name}: ... and {n - 20} more")
    if not keep:
        raise InputError(f"no usable fix among {tp.n} messages (no fix {n_nofix}, NaN {n_nan})", s, line=1,
                         field="status")
    lines = np.array(keep) + 1
    t = t_all[keep]
    vals = {"lla": np.column_stack([np.radians(lat), np.radians(lon), alt]), "std": np.array(std)}
    t, vals, lines = enforce_increasing(t, vals, lines, on_time_error, s, "header.stamp" if time == "header"
                                        else "bag time", rep, what_line="message")
    if n_unknown_cov:
        rep.note(f"{n_unknown_cov} fixes with unknown covariance: std_ned = {list(gnss_std_ned)} m (gnss_std_ned)")
    rep.note("std_ned from the ENU position covariance diagonal (sqrt of the N, E, U variances)")
    rep.note("altitude as published: NavSatFix defines it above the WGS-84 ellipsoid, but NMEA-fed drivers often "
             "publish the MSL altitude; the bag does not say which")
    tb = _time_base(t, time)
    rep.note(f"time base: {tb}")
    rep.n_returned = len(t)
    report_gaps(t, rep, factor=gap_factor, line_of=lambda i: int(lines[i]), what="message")
    frames = ",".join(_frames(tp.codes[keep, 0], tp.names))
    return GnssData(t, vals["lla"], vals["std"], source=s, time_base=tb), rep, frames


def _yaw_from_q(q_xyzw):
    x, y, z, w = q_xyzw.T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _odom_row(m):
    tw, po = m.twist.twist, m.pose.pose
    p, o = po.position, po.orientation
    return ((tw.linear.x, m.twist.covariance[0], tw.linear.y, p.x, p.y, p.z, o.x, o.y, o.z, o.w), _stamp(m),
            (m.header.frame_id, m.child_frame_id))


def _twist_row(m):
    tw = m.twist.twist
    return ((tw.linear.x, m.twist.covariance[0], tw.linear.y), _stamp(m), (m.header.frame_id,))


def _twist_stamped_row(m):
    tw = m.twist
    return ((tw.linear.x, 0.0, tw.linear.y), _stamp(m), (m.header.frame_id,))


def _read_odom(reader, conns, src, time, on_time_error, gap_factor, speed_std):
    msgtype = conns[0].msgtype
    if msgtype in ODOM_TYPES:
        tp = _Topic(reader, conns, src, time, "odometry", 2, _odom_row, 10, n_ids=2)
    elif msgtype.endswith("WithCovarianceStamped"):
        tp = _Topic(reader, conns, src, time, "odometry", 2, _twist_row, 3)
    else:
        tp = _Topic(reader, conns, src, time, "odometry", 2, _twist_stamped_row, 3)
    s, rep, t, m = tp.s, tp.rep, tp.t, tp.v
    lines = np.arange(1, tp.n + 1)
    v, var, lat = m[:, 0].copy(), m[:, 1].copy(), m[:, 2]
    if msgtype in ODOM_TYPES:
        pos = m[:, 3:6].copy()
        q = m[:, 6:10].copy()
        _one_frame(tp.codes[:, 1], tp.names, s, "child_frame_id")
        _one_frame(tp.codes[:, 0], tp.names, s, "header.frame_id")
        child = _frames(tp.codes[:, 1], tp.names)
        rep.note(f"speed = twist.twist.linear.x in {', '.join(child)} (forward, signed)")
    else:
        pos = q = None
        _one_frame(tp.codes[:, 0], tp.names, s, "header.frame_id")
        child = _frames(tp.codes[:, 0], tp.names)
        rep.note(f"speed = twist.linear.x in {', '.join(child)} (forward, signed)")
    _check_finite(v[:, None], ["twist.linear.x"], s, lines)
    bad = np.abs(v) > 150.0
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"speed {v[i]!r} m/s implausible", s, line=i + 1, field="twist.linear.x")
    vals = {"v": v, "var": var}
    if pos is not None:
        _check_finite(np.column_stack([pos, q]), ["pose.position.x", "pose.position.y", "pose.position.z",
                                                  "pose.orientation.x", "pose.orientation.y", "pose.orientation.z",
                                                  "pose.orientation.w"], s, lines)
        qnorm = np.linalg.norm(q, axis=1)
        if np.any(~(qnorm > 1e-6)):
            i = int(np.argmax(~(qnorm > 1e-6)))
            raise InputError(f"pose.orientation has norm {qnorm[i]:.3g}: not a rotation quaternion", s, line=i + 1,
                             field="pose.orientation")
        vals.update(pos=pos, q=q)
    t, vals, lines = enforce_increasing(t, vals, lines, on_time_error, s, "header.stamp" if time == "header"
                                        else "bag time", rep, what_line="message")
    var = vals["var"]
    if speed_std is not None:
        std = np.full(len(t), float(speed_std))
        rep.note(f"speed std {speed_std:g} m/s from the argument")
    elif np.all(var > 0) and np.all(np.isfinite(var)):
        std = np.sqrt(var)
        rep.note("speed std from the twist covariance[0] (as published; wheel odometry drivers often use "
                 "fixed values)")
    else:
        std = None
        rep.note("no usable twist covariance: speed std left to the filter configuration")
    if np.any(np.abs(lat) > 1e-9):
        rep.note(f"lateral twist (linear.y) nonzero at {int(np.sum(np.abs(lat) > 1e-9))} messages: ignored "
                 "(only the forward speed is used)")
    tb = _time_base(t, time)
    rep.note(f"time base: {tb}")
    rep.n_returned = len(t)
    report_gaps(t, rep, factor=gap_factor, line_of=lambda i: int(lines[i]), what="message")
    odo = OdometerData(t, vals["v"], std, source=s, time_base=tb)
    pose = None
    if pos is not None:
        qn = vals["q"] / np.linalg.norm(vals["q"], axis=1)[:, None]
        frame = ",".join(_frames(tp.codes[:, 0], tp.names))
        pose = OdomPose(t, vals["pos"][:, 0], vals["pos"][:, 1], vals["pos"][:, 2], _yaw_from_q(qn), qn, frame,
                        ",".join(child), s, tb)
    return odo, pose, rep, ",".join(child)


def read_bag(path, *, imu_topic: str | None = None, gnss_topic: str | None = None,
             odom_topic: str | None = None, twist_topic: str | None = None, topics=None,
             streams=("imu", "gnss", "odometer"), time: str = "header", imu_axes: str = "raw",
             imu_mount_rpy_deg=None, gnss_std_ned=None, speed_std: float | None = None,
             on_time_error: str = "raise", gap_factor: float = 1.5) -> BagStreams:
    """Read IMU, GNSS and odometry streams from a ROS1 or ROS2 bag (module docstring).

    Parameters
    ----------
    path : ROS1 ``.bag`` file or ROS2 bag folder.
    imu_topic, gnss_topic, odom_topic, twist_topic : topics; None = by message type (the
        odometer comes from ``odom_topic`` (nav_msgs/Odometry) or else ``twist_topic``).
    topics : alternatively a list of topics; each is assigned to its stream by type.
    streams : which streams to read.
    time : "header" (header.stamp) or "bag" (recording time).
    imu_axes : "raw" (message frame as is) or "flu" (ROS body convention -> FRD, applied
        after ``imu_mount_rpy_deg``).
    imu_mount_rpy_deg : sensor -> body rotation [roll, pitch, yaw] in degrees.
    gnss_std_ned : sigmas [m] for fixes with unknown covariance (type 0).
    speed_std : odometer sigma [m/s] overriding the message covariance.
    on_time_error : "raise" or "drop" (see :func:`terranav.io._common.enforce_increasing`).

    Raises
    ------
    InputError
        Naming ``<bag>:<topic>``, the message index and the field.
    """
    if time not in ("header", "bag"):
        raise InputError(f"time must be 'header' or 'bag', got {time!r}", field="time")
    if imu_axes not in ("raw", "flu"):
        raise InputError(f"imu_axes must be 'raw' or 'flu', got {imu_axes!r}", field="imu_axes")
    if on_time_error not in ("raise", "drop"):
        raise InputError(f"on_time_error must be 'raise' or 'drop', got {on_time_error!r}", field="on_time_error")
    for s in streams:
        if s not in ("imu", "gnss", "odometer"):
            raise InputError(f"unknown stream {s!r} (imu, gnss, odometer)", field="streams")
    if imu_mount_rpy_deg is not None:
        m = np.asarray(imu_mount_rpy_deg, float)
        if m.shape != (3,) or not np.all(np.isfinite(m)):
            raise InputError("imu_mount_rpy_deg must be 3 finite numbers", field="imu_mount_rpy_deg")
    src = str(path)
    reader = _open(path)
    out = BagStreams(source=src)
    try:
        out.available = [(c.topic, c.msgtype, c.msgcount) for c in reader.connections]
        if topics is not None:
            want = list(topics)
            have = {c.topic: c.msgtype for c in reader.connections}
            for tp in want:
                if tp not in have:
                    raise InputError(f"topic {excerpt(tp)} not in the bag; topics: {clip(', '.join(sorted(have)), 300)}", src,
                                     field="topics")
                ty = have[tp]
                if ty in IMU_TYPES:
                    imu_topic = tp
                elif ty in GNSS_TYPES:
                    gnss_topic = tp
                elif ty in ODOM_TYPES:
                    odom_topic = tp
                elif ty in TWIST_TYPES:
                    twist_topic = tp
                else:
                    raise InputError(f"topic {tp!r} has unsupported type {ty}", src, field="topics")
            streams = tuple(s for s, tp in (("imu", imu_topic), ("gnss", gnss_topic),
                                            ("odometer", odom_topic or twist_topic)) if tp is not None)
        if "imu" in streams:
            conns = _choose(reader, IMU_TYPES, imu_topic, "imu", src)
            if conns:
                out.imu, out.imu_orientation, rep, fr = _read_imu(reader, conns, src, time, imu_axes,
                                                                  imu_mount_rpy_deg, on_time_error, gap_factor)
                out.reports["imu"], out.topics["imu"], out.frames["imu"] = rep, conns[0].topic, fr
                tf = _tf_rows(reader, src)
                if tf and fr:
                    out.imu_tf = imu_mount_from_tf(tf, fr)
        if "gnss" in streams:
            conns = _choose(reader, GNSS_TYPES, gnss_topic, "gnss", src)
            if conns:
                out.gnss, rep, fr = _read_gnss(reader, conns, src, time, gnss_std_ned, on_time_error, gap_factor)
                out.reports["gnss"], out.topics["gnss"], out.frames["gnss"] = rep, conns[0].topic, fr
        if "odometer" in streams:
            conns = []
            if twist_topic is None:
                conns = _choose(reader, ODOM_TYPES, odom_topic, "odom", src)
            if not conns and odom_topic is None:
                conns = _choose(reader, TWIST_TYPES, twist_topic, "twist", src)
            if conns:
                out.odometer, out.odom_pose, rep, fr = _read_odom(reader, conns, src, time, on_time_error,
                                                                  gap_factor, speed_std)
                out.reports["odometer"], out.topics["odometer"], out.frames["odometer"] = rep, conns[0].topic, fr
    finally:
        reader.close()
    if not out.reports:
        raise InputError("no IMU, NavSatFix, Odometry or Twist topic in the bag; topics: "
                         + ", ".join(f"{t} ({ty})" for t, ty, _ in out.available), src, field="topics")
    return out
