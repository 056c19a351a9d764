"""KITTI raw OXTS reader (10 Hz "sync" and 100 Hz "extract" drives) and simulators of
GNSS fixes and an odometer from a reference trajectory.

Input layout (as KITTI distributes it)::

    <drive>/oxts/timestamps.txt          one "YYYY-MM-DD hh:mm:ss.nnnnnnnnn" per frame
    <drive>/oxts/data/0000000000.txt     one line of 30 numbers per frame
    <drive>/oxts/dataformat.txt          (not needed)

:func:`read_oxts` accepts the drive folder, its ``oxts`` folder, or a ``.zip`` of a drive
(e.g. KITTI's ``2011_09_26_drive_0001_extract.zip``, whose members are
``2011_09_26/2011_09_26_drive_0001_extract/oxts/...``).

Frames and conversions
----------------------
KITTI's body frame is x front / y left / z up (FLU) and its navigation frame is ENU;
terranav uses FRD and NED. With ``S = diag(1, -1, -1)`` (FRD -> FLU) and
``T = [[0,1,0],[1,0,0],[0,0,-1]]`` (ENU -> NED):

* accelerations and angular rates: ``x_frd = S x_flu`` (x, -y, -z);
* velocity: ``v_n = [vn, ve, -vu]``;
* attitude: KITTI's ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (standard right-handed rotations,
  yaw 0 = east, counter-clockwise positive; pitch positive = front down; roll positive =
  left side up) maps FLU vectors into ENU, so ``C_bn = T R S`` and terranav's z-y-x Euler
  angles are taken from that matrix (:func:`kitti_rpy_to_ned`). This works out to
  ``roll_ned = roll``, ``pitch_ned = -pitch``, ``yaw_ned = pi/2 - yaw`` (wrapped), which the
  tests check, together with the velocity direction and the gravity direction.

Time
----
``timestamps.txt`` holds the wall clock of the KITTI capture computer **without a time
zone**. The strings are parsed exactly into integer nanoseconds (``KittiOxts.t_ns``).
By default (``tz=None``) the wall clock is read *as if it were UTC*, so ``t`` is
"UNIX seconds of the wall clock", and the time base says so. Pass ``tz="Europe/Berlin"``
(Karlsruhe: the recordings are believed to be local time, i.e. UTC+2 in September/October
2011) or a fixed offset in hours (``tz=2.0``) to get true UNIX (UTC) seconds; this is an
assumption the files do not confirm. The float64 ``t`` keeps about 0.24 us resolution at
1.3e9 s; ``t_ns`` keeps the exact value.

Time-stamp glitches
-------------------
Handled in this order, each counted in the report (never silently):

1. *Exact duplicate records* (same time stamp string and the same 30 values as another
   frame): the copy that is out of sequence is dropped (``duplicate_dropped``). The
   2011_10_03_drive_0042 extract has one: frame 9991 is a byte-identical copy of frame
   9997 (t = ...58.112980477) inserted between 58.0430 and 58.0630; dropping it leaves a
   20 ms gap where the 58.053 sample is missing. (Interpolating its time stamp instead
   would put data of 58.113 at 58.053, 60 ms off.)
2. *Single out-of-sequence time stamps* (a backward or zero step where the neighbours on
   either side are in order): if the record's data are clearly in sequence -- its position
   lies within ``0.02 m + 0.1 * |v| * dt`` of the midpoint of its neighbours -- the time stamp
   is replaced by the midpoint of its neighbours' (``timestamp_repaired``); otherwise an
   :class:`InputError` is raised.
3. Anything else non-monotonic raises :class:`InputError` naming the timestamps line.
4. *Gaps* (steps longer than 1.5 times the median) are kept (no data are invented) and
   listed (``gap``).

Altitude: the OXTS ``alt`` field's datum is not stated; at Karlsruhe it is about 116 m,
which matches heights above mean sea level (the WGS-84 ellipsoidal height there is about
48 m more). It is returned unchanged in ``lla[:, 2]``; the report notes this.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
import stat
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core import earth, rotation
from ..core.exceptions import InputError
from ..core.types import GnssData, ImuData, OdometerData, Trajectory
from ..core.units import HOUR
from ._common import (EXCERPT_CHARS, ReadReport, _kind_of, _os_reason, excerpt, open_regular, read_text,
                      report_gaps)

#: the 30 fields of an OXTS line (KITTI devkit dataformat.txt)
OXTS_FIELDS = ("lat", "lon", "alt", "roll", "pitch", "yaw", "vn", "ve", "vf", "vl", "vu",
               "ax", "ay", "az", "af", "al", "au", "wx", "wy", "wz", "wf", "wl", "wu",
               "pos_accuracy", "vel_accuracy", "navstat", "numsats", "posmode", "velmode", "orimode")
_IX = {n: i for i, n in enumerate(OXTS_FIELDS)}

#: plausible ranges per field (SI; angles in rad). Values outside raise InputError.
_RANGES = {
    "lat": (-90.0, 90.0, "degrees"), "lon": (-180.0, 180.0, "degrees"), "alt": (-500.0, 9000.0, "m"),
    "roll": (-np.pi - 1e-6, np.pi + 1e-6, "rad; larger values look like degrees"),
    "pitch": (-np.pi / 2 - 1e-6, np.pi / 2 + 1e-6, "rad; larger values look like degrees"),
    "yaw": (-np.pi - 1e-6, np.pi + 1e-6, "rad; larger values look like degrees"),
    "vn": (-100.0, 100.0, "m/s"), "ve": (-100.0, 100.0, "m/s"), "vf": (-100.0, 100.0, "m/s"),
    "vl": (-100.0, 100.0, "m/s"), "vu": (-100.0, 100.0, "m/s"),
    "ax": (-160.0, 160.0, "m/s^2"), "ay": (-160.0, 160.0, "m/s^2"), "az": (-160.0, 160.0, "m/s^2"),
    "af": (-160.0, 160.0, "m/s^2"), "al": (-160.0, 160.0, "m/s^2"), "au": (-160.0, 160.0, "m/s^2"),
    "wx": (-35.0, 35.0, "rad/s; larger values look like deg/s"), "wy": (-35.0, 35.0, "rad/s"),
    "wz": (-35.0, 35.0, "rad/s"), "wf": (-35.0, 35.0, "rad/s"), "wl": (-35.0, 35.0, "rad/s"),
    "wu": (-35.0, 35.0, "rad/s"),
    "pos_accuracy": (0.0, 1e4, "m"), "vel_accuracy": (0.0, 1e3, "m/s"),
    "navstat": (0, 255, "code"), "numsats": (0, 255, "count"), "posmode": (0, 255, "code"),
    "velmode": (0, 255, "code"), "orimode": (0, 255, "code"),
}

_TS_RE = re.compile(r"^(\d{4})-(\d{2})-(\d{2})[ T](\d{2}):(\d{2}):(\d{2})(?:\.(\d{1,9}))?$")
_EPOCH_ORD = _dt.date(1970, 1, 1).toordinal()
_NS_MIN, _NS_MAX = int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max)
#: what a damaged zip archive raises while it is opened or a member is read
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError, RuntimeError)

#: ENU -> NED and FRD -> FLU
T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
S_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def flu_to_frd(x):
    """Body vectors (..., 3) from KITTI's x-front/y-left/z-up to front-right-down."""
    x = np.asarray(x, dtype=float)
    return x * np.array([1.0, -1.0, -1.0])


def kitti_rpy_to_ned(rpy_kitti):
    """KITTI/OXTS (roll, pitch, yaw) [rad] (ENU nav, FLU body) to terranav's z-y-x Euler
    angles of ``C_bn`` (NED nav, FRD body), via ``C_bn = T_ned_enu R S_flu_frd``."""
    R = rotation.euler_to_dcm(np.asarray(rpy_kitti, dtype=float))   # KITTI: Rz(yaw) Ry(pitch) Rx(roll)
    C_bn = T_NED_ENU @ R @ S_FLU_FRD
    return rotation.dcm_to_euler(C_bn)


def ned_rpy_to_kitti(rpy_ned):
    """Inverse of :func:`kitti_rpy_to_ned`."""
    C_bn = rotation.euler_to_dcm(np.asarray(rpy_ned, dtype=float))
    return rotation.dcm_to_euler(T_NED_ENU.T @ C_bn @ S_FLU_FRD.T)


# --- time stamps ----------------------------------------------------------------------
def parse_timestamp_ns(s: str) -> int:
    """``'2011-09-26 13:02:25.594360375'`` -> integer nanoseconds of that wall clock read
    as UTC (exact; no float rounding). Raises ValueError on a malformed string."""
    m = _TS_RE.match(s.strip())
    if not m:
        st = s.strip()
        # quote a damaged time stamp; text that does not even start like one (another file?) is not echoed
        shown = excerpt(st) if re.match(r"\d{4}-", st) else f"a line starting with {excerpt(st[:1])}"
        raise ValueError(f"not a 'YYYY-MM-DD hh:mm:ss.nnnnnnnnn' time stamp: {shown}")
    y, mo, d, hh, mm, ss = (int(g) for g in m.groups()[:6])
    frac = m.group(7) or "0"
    ns = int(frac.ljust(9, "0"))
    if not (0 <= hh < 24 and 0 <= mm < 60 and 0 <= ss < 61):
        raise ValueError(f"clock field out of range in {s.strip()!r}")
    days = _dt.date(y, mo, d).toordinal() - _EPOCH_ORD
    out = ((days * 86400 + hh * 3600 + mm * 60 + ss) * 1_000_000_000) + ns
    if not _NS_MIN <= out <= _NS_MAX:
        raise ValueError(f"time stamp {s.strip()!r} outside the years 1678..2262 that int64 nanoseconds hold")
    return out


def _utc_offset_ns(tz, first_ns: int, last_ns: int, source: str) -> tuple[int, str]:
    if tz is None:
        return 0, ("UNIX seconds of the KITTI capture-PC wall clock read as UTC (timestamps.txt has no "
                   "time zone; if it is Karlsruhe local time, true UTC is 2 h earlier in summer 2011)")
    if isinstance(tz, (int, float)):
        off = int(round(float(tz) * 3600e9))
        return off, f"UNIX seconds (UTC), KITTI wall clock assumed UTC{float(tz):+g} h"
    from zoneinfo import ZoneInfo

    zone = ZoneInfo(str(tz))
    offs = set()
    for ns in (first_ns, last_ns):
        wall = _dt.datetime(1970, 1, 1) + _dt.timedelta(microseconds=ns // 1000)
        offs.add(wall.replace(tzinfo=zone).utcoffset())
    if len(offs) != 1:
        raise InputError(f"the drive crosses a daylight-saving change in {tz}; give a fixed offset", source,
                         field="timestamp")
    off = offs.pop()
    return (int(off.total_seconds()) * 1_000_000_000,
            f"UNIX seconds (UTC), KITTI wall clock assumed local time {tz} (UTC{off.total_seconds() / HOUR:+g} h)")


# --- locating the files -----------------------------------------------------------------
#: most bytes an OXTS data file (one line of 30 numbers, about 250 bytes) may have
MAX_DATA_FILE_BYTES = 16 << 10
#: bytes per frame allowed in timestamps.txt (a line is 30 bytes), plus a fixed allowance
TIMESTAMP_BYTES_PER_FRAME = 64
TIMESTAMP_BYTES_MIN = 64 << 10


class _Source:
    """Directory or zip access to an ``oxts`` folder.

    Only regular files are read (:func:`~terranav.io._common.open_regular`); every file and
    archive member is read with a size cap (``cap`` of :meth:`text`), and a zip member is
    inflated only up to that cap whatever its declared size."""

    def __init__(self, path, drive: str | None = None):
        self.path = Path(path)
        self.zip = None
        self._zf = None
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            raise InputError("file or folder not found", str(self.path)) from None
        except OSError as e:
            raise InputError(_os_reason(e), str(self.path)) from None
        if stat.S_ISREG(st.st_mode):
            self._zf, _ = open_regular(self.path, max_bytes=None, what="archive")
            try:
                is_zip = zipfile.is_zipfile(self._zf)
                if is_zip:
                    self._zf.seek(0)
                    self.zip = zipfile.ZipFile(self._zf)
            except _ZIP_ERRORS as e:
                self.close()
                raise InputError(f"damaged zip archive ({type(e).__name__}: {excerpt(e)})", str(self.path)) from None
            if not is_zip:
                self.close()
                raise InputError("not a folder or zip archive", str(self.path))
            names = [n for n in self.zip.namelist() if n.endswith("oxts/timestamps.txt")]
            if drive:
                names = [n for n in names if drive in n]
            if not names:
                self.close()
                raise InputError("no '<drive>/oxts/timestamps.txt' in the archive"
                                 + (f" matching drive {excerpt(drive)}" if drive else ""), str(self.path))
            if len(names) > 1:
                self.close()
                shown = ", ".join(excerpt(n[:-len("/oxts/timestamps.txt")], 60) for n in names[:5])
                raise InputError(f"the archive holds {len(names)} drives ({shown}{', ...' if len(names) > 5 else ''}); "
                                 "choose one with drive=...", str(self.path))
            self.prefix = names[0][: -len("timestamps.txt")]
            self.label = f"{self.path}!{self.prefix}"
        elif stat.S_ISDIR(st.st_mode):
            oxts = self.path if os.path.lexists(self.path / "timestamps.txt") else self.path / "oxts"
            if not os.path.lexists(oxts / "timestamps.txt"):
                raise InputError("no oxts/timestamps.txt here (expected a KITTI drive folder, its oxts "
                                 "folder or a zip of a drive)", str(self.path))
            self.oxts = oxts
            self.label = str(oxts) + "/"
        else:
            raise InputError(_kind_of(st.st_mode) or "not a folder or zip archive", str(self.path))

    def name(self, rel: str) -> str:
        return self.label + rel

    def text(self, rel: str, cap: int, hint: str) -> str:
        """Decoded text of ``rel`` (at most ``cap`` bytes; longer lines than that refused)."""
        if self.zip is not None:
            name = self.name(rel)
            try:
                info = self.zip.getinfo(self.prefix + rel)
            except KeyError:
                raise InputError("missing in the archive", name) from None
            if info.file_size > cap:
                raise InputError(f"archive member declares {info.file_size} bytes, more than the limit of {cap} "
                                 f"bytes ({hint})", name)
            try:
                with self.zip.open(info) as m:
                    data = m.read(cap + 1)          # inflate at most cap + 1 bytes: declared sizes lie
            except _ZIP_ERRORS as e:
                raise InputError(f"damaged zip member ({type(e).__name__}: {excerpt(e)})", name) from None
            if len(data) > cap:
                raise InputError(f"archive member inflates beyond the limit of {cap} bytes (declares "
                                 f"{info.file_size}; {hint})", name)
            return read_text(name, data, max_bytes=cap, max_line=cap)[0]
        p = self.oxts / rel
        try:
            return read_text(p, max_bytes=cap, max_line=cap, limit_hint=hint)[0]
        except InputError as e:
            if e.message == "file not found":
                raise InputError("file missing", str(p)) from None
            raise

    def data_files(self) -> list[str]:
        if self.zip is not None:
            pre = self.prefix + "data/"
            return sorted(n[len(self.prefix):] for n in self.zip.namelist()
                          if n.startswith(pre) and n.endswith(".txt"))
        d = self.oxts / "data"
        if not d.is_dir():
            raise InputError("folder missing", str(d))
        return sorted("data/" + p.name for p in d.glob("*.txt"))

    def close(self):
        if self.zip is not None:
            self.zip.close()
        if self._zf is not None:
            self._zf.close()
            self._zf = None


# --- the reader -------------------------------------------------------------------------
@dataclass
class KittiOxts:
    """One drive's OXTS stream.

    ``imu`` (FRD, kind "rate"), ``reference`` (the RT3003's own RTK/INS solution of the
    OXTS unit, NED/FRD; ``std["pos_horizontal"]``/``std["vel_horizontal"]`` from
    pos_accuracy/vel_accuracy; ``extra`` holds frame, navstat, numsats, posmode, velmode,
    orimode), ``report``, exact ``t_ns`` (UNIX ns), ``frames`` (original frame numbers of the
    returned rows), ``raw`` (the 30 fields as read, KITTI frames), ``variant`` ("sync" for
    ~10 Hz, "extract" for ~100 Hz).
    """

    imu: ImuData
    reference: Trajectory
    report: ReadReport
    t_ns: np.ndarray
    frames: np.ndarray
    raw: np.ndarray
    variant: str
    source: str = ""
    meta: dict = field(default_factory=dict)


def _parse_oxts_line(text: str, name: str) -> list[float]:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise InputError("empty OXTS file", name, line=1)
    if len(lines) > 1:
        raise InputError(f"expected one line of 30 values, found {len(lines)} lines", name, line=2)
    parts = lines[0].split()
    if len(parts) != len(OXTS_FIELDS):
        fld = OXTS_FIELDS[len(parts)] if len(parts) < len(OXTS_FIELDS) else None
        raise InputError(f"expected {len(OXTS_FIELDS)} fields, found {len(parts)}"
                         + (" (truncated?)" if len(parts) < len(OXTS_FIELDS) else ""), name, line=1, field=fld)
    out = []
    for j, tok in enumerate(parts):
        try:
            v = float(tok)
        except ValueError:
            raise InputError(f"not a number: {excerpt(tok)}", name, line=1, field=OXTS_FIELDS[j]) from None
        if not np.isfinite(v):
            raise InputError(f"non-finite value {excerpt(tok)}", name, line=1, field=OXTS_FIELDS[j])
        out.append(v)
    return out


def _local_xy(raw: np.ndarray) -> np.ndarray:
    """North/east metres of every row about the first (small-area approximation)."""
    lat = np.radians(raw[:, 0])
    lon = np.radians(raw[:, 1])
    r_m, r_n = earth.radii(lat[0])
    return np.column_stack([(lat - lat[0]) * r_m, (lon - lon[0]) * r_n * np.cos(lat[0])])


def _repair_time(t_ns: np.ndarray, raw: np.ndarray, frames: np.ndarray, report: ReadReport, src: _Source):
    """Steps 1-3 of the module docstring. Returns (t_ns, raw, frames) possibly shortened/repaired."""
    ts_name = src.name("timestamps.txt")
    # 1. exact duplicates (time stamp and data)
    keyed = {}
    for i in range(len(t_ns)):
        keyed.setdefault((int(t_ns[i]), raw[i].tobytes()), []).append(i)
    drop = []
    for idxs in keyed.values():
        if len(idxs) < 2:
            continue

        def in_seq(i):
            ok_prev = i == 0 or t_ns[i - 1] < t_ns[i]
            ok_next = i == len(t_ns) - 1 or t_ns[i] < t_ns[i + 1]
            return ok_prev and ok_next

        keep = next((i for i in idxs if in_seq(i)), idxs[0])
        for i in idxs:
            if i != keep:
                drop.append(i)
                report.add("duplicate_dropped",
                           f"frame {frames[i]} (timestamps.txt line {frames[i] + 1}) is an exact copy of frame "
                           f"{frames[keep]} (same time stamp and values) and out of sequence: dropped")
    if drop:
        m = np.ones(len(t_ns), bool)
        m[drop] = False
        t_ns, raw, frames = t_ns[m], raw[m], frames[m]
    # 2. single out-of-sequence time stamps
    xy = _local_xy(raw)
    for _ in range(len(t_ns)):
        d = np.diff(t_ns)
        bad = np.nonzero(d <= 0)[0]
        if len(bad) == 0:
            break
        i = int(bad[0])
        med = float(np.median(d[d > 0])) * 1e-9 if (d > 0).any() else 0.01
        best = None
        for k in (i, i + 1):
            if k == 0 or k == len(t_ns) - 1:
                continue
            if not (t_ns[k - 1] < t_ns[k + 1]):
                continue
            rest = np.delete(t_ns, k)
            lo, hi = max(k - 3, 0), min(k + 2, len(rest) - 1)
            if np.any(np.diff(rest[lo:hi + 1]) <= 0):
                continue
            mid = 0.5 * (xy[k - 1] + xy[k + 1])
            resid = float(np.linalg.norm(xy[k] - mid))
            speed = float(np.hypot(raw[k, _IX["vn"]], raw[k, _IX["ve"]]))
            tol = 0.02 + 0.1 * speed * med
            if resid <= tol and (best is None or resid < best[1]):
                best = (k, resid, tol)
        if best is None:
            raise InputError(f"time stamp not increasing ({(t_ns[i + 1] - t_ns[i]) * 1e-6:+.3f} ms step) and the "
                             "record cannot be repaired as a single out-of-sequence time stamp", ts_name,
                             line=int(frames[i + 1]) + 1, field="timestamp")
        k, resid, tol = best
        old = int(t_ns[k])
        t_ns[k] = (int(t_ns[k - 1]) + int(t_ns[k + 1])) // 2
        report.add("timestamp_repaired",
                   f"frame {frames[k]} (timestamps.txt line {frames[k] + 1}): time stamp {old * 1e-9:.9f} out of "
                   f"sequence; its position lies {resid * 100:.1f} cm from its neighbours' midpoint (tol "
                   f"{tol * 100:.1f} cm), so it was set to their midpoint {t_ns[k] * 1e-9:.9f}")
    return t_ns, raw, frames


def read_oxts(path, *, tz=None, drive: str | None = None, repair_time: bool = True,
              gap_factor: float = 1.5) -> KittiOxts:
    """Read a KITTI raw OXTS stream (sync or extract) from a folder or a zip.

    Parameters
    ----------
    path : drive folder, its ``oxts`` folder, or a zip of a drive.
    tz : None, float hours or a zone name -- how the zone-less wall clock maps to UNIX
        time (module docstring).
    drive : substring choosing the drive in a zip with several drives.
    repair_time : False makes any non-increasing time stamp an error.
    gap_factor : steps longer than this times the median are reported as gaps.

    Raises
    ------
    InputError
        Naming the file (``timestamps.txt`` or ``data/NNNNNNNNNN.txt``), its line and the field.
    """
    src = _Source(path, drive)
    try:
        ts_name = src.name("timestamps.txt")
        try:
            n_files = len(src.data_files())
        except InputError:
            n_files = 0                    # reported below, after the time stamps
        ts_cap = TIMESTAMP_BYTES_MIN + TIMESTAMP_BYTES_PER_FRAME * n_files
        ts_text = src.text("timestamps.txt", ts_cap, f"{TIMESTAMP_BYTES_PER_FRAME} bytes per frame for "
                                                     f"{n_files} OXTS data files")
        ts_lines = ts_text.splitlines()
        while ts_lines and not ts_lines[-1].strip():
            ts_lines.pop()
        if not ts_lines:
            raise InputError("empty file: no time stamps", ts_name, line=1)
        t_ns = np.empty(len(ts_lines), dtype=np.int64)
        for i, s in enumerate(ts_lines):
            try:
                t_ns[i] = parse_timestamp_ns(s)
            except ValueError as e:
                raise InputError(str(e), ts_name, line=i + 1, field="timestamp") from None
        files = src.data_files()
        n = len(ts_lines)
        expect = [f"data/{i:010d}.txt" for i in range(n)]
        if files != expect:
            have = set(files)
            missing = [e for e in expect if e not in have]
            extra = [f for f in files if f not in set(expect)]
            if missing:
                raise InputError(f"{len(missing)} of {n} OXTS data files missing (first: {missing[0]}); "
                                 f"timestamps.txt has {n} lines", src.name(missing[0]), field="frame")
            raise InputError(f"{len(extra)} OXTS data files have no time stamp (first: {excerpt(extra[0])}); "
                             f"timestamps.txt has {n} lines", src.name(extra[0][:EXCERPT_CHARS]), field="frame")
        raw = np.empty((n, len(OXTS_FIELDS)))
        for i, rel in enumerate(expect):
            name = src.name(rel)
            raw[i] = _parse_oxts_line(src.text(rel, MAX_DATA_FILE_BYTES, "one line of 30 numbers"), name)
    finally:
        src.close()
    report = ReadReport(source=src.label, n_read=n)
    # plausibility (file of the first offending frame)
    for j, nm in enumerate(OXTS_FIELDS):
        lo, hi, hint = _RANGES[nm]
        bad = (raw[:, j] < lo) | (raw[:, j] > hi)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"value {raw[i, j]!r} outside the plausible range [{lo:g}, {hi:g}] ({hint})",
                             src.name(expect[i]), line=1, field=nm)
    for nm in ("navstat", "numsats", "posmode", "velmode", "orimode"):
        col = raw[:, _IX[nm]]
        if np.any(col != np.round(col)):
            i = int(np.argmax(col != np.round(col)))
            raise InputError(f"expected an integer code, got {col[i]!r}", src.name(expect[i]), line=1, field=nm)
    amag = float(np.median(np.linalg.norm(raw[:, 11:14], axis=1)))
    if not 3.0 < amag < 30.0:
        raise InputError(f"median |a| = {amag:.3g}: expected m/s^2 with gravity (about 9.8)", src.name(expect[0]),
                         line=1, field="az")
    frames = np.arange(n)
    if repair_time:
        t_ns, raw, frames = _repair_time(t_ns, raw, frames, report, src)
    d = np.diff(t_ns)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError(f"time stamp not increasing: step {d[i - 1] * 1e-6:+.3f} ms", ts_name,
                         line=int(frames[i]) + 1, field="timestamp")
    if len(t_ns) < 2:
        raise InputError(f"need at least 2 frames, got {len(t_ns)}", ts_name, line=1)
    off, time_base = _utc_offset_ns(tz, int(t_ns[0]), int(t_ns[-1]), ts_name)
    t_ns = t_ns - off
    t = (t_ns // 1_000_000_000).astype(np.float64) + (t_ns % 1_000_000_000).astype(np.float64) * 1e-9
    report_gaps(t, report, factor=gap_factor, line_of=lambda i: f"{int(frames[i]) + 1} of timestamps.txt")
    report.n_returned = len(t)
    dt_med = float(np.median(np.diff(t)))
    variant = "sync" if dt_med > 0.05 else "extract"
    report.note(f"time base: {time_base}")
    report.note(f"{variant} drive, median dt {dt_med * 1e3:.3f} ms; frames {n}, returned {len(t)}")
    report.note("alt is returned unchanged; its datum is not stated (values fit mean-sea-level heights)")
    report.note("reference = the OXTS RT3003's own RTK/INS solution, not independent of its IMU")

    gyro = flu_to_frd(raw[:, [_IX["wx"], _IX["wy"], _IX["wz"]]])
    accel = flu_to_frd(raw[:, [_IX["ax"], _IX["ay"], _IX["az"]]])
    imu = ImuData(t, gyro, accel, kind="rate", source=src.label, time_base=time_base)
    lla = np.column_stack([np.radians(raw[:, 0]), np.radians(raw[:, 1]), raw[:, 2]])
    v_n = np.column_stack([raw[:, _IX["vn"]], raw[:, _IX["ve"]], -raw[:, _IX["vu"]]])
    rpy = kitti_rpy_to_ned(raw[:, [_IX["roll"], _IX["pitch"], _IX["yaw"]]])
    ref = Trajectory(t, lla, v_n, rpy, source=src.label + " (OXTS solution)", time_base=time_base,
                     std={"pos_horizontal": raw[:, _IX["pos_accuracy"]].copy(),
                          "vel_horizontal": raw[:, _IX["vel_accuracy"]].copy()},
                     extra={"frame": frames.astype(float), "navstat": raw[:, _IX["navstat"]].copy(),
                            "numsats": raw[:, _IX["numsats"]].copy(), "posmode": raw[:, _IX["posmode"]].copy(),
                            "velmode": raw[:, _IX["velmode"]].copy(), "orimode": raw[:, _IX["orimode"]].copy()})
    return KittiOxts(imu, ref, report, t_ns, frames, raw, variant, src.label,
                     {"dt_median": dt_med, "utc_offset_ns": off})


# --- simulators ---------------------------------------------------------------------------
def _interp_rows(t, tk, x):
    return np.column_stack([np.interp(t, tk, x[:, j]) for j in range(x.shape[1])])


def _sample_times(reference: Trajectory, rate_hz: float, t_start=None, t_end=None):
    if not rate_hz > 0:
        raise InputError(f"rate must be positive, got {rate_hz!r}", field="rate_hz")
    t0 = reference.t[0] if t_start is None else max(t_start, reference.t[0])
    t1 = reference.t[-1] if t_end is None else min(t_end, reference.t[-1])
    k0 = np.ceil(t0 * rate_hz - 1e-9)
    k1 = np.floor(t1 * rate_hz + 1e-9)
    t = np.arange(k0, k1 + 1) / rate_hz
    return t[(t >= reference.t[0]) & (t <= reference.t[-1])]


def simulate_gnss(reference: Trajectory, rate_hz: float = 1.0, sigma_h: float = 3.0, sigma_v: float = 5.0,
                  seed: int = 0, *, lever_arm_b=None, vel_sigma: float | None = None, outages=(),
                  t_start=None, t_end=None) -> GnssData:
    """GNSS fixes simulated from a reference trajectory (``simulated=True``).

    Fix epochs are the multiples of ``1/rate_hz`` inside the reference; the reference is
    linearly interpolated there. White Gaussian noise with ``sigma_h`` [m] per horizontal
    axis (N and E independently) and ``sigma_v`` [m] down is added; ``std_ned`` carries these
    sigmas. ``lever_arm_b`` (FRD, m) puts the fix at the antenna: ``r + C_bn l``.
    ``vel_sigma`` [m/s] adds noisy NED velocities. ``outages`` is a list of (t0, t1) with no
    fixes. The same seed gives the same fixes.
    """
    if not (sigma_h > 0 and sigma_v > 0):
        raise InputError("GNSS sigmas must be positive", field="sigma_h/sigma_v")
    rng = np.random.default_rng(seed)
    t = _sample_times(reference, rate_hz, t_start, t_end)
    for a, b in outages:
        t = t[(t < a) | (t > b)]
    if len(t) == 0:
        raise InputError("no GNSS epochs inside the reference time span", reference.source, field="time")
    lla = _interp_rows(t, reference.t, reference.lla)
    if lever_arm_b is not None:
        q = rotation.slerp(t, reference.t, rotation.euler_to_quat(reference.rpy))
        off_n = np.einsum("nij,j->ni", rotation.quat_to_dcm(q), np.asarray(lever_arm_b, float))
        r_m, r_n = earth.radii(lla[:, 0])
        lla = lla + np.column_stack([off_n[:, 0] / (r_m + lla[:, 2]),
                                     off_n[:, 1] / ((r_n + lla[:, 2]) * np.cos(lla[:, 0])), -off_n[:, 2]])
    noise = rng.standard_normal((len(t), 3)) * np.array([sigma_h, sigma_h, sigma_v])
    r_m, r_n = earth.radii(lla[:, 0])
    lla = lla + np.column_stack([noise[:, 0] / (r_m + lla[:, 2]),
                                 noise[:, 1] / ((r_n + lla[:, 2]) * np.cos(lla[:, 0])), -noise[:, 2]])
    std = np.tile([sigma_h, sigma_h, sigma_v], (len(t), 1)).astype(float)
    vel = vstd = None
    if vel_sigma is not None:
        vel = _interp_rows(t, reference.t, reference.v_n) + rng.standard_normal((len(t), 3)) * vel_sigma
        vstd = np.full((len(t), 3), float(vel_sigma))
    return GnssData(t, lla, std, vel, vstd, source=f"simulated GNSS from {reference.source} (seed {seed})",
                    time_base=reference.time_base, simulated=True)


def forward_speed(reference: Trajectory) -> np.ndarray:
    """Signed speed along the body x axis, ``(C_bn^T v_n)_x`` [m/s]."""
    C = rotation.euler_to_dcm(reference.rpy)
    return np.einsum("nij,ni->nj", C, reference.v_n)[:, 0]


def simulate_odometer(reference: Trajectory, rate_hz: float = 10.0, scale_error: float = 0.0,
                      noise_std: float = 0.05, seed: int = 0, *, tick_size: float | None = None,
                      t_start=None, t_end=None) -> OdometerData:
    """Odometer speeds simulated from the reference forward speed (``simulated=True``).

    ``speed = (1 + scale_error) * v_fwd + noise``. Without ``tick_size`` the speed is sampled
    at the epochs; with ``tick_size`` [m per tick] the scaled travelled distance is counted
    in whole ticks (floor) and each speed is ``ticks in the interval * tick_size / dt`` --
    the quantization of a real wheel encoder -- before noise is added. ``std`` is
    ``sqrt(noise_std^2 + tick_size^2 / (6 dt^2))`` (the last term is the variance of the
    difference of two uniform quantization errors).
    """
    if noise_std < 0:
        raise InputError("noise_std must be >= 0", field="noise_std")
    rng = np.random.default_rng(seed)
    t = _sample_times(reference, rate_hz, t_start, t_end)
    if len(t) < 2:
        raise InputError("fewer than 2 odometer epochs inside the reference", reference.source, field="time")
    v = forward_speed(reference) * (1.0 + scale_error)
    if tick_size is None:
        speed = np.interp(t, reference.t, v)
        std = np.full(len(t), float(noise_std))
    else:
        if not tick_size > 0:
            raise InputError("tick_size must be positive", field="tick_size")
        s_ref = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(reference.t))])
        ticks = np.floor(np.interp(t, reference.t, s_ref) / tick_size)
        dt = np.diff(t)
        speed = np.diff(ticks) * tick_size / dt
        t = t[1:]
        std = np.sqrt(noise_std**2 + tick_size**2 / (6.0 * dt**2))
    speed = speed + rng.standard_normal(len(t)) * noise_std
    return OdometerData(t, speed, std, source=f"simulated odometer from {reference.source} (seed {seed}, "
                                              f"scale error {scale_error:+g})",
                        time_base=reference.time_base, simulated=True)
