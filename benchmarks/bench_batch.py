"""Throughput of terranav.batch on this machine: runs per minute in process, on a Dask
LocalCluster with 1 worker and with 2 workers, the scaling ratio, and the overhead per
run (Dask time per run with 1 worker minus in-process time per run).

The workload is the real one: Monte Carlo runs of the KITTI 2011_10_03_drive_0042 extract
(whole 122 s drive, GNSS/INS/odometry, a 30 s outage placed per seed, odometer scale
error per seed; each run reads the drive, simulates the aiding, filters and scores).

Timing: every configuration first runs one warm-up run (numba kernels loaded, imports
done; the cluster's workers are warmed by ``client.run(warm_up)``), then ``--runs`` runs
with distinct seeds; the time is from the start of ``run_batch`` (run ids, submission,
results stored, runs.parquet written; no HTML report) to its return. Cluster start-up
is reported separately. Peak memory: resident set of this process and of each worker.

Usage: ``.venv/bin/python benchmarks/bench_batch.py [--runs 16] [--drive PATH]``
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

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

    # ---- in process -------------------------------------------------------------------
    execute(warm_spec, run_id(warm_spec), None)
    specs = montecarlo_specs(base, n, seed0=0, vary=vary)
    ids = [run_id(s) for s in specs]  # fingerprints cached, as in run_batch after its first call
    t0 = time.perf_counter()
    c0 = time.process_time()
    rows = [execute(s, rid, None) for s, rid in zip(specs, ids)]
    t_in = time.perf_counter() - t0
    cpu_in = time.process_time() - c0
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["status"] != "ok"]
    results["in-process"] = {"seconds": t_in, "cpu_s": cpu_in, "per_run_s": t_in / n, "runs_per_min": 60.0 * n / t_in}
    reference = {r["run_id"]: r["metrics"]["outage_horizontal_error_max_rms_m"] for r in rows}

    # ---- Dask, 1 and 2 workers ---------------------------------------------------------
    for workers in (1, 2):
        t_c = time.perf_counter()
        with local_cluster(workers) as cluster, Client(cluster, set_as_default=False) as client:
            startup = time.perf_counter() - t_c
            with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
                t_w = time.perf_counter()
                run_batch([warm_spec], Path(tmp) / "warm", client=client, progress=False, report=False)
                warm_s = time.perf_counter() - t_w
                specs = montecarlo_specs(base, n, seed0=0, vary=vary)
                t0 = time.perf_counter()
                res = run_batch(specs, Path(tmp) / "timed", client=client, progress=False, report=False,
                                warm=False)
                t = time.perf_counter() - t0
                assert res.n_ok == n, [r["error"] for r in res.failed]
                same = all(r["metrics"]["outage_horizontal_error_max_rms_m"] == reference[r["run_id"]]
                           for r in res.rows)
                worker_rss = client.run(_worker_peak_rss_mib)
                run_wall = sum(r["wall_time_s"] for r in res.rows)
                run_cpu = sum(r["cpu_time_s"] for r in res.rows)
        results[f"dask {workers} worker(s)"] = {
            "seconds": t, "per_run_s": t / n, "runs_per_min": 60.0 * n / t, "cluster_start_s": startup,
            "first_batch_s": warm_s, "worker_run_time_s": run_wall, "worker_cpu_time_s": run_cpu, "same_metrics_as_in_process": same,
            "worker_peak_rss_mib": max(worker_rss.values())}

    # ---- report ----------------------------------------------------------------------------
    print(f"terranav batch benchmark: {n} KITTI Monte Carlo runs per configuration, {os.cpu_count()} cores")
    print(f"{'configuration':22s} {'time [s]':>9s} {'s/run':>7s} {'runs/min':>9s} {'cluster start [s]':>18s} "
          f"{'worker peak RSS [MiB]':>22s} {'same metrics':>13s}")
    for name, r in results.items():
        print(f"{name:22s} {r['seconds']:9.2f} {r['per_run_s']:7.3f} {r['runs_per_min']:9.1f} "
              f"{r.get('cluster_start_s', float('nan')):18.2f} {r.get('worker_peak_rss_mib', float('nan')):22.0f} "
              f"{str(r.get('same_metrics_as_in_process', '-')):>13s}")
    r1, r2, ri = results["dask 1 worker(s)"], results["dask 2 worker(s)"], results["in-process"]
    print(f"scaling ratio (2 workers / 1 worker, runs per minute): {r2['runs_per_min'] / r1['runs_per_min']:.2f}")
    print(f"overhead per run (Dask 1 worker minus in process): {1000 * (r1['per_run_s'] - ri['per_run_s']):.0f} ms "
          f"(in process {1000 * ri['per_run_s']:.0f} ms/run, Dask 1 worker {1000 * r1['per_run_s']:.0f} ms/run)")
    for name in ("dask 1 worker(s)", "dask 2 worker(s)"):
        r = results[name]
        print(f"{name}: summed run wall time on the workers {r['worker_run_time_s']:.2f} s, their CPU time "
              f"{r['worker_cpu_time_s']:.2f} s, batch time {r['seconds']:.2f} s")
    print(f"in process: CPU time {ri['cpu_s']:.2f} s of {ri['seconds']:.2f} s")
    print(f"load average (1 min) at start {load0[0]:.2f}, at end {os.getloadavg()[0]:.2f} "
          f"(other processes share the {os.cpu_count()} cores)")
    print(f"peak RSS of this process: {_peak_rss_mib():.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
