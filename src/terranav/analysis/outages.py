"""GNSS outages: schedules, explicit intervals, specification strings, and the per-outage
metrics of METRICS.md (distance, error at the end, maximum, percent of distance)."""

from __future__ import annotations

import math

import numpy as np

from .compare import ErrorSeries, _rms


# --------------------------------------------------------------------------------------
# outages
# --------------------------------------------------------------------------------------
def outage_schedule(t_start: float, t_end: float, every: float = 180.0, length: float = 60.0,
                    first: float = 30.0) -> list[tuple[float, float]]:
    """Periodic GNSS outages: ``[t_start + first + k*every, ... + length]``.

    Only complete outages (ending at or before ``t_end``) are returned.

    Parameters
    ----------
    t_start, t_end : float
        Span of the data [s] (absolute, on the data's time base).
    every : float
        Period between outage starts [s].
    length : float
        Outage length [s].
    first : float
        Start of the first outage after ``t_start`` [s].

    Returns
    -------
    list of (t0, t1)
    """
    if not (every > 0 and length > 0 and first >= 0):
        raise ValueError(f"outage schedule needs every > 0, length > 0, first >= 0; got every={every}, "
                         f"length={length}, first={first}")
    if length > every:
        raise ValueError(f"outage length {length} s exceeds the period {every} s")
    from ..config import MAX_OUTAGE_INTERVALS

    span = t_end - t_start - first - length
    count = math.floor(span / every) + 1 if span >= -1e-9 and math.isfinite(span) else 0
    if count > MAX_OUTAGE_INTERVALS:
        raise ValueError(f"every={every:g} s gives {count} outages over {t_end - t_start:.0f} s; at most "
                         f"{MAX_OUTAGE_INTERVALS} (a longer period)")
    out = []
    k = 0
    while True:
        t0 = t_start + first + k * every
        if t0 + length > t_end + 1e-9:
            break
        out.append((float(t0), float(t0 + length)))
        k += 1
    return out


def outage_intervals(intervals, t_start: float = 0.0) -> list[tuple[float, float]]:
    """Explicit outages given as ``(start, length)`` pairs relative to ``t_start``.

    Parameters
    ----------
    intervals : sequence of (float, float)
        ``(start offset [s], length [s])``, e.g. ``[(30, 60)]`` for a 60 s outage 30 s
        after the start of the data.
    t_start : float
        Time of the start of the data on its own time base.

    Returns
    -------
    list of (t0, t1), sorted; overlapping outages raise ``ValueError``.
    """
    from ..config import MAX_OUTAGE_INTERVALS

    intervals = list(intervals)
    if len(intervals) > MAX_OUTAGE_INTERVALS:
        raise ValueError(f"{len(intervals)} outages; at most {MAX_OUTAGE_INTERVALS}")
    out = []
    for item in intervals:
        s, length = (float(v) for v in item)
        if not (math.isfinite(s) and math.isfinite(length)):
            raise ValueError(f"outage start and length must be finite, got {s}:{length}")
        if not length > 0:
            raise ValueError(f"outage length must be positive, got {length}")
        out.append((t_start + s, t_start + s + length))
    out.sort()
    for (a0, a1), (b0, _) in zip(out, out[1:]):
        if b0 < a1:
            raise ValueError(f"outages overlap: [{a0}, {a1}] and one starting at {b0}")
    return out


def parse_outages(spec: str, t_start: float, t_end: float) -> list[tuple[float, float]]:
    """Parse an outage specification string.

    ``"every=180,length=60,first=30"`` (periodic, any key may be omitted and takes the
    :func:`outage_schedule` default) or ``"30:60,200:90"`` (``start:length`` pairs
    relative to ``t_start``); an empty string gives no outage.
    """
    parsed = split_outage_spec(spec)
    if parsed is None:
        return []
    if isinstance(parsed, dict):
        return outage_schedule(t_start, t_end, **parsed)
    return outage_intervals(parsed, t_start)


def split_outage_spec(spec: str):
    """The parts of an outage specification string (:func:`parse_outages`), without
    times: ``None`` (no outage: empty or ``"none"``), a dict of the periodic keys given
    (``every``, ``length``, ``first``, floats) or a list of ``(start, length)`` pairs.
    Raises ``ValueError`` naming the part that is wrong."""
    spec = spec.strip()
    if not spec or spec.lower() == "none":
        return None
    if "=" in spec:
        kw = {}
        for part in spec.split(","):
            key, _, val = part.partition("=")
            key = key.strip()
            if key not in ("every", "length", "first"):
                raise ValueError(f"unknown outage key '{key}' (expected every, length, first)")
            try:
                kw[key] = float(val)
            except ValueError:
                raise ValueError(f"outage {key}: '{val}' is not a number") from None
        return kw
    pairs = []
    for part in spec.split(","):
        a, sep, b = part.partition(":")
        if not sep:
            raise ValueError(f"outage '{part}': expected start:length")
        try:
            pairs.append((float(a), float(b)))
        except ValueError:
            raise ValueError(f"outage '{part}': start and length must be numbers") from None
    return pairs


def _interp_point(t, tk, y):
    return np.array([np.interp(t, tk, y[:, j]) for j in range(y.shape[1])])


def outage_metrics(errors: ErrorSeries, outages) -> dict:
    """Per-outage metrics and their RMS (METRICS.md).

    For each outage ``[t0, t1]`` (``t1 = t0 + L``):

    * ``distance_m``: horizontal reference path length over the outage, the reference
      interpolated linearly at ``t0`` and ``t1`` (the boundaries) when they fall between epochs;
    * ``horizontal_error_end_m``: ``e_h`` at the last epoch ``<= t1``;
    * ``horizontal_error_max_m``: max ``e_h`` over the epochs in ``[t0, t1]``;
    * ``percent``: max / distance * 100;
    * ``covered``: whether the compared epochs span the whole outage (else the figures are
      over the covered part only);
    * ``horizontal_sigma_end_m``: the solution's own stated horizontal 1-sigma at that last
      epoch, ``sqrt(sigma_N^2 + sigma_E^2)`` (the RMS of ``e_h`` a consistent filter has;
      NaN when the solution carries no position sigma).

    Returns
    -------
    dict
        ``outages`` (list of dicts with ``start_s``, ``length_s``, ``end_s`` and the above),
        ``outage_horizontal_error_max_rms_m`` (RMS over outages of the per-outage maxima),
        ``outage_horizontal_error_end_rms_m``, ``outage_percent_mean`` and ``outage_percent_max``
        (NaN when no outage has an epoch).
    """
    t = errors.t
    rows = []
    for t0, t1 in outages:
        t0 = float(t0)
        t1 = float(t1)
        m = (t >= t0) & (t <= t1)
        row = {"start_s": t0, "length_s": t1 - t0, "end_s": t1}
        if not m.any():
            row.update(distance_m=float("nan"), horizontal_error_end_m=float("nan"),
                       horizontal_error_max_m=float("nan"), percent=float("nan"), covered=False,
                       horizontal_sigma_end_m=float("nan"))
            rows.append(row)
            continue
        pts = errors.ref_ned[m, :2]
        if t[0] < t0 < t[m][0]:
            pts = np.vstack([_interp_point(t0, t, errors.ref_ned[:, :2]), pts])
        if t[m][-1] < t1 < t[-1]:
            pts = np.vstack([pts, _interp_point(t1, t, errors.ref_ned[:, :2])])
        dist = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        eh = errors.e_h[m]
        emax = float(eh.max())
        sp = errors.std.get("pos")
        sig_end = float(np.hypot(*sp[m][-1, :2])) if sp is not None else float("nan")
        row.update(distance_m=dist, horizontal_error_end_m=float(eh[-1]), horizontal_error_max_m=emax,
                   percent=emax / dist * 100.0 if dist > 0 else float("nan"),
                   covered=bool(t[0] <= t0 and t[-1] >= t1), horizontal_sigma_end_m=sig_end)
        rows.append(row)
    maxima = np.array([r["horizontal_error_max_m"] for r in rows], dtype=float)
    ends = np.array([r["horizontal_error_end_m"] for r in rows], dtype=float)
    pct = np.array([r["percent"] for r in rows], dtype=float)
    ok = np.isfinite(maxima)
    okp = np.isfinite(pct)
    return {
        "outages": rows,
        "outage_horizontal_error_max_rms_m": _rms(maxima[ok]),
        "outage_horizontal_error_end_rms_m": _rms(ends[ok]),
        "outage_percent_mean": float(np.mean(pct[okp])) if okp.any() else float("nan"),
        "outage_percent_max": float(np.max(pct[okp])) if okp.any() else float("nan"),
    }
