"""Measurement models of the integration filter (SEED-SPEC sections 5, 6, 8).

The models now live one per sensor in :mod:`terranav.sensors` (each declaring the
error states it observes, its event row, its Jacobian and its event builder), and the
kernel's option slots in :mod:`terranav.engine.kernel_layout`. This module keeps the names it
used to define importable for one release.
"""

from __future__ import annotations

from .engine.kernel_layout import (FO_LEVER_GNSS, FO_LEVER_ODO, FO_THR, FOPTS_SIZE,  # noqa: F401
                            IO_CLOSED_LOOP, IO_COV_EVERY, IO_FORCE_FIRST, IO_SMOOTH, IOPTS_SIZE)
from .sensors import EVENT_DATA_COLS, EVENT_NAMES, GNSS_POS, GNSS_VEL, NHC, ODO, ZARU, ZUPT  # noqa: F401
from .sensors.dispatch import build_measurement_s  # noqa: F401
from .sensors.odometer import (ED_FORM, ED_MOUNT_PITCH, ED_MOUNT_YAW, ED_SIG_LAT, ED_SIG_VERT,  # noqa: F401
                               ED_SIGMA, ED_SPEED, FORM_BODY, FORM_NAV, NAV_FORM_FREE_SIGMA, mount_angles_s,
                               mount_dcm_partials_s, mount_dcm_s)

__all__ = ["FO_LEVER_GNSS", "FO_LEVER_ODO", "FO_THR", "FOPTS_SIZE", "IO_CLOSED_LOOP", "IO_COV_EVERY", "IO_FORCE_FIRST",
           "IO_SMOOTH", "IOPTS_SIZE", "EVENT_DATA_COLS", "EVENT_NAMES", "build_measurement_s", "ED_FORM",
           "ED_MOUNT_PITCH", "ED_MOUNT_YAW", "ED_SIG_LAT", "ED_SIG_VERT", "ED_SIGMA", "ED_SPEED", "FORM_BODY",
           "FORM_NAV", "NAV_FORM_FREE_SIGMA", "mount_angles_s", "mount_dcm_partials_s", "mount_dcm_s", "GNSS_POS",
           "GNSS_VEL", "ODO", "NHC", "ZUPT", "ZARU"]
