"""Non-holonomic constraints without an odometer (SEED-SPEC section 6): a land vehicle
does not slide sideways or leave the road surface, so the lateral and vertical
velocities of its reference point are zero (with the configured sigmas).

Event row: that of :mod:`terranav.sensors.odometer` without the speed. The rows are
pseudo-measurements at ``FilterConfig.nhc_rate`` over the IMU record, only when there
is no odometer (the odometer's rows then carry the constraints).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .odometer import DATA_COLUMNS as _ODO_COLUMNS
from .odometer import example_row as _odometer_example
from .odometer import vehicle_rows, vehicle_velocity_s
from .registry import CODE

NAME = "nhc"
KIND = CODE[NAME]
OBSERVES = ("V", "PHI", "BG", "SG", "MA")
DIM = 2
DATA_COLUMNS = _ODO_COLUMNS


@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    return vehicle_velocity_s(np.bool_(False), data, nav, est, lay, C, w_b, fopts, y, H, R)


def events(ctx):
    cfg, imu = ctx.cfg, ctx.imu
    if ctx.stream("odometer") is not None or not cfg.use_nhc:
        return []
    tn = np.arange(imu.t[0] + 1.0 / cfg.nhc_rate, imu.t[-1], 1.0 / cfg.nhc_rate)
    return [(tn, vehicle_rows(cfg, len(tn)))]


def example_row() -> np.ndarray:
    """A representative event row (documentation and the registry-wide tests)."""
    d = _odometer_example()
    d[0] = d[1] = 0.0
    return d
