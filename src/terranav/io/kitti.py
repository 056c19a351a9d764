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
Many KITTI raw drives have damaged ``timestamps.txt``/``data`` sequences. The reader repairs
what it can, in this order, and counts each kind in the report (``report.counts``; the lines
are in ``report.issues``; the run carries the counts into metrics.json as ``input_repairs``).
Whether a record fits a place in the time line is decided by its data: its position must lie
within ``FIT_ABS_M + FIT_REL * |v| * median dt`` (3 cm + a quarter of a sample's travel) of
each neighbour's position carried to its time stamp with the OXTS's own velocities.

1. *Repeated records* (the same 30 values as another record -- a block of records copied a
   few records earlier or later, with the same time stamps or re-stamped): of each set, the
   record whose time stamp fits between its neighbours in the file and whose position fits
   its time stamp is kept (among equals the earliest stamp, then the first in the file); the
   copies are dropped (``duplicate_dropped`` per record, ``duplicate_block`` per run of
   copies). The 2011_10_03_drive_0042 extract has one: frame 9991 is a byte-identical copy of
   frame 9997 (t = ...58.112980477) inserted between 58.0430 and 58.0630; dropping it leaves
   a 20 ms gap where the 58.053 sample is missing. (Interpolating its time stamp instead
   would put data of 58.113 at 58.053, 60 ms off.) Copies that follow the kept record in the
   file at later time stamps are a *frozen* output (``frozen_dropped`` per record,
   ``frozen_run`` per run): the data are stale, so they are dropped and the gap is kept.
2. *Order*: at each backward or zero step, either the stretch of the file is in the wrong
   order -- sorted by time stamp every record's position fits its neighbours -- and it is put
   in time order (``pair_swapped`` for two adjacent records, ``reordered`` for more, at most
   ``MAX_REORDER_WINDOW`` records), or one time stamp is wrong -- the record's data fit the
   midpoint of its neighbours' stamps -- and it is set to that midpoint
   (``timestamp_repaired``). Otherwise no consistent time line exists: :class:`InputError`
   names timestamps.txt, the lines and why, in one line.
3. *Frozen sensors* inside a record: accelerations and angular rates that repeat the
   previous record's exactly (``imu_frozen``), or a position that repeats while the velocity
   says the unit moved (``position_frozen``), are listed and counted; the records are kept.
4. *Gaps* (steps longer than 1.5 times the median) are kept (no data are invented) and
   listed (``gap``).

``repair_time=False`` skips steps 1-3: any non-increasing time stamp is an error.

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


#: kinds of records the reader drops (``n_read - n_returned`` is their sum)
DROPPED_KINDS = ("duplicate_dropped", "frozen_dropped")
#: most records one re-sorted stretch of the file may span; a longer disorder is refused
MAX_REORDER_WINDOW = 64
#: a record fits a place in the time line when its position lies within
#: ``FIT_ABS_M + FIT_REL * |v| * median dt`` of where its neighbours' positions and the OXTS
#: velocities put it (one sample misplaced is ``|v| * median dt`` off)
FIT_ABS_M = 0.03
FIT_REL = 0.25
_IMU_COLS = slice(_IX["ax"], _IX["wu"] + 1)


def _lines(frames, rows) -> str:
    """'line 12' or 'lines 12-15' of timestamps.txt for file rows (original frames)."""
    f = sorted(int(frames[r]) + 1 for r in rows)
    return f"line {f[0]}" if len(f) == 1 else (f"lines {f[0]}-{f[-1]}" if f[-1] - f[0] == len(f) - 1
                                                else "lines " + ", ".join(map(str, f)))


def _frames_text(frames, rows) -> str:
    f = sorted(int(frames[r]) for r in rows)
    return f"frame {f[0]}" if len(f) == 1 else f"frames {f[0]}-{f[-1]}"


def _runs(rows):
    """Consecutive runs of a sorted list of ints."""
    out = []
    for r in rows:
        if out and r == out[-1][-1] + 1:
            out[-1].append(r)
        else:
            out.append([r])
    return out


class _Motion:
    """Positions (local north/east) and NE velocities of the records, to test whether a record
    fits a time stamp between neighbours: its position must lie near each neighbour's position
    carried to that stamp by the mean of the two records' velocities (trapezoid); the worse of
    the two decides."""

    def __init__(self, raw: np.ndarray, dt_med: float):
        self.xy = _local_xy(raw)
        self.v = raw[:, [_IX["vn"], _IX["ve"]]]
        self.dt_med = dt_med

    def fit(self, i: int, ti: int, t_ns: np.ndarray, nbrs) -> tuple[float, float]:
        """(residual [m], tolerance [m]) of record ``i`` at stamp ``ti`` [ns] between ``nbrs``."""
        nbrs = [j for j in nbrs if j is not None]
        tol = FIT_ABS_M + FIT_REL * float(np.hypot(*self.v[i])) * self.dt_med
        if not nbrs:
            return 0.0, tol
        return max(float(np.linalg.norm(self.xy[i] - self.xy[j]
                                        - 0.5 * (self.v[j] + self.v[i]) * ((int(ti) - int(t_ns[j])) * 1e-9)))
                   for j in nbrs), tol

    def take(self, m):
        self.xy, self.v = self.xy[m], self.v[m]


def _drop_copies(t_ns, raw, frames, mo: _Motion, report: ReadReport):
    """Step 1: records whose 30 values repeat another record's. One of each set is kept -- the
    one whose time stamp fits between its neighbours in the file and whose position fits its
    time stamp; among equals the earliest stamp, then the first in the file -- and the others
    are dropped: ``frozen_dropped`` for copies that follow the kept record in the file at later
    stamps (the OXTS output froze), ``duplicate_dropped`` otherwise (same stamp, or re-stamped;
    ``duplicate_block`` and ``frozen_run`` count their runs). Returns the mask of kept records."""
    n = len(t_ns)
    keep = np.ones(n, bool)
    groups: dict = {}
    for i in range(n):
        groups.setdefault(raw[i].tobytes(), []).append(i)
    multi = [g for g in groups.values() if len(g) > 1]
    if not multi:
        return keep
    anchor = np.ones(n, bool)
    for g in multi:
        anchor[g] = False
    ai = np.flatnonzero(anchor)
    by_t = ai[np.argsort(t_ns[ai], kind="stable")]
    ta = t_ns[by_t]
    dropped = {}                       # row -> (kind, kept row, residual, kept residual)
    for g in multi:
        score = {}
        for m in g:
            k = int(np.searchsorted(ai, m))
            p = int(ai[k - 1]) if k > 0 else None
            q = int(ai[k]) if k < len(ai) else None
            bracketed = (p is None or t_ns[p] < t_ns[m]) and (q is None or t_ns[m] < t_ns[q])
            k = int(np.searchsorted(ta, t_ns[m]))
            nb = [int(by_t[k - 1]) if k > 0 else None, int(by_t[k]) if k < len(by_t) else None]
            r, tol = mo.fit(m, t_ns[m], t_ns, nb)
            score[m] = ((not (bracketed and r <= tol), r > tol, not bracketed, int(t_ns[m]), m), r)
        kept = min(g, key=lambda m: score[m][0])
        for m in g:
            if m == kept:
                continue
            frozen = m > kept and all(j in g for j in range(kept, m + 1)) and bool(np.all(np.diff(t_ns[kept:m + 1]) > 0))
            dropped[m] = ("frozen_dropped" if frozen else "duplicate_dropped", kept, score[m][1], score[kept][1])
    keep[list(dropped)] = False
    for kind in ("duplicate_dropped", "frozen_dropped"):
        for run in _runs(sorted(r for r, d in dropped.items() if d[0] == kind)):
            src_rows = [dropped[r][1] for r in run]
            same_t = all(t_ns[r] == t_ns[dropped[r][1]] for r in run)
            what = f"{_frames_text(frames, run)} (timestamps.txt {_lines(frames, run)})"
            orig = _frames_text(frames, src_rows)
            if kind == "frozen_dropped":
                msg = (f"{what} repeat the 30 values of {orig} at later time stamps (the OXTS output froze): "
                       "dropped, the gap is kept")
            elif same_t:
                msg = (f"{what} {'is an exact copy' if len(run) == 1 else 'are exact copies'} of {orig} (same time "
                       "stamp and values) and out of sequence: dropped")
            else:
                rr = max(dropped[r][2] for r in run)
                rk = max(dropped[r][3] for r in run)
                msg = (f"{what} repeat{'s' if len(run) == 1 else ''} the values of {orig} under other time stamps; "
                       f"the copy's position lies up to {rr:.2f} m from where its time stamp puts it, the kept "
                       f"record's {rk:.3f} m: dropped")
            report.add(kind, msg, n=len(run))
            report.counts["duplicate_block" if kind == "duplicate_dropped" else "frozen_run"] += 1
    return keep


def _order(t_ns, raw, frames, mo: _Motion, report: ReadReport, ts_name: str):
    """Step 2: make the time line increasing. At each backward or zero step, two readings are
    tried: the stretch of the file is in the wrong order (sorted by time stamp, every record's
    position fits between its new neighbours: ``pair_swapped`` for two adjacent records,
    ``reordered`` otherwise), or one time stamp is wrong (the record's position fits the
    midpoint of its neighbours' stamps: ``timestamp_repaired``). When neither holds, no
    consistent time line exists and :class:`InputError` names the lines and why."""
    n = len(t_ns)
    for _ in range(n + 1):
        d = np.diff(t_ns)
        bad = np.flatnonzero(d <= 0)
        if len(bad) == 0:
            return t_ns, raw, frames
        i = int(bad[0])
        a, b = i, i + 1
        capped = False
        while True:
            seg = t_ns[a:b + 1]
            grow = False
            if a > 0 and t_ns[a - 1] >= seg.min():
                a, grow = a - 1, True
            if b < n - 1 and t_ns[b + 1] <= seg.max():
                b, grow = b + 1, True
            if not grow:
                break
            if b - a + 1 > MAX_REORDER_WINDOW:
                capped = True
                break
        # (a) the records are in the wrong order
        sort_ok, sort_worst, idx = False, None, None
        if not capped:
            idx = a + np.argsort(t_ns[a:b + 1], kind="stable")
            if np.all(np.diff(t_ns[idx]) > 0):
                seq = ([a - 1] if a > 0 else []) + [int(x) for x in idx] + ([b + 1] if b < n - 1 else [])
                off = 1 if a > 0 else 0
                sort_ok = True
                for p in range(len(idx)):
                    r_, tol = mo.fit(seq[p + off], t_ns[seq[p + off]], t_ns,
                                     [seq[p + off - 1] if p + off > 0 else None,
                                      seq[p + off + 1] if p + off + 1 < len(seq) else None])
                    if sort_worst is None or r_ - tol > sort_worst[1] - sort_worst[2]:
                        sort_worst = (seq[p + off], r_, tol)
                    sort_ok &= r_ <= tol
        if sort_ok:
            moved = [int(x) for j, x in enumerate(idx) if x != a + j]
            stamps = ", ".join(f"{t_ns[x] * 1e-9:.6f}" for x in range(a, b + 1))
            if len(moved) == 2 and b == a + 1:
                report.add("pair_swapped",
                           f"{_frames_text(frames, moved)} (timestamps.txt {_lines(frames, moved)}) are in the wrong "
                           f"order in the file (time stamps {stamps}); their positions fit their time stamps: "
                           "swapped back")
            else:
                report.add("reordered",
                           f"{len(moved)} records of {_frames_text(frames, range(a, b + 1))} (timestamps.txt "
                           f"{_lines(frames, range(a, b + 1))}) are out of order in the file; sorted by time stamp "
                           "their positions fit: put in time order", n=len(moved))
            t_ns[a:b + 1], raw[a:b + 1], frames[a:b + 1] = t_ns[idx], raw[idx], frames[idx]
            mo.xy[a:b + 1], mo.v[a:b + 1] = mo.xy[idx], mo.v[idx]
            continue
        # (b) one time stamp is wrong, the data are in sequence
        best = None
        for k in (i, i + 1):
            if k == 0 or k == n - 1 or not (t_ns[k - 1] < t_ns[k + 1]):
                continue
            rest = np.delete(t_ns, k)
            lo, hi = max(k - 3, 0), min(k + 2, len(rest) - 1)
            if np.any(np.diff(rest[lo:hi + 1]) <= 0):
                continue
            mid = (int(t_ns[k - 1]) + int(t_ns[k + 1])) // 2
            resid, tol = mo.fit(k, mid, t_ns, [k - 1, k + 1])
            if resid <= tol and (best is None or resid < best[1]):
                best = (k, resid, tol, mid)
        if best is not None:
            k, resid, tol, mid = best
            old = int(t_ns[k])
            t_ns[k] = mid
            report.add("timestamp_repaired",
                       f"frame {frames[k]} (timestamps.txt line {frames[k] + 1}): time stamp {old * 1e-9:.9f} out of "
                       f"sequence; its position lies {resid * 100:.1f} cm from where its neighbours put it at their "
                       f"midpoint (tol {tol * 100:.1f} cm), so it was set to that midpoint {mid * 1e-9:.9f}")
            continue
        step = (int(t_ns[i + 1]) - int(t_ns[i])) * 1e-6
        if capped:
            why = (f"the disorder spans more than {MAX_REORDER_WINDOW} records "
                   f"({_lines(frames, range(a, b + 1))} and on)")
        elif sort_worst is None:
            why = "two records carry the same time stamp with different values"
        else:
            w, r_, tol = sort_worst
            why = (f"sorted by time stamp, the record of line {int(frames[w]) + 1} lies {r_:.2f} m from where its "
                   f"neighbours' positions and velocities put it (tolerance {tol:.2f} m)")
        raise InputError(f"no consistent time line: time stamp goes {'back' if step < 0 else 'nowhere'} "
                         f"({step:+.3f} ms step) at {_lines(frames, [i + 1])} within {_lines(frames, range(a, b + 1))}"
                         f"; {why}, and no single out-of-sequence time stamp explains it", ts_name,
                         line=int(frames[i + 1]) + 1, field="timestamp")
    raise AssertionError("unreachable")


def _flag_frozen(raw, frames, t_ns, report: ReadReport):
    """Step 3: runs of records whose accelerations and angular rates repeat the previous
    record's exactly (``imu_frozen``), or whose position repeats while the velocity says the
    unit moved more than 5 cm (``position_frozen``): listed and counted, kept."""
    if len(raw) < 2:
        return
    same_imu = np.all(raw[1:, _IMU_COLS] == raw[:-1, _IMU_COLS], axis=1)
    moved = np.hypot(raw[1:, _IX["vn"]], raw[1:, _IX["ve"]]) * (np.diff(t_ns) * 1e-9) > 0.05
    same_pos = np.all(raw[1:, :2] == raw[:-1, :2], axis=1) & moved
    for kind, mask, what in (("imu_frozen", same_imu, "accelerations and angular rates"),
                             ("position_frozen", same_pos, "latitude and longitude")):
        for run in _runs([int(j) + 1 for j in np.flatnonzero(mask)]):
            report.add(kind, f"{_frames_text(frames, run)} (timestamps.txt {_lines(frames, run)}): the {what} repeat "
                             f"frame {int(frames[run[0] - 1])}'s exactly (a frozen sensor?): kept", n=len(run))


def _repair_time(t_ns: np.ndarray, raw: np.ndarray, frames: np.ndarray, report: ReadReport, src: _Source):
    """Steps 1-3 of the module docstring. Returns (t_ns, raw, frames) possibly shortened/repaired."""
    ts_name = src.name("timestamps.txt")
    d = np.diff(t_ns)
    dt_med = float(np.median(d[d > 0])) * 1e-9 if (d > 0).any() else 0.01
    mo = _Motion(raw, dt_med)
    keep = _drop_copies(t_ns, raw, frames, mo, report)
    if not keep.all():
        t_ns, raw, frames = t_ns[keep], raw[keep], frames[keep]
        mo.take(keep)
    t_ns, raw, frames = t_ns.copy(), raw.copy(), frames.copy()
    t_ns, raw, frames = _order(t_ns, raw, frames, mo, report, ts_name)
    _flag_frozen(raw, frames, t_ns, report)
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
            raise InputError(f"value {float(raw[i, j])!r} outside the plausible range [{lo:g}, {hi:g}] ({hint})",
                             src.name(expect[i]), line=1, field=nm)
    for nm in ("navstat", "numsats", "posmode", "velmode", "orimode"):
        col = raw[:, _IX[nm]]
        if np.any(col != np.round(col)):
            i = int(np.argmax(col != np.round(col)))
            raise InputError(f"expected an integer code, got {float(col[i])!r}", src.name(expect[i]), line=1, field=nm)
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
