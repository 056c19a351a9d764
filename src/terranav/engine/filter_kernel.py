"""The compiled navigation loop: strapdown mechanization at IMU rate, error-state
covariance propagation, and measurement updates applied at their own epochs
(SEED-SPEC sections 3, 5, 6).

Everything here is numba-compiled and works on flat arrays; :mod:`terranav.engine.navigator`
builds those arrays from typed streams and a configuration, and turns the outputs
into a solution. Measurements arrive as one time-ordered event table:

========  ===========================================================  =====================
type      ``ev_data`` columns                                           observes
========  ===========================================================  =====================
GNSS_POS  lat, lon, h (rad, m), sigma N, E, D (m)                       dr, phi (lever), tau
GNSS_VEL  vN, vE, vD (m/s), sigma N, E, D (m/s)                         dv, phi, bg, sg, tau
ODO       speed (m/s), sigma, NHC sigma lateral, vertical (<=0: none)   dv, phi, bg, ds_o, mount
NHC       -, -, lateral sigma, vertical sigma                           dv, phi, bg, mount
ZUPT      sigma (m/s)                                                   dv
ZARU      sigma (rad/s)                                                 bg
========  ===========================================================  =====================

An event whose time falls inside an IMU interval splits that interval: the INS is
propagated to the event's exact epoch (the increments divided in proportion),
updated, and then propagated over the rest of the interval.

The loop is resumable: every loop-carried quantity lives in a :class:`FilterState`
(three flat numpy arrays), and :func:`run_filter` processes IMU samples
``[k0, k1)`` together with the events that fall up to ``t[k1 - 1]``. The batch
navigator makes one call over the whole record; the streaming navigator
(:mod:`terranav.engine.streaming`) makes the same calls on small chunks, so both give the
same numbers. Health supervision is part of the loop (so batch and stream agree on
it too): long IMU gaps inflate the covariance, non-finite updates are reverted, the
covariance is checked for positive definiteness, a state that became non-finite is
restored from the last good copy, and GNSS positions are supervised
(:func:`_gnss_supervise`): a fix that jumps by more than the INS can have drifted is a
GNSS fault and stays rejected; a consistent run of rejected fixes is INS drift, answered
by inflating the position covariance or, when the filter has really diverged, by
re-initializing the position from GNSS. Every such event is written to a health log, and
every output epoch whose solution is not trusted carries ``FL_UNTRUSTED``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core import earth
from ..core.errors import (L_BA, L_BG, L_N, L_OS, L_P, L_PHI, L_SA, L_SG, L_V,
                     add_process_noise_s, fill_F_s, propagate_cov_s, propagate_state_s)
from ..core.ins import H as H_NAV
from ..core.ins import LAT, LON, NAV_SIZE, QW, QX, QY, QZ, VD, VE, VN, compensate_s, ins_step_s
from ..core.kalman import cholesky_ok_s, repair_covariance_s, symmetrize_s, update_consider_s
from .kernel_layout import (FO_LEVER_GNSS, FO_THR, G_R_PREV, G_T_ANCHOR, G_T_PREV, G_T_UNTIL, HL_COLS,  # noqa: F401
                            IO_CLOSED_LOOP, IO_COV_EVERY, IO_FORCE_FIRST, IO_SCALE_CONSIDER, IO_SMOOTH, IO_YAW_RESET, SI_CONFIRM, SI_DEGRADED,
                            SI_FIRST, SI_GNSS_HAVE, SI_GNSS_JUMP, SI_HL_COUNT, SI_HL_DROPPED, SI_K, SI_N_EV_INVALID,
                            SI_N_GAP, SI_N_INFLATE, SI_N_JUMP, SI_N_NIS_HIGH, SI_N_REFUSED, SI_N_REINIT,
                            SI_N_REPAIR, SI_N_RESTORE, SI_N_SAT, SI_N_STUCK, SI_N_UPD_NONFINITE, SI_NEED_REINIT,
                            SI_NISHIGH, SI_PENDCNT, SI_REJRUN, SI_SINCE_CHECK, SI_SIZE, SI_STARTED, SM_FSUM, SM_P,
                            SM_PGOOD, SM_PHI, SM_SIZE, SV_AN, SV_AP, SV_EST, SV_FB, SV_GNSS, SV_GP, SV_MEM,
                            SV_NAV, SV_NAVGOOD, SV_NIS, SV_PENDT, SV_PENDTQ, SV_TNOW, SV_WB, U_EST, U_K, U_NIS,
                            U_OK, U_S, U_T, U_TYPE, U_Y, sv_size, upd_cols)  # noqa: F401  (re-exported)
from ..sensors import EVENT_NAMES, N_KINDS  # noqa: F401  (EVENT_NAMES re-exported)
from ..sensors.dispatch import build_measurement_s
from ..sensors.registry import CODE

GNSS_POS = CODE["gnss_pos"]
GNSS_VEL = CODE["gnss_vel"]
MAGNETOMETER = CODE["magnetometer"]
from ..core.rotation import quat_mult_unit_t, quat_to_dcm_s, rotvec_to_quat_t


@njit(cache=True)
def apply_correction_s(nav, x, lay):
    """Subtract the navigation part of the error state ``x`` from ``nav`` (in place)."""
    P = lay[L_P]
    V = lay[L_V]
    A = lay[L_PHI]
    lat = nav[LAT]
    h = nav[H_NAV]
    rm, rn = earth.radii_s(lat)
    nav[LAT] = lat - x[P] / (rm + h)
    nav[LON] = nav[LON] - x[P + 1] / ((rn + h) * np.cos(lat))
    nav[H_NAV] = h + x[P + 2]
    nav[VN] -= x[V]
    nav[VE] -= x[V + 1]
    nav[VD] -= x[V + 2]
    # C_true = (I + [phi x]) C_ins  <=>  q_true = q(phi) * q_ins
    pw, px, py, pz = rotvec_to_quat_t(x[A], x[A + 1], x[A + 2])
    nav[QW], nav[QX], nav[QY], nav[QZ] = quat_mult_unit_t(pw, px, py, pz, nav[QW], nav[QX], nav[QY], nav[QZ])


@njit(cache=True)
def yaw_nullspace_reset_s(P, x, lay, Phi, smooth):
    """Move the covariance's unobservable heading direction with a closed-loop velocity
    correction (before :func:`apply_correction_s`; ``x`` the error state about to be fed back).

    Without a heading measurement, rotating the velocity with the heading is unobservable: the
    direction ``N = (dv = [v_n x] e_D, phi = e_D)`` (errors INS minus truth, ``C_bn_ins =
    (I - [phi x]) C_bn``) is annihilated by the odometer/NHC Jacobian at ``v_n`` and carried by
    the propagation. The covariance's ``N`` refers to the velocity before the correction; the
    next Jacobians to the corrected one, so every correction ``dv_c = -x_V`` of the velocity
    would add heading information that no measurement holds (the EKF inconsistency of
    unobservable directions [1]_ [2]_). The reset ``dv' = dv + [dv_c x] e_D psi``, i.e.
    ``P <- T P T^T`` with ``T = I + u e_psi^T`` and ``u_V = dv_c x e_D = (dv_c,E, -dv_c,N, 0)``,
    maps ``N`` at the old velocity onto ``N`` at the new one (the observability-constrained
    EKF's condition on the propagated nullspace [2]_); with the smoother the same ``T`` is the
    transition of the correction (``Phi``, identity after an update).

    References
    ----------
    .. [1] G. P. Huang, A. I. Mourikis, S. I. Roumeliotis, "Observability-based rules for
           designing consistent EKF SLAM estimators", IJRR 29(5), 2010.
    .. [2] J. A. Hesch, D. G. Kottas, S. L. Bowman, S. I. Roumeliotis, "Consistency analysis
           and improvement of vision-aided inertial navigation", IEEE T-RO 30(1), 2014.
    """
    V = lay[L_V]
    a = lay[L_PHI] + 2
    n = P.shape[0]
    u_n = -x[V + 1]      # dv_c = -x_V: u = (dv_c,E, -dv_c,N, 0) = (-x_E, x_N, 0)
    u_e = x[V]
    if u_n == 0.0 and u_e == 0.0:
        return
    row = np.empty(n)
    for j in range(n):
        row[j] = P[a, j]
    paa = row[a]
    u = np.zeros(n)
    u[V] = u_n
    u[V + 1] = u_e
    for i in range(n):
        for j in range(n):
            P[i, j] += u[i] * row[j] + row[i] * u[j] + u[i] * u[j] * paa
    if smooth:
        Phi[V, a] += u_n
        Phi[V + 1, a] += u_e


@njit(cache=True)
def yaw_nullspace_project_s(Hm, nav, lay):
    """Remove the heading's unobservable direction from a measurement Jacobian (in place):
    ``H <- H - (H N) N^T / (N^T N)`` with ``N = (dv = [v_n x] e_D, phi = e_D)`` at the
    current INS velocity (zero elsewhere), so that ``H N = 0``.

    The odometer/NHC Jacobian already satisfies ``H N = 0`` at the point it is evaluated
    (``dv - [v_n x] phi`` enters it); a zero-velocity update does not: it compares the INS
    velocity with zero, and while the vehicle creeps (or the INS velocity has not yet
    settled) along a wrong heading, ``H N = [v_n x] e_D`` attributes the velocity to the
    heading. The zero angular-rate update's Earth-rate term (gyrocompassing, beyond a MEMS
    gyro) is removed in the same way. This is the observability-constrained EKF's
    measurement condition: the minimal change of ``H`` that leaves the unobservable
    direction without information [1]_.

    References
    ----------
    .. [1] J. A. Hesch, D. G. Kottas, S. L. Bowman, S. I. Roumeliotis, "Consistency analysis
           and improvement of vision-aided inertial navigation", IEEE T-RO 30(1), 2014, eq. (39).
    """
    V = lay[L_V]
    a = lay[L_PHI] + 2
    n_e = nav[VE]      # N_V = [v_n x] e_D = (v_E, -v_N, 0)
    n_n = -nav[VN]
    nn = 1.0 + n_e * n_e + n_n * n_n
    for r in range(Hm.shape[0]):
        hn = (Hm[r, V] * n_e + Hm[r, V + 1] * n_n + Hm[r, a]) / nn
        Hm[r, V] -= hn * n_e
        Hm[r, V + 1] -= hn * n_n
        Hm[r, a] -= hn


# ---- robustness options (float vector ``ropts``) ------------------------------------------------
RO_GAP_DEGRADED = 0     # IMU interval longer than this [s]: covariance inflated, flagged
RO_GAP_ACC_SIGMA = 1    # unknown specific force over a long gap, 1-sigma [m/s^2]
RO_GAP_RATE_SIGMA = 2   # unknown angular rate over a long gap, 1-sigma [rad/s]
RO_SAT_Q_SCALE = 3      # process-noise factor for saturated IMU samples
RO_REINIT_AFTER = 4     # consecutive rejected GNSS positions before re-initialization (<= 0: never)
RO_NIS_ALPHA = 5        # weight of the NIS moving average (1 / window length)
RO_NIS_HIGH = 6         # bound on the moving average of NIS/m
RO_CHECK_EVERY = 7      # full positive-definiteness check every N IMU samples
RO_MIN_EIG = 8          # relative eigenvalue floor of the covariance repair
RO_REINIT_POS_STD = 9   # position 1-sigma after re-initialization = max(this, fix sigma) [m]
RO_REINIT_VEL_STD = 10  # velocity 1-sigma after re-initialization [m/s]
RO_REINIT_ATT_STD = 11  # attitude 1-sigma after re-initialization [rad]
RO_DRIFT_VEL = 12       # INS velocity error that a land vehicle's drift can plausibly reach [m/s]
RO_DRIFT_ACC = 13       # INS acceleration error that its drift can plausibly reach [m/s^2]
RO_JUMP_SIGMAS = 14     # consistency bound of consecutive GNSS residuals, in sigmas of their noise
RO_REINIT_MIN_SIGMAS = 15  # re-initialization only for a residual above this many fix sigmas
RO_SOFT_RECOVERY = 16   # 1: inflate the position covariance on a consistent drift below that
RO_REINIT_CONFIRM = 17  # accepted GNSS positions after a re-initialization before trusted again
ROPTS_SIZE = RO_REINIT_CONFIRM + 1

# ---- per-sample input flags (``iflag``) and output flags (``out_flag``) -------------------------
IF_SATURATED = 1
IF_STUCK = 2

FL_REINIT = 1           #: position re-initialized from GNSS in this interval
FL_IMU_GAP = 2          #: this IMU interval was longer than the degraded-gap bound
FL_DEGRADED = 4         #: covariance inflated (long gap / re-init) and no GNSS position accepted since
FL_COV_REPAIRED = 8     #: covariance was not positive definite and was repaired
FL_RESTORED = 16        #: state became non-finite and was restored from the last good copy
FL_SATURATED = 32       #: IMU sample at its range limit
FL_STUCK = 64           #: IMU output frozen (identical samples)
FL_UNTRUSTED = 128      #: solution not trusted: re-initialized and not yet confirmed, after a long IMU
                        #: gap (for as long again, and until a GNSS position is accepted) or a
                        #: restore, coasting on rejected GNSS positions, or the last GNSS
                        #: position forced through outside the gate
FLAG_NAMES = ("reinit", "imu_gap", "degraded", "cov_repaired", "restored", "saturated", "stuck", "untrusted")

# ---- health-log codes (``hl`` rows: t, code, value, k) ------------------------------------------
HE_IMU_GAP = 0            #: value: interval length [s]
HE_COV_REPAIRED = 1       #: value: smallest eigenvalue before the repair
HE_STATE_RESTORED = 2     #: value: 0
HE_REINIT_GNSS = 3        #: value: consecutive rejected fixes (0: after a restore)
HE_NIS_HIGH = 4           #: value: moving average of NIS/m (event type in column 4)
HE_NIS_NORMAL = 5         #: NIS moving average back below the bound
HE_UPDATE_NONFINITE = 6   #: update gave a non-finite state and was reverted; value: event type
HE_EVENT_INVALID = 7      #: event data not usable (non-finite innovation); value: event type
HE_IMU_SATURATED = 8      #: start of a run of saturated samples
HE_IMU_STUCK = 9          #: start of a run of frozen samples
HE_GNSS_JUMP = 10         #: GNSS position jumped by more than the INS can drift; value: the jump [m]
HE_COV_INFLATED = 11      #: consistent drift of the GNSS residual: position covariance inflated; value: factor
HE_REINIT_REFUSED = 12    #: run of rejected fixes that does not justify a re-initialization; value: residual [m]
KERNEL_HEALTH_NAMES = ("imu_gap", "cov_repaired", "state_restored", "reinit_gnss", "nis_high", "nis_normal",
                       "update_nonfinite", "event_invalid", "imu_saturated", "imu_stuck", "gnss_jump",
                       "cov_inflated", "reinit_refused")


@njit(cache=True)
def _log_health(hl, si, t, code, value, k, etype):
    # callers pass np.int64(code), a float value and np.int64(etype): a module constant passed as
    # it is is a Literal[int] argument, and numba compiles one specialisation per literal value
    nh = si[SI_HL_COUNT]  # running count of rows written in this call (reset by the caller)
    if nh < hl.shape[0]:
        hl[nh, 0] = t
        hl[nh, 1] = code
        hl[nh, 2] = value
        hl[nh, 3] = k
        hl[nh, 4] = etype
        si[SI_HL_COUNT] = nh + 1
    else:
        si[SI_HL_DROPPED] += 1


@njit(cache=True)
def _state_finite(nav, est, x, P):
    for j in range(nav.shape[0]):
        if not np.isfinite(nav[j]):
            return False
    for j in range(est.shape[0]):
        if not (np.isfinite(est[j]) and np.isfinite(x[j])):
            return False
    for i in range(P.shape[0]):
        if not np.isfinite(P[i, i]):
            return False
    return True


@njit(cache=True, inline="always")
def _health_check(nav, est, x, P, mem, sv, sm, si, n, tmp, t_now, kg, hl, ropts):
    """Check the state (finite, P positive definite); repair or restore it, and keep a
    copy of a good state. Returns output flag bits."""
    flags = 0
    finite = _state_finite(nav, est, x, P)
    if finite:
        for i in range(n):
            for j in range(n):
                if not np.isfinite(P[i, j]):
                    finite = False
    if not finite:
        # restore the last good state; the position is re-initialized at the next GNSS fix
        for j in range(NAV_SIZE):
            nav[j] = sv[SV_NAVGOOD + j]
        for j in range(n):
            est[j] = sv[SV_EST + 2 * n + j]
            x[j] = 0.0
        for i in range(n):
            for j in range(n):
                P[i, j] = sm[SM_PGOOD, i, j]
        for j in range(6):
            mem[j] = 0.0
        si[SI_NEED_REINIT] = 1
        si[SI_N_RESTORE] += 1
        si[SI_DEGRADED] = 1
        _log_health(hl, si, t_now, np.int64(HE_STATE_RESTORED), 0.0, kg, np.int64(-1))
        return FL_RESTORED | FL_DEGRADED
    if not cholesky_ok_s(P, tmp):
        wmin = repair_covariance_s(P, ropts[RO_MIN_EIG])
        si[SI_N_REPAIR] += 1
        _log_health(hl, si, t_now, np.int64(HE_COV_REPAIRED), wmin, kg, np.int64(-1))
        flags |= FL_COV_REPAIRED
    # remember this state as the last good one
    for j in range(NAV_SIZE):
        sv[SV_NAVGOOD + j] = nav[j]
    for j in range(n):
        sv[SV_EST + 2 * n + j] = est[j]
    for i in range(n):
        for j in range(n):
            sm[SM_PGOOD, i, j] = P[i, j]
    return flags


@njit(cache=True, inline="always")
def _reinit_from_gnss(nav, x, P, P0, data, C, fopts, ropts, lay, closed, Phi, est):
    """Position from a GNSS fix (antenna minus lever arm); covariance reset to ``P0``
    with position, velocity and attitude sigmas of at least the re-init values."""
    n = lay[L_N]
    if not closed:
        # open loop: fold the estimated errors into the state first
        apply_correction_s(nav, x, lay)
        for j in range(lay[L_BG], n):
            est[j] += x[j]
    for j in range(n):
        x[j] = 0.0
    cl = np.empty(3)
    for i in range(3):
        cl[i] = (C[i, 0] * fopts[FO_LEVER_GNSS] + C[i, 1] * fopts[FO_LEVER_GNSS + 1]
                 + C[i, 2] * fopts[FO_LEVER_GNSS + 2])
    h = data[2] + cl[2]
    rm, rn = earth.radii_s(data[0])
    lat = data[0] - cl[0] / (rm + h)
    nav[LAT] = lat
    nav[LON] = data[1] - cl[1] / ((rn + h) * np.cos(lat))
    nav[H_NAV] = h
    for i in range(n):
        for j in range(n):
            P[i, j] = P0[i, j]
    PI = lay[L_P]
    VI = lay[L_V]
    AI = lay[L_PHI]
    for i in range(3):
        ps = max(ropts[RO_REINIT_POS_STD], data[3 + i])
        for j in range(n):
            P[PI + i, j] = 0.0
            P[j, PI + i] = 0.0
            P[VI + i, j] = 0.0
            P[j, VI + i] = 0.0
            P[AI + i, j] = 0.0
            P[j, AI + i] = 0.0
        P[PI + i, PI + i] = max(P0[PI + i, PI + i], ps * ps)
        P[VI + i, VI + i] = max(P0[VI + i, VI + i], ropts[RO_REINIT_VEL_STD] ** 2)
        P[AI + i, AI + i] = max(P0[AI + i, AI + i], ropts[RO_REINIT_ATT_STD] ** 2)
    for i in range(n):
        for j in range(n):
            Phi[i, j] = 0.0
        Phi[i, i] = 1.0


@njit(cache=True, inline="always")
def _gnss_supervise(y, H, R, s_diag, x, x_bak, nis, ok, thr, P, sv, si, ropts, t_now, kg, hl, PI, VI,
                    reinit_after):
    """Supervision of one GNSS position update (finite NIS): is the filter or the fix
    the suspect? Returns True when the position is to be re-initialized from this fix.

    The residual r (INS minus GNSS, NED) of consecutive fixes may change by at most
    ``RO_JUMP_SIGMAS`` sigmas of their noise (fix and INS prediction) plus the drift the
    INS can plausibly reach over the interval (``RO_DRIFT_VEL`` dt + ``RO_DRIFT_ACC``
    dt^2 / 2). A rejected fix that breaks this is a jump: a GNSS fault, whose fixes stay
    rejected until the residual is within the drift possible since the last fix accepted
    inside the gate (the anchor) -- a jump larger than the possible motion is never
    accepted. A run of at least two consistent rejected fixes without such a jump is
    INS drift: when the residual is at least ``RO_REINIT_MIN_SIGMAS`` fix sigmas and the
    run has ``reinit_after`` fixes, the filter has really diverged and is re-initialized;
    a smaller drift (an over-confident filter) inflates the position covariance so that
    the next fix is accepted inside the gate, and the velocity variances by the same
    factor (``RO_SOFT_RECOVERY``). No allocation.
    """
    n = x.shape[0]
    r0 = y[0]
    r1 = y[1]
    r2 = y[2]
    q0 = y[0]
    q1 = y[1]
    q2 = y[2]
    for j in range(n):
        r0 -= H[0, j] * x_bak[j]
        r1 -= H[1, j] * x_bak[j]
        r2 -= H[2, j] * x_bak[j]
        q0 -= H[0, j] * x[j]
        q1 -= H[1, j] * x[j]
        q2 -= H[2, j] * x[j]
    g = SV_GNSS
    have = si[SI_GNSS_HAVE]
    ks = ropts[RO_JUMP_SIGMAS]
    dvel = ropts[RO_DRIFT_VEL]
    dacc = ropts[RO_DRIFT_ACC]
    s_r = R[0, 0] + R[1, 1] + R[2, 2]
    s_s = s_diag[0] + s_diag[1] + s_diag[2]
    rn = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    cons = True
    d = 0.0
    if have & 1:
        dt = t_now - sv[g + G_T_PREV]
        e0 = r0 - sv[g + G_R_PREV]
        e1 = r1 - sv[g + G_R_PREV + 1]
        e2 = r2 - sv[g + G_R_PREV + 2]
        d = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        cons = d <= ks * np.sqrt(s_s + s_r) + dvel * dt + 0.5 * dacc * dt * dt
    reinit = False
    rejrun = si[SI_REJRUN + GNSS_POS]
    if ok and nis > thr:
        have |= 4              # forced through outside the gate: not an anchor, not trusted
    elif ok:
        sv[g + G_T_ANCHOR] = t_now
        have = (have | 2) & ~4
        si[SI_GNSS_JUMP] = 0
        if si[SI_CONFIRM] > 0:
            si[SI_CONFIRM] -= 1
    else:
        if not cons:
            if si[SI_GNSS_JUMP] == 0:
                si[SI_N_JUMP] += 1
                _log_health(hl, si, t_now, np.int64(HE_GNSS_JUMP), d, kg, np.int64(GNSS_POS))
            si[SI_GNSS_JUMP] = 1
        elif si[SI_GNSS_JUMP] != 0:
            T = t_now - sv[g + G_T_ANCHOR]
            if (have & 2) == 0 or rn <= ks * np.sqrt(s_s) + dvel * T + 0.5 * dacc * T * T:
                si[SI_GNSS_JUMP] = 0   # the drift possible since the anchor now covers it
        if si[SI_GNSS_JUMP] == 0 and cons and rejrun >= 2:
            m2 = r0 * r0 / R[0, 0] + r1 * r1 / R[1, 1] + r2 * r2 / R[2, 2]
            if m2 >= ropts[RO_REINIT_MIN_SIGMAS] ** 2:
                reinit = reinit_after > 0 and rejrun >= reinit_after
            elif ropts[RO_SOFT_RECOVERY] != 0.0:
                f = nis / (0.9 * thr)
                for i in range(3):
                    P[PI + i, PI + i] += (f - 1.0) * s_diag[i]
                    P[VI + i, VI + i] *= f   # the drift came through the velocity
                si[SI_N_INFLATE] += 1
                if rejrun == 2:
                    _log_health(hl, si, t_now, np.int64(HE_COV_INFLATED), f, kg, np.int64(GNSS_POS))
        if not reinit and reinit_after > 0 and rejrun == reinit_after:
            si[SI_N_REFUSED] += 1
            _log_health(hl, si, t_now, np.int64(HE_REINIT_REFUSED), rn, kg, np.int64(GNSS_POS))
    sv[g + G_T_PREV] = t_now
    sv[g + G_R_PREV] = q0
    sv[g + G_R_PREV + 1] = q1
    sv[g + G_R_PREV + 2] = q2
    si[SI_GNSS_HAVE] = have | 1
    return reinit


@njit(cache=True, inline="always")
def _after_reinit(sv, si, t_now, ropts):
    """GNSS supervision state after a re-initialization onto the fix at ``t_now``."""
    g = SV_GNSS
    sv[g + G_T_ANCHOR] = t_now
    sv[g + G_T_PREV] = t_now
    for i in range(3):
        sv[g + G_R_PREV + i] = 0.0
    si[SI_GNSS_HAVE] = 3
    si[SI_GNSS_JUMP] = 0
    si[SI_CONFIRM] = int(ropts[RO_REINIT_CONFIRM])


@njit(cache=True)
def _reinit_at_fix(nav, x, P, P0, data, C, fopts, ropts, lay, closed, Phi, est, sv, si, t_now):
    """Re-initialize the position from the GNSS fix ``data`` (:func:`_reinit_from_gnss`),
    restart the GNSS acceptance counters and supervision, mark the solution degraded;
    returns the output flag bits."""
    _reinit_from_gnss(nav, x, P, P0, data, C, fopts, ropts, lay, closed, Phi, est)
    quat_to_dcm_s(nav[QW:QZ + 1], C)
    si[SI_N_REINIT] += 1
    si[SI_FIRST + GNSS_POS] = 0
    si[SI_FIRST + GNSS_VEL] = 0
    si[SI_DEGRADED] = 1
    _after_reinit(sv, si, t_now, ropts)
    return FL_REINIT | FL_DEGRADED


@njit(cache=True)
def _write_state(sv, sm, si, n, nav, est, x, mem, g_p, a_p, w_b, f_b, a_n, P, Phi, Fsum, pending_T, pending_Tq,
                 pending_cnt, t_now):
    """Store the loop's working variables into the state arrays (element loops: an
    array assignment would compile numba's shape-mismatch message formatting)."""
    for j in range(NAV_SIZE):
        sv[SV_NAV + j] = nav[j]
    for j in range(n):
        sv[SV_EST + j] = est[j]
        sv[SV_EST + n + j] = x[j]
    for j in range(6):
        sv[SV_MEM + j] = mem[j]
    for j in range(3):
        sv[SV_GP + j] = g_p[j]
        sv[SV_AP + j] = a_p[j]
        sv[SV_WB + j] = w_b[j]
        sv[SV_FB + j] = f_b[j]
        sv[SV_AN + j] = a_n[j]
    for i in range(n):
        for j in range(n):
            sm[SM_P, i, j] = P[i, j]
            sm[SM_PHI, i, j] = Phi[i, j]
            sm[SM_FSUM, i, j] = Fsum[i, j]
    sv[SV_PENDT] = pending_T
    sv[SV_PENDTQ] = pending_Tq
    sv[SV_TNOW] = t_now
    si[SI_PENDCNT] = pending_cnt


@njit(cache=True)
def _copy_mat_s(dst, src):
    """``dst[:, :] = src`` for square (n, n) matrices, element by element (an array
    assignment would compile numba's shape-mismatch message formatting into the kernel)."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@njit(cache=True, inline="always")
def _write_cov_blocks(row, P, PI, VI, AI):
    """Columns 9..35 of an output row: the 3x3 covariance blocks of position, velocity and
    attitude (row-major), ``FilterConfig.output_cov_blocks``."""
    for i in range(3):
        for j in range(3):
            row[9 + 3 * i + j] = P[PI + i, PI + j]
            row[18 + 3 * i + j] = P[VI + i, VI + j]
            row[27 + 3 * i + j] = P[AI + i, AI + j]


@njit(cache=True, nogil=True)
def run_filter(t, dth, dv, iflag, k0, k1, state, model, events, outs, smoother, snaps):
    """Run the integration filter over IMU samples ``[k0, k1)``, resuming from a state.

    Parameters
    ----------
    t, dth, dv : IMU times [s] and increments [rad, m/s] (row k over (t[k-1], t[k]]).
    iflag : (N,) int64 input flags per sample (``IF_SATURATED``, ``IF_STUCK``).
    k0, k1 : the samples to process.
    state : ``(sv, sm, si)``, the :class:`FilterState` arrays, updated in place.
    model : ``(P0, q_diag, inv_tau, lay, rows, cols, ins_opts, iopts, fopts, ropts)``:
        initial covariance (used by re-initialization), process-noise densities, inverse
        correlation times, state layout (:meth:`StateLayout.to_array`), sparsity pattern
        of F, mechanization options, integer and float options
        (:mod:`terranav.engine.kernel_layout`), robustness options (``RO_*``);
        :meth:`terranav.engine.navigator.KernelInputs.model` builds it.
    events : ``(ev_t, ev_type, ev_data)``, time-ordered events; those with
        ``ev_t <= t[k1 - 1]`` are processed (events earlier than the state's time are
        applied at once).
    outs : ``(out_nav, out_std, out_flag, upd, hl)``: outputs of sample k at row
        ``k - k0``. ``out_std`` has 9 columns (the sigmas of position, velocity, attitude)
        or 36: then columns 9-35 also hold the 3x3 covariance blocks of position,
        velocity and attitude, row-major (``FilterConfig.output_cov_blocks``). ``upd``:
        (E, U_EST + 2n) update-log rows; ``hl``: (H, HL_COLS) health-log rows.
    smoother : ``(Pm, Pp, dx, Phi)`` storage per update (length 0 when not smoothing).
    snaps : ``(every, sv, sm, si, k)``: when ``every > 0``, a copy of the state is
        written to ``sv/sm/si[j]`` after every sample whose global index g has
        ``(g + 1) % every == 0`` (at most ``len(k)`` of them); ``k[j]`` holds (g, events
        consumed, update rows written) at that point.

    Returns
    -------
    (n_upd, n_health, n_events_consumed, n_snapshots)
    """
    sv, sm, si = state
    P0, q_diag, inv_tau, lay, rows, cols, ins_opts, iopts, fopts, ropts = model
    ev_t, ev_type, ev_data = events
    out_nav, out_std, out_flag, upd, hl = outs
    sm_Pm, sm_Pp, sm_dx, sm_Phi = smoother
    snap_every, snap_sv, snap_sm, snap_si, snap_k = snaps
    n = lay[L_N]
    E = ev_t.shape[0]
    closed = iopts[IO_CLOSED_LOOP] != 0
    cov_every = iopts[IO_COV_EVERY]
    smooth = iopts[IO_SMOOTH] != 0
    yaw_reset = iopts[IO_YAW_RESET] != 0
    # the odometer scale as a consider state (Schmidt-Kalman): no update moves it
    consider_k = lay[L_OS] if iopts[IO_SCALE_CONSIDER] != 0 else -1
    # contiguous working copies of the state (written back at the end)
    nav = sv[SV_NAV:SV_NAV + NAV_SIZE].copy()
    est = sv[SV_EST:SV_EST + n].copy()
    x = sv[SV_EST + n:SV_EST + 2 * n].copy()
    mem = sv[SV_MEM:SV_MEM + 6].copy()
    g_p = sv[SV_GP:SV_GP + 3].copy()
    a_p = sv[SV_AP:SV_AP + 3].copy()
    w_b = sv[SV_WB:SV_WB + 3].copy()
    f_b = sv[SV_FB:SV_FB + 3].copy()
    a_n = sv[SV_AN:SV_AN + 3].copy()
    P = sm[SM_P].copy()
    Phi = sm[SM_PHI].copy()
    Fsum = sm[SM_FSUM].copy()
    F = np.zeros((n, n))
    tmp = np.zeros((n, n))
    xtmp = np.zeros(n)
    C = np.empty((3, 3))
    fn = np.zeros(3)
    f_n = np.zeros(3)
    g_c = np.zeros(3)
    a_c = np.zeros(3)
    rem_g = np.zeros(3)
    rem_a = np.zeros(3)
    part_g = np.zeros(3)
    part_a = np.zeros(3)
    out_tmp = np.zeros(NAV_SIZE)
    y = np.zeros(3)
    H = np.zeros((3, n))
    R = np.zeros((3, 3))
    P_bak = np.zeros((n, n))
    x_bak = np.zeros(n)
    thr = fopts[FO_THR:FO_THR + 4]
    BG = lay[L_BG]
    BA = lay[L_BA]
    SG = lay[L_SG]
    SA = lay[L_SA]
    PI = lay[L_P]
    VI = lay[L_V]
    AI = lay[L_PHI]
    zero3 = np.zeros(3)
    out_cov = out_std.shape[1] >= 9 + 27
    bg = est[BG:BG + 3]
    ba = est[BA:BA + 3]
    sg = est[SG:SG + 3] if SG >= 0 else zero3
    sa = est[SA:SA + 3] if SA >= 0 else zero3
    pending_T = sv[SV_PENDT]
    pending_Tq = sv[SV_PENDTQ]
    pending_cnt = si[SI_PENDCNT]
    t_now = sv[SV_TNOW]
    started = si[SI_STARTED] != 0
    check_every = int(ropts[RO_CHECK_EVERY])
    reinit_after = int(ropts[RO_REINIT_AFTER])
    nis_alpha = ropts[RO_NIS_ALPHA]
    gap_bound = ropts[RO_GAP_DEGRADED]
    si[SI_HL_COUNT] = 0
    ei = 0
    n_upd = 0
    n_snap = 0
    quat_to_dcm_s(nav[QW:QZ + 1], C)

    for k in range(k0, k1):
        kg = si[SI_K]
        t_end = t[k]
        flag = 0
        if not started:
            t_now = t_end
        qs = 1.0
        if iflag[k] & IF_SATURATED:
            qs = ropts[RO_SAT_Q_SCALE]
            flag |= FL_SATURATED
            if si[SI_N_SAT] == 0 or (k > k0 and (iflag[k - 1] & IF_SATURATED) == 0):
                _log_health(hl, si, t_end, np.int64(HE_IMU_SATURATED), 0.0, kg, np.int64(-1))
            si[SI_N_SAT] += 1
        if iflag[k] & IF_STUCK:
            flag |= FL_STUCK
            if si[SI_N_STUCK] == 0 or (k > k0 and (iflag[k - 1] & IF_STUCK) == 0):
                _log_health(hl, si, t_end, np.int64(HE_IMU_STUCK), 0.0, kg, np.int64(-1))
            si[SI_N_STUCK] += 1
        if started:
            for j in range(3):
                rem_g[j] = dth[k, j]
                rem_a[j] = dv[k, j]
            gap = t_end - t_now
            if gap > gap_bound:
                # long IMU gap: the increments are held over it; inflate the covariance by
                # the unknown specific force and rate over the gap
                sa2 = (ropts[RO_GAP_ACC_SIGMA] * gap) ** 2
                sw2 = (ropts[RO_GAP_RATE_SIGMA] * gap) ** 2
                for i in range(3):
                    P[PI + i, PI + i] += 0.25 * sa2 * gap * gap
                    P[VI + i, VI + i] += sa2
                    P[AI + i, AI + i] += sw2
                flag |= FL_IMU_GAP
                si[SI_DEGRADED] = 1
                # unaided that long, the attitude needs about as long again to re-converge
                if t_end + gap > sv[SV_GNSS + G_T_UNTIL]:
                    sv[SV_GNSS + G_T_UNTIL] = t_end + gap
                si[SI_N_GAP] += 1
                _log_health(hl, si, t_end, np.int64(HE_IMU_GAP), gap, kg, np.int64(-1))
        # events up to the end of this interval
        while True:
            last = ei >= E or ev_t[ei] > t_end
            if last:
                if not started:
                    break
                t_target = t_end
            else:
                t_target = ev_t[ei]
                if t_target < t_now:
                    t_target = t_now  # late event: applied now
            # propagate from t_now to t_target using the matching share of the increment
            if started and t_target > t_now:
                span = t_end - t_now
                lam = 1.0 if span <= 0.0 else (t_target - t_now) / span
                if lam > 1.0:
                    lam = 1.0
                for j in range(3):
                    part_g[j] = lam * rem_g[j]
                    part_a[j] = lam * rem_a[j]
                    rem_g[j] -= part_g[j]
                    rem_a[j] -= part_a[j]
                dtp = t_target - t_now
                compensate_s(part_g, part_a, dtp, bg, ba, sg, sa, g_c, a_c)
                v_old0 = nav[VN]
                v_old1 = nav[VE]
                v_old2 = nav[VD]
                ins_step_s(nav, mem, g_c, a_c, g_p, a_p, dtp, ins_opts, fn)
                for j in range(3):
                    g_p[j] = g_c[j]
                    a_p[j] = a_c[j]
                    w_b[j] = g_c[j] / dtp
                    f_b[j] = a_c[j] / dtp
                    f_n[j] = fn[j] / dtp
                a_n[0] = (nav[VN] - v_old0) / dtp
                a_n[1] = (nav[VE] - v_old1) / dtp
                a_n[2] = (nav[VD] - v_old2) / dtp
                quat_to_dcm_s(nav[QW:QZ + 1], C)
                fill_F_s(F, lay, nav, C, f_n, f_b, w_b, inv_tau)
                if yaw_reset:
                    # the propagation keeps the heading nullspace (Phi N = N): no tilt from a
                    # heading error through the Earth and transport rates (gyrocompassing)
                    F[AI, AI + 2] = 0.0
                    F[AI + 1, AI + 2] = 0.0
                if cov_every <= 1:
                    propagate_cov_s(P, F, rows, cols, dtp, tmp)
                    add_process_noise_s(P, lay, C, q_diag, dtp * qs)
                    if smooth:
                        # Phi <- (I + F dt) Phi
                        for i in range(n):
                            for j in range(n):
                                tmp[i, j] = Phi[i, j]
                        for q in range(rows.shape[0]):
                            a = F[rows[q], cols[q]] * dtp
                            if a != 0.0:
                                for c in range(n):
                                    Phi[rows[q], c] += a * tmp[cols[q], c]
                else:
                    for i in range(n):
                        for j in range(n):
                            Fsum[i, j] += F[i, j] * dtp
                    pending_T += dtp
                    pending_Tq += dtp * qs
                    pending_cnt += 1
                if not closed:
                    propagate_state_s(x, F, rows, cols, dtp, xtmp)
                t_now = t_target
            if (cov_every > 1 and pending_T > 0.0
                    and (pending_cnt >= cov_every or not last)):
                # one step of length pending_T with the averaged F, second order
                for i in range(n):
                    for j in range(n):
                        tmp[i, j] = Fsum[i, j]
                Ph = tmp @ tmp * 0.5
                for i in range(n):
                    for j in range(n):
                        Ph[i, j] += tmp[i, j]
                    Ph[i, i] += 1.0
                _copy_mat_s(P, Ph @ P @ Ph.T)
                add_process_noise_s(P, lay, C, q_diag, pending_Tq)
                if smooth:
                    _copy_mat_s(Phi, Ph @ Phi)
                for i in range(n):
                    for j in range(n):
                        Fsum[i, j] = 0.0
                pending_T = 0.0
                pending_Tq = 0.0
                pending_cnt = 0
            if last:
                break
            # ---- measurement update at t_now
            et = ev_type[ei]
            if et == GNSS_POS and si[SI_NEED_REINIT] != 0:
                # after a restore: the position is re-initialized at the first GNSS fix
                flag |= _reinit_at_fix(nav, x, P, P0, ev_data[ei], C, fopts, ropts, lay, closed, Phi, est, sv, si,
                                       t_now)
                si[SI_NEED_REINIT] = 0
                _log_health(hl, si, t_now, np.int64(HE_REINIT_GNSS), 0.0, kg, np.int64(et))
            m = build_measurement_s(et, ev_data[ei], nav, est, lay, C, w_b, a_n, fopts, y, H, R)
            if m > 0:
                ym = y[:m].copy()
                Hm = H[:m, :].copy()
                Rm = R[:m, :m].copy()
                if yaw_reset and et != GNSS_POS and et != GNSS_VEL and et != MAGNETOMETER:
                    yaw_nullspace_project_s(Hm, nav, lay)
                force = iopts[IO_FORCE_FIRST] > si[SI_FIRST + et]
                if smooth:
                    _copy_mat_s(sm_Pm[n_upd], P)
                    _copy_mat_s(sm_Phi[n_upd], Phi)
                for j in range(n):
                    x_bak[j] = x[j]
                    for c in range(n):
                        P_bak[j, c] = P[j, c]
                nis, ok, sd = update_consider_s(x, P, ym, Hm, Rm, thr[m], force, consider_k)
                if not np.isfinite(nis):
                    si[SI_N_EV_INVALID] += 1
                    _log_health(hl, si, t_now, np.int64(HE_EVENT_INVALID), float(et), kg, np.int64(et))
                elif ok and not _state_finite(nav, est, x, P):
                    for j in range(n):
                        x[j] = x_bak[j]
                        for c in range(n):
                            P[j, c] = P_bak[j, c]
                    ok = False
                    si[SI_N_UPD_NONFINITE] += 1
                    _log_health(hl, si, t_now, np.int64(HE_UPDATE_NONFINITE), float(et), kg, np.int64(et))
                if ok:
                    si[SI_FIRST + et] += 1
                    si[SI_REJRUN + et] = 0
                    if et == GNSS_POS:
                        si[SI_DEGRADED] = 0
                else:
                    si[SI_REJRUN + et] += 1
                if np.isfinite(nis):
                    r = nis / m
                    if r > 10.0:
                        r = 10.0
                    ema = sv[SV_NIS + et] + nis_alpha * (r - sv[SV_NIS + et])
                    sv[SV_NIS + et] = ema
                    if si[SI_NISHIGH + et] == 0 and ema > ropts[RO_NIS_HIGH]:
                        si[SI_NISHIGH + et] = 1
                        si[SI_N_NIS_HIGH] += 1
                        _log_health(hl, si, t_now, np.int64(HE_NIS_HIGH), ema, kg, np.int64(et))
                    elif si[SI_NISHIGH + et] != 0 and ema < 0.8 * ropts[RO_NIS_HIGH]:
                        si[SI_NISHIGH + et] = 0
                        _log_health(hl, si, t_now, np.int64(HE_NIS_NORMAL), ema, kg, np.int64(et))
                row = upd[n_upd]
                row[U_T] = t_now
                row[U_TYPE] = et
                row[U_NIS] = nis
                row[U_OK] = 1.0 if ok else 0.0
                row[U_K] = kg
                for j in range(m):
                    row[U_Y + j] = ym[j]
                    row[U_S + j] = sd[j]
                for j in range(m, 3):
                    row[U_Y + j] = np.nan
                    row[U_S + j] = np.nan
                if smooth:
                    _copy_mat_s(sm_Pp[n_upd], P)
                    for j in range(n):
                        sm_dx[n_upd, j] = x[j] - x_bak[j]
                    for i in range(n):
                        for j in range(n):
                            Phi[i, j] = 0.0
                        Phi[i, i] = 1.0
                if closed and ok:
                    if yaw_reset:
                        yaw_nullspace_reset_s(P, x, lay, Phi, smooth)
                    apply_correction_s(nav, x, lay)
                    for j in range(BG, n):
                        est[j] += x[j]
                    for j in range(n):
                        x[j] = 0.0
                    quat_to_dcm_s(nav[QW:QZ + 1], C)
                for j in range(n):
                    row[U_EST + j] = est[j] if closed else est[j] + x[j]
                    row[U_EST + n + j] = np.sqrt(max(P[j, j], 0.0))
                n_upd += 1
                if (et == GNSS_POS and m == 3 and np.isfinite(nis)
                        and _gnss_supervise(ym, Hm, Rm, sd, x, x_bak, nis, ok, thr[m], P, sv, si, ropts, t_now,
                                            kg, hl, PI, VI, reinit_after)):
                    # a consistent run of rejected fixes far beyond their noise: the INS has
                    # really left the GNSS track
                    _log_health(hl, si, t_now, np.int64(HE_REINIT_GNSS), float(si[SI_REJRUN + GNSS_POS]), kg,
                                np.int64(et))
                    flag |= _reinit_at_fix(nav, x, P, P0, ev_data[ei], C, fopts, ropts, lay, closed, Phi, est, sv,
                                           si, t_now)
                    si[SI_REJRUN + GNSS_POS] = 0
            ei += 1
        if not started:
            started = True
            si[SI_STARTED] = 1
        # ---- health, then output at t[k]
        symmetrize_s(P)
        si[SI_SINCE_CHECK] += 1
        full = si[SI_SINCE_CHECK] >= check_every
        if full:
            si[SI_SINCE_CHECK] = 0
        for j in range(NAV_SIZE):
            if not np.isfinite(nav[j]):
                full = True
        if full:
            flag |= _health_check(nav, est, x, P, mem, sv, sm, si, n, tmp, t_now, kg, hl, ropts)
            quat_to_dcm_s(nav[QW:QZ + 1], C)
        if si[SI_DEGRADED] != 0:
            flag |= FL_DEGRADED
        if (flag & (FL_REINIT | FL_IMU_GAP | FL_DEGRADED | FL_RESTORED)) != 0 or si[SI_REJRUN + GNSS_POS] > 0 \
                or si[SI_CONFIRM] > 0 or (si[SI_GNSS_HAVE] & 4) != 0 or t_now < sv[SV_GNSS + G_T_UNTIL]:
            flag |= FL_UNTRUSTED
        ko = k - k0
        if closed:
            for j in range(NAV_SIZE):
                out_nav[ko, j] = nav[j]
        else:
            for j in range(NAV_SIZE):
                out_tmp[j] = nav[j]
            apply_correction_s(out_tmp, x, lay)
            for j in range(NAV_SIZE):
                out_nav[ko, j] = out_tmp[j]
        for j in range(9):
            out_std[ko, j] = np.sqrt(max(P[j, j], 0.0))
        if out_cov:
            _write_cov_blocks(out_std[ko], P, PI, VI, AI)
        out_flag[ko] = flag
        si[SI_K] = kg + 1
        if snap_every > 0 and (kg + 1) % snap_every == 0 and n_snap < snap_k.shape[0]:
            _write_state(sv, sm, si, n, nav, est, x, mem, g_p, a_p, w_b, f_b, a_n, P, Phi, Fsum, pending_T,
                         pending_Tq, pending_cnt, t_now)
            for j in range(sv.shape[0]):
                snap_sv[n_snap, j] = sv[j]
            for b in range(SM_SIZE):
                _copy_mat_s(snap_sm[n_snap, b], sm[b])
            for j in range(si.shape[0]):
                snap_si[n_snap, j] = si[j]
            snap_k[n_snap, 0] = kg
            snap_k[n_snap, 1] = ei
            snap_k[n_snap, 2] = n_upd
            n_snap += 1
    _write_state(sv, sm, si, n, nav, est, x, mem, g_p, a_p, w_b, f_b, a_n, P, Phi, Fsum, pending_T, pending_Tq,
                 pending_cnt, t_now)
    return n_upd, si[SI_HL_COUNT], ei, n_snap


class FilterState:
    """Every loop-carried quantity of :func:`run_filter`, in three flat arrays.

    ``sv`` (float64): navigation state, mechanization memory, latest rates, time,
    pending propagation, NIS averages, last good copies, estimates ``est`` and error
    state ``x`` (offsets ``SV_*``); ``sm`` (float64, (4, n, n)): covariance ``P``,
    smoother transition ``Phi``, pending ``F`` sum, last good ``P``; ``si`` (int64):
    flags and counters (offsets ``SI_*``). Copying the three arrays copies the filter;
    :mod:`terranav.engine.checkpoint` saves them.
    """

    __slots__ = ("sv", "sm", "si")

    def __init__(self, sv: np.ndarray, sm: np.ndarray, si: np.ndarray):
        self.sv = sv
        self.sm = sm
        self.si = si

    @classmethod
    def initial(cls, nav0: np.ndarray, est0: np.ndarray, P0: np.ndarray) -> "FilterState":
        n = P0.shape[0]
        sv = np.zeros(sv_size(n))
        sv[SV_NAV:SV_NAV + NAV_SIZE] = nav0
        sv[SV_NAVGOOD:SV_NAVGOOD + NAV_SIZE] = nav0
        sv[SV_EST:SV_EST + n] = est0
        sv[SV_EST + 2 * n:SV_EST + 3 * n] = est0
        sv[SV_NIS:SV_NIS + N_KINDS] = 1.0
        sv[SV_GNSS + G_T_UNTIL] = -1.0e300        # "never": finite, so checkpoints stay all-finite
        sm = np.zeros((SM_SIZE, n, n))
        sm[SM_P] = P0
        sm[SM_PHI] = np.eye(n)
        sm[SM_PGOOD] = P0
        si = np.zeros(SI_SIZE, np.int64)
        return cls(sv, sm, si)

    def prime(self, t0: float, t1: float, dth0: np.ndarray, dv0: np.ndarray, lay: np.ndarray) -> None:
        """Set the "previous" increments of the coning/sculling terms from the first IMU
        row (compensated with the initial estimates over the first interval t1 - t0)."""
        n = self.n
        dt0 = float(t1 - t0)
        est = self.sv[SV_EST:SV_EST + n]
        zero3 = np.zeros(3)
        sg = est[lay[L_SG]:lay[L_SG] + 3] if lay[L_SG] >= 0 else zero3
        sa = est[lay[L_SA]:lay[L_SA] + 3] if lay[L_SA] >= 0 else zero3
        g_p = np.zeros(3)
        a_p = np.zeros(3)
        compensate_s(np.ascontiguousarray(dth0, dtype=float), np.ascontiguousarray(dv0, dtype=float), dt0,
                     np.ascontiguousarray(est[lay[L_BG]:lay[L_BG] + 3]),
                     np.ascontiguousarray(est[lay[L_BA]:lay[L_BA] + 3]), np.ascontiguousarray(sg),
                     np.ascontiguousarray(sa), g_p, a_p)
        self.sv[SV_GP:SV_GP + 3] = g_p
        self.sv[SV_AP:SV_AP + 3] = a_p
        self.sv[SV_WB:SV_WB + 3] = g_p / dt0
        self.sv[SV_FB:SV_FB + 3] = a_p / dt0

    def copy(self) -> "FilterState":
        return FilterState(self.sv.copy(), self.sm.copy(), self.si.copy())

    def assign(self, other: "FilterState") -> None:
        """Overwrite this state with ``other`` (in place, no allocation)."""
        self.sv[:] = other.sv
        self.sm[:] = other.sm
        self.si[:] = other.si

    @property
    def n(self) -> int:
        return self.sm.shape[1]

    @property
    def nav(self) -> np.ndarray:
        """(10,) navigation state (a view)."""
        return self.sv[SV_NAV:SV_NAV + NAV_SIZE]

    @property
    def est(self) -> np.ndarray:
        """(n,) total estimates of the non-navigation states (a view)."""
        return self.sv[SV_EST:SV_EST + self.n]

    @property
    def x(self) -> np.ndarray:
        """(n,) error state (zero in closed loop between updates; a view)."""
        return self.sv[SV_EST + self.n:SV_EST + 2 * self.n]

    @property
    def P(self) -> np.ndarray:
        """(n, n) error-state covariance (a view)."""
        return self.sm[SM_P]

    @property
    def t_s(self) -> float:
        """Time the state refers to [s]."""
        return float(self.sv[SV_TNOW])

    @property
    def started(self) -> bool:
        return bool(self.si[SI_STARTED])

    @property
    def samples(self) -> int:
        """IMU samples processed so far."""
        return int(self.si[SI_K])

    def counters(self) -> dict:
        """Health counters kept by the kernel."""
        s = self.si
        return {"reinit_gnss": int(s[SI_N_REINIT]), "imu_gap": int(s[SI_N_GAP]),
                "cov_repaired": int(s[SI_N_REPAIR]), "state_restored": int(s[SI_N_RESTORE]),
                "update_nonfinite": int(s[SI_N_UPD_NONFINITE]), "event_invalid": int(s[SI_N_EV_INVALID]),
                "imu_saturated": int(s[SI_N_SAT]), "imu_stuck": int(s[SI_N_STUCK]),
                "nis_high": int(s[SI_N_NIS_HIGH]), "gnss_jump": int(s[SI_N_JUMP]),
                "cov_inflated": int(s[SI_N_INFLATE]), "reinit_refused": int(s[SI_N_REFUSED]),
                "health_rows_dropped": int(s[SI_HL_DROPPED])}

    def equal(self, other: "FilterState") -> bool:
        """Bit-identical (NaN-aware) comparison."""
        return (np.array_equal(self.sv, other.sv, equal_nan=True) and np.array_equal(self.sm, other.sm, equal_nan=True)
                and np.array_equal(self.si, other.si))
