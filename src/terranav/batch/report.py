"""The batch summary: ``summary.html`` with the error distributions over runs (empirical
CDF figures, PNG), Monte Carlo statistics, a sweep ranking, the per-run table and the
failed runs with their errors.

The CDF of a metric is over runs: the share of successful runs whose value is at most x
(a step function through the sorted values), with the median and the 95th percentile
(numpy's linear interpolation) marked.
"""

from __future__ import annotations

import html
import math
import re
import time
from pathlib import Path

import numpy as np

from ..analysis.evaluate import atomic_write
from .spec import flatten
from .studies import MC_DEFAULT_METRICS, distribution_summary, rank

__all__ = ["write_summary", "plot_metric_cdf", "varied_params"]

_DEFAULT_FOCUS = MC_DEFAULT_METRICS + ("smoothed.horizontal_rmse_m",)


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_")[:80] or "metric"


def plot_metric_cdf(values, name: str, path=None, title: str | None = None):
    """Empirical CDF (over runs) of one metric; saved as PNG at ``path`` (atomic)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..analysis.plot import save_figure

    x = np.sort(np.asarray(values, float))
    x = x[np.isfinite(x)]
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    if len(x):
        p = np.arange(1, len(x) + 1) / len(x) * 100.0
        ax.step(np.r_[x[0], x], np.r_[0.0, p], where="post", color="C0", lw=1.5)
        ax.plot(x, p, "o", color="C0", ms=3)
        med, p95 = np.median(x), np.percentile(x, 95.0)
        ax.axvline(med, color="C1", ls="--", lw=1, label=f"median {med:.4g}")
        ax.axvline(p95, color="C3", ls=":", lw=1.2, label=f"95th percentile {p95:.4g}")
        ax.legend(fontsize=8, loc="lower right")
    ax.set_xlabel(name)
    ax.set_ylabel("share of runs [%]")
    ax.set_ylim(0, 101)
    ax.grid(True, alpha=0.3)
    ax.set_title(title or f"{name}: CDF over {len(x)} runs")
    if path is not None:
        save_figure(fig, path)
    return fig


def varied_params(rows) -> list[str]:
    """Flattened parameter names whose value differs between runs."""
    vals = {}
    for r in rows:
        for k, v in flatten(r.get("params", {})).items():
            vals.setdefault(k, set()).add(repr(v))
    keys = {k for r in rows for k in flatten(r.get("params", {}))}
    return sorted(k for k in keys if len(vals.get(k, ())) > 1 or
                  any(k not in flatten(r.get("params", {})) for r in rows))


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else str(v)
        return f"{v:.4g}"
    if isinstance(v, (list, dict)):
        s = repr(v)
        return s if len(s) < 60 else s[:57] + "..."
    return str(v)


def _table(header, rows, cls="") -> str:
    out = [f'<table class="{cls}"><tr>' + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{c if isinstance(c, _Raw) else html.escape(_fmt(c))}</td>" for c in r)
                   + "</tr>")
    out.append("</table>")
    return "\n".join(out)


class _Raw(str):
    """Already-escaped HTML cell."""


_CSS = """body{font-family:system-ui,sans-serif;margin:2em;max-width:1300px;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em;font-size:13px}td,th{border:1px solid #ccc;padding:3px 7px;
text-align:right}th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}.fail{color:#b00020}
pre{background:#f7f7f7;padding:0.6em;overflow:auto;font-size:12px}img{max-width:48%;margin:0.3em}
.note{color:#555;font-size:13px}"""


def write_summary(res, *, title: str | None = None, focus_metrics=None, rank_metric: str | None = None,
                  minimize: bool = True, param_columns=None, max_cdf: int = 8) -> Path:
    """Write ``summary.html`` and ``cdf_<metric>.png`` into ``res.out_dir`` (atomically).

    Parameters
    ----------
    res : BatchResult
    title : str, optional
    focus_metrics : names, optional
        Metrics shown in the per-run table and as CDFs (default: the outage and accuracy
        metrics in :data:`~terranav.batch.studies.MC_DEFAULT_METRICS` the runs have).
    rank_metric, minimize : optional
        Add the sweep ranking by this metric.
    param_columns : names, optional
        Parameters shown per run (default: those that vary between runs).
    """
    out = Path(res.out_dir)
    rows = res.rows
    ok = [r for r in rows if r["status"] == "ok"]
    dist = res.extra.get("distribution") or distribution_summary(rows)
    if focus_metrics:
        focus = [m for m in focus_metrics if m in dist]
    else:
        focus = [m for m in _DEFAULT_FOCUS if m in dist and dist[m]["n"] > 0]
        if not focus:
            focus = [m for m, d in dist.items() if d["n"] > 0][:max_cdf]
    pcols = list(param_columns) if param_columns else varied_params(rows)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title or 'terranav batch')}"
             f"</title><style>{_CSS}</style></head><body>",
             f"<h1>{html.escape(title or 'terranav batch')}</h1>"]
    computed = [r for r in rows if not r.get("skipped")]
    wall = [r["wall_time_s"] for r in computed if isinstance(r.get("wall_time_s"), (int, float))
            and math.isfinite(r["wall_time_s"])]
    parts.append(_table(["runs", "ok", "failed", "taken from an earlier run", "duplicates dropped", "workers",
                         "scheduler", "batch wall time [s]", "mean run wall time [s]", "written"],
                        [[len(rows), res.n_ok, res.n_failed, res.n_skipped, res.n_duplicates, res.workers,
                          res.scheduler, res.wall_time_s, float(np.mean(wall)) if wall else float("nan"),
                          time.strftime("%Y-%m-%d %H:%M:%S")]]))
    study = res.extra.get("study")
    if study:
        parts.append(f"<p class='note'>Study: {html.escape(str(study.get('type')))}; "
                     + html.escape(", ".join(f"{k} = {v}" for k, v in study.items() if k not in ("type", "base")))
                     + "</p>")
    # distributions
    if focus:
        parts.append("<h2>Error distributions over runs</h2>")
        parts.append("<p class='note'>Over the successful runs; p95 = 95th percentile (linear interpolation). "
                     "Metric definitions: METRICS.md.</p>")
        parts.append(_table(["metric", "runs", "median", "p95", "mean", "std", "min", "max"],
                            [[m, dist[m]["n"], dist[m]["median"], dist[m]["p95"], dist[m]["mean"], dist[m]["std"],
                              dist[m]["min"], dist[m]["max"]] for m in focus]))
        imgs = []
        for m in focus[:max_cdf]:
            png = out / f"cdf_{_slug(m)}.png"
            plot_metric_cdf(res.metric(m), m, png)
            imgs.append(f"<img src='{html.escape(png.name)}' alt='CDF of {html.escape(m)}'>")
        parts.append("<div>" + "".join(imgs) + "</div>")
    # ranking
    if rank_metric:
        ranked = rank(rows, rank_metric, minimize=minimize)
        parts.append(f"<h2>Ranking by {html.escape(rank_metric)} ({'lower' if minimize else 'higher'} is better)</h2>")
        rr = []
        for i, r in enumerate(ranked[:25]):
            fp = flatten(r.get("params", {}))
            rr.append([i + 1, r["run_id"], r.get("name", "")] + [fp.get(c) for c in pcols]
                      + [flatten(r.get("metrics", {})).get(rank_metric), r["status"]])
        parts.append(_table(["rank", "run id", "name"] + pcols + [rank_metric, "status"], rr))
        if (out / "best_config.toml").exists() or (ranked and ranked[0]["status"] == "ok"):
            parts.append("<p>Best configuration: <a href='best_config.toml'>best_config.toml</a></p>")
    # per run
    parts.append("<h2>Runs</h2>")
    table_rows = []
    for r in rows:
        fp = flatten(r.get("params", {}))
        fm = flatten(r.get("metrics", {}))
        status = r["status"] + (" (earlier)" if r.get("skipped") else "")
        table_rows.append([r["run_id"], r.get("name", ""), status, r.get("wall_time_s")]
                          + [fp.get(c) for c in pcols] + [fm.get(m) for m in focus])
    parts.append(_table(["run id", "name", "status", "wall [s]"] + pcols + focus, table_rows))
    # failures
    failed = [r for r in rows if r["status"] != "ok"]
    parts.append(f"<h2>Failed runs ({len(failed)})</h2>")
    if failed:
        for r in failed:
            parts.append(f"<h3 class='fail'>{html.escape(r['run_id'])} {html.escape(r.get('name', ''))}</h3>"
                         f"<p class='fail'>{html.escape(r.get('error', ''))}</p>"
                         f"<p class='note'>parameters: {html.escape(repr(r.get('params')))}</p>")
            if r.get("traceback"):
                parts.append(f"<details><summary>traceback</summary><pre>{html.escape(r['traceback'])}</pre>"
                             "</details>")
    else:
        parts.append("<p>None.</p>")
    parts.append(f"<p class='note'>Table of every run: <code>{html.escape(out.name)}/metrics/</code> (a Parquet dataset: <code>pandas.read_parquet</code> reads the folder); "
                 f"{len(ok)} successful runs.</p></body></html>")
    return atomic_write(out / "summary.html", "\n".join(parts))
