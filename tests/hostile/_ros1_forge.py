"""A minimal ROS1 bag (format 2.0) writer for hostile-input tests: it writes exactly the
records rosbags reads (bag header, chunks with connection and message records, index data,
connection and chunk-info records) and lets a test choose what a chunk *declares* about
itself -- its compression, its uncompressed size -- independently of what it holds.

Only the test suite uses it; terranav never writes bags.
"""

from __future__ import annotations

import bz2
import struct

import numpy as np


def _field(name: str, value: bytes) -> bytes:
    f = name.encode() + b"=" + value
    return struct.pack("<I", len(f)) + f


def _record(fields: list[tuple[str, bytes]], data: bytes) -> bytes:
    hdr = b"".join(_field(n, v) for n, v in fields)
    return struct.pack("<I", len(hdr)) + hdr + struct.pack("<I", len(data)) + data


def _u32(x: int) -> bytes:
    return struct.pack("<I", x)


def _u64(x: int) -> bytes:
    return struct.pack("<Q", x)


def _time(ns: int) -> bytes:
    return struct.pack("<II", ns // 1_000_000_000, ns % 1_000_000_000)


def imu_typeinfo():
    """(type name, ROS1 message definition, md5) of sensor_msgs/Imu and a serializer."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    msgdef, md5 = ts.generate_msgdef("sensor_msgs/msg/Imu", ros_version=1)
    return ts, msgdef, md5


def imu_message(ts, t_ns: int, frame_id: str = "imu", w=(0.01, 0.02, 0.03), f=(0.1, 0.2, 9.8)) -> bytes:
    """One serialized ROS1 sensor_msgs/Imu."""
    T = ts.types
    hdr = T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9,
                                                                                 nanosec=t_ns % 10**9),
                                   frame_id=frame_id)
    v3 = T["geometry_msgs/msg/Vector3"]
    cov = np.zeros(9)
    quat = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    msg = T["sensor_msgs/msg/Imu"](header=hdr, orientation=quat,
                                   orientation_covariance=cov, angular_velocity=v3(x=w[0], y=w[1], z=w[2]),
                                   angular_velocity_covariance=cov, linear_acceleration=v3(x=f[0], y=f[1], z=f[2]),
                                   linear_acceleration_covariance=cov)
    return bytes(ts.serialize_ros1(msg, "sensor_msgs/msg/Imu"))


def message_record(conn: int, t_ns: int, payload_len: int) -> bytes:
    """The record header and length prefix of a message (the payload follows)."""
    hdr = b"".join(_field(n, v) for n, v in (("op", b"\x02"), ("conn", _u32(conn)), ("time", _time(t_ns))))
    return struct.pack("<I", len(hdr)) + hdr + struct.pack("<I", payload_len)


def write_bag(path, chunks, *, topic="/imu", msgdef="", md5="", msgtype="sensor_msgs/Imu"):
    """Write a bag. ``chunks``: list of dicts with

    - ``data``: the chunk's stored (compressed) bytes,
    - ``compression``: "none" | "bz2" | "lz4" (declared),
    - ``size``: the declared uncompressed size,
    - ``index``: list of (t_ns, offset) of its messages (offsets into the uncompressed data)
      or a numpy (N, 3) uint32 array of (sec, nsec, offset).
    """
    conn = 0
    conn_hdr = b"".join(_field(n, v) for n, v in (("topic", topic.encode()), ("type", msgtype.encode()),
                                                  ("md5sum", md5.encode()),
                                                  ("message_definition", msgdef.encode())))
    out = bytearray(b"#ROSBAG V2.0\n")
    bag_header_at = len(out)
    out += b"\0" * 4096                 # the bag header record, rewritten below
    infos = []
    for ch in chunks:
        pos = len(out)
        out += _record([("op", b"\x05"), ("compression", ch["compression"].encode()), ("size", _u32(ch["size"]))],
                       ch["data"])
        idx = ch["index"]
        if isinstance(idx, np.ndarray):
            arr = np.ascontiguousarray(idx, dtype="<u4")
            times = arr[:, 0].astype(np.int64) * 10**9 + arr[:, 1]
            n = len(arr)
            blob = arr.tobytes()
        else:
            times = np.array([t for t, _ in idx], dtype=np.int64)
            n = len(idx)
            blob = b"".join(_time(t) + _u32(o) for t, o in idx)
        out += _record([("op", b"\x04"), ("ver", _u32(1)), ("conn", _u32(conn)), ("count", _u32(n))], blob)
        infos.append((pos, int(times.min()) if n else 0, int(times.max()) if n else 0, n))
    index_pos = len(out)
    out += _record([("op", b"\x07"), ("conn", _u32(conn)), ("topic", topic.encode())], conn_hdr)
    for pos, t0, t1, n in infos:
        out += _record([("op", b"\x06"), ("ver", _u32(1)), ("chunk_pos", _u64(pos)), ("start_time", _time(t0)),
                        ("end_time", _time(t1)), ("count", _u32(1))], _u32(conn) + _u32(n))
    fields = [("op", b"\x03"), ("index_pos", _u64(index_pos)), ("conn_count", _u32(1)),
              ("chunk_count", _u32(len(chunks)))]
    hdr = b"".join(_field(n, v) for n, v in fields)
    pad = 4096 - 8 - len(hdr)
    rec = struct.pack("<I", len(hdr)) + hdr + struct.pack("<I", pad) + b" " * pad
    out[bag_header_at:bag_header_at + 4096] = rec
    with open(path, "wb") as f:
        f.write(out)


def imu_chunk(ts, times_ns, compression="bz2", frame_id="imu"):
    """A chunk of IMU messages at ``times_ns``, honestly declared."""
    raw = bytearray()
    index = []
    for t in times_ns:
        payload = imu_message(ts, int(t), frame_id)
        index.append((int(t), len(raw)))
        raw += message_record(0, int(t), len(payload)) + payload
    if compression == "bz2":
        data = bz2.compress(bytes(raw))
    elif compression == "lz4":
        import lz4.frame

        data = lz4.frame.compress(bytes(raw))
    else:
        data = bytes(raw)
    return {"data": data, "compression": compression, "size": len(raw), "index": index}


def frame_id_bomb(ts, path, n_bytes: int, declared_size: int | None = None, t_ns: int = 1_600_000_000 * 10**9):
    """One bz2 chunk holding one IMU message whose ``header.frame_id`` is ``n_bytes`` long,
    written as concatenated bz2 streams (the middle one repeated), so the file stays a few
    KB. ``declared_size`` None declares the true uncompressed size."""
    p = imu_message(ts, t_ns, "")
    payload_len = len(p) + n_bytes
    head = message_record(0, t_ns, payload_len) + p[:12] + _u32(n_bytes)
    block = 8 << 20
    assert n_bytes % block == 0
    data = bz2.compress(head) + bz2.compress(b"a" * block) * (n_bytes // block) + bz2.compress(p[16:])
    size = len(head) + n_bytes + len(p) - 16
    write_bag(path, [{"data": data, "compression": "bz2", "size": size if declared_size is None else declared_size,
                      "index": [(t_ns, 0)]}], msgdef=imu_typeinfo()[1], md5=imu_typeinfo()[2])


def many_messages(ts, path, n_chunks: int = 100, per_chunk: int = 10_000):
    """``n_chunks`` lz4 chunks of ``per_chunk`` identical IMU messages each (only the times
    differ within a chunk; every chunk repeats the same bytes): a few MB for a million
    messages."""
    import lz4.frame

    t0 = 1_600_000_000 * 10**9
    p = imu_message(ts, t0)
    rec = message_record(0, t0, len(p)) + p
    L = len(rec)
    raw = np.tile(np.frombuffer(rec, np.uint8), per_chunk).reshape(per_chunk, L)
    times = t0 + np.arange(per_chunk, dtype=np.int64) * 5_000_000
    tpos = rec.index(_time(t0))                    # the record header's time field
    sec = (times // 10**9).astype("<u4")
    nsec = (times % 10**9).astype("<u4")
    raw[:, tpos:tpos + 4] = sec.view(np.uint8).reshape(-1, 4)
    raw[:, tpos + 4:tpos + 8] = nsec.view(np.uint8).reshape(-1, 4)
    raw = raw.tobytes()
    data = lz4.frame.compress(raw)
    index = np.column_stack([sec, nsec, (np.arange(per_chunk) * L).astype("<u4")])
    chunk = {"data": data, "compression": "lz4", "size": len(raw), "index": index}
    write_bag(path, [chunk] * n_chunks, msgdef=imu_typeinfo()[1], md5=imu_typeinfo()[2])
