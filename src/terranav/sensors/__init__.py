"""Aiding sensors, one module each.

A sensor module declares, in one place:

``NAME``, ``KIND``
    its name in :data:`terranav.sensors.registry.KINDS` and the event code that follows
    from its position there;
``OBSERVES``
    the error-state blocks (names of :class:`terranav.core.errors.StateLayout` blocks: ``P``,
    ``V``, ``PHI``, ``BG``, ``BA``, ``SG``, ``SA``, ``TD``, ``OS``, ``MA``) its Jacobian may
    touch -- ``tests/test_sensors.py`` checks every H against it;
``DIM``, ``DATA_COLUMNS``
    the largest measurement dimension (at most 3) and the meaning of its event row's
    columns (at most :data:`EVENT_DATA_COLS`);
``measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R) -> m``
    the compiled measurement model: residual ``y`` (INS minus aiding, so that
    ``y = H dx + v`` with the error state "INS minus true"), Jacobian ``H`` and noise
    ``R`` of one event row (all three zeroed by the caller), returning the number of rows
    used (0: nothing usable);
``events(ctx) -> [(t, rows), ...]``
    its event rows, built from the run's streams and configuration
    (:class:`terranav.sensors._common.EventContext`).

The compiled loop reaches the models through
:func:`terranav.sensors.dispatch.build_measurement_s`, the one dispatch over
:data:`terranav.sensors.dispatch.SENSORS`; the kernel's per-kind storage (:mod:`terranav.engine.kernel_layout`),
the event table (:func:`terranav.engine.events.build_events`), the update counts, the checkpoint
and the report all take the kinds from the registry.
"""

from __future__ import annotations

from .registry import CODE, KINDS, N_KINDS

#: names of the sensor kinds, indexed by event code
EVENT_NAMES = KINDS
#: columns of one event-table row (``events.build_events`` pads shorter rows with 0)
EVENT_DATA_COLS = 8

#: event codes of the built-in sensors (the position of each name in the registry)
GNSS_POS, GNSS_VEL, ODO, NHC, ZUPT, ZARU = (CODE[k] for k in ("gnss_pos", "gnss_vel", "odometer", "nhc", "zupt",
                                                            "zaru"))

__all__ = ["CODE", "KINDS", "N_KINDS", "EVENT_NAMES", "EVENT_DATA_COLS", "GNSS_POS", "GNSS_VEL", "ODO", "NHC",
           "ZUPT", "ZARU", "SENSORS", "by_name", "build_measurement_s"]


def __getattr__(name):
    # the sensor modules import the kernel layout, which imports the registry above: load
    # them (through the dispatch module) only when asked for
    if name in ("SENSORS", "by_name", "build_measurement_s"):
        from . import dispatch

        return getattr(dispatch, name)
    raise AttributeError(f"module 'terranav.sensors' has no attribute {name!r}")
