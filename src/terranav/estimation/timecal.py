"""Temporal calibration: the time offset between the IMU and the aiding sensors,
estimated from the data.

Real logs stamp the IMU late or early by tens of milliseconds relative to the GNSS
receiver (and the reference): buffering in the IMU, a filter inside the sensor, a
serial link, a clock that is not disciplined. An IMU that lags by ``tau`` turns every
yaw rate ``w`` into a heading error ``w * tau`` (0.55 deg at 10 deg/s and 55 ms) and
every acceleration into a velocity error; in a filter these errors are systematic and
cost more than any noise term.

Method: likelihood profile
--------------------------
For a candidate offset ``tau`` the IMU is re-timed (:func:`apply_offset`) and the
integration filter is run over the record; the innovations ``y_k`` of the aiding
updates and their covariances ``S_k`` give the negative log-likelihood of the data
under that offset [1]_, [2]_

.. math:: L(\\tau) = \\sum_k y_k^T S_k^{-1} y_k + \\ln \\det S_k .

The offset is the minimiser of :math:`L`: a coarse grid over the search interval, then
a fine grid around the best node, then the vertex of a parabola through the fine
nodes around the minimum. Because :math:`L` is -2 log-likelihood, its curvature gives
the formal 1-sigma: :math:`\\sigma = \\sqrt{2 / L''}` (the offset where ``L`` rises
by 1). Runs take a fraction of a second per ten minutes of 100 Hz data, so a full
profile over +-0.2 s costs seconds.

The profile can re-time all IMU channels (IMU-to-aiding latency) or the gyros only
(a gyro-versus-accelerometer skew inside the IMU).

Sign convention
---------------
``offset_s`` is the IMU's latency: a sample stamped ``t`` was measured at ``t -
offset_s`` on the aiding sensors' time base. A positive offset means the IMU lags.

References
----------
.. [1] P. S. Maybeck, *Stochastic Models, Estimation and Control*, vol. 2, ch. 10
   (parameter identification from the innovation likelihood), Academic Press, 1982.
.. [2] J. Rehder et al., "Extending kalibr: calibrating the extrinsics of multiple
   IMUs and of individual axes", ICRA 2016 (temporal offsets by maximum likelihood).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..analysis.evaluate import innovation_neg2ll as _neg2ll
from ..core.exceptions import InputError
from ..core.filter_config import FilterConfig
from ..engine.navigator import Navigator
from ..core.types import GnssData, ImuData, OdometerData

__all__ = ["TimeOffsetResult", "apply_offset", "estimate_time_offset", "innovation_neg2ll"]

CHANNELS = ("all", "gyro", "accel")


def _cumulative(t, y, kind):
    """Cumulative integral of a rate (trapezoid) or of increments, at the stamps ``t``."""
    c = np.zeros_like(y)
    if kind == "rate":
        c[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t)[:, None], axis=0)
    else:
        c[1:] = np.cumsum(y[1:], axis=0)   # increment k covers (t[k-1], t[k]]
    return c


def _retime(t, y, kind, offset_s):
    """Channel ``y`` re-timed: the value belonging to true time ``t`` is the raw sample
    stamped ``t + offset_s``. Rates are interpolated linearly; increments through their
    cumulative sum so that the integral is preserved. Samples beyond the record's ends
    hold the end values (rates) or the mean increment rate (increments)."""
    ts = t + offset_s
    if kind == "rate":
        return np.column_stack([np.interp(ts, t, y[:, i]) for i in range(y.shape[1])])
    c = _cumulative(t, y, kind)
    dt = np.diff(t)
    # extrapolate the cumulative curve linearly with the mean rate of the first/last second
    out = np.empty_like(y)
    cs = np.empty_like(y)
    for i in range(y.shape[1]):
        cs[:, i] = np.interp(ts, t, c[:, i])
        lo = ts < t[0]
        hi = ts > t[-1]
        if lo.any() or hi.any():
            n = max(2, min(len(t) - 1, int(round(1.0 / max(np.median(dt), 1e-9)))))
            r0 = (c[n, i] - c[0, i]) / (t[n] - t[0])
            r1 = (c[-1, i] - c[-1 - n, i]) / (t[-1] - t[-1 - n])
            cs[lo, i] = c[0, i] + r0 * (ts[lo] - t[0])
            cs[hi, i] = c[-1, i] + r1 * (ts[hi] - t[-1])
    out[0] = y[0]
    out[1:] = np.diff(cs, axis=0)
    return out


def apply_offset(imu: ImuData, offset_s: float, channels: str = "all") -> ImuData:
    """The IMU record re-timed onto the aiding time base, on its own sample stamps.

    Parameters
    ----------
    imu : ImuData (rates or increments).
    offset_s : IMU latency [s] (module docstring: positive = the IMU lags).
    channels : ``"all"``, ``"gyro"`` or ``"accel"`` -- which channels to re-time.

    Returns
    -------
    ImuData with the same stamps ``imu.t``; the selected channels hold what was
    measured at those instants. Keeping the stamps keeps the solution's epochs on the
    input's time base.
    """
    if channels not in CHANNELS:
        raise InputError(f"channels must be one of {CHANNELS}, got {channels!r}", field="channels")
    if not np.isfinite(offset_s) or abs(offset_s) > 10.0:
        raise InputError(f"time offset must be finite and within +-10 s, got {offset_s!r}", field="offset_s")
    if offset_s == 0.0:
        return imu
    gyro = imu.gyro if channels == "accel" else _retime(imu.t, imu.gyro, imu.kind, offset_s)
    accel = imu.accel if channels == "gyro" else _retime(imu.t, imu.accel, imu.kind, offset_s)
    return ImuData(imu.t, gyro, accel, kind=imu.kind, time_base=imu.time_base)


def innovation_neg2ll(updates, kinds=None) -> tuple[float, int]:
    """-2 log-likelihood (without the constant) of the processed updates of a run
    (:func:`terranav.analysis.evaluate.innovation_neg2ll`), optionally of the event type codes
    ``kinds`` only.

    Returns (value, number of updates used).
    """
    sel = np.ones(len(updates.t), bool) if kinds is None else np.isin(updates.kind, list(kinds))
    return _neg2ll(updates.nis[sel], updates.innovation_var[sel])


@dataclass
class TimeOffsetResult:
    """Outcome of :func:`estimate_time_offset`.

    Attributes
    ----------
    offset_s : estimated IMU latency [s] (apply it with :func:`apply_offset`).
    std_s : formal 1-sigma from the profile's curvature [s] (``inf`` if the profile is
        flat or not convex at the minimum).
    method : ``"likelihood-profile"``.
    channels : which IMU channels were re-timed.
    grid_s, neg2ll : every evaluated offset and its -2 log-likelihood (sorted by offset).
    n_updates : aiding updates in each evaluation.
    at_bound : True when the minimum lies on the edge of the search interval (widen it).
    gain : ``neg2ll(0) - neg2ll(offset)`` -- how much the data prefer the offset.
    """

    offset_s: float
    std_s: float
    method: str
    channels: str
    grid_s: np.ndarray
    neg2ll: np.ndarray
    n_updates: int
    at_bound: bool
    gain: float
    info: dict = field(default_factory=dict)

    def summary(self) -> str:
        flag = " (at the search bound: widen it)" if self.at_bound else ""
        return (f"IMU time offset {1e3 * self.offset_s:+.1f} ms +- {1e3 * self.std_s:.1f} ms "
                f"({self.method}, {self.channels} channels, {len(self.grid_s)} runs, "
                f"-2 log L lower by {self.gain:.1f} than at zero){flag}")

    def to_dict(self) -> dict:
        return {"offset_s": self.offset_s, "std_s": self.std_s, "method": self.method,
                "channels": self.channels, "runs": int(len(self.grid_s)), "gain": self.gain,
                "at_bound": self.at_bound, "n_updates": self.n_updates}


def _parabola_vertex(x, y):
    """Vertex and curvature (second derivative) of the least-squares parabola."""
    A = np.column_stack([x**2, x, np.ones_like(x)])
    (a, b, _c), *_ = np.linalg.lstsq(A, y, rcond=None)
    if a <= 0:
        return None, 0.0
    return -b / (2 * a), 2 * a


def estimate_time_offset(imu: ImuData, gnss: GnssData | None, nav0, cfg: FilterConfig | None = None, *,
                         odometer: OdometerData | None = None, gnss_mask=None,
                         search_s: tuple[float, float] = (-0.2, 0.2), coarse_step_s: float = 0.01,
                         fine_step_s: float = 0.002, channels: str = "all",
                         kinds=None, fit_rise: float | None = None) -> TimeOffsetResult:
    """Estimate the IMU latency relative to the aiding sensors by the likelihood profile.

    Parameters
    ----------
    imu : the IMU record.
    gnss, odometer : aiding streams on their own time base (at least one).
    nav0 : initial navigation state at ``imu.t[0]`` (``ins.nav_from``; from an alignment
        or a reference), or a callable ``nav0(offset_s) -> state`` for an initial state
        some of whose parts share the IMU's clock and so move with the candidate offset
        (e.g. the OXTS velocity of a KITTI reference, which agrees with the OXTS
        accelerations at zero lag while its position and attitude lead them:
        :func:`terranav.experiments.kitti.reference_nav0`).
    cfg : filter configuration of the run (the smoother is switched off for the profile,
        and so is a time-offset state, which would compete with the profile).
    gnss_mask : fixes to use (outages excluded from the profile as from the run).
    search_s : interval of candidate offsets [s].
    coarse_step_s, fine_step_s : grid spacings [s].
    channels : ``"all"`` (IMU-to-aiding latency), ``"gyro"`` (gyro skew relative to the
        accelerometers and the aiding).
    kinds : event type codes whose innovations enter the likelihood (default: every
        processed update).
    fit_rise : None (default) or a rise of ``-2 log L`` above its minimum. ``None``: the
        vertex of a parabola through the fine nodes within +-3 steps of the best one. A
        number: through every evaluated node (coarse and fine) whose ``-2 log L`` is within
        ``fit_rise`` of the minimum -- robust when the profile is flat and bumpy at the
        fine-grid scale (sparse fixes: the fine nodes then differ by less than the run-to-run
        roughness and the local parabola has no meaningful vertex). ``fit_rise = 9``
        covers about +-3 sigma of a quadratic profile.

    Returns
    -------
    TimeOffsetResult
    """
    if gnss is None and odometer is None:
        raise InputError("time-offset estimation needs an aiding stream (GNSS or odometer)", field="gnss")
    lo, hi = float(search_s[0]), float(search_s[1])
    if not (hi > lo) or coarse_step_s <= 0 or fine_step_s <= 0:
        raise InputError(f"bad search interval {search_s!r} or steps", field="search_s")
    base = cfg or FilterConfig()
    run_cfg = replace(base, smoother=False, estimate_time_offset=False)
    navigator = Navigator(run_cfg)
    nav0_of = nav0 if callable(nav0) else (lambda _tau: nav0)
    cache: dict[float, tuple[float, int]] = {}

    def evaluate(tau):
        key = round(float(tau), 9)
        if key not in cache:
            sol = navigator.run(apply_offset(imu, key, channels), nav0_of(key), gnss=gnss, odometer=odometer,
                                gnss_mask=gnss_mask)
            cache[key] = innovation_neg2ll(sol.updates, kinds)
        return cache[key][0]

    coarse = np.arange(lo, hi + 0.5 * coarse_step_s, coarse_step_s)
    vals = np.array([evaluate(x) for x in coarse])
    i = int(np.argmin(vals))
    c = coarse[i]
    fine = np.arange(max(lo, c - coarse_step_s), min(hi, c + coarse_step_s) + 0.5 * fine_step_s, fine_step_s)
    fvals = np.array([evaluate(x) for x in fine])
    j = int(np.argmin(fvals))
    # parabola through the fine nodes within +-3 steps of the best one
    sel = np.abs(fine - fine[j]) <= 3.0 * fine_step_s + 1e-12
    vertex, curv = _parabola_vertex(fine[sel] - fine[j], fvals[sel])
    best = float(fine[j])
    std = float("inf")
    if vertex is not None and abs(vertex) <= 3.0 * fine_step_s:
        best = float(fine[j] + vertex)
        std = float(np.sqrt(2.0 / curv)) if curv > 0 else float("inf")
    if fit_rise is not None:
        if not (np.isfinite(fit_rise) and fit_rise > 0):
            raise InputError(f"fit_rise must be a positive number, got {fit_rise!r}", field="fit_rise")
        nodes = np.array(sorted(cache))
        ll = np.array([cache[g][0] for g in nodes])
        sel = ll <= ll.min() + fit_rise
        best, std = float(nodes[np.argmin(ll)]), float("inf")
        if sel.sum() >= 3:
            x0 = float(nodes[np.argmin(ll)])
            vertex, curv = _parabola_vertex(nodes[sel] - x0, ll[sel])
            span = (nodes[sel].min() - x0, nodes[sel].max() - x0)
            if vertex is not None and span[0] <= vertex <= span[1]:
                best = float(x0 + vertex)
                std = float(np.sqrt(2.0 / curv))
    at_bound = bool(i == 0 or i == len(coarse) - 1)
    zero = evaluate(0.0)
    evaluate(best)
    n_upd = cache[round(best, 9)][1]
    grid = np.array(sorted(cache))
    ll = np.array([cache[g][0] for g in grid])
    return TimeOffsetResult(best, std, "likelihood-profile", channels, grid, ll, n_upd, at_bound,
                            float(zero - np.min(ll)),
                            info={"search_s": (lo, hi), "coarse_step_s": coarse_step_s,
                                  "fine_step_s": fine_step_s, "fit_rise": fit_rise})
