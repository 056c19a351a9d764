"""The event table: every aiding stream (GNSS position and velocity, odometer, vehicle
constraints, standstill updates) turned into one time-ordered list of measurement
events for the compiled filter loop (:mod:`terranav.filter_kernel`); the data
columns of each event type are documented there and in :mod:`terranav.measurements`.
"""

from __future__ import annotations

import numpy as np

from .filter_config import FilterConfig
from .measurements import GNSS_POS, GNSS_VEL, NHC, ODO, ZARU, ZUPT
from .types import GnssData, ImuData, OdometerData


def build_events(imu: ImuData, cfg: FilterConfig, gnss: GnssData | None = None,
                 odometer: OdometerData | None = None, gnss_mask=None, extra_events=None):
    """Assemble the time-ordered event table (times, type codes, data rows).

    ``gnss_mask`` (bool per fix) removes fixes (outages) -- the removed count is
    reported by the caller. Odometer speeds below ``standstill_speed`` become ZUPT
    (and ZARU) events when ``cfg.zupt``.
    """
    t_list, type_list, data_list = [], [], []
    if gnss is not None and len(gnss):
        keep = np.ones(len(gnss), bool) if gnss_mask is None else np.asarray(gnss_mask, bool)
        std = gnss.std_ned if gnss.std_ned is not None else np.tile(cfg.gnss_sigma_ned, (len(gnss), 1))
        tg = gnss.t - cfg.time_offset
        d = np.zeros((int(keep.sum()), 6))
        d[:, 0:3] = gnss.lla[keep]
        d[:, 3:6] = std[keep]
        t_list.append(tg[keep])
        type_list.append(np.full(len(d), GNSS_POS))
        data_list.append(d)
        if cfg.use_gnss_velocity and gnss.vel_n is not None:
            vstd = gnss.vel_std if gnss.vel_std is not None else np.full((len(gnss), 3), cfg.gnss_vel_sigma)
            dvel = np.zeros((int(keep.sum()), 6))
            dvel[:, 0:3] = gnss.vel_n[keep]
            dvel[:, 3:6] = vstd[keep]
            t_list.append(tg[keep])
            type_list.append(np.full(len(dvel), GNSS_VEL))
            data_list.append(dvel)
    if odometer is not None and len(odometer):
        sig = odometer.std if odometer.std is not None else np.full(len(odometer), cfg.odometer_sigma)
        d = np.zeros((len(odometer), 6))
        d[:, 0] = odometer.speed
        d[:, 1] = sig
        if cfg.use_nhc:
            d[:, 2] = cfg.nhc_sigma_lateral
            d[:, 3] = cfg.nhc_sigma_vertical
        moving = np.abs(odometer.speed) >= cfg.standstill_speed if cfg.zupt else np.ones(len(odometer), bool)
        t_list.append(odometer.t[moving])
        type_list.append(np.full(int(moving.sum()), ODO))
        data_list.append(d[moving])
        if cfg.zupt and (~moving).any():
            z = np.zeros((int((~moving).sum()), 6))
            z[:, 0] = cfg.zupt_sigma
            t_list.append(odometer.t[~moving])
            type_list.append(np.full(len(z), ZUPT))
            data_list.append(z)
            za = np.zeros_like(z)
            za[:, 0] = cfg.zaru_sigma
            t_list.append(odometer.t[~moving])
            type_list.append(np.full(len(za), ZARU))
            data_list.append(za)
    elif cfg.use_nhc:
        tn = np.arange(imu.t[0] + 1.0 / cfg.nhc_rate, imu.t[-1], 1.0 / cfg.nhc_rate)
        d = np.zeros((len(tn), 6))
        d[:, 2] = cfg.nhc_sigma_lateral
        d[:, 3] = cfg.nhc_sigma_vertical
        t_list.append(tn)
        type_list.append(np.full(len(tn), NHC))
        data_list.append(d)
    if extra_events is not None:
        for te, ty, de in extra_events:
            t_list.append(np.asarray(te, float))
            type_list.append(np.asarray(ty, np.int64))
            data_list.append(np.asarray(de, float))
    if not t_list:
        return np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 6))
    t = np.concatenate(t_list)
    ty = np.concatenate(type_list).astype(np.int64)
    d = np.concatenate(data_list)
    order = np.lexsort((ty, t))  # stable: time, then type (position before velocity)
    return t[order], ty[order], np.ascontiguousarray(d[order])
