"""The event table: every aiding stream (GNSS position and velocity, odometer, vehicle
constraints, standstill updates) turned into one time-ordered list of measurement
events for the compiled filter loop (:mod:`terranav.filter_kernel`); the data
columns of each event type are documented there and in :mod:`terranav.measurements`.

Standstill (zero-velocity and zero-angular-rate updates, SEED-SPEC section 6) is
detected from the odometer (speed below ``FilterConfig.standstill_speed``) and/or from
the IMU itself (moving variance of the specific force and of the angular rate below
thresholds, :func:`terranav.calibration.detect_static_intervals`).
"""

from __future__ import annotations

import numpy as np

from .calibration import detect_static_intervals
from .exceptions import ConfigError
from .filter_config import FilterConfig
from .measurements import (ED_FORM, ED_MOUNT_PITCH, ED_MOUNT_YAW, ED_SIG_LAT, ED_SIG_VERT, ED_SIGMA,
                           ED_SPEED, EVENT_DATA_COLS, FORM_BODY, FORM_NAV, GNSS_POS, GNSS_VEL, NHC, ODO,
                           ZARU, ZUPT)
from .types import GnssData, ImuData, OdometerData

_FORMS = {"body": FORM_BODY, "navigation": FORM_NAV}


def nhc_form_code(cfg: FilterConfig) -> int:
    """Event-row code of ``cfg.nhc_form`` ("body" or "navigation")."""
    try:
        return _FORMS[cfg.nhc_form]
    except KeyError:
        raise ConfigError(f"nhc_form must be 'body' or 'navigation', got {cfg.nhc_form!r}") from None


def imu_standstill_mask(imu: ImuData, cfg: FilterConfig) -> np.ndarray:
    """Bool per IMU sample: inside a standstill detected from the IMU alone.

    A window of ``cfg.zupt_imu_window_s`` is static when the per-axis rms standard
    deviation of the specific force is below ``cfg.zupt_imu_accel_std`` and that of the
    angular rate below ``cfg.zupt_imu_gyro_std``; static runs shorter than
    ``cfg.zupt_imu_min_duration_s`` are ignored.
    """
    from .ins import increments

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


def _gyro_quiet(imu: ImuData, ts, max_rate: float, window_s: float = 1.0) -> np.ndarray:
    """Bool per time in ``ts``: the mean gyro magnitude over the centred ``window_s``
    is below ``max_rate`` [rad/s]."""
    from .ins import increments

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


def _rows(n):
    return np.zeros((n, EVENT_DATA_COLS))


def build_events(imu: ImuData, cfg: FilterConfig, gnss: GnssData | None = None,
                 odometer: OdometerData | None = None, gnss_mask=None, extra_events=None):
    """Assemble the time-ordered event table (times, type codes, data rows).

    ``gnss_mask`` (bool per fix) removes fixes (outages) -- the removed count is
    reported by the caller. With ``cfg.zupt``, odometer speeds below
    ``standstill_speed`` (``zupt_source`` "odometer" or "both") and IMU-detected
    standstills ("imu" or "both") become ZUPT and ZARU events. Without an odometer,
    ``cfg.use_nhc`` adds NHC pseudo-measurements at ``nhc_rate``. ``extra_events``
    blocks with fewer than :data:`EVENT_DATA_COLS` columns are zero-padded.

    Returns
    -------
    t : (E,) float, type : (E,) int64, data : (E, EVENT_DATA_COLS) float
    """
    if cfg.zupt_source not in ("odometer", "imu", "both"):
        raise ConfigError(f"zupt_source must be 'odometer', 'imu' or 'both', got {cfg.zupt_source!r}")
    form = nhc_form_code(cfg)
    mount = np.asarray(cfg.mounting_pitch_yaw, float).reshape(2)
    t_list, type_list, data_list = [], [], []
    if gnss is not None and len(gnss):
        keep = np.ones(len(gnss), bool) if gnss_mask is None else np.asarray(gnss_mask, bool)
        std = gnss.std_ned if gnss.std_ned is not None else np.tile(cfg.gnss_sigma_ned, (len(gnss), 1))
        tg = gnss.t - cfg.time_offset
        d = _rows(int(keep.sum()))
        d[:, 0:3] = gnss.lla[keep]
        d[:, 3:6] = std[keep]
        t_list.append(tg[keep])
        type_list.append(np.full(len(d), GNSS_POS))
        data_list.append(d)
        if cfg.use_gnss_velocity and gnss.vel_n is not None:
            vstd = gnss.vel_std if gnss.vel_std is not None else np.full((len(gnss), 3), cfg.gnss_vel_sigma)
            dvel = _rows(int(keep.sum()))
            dvel[:, 0:3] = gnss.vel_n[keep]
            dvel[:, 3:6] = vstd[keep]
            t_list.append(tg[keep])
            type_list.append(np.full(len(dvel), GNSS_VEL))
            data_list.append(dvel)

    def vehicle_rows(n, speed=None, sigma=None):
        d = _rows(n)
        if speed is not None:
            d[:, ED_SPEED] = speed
            d[:, ED_SIGMA] = sigma
        if cfg.use_nhc:
            d[:, ED_SIG_LAT] = cfg.nhc_sigma_lateral
            d[:, ED_SIG_VERT] = cfg.nhc_sigma_vertical
        d[:, ED_MOUNT_PITCH] = mount[0]
        d[:, ED_MOUNT_YAW] = mount[1]
        d[:, ED_FORM] = form
        return d

    def standstill(ts):
        z = _rows(len(ts))
        z[:, 0] = cfg.zupt_sigma
        t_list.append(ts)
        type_list.append(np.full(len(ts), ZUPT))
        data_list.append(z)
        # no zero-rate update while turning on the spot (a skid-steered robot stands
        # still with a yaw rate): the 1 s mean gyro magnitude must be small
        quiet = _gyro_quiet(imu, ts, cfg.zaru_max_rate)
        tz = ts[quiet]
        za = _rows(len(tz))
        za[:, 0] = cfg.zaru_sigma
        t_list.append(tz)
        type_list.append(np.full(len(tz), ZARU))
        data_list.append(za)

    imu_static = None
    if cfg.zupt and cfg.zupt_source in ("imu", "both"):
        imu_static = imu_standstill_mask(imu, cfg)
    if odometer is not None and len(odometer) and cfg.odometer_max_rate:
        odometer = decimate_odometer(odometer, cfg.odometer_max_rate)
    if odometer is not None and len(odometer):
        sig = odometer.std if odometer.std is not None else np.full(len(odometer), cfg.odometer_sigma)
        sig = np.maximum(sig, cfg.odometer_sigma_min)
        d = vehicle_rows(len(odometer), odometer.speed, sig)
        still = np.zeros(len(odometer), bool)
        if cfg.zupt and cfg.zupt_source in ("odometer", "both"):
            still |= np.abs(odometer.speed) < cfg.standstill_speed
        if imu_static is not None:
            k = np.clip(np.searchsorted(imu.t, odometer.t - cfg.odometer_time_offset), 0, len(imu) - 1)
            still |= imu_static[k] & (np.abs(odometer.speed) < cfg.standstill_speed_imu_max)
        t_odo = odometer.t - cfg.odometer_time_offset
        t_list.append(t_odo[~still])
        type_list.append(np.full(int((~still).sum()), ODO))
        data_list.append(d[~still])
        if still.any():
            standstill(t_odo[still])
    else:
        if cfg.use_nhc:
            tn = np.arange(imu.t[0] + 1.0 / cfg.nhc_rate, imu.t[-1], 1.0 / cfg.nhc_rate)
            t_list.append(tn)
            type_list.append(np.full(len(tn), NHC))
            data_list.append(vehicle_rows(len(tn)))
        if imu_static is not None and imu_static.any():
            tz = np.arange(imu.t[0] + 1.0 / cfg.zupt_rate, imu.t[-1], 1.0 / cfg.zupt_rate)
            k = np.clip(np.searchsorted(imu.t, tz), 0, len(imu) - 1)
            standstill(tz[imu_static[k]])
    if extra_events is not None:
        for te, ty, de in extra_events:
            de = np.atleast_2d(np.asarray(de, float))
            if de.shape[1] > EVENT_DATA_COLS:
                raise ConfigError(f"extra event rows have {de.shape[1]} columns, at most {EVENT_DATA_COLS}")
            full = _rows(len(de))
            full[:, :de.shape[1]] = de
            t_list.append(np.asarray(te, float))
            type_list.append(np.asarray(ty, np.int64) * np.ones(len(de), np.int64))
            data_list.append(full)
    if not t_list:
        return np.zeros(0), np.zeros(0, np.int64), _rows(0)
    t = np.concatenate(t_list)
    ty = np.concatenate(type_list).astype(np.int64)
    d = np.concatenate(data_list)
    order = np.lexsort((ty, t))  # stable: time, then type (position before velocity)
    return t[order], ty[order], np.ascontiguousarray(d[order])
