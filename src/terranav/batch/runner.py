"""Running many :class:`~terranav.batch.spec.RunSpec` on dask.distributed.

:func:`run_batch` groups the runs that have no stored result yet into tasks of about
``task_seconds`` of work each and hands them to a Dask cluster (a
:class:`distributed.LocalCluster` of worker *processes* by default, or the scheduler at
``scheduler=``). Each task runs its runs one after the other in a long-lived worker
process (kernels warm, the drive read once per process) and writes their rows itself as
one part of the batch's metrics dataset (:mod:`terranav.batch.store`); only a few status
fields per run travel back through the scheduler. :func:`run_sequential` runs the same
specs in this process (the reference for the Dask results), storing them the same way.

Output folder layout::

    OUT/metrics/part-*.parquet   the metrics rows of every run: one Parquet dataset
                                 (pandas.read_parquet("OUT/metrics")); the restart cache
    OUT/runs/<run_id>/           each run's own output (solution, metrics.json; only with
                                 run_outputs=True)
    OUT/summary.html, OUT/cdf_*.png
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.exceptions import ConfigError
from .report import write_summary
from .spec import RunSpec, flatten  # noqa: F401  (flatten: also terranav.batch.runner.flatten)
from .spec import run_id as compute_run_id
from .store import METRICS_DIR, drop_runs, load_rows, normalize_dataset, part_name, read_dataset, rows_to_table, \
    write_part
from .tasks import STATUS_KEYS, execute, numba_cache_dir, run_group, warm_up_info

__all__ = ["BatchResult", "run_batch", "run_sequential", "load_results", "flatten", "rows_to_table",
           "write_runs_parquet", "read_runs_parquet", "local_cluster", "plan_groups"]

RUNS_DIR = "runs"
#: the runs' wall time aimed at per task (a task of 0.1 s runs pays Dask's per-task cost for each)
TASK_SECONDS = 1.0
#: median run CPU time of the last batch of each run kind in this process: the first tasks
#: of the next batch of that kind are sized with it instead of starting with single runs
_RUN_WALL_S: dict = {}


@dataclass
class BatchResult:
    """Outcome of a batch.

    Attributes
    ----------
    rows : list of dict
        One result row per run in the order of the specs (see :func:`terranav.batch.tasks.execute`),
        plus ``"skipped"`` (True when taken from an earlier run of the batch).
    out_dir : Path
    table_path : Path or None
        The metrics dataset, ``OUT/metrics`` (a folder of Parquet parts).
    summary_path : Path or None
        ``summary.html``.
    wall_time_s : float
        Wall time of the whole batch (cluster start included).
    n_ok, n_failed, n_skipped, n_duplicates : int
    n_tasks : int
        Tasks the runs were grouped into (0: in process).
    workers : int
        Workers that ran the batch (0: in process).
    scheduler : str
        Scheduler address, ``"local"`` (LocalCluster) or ``"in-process"``.
    warm_up : list of dict
        What :func:`~terranav.batch.tasks.warm_up` returned on each worker.
    extra : dict
        Study results (Monte Carlo distributions, sweep ranking) added by the study functions.
    """

    rows: list
    out_dir: Path
    table_path: Path | None = None
    summary_path: Path | None = None
    wall_time_s: float = float("nan")
    n_ok: int = 0
    n_failed: int = 0
    n_skipped: int = 0
    n_duplicates: int = 0
    n_tasks: int = 0
    workers: int = 0
    scheduler: str = ""
    warm_up: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    @property
    def failed(self) -> list:
        return [r for r in self.rows if r["status"] != "ok"]

    def metric(self, key: str) -> np.ndarray:
        """Values of one flattened metric over the successful runs (NaN where missing)."""
        return np.array([_num(flatten(r["metrics"]).get(key)) for r in self.rows if r["status"] == "ok"], float)


def _num(v) -> float:
    if isinstance(v, bool) or v is None:
        return float("nan")
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


# --------------------------------------------------------------------------------------
# the stored results (terranav.batch.store)
# --------------------------------------------------------------------------------------
def load_results(out_dir) -> dict:
    """All stored result rows of a batch folder, by run id (from ``OUT/metrics``; a damaged
    part is ignored, so its runs are run again)."""
    return load_rows(Path(out_dir) / METRICS_DIR)


def write_runs_parquet(path, rows) -> Path:
    """Write the table of ``rows`` (:func:`~terranav.batch.store.rows_to_table`) to one
    Parquet file ``path`` (atomically)."""
    import pyarrow.parquet as pq

    from ..io._common import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        pq.write_table(rows_to_table(rows), tmp)
    return path


def read_runs_parquet(path):
    """A batch's table as a :class:`pyarrow.Table`: ``path`` is the metrics dataset folder
    (``OUT/metrics``), a batch folder, or one Parquet file."""
    import pyarrow.parquet as pq

    p = Path(path)
    if p.is_dir():
        return read_dataset(p / METRICS_DIR if (p / METRICS_DIR).is_dir() else p)
    return pq.read_table(p)


# --------------------------------------------------------------------------------------
# execution
# --------------------------------------------------------------------------------------
def _prepare(specs):
    """Run ids, de-duplication and the cache lookup."""
    specs = [s if isinstance(s, RunSpec) else RunSpec.from_dict(s) for s in specs]
    if not specs:
        raise ConfigError("the batch has no run")
    fingerprints: dict = {}           # inputs shared by the runs of this batch are hashed once
    ids = [compute_run_id(s, cache=fingerprints) for s in specs]
    first = {}
    for i, rid in enumerate(ids):
        first.setdefault(rid, i)
    return specs, ids, first


def _progress(enabled: bool, total: int, label: str):
    if not enabled or total == 0:
        return contextlib.nullcontext(None)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    # on stderr: the summary on stdout stays clean when redirected (issue #17)
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[status]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                    transient=False, console=Console(stderr=True))


#: Dask settings of :func:`local_cluster`: the housekeeping that wakes every process's event
#: loop (and takes the GIL from a worker's run) made rarer. An idle LocalCluster of 2 workers
#: used 10.5 % of a core in this process (scheduler, nannies, client) and 4.4-4.5 % in each
#: worker; with these 2.0 % and 0.8-0.9 % (benchmarks/bench_worker_run.py, 2026-12-21, load 7). The event-loop tick
#: (20 ms) only detects a blocked loop; the system monitor (500 ms) feeds the dashboard; the
#: memory monitor (100 ms) checks the spill/pause/kill thresholds, which a 1 s check still
#: enforces; work stealing (every 100 ms) has nothing to do with tasks planned as equal
#: groups per worker (plan_groups); the statistical profiler samples the running thread
#: every 10 ms for a dashboard nobody looks at in a batch.
QUIET_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing": False,
}


def local_cluster(workers: int | None = None, threads_per_worker: int = 1, **kwargs):
    """A :class:`distributed.LocalCluster` of worker processes on the loopback interface
    (``workers`` default: the number of cores), without dashboard unless asked, with the
    client's ``NUMBA_CACHE_DIR`` passed to the workers."""
    from distributed import LocalCluster

    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise ConfigError(f"workers must be >= 1, got {n}")
    env = dict(kwargs.pop("env", {}) or {})
    if numba_cache_dir():
        env.setdefault("NUMBA_CACHE_DIR", numba_cache_dir())
    kwargs.setdefault("host", "127.0.0.1")
    kwargs.setdefault("dashboard_address", None)
    kwargs.setdefault("processes", True)
    kwargs.setdefault("silence_logs", 40)
    import warnings

    import dask

    # QUIET_CLUSTER_CONFIG: less housekeeping CPU in every process of the cluster. And the
    # nanny's MALLOC_TRIM_THRESHOLD_=65536 (its default pre-spawn environment) makes every
    # array above 128 KiB a fresh mmap: 13,919 page faults and 93 ms of system time per KITTI
    # run (load 7; benchmarks/bench_worker_run.py) (terranav.batch.tasks.tune_malloc, which the workers also call); unset, the workers
    # allocate as this process does, and the variable does not leak into this process's
    # environment (the LocalCluster's nannies run here)
    with warnings.catch_warnings(), dask.config.set({**QUIET_CLUSTER_CONFIG,
                                                     "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        # without a dashboard the scheduler still serves /health and /metrics; when the default
        # port 8787 is taken (another cluster on this machine) it picks a free port and warns
        warnings.filterwarnings("ignore", message="Port 8787 is already in use")
        return LocalCluster(n_workers=n, threads_per_worker=threads_per_worker, env=env or None, **kwargs)


def _finish(specs, ids, first, rows_by_id, out_dir, t_start, *, report, workers, scheduler, warm, skipped,
            report_options, n_tasks=0):
    rows = []
    for i, (s, rid) in enumerate(zip(specs, ids)):
        if first[rid] != i:
            continue
        row = dict(rows_by_id[rid])
        row["skipped"] = rid in skipped
        row["name"] = s.name or row.get("name", "")
        rows.append(row)
    res = BatchResult(rows=rows, out_dir=out_dir, workers=workers, scheduler=scheduler, warm_up=warm,
                      n_ok=sum(r["status"] == "ok" for r in rows), n_failed=sum(r["status"] != "ok" for r in rows),
                      n_skipped=len(skipped), n_duplicates=len(specs) - len(rows), n_tasks=n_tasks)
    res.table_path = out_dir / METRICS_DIR
    res.wall_time_s = time.perf_counter() - t_start
    if report:
        res.summary_path = write_summary(res, **(report_options or {}))
    return res


def _collect(out_dir: Path, ids, todo, rows_by_id) -> None:
    """After the runs: every part to one schema, and the rows of this batch's runs read back
    from the dataset (what the summary is computed from). A run whose row is missing (its
    part was deleted meanwhile) becomes a failed row."""
    metrics_dir = out_dir / METRICS_DIR
    if not todo:
        return
    normalize_dataset(metrics_dir)
    stored = load_rows(metrics_dir)
    for i in todo:
        rid = ids[i]
        if rid in stored:
            rows_by_id[rid] = stored[rid]
        else:
            rows_by_id[rid] = {**rows_by_id.get(rid, {}), "run_id": rid, "status": "failed", "metrics": {},
                               "error": "ResultMissing: the run's row is not in the metrics dataset"}


def run_sequential(specs, out_dir, *, resume: bool = True, retry_failed: bool = True, report: bool = True,
                   progress: bool = False, report_options: dict | None = None, run_outputs: bool = False,
                   task_seconds: float = TASK_SECONDS) -> BatchResult:
    """Run the specs one after the other in this process (same storage and table as
    :func:`run_batch`: the rows are written as a part of the dataset every
    ``task_seconds`` of runs, and at the end or on an interruption)."""
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    specs, ids, first, rows_by_id, skipped, todo = _plan(specs, out_dir, resume, retry_failed)
    metrics_dir = out_dir / METRICS_DIR
    pending: list = []
    t_part = 0.0
    try:
        with _progress(progress, len(todo), "runs") as bar:
            task = bar.add_task("runs (in process)", total=len(todo), status="") if bar else None
            for i in todo:
                rid = ids[i]
                row = execute(specs[i].to_dict(), rid, str(out_dir / RUNS_DIR / rid) if run_outputs else None)
                pending.append(row)
                rows_by_id[rid] = row
                t_part += row["wall_time_s"] if math.isfinite(row["wall_time_s"]) else 0.0
                if t_part >= task_seconds:
                    write_part(metrics_dir, pending)
                    pending, t_part = [], 0.0
                if bar:
                    bar.advance(task)
    finally:
        if pending:
            write_part(metrics_dir, pending)
    _collect(out_dir, ids, todo, rows_by_id)
    return _finish(specs, ids, first, rows_by_id, out_dir, t_start, report=report, workers=0,
                   scheduler="in-process", warm=[], skipped=skipped, report_options=report_options)


def _plan(specs, out_dir: Path, resume: bool, retry_failed: bool):
    """Runs to do: unique specs (first occurrence of each run id) not finished before.
    Stored failures that are run again are first removed from the dataset (a run is never
    stored twice).

    Returns (specs, ids, first index of each id, rows of the finished runs re-used, their
    ids, indices of the runs to do).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    specs, ids, first = _prepare(specs)
    stored = load_results(out_dir) if resume else {}
    rows_by_id, skipped, todo, redo = {}, set(), [], []
    for i, rid in enumerate(ids):
        if first[rid] != i:
            continue
        row = stored.get(rid)
        if row is not None and (row.get("status") == "ok" or not retry_failed):
            rows_by_id[rid] = row
            skipped.add(rid)
        else:
            todo.append(i)
    if resume:
        redo = [ids[i] for i in todo if ids[i] in stored]
    elif (out_dir / METRICS_DIR).is_dir():
        redo = [ids[i] for i in todo]
    drop_runs(out_dir / METRICS_DIR, redo)
    return specs, ids, first, rows_by_id, skipped, todo


def plan_groups(pending: int, workers: int, run_cpu_s: float | None, *, task_seconds: float = TASK_SECONDS,
                runs_per_task: int | None = None) -> list:
    """Sizes of the tasks for ``pending`` runs on ``workers`` workers.

    ``runs_per_task`` given: tasks of that many runs. Else, with no estimate of a run's
    cost (``run_cpu_s``; the batch passes the median CPU time of the runs finished so far,
    which a loaded machine inflates less than wall time) one single-run task (the batch
    plans the rest once a run has finished). With an estimate: the fewest tasks, a multiple
    of ``workers``, that keep each at or below ``task_seconds`` of work, and at least one
    per worker, all of equal size (sizes differ by at most one run): every worker gets the
    same number of equal-cost tasks, so 16 runs of 0.07 s on 2 workers are two tasks of 8
    runs (one per worker) and 100 such runs eight tasks of 12-13.

    Returns
    -------
    list of int
        Task sizes, summing to ``pending`` (one task when the estimate is missing).
    """
    if pending <= 0:
        return []
    if runs_per_task:
        k = max(1, int(runs_per_task))
        return [k] * (pending // k) + ([pending % k] if pending % k else [])
    if run_cpu_s is None or not run_cpu_s > 0 or not math.isfinite(run_cpu_s):
        return [1]
    w = max(1, int(workers))
    n_tasks = max(1, math.ceil(pending * run_cpu_s / task_seconds - 1e-9))
    n_tasks = min(pending, w * math.ceil(n_tasks / w))
    q, r = divmod(pending, n_tasks)
    return [q + 1] * r + [q] * (n_tasks - r)


def _failed_row(spec, rid, exc) -> dict:
    return {"run_id": rid, "name": spec.name, "kind": spec.kind, "params": spec.params, "status": "failed",
            "error": f"{type(exc).__name__}: {exc}", "traceback": "", "worker": "", "started_unix_s": float("nan"),
            "wall_time_s": float("nan"), "cpu_time_s": float("nan"), "metrics": {}}


def _stored_part(metrics_dir: Path, group_ids) -> list | None:
    """Status rows of a group whose part is complete on disk (its worker died after writing
    it), else None."""
    p = metrics_dir / part_name(group_ids)
    if not p.exists():
        return None
    try:
        import pyarrow.parquet as pq

        t = pq.read_table(p, columns=[k for k in STATUS_KEYS])
    except Exception:  # noqa: BLE001 - unreadable: run the group again
        return None
    rows = t.to_pylist()
    return rows if sorted(r["run_id"] for r in rows) == sorted(group_ids) else None


def _register_warm_up(client) -> list:
    """Register :class:`~terranav.batch.worker_plugin.WarmUpPlugin` (every current worker
    warms up now, every later one when it joins) and return what each worker's warm-up
    reported."""
    from .worker_plugin import WarmUpPlugin

    client.register_plugin(WarmUpPlugin(numba_cache_dir()))
    return [v for v in client.run(warm_up_info).values() if v]


def run_batch(specs, out_dir, *, scheduler: str | None = None, workers: int | None = None, client=None,
              threads_per_worker: int = 1, resume: bool = True, retry_failed: bool = True, report: bool = True,
              progress: bool = True, warm: bool = True, report_options: dict | None = None,
              runs_per_task: int | None = None, task_seconds: float = TASK_SECONDS,
              run_outputs: bool = False) -> BatchResult:
    """Run many specs in parallel on dask.distributed.

    Parameters
    ----------
    specs : sequence of RunSpec (or their dicts)
    out_dir : path
        Batch folder (module docstring). Created if missing. On a cluster of several
        machines it must be on storage that every worker and the client share (the workers
        write the dataset's parts into it).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); default: a new
        :func:`local_cluster` with ``workers`` processes, closed at the end.
    workers : int, optional
        Workers of the LocalCluster (default: cores).
    client : distributed.Client, optional
        Use this client (neither ``scheduler`` nor ``workers`` then apply).
    resume : bool
        Skip runs whose result is stored in ``out_dir`` (same run id = same configuration
        and inputs, :func:`terranav.batch.spec.run_id`).
    retry_failed : bool
        With ``resume``, run stored failures again (default) instead of keeping them.
    report : bool
        Write ``summary.html`` and the CDF figures.
    progress : bool
        Show a rich progress bar.
    warm : bool
        Register the warm-up worker plugin (:mod:`terranav.batch.worker_plugin`) before the
        runs.
    runs_per_task : int, optional
        Runs per task; default: :func:`plan_groups` (about ``task_seconds`` of work per task,
        from the CPU time of the runs finished so far).
    task_seconds : float
        Work per task aimed at by the default grouping.
    run_outputs : bool
        Also write each run's own output folder ``OUT/runs/<run_id>/`` (the solution at IMU
        rate, metrics.json), on the worker. Off by default: it costs more than a short run.

    Returns
    -------
    BatchResult
        A failing run is in ``rows`` with ``status="failed"`` and its error; it never stops
        the batch. A task whose worker dies is re-run by Dask on another worker
        (``distributed.scheduler.allowed-failures``); when it still fails, its runs are run
        again one per task, so that only a run that kills its worker fails (with the
        scheduler's ``KilledWorker`` error).
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    if not (isinstance(task_seconds, (int, float)) and task_seconds > 0):
        raise ConfigError(f"task_seconds must be > 0, got {task_seconds!r}")
    if runs_per_task is not None and not (isinstance(runs_per_task, int) and runs_per_task >= 1):
        raise ConfigError(f"runs_per_task must be a positive integer, got {runs_per_task!r}")
    specs, ids, first, rows_by_id, skipped, todo = _plan(specs, out_dir, resume, retry_failed)
    metrics_dir = out_dir / METRICS_DIR
    out_abs = str(out_dir.resolve())

    from distributed import Client, as_completed

    stack = contextlib.ExitStack()
    n_tasks = 0
    with stack:
        if client is None:
            if scheduler:
                client = stack.enter_context(Client(scheduler, set_as_default=False))
                sched_label = scheduler
            else:
                cluster = stack.enter_context(local_cluster(workers, threads_per_worker))
                client = stack.enter_context(Client(cluster, set_as_default=False))
                sched_label = "local"
        else:
            sched_label = str(getattr(client, "scheduler", None) and client.scheduler.address or "client")
        n_workers = len(client.scheduler_info().get("workers", {}))
        warm_info = _register_warm_up(client) if warm and todo else []
        # a run's CPU time sizes the tasks: on a loaded machine its wall time is several times
        # longer and would make tasks of single runs, each paying the per-task cost
        walls = [r["cpu_time_s"] for r in rows_by_id.values()
                 if isinstance(r.get("cpu_time_s"), float) and math.isfinite(r["cpu_time_s"])]
        kinds = {specs[i].kind for i in todo}
        prior = [_RUN_WALL_S[k] for k in kinds if k in _RUN_WALL_S]
        # the last batch's figure only until a run of this batch has finished
        guess = [max(prior)] if not walls and len(prior) == len(kinds) and prior else []
        pending = collections.deque(todo)
        solo: collections.deque = collections.deque()   # runs of a group whose worker died: one per task
        in_flight: dict = {}
        ac = as_completed(loop=client.loop)

        checked = [time.monotonic()]

        def submit_more():
            nonlocal n_tasks, n_workers
            if time.monotonic() - checked[0] > 5.0:      # workers that joined (an adaptive cluster) get work
                checked[0] = time.monotonic()
                n_workers = max(n_workers, len(client.scheduler_info().get("workers", {})))
            live = max(1, n_workers)
            # the pending runs are planned again at every call, with the runs' cost as known now
            # (the first estimate may come from a run that read the drive or loaded kernels)
            plan: collections.deque = collections.deque()
            while (pending or solo) and len(in_flight) < 2 * live:
                if solo:
                    group = [solo.popleft()]
                else:
                    if not plan:
                        est = float(np.median(walls or guess)) if walls or guess else None
                        if est is None and not runs_per_task and len(in_flight) >= live:
                            break                        # one single run per worker until a run's cost is known
                        plan.extend(plan_groups(len(pending), live, est, task_seconds=task_seconds,
                                                runs_per_task=runs_per_task))
                    group = [pending.popleft() for _ in range(plan.popleft())]
                gids = [ids[i] for i in group]
                fut = client.submit(run_group, [specs[i].to_dict() for i in group], gids, out_abs, run_outputs,
                                    key=f"terranav-{part_name(gids)[5:-8]}-{len(gids)}", pure=False)
                in_flight[fut] = group
                ac.add(fut)
                n_tasks += 1

        n_ok = n_fail = 0
        with _progress(progress, len(todo), "runs") as bar:
            task = bar.add_task(f"runs on {n_workers} worker(s)", total=len(todo), status="") if bar else None
            submit_more()
            for fut in ac:
                group = in_flight.pop(fut)
                gids = [ids[i] for i in group]
                # result() rather than the status: a finished result can be lost with a dying
                # worker between as_completed and here; result() then waits for its recomputation
                try:
                    status = fut.result()
                    exc = None
                except BaseException as e:  # noqa: BLE001 - KilledWorker, CancelledError, ...
                    exc, status = e, _stored_part(metrics_dir, gids)
                fut.release()
                if status is None:
                    if len(group) > 1:
                        solo.extend(group)          # find the run that kills its worker
                        submit_more()
                        continue
                    row = _failed_row(specs[group[0]], gids[0], exc)
                    write_part(metrics_dir, [row])
                    status = [{k: row[k] for k in STATUS_KEYS}]
                for st in status:
                    rows_by_id[st["run_id"]] = st
                    if st["status"] == "ok":
                        n_ok += 1
                        if isinstance(st.get("cpu_time_s"), float) and math.isfinite(st["cpu_time_s"]):
                            walls.append(st["cpu_time_s"])
                    else:
                        n_fail += 1
                if bar:
                    bar.update(task, advance=len(status), status=f"ok {n_ok} failed {n_fail}")
                submit_more()
    _collect(out_dir, ids, todo, rows_by_id)
    for kind in {specs[i].kind for i in todo}:
        w = [rows_by_id[ids[i]]["cpu_time_s"] for i in todo if specs[i].kind == kind
             and rows_by_id[ids[i]].get("status") == "ok" and math.isfinite(rows_by_id[ids[i]]["cpu_time_s"])]
        if w:
            _RUN_WALL_S[kind] = float(np.median(w))
    return _finish(specs, ids, first, rows_by_id, out_dir, t_start, report=report, workers=n_workers,
                   scheduler=sched_label, warm=warm_info, skipped=skipped, report_options=report_options,
                   n_tasks=n_tasks)
