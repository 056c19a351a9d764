"""Soak run: 24 simulated hours at 100 Hz through the streaming navigator
(terranav.engine.streaming.StreamNavigator, 15 states, keep_history=False) with 10 Hz GNSS
(position + velocity) and a 10 Hz odometer, with faults injected every hour.

The IMU is generated on the fly, one minute at a time, from a chain of one-hour
simulated drives (terranav.sim.trajectory.demo_drive, each starting where the previous
one stopped); at no point is more than one hour of trajectory or one minute of IMU data
in memory. IMU errors: white noise and constant biases (gyro 1 deg/h, accelerometer
0.5 mg). Delivery: packets of 10 IMU samples (push_imu_block), aiding in arrival order.

Faults per hour (counts below): NaN IMU samples, duplicated and backward-stamped IMU
samples, a 2 s IMU gap, GNSS multipath outliers (30 m), a 50 m GNSS jump for 20 s,
late GNSS (0.3 s, re-processed), too-late GNSS (3 s, rejected), NaN GNSS and odometer
values, a 3 s wheel slip (wheel speed 3 m/s above the ground speed).

Prints: memory (current RSS and peak RSS) after 1 h and after 24 h, throughput, the
table of injected vs detected faults, and the solutions lost (non-finite outputs, or
horizontal error above 50 m at the 1 Hz checks) -- the script exits non-zero if any is
lost, if a fault kind is not detected as often as injected, or if the RSS grows by more
than 50 MB between 1 h and 24 h.

Usage: python benchmarks/soak.py [--hours 24]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from terranav.core import earth, ins  # noqa: E402
from terranav.core.filter_config import FilterConfig, ImuNoise  # noqa: E402
from terranav.engine.health import HealthConfig  # noqa: E402
from terranav.sim.imu import ideal_imu  # noqa: E402
from terranav.sim.trajectory import demo_drive  # noqa: E402
from terranav.engine.streaming import StreamNavigator  # noqa: E402

D2R = np.pi / 180.0
RATE = 100.0
CHUNK_S = 60.0


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=int, default=24)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    noise = ImuNoise.from_datasheet(0.1, 0.1, 1.0, accel_bias_mg=0.5, corr_time_s=3600.0)
    cfg = FilterConfig(noise=noise, gnss_sigma_ned=np.array([1.5, 1.5, 3.0]), gnss_vel_sigma=0.1,
                       init_pos_std=np.full(3, 1.0), init_vel_std=np.full(3, 0.1),
                       init_att_std=np.array([0.1, 0.1, 0.5]) * D2R)
    hc = HealthConfig(latency_s=1.0)
    gyro_bias = np.array([1.0, -0.7, 0.5]) * D2R / 3600.0
    accel_bias = np.array([0.5, -0.3, 0.4]) * 9.80665e-3
    injected = {k: 0 for k in ("imu_nonfinite", "imu_duplicate", "imu_time_glitch", "imu_gap", "gnss_nonfinite",
                               "gnss_too_late", "odometer_nonfinite", "gnss_outlier", "gnss_jump", "gnss_late",
                               "wheel_slip")}
    lla0 = np.array([43.25 * D2R, 76.95 * D2R, 800.0])
    yaw0 = 0.0
    sn = None
    t_off = 0.0
    n_imu = 0
    lost_nonfinite = 0
    lost_error = 0
    max_err = 0.0
    err_hist = []
    mem = {}
    t_start = time.perf_counter()
    t_push = 0.0
    carry = []      # aiding arriving after the end of its chunk: (absolute arrival, kind, payload)
    traj = None
    for hour in range(a.hours):
        del traj    # free the previous hour before building the next
        traj = demo_drive(3600.0, lla0=tuple(lla0), yaw0=yaw0)
        t_end_h = np.floor(traj.duration * RATE) / RATE
        if sn is None:
            st0 = traj.evaluate(np.array([0.0]))
            nav0 = ins.nav_from(st0.lla[0], st0.v_n[0], st0.rpy[0])
            sn = StreamNavigator(cfg, nav0, imu_kind="increment", health=hc, keep_history=False)
        # fault schedule of this hour (times relative to the hour's start)
        f_nan = set(rng.choice(np.arange(60000, 120000), 10, replace=False).tolist())
        f_dup = set(rng.choice(np.arange(120000, 180000), 10, replace=False).tolist())
        f_glitch = set(rng.choice(np.arange(180000, 240000), 5, replace=False).tolist())
        gap = (250000, 250200)                     # 2 s IMU gap
        g_out_t = set(np.round(rng.choice(np.arange(300, 3300, 0.1), 60, replace=False), 1).tolist())
        g_jump = (1500.0, 1520.0)
        g_late = set(np.round(rng.choice(np.arange(2000, 2100, 0.1), 20, replace=False), 1).tolist())
        g_toolate = set(np.round(rng.choice(np.arange(2200, 2300, 0.1), 5, replace=False), 1).tolist())
        g_nan = set(np.round(rng.choice(np.arange(2400, 2500, 0.1), 5, replace=False), 1).tolist())
        o_nan = set(np.round(rng.choice(np.arange(2600, 2700, 0.1), 5, replace=False), 1).tolist())
        slip = (2800.0, 2803.0)
        t0c = 0.0
        while t0c < t_end_h - 1e-9:
            t1c = min(t_end_h, t0c + CHUNK_S)
            imu, truth = ideal_imu(traj, RATE, t_start=t0c, t_end=t1c)
            tt, dth, dv = imu.t[1:], imu.gyro[1:].copy(), imu.accel[1:].copy()   # row 0 belongs to the last chunk
            if t0c == 0.0 and hour == 0:
                tt, dth, dv = imu.t, imu.gyro.copy(), imu.accel.copy()
            dt = 1.0 / RATE
            dth += gyro_bias * dt + rng.normal(0, 1e-5, dth.shape)
            dv += accel_bias * dt + rng.normal(0, 1e-3, dv.shape)
            k_h = np.rint(tt * RATE).astype(np.int64)            # sample index within the hour
            # aiding of this chunk at 10 Hz
            tg = np.arange(np.floor(t0c * 10 + 1) / 10, t1c + 1e-9, 0.1)
            tg = np.round(tg, 1)
            tg = tg[(tg > t0c) & (tg <= t1c)]
            stg = traj.evaluate(tg)
            rm, rn = earth.radii(stg.lla[:, 0])
            dn = rng.normal(0, 1, (len(tg), 3)) * [1.5, 1.5, 3.0]
            for i, ti in enumerate(tg):
                if ti in g_out_t:
                    dn[i, 0] += 30.0
                    injected["gnss_outlier"] += 1
                if g_jump[0] <= ti < g_jump[1]:
                    dn[i, 1] += 50.0
            if ((tg >= g_jump[0]) & (tg < g_jump[1])).any() and g_jump[0] > t0c - 1e-9 and g_jump[0] <= t1c:
                injected["gnss_jump"] += 1
            glla = stg.lla.copy()
            glla[:, 0] += dn[:, 0] / (rm + glla[:, 2])
            glla[:, 1] += dn[:, 1] / ((rn + glla[:, 2]) * np.cos(glla[:, 0]))
            glla[:, 2] -= dn[:, 2]
            gvel = stg.v_n + rng.normal(0, 0.1, stg.v_n.shape)
            ospeed = stg.speed + rng.normal(0, 0.05, len(tg))
            arrivals = []   # (arrival time, callable args)
            for i, ti in enumerate(tg):
                arr = ti
                if ti in g_late:
                    arr = ti + 0.3
                    injected["gnss_late"] += 1
                if ti in g_toolate:
                    arr = ti + 3.0
                    injected["gnss_too_late"] += 1
                lla_i = glla[i].copy()
                if ti in g_nan:
                    lla_i[0] = np.nan
                    injected["gnss_nonfinite"] += 1
                arrivals.append((arr + t_off, 0, (ti + t_off, lla_i, gvel[i])))
                sp = ospeed[i]
                if slip[0] <= ti < slip[1]:
                    sp += 3.0   # wheel spin: 3 m/s more than the ground speed
                if ti in o_nan:
                    sp = np.nan
                    injected["odometer_nonfinite"] += 1
                arrivals.append((ti + 0.005 + t_off, 1, (ti + 0.005 + t_off, sp)))
            if slip[0] > t0c and slip[0] <= t1c:
                injected["wheel_slip"] += 1
            arrivals = carry + arrivals
            arrivals.sort(key=lambda x: x[0])
            ai = 0
            # IMU with faults, in packets of 10
            keep = (k_h < gap[0]) | (k_h >= gap[1])
            if (~keep).any() and gap[0] >= k_h[0] and gap[0] <= k_h[-1]:
                injected["imu_gap"] += 1
            tt, dth, dv, k_h = tt[keep], dth[keep], dv[keep], k_h[keep]
            tt_abs = tt + t_off
            tp0 = time.perf_counter()
            for j0 in range(0, len(tt), 10):
                j1 = min(len(tt), j0 + 10)
                while ai < len(arrivals) and arrivals[ai][0] <= tt_abs[j1 - 1]:
                    _, kind, p = arrivals[ai]
                    if kind == 0:
                        sn.push_gnss(p[0], p[1], None, p[2], None)
                    else:
                        sn.push_odometer(p[0], p[1], 0.1)
                    ai += 1
                special = [j for j in range(j0, j1) if int(k_h[j]) in f_nan or int(k_h[j]) in f_dup
                           or int(k_h[j]) in f_glitch]
                if not special:
                    sn.push_imu_block(tt_abs[j0:j1], dth[j0:j1], dv[j0:j1])
                else:
                    for j in range(j0, j1):
                        k = int(k_h[j])
                        g, acc = dth[j], dv[j]
                        if k in f_nan:
                            g = g.copy()
                            g[k % 3] = np.nan
                            injected["imu_nonfinite"] += 1
                        sn.push_imu(tt_abs[j], g, acc)
                        if k in f_dup:
                            sn.push_imu(tt_abs[j], g, acc)
                            injected["imu_duplicate"] += 1
                        if k in f_glitch:
                            sn.push_imu(tt_abs[j] - 7.0, g, acc)
                            injected["imu_time_glitch"] += 1
                del ks
            t_push += time.perf_counter() - tp0
            carry = arrivals[ai:]
            n_imu += len(tt)
            # 1 Hz check against the truth over this chunk (current solution at whole seconds)
            out = sn.current
            if not np.isfinite(out.nav).all() or not np.isfinite(out.std).all():
                lost_nonfinite += 1
            st = traj.evaluate(np.array([out.t_s - t_off]))
            ne = earth.lla_to_local_ne(out.nav[None, :3], st.lla[0]) - earth.lla_to_local_ne(st.lla, st.lla[0])
            e = float(np.hypot(ne[0, 0], ne[0, 1]))
            err_hist.append(e)
            max_err = max(max_err, e)
            if e > 50.0:
                lost_error += 1
            t0c = t1c
        end = traj.evaluate(np.array([t_end_h]))
        lla0 = end.lla[0]
        yaw0 = float(end.rpy[0, 2])
        t_off += t_end_h
        if hour == 0:
            mem["1 h"] = (rss_mb(), peak_rss_mb())
        print(f"hour {hour + 1:2d}: {n_imu:9d} IMU samples, RSS {rss_mb():7.1f} MB, peak {peak_rss_mb():7.1f} MB, "
              f"max horizontal error this hour {max(err_hist[-60:]):6.2f} m, "
              f"{time.perf_counter() - t_start:7.1f} s elapsed", flush=True)
    mem[f"{a.hours} h"] = (rss_mb(), peak_rss_mb())
    el = time.perf_counter() - t_start
    print(f"\n{n_imu} IMU samples ({n_imu / RATE / 3600:.2f} h), wall {el:.1f} s; streaming (push calls only) "
          f"{n_imu / t_push:,.0f} IMU samples/s")
    print(f"{'memory':10s} {'RSS MB':>9s} {'peak RSS MB':>12s}")
    for k, (cur, peak) in mem.items():
        print(f"{k:10s} {cur:9.1f} {peak:12.1f}")
    rej = sn.rejections
    kc = sn.state.counters()
    uc = sn.update_counts()
    detected = {"imu_nonfinite": rej["imu_nonfinite"], "imu_duplicate": rej["imu_duplicate"],
                "imu_time_glitch": rej["imu_time_glitch"], "imu_gap": kc["imu_gap"],
                "gnss_nonfinite": rej["gnss_nonfinite"], "gnss_too_late": rej["gnss_too_late"],
                "odometer_nonfinite": rej["odometer_nonfinite"],
                "gnss_outlier": uc.get("gnss_pos", {}).get("rejected", 0),
                "gnss_jump": kc["reinit_gnss"], "gnss_late": sn.rollbacks,
                "wheel_slip": uc.get("odometer", {}).get("rejected", 0)}
    how = {"gnss_outlier": "gnss_pos updates rejected (all causes)", "gnss_jump": "re-initializations from GNSS",
           "gnss_late": "roll-backs (late GNSS + late-by-5-ms odometer)",
           "wheel_slip": "odometer updates rejected (all causes)"}
    print(f"\n{'fault':20s} {'injected':>9s} {'detected':>9s}  counted as")
    ok = True
    for k, v in injected.items():
        d = detected[k]
        print(f"{k:20s} {v:9d} {d:9d}  {how.get(k, 'rejected input / kernel counter')}")
        if d < v:
            ok = False
    print(f"\nrejected inputs: {dict(sorted(rej.items()))}")
    print(f"kernel counters: {kc}")
    print(f"updates: {uc}")
    print(f"solutions lost: non-finite {lost_nonfinite}, error > 50 m {lost_error} (of {len(err_hist)} checks); "
          f"median error {np.median(err_hist):.2f} m, max {max_err:.2f} m")
    grow = mem[f"{a.hours} h"][0] - mem["1 h"][0]
    print(f"RSS growth 1 h -> {a.hours} h: {grow:+.1f} MB")
    if lost_nonfinite or lost_error or not ok or grow > 50.0:
        print("SOAK FAILED")
        return 1
    print("soak passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
