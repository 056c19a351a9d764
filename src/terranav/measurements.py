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

#: columns of one event-table row (``events.build_events`` pads shorter blocks with 0)
EVENT_DATA_COLS = 8
# ODO / NHC row layout: speed, forward sigma, lateral sigma, vertical sigma (<= 0: row
# not used), configured mounting pitch and yaw [rad] (used when the mounting is not a
# state), form (0: body/vehicle frame with attitude terms, 1: the thesis' navigation-frame
# form H = [0 I 0])
ED_SPEED, ED_SIGMA, ED_SIG_LAT, ED_SIG_VERT, ED_MOUNT_PITCH, ED_MOUNT_YAW, ED_FORM = range(7)
FORM_BODY, FORM_NAV = 0, 1
#: forward sigma [m/s] of the navigation-frame form when no odometer speed is given (the
#: forward velocity is then unconstrained)
NAV_FORM_FREE_SIGMA = 100.0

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
def mount_angles_s(est, lay, data):
    """Mounting pitch and yaw [rad]: the estimates when they are states, else the
    configured values carried by the event row."""
    k = lay[L_MA]
    if k >= 0:
        return est[k], est[k + 1]
    return data[ED_MOUNT_PITCH], data[ED_MOUNT_YAW]


@njit(cache=True)
def mount_dcm_s(th, ps, Cvb):
    """C_vb: IMU body -> vehicle frame for mounting pitch ``th`` and yaw ``ps`` (roll 0).

    The vehicle axes are obtained from the body axes by ``C_bv = Rz(ps) Ry(th)``
    (vehicle -> body); ``C_vb`` is its transpose.
    """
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
def mount_dcm_partials_s(th, ps, Cvb, dCvb_dth, dCvb_dps):
    """``C_vb`` (see :func:`mount_dcm_s`) and its partial derivatives w.r.t. the
    mounting pitch ``th`` and yaw ``ps``."""
    ct = np.cos(th)
    st = np.sin(th)
    cp = np.cos(ps)
    sp = np.sin(ps)
    # Ry^T and Rz^T and their derivatives; C_vb = Ry^T Rz^T
    RyT = np.array([[ct, 0.0, -st], [0.0, 1.0, 0.0], [st, 0.0, ct]])
    dRyT = np.array([[-st, 0.0, -ct], [0.0, 0.0, 0.0], [ct, 0.0, -st]])
    RzT = np.array([[cp, sp, 0.0], [-sp, cp, 0.0], [0.0, 0.0, 1.0]])
    dRzT = np.array([[-sp, cp, 0.0], [-cp, -sp, 0.0], [0.0, 0.0, 0.0]])
    Cvb[:, :] = RyT @ RzT
    dCvb_dth[:, :] = dRyT @ RzT
    dCvb_dps[:, :] = RyT @ dRzT


@njit(cache=True)
def _vehicle_velocity_s(etype, data, nav, est, lay, C, w_b, fopts, y, H, R):
    """Odometer speed and non-holonomic constraints (ODO and NHC events).

    The INS velocity of the odometer point (lever arm ``l`` from the IMU, body frame)
    in the vehicle frame is ``v_v = C_vb (C_bn^T v_n + w_ib^b x l)`` (the Earth and
    transport rates are negligible at a lever arm of metres). The aiding says
    ``v_v = [(1 + s) v_odo, 0, 0]`` with the odometer scale-factor error ``s`` (state
    ``OS``, ``v_true = (1 + s) v_meas``); lateral and vertical components are the
    non-holonomic constraints. ``C_vb`` comes from the mounting pitch and yaw (state
    ``MA`` or configured). The scale-factor column of H is evaluated at the predicted
    reading ``v_v,x / (1 + s)`` (equal to the measured speed at the truth, but free of its
    noise, which would otherwise bias the estimate).

    Body form (``data[ED_FORM] == FORM_BODY``): one scalar row per used vehicle axis,
    with the attitude, gyro-bias (lever arm), mounting and scale-factor terms in H [1]_.

    Navigation-frame form (``FORM_NAV``, SEED-SPEC section 6, the thesis' form [2]_):
    ``z = v_n + C_bn (w x l) - C_bn C_bv u``, ``H = [0 I 0 ...]`` on the velocity error
    (plus the scale-factor and mounting columns when those are states), ``R^n = C_nv R^v
    C_nv^T``; the attitude-error coupling is neglected. An unconstrained vehicle axis
    (no odometer speed, or a constraint switched off) takes the INS value with sigma
    :data:`NAV_FORM_FREE_SIGMA`.

    Error-state conventions: ``dv = v_ins - v_true``, ``C_bn_ins = (I - [phi x])
    C_bn_true``, ``w_ins = w_true + db_g``; the calibration states are "true minus
    estimate" (the closed loop adds them to the estimates), so ``y = H dx + v``.

    References
    ----------
    .. [1] E.-H. Shin, "Accuracy improvement of low cost INS/GPS for land applications",
           MSc thesis, University of Calgary, 2001, ch. 4 (vehicle constraints).
    .. [2] SEED-SPEC section 6, equations 2.9-2.14 of the thesis.
    """
    n = lay[L_N]
    V = lay[L_V]
    A = lay[L_PHI]
    G = lay[L_BG]
    SG = lay[L_SG]
    MA = lay[L_MA]
    OS = lay[L_OS]
    th, ps = mount_angles_s(est, lay, data)
    Cvb = np.empty((3, 3))
    dth = np.empty((3, 3))
    dps = np.empty((3, 3))
    mount_dcm_partials_s(th, ps, Cvb, dth, dps)
    l = np.empty(3)
    for i in range(3):
        l[i] = fopts[FO_LEVER_ODO + i]
    v_n = nav[3:6]
    v_b = C.T @ v_n
    wxl = np.empty(3)
    wxl[0] = w_b[1] * l[2] - w_b[2] * l[1]
    wxl[1] = w_b[2] * l[0] - w_b[0] * l[2]
    wxl[2] = w_b[0] * l[1] - w_b[1] * l[0]
    vb_pt = v_b + wxl
    v_v = Cvb @ vb_pt
    scale = 1.0
    if OS >= 0:
        scale = 1.0 + est[OS]
    # the odometer reading the INS predicts, v_v,x / (1 + s): the scale-factor column of H
    # is evaluated there, not at the noisy measured speed -- with the measured speed in H
    # the noise enters the gain and the correction alike and biases the scale estimate
    # towards smaller values by about P_s sigma_v^2 / S per update (errors in variables)
    v_pred = v_v[0] / scale
    # which vehicle axes are constrained, with what value and sigma
    sig = np.zeros(3)
    aid = np.zeros(3)
    used = np.zeros(3, dtype=np.bool_)
    if etype == ODO and data[ED_SIGMA] > 0.0:
        used[0] = True
        sig[0] = data[ED_SIGMA]
        aid[0] = scale * data[ED_SPEED]
    if data[ED_SIG_LAT] > 0.0:
        used[1] = True
        sig[1] = data[ED_SIG_LAT]
    if data[ED_SIG_VERT] > 0.0:
        used[2] = True
        sig[2] = data[ED_SIG_VERT]
    if not (used[0] or used[1] or used[2]):
        return 0
    if data[ED_FORM] == FORM_NAV:
        Cnv = C @ Cvb.T
        u = np.empty(3)
        for i in range(3):
            if used[i]:
                u[i] = aid[i]
            else:
                u[i] = v_v[i]
                sig[i] = NAV_FORM_FREE_SIGMA
        Cwl = C @ wxl
        a_n = Cnv @ u
        # d(C_bv u)/dm for the mounting columns: C_bv = C_vb^T
        dCbv_u_th = dth.T @ u
        dCbv_u_ps = dps.T @ u
        m_th = C @ dCbv_u_th
        m_ps = C @ dCbv_u_ps
        for i in range(3):
            y[i] = v_n[i] + Cwl[i] - a_n[i]
            H[i, V + i] = 1.0
            for j in range(3):
                R[i, j] = 0.0
                for k in range(3):
                    R[i, j] += Cnv[i, k] * sig[k] * sig[k] * Cnv[j, k]
            if OS >= 0 and used[0]:
                H[i, OS] = Cnv[i, 0] * v_pred
            if MA >= 0:
                H[i, MA] = m_th[i]
                H[i, MA + 1] = m_ps[i]
        return 3
    # body (vehicle-frame) form
    Sv = np.zeros((3, 3))
    _skew_into(v_n, Sv, 0, 0, 1.0)
    Jv = Cvb @ C.T
    Jphi = -(Jv @ Sv)
    Sl = np.zeros((3, 3))
    _skew_into(l, Sl, 0, 0, 1.0)
    Jbg = -(Cvb @ Sl)
    dv_th = dth @ vb_pt
    dv_ps = dps @ vb_pt
    m = 0
    for i in range(3):
        if not used[i]:
            continue
        y[m] = v_v[i] - aid[i]
        R[m, m] = sig[i] * sig[i]
        for j in range(3):
            H[m, V + j] = Jv[i, j]
            H[m, A + j] = Jphi[i, j]
            H[m, G + j] = Jbg[i, j]
            if SG >= 0:
                H[m, SG + j] = Jbg[i, j] * w_b[j]
        if MA >= 0:
            H[m, MA] = -dv_th[i]
            H[m, MA + 1] = -dv_ps[i]
        if i == 0 and OS >= 0:
            H[m, OS] = v_pred
        m += 1
    return m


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
            # tau = GNSS latency beyond cfg.time_offset (stamp minus true time): the fix
            # describes t - tau, so the prediction is r(t) - v tau
            tau = est[TD]
            for i in range(3):
                y[i] -= nav[3 + i] * tau
                H[i, TD] = nav[3 + i]
                H[i, V + i] = -tau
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
                y[i] -= a_n[i] * tau
                H[i, TD] = a_n[i]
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
        # d(-C_ins^T w_ie^n)/d phi = C^T [w_ie^n x] (tiny, kept for exactness)
        Sw = np.zeros((3, 3))
        _skew_into(wie_n, Sw, 0, 0, 1.0)
        CtS = C.T @ Sw
        for i in range(3):
            # compensated minus expected rate: (w_true + db_g + ds_g w) - w_true
            y[i] = w_b[i] - wie_b[i]
            H[i, G + i] = 1.0
            if SG >= 0:
                H[i, SG + i] = w_b[i]
            for j in range(3):
                H[i, A + j] = CtS[i, j]
            R[i, i] = data[0] * data[0]
        return 3
    if etype == ODO or etype == NHC:
        return _vehicle_velocity_s(etype, data, nav, est, lay, C, w_b, fopts, y, H, R)
    return 0
