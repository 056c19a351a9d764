"""Fleet study: many drives, each one run of the full pipeline, summarized per drive and
over the fleet (issue 20, point 4; docs/batch.md "Fleet study").

:func:`run_fleet` runs the specs (one per drive: a ``config`` run of a run configuration
through :func:`terranav.pipeline.run_config`, or a ``kitti`` run of a KITTI drive folder
through :func:`terranav.experiments.kitti.run_kitti`, which is the same pipeline) with
:func:`~terranav.batch.runner.run_batch` (or in this process), then reads every drive's
metrics row back from the batch's dataset and writes

* ``OUT/fleet.parquet``: one row per drive (:func:`drive_summary`: accuracy, outages,
  consistency verdict, input faults repaired, filter events, time);
* ``OUT/fleet.json``: the fleet's distributions (:func:`fleet_summary`);
* ``OUT/fleet.md`` and ``OUT/fleet.html``: the same two tables for people.

Accuracy figures are those of ``../shared/METRICS.md`` as every run computes them
(:mod:`terranav.analysis.evaluate`); the fleet adds only order statistics over drives.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from ..io.metrics_json import atomic_write, write_metrics_json
from .runner import run_batch, run_sequential

__all__ = ["FLEET_COLUMNS", "FLEET_STATISTICS", "drive_summary", "fleet_summary", "write_fleet_tables", "run_fleet"]

#: the per-drive columns: (key, header, digits) in the order of the tables
FLEET_COLUMNS = (
    ("drive", "drive", None),
    ("status", "status", None),
    ("mode", "mode", None),
    ("duration_s", "duration [s]", 1),
    ("distance_m", "distance [m]", 0),
    ("horizontal_rmse_m", "horizontal RMSE [m]", 3),
    ("smoothed_horizontal_rmse_m", "smoothed RMSE [m]", 3),
    ("horizontal_max_m", "horizontal max [m]", 3),
    ("cep95_m", "CEP95 [m]", 3),
    ("yaw_rmse_deg", "yaw RMSE [deg]", 3),
    ("gnss_horizontal_rmse_m", "GNSS RMSE [m]", 3),
    ("outages", "outages", 0),
    ("outage_horizontal_error_max_m", "worst outage max [m]", 3),
    ("outage_percent_max", "worst outage [% of distance]", 2),
    ("consistency", "consistency", None),
    ("faults_repaired", "input faults repaired", 0),
    ("filter_events", "filter events", 0),
    ("untrusted_fraction", "untrusted epochs [%]", 2),
    ("wall_time_s", "wall [s]", 2),
    ("cpu_time_s", "CPU [s]", 2),
)

#: the per-drive columns whose distribution over the fleet is summarized
FLEET_STATISTICS = ("horizontal_rmse_m", "smoothed_horizontal_rmse_m", "cep95_m", "yaw_rmse_deg",
                    "outage_horizontal_error_max_m", "outage_percent_max", "faults_repaired", "filter_events",
                    "wall_time_s", "cpu_time_s")

#: filter supervision counters (metrics ``filter_health``) counted as filter events
_FILTER_EVENTS = ("reinit_gnss", "gnss_jump", "reinit_refused", "cov_inflated", "imu_gap", "state_restored")


def _num(v) -> float:
    if v is None or isinstance(v, bool):
        return float("nan")
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def _input_of(row: dict) -> str:
    p = row.get("params") or {}
    return str(p.get("config") or p.get("drive_dir") or "")


def drive_summary(row: dict) -> dict:
    """One drive's line of the fleet table from its batch result row.

    Parameters
    ----------
    row : dict
        A result row (:func:`terranav.batch.tasks.execute`; the metrics of a ``config`` or
        ``kitti`` run are the run's ``metrics.json`` content).

    Returns
    -------
    dict
        ``drive`` (the run's name), ``run_id``, ``input`` (configuration or drive folder),
        ``status``, ``error``, ``mode``, ``duration_s`` and ``distance_m`` (the compared
        span, METRICS.md), ``horizontal_rmse_m``, ``smoothed_horizontal_rmse_m``,
        ``horizontal_max_m``, ``cep95_m``, ``yaw_rmse_deg``, ``gnss_horizontal_rmse_m``,
        ``outages`` (GNSS outages scored), ``outage_horizontal_error_max_m`` (the largest
        per-outage maximum), ``outage_percent_max`` (the largest maximum over distance),
        ``consistency`` (the verdict of :func:`terranav.analysis.consistency.assess`),
        ``consistency_reading`` (its most severe reading, ``""`` when none),
        ``faults_repaired`` (readers' repairs, drops and flags, ``input_repairs``),
        ``repairs`` (them by stream and kind, as text), ``filter_events`` (GNSS
        re-initializations, jumps, refused re-initializations, covariance inflations, IMU
        gaps, state restores), ``untrusted_fraction`` [%], ``wall_time_s``, ``cpu_time_s``.
        Missing figures are NaN (a run without reference has no accuracy figures).
    """
    m = row.get("metrics") or {}
    out = {"drive": row.get("name") or row.get("run_id", ""), "run_id": row.get("run_id", ""),
           "input": _input_of(row), "status": row.get("status", ""), "error": row.get("error", "") or "",
           "mode": str(m.get("mode") or (row.get("params") or {}).get("mode") or "")}
    for k in ("duration_s", "distance_m", "horizontal_rmse_m", "horizontal_max_m", "cep95_m", "yaw_rmse_deg",
              "gnss_horizontal_rmse_m", "outage_percent_max"):
        out[k] = _num(m.get(k))
    sm = m.get("smoothed")
    out["smoothed_horizontal_rmse_m"] = _num(sm.get("horizontal_rmse_m")) if isinstance(sm, dict) else float("nan")
    outs = [o for o in (m.get("outages") or []) if isinstance(o, dict)]
    maxima = [_num(o.get("horizontal_error_max_m")) for o in outs]
    maxima = [x for x in maxima if math.isfinite(x)]
    out["outages"] = len(outs)
    out["outage_horizontal_error_max_m"] = max(maxima) if maxima else float("nan")
    cons = m.get("consistency")
    out["consistency"] = str(cons.get("verdict", "unknown")) if isinstance(cons, dict) else \
        ("-" if row.get("status") != "ok" else "unknown")
    readings = cons.get("readings") if isinstance(cons, dict) else None
    out["consistency_reading"] = str(readings[0]) if readings else ""
    reps = m.get("input_repairs") or {}
    parts, total = [], 0
    for stream, counts in sorted(reps.items()):
        if isinstance(counts, dict):
            n = sum(int(v) for v in counts.values() if isinstance(v, (int, float)))
            total += n
            parts.append(f"{stream}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    out["faults_repaired"] = total if row.get("status") == "ok" else float("nan")
    out["repairs"] = "; ".join(parts)
    fh = m.get("filter_health") if isinstance(m.get("filter_health"), dict) else {}
    out["filter_events"] = (sum(int(fh.get(k, 0) or 0) for k in _FILTER_EVENTS) if fh
                            else (0 if row.get("status") == "ok" and m else float("nan")))
    out["untrusted_fraction"] = 100.0 * _num(fh.get("untrusted_fraction")) if fh else float("nan")
    out["wall_time_s"] = _num(row.get("wall_time_s"))
    out["cpu_time_s"] = _num(row.get("cpu_time_s"))
    return out


def fleet_summary(drives: list) -> dict:
    """Distributions over the fleet's successful drives.

    Returns
    -------
    dict
        ``drives``, ``ok``, ``failed`` (counts), ``failures`` (``[drive, error]``),
        ``statistics``: per column of :data:`FLEET_STATISTICS`, ``n`` (drives with the
        figure), ``median``, ``p95`` (numpy's linear interpolation), ``max`` and
        ``worst_drive``; ``consistency``: drives per verdict; ``faults_repaired`` and
        ``filter_events``: the fleet's totals.
    """
    ok = [d for d in drives if d["status"] == "ok"]
    stats = {}
    for key in FLEET_STATISTICS:
        vals = np.array([_num(d.get(key)) for d in ok], float)
        fin = np.isfinite(vals)
        if not fin.any():
            stats[key] = {"n": 0, "median": float("nan"), "p95": float("nan"), "max": float("nan"),
                          "worst_drive": ""}
            continue
        v = vals[fin]
        worst = [d for d, f in zip(ok, fin) if f][int(np.argmax(v))]["drive"]
        stats[key] = {"n": int(fin.sum()), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
                      "max": float(v.max()), "worst_drive": worst}
    verdicts: dict = {}
    for d in ok:
        verdicts[d["consistency"]] = verdicts.get(d["consistency"], 0) + 1
    return {"drives": len(drives), "ok": len(ok), "failed": len(drives) - len(ok),
            "failures": [[d["drive"], d["error"]] for d in drives if d["status"] != "ok"],
            "statistics": stats, "consistency": dict(sorted(verdicts.items())),
            "faults_repaired": int(sum(d["faults_repaired"] for d in ok if math.isfinite(_num(d["faults_repaired"])))),
            "filter_events": int(sum(d["filter_events"] for d in ok if math.isfinite(_num(d["filter_events"]))))}


def _fmt(v, digits) -> str:
    if isinstance(v, str):
        return v
    x = _num(v)
    if not math.isfinite(x):
        return "-"
    return f"{x:.{digits}f}" if digits is not None else f"{x:g}"


def _tables(drives: list, summary: dict) -> tuple:
    """(per-drive header, per-drive rows, statistics header, statistics rows) as text cells."""
    head = [h for _, h, _ in FLEET_COLUMNS]
    body = [[_fmt(d.get(k), dig) for k, _, dig in FLEET_COLUMNS] for d in drives]
    digits = {k: dig for k, _, dig in FLEET_COLUMNS}
    headers = {k: h for k, h, _ in FLEET_COLUMNS}
    shead = ["figure", "drives", "median", "p95", "max", "worst drive"]
    sbody = []
    for key in FLEET_STATISTICS:
        s = summary["statistics"][key]
        dig = digits.get(key, 3)
        sbody.append([headers.get(key, key), str(s["n"]), _fmt(s["median"], dig), _fmt(s["p95"], dig),
                      _fmt(s["max"], dig), s["worst_drive"] or "-"])
    return head, body, shead, sbody


def _markdown(head, body) -> str:
    esc = lambda c: str(c).replace("|", "\\|")  # noqa: E731
    lines = ["| " + " | ".join(esc(c) for c in head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in body]
    return "\n".join(lines)


def _html_table(head, body) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in body)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{rows}</tbody></table>"


def _verdict_line(summary: dict) -> str:
    c = summary["consistency"]
    return (f"{summary['drives']} drives: {summary['ok']} ok, {summary['failed']} failed; consistency: "
            + (", ".join(f"{k} {v}" for k, v in c.items()) or "-")
            + f"; input faults repaired {summary['faults_repaired']}, filter events {summary['filter_events']}")


def write_fleet_tables(out_dir, drives: list, summary: dict, *, title: str = "Fleet study") -> dict:
    """Write ``fleet.parquet`` (one row per drive), ``fleet.json`` (the summary),
    ``fleet.md`` and ``fleet.html`` into ``out_dir`` (each atomically); returns their paths
    by kind (``parquet``, ``json``, ``markdown``, ``html``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..io._common import atomic_path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = list(drives[0]) if drives else [k for k, _, _ in FLEET_COLUMNS]
    table = pa.table({k: pa.array([d.get(k) for d in drives],
                                  type=pa.string() if k in ("drive", "run_id", "input", "status", "error", "mode",
                                                            "consistency", "consistency_reading", "repairs")
                                  else pa.float64())
                      for k in cols})
    paths = {"parquet": out / "fleet.parquet"}
    with atomic_path(paths["parquet"]) as tmp:
        pq.write_table(table, tmp)
    paths["json"] = write_metrics_json(out / "fleet.json", {"summary": summary, "drives": drives})
    head, body, shead, sbody = _tables(drives, summary)
    line = _verdict_line(summary)
    fails = "".join(f"\n- {d}: {e}" for d, e in summary["failures"])
    reads = [(d["drive"], d["consistency"], d.get("consistency_reading", "")) for d in drives
             if d["status"] == "ok" and d.get("consistency_reading")]
    rlist = "".join(f"\n- {d} ({v}): {r}" for d, v, r in reads)
    md = (f"# {title}\n\n{line}\n\n## Per drive\n\n{_markdown(head, body)}\n\n## Over the fleet (successful "
          f"drives)\n\n{_markdown(shead, sbody)}\n" + (f"\n## Consistency readings\n{rlist}\n" if rlist else "")
          + (f"\n## Failed drives\n{fails}\n" if fails else ""))
    paths["markdown"] = atomic_write(out / "fleet.md", md)
    style = ("body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:1em 0}"
             "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}"
             "td:first-child{text-align:left}")
    fails_html = "".join(f"<li>{html.escape(d)}: {html.escape(e)}</li>" for d, e in summary["failures"])
    reads_html = "".join(f"<li>{html.escape(d)} ({html.escape(v)}): {html.escape(r)}</li>" for d, v, r in reads)
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{style}</style></head><body><h1>{html.escape(title)}</h1><p>{html.escape(line)}</p>"
            f"<h2>Per drive</h2>{_html_table(head, body)}<h2>Over the fleet (successful drives)</h2>"
            f"{_html_table(shead, sbody)}"
            + (f"<h2>Consistency readings</h2><ul>{reads_html}</ul>" if reads_html else "")
            + (f"<h2>Failed drives</h2><ul>{fails_html}</ul>" if fails_html else "")
            + "<p>Metric definitions: METRICS.md of terranav; every run's full metrics: the metrics/ dataset.</p>"
            "</body></html>")
    paths["html"] = atomic_write(out / "fleet.html", page)
    return paths


def run_fleet(specs, out_dir, *, in_process: bool = False, title: str | None = None, **batch_kw):
    """Run a fleet of drives and write the fleet tables.

    Parameters
    ----------
    specs : sequence of RunSpec
        One per drive (:func:`terranav.batch.expand_items` of the drives' run
        configurations or KITTI folders).
    out_dir : path
        The batch folder: ``metrics/`` (every run's row), ``summary.html``, and the fleet
        files of :func:`write_fleet_tables`.
    in_process : bool
        Run one drive after the other in this process instead of on Dask.
    **batch_kw
        Passed to :func:`~terranav.batch.runner.run_batch` (``workers``, ``scheduler``,
        ``client``, ``resume``, ``progress``, ...) or
        :func:`~terranav.batch.runner.run_sequential`.

    Returns
    -------
    BatchResult
        With ``extra["fleet"]`` (:func:`fleet_summary`), ``extra["drives"]`` (the rows of
        :func:`drive_summary`, in the order of the specs) and ``extra["fleet_files"]``.
    """
    specs = list(specs)
    runner = run_sequential if in_process else run_batch
    opts = dict(batch_kw.pop("report_options", None) or {})
    opts.setdefault("title", title or f"Fleet study: {len(specs)} drives")
    res = runner(specs, out_dir, report_options=opts, **batch_kw)
    drives = [drive_summary(r) for r in res.rows]
    summary = fleet_summary(drives)
    res.extra["drives"] = drives
    res.extra["fleet"] = summary
    res.extra["fleet_files"] = write_fleet_tables(out_dir, drives, summary, title=opts["title"])
    return res
