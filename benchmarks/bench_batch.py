"""Throughput of terranav.batch on this machine: runs per minute in process, on a Dask
LocalCluster with 1 worker and with 2 workers, the scaling ratio, and the overhead per
run (Dask time per run with 1 worker minus in-process time per run).

The workload is the real one: Monte Carlo runs of the KITTI 2011_10_03_drive_0042 extract
(whole 122 s drive, GNSS/INS/odometry, a 30 s outage placed per seed, odometer scale
error per seed; each run reads the drive, simulates the aiding, filters and scores).

Timing: every configuration first runs one warm-up run (numba kernels loaded, imports
done; the cluster's workers are warmed by ``client.run(warm_up)``), then batches of
``--runs`` runs with distinct seeds, ``--repeat`` times, the three configurations
interleaved (this machine is shared, so its load changes; the median is shown and every
time is printed). A Dask batch is timed from the start of ``run_batch`` (run ids,
submission, results stored, runs.parquet written; no HTML report) to its return. CPU per
run is that of this process (client and, for a LocalCluster, the scheduler) plus the
workers' CPU time during the runs, which a busy machine inflates less than wall time.
Cluster start-up is reported separately. Peak memory: resident set of this process and
of each worker.

Usage: ``.venv/bin/python benchmarks/bench_batch.py [--runs 16] [--drive PATH]``
"""

from __future__ import annotations

import argparse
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


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker_peak_rss_mib() -> float:
    import resource as r

    return r.getrusage(r.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=16, help="timed runs per configuration")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repetitions (the median is shown)")
    ap.add_argument("--drive", type=Path, default=DEFAULT_DRIVE)
    args = ap.parse_args(argv)
    if not args.drive.exists():
        print(f"bench_batch: KITTI drive not found: {args.drive}", file=sys.stderr)
        return 2
    from distributed import Client

    from terranav.batch import RunSpec, execute, local_cluster, montecarlo_specs, run_batch, run_id

    base = RunSpec("kitti", {"drive_dir": str(args.drive), "mode": "gnss-ins-odo"}, name="bench")
    vary = {"odometer_scale_error": "normal(0, 0.005)", "outages": "outage(length=30, start=10:80)"}
    warm_spec = montecarlo_specs(base, 1, seed0=10_000, vary=vary)[0]
    n = args.runs
    results = {}
    load0 = os.getloadavg()

    def in_process_once():
        specs = montecarlo_specs(base, n, seed0=0, vary=vary)
        ids = [run_id(s) for s in specs]  # fingerprints cached, as in run_batch after its first call
        t0, c0 = time.perf_counter(), time.process_time()
        rows = [execute(s, rid, None) for s, rid in zip(specs, ids)]
        t, c = time.perf_counter() - t0, time.process_time() - c0
        assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["status"] != "ok"]
        return t, c, {r["run_id"]: r["metrics"]["outage_horizontal_error_max_rms_m"] for r in rows}

    execute(warm_spec, run_id(warm_spec), None)
    samples = {"in-process": [], "dask 1 worker(s)": [], "dask 2 worker(s)": []}
    reference = None
    info = {}
    clusters = {}
    stack = contextlib.ExitStack()
    with stack, tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        for workers in (1, 2):
            t_c = time.perf_counter()
            cluster = stack.enter_context(local_cluster(workers))
            client = stack.enter_context(Client(cluster, set_as_default=False))
            startup = time.perf_counter() - t_c
            t_w = time.perf_counter()
            run_batch([warm_spec], Path(tmp) / f"warm{workers}", client=client, progress=False, report=False)
            clusters[workers] = client
            info[f"dask {workers} worker(s)"] = {"cluster_start_s": startup, "first_batch_s": time.perf_counter() - t_w}
        same = True
        for rep in range(args.repeat):  # interleaved, so that a change of the machine's load hits every configuration
            t, c, ref = in_process_once()
            reference = reference or ref
            samples["in-process"].append({"seconds": t, "client_cpu_s": c, "worker_cpu_s": 0.0})
            for workers, client in clusters.items():
                specs = montecarlo_specs(base, n, seed0=0, vary=vary)
                t0, c0 = time.perf_counter(), time.process_time()
                res = run_batch(specs, Path(tmp) / f"timed{workers}_{rep}", client=client, progress=False,
                                report=False, warm=False)
                t, c = time.perf_counter() - t0, time.process_time() - c0
                assert res.n_ok == n, [r["error"] for r in res.failed]
                same &= all(r["metrics"]["outage_horizontal_error_max_rms_m"] == reference[r["run_id"]]
                            for r in res.rows)
                samples[f"dask {workers} worker(s)"].append(
                    {"seconds": t, "client_cpu_s": c, "worker_cpu_s": sum(r["cpu_time_s"] for r in res.rows),
                     "worker_wall_s": sum(r["wall_time_s"] for r in res.rows)})
        for workers, client in clusters.items():
            info[f"dask {workers} worker(s)"]["worker_peak_rss_mib"] = max(client.run(_worker_peak_rss_mib).values())
            info[f"dask {workers} worker(s)"]["same_metrics_as_in_process"] = same
    for name, ss in samples.items():
        t = float(np.median([x["seconds"] for x in ss]))
        cpu = float(np.median([x["client_cpu_s"] + x["worker_cpu_s"] for x in ss]))
        conc = float(np.median([x.get("worker_wall_s", x["seconds"]) / x["seconds"] for x in ss]))
        run_wall = float(np.median([x.get("worker_wall_s", x["seconds"]) / n for x in ss]))
        results[name] = {"seconds": t, "per_run_s": t / n, "runs_per_min": 60.0 * n / t, "cpu_per_run_s": cpu / n,
                         "concurrency": conc, "run_wall_s": run_wall,
                         "all_seconds": [x["seconds"] for x in ss], **info.get(name, {})}

    # ---- report ----------------------------------------------------------------------------
    print(f"terranav batch benchmark: {n} KITTI Monte Carlo runs per batch, {args.repeat} interleaved repeats "
          f"(median shown), {os.cpu_count()} cores")
    print(f"{'configuration':18s} {'time [s]':>9s} {'s/run':>7s} {'runs/min':>9s} {'CPU s/run':>10s} "
          f"{'cluster start [s]':>18s} {'worker RSS [MiB]':>17s} {'same metrics':>13s}  all times [s]")
    for name, r in results.items():
        print(f"{name:18s} {r['seconds']:9.2f} {r['per_run_s']:7.3f} {r['runs_per_min']:9.1f} {r['cpu_per_run_s']:10.3f} "
              f"{r.get('cluster_start_s', float('nan')):18.2f} {r.get('worker_peak_rss_mib', float('nan')):17.0f} "
              f"{str(r.get('same_metrics_as_in_process', '-')):>13s}  "
              + " ".join(f"{x:.2f}" for x in r["all_seconds"]))
    r1, r2, ri = results["dask 1 worker(s)"], results["dask 2 worker(s)"], results["in-process"]
    for name in ("dask 1 worker(s)", "dask 2 worker(s)"):
        r = results[name]
        print(f"{name}: runs in flight on average {r['concurrency']:.2f} (summed run wall time / batch time), "
              f"wall time of one run on a worker {1000 * r['run_wall_s']:.0f} ms (in process {1000 * ri['per_run_s']:.0f} ms)")
    print(f"scaling ratio (2 workers / 1 worker, runs per minute): {r2['runs_per_min'] / r1['runs_per_min']:.2f}")
    print(f"overhead per run, wall (Dask 1 worker minus in process): {1000 * (r1['per_run_s'] - ri['per_run_s']):.0f} ms "
          f"(in process {1000 * ri['per_run_s']:.0f} ms/run, Dask 1 worker {1000 * r1['per_run_s']:.0f} ms/run)")
    print(f"overhead per run, CPU (client+scheduler+worker CPU, Dask 1 worker minus in process): "
          f"{1000 * (r1['cpu_per_run_s'] - ri['cpu_per_run_s']):.0f} ms")
    print(f"load average (1 min) at start {load0[0]:.2f}, at end {os.getloadavg()[0]:.2f} "
          f"(other processes share the {os.cpu_count()} cores)")
    print(f"peak RSS of this process: {_peak_rss_mib():.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
