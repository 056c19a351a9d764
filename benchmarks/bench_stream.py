"""Streaming throughput: IMU samples per second through terranav.engine.streaming.StreamNavigator
with 10 Hz GNSS (position + velocity) and 10 Hz odometer, 15 states, on one core.

The data are the shared synthetic bench hour at 100 Hz (first ``--seconds`` of it), with
GNSS at 10 Hz interpolated from the truth plus noise and an odometer at 10 Hz. Three
delivery modes are timed (each after a warm-up, median of ``--runs``):

* ``per-sample``: every IMU sample pushed alone (``push_imu``), GNSS/odometer pushed
  in time order just before the IMU sample they precede;
* ``packets of K``: IMU pushed in packets of K samples (``push_imu_block``), aiding
  pushed in time order between packets (K = 10: one 100 ms packet at 100 Hz);
* ``late GNSS``: per-sample IMU with every GNSS fix arriving 150 ms after its epoch
  (each one re-processed from a stored state).

Target: >= 100,000 IMU samples per CPU-second in the packet mode with K = 10 (CPU
time, as bench_filter.py, so that other processes on the machine do not inflate it;
wall-clock rates are printed beside it); the script exits non-zero when it is missed.
The per-sample numbers are printed as measured.

Usage: python benchmarks/bench_stream.py [--seconds 600] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from _benchdata import generate, load  # noqa: E402

from terranav.core import earth, ins  # noqa: E402
from terranav.engine.navigator import FilterConfig, ImuNoise  # noqa: E402
from terranav.engine.streaming import StreamNavigator  # noqa: E402

D2R = np.pi / 180.0
TARGET = 100_000


def aiding(truth, t0, t1, rate=10.0, seed=1):
    """10 Hz GNSS (3 m / 5 m, 0.1 m/s) and odometer (0.1 m/s) from the truth."""
    rng = np.random.default_rng(seed)
    tg = np.arange(np.ceil(t0 * rate) / rate + 1.0 / rate, t1, 1.0 / rate)
    col = lambda i: np.interp(tg, truth[:, 1], truth[:, i])  # noqa: E731
    lla = np.c_[col(2) * D2R, col(3) * D2R, col(4)]
    rm, rn = earth.radii(lla[:, 0])
    noise = rng.standard_normal((len(tg), 3)) * [3.0, 3.0, 5.0]
    lla[:, 0] += noise[:, 0] / (rm + lla[:, 2])
    lla[:, 1] += noise[:, 1] / ((rn + lla[:, 2]) * np.cos(lla[:, 0]))
    lla[:, 2] -= noise[:, 2]
    v = np.c_[col(5), col(6), col(7)]
    vel = v + rng.standard_normal(v.shape) * 0.1
    speed = np.linalg.norm(v[:, :2], axis=1) + rng.standard_normal(len(tg)) * 0.1
    to = tg + 0.05
    return tg, lla, vel, to[to < t1], speed[to < t1]


def run_mode(cfg, nav0, imu, aid, mode, K=10, delay=0.0):
    tg, lla, vel, to, speed = aid
    sn = StreamNavigator(cfg, nav0, imu_kind="increment", keep_history=False)
    # merged aiding queue in time order of arrival
    arr = [(tg[i] + delay, 0, i) for i in range(len(tg))] + [(to[i], 1, i) for i in range(len(to))]
    arr.sort()
    ai = 0
    t, g, a = imu.t, imu.gyro, imu.accel
    tl = t.tolist()
    gl, al = (g.tolist(), a.tolist()) if mode != "block" else (None, None)
    N = len(t)
    sig = [3.0, 3.0, 5.0]
    vs = [0.1, 0.1, 0.1]

    def push_aid(upto):
        nonlocal ai
        while ai < len(arr) and arr[ai][0] <= upto:
            _, kind, i = arr[ai]
            if kind == 0:
                sn.push_gnss(tg[i], lla[i], sig, vel[i], vs)
            else:
                sn.push_odometer(to[i], speed[i], 0.1)
            ai += 1

    t0 = time.perf_counter()
    c0 = time.process_time()
    if mode == "block":
        for k0 in range(0, N, K):
            k1 = min(N, k0 + K)
            push_aid(tl[k1 - 1])
            sn.push_imu_block(t[k0:k1], g[k0:k1], a[k0:k1])
    else:
        for k in range(N):
            if delay == 0.0:
                push_aid(tl[k])
            sn.push_imu(tl[k], gl[k], al[k])
            if delay > 0.0:
                push_aid(tl[k])
    el = time.perf_counter() - t0
    cpu = time.process_time() - c0
    out = sn.current
    assert np.all(np.isfinite(out.nav)), "non-finite output"
    return N / cpu, N / el, sn


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    imu, _, truth = load(generate(3600, rate=100))
    imu = imu.slice_time(-np.inf, imu.t[0] + a.seconds)
    aid = aiding(truth, imu.t[0], imu.t[-1])
    nav0 = ins.nav_from([truth[0, 2] * D2R, truth[0, 3] * D2R, truth[0, 4]], truth[0, 5:8], truth[0, 8:11] * D2R)
    noise = ImuNoise.from_datasheet(0.2, 0.2, 10.0, accel_bias_mgal=200.0, corr_time_s=3600.0)
    cfg = FilterConfig(noise=noise, lever_arm_gnss_b=np.array([0.136, -0.301, -0.184]), gnss_vel_sigma=0.1,
                       ins=ins.InsOptions(gravity_model="grs80_series"))
    print(f"IMU: {len(imu.t)} samples at 100 Hz; GNSS {len(aid[0])} fixes (10 Hz, pos + vel); "
          f"odometer {len(aid[3])} (10 Hz); 15 states")
    modes = [("per-sample push_imu", dict(mode="sample")),
             ("packets of 10 (push_imu_block)", dict(mode="block", K=10)),
             ("packets of 100 (push_imu_block)", dict(mode="block", K=100)),
             ("per-sample, GNSS 150 ms late", dict(mode="sample", delay=0.15))]
    print(f"{'mode':34s} {'IMU samples/CPU-s':>18s} {'samples/wall-s':>15s} {'rollbacks':>10s} "
          f"{'re-run samples':>15s}")
    ok = True
    for name, kw in modes:
        run_mode(cfg, nav0, imu.slice_time(-np.inf, imu.t[0] + 5.0), aid, **kw)  # warm-up
        rates, walls = [], []
        sn = None
        for _ in range(a.runs):
            r, w, sn = run_mode(cfg, nav0, imu, aid, **kw)
            rates.append(r)
            walls.append(w)
        med = float(np.median(rates))
        print(f"{name:34s} {med:18,.0f} {float(np.median(walls)):15,.0f} {sn.rollbacks:10d} "
              f"{sn.reprocessed_samples:15d}")
        if kw.get("mode") == "block" and kw.get("K") == 10 and med < TARGET:
            ok = False
        counts = sn.update_counts()
        if not counts.get("gnss_pos", {}).get("accepted"):
            print("no GNSS update accepted: the run is not meaningful")
            ok = False
    print(f"load average: {', '.join(f'{x:.1f}' for x in os.getloadavg())} (2-core machine); the target is judged "
          "on the process's CPU time (time.process_time)")
    print(f"target: packets of 10 >= {TARGET:,} IMU samples per CPU-second:", "met" if ok else "MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
