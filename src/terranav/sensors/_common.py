"""Small compiled helpers shared by the measurement models, and the context the
sensors build their event rows from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import EVENT_DATA_COLS


@njit(cache=True)
def skew_into_s(v, M, r, c, scale):
    """M[r:r+3, c:c+3] += scale * [v x]."""
    M[r + 0, c + 1] += -scale * v[2]
    M[r + 0, c + 2] += scale * v[1]
    M[r + 1, c + 0] += scale * v[2]
    M[r + 1, c + 2] += -scale * v[0]
    M[r + 2, c + 0] += -scale * v[1]
    M[r + 2, c + 1] += scale * v[0]


def rows(n: int) -> np.ndarray:
    """``n`` zero event rows."""
    return np.zeros((n, EVENT_DATA_COLS))


@dataclass
class EventContext:
    """What a sensor builds its event rows from: the IMU record, the filter
    configuration, the run's aiding streams (``streams[name]``, None when absent) and the
    settings of the sensors configured in ``[sensors.<name>]`` (``settings[name]``).

    The odometer stream is decimated once here (``FilterConfig.odometer_max_rate``);
    standstill detection, which several sensors share (the odometer skips its standstill
    samples, ZUPT and ZARU are applied there), is computed once on first use.
    """

    imu: object
    cfg: object
    streams: dict = field(default_factory=dict)
    gnss_mask: np.ndarray | None = None
    #: validated ``[sensors.<name>]`` settings of the sensors that bring their own stream
    settings: dict = field(default_factory=dict)
    _standstill: tuple | None = None

    def __post_init__(self):
        odo = self.streams.get("odometer")
        if odo is not None and len(odo) and self.cfg.odometer_max_rate:
            from ..engine.events import decimate_odometer

            self.streams["odometer"] = decimate_odometer(odo, self.cfg.odometer_max_rate)

    def stream(self, name: str):
        """The stream of ``name``, or None when absent or empty."""
        s = self.streams.get(name)
        return s if s is not None and len(s) else None

    def standstill(self) -> tuple[np.ndarray | None, np.ndarray]:
        """``(still, t_still)``: with an odometer, a bool per (decimated) odometer sample
        that it lies in a standstill, and the standstill epochs in IMU time; without one,
        ``still`` is None and the epochs are those of the IMU-detected standstills at
        ``zupt_rate``. Empty when ``cfg.zupt`` is off."""
        if self._standstill is None:
            self._standstill = _standstill(self)
        return self._standstill


def _standstill(ctx: EventContext):
    from ..engine.events import imu_standstill_mask

    cfg, imu = ctx.cfg, ctx.imu
    imu_static = None
    if cfg.zupt and cfg.zupt_source in ("imu", "both"):
        imu_static = imu_standstill_mask(imu, cfg)
    odo = ctx.stream("odometer")
    if odo is not None:
        still = np.zeros(len(odo), bool)
        if cfg.zupt and cfg.zupt_source in ("odometer", "both"):
            still |= np.abs(odo.speed) < cfg.standstill_speed
        if imu_static is not None:
            k = np.clip(np.searchsorted(imu.t, odo.t - cfg.odometer_time_offset), 0, len(imu) - 1)
            still |= imu_static[k] & (np.abs(odo.speed) < cfg.standstill_speed_imu_max)
        return still, (odo.t - cfg.odometer_time_offset)[still]
    if imu_static is not None and imu_static.any():
        tz = np.arange(imu.t[0] + 1.0 / cfg.zupt_rate, imu.t[-1], 1.0 / cfg.zupt_rate)
        k = np.clip(np.searchsorted(imu.t, tz), 0, len(imu) - 1)
        return None, tz[imu_static[k]]
    return None, np.zeros(0)
