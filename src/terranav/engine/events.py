"""The event table: every aiding stream (GNSS position and velocity, odometer, vehicle
constraints, standstill updates, and any other registered sensor) turned into one
time-ordered list of measurement events for the compiled filter loop
(:mod:`terranav.engine.filter_kernel`). Each sensor module of :mod:`terranav.sensors` builds
its own rows and documents their columns.

Standstill (zero-velocity and zero-angular-rate updates, SEED-SPEC section 6) is
detected from the odometer (speed below ``FilterConfig.standstill_speed``) and/or from
the IMU itself (moving variance of the specific force and of the angular rate below
thresholds, :func:`terranav.estimation.calibration.detect_static_intervals`).
"""

from __future__ import annotations

import numpy as np

from ..core.standstill import detect_static_intervals
from ..core.exceptions import ConfigError
from ..core.filter_config import FilterConfig
from ..sensors import EVENT_DATA_COLS
from ..sensors._common import rows
from ..sensors.odometer import nhc_form_code  # noqa: F401  (re-exported)
from ..core.types import GnssData, ImuData, OdometerData


def imu_standstill_mask(imu: ImuData, cfg: FilterConfig) -> np.ndarray:
    """Bool per IMU sample: inside a standstill detected from the IMU alone.

    A window of ``cfg.zupt_imu_window_s`` is static when the per-axis rms standard
    deviation of the specific force is below ``cfg.zupt_imu_accel_std`` and that of the
    angular rate below ``cfg.zupt_imu_gyro_std``; static runs shorter than
    ``cfg.zupt_imu_min_duration_s`` are ignored.
    """
    from ..core.ins import increments

    dth, dv = increments(imu)
    dt = np.diff(imu.t, prepend=imu.t[0] - imu.dt_median)
    dt = np.where(dt > 0, dt, imu.dt_median)
    w = dth / dt[:, None]
    f = dv / dt[:, None]
    mask = np.zeros(len(imu), bool)
    if len(imu) < 3:
        return mask
    iv = detect_static_intervals(imu.t, f, w, window_s=cfg.zupt_imu_window_s,
                                 min_duration_s=cfg.zupt_imu_min_duration_s,
                                 accel_var_threshold=3.0 * cfg.zupt_imu_accel_std**2,
                                 gyro_var_threshold=3.0 * cfg.zupt_imu_gyro_std**2)
    for i0, i1 in iv:
        mask[i0:i1] = True
    return mask


def decimate_odometer(odometer: OdometerData, max_rate_hz: float) -> OdometerData:
    """Average an odometer stream into consecutive blocks of ``ceil(rate / max_rate_hz)``
    samples (speed and time stamp both averaged, so each block mean is stamped at its own
    mean epoch).

    Wheel-speed errors are correlated over tens of milliseconds (quantization, CAN
    filtering, tyre deformation), so treating every sample of an 80 Hz stream as an
    independent measurement makes the filter overconfident; block averages at about
    10 Hz are closer to independent. A block's ``std`` is the mean of its samples' std
    (no sqrt(k) reduction, for the same reason). Blocks never span a gap longer than
    three median intervals.
    """
    if not max_rate_hz > 0:
        raise ConfigError(f"odometer_max_rate must be > 0, got {max_rate_hz!r}")
    t = np.asarray(odometer.t, float)
    if len(t) < 2:
        return odometer
    dt = float(np.median(np.diff(t)))
    k = int(np.ceil(1.0 / (max_rate_hz * dt) - 1e-9))
    if k <= 1:
        return odometer
    # block ids: restart at gaps
    gap = np.concatenate([[False], np.diff(t) > 3.0 * dt])
    seg = np.cumsum(gap)
    pos = np.arange(len(t)) - np.searchsorted(seg, seg)  # index inside the segment
    blk = np.cumsum(np.concatenate([[0], (np.diff(seg) != 0) | (np.diff(pos // k) != 0)]))
    cnt = np.bincount(blk).astype(float)
    tb = np.bincount(blk, t) / cnt
    vb = np.bincount(blk, odometer.speed) / cnt
    sb = None if odometer.std is None else np.bincount(blk, odometer.std) / cnt
    return OdometerData(tb, vb, sb, source=odometer.source + f" (block means of {k})",
                        time_base=odometer.time_base, simulated=odometer.simulated)


def gyro_quiet(imu: ImuData, ts, max_rate: float, window_s: float = 1.0) -> np.ndarray:
    """Bool per time in ``ts``: the mean gyro magnitude over the centred ``window_s``
    is below ``max_rate`` [rad/s]."""
    from ..core.ins import increments

    if len(ts) == 0:
        return np.zeros(0, bool)
    dth, _ = increments(imu)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(dth[1:], axis=1))])
    a = np.interp(np.asarray(ts) - 0.5 * window_s, imu.t, cum)
    b = np.interp(np.asarray(ts) + 0.5 * window_s, imu.t, cum)
    ta = np.clip(np.asarray(ts) - 0.5 * window_s, imu.t[0], imu.t[-1])
    tb = np.clip(np.asarray(ts) + 0.5 * window_s, imu.t[0], imu.t[-1])
    span = np.maximum(tb - ta, 1e-9)
    return (b - a) / span < max_rate


def build_events(imu: ImuData, cfg: FilterConfig, gnss: GnssData | None = None,
                 odometer: OdometerData | None = None, gnss_mask=None, extra_events=None, aiding=None):
    """Assemble the time-ordered event table (times, type codes, data rows) from every
    registered sensor (:mod:`terranav.sensors`): each builds its own rows from the run's
    streams, in registry order.

    ``gnss_mask`` (bool per fix) removes fixes (outages) -- the removed count is
    reported by the caller. With ``cfg.zupt``, odometer speeds below
    ``standstill_speed`` (``zupt_source`` "odometer" or "both") and IMU-detected
    standstills ("imu" or "both") become ZUPT and ZARU events. Without an odometer,
    ``cfg.use_nhc`` adds NHC pseudo-measurements at ``nhc_rate``. ``aiding`` maps the
    name of any other sensor that reads a stream of its own (for example
    ``"magnetometer"``) to its :class:`terranav.sensors.inputs.SensorInput`.
    ``extra_events`` blocks with fewer than :data:`EVENT_DATA_COLS` columns are
    zero-padded.

    Returns
    -------
    t : (E,) float, type : (E,) int64, data : (E, EVENT_DATA_COLS) float
    """
    from ..sensors import N_KINDS
    from ..sensors._common import EventContext
    from ..sensors.dispatch import SENSORS

    if cfg.zupt_source not in ("odometer", "imu", "both"):
        raise ConfigError(f"zupt_source must be 'odometer', 'imu' or 'both', got {cfg.zupt_source!r}")
    nhc_form_code(cfg)
    streams, settings = {}, {}
    for name, a in (aiding or {}).items():
        # a SensorInput (stream + its [sensors.<name>] settings) or a bare stream
        streams[name] = getattr(a, "stream", a)
        if hasattr(a, "settings"):
            settings[name] = a.settings
    streams.update(gnss=gnss, odometer=odometer)
    ctx = EventContext(imu, cfg, streams, gnss_mask, settings)
    t_list, type_list, data_list = [], [], []
    for sensor in SENSORS:
        for te, de in sensor.events(ctx):
            t_list.append(np.asarray(te, float))
            type_list.append(np.full(len(te), sensor.KIND, np.int64))
            data_list.append(de)
    if extra_events is not None:
        for te, ty, de in extra_events:
            de = np.atleast_2d(np.asarray(de, float))
            if de.shape[1] > EVENT_DATA_COLS:
                raise ConfigError(f"extra event rows have {de.shape[1]} columns, at most {EVENT_DATA_COLS}")
            ty = np.asarray(ty, np.int64) * np.ones(len(de), np.int64)
            if len(ty) and (ty.min() < 0 or ty.max() >= N_KINDS):
                raise ConfigError(f"extra event kind {int(ty.max() if ty.max() >= N_KINDS else ty.min())} is "
                                  f"not a registered sensor (0..{N_KINDS - 1})")
            full = rows(len(de))
            full[:, :de.shape[1]] = de
            t_list.append(np.asarray(te, float))
            type_list.append(ty)
            data_list.append(full)
    if not t_list:
        return np.zeros(0), np.zeros(0, np.int64), rows(0)
    t = np.concatenate(t_list)
    ty = np.concatenate(type_list).astype(np.int64)
    d = np.concatenate(data_list)
    order = np.lexsort((ty, t))  # stable: time, then type (position before velocity)
    return t[order], ty[order], np.ascontiguousarray(d[order])
