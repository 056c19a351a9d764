"""The fusion engine: builds the error-state filter from a configuration and typed
sensor streams, runs the compiled loop (:mod:`terranav.filter_kernel`), and returns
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

from . import rotation
from .errors import StateLayout, sparsity_pattern
from .exceptions import InputError
from .filter_kernel import (EVENT_NAMES, FO_LEVER_GNSS, FO_LEVER_ODO, FO_THR, FOPTS_SIZE,
                            IO_CLOSED_LOOP, IO_COV_EVERY, IO_FORCE_FIRST, IO_SMOOTH, IOPTS_SIZE,
                            apply_correction_s, run_filter)
from .ins import NAV_SIZE, increments, validate_nav
from .kalman import chi2_thresholds, rts_error_state
from .types import GnssData, ImuData, OdometerData, Trajectory
from .events import build_events
from .filter_config import D2R, FilterConfig, ImuNoise, _vec3

__all__ = ["Navigator", "Solution", "UpdateLog", "FilterConfig", "ImuNoise", "build_events", "D2R"]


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

    def trajectory(self, smoothed: bool = False) -> Trajectory:
        nav = self.smoothed_nav if smoothed else self.nav
        std = self.smoothed_std if smoothed else self.std
        if nav is None:
            raise ValueError("no smoothed solution: run with smoother=True")
        tr = Trajectory(self.t, nav[:, 0:3].copy(), nav[:, 3:6].copy(), rotation.quat_to_euler(nav[:, 6:10]),
                        source="terranav-smoothed" if smoothed else "terranav", time_base=self.time_base)
        tr.std = {"pos_ned": std[:, 0:3], "vel_ned": std[:, 3:6], "att": std[:, 6:9]}
        tr.extra = {"q_bn": nav[:, 6:10]}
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
    return P0, q, inv_tau


class Navigator:
    """GNSS/INS(/odometry) integration filter.

    Examples
    --------
    >>> nav = Navigator(FilterConfig(lever_arm_gnss_b=[0.1, 0.0, -0.2]))   # doctest: +SKIP
    >>> sol = nav.run(imu, nav0, gnss=gnss)                                 # doctest: +SKIP
    >>> sol.trajectory()                                                    # doctest: +SKIP
    """

    def __init__(self, config: FilterConfig | None = None):
        self.config = config or FilterConfig()

    def run(self, imu: ImuData, nav0, gnss: GnssData | None = None, odometer: OdometerData | None = None,
            gnss_mask=None, extra_events=None, est0=None) -> Solution:
        """Run the filter over the whole IMU record, starting from ``nav0`` at ``imu.t[0]``.

        Parameters
        ----------
        imu : ImuData
        nav0 : (10,) initial navigation state (``ins.nav_from``) or a Trajectory row.
        gnss, odometer : optional aiding streams (their times on the IMU's time base).
        gnss_mask : optional bool array: fixes to use (False = removed, e.g. outages).
        extra_events : optional list of (t, type, data) event blocks.
        est0 : optional (n,) initial estimates of the non-navigation states.
        """
        cfg = self.config
        lay = cfg.layout()
        n = lay.n
        nav0 = validate_nav(nav0)
        if cfg.cov_every < 1:
            raise InputError("cov_every must be >= 1", field="cov_every")
        dth, dv = increments(imu)
        ev_t, ev_type, ev_data = build_events(imu, cfg, gnss, odometer, gnss_mask, extra_events)
        P0, q, inv_tau = _initial_covariance(cfg, lay)
        est = np.zeros(n) if est0 is None else np.array(est0, dtype=float)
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
        fopts = np.zeros(FOPTS_SIZE)
        fopts[FO_LEVER_GNSS:FO_LEVER_GNSS + 3] = _vec3(cfg.lever_arm_gnss_b, "lever_arm_gnss_b")
        fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3] = _vec3(cfg.lever_arm_odo_b, "lever_arm_odo_b")
        fopts[FO_THR:FO_THR + 4] = chi2_thresholds(cfg.gate_probability, 3)
        N = len(imu.t)
        E = len(ev_t)
        out_nav = np.empty((N, NAV_SIZE))
        out_std = np.empty((N, 9))
        upd_t = np.empty(E)
        upd_type = np.empty(E, np.int64)
        upd_y = np.empty((E, 3))
        upd_s = np.empty((E, 3))
        upd_nis = np.empty(E)
        upd_ok = np.empty(E, np.bool_)
        upd_est = np.empty((E, n))
        upd_std = np.empty((E, n))
        upd_k = np.empty(E, np.int64)
        Ks = E if cfg.smoother else 0
        sm_Pm = np.empty((Ks, n, n))
        sm_Pp = np.empty((Ks, n, n))
        sm_dx = np.empty((Ks, n))
        sm_Phi = np.empty((Ks, n, n))
        n_upd = run_filter(imu.t, np.ascontiguousarray(dth), np.ascontiguousarray(dv), nav0, est, P0, q,
                           inv_tau, lay.to_array(), rows, cols, cfg.ins.to_array(), iopts, fopts,
                           ev_t, ev_type, ev_data, out_nav, out_std, upd_t, upd_type, upd_y, upd_s,
                           upd_nis, upd_ok, upd_est, upd_std, upd_k, sm_Pm, sm_Pp, sm_dx, sm_Phi)
        log = UpdateLog(upd_t[:n_upd], upd_type[:n_upd], upd_y[:n_upd], upd_s[:n_upd], upd_nis[:n_upd],
                        upd_ok[:n_upd], upd_est[:n_upd], upd_std[:n_upd], lay.names())
        sol = Solution(imu.t, out_nav, out_std, log, lay, time_base=imu.time_base)
        if not np.all(np.isfinite(out_nav)):
            bad = int(np.argmax(~np.isfinite(out_nav).all(axis=1)))
            raise FloatingPointError(f"filter produced a non-finite state at IMU sample {bad} "
                                     f"(t = {imu.t[bad]!r}); this is a bug, please report it")
        if cfg.smoother and n_upd > 1:
            self._smooth(sol, sm_Pm[:n_upd], sm_Pp[:n_upd], sm_dx[:n_upd], sm_Phi[:n_upd])
        sol.info = {"imu_samples": N, "events": E, "updates": log.counts()}
        return sol

    @staticmethod
    def _smooth(sol: Solution, Pm, Pp, dx, Phi):
        """Backward RTS pass over the update epochs; corrections interpolated to IMU rate."""
        lay = sol.layout
        e_minus, e_plus, Ps = rts_error_state(Pm, Pp, dx, Phi)
        tu = sol.updates.t
        t = sol.t
        # node u: last update with tu <= t; interpolate between e_plus[u] and e_minus[u+1]
        u = np.searchsorted(tu, t, side="right") - 1
        corr = np.zeros((len(t), lay.n))
        before = u < 0
        corr[before] = e_minus[0]
        inside = (u >= 0) & (u < len(tu) - 1)
        ui = u[inside]
        t0, t1 = tu[ui], tu[ui + 1]
        w = np.where(t1 > t0, (t[inside] - t0) / np.where(t1 > t0, t1 - t0, 1.0), 1.0)[:, None]
        corr[inside] = (1.0 - w) * e_plus[ui] + w * e_minus[ui + 1]
        # after the last update: the forward solution (its correction is zero)
        nav_s = sol.nav.copy()
        _apply_corrections(nav_s, np.ascontiguousarray(corr), lay.to_array())
        std_nodes = np.sqrt(np.maximum(np.einsum("kii->ki", Ps[:, :9, :9]), 0.0))
        std_s = sol.std.copy()
        if inside.any():
            std_s[inside] = (1.0 - w) * std_nodes[ui] + w * std_nodes[ui + 1]
        sol.smoothed_nav = nav_s
        sol.smoothed_std = std_s
