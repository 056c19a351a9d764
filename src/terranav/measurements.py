"""Measurement models of the integration filter: residual, Jacobian and noise of
every aiding event (SEED-SPEC sections 5, 6, 8).

Each event type declares which error states it observes (table in
:mod:`terranav.filter_kernel`). Residuals are "INS minus aiding"; the error state
is "INS minus true", so ``y = H dx + v``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import earth
from .errors import L_MA, L_N, L_OS, L_P, L_PHI, L_BG, L_SG, L_TD, L_V

GNSS_POS, GNSS_VEL, ODO, NHC, ZUPT, ZARU = range(6)
EVENT_NAMES = ("gnss_pos", "gnss_vel", "odometer", "nhc", "zupt", "zaru")

# integer options
IO_CLOSED_LOOP, IO_COV_EVERY, IO_SMOOTH, IO_FORCE_FIRST = range(4)
IOPTS_SIZE = 4
# float options
FO_LEVER_GNSS = 0      # 3
FO_LEVER_ODO = 3       # 3
FO_THR = 6             # 4: chi-square thresholds for m = 0..3
FOPTS_SIZE = 10


@njit(cache=True)
def _skew_into(v, M, r, c, scale):
    """M[r:r+3, c:c+3] += scale * [v x]."""
    M[r + 0, c + 1] += -scale * v[2]
    M[r + 0, c + 2] += scale * v[1]
    M[r + 1, c + 0] += scale * v[2]
    M[r + 1, c + 2] += -scale * v[0]
    M[r + 2, c + 0] += -scale * v[1]
    M[r + 2, c + 1] += scale * v[0]


@njit(cache=True)
def _mount_dcm(est, lay, Cvb):
    """C_vb: IMU body -> vehicle frame from the mounting pitch/yaw estimates (roll 0)."""
    k = lay[L_MA]
    th = 0.0
    ps = 0.0
    if k >= 0:
        th = est[k]
        ps = est[k + 1]
    # C_bv = Rz(ps) Ry(th): vehicle -> body; C_vb its transpose
    ct = np.cos(th)
    st = np.sin(th)
    cp = np.cos(ps)
    sp = np.sin(ps)
    # C_bv
    b00 = cp * ct
    b01 = -sp
    b02 = cp * st
    b10 = sp * ct
    b11 = cp
    b12 = sp * st
    b20 = -st
    b21 = 0.0
    b22 = ct
    Cvb[0, 0] = b00
    Cvb[0, 1] = b10
    Cvb[0, 2] = b20
    Cvb[1, 0] = b01
    Cvb[1, 1] = b11
    Cvb[1, 2] = b21
    Cvb[2, 0] = b02
    Cvb[2, 1] = b12
    Cvb[2, 2] = b22


@njit(cache=True)
def build_measurement_s(etype, data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    """Fill residual ``y`` (INS minus aiding), ``H`` and ``R`` for one event.

    Returns the measurement dimension m (rows used in y, H, R), 0 when the event
    carries nothing usable.
    """
    n = lay[L_N]
    P = lay[L_P]
    V = lay[L_V]
    A = lay[L_PHI]
    G = lay[L_BG]
    SG = lay[L_SG]
    TD = lay[L_TD]
    for i in range(H.shape[0]):
        y[i] = 0.0
        for j in range(n):
            H[i, j] = 0.0
        for j in range(H.shape[0]):
            R[i, j] = 0.0
    lat = nav[0]
    h = nav[2]
    rm, rn = earth.radii_s(lat)
    if etype == GNSS_POS:
        l0 = fopts[FO_LEVER_GNSS]
        l1 = fopts[FO_LEVER_GNSS + 1]
        l2 = fopts[FO_LEVER_GNSS + 2]
        cl = np.empty(3)
        for i in range(3):
            cl[i] = C[i, 0] * l0 + C[i, 1] * l1 + C[i, 2] * l2
        y[0] = (lat - data[0]) * (rm + h) + cl[0]
        y[1] = (nav[1] - data[1]) * (rn + h) * np.cos(lat) + cl[1]
        y[2] = -(h - data[2]) + cl[2]
        for i in range(3):
            H[i, P + i] = 1.0
            R[i, i] = data[3 + i] * data[3 + i]
        _skew_into(cl, H, 0, A, 1.0)
        if TD >= 0:
            tau = est[TD]
            for i in range(3):
                y[i] += nav[3 + i] * tau
                H[i, TD] = -nav[3 + i]
        return 3
    if etype == GNSS_VEL:
        l = np.empty(3)
        for i in range(3):
            l[i] = fopts[FO_LEVER_GNSS + i]
        wxl = np.empty(3)
        wxl[0] = w_b[1] * l[2] - w_b[2] * l[1]
        wxl[1] = w_b[2] * l[0] - w_b[0] * l[2]
        wxl[2] = w_b[0] * l[1] - w_b[1] * l[0]
        cwl = C @ wxl
        cl = C @ l
        sl = np.sin(lat)
        cla = np.cos(lat)
        win = np.empty(3)
        win[0] = earth.OMEGA_IE * cla + nav[4] / (rn + h)
        win[1] = -nav[3] / (rm + h)
        win[2] = -earth.OMEGA_IE * sl - nav[4] * sl / cla / (rn + h)
        wcl = np.empty(3)
        wcl[0] = win[1] * cl[2] - win[2] * cl[1]
        wcl[1] = win[2] * cl[0] - win[0] * cl[2]
        wcl[2] = win[0] * cl[1] - win[1] * cl[0]
        for i in range(3):
            y[i] = nav[3 + i] + cwl[i] - wcl[i] - data[i]
            H[i, V + i] = 1.0
            R[i, i] = data[3 + i] * data[3 + i]
        _skew_into(cwl, H, 0, A, 1.0)
        # - [w_in x][C l x]
        Sw = np.zeros((3, 3))
        Sc = np.zeros((3, 3))
        _skew_into(win, Sw, 0, 0, 1.0)
        _skew_into(cl, Sc, 0, 0, 1.0)
        M = Sw @ Sc
        Sl = np.zeros((3, 3))
        _skew_into(l, Sl, 0, 0, 1.0)
        CSl = C @ Sl
        for i in range(3):
            for j in range(3):
                H[i, A + j] -= M[i, j]
                H[i, G + j] = -CSl[i, j]
                if SG >= 0:
                    H[i, SG + j] = -CSl[i, j] * w_b[j]
        if TD >= 0:
            tau = est[TD]
            for i in range(3):
                y[i] += a_n[i] * tau
                H[i, TD] = -a_n[i]
        return 3
    if etype == ZUPT:
        for i in range(3):
            y[i] = nav[3 + i]
            H[i, V + i] = 1.0
            R[i, i] = data[0] * data[0]
        return 3
    if etype == ZARU:
        # at rest the compensated rate equals the Earth rate in b
        sl = np.sin(lat)
        cla = np.cos(lat)
        wie_n = np.array([earth.OMEGA_IE * cla, 0.0, -earth.OMEGA_IE * sl])
        wie_b = C.T @ wie_n
        for i in range(3):
            # compensated minus expected rate: (w_true + db_g) - w_true = db_g
            y[i] = w_b[i] - wie_b[i]
            H[i, G + i] = 1.0
            R[i, i] = data[0] * data[0]
        return 3
    if etype == ODO or etype == NHC:
        # vehicle-frame velocity of the odometer point: v_v = C_vb (C_nb v_n + w_nb x l)
        Cvb = np.empty((3, 3))
        _mount_dcm(est, lay, Cvb)
        l = np.empty(3)
        for i in range(3):
            l[i] = fopts[FO_LEVER_ODO + i]
        v_b = C.T @ nav[3:6]
        # w_nb^b ~ w_ib^b (Earth and transport rates are negligible at this lever)
        wxl = np.empty(3)
        wxl[0] = w_b[1] * l[2] - w_b[2] * l[1]
        wxl[1] = w_b[2] * l[0] - w_b[0] * l[2]
        wxl[2] = w_b[0] * l[1] - w_b[1] * l[0]
        vb_pt = v_b + wxl
        v_v = Cvb @ vb_pt
        # Jacobians:   d v_b / d dv_n = C^T ;  d v_b / d phi = -C^T [v_n x]
        #              d wxl / d db_g = -[l x]  (w_ins = w_true + db_g)
        Sv = np.zeros((3, 3))
        _skew_into(nav[3:6], Sv, 0, 0, 1.0)
        Jphi = -(Cvb @ (C.T @ Sv))
        Jv = Cvb @ C.T
        Sl = np.zeros((3, 3))
        _skew_into(l, Sl, 0, 0, 1.0)
        Jbg = -(Cvb @ Sl)
        # mounting: v_v = Cvb(th, ps) vb_pt; numeric derivative
        MA = lay[L_MA]
        rows = np.zeros(3, dtype=np.int64)
        sig = np.zeros(3)
        m = 0
        if etype == ODO and data[1] > 0.0:
            rows[m] = 0
            sig[m] = data[1]
            m += 1
        if data[2] > 0.0:
            rows[m] = 1
            sig[m] = data[2]
            m += 1
        if data[3] > 0.0:
            rows[m] = 2
            sig[m] = data[3]
            m += 1
        OS = lay[L_OS]
        scale = 1.0
        if OS >= 0:
            scale = 1.0 + est[OS]
        dvv = np.zeros((3, 2))
        if MA >= 0:
            est2 = est.copy()
            Cp = np.empty((3, 3))
            for k in range(2):
                d = 1e-6
                est2[MA + k] = est[MA + k] + d
                _mount_dcm(est2, lay, Cp)
                vp = Cp @ vb_pt
                for i in range(3):
                    dvv[i, k] = (vp[i] - v_v[i]) / d
                est2[MA + k] = est[MA + k]
        for r in range(m):
            i = rows[r]
            if i == 0:
                y[r] = v_v[0] - scale * data[0]
            else:
                y[r] = v_v[i]
            R[r, r] = sig[r] * sig[r]
            for j in range(3):
                H[r, V + j] = Jv[i, j]
                H[r, A + j] = Jphi[i, j]
                H[r, G + j] = Jbg[i, j]
            if MA >= 0:
                # true mounting = est + dm; error state convention: INS - true => -d/dm
                H[r, MA] = -dvv[i, 0]
                H[r, MA + 1] = -dvv[i, 1]
            if i == 0 and OS >= 0:
                # speed_true = (1 + s) speed_meas; residual INS - aiding => -speed
                H[r, OS] = -data[0]
        return m
    return 0
