"""Fault-injection table of the KITTI reader's time-line repair (issue #15 point 3).

For every KITTI drive in ../shared/data and every fault kind of
:mod:`terranav.sim.kitti_faults`, faults are injected into a temporary copy of the drive
(fixed seeds), the copy is read (:func:`terranav.io.kitti.read_oxts`) and the drive's shipped
example (examples/kitti_*.toml) is run on it through :func:`terranav.pipeline.run_config`.
One markdown row per drive and kind: faults injected (and the records they add, swap,
delete or overwrite), faults the reader counted as repaired, whether the repaired read holds
exactly the clean read's records (all of them, or all the fault did not destroy), and the
filter's ``imu_gap`` health events (IMU steps it flags as gaps), and the
largest horizontal distance between the forward solution and the clean run's at their
common epochs.

Usage::

    python benchmarks/kitti_fault_table.py [--drive 0042 ...] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from terranav.config import parse_config
from terranav.io import kitti
from terranav.pipeline import run_config
from terranav.sim.kitti_faults import COUNTED_AS, FAULT_KINDS, horizontal_difference, inject

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
#: drive -> (shipped example, faults of each kind)
DRIVES = {"kitti_raw_2011_09_26_drive_0001_extract": ("kitti_0001_city", 6),
          "kitti_raw_2011_09_26_drive_0013_sync": ("kitti_0013_sync", 2),
          "kitti_raw_2011_10_03_drive_0042_extract": ("kitti_0042_highway", 10)}


def example_run(example: str, drive_path):
    cfg_path = REPO / "examples" / f"{example}.toml"
    data = tomllib.loads(cfg_path.read_text())
    if drive_path is not None:
        for stream in ("imu", "reference"):
            data["inputs"][stream]["path"] = str(drive_path)
    return run_config(parse_config(data, base_dir=cfg_path.parent, source=str(cfg_path)), None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--drive", action="append", help="substring of the drive names to run (default: all)")
    ap.add_argument("--seed", type=int, default=0, help="base seed of the injections")
    a = ap.parse_args(argv)
    drives = [d for d in DRIVES if not a.drive or any(s in d for s in a.drive)]
    t_all = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory(prefix="kitti_faults_") as tmp:
        for di, drive in enumerate(drives):
            example, n = DRIVES[drive]
            src = DATA / drive
            clean = kitti.read_oxts(src)
            clean_run = example_run(example, None)
            for ki, kind in enumerate(FAULT_KINDS):
                fd = inject(src, Path(tmp) / f"{di}_{kind}", {kind: n}, a.seed + 100 * di + ki)
                k = kitti.read_oxts(fd.path)
                repaired = k.report.counts[COUNTED_AS[kind]] - clean.report.counts[COUNTED_AS[kind]]
                keep = np.array([f not in fd.lost for f in clean.frames])
                same = len(k.raw) == keep.sum() and np.array_equal(k.raw, clean.raw[keep])
                dt_max = float(np.abs(k.t_ns - clean.t_ns[keep]).max()) * 1e-6 if same else float("nan")
                run = example_run(example, fd.path)
                dh, _ = horizontal_difference(run.solution, clean_run.solution)
                gaps = int((run.metrics.get("filter_health") or {}).get("imu_gap", 0))
                rows.append((drive.replace("kitti_raw_", ""), kind, n, sum(f.records for f in fd.faults), repaired,
                             len(fd.lost), "yes" if same else "NO", dt_max, gaps, dh))
                print(f"  {rows[-1][0]} {kind}: {repaired}/{n} repaired, {dh:.4f} m", file=sys.stderr, flush=True)
    print("| drive | fault kind | injected (records) | repaired | records lost | records = clean | "
          "max stamp change [ms] | filter imu_gap events | max horizontal difference to the clean run [m] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for d, kind, n, rec, rep, lost, same, dt_max, gaps, dh in rows:
        print(f"| {d} | {kind} | {n} ({rec}) | {rep} | {lost} | {same} | {dt_max:.3f} | {gaps} | {dh:.4f} |")
    print(f"\n{len(rows)} faulty copies, {time.perf_counter() - t_all:.0f} s")
    return 0 if all(r[4] == r[2] and r[6] == "yes" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
