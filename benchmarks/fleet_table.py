"""The fleet table of docs/batch.md: `terranav fleet` over the shipped run configurations
of the real datasets in ../shared/data (each one run of the full pipeline, as
`terranav run examples/X.toml` gives it), on a LocalCluster of 2 workers.

It calls the same function as the command (`terranav.batch.fleet.run_fleet` on
`expand_items` of the files) and prints the command, the machine's load, the per-drive and
fleet Markdown tables (OUT/fleet.md) and the batch's wall time.

Usage: ``.venv/bin/python benchmarks/fleet_table.py [--workers 2] [--out DIR] [FILES...]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: every shipped example of a real dataset with a reference to score against, and the
#: Husky outdoor loop (no reference: the consistency reading and the filter events only)
EXAMPLES = ("kitti_0001_city.toml", "kitti_0013_sync.toml", "kitti_0042_highway.toml", "comma2k19_highway.toml",
            "comma2k19_gnss_ins.toml", "cpet_rover.toml", "katwijk_beach_rover.toml", "husky_outdoor.toml")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="run configurations (default: the shipped examples above)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="batch folder (default: a temporary one)")
    args = ap.parse_args(argv)
    files = args.files or [str(REPO / "examples" / f) for f in EXAMPLES]
    missing = [f for f in files if not Path(f).exists()]
    if missing:
        print(f"fleet_table: not found: {', '.join(missing)}", file=sys.stderr)
        return 2
    from terranav.batch import expand_items
    from terranav.batch.fleet import run_fleet

    rel = " ".join(os.path.relpath(f, REPO) for f in files)
    with tempfile.TemporaryDirectory(prefix="fleet_table_") as tmp:
        out = args.out or Path(tmp) / "fleet"
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = run_fleet(expand_items(files), out, workers=args.workers, progress=False, resume=args.out is not None)
        wall = time.perf_counter() - t0
        load1 = os.getloadavg()[0]
        print(f"command: terranav fleet {rel} --out OUT --workers {args.workers}")
        print(f"{len(res.rows)} drives, {res.n_ok} ok, {res.n_failed} failed, {res.n_skipped} resumed; "
              f"{wall:.1f} s wall on {res.workers} workers; sum of the runs' wall "
              f"{sum(r['wall_time_s'] for r in res.rows):.1f} s, CPU {sum(r['cpu_time_s'] for r in res.rows):.1f} s; "
              f"load average (1 min) {load0:.2f} -> {load1:.2f} on {os.cpu_count()} cores\n")
        print(Path(res.extra["fleet_files"]["markdown"]).read_text())
    return 0 if res.n_failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
