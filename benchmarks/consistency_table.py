"""Consistency of the shipped examples on real data, through the CLI (issue #15, point 2).

Runs ``terranav run examples/X.toml`` for every example with a real-data input, and the
default ``terranav kitti <0042> --mode gnss-ins|gnss-ins-odo --seed 0``, each as a user
would (a subprocess, its own output folder), and prints one markdown table from the
``metrics.json`` they write: forward horizontal RMSE, NEES of position/velocity/attitude
(forward and smoothed, when there is a reference), the mean NIS of every measurement type,
and the verdict of :mod:`terranav.analysis.consistency` with its first reading.

Usage::

    python benchmarks/consistency_table.py [--only NAME ...] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
EXAMPLES = ["comma2k19_highway", "comma2k19_gnss_ins", "comma2k19_yaw_rate", "comma2k19_magnetometer", "cpet_rover",
            "husky_outdoor", "husky_rosbag", "kitti_0042_highway", "katwijk_beach_rover"]
KITTI = {"kitti 0042 gnss-ins (default)": "gnss-ins", "kitti 0042 gnss-ins-odo (default)": "gnss-ins-odo"}


def _cli(args, cwd):
    cmd = [sys.executable, "-c", "from terranav.cli import app; app()", *map(str, args)]
    t = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, args))}: exit {p.returncode}: {p.stderr.strip()[-400:]}")
    return time.perf_counter() - t


def _row(name, m, wall):
    def g(d, k):
        v = (d or {}).get(k)
        return "–" if v is None else f"{v:.3g}"

    sm = m.get("smoothed") if isinstance(m.get("smoothed"), dict) else {}
    by = (m.get("innovations") or {}).get("by_type") or {}
    nis = ", ".join(f"{k} {d['nis_mean']:.3g}" for k, d in by.items() if d.get("accepted"))
    c = m.get("consistency") or {}
    reading = (c.get("readings") or [""])[0]
    return (f"| {name} | {g(m, 'horizontal_rmse_m')} | {g(m, 'nees_pos_mean')} / {g(m, 'nees_vel_mean')} / "
            f"{g(m, 'nees_att_mean')} | {g(sm, 'nees_pos_mean')} / {g(sm, 'nees_vel_mean')} / "
            f"{g(sm, 'nees_att_mean')} | {nis} | {c.get('verdict', '–')} | {reading} | {wall:.0f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="example names (default: all)")
    ap.add_argument("--out", type=Path, help="keep the output folders here")
    a = ap.parse_args(argv)
    base = a.out or Path(tempfile.mkdtemp(prefix="terranav-consistency-"))
    rows = []
    for ex in EXAMPLES:
        if a.only and ex not in a.only:
            continue
        out = base / ex
        wall = _cli(["run", REPO / "examples" / f"{ex}.toml", "--out", out, "-q"], REPO)
        rows.append(_row(ex, json.loads((out / "metrics.json").read_text()), wall))
        print(rows[-1], flush=True)
    drive = DATA / "kitti_raw_2011_10_03_drive_0042_extract"
    for name, mode in KITTI.items():
        if a.only and name not in a.only and "kitti" not in a.only:
            continue
        out = base / mode
        wall = _cli(["kitti", drive, "--out", out, "--mode", mode, "--seed", "0", "--smoother", "-q"], REPO)
        rows.append(_row(name, json.loads((out / "metrics.json").read_text()), wall))
        print(rows[-1], flush=True)
    print()
    print("| run | fwd RMSE [m] | NEES pos / vel / att | smoothed NEES pos / vel / att | mean NIS per type | "
          "verdict | first reading | wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
