"""Filter throughput and memory on one core: 1 hour of 100 Hz IMU increments with 1 Hz
GNSS position and velocity (the shared synthetic bench hour), the solution (state and
sigmas) kept at every IMU sample.

Cases: 15 states with the covariance propagated at every IMU sample (target
>= 300,000 IMU samples/s), 21 states (scale factors), and 15 states with the covariance
propagated every 10 samples. Each case runs in its own process pinned to one CPU with
NUMBA_NUM_THREADS=1: a warm-up on the first minute (compilation / cache load), one full
run whose peak resident-set growth is measured (VmHWM, reset just before the run, minus
the resident set before it: every allocation, numba's included), ``--runs`` timed runs
(median of the process CPU time and of the wall time reported; the target is judged on
CPU time, as other processes share the cores), and one run under tracemalloc (peak of the traced Python/numpy
allocations). Exits non-zero when the 15-state target is missed.

Usage: python benchmarks/bench_filter.py [--runs 5]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from _benchdata import add_gnss_velocity, generate, load  # noqa: E402

from terranav.core import ins  # noqa: E402
from terranav.engine.navigator import FilterConfig, ImuNoise, Navigator  # noqa: E402

D2R = np.pi / 180.0
TARGET_15 = 300_000
CASES = [("15 states, P every sample", dict(scale_factors=False, cov_every=1)),
         ("21 states, P every sample", dict(scale_factors=True, cov_every=1)),
         ("15 states, P every 10 samples", dict(scale_factors=False, cov_every=10))]


def _rss_now_kb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024.0


def _trim_heap() -> None:
    """Return freed heap pages to the OS (glibc ``malloc_trim``), so that a later run's
    allocations show in the resident set instead of reusing pages freed by the loader."""
    import gc
    gc.collect()
    try:
        import ctypes
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS counter (VmHWM) of this process (Linux >= 4.0)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _peak_rss_kb() -> float:
    """VmHWM [kB] (peak resident set since the last reset), else ru_maxrss."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1])
    except OSError:
        pass
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def run_case(index: int, runs: int) -> dict:
    """Measure one case in this process (called in a child)."""
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    folder = generate(3600, rate=100)
    imu, gnss, truth = load(folder)
    gnss = add_gnss_velocity(gnss, truth)
    nav0 = ins.nav_from([truth[0, 2] * D2R, truth[0, 3] * D2R, truth[0, 4]], truth[0, 5:8], truth[0, 8:11] * D2R)
    noise = ImuNoise.from_datasheet(0.2, 0.2, 10.0, accel_bias_mgal=200.0, gyro_scale_ppm=300,
                                    accel_scale_ppm=300, corr_time_s=3600.0)
    name, kw = CASES[index]
    cfg = FilterConfig(noise=noise, lever_arm_gnss_b=np.array([0.136, -0.301, -0.184]),
                       ins=ins.InsOptions(gravity_model="grs80_series"), **kw)
    nav = Navigator(cfg)
    # compile / load the cache on the first minute only, so that the memory of the first
    # full run is measured in a process that has not yet held a full run's arrays
    short = imu.slice_time(imu.t[0], imu.t[0] + 60.0)
    nav.run(short, nav0, gnss=gnss, gnss_mask=gnss.t <= short.t[-1])
    _trim_heap()
    reset = _reset_peak_rss()
    rss0 = _rss_now_kb()
    sol = nav.run(imu, nav0, gnss=gnss)
    peak1 = _peak_rss_kb()
    n_upd = len(sol.updates.t)
    del sol
    times, cpu = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        c0 = time.process_time()
        sol = nav.run(imu, nav0, gnss=gnss)
        cpu.append(time.process_time() - c0)
        times.append(time.perf_counter() - t0)
        del sol
    tracemalloc.start()
    sol = nav.run(imu, nav0, gnss=gnss)
    _, traced = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out_bytes = sol.nav.nbytes + sol.std.nbytes
    med = float(np.median(times))
    med_cpu = float(np.median(cpu))
    return {"name": name, "n": len(imu.t), "gnss": len(gnss), "updates": n_upd, "rate": len(imu.t) / med,
            "rate_cpu": len(imu.t) / med_cpu, "cpu_s": med_cpu, "load": os.getloadavg()[0], "run_s": med, "runs": runs, "traced_mb": traced / 1e6,
            # peak resident set during the first full run (counter reset before it) minus the
            # resident set before it; without the reset the process-lifetime peak (over-estimate)
            "rss_growth_mb": max(peak1 - rss0, 0.0) / 1024.0, "rss_peak_reset": reset,
            "output_mb": out_bytes / 1e6, "states": cfg.layout().n, "cov_every": cfg.cov_every}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--case", type=int, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.case is not None:
        print(json.dumps(run_case(a.case, a.runs)))
        return 0
    generate(3600, rate=100)  # once, before the children (cached)
    rows = []
    for i in range(len(CASES)):
        p = subprocess.run([sys.executable, __file__, "--case", str(i), "--runs", str(a.runs)], check=True,
                           stdout=subprocess.PIPE, text=True)
        rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
    r0 = rows[0]
    print(f"IMU samples: {r0['n']} ({r0['n'] / 100 / 3600:.2f} h at 100 Hz), GNSS epochs: {r0['gnss']} "
          f"(position + velocity, {r0['updates']} updates); solution kept at every IMU sample; "
          f"one core, median of {a.runs} runs")
    hdr = (f"| {'case':30s} | {'states':>6s} | {'IMU samples/CPU-s':>17s} | {'CPU [s]':>7s} | {'samples/wall-s':>14s} "
           f"| {'wall [s]':>8s} | {'traced peak MB':>14s} | {'RSS growth MB':>13s} | {'output MB':>9s} |")
    print(hdr)
    print("|" + "|".join("-" * (len(c)) for c in hdr.split("|")[1:-1]) + "|")
    ok = True
    for r in rows:
        print(f"| {r['name']:30s} | {r['states']:6d} | {r['rate_cpu']:17,.0f} | {r['cpu_s']:7.3f} | {r['rate']:14,.0f} "
              f"| {r['run_s']:8.3f} | {r['traced_mb']:14.1f} | {r['rss_growth_mb']:13.1f} | {r['output_mb']:9.1f} |")
        if r["states"] == 15 and r["cov_every"] == 1 and r["rate_cpu"] < TARGET_15:
            ok = False
    print("output = nav (N, 10) + sigmas (N, 9) float64 at IMU rate; RSS growth = peak resident set during "
          "one run minus the resident set before it" + ("" if all(r["rss_peak_reset"] for r in rows)
                                                         else " (peak NOT reset: process-lifetime peak)"))
    loads = ", ".join(f"{r['load']:.1f}" for r in rows)
    print(f"load average during the runs: {loads} (2-core machine); the "
          "target is judged on the process's CPU time (time.process_time), which time-slicing by other "
          "processes does not inflate; wall-clock equals it on an idle core")
    print("target: 15 states, P every sample >= 300,000 IMU samples per CPU-second:", "met" if ok else "MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
