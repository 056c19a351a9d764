"""Checkpoint and resume of the navigation filter (issues 7 and 13).

A checkpoint is one NumPy ``.npz`` archive (uncompressed), written atomically
(:func:`terranav.io._common.atomic_path`: a temporary file in the target folder,
``fsync``-ed, then renamed over the target), holding:

* ``format`` (str) = ``"terranav-checkpoint"``, ``version`` (int) = 2, ``kind`` (str):
  ``"filter-state"`` (a bare :class:`~terranav.engine.filter_kernel.FilterState`) or
  ``"stream"`` (a whole :class:`~terranav.engine.streaming.StreamNavigator`);
* ``layout`` (str): :func:`layout_fingerprint`, a SHA-256 of the kernel's state layout
  table (names and sizes of the ``sv``/``si``/``sm`` blocks, the navigation, update,
  health and event row layouts); a checkpoint of another layout is refused;
* ``config_digest`` (str): SHA-256 of the filter and health configuration the state
  belongs to; resuming with a different configuration raises ConfigError;
* ``meta`` (str): JSON with the scalar state (stream front end: clock offset, last
  sample, counters, health log, ...);
* the arrays: ``sv``, ``sm``, ``si`` (filter state, see ``filter_kernel.SV_*``,
  ``SM_*``, ``SI_*``), and for a stream the stored states ``snap_*``, the pending and
  in-window events ``pending_*``/``window_*`` (t, kind, seq, data), the IMU ring
  ``ring_*``, and the history ``h_*`` (outputs, update rows, health rows);
* ``integrity`` (str): SHA-256 over every other member's name, dtype, shape and bytes
  (:func:`content_digest`).

Reading is defensive, since a checkpoint may come from anywhere: the archive's members
are listed and their ``.npy`` headers read before any array is loaded (only
uncompressed float64 / int64 / text members whose header fits the stored bytes; no
pickles), the integrity hash is verified before any value is used, and then every
member is checked against the schema (:func:`check_state_arrays`,
:func:`check_stream`): dtype, shape derived from the layout constants, value ranges and
the invariants between members, before anything reaches the compiled kernel. Every
failure is one :class:`~terranav.core.exceptions.InputError` line naming the file and the
member. Version-1 checkpoints (no hash, no layout fingerprint) are refused.

Resuming a stream from its checkpoint and pushing the rest of the data gives
bit-identical results to the uninterrupted run (tests/test_streaming.py).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from ..core.exceptions import ConfigError, InputError
from ..core.filter_config import FilterConfig
from .filter_kernel import FilterState
from .health import HealthConfig
from ..io._common import atomic_path

FORMAT = "terranav-checkpoint"
VERSION = 2

MAX_MEMBERS = 64                 #: more members than any checkpoint has: refused unread
MAX_META_BYTES = 64 << 20        #: the JSON ``meta`` member (text, 4 bytes a character)

__all__ = ["save_state", "load_state", "save_stream", "load_stream", "config_digest", "content_digest",
           "layout_table", "layout_fingerprint", "check_state_arrays", "check_stream", "FORMAT", "VERSION"]

_F8 = np.dtype(np.float64)
_I8 = np.dtype(np.int64)
_HEADER_KEYS = ("format", "version", "kind", "layout", "config_digest", "meta")


def config_digest(config: FilterConfig, health: HealthConfig | None = None) -> str:
    """SHA-256 of the configuration (its repr, arrays included)."""
    np_opts = np.get_printoptions()
    try:
        np.set_printoptions(precision=17, threshold=10**6)
        text = repr(config) + "|" + repr(health or HealthConfig())
    finally:
        np.set_printoptions(**np_opts)
    return hashlib.sha256(text.encode()).hexdigest()


def layout_table() -> tuple:
    """The kernel's state layout as ``((name, value), ...)``, sorted by name.

    Every block of every flat array of the compiled loop (:func:`terranav.engine.kernel_layout.tables`:
    ``sv``, ``sm``, ``si``, options, update and health rows; offset and size of each, for
    0 and 1 error states so that the per-state blocks are described too), plus the
    navigation-state size, the event-row width, the sensor kinds (by name, in event-code
    order) and the kernel health codes. A change to any of them changes
    :func:`layout_fingerprint`.
    """
    from . import filter_kernel as fk
    from . import kernel_layout as kl
    from ..core.ins import NAV_SIZE
    from ..sensors import EVENT_DATA_COLS, KINDS

    rows = []
    for n in (0, 1):
        rows += [(f"{arr}.{name}[n={n}]", [off, size]) for arr, name, off, size in kl.tables(n)]
    rows += [("NAV_SIZE", int(NAV_SIZE)), ("EVENT_DATA_COLS", int(EVENT_DATA_COLS)),
             ("SENSOR_KINDS", list(KINDS)), ("KERNEL_HEALTH", list(fk.KERNEL_HEALTH_NAMES))]
    return tuple(sorted(rows))


def layout_fingerprint() -> str:
    """SHA-256 (hex) of :func:`layout_table`."""
    return hashlib.sha256(json.dumps(layout_table()).encode()).hexdigest()


def content_digest(members: dict) -> str:
    """SHA-256 (hex) over every member's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(members):
        a = np.asarray(members[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _write(path, kind: str, digest: str, arrays: dict, meta: dict) -> Path:
    path = Path(path)
    members = {"format": np.array(FORMAT), "version": np.array(VERSION, np.int64), "kind": np.array(kind),
               "layout": np.array(layout_fingerprint()), "config_digest": np.array(digest),
               "meta": np.array(json.dumps(meta))}
    for k, a in arrays.items():
        members[k] = np.ascontiguousarray(a)
    members["integrity"] = np.array(content_digest(members))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **members)
            f.flush()
            os.fsync(f.fileno())
    return path


# ---- reading: archive, header and integrity --------------------------------------------------
def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:200]}" if text else type(e).__name__


_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, IndexError, TypeError, SyntaxError, NotImplementedError,
                RuntimeError, OverflowError, MemoryError, UnicodeError, zipfile.BadZipFile, zipfile.LargeZipFile)


def _read_members(path: Path) -> dict:
    """Every member of the archive as an array, after checking the archive and each
    ``.npy`` header (no array is allocated before its size is known to fit the file)."""
    src = str(path)
    try:
        file_size = path.stat().st_size
        zf = zipfile.ZipFile(path)
    except _READ_ERRORS as e:
        raise InputError(f"not a readable checkpoint (not a NumPy .npz archive: {_one_line(e)})", src) from None
    out = {}
    with zf:
        infos = zf.infolist()
        if len(infos) > MAX_MEMBERS:
            raise InputError(f"not a checkpoint: {len(infos)} members in the archive (at most {MAX_MEMBERS})", src)
        for info in infos:
            if info.compress_type != zipfile.ZIP_STORED:
                raise InputError("compressed member (checkpoints are written uncompressed)", src,
                                 field=info.filename[:-4] if info.filename.endswith(".npy") else info.filename[:80])
        total = sum(i.file_size for i in infos)
        if total > file_size:   # stored members cannot overlap: more bytes than the file is a crafted archive
            raise InputError(f"members claim {total} bytes, more than the file's {file_size}", src)
        for info in infos:
            name = info.filename
            key = name[:-4] if name.endswith(".npy") else None
            if not key or key in out:
                raise InputError(f"not a checkpoint: unexpected archive member {name[:80]!r}", src)
            if info.compress_type != zipfile.ZIP_STORED:
                raise InputError("compressed member (checkpoints are written uncompressed)", src, field=key)
            if info.file_size > file_size:
                raise InputError(f"member claims {info.file_size} bytes, more than the file's {file_size}", src,
                                 field=key)
            try:
                with zf.open(info) as f:
                    ver = np.lib.format.read_magic(f)
                    if ver == (1, 0):
                        shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
                    elif ver == (2, 0):
                        shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
                    else:
                        raise InputError(f"unsupported .npy format version {ver}", src, field=key)
                    header_bytes = f.tell()
                if dtype.hasobject:
                    raise InputError("object (pickled) member refused", src, field=key)
                if not (dtype in (_F8, _I8) or (dtype.kind == "U" and dtype.byteorder in "=<|" and shape == ())):
                    raise InputError(f"dtype {dtype.str} not allowed in a checkpoint (float64, int64 or text)", src,
                                     field=key)
                if fortran and len(shape) > 1:
                    raise InputError("Fortran-ordered member (checkpoints are written C-ordered)", src, field=key)
                nbytes = math.prod(shape) * dtype.itemsize
                if nbytes + header_bytes != info.file_size:
                    raise InputError(f"header says {shape} x {dtype.str} ({nbytes} bytes), the member holds "
                                     f"{info.file_size - header_bytes}", src, field=key)
                if dtype.kind == "U" and nbytes > MAX_META_BYTES:
                    raise InputError(f"text member of {nbytes} bytes (at most {MAX_META_BYTES})", src, field=key)
                with zf.open(info) as f:
                    out[key] = np.lib.format.read_array(f, allow_pickle=False)
            except InputError:
                raise
            except _READ_ERRORS as e:
                raise InputError(f"unreadable member ({_one_line(e)})", src, field=key) from None
    return out


def _text(data: dict, key: str, src: str) -> str:
    a = data.get(key)
    if a is None:
        raise InputError("member missing", src, field=key)
    if a.dtype.kind != "U" or a.shape != ():
        raise InputError(f"expected a text scalar, got {a.shape} x {a.dtype.str}", src, field=key)
    return str(a)


def _version(data: dict, src: str):
    a = data.get("version")
    if a is None or a.dtype != _I8 or a.shape != ():
        return None
    return int(a)


def _read(path, kind: str, digest: str | None):
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise InputError("checkpoint file not found", src)
    data = _read_members(path)
    if "format" not in data or data["format"].dtype.kind != "U" or str(data["format"]) != FORMAT:
        raise InputError("not a terranav checkpoint (no 'format' member equal to "
                         f"{FORMAT!r})", src, field="format")
    if "integrity" not in data:
        v = _version(data, src)
        if v is not None and v != VERSION:
            raise InputError(f"checkpoint version {v}; this terranav reads version {VERSION} only "
                             "(write the checkpoint again)", src, field="version")
        raise InputError("no integrity hash in the checkpoint", src, field="integrity")
    stored = _text(data, "integrity", src)
    data.pop("integrity")
    if stored != content_digest(data):
        raise InputError("contents do not match the stored SHA-256 (the file is corrupted or was altered)", src,
                         field="integrity")
    v = _version(data, src)
    if v != VERSION:
        raise InputError(f"checkpoint version {v}; this terranav reads version {VERSION} only", src,
                         field="version")
    if _text(data, "layout", src) != layout_fingerprint():
        raise InputError("written for another filter-state layout (a different terranav version): layout "
                         f"fingerprint {_text(data, 'layout', src)[:12]}..., this terranav "
                         f"{layout_fingerprint()[:12]}...", src, field="layout")
    if _text(data, "kind", src) != kind:
        raise InputError(f"checkpoint holds a {_text(data, 'kind', src)[:40]!r}, expected {kind!r}", src,
                         field="kind")
    if digest is not None and _text(data, "config_digest", src) != digest:
        raise ConfigError(f"{path}: the checkpoint was written with a different filter configuration")
    try:
        meta = json.loads(_text(data, "meta", src))
    except (ValueError, RecursionError) as e:
        raise InputError(f"meta is not valid JSON ({_one_line(e)})", src, field="meta") from None
    if not isinstance(meta, dict):
        raise InputError(f"meta must be a JSON object, got {type(meta).__name__}", src, field="meta")
    for k in _HEADER_KEYS:
        data.pop(k, None)
    return data, meta


# ---- the schema ----------------------------------------------------------------------------
class _Checker:
    """Raises one-line InputErrors naming the checkpoint and the member."""

    def __init__(self, src: str):
        self.src = src

    def fail(self, message: str, field: str):
        raise InputError(message, self.src, field=field)

    def array(self, data: dict, name: str, dtype, shape: tuple) -> np.ndarray:
        """Member ``name`` with exactly this dtype and shape (None: any length)."""
        a = data.get(name)
        if a is None:
            self.fail("member missing", name)
        if a.dtype != dtype:
            self.fail(f"dtype {a.dtype.str}, expected {np.dtype(dtype).str}", name)
        if len(a.shape) != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            self.fail(f"shape {a.shape}, expected {want}", name)
        return a

    def ints(self, a: np.ndarray, name: str, lo: int, hi: int) -> None:
        """Integer values (int64, or float64 holding integers) within [lo, hi]."""
        if a.size == 0:
            return
        if a.dtype.kind == "f":
            if not np.isfinite(a).all() or (a != np.floor(a)).any():
                self.fail("values must be whole numbers", name)
        amin, amax = a.min(), a.max()
        if amin < lo or amax > hi:
            bad = amin if amin < lo else amax
            self.fail(f"value {int(bad) if math.isfinite(bad) else bad} outside the allowed range [{lo}, {hi}]", name)

    def finite(self, a: np.ndarray, name: str) -> None:
        if a.size and not np.isfinite(a).all():
            self.fail("values must be finite", name)

    def no_extra(self, data: dict, allowed: set) -> None:
        extra = sorted(set(data) - allowed)
        if extra:
            self.fail("unexpected member in this kind of checkpoint", extra[0][:40])


_SI_MAX = 2**53                   #: counters and sample indices (exact in a float64)


def check_state_arrays(data: dict, n: int, src: str, prefix: str = "") -> tuple:
    """Check ``sv``, ``sm``, ``si`` of an ``n``-state filter (dtype, shape from the kernel
    layout, finite floats, counters in range); returns them."""
    from .kernel_layout import SI_SIZE, SI_STARTED, SM_SIZE, sv_size

    c = _Checker(src)
    sv = c.array(data, prefix + "sv", _F8, (sv_size(n),))
    sm = c.array(data, prefix + "sm", _F8, (SM_SIZE, n, n))
    si = c.array(data, prefix + "si", _I8, (SI_SIZE,))
    c.finite(sv, prefix + "sv")
    c.finite(sm, prefix + "sm")
    c.ints(si, prefix + "si", 0, _SI_MAX)
    c.ints(si[SI_STARTED:SI_STARTED + 1], prefix + "si", 0, 1)
    return sv, sm, si


def _check_events(c: _Checker, data: dict, prefix: str, seq_max: int) -> int:
    from ..sensors import EVENT_DATA_COLS, EVENT_NAMES

    t = c.array(data, f"{prefix}_t", _F8, (None,))
    E = len(t)
    kind = c.array(data, f"{prefix}_kind", _I8, (E,))
    seq = c.array(data, f"{prefix}_seq", _I8, (E,))
    c.array(data, f"{prefix}_data", _F8, (E, EVENT_DATA_COLS))
    c.finite(t, f"{prefix}_t")
    c.ints(kind, f"{prefix}_kind", 0, len(EVENT_NAMES) - 1)
    c.ints(seq, f"{prefix}_seq", 1, seq_max)
    if E > 1:
        dt = np.diff(t)
        same = dt == 0
        order = (dt > 0) | (same & ((np.diff(kind) > 0) | ((np.diff(kind) == 0) & (np.diff(seq) > 0))))
        if not order.all():
            c.fail("events not in (time, kind, sequence) order", f"{prefix}_t")
    return E


# meta of a stream checkpoint: key -> kind of value ("f": finite float, "f?": float or
# None, "i": int >= 0, "b": bool, or a callable check)
def _meta_checks(n: int, health: HealthConfig):
    from ..core.ins import NAV_SIZE
    from ..sensors import EVENT_NAMES

    def flt(v):
        return type(v) in (int, float) and math.isfinite(v)

    def cnt(v):
        return type(v) is int and 0 <= v <= _SI_MAX

    def floats(k):
        return lambda v: type(v) is list and len(v) == k and all(flt(x) for x in v)

    def opt(f):
        return lambda v: v is None or f(v)

    def counter(v):
        return type(v) is dict and len(v) <= 10_000 and all(cnt(x) and len(k) <= 200 for k, x in v.items())

    def event(e):
        return (type(e) is dict and set(e) == {"t_s", "kind", "value", "sample", "measurement"}
                and type(e["t_s"]) in (int, float) and type(e["value"]) in (int, float)
                and type(e["kind"]) is str and len(e["kind"]) <= 200 and type(e["sample"]) is int
                and type(e["measurement"]) is str and len(e["measurement"]) <= 200)

    return {
        "imu_kind": (lambda v: v in ("rate", "increment"), "'rate' or 'increment'"),
        "keep_history": (lambda v: type(v) is bool, "true or false"),
        "nhc_pseudo": (lambda v: type(v) is bool, "true or false"),
        "clock_offset": (flt, "a finite number"),
        "t_last": (opt(flt), "null or a finite number"),
        "raw_last": (opt(floats(6)), "null or 6 finite numbers"),
        "dt_nominal": (opt(lambda v: flt(v) and v > 0), "null or a number > 0"),
        "suspects": (lambda v: type(v) is list and len(v) < max(int(health.clock_confirm), 1)
                     and all(type(s) is list and len(s) == 2 and flt(s[0]) and floats(6)(s[1]) for s in v),
                     f"fewer than clock_confirm = {health.clock_confirm} [t, 6 numbers] pairs"),
        "stuck_run": (cnt, f"an integer in [0, {_SI_MAX}]"),
        "first": (opt(lambda v: type(v) is list and len(v) == 4 and flt(v[0]) and floats(3)(v[1])
                      and floats(3)(v[2]) and type(v[3]) is int and 0 <= v[3] <= 3),
                  "null or [t, 3 numbers, 3 numbers, flag 0-3]"),
        "nhc_next": (lambda v: cnt(v) and v >= 1, f"an integer in [1, {_SI_MAX}]"),
        "t0": (opt(flt), "null or a finite number"),
        "gnss_prev": (opt(lambda v: type(v) is list and len(v) <= 16 and all(type(x) in (int, float) for x in v)),
                      "null or at most 16 numbers"),
        "gnss_same": (cnt, f"an integer in [0, {_SI_MAX}]"),
        "gnss_times": (lambda v: type(v) is list and len(v) <= 64 and all(flt(x) for x in v),
                       "at most 64 finite numbers"),
        "seq": (cnt, f"an integer in [0, {_SI_MAX}]"),
        "cap": (cnt, f"an integer in [0, {_SI_MAX}]"),
        "rollbacks": (cnt, f"an integer in [0, {_SI_MAX}]"),
        "reprocessed_samples": (cnt, f"an integer in [0, {_SI_MAX}]"),
        "rejections": (counter, "an object of counts"),
        "accepted": (counter, "an object of counts"),
        "health_events": (lambda v: type(v) is list and len(v) <= 10_000 and all(event(e) for e in v),
                          "at most 10000 health events {t_s, kind, value, sample, measurement}"),
        "health_counts": (counter, "an object of counts"),
        "health_dropped": (cnt, f"an integer in [0, {_SI_MAX}]"),
        "upd_counts_final": (lambda v: type(v) is list and len(v) <= 2 * len(EVENT_NAMES)
                             and all(type(r) is list and len(r) == 3 and r[0] in EVENT_NAMES
                                     and r[1] in ("accepted", "rejected") and cnt(r[2]) for r in v),
                             "a list of [event type, 'accepted' | 'rejected', count]"),
        "last_out": (opt(lambda v: type(v) is list and len(v) == 6 and flt(v[0]) and floats(NAV_SIZE)(v[1])
                         and floats(9)(v[2]) and cnt(v[3]) and cnt(v[4]) and type(v[5]) is bool),
                     f"null or [t, {NAV_SIZE} numbers, 9 numbers, flags, sample, initializing]"),
        "nav0": (floats(NAV_SIZE), f"{NAV_SIZE} finite numbers"),
        "est0": (floats(n), f"{n} finite numbers (the non-navigation states of this configuration)"),
    }


def check_stream_meta(meta: dict, config: FilterConfig, health: HealthConfig, src: str) -> None:
    """Check the JSON ``meta`` of a stream checkpoint: exactly the expected keys, each of
    the expected type and range."""
    c = _Checker(src)
    checks = _meta_checks(config.layout().n, health)
    for k in meta:
        if k not in checks:
            c.fail(f"unexpected key {str(k)[:40]!r}", "meta")
    for k, (ok, what) in checks.items():
        if k not in meta:
            c.fail(f"key {k!r} missing", "meta")
        try:
            good = bool(ok(meta[k]))
        except (TypeError, ValueError, AttributeError):
            good = False
        if not good:
            c.fail(f"meta.{k} must be {what}", "meta")


def check_stream(data: dict, meta: dict, config: FilterConfig, health: HealthConfig, src: str) -> None:
    """Check every member of a stream checkpoint against the schema before any of it is
    used: dtypes, shapes from the kernel layout (``n`` states of ``config``), value
    ranges (event types, health codes, counters, sample indices) and the invariants
    between members (history length = samples processed, stored states inside the IMU
    ring, ring size = ``cap``, update blocks summing to the update rows)."""
    from .filter_kernel import KERNEL_HEALTH_NAMES
    from ..core.ins import NAV_SIZE
    from .kernel_layout import HL_COLS, SI_K, SI_SIZE, SI_STARTED, SM_SIZE, SV_TNOW, U_K, U_TYPE, sv_size, upd_cols
    from ..sensors import EVENT_NAMES

    check_stream_meta(meta, config, health, src)
    c = _Checker(src)
    n = config.layout().n
    sv, _, si = check_state_arrays(data, n, src)
    K = int(si[SI_K])
    started = si[SI_STARTED] != 0
    if started:
        c.finite(sv[SV_TNOW:SV_TNOW + 1], "sv")
    allowed = {"sv", "sm", "si"}
    # stored states
    g = c.array(data, "snap_g", _I8, (None,))
    S = len(g)
    ts = c.array(data, "snap_t", _F8, (S,))
    c.finite(c.array(data, "snap_sv", _F8, (S, sv_size(n))), "snap_sv")
    c.finite(c.array(data, "snap_sm", _F8, (S, SM_SIZE, n, n)), "snap_sm")
    ssi = c.array(data, "snap_si", _I8, (S, SI_SIZE))
    allowed |= {"snap_g", "snap_t", "snap_sv", "snap_sm", "snap_si"}
    c.ints(ssi, "snap_si", 0, _SI_MAX)
    c.ints(g, "snap_g", -1, max(K - 1, -1))
    if S and (np.diff(g) <= 0).any():
        c.fail("stored states not in increasing sample order", "snap_g")
    if S and (ssi[:, SI_K] != g + 1).any():
        c.fail("stored state counters do not match their sample indices", "snap_si")
    if S > 1 and (not np.isfinite(ts[1:]).all() or (np.diff(ts) < 0).any()):
        c.fail("stored-state times must be finite and non-decreasing", "snap_t")
    if S and not (np.isfinite(ts[0]) or ts[0] == -np.inf):
        c.fail("stored-state times must be finite", "snap_t")
    # events
    seq_max = int(meta["seq"])
    _check_events(c, data, "pending", seq_max)
    _check_events(c, data, "window", seq_max)
    allowed |= {f"{p}_{s}" for p in ("pending", "window") for s in ("t", "kind", "seq", "data")}
    # IMU ring
    cap = int(meta["cap"])
    if "ring_t" in data:
        lo = 4 * int(health.snapshot_every) + 16
        if cap < lo:
            c.fail(f"meta.cap = {cap}, the ring of this configuration holds at least {lo} samples", "meta")
        rt = c.array(data, "ring_t", _F8, (cap,))
        rg = c.array(data, "ring_dth", _F8, (cap, 3))
        ra = c.array(data, "ring_dv", _F8, (cap, 3))
        rf = c.array(data, "ring_fl", _I8, (cap,))
        written = np.arange(max(0, K - cap), K) % cap     # the other slots were never filled
        c.finite(rt[written], "ring_t")
        c.finite(rg[written], "ring_dth")
        c.finite(ra[written], "ring_dv")
        c.ints(rf[written], "ring_fl", 0, 3)
        allowed |= {"ring_t", "ring_dth", "ring_dv", "ring_fl"}
        if S and g[0] < K - 1 - cap:
            c.fail(f"stored state at sample {int(g[0])} is no longer in the IMU ring (newest {K - 1}, "
                   f"{cap} kept)", "snap_g")
    elif cap != 0 or started or S:
        c.fail("IMU ring missing from a started stream", "ring_t")
    # update, smoother and health records
    U = c.array(data, "h_upd", _F8, (None, upd_cols(n)))
    U_rows = len(U)
    lens = c.array(data, "h_upd_len", _I8, (None,))
    c.ints(lens, "h_upd_len", 1, max(U_rows, 1))
    if int(lens.sum()) != U_rows:
        c.fail(f"update blocks hold {int(lens.sum())} rows, h_upd has {U_rows}", "h_upd_len")
    c.ints(U[:, U_TYPE], "h_upd", 0, len(EVENT_NAMES) - 1)
    c.ints(U[:, U_K], "h_upd", 0, max(K - 1, 0))
    allowed |= {"h_upd", "h_upd_len"}
    sm_names = ("h_sm_pm", "h_sm_pp", "h_sm_dx", "h_sm_phi")
    if config.smoother and meta["keep_history"] and U_rows:
        for name, shape in zip(sm_names, ((U_rows, n, n), (U_rows, n, n), (U_rows, n), (U_rows, n, n))):
            c.array(data, name, _F8, shape)
        allowed |= set(sm_names)
    hl = c.array(data, "h_hl", _F8, (None, HL_COLS))
    c.ints(hl[:, 1], "h_hl", 0, len(KERNEL_HEALTH_NAMES) - 1)
    c.ints(hl[:, 3], "h_hl", 0, max(K - 1, 0))
    c.ints(hl[:, 4], "h_hl", -1, len(EVENT_NAMES) - 1)
    allowed.add("h_hl")
    if meta["keep_history"]:
        for name, tail, dt in (("h_t", (), _F8), ("h_nav", (NAV_SIZE,), _F8), ("h_std", (9,), _F8),
                               ("h_flag", (), _I8)):
            a = c.array(data, name, dt, (K,) + tail)
            c.finite(a, name)
            allowed.add(name)
        c.ints(a, "h_flag", 0, _SI_MAX)
    c.no_extra(data, allowed)
    # loops driven by counters: NHC pseudo-measurements are queued from t0 + nhc_next / rate
    if meta["nhc_pseudo"] and meta["t0"] is not None and started:
        behind = (float(sv[SV_TNOW]) - float(meta["t0"])) * float(config.nhc_rate) - int(meta["nhc_next"])
        if not behind < 2.0:
            c.fail(f"meta.nhc_next = {meta['nhc_next']} is behind the filter time by {behind:.0f} pseudo-"
                   "measurements", "meta")


# ---- public API ------------------------------------------------------------------------------
def save_state(path, state: FilterState, config: FilterConfig, health: HealthConfig | None = None) -> Path:
    """Write a bare filter state (atomic)."""
    return _write(path, "filter-state", config_digest(config, health),
                  {"sv": state.sv, "sm": state.sm, "si": state.si}, {})


def load_state(path, config: FilterConfig, health: HealthConfig | None = None) -> FilterState:
    """Read a filter state written by :func:`save_state` for the same configuration
    (checked: integrity hash, layout, schema; InputError otherwise)."""
    data, _ = _read(path, "filter-state", config_digest(config, health))
    _Checker(str(path)).no_extra(data, {"sv", "sm", "si"})
    sv, sm, si = check_state_arrays(data, config.layout().n, str(path))
    return FilterState(sv.copy(), sm.copy(), si.copy())


def save_stream(path, sn) -> Path:
    """Write the complete state of a :class:`~terranav.engine.streaming.StreamNavigator` (atomic)."""
    from .streaming import stream_state

    arrays, meta = stream_state(sn)
    meta["nav0"] = sn.kin.nav0.tolist()
    meta["est0"] = sn.kin.est0.tolist()
    return _write(path, "stream", config_digest(sn.config, sn.health), arrays, meta)


def load_stream(path, config: FilterConfig, health: HealthConfig | None = None):
    """Re-create a :class:`~terranav.engine.streaming.StreamNavigator` from :func:`save_stream`;
    pushing the remaining data continues the run exactly. The file is checked (integrity
    hash, layout fingerprint, :func:`check_stream`) before anything is restored."""
    from .streaming import StreamNavigator, restore_stream

    data, meta = _read(path, "stream", config_digest(config, health))
    hc = (health or HealthConfig()).validate()
    check_stream_meta(meta, config, hc, str(path))
    sn = StreamNavigator(config, np.array(meta["nav0"]), imu_kind=meta["imu_kind"], health=health,
                         est0=np.array(meta["est0"]), keep_history=meta["keep_history"],
                         nhc_pseudo=meta["nhc_pseudo"])
    restore_stream(sn, data, meta, source=str(path))
    return sn
