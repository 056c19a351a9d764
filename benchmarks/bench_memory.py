"""Peak memory and wall time of ``terranav run`` on long logs (issue #16 point 2).

The shipped configuration ``examples/bench_kfgins_hour.toml`` (21 states, csv output,
metrics against truth.nav, no report) is run as a child process on the shared bench's
synthetic drives (../shared/bench/gen_kfgins_data.py, 200 Hz, KF-GINS text formats) of
1 h, 3 h and 10 h: its input paths point at the drive, nothing else changes. For each
drive the child's peak resident set (``os.wait4`` ``ru_maxrss``) and wall time are printed
with the IMU samples per wall-second, forward only and (``--smoother``, the same file with
``[run] smoother = true``) forward + RTS smoother; ``--in-memory`` adds the 1 h run with
``[run] chunk_s = 0`` (the whole log in memory, as before the chunked path).

The 1 h drive is the one of benchmarks/.cache/d3600_r200 (generated when missing); the
longer ones are generated into ``--data`` (default: a temporary folder, removed at the
end; 10 h of 200 Hz text is about 1.8 GB and takes half an hour to generate on a loaded
machine: pass ``--data DIR`` to keep and reuse them). Check ``df -h`` first.

Exit status 1 when a target of issue #16 is missed: <= 250 MB for the hour, <= 300 MB for
10 h (forward and forward + smoother), wall time per hour of drive within 1.5x of the 1 h
run's (linear growth). Timings depend on the machine's load: quote it with them.

Usage::

    python benchmarks/bench_memory.py [--hours 1 3 10] [--smoother] [--in-memory] [--data DIR] [--json out.json]
                                      [--no-warmup]
"""

from __future__ import annotations

import argparse
import math
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CONFIG = REPO / "examples" / "bench_kfgins_hour.toml"
CLI = "from terranav.cli import app; app()"
TARGET_1H_MB = 250.0
TARGET_10H_MB = 300.0
LINEAR_TOLERANCE = 1.5


def drive(hours: float, data: Path) -> Path:
    sys.path.insert(0, str(HERE))
    from _benchdata import generate

    if hours == 1:
        return generate(3600)
    return generate(3600 * hours, outdir=data / f"d{int(3600 * hours)}_r200")


def config_for(folder: Path, out: Path, *, smoother: bool = False, chunk_s: float | None = None) -> Path:
    """The shipped configuration with its inputs in ``folder`` (and the [run] keys given)."""
    text = CONFIG.read_text().replace("../benchmarks/.cache/d3600_r200", str(folder))
    extra = ""
    if smoother:
        extra += "smoother = true\n"
    if chunk_s is not None:
        extra += f"chunk_s = {chunk_s}\n"
    text = text.replace('init = "reference"\n', 'init = "reference"\n' + extra)
    p = out / f"{folder.name}{'_sm' if smoother else ''}{'' if chunk_s is None else f'_c{chunk_s:g}'}.toml"
    p.write_text(text)
    return p


def timed(args, env) -> tuple[float, float, int, str]:
    """(wall s, peak RSS MB, exit status, stderr) of one child process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = p.stderr.read().decode("utf-8", "replace")
    _, status, ru = os.wait4(p.pid, 0)
    return time.perf_counter() - t0, ru.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status), err


def run(cfg: Path, out: Path, env) -> dict:
    wall, rss, rc, err = timed([sys.executable, "-c", CLI, "run", str(cfg), "--out", str(out), "--quiet"], env)
    if rc != 0:
        sys.exit(f"terranav run {cfg.name} failed (exit {rc}): {err.strip()[-2000:]}")
    m = json.loads((out / "metrics.json").read_text())
    shutil.rmtree(out, ignore_errors=True)
    return {"wall_s": wall, "peak_rss_mb": rss, "imu_samples": m["imu_samples"],
            "samples_per_s": m["imu_samples"] / wall, "horizontal_rmse_m": m["horizontal_rmse_m"],
            "smoothed_horizontal_rmse_m": (m.get("smoothed") or {}).get("horizontal_rmse_m"),
            "chunked": m.get("chunked")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, nargs="+", default=[1, 3, 10])
    ap.add_argument("--smoother", action="store_true", help="also forward + RTS smoother on every drive")
    ap.add_argument("--smoother-only", action="store_true", help="only forward + RTS smoother")
    ap.add_argument("--in-memory", action="store_true", help="also the 1 h run with chunk_s = 0")
    ap.add_argument("--data", type=Path, help="folder for the generated long drives (kept)")
    ap.add_argument("--src", type=Path, help="terranav source folder for the children (default: PYTHONPATH)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-warmup", action="store_true", help="skip the untimed first run (numba cache already warm)")
    a = ap.parse_args(argv)
    env = dict(os.environ)
    if a.src:
        env["PYTHONPATH"] = str(a.src.resolve())
    tmp = Path(tempfile.mkdtemp(prefix="terranav-bench-memory-"))
    data = a.data or tmp
    data.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        folders = {h: drive(h, data) for h in a.hours}
        if not a.no_warmup:
            # warm the numba cache (not timed)
            run(config_for(folders[a.hours[0]], tmp, chunk_s=None), tmp / "warm", env)
        for sm in ((True,) if a.smoother_only else (False, True) if a.smoother else (False,)):
            for h in a.hours:
                r = run(config_for(folders[h], tmp, smoother=sm), tmp / "out", env)
                rows.append({"hours": h, "smoother": sm, "in_memory": False, **r})
                print(f"  measured: {h:g} h {'forward + smoother' if sm else 'forward'}: wall {r['wall_s']:.1f} s, "
                      f"peak RSS {r['peak_rss_mb']:.1f} MB", flush=True)
        if a.in_memory and 1 in a.hours:
            r = run(config_for(folders[1], tmp, chunk_s=0), tmp / "out", env)
            rows.append({"hours": 1, "smoother": False, "in_memory": True, **r})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load = os.getloadavg()
    print(f"terranav run examples/bench_kfgins_hour.toml on the shared bench's drives (200 Hz, 21 states, csv + "
          f"metrics); load average {load[0]:.1f} / {load[1]:.1f} on {os.cpu_count()} cores")
    print(f"{'drive':>6} {'run':>22} {'IMU samples':>12} {'wall [s]':>9} {'s per h':>8} {'samples/s':>10} "
          f"{'peak RSS [MB]':>14} {'RMSE [m]':>9} {'smoothed':>9}")
    base = {}
    for r in rows:
        kind = "in memory (chunk_s=0)" if r["in_memory"] else ("forward + smoother" if r["smoother"] else "forward")
        per_h = r["wall_s"] / r["hours"]
        if not r["in_memory"]:
            base.setdefault(r["smoother"], per_h)
        sm = r["smoothed_horizontal_rmse_m"]
        print(f"{r['hours']:>5g}h {kind:>22} {r['imu_samples']:>12,} {r['wall_s']:>9.1f} {per_h:>8.1f} "
              f"{r['samples_per_s']:>10,.0f} {r['peak_rss_mb']:>14.1f} {r['horizontal_rmse_m']:>9.3f} "
              f"{'' if sm is None else f'{sm:.3f}':>9}")
    missed = []
    for r in rows:
        if r["in_memory"]:
            continue
        lim = TARGET_1H_MB if r["hours"] <= 1 else TARGET_10H_MB
        if r["peak_rss_mb"] > lim:
            missed.append(f"{r['hours']:g} h {'smoothed ' if r['smoother'] else ''}peak RSS "
                          f"{r['peak_rss_mb']:.1f} MB > {lim:g} MB")
        if r["wall_s"] / r["hours"] > LINEAR_TOLERANCE * base.get(r["smoother"], math.inf):
            missed.append(f"{r['hours']:g} h wall {r['wall_s'] / r['hours']:.1f} s per hour of drive > "
                          f"{LINEAR_TOLERANCE} x {base[r['smoother']]:.1f}")
    print("targets: <= 250 MB (1 h), <= 300 MB (10 h, forward and smoothed), wall linear in the drive: "
          + ("met" if not missed else "MISSED: " + "; ".join(missed)))
    if a.json:
        a.json.write_text(json.dumps({"rows": rows, "load": load, "missed": missed}, indent=1))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
