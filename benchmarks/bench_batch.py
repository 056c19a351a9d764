"""Throughput of terranav.batch on this machine: runs per minute in process, on a Dask
LocalCluster with 1 worker and with 2 workers, for a 16-run and a 100-run study; the
scaling ratios; the overhead per run (Dask with 1 worker minus in process, wall and CPU).

The workload is the real one: Monte Carlo runs of the KITTI 2011_10_03_drive_0042 extract
(whole 122 s drive, GNSS/INS/odometry, a 30 s outage placed per seed, odometer scale
error per seed; each run simulates the aiding from the drive, filters and scores).

Timing: every configuration first runs one warm-up batch (numba kernels loaded, imports
done, the drive read once in each process; the workers warm up through the
terranav worker plugin), then batches of N runs with distinct seeds, ``--repeat`` times,
the three configurations interleaved (this machine is shared, so its load changes; the
median is shown and every time is printed). The in-process configuration is a plain loop
of ``execute`` (no storage). A Dask batch is timed from the start of ``run_batch`` (run
ids with the drive's content fingerprint, grouping into tasks, the runs, every task's
Parquet part written by its worker, the dataset read back; no HTML report) to its
return. CPU per run: this process (client and, for a LocalCluster, the scheduler) plus
every worker process's whole CPU time during the batch (``getrusage`` on each worker,
so Dask's own work on the workers is counted), divided by N; a busy machine inflates it
less than wall time. The 1-minute load average is printed before and after every
repetition. Cluster start-up is reported separately.

Usage: ``.venv/bin/python benchmarks/bench_batch.py [--runs 16,100] [--repeat 3] [--drive PATH]``
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DRIVE = REPO.parent / "shared" / "data" / "kitti_raw_2011_10_03_drive_0042_extract"
CONFIGS = ("in-process", "dask 1 worker", "dask 2 workers")


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker_peak_rss_mib() -> float:
    import resource as r

    return r.getrusage(r.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker_cpu_s() -> tuple:
    """(CPU seconds, minor page faults) of this worker process so far."""
    import resource as r

    u = r.getrusage(r.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime, u.ru_minflt


def _self_cpu_s() -> float:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def _self_faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="16,100", help="runs per batch, comma-separated study sizes")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repetitions (the median is shown)")
    ap.add_argument("--drive", type=Path, default=DEFAULT_DRIVE)
    args = ap.parse_args(argv)
    if not args.drive.exists():
        print(f"bench_batch: KITTI drive not found: {args.drive}", file=sys.stderr)
        return 2
    sizes = [int(x) for x in str(args.runs).split(",") if x.strip()]
    from distributed import Client

    from terranav.batch import RunSpec, execute, local_cluster, montecarlo_specs, run_batch, run_id

    base = RunSpec("kitti", {"drive_dir": str(args.drive), "mode": "gnss-ins-odo"}, name="bench")
    vary = {"odometer_scale_error": "normal(0, 0.005)", "outages": "outage(length=30, start=10:80)"}
    # warm-up: two runs per process (drive read, kernels loaded, and the batch's estimate of a
    # run's cost taken from runs that do neither)
    warm_specs = montecarlo_specs(base, 4, seed0=10_000, vary=vary)
    loads = []

    def in_process_once(n):
        specs = montecarlo_specs(base, n, seed0=0, vary=vary)
        ids = [run_id(s) for s in specs]  # a plain loop: no run ids, no storage in the timing
        t0, c0, f0 = time.perf_counter(), _self_cpu_s(), _self_faults()
        rows = [execute(s, rid, None) for s, rid in zip(specs, ids)]
        t, c, f = time.perf_counter() - t0, _self_cpu_s() - c0, _self_faults() - f0
        assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["status"] != "ok"]
        return ({"seconds": t, "cpu_s": c, "n_tasks": 0, "run_cpu_s": sum(r["cpu_time_s"] for r in rows),
                 "faults": f}, {r["run_id"]: r["metrics"]["outage_horizontal_error_max_rms_m"] for r in rows})

    for s in warm_specs[:2]:
        execute(s, run_id(s), None)
    samples = {(n, c): [] for n in sizes for c in CONFIGS}
    info: dict = {}
    clusters = {}
    same = True
    stack = contextlib.ExitStack()
    with stack, tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        for workers in (1, 2):
            t_c = time.perf_counter()
            cluster = stack.enter_context(local_cluster(workers))
            client = stack.enter_context(Client(cluster, set_as_default=False))
            startup = time.perf_counter() - t_c
            t_w = time.perf_counter()
            run_batch(warm_specs[:2 * workers], Path(tmp) / f"warm{workers}", client=client, progress=False,
                      report=False)
            clusters[workers] = client
            info[workers] = {"cluster_start_s": startup, "first_batch_s": time.perf_counter() - t_w}
        for workers, client in clusters.items():   # what the clusters cost while they wait
            c0, w0, t0 = _self_cpu_s(), client.run(_worker_cpu_s), time.perf_counter()
            time.sleep(5.0)
            c1, w1, t1 = _self_cpu_s(), client.run(_worker_cpu_s), time.perf_counter()
            info[workers]["idle_self_pct"] = 100 * (c1 - c0) / (t1 - t0)
            info[workers]["idle_worker_pct"] = [100 * (w1[k][0] - w0[k][0]) / (t1 - t0) for k in w1 if k in w0]
        for rep in range(args.repeat):  # interleaved, so that a change of the machine's load hits every configuration
            for n in sizes:
                load_before = os.getloadavg()[0]
                sample, reference = in_process_once(n)
                samples[(n, "in-process")].append(sample)
                for workers, client in clusters.items():
                    specs = montecarlo_specs(base, n, seed0=0, vary=vary)
                    w0 = client.run(_worker_cpu_s)
                    t0, c0 = time.perf_counter(), _self_cpu_s()
                    res = run_batch(specs, Path(tmp) / f"timed{workers}_{n}_{rep}", client=client, progress=False,
                                    report=False, warm=False)
                    t, c = time.perf_counter() - t0, _self_cpu_s() - c0
                    w1 = client.run(_worker_cpu_s)
                    assert res.n_ok == n, [r["error"] for r in res.failed]
                    same &= all(r["metrics"]["outage_horizontal_error_max_rms_m"] == reference[r["run_id"]]
                                for r in res.rows)
                    per_worker = collections.Counter(r["worker"] for r in res.rows)
                    samples[(n, CONFIGS[workers])].append(
                        {"seconds": t, "cpu_s": c + sum(w1[k][0] - w0[k][0] for k in w1 if k in w0),
                         "client_cpu_s": c, "faults": sum(w1[k][1] - w0[k][1] for k in w1 if k in w0),
                         "run_wall_s": sum(r["wall_time_s"] for r in res.rows),
                         "run_cpu_s": sum(r["cpu_time_s"] for r in res.rows), "n_tasks": res.n_tasks,
                         "split": "+".join(str(v) for v in sorted(per_worker.values(), reverse=True))})
                loads.append((load_before, os.getloadavg()[0]))
                print(f"repeat {rep + 1}, {n} runs: load average (1 min) {load_before:.2f} -> {loads[-1][1]:.2f}; "
                      + ", ".join(f"{c} {samples[(n, c)][-1]['seconds']:.2f} s" for c in CONFIGS), flush=True)
        for workers, client in clusters.items():
            info[workers]["worker_peak_rss_mib"] = max(client.run(_worker_peak_rss_mib).values())
    results = {}
    for (n, name), ss in samples.items():
        t = float(np.median([x["seconds"] for x in ss]))
        results[(n, name)] = {"seconds": t, "per_run_s": t / n, "runs_per_min": 60.0 * n / t,
                              "cpu_per_run_s": float(np.median([x["cpu_s"] for x in ss])) / n,
                              "run_wall_s": float(np.median([x.get("run_wall_s", x["seconds"]) for x in ss])) / n,
                              "run_cpu_s": float(np.median([x["run_cpu_s"] for x in ss])) / n,
                              "client_cpu_s": float(np.median([x.get("client_cpu_s", np.nan) for x in ss])) / n,
                              "faults": float(np.median([x["faults"] for x in ss])) / n,
                              "split": ss[len(ss) // 2].get("split", "-"),
                              "n_tasks": int(np.median([x["n_tasks"] for x in ss])),
                              "all_seconds": [x["seconds"] for x in ss]}

    # ---- report: one table ------------------------------------------------------------------
    print(f"\nterranav batch benchmark: KITTI Monte Carlo studies of {', '.join(map(str, sizes))} runs, "
          f"{args.repeat} interleaved repeats (median shown), {os.cpu_count()} cores; same metrics as in process: "
          f"{same}")
    hdr = (f"{'runs':>5s} {'configuration':15s} {'time [s]':>9s} {'runs/min':>9s} {'wall ms/run':>12s} "
           f"{'CPU ms/run':>11s} {'run ms':>7s} {'run CPU':>8s} {'client CPU':>11s} {'faults':>7s} {'tasks':>6s} "
           f"{'split':>7s} {'x 1 worker':>11s} {'x in-proc':>10s} {'overhead wall':>14s} {'overhead CPU':>13s}"
           f"  all times [s]")
    print(hdr)
    accept = []
    for n in sizes:
        ri, r1, r2 = results[(n, "in-process")], results[(n, "dask 1 worker")], results[(n, "dask 2 workers")]
        ow = 1000 * (r1["per_run_s"] - ri["per_run_s"])
        accept.append((n, r2["runs_per_min"] / r1["runs_per_min"], r2["runs_per_min"] / ri["runs_per_min"],
                       100 * ow / (1000 * ri["per_run_s"])))
        for name in CONFIGS:
            r = results[(n, name)]
            x1 = r["runs_per_min"] / r1["runs_per_min"]
            xi = r["runs_per_min"] / ri["runs_per_min"]
            if name == "dask 1 worker":
                oc = 1000 * (r1["cpu_per_run_s"] - ri["cpu_per_run_s"])
                over = f"{ow:6.1f} ({100 * ow / (1000 * ri['per_run_s']):4.1f}%)", \
                    f"{oc:6.1f} ({100 * oc / (1000 * ri['cpu_per_run_s']):4.1f}%)"
            else:
                over = ("-", "-")
            client = "-" if name == "in-process" else f"{1000 * r['client_cpu_s']:.1f}"
            print(f"{n:5d} {name:15s} {r['seconds']:9.2f} {r['runs_per_min']:9.1f} {1000 * r['per_run_s']:12.1f} "
                  f"{1000 * r['cpu_per_run_s']:11.1f} {1000 * r['run_wall_s']:7.1f} {1000 * r['run_cpu_s']:8.1f} "
                  f"{client:>11s} {r['faults']:7.0f} {r['n_tasks']:6d} {r['split']:>7s} {x1:11.2f} "
                  f"{xi:10.2f} {over[0]:>14s} {over[1]:>13s}  " + " ".join(f"{x:.2f}" for x in r["all_seconds"]))
    print("wall/CPU ms/run: the batch's wall time and the CPU time of every process (this one: client, scheduler "
          "and nannies; and every worker) per run; run ms / run CPU: wall and CPU time of one run inside its task "
          "(execute's own clock); client CPU: this process per run; faults: minor page faults per run of the "
          "process(es) running the runs; split: runs per worker; overhead: Dask 1 worker minus in process, per "
          "run (and in % of the in-process figure); x 1 worker / x in-proc: runs per minute relative to Dask 1 "
          "worker / the in-process loop")
    for n, x1, xi, ov in accept:
        print(f"acceptance (issue #20), {n} runs: 2 workers / 1 worker {x1:.2f}x (>= 1.8: {'met' if x1 >= 1.8 else 'NOT met'}), "
              f"2 workers / in-process loop {xi:.2f}x (>= 1.7: {'met' if xi >= 1.7 else 'NOT met'}), overhead per run "
              f"{ov:.1f} % of the in-process run (<= 10 %: {'met' if ov <= 10 else 'NOT met'})")
    for workers in (1, 2):
        i = info[workers]
        print(f"dask {workers} worker(s): cluster start {i['cluster_start_s']:.2f} s, first batch (warm-up plugin "
              f"and {2 * workers} runs) {i['first_batch_s']:.2f} s, worker peak RSS {i['worker_peak_rss_mib']:.0f} MiB; "
              f"idle for 5 s (both clusters open): this process {i['idle_self_pct']:.1f} % of a core, each worker "
              + ", ".join(f"{x:.1f} %" for x in i["idle_worker_pct"]))
    lo = min(min(a, b) for a, b in loads)
    hi = max(max(a, b) for a, b in loads)
    print(f"load average (1 min) during the measurements {lo:.2f}-{hi:.2f} (other processes share the "
          f"{os.cpu_count()} cores); peak RSS of this process: {_peak_rss_mib():.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
