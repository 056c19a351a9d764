"""Fault injection into a copy of a KITTI raw OXTS drive (tests and benchmarks of the reader's
time-line repair, :mod:`terranav.io.kitti`).

The faults are those of real KITTI raw drives, written as text into ``timestamps.txt`` and
``data/NNNNNNNNNN.txt`` exactly as a damaged recording would hold them:

``duplicate_block``
    a block of 1-10 records (time stamps and values) copied 1-10 records before or after
    itself (the 2011_10_03_drive_0042 extract has one of one record, placed 6 records early);
``restamped_block``
    a block of 1-10 records copied 1-10 records after itself under new time stamps that fit
    where the copy sits (spaced evenly inside the step it is inserted into);
``swapped_pair``
    two adjacent records in the wrong order in the file;
``gap``
    the records of 0.05-2 s deleted (at least one);
``frozen``
    1-5 records whose values are overwritten by the record before them (the output froze;
    the time stamps go on);
``stamp``
    one time stamp replaced by its predecessor's (a zero step; the data stay in sequence).

Faults sit in disjoint windows of the file, away from any place where the source drive's own
time stamps do not increase. :func:`inject` returns what it did, including which source
records the faulty copy no longer holds (``lost``) -- a repaired read must return every
other record of the clean read unchanged.
"""

from __future__ import annotations

import datetime as _dt
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: every kind :func:`inject` knows, in the order of the tables
FAULT_KINDS = ("duplicate_block", "restamped_block", "swapped_pair", "gap", "frozen", "stamp")
#: kinds after which the repaired read holds every clean record (the stamp kind changes one stamp)
LOSSLESS = ("duplicate_block", "restamped_block", "swapped_pair")
#: the KITTI reader's repair count that rises by one per injected fault of each kind
COUNTED_AS = {"duplicate_block": "duplicate_block", "restamped_block": "duplicate_block",
              "swapped_pair": "pair_swapped", "gap": "gap", "frozen": "frozen_run", "stamp": "timestamp_repaired"}


@dataclass
class Fault:
    kind: str
    #: source rows (0-based frames of the clean drive) the fault concerns
    rows: tuple
    #: records added (copies), swapped (pairs: 1), deleted or overwritten
    records: int
    #: 1-based line of the faulty copy's timestamps.txt where the fault shows (the first copy,
    #: the first of the pair, the record after the gap, the first frozen record, the bad stamp)
    line: int = 0


@dataclass
class FaultyDrive:
    path: Path
    faults: list = field(default_factory=list)
    #: source rows whose records the faulty copy no longer holds (deleted or overwritten)
    lost: set = field(default_factory=set)

    def count(self, kind: str) -> int:
        return sum(1 for f in self.faults if f.kind == kind)


def _ns(stamp: str) -> int:
    day, frac = (stamp.strip().split(".") + ["0"])[:2]
    d = _dt.datetime.strptime(day, "%Y-%m-%d %H:%M:%S").replace(tzinfo=_dt.timezone.utc)
    return int(d.timestamp()) * 1_000_000_000 + int(frac.ljust(9, "0")[:9])


def _stamp(ns: int) -> str:
    s, f = divmod(int(ns), 1_000_000_000)
    d = _dt.datetime.fromtimestamp(s, _dt.timezone.utc)
    return f"{d:%Y-%m-%d %H:%M:%S}.{f:09d}"


def _window(kind: str, rng, dt: float) -> tuple[int, dict]:
    """Rows a fault of ``kind`` spans and its random parameters."""
    if kind in ("duplicate_block", "restamped_block"):
        k, off = int(rng.integers(1, 11)), int(rng.integers(1, 11))
        return k + off + 2, {"k": k, "off": off, "before": bool(rng.random() < 0.5)}
    if kind == "gap":
        dur = float(rng.uniform(0.05, 2.0))
        return max(int(np.ceil(dur / dt)), 1) + 3, {"dur": dur}
    if kind == "frozen":
        m = int(rng.integers(1, 6))
        return m + 3, {"m": m}
    return 4, {}


def inject(src, dst, faults: dict, seed: int, *, margin: int = 3) -> FaultyDrive:
    """Copy the drive ``src`` (a folder with ``oxts/``) to ``dst`` with ``faults`` (kind ->
    how many) injected at random disjoint places drawn with ``seed``."""
    src, dst = Path(src), Path(dst)
    oxts = src / "oxts" if (src / "oxts").is_dir() else src
    stamps = (oxts / "timestamps.txt").read_text().splitlines()
    while stamps and not stamps[-1].strip():
        stamps.pop()
    data = [(oxts / "data" / f"{i:010d}.txt").read_text() for i in range(len(stamps))]
    t = np.array([_ns(s) for s in stamps], dtype=np.int64)
    n = len(t)
    dt = float(np.median(np.diff(t))) * 1e-9
    # rows near the source's own faults (non-increasing stamps, repeated values) are left alone
    bad = np.zeros(n, bool)
    for j in np.flatnonzero(np.diff(t) <= 0):
        bad[max(j - 12, 0):j + 13] = True
    seen = {}
    for i, d in enumerate(data):
        if d in seen:
            for j in (seen[d], i):
                bad[max(j - 12, 0):j + 13] = True
        seen[d] = i
    rng = np.random.default_rng(seed)
    todo = [k for k in FAULT_KINDS for _ in range(int(faults.get(k, 0)))]
    unknown = set(faults) - set(FAULT_KINDS)
    if unknown:
        raise ValueError(f"unknown fault kinds {sorted(unknown)}; known: {FAULT_KINDS}")
    rng.shuffle(todo)
    taken = np.zeros(n, bool)
    taken[:margin] = taken[n - margin:] = True
    placed = []
    for kind in todo:
        for _ in range(200):
            w, par = _window(kind, rng, dt)
            if w + 2 > n:
                continue
            s = int(rng.integers(0, n - w))
            lo, hi = max(s - margin, 0), min(s + w + margin, n)
            if not (taken[lo:hi].any() or bad[s:s + w].any()):
                taken[lo:hi] = True
                placed.append((s, w, kind, par))
                break
        else:
            raise ValueError(f"no room for another {kind} fault in {n} records")
    recs = [[stamps[i], data[i]] for i in range(n)]
    out = FaultyDrive(Path(dst))
    for s, w, kind, par in sorted(placed, reverse=True):        # from the end: indices before s stay valid
        if kind in ("duplicate_block", "restamped_block"):
            k, off = par["k"], par["off"]
            if kind == "duplicate_block" and par["before"]:
                block = range(s + 1 + off, s + 1 + off + k)     # copied `off` records before itself
                at = s + 1
                copy = [list(recs[i]) for i in block]
            else:
                block = range(s + 1, s + 1 + k)
                at = s + 1 + k + off                            # inserted before row `at`
                copy = [list(recs[i]) for i in block]
                if kind == "restamped_block":
                    a, b = _ns(recs[at - 1][0]), _ns(recs[at][0])
                    for j, c in enumerate(copy):
                        c[0] = _stamp(a + (b - a) * (j + 1) // (k + 1))
            recs[at:at] = copy
            out.faults.append(Fault(kind, tuple(block), k, at + 1))
        elif kind == "swapped_pair":
            recs[s + 1], recs[s + 2] = recs[s + 2], recs[s + 1]
            out.faults.append(Fault(kind, (s + 1, s + 2), 1, s + 2))
        elif kind == "gap":
            t0 = t[s]
            rows = [i for i in range(s + 1, s + w - 1) if t[i] - t0 <= par["dur"] * 1e9] or [s + 1]
            del recs[rows[0]:rows[-1] + 1]
            out.faults.append(Fault(kind, tuple(rows), len(rows), rows[0] + 1))
            out.lost.update(rows)
        elif kind == "frozen":
            rows = list(range(s + 1, s + 1 + par["m"]))
            for i in rows:
                recs[i][1] = recs[s][1]
            out.faults.append(Fault(kind, tuple(rows), len(rows), rows[0] + 1))
            out.lost.update(rows)
        elif kind == "stamp":
            recs[s + 1][0] = recs[s][0]
            out.faults.append(Fault(kind, (s + 1,), 1, s + 2))
    out.faults.reverse()
    shift = 0                       # lines were counted before the edits of earlier windows
    for f in out.faults:
        f.line += shift
        shift += {"duplicate_block": f.records, "restamped_block": f.records, "gap": -f.records}.get(f.kind, 0)
    dst_oxts = out.path / "oxts"
    if dst_oxts.exists():
        shutil.rmtree(dst_oxts)
    (dst_oxts / "data").mkdir(parents=True)
    if (oxts / "dataformat.txt").exists():
        shutil.copyfile(oxts / "dataformat.txt", dst_oxts / "dataformat.txt")
    (dst_oxts / "timestamps.txt").write_text("".join(r[0] + "\n" for r in recs))
    for i, r in enumerate(recs):
        (dst_oxts / "data" / f"{i:010d}.txt").write_text(r[1])
    return out


def horizontal_difference(a, b) -> tuple[float, int]:
    """Largest horizontal distance [m] between two trajectories at their common epochs (equal
    time stamps; no interpolation across a gap), and the number of those epochs."""
    from ..core import earth

    t, ia, ib = np.intersect1d(a.t, b.t, return_indices=True)
    if len(t) == 0:
        return float("nan"), 0
    la, lb = a.lla[ia], b.lla[ib]
    r_m, r_n = earth.radii(la[:, 0])
    dn = (la[:, 0] - lb[:, 0]) * (r_m + la[:, 2])
    de = (la[:, 1] - lb[:, 1]) * (r_n + la[:, 2]) * np.cos(la[:, 0])
    return float(np.max(np.hypot(dn, de))), int(len(t))
