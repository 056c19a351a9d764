"""Running many :class:`~terranav.batch.spec.RunSpec` on dask.distributed.

:func:`run_batch` submits every run that has no finished result yet to a Dask cluster
(a :class:`distributed.LocalCluster` of worker *processes* by default, or the scheduler at
``scheduler=``), shows a progress bar (rich), stores each result as it arrives
(``results/<run_id>.json``, atomic) and finally writes ``runs.parquet`` (one row per run,
atomic) and the summary report. :func:`run_sequential` runs the same specs in this
process (the reference for the Dask results and the in-process baseline of the benchmark).

Output folder layout::

    OUT/results/<run_id>.json   one result row per run (the restart cache)
    OUT/runs/<run_id>/           each run's own output (metrics.json, solution.csv, ...)
    OUT/runs.parquet             the table of every run of this batch
    OUT/summary.html, OUT/cdf_*.png
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.evaluate import atomic_write, to_jsonable
from ..core.exceptions import ConfigError
from .report import write_summary
from .spec import RunSpec, flatten  # noqa: F401  (flatten: also terranav.batch.runner.flatten)
from .spec import run_id as compute_run_id
from .tasks import execute, numba_cache_dir, warm_up

__all__ = ["BatchResult", "run_batch", "run_sequential", "load_results", "flatten", "rows_to_table",
           "write_runs_parquet", "read_runs_parquet", "local_cluster"]

RESULTS_DIR = "results"
RUNS_DIR = "runs"
TABLE_NAME = "runs.parquet"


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
        ``runs.parquet``.
    summary_path : Path or None
        ``summary.html``.
    wall_time_s : float
        Wall time of the whole batch (cluster start included).
    n_ok, n_failed, n_skipped, n_duplicates : int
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
# result store
# --------------------------------------------------------------------------------------
def _result_path(out_dir: Path, rid: str) -> Path:
    return out_dir / RESULTS_DIR / f"{rid}.json"


def _store(out_dir: Path, row: dict) -> None:
    atomic_write(_result_path(out_dir, row["run_id"]),
                 json.dumps(to_jsonable(row), allow_nan=False, sort_keys=True) + "\n")


def load_results(out_dir) -> dict:
    """All stored result rows of a batch folder, by run id (unreadable files are ignored
    and reported by :func:`run_batch` as runs to redo)."""
    d = Path(out_dir) / RESULTS_DIR
    out = {}
    if not d.is_dir():
        return out
    for p in sorted(d.glob("*.json")):
        try:
            row = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(row, dict) and row.get("run_id") == p.stem:
            out[p.stem] = row
    return out


# --------------------------------------------------------------------------------------
# table
# --------------------------------------------------------------------------------------
_FIXED = ("run_id", "name", "kind", "status", "error", "wall_time_s", "cpu_time_s", "worker", "started_unix_s",
          "skipped")


def rows_to_table(rows):
    """Result rows -> a :class:`pyarrow.Table`: the fixed columns (``run_id``, ``name``,
    ``kind``, ``status``, ``error``, ``wall_time_s``, ``cpu_time_s``, ``worker``, ``started_unix_s``,
    ``skipped``), then ``param.<name>`` and ``metric.<name>`` (flattened). A column whose
    values are all numbers (or missing) is float64 (int64 if all integers), all booleans
    is bool, anything else string (lists and tables as JSON)."""
    import pyarrow as pa

    flat = []
    for r in rows:
        f = {k: r.get(k) for k in _FIXED}
        f.update({f"param.{k}": v for k, v in flatten(r.get("params", {})).items()})
        f.update({f"metric.{k}": v for k, v in flatten(r.get("metrics", {})).items()})
        flat.append(f)
    cols = list(_FIXED)
    seen = set(cols)
    for f in flat:
        for k in f:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    arrays = {}
    for c in cols:
        vals = [f.get(c) for f in flat]
        present = [v for v in vals if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            arrays[c] = pa.array(vals, type=pa.bool_())
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present) \
                and all(abs(v) < 2**63 for v in present):
            arrays[c] = pa.array(vals, type=pa.int64())
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            arrays[c] = pa.array([float("nan") if v is None else float(v) for v in vals], type=pa.float64())
        else:
            arrays[c] = pa.array([None if v is None else (v if isinstance(v, str) else json.dumps(v, sort_keys=True))
                                  for v in vals], type=pa.string())
    return pa.table(arrays)


def write_runs_parquet(path, rows) -> Path:
    """Write the table of ``rows`` (:func:`rows_to_table`) to ``path`` atomically."""
    import pyarrow.parquet as pq

    from ..io._common import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = rows_to_table(rows)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def read_runs_parquet(path):
    """The ``runs.parquet`` table as a :class:`pyarrow.Table`."""
    import pyarrow.parquet as pq

    return pq.read_table(path)


# --------------------------------------------------------------------------------------
# execution
# --------------------------------------------------------------------------------------
def _prepare(specs, out_dir: Path):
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

    with warnings.catch_warnings():
        # without a dashboard the scheduler still serves /health and /metrics; when the default
        # port 8787 is taken (another cluster on this machine) it picks a free port and warns
        warnings.filterwarnings("ignore", message="Port 8787 is already in use")
        return LocalCluster(n_workers=n, threads_per_worker=threads_per_worker, env=env or None, **kwargs)


def _finish(specs, ids, first, rows_by_id, out_dir, t_start, *, report, workers, scheduler, warm, skipped,
            report_options):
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
                      n_skipped=len(skipped), n_duplicates=len(specs) - len(rows))
    res.table_path = write_runs_parquet(out_dir / TABLE_NAME, rows)
    res.wall_time_s = time.perf_counter() - t_start
    if report:

        res.summary_path = write_summary(res, **(report_options or {}))
    return res


def run_sequential(specs, out_dir, *, resume: bool = True, retry_failed: bool = True, report: bool = True,
                   progress: bool = False, report_options: dict | None = None) -> BatchResult:
    """Run the specs one after the other in this process (same storage and table as
    :func:`run_batch`)."""
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    specs, ids, first, rows_by_id, skipped, todo = _plan(specs, out_dir, resume, retry_failed)
    with _progress(progress, len(todo), "runs") as bar:
        task = bar.add_task("runs (in process)", total=len(todo), status="") if bar else None
        for i in todo:
            rid = ids[i]
            row = execute(specs[i].to_dict(), rid, str(out_dir / RUNS_DIR / rid))
            _store(out_dir, row)
            rows_by_id[rid] = row
            if bar:
                bar.advance(task)
    return _finish(specs, ids, first, rows_by_id, out_dir, t_start, report=report, workers=0,
                   scheduler="in-process", warm=[], skipped=skipped, report_options=report_options)


def _cached(out_dir: Path, resume: bool, retry_failed: bool) -> dict:
    if not resume:
        return {}
    done = load_results(out_dir)
    if retry_failed:
        done = {k: v for k, v in done.items() if v.get("status") == "ok"}
    return done



def _plan(specs, out_dir: Path, resume: bool, retry_failed: bool):
    """Runs to do: unique specs (first occurrence of each run id) not finished before.

    Returns (specs, ids, first index of each id, rows of the finished runs re-used, their
    ids, indices of the runs to do).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    specs, ids, first = _prepare(specs, out_dir)
    done = _cached(out_dir, resume, retry_failed)
    rows_by_id, skipped, todo = {}, set(), []
    for i, rid in enumerate(ids):
        if first[rid] != i:
            continue
        if rid in done:
            rows_by_id[rid] = done[rid]
            skipped.add(rid)
        else:
            todo.append(i)
    return specs, ids, first, rows_by_id, skipped, todo

def run_batch(specs, out_dir, *, scheduler: str | None = None, workers: int | None = None, client=None,
              threads_per_worker: int = 1, resume: bool = True, retry_failed: bool = True, report: bool = True,
              progress: bool = True, warm: bool = True, report_options: dict | None = None) -> BatchResult:
    """Run many specs in parallel on dask.distributed.

    Parameters
    ----------
    specs : sequence of RunSpec (or their dicts)
    out_dir : path
        Batch folder (module docstring). Created if missing.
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
        Run :func:`~terranav.batch.tasks.warm_up` on every worker before the runs.

    Returns
    -------
    BatchResult
        A failing run is in ``rows`` with ``status="failed"`` and its error; it never stops
        the batch. A worker that dies while running a run (after Dask's retries) is a failed
        run with the scheduler's error.
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    specs, ids, first, rows_by_id, skipped, todo = _plan(specs, out_dir, resume, retry_failed)

    from distributed import Client, as_completed

    stack = contextlib.ExitStack()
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
        warm_info = []
        if warm and todo:
            warm_info = list(client.run(warm_up, numba_cache_dir()).values())
        futures = {}
        for i in todo:
            rid = ids[i]
            fut = client.submit(execute, specs[i].to_dict(), rid, str(out_dir.resolve() / RUNS_DIR / rid),
                                key=f"terranav-run-{rid}", pure=False)
            futures[fut] = i
        n_ok = n_fail = 0
        with _progress(progress, len(todo), "runs") as bar:
            task = bar.add_task(f"runs on {n_workers} worker(s)", total=len(todo), status="") if bar else None
            for fut in as_completed(list(futures), loop=client.loop):
                i = futures.pop(fut)
                rid = ids[i]
                # result() rather than the status: a finished result can be lost with a dying
                # worker between as_completed and here; result() then waits for its recomputation
                try:
                    row = fut.result()
                    exc = None
                except BaseException as e:  # noqa: BLE001 - KilledWorker, CancelledError, ...: a failed run
                    exc = e
                if exc is not None:
                    row = {"run_id": rid, "name": specs[i].name, "kind": specs[i].kind, "params": specs[i].params,
                           "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                           "traceback": "", "worker": "", "started_unix_s": float("nan"),
                           "wall_time_s": float("nan"), "cpu_time_s": float("nan"), "metrics": {}}
                fut.release()
                _store(out_dir, row)
                rows_by_id[rid] = row
                if row["status"] == "ok":
                    n_ok += 1
                else:
                    n_fail += 1
                if bar:
                    bar.update(task, advance=1, status=f"ok {n_ok} failed {n_fail}")
    return _finish(specs, ids, first, rows_by_id, out_dir, t_start, report=report, workers=n_workers,
                   scheduler=sched_label, warm=warm_info, skipped=skipped, report_options=report_options)
