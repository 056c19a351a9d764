"""Streaming (real-time) navigation: IMU, GNSS and odometer samples pushed one at a
time (or in blocks) as they arrive, the solution returned at IMU rate (issue 7).

:class:`StreamNavigator` drives the same compiled loop as the batch
:meth:`terranav.engine.navigator.Navigator.run` (:func:`terranav.engine.filter_kernel.run_filter`),
on the samples received since the last call, so that on the same data, delivered in
time order, both give the same numbers. What the streaming front end adds:

* **Late and out-of-order measurements.** A measurement stamped at or before the
  newest processed IMU sample is applied at its own epoch: the filter rolls back to
  the newest stored state before it (states are stored every
  ``HealthConfig.snapshot_every`` samples, kept for ``latency_s``), inserts it, and
  re-processes the buffered IMU samples. Older measurements are rejected and counted.
* **IMU timing faults.** Duplicate stamps and backward or far-forward stamps are
  rejected; a step that persists for ``clock_confirm`` samples is a clock jump or a
  data gap. A backward step is a clock jump. A forward step longer than ``max_gap_s`` is
  judged by the other sensors' clocks: aiding measurements stamped inside it mean a
  data gap (the stamps are kept); aiding stamped on the jumped clock and none inside
  mean a clock jump: the clock is re-based (an offset applied to the IMU and the
  aiding stamps); without evidence within ``clock_decide_s`` the step is ambiguous: the
  stamps of the source are kept and the gap flagged. Every verdict is logged. Gaps are
  propagated with the held increments; the kernel inflates the covariance and flags
  those longer than ``gap_degraded_s``.
* **Bad values.** NaN/inf, out-of-range positions, non-positive sigmas, duplicates, a
  GNSS receiver repeating its last fix while the vehicle moves, saturated or frozen
  IMU output: detected, rejected (or flagged), counted in :attr:`rejections` and in
  the health log. The filter's own supervision (gating, positive definiteness,
  re-initialization from GNSS) runs inside the kernel.

Time stamps of the aiding streams are on the IMU's time base (as for the batch run).

Examples
--------
>>> sn = StreamNavigator(cfg, nav0, imu_kind="increment")            # doctest: +SKIP
>>> for m in source:                                                  # doctest: +SKIP
...     out = sn.push(m)      # ImuSample / GnssFix / OdometerSample   # doctest: +SKIP
>>> sol = sn.solution()       # the whole run as a batch Solution     # doctest: +SKIP
"""

from __future__ import annotations

import bisect
import math
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from ..core import rotation
from .events import build_events
from ..core.exceptions import ConfigError, InputError
from ..core.filter_config import FilterConfig
from .compile_stage import compiled_entry
from .filter_kernel import (FL_DEGRADED, HL_COLS, IF_SATURATED, IF_STUCK, SI_K, SI_STARTED, SV_TNOW, U_K,
                            FilterState, run_filter)
from .health import (PACKET_NOT_CLEAN, PACKET_WRITTEN, HealthConfig, HealthLog, hold_increments_over_gaps,
                     screen_imu_packet)
from ..sensors import GNSS_POS, GNSS_VEL, NHC, ODO, ZARU, ZUPT
from ..sensors import EVENT_DATA_COLS, N_KINDS
from .navigator import KernelInputs, KernelOutputs, Navigator, Solution
from ..core.types import GnssData, ImuData, OdometerData

__all__ = ["StreamNavigator", "ImuSample", "GnssFix", "OdometerSample", "AidingEvent", "NavOutput"]

_INF = float("inf")
_add_reduce = np.add.reduce
_HALF_PI = np.pi / 2
_TWO_PI = 2 * np.pi


# ---- pushed measurement types --------------------------------------------------------------
@dataclass
class ImuSample:
    """One IMU sample: rates [rad/s, m/s^2] or increments [rad, m/s] over (t_prev, t_s]
    depending on the navigator's ``imu_kind``."""

    t_s: float
    gyro: tuple | np.ndarray
    accel: tuple | np.ndarray


@dataclass
class GnssFix:
    """One GNSS fix of the antenna: ``lla`` [rad, rad, m]; optional ``std_ned`` [m],
    ``vel_n`` [m/s] and ``vel_std`` [m/s]."""

    t_s: float
    lla: tuple | np.ndarray
    std_ned: tuple | np.ndarray | None = None
    vel_n: tuple | np.ndarray | None = None
    vel_std: tuple | np.ndarray | None = None


@dataclass
class OdometerSample:
    """Forward vehicle speed [m/s] with optional 1-sigma ``std`` [m/s]."""

    t_s: float
    speed: float
    std: float | None = None


@dataclass
class AidingEvent:
    """A raw event-table row (``measurements`` type code and data columns)."""

    t_s: float
    kind: int
    data: tuple | np.ndarray


@dataclass
class NavOutput:
    """The solution at one IMU epoch.

    ``nav``: (10,) lat, lon [rad], h [m], v_n [m/s], q_bn; ``std``: (9,) 1-sigma of
    the NED position [m], velocity [m/s] and attitude error [rad]; ``flags``: health
    bits (``filter_kernel.FL_*``); ``sample``: index of the IMU sample in the stream;
    ``initializing``: True for the first sample (the filter starts at the second).
    """

    t_s: float
    nav: np.ndarray
    std: np.ndarray
    flags: int
    sample: int
    initializing: bool = False

    @property
    def lla(self) -> np.ndarray:
        return self.nav[0:3]

    @property
    def v_n(self) -> np.ndarray:
        return self.nav[3:6]

    @property
    def rpy(self) -> np.ndarray:
        return rotation.quat_to_euler(self.nav[6:10])

    @property
    def degraded(self) -> bool:
        return bool(self.flags & FL_DEGRADED)


class _Growable:
    """An array that grows by doubling along axis 0 (history storage)."""

    def __init__(self, tail: tuple, dtype=float, cap: int = 1024):
        self.a = np.empty((cap,) + tail, dtype)
        self.n = 0

    def reserve(self, n: int) -> None:
        if n > len(self.a):
            b = np.empty((max(n, 2 * len(self.a)),) + self.a.shape[1:], self.a.dtype)
            b[:self.n] = self.a[:self.n]
            self.a = b

    def put(self, i0: int, rows: np.ndarray) -> None:
        """Write ``rows`` at ``i0`` (overwriting rows from there) and truncate after them."""
        i1 = i0 + len(rows)
        self.reserve(i1)
        self.a[i0:i1] = rows
        self.n = i1

    def view(self) -> np.ndarray:
        return self.a[:self.n]


class StreamNavigator:
    """Real-time GNSS/INS(/odometry) navigation on pushed samples.

    Parameters
    ----------
    config : FilterConfig
        As for :class:`~terranav.engine.navigator.Navigator`. Not supported while streaming
        (ConfigError): IMU-detected standstill (``zupt`` with ``zupt_source`` "imu" or
        "both": the detector uses a centred window) and odometer block averaging
        (``odometer_max_rate``).
    nav0 : (10,) initial navigation state at the first IMU sample.
    imu_kind : "rate" or "increment" (as :class:`~terranav.core.types.ImuData.kind`).
    health : HealthConfig, optional.
    est0 : optional initial estimates of the non-navigation states.
    keep_history : keep every output, update and smoother record so that
        :meth:`solution` can return the whole run (memory grows with the run);
        False keeps only the latency window (constant memory).
    nhc_pseudo : generate non-holonomic pseudo-measurements at ``config.nhc_rate``
        (the batch run does so when ``use_nhc`` is set and no odometer is given).
    """

    def __init__(self, config: FilterConfig | None, nav0, imu_kind: str = "rate",
                 health: HealthConfig | None = None, est0=None, keep_history: bool = True,
                 nhc_pseudo: bool = False):
        cfg = config or FilterConfig()
        self.config = cfg
        self.health = (health or HealthConfig()).validate()
        if imu_kind not in ("rate", "increment"):
            raise InputError(f"imu_kind must be 'rate' or 'increment', got {imu_kind!r}", field="imu_kind")
        if cfg.zupt and cfg.zupt_source != "odometer":
            raise ConfigError("streaming supports zupt_source = 'odometer' only (the IMU standstill detector "
                              "uses a centred window)")
        if cfg.odometer_max_rate:
            raise ConfigError("streaming does not support odometer_max_rate (block averaging)")
        if cfg.gnss_max_rate:
            raise ConfigError("streaming does not support gnss_max_rate (thin the fixes before pushing them)")
        self.imu_kind = imu_kind
        self.keep_history = bool(keep_history)
        self.nhc_pseudo = bool(nhc_pseudo and cfg.use_nhc)
        self.kin = KernelInputs.build(cfg, self.health, nav0, est0)
        self.state: FilterState = self.kin.initial_state()
        self.n = self.kin.lay.n
        self._templates = _event_templates(cfg)
        self.rejections: Counter = Counter()   #: rejected / flagged inputs by kind
        self.accepted: Counter = Counter()     #: inputs taken, by kind
        self.health_log = HealthLog()
        self.rollbacks = 0
        self.reprocessed_samples = 0
        self._seq = 0
        # IMU time handling
        self._clock_offset = 0.0
        self._t_last = None            # internal (re-based) time of the newest accepted IMU sample
        self._raw_last = None          # its raw gyro/accel (duplicates, rate-kind increments)
        self._dt_nominal = None
        self._suspects: list = []
        self._stuck_run = 0
        self._first = None             # (t, dth, dv, flag) of the first sample until the second arrives
        # event queues: pending (not yet processed) and processed inside the window
        self._pending: list = []       # sorted keys (t, type, seq, data)
        self._window: list = []        # processed events (same keys), t > oldest snapshot time
        self._nhc_next = 1
        self._t0 = None
        self._gnss_prev = None
        self._gnss_same = 0
        self._gnss_times: deque = deque(maxlen=64)
        # ring buffer of IMU rows for re-processing
        self._cap = 0
        self._ring_t = self._ring_dth = self._ring_dv = self._ring_fl = None
        self._snaps: deque = deque()   # (g_after, t_after, FilterState)
        # reusable 1-row kernel buffers
        kin = self.kin
        # the kernel arguments that never change (passed straight to run_filter: one
        # Python layer less per call than KernelInputs.run)
        self._kconst = kin.model()
        self._out1 = kin.outputs(1, 16, 64)
        self._outs1 = _out_arrays(self._out1)
        # the one output row of a one-sample call, and its flag as a Python int (no numpy scalar)
        self._nav1 = self._out1.nav[0]
        self._std1 = self._out1.std[0]
        self._mv_flag1 = memoryview(self._out1.flags)
        self._ev_cache: dict = {}      # E -> reusable (t, type, data) event arrays for small E
        self._snap1 = None  # set when the state size is known (below)
        self._no_ev = (np.zeros(0), np.zeros(0, np.int64), np.zeros((0, EVENT_DATA_COLS)))
        self._last_out: NavOutput | None = None
        self._flag_cache: dict = {}
        self._gnss_buf = np.zeros(12)
        self._gnss_sigma = np.asarray(cfg.gnss_sigma_ned, float).reshape(3)
        self._gnss_vsigma = np.full(3, float(cfg.gnss_vel_sigma))
        self._gnss_sigma_l = self._gnss_sigma.tolist()
        self._gnss_vsigma_l = self._gnss_vsigma.tolist()
        self._gnss_tset: set = set()   # the stamps of _gnss_times (duplicate test)
        self._out_cache: dict = {}
        # per-sample fast path (push_imu): settings read once
        hc = self.health
        self._max_gap = float(hc.max_gap_s)
        self._stuck_samples = int(hc.stuck_samples)
        self._check_range = hc.gyro_range_rps is not None or hc.accel_range_mps2 is not None
        self._rate_kind = imu_kind == "rate"
        self._packet_fast = not self._rate_kind and not self._check_range and self._stuck_samples > 1
        self._snap_every = int(hc.snapshot_every)
        self._keep_smoother = bool(cfg.smoother and self.keep_history)
        self._bind()
        st = self.state
        self._snap1 = (int(self.health.snapshot_every), np.empty((1, len(st.sv))), np.empty((1,) + st.sm.shape),
                       np.empty((1, len(st.si)), np.int64), np.empty((1, 3), np.int64))
        # history
        self._h_t = _Growable(())
        self._h_nav = _Growable((10,))
        self._h_std = _Growable((9,))
        self._h_flag = _Growable((), np.int64)
        self._h_upd: list = []         # (update rows, smoother rows or None); column U_K = sample index
        self._h_hl: list = []          # kernel health rows
        self._upd_counts_final: Counter = Counter()

    # ------------------------------------------------------------------ public API
    def push(self, m) -> NavOutput | None:
        """Push one measurement (:class:`ImuSample`, :class:`GnssFix`,
        :class:`OdometerSample` or :class:`AidingEvent`); returns the current solution
        (None before the first IMU sample)."""
        if isinstance(m, ImuSample):
            return self.push_imu(m.t_s, m.gyro, m.accel)
        if isinstance(m, GnssFix):
            return self.push_gnss(m.t_s, m.lla, m.std_ned, m.vel_n, m.vel_std)
        if isinstance(m, OdometerSample):
            return self.push_odometer(m.t_s, m.speed, m.std)
        if isinstance(m, AidingEvent):
            return self.push_event(m.t_s, m.kind, m.data)
        raise InputError(f"cannot push a {type(m).__name__}: expected ImuSample, GnssFix, OdometerSample "
                         "or AidingEvent", field="measurement")

    @property
    def current(self) -> NavOutput | None:
        """The solution at the newest IMU sample."""
        return self._last_out

    def push_imu(self, t_s, gyro, accel) -> NavOutput | None:
        """Push one IMU sample (rates or increments per ``imu_kind``)."""
        try:
            t_s = float(t_s)
            g0, g1, g2 = float(gyro[0]), float(gyro[1]), float(gyro[2])
            a0, a1, a2 = float(accel[0]), float(accel[1]), float(accel[2])
        except (TypeError, ValueError, IndexError):
            self._reject("imu_malformed", t_s if isinstance(t_s, float) else math.nan)
            return self._last_out
        vals = (g0, g1, g2, a0, a1, a2)
        s = t_s + g0 + g1 + g2 + a0 + a1 + a2  # finite sum => every value finite
        if s - s != 0.0 and not (math.isfinite(t_s) and all(math.isfinite(v) for v in vals)):
            self._reject("imu_nonfinite", t_s)
            return self._last_out
        t_prev = self._t_last
        nominal = self._dt_nominal
        if t_prev is None or self._suspects or self._first is not None or nominal is None:
            self._imu_timing(t_s, vals)
            return self._last_out
        t = t_s + self._clock_offset
        dt = t - t_prev
        if not (0.0 < dt <= self._max_gap and dt <= 1.5 * nominal):
            self._imu_timing(t_s, vals)
            return self._last_out
        # the common case (in order, no gap, filter running), as _imu_timing +
        # _accept_imu: the row goes straight into the ring and the kernel runs on it
        prev = self._raw_last
        if vals == prev:
            self._stuck_run += 1
        else:
            self._stuck_run = 1
        flag = IF_STUCK if self._stuck_run >= self._stuck_samples else 0
        self._raw_last = vals
        self._t_last = t
        self._dt_nominal = dt
        if self._check_range and self._saturated(vals[0:3], vals[3:6], dt):
            flag |= IF_SATURATED
        self.accepted["imu"] += 1
        g0i = self._mv_si[SI_K]
        i = g0i % self._cap
        self._mv_t[i] = t
        self._mv_fl[i] = flag
        j = 3 * i
        mth = self._mv_dth
        mdv = self._mv_dv
        if self._rate_kind:
            mth[j] = 0.5 * (g0 + prev[0]) * dt
            mth[j + 1] = 0.5 * (g1 + prev[1]) * dt
            mth[j + 2] = 0.5 * (g2 + prev[2]) * dt
            mdv[j] = 0.5 * (a0 + prev[3]) * dt
            mdv[j + 1] = 0.5 * (a1 + prev[4]) * dt
            mdv[j + 2] = 0.5 * (a2 + prev[5]) * dt
        else:
            mth[j] = g0
            mth[j + 1] = g1
            mth[j + 2] = g2
            mdv[j] = a0
            mdv[j + 1] = a1
            mdv[j + 2] = a2
        self._kernel(self._ring_t, self._ring_dth, self._ring_dv, self._ring_fl, i, i + 1, g0i, t)
        return self._last_out

    def push_imu_block(self, t_s, gyro, accel) -> NavOutput | None:
        """Push many IMU samples; clean, in-order blocks go through the kernel in one
        call (same result as pushing them one by one). Returns the solution at the last."""
        t_s = np.asarray(t_s, float)
        gyro = np.asarray(gyro, float).reshape(-1, 3)
        accel = np.asarray(accel, float).reshape(-1, 3)
        if not (len(t_s) == len(gyro) == len(accel)):
            raise InputError("t, gyro and accel lengths differ", field="imu block")
        N = len(t_s)
        if N == 0:
            return self._last_out
        t_last = self._t_last
        nominal = self._dt_nominal
        if (self._packet_fast and nominal is not None and t_last is not None and not self._suspects
                and self._first is None):
            # increments without range checks: screened and copied into the ring in one
            # compiled call; the kernel then runs on the ring rows
            g0 = self._mv_si[SI_K]
            i = g0 % self._cap
            if i + N <= self._cap:
                r = screen_imu_packet(t_s, gyro, accel, t_last, self._clock_offset, self._max_gap, nominal,
                                      self._raw_last[0], self._ring_t, self._ring_dth, self._ring_dv,
                                      self._ring_fl, i)
                if r == PACKET_WRITTEN:
                    mt = self._mv_t
                    t1 = mt[i + N - 1]
                    dtl = t1 - (mt[i + N - 2] if N > 1 else t_last)
                    if dtl <= 1.5 * nominal:
                        self._dt_nominal = dtl
                    self._stuck_run = 1
                    self._t_last = t1
                    self._raw_last = tuple(gyro[N - 1].tolist() + accel[N - 1].tolist())
                    self.accepted["imu"] += N
                    self._kernel(self._ring_t, self._ring_dth, self._ring_dv, self._ring_fl, i, i + N, g0, t1)
                    return self._last_out
                if r == PACKET_NOT_CLEAN:
                    for k in range(N):
                        self.push_imu(t_s[k], gyro[k], accel[k])
                    return self._last_out
        clean = (t_last is not None and not self._suspects and self._first is None
                 and math.isfinite(float(_add_reduce(gyro, None)) + float(_add_reduce(accel, None))))
        if clean:
            tt = t_s + self._clock_offset if self._clock_offset else t_s
            if N <= 64:
                # small packets: the time checks on Python floats (cheaper than numpy here)
                tl = tt.tolist()
                prev = t_last
                dmax = 0.0
                for x in tl:
                    d = x - prev
                    if not d > 0.0:
                        clean = False
                        break
                    if d > dmax:
                        dmax = d
                    prev = x
                clean = clean and dmax <= self._max_gap
            else:
                d0 = float(tt[0]) - t_last
                d = tt[1:] - tt[:-1]
                dmax = max(d0, float(d.max()))
                clean = bool(0.0 < d0 and d.min() > 0 and dmax <= self._max_gap)
        if not clean:
            for i in range(len(t_s)):
                self.push_imu(t_s[i], gyro[i], accel[i])
            return self._last_out
        self._process_block(tt, gyro, accel, dmax)
        return self._last_out

    def push_gnss(self, t_s, lla, std_ned=None, vel_n=None, vel_std=None) -> NavOutput | None:
        """Push one GNSS fix (position and optional velocity)."""
        cfg = self.config
        use_vel = vel_n is not None
        # plain 3-vectors (float64 arrays, lists / tuples of floats) are taken as Python
        # floats directly; anything else goes through numpy's assignment (broadcasting,
        # conversion) exactly as before
        vl = _plain3(lla)
        if vl is not None:
            b = self._gnss_sigma_l if std_ned is None else _plain3(std_ned)
            vl = None if b is None else vl + b
        if vl is not None and use_vel:
            b = _plain3(vel_n)
            c = self._gnss_vsigma_l if vel_std is None else _plain3(vel_std)
            vl = None if b is None or c is None else vl + b + c
        try:
            t_s = float(t_s)
            if vl is None:
                v = self._gnss_buf
                v[0:3] = lla
                v[3:6] = self._gnss_sigma if std_ned is None else std_ned
                if use_vel:
                    v[6:9] = vel_n
                    v[9:12] = self._gnss_vsigma if vel_std is None else vel_std
                vl = v.tolist()
                if not use_vel:
                    del vl[6:]
        except (TypeError, ValueError):
            self._reject("gnss_malformed", math.nan)
            return self._last_out
        # validation on Python floats (a few numpy reductions cost more than the checks)
        sm = t_s
        for x in vl:
            sm += x
        if sm - sm != 0.0 and not (math.isfinite(t_s) and all(math.isfinite(x) for x in vl)):
            self._reject("gnss_nonfinite", t_s)
            return self._last_out
        lat, lon, h = vl[0], vl[1], vl[2]
        if (abs(lat) > _HALF_PI or abs(lon) > _TWO_PI or not (-1000.0 < h < 100_000.0)
                or not (vl[3] > 0 and vl[4] > 0 and vl[5] > 0)
                or (use_vel and not (vl[9] > 0 and vl[10] > 0 and vl[11] > 0))):
            self._reject("gnss_out_of_range", t_s)
            return self._last_out
        if t_s in self._gnss_tset:
            self._reject("gnss_duplicate", t_s)
            return self._last_out
        # a receiver repeating its last fix while the INS moves: stuck
        key = (lat, lon, h)
        self._gnss_same = self._gnss_same + 1 if key == self._gnss_prev else 0
        self._gnss_prev = key
        if self._gnss_same >= self.health.gnss_stuck_fixes - 1 and self._last_out is not None:
            nv = self._last_out.nav
            if math.sqrt(nv[3] * nv[3] + nv[4] * nv[4] + nv[5] * nv[5]) > self.health.stuck_speed_mps:
                self._reject("gnss_stuck", t_s)
                return self._last_out
        gt = self._gnss_times
        if len(gt) == gt.maxlen:
            self._gnss_tset.discard(gt[0])
        gt.append(t_s)
        self._gnss_tset.add(t_s)
        te = t_s - cfg.time_offset + self._clock_offset
        d = self._templates[GNSS_POS].copy()
        d[0:6] = vl[0:6]
        rows = [(GNSS_POS, d)]
        if use_vel and cfg.use_gnss_velocity:
            dvv = self._templates[GNSS_VEL].copy()
            dvv[0:6] = vl[6:12]
            rows.append((GNSS_VEL, dvv))
        self._add_events(te, rows, "gnss")
        return self._last_out

    def push_odometer(self, t_s, speed, std=None) -> NavOutput | None:
        """Push one odometer speed [m/s]."""
        cfg = self.config
        try:
            t_s = float(t_s)
            speed = float(speed)
            sig = float(cfg.odometer_sigma if std is None else std)
        except (TypeError, ValueError):
            self._reject("odometer_malformed", math.nan)
            return self._last_out
        if not (math.isfinite(t_s) and math.isfinite(speed) and math.isfinite(sig)):
            self._reject("odometer_nonfinite", t_s)
            return self._last_out
        if abs(speed) > 150.0 or not sig > 0:
            self._reject("odometer_out_of_range", t_s)
            return self._last_out
        sig = max(sig, cfg.odometer_sigma_min)
        te = t_s - cfg.odometer_time_offset + self._clock_offset
        if cfg.zupt and abs(speed) < cfg.standstill_speed:
            rows = [(ZUPT, self._templates[ZUPT].copy()), (ZARU, self._templates[ZARU].copy())]
        else:
            d = self._templates[ODO].copy()
            d[0] = speed
            d[1] = sig
            rows = [(ODO, d)]
        self._add_events(te, rows, "odometer")
        return self._last_out

    def push_event(self, t_s, kind, data) -> NavOutput | None:
        """Push a raw event row of a registered sensor kind (code of
    :data:`terranav.sensors.registry.KINDS`; the row as its module documents it)."""
        d = np.zeros(EVENT_DATA_COLS)
        try:
            dd = np.asarray(data, float).ravel()
            d[:len(dd)] = dd
            t_s = float(t_s)
            kind = int(kind)
        except (TypeError, ValueError):
            self._reject("event_malformed", math.nan)
            return self._last_out
        if not (math.isfinite(t_s) and np.isfinite(d).all()) or not 0 <= kind < N_KINDS:
            self._reject("event_invalid", t_s)
            return self._last_out
        self._add_events(t_s + self._clock_offset, [(kind, d)], "event")
        return self._last_out

    def flush(self) -> NavOutput | None:
        """Nothing is held back except measurements later than the newest IMU sample
        (they wait for it); returns the current solution. Provided for symmetry."""
        return self._last_out

    # ------------------------------------------------------------------ results
    def solution(self) -> Solution:
        """The whole run so far as a batch :class:`Solution` (needs ``keep_history``;
        smoothed when ``config.smoother``)."""
        if not self.keep_history:
            raise ConfigError("solution() needs keep_history=True")
        N = self._h_t.n
        if N == 0:
            raise InputError("no IMU sample has been processed yet", field="imu")
        n = self.n
        from .filter_kernel import upd_cols
        upd = np.concatenate([u for u, _ in self._h_upd]) if self._h_upd else np.zeros((0, upd_cols(n)))
        if self.config.smoother and self._h_upd:
            Pm, Pp, dx, Ph = (np.concatenate([sm[i] for _, sm in self._h_upd]) for i in range(4))
        else:
            Pm = Pp = Ph = np.zeros((0, n, n))
            dx = np.zeros((0, n))
        out = KernelOutputs(self._h_nav.view().copy(), self._h_std.view().copy(), self._h_flag.view().copy(),
                            upd, np.zeros((0, HL_COLS)), Pm, Pp, dx, Ph)
        hlog = HealthLog()
        for e in self.health_log.events:
            hlog.add(e["t_s"], e["kind"], e["value"], e["sample"], e["measurement"])
        if self._h_hl:
            hlog.add_kernel_rows(np.concatenate(self._h_hl))
        hlog.events.sort(key=lambda e: e["t_s"])
        sol = self.kin.solution(self._h_t.view().copy(), out, len(upd), 0, self.state, "", Navigator._smooth,
                                extra_info=self._info(), health_log=hlog)
        return sol

    def save(self, path):
        """Write a checkpoint of the complete navigator (atomic; :mod:`terranav.engine.checkpoint`)."""
        from .checkpoint import save_stream
        return save_stream(path, self)

    @classmethod
    def resume(cls, path, config: FilterConfig, health: HealthConfig | None = None) -> "StreamNavigator":
        """Re-create a navigator from a checkpoint written by :meth:`save` with the same
        configuration; pushing the rest of the data continues the run exactly."""
        from .checkpoint import load_stream
        return load_stream(path, config, health)

    def report(self) -> dict:
        """Counts of everything taken, rejected and done (for reports and logs)."""
        return self._info()

    def _info(self) -> dict:
        return {"imu_samples": int(self.state.si[SI_K]) + (1 if self._first is not None else 0),
                "accepted_inputs": dict(self.accepted), "rejected_inputs": dict(sorted(self.rejections.items())),
                "rollbacks": self.rollbacks, "reprocessed_samples": self.reprocessed_samples,
                "kernel_counters": self.state.counters(), "clock_offset_s": self._clock_offset,
                "pending_events": len(self._pending)}

    # ------------------------------------------------------------------ IMU timing
    def _reject(self, kind: str, t_s: float, value: float = 0.0) -> None:
        self.rejections[kind] += 1
        self.health_log.add(t_s, kind, value, self.state.samples)

    def _imu_timing(self, t_raw: float, vals: tuple) -> None:
        t = t_raw + self._clock_offset
        if self._t_last is None:
            self._accept_imu(t, vals)
            return
        dt = t - self._t_last
        hc = self.health
        if dt == 0.0:
            self._reject("imu_duplicate" if vals == self._raw_last else "imu_duplicate_time", t_raw)
            return
        if 0.0 < dt <= hc.max_gap_s:
            if self._suspects:
                self.rejections["imu_time_glitch"] += len(self._suspects)
                self.health_log.add(self._suspects[0][0], "imu_time_glitch", len(self._suspects),
                                    self.state.samples)
                self._suspects = []
            self._accept_imu(t, vals)
            return
        # a step backwards or too far forwards: a glitch, or a clock jump if it persists
        if self._suspects:
            dts = t_raw - self._suspects[-1][0]
            if 0.0 < dts <= hc.max_gap_s:
                self._suspects.append((t_raw, vals))
            else:
                self.rejections["imu_time_glitch"] += len(self._suspects)
                self.health_log.add(self._suspects[0][0], "imu_time_glitch", len(self._suspects),
                                    self.state.samples)
                self._suspects = [(t_raw, vals)]
        else:
            self._suspects = [(t_raw, vals)]
        if len(self._suspects) >= hc.clock_confirm:
            t_s0 = self._suspects[0][0] + self._clock_offset
            gap = t_s0 - self._t_last
            verdict = "jump"
            if gap > 0.0:
                # forward: a clock jump or a data gap? The aiding clocks decide
                verdict = self._gap_evidence(self._t_last, t_s0)
                if verdict == "":
                    if self._suspects[-1][0] - self._suspects[0][0] < hc.clock_decide_s:
                        return  # hold the samples until evidence arrives
                    verdict = "ambiguous"
            sus = self._suspects
            self._suspects = []
            if verdict == "jump":
                step = self._dt_nominal or 0.01
                jump = t_s0 - (self._t_last + step)
                self._clock_offset -= jump
                self.rejections["imu_clock_jump"] += 1
                self.health_log.add(self._t_last, "imu_clock_jump", jump, self.state.samples)
                if jump > 0.0:
                    self._rebase_pending(self._t_last + 0.5 * gap, jump)
            else:
                # a data gap (aiding stamped inside it arrived) or ambiguous: the stamps of
                # the source are kept; the kernel propagates over the gap with an inflated
                # covariance and flags it (imu_gap, degraded, untrusted)
                kind = "imu_data_gap" if verdict == "gap" else "imu_gap_ambiguous"
                self.rejections[kind] += 1
                self.health_log.add(self._t_last, kind, gap, self.state.samples)
            for tr, v in sus:
                self._accept_imu(tr + self._clock_offset, v)

    def _gap_evidence(self, t_last: float, t_next: float) -> str:
        """Verdict on a forward IMU step from ``t_last`` to ``t_next`` (internal time) from
        the pending aiding events (not NHC pseudo-measurements): "gap" when one is stamped
        in the middle half of the step (the aiding clocks ran through it), "jump" when none
        is but one is stamped on the far side (the aiding clock jumped too), "" otherwise."""
        p = self._pending
        gap = t_next - t_last
        lo = t_last + 0.25 * gap
        hi = t_last + 0.75 * gap
        far = False
        for i in range(bisect.bisect_left(p, (lo,)), len(p)):
            te, kind = p[i][0], p[i][1]
            if kind == NHC:
                continue
            if te <= hi:
                return "gap"
            far = True
            break
        return "jump" if far else ""

    def _rebase_pending(self, t_from: float, jump: float) -> None:
        """Move the pending events stamped after ``t_from`` (on the jumped clock) back by
        ``jump`` (a forward clock jump of every stream)."""
        p = self._pending
        i = bisect.bisect_right(p, (t_from, _INF))
        if i < len(p):
            moved = [(e[0] - jump,) + tuple(e[1:]) for e in p[i:]]
            del p[i:]
            for e in moved:
                bisect.insort(p, e)

    def _accept_imu(self, t: float, vals: tuple) -> None:
        """An IMU sample with a valid, increasing (internal) time stamp."""
        g = vals[0:3]
        a = vals[3:6]
        flag = 0
        hc = self.health
        if self._raw_last is not None and vals == self._raw_last:
            self._stuck_run += 1
        else:
            self._stuck_run = 1
        if self._stuck_run >= hc.stuck_samples:
            flag |= IF_STUCK
        prev = self._raw_last
        t_prev = self._t_last
        self._raw_last = vals
        self._t_last = t
        nominal = self._dt_nominal
        if t_prev is not None:
            dt = t - t_prev
            if nominal is None or dt <= 1.5 * nominal:
                self._dt_nominal = dt
        if t_prev is not None and self._saturated(g, a, t - t_prev):
            flag |= IF_SATURATED
        self.accepted["imu"] += 1
        if t_prev is None:
            self._t0 = t
            self._first = (t, np.array(g, float), np.array(a, float), flag)
            st = self.state
            self._last_out = NavOutput(t, st.nav.copy(), np.sqrt(np.maximum(np.diag(st.P)[:9], 0.0)), 0, 0, True)
            return
        if self.imu_kind == "rate":
            dt = t - t_prev
            dth = np.array([0.5 * (g[i] + prev[i]) * dt for i in range(3)])
            dv = np.array([0.5 * (a[i] + prev[i + 3]) * dt for i in range(3)])
        else:
            dth = np.array(g, float)
            dv = np.array(a, float)
            dt = t - t_prev
            if hc.hold_increments and nominal and dt > 1.5 * nominal:
                dth *= dt / nominal
                dv *= dt / nominal
        if self._first is not None:
            # the filter starts now: row 0 is the first sample (its increment = the
            # first interval's for rates, as ins.increments does)
            t0, g0, a0, f0 = self._first
            self._first = None
            d0g, d0a = (dth, dv) if self.imu_kind == "rate" else (g0, a0)
            if self._saturated(g0, a0, t - t0):
                f0 |= IF_SATURATED
            self.state.prime(t0, t, d0g, d0a, self.kin.lay_arr)
            self._init_ring(t - t0)
            self._snaps.append((-1, -_INF, self.state.copy()))
            self._run_rows(np.array([t0, t]), np.vstack([d0g, dth]), np.vstack([d0a, dv]),
                           np.array([f0, flag], np.int64), store=True)
            return
        self._run_rows(np.array([t]), dth.reshape(1, 3), dv.reshape(1, 3), np.array([flag], np.int64), store=True)

    def _saturated(self, g, a, dt: float) -> bool:
        """A component at the sensor range (rates; increments divided by ``dt``)."""
        hc = self.health
        s = 1.0 if self.imu_kind == "rate" else 1.0 / dt
        if hc.gyro_range_rps is not None and max(abs(v) for v in g) * s >= 0.999 * hc.gyro_range_rps:
            return True
        return hc.accel_range_mps2 is not None and max(abs(v) for v in a) * s >= 0.999 * hc.accel_range_mps2

    def _process_block(self, tt, gyro, accel, dmax: float) -> None:
        """Clean in-order block (``dmax``: its longest interval): increments, flags, then
        one kernel call."""
        hc = self.health
        N = len(tt)
        prev = self._raw_last
        if self.imu_kind == "rate":
            pg = np.array(prev[0:3])
            pa = np.array(prev[3:6])
            dt = np.diff(tt, prepend=self._t_last)[:, None]
            gp = np.vstack((pg, gyro[:-1]))
            ap = np.vstack((pa, accel[:-1]))
            dth = 0.5 * (gyro + gp) * dt
            dv = 0.5 * (accel + ap) * dt
        else:
            dt = None
            dth = np.ascontiguousarray(gyro)
            dv = np.ascontiguousarray(accel)
            gp = ap = None
            if hc.hold_increments and self._dt_nominal and dmax > 1.5 * self._dt_nominal:
                d_all = np.diff(tt, prepend=self._t_last)
                dth = dth.copy()
                dv = dv.copy()
                hold_increments_over_gaps(d_all, dth, dv, self._dt_nominal)
        flags = self._flag_cache.get(N)
        if flags is None:
            flags = self._flag_cache.setdefault(N, np.zeros(N, np.int64))
        flags[:] = 0
        if self._check_range:
            if dt is None:
                dt = np.diff(tt, prepend=self._t_last)[:, None]
            rg, ra = (gyro, accel) if self.imu_kind == "rate" else (gyro / dt, accel / dt)
            if hc.gyro_range_rps is not None:
                flags[(np.abs(rg) >= 0.999 * hc.gyro_range_rps).any(axis=1)] |= IF_SATURATED
            if hc.accel_range_mps2 is not None:
                flags[(np.abs(ra) >= 0.999 * hc.accel_range_mps2).any(axis=1)] |= IF_SATURATED
        # frozen output: only rows equal to their predecessor matter (cheap pre-test on
        # one axis, exact test in imu_flags)
        g_last = gyro[-1]
        a_last = accel[-1]
        c0 = gyro[:, 0].tolist()
        maybe = c0[0] == prev[0] or self._stuck_samples <= 1
        if not maybe:
            for j in range(1, N):
                if c0[j] == c0[j - 1]:
                    maybe = True
                    break
        if maybe:
            sflags, self._stuck_run = hc.imu_flags(gyro, accel, np.array(prev[0:3]), np.array(prev[3:6]),
                                                   self._stuck_run)
            flags |= sflags & IF_STUCK
        else:
            self._stuck_run = 1
        t1 = float(tt[-1])
        dtl = t1 - (float(tt[-2]) if N > 1 else self._t_last)
        if self._dt_nominal is None or dtl <= 1.5 * self._dt_nominal:
            self._dt_nominal = dtl
        self._t_last = t1
        self._raw_last = tuple(g_last.tolist() + a_last.tolist())
        self.accepted["imu"] += N
        self._run_rows(tt, dth, dv, flags, store=True)

    # ------------------------------------------------------------------ events
    def _add_events(self, te: float, rows: list, source: str) -> None:
        started = self._mv_si[SI_STARTED] != 0
        t_new = self._mv_sv[SV_TNOW] if started else -_INF
        if started and te <= t_new:
            # late: applied at its own epoch by re-processing from a stored state
            snap = self._snapshot_before(te) if t_new - te <= self.health.latency_s else None
            if snap is None:
                self._reject(f"{source}_too_late", te, t_new - te)
                return
            for kind, d in rows:
                self._seq += 1
                bisect.insort(self._pending, (te, kind, self._seq, d))
            self.accepted[source] += 1
            self._rollback(snap)
            return
        for kind, d in rows:
            self._seq += 1
            bisect.insort(self._pending, (te, kind, self._seq, d))
        self.accepted[source] += 1

    def _nhc_until(self, t_end: float) -> None:
        """Queue NHC pseudo-measurements at t0 + j / rate up to ``t_end``."""
        if not self.nhc_pseudo or self._t0 is None:
            return
        step = 1.0 / self.config.nhc_rate
        start = self._t0 + step
        while True:
            tn = start + (self._nhc_next - 1) * step  # the batch's np.arange values
            if tn > t_end:
                break
            self._seq += 1
            bisect.insort(self._pending, (tn, NHC, self._seq, self._templates[NHC].copy()))
            self._nhc_next += 1

    def _due_events(self, t_end: float):
        """Pop the pending events up to ``t_end`` as kernel arrays (and keep them in the window)."""
        p = self._pending
        if not p or p[0][0] > t_end:
            return self._no_ev, []
        i = bisect.bisect_right(p, (t_end, _INF))
        due = p[:i]
        del p[:i]
        if i > 8:
            ev_t = np.array([e[0] for e in due])
            ev_ty = np.array([e[1] for e in due], np.int64)
            ev_d = np.array([e[3] for e in due])
            return (ev_t, ev_ty, ev_d), due
        # few events (the usual case): reusable arrays, filled row by row (the kernel
        # only reads them during the call)
        ev = self._ev_cache.get(i)
        if ev is None:
            ev = self._ev_cache[i] = (np.empty(i), np.empty(i, np.int64), np.empty((i, EVENT_DATA_COLS)))
        ev_t, ev_ty, ev_d = ev
        for j in range(i):
            e = due[j]
            ev_t[j] = e[0]
            ev_ty[j] = e[1]
            ev_d[j] = e[3]
        return ev, due

    # ------------------------------------------------------------------ kernel calls
    def _init_ring(self, dt0: float) -> None:
        hc = self.health
        dt0 = dt0 if dt0 > 0 else 0.01
        self._cap = int(math.ceil(hc.latency_s / dt0 * 2.0)) + 4 * hc.snapshot_every + 16
        self._ring_t = np.empty(self._cap)
        self._ring_dth = np.empty((self._cap, 3))
        self._ring_dv = np.empty((self._cap, 3))
        self._ring_fl = np.empty(self._cap, np.int64)
        self._bind()

    def _bind(self) -> None:
        """Cache the views the per-sample fast path writes through (after the state or
        the ring buffers are (re)allocated: construction, first samples, resume)."""
        self._si = self.state.si
        st = self.state
        self._state_args = (st.sv, st.sm, st.si)
        self._entry = None     # run_filter's compiled overload for this binding's argument types (_kernel)
        self._mv_si = memoryview(self.state.si)
        self._mv_sv = memoryview(self.state.sv)
        if self._ring_t is not None:
            self._mv_t = memoryview(self._ring_t)
            self._mv_fl = memoryview(self._ring_fl)
            self._mv_dth = memoryview(self._ring_dth).cast("B").cast("d")
            self._mv_dv = memoryview(self._ring_dv).cast("B").cast("d")

    def _snap_buffers(self, N: int):
        every = int(self.health.snapshot_every)
        S = N // every + 1
        if S == 1:
            return self._snap1
        b = self._out_cache.get(("snap", S))
        if b is None:
            b = self._out_cache[("snap", S)] = (
                every, np.empty((S, len(self.state.sv))), np.empty((S,) + self.state.sm.shape),
                np.empty((S, len(self.state.si)), np.int64), np.empty((S, 3), np.int64))
        return b

    def _run_rows(self, t, dth, dv, fl, store: bool) -> None:
        """Run the kernel over rows that follow the current state (one call), store them
        in the ring, and keep the states the kernel stored every ``snapshot_every``."""
        N = len(t)
        g0 = self._mv_si[SI_K]
        if store:
            i = g0 % self._cap
            if i + N <= self._cap:
                self._ring_t[i:i + N] = t
                self._ring_dth[i:i + N] = dth
                self._ring_dv[i:i + N] = dv
                self._ring_fl[i:i + N] = fl
                # the kernel reads the rows from the ring (same values, no extra arrays)
                self._kernel(self._ring_t, self._ring_dth, self._ring_dv, self._ring_fl, i, i + N, g0,
                             float(t[N - 1]))
                return
            idx = (g0 + np.arange(N)) % self._cap
            self._ring_t[idx] = t
            self._ring_dth[idx] = dth
            self._ring_dv[idx] = dv
            self._ring_fl[idx] = fl
        self._kernel(t, dth, dv, fl, 0, N, g0, float(t[N - 1]))

    def _kernel(self, t, dth, dv, fl, k0: int, k1: int, g0: int, t_end: float) -> None:
        """One kernel call over rows ``[k0, k1)`` of ``t, dth, dv, fl`` (global sample
        index of row k0: ``g0``; ``t_end = t[k1 - 1]``) with the events due up to
        ``t_end``; then the records, the stored states and the window bookkeeping."""
        N = k1 - k0
        if self.nhc_pseudo:
            self._nhc_until(t_end)
        p = self._pending
        if p and p[0][0] <= t_end:
            ev, due = self._due_events(t_end)
            E = len(due)
        else:
            ev = self._no_ev
            due = None
            E = 0
        if N == 1 and E <= 16:
            out = self._out1
            outs = self._outs1
        else:
            key = (N, max(16, E))
            c = self._out_cache.get(key)
            if c is None:
                if len(self._out_cache) > 32:
                    self._out_cache.clear()
                o = self.kin.outputs(N, key[1], 4 * (N + key[1]) + 16)
                c = self._out_cache[key] = (o, _out_arrays(o))
            out, outs = c
        snaps = self._snap1 if N < self._snap_every else self._snap_buffers(N)
        entry = self._entry
        if entry is not None:
            n_upd, n_hl, n_used, n_snap = entry(t, dth, dv, fl, k0, k1, self._state_args, self._kconst, ev,
                                                outs[0], outs[1], snaps)
        else:
            args = (t, dth, dv, fl, k0, k1, self._state_args, self._kconst, ev, outs[0], outs[1], snaps)
            n_upd, n_hl, n_used, n_snap = run_filter(*args)
            self._entry = compiled_entry(run_filter, args)
        if due:
            if n_used < E:  # cannot happen (all due events are <= t_end); keep them pending
                for e in due[n_used:]:
                    bisect.insort(self._pending, e)
                due = due[:n_used]
            self._window.extend(due)
        # records
        if out is self._out1:
            self._last_out = NavOutput(t_end, self._nav1.copy(), self._std1.copy(), self._mv_flag1[0], g0)
        else:
            self._last_out = NavOutput(t_end, out.nav[N - 1].copy(), out.std[N - 1].copy(), int(out.flags[N - 1]),
                                       g0 + N - 1)
        if n_hl:
            self._h_hl.append(out.hl[:n_hl].copy())
        if n_upd:
            sm = None
            if self._keep_smoother:
                sm = (out.sm_Pm[:n_upd].copy(), out.sm_Pp[:n_upd].copy(), out.sm_dx[:n_upd].copy(),
                      out.sm_Phi[:n_upd].copy())
            self._h_upd.append((out.upd[:n_upd].copy(), sm))
        if self.keep_history:
            self._h_t.put(g0, t[k0:k1])
            self._h_nav.put(g0, out.nav[:N])
            self._h_std.put(g0, out.std[:N])
            self._h_flag.put(g0, out.flags[:N])
        if n_snap:
            every, ssv, ssm, ssi, sk = snaps
            dq = self._snaps
            for j, g in enumerate(sk[:n_snap, 0].tolist()):
                dq.append((g, float(t[k0 + g - g0]), FilterState(ssv[j], ssm[j], ssi[j])))
            # the written rows now belong to the stored states (views, no copy): fresh
            # buffers for the next call
            fresh = (every, np.empty_like(ssv), np.empty_like(ssm), np.empty_like(ssi), sk)
            if snaps is self._snap1:
                self._snap1 = fresh
            else:
                self._out_cache[("snap", len(ssv))] = fresh
            self._trim_window()

    def _trim_window(self) -> None:
        """Drop snapshots older than the latency window and the events / records before them."""
        snaps = self._snaps
        if not snaps:
            return
        g_newest, t_newest, _ = snaps[-1]
        keep_t = t_newest - self.health.latency_s
        g_lim = g_newest - self._cap + 1
        while len(snaps) > 1 and (snaps[1][1] <= keep_t or snaps[0][0] <= g_lim):
            snaps.popleft()
        g_old, t_old, _ = snaps[0]
        w = self._window
        if w and w[0][0] <= t_old:
            i = bisect.bisect_right(w, (t_old, _INF))
            del w[:i]
        if not self.keep_history and len(self._h_upd) + len(self._h_hl) > 256:
            self._finalize_before(g_old)

    def _finalize_before(self, g_old: int) -> None:
        """Without history: fold update / health rows of samples <= g_old into counts."""
        from ..sensors import EVENT_NAMES
        keep = []
        old_blocks = []
        for u, sm in self._h_upd:
            if u[-1, U_K] <= g_old:
                old_blocks.append(u)
            elif u[0, U_K] <= g_old:
                old = u[:, U_K] <= g_old
                old_blocks.append(u[old])
                keep.append((u[~old], None))
            else:
                keep.append((u, sm))
        if old_blocks:
            uo = np.concatenate(old_blocks)
            code = uo[:, 1].astype(np.int64) * 2 + (uo[:, 3] != 0)
            for c, v in zip(*np.unique(code, return_counts=True)):
                self._upd_counts_final[(EVENT_NAMES[c // 2], "accepted" if c % 2 else "rejected")] += int(v)
        self._h_upd = keep
        keep_h = []
        for h in self._h_hl:
            old = h[:, 3] <= g_old
            if old.any():
                self.health_log.add_kernel_rows(h[old])
                if (~old).any():
                    keep_h.append(h[~old])
            else:
                keep_h.append(h)
        self._h_hl = keep_h

    def update_counts(self) -> dict:
        """Processed / accepted / rejected updates per measurement type so far."""
        from ..sensors import EVENT_NAMES
        c = Counter(self._upd_counts_final)
        for u, _ in self._h_upd:
            for row in u:
                c[(EVENT_NAMES[int(row[1])], "accepted" if row[3] else "rejected")] += 1
        out = {}
        for (name, what), v in c.items():
            d = out.setdefault(name, {"processed": 0, "accepted": 0, "rejected": 0})
            d[what] += v
            d["processed"] += v
        return out

    def _snapshot_before(self, te: float):
        """Newest stored state strictly before ``te`` whose samples are still in the ring."""
        for snap in reversed(self._snaps):
            if snap[1] < te:
                return snap
        return None

    def _rollback(self, snap) -> None:
        """Restore ``snap`` and re-process the buffered IMU samples after it with every
        event after its time (the processed ones in the window and the pending ones)."""
        g_s, t_s, st = snap
        g_new = self.state.samples - 1
        # events processed after the snapshot go back to pending
        w = self._window
        i = bisect.bisect_right(w, (t_s, _INF))
        for e in w[i:]:
            bisect.insort(self._pending, e)
        del w[i:]
        # records after the snapshot are dropped (re-written by the re-run). The record
        # blocks are in sample order (rows too): only the newest ones can be affected
        ups = self._h_upd
        j = len(ups)
        while j and ups[j - 1][0][0, U_K] > g_s:
            j -= 1
        del ups[j:]
        if j and ups[j - 1][0][-1, U_K] > g_s:
            u, sm = ups[j - 1]
            m = u[:, U_K] <= g_s
            ups[j - 1] = (u[m], None if sm is None else tuple(a[m] for a in sm))
        hls = self._h_hl
        j = len(hls)
        while j and hls[j - 1][0, 3] > g_s:
            j -= 1
        del hls[j:]
        if j and hls[j - 1][-1, 3] > g_s:
            h = hls[j - 1]
            hls[j - 1] = h[h[:, 3] <= g_s]
        # snapshots after it are invalid
        while self._snaps and self._snaps[-1][0] > g_s:
            self._snaps.pop()
        self.state.assign(st)
        self.rollbacks += 1
        idx = np.arange(g_s + 1, g_new + 1) % self._cap
        self.reprocessed_samples += len(idx)
        t = self._ring_t[idx]
        dth = self._ring_dth[idx]
        dv = self._ring_dv[idx]
        fl = self._ring_fl[idx]
        if len(idx):
            self._run_rows(t, dth, dv, fl, store=False)


_F64 = np.dtype(np.float64)
_FLOAT_TYPES = (float, np.float64)


def _plain3(x) -> list | None:
    """``x`` as three Python floats when it is a plain 3-vector (a (3,) float64 array,
    or a list / tuple of three floats), else None."""
    tx = type(x)
    if tx is np.ndarray:
        if x.shape == (3,) and x.dtype == _F64:
            return x.tolist()
        return None
    if (tx is list or tx is tuple) and len(x) == 3:
        a, b, c = x
        if type(a) in _FLOAT_TYPES and type(b) in _FLOAT_TYPES and type(c) in _FLOAT_TYPES:
            return [float(a), float(b), float(c)]
    return None


def _out_arrays(out: KernelOutputs) -> tuple:
    """The ``outs`` and ``smoother`` arguments of :func:`run_filter` for ``out``."""
    return out.arrays(), out.smoother()


def _event_templates(cfg: FilterConfig) -> dict:
    """One event row per type with every configuration-dependent column filled, built
    by :func:`terranav.engine.events.build_events` itself on minimal synthetic streams (so
    that streamed rows equal batch rows); measured columns are overwritten per sample."""
    from dataclasses import replace

    c = replace(cfg, zupt=True, zupt_source="odometer", odometer_max_rate=None, use_gnss_velocity=True,
                time_offset=0.0, odometer_time_offset=0.0)
    t = np.array([0.0, 0.01, 0.02])
    imu = ImuData(t, np.zeros((3, 3)), np.tile([0.0, 0.0, -9.8], (3, 1)), kind="rate")
    gnss = GnssData(np.array([0.01]), np.array([[0.5, 0.5, 100.0]]), std_ned=np.ones((1, 3)),
                    vel_n=np.zeros((1, 3)), vel_std=np.ones((1, 3)))
    odo = OdometerData(np.array([0.005, 0.015]), np.array([10.0, 0.0]), np.ones(2))
    ev_t, ev_ty, ev_d = build_events(imu, c, gnss, odo)
    tpl = {}
    for ty, d in zip(ev_ty, ev_d):
        tpl.setdefault(int(ty), d.copy())
    # NHC rows (no odometer) carry the vehicle-row constants without speed
    c2 = replace(c, use_nhc=True, nhc_rate=100.0, zupt=False)
    imu2 = ImuData(np.linspace(0.0, 0.05, 6), np.zeros((6, 3)), np.tile([0.0, 0.0, -9.8], (6, 1)), kind="rate")
    e2 = build_events(imu2, replace(c2, use_nhc=cfg.use_nhc))
    nhc = [d for ty, d in zip(e2[1], e2[2]) if ty == NHC]
    tpl[NHC] = nhc[0].copy() if nhc else np.zeros(EVENT_DATA_COLS)
    for k in (GNSS_POS, GNSS_VEL, ODO, ZUPT, ZARU):
        if k not in tpl:
            raise ConfigError(f"could not build the event template of type {k}")
    return tpl


# ---- checkpoint support (file format in terranav.engine.checkpoint) ----------------------------------
def _events_to_arrays(evs: list, prefix: str) -> dict:
    return {f"{prefix}_t": np.array([e[0] for e in evs], float),
            f"{prefix}_kind": np.array([e[1] for e in evs], np.int64),
            f"{prefix}_seq": np.array([e[2] for e in evs], np.int64),
            f"{prefix}_data": np.array([e[3] for e in evs], float).reshape(len(evs), EVENT_DATA_COLS)}


def _events_from_arrays(a: dict, prefix: str) -> list:
    return [(float(t), int(k), int(q), d.copy()) for t, k, q, d in
            zip(a[f"{prefix}_t"], a[f"{prefix}_kind"], a[f"{prefix}_seq"], a[f"{prefix}_data"])]


def stream_state(sn: StreamNavigator) -> tuple[dict, dict]:
    """Everything a :class:`StreamNavigator` needs to continue exactly: (arrays, meta)."""
    st = sn.state
    arrays = {"sv": st.sv, "sm": st.sm, "si": st.si}
    S = len(sn._snaps)
    arrays["snap_g"] = np.array([s[0] for s in sn._snaps], np.int64)
    arrays["snap_t"] = np.array([s[1] for s in sn._snaps], float)
    arrays["snap_sv"] = np.array([s[2].sv for s in sn._snaps]).reshape(S, len(st.sv))
    arrays["snap_sm"] = np.array([s[2].sm for s in sn._snaps]).reshape((S,) + st.sm.shape)
    arrays["snap_si"] = np.array([s[2].si for s in sn._snaps], np.int64).reshape(S, len(st.si))
    arrays.update(_events_to_arrays(sn._pending, "pending"))
    arrays.update(_events_to_arrays(sn._window, "window"))
    if sn._ring_t is not None:
        arrays.update(ring_t=sn._ring_t, ring_dth=sn._ring_dth, ring_dv=sn._ring_dv, ring_fl=sn._ring_fl)
    from .filter_kernel import upd_cols
    n = sn.n
    ups = [u for u, _ in sn._h_upd]
    arrays["h_upd"] = np.concatenate(ups) if ups else np.zeros((0, upd_cols(n)))
    arrays["h_upd_len"] = np.array([len(u) for u in ups], np.int64)
    if sn.config.smoother and sn.keep_history and sn._h_upd:
        for i, name in enumerate(("h_sm_pm", "h_sm_pp", "h_sm_dx", "h_sm_phi")):
            arrays[name] = np.concatenate([sm[i] for _, sm in sn._h_upd])
    arrays["h_hl"] = np.concatenate(sn._h_hl) if sn._h_hl else np.zeros((0, HL_COLS))
    if sn.keep_history:
        arrays.update(h_t=sn._h_t.view(), h_nav=sn._h_nav.view(), h_std=sn._h_std.view(), h_flag=sn._h_flag.view())
    lo = sn._last_out
    first = sn._first
    meta = {
        "imu_kind": sn.imu_kind, "keep_history": sn.keep_history, "nhc_pseudo": sn.nhc_pseudo,
        "clock_offset": sn._clock_offset, "t_last": sn._t_last,
        "raw_last": None if sn._raw_last is None else list(sn._raw_last),
        "dt_nominal": sn._dt_nominal, "suspects": [[t, list(v)] for t, v in sn._suspects],
        "stuck_run": sn._stuck_run,
        "first": None if first is None else [first[0], first[1].tolist(), first[2].tolist(), int(first[3])],
        "nhc_next": sn._nhc_next, "t0": sn._t0,
        "gnss_prev": None if sn._gnss_prev is None else list(sn._gnss_prev), "gnss_same": sn._gnss_same,
        "gnss_times": list(sn._gnss_times), "seq": sn._seq, "cap": sn._cap,
        "rollbacks": sn.rollbacks, "reprocessed_samples": sn.reprocessed_samples,
        "rejections": dict(sn.rejections), "accepted": dict(sn.accepted),
        "health_events": sn.health_log.events, "health_counts": dict(sn.health_log.counts),
        "health_dropped": sn.health_log.dropped,
        "upd_counts_final": [[k[0], k[1], v] for k, v in sn._upd_counts_final.items()],
        "last_out": None if lo is None else [lo.t_s, lo.nav.tolist(), lo.std.tolist(), lo.flags, lo.sample,
                                              lo.initializing],
    }
    return arrays, meta


def restore_stream(sn: StreamNavigator, arrays: dict, meta: dict, source: str = "checkpoint") -> None:
    """Inverse of :func:`stream_state` on a freshly constructed navigator (same config).

    ``arrays`` and ``meta`` are checked first (:func:`terranav.engine.checkpoint.check_stream`:
    dtypes, shapes from the kernel layout, value ranges, invariants between members);
    anything wrong raises a one-line InputError naming ``source`` and the member, and
    nothing of ``sn`` is changed.
    """
    from .checkpoint import check_stream

    check_stream(arrays, meta, sn.config, sn.health, source)
    if bool(meta["keep_history"]) != sn.keep_history:
        raise InputError("meta.keep_history differs from the navigator's", source, field="meta")
    sn.state = FilterState(arrays["sv"].copy(), arrays["sm"].copy(), arrays["si"].copy())
    sn._snaps = deque((int(g), float(t), FilterState(a.copy(), b.copy(), c.copy())) for g, t, a, b, c in
                      zip(arrays["snap_g"], arrays["snap_t"], arrays["snap_sv"], arrays["snap_sm"], arrays["snap_si"]))
    sn._pending = _events_from_arrays(arrays, "pending")
    sn._window = _events_from_arrays(arrays, "window")
    sn._cap = int(meta["cap"])
    if "ring_t" in arrays:
        sn._ring_t = arrays["ring_t"].copy()
        sn._ring_dth = arrays["ring_dth"].copy()
        sn._ring_dv = arrays["ring_dv"].copy()
        sn._ring_fl = arrays["ring_fl"].copy()
    ups, i = [], 0
    sm_all = [arrays.get(k) for k in ("h_sm_pm", "h_sm_pp", "h_sm_dx", "h_sm_phi")]
    for L in arrays["h_upd_len"]:
        L = int(L)
        sm = None if sm_all[0] is None else tuple(a[i:i + L].copy() for a in sm_all)
        ups.append((arrays["h_upd"][i:i + L].copy(), sm))
        i += L
    sn._h_upd = ups
    sn._h_hl = [arrays["h_hl"].copy()] if len(arrays["h_hl"]) else []
    if meta["keep_history"]:
        for name, g in (("h_t", sn._h_t), ("h_nav", sn._h_nav), ("h_std", sn._h_std), ("h_flag", sn._h_flag)):
            g.put(0, arrays[name])
    sn._clock_offset = float(meta["clock_offset"])
    sn._t_last = meta["t_last"]
    sn._raw_last = None if meta["raw_last"] is None else tuple(float(v) for v in meta["raw_last"])
    sn._dt_nominal = meta["dt_nominal"]
    sn._suspects = [(float(t), tuple(float(x) for x in v)) for t, v in meta["suspects"]]
    sn._stuck_run = int(meta["stuck_run"])
    f = meta["first"]
    sn._first = None if f is None else (float(f[0]), np.array(f[1]), np.array(f[2]), int(f[3]))
    sn._nhc_next = int(meta["nhc_next"])
    sn._t0 = meta["t0"]
    sn._gnss_prev = None if meta["gnss_prev"] is None else tuple(float(x) for x in meta["gnss_prev"])
    sn._gnss_same = int(meta["gnss_same"])
    sn._gnss_times = deque((float(t) for t in meta["gnss_times"]), maxlen=64)
    sn._gnss_tset = set(sn._gnss_times)
    sn._seq = int(meta["seq"])
    sn.rollbacks = int(meta["rollbacks"])
    sn.reprocessed_samples = int(meta["reprocessed_samples"])
    sn.rejections = Counter(meta["rejections"])
    sn.accepted = Counter(meta["accepted"])
    sn.health_log = HealthLog()
    sn.health_log.events = list(meta["health_events"])
    sn.health_log.counts = Counter(meta["health_counts"])
    sn.health_log.dropped = int(meta["health_dropped"])
    sn._upd_counts_final = Counter({(a, b): int(v) for a, b, v in meta["upd_counts_final"]})
    lo = meta["last_out"]
    sn._last_out = None if lo is None else NavOutput(float(lo[0]), np.array(lo[1]), np.array(lo[2]), int(lo[3]),
                                                     int(lo[4]), bool(lo[5]))
    st = sn.state
    sn._snap1 = (int(sn.health.snapshot_every), np.empty((1, len(st.sv))), np.empty((1,) + st.sm.shape),
                 np.empty((1, len(st.si)), np.int64), np.empty((1, 3), np.int64))
    sn._bind()
