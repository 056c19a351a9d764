"""Zero angular-rate update at standstill (SEED-SPEC section 6): the compensated gyro
rate equals the Earth rate in the body frame.

Event row: ``sigma [rad/s]``. ``y = w_ib^b - C_bn^T w_ie^n``; it observes the gyro bias
(and scale factor) and, through the tiny Earth-rate term, the attitude. Not applied
while turning on the spot (a skid-steered robot stands still with a yaw rate): the 1 s
mean gyro magnitude must be below ``FilterConfig.zaru_max_rate``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core import earth
from ..core.errors import L_BG, L_PHI, L_SG
from ._common import rows, skew_into_s
from .registry import CODE

NAME = "zaru"
KIND = CODE[NAME]
OBSERVES = ("PHI", "BG", "SG")
DIM = 3
DATA_COLUMNS = ("sigma_radps",)


@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    A = lay[L_PHI]
    G = lay[L_BG]
    SG = lay[L_SG]
    lat = nav[0]
    sl = np.sin(lat)
    cla = np.cos(lat)
    wie_n = np.array([earth.OMEGA_IE * cla, 0.0, -earth.OMEGA_IE * sl])
    wie_b = C.T @ wie_n
    # d(-C_ins^T w_ie^n)/d phi = C^T [w_ie^n x] (tiny, kept for exactness)
    Sw = np.zeros((3, 3))
    skew_into_s(wie_n, Sw, 0, 0, 1.0)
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


def events(ctx):
    from ..engine.events import gyro_quiet

    _, ts = ctx.standstill()
    if len(ts) == 0:
        return []
    tz = ts[gyro_quiet(ctx.imu, ts, ctx.cfg.zaru_max_rate)]
    za = rows(len(tz))
    za[:, 0] = ctx.cfg.zaru_sigma
    return [(tz, za)]


def example_row() -> np.ndarray:
    """A representative event row (documentation and the registry-wide tests)."""
    d = rows(1)[0]
    d[0] = 1e-4
    return d
