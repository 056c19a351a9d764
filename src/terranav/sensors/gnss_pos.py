"""GNSS antenna position (SEED-SPEC section 5, loosely coupled GNSS/INS).

Event row: ``lat, lon [rad], h [m], sigma N, E, D [m]``. The residual is INS minus
GNSS at the antenna, ``y = r_ins + C_bn l - r_gnss`` in NED metres (``l`` the IMU ->
antenna lever arm in the body frame), with ``H = [I, 0, [C_bn l x], ...]`` and, when
the aiding time offset ``tau`` is a state, the column ``v_n`` (the fix describes
``t - tau``). With the Gauss-Markov GNSS error state (``FilterConfig.gnss_bias_sigma``)
the fix is corrected by its estimate and ``H`` gets ``-I`` in its columns.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core import earth
from ..core.errors import L_GB, L_P, L_PHI, L_TD, L_V
from ..engine.kernel_layout import FO_LEVER_GNSS
from ._common import rows, skew_into_s
from .registry import CODE

NAME = "gnss_pos"
KIND = CODE[NAME]
#: error-state blocks the measurement observes (columns of H that may be non-zero)
OBSERVES = ("P", "V", "PHI", "TD", "GB")
DIM = 3
DATA_COLUMNS = ("lat_rad", "lon_rad", "h_m", "sigma_n_m", "sigma_e_m", "sigma_d_m")


@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    P = lay[L_P]
    V = lay[L_V]
    A = lay[L_PHI]
    TD = lay[L_TD]
    lat = nav[0]
    h = nav[2]
    rm, rn = earth.radii_s(lat)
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
    skew_into_s(cl, H, 0, A, 1.0)
    GB = lay[L_GB]
    if GB >= 0:
        # time-correlated fix error b (r_gnss = r_true + b + white): the fix corrected by
        # the estimate, r_gnss - b_est, leaves the residual b - b_est, the state's sign
        for i in range(3):
            y[i] += est[GB + i]
            H[i, GB + i] = -1.0
    if TD >= 0:
        # tau = GNSS latency beyond cfg.time_offset (stamp minus true time): the fix
        # describes t - tau, so the prediction is r(t) - v tau
        tau = est[TD]
        for i in range(3):
            y[i] -= nav[3 + i] * tau
            H[i, TD] = nav[3 + i]
            H[i, V + i] = -tau
    return 3


def gnss_rows(ctx):
    """``(t, keep)`` of the GNSS fixes used: stamps moved by ``cfg.time_offset`` and the
    outage mask applied (None when there is no GNSS)."""
    g = ctx.stream("gnss")
    if g is None:
        return None
    keep = np.ones(len(g), bool) if ctx.gnss_mask is None else np.asarray(ctx.gnss_mask, bool)
    if ctx.cfg.gnss_max_rate:
        keep = keep & thin_fixes(g.t, ctx.cfg.gnss_max_rate)
    return g.t - ctx.cfg.time_offset, keep


def thin_fixes(t_s, max_rate_hz: float) -> np.ndarray:
    """Bool per fix: keep at most ``max_rate_hz`` fixes per second (``FilterConfig.gnss_max_rate``).

    A fix is kept when at least ``1 / max_rate_hz`` (less 1 % for stamp jitter) has passed
    since the last kept one; the first fix is always kept. Receiver fixes at 5-20 Hz have
    errors correlated over seconds (multipath, atmosphere, the receiver's own filter);
    treating each as an independent update shrinks the filter's covariance far below its
    error. Keeping one fix per correlation interval is the simplest remedy (the
    alternative, a Gauss-Markov error state, keeps every fix); see Groves (2013),
    *Principles of GNSS, Inertial, and Multisensor Integrated Navigation Systems*, 2nd ed.,
    sec. 3.4.3 (time-correlated measurement noise).
    """
    t = np.asarray(t_s, float)
    keep = np.zeros(len(t), bool)
    if not len(t):
        return keep
    step = 0.99 / float(max_rate_hz)
    last = -np.inf
    for i in range(len(t)):
        if t[i] - last >= step:
            keep[i] = True
            last = t[i]
    return keep


def events(ctx):
    """One row per GNSS fix kept (``FilterConfig.gnss_sigma_ned`` where the fix has no
    accuracy)."""
    sel = gnss_rows(ctx)
    if sel is None:
        return []
    tg, keep = sel
    g = ctx.stream("gnss")
    std = g.std_ned if g.std_ned is not None else np.tile(ctx.cfg.gnss_sigma_ned, (len(g), 1))
    d = rows(int(keep.sum()))
    d[:, 0:3] = g.lla[keep]
    d[:, 3:6] = std[keep]
    return [(tg[keep], d)]


def example_row() -> np.ndarray:
    """A representative event row (documentation and the registry-wide tests)."""
    d = rows(1)[0]
    d[:6] = [0.8 + 1e-6, 0.15 - 2e-6, 121.0, 1.5, 1.5, 3.0]
    return d
