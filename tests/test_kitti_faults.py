"""KITTI time-line repair under injected faults (issue #15 point 3), on every KITTI drive in
../shared/data: repeated blocks of records (same stamps or re-stamped), swapped pairs, gaps,
frozen outputs and single wrong stamps are written into a temporary copy of the drive with
fixed seeds (:mod:`terranav.sim.kitti_faults`). The repaired read must return exactly the
clean read's records except those the faults destroyed, and count every fault; the shipped
example run on the faulty copy must match the clean run to 1 cm horizontally."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest

from conftest import REPO
from terranav.core.exceptions import InputError
from terranav.io import kitti
from terranav.sim.kitti_faults import COUNTED_AS, FAULT_KINDS, LOSSLESS, horizontal_difference, inject

#: drive -> (its shipped example, faults of each kind injected in the reader tests)
DRIVES = {"kitti_raw_2011_09_26_drive_0001_extract": ("kitti_0001_city", 6),
          "kitti_raw_2011_09_26_drive_0013_sync": ("kitti_0013_sync", 2),
          "kitti_raw_2011_10_03_drive_0042_extract": ("kitti_0042_highway", 8)}

_CLEAN: dict = {}

sys.path.insert(0, str(REPO / "benchmarks"))
from kitti_fault_table import example_run  # noqa: E402  (the benchmark's run: one definition)


def _clean(shared_data, drive):
    if drive not in _CLEAN:
        _CLEAN[drive] = kitti.read_oxts(shared_data(drive))
    return _CLEAN[drive]


def _added(k, clean) -> dict:
    """Report counts of the faulty read minus the clean read's (the 0042 drive has its own)."""
    c, c0 = k.report.counts, clean.report.counts
    return {x: c[x] - c0[x] for x in set(c) | set(c0) if c[x] != c0[x]}


def _check_records(k, clean, fd, stamp_tol_ns=0):
    keep = np.array([f not in fd.lost for f in clean.frames])
    assert len(k.raw) == keep.sum()
    assert np.array_equal(k.raw, clean.raw[keep])          # the same records, in the same order
    assert np.abs(k.t_ns - clean.t_ns[keep]).max() <= stamp_tol_ns
    r = k.report
    assert r.n_read - r.n_returned == sum(r.counts[x] for x in kitti.DROPPED_KINDS)


@pytest.mark.parametrize("drive", list(DRIVES))
@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_injected_faults_repaired(shared_data, tmp_path, drive, kind):
    clean = _clean(shared_data, drive)
    n = DRIVES[drive][1]
    seed = 1000 + FAULT_KINDS.index(kind) + 10 * list(DRIVES).index(drive)
    fd = inject(shared_data(drive), tmp_path / "faulty", {kind: n}, seed)
    k = kitti.read_oxts(fd.path)
    added = _added(k, clean)
    assert added[COUNTED_AS[kind]] == n, (added, fd.faults)
    records = sum(f.records for f in fd.faults)
    if kind in ("duplicate_block", "restamped_block"):
        assert added == {"duplicate_block": n, "duplicate_dropped": records}
    elif kind == "frozen":
        assert added == {"frozen_run": n, "frozen_dropped": records, "gap": n}      # stale data dropped, the gap kept
    else:
        assert set(added) == {COUNTED_AS[kind]}
    if kind == "gap":
        assert len(k.raw) == len(clean.raw) - records             # kept as gaps, nothing interpolated
    # a repaired stamp is its neighbours' midpoint: within a fifth of a sample of the true one
    _check_records(k, clean, fd, int(0.2 * clean.meta["dt_median"] * 1e9) if kind == "stamp" else 0)
    for f in fd.faults:                                            # every repair is listed with its lines
        assert any(re.search(rf"\blines? {f.line}\b", s) for s in k.report.issues), (f, k.report.issues)


@pytest.mark.parametrize("drive", list(DRIVES))
def test_run_on_repaired_drive_equals_clean_run(shared_data, tmp_path, drive):
    """Every fault kind that destroys no record and changes no stamp, all at once: the repaired
    read is the clean read, the shipped example run on the faulty copy gives the clean run's
    solution (to 1 cm horizontally; measured: identical) and metrics.json counts the repairs."""
    example, n = DRIVES[drive]
    m = max(n // 2, 1)
    fd = inject(shared_data(drive), tmp_path / "faulty", {kind: m for kind in LOSSLESS}, 7 + list(DRIVES).index(drive))
    clean = _clean(shared_data, drive)
    _check_records(kitti.read_oxts(fd.path), clean, fd)
    ref_run = example_run(example, None)
    run = example_run(example, fd.path)
    dh, n_common = horizontal_difference(run.solution, ref_run.solution)
    assert n_common == len(ref_run.solution) == len(run.solution)
    assert dh <= 0.01, f"{example}: {dh:.4f} m"
    rep = run.metrics["input_repairs"]["imu"]
    assert rep["duplicate_block"] - clean.report.counts["duplicate_block"] == 2 * m
    assert rep["pair_swapped"] == m
    assert run.metrics["input_repairs"]["reference"] == rep


def test_refused_only_without_a_consistent_time_line(shared_data, tmp_path):
    """A swapped pair is repaired; the same pair whose values were also edited (one record
    moved 5 m) fits nowhere: one line naming timestamps.txt, the lines and why."""
    drive = "kitti_raw_2011_09_26_drive_0001_extract"
    fd = inject(shared_data(drive), tmp_path / "faulty", {"swapped_pair": 1}, 3)
    assert kitti.read_oxts(fd.path).report.counts["pair_swapped"] == 1
    row = fd.faults[0].rows[0]               # file row `row` now holds the later record
    p = fd.path / "oxts" / "data" / f"{row:010d}.txt"
    parts = p.read_text().split()
    parts[0] = repr(float(parts[0]) + 5.0 / 6.37e6 * 180 / np.pi)
    p.write_text(" ".join(parts) + "\n")
    with pytest.raises(InputError) as e:
        kitti.read_oxts(fd.path)
    msg = str(e.value)
    assert e.value.source.endswith("timestamps.txt") and e.value.field == "timestamp"
    assert "no consistent time line" in msg and f"lines {row + 1}-{row + 2}" in msg and "\n" not in msg
    assert "m from where its neighbours' positions and velocities put it" in msg
