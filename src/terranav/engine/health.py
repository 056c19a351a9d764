"""Filter health supervision settings and the health log (issue 7).

:class:`HealthConfig` holds the thresholds of the supervision done inside the compiled
loop (:mod:`terranav.engine.filter_kernel`: IMU gaps, covariance positive definiteness,
non-finite states, NIS monitoring, re-initialization from GNSS) and by the streaming
front end (:mod:`terranav.engine.streaming`: bad samples, timing faults, late measurements).
:class:`HealthLog` is the record of every such event; a solution carries it in
``Solution.info["health"]`` (as plain dicts and lists, so that reports and JSON can
show it) and the per-sample flag bits in ``Solution.flags``.

References
----------
.. [1] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
       Navigation Systems*, 2nd ed., 2013, section 17.3 (integrity monitoring,
       innovation-based fault detection).
.. [2] Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with Applications to
       Tracking and Navigation*, 2001, section 5.4 (NIS consistency tests).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..core.exceptions import ConfigError
from .filter_kernel import (FLAG_NAMES, HL_COLS, KERNEL_HEALTH_NAMES, RO_CHECK_EVERY, RO_GAP_ACC_SIGMA,
                            RO_GAP_DEGRADED, RO_GAP_RATE_SIGMA, RO_MIN_EIG, RO_NIS_ALPHA, RO_NIS_HIGH,
                            RO_REINIT_AFTER, RO_REINIT_ATT_STD, RO_REINIT_POS_STD, RO_REINIT_VEL_STD,
                            RO_SAT_Q_SCALE, ROPTS_SIZE, IF_SATURATED, IF_STUCK, RO_DRIFT_ACC, RO_DRIFT_VEL,
                            RO_JUMP_SIGMAS, RO_REINIT_CONFIRM, RO_REINIT_MIN_SIGMAS, RO_SOFT_RECOVERY)
from ..sensors import EVENT_NAMES
from ..core.units import D2R  # noqa: F401  (kept as health.D2R)


@dataclass
class HealthConfig:
    """Thresholds of the filter's health supervision (SI units).

    Attributes
    ----------
    gap_degraded_s : an IMU interval longer than this is a long gap: the held
        increments propagate across it, the covariance is inflated and the solution
        is flagged ``degraded`` until the next accepted GNSS position [s].
    gap_accel_sigma_mps2, gap_rate_sigma_rps : the unknown specific force [m/s^2] and
        angular rate [rad/s] over a long gap (1-sigma) that inflate the covariance.
    max_gap_s : (streaming) an IMU time step longer than this, or backwards, is a timing
        suspect: a glitch if it does not persist; if it does, a clock jump (backwards, or
        forwards with the other clocks jumping too) or a data gap (forwards with aiding
        stamped inside it), see ``clock_decide_s`` [s].
    clock_confirm : (streaming) consecutive samples that must continue from a jumped
        time stamp before the jump is a clock jump or a data gap.
    clock_decide_s : (streaming) a forward step longer than ``max_gap_s`` is a data gap
        (the stamps are kept) when aiding measurements stamped inside the gap arrived,
        a clock jump (re-based) when aiding arrives stamped on the jumped clock and none
        inside the gap; the samples after the step are held for up to this long (their
        own time) for that evidence; without it the step is ambiguous: the stamps of the
        source are kept and the gap flagged [s].
    gyro_range_rps, accel_range_mps2 : sensor range; a sample with a component at
        (99.9 % of) the range is flagged saturated (None: not checked).
    saturation_q_scale : process-noise factor for saturated samples.
    stuck_samples : this many bit-identical consecutive IMU samples mark the IMU as
        stuck (frozen output), flagged until the output changes.
    reinit_after : consecutive rejected GNSS positions after which the position may be
        re-initialized from GNSS (0: never). Only when the filter has really diverged:
        the run is consistent (no jump, below), and the residual is at least
        ``reinit_min_sigmas`` fix sigmas; otherwise the fixes stay rejected, the run is
        logged ``reinit_refused`` and its epochs are flagged ``untrusted``.
    reinit_drift_speed_mps, reinit_drift_accel_mps2 : the velocity [m/s] and acceleration
        [m/s^2] error that the INS drift of a land vehicle can plausibly reach: over an
        interval dt the GNSS residual (INS minus GNSS) can grow by at most
        ``speed dt + accel dt^2 / 2`` beyond the noise.
    gnss_jump_sigmas : consecutive GNSS residuals differing by more than this many
        sigmas of their noise (fix and INS prediction) plus the possible drift are a
        jump: a GNSS fault, whose fixes stay rejected until the drift possible since the
        last fix accepted inside the gate covers the residual.
    reinit_min_sigmas : residual (Mahalanobis, in fix sigmas) below which a consistent
        drift is not a divergence: the position covariance is inflated instead
        (``soft_recovery``) so that the next fix is accepted inside the gate.
    soft_recovery : see ``reinit_min_sigmas``.
    reinit_confirm : accepted GNSS positions after a re-initialization before the
        solution is trusted again (flagged ``untrusted`` until then).
    nis_window : length of the NIS moving average (per measurement type).
    nis_high : bound on the moving average of NIS / m (its expectation is 1).
    check_every : full positive-definiteness check of the covariance every N IMU
        samples (also whenever the state is not finite).
    min_eig_rel : eigenvalue floor of the covariance repair, on the correlation matrix
        (at least 1e-12).
    reinit_pos_std_m, reinit_vel_std_mps, reinit_att_std_rad : sigmas after a
        re-initialization (at least those of the initial covariance; the position
        sigma is at least the fix's).
    latency_s : (streaming) measurements up to this much older than the newest IMU
        sample are applied at their own epoch by re-processing from a stored state;
        older ones are rejected and counted.
    snapshot_every : (streaming) IMU samples between stored states.
    gnss_stuck_fixes : (streaming) bit-identical consecutive GNSS positions while the
        INS moves faster than ``stuck_speed_mps`` after which the receiver is
        considered stuck and its fixes rejected.
    stuck_speed_mps : see ``gnss_stuck_fixes``.
    hold_increments : increment-type IMU data: an interval longer than 1.5 times the
        nominal one means lost samples (their increments are gone), so the sample's
        increment is scaled by interval / nominal (its rate held over the gap). False:
        increments accumulate over gaps (the IMU integrates through them).
    """

    gap_degraded_s: float = 0.5
    gap_accel_sigma_mps2: float = 1.0
    gap_rate_sigma_rps: float = 3.0 * D2R
    max_gap_s: float = 5.0
    clock_confirm: int = 5
    clock_decide_s: float = 1.0
    gyro_range_rps: float | None = None
    accel_range_mps2: float | None = None
    saturation_q_scale: float = 100.0
    stuck_samples: int = 50
    reinit_after: int = 10
    reinit_drift_speed_mps: float = 0.5
    reinit_drift_accel_mps2: float = 0.1
    gnss_jump_sigmas: float = 5.0
    reinit_min_sigmas: float = 10.0
    soft_recovery: bool = True
    reinit_confirm: int = 3
    nis_window: int = 20
    nis_high: float = 3.0
    check_every: int = 100
    min_eig_rel: float = 1e-9
    reinit_pos_std_m: float = 0.0
    reinit_vel_std_mps: float = 1.0
    reinit_att_std_rad: float = 2.0 * D2R
    latency_s: float = 1.0
    snapshot_every: int = 10
    gnss_stuck_fixes: int = 3
    stuck_speed_mps: float = 1.0
    hold_increments: bool = True

    #: upper bounds of the settings (``latency_s`` and ``snapshot_every`` size the
    #: streaming navigator's IMU ring and stored states; the others are sanity limits)
    LIMITS = {"gap_degraded_s": 3600.0, "max_gap_s": 86400.0, "saturation_q_scale": 1e12, "nis_high": 1e12,
              "latency_s": 600.0, "gap_accel_sigma_mps2": 1e4, "gap_rate_sigma_rps": 1e3, "min_eig_rel": 1.0,
              "reinit_pos_std_m": 1e7, "reinit_vel_std_mps": 1e4, "reinit_att_std_rad": 10.0,
              "stuck_speed_mps": 1e3, "clock_confirm": 10_000, "stuck_samples": 10**9, "nis_window": 10**9,
              "check_every": 10**9, "snapshot_every": 10_000, "gnss_stuck_fixes": 10**6, "reinit_after": 10**9}

    def validate(self) -> "HealthConfig":
        """Check every setting: finite, sign, and at most :attr:`LIMITS` (ConfigError with
        the allowed range)."""
        lim = self.LIMITS

        def pos(name, strict=True):
            v = getattr(self, name)
            try:
                ok = v is not None and bool(np.isfinite(v)) and (v > 0 if strict else v >= 0) and v <= lim[name]
            except TypeError:
                ok = False
            if not ok:
                raise ConfigError(f"health.{name}: expected a finite number in {'(' if strict else '['}0, "
                                  f"{lim[name]:g}], got {v!r}")

        def count(name, lo):
            v = getattr(self, name)
            whole = isinstance(v, (int, np.integer)) or (isinstance(v, float) and v.is_integer())
            if isinstance(v, bool) or not whole or not lo <= v <= lim[name]:
                raise ConfigError(f"health.{name}: expected an integer in [{lo}, {lim[name]}], got {v!r}")

        for name in ("gap_degraded_s", "max_gap_s", "saturation_q_scale", "nis_high", "latency_s"):
            pos(name)
        for name in ("gap_accel_sigma_mps2", "gap_rate_sigma_rps", "min_eig_rel", "reinit_pos_std_m",
                     "reinit_vel_std_mps", "reinit_att_std_rad", "stuck_speed_mps"):
            pos(name, strict=False)
        for name in ("clock_confirm", "stuck_samples", "nis_window", "check_every", "snapshot_every",
                     "gnss_stuck_fixes"):
            count(name, 1)
        count("reinit_after", 0)
        if self.max_gap_s < self.gap_degraded_s:
            raise ConfigError("health.max_gap_s must be >= health.gap_degraded_s")
        for name in ("gyro_range_rps", "accel_range_mps2"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ConfigError(f"health.{name} must be positive or None, got {v!r}")
        self._validate_gnss_supervision()
        return self

    def _validate_gnss_supervision(self) -> None:
        for name in ("reinit_drift_speed_mps", "reinit_drift_accel_mps2", "clock_decide_s"):
            v = getattr(self, name)
            if v is None or not np.isfinite(v) or v < 0:
                raise ConfigError(f"health.{name} must be non-negative, got {v!r}")
        for name in ("gnss_jump_sigmas", "reinit_min_sigmas"):
            v = getattr(self, name)
            if v is None or not np.isfinite(v) or v <= 0:
                raise ConfigError(f"health.{name} must be positive, got {v!r}")
        if int(self.reinit_confirm) < 0:
            raise ConfigError(f"health.reinit_confirm must be >= 0, got {self.reinit_confirm!r}")

    def to_array(self) -> np.ndarray:
        """The kernel's float option vector (``RO_*`` offsets)."""
        self.validate()
        r = np.zeros(ROPTS_SIZE)
        r[RO_GAP_DEGRADED] = self.gap_degraded_s
        r[RO_GAP_ACC_SIGMA] = self.gap_accel_sigma_mps2
        r[RO_GAP_RATE_SIGMA] = self.gap_rate_sigma_rps
        r[RO_SAT_Q_SCALE] = self.saturation_q_scale
        r[RO_REINIT_AFTER] = int(self.reinit_after)
        r[RO_NIS_ALPHA] = 1.0 / int(self.nis_window)
        r[RO_NIS_HIGH] = self.nis_high
        r[RO_CHECK_EVERY] = int(self.check_every)
        r[RO_MIN_EIG] = self.min_eig_rel
        r[RO_REINIT_POS_STD] = self.reinit_pos_std_m
        r[RO_REINIT_VEL_STD] = self.reinit_vel_std_mps
        r[RO_REINIT_ATT_STD] = self.reinit_att_std_rad
        r[RO_DRIFT_VEL] = self.reinit_drift_speed_mps
        r[RO_DRIFT_ACC] = self.reinit_drift_accel_mps2
        r[RO_JUMP_SIGMAS] = self.gnss_jump_sigmas
        r[RO_REINIT_MIN_SIGMAS] = self.reinit_min_sigmas
        r[RO_SOFT_RECOVERY] = 1.0 if self.soft_recovery else 0.0
        r[RO_REINIT_CONFIRM] = int(self.reinit_confirm)
        return r

    def imu_flags(self, gyro_rate: np.ndarray, accel: np.ndarray, prev_gyro=None, prev_accel=None,
                  stuck_run: int = 0) -> tuple[np.ndarray, int]:
        """Input flags (saturated, stuck) for IMU rows.

        ``gyro_rate`` [rad/s] and ``accel`` [m/s^2] are rates (or increments: the
        identical-sample test does not care; the range test needs rates).
        ``prev_*`` is the row before the first one and ``stuck_run`` the length of the
        run of identical rows it ended (for chunked use). Returns the flags and the
        run length at the last row.
        """
        N = len(gyro_rate)
        flags = np.zeros(N, np.int64)
        if self.gyro_range_rps is not None:
            flags[(np.abs(gyro_rate) >= 0.999 * self.gyro_range_rps).any(axis=1)] |= IF_SATURATED
        if self.accel_range_mps2 is not None:
            flags[(np.abs(accel) >= 0.999 * self.accel_range_mps2).any(axis=1)] |= IF_SATURATED
        if N == 0:
            return flags, stuck_run
        same = np.zeros(N, bool)
        if N > 1:
            same[1:] = (gyro_rate[1:] == gyro_rate[:-1]).all(axis=1) & (accel[1:] == accel[:-1]).all(axis=1)
        if prev_gyro is not None:
            same[0] = bool(np.all(gyro_rate[0] == prev_gyro) and np.all(accel[0] == prev_accel))
        # run length of identical rows ending at each row (the row itself counts)
        idx = np.arange(N)
        last_reset = np.maximum.accumulate(np.where(~same, idx, -1))
        run = np.where(last_reset >= 0, idx - last_reset + 1, stuck_run + idx + 1)
        r = int(run[-1])
        flags[run >= int(self.stuck_samples)] |= IF_STUCK
        return flags, r


def hold_increments_over_gaps(dt: np.ndarray, dth: np.ndarray, dv: np.ndarray, dt_nominal: float):
    """Scale the increment rows whose interval ``dt`` exceeds 1.5 ``dt_nominal`` by
    ``dt / dt_nominal`` (in place; lost samples filled with the held rate). Returns the
    number of rows scaled."""
    gap = dt > 1.5 * dt_nominal
    if gap.any():
        f = (dt[gap] / dt_nominal)[:, None]
        dth[gap] *= f
        dv[gap] *= f
    return int(gap.sum())


#: :func:`screen_imu_packet` results
PACKET_WRITTEN = 0
PACKET_NOT_CLEAN = 1
PACKET_GENERAL = 2


@njit(cache=True)
def screen_imu_packet(t, gyro, accel, t_last, offset, max_gap, dt_nominal, prev_gyro_x,
                      ring_t, ring_dth, ring_dv, ring_fl, i0):
    """Screen a packet of increment-type IMU rows for the streaming fast path and, when
    it needs no further treatment, copy it into rows ``i0 ..`` of the re-processing ring.

    Parameters
    ----------
    t : (N,) raw stamps [s]; ``offset`` [s] is added (the stream's clock offset).
    gyro, accel : (N, 3) angle [rad] and velocity [m/s] increments.
    t_last : internal stamp of the previous accepted sample [s].
    max_gap : longest acceptable step [s] (``HealthConfig.max_gap_s``).
    dt_nominal : nominal sampling interval [s]; prev_gyro_x : x increment of the
        previous sample (frozen-output pre-test).
    ring_t, ring_dth, ring_dv, ring_fl : the ring rows written (flags 0).

    Returns
    -------
    int
        ``PACKET_NOT_CLEAN`` (a non-finite value, a stamp not after its predecessor or a
        step longer than ``max_gap``: the samples go one by one through the timing
        checks), ``PACKET_GENERAL`` (clean, but a step longer than 1.5 ``dt_nominal``
        (held increments) or an x increment equal to its predecessor's (possible frozen
        output): the general packet path), or ``PACKET_WRITTEN`` (written to the ring).
    """
    N = t.shape[0]
    prev = t_last
    dmax = 0.0
    for k in range(N):
        tk = t[k] + offset if offset != 0.0 else t[k]
        d = tk - prev
        if not d > 0.0:
            return PACKET_NOT_CLEAN
        if d > dmax:
            dmax = d
        prev = tk
        for j in range(3):
            if not (math.isfinite(gyro[k, j]) and math.isfinite(accel[k, j])):
                return PACKET_NOT_CLEAN
    if dmax > max_gap:
        return PACKET_NOT_CLEAN
    if dmax > 1.5 * dt_nominal or gyro[0, 0] == prev_gyro_x:
        return PACKET_GENERAL
    for k in range(1, N):
        if gyro[k, 0] == gyro[k - 1, 0]:
            return PACKET_GENERAL
    for k in range(N):
        ring_t[i0 + k] = t[k] + offset if offset != 0.0 else t[k]
        ring_fl[i0 + k] = 0
        for j in range(3):
            ring_dth[i0 + k, j] = gyro[k, j]
            ring_dv[i0 + k, j] = accel[k, j]
    return PACKET_WRITTEN


class HealthLog:
    """Every health event of a run: kernel events (from its ``hl`` rows) and front-end
    events (bad samples, timing faults), with counts per kind.

    ``events`` is a list of dicts ``{"t_s", "kind", "value", "sample", "measurement"}``
    (``measurement`` is the event type name or ``""``); ``counts`` a Counter of kinds.
    At most ``max_events`` events are kept (the counts stay complete).
    """

    def __init__(self, max_events: int = 10_000):
        self.events: list[dict] = []
        self.counts: Counter = Counter()
        self.max_events = int(max_events)
        self.dropped = 0

    def add(self, t_s: float, kind: str, value: float = 0.0, sample: int = -1, measurement: str = "",
            count: int = 1) -> None:
        self.counts[kind] += count
        if len(self.events) < self.max_events:
            self.events.append({"t_s": float(t_s), "kind": kind, "value": float(value), "sample": int(sample),
                                "measurement": measurement})
        else:
            self.dropped += 1

    def add_kernel_rows(self, hl: np.ndarray) -> None:
        """Append the kernel's health rows (columns t, code, value, k, event type)."""
        assert hl.ndim == 2 and hl.shape[1] == HL_COLS
        for t_s, code, value, k, et in hl:
            et = int(et)
            self.add(t_s, KERNEL_HEALTH_NAMES[int(code)], value, int(k), EVENT_NAMES[et] if et >= 0 else "")

    def truncate_after(self, t_s: float, kernel_kinds_only: bool = True) -> None:
        """Drop kernel events later than ``t_s`` (re-processing from a stored state
        writes them again); their counts are decremented."""
        keep = []
        for e in self.events:
            if e["t_s"] > t_s and (not kernel_kinds_only or e["kind"] in KERNEL_HEALTH_NAMES):
                self.counts[e["kind"]] -= 1
                if self.counts[e["kind"]] <= 0:
                    del self.counts[e["kind"]]
            else:
                keep.append(e)
        self.events = keep

    def to_dict(self) -> dict:
        return {"counts": dict(sorted(self.counts.items())), "events": list(self.events),
                "events_dropped": self.dropped}


def flag_counts(flags: np.ndarray) -> dict:
    """Number of samples with each flag bit set (``FLAG_NAMES``)."""
    flags = np.asarray(flags, np.int64)
    return {name: int(((flags >> b) & 1).sum()) for b, name in enumerate(FLAG_NAMES)}
