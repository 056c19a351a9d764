"""The filter over a long log in blocks, in bounded memory (issue #16).

:class:`ChunkedNavigator` runs the resumable compiled loop
(:func:`terranav.engine.filter_kernel.run_filter`) on one block of IMU samples at a time
with the aiding events up to the block's end, and returns that block's solution rows; the
caller writes them and drops them. Only the update log (one row per measurement), the
health rows and, for the smoother, a spill of the forward pass to disk (raw arrays in a
folder the caller names, usually the output's staging folder) grow with the drive.

The smoother (:meth:`ChunkedNavigator.smoothed_blocks`) runs the RTS recursion over the
update epochs backwards, a block of epochs at a time from the spill
(:func:`terranav.core.kalman.rts_error_state` with the carry of the next block), keeps the
smoothed errors of the nodes (n numbers each) and then applies them to the spilled forward
solution a block of IMU samples at a time, with the interpolation of
:meth:`terranav.engine.navigator.Navigator.run` (:func:`navigator.smooth_rows`).

The result equals :meth:`Navigator.run` on the whole log (same kernel calls on the same
samples and events; the tests compare positions to 1e-6 m, forward and smoothed), except:

* increment-type IMU data: gaps are held with the median step of the *first* block
  (the batch run uses the median of the whole record);
* aiding after the last IMU sample is counted, not dropped before the run (it is never
  processed either way).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.exceptions import InputError
from ..core.kalman import rts_error_state
from ..sensors import EVENT_NAMES
from .health import HealthConfig, HealthLog, hold_increments_over_gaps
from .navigator import KernelInputs, Solution, UpdateLog, smooth_rows
from ..core.filter_config import FilterConfig

__all__ = ["ChunkedNavigator", "Block"]

#: update epochs per block of the backward RTS pass
RTS_BLOCK = 256


@dataclass
class Block:
    """The solution rows of one block of IMU samples (forward or smoothed)."""

    t: np.ndarray          #: (M,) IMU epochs [s]
    nav: np.ndarray        #: (M, 10) lat, lon, h, vN, vE, vD, q_bn
    std: np.ndarray        #: (M, 9) sigmas of position (NED m), velocity (m/s), attitude (rad)
    flags: np.ndarray      #: (M,) int64 health bits (``filter_kernel.FL_*``)
    first: int             #: global index of row 0

    def __len__(self):
        return len(self.t)


class _Spill:
    """Append-only arrays on disk (raw files in the spill folder, read back a block at a time)."""

    def __init__(self, path: Path, row_shape: tuple, dtype=np.float64):
        self.path = Path(path)
        self.row_shape = tuple(row_shape)
        self.dtype = np.dtype(dtype)
        self.n = 0
        self.f = open(self.path, "wb")

    def append(self, a: np.ndarray) -> None:
        a = np.ascontiguousarray(a, self.dtype)
        assert a.shape[1:] == self.row_shape
        self.f.write(a.tobytes())
        self.n += len(a)

    def close(self) -> None:
        if not self.f.closed:
            self.f.close()

    def read(self, a: int, b: int) -> np.ndarray:
        """Rows [a, b) read into memory (a read, not a map: no pages of the file stay resident)."""
        self.close()
        if b <= a:
            return np.zeros((0,) + self.row_shape, self.dtype)
        per = int(np.prod(self.row_shape, dtype=np.int64))
        out = np.fromfile(self.path, dtype=self.dtype, count=(b - a) * per, offset=a * per * self.dtype.itemsize)
        return out.reshape((b - a,) + self.row_shape)

    def remove(self) -> None:
        self.close()
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def _update_log_of_blocks(blocks, n: int, names) -> UpdateLog:
    """:meth:`UpdateLog.from_rows` of the kernel's update rows kept per block, one after the
    other, built a column group at a time: the whole table is never copied at once (the
    update rows grow with the drive: issue #16, bounded memory). The same arrays."""
    from .kernel_layout import U_EST, U_NIS, U_OK, U_S, U_T, U_TYPE, U_Y

    def col(a, b=None):
        return np.concatenate([u[:, a] if b is None else u[:, a:b] for u in blocks])

    return UpdateLog(col(U_T), col(U_TYPE).astype(np.int64), col(U_Y, U_Y + 3), col(U_S, U_S + 3), col(U_NIS),
                     col(U_OK) != 0.0, col(U_EST, U_EST + n), col(U_EST + n, U_EST + 2 * n), names)


def _update_log_of_spill(sp: "_Spill", n: int, names, rows: int = 8192) -> UpdateLog:
    """:meth:`UpdateLog.from_rows` of the update rows spilled to ``sp``, read back ``rows``
    at a time into the log's arrays (the table is never in memory twice). The same arrays."""
    from .kernel_layout import U_EST, U_NIS, U_OK, U_S, U_T, U_TYPE, U_Y

    K = sp.n
    w = int(np.prod(sp.row_shape))
    if not sp.f.closed:
        sp.f.flush()
    log = UpdateLog(np.empty(K), np.empty(K, np.int64), np.empty((K, 3)), np.empty((K, 3)), np.empty(K),
                    np.empty(K, bool), np.empty((K, n)), np.empty((K, n)), names)
    for a in range(0, K, rows):
        b = min(K, a + rows)
        u = np.fromfile(sp.path, dtype=np.float64, count=(b - a) * w, offset=a * w * 8).reshape(b - a, w)
        log.t[a:b] = u[:, U_T]
        log.kind[a:b] = u[:, U_TYPE].astype(np.int64)
        log.innovation[a:b] = u[:, U_Y:U_Y + 3]
        log.innovation_var[a:b] = u[:, U_S:U_S + 3]
        log.nis[a:b] = u[:, U_NIS]
        log.accepted[a:b] = u[:, U_OK] != 0.0
        log.estimates[a:b] = u[:, U_EST:U_EST + n]
        log.std[a:b] = u[:, U_EST + n:U_EST + 2 * n]
    return log


class _NodeSpill:
    """The smoothed errors of the update nodes (``e_minus``, ``e_plus``, ``std_nodes``: K rows
    each) on disk, written in any order (the backward pass runs from the end) and read back
    a window at a time, so that they do not stay in memory while the forward spill is
    corrected (issue #16)."""

    def __init__(self, path: Path, K: int, n: int):
        self.path = Path(path)
        self.K, self.n = int(K), int(n)
        self.width = 2 * n + 9
        self.f = open(self.path, "w+b")
        self.f.truncate(self.K * self.width * 8)

    def write(self, a: int, e_minus, e_plus, std_nodes) -> None:
        rows = np.ascontiguousarray(np.hstack([e_minus, e_plus, std_nodes]), np.float64)
        os.pwrite(self.f.fileno(), rows.tobytes(), a * self.width * 8)

    def read(self, a: int, b: int):
        """``(e_minus, e_plus, std_nodes)`` of nodes [a, b)."""
        raw = os.pread(self.f.fileno(), (b - a) * self.width * 8, a * self.width * 8)
        rows = np.frombuffer(raw, np.float64).reshape(b - a, self.width)
        n = self.n
        return (np.ascontiguousarray(rows[:, :n]), np.ascontiguousarray(rows[:, n:2 * n]),
                np.ascontiguousarray(rows[:, 2 * n:]))

    def remove(self) -> None:
        if not self.f.closed:
            self.f.close()
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def _smooth_block(t, nav, std, tu, nodes: _NodeSpill, lay_arr):
    """:func:`navigator.smooth_rows` of one block with only the nodes it needs read from
    ``nodes``: from the last node at or before ``t[0]`` to the one after the node of
    ``t[-1]`` (the first node and the last one kept when the block reaches them, so that
    the rows before the first update and after the last one are those of the whole
    record). The same rows as with all the nodes."""
    K = len(tu)
    u0 = int(np.searchsorted(tu, t[0], side="right")) - 1
    u1 = int(np.searchsorted(tu, t[-1], side="right")) - 1
    a = max(u0, 0)
    b = min(max(u1 + 1, a), K - 1) + 1
    em, ep, sn = nodes.read(a, b)
    return smooth_rows(t, nav, std, tu[a:b], em, ep, sn, lay_arr)


class ChunkedNavigator:
    """:class:`terranav.engine.navigator.Navigator` a block of IMU samples at a time.

    Parameters
    ----------
    config : FilterConfig
        ``output_cov_blocks`` is not supported (the full blocks would be spilled too).
    nav0 : (10,) initial navigation state at the first IMU sample.
    events : (ev_t, ev_type, ev_data)
        The whole time-ordered event table (:func:`terranav.engine.events.build_events`;
        small: one row per measurement).
    imu_kind : "increment" or "rate"
    spill_dir : folder for the smoother's spill (needed when ``config.smoother``).
    health : HealthConfig, optional
    time_base : str
    """

    def __init__(self, config: FilterConfig, nav0, events, imu_kind: str, spill_dir=None,
                 health: HealthConfig | None = None, time_base: str = "", est0=None):
        if config.output_cov_blocks:
            raise InputError("output_cov_blocks is not supported by the chunked run", field="output_cov_blocks")
        self.config = config
        self.health = health or HealthConfig()
        self.kin = KernelInputs.build(config, self.health, nav0, est0)
        self.imu_kind = imu_kind
        self.time_base = time_base
        self.ev_t, self.ev_type, self.ev_data = events
        self.ev_next = 0
        self.state = self.kin.initial_state()
        self.n_samples = 0
        self._prev = None          # (t, raw gyro, raw accel, dth, dv, iflag) of the last sample
        self._stuck_run = 0
        self._dt_nominal = None
        self._upd, self._hl = [], []
        self._log = None          # (blocks, UpdateLog) of update_log()
        self._flag_counts = np.zeros(64, np.int64)
        self._outside_before = {}
        self._t_first = None
        self._t_last = None
        self.smooth = bool(config.smoother)
        self._spill = {}
        if self.smooth:
            if spill_dir is None:
                raise ValueError("the smoother needs a spill folder")
            n = self.kin.lay.n
            d = Path(spill_dir)
            d.mkdir(parents=True, exist_ok=True)
            self._spill = {"Pm": _Spill(d / "spill_Pm.f64", (n, n)), "Pp": _Spill(d / "spill_Pp.f64", (n, n)),
                           "dx": _Spill(d / "spill_dx.f64", (n,)), "Phi": _Spill(d / "spill_Phi.f64", (n, n)),
                           "t": _Spill(d / "spill_t.f64", ()), "nav": _Spill(d / "spill_nav.f64", (10,)),
                           "std": _Spill(d / "spill_std.f64", (9,)), "flags": _Spill(d / "spill_flags.i64", (),
                                                                                      np.int64)}
        self._upd_spill = None
        if spill_dir is not None:
            # the update rows (one per measurement: 15 MB for 10 h of 1 Hz GNSS) go to disk too
            from .kernel_layout import upd_cols

            Path(spill_dir).mkdir(parents=True, exist_ok=True)
            self._upd_spill = _Spill(Path(spill_dir) / "spill_upd.f64", (upd_cols(self.kin.lay.n),))
            self._spill["upd"] = self._upd_spill

    # ------------------------------------------------------------------ forward
    def _increments(self, t, gyro, accel):
        if self.imu_kind == "increment":
            return np.ascontiguousarray(gyro, float), np.ascontiguousarray(accel, float)
        if self._prev is None:
            dt = np.diff(t)[:, None]
            dth = np.empty_like(gyro)
            dv = np.empty_like(accel)
            dth[1:] = 0.5 * (gyro[1:] + gyro[:-1]) * dt
            dv[1:] = 0.5 * (accel[1:] + accel[:-1]) * dt
            dth[0] = dth[1]
            dv[0] = dv[1]
            return dth, dv
        pt, pg, pa = self._prev[0], self._prev[1], self._prev[2]
        dt = np.diff(np.r_[pt, t])[:, None]
        return (0.5 * (gyro + np.vstack([pg, gyro[:-1]])) * dt, 0.5 * (accel + np.vstack([pa, accel[:-1]])) * dt)

    def push(self, t, gyro, accel) -> Block:
        """Run the filter over the next block of IMU samples (``ImuData`` columns: rates
        or increments per row as ``imu_kind`` says); returns its solution rows.

        Raises
        ------
        FloatingPointError
            A non-finite state (a bug, as in the batch run).
        """
        from .navigator import _rates
        from ..core.types import ImuData

        t = np.ascontiguousarray(t, float)
        N = len(t)
        first_block = self._prev is None
        if first_block and N < 2:
            raise InputError("the first block needs at least 2 IMU samples", field="time")
        dth, dv = self._increments(t, gyro, accel)
        if self.imu_kind == "increment" and self.health.hold_increments:
            if first_block:
                self._dt_nominal = float(np.median(np.diff(t)))
            d_all = np.diff(np.r_[self._prev[0], t]) if not first_block else np.r_[0.0, np.diff(t)]
            if (d_all > 1.5 * self._dt_nominal).any():
                dth = dth.copy()
                dv = dv.copy()
                hold_increments_over_gaps(d_all, dth, dv, self._dt_nominal)
        # input flags with the carry of the previous block (the range test needs rates)
        if first_block:
            rg, ra = _rates(ImuData(t, gyro, accel, kind=self.imu_kind), dth, dv, self.health)
            iflag, self._stuck_run = self.health.imu_flags(rg, ra)
        else:
            pt = self._prev[0]
            tt = np.r_[pt, t]
            imu2 = ImuData(tt, np.vstack([self._prev[1], gyro]), np.vstack([self._prev[2], accel]),
                           kind=self.imu_kind)
            rg, ra = _rates(imu2, np.vstack([self._prev[3], dth]), np.vstack([self._prev[4], dv]), self.health)
            iflag, self._stuck_run = self.health.imu_flags(rg[1:], ra[1:], rg[0], ra[0], self._stuck_run)
        # the events of this block (the first block: the earlier ones are outside the IMU span)
        ev_t = self.ev_t
        if first_block:
            self._t_first = float(t[0])
            i0 = int(np.searchsorted(ev_t, t[0], side="left"))
            for code in np.unique(self.ev_type[:i0]):
                sel = self.ev_type[:i0] == code
                self._outside_before[EVENT_NAMES[int(code)]] = int(sel.sum())
            self.ev_next = i0
        e0 = self.ev_next
        e1 = int(np.searchsorted(ev_t, t[-1], side="right"))
        e1 = max(e1, e0)
        bt, btype, bdata = ev_t[e0:e1], self.ev_type[e0:e1], np.ascontiguousarray(self.ev_data[e0:e1])
        if first_block:
            self.state.prime(t[0], t[1], dth[0], dv[0], self.kin.lay_arr)
            kt, kdth, kdv, kflag, k0 = t, dth, dv, iflag, 0
        else:
            # one previous row in front: the kernel looks at the previous row's input flag
            p = self._prev
            kt = np.r_[p[0], t]
            kdth = np.ascontiguousarray(np.vstack([p[3], dth]))
            kdv = np.ascontiguousarray(np.vstack([p[4], dv]))
            kflag = np.r_[np.int64(p[5]), iflag].astype(np.int64)
            k0 = 1
        E = len(bt)
        out = self.kin.outputs(N, E, max(4096, E + 64))
        n_upd, n_hl, n_ev, _ = self.kin.run(kt, kdth, kdv, kflag, k0, k0 + N, self.state, bt, btype, bdata, out)
        self.ev_next = e0 + n_ev
        if not np.all(np.isfinite(out.nav)):
            bad = int(np.argmax(~np.isfinite(out.nav).all(axis=1)))
            raise FloatingPointError(f"filter produced a non-finite state at IMU sample {self.n_samples + bad} "
                                     f"(t = {t[bad]!r}); this is a bug, please report it")
        if self._upd_spill is not None:
            self._upd_spill.append(out.upd[:n_upd])
        else:
            self._upd.append(out.upd[:n_upd].copy())
        self._hl.append(out.hl[:n_hl].copy())
        # samples with each of the 64 health bits set (bit b of byte b // 8, little-endian)
        bits = np.unpackbits(np.ascontiguousarray(out.flags, "<i8").view(np.uint8).reshape(-1, 8), axis=1,
                             bitorder="little")
        self._flag_counts += bits.sum(axis=0, dtype=np.int64)
        if self.smooth:
            s = self._spill
            s["Pm"].append(out.sm_Pm[:n_upd])
            s["Pp"].append(out.sm_Pp[:n_upd])
            s["dx"].append(out.sm_dx[:n_upd])
            s["Phi"].append(out.sm_Phi[:n_upd])
            s["t"].append(t)
            s["nav"].append(out.nav)
            s["std"].append(out.std)
            s["flags"].append(out.flags)
        self._prev = (float(t[-1]), np.array(gyro[-1], float), np.array(accel[-1], float), dth[-1].copy(),
                      dv[-1].copy(), int(iflag[-1]))
        blk = Block(t, out.nav, out.std, out.flags, self.n_samples)
        self.n_samples += N
        self._t_last = float(t[-1])
        return blk

    # ------------------------------------------------------------------ result
    def update_log(self) -> UpdateLog:
        lay = self.kin.lay
        if self._upd_spill is not None:
            if self._log is None or self._log[0] != self._upd_spill.n:
                self._log = (self._upd_spill.n, _update_log_of_spill(self._upd_spill, lay.n, lay.names()))
            return self._log[1]
        if self._upd:
            # built once per state of the log (solution() and smoothed_blocks() share it)
            if self._log is None or self._log[0] != len(self._upd):
                self._log = (len(self._upd), _update_log_of_blocks(self._upd, lay.n, lay.names()))
            return self._log[1]
        rows = np.concatenate(self._upd) if self._upd else np.zeros((0, 1))
        return UpdateLog.from_rows(rows.reshape(-1, rows.shape[-1]), lay.n, lay.names())

    def solution(self) -> Solution:
        """The run's :class:`Solution` without its per-sample arrays (``t``, ``nav``, ``std``
        and ``flags`` have zero rows: the rows went out block by block): update log,
        ``info`` (updates, health log, counters, flag counts) as :meth:`Navigator.run`."""
        from .filter_kernel import FLAG_NAMES

        lay = self.kin.lay
        log = self.update_log()
        hlog = HealthLog()
        if self._hl:
            hlog.add_kernel_rows(np.concatenate(self._hl))
        after = {}
        if self.ev_next < len(self.ev_t):
            rest = self.ev_type[self.ev_next:]
            for code in np.unique(rest):
                after[EVENT_NAMES[int(code)]] = int((rest == code).sum())
        outside = {}
        for name in sorted(set(self._outside_before) | set(after), key=EVENT_NAMES.index):
            outside[name] = {"before": self._outside_before.get(name, 0), "after": after.get(name, 0)}
        E = len(self.ev_t) - sum(self._outside_before.values()) - sum(after.values())
        info = {"imu_samples": self.n_samples, "events": E, "events_outside_imu_span": outside,
                "updates": log.counts(), "health": hlog.to_dict()}
        info["health"]["counters"] = self.state.counters()
        info["health"]["flags"] = {name: int(self._flag_counts[b]) for b, name in enumerate(FLAG_NAMES)}
        z = np.zeros(0)
        return Solution(z, np.zeros((0, 10)), np.zeros((0, 9)), log, lay, time_base=self.time_base, info=info,
                        flags=np.zeros(0, np.int64))

    # ------------------------------------------------------------------ smoother
    def smoothed_blocks(self, rows: int):
        """Yield the smoothed solution as :class:`Block` s of ``rows`` samples, in time order.

        The backward RTS pass runs over the spilled update epochs :data:`RTS_BLOCK` at a
        time; then the forward spill is read back a block at a time and corrected.
        Blocks of the forward solution when fewer than two updates were made (as the batch
        run, which then has no smoothed solution: the caller decides)."""
        s = self._spill
        lay = self.kin.lay
        n = lay.n
        K = s["dx"].n
        log = self.update_log()
        tu = log.t
        nodes = _NodeSpill(s["dx"].path.with_name("spill_nodes.f64"), K, n)
        self._spill["nodes"] = nodes
        nxt = None
        b = K
        while b > 0:
            a = max(0, b - RTS_BLOCK)
            Pm, Pp, dx, Phi = (s[k].read(a, b) for k in ("Pm", "Pp", "dx", "Phi"))
            em, ep, Ps = rts_error_state(Pm, Pp, dx, Phi, carry=nxt)
            nodes.write(a, em, ep, np.sqrt(np.maximum(np.einsum("kii->ki", Ps[:, :9, :9]), 0.0)))
            nxt = (Pm[0], Phi[0], em[0], Ps[0])
            del Pm, Pp, dx, Phi, Ps
            b = a
        N = s["t"].n
        lay_arr = lay.to_array()
        for a in range(0, N, rows):
            b = min(N, a + rows)
            t = s["t"].read(a, b)
            nav = s["nav"].read(a, b)
            std = s["std"].read(a, b)
            flags = s["flags"].read(a, b)
            nav_s, std_s, _ = _smooth_block(t, nav, std, tu, nodes, lay_arr)
            yield Block(t, nav_s, std_s, flags, a)

    def close(self) -> None:
        """Remove the spill files."""
        for sp in self._spill.values():
            sp.remove()
