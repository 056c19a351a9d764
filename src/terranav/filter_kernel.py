"""The compiled navigation loop: strapdown mechanization at IMU rate, error-state
covariance propagation, and measurement updates applied at their own epochs
(SEED-SPEC sections 3, 5, 6).

Everything here is numba-compiled and works on flat arrays; :mod:`terranav.navigator`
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
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import earth
from .errors import (L_BA, L_BG, L_N, L_P, L_PHI, L_SA, L_SG, L_V,
                     add_process_noise_s, fill_F_s, propagate_cov_s, propagate_state_s)
from .ins import compensate_s, ins_step_s
from .kalman import symmetrize_s, update_s
from .measurements import (EVENT_NAMES, FO_LEVER_GNSS, FO_LEVER_ODO, FO_THR,  # noqa: F401
                           FOPTS_SIZE, GNSS_POS, GNSS_VEL, IO_CLOSED_LOOP, IO_COV_EVERY,
                           IO_FORCE_FIRST, IO_SMOOTH, IOPTS_SIZE, NHC, ODO, ZARU, ZUPT,
                           build_measurement_s)
from .rotation import quat_mult_unit_t, quat_to_dcm_s, rotvec_to_quat_t


@njit(cache=True)
def apply_correction_s(nav, x, lay):
    """Subtract the navigation part of the error state ``x`` from ``nav`` (in place)."""
    P = lay[L_P]
    V = lay[L_V]
    A = lay[L_PHI]
    lat = nav[0]
    h = nav[2]
    rm, rn = earth.radii_s(lat)
    nav[0] = lat - x[P] / (rm + h)
    nav[1] = nav[1] - x[P + 1] / ((rn + h) * np.cos(lat))
    nav[2] = h + x[P + 2]
    nav[3] -= x[V]
    nav[4] -= x[V + 1]
    nav[5] -= x[V + 2]
    # C_true = (I + [phi x]) C_ins  <=>  q_true = q(phi) * q_ins
    pw, px, py, pz = rotvec_to_quat_t(x[A], x[A + 1], x[A + 2])
    nav[6], nav[7], nav[8], nav[9] = quat_mult_unit_t(pw, px, py, pz, nav[6], nav[7], nav[8], nav[9])


@njit(cache=True)
def run_filter(t, dth, dv, nav0, est0, P0, q_diag, inv_tau, lay, rows, cols, ins_opts, iopts, fopts,
               ev_t, ev_type, ev_data, out_nav, out_std, upd_t, upd_type, upd_y, upd_s, upd_nis, upd_ok,
               upd_est, upd_std, upd_k, sm_Pm, sm_Pp, sm_dx, sm_Phi):
    """Run the whole integration filter over the IMU record.

    Outputs are written into the preallocated arrays: ``out_nav[k]`` and ``out_std[k]``
    (1-sigma of dr, dv, phi) at every IMU epoch; one row of ``upd_*`` per processed
    event (including rejected ones); smoother storage ``sm_*`` per event when
    ``iopts[IO_SMOOTH]`` (arrays of length 0 otherwise). Returns the number of events
    processed.
    """
    N = t.shape[0]
    n = lay[L_N]
    E = ev_t.shape[0]
    closed = iopts[IO_CLOSED_LOOP] != 0
    cov_every = iopts[IO_COV_EVERY]
    smooth = iopts[IO_SMOOTH] != 0
    nav = nav0.copy()
    est = est0.copy()
    P = P0.copy()
    x = np.zeros(n)
    F = np.zeros((n, n))
    Fsum = np.zeros((n, n))
    tmp = np.zeros((n, n))
    xtmp = np.zeros(n)
    Phi = np.eye(n)
    C = np.empty((3, 3))
    mem = np.zeros(6)
    fn = np.zeros(3)
    f_n = np.zeros(3)
    f_b = np.zeros(3)
    w_b = np.zeros(3)
    a_n = np.zeros(3)
    g_c = np.zeros(3)
    a_c = np.zeros(3)
    g_p = np.zeros(3)
    a_p = np.zeros(3)
    rem_g = np.zeros(3)
    rem_a = np.zeros(3)
    part_g = np.zeros(3)
    part_a = np.zeros(3)
    out_tmp = np.zeros(10)
    y = np.zeros(3)
    H = np.zeros((3, n))
    R = np.zeros((3, 3))
    thr = fopts[FO_THR:FO_THR + 4]
    BG = lay[L_BG]
    BA = lay[L_BA]
    SG = lay[L_SG]
    SA = lay[L_SA]
    zero3 = np.zeros(3)
    bg = est[BG:BG + 3]
    ba = est[BA:BA + 3]
    pending_T = 0.0
    pending_cnt = 0
    ei = 0
    n_upd = 0
    first_done = np.zeros(6, dtype=np.int64)
    # "previous" increments for coning/sculling: row 0's
    dt0 = t[1] - t[0]
    compensate_s(dth[0], dv[0], dt0, bg, ba, est[SG:SG + 3] if SG >= 0 else zero3,
                 est[SA:SA + 3] if SA >= 0 else zero3, g_p, a_p)
    for j in range(3):
        w_b[j] = g_p[j] / dt0
        f_b[j] = a_p[j] / dt0
    quat_to_dcm_s(nav[6:10], C)
    t_now = t[0]

    for k in range(0, N):
        t_end = t[k]
        if k > 0:
            for j in range(3):
                rem_g[j] = dth[k, j]
                rem_a[j] = dv[k, j]
        # events up to the end of this interval
        while True:
            last = ei >= E or ev_t[ei] > t_end
            if last:
                if k == 0:
                    break
                t_target = t_end
            else:
                t_target = ev_t[ei]
                if t_target < t_now:
                    t_target = t_now  # late event: applied now
            # propagate from t_now to t_target using the matching share of the increment
            if k > 0 and t_target > t_now:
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
                compensate_s(part_g, part_a, dtp, bg, ba, est[SG:SG + 3] if SG >= 0 else zero3,
                             est[SA:SA + 3] if SA >= 0 else zero3, g_c, a_c)
                v_old0 = nav[3]
                v_old1 = nav[4]
                v_old2 = nav[5]
                ins_step_s(nav, mem, g_c, a_c, g_p, a_p, dtp, ins_opts, fn)
                for j in range(3):
                    g_p[j] = g_c[j]
                    a_p[j] = a_c[j]
                    w_b[j] = g_c[j] / dtp
                    f_b[j] = a_c[j] / dtp
                    f_n[j] = fn[j] / dtp
                a_n[0] = (nav[3] - v_old0) / dtp
                a_n[1] = (nav[4] - v_old1) / dtp
                a_n[2] = (nav[5] - v_old2) / dtp
                quat_to_dcm_s(nav[6:10], C)
                fill_F_s(F, lay, nav, C, f_n, f_b, w_b, inv_tau)
                if cov_every <= 1:
                    propagate_cov_s(P, F, rows, cols, dtp, tmp)
                    add_process_noise_s(P, lay, C, q_diag, dtp)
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
                P[:, :] = Ph @ P @ Ph.T
                add_process_noise_s(P, lay, C, q_diag, pending_T)
                if smooth:
                    Phi[:, :] = Ph @ Phi
                for i in range(n):
                    for j in range(n):
                        Fsum[i, j] = 0.0
                pending_T = 0.0
                pending_cnt = 0
            if last:
                break
            # ---- measurement update at t_now
            et = ev_type[ei]
            m = build_measurement_s(et, ev_data[ei], nav, est, lay, C, w_b, a_n, fopts, y, H, R)
            if m > 0:
                ym = y[:m].copy()
                Hm = H[:m, :].copy()
                Rm = R[:m, :m].copy()
                force = iopts[IO_FORCE_FIRST] > first_done[et]
                if smooth:
                    sm_Pm[n_upd] = P
                    sm_Phi[n_upd] = Phi
                x_before = x.copy()
                nis, ok, sd = update_s(x, P, ym, Hm, Rm, thr[m], force)
                if ok:
                    first_done[et] += 1
                upd_t[n_upd] = t_now
                upd_type[n_upd] = et
                upd_nis[n_upd] = nis
                upd_ok[n_upd] = ok
                upd_k[n_upd] = k
                for j in range(m):
                    upd_y[n_upd, j] = ym[j]
                    upd_s[n_upd, j] = sd[j]
                for j in range(m, 3):
                    upd_y[n_upd, j] = np.nan
                    upd_s[n_upd, j] = np.nan
                if smooth:
                    sm_Pp[n_upd] = P
                    for j in range(n):
                        sm_dx[n_upd, j] = x[j] - x_before[j]
                    for i in range(n):
                        for j in range(n):
                            Phi[i, j] = 0.0
                        Phi[i, i] = 1.0
                if closed and ok:
                    apply_correction_s(nav, x, lay)
                    for j in range(BG, n):
                        est[j] += x[j]
                    for j in range(n):
                        x[j] = 0.0
                    quat_to_dcm_s(nav[6:10], C)
                for j in range(n):
                    upd_est[n_upd, j] = est[j] if closed else est[j] + x[j]
                    upd_std[n_upd, j] = np.sqrt(max(P[j, j], 0.0))
                n_upd += 1
            ei += 1
        # ---- output at t[k]
        symmetrize_s(P)
        if closed:
            for j in range(10):
                out_nav[k, j] = nav[j]
        else:
            for j in range(10):
                out_tmp[j] = nav[j]
            apply_correction_s(out_tmp, x, lay)
            for j in range(10):
                out_nav[k, j] = out_tmp[j]
        for j in range(9):
            out_std[k, j] = np.sqrt(max(P[j, j], 0.0))
    return n_upd
