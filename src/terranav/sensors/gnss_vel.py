"""GNSS antenna velocity (SEED-SPEC section 5).

Event row: ``vN, vE, vD [m/s], sigma N, E, D [m/s]``. The residual is the INS velocity
of the antenna minus the GNSS velocity, ``y = v_n + C_bn (w_ib^b x l) - w_in^n x (C_bn l)
- v_gnss``; it observes the velocity error, the attitude (through the lever arm), the
gyro bias and scale factor (lever-arm rotation), and the time offset (column ``a_n``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core import earth
from ..core.errors import L_BG, L_PHI, L_SG, L_TD, L_V
from ..engine.kernel_layout import FO_LEVER_GNSS
from ._common import rows, skew_into_s
from .gnss_pos import gnss_rows
from .registry import CODE

NAME = "gnss_vel"
KIND = CODE[NAME]
OBSERVES = ("V", "PHI", "BG", "SG", "TD")
DIM = 3
DATA_COLUMNS = ("v_n_mps", "v_e_mps", "v_d_mps", "sigma_n_mps", "sigma_e_mps", "sigma_d_mps")


@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    V = lay[L_V]
    A = lay[L_PHI]
    G = lay[L_BG]
    SG = lay[L_SG]
    TD = lay[L_TD]
    lat = nav[0]
    h = nav[2]
    rm, rn = earth.radii_s(lat)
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
    skew_into_s(cwl, H, 0, A, 1.0)
    # - [w_in x][C l x]
    Sw = np.zeros((3, 3))
    Sc = np.zeros((3, 3))
    skew_into_s(win, Sw, 0, 0, 1.0)
    skew_into_s(cl, Sc, 0, 0, 1.0)
    M = Sw @ Sc
    Sl = np.zeros((3, 3))
    skew_into_s(l, Sl, 0, 0, 1.0)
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


def events(ctx):
    """One row per GNSS fix kept that has a velocity (``FilterConfig.use_gnss_velocity``;
    ``gnss_vel_sigma`` where the fix has no velocity accuracy)."""
    sel = gnss_rows(ctx)
    g = ctx.stream("gnss")
    if sel is None or not ctx.cfg.use_gnss_velocity or g.vel_n is None:
        return []
    tg, keep = sel
    vstd = g.vel_std if g.vel_std is not None else np.full((len(g), 3), ctx.cfg.gnss_vel_sigma)
    d = rows(int(keep.sum()))
    d[:, 0:3] = g.vel_n[keep]
    d[:, 3:6] = vstd[keep]
    return [(tg[keep], d)]


def example_row() -> np.ndarray:
    """A representative event row (documentation and the registry-wide tests)."""
    d = rows(1)[0]
    d[:6] = [12.1, -6.9, 0.3, 0.1, 0.1, 0.2]
    return d
