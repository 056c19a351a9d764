"""Zero-velocity update at standstill (SEED-SPEC section 6): the INS velocity is zero.

Event row: ``sigma [m/s]``. ``y = v_n``, ``H = [0 I 0 ...]``. Standstill comes from the
odometer (speed below ``standstill_speed``) and/or from the IMU's own stillness
(:meth:`terranav.sensors._common.EventContext.standstill`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core.errors import L_V
from ._common import rows
from .registry import CODE

NAME = "zupt"
KIND = CODE[NAME]
OBSERVES = ("V",)
DIM = 3
DATA_COLUMNS = ("sigma_mps",)


@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    V = lay[L_V]
    for i in range(3):
        y[i] = nav[3 + i]
        H[i, V + i] = 1.0
        R[i, i] = data[0] * data[0]
    return 3


def events(ctx):
    _, ts = ctx.standstill()
    if len(ts) == 0:
        return []
    z = rows(len(ts))
    z[:, 0] = ctx.cfg.zupt_sigma
    return [(ts, z)]


def example_row() -> np.ndarray:
    """A representative event row (documentation and the registry-wide tests)."""
    d = rows(1)[0]
    d[0] = 0.01
    return d
