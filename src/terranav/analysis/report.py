"""One self-contained HTML report of a run: description, metrics tables, figures.

The report is a single file: inline CSS, figures embedded as base64 PNG, no script and
no external asset, so it can be mailed or archived as is. The same figures are also
written as PNG files beside it. Every write is atomic (temporary file, then rename).

Inputs are plain data (see :func:`write_report`): named :class:`~terranav.core.types.Trajectory`
solutions, the reference, optional GNSS fixes, optional :class:`~terranav.analysis.evaluate.FilterLog`
per solution, outages, and a :class:`RunInfo` that states what the reference is, how good it
is and which measurements were simulated from it (METRICS.md requires both in every report).
All metrics come from :func:`terranav.analysis.evaluate.metrics`; nothing is computed differently here.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from . import plot as _plot
from .evaluate import FilterLog, atomic_write, compare, compare_fixes, gnss_metrics, metrics, nis_summary
from ..core.types import GnssData, Trajectory

__all__ = ["RunInfo", "ReportResult", "write_report", "render_html", "COMPARISON_ROWS"]


@dataclass
class RunInfo:
    """What the run is; the report prints it first.

    Attributes
    ----------
    title : str
        Heading, e.g. ``"KITTI 2011_10_03_drive_0042: GNSS/INS/odometry"``.
    reference : str
        What the reference is and how good it is, e.g. ``"OXTS RT3003 RTK solution of the
        IMU itself (0.01-0.1 m, roll/pitch 0.03 deg, yaw 0.1 deg)"``. Required.
    simulated : str
        Which measurements were simulated from the reference (rate, noise, errors), or a
        statement that all are real. Required.
    description : str
        Free text (dataset, mode, configuration), shown as paragraphs.
    details : dict
        Extra key/value rows (e.g. ``{"IMU samples": 12211, "wall time [s]": 3.2}``).
    events : list of str
        Filter health and events, one line each: what the readers repaired or dropped,
        updates rejected by the gate, time offset applied, ... (the "Filter health and
        events" section).
    warnings : list of str
        Plausibility warnings with their likely fix (:mod:`terranav.analysis.plausibility`:
        units, axes, mounting), shown first, in a section of their own.
    untrusted_spans : list of [start, end]
        Time spans [s after the first epoch] of the epochs whose solution the filter does
        not trust (coasting on rejected GNSS, after a long IMU gap or a re-initialization;
        the ``untrusted`` column of solution.csv), shown in that section.
    """

    title: str
    reference: str
    simulated: str
    description: str = ""
    details: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    untrusted_spans: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    def __post_init__(self):
        if not str(self.reference).strip():
            raise ValueError("RunInfo.reference must say what the reference is and how good it is")
        if not str(self.simulated).strip():
            raise ValueError("RunInfo.simulated must say which measurements were simulated (or that none were)")


@dataclass
class ReportResult:
    """What :func:`write_report` wrote and computed.

    Attributes
    ----------
    html : Path
        The report.
    figures : dict of str -> Path
        PNG files written beside it.
    metrics : dict of str -> dict
        :func:`terranav.analysis.evaluate.metrics` of each solution that could be compared.
    errors : dict of str -> ErrorSeries
    primary : str
        Name of the solution the detailed figures show.
    failures : dict of str -> str
        Solutions that could not be compared, and why.
    """

    html: Path
    figures: dict
    metrics: dict
    errors: dict
    primary: str | None
    failures: dict


#: rows of the comparison table: (metrics key, label, GNSS-input key or None)
COMPARISON_ROWS = [
    ("horizontal_rmse_m", "horizontal RMSE [m]", "gnss_horizontal_rmse_m"),
    ("cep50_m", "CEP50 [m]", "gnss_cep50_m"),
    ("cep95_m", "CEP95 [m]", "gnss_cep95_m"),
    ("horizontal_max_m", "horizontal max [m]", "gnss_horizontal_max_m"),
    ("vertical_rmse_m", "vertical RMSE [m]", "gnss_vertical_rmse_m"),
    ("vertical_max_m", "vertical max |e| [m]", None),
    ("horizontal_error_final_m", "horizontal error at end [m]", None),
    ("horizontal_error_final_percent", "end error / distance [%]", None),
    ("velocity_horizontal_rmse_mps", "horizontal velocity RMSE [m/s]", None),
    ("roll_rmse_deg", "roll RMSE [deg]", None),
    ("pitch_rmse_deg", "pitch RMSE [deg]", None),
    ("yaw_rmse_deg", "yaw RMSE [deg]", None),
    ("relative_translation_error_percent", "KITTI relative translation error [%]", None),
    ("relative_rotation_error_deg_per_m", "KITTI relative rotation error [deg/m]", None),
    ("outage_horizontal_error_max_rms_m", "outages: RMS of max horizontal error [m]", None),
    ("outage_percent_max", "outages: worst max error / distance [%]", None),
    ("nees_pos_mean", "mean NEES position (3)", None),
    ("nees_vel_mean", "mean NEES velocity (3)", None),
    ("nees_att_mean", "mean NEES attitude (3)", None),
    ("epochs", "epochs compared", "gnss_fixes"),
    ("distance_m", "reference distance [m]", None),
    ("duration_s", "duration [s]", None),
]

_CSS = """
body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;max-width:1200px;
color:#222;line-height:1.45;padding:0 1em}
h1{font-size:1.6em;border-bottom:2px solid #264653;padding-bottom:.2em}
h2{font-size:1.25em;color:#264653;margin-top:1.8em;border-bottom:1px solid #ddd}
h3{font-size:1.05em;margin-top:1.2em}
table{border-collapse:collapse;margin:.6em 0 1.2em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#eef3f5}
td.l,th.l{text-align:left}
tr:nth-child(even) td{background:#fafafa}
.box{background:#f6f8f9;border-left:4px solid #2a9d8f;padding:.6em 1em;margin:.8em 0}
.warn{border-left-color:#e76f51}
figure{margin:1em 0}
figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#555}
.small{font-size:.85em;color:#555}
"""

_PRIMARY_ROWS = [
    ("horizontal_rmse_m", "horizontal RMSE [m]"), ("horizontal_mean_m", "horizontal mean [m]"),
    ("horizontal_max_m", "horizontal max [m]"), ("cep50_m", "CEP50 [m]"), ("cep95_m", "CEP95 [m]"),
    ("north_rmse_m", "north RMSE [m]"), ("east_rmse_m", "east RMSE [m]"),
    ("vertical_rmse_m", "vertical RMSE [m]"), ("vertical_max_m", "vertical max |e| [m]"),
    ("horizontal_error_final_m", "horizontal error at end [m]"),
    ("horizontal_error_final_percent", "end error / distance [%]"),
    ("velocity_north_rmse_mps", "velocity north RMSE [m/s]"), ("velocity_east_rmse_mps", "velocity east RMSE [m/s]"),
    ("velocity_down_rmse_mps", "velocity down RMSE [m/s]"),
    ("roll_rmse_deg", "roll RMSE [deg]"), ("pitch_rmse_deg", "pitch RMSE [deg]"), ("yaw_rmse_deg", "yaw RMSE [deg]"),
    ("roll_max_deg", "roll max |e| [deg]"), ("pitch_max_deg", "pitch max |e| [deg]"), ("yaw_max_deg", "yaw max |e| [deg]"),
    ("relative_translation_error_percent", "KITTI relative translation error [%]"),
    ("relative_rotation_error_deg_per_m", "KITTI relative rotation error [deg/m]"),
    ("relative_segments", "KITTI segments"),
    ("gnss_horizontal_rmse_m", "GNSS input horizontal RMSE [m]"), ("gnss_cep95_m", "GNSS input CEP95 [m]"),
    ("gnss_fixes", "GNSS fixes compared"),
    ("outage_horizontal_error_max_rms_m", "outages: RMS of max horizontal error [m]"),
    ("outage_horizontal_error_end_rms_m", "outages: RMS of end horizontal error [m]"),
    ("outage_percent_mean", "outages: mean max error / distance [%]"),
    ("nees_pos_mean", "mean NEES position (expect 3)"),
    ("nees_pos_fraction_inside_95", "NEES position inside 95 % bounds [share]"),
    ("nees_vel_mean", "mean NEES velocity (expect 3)"),
    ("nees_vel_fraction_inside_95", "NEES velocity inside 95 % bounds [share]"),
    ("nees_att_mean", "mean NEES attitude (expect 3)"),
    ("nees_att_fraction_inside_95", "NEES attitude inside 95 % bounds [share]"),
    ("epochs", "epochs compared"), ("reference_epochs_dropped", "reference epochs dropped (non-increasing)"),
    ("reference_epochs_outside", "reference epochs outside the solution's span"),
    ("solution_epochs_dropped", "solution epochs dropped"),
    ("distance_m", "reference distance [m]"), ("duration_s", "duration [s]"),
]

_DEFINITIONS = """
<ul class="small">
<li>Errors are computed at the reference's epochs inside the solution's time span, the solution interpolated
linearly (positions on the local tangent plane, radii of curvature at the first reference epoch; attitude by
quaternion slerp). Reference epochs with a non-increasing time stamp are dropped and counted.</li>
<li>Horizontal error: north/east distance on the tangent plane; vertical error: height difference (up positive).
RMSE = sqrt(mean(e²)); CEP50/CEP95 = 50th/95th percentile of the horizontal error.</li>
<li>Attitude errors: roll, pitch, yaw differences wrapped to (−180°, 180°].</li>
<li>Outages [t0, t0+L]: distance = horizontal reference path length over the outage; error at end = horizontal
error at the last epoch ≤ t0+L; max = maximum over the outage; % = max / distance × 100; the RMS is over the
per-outage maxima.</li>
<li>GNSS input RMSE: the GNSS fixes against the reference interpolated to the fix epochs, antenna lever arm
removed with the reference attitude.</li>
<li>KITTI relative translation error: start every 10th epoch, segments of 100…800 m along the reference path;
translation error of the relative pose at the segment end divided by the segment length, averaged.</li>
<li>NEES = eᵀP⁻¹e per 3-state block (expected value 3); NIS likewise per measurement type (expected value = its
dimension); "inside 95 %" = share inside the two-sided 95 % χ² bounds.</li>
</ul>
"""


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return html.escape(str(v))
    if not math.isfinite(f):
        return "–"
    a = abs(f)
    if a >= 1000:
        return f"{f:,.0f}"
    if a >= 10:
        return f"{f:.2f}"
    if a >= 0.01 or a == 0:
        return f"{f:.3f}"
    return f"{f:.3g}"


def _esc(s) -> str:
    return html.escape(str(s))


def _paragraphs(text: str) -> str:
    parts = [p.strip() for p in re.split(r"\n\s*\n", str(text)) if p.strip()]
    return "".join(f"<p>{_esc(p)}</p>" for p in parts)


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("_")
    return s or "solution"


def _table(header, rows, left_cols=1) -> str:
    th = "".join(f'<th class="l">{_esc(h)}</th>' if i < left_cols else f"<th>{_esc(h)}</th>"
                 for i, h in enumerate(header))
    body = []
    for r in rows:
        cells = []
        for i, c in enumerate(r):
            txt = _esc(c) if i < left_cols else _fmt(c)
            cells.append(f'<td class="l">{txt}</td>' if i < left_cols else f"<td>{txt}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{th}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _outage_table(m: dict) -> str:
    rows = []
    for k, o in enumerate(m.get("outages", []), 1):
        rows.append([str(k), o["start_s"] - m["t_start_s"], o["length_s"], o["distance_m"],
                     o["horizontal_error_end_m"], o["horizontal_error_max_m"], o["percent"],
                     o.get("covered", True)])
    return _table(["#", "start after first epoch [s]", "length [s]", "distance [m]", "horizontal error at end [m]",
                   "max horizontal error [m]", "max / distance [%]", "fully covered"], rows)


def _consistency_html(metrics_by_name: dict, primary, nis_tables) -> list[str]:
    """The consistency verdict (terranav.analysis.consistency) of the primary solution: NEES per
    block (forward and smoothed) when there is a reference, NIS per measurement type."""
    from .consistency import RATIO_BAND, assess

    m = dict(metrics_by_name.get(primary, {})) if primary is not None else {}
    sm = next((v for k, v in metrics_by_name.items() if k.endswith("smoothed")), None)
    if sm is not None and sm is not m:
        m["smoothed"] = sm
    if nis_tables and nis_tables.get(primary):
        m["innovations"] = {"by_type": nis_tables[primary]}
    a = assess(m)
    if a["verdict"] == "unknown":
        return []
    out = ["<h2>Consistency: is the stated sigma honest?</h2>"]
    ok = a["verdict"] == "consistent"
    head = ("The filter is consistent on this run." if ok else "The filter is NOT consistent on this run:")
    items = "".join(f"<li>{_esc(r)}</li>" for r in a["readings"])
    out.append(f'<div class="box{"" if ok else " warn"}"><b>{head}</b>'
               + (f"<ul>{items}</ul>" if items else "") + "</div>")
    rows = [[c["what"], c["mean"], c["dof"], f"{c['band'][0]:.3g} - {c['band'][1]:.3g}", c["status"]]
            for c in a["checks"]]
    out.append(_table(["check", "mean", "expected (dimension)", "accepted band", "status"], rows))
    out.append(f'<p class="small">NEES (against the reference) and NIS (no reference needed) average to their '
               f"dimension when the stated sigmas are right. One run's epochs are correlated in time, so the "
               f"verdict accepts mean / dimension within {RATIO_BAND[0]:.2g}-{RATIO_BAND[1]:g}; above it the "
               "filter is overconfident (its errors are about sqrt(ratio) times the stated sigma), below it "
               "pessimistic.</p>")
    return out


def render_html(info: RunInfo, metrics_by_name: dict, primary: str | None, figures: list, *,
                gnss: dict | None = None, nis_tables: dict | None = None, failures: dict | None = None,
                outages=None, t0: float = 0.0, map_html: str | None = None) -> str:
    """Build the report's HTML text.

    Parameters
    ----------
    info : RunInfo
    metrics_by_name : dict of str -> dict
        Metrics of each solution (:func:`terranav.analysis.evaluate.metrics`).
    primary : str or None
        Solution shown in detail.
    figures : list of (title, caption, png bytes)
        Embedded as base64 in this order.
    gnss : dict, optional
        GNSS input metrics (``gnss_*`` keys) for the comparison table's GNSS column.
    nis_tables : dict of str -> dict, optional
        :func:`terranav.analysis.evaluate.nis_summary` per filter log.
    failures : dict of str -> str, optional
        Solutions that could not be evaluated.
    outages : sequence of (t0, t1), optional
    t0 : float
        Time origin for the outage list (the first reference epoch).
    map_html : str, optional
        The interactive map's fragment (:func:`terranav.analysis.maps.leaflet_html`).
    """
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{_esc(info.title)}</title><style>{_CSS}</style></head><body>",
           f"<h1>{_esc(info.title)}</h1>",
           f'<p class="small">terranav {_esc(__version__)} · generated {now}</p>',
           "<h2>Run</h2>",
           f'<div class="box"><b>Reference:</b> {_esc(info.reference)}</div>',
           f'<div class="box warn"><b>Simulated measurements:</b> {_esc(info.simulated)}</div>']
    if info.description:
        out.append(_paragraphs(info.description))
    det = dict(info.details)
    if outages:
        det.setdefault("GNSS outages", f"{len(outages)}: " + ", ".join(
            f"{b - a:.0f} s from {a - t0:.1f} s" for a, b in outages) + " (after the first reference epoch)")
    if det:
        out.append(_table(["item", "value"], [[k, v] for k, v in det.items()]))
    for name, why in (failures or {}).items():
        out.append(f'<div class="box warn">Solution <b>{_esc(name)}</b> could not be evaluated: {_esc(why)}</div>')
    if info.warnings:
        out.append("<h2>Plausibility warnings</h2><p>The data contradict the configuration (no reference "
                   "used):</p><ul>" + "".join(f"<li><b>{_esc(w)}</b></li>" for w in info.warnings) + "</ul>")
    if info.events or info.untrusted_spans:
        out.append("<h2>Filter health and events</h2>")
    if info.untrusted_spans:
        sp = info.untrusted_spans
        tot = sum(b - a for a, b in sp)
        out.append(f"<p>Solution not trusted (column <code>untrusted</code> of solution.csv) in {len(sp)} "
                   f"span(s), {tot:.1f} s in all:</p>")
        out.append(_table(["from [s after the first epoch]", "to [s]", "length [s]"],
                          [[f"{a:.2f}", b, b - a] for a, b in sp[:50]]))
        if len(sp) > 50:
            out.append(f"<p>{len(sp) - 50} further spans (see metrics.json, filter_health).</p>")
    if info.events:
        out.append("<ul>" + "".join(f"<li>{_esc(e)}</li>" for e in info.events) + "</ul>")

    if primary is not None and primary in metrics_by_name:
        m = metrics_by_name[primary]
        out.append(f"<h2>Metrics: {_esc(primary)}</h2>")
        rows = [[label, m[k]] for k, label in _PRIMARY_ROWS if k in m]
        out.append(_table(["metric", "value"], rows))
        if m.get("outages"):
            out.append("<h3>Per GNSS outage</h3>")
            out.append(_outage_table(m))
        cor = m.get("constant_offset_removed")
        if cor:
            out.append("<h3>After removing the constant reference offset</h3>")
            out.append(f'<p class="small">Mean north/east error over [{cor["window_start_s"] - m["t_start_s"]:.1f}, '
                       f'{cor["window_end_s"] - m["t_start_s"]:.1f}] s after the first epoch: '
                       f'north {_fmt(cor["offset_north_m"])} m, east {_fmt(cor["offset_east_m"])} m, removed.</p>')
            rows = [[label, cor[k]] for k, label in (("horizontal_rmse_m", "horizontal RMSE [m]"),
                                                     ("horizontal_max_m", "horizontal max [m]"),
                                                     ("cep50_m", "CEP50 [m]"), ("cep95_m", "CEP95 [m]"),
                                                     ("horizontal_error_final_m", "horizontal error at end [m]"),
                                                     ("outage_horizontal_error_max_rms_m",
                                                      "outages: RMS of max horizontal error [m]")) if k in cor]
            out.append(_table(["metric", "value"], rows))
            if cor.get("outages"):
                out.append(_outage_table({**cor, "t_start_s": m["t_start_s"]}))

    out += _consistency_html(metrics_by_name, primary, nis_tables)

    if len(metrics_by_name) > 1 or gnss:
        out.append("<h2>Comparison of solutions</h2>")
        names = list(metrics_by_name)
        header = ["metric"] + names + (["GNSS input"] if gnss else [])
        rows = []
        for key, label, gkey in COMPARISON_ROWS:
            vals = [metrics_by_name[n].get(key) for n in names]
            g = [gnss.get(gkey) if gkey else None] if gnss else []
            if all(v is None for v in vals + g):
                continue
            rows.append([label] + vals + g)
        out.append(_table(header, rows))
        with_out = [n for n in names if metrics_by_name[n].get("outages")]
        if with_out:
            out.append("<h3>Per outage: max horizontal error [m] (max / distance [%])</h3>")
            n_out = len(metrics_by_name[with_out[0]]["outages"])
            rows = []
            for k in range(n_out):
                o0 = metrics_by_name[with_out[0]]["outages"][k]
                row = [f"#{k + 1}: {o0['length_s']:.0f} s, {_fmt(o0['distance_m'])} m"]
                for n in with_out:
                    o = metrics_by_name[n]["outages"][k]
                    row.append(f"{_fmt(o['horizontal_error_max_m'])} ({_fmt(o['percent'])} %)")
                rows.append(row)
            out.append(_table(["outage"] + with_out, rows, left_cols=len(with_out) + 1))

    for name, tab in (nis_tables or {}).items():
        if not tab:
            continue
        out.append(f"<h2>Measurement updates: {_esc(name)}</h2>")
        rows = [[kind, d["updates"], d["accepted"], d["rejected"], d["dof"], d["nis_mean"], d["fraction_inside_95"],
                 d.get("neg2ll", float("nan"))] for kind, d in tab.items()]
        out.append(_table(["type", "updates", "accepted", "rejected", "dimension", "mean NIS (expect dimension)",
                           "NIS inside 95 % bounds [share]", "-2 log L (lower: better supported; "
                           "terranav tune)"], rows))

    if map_html:
        out.append("<h2>Map</h2>")
        out.append(map_html)
    if figures:
        out.append("<h2>Figures</h2>")
        for title, caption, png in figures:
            b64 = base64.b64encode(png).decode("ascii")
            out.append(f'<figure><img alt="{_esc(title)}" src="data:image/png;base64,{b64}">'
                       f"<figcaption><b>{_esc(title)}.</b> {_esc(caption)}</figcaption></figure>")
    out.append("<h2>How the figures are defined</h2>")
    out.append(_DEFINITIONS)
    out.append("</body></html>")
    return "\n".join(out)


def write_report(path, info: RunInfo, reference: Trajectory | None, solutions: dict, *, gnss: GnssData | None = None,
                 logs: dict | None = None, outages=None, primary: str | None = None, lever_arm_b=None,
                 gnss_lever_arm_b=None, offset_window=None, extra_metrics: dict | None = None,
                 write_png: bool = True, dpi: int = 110, geographic: bool = True) -> ReportResult:
    """Evaluate every solution against the reference and write the HTML report and its PNGs.

    Parameters
    ----------
    path : str or Path
        The HTML file (its folder receives the PNG files).
    info : RunInfo
        Run description (reference and simulated measurements are required).
    reference : Trajectory or None
        ``None``: no metrics; the report shows the map, the solution's own 3-sigma
        uncertainty, the estimated sensor errors and the innovations.
    solutions : dict of str -> Trajectory
        Named solutions (e.g. the fused filter and the baselines); the first (or
        ``primary``) is shown in detail, all are compared side by side.
    gnss : GnssData, optional
        GNSS fixes (drawn on the map; their input RMSE is computed).
    logs : dict of str -> FilterLog, optional
        Filter logs keyed by solution name (states and innovations figures, NIS table).
    outages : sequence of (t0, t1), optional
        Absolute outage intervals (shaded; per-outage metrics).
    lever_arm_b : array_like (3,), optional
        Reference point relative to the solutions' point, body frame [m] (see
        :func:`terranav.analysis.evaluate.compare`).
    gnss_lever_arm_b : array_like (3,), optional
        Antenna relative to the reference's point, body frame [m].
    offset_window : (t0, t1), optional
        Also report the metrics after removing the constant north/east offset over this window.
    extra_metrics : dict of str -> dict, optional
        Extra keys merged into a solution's metrics (e.g. ``imu_samples``, ``wall_time_s``).
    write_png : bool
        Also write each figure as PNG beside the report.
    dpi : int
        Figure resolution.
    geographic : bool
        Whether latitude and longitude are absolute (an interactive map of the primary
        solution, :mod:`terranav.analysis.maps`); ``False`` for a local-frame run: no map.

    Returns
    -------
    ReportResult
    """
    path = Path(path)
    outdir = path.parent
    solutions = dict(solutions)
    logs = dict(logs or {})
    outages = list(outages or [])
    errors, mets, failures = {}, {}, {}
    for name, sol in (solutions.items() if reference is not None else ()):
        try:
            e = compare(sol, reference, lever_arm_b, name=name)
        except ValueError as exc:
            failures[name] = str(exc)
            continue
        errors[name] = e
        mets[name] = metrics(e, outages=outages or None, gnss=gnss, reference=reference,
                             gnss_lever_arm_b=gnss_lever_arm_b, offset_window=offset_window)
        mets[name].update((extra_metrics or {}).get(name, {}))
    if primary is None:
        primary = next(iter(errors), None) if reference is not None else next(iter(solutions), None)
    elif primary not in solutions:
        raise ValueError(f"primary solution '{primary}' is not among {list(solutions)}")
    gm = None
    gnss_err = None
    if gnss is not None and len(gnss.t) and reference is not None:
        try:
            gnss_err = compare_fixes(gnss, reference, gnss_lever_arm_b)
            gm = next((m for m in mets.values() if "gnss_horizontal_rmse_m" in m), None)
            if gm is None:
                gm = gnss_metrics(gnss, reference, gnss_lever_arm_b)
        except ValueError as exc:
            failures["GNSS input"] = str(exc)

    if reference is not None:
        t0 = float(reference.t[0])
    else:
        t0 = min(float(s.t[0]) for s in solutions.values()) if solutions else 0.0
    figs = []  # (file stem, title, caption, Figure)
    figs.append(("trajectory_map", "Trajectory map",
                 "East/north on the local tangent plane; outages drawn thick on the reference.",
                 _plot.plot_trajectory(reference, solutions, gnss, outages)))
    if primary in errors:
        ep = errors[primary]
        others = {n: e for n, e in errors.items() if n != primary}
        figs.append(("position_error", f"Position error: {primary}",
                     "Horizontal, north/east and vertical error; dashed/shaded: 3σ of the solution's own "
                     "covariance; other solutions' horizontal error for comparison; outages shaded.",
                     _plot.plot_position_error(ep, outages, others, t0=t0)))
        if ep.vel is not None:
            figs.append(("velocity_error", f"Velocity error: {primary}", "NED velocity errors with ±3σ.",
                         _plot.plot_velocity_error(ep, outages, t0=t0)))
        if ep.att is not None:
            figs.append(("attitude", f"Attitude: {primary}",
                         "Roll, pitch, yaw of reference and solution, and their errors wrapped to (−180°, 180°] "
                         "with ±3σ.", _plot.plot_attitude(ep, outages, t0=t0)))
    if reference is None and primary in solutions and "pos" in {k[:3] for k in solutions[primary].std}:
        figs.append(("uncertainty", f"Solution uncertainty: {primary}",
                     "No reference: the solution's own 3σ position and attitude uncertainty against time; "
                     "outages shaded.", _plot.plot_uncertainty(solutions[primary], outages, t0=t0)))
    cdf = {n: e for n, e in errors.items()}
    if gnss_err is not None:
        cdf["GNSS input"] = gnss_err
    if cdf:
        figs.append(("error_cdf", "Horizontal error CDF", "Empirical cumulative distribution of the horizontal "
                     "error of each solution (and of the GNSS input).", _plot.plot_error_cdf(cdf)))
    nis_tables = {}
    for name, log in logs.items():
        if not isinstance(log, FilterLog):
            raise TypeError(f"logs['{name}'] must be a FilterLog, got {type(log).__name__}")
        slug = _slug(name)
        if log.states:
            figs.append((f"states_{slug}", f"Estimated sensor errors: {name}",
                         "Filter estimates with ±1σ shaded.", _plot.plot_states(log, outages, t0=t0)))
        if len(log.t):
            figs.append((f"innovations_{slug}", f"Innovations and NIS: {name}",
                         "Innovations with ±3√S and NIS with two-sided 95 % χ² bounds; red crosses: rejected "
                         "updates.", _plot.plot_innovations(log, t0=t0)))
            nis_tables[name] = nis_summary(log)

    rendered = []
    fig_paths = {}
    pngs = _plot.figures_png([f[3] for f in figs], dpi)
    for (stem, title, caption, fig), png in zip(figs, pngs):
        rendered.append((title, caption, png))
        if write_png:
            fig_paths[stem] = atomic_write(outdir / f"{stem}.png", png)
    if lever_arm_b is not None:
        info = RunInfo(info.title, info.reference, info.simulated, info.description,
                       {**info.details, "reference point relative to the IMU (body x, y, z) [m]":
                        ", ".join(f"{float(x):.3f}" for x in lever_arm_b)})
    map_html = None
    if geographic and primary in solutions and len(solutions[primary]):
        from .maps import leaflet_html, map_layers

        map_html = leaflet_html(map_layers(solutions[primary], reference, gnss, outages, errors.get(primary),
                                           name=primary))
    text = render_html(info, mets, primary if primary in mets else None, rendered, gnss=gm,
                       nis_tables=nis_tables, failures=failures, outages=outages, t0=t0, map_html=map_html)
    atomic_write(path, text)
    return ReportResult(html=path, figures=fig_paths, metrics=mets, errors=errors, primary=primary,
                        failures=failures)
