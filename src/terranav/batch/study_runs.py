"""One-call studies: a Monte Carlo study (:func:`run_montecarlo`) and a parameter sweep
(:func:`run_sweep`), each built from :mod:`terranav.batch.studies` (run specs, statistics,
ranking), run by :mod:`terranav.batch.runner` and summarized by
:mod:`terranav.batch.report`. In a module of their own so that those three import each
other in one direction only (studies <- report <- runner <- study_runs)."""

from __future__ import annotations

import math
from pathlib import Path

from ..analysis.evaluate import write_metrics_json
from ..core.exceptions import ConfigError
from .report import write_summary
from .runner import run_batch, run_sequential
from .spec import RunSpec
from .studies import _flat_metric, distribution_summary, grid_specs, montecarlo_specs, random_specs, rank, \
    write_best_config

__all__ = ["run_montecarlo", "run_sweep"]


def run_montecarlo(base: RunSpec, runs: int, out_dir, *, seed0: int = 0, vary: dict | None = None,
                   metrics=None, seed_param: str | None = None, **batch_kw):
    """Monte Carlo study: :func:`montecarlo_specs` run with :func:`~terranav.batch.run_batch`
    (``batch_kw``: scheduler, workers, client, progress ...); ``result.extra["distribution"]``
    is :func:`distribution_summary` and the summary report shows it first (and
    ``montecarlo.json`` holds it)."""
    specs = montecarlo_specs(base, runs, seed0=seed0, seed_param=seed_param, vary=vary)
    focus = list(metrics) if metrics else None
    opts = dict(batch_kw.pop("report_options", None) or {})
    opts.setdefault("title", f"Monte Carlo: {base.name or base.kind}, {runs} runs")
    opts.setdefault("focus_metrics", focus)
    in_process = batch_kw.pop("in_process", False)
    runner = run_sequential if in_process else run_batch
    want_report = batch_kw.pop("report", True)
    res = runner(specs, out_dir, report=False, report_options=opts, **batch_kw)
    dist = distribution_summary(res.rows, metrics)
    res.extra["distribution"] = dist
    res.extra["study"] = {"type": "montecarlo", "runs": runs, "seed0": seed0,
                          "vary": {k: str(v) for k, v in (vary or {}).items()}, "base": base.to_dict()}
    write_metrics_json(Path(out_dir) / "montecarlo.json", {"study": res.extra["study"], "distribution": dist,
                                                            "ok": res.n_ok, "failed": res.n_failed})
    if want_report:
        res.summary_path = write_summary(res, **opts)
    return res


def run_sweep(base: RunSpec, out_dir, *, metric: str, grid: dict | None = None, space: dict | None = None,
              samples: int = 0, seed: int = 0, minimize: bool = True, **batch_kw):
    """Parameter sweep: a grid (``grid``) or random search (``space`` with ``samples``),
    run with :func:`~terranav.batch.run_batch`, ranked by ``metric``; writes
    ``best_config.toml`` (:func:`write_best_config`) when a run succeeded.
    ``result.extra["ranking"]`` is the ranked list of ``(run_id, value)``."""
    if (grid is None) == (space is None):
        raise ConfigError("a sweep needs either a grid or a random-search space")
    specs = grid_specs(base, grid) if grid is not None else random_specs(base, space, samples, seed=seed)
    swept = list(grid or space)
    opts = dict(batch_kw.pop("report_options", None) or {})
    opts.setdefault("title", f"Sweep: {base.name or base.kind}, {len(specs)} runs, ranked by {metric}")
    opts.setdefault("focus_metrics", [metric])
    opts.setdefault("rank_metric", metric)
    opts.setdefault("minimize", minimize)
    opts.setdefault("param_columns", swept)
    in_process = batch_kw.pop("in_process", False)
    runner = run_sequential if in_process else run_batch
    res = runner(specs, out_dir, report_options=opts, **batch_kw)
    ranked = rank(res.rows, metric, minimize=minimize)
    res.extra["ranking"] = [(r["run_id"], _flat_metric(r, metric)) for r in ranked]
    res.extra["study"] = {"type": "sweep", "metric": metric, "minimize": minimize, "swept": swept}
    if ranked and ranked[0]["status"] == "ok" and math.isfinite(_flat_metric(ranked[0], metric)):
        res.extra["best"] = ranked[0]
        res.extra["best_config"] = write_best_config(Path(out_dir) / "best_config.toml", ranked[0], metric,
                                                     minimize=minimize)
    return res
