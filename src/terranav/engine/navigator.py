"""The fusion engine: builds the error-state filter from a configuration and typed
sensor streams, runs the compiled loop (:mod:`terranav.engine.filter_kernel`), and returns
a :class:`Solution` (forward and, optionally, RTS-smoothed).

Closed loop (default): after every accepted update the estimated errors are fed back
into the mechanization and the sensor-error compensation, and the fed-back error
state is reset to zero. Open loop (feedforward): the INS runs free and the estimated
errors are only subtracted from the output (SEED-SPEC section 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..core import rotation
from ..core.errors import StateLayout, sparsity_pattern
from ..core.exceptions import InputError
from .filter_kernel import FL_UNTRUSTED, FilterState, apply_correction_s, run_filter
from .kernel_layout import (FO_LEVER_GNSS, FO_LEVER_ODO, FO_THR, FOPTS_SIZE, HL_COLS, IO_CLOSED_LOOP, IO_COV_EVERY,
                            IO_FORCE_FIRST, IO_SCALE_CONSIDER, IO_SMOOTH, IO_YAW_RESET, IOPTS_SIZE, U_EST, U_NIS, U_OK, U_S, U_T, U_TYPE, U_Y,
                            upd_cols)
from ..sensors import EVENT_NAMES
from .health import HealthConfig, HealthLog, flag_counts, hold_increments_over_gaps
from ..core.ins import NAV_SIZE, increments, validate_nav
from ..core.kalman import chi2_thresholds, rts_error_state
from ..core.types import GnssData, ImuData, OdometerData, Trajectory
from .events import build_events
from ..core.filter_config import D2R, FilterConfig, ImuNoise, _vec3

__all__ = ["Navigator", "Solution", "UpdateLog", "FilterConfig", "ImuNoise", "HealthConfig", "build_events", "D2R"]


@dataclass
class UpdateLog:
    """One row per processed measurement event (accepted or rejected)."""

    t: np.ndarray
    kind: np.ndarray            #: int codes, see ``EVENT_NAMES``
    innovation: np.ndarray      #: (K, 3) INS minus aiding (NaN-padded)
    innovation_var: np.ndarray  #: (K, 3) diagonal of HPH^T + R
    nis: np.ndarray
    accepted: np.ndarray
    estimates: np.ndarray       #: (K, n) total estimates of the non-navigation states after the update
    std: np.ndarray             #: (K, n) 1-sigma of every error state after the update
    names: list

    def counts(self) -> dict:
        out = {}
        for code, name in enumerate(EVENT_NAMES):
            sel = self.kind == code
            if sel.any():
                out[name] = {"processed": int(sel.sum()), "accepted": int(self.accepted[sel].sum()),
                             "rejected": int((~self.accepted[sel]).sum())}
        return out

    @classmethod
    def from_rows(cls, upd: np.ndarray, n: int, names: list) -> "UpdateLog":
        """From the kernel's packed update rows (``U_*`` columns)."""
        return cls(upd[:, U_T].copy(), upd[:, U_TYPE].astype(np.int64), upd[:, U_Y:U_Y + 3].copy(),
                   upd[:, U_S:U_S + 3].copy(), upd[:, U_NIS].copy(), upd[:, U_OK] != 0.0,
                   upd[:, U_EST:U_EST + n].copy(), upd[:, U_EST + n:U_EST + 2 * n].copy(), names)


@dataclass
class Solution:
    """Result of a run: the navigation state at every IMU epoch and the filter's log."""

    t: np.ndarray
    nav: np.ndarray             #: (N, 10) lat, lon, h, vN, vE, vD, q_bn
    std: np.ndarray             #: (N, 9) 1-sigma of dr (NED m), dv (m/s), phi (rad)
    updates: UpdateLog
    layout: StateLayout
    smoothed_nav: np.ndarray | None = None
    smoothed_std: np.ndarray | None = None
    time_base: str = ""
    info: dict = field(default_factory=dict)
    #: (N,) int64 health flag bits per IMU epoch (``filter_kernel.FL_*``, names in
    #: ``filter_kernel.FLAG_NAMES``); the events themselves are in ``info["health"]``
    flags: np.ndarray | None = None
    #: (N, 3, 3, 3) covariance blocks of position (NED m^2), velocity ((m/s)^2) and attitude
    #: misalignment (rad^2) per IMU epoch, ``cov_blocks[k, b]`` with b = 0, 1, 2; only with
    #: ``FilterConfig.output_cov_blocks`` (else None)
    cov_blocks: np.ndarray | None = None
    #: the same for the smoothed solution (smoother and ``output_cov_blocks``)
    smoothed_cov_blocks: np.ndarray | None = None

    def trajectory(self, smoothed: bool = False) -> Trajectory:
        nav = self.smoothed_nav if smoothed else self.nav
        std = self.smoothed_std if smoothed else self.std
        if nav is None:
            raise ValueError("no smoothed solution: run with smoother=True")
        tr = Trajectory(self.t, nav[:, 0:3].copy(), nav[:, 3:6].copy(), rotation.quat_to_euler(nav[:, 6:10]),
                        source="terranav-smoothed" if smoothed else "terranav", time_base=self.time_base)
        tr.std = {"pos_ned": std[:, 0:3], "vel_ned": std[:, 3:6], "att": std[:, 6:9]}
        tr.extra = {"q_bn": nav[:, 6:10]}
        if self.flags is not None and len(self.flags) == len(self.t):
            # health per epoch (written with every solution, io.writers.HEALTH_COLUMNS)
            tr.extra["untrusted"] = ((self.flags & FL_UNTRUSTED) != 0).astype(np.int64)
            tr.extra["flags"] = np.asarray(self.flags, np.int64)
        blocks = self.smoothed_cov_blocks if smoothed else self.cov_blocks
        if blocks is not None:
            # full blocks for terranav.analysis.evaluate (NEES with the full 3x3 forms)
            tr.extra.update(cov_pos=blocks[:, 0], cov_vel=blocks[:, 1], cov_att=blocks[:, 2])
        return tr


@njit(cache=True)
def _apply_corrections(nav, corr, lay):
    for k in range(nav.shape[0]):
        apply_correction_s(nav[k], corr[k], lay)


def _initial_covariance(cfg: FilterConfig, lay: StateLayout):
    n = lay.n
    nz = cfg.noise
    P0 = np.zeros((n, n))
    q = np.zeros(n)
    inv_tau = np.zeros(n)

    def put(idx, std):
        P0[idx:idx + 3, idx:idx + 3] = np.diag(_vec3(std, "initial std") ** 2)

    put(lay.P_ID, cfg.init_pos_std)
    put(lay.V_ID, cfg.init_vel_std)
    put(lay.PHI_ID, cfg.init_att_std)
    if cfg.init_vel_att_cov is not None:
        # the velocity-attitude block with its correlation (a start whose velocity is rotated
        # by the uncertain attitude: terranav.estimation.local_start.velocity_attitude_cov)
        idx = np.r_[lay.V_ID:lay.V_ID + 3, lay.PHI_ID:lay.PHI_ID + 3]
        P0[np.ix_(idx, idx)] = np.asarray(cfg.init_vel_att_cov, float)
    q[lay.V_ID:lay.V_ID + 3] = _vec3(nz.accel_vrw, "accel_vrw") ** 2
    q[lay.PHI_ID:lay.PHI_ID + 3] = _vec3(nz.gyro_arw, "gyro_arw") ** 2

    def gm(idx, sigma, tau, init_std):
        sigma = _vec3(sigma, "sigma")
        P0[idx:idx + 3, idx:idx + 3] = np.diag(_vec3(init_std if init_std is not None else sigma, "init") ** 2)
        if np.isfinite(tau):
            inv_tau[idx:idx + 3] = -1.0 / tau
            q[idx:idx + 3] = 2.0 * sigma**2 / tau
        else:
            q[idx:idx + 3] = sigma**2

    gm(lay.BG_ID, nz.gyro_bias_sigma, nz.gyro_bias_tau, cfg.init_gyro_bias_std)
    gm(lay.BA_ID, nz.accel_bias_sigma, nz.accel_bias_tau, cfg.init_accel_bias_std)
    if lay.scale_factors:
        gm(lay.SG_ID, nz.gyro_scale_sigma, nz.gyro_scale_tau, cfg.init_gyro_scale_std)
        gm(lay.SA_ID, nz.accel_scale_sigma, nz.accel_scale_tau, cfg.init_accel_scale_std)
    if lay.TD_ID >= 0:
        P0[lay.TD_ID, lay.TD_ID] = cfg.time_offset_sigma**2
        q[lay.TD_ID] = (1e-5) ** 2
    if lay.OS_ID >= 0:
        P0[lay.OS_ID, lay.OS_ID] = cfg.odometer_scale_sigma**2
        q[lay.OS_ID] = (1e-5) ** 2
    if lay.MA_ID >= 0:
        P0[lay.MA_ID:lay.MA_ID + 2, lay.MA_ID:lay.MA_ID + 2] = np.eye(2) * cfg.mounting_sigma**2
        q[lay.MA_ID:lay.MA_ID + 2] = (1e-6) ** 2
    if lay.GB_ID >= 0:
        gm(lay.GB_ID, cfg.gnss_bias_sigma, cfg.gnss_bias_tau, None)
    return P0, q, inv_tau


def _rates(imu: ImuData, dth: np.ndarray, dv: np.ndarray, health: HealthConfig):
    """Angular rate [rad/s] and specific force [m/s^2] per row for the range checks (the
    increments themselves when no range is configured: the stuck test needs no rates)."""
    if imu.kind == "rate" or (health.gyro_range_rps is None and health.accel_range_mps2 is None):
        return (imu.gyro, imu.accel) if imu.kind == "rate" else (dth, dv)
    dt = np.diff(imu.t)
    dt = np.r_[dt[0], dt][:, None]
    return dth / dt, dv / dt


_NO_SNAPS = (0, np.zeros((0, 1)), np.zeros((0, 1, 1, 1)), np.zeros((0, 1), np.int64), np.zeros((0, 3), np.int64))


@dataclass
class KernelOutputs:
    """Preallocated output arrays of one :func:`run_filter` call."""

    nav: np.ndarray
    std: np.ndarray
    flags: np.ndarray
    upd: np.ndarray
    hl: np.ndarray
    sm_Pm: np.ndarray
    sm_Pp: np.ndarray
    sm_dx: np.ndarray
    sm_Phi: np.ndarray

    def arrays(self) -> tuple:
        """The ``outs`` argument of :func:`run_filter`."""
        return (self.nav, self.std, self.flags, self.upd, self.hl)

    def smoother(self) -> tuple:
        """The ``smoother`` argument of :func:`run_filter`."""
        return (self.sm_Pm, self.sm_Pp, self.sm_dx, self.sm_Phi)


@dataclass
class KernelInputs:
    """Everything :func:`run_filter` needs besides the data and the state: the layout,
    initial covariance, noise, sparsity pattern and option vectors of a configuration.
    Shared by the batch (:meth:`Navigator.run`) and the streaming navigator."""

    cfg: FilterConfig
    health: HealthConfig
    lay: StateLayout
    lay_arr: np.ndarray
    nav0: np.ndarray
    est0: np.ndarray
    P0: np.ndarray
    q: np.ndarray
    inv_tau: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    ins_opts: np.ndarray
    iopts: np.ndarray
    fopts: np.ndarray
    ropts: np.ndarray

    @classmethod
    def build(cls, cfg: FilterConfig, health: HealthConfig, nav0, est0=None) -> "KernelInputs":
        lay = cfg.layout()
        n = lay.n
        nav0 = validate_nav(nav0)
        if cfg.cov_every < 1:
            raise InputError("cov_every must be >= 1", field="cov_every")
        P0, q, inv_tau = _initial_covariance(cfg, lay)
        est = np.zeros(n) if est0 is None else np.array(est0, dtype=float)
        if est.shape != (n,):
            raise InputError(f"est0 must have {n} values, got shape {est.shape}", field="est0")
        est[lay.BG_ID:lay.BG_ID + 3] = cfg.init_gyro_bias
        est[lay.BA_ID:lay.BA_ID + 3] = cfg.init_accel_bias
        if lay.MA_ID >= 0:
            est[lay.MA_ID:lay.MA_ID + 2] = cfg.mounting_pitch_yaw
        rows, cols = sparsity_pattern(lay)
        iopts = np.zeros(IOPTS_SIZE, dtype=np.int64)
        iopts[IO_CLOSED_LOOP] = int(cfg.closed_loop)
        iopts[IO_COV_EVERY] = int(cfg.cov_every)
        iopts[IO_SMOOTH] = int(cfg.smoother)
        iopts[IO_FORCE_FIRST] = int(cfg.force_first)
        iopts[IO_YAW_RESET] = int(cfg.yaw_nullspace_reset)
        iopts[IO_SCALE_CONSIDER] = int(cfg.odometer_scale_consider and cfg.estimate_odometer_scale)
        fopts = np.zeros(FOPTS_SIZE)
        fopts[FO_LEVER_GNSS:FO_LEVER_GNSS + 3] = _vec3(cfg.lever_arm_gnss_b, "lever_arm_gnss_b")
        fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3] = _vec3(cfg.lever_arm_odo_b, "lever_arm_odo_b")
        fopts[FO_THR:FO_THR + 4] = chi2_thresholds(cfg.gate_probability, 3)
        return cls(cfg, health, lay, lay.to_array(), nav0, est, P0, q, inv_tau, rows, cols, cfg.ins.to_array(),
                   iopts, fopts, health.to_array())

    def initial_state(self) -> FilterState:
        return FilterState.initial(self.nav0, self.est0, self.P0)

    def outputs(self, N: int, E: int, H: int, cov_blocks: bool = False) -> KernelOutputs:
        """Output buffers for ``N`` IMU samples, ``E`` events and ``H`` health rows;
        ``cov_blocks``: the sigma buffer gets 27 more columns for the 3x3 covariance blocks
        (:func:`run_filter`; split off by :meth:`solution`)."""
        n = self.lay.n
        Ks = E if self.cfg.smoother else 0
        return KernelOutputs(np.empty((N, NAV_SIZE)), np.empty((N, 36 if cov_blocks else 9)), np.empty(N, np.int64),
                             np.empty((E, upd_cols(n))), np.empty((H, HL_COLS)), np.empty((Ks, n, n)),
                             np.empty((Ks, n, n)), np.empty((Ks, n)), np.empty((Ks, n, n)))

    def run(self, t, dth, dv, iflag, k0, k1, state: FilterState, ev_t, ev_type, ev_data, out: KernelOutputs,
            snaps=None):
        """One :func:`run_filter` call; ``snaps`` = (every, sv, sm, si, k) snapshot
        buffers (streaming). Returns (n_upd, n_health, n_events, n_snapshots)."""
        if snaps is None:
            snaps = _NO_SNAPS
        return run_filter(t, dth, dv, iflag, k0, k1, (state.sv, state.sm, state.si), self.model(),
                          (ev_t, ev_type, ev_data), out.arrays(), out.smoother(), snaps)

    def model(self) -> tuple:
        """The constant inputs of :func:`run_filter` (its ``model`` argument)."""
        return (self.P0, self.q, self.inv_tau, self.lay_arr, self.rows, self.cols, self.ins_opts, self.iopts,
                self.fopts, self.ropts)

    def solution(self, t, out: KernelOutputs, n_upd: int, n_hl: int, state: FilterState, time_base: str,
                 smooth_fn=None, extra_info: dict | None = None, health_log: HealthLog | None = None) -> Solution:
        """Assemble a :class:`Solution` from kernel outputs (all rows of ``out.nav``)."""
        lay = self.lay
        log = UpdateLog.from_rows(out.upd[:n_upd], lay.n, lay.names())
        std, blocks = out.std, None
        if std.shape[1] > 9:
            blocks = np.ascontiguousarray(std[:, 9:36]).reshape(len(std), 3, 3, 3)
            std = np.ascontiguousarray(std[:, :9])
        sol = Solution(t, out.nav, std, log, lay, time_base=time_base, flags=out.flags, cov_blocks=blocks)
        if not np.all(np.isfinite(out.nav)):
            bad = int(np.argmax(~np.isfinite(out.nav).all(axis=1)))
            raise FloatingPointError(f"filter produced a non-finite state at IMU sample {bad} "
                                     f"(t = {t[bad]!r}); this is a bug, please report it")
        if self.cfg.smoother and n_upd > 1 and smooth_fn is not None:
            smooth_fn(sol, out.sm_Pm[:n_upd], out.sm_Pp[:n_upd], out.sm_dx[:n_upd], out.sm_Phi[:n_upd])
        hlog = health_log if health_log is not None else HealthLog()
        if health_log is None:
            hlog.add_kernel_rows(out.hl[:n_hl])
        info = dict(extra_info or {})
        info["updates"] = log.counts()
        info["health"] = hlog.to_dict()
        info["health"]["counters"] = state.counters()
        info["health"]["flags"] = flag_counts(out.flags)
        sol.info = info
        return sol


def smooth_rows(t, nav, std, tu, e_minus, e_plus, std_nodes, lay_arr):
    """The smoothed navigation state and sigmas at IMU epochs ``t`` from the smoothed
    errors of the update nodes (times ``tu``; :func:`terranav.core.kalman.rts_error_state`).

    Node u is the last update with ``tu <= t``; the correction is interpolated linearly
    between ``e_plus[u]`` and ``e_minus[u+1]`` (before the first update: ``e_minus[0]``;
    after the last one: none, the forward solution) and applied to the forward ``nav``;
    the sigmas likewise between the nodes' ``std_nodes`` (forward sigmas outside).
    Row-wise, so a block of epochs gives the rows of the whole record.

    Returns
    -------
    nav_s, std_s, (inside, ui, w) : the smoothed rows, and the interpolation used.
    """
    n = e_minus.shape[1]
    u = np.searchsorted(tu, t, side="right") - 1
    corr = np.zeros((len(t), n))
    before = u < 0
    corr[before] = e_minus[0]
    inside = (u >= 0) & (u < len(tu) - 1)
    ui = u[inside]
    t0, t1 = tu[ui], tu[ui + 1]
    w = np.where(t1 > t0, (t[inside] - t0) / np.where(t1 > t0, t1 - t0, 1.0), 1.0)[:, None]
    corr[inside] = (1.0 - w) * e_plus[ui] + w * e_minus[ui + 1]
    nav_s = nav.copy()
    _apply_corrections(nav_s, np.ascontiguousarray(corr), lay_arr)
    std_s = std.copy()
    if inside.any():
        std_s[inside] = (1.0 - w) * std_nodes[ui] + w * std_nodes[ui + 1]
    return nav_s, std_s, (inside, ui, w)


class Navigator:
    """GNSS/INS(/odometry) integration filter.

    Examples
    --------
    >>> nav = Navigator(FilterConfig(lever_arm_gnss_b=[0.1, 0.0, -0.2]))   # doctest: +SKIP
    >>> sol = nav.run(imu, nav0, gnss=gnss)                                 # doctest: +SKIP
    >>> sol.trajectory()                                                    # doctest: +SKIP
    """

    def __init__(self, config: FilterConfig | None = None, health: HealthConfig | None = None):
        self.config = config or FilterConfig()
        self.health = health or HealthConfig()

    def run(self, imu: ImuData, nav0, gnss: GnssData | None = None, odometer: OdometerData | None = None,
            gnss_mask=None, extra_events=None, est0=None, aiding=None) -> Solution:
        """Run the filter over the whole IMU record, starting from ``nav0`` at ``imu.t[0]``.

        Parameters
        ----------
        imu : ImuData
        nav0 : (10,) initial navigation state (``ins.nav_from``) or a Trajectory row.
        gnss, odometer : optional aiding streams (their times on the IMU's time base).
        gnss_mask : optional bool array: fixes to use (False = removed, e.g. outages).
        extra_events : optional list of (t, type, data) event blocks.
        est0 : optional (n,) initial estimates of the non-navigation states.
        aiding : optional ``{name: SensorInput}`` of the sensors that read a stream of
            their own (``[sensors.<name>]``, :mod:`terranav.sensors.inputs`).

        Returns
        -------
        Solution
            With ``flags`` (health bits per epoch) and ``info["health"]`` (the health
            log: every gap, covariance repair, restore and re-initialization).
            Aiding stamped before the first or after the last IMU sample cannot be applied
            at its own epoch; it is not used, and ``info["events_outside_imu_span"]``
            counts it per event type.
        """
        kin = KernelInputs.build(self.config, self.health, nav0, est0)
        dth, dv = increments(imu)
        dth = np.ascontiguousarray(dth)
        dv = np.ascontiguousarray(dv)
        if imu.kind == "increment" and self.health.hold_increments:
            dt = np.diff(imu.t)
            dth = dth.copy()
            dv = dv.copy()
            hold_increments_over_gaps(dt, dth[1:], dv[1:], float(np.median(dt)))
        ev_t, ev_type, ev_data = build_events(imu, self.config, gnss, odometer, gnss_mask, extra_events, aiding)
        # aiding outside the IMU record cannot be applied at its own epoch: dropped and counted
        inside = (ev_t >= imu.t[0]) & (ev_t <= imu.t[-1])
        outside = {}
        if not inside.all():
            for code in np.unique(ev_type[~inside]):
                sel = ~inside & (ev_type == code)
                outside[EVENT_NAMES[int(code)]] = {"before": int((sel & (ev_t < imu.t[0])).sum()),
                                                   "after": int((sel & (ev_t > imu.t[-1])).sum())}
            ev_t, ev_type, ev_data = ev_t[inside], ev_type[inside], np.ascontiguousarray(ev_data[inside])
        state = kin.initial_state()
        state.prime(imu.t[0], imu.t[1], dth[0], dv[0], kin.lay_arr)
        iflag, _ = self.health.imu_flags(*_rates(imu, dth, dv, self.health))
        N = len(imu.t)
        E = len(ev_t)
        out = kin.outputs(N, E, max(4096, E + 64), cov_blocks=bool(self.config.output_cov_blocks))
        n_upd, n_hl, _, _ = kin.run(imu.t, dth, dv, iflag, 0, N, state, ev_t, ev_type, ev_data, out)
        return kin.solution(imu.t, out, n_upd, n_hl, state, imu.time_base, self._smooth,
                            extra_info={"imu_samples": N, "events": E, "events_outside_imu_span": outside})

    @staticmethod
    def _smooth(sol: Solution, Pm, Pp, dx, Phi):
        """Backward RTS pass over the update epochs; corrections interpolated to IMU rate."""
        lay = sol.layout
        e_minus, e_plus, Ps = rts_error_state(Pm, Pp, dx, Phi)
        std_nodes = np.sqrt(np.maximum(np.einsum("kii->ki", Ps[:, :9, :9]), 0.0))
        nav_s, std_s, (inside, ui, w) = smooth_rows(sol.t, sol.nav, sol.std, sol.updates.t, e_minus, e_plus,
                                                    std_nodes, lay.to_array())
        sol.smoothed_nav = nav_s
        sol.smoothed_std = std_s
        if sol.cov_blocks is not None:
            # smoothed 3x3 blocks at the update nodes, interpolated linearly (a convex
            # combination of covariances stays positive semi-definite); the forward blocks
            # before the first and after the last update, as for the sigmas
            nodes = np.stack([Ps[:, o:o + 3, o:o + 3] for o in (lay.P_ID, lay.V_ID, lay.PHI_ID)], axis=1)
            nodes = 0.5 * (nodes + np.swapaxes(nodes, 2, 3))
            cb = sol.cov_blocks.copy()
            if inside.any():
                ww = w[:, :, None, None]
                cb[inside] = (1.0 - ww) * nodes[ui] + ww * nodes[ui + 1]
            sol.smoothed_cov_blocks = cb
