"""Mechanization throughput and memory benchmark (issue 2).

One hour of 100 Hz IMU data (360,000 samples) of a land vehicle driving S-curves at
15 m/s with MEMS-grade noise is mechanized by ``terranav.core.ins.mechanize`` on one core
(NUMBA_NUM_THREADS=1 and the process pinned to one CPU), once for each input kind
("rate": angular rate and specific force, converted to increments inside mechanize;
"increment": angle and velocity increments). After a warm-up (JIT/cache load and one
full run) the median of 5 timed runs is reported.

Memory: the peak of Python/numpy heap allocations during one ``mechanize`` call, measured
with ``tracemalloc``, divided by the number of output samples. tracemalloc is used rather
than ``resource.getrusage().ru_maxrss`` because
  * numpy reports every array buffer to tracemalloc, so the (N, 10) output buffer and the
    temporary increment arrays that mechanize allocates are all counted, exactly;
  * it can be reset around the one call being measured, whereas ru_maxrss is a
    process-lifetime high-water mark that cannot be reset: the synthesis of the input
    (larger than what mechanize needs) has already raised it, so a delta around
    mechanize reads ~0, and it moves in page/arena granularity besides.
tracemalloc does not see allocations made by numba's runtime (NRT) inside the compiled
kernel, so the benchmark also counts those (NUMBA_NRT_STATS=1) for the full record and
for a 1,000-sample record: equal counts prove the compiled loop allocates nothing per
sample, i.e. nothing that grows with N escapes the tracemalloc figure.

Targets (issue 2): >= 3,000,000 IMU samples/s and <= 200 bytes per output sample.
Exits with status 1 if any target is missed or the solution is not sane.

Run:  .venv/bin/python benchmarks/bench_ins.py [--samples N] [--runs R]
"""

from __future__ import annotations

import os

os.environ["NUMBA_NUM_THREADS"] = "1"
os.environ.setdefault("NUMBA_NRT_STATS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

TARGET_RATE = 3_000_000.0     # IMU samples per second
TARGET_BYTES = 200.0          # peak bytes per output sample, output buffer included


def pin_one_cpu() -> str:
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
        return f"pinned to CPU {cpus[-1]} of {len(cpus)}"
    except (AttributeError, OSError):
        return "not pinned (no sched_setaffinity)"


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def synthesize(n: int, dt: float = 0.01, seed: int = 1):
    """A level land vehicle at a constant 15 m/s driving S-curves (yaw rate
    0.1 sin(2 pi t / 120) rad/s) at 30.44 deg N: rates w_ib^b = C_nb w_ie^n + [0, 0, yaw_rate],
    specific force f^b = C_nb (a^n + 2 w_ie^n x v^n - g^n) (transport rate neglected, so
    consistent to ~1e-5 m/s^2), plus MEMS-grade white noise (2e-3 rad/s, 2e-2 m/s^2 per
    sample) and small biases. Returns t, rates [rad/s], specific force [m/s^2]."""
    from terranav.core import earth

    rng = np.random.default_rng(seed)
    t = 456250.0 + np.arange(n) * dt
    s = t - t[0]
    speed = 15.0
    w = 2 * np.pi / 120.0
    yaw_rate = 0.1 * np.sin(w * s)
    yaw = 0.1 * (1.0 - np.cos(w * s)) / w
    lat = np.radians(30.44)
    g = earth.gravity(lat, 20.0)
    cy, sy = np.cos(yaw), np.sin(yaw)
    w_ie = earth.omega_ie_n(lat)
    v_n = speed * np.column_stack([cy, sy, np.zeros(n)])
    a_n = speed * yaw_rate[:, None] * np.column_stack([-sy, cy, np.zeros(n)])
    f_n = a_n + 2.0 * np.cross(w_ie, v_n) - [0.0, 0.0, g]
    # C_nb = Rz(yaw)^T
    def to_body(x_n):
        return np.column_stack([cy * x_n[:, 0] + sy * x_n[:, 1], -sy * x_n[:, 0] + cy * x_n[:, 1], x_n[:, 2]])
    gyro = to_body(np.broadcast_to(w_ie, (n, 3))) + np.column_stack([np.zeros(n), np.zeros(n), yaw_rate])
    acc = to_body(f_n)
    gyro += rng.normal(0.0, 2e-3, (n, 3)) + [1e-5, -2e-5, 5e-6]
    acc += rng.normal(0.0, 2e-2, (n, 3)) + [0.001, -0.001, 0.002]
    return t, gyro, acc


def nrt_allocations(fn) -> int | None:
    try:
        from numba.core.runtime import rtsys
        a0 = rtsys.get_allocation_stats()
        fn()
        a1 = rtsys.get_allocation_stats()
        return a1.alloc - a0.alloc
    except (ImportError, RuntimeError):
        return None  # NRT stats disabled (NUMBA_NRT_STATS was set to 0 by the caller)


def bench_kind(kind: str, t, gyro, acc, runs: int):
    from terranav.core import ins
    from terranav.core.types import ImuData

    dt = float(t[1] - t[0])
    imu = ImuData(t, gyro, acc, kind="rate") if kind == "rate" else \
        ImuData(t, gyro * dt, acc * dt, kind="increment")
    n = len(imu)
    nav0 = ins.nav_from([np.radians(30.44), np.radians(114.47), 20.0], [15.0, 0.0, 0.0],
                        [0.0, 0.0, 0.0])
    opts = ins.InsOptions()

    # warm-up: compile / load the cache, then one full run
    small = ImuData(imu.t[:1000], imu.gyro[:1000], imu.accel[:1000], kind=kind)
    ins.mechanize(small, nav0, opts)
    out = ins.mechanize(imu, nav0, opts)

    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = ins.mechanize(imu, nav0, opts)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)

    # memory: a fresh call that allocates its own output buffer
    del out
    tracemalloc.start()
    tracemalloc.reset_peak()
    out = ins.mechanize(imu, nav0, opts)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    nrt_full = nrt_allocations(lambda: ins.mechanize(imu, nav0, opts))
    nrt_small = nrt_allocations(lambda: ins.mechanize(small, nav0, opts))

    # sanity of the solution: finite, unit quaternions, the vehicle moved ~ speed * T
    from terranav.core import earth
    sane = bool(np.all(np.isfinite(out))) and \
        float(np.abs(np.linalg.norm(out[:, 6:10], axis=1) - 1.0).max()) < 1e-12
    # along-track distance of the first 60 s: 900 m at 15 m/s (MEMS noise drifts it by cm)
    d60 = float(np.sum(np.hypot(*np.diff(earth.lla_to_local_ne(out[:6001, :3], out[0, :3])[:, :2], axis=0).T)))
    sane &= abs(d60 - 900.0) < 5.0 if n > 6000 else True
    return dict(kind=kind, n=n, median=med, times=times, rate=n / med, peak=peak, bytes=peak / n,
                nrt_full=nrt_full, nrt_small=nrt_small, sane=sane, d60=d60)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=360_000, help="IMU samples (default 1 h at 100 Hz)")
    ap.add_argument("--runs", type=int, default=5, help="timed runs (median is reported)")
    args = ap.parse_args(argv)

    pin = pin_one_cpu()
    import numba

    from terranav import __version__ as tn_version

    t, gyro, acc = synthesize(args.samples)
    results = [bench_kind(k, t, gyro, acc, args.runs) for k in ("rate", "increment")]

    print(f"terranav {tn_version} mechanization benchmark: {args.samples:,} IMU samples "
          f"({args.samples / 100 / 3600:.2f} h at 100 Hz), median of {args.runs} runs after warm-up")
    print(f"CPU: {cpu_name()}; {pin}; NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}; "
          f"numba {numba.__version__}, numpy {np.__version__}, Python {platform.python_version()}")
    print()
    hdr = (f"{'input kind':<11} {'median s':>9} {'min s':>8} {'max s':>8} {'samples/s':>12} "
           f"{'target':>10} {'peak MB':>8} {'B/sample':>9} {'target':>7} {'NRT allocs':>11}  result")
    print(hdr)
    print("-" * len(hdr))
    ok = True
    for r in results:
        good_rate = r["rate"] >= TARGET_RATE
        good_mem = r["bytes"] <= TARGET_BYTES
        alloc_free = r["nrt_full"] is None or r["nrt_full"] == r["nrt_small"]
        good = good_rate and good_mem and r["sane"] and alloc_free
        ok &= good
        nrt = "n/a" if r["nrt_full"] is None else f"{r['nrt_full']} ({r['nrt_small']})"
        why = [w for w, bad in (("throughput", not good_rate), ("memory", not good_mem),
                                ("insane solution", not r["sane"]), ("allocates per sample", not alloc_free))
               if bad]
        print(f"{r['kind']:<11} {r['median']:>9.4f} {min(r['times']):>8.4f} {max(r['times']):>8.4f} "
              f"{r['rate']:>12,.0f} {'>= 3.0M':>10} {r['peak'] / 1e6:>8.1f} {r['bytes']:>9.1f} {'<= 200':>7} "
              f"{nrt:>11}  {'PASS' if good else 'FAIL: ' + ', '.join(why)}")
    print()
    print("samples/s = samples / median wall time of mechanize(); B/sample = tracemalloc peak during one "
          "mechanize() call (output buffer of 80 B/sample included) / samples; NRT allocs = numba runtime "
          "allocations per call for the full record (and for 1,000 samples): equal = no per-sample allocation.")
    print(f"sanity: distance driven in the first 60 s {results[0]['d60']:.2f} m (rate), "
          f"{results[1]['d60']:.2f} m (increment), expected 900 +- 5 m; finite, unit quaternions: "
          f"{all(r['sane'] for r in results)}")
    print("OVERALL:", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
