"""Why one run took longer in a Dask worker than in process (docs/batch.md, "Memory
allocation as in a plain process"): the same KITTI Monte Carlo runs timed with
``getrusage(RUSAGE_THREAD)`` of the thread that executes them (wall, user and system CPU,
minor page faults, involuntary context switches per run; medians over the runs)

* in this process, in its main thread and in a plain second thread;
* in a worker of a plain ``distributed.LocalCluster`` (Dask's defaults: its nanny sets
  ``MALLOC_TRIM_THRESHOLD_=65536``), in the worker's task thread and in its event-loop thread;
* in the same worker after :func:`terranav.batch.tasks.tune_malloc`.

Each configuration first runs one run (drive read, kernels loaded), then the ``--runs``
timed ones. The 1-minute load average is printed with every line.

Then the housekeeping CPU of an idle LocalCluster of 2 workers over ``--idle`` seconds, in
this process (scheduler, nannies, client) and in each worker: with Dask's defaults (the
profiler off, as before) and with :data:`terranav.batch.runner.QUIET_CLUSTER_CONFIG`.

Usage: ``.venv/bin/python benchmarks/bench_worker_run.py [--runs 8] [--drive PATH]``
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DRIVE = REPO.parent / "shared" / "data" / "kitti_raw_2011_10_03_drive_0042_extract"


def _cpu_s() -> float:
    import resource

    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def timed_runs(specs: list, ids: list, label: str) -> str:
    """Run the specs here and return one line of per-run medians."""
    import resource
    import time

    from terranav.batch import execute

    rows = []
    for s, rid in zip(specs, ids):
        u0 = resource.getrusage(resource.RUSAGE_THREAD)
        t0 = time.perf_counter()
        row = execute(s, rid, None)
        u1 = resource.getrusage(resource.RUSAGE_THREAD)
        assert row["status"] == "ok", row["error"]
        rows.append((time.perf_counter() - t0, u1.ru_utime - u0.ru_utime, u1.ru_stime - u0.ru_stime,
                     u1.ru_minflt - u0.ru_minflt, u1.ru_nivcsw - u0.ru_nivcsw))

    def med(k):
        v = sorted(r[k] for r in rows)
        return v[len(v) // 2]

    return (f"{label:34s} wall {1000 * med(0):6.1f} ms  user {1000 * med(1):6.1f} ms  sys {1000 * med(2):5.1f} ms  "
            f"page faults {med(3):6d}  invol. switches {med(4):4d}  (load {os.getloadavg()[0]:.2f}, pid {os.getpid()})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--drive", type=Path, default=DEFAULT_DRIVE)
    ap.add_argument("--idle", type=float, default=10.0, help="seconds of the idle-cluster measurement (0: none)")
    args = ap.parse_args(argv)
    if not args.drive.exists():
        print(f"bench_worker_run: KITTI drive not found: {args.drive}", file=sys.stderr)
        return 2
    from distributed import Client, LocalCluster

    from terranav.batch import RunSpec, execute, montecarlo_specs, run_id
    from terranav.batch.tasks import tune_malloc

    base = RunSpec("kitti", {"drive_dir": str(args.drive), "mode": "gnss-ins-odo"}, name="bench")
    vary = {"odometer_scale_error": "normal(0, 0.005)", "outages": "outage(length=30, start=10:80)"}
    specs = montecarlo_specs(base, args.runs + 1, seed0=0, vary=vary)
    ids = [run_id(s) for s in specs]
    first, timed, tid = specs[:1], [s.to_dict() for s in specs[1:]], ids[1:]
    print(f"{args.runs} KITTI Monte Carlo runs (whole 122 s drive, GNSS/INS/odometry), per-run medians of the "
          f"executing thread's getrusage; {os.cpu_count()} cores")
    execute(first[0], ids[0], None)
    print(timed_runs(timed, tid, "in process, main thread"))
    out: list = []
    th = threading.Thread(target=lambda: out.append(timed_runs(timed, tid, "in process, a plain thread")))
    th.start()
    th.join()
    print(out[0])
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster, set_as_default=False) as client:
        env = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
        print(f"worker environment: MALLOC_TRIM_THRESHOLD_={next(iter(env.values()))}")
        client.submit(timed_runs, [first[0].to_dict()], ids[:1], "warm-up", pure=False).result()
        print(client.submit(timed_runs, timed, tid, "dask worker, task thread", pure=False).result())
        print(next(iter(client.run(timed_runs, timed, tid, "dask worker, event-loop thread").values())))
        ok = next(iter(client.run(tune_malloc).values()))
        print(f"tune_malloc() in the worker: {ok}")
        print(client.submit(timed_runs, timed, tid, "dask worker after tune_malloc", pure=False).result())
    if args.idle > 0:
        import dask

        from terranav.batch.runner import QUIET_CLUSTER_CONFIG

        for label, cfg in (("Dask defaults, no profiler", {"distributed.worker.profile.enabled": False}),
                           ("QUIET_CLUSTER_CONFIG", QUIET_CLUSTER_CONFIG)):
            with dask.config.set(cfg), LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                    host="127.0.0.1", dashboard_address=None,
                                                    silence_logs=40) as cluster, \
                    Client(cluster, set_as_default=False) as client:
                time.sleep(2.0)
                c0, w0, t0 = _cpu_s(), client.run(_cpu_s), time.perf_counter()
                time.sleep(args.idle)
                c1, w1, t1 = _cpu_s(), client.run(_cpu_s), time.perf_counter()
                print(f"idle LocalCluster of 2 workers, {label:27s}: this process {100 * (c1 - c0) / (t1 - t0):.1f} % "
                      "of a core, workers " + ", ".join(f"{100 * (w1[k] - w0[k]) / (t1 - t0):.1f} %" for k in w1)
                      + f" (load {os.getloadavg()[0]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
