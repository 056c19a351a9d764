"""The METRICS.md figures of a solution that arrives a block at a time (issue #16: long
logs in bounded memory): :class:`StreamingMetrics`.

The solution and the reference are fed in time order, each in blocks of any size
(``add_reference`` up to the end of a solution block, then ``add_solution``); every
reference epoch inside the solution's span is compared when the solution block that
reaches it arrives (:func:`compare` on the block,
with the previous block's last solution row in front, so the interpolation across block
boundaries is that of one call). What the figures need is kept:

* sums, maxima and the last value for the RMSE / mean / max / final figures, the NEES
  means and the shares inside the bounds;
* the horizontal errors in a spill file (float64, in ``spill_dir``) for the CEP percentiles, found exactly in two passes over it (:func:`spill_percentile`);
* a window of the last epochs for the KITTI relative error (as long as the longest segment,
  800 m of reference path), whose segments are evaluated once their end is known (their
  errors summed per segment length);
* the reference rows around every GNSS fix for the GNSS input figures.

:meth:`StreamingMetrics.result` returns the dict of :func:`terranav.analysis.metrics.metrics`
with the same keys and values (sums in another order: equal to about 1e-12 relative; the
maxima, percentiles and counts exactly). Not supported: outages and the
constant-offset window (their figures need the errors around each window: use the in-memory
run).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.rotation import quat_to_dcm
from ..core.types import GnssData, Trajectory
from ..core.units import RAD2DEG
from .compare import compare
from .metrics import KITTI_LENGTHS_M, attitude_products, gnss_metrics, segment_errors
from .nees_nis import chi2_bounds, nees

__all__ = ["StreamingMetrics", "spill_percentile", "take_rows", "concat_rows"]

_READ = 1 << 18


def take_rows(tr: Trajectory, sl) -> Trajectory:
    """Rows ``sl`` (slice or index array) of a trajectory, with its std and extra columns."""
    n = len(tr.t)
    std = {k: np.asarray(v)[sl] for k, v in tr.std.items() if np.shape(v)[:1] == (n,)}
    extra = {k: np.asarray(v)[sl] for k, v in tr.extra.items() if np.shape(v)[:1] == (n,)}
    return Trajectory(tr.t[sl], tr.lla[sl], tr.v_n[sl], tr.rpy[sl], source=tr.source, time_base=tr.time_base,
                      std=std, extra=extra)


def concat_rows(a: Trajectory, b: Trajectory) -> Trajectory:
    """``a`` then ``b`` (the std/extra keys of both)."""
    keys_s = [k for k in a.std if k in b.std]
    keys_e = [k for k in a.extra if k in b.extra]
    return Trajectory(np.r_[a.t, b.t], np.vstack([a.lla, b.lla]), np.vstack([a.v_n, b.v_n]),
                      np.vstack([a.rpy, b.rpy]), source=b.source, time_base=b.time_base,
                      std={k: np.concatenate([np.asarray(a.std[k]), np.asarray(b.std[k])]) for k in keys_s},
                      extra={k: np.concatenate([np.asarray(a.extra[k]), np.asarray(b.extra[k])]) for k in keys_e})


def concat_many(parts) -> Trajectory:
    """:func:`concat_rows` of a list of trajectories in one copy (the same rows and keys as
    folding it pairwise, which copies the rows so far once per part)."""
    parts = list(parts)
    if len(parts) == 1:
        return parts[0]
    keys_s = [k for k in parts[0].std if all(k in p.std for p in parts[1:])]
    keys_e = [k for k in parts[0].extra if all(k in p.extra for p in parts[1:])]
    cat = lambda f: np.concatenate([np.asarray(f(p)) for p in parts])  # noqa: E731
    return Trajectory(cat(lambda p: p.t), cat(lambda p: p.lla), cat(lambda p: p.v_n), cat(lambda p: p.rpy),
                      source=parts[-1].source, time_base=parts[-1].time_base,
                      std={k: cat(lambda p, k=k: p.std[k]) for k in keys_s},
                      extra={k: cat(lambda p, k=k: p.extra[k]) for k in keys_e})


def _lerp(a, b, t):
    """numpy's percentile interpolation (``method="linear"``), written out."""
    d = b - a
    return b - d * (1.0 - t) if t >= 0.5 else a + d * t


def spill_percentile(path, n: int, qs, bins: int = 1 << 16) -> list[float]:
    """Percentiles ``qs`` (numpy's default linear method) of the ``n`` float64 values in the
    raw file ``path``, exactly, reading it in bounded blocks.

    Pass 1 counts the values per bin of [min, max]; pass 2 keeps only those in the bins that
    hold the needed order statistics, which are then sorted."""
    def blocks():
        with open(path, "rb") as f:
            for a in range(0, n, _READ):
                yield np.fromfile(f, dtype=np.float64, count=min(_READ, n - a))

    lo = math.inf
    hi = -math.inf
    for x in blocks():
        lo = min(lo, float(x.min()))
        hi = max(hi, float(x.max()))
    span = hi - lo

    def bin_of(x):
        if span <= 0:
            return np.zeros(len(x), np.int64)
        return np.minimum(((x - lo) / span * bins).astype(np.int64), bins - 1)

    counts = np.zeros(bins, np.int64)
    for x in blocks():
        counts += np.bincount(bin_of(x), minlength=bins)
    cum = np.cumsum(counts)
    want = {}
    plan = []
    for q in qs:
        vi = (np.float64(q) / 100.0) * (n - 1)
        prev = int(np.floor(vi))
        nxt = min(prev + 1, n - 1)
        plan.append((prev, nxt, float(vi - prev)))
        for r in (prev, nxt):
            want[r] = int(np.searchsorted(cum, r, side="right"))
    sel_bins = np.array(sorted(set(want.values())), np.int64)
    keep = [x[np.isin(bin_of(x), sel_bins)] for x in blocks()]
    vals = np.concatenate(keep) if keep else np.zeros(0)
    b_of = bin_of(vals)
    order = {}
    for b in sel_bins:
        order[int(b)] = np.sort(vals[b_of == b])
    start = np.r_[0, cum[:-1]]

    def stat(r):
        b = want[r]
        return float(order[b][r - start[b]])

    return [float(_lerp(stat(p), stat(q), g)) for p, q, g in plan]


class StreamingMetrics:
    """Accumulate :func:`terranav.analysis.metrics.metrics` over blocks.

    Parameters
    ----------
    name : str
        Label of the solution.
    spill_dir : str or Path
        Folder for the spill of the horizontal errors (removed by :meth:`close`).
    gnss : GnssData, optional
        The fixes used, for the GNSS input figures (``gnss_lever_arm_b`` as in ``metrics``).
    relative, relative_lengths, relative_step, consistency
        As :func:`terranav.analysis.metrics.metrics`.
    """

    def __init__(self, name: str, spill_dir, *, gnss: GnssData | None = None, gnss_lever_arm_b=None,
                 relative: bool = True, relative_lengths=KITTI_LENGTHS_M, relative_step: int = 10,
                 consistency: bool = True, lever_arm_b=None):
        self.name = name
        self.gnss = gnss
        self.gnss_lever = gnss_lever_arm_b
        self.lever = lever_arm_b
        self.relative = relative
        self.lengths = tuple(float(x) for x in relative_lengths)
        self.step = int(relative_step)
        self.consistency = consistency
        self._chi2 = chi2_bounds(3, 1, 0.05)     # the 95 % bounds of one 3-dof NEES value
        self.spill_path = Path(spill_dir) / f"spill_eh_{abs(hash(name)) % 10**8}.f64"
        self._eh = open(self.spill_path, "wb")
        self.lla0 = None
        self._ref = None              # reference rows not yet compared
        self._sol_tail = None         # the last solution row compared (interpolation carry)
        self._ref_last = None         # last reference row seen (1-row Trajectory)
        self._ref_tail2 = None        # the last two reference rows seen
        self.n_ref_outside = 0
        self.n = 0
        self.s = {}
        self.mx = {}
        self.t0 = self.t1 = None
        self.final_eh = float("nan")
        self._d_last = 0.0
        self._ned_last = None
        self.nees = {b: [0.0, 0, 0] for b in ("pos", "vel", "att")}
        self.has_att = self.has_vel = True
        # relative error window
        self._win = None              # dict of arrays: d, ref_ned, sol_ned, M (global index g0)
        self._win_parts = []          # blocks not yet joined to the window
        self._g0 = 0
        self._next_start = 0
        # per segment length: sum of the translation errors, of the rotation errors, count
        self._seg = {L: [0.0, 0.0, 0] for L in self.lengths}
        # reference rows around the GNSS fixes
        self._gnss_rows = []
        self._gnss_next = 0
        self._ref_first = None

    # ------------------------------------------------------------------ input
    def add_reference(self, ref: Trajectory) -> None:
        """The next block of reference rows (time order, strictly increasing, finite)."""
        if self._ref_first is None:
            self._ref_first = take_rows(ref, slice(0, 1))
            self.lla0 = np.asarray(ref.lla[0], float)
        blk = ref if self._ref_tail2 is None else concat_rows(self._ref_tail2, ref)
        self._gnss_brackets(blk, final=False)
        self._ref_tail2 = take_rows(blk, slice(max(len(blk.t) - 2, 0), len(blk.t)))
        self._ref_last = take_rows(ref, slice(len(ref.t) - 1, len(ref.t)))
        self._ref = ref if self._ref is None else concat_rows(self._ref, ref)

    def add_solution(self, sol: Trajectory) -> None:
        """The next block of solution rows (time order). The reference must have been
        given up to this block's last epoch (or to its end) before."""
        first = self._sol_tail is None
        ref = self._ref
        if ref is not None and first:
            # reference epochs before the solution's first epoch are outside its span
            nb = int(np.searchsorted(ref.t, sol.t[0], side="left"))
            if nb:
                self.n_ref_outside += nb
                ref = take_rows(ref, slice(nb, None))
        if ref is not None:
            k = int(np.searchsorted(ref.t, sol.t[-1], side="right"))
            if k > 0:
                rk = take_rows(ref, slice(0, k))
                # the previous row is needed only to interpolate at epochs before this
                # block's first; reference epochs that are this block's own are its rows
                # (what one compare of the whole run does: no interpolation at the knots)
                own = k == len(sol.t) and bool(np.array_equal(rk.t, sol.t))
                sol_all = sol if first or own else concat_rows(self._sol_tail, sol)
                e = compare(sol_all, rk, self.lever, lla0=self.lla0, name=self.name)
                self._accumulate(e)
                ref = take_rows(ref, slice(k, None))
            ref = ref if len(ref.t) else None
        self._ref = ref
        self._sol_tail = take_rows(sol, slice(len(sol.t) - 1, len(sol.t)))

    def _add(self, key, v):
        self.s[key] = self.s.get(key, 0.0) + float(np.sum(v))

    def _max(self, key, v):
        if len(v):
            self.mx[key] = max(self.mx.get(key, -math.inf), float(np.max(v)))

    def _accumulate(self, e) -> None:
        m = len(e.t)
        if self.t0 is None:
            self.t0 = float(e.t[0])
        self.t1 = float(e.t[-1])
        self.n += m
        self._eh.write(np.ascontiguousarray(e.e_h, np.float64).tobytes())
        self._add("eh2", e.e_h * e.e_h)
        self._add("eh", e.e_h)
        self._max("eh", e.e_h)
        self._add("n2", e.ned[:, 0] ** 2)
        self._add("e2", e.ned[:, 1] ** 2)
        self._add("v2", e.e_v * e.e_v)
        self._max("av", np.abs(e.e_v))
        self.final_eh = float(e.e_h[-1])
        self.has_vel &= e.vel is not None
        self.has_att &= e.att is not None
        if e.vel is not None:
            for i in range(3):
                self._add(f"vel{i}", e.vel[:, i] ** 2)
            hv = np.hypot(e.vel[:, 0], e.vel[:, 1])
            self._add("velh", hv * hv)
        if e.att is not None:
            a = e.att * RAD2DEG
            for i in range(3):
                self._add(f"att{i}", a[:, i] * a[:, i])
                self._max(f"att{i}", np.abs(a[:, i]))
        # path length, continued from the previous block (the same sequential sums)
        if self._ned_last is None:
            steps = np.linalg.norm(np.diff(e.ref_ned, axis=0), axis=1)
            d = np.concatenate([[0.0], np.cumsum(steps)])
        else:
            steps = np.linalg.norm(np.diff(np.vstack([self._ned_last, e.ref_ned]), axis=0), axis=1)
            d = np.cumsum(np.r_[self._d_last, steps])[1:]
        self._d_last = float(d[-1])
        self._ned_last = e.ref_ned[-1].copy()
        if self.consistency:
            lo, hi = self._chi2
            for b in ("pos", "vel", "att"):
                try:
                    v = nees(e, b)
                except ValueError:
                    continue
                v = v[np.isfinite(v)]
                acc = self.nees[b]
                acc[0] += float(np.sum(v))
                acc[1] += len(v)
                acc[2] += int(((v >= lo) & (v <= hi)).sum())
        if self.relative and e.q_sol is not None and e.q_ref is not None:
            self._relative_add(d, e)

    # ------------------------------------------------------------------ relative error
    def _relative_add(self, d, e) -> None:
        M = attitude_products(quat_to_dcm(e.q_sol), quat_to_dcm(e.q_ref))
        blk = {"d": d, "ref": e.ref_ned, "sol": e.sol_ned, "M": M}
        self._win_parts.append(blk)
        if not self._resolvable():
            return                    # no segment can end yet (a standstill): no copy
        self._join_window()
        self._relative_segments(final=False)

    def _resolvable(self) -> bool:
        """Whether the next start's longest segment ends inside the window."""
        parts = self._win_parts
        if self._win is not None:
            parts = [self._win] + parts
        first = parts[0]["d"]
        i = self._next_start - self._g0
        if i >= len(first):
            return True
        return parts[-1]["d"][-1] > first[i] + max(self.lengths)

    def _join_window(self) -> None:
        parts = ([self._win] if self._win is not None else []) + self._win_parts
        self._win_parts = []
        if parts:
            self._win = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _relative_segments(self, final: bool) -> None:
        w = self._win
        if w is None:
            return
        d = w["d"]
        n = len(d)
        g_end = self._g0 + n
        starts = np.arange(self._next_start, g_end, self.step)
        if not len(starts):
            return
        sl = starts - self._g0
        if final:
            done = np.ones(len(sl), bool)
        else:
            done = np.searchsorted(d, d[sl] + max(self.lengths), side="right") < n
            # d is nondecreasing: the resolved starts are a prefix
            done = np.cumprod(done).astype(bool)
        i_all = sl[done]
        if len(i_all):
            M = w["M"]
            Mf = M.reshape(n, 9)
            for L in self.lengths:
                j = np.searchsorted(d, d[i_all] + L, side="right")
                ok = j < n
                i = i_all[ok]
                j = j[ok]
                if len(i) == 0:
                    continue
                te, re = segment_errors(w["ref"], w["sol"], M, Mf, i, j, L)
                acc = self._seg[L]
                acc[0] += float(np.sum(te))
                acc[1] += float(np.sum(re))
                acc[2] += len(te)
        n_done = int(done.sum())
        self._next_start = int(starts[n_done]) if n_done < len(starts) else int(starts[-1]) + self.step
        cut = min(self._next_start, g_end) - self._g0
        if cut > 0 and not final:
            self._win = {k: v[cut:] for k, v in w.items()}
            self._g0 += cut

    # ------------------------------------------------------------------ GNSS fixes
    def _gnss_brackets(self, blk: Trajectory, final: bool) -> None:
        """Keep the reference rows that bracket the fixes up to the last epoch of ``blk``
        (the new rows with the last two of the previous block in front); a fix on that
        last epoch waits for the next block (or the end), so that its bracket is the one of
        the whole record."""
        g = self.gnss
        if g is None or len(blk.t) < 2:
            return
        tb = blk.t
        tg = g.t
        a = self._gnss_next
        b = int(np.searchsorted(tg, tb[-1], side="right" if final else "left"))
        if b > a:
            k = np.clip(np.searchsorted(tb, tg[a:b], side="right") - 1, 0, len(tb) - 2)
            idx = np.unique(np.concatenate([k, k + 1]))
            self._gnss_rows.append(take_rows(blk, idx))
            self._gnss_next = b

    # ------------------------------------------------------------------ result
    def result(self) -> dict:
        """The metrics dict (as :func:`terranav.analysis.metrics.metrics` without outages)."""
        if self._ref is not None:
            self.n_ref_outside += len(self._ref.t)
            self._ref = None
        if self.n == 0:
            raise ValueError("no reference epoch inside the solution's span")
        self._eh.close()
        n = self.n
        rms = lambda k: math.sqrt(self.s[k] / n)  # noqa: E731
        d_end = self._d_last
        out = {"name": self.name, "epochs": int(n), "reference_epochs_dropped": 0,
               "reference_epochs_outside": int(self.n_ref_outside), "solution_epochs_dropped": 0,
               "t_start_s": self.t0, "t_end_s": self.t1, "duration_s": float(self.t1 - self.t0),
               "distance_m": float(d_end)}
        p50, p95 = spill_percentile(self.spill_path, n, (50.0, 95.0))
        out.update({"horizontal_rmse_m": rms("eh2"), "horizontal_mean_m": self.s["eh"] / n,
                    "horizontal_max_m": self.mx["eh"], "cep50_m": p50, "cep95_m": p95,
                    "north_rmse_m": rms("n2"), "east_rmse_m": rms("e2"), "vertical_rmse_m": rms("v2"),
                    "vertical_max_m": self.mx["av"], "horizontal_error_final_m": self.final_eh})
        out["horizontal_error_final_percent"] = (out["horizontal_error_final_m"] / d_end * 100.0 if d_end > 0
                                                 else float("nan"))
        if self.has_vel:
            for i, ax in enumerate(("north", "east", "down")):
                out[f"velocity_{ax}_rmse_mps"] = rms(f"vel{i}")
            out["velocity_horizontal_rmse_mps"] = rms("velh")
        if self.has_att:
            for i, ax in enumerate(("roll", "pitch", "yaw")):
                out[f"{ax}_rmse_deg"] = rms(f"att{i}")
            for i, ax in enumerate(("roll", "pitch", "yaw")):
                out[f"{ax}_max_deg"] = self.mx[f"att{i}"]
        if self.relative and self.has_att:
            self._join_window()
            self._relative_segments(final=True)
            n_seg = sum(acc[2] for acc in self._seg.values())
            if not n_seg:
                out.update({"relative_translation_error_percent": float("nan"),
                            "relative_rotation_error_deg_per_m": float("nan"), "relative_segments": 0,
                            "relative_translation_error_percent_by_length": {}})
            else:
                out.update({"relative_translation_error_percent":
                            sum(acc[0] for acc in self._seg.values()) / n_seg * 100.0,
                            "relative_rotation_error_deg_per_m":
                            sum(acc[1] for acc in self._seg.values()) / n_seg * RAD2DEG,
                            "relative_segments": int(n_seg),
                            "relative_translation_error_percent_by_length": {
                                L: acc[0] / acc[2] * 100.0 for L, acc in self._seg.items() if acc[2]}})
        if self.consistency:
            lo, hi = chi2_bounds(3, 1, 0.05)
            for b, (s, c, inside) in self.nees.items():
                if c:
                    out[f"nees_{b}_mean"] = s / c
                    out[f"nees_{b}_dof"] = 3
                    out[f"nees_{b}_fraction_inside_95"] = inside / c
        if self.gnss is not None and self._ref_first is not None:
            if self._ref_tail2 is not None:
                self._gnss_brackets(self._ref_tail2, final=True)
            rows = [self._ref_first] + self._gnss_rows + ([self._ref_last] if self._ref_last is not None else [])
            allr = concat_many(rows)
            _, ui = np.unique(allr.t, return_index=True)
            sparse = take_rows(allr, ui)
            out.update(gnss_metrics(self.gnss, sparse, self.gnss_lever, lla0=self.lla0))
        return out

    def close(self) -> None:
        """Remove the spill file and drop the rows kept for the figures (the reference rows
        around the fixes grow with the drive: a second solution, the smoothed one, is
        evaluated while this object is still referenced)."""
        if not self._eh.closed:
            self._eh.close()
        self._gnss_rows = []
        self._ref = None
        self._win = None
        self._win_parts = []
        try:
            self.spill_path.unlink()
        except FileNotFoundError:
            pass
