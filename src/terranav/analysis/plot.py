"""Figures navigation engineers look at, drawn with matplotlib's object API on the Agg canvas.

No pyplot, no change of ``rcParams``: every function builds its own
:class:`matplotlib.figure.Figure`, so nothing leaks into (or depends on) global state and
figures are freed with their last reference. Each function returns the Figure and, when
``path`` is given, also saves it as PNG (atomically).

Units at this edge: positions and errors in metres, attitude in degrees, time in seconds
since ``t0`` (default: the first epoch of the data shown; the report passes the first
reference epoch so that every figure shares one time axis).
"""

from __future__ import annotations

import io
import os

import numpy as np
import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy import stats

from ..core.earth import lla_to_local_ne
from .evaluate import ErrorSeries, FilterLog, atomic_write, nis
from ..core.rotation import quat_to_euler, wrap_angle
from ..core.types import GnssData, Trajectory
from ..core.units import DEG_PER_H, MG, RAD2DEG

__all__ = ["figure_png", "figures_png", "save_figure", "plot_trajectory", "plot_position_error", "plot_velocity_error",
           "plot_attitude", "plot_states", "plot_innovations", "plot_error_cdf", "plot_uncertainty", "DISPLAY_UNITS"]

#: SI unit -> (display unit, factor) used for state histories
DISPLAY_UNITS = {
    "rad/s": ("deg/h", 1.0 / DEG_PER_H),
    "m/s^2": ("mg", 1.0 / MG),
    "rad": ("deg", RAD2DEG),
    "1": ("%", 100.0),
}
_OUTAGE_COLOR = "#7b6fa6"  # muted violet: distinct from the C0..C3 line colours
_REJECT_COLOR = "#d62828"
_DPI = 110


def _new_figure(w, h) -> Figure:
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def figure_png(fig: Figure, dpi: int = _DPI) -> bytes:
    """The figure rendered as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


#: processes rendering a report's figures at once (:func:`figures_png`)
RENDER_PROCESSES = min(2, os.cpu_count() or 1)
_PENDING: list = []           # the figures a forked renderer reads (inherited, never pickled)


def _render_pending(i: int) -> bytes:
    fig, dpi = _PENDING[i]
    return figure_png(fig, dpi)


def figures_png(figs, dpi: int = _DPI) -> list[bytes]:
    """:func:`figure_png` of every figure of ``figs``, in order, rendered by
    :data:`RENDER_PROCESSES` forked processes at once (the Agg rendering and the layout
    hold the GIL: threads would not help). The bytes are those of a rendering in this
    process (the children are copies of it). In one process when fork is not available,
    when this process runs other threads (a fork copies only the calling thread) or for
    a single figure."""
    import multiprocessing
    import threading

    figs = list(figs)
    n = min(RENDER_PROCESSES, len(figs))
    if n < 2 or threading.active_count() > 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [figure_png(f, dpi) for f in figs]
    global _PENDING
    _PENDING = [(f, dpi) for f in figs]
    try:
        with multiprocessing.get_context("fork").Pool(n) as pool:
            return pool.map(_render_pending, range(len(figs)), chunksize=1)
    finally:
        _PENDING = []


def save_figure(fig: Figure, path, dpi: int = _DPI):
    """Save ``fig`` as PNG at ``path`` atomically; returns the path."""
    return atomic_write(path, figure_png(fig, dpi))


def _finish(fig, path, dpi=_DPI):
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def _shade_outages(ax, outages, t0, label=True):
    for k, (a, b) in enumerate(outages or ()):
        ax.axvspan(a - t0, b - t0, color=_OUTAGE_COLOR, alpha=0.18, lw=0,
                   label="GNSS outage" if (label and k == 0) else None)


def _break_wraps(t, deg):
    """Insert NaN where an angle in degrees wraps so lines do not jump across the plot."""
    deg = np.asarray(deg, dtype=float)
    jump = np.flatnonzero(np.abs(np.diff(deg)) > 180.0)
    if not len(jump):
        return t, deg
    return np.insert(t.astype(float), jump + 1, np.nan), np.insert(deg, jump + 1, np.nan)


def _break_gaps(t, *ys, factor: float = 5.0, min_gap: float = 1.0):
    """Insert NaN rows where the time step exceeds ``factor`` times the median step (and
    ``min_gap`` seconds), so lines and bands are not drawn across data gaps (outages)."""
    t = np.asarray(t, dtype=float)
    if len(t) < 3:
        return (t,) + tuple(np.asarray(y, dtype=float) for y in ys)
    d = np.diff(t)
    med = np.median(d[d > 0]) if np.any(d > 0) else 0.0
    gap = np.flatnonzero(d > max(factor * med, min_gap))
    if not len(gap):
        return (t,) + tuple(np.asarray(y, dtype=float) for y in ys)
    out = [np.insert(t, gap + 1, np.nan)]
    for y in ys:
        y = np.asarray(y, dtype=float)
        out.append(np.insert(y, gap + 1, np.nan, axis=0))
    return tuple(out)


def _time_label(t0):
    return f"time since {t0:.3f} s [s]" if t0 else "time [s]"


def _as_solution_dict(solutions):
    if solutions is None:
        return {}
    if isinstance(solutions, Trajectory):
        return {solutions.source: solutions}
    return dict(solutions)


# --------------------------------------------------------------------------------------
def plot_trajectory(reference: Trajectory | None = None, solutions=None, gnss: GnssData | None = None, outages=None,
                    lla0=None, path=None, title: str = "Trajectory") -> Figure:
    """Map (east vs north, metres from ``lla0``) of reference, solution(s) and GNSS fixes.

    Parameters
    ----------
    reference : Trajectory, optional
    solutions : Trajectory or dict of name -> Trajectory, optional
    gnss : GnssData, optional
        Fixes drawn as dots.
    outages : sequence of (t0, t1), optional
        The reference's path during each outage is drawn thick and the outage start marked.
    lla0 : array_like (3,), optional
        Map origin; default the first reference (or solution) position.
    path : str or Path, optional
        Save as PNG.
    """
    sols = _as_solution_dict(solutions)
    if lla0 is None:
        first = reference if reference is not None else next(iter(sols.values()), None)
        if first is None:
            raise ValueError("nothing to plot: no reference and no solution")
        lla0 = first.lla[np.flatnonzero(np.isfinite(first.lla).all(axis=1))[0]]
    fig = _new_figure(7.5, 6.5)
    ax = fig.subplots()
    if reference is not None:
        r = lla_to_local_ne(reference.lla, lla0)
        ax.plot(r[:, 1], r[:, 0], color="k", lw=1.6, label=f"reference ({reference.source})")
        for k, (a, b) in enumerate(outages or ()):
            m = (reference.t >= a) & (reference.t <= b)
            if m.any():
                ax.plot(r[m, 1], r[m, 0], color=_OUTAGE_COLOR, lw=7, alpha=0.45, solid_capstyle="round",
                        label="GNSS outage" if k == 0 else None, zorder=1)
                ax.plot(r[m, 1][0], r[m, 0][0], "s", color=_OUTAGE_COLOR, ms=7, mec="k", zorder=5,
                        label="outage start" if k == 0 else None)
                ax.plot(r[m, 1][-1], r[m, 0][-1], "X", color=_OUTAGE_COLOR, ms=8, mec="k", zorder=5,
                        label="outage end" if k == 0 else None)
        ax.plot(r[0, 1], r[0, 0], "o", color="k", ms=7, label="start")
    for name, s in sols.items():
        p = lla_to_local_ne(s.lla, lla0)
        ax.plot(p[:, 1], p[:, 0], lw=1.1, label=name)
    if gnss is not None and len(gnss.t):
        g = lla_to_local_ne(gnss.lla, lla0)
        ax.plot(g[:, 1], g[:, 0], ".", ms=3, color="#2a9d8f", alpha=0.8,
                label="GNSS fixes" + (" (simulated)" if gnss.simulated else ""))
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    return _finish(fig, path)


def plot_position_error(errors: ErrorSeries, outages=None, others: dict | None = None, t0=None, path=None,
                        title: str | None = None) -> Figure:
    """Horizontal, north/east and vertical error against time with 3-sigma envelopes.

    Panels: ``e_h`` with ``3 sqrt(sN^2 + sE^2)``; north and east errors with +-3 sigma;
    vertical error (up) with +-3 sigma_D. Envelopes are drawn when the solution had
    position sigmas. ``others`` (name -> ErrorSeries) adds further solutions' ``e_h``
    to the first panel for comparison.
    """
    t0 = errors.t[0] if t0 is None else t0
    tt = errors.t - t0
    s = errors.std.get("pos")
    if s is None and "pos" in errors.cov:
        s = np.sqrt(np.diagonal(errors.cov["pos"], axis1=1, axis2=2))
    fig = _new_figure(9.0, 8.0)
    axs = fig.subplots(3, 1, sharex=True)
    ax = axs[0]
    _shade_outages(ax, outages, t0)
    ax.plot(tt, errors.e_h, lw=1.2, color="C0", label=errors.name)
    if s is not None:
        ax.plot(tt, 3.0 * np.hypot(s[:, 0], s[:, 1]), "--", lw=0.9, color="C0", label="3σ horizontal")
    for k, (name, e) in enumerate((others or {}).items()):
        ax.plot(e.t - t0, e.e_h, lw=0.9, color=f"C{k + 1}", label=name)
    ax.set_ylabel("horizontal error [m]")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper left")
    ax = axs[1]
    _shade_outages(ax, outages, t0, label=False)
    for i, (lab, c) in enumerate((("north", "C0"), ("east", "C1"))):
        ax.plot(tt, errors.ned[:, i], lw=1.0, color=c, label=lab)
        if s is not None:
            ax.fill_between(tt, -3 * s[:, i], 3 * s[:, i], color=c, alpha=0.12, lw=0,
                            label=f"±3σ {lab}")
    ax.set_ylabel("N / E error [m]")
    ax.legend(fontsize=8, loc="upper left", ncol=2)
    ax = axs[2]
    _shade_outages(ax, outages, t0, label=False)
    ax.plot(tt, errors.e_v, lw=1.0, color="C2", label="vertical (up)")
    if s is not None:
        ax.fill_between(tt, -3 * s[:, 2], 3 * s[:, 2], color="C2", alpha=0.15, lw=0, label="±3σ")
    ax.set_ylabel("vertical error [m]")
    ax.set_xlabel(_time_label(t0))
    ax.legend(fontsize=8, loc="upper left")
    for a in axs:
        a.grid(True, alpha=0.3)
    fig.suptitle(title or f"Position error: {errors.name}")
    return _finish(fig, path)


def plot_velocity_error(errors: ErrorSeries, outages=None, t0=None, path=None) -> Figure:
    """NED velocity errors against time with +-3 sigma envelopes."""
    if errors.vel is None:
        raise ValueError("the error series has no velocity")
    t0 = errors.t[0] if t0 is None else t0
    tt = errors.t - t0
    s = errors.std.get("vel")
    if s is None and "vel" in errors.cov:
        s = np.sqrt(np.diagonal(errors.cov["vel"], axis1=1, axis2=2))
    fig = _new_figure(9.0, 6.5)
    axs = fig.subplots(3, 1, sharex=True)
    for i, (lab, a) in enumerate(zip(("north", "east", "down"), axs)):
        _shade_outages(a, outages, t0, label=(i == 0))
        a.plot(tt, errors.vel[:, i], lw=1.0, color=f"C{i}", label=f"{lab} error")
        if s is not None:
            a.fill_between(tt, -3 * s[:, i], 3 * s[:, i], color=f"C{i}", alpha=0.15, lw=0, label="±3σ")
        a.set_ylabel(f"v{lab[0].upper()} error [m/s]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="upper left")
    axs[-1].set_xlabel(_time_label(t0))
    fig.suptitle(f"Velocity error: {errors.name}")
    return _finish(fig, path)


def plot_attitude(errors: ErrorSeries, outages=None, t0=None, path=None) -> Figure:
    """Roll, pitch, yaw of reference and solution (left) and their wrapped errors with
    +-3 sigma (right), in degrees."""
    if errors.att is None or errors.q_sol is None:
        raise ValueError("the error series has no attitude")
    t0 = errors.t[0] if t0 is None else t0
    tt = errors.t - t0
    ref = quat_to_euler(errors.q_ref) * RAD2DEG
    sol = wrap_angle(quat_to_euler(errors.q_sol)) * RAD2DEG
    err = errors.att * RAD2DEG
    s = errors.std.get("rpy")
    s = None if s is None else s * RAD2DEG
    fig = _new_figure(11.0, 7.5)
    axs = fig.subplots(3, 2, sharex=True)
    for i, lab in enumerate(("roll", "pitch", "yaw")):
        a = axs[i, 0]
        _shade_outages(a, outages, t0, label=(i == 0))
        a.plot(*_break_wraps(tt, ref[:, i]), color="k", lw=1.4, label="reference")
        a.plot(*_break_wraps(tt, sol[:, i]), color="C0", lw=1.0, label=errors.name)
        a.set_ylabel(f"{lab} [deg]")
        a.grid(True, alpha=0.3)
        if i == 0:
            a.legend(fontsize=8, loc="upper left")
        b = axs[i, 1]
        _shade_outages(b, outages, t0, label=False)
        b.plot(tt, err[:, i], color="C3", lw=1.0, label=f"{lab} error")
        if s is not None:
            b.fill_between(tt, -3 * s[:, i], 3 * s[:, i], color="C3", alpha=0.15, lw=0, label="±3σ")
        b.set_ylabel(f"{lab} error [deg]")
        b.grid(True, alpha=0.3)
        b.legend(fontsize=8, loc="upper left")
    axs[-1, 0].set_xlabel(_time_label(t0))
    axs[-1, 1].set_xlabel(_time_label(t0))
    fig.suptitle(f"Attitude: {errors.name}")
    return _finish(fig, path)


def plot_states(log: FilterLog, outages=None, t0=None, path=None, units: dict | None = None) -> Figure:
    """Estimated sensor-error states (biases, scale factors, mounting...) with +-1 sigma.

    One panel per entry of ``log.states``; SI units are converted for display with
    :data:`DISPLAY_UNITS` (``units`` may override per SI unit: ``{"rad/s": ("deg/s", 57.3)}``).
    """
    if not log.states:
        raise ValueError("the filter log has no state history")
    table = dict(DISPLAY_UNITS)
    table.update(units or {})
    names = list(log.states)
    if t0 is None:
        t0 = min(float(h.t[0]) for h in log.states.values() if len(h.t))
    fig = _new_figure(9.0, 2.3 * len(names) + 0.8)
    axs = np.atleast_1d(fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0])
    for k, (name, a) in enumerate(zip(names, axs)):
        h = log.states[name]
        unit, f = table.get(h.unit, (h.unit, 1.0))
        tt = h.t - t0
        _shade_outages(a, outages, t0, label=(k == 0))
        sd = h.std if h.std is not None else np.full_like(h.value, np.nan)
        tg, val, sd = _break_gaps(tt, h.value, sd)
        for i in range(h.value.shape[1]):
            c = f"C{i}"
            a.plot(tg, val[:, i] * f, color=c, lw=1.1, label=h.labels[i] if i < len(h.labels) else str(i))
            if h.std is not None:
                a.fill_between(tg, (val[:, i] - sd[:, i]) * f, (val[:, i] + sd[:, i]) * f,
                               color=c, alpha=0.15, lw=0)
        a.set_ylabel(f"{name} [{unit}]" if unit else name)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="upper left", ncol=4, title="±1σ shaded" if k == 0 and h.std is not None else None,
                 title_fontsize=7)
    axs[-1].set_xlabel(_time_label(t0))
    fig.suptitle(f"Estimated sensor errors{': ' + log.name if log.name else ''}")
    return _finish(fig, path)


def plot_innovations(log: FilterLog, t0=None, path=None, max_points: int = 20000) -> Figure:
    """Innovations with +-3 sqrt(S) (left) and NIS with its two-sided 95 % chi-square bounds
    (right), one row per measurement type; rejected updates are red crosses.

    Types with more than ``max_points`` records are thinned evenly for drawing (rejected
    updates are always drawn).
    """
    types = log.types
    if not types:
        raise ValueError("the filter log has no innovation record")
    t0 = float(log.t.min()) if t0 is None else t0
    fig = _new_figure(11.0, 2.4 * len(types) + 0.8)
    axs = fig.subplots(len(types), 2, sharex=True, squeeze=False)
    for row, kind in enumerate(types):
        r = log.of_type(kind)
        tt = r["t"] - t0
        acc = r["accepted"]
        n = len(tt)
        keep = np.zeros(n, bool)
        keep[::max(1, n // max_points)] = True
        keep |= ~acc
        a = axs[row, 0]
        for i in range(r["dim"]):
            c = f"C{i}"
            m = keep & acc
            a.plot(tt[m], r["innovation"][m, i], ".", ms=2.5, color=c, label=r["labels"][i])
            tg, sig3 = _break_gaps(tt[keep], 3.0 * np.sqrt(r["innovation_var"][keep, i]))
            a.plot(tg, sig3, "-", lw=0.7, color=c, alpha=0.7)
            a.plot(tg, -sig3, "-", lw=0.7, color=c, alpha=0.7)
            rej = ~acc
            if rej.any():
                a.plot(tt[rej], r["innovation"][rej, i], "x", ms=5, color=_REJECT_COLOR,
                       label="rejected" if i == 0 else None)
        a.set_ylabel(f"{kind}\ninnovation")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="upper left", ncol=4, title="lines: ±3√S", title_fontsize=7)
        b = axs[row, 1]
        v = r["nis"].copy()
        miss = ~np.isfinite(v)
        if miss.any() and r["dim"]:
            v[miss] = nis(r["innovation"][miss], r["innovation_var"][miss])
        m = keep & acc
        b.semilogy(tt[m], np.maximum(v[m], 1e-6), ".", ms=2.5, color="C0", label="NIS (accepted)")
        if (~acc).any():
            b.semilogy(tt[~acc], np.maximum(v[~acc], 1e-6), "x", ms=5, color=_REJECT_COLOR, label="rejected")
        dof = max(r["dim"], 1)
        lo, hi = stats.chi2.ppf([0.025, 0.975], dof)
        b.axhline(hi, color="k", ls="--", lw=0.8, label=f"95 % χ²({dof})")
        b.axhline(lo, color="k", ls="--", lw=0.8)
        b.axhline(dof, color="0.5", ls=":", lw=0.8)
        b.set_ylabel("NIS")
        b.grid(True, alpha=0.3, which="both")
        b.legend(fontsize=7, loc="upper left")
        acc_n = int(acc.sum())
        b.set_title(f"{kind}: {acc_n}/{n} accepted", fontsize=9)
    axs[-1, 0].set_xlabel(_time_label(t0))
    axs[-1, 1].set_xlabel(_time_label(t0))
    fig.suptitle(f"Innovations and NIS{': ' + log.name if log.name else ''}")
    return _finish(fig, path)


def plot_error_cdf(series, path=None, title: str = "Horizontal error CDF") -> Figure:
    """Empirical CDF of the horizontal error of one or several series.

    Parameters
    ----------
    series : ErrorSeries, or dict of name -> ErrorSeries or array of e_h [m]
    """
    if isinstance(series, ErrorSeries):
        series = {series.name: series}
    fig = _new_figure(7.5, 5.0)
    ax = fig.subplots()
    cmap = matplotlib.colormaps["tab20"] if len(series) > 10 else None
    for k, (name, e) in enumerate(series.items()):
        color = cmap(k % 20) if cmap is not None else f"C{k}"
        x = np.sort(np.asarray(e.e_h if isinstance(e, ErrorSeries) else e, dtype=float))
        x = x[np.isfinite(x)]
        if not len(x):
            continue
        p = np.arange(1, len(x) + 1) / len(x)
        c50, c95 = np.percentile(x, [50.0, 95.0])
        ax.step(x, p * 100.0, where="post", color=color, lw=1.3,
                label=f"{name} (CEP50 {c50:.2f} m, CEP95 {c95:.2f} m)")
    ax.axhline(50, color="0.5", ls=":", lw=0.8)
    ax.axhline(95, color="0.5", ls=":", lw=0.8)
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_xlim(left=0.0)                  # errors are magnitudes: no negative decades
    ax.set_xlabel("horizontal error [m]")
    ax.set_ylabel("share of epochs [%]")
    ax.set_ylim(0, 100.5)
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title)
    return _finish(fig, path)


def plot_uncertainty(solution: Trajectory, outages=None, t0=None, path=None) -> Figure:
    """The solution's own 3-sigma uncertainty against time (for runs without a reference).

    Panels: horizontal ``3 sqrt(sN^2 + sE^2)`` and vertical ``3 sD`` position sigma [m]
    (``std["pos_ned"]`` or ``"pos"``); attitude 3-sigma [deg] of the misalignment angles
    (``std["att"]``) or Euler angles (``std["rpy"]``) when present.
    """
    s = None
    for key in ("pos_ned", "pos", "position"):
        if key in solution.std:
            s = np.asarray(solution.std[key], dtype=float)
            break
    if s is None or s.ndim != 2 or s.shape[1] != 3:
        raise ValueError("the solution has no (N, 3) position sigmas")
    a = None
    alab = ""
    for key, lab in (("att", ("north", "east", "down (heading)")), ("rpy", ("roll", "pitch", "yaw"))):
        if key in solution.std:
            a = np.asarray(solution.std[key], dtype=float) * RAD2DEG
            alab = lab
            break
    t0 = float(solution.t[0]) if t0 is None else t0
    tt = solution.t - t0
    fig = _new_figure(9.0, 6.0 if a is not None else 4.0)
    axs = np.atleast_1d(fig.subplots(2 if a is not None else 1, 1, sharex=True))
    ax = axs[0]
    _shade_outages(ax, outages, t0)
    ax.plot(tt, 3.0 * np.hypot(s[:, 0], s[:, 1]), color="C0", lw=1.2, label="3σ horizontal")
    ax.plot(tt, 3.0 * s[:, 2], color="C2", lw=1.0, label="3σ vertical")
    ax.set_ylabel("position 3σ [m]")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    if a is not None:
        b = axs[1]
        _shade_outages(b, outages, t0, label=False)
        for i in range(3):
            b.plot(tt, 3.0 * a[:, i], color=f"C{i + 3}", lw=1.0, label=f"3σ {alab[i]}")
        b.set_ylabel("attitude 3σ [deg]")
        b.set_yscale("log")
        b.grid(True, alpha=0.3, which="both")
        b.legend(fontsize=8, loc="upper left")
    axs[-1].set_xlabel(_time_label(t0))
    fig.suptitle(f"Solution uncertainty (no reference): {solution.source}")
    return _finish(fig, path)
