"""The one dispatch from a sensor kind to its module (:mod:`terranav.sensors`).

Adding a sensor: import its module here, append it to :data:`SENSORS` and add its line
to :func:`build_measurement_s` (the order of :data:`SENSORS` is checked against the
registry at import).
"""

from __future__ import annotations

from numba import njit

from . import gnss_pos, gnss_vel, magnetometer, nhc, odometer, yaw_rate, zaru, zupt
from .registry import CODE, KINDS

#: the sensor modules, in registry (event-code) order
SENSORS = (gnss_pos, gnss_vel, odometer, nhc, zupt, zaru, yaw_rate, magnetometer)

if tuple(s.NAME for s in SENSORS) != KINDS or any(s.KIND != i for i, s in enumerate(SENSORS)):
    raise ImportError("terranav.sensors.dispatch.SENSORS does not list the modules of registry.KINDS in "
                      "their order")


def by_name(name: str):
    """The sensor module of ``name``."""
    return SENSORS[CODE[name]]


@njit(cache=True, inline="always")
def build_measurement_s(etype, data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    """Fill residual ``y`` (INS minus aiding), ``H`` and ``R`` for one event of kind
    ``etype``; returns the measurement dimension m (0 when the event carries nothing
    usable or its kind is unknown)."""
    for i in range(H.shape[0]):
        y[i] = 0.0
        for j in range(H.shape[1]):
            H[i, j] = 0.0
        for j in range(H.shape[0]):
            R[i, j] = 0.0
    # one line per sensor of the registry
    if etype == gnss_pos.KIND:
        return gnss_pos.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    if etype == gnss_vel.KIND:
        return gnss_vel.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    if etype == odometer.KIND:
        return odometer.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    if etype == nhc.KIND:
        return nhc.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    if etype == zupt.KIND:
        return zupt.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    if etype == zaru.KIND:
        return zaru.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    if etype == yaw_rate.KIND:
        return yaw_rate.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    if etype == magnetometer.KIND:
        return magnetometer.measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R)
    return 0
