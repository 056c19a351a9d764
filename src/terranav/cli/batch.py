"""``terranav batch``, ``terranav montecarlo`` and ``terranav sweep``: many runs on
dask.distributed (:mod:`terranav.batch`; docs/batch.md).

Exit codes: 0 every run succeeded, 1 some run failed (the batch still finished; the
failures are listed), 2 bad input (one line on stderr).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ._common import fail
from ..core.exceptions import TerranavError

__all__ = ["register", "batch_command", "montecarlo_command", "sweep_command", "fleet_command"]

_OUT = typer.Option(..., "--out", help="output folder (metrics/: the Parquet dataset of every run's "
                                            "metrics; summary.html; runs/ with --run-outputs); on a cluster of "
                                            "several machines, on storage every worker shares")
_SCHED = typer.Option(None, "--scheduler", help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                                                "(default: a LocalCluster on this machine)")
_WORKERS = typer.Option(None, "--workers", min=1, help="LocalCluster worker processes (default: the cores)")
_SET = typer.Option(None, "--set", help="KEY=VALUE parameter for every run (repeatable); for run configurations "
                                        "a configuration key such as filter.gate_probability=0.999")
_INPROC = typer.Option(False, "--in-process", help="run one by one in this process, without Dask")
_FRESH = typer.Option(False, "--no-resume", help="run everything again even if a result is stored")
_KEEP = typer.Option(False, "--keep-failed", help="on resume, keep stored failures instead of retrying them")
_QUIET = typer.Option(False, "--quiet", "-q", help="no progress bar, print only the summary line")
_JSON = typer.Option(False, "--json", help="print a JSON summary")
_RUN_OUT = typer.Option(False, "--run-outputs", help="also write each run's own output folder OUT/runs/<run_id>/ "
                                                       "(solution at IMU rate, metrics.json), on the worker")
_PER_TASK = typer.Option(None, "--runs-per-task", min=1, help="runs grouped into one Dask task (default: about one "
                                                              "second of work per task, from the runs' wall time)")
_CODE = typer.Option(False, "--allow-code", help="allow run kinds 'package.module:function' in batch files: they "
                                                 "import and run that Python code (only for files you trust; "
                                                 "without this flag only the built-in kinds kitti and config run)")


def _check_out_folder(out):
    """:func:`terranav.io.publish.check_out_folder` (imported when needed: keeps start-up light)."""
    from ..io.publish import check_out_folder as check

    return check(out)


_fail = fail    # the shared one-line error exit (terranav.cli._common)


def _assignments(items) -> dict:
    from ..batch import parse_assignment

    return dict(parse_assignment(s) for s in (items or []))


def _specs(items, sets):
    from ..batch import expand_items

    specs = expand_items(items)
    upd = _assignments(sets)
    return [s.with_params(**upd) for s in specs] if upd else specs


def _one_spec(item, sets):
    specs = _specs([item], sets)
    if len(specs) != 1:
        raise TerranavError(f"{item}: names {len(specs)} runs; a study starts from exactly one")
    return specs[0]


def _batch_kw(scheduler, workers, in_process, no_resume, keep_failed, quiet, run_outputs=False,
              runs_per_task=None):
    kw = {"resume": not no_resume, "retry_failed": not keep_failed, "progress": not quiet,
          "run_outputs": run_outputs}
    if in_process:
        if scheduler or workers or runs_per_task:
            raise TerranavError("--in-process cannot be combined with --scheduler, --workers or --runs-per-task")
        kw["in_process"] = True
    else:
        if scheduler and workers:
            raise TerranavError("--workers starts a LocalCluster; with --scheduler the cluster's workers run")
        kw["scheduler"] = scheduler
        kw["workers"] = workers
        kw["runs_per_task"] = runs_per_task
    return kw


def _run_plain(specs, out, kw):
    from ..batch import run_batch, run_sequential

    if kw.pop("in_process", False):
        kw.pop("scheduler", None)
        kw.pop("workers", None)
        kw.pop("runs_per_task", None)
        return run_sequential(specs, out, **kw)
    return run_batch(specs, out, **kw)


def _report(res, as_json, quiet, extra=None):
    summary = {"runs": len(res.rows), "ok": res.n_ok, "failed": res.n_failed, "skipped": res.n_skipped,
               "duplicates": res.n_duplicates, "workers": res.workers, "scheduler": res.scheduler,
               "wall_time_s": res.wall_time_s, "table": str(res.table_path),
               "summary": str(res.summary_path) if res.summary_path else None,
               "failures": [{"run_id": r["run_id"], "name": r.get("name", ""), "error": r["error"]}
                            for r in res.failed]}
    summary.update(extra or {})
    if as_json:
        from ..analysis.evaluate import to_jsonable

        typer.echo(json.dumps(to_jsonable(summary), indent=2))
    else:
        typer.echo(f"{summary['runs']} runs: {res.n_ok} ok, {res.n_failed} failed, {res.n_skipped} taken from an "
                   f"earlier run; {res.wall_time_s:.1f} s on {res.workers or 'no'} worker(s) ({res.scheduler})")
        for f in summary["failures"]:
            typer.echo(f"  FAILED {f['run_id']} {f['name']}: {f['error']}")
        if not quiet:
            for line in (extra or {}).get("_lines", []):
                typer.echo(line)
        typer.echo(f"table: {summary['table']}")
        if summary["summary"]:
            typer.echo(f"summary: {summary['summary']}")
    if res.n_failed:
        raise typer.Exit(code=1)


def batch_command(
        items: list[str] = typer.Argument(..., help="KITTI drive folders/zips, batch files ([batch] table), run "
                                                    "configurations (TOML), or glob patterns of them"),
        out: Path = _OUT, scheduler: str = _SCHED, workers: int = _WORKERS, sets: list[str] = _SET,
        seeds: int = typer.Option(0, "--seeds", min=0, help="repeat every run with seeds SEED0..SEED0+N-1"),
        seed0: int = typer.Option(0, "--seed0", help="first seed of --seeds"),
        vary: list[str] = typer.Option(None, "--vary", help="with --seeds: KEY=DISTRIBUTION drawn per seed, e.g. "
                                                            "odometer_scale_error='normal(0, 0.005)'"),
        in_process: bool = _INPROC, no_resume: bool = _FRESH, keep_failed: bool = _KEEP, quiet: bool = _QUIET,
        as_json: bool = _JSON, allow_code: bool = _CODE, run_outputs: bool = _RUN_OUT,
        runs_per_task: int = _PER_TASK):
    """Run many configurations, logs or seeds in parallel on Dask; gather every run's metrics
    into the Parquet dataset OUT/metrics/ and OUT/summary.html (CDFs, per-run table, failed runs)."""
    from ..batch import montecarlo_specs
    from ..batch.spec import allow_code as code_allowed

    try:
        _check_out_folder(out)
        with code_allowed(allow_code):
            specs = _specs(items, sets)
        if vary and not seeds:
            raise TerranavError("--vary needs --seeds N")
        if seeds:
            dist = _assignments(vary)
            with code_allowed(allow_code):
                specs = [m for s in specs for m in montecarlo_specs(s, seeds, seed0=seed0, vary=dist)]
        kw = _batch_kw(scheduler, workers, in_process, no_resume, keep_failed, quiet or as_json, run_outputs,
                       runs_per_task)
        res = _run_plain(specs, out, kw)
    except TerranavError as exc:
        _fail(exc)
    _report(res, as_json, quiet)


def montecarlo_command(
        item: str = typer.Argument(..., help="one KITTI drive, batch file with one run, or run configuration"),
        out: Path = _OUT,
        runs: int = typer.Option(100, "--runs", min=1, help="number of Monte Carlo runs (seeds)"),
        seed0: int = typer.Option(0, "--seed0", help="first seed"),
        vary: list[str] = typer.Option(None, "--vary", help="KEY=DISTRIBUTION drawn per run: normal(mu, sigma), "
                                                            "uniform(a, b), loguniform(a, b), randint(a, b), "
                                                            "choice(...), outage(length=L, start=a:b, count=n)"),
        metric: list[str] = typer.Option(None, "--metric", help="metrics to summarise (default: outage and "
                                                                "accuracy metrics)"),
        scheduler: str = _SCHED, workers: int = _WORKERS, sets: list[str] = _SET, in_process: bool = _INPROC,
        no_resume: bool = _FRESH, keep_failed: bool = _KEEP, quiet: bool = _QUIET, as_json: bool = _JSON,
        allow_code: bool = _CODE, run_outputs: bool = _RUN_OUT, runs_per_task: int = _PER_TASK):
    """Monte Carlo error budget: one dataset with N seeds of simulated GNSS noise, outages and
    odometer errors; prints the median and 95th percentile of the outage metrics and writes
    OUT/montecarlo.json besides the batch outputs."""
    from ..batch import run_montecarlo
    from ..batch.spec import allow_code as code_allowed
    from ..batch.studies import MC_DEFAULT_METRICS

    try:
        _check_out_folder(out)
        with code_allowed(allow_code):
            base = _one_spec(item, sets)
        kw = _batch_kw(scheduler, workers, in_process, no_resume, keep_failed, quiet or as_json, run_outputs,
                       runs_per_task)
        res = run_montecarlo(base, runs, out, seed0=seed0, vary=_assignments(vary), metrics=metric or None, **kw)
    except TerranavError as exc:
        _fail(exc)
    dist = res.extra["distribution"]
    shown = list(metric) if metric else [m for m in MC_DEFAULT_METRICS if m in dist]
    lines = [f"{'metric':42s} {'runs':>5s} {'median':>10s} {'p95':>10s} {'max':>10s}"]
    for m in shown:
        d = dist.get(m)
        if d:
            lines.append(f"{m:42s} {d['n']:5d} {d['median']:10.4g} {d['p95']:10.4g} {d['max']:10.4g}")
    _report(res, as_json, quiet, {"distribution": {m: dist[m] for m in shown if m in dist}, "_lines": lines}
            if not as_json else {"distribution": {m: dist[m] for m in shown if m in dist}})


def sweep_command(
        item: str = typer.Argument(..., help="one KITTI drive, batch file with one run, or run configuration"),
        out: Path = _OUT,
        metric: str = typer.Option(..., "--metric", help="metric to rank by (flattened name, e.g. "
                                                         "outage_horizontal_error_max_rms_m)"),
        grid: list[str] = typer.Option(None, "--grid", help="KEY=V1,V2,... grid axis (repeatable), e.g. "
                                                            "filter.gate_probability=0.99,0.999,0.9999"),
        random: list[str] = typer.Option(None, "--random", help="KEY=DISTRIBUTION for a random search"),
        samples: int = typer.Option(20, "--samples", min=1, help="random-search samples"),
        seed: int = typer.Option(0, "--seed", help="random-search seed"),
        maximize: bool = typer.Option(False, "--maximize", help="higher metric is better"),
        scheduler: str = _SCHED, workers: int = _WORKERS, sets: list[str] = _SET, in_process: bool = _INPROC,
        no_resume: bool = _FRESH, keep_failed: bool = _KEEP, quiet: bool = _QUIET, as_json: bool = _JSON,
        allow_code: bool = _CODE, run_outputs: bool = _RUN_OUT, runs_per_task: int = _PER_TASK):
    """Parameter sweep (grid or random search) over tuning parameters -- noise densities
    (filter.noise.*), gating (filter.gate_probability), NHC noise (filter.nhc_sigma_*),
    covariance interval (filter.cov_every) -- ranked by METRIC; writes OUT/best_config.toml."""
    from ..batch import parse_assignment, run_sweep
    from ..batch.spec import allow_code as code_allowed

    try:
        _check_out_folder(out)
        if bool(grid) == bool(random):
            raise TerranavError("give --grid KEY=V1,V2,... or --random KEY=DISTRIBUTION (not both)")
        with code_allowed(allow_code):
            base = _one_spec(item, sets)
        kw = _batch_kw(scheduler, workers, in_process, no_resume, keep_failed, quiet or as_json, run_outputs,
                       runs_per_task)
        if grid:
            axes = {}
            for g in grid:
                key, value = parse_assignment(g if "=" in g else g + "=")
                if isinstance(value, str):
                    value = [parse_assignment("v=" + v.strip())[1] for v in value.split(",") if v.strip()]
                elif not isinstance(value, list):
                    value = [value]
                if not value:
                    raise TerranavError(f"--grid {g}: no values")
                axes[key] = value
            res = run_sweep(base, out, metric=metric, grid=axes, minimize=not maximize, **kw)
        else:
            res = run_sweep(base, out, metric=metric, space=_assignments(random), samples=samples, seed=seed,
                            minimize=not maximize, **kw)
    except TerranavError as exc:
        _fail(exc)
    ranking = res.extra.get("ranking", [])
    names = {r["run_id"]: r.get("name", "") for r in res.rows}
    lines = [f"ranked by {metric} ({'higher' if maximize else 'lower'} is better):"]
    lines += [f"  {i + 1:3d}. {v:.6g}  {rid} {names.get(rid, '')}" for i, (rid, v) in enumerate(ranking[:10])]
    best = res.extra.get("best_config")
    lines.append(f"best configuration: {best}" if best else "no successful run: no best configuration")
    _report(res, as_json, quiet, {"ranking": ranking, "best_config": str(best) if best else None, "_lines": lines}
            if not as_json else {"ranking": ranking, "best_config": str(best) if best else None})


def fleet_command(
        items: list[str] = typer.Argument(..., help="the drives: run configurations (TOML), KITTI drive folders/zips, "
                                                    "batch files, or glob patterns of them (one run each)"),
        out: Path = _OUT, scheduler: str = _SCHED, workers: int = _WORKERS, sets: list[str] = _SET,
        in_process: bool = _INPROC, no_resume: bool = _FRESH, keep_failed: bool = _KEEP, quiet: bool = _QUIET,
        as_json: bool = _JSON, allow_code: bool = _CODE, run_outputs: bool = _RUN_OUT,
        runs_per_task: int = _PER_TASK):
    """Fleet study: every drive through the full pipeline, in parallel on Dask; writes one
    row per drive (accuracy, outage errors, consistency verdict, input faults repaired,
    filter events) to OUT/fleet.parquet, the fleet's distributions to OUT/fleet.json, and
    both tables to OUT/fleet.md and OUT/fleet.html, besides the batch outputs."""
    from ..batch.fleet import FLEET_STATISTICS, run_fleet
    from ..batch.spec import allow_code as code_allowed

    try:
        _check_out_folder(out)
        with code_allowed(allow_code):
            specs = _specs(items, sets)
        kw = _batch_kw(scheduler, workers, in_process, no_resume, keep_failed, quiet or as_json, run_outputs,
                       runs_per_task)
        res = run_fleet(specs, out, **kw)
    except TerranavError as exc:
        _fail(exc)
    fleet = res.extra["fleet"]
    files = {k: str(v) for k, v in res.extra["fleet_files"].items()}
    lines = [f"{'drive':28s} {'RMSE [m]':>9s} {'smoothed':>9s} {'outage max':>10s} {'consistency':>13s} "
             f"{'repaired':>8s} {'events':>6s}"]
    fmt = lambda v, d=3: "-" if not (isinstance(v, (int, float)) and v == v) else f"{v:.{d}f}"  # noqa: E731
    for d in res.extra["drives"]:
        lines.append(f"{d['drive'][:28]:28s} {fmt(d['horizontal_rmse_m']):>9s} "
                     f"{fmt(d['smoothed_horizontal_rmse_m']):>9s} {fmt(d['outage_horizontal_error_max_m']):>10s} "
                     f"{d['consistency']:>13s} {fmt(d['faults_repaired'], 0):>8s} {fmt(d['filter_events'], 0):>6s}")
    st = fleet["statistics"]
    for key in FLEET_STATISTICS[:6]:
        s = st[key]
        if s["n"]:
            lines.append(f"{key}: median {s['median']:.4g}, p95 {s['p95']:.4g}, max {s['max']:.4g} "
                         f"({s['worst_drive']}) over {s['n']} drives")
    lines.append("consistency: " + (", ".join(f"{k} {v}" for k, v in fleet["consistency"].items()) or "-"))
    lines.append(f"fleet table: {files['markdown']}, {files['html']}, {files['parquet']}")
    extra = {"fleet": fleet, "fleet_files": files}
    if not as_json:
        extra["_lines"] = lines
    _report(res, as_json, quiet, extra)


def register(app: typer.Typer) -> None:
    """Mount ``batch``, ``montecarlo``, ``sweep`` and ``fleet`` on the terranav CLI."""
    app.command("batch")(batch_command)
    app.command("montecarlo")(montecarlo_command)
    app.command("sweep")(sweep_command)
    app.command("fleet")(fleet_command)
