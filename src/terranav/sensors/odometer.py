"""Odometer speed along the vehicle's x axis, with the non-holonomic constraints
(SEED-SPEC section 6) carried by the same row.

Event row (also used by :mod:`terranav.sensors.nhc`): ``speed [m/s], sigma [m/s]
(<= 0: no speed), NHC sigma lateral, vertical [m/s] (<= 0: constraint off), mounting
pitch and yaw [rad] (used when the mounting is not a state), form`` (0: body/vehicle
frame with attitude terms, 1: the thesis' navigation-frame form ``H = [0 I 0]``).
Standstill samples (:meth:`EventContext.standstill`) become ZUPT/ZARU rows instead.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core.errors import L_BG, L_MA, L_OS, L_PHI, L_SG, L_V
from ..engine.kernel_layout import FO_LEVER_ODO
from ._common import rows, skew_into_s
from .registry import CODE

NAME = "odometer"
KIND = CODE[NAME]
OBSERVES = ("V", "PHI", "BG", "SG", "OS", "MA")
DIM = 3
DATA_COLUMNS = ("speed_mps", "sigma_mps", "nhc_sigma_lateral_mps", "nhc_sigma_vertical_mps",
                "mount_pitch_rad", "mount_yaw_rad", "form")
ED_SPEED, ED_SIGMA, ED_SIG_LAT, ED_SIG_VERT, ED_MOUNT_PITCH, ED_MOUNT_YAW, ED_FORM = range(7)
FORM_BODY, FORM_NAV = 0, 1
_FORMS = {"body": FORM_BODY, "navigation": FORM_NAV}
#: forward sigma [m/s] of the navigation-frame form when no odometer speed is given (the
#: forward velocity is then unconstrained)
NAV_FORM_FREE_SIGMA = 100.0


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
    M = RyT @ RzT
    M_th = dRyT @ RzT
    M_ps = RyT @ dRzT
    for i in range(3):             # element copies (no array assignment in the kernels)
        for j in range(3):
            Cvb[i, j] = M[i, j]
            dCvb_dth[i, j] = M_th[i, j]
            dCvb_dps[i, j] = M_ps[i, j]


@njit(cache=True)
def vehicle_velocity_s(with_speed, data, nav, est, lay, C, w_b, fopts, y, H, R):
    """Odometer speed and non-holonomic constraints (odometer and NHC events; with
    ``with_speed`` the row's odometer speed is used).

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
    if with_speed and data[ED_SIGMA] > 0.0:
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
    skew_into_s(v_n, Sv, 0, 0, 1.0)
    Jv = Cvb @ C.T
    Jphi = -(Jv @ Sv)
    Sl = np.zeros((3, 3))
    skew_into_s(l, Sl, 0, 0, 1.0)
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


@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    return vehicle_velocity_s(np.bool_(True), data, nav, est, lay, C, w_b, fopts, y, H, R)


def nhc_form_code(cfg) -> int:
    """Event-row code of ``cfg.nhc_form`` ("body" or "navigation")."""
    from ..core.exceptions import ConfigError

    try:
        return _FORMS[cfg.nhc_form]
    except KeyError:
        raise ConfigError(f"nhc_form must be 'body' or 'navigation', got {cfg.nhc_form!r}") from None


def vehicle_rows(cfg, n, speed=None, sigma=None) -> np.ndarray:
    """``n`` vehicle rows: the configured constraints, mounting and form; the speed and
    its sigma when given."""
    d = rows(n)
    if speed is not None:
        d[:, ED_SPEED] = speed
        d[:, ED_SIGMA] = sigma
    if cfg.use_nhc:
        d[:, ED_SIG_LAT] = cfg.nhc_sigma_lateral
        d[:, ED_SIG_VERT] = cfg.nhc_sigma_vertical
    mount = np.asarray(cfg.mounting_pitch_yaw, float).reshape(2)
    d[:, ED_MOUNT_PITCH] = mount[0]
    d[:, ED_MOUNT_YAW] = mount[1]
    d[:, ED_FORM] = nhc_form_code(cfg)
    return d


def events(ctx):
    """One row per odometer sample outside the standstills (sigma: the sample's, else
    ``odometer_sigma``, at least ``odometer_sigma_min``), at ``t - odometer_time_offset``."""
    odo = ctx.stream("odometer")
    if odo is None:
        return []
    cfg = ctx.cfg
    sig = odo.std if odo.std is not None else np.full(len(odo), cfg.odometer_sigma)
    sig = np.maximum(sig, cfg.odometer_sigma_min)
    d = vehicle_rows(cfg, len(odo), odo.speed, sig)
    still, _ = ctx.standstill()
    t_odo = odo.t - cfg.odometer_time_offset
    return [(t_odo[~still], d[~still])]


def example_row() -> np.ndarray:
    """A representative event row (documentation and the registry-wide tests)."""
    d = rows(1)[0]
    d[:7] = [13.75, 0.05, 0.1, 0.1, 0.01, -0.02, FORM_BODY]
    return d
