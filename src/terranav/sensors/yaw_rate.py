"""Vehicle yaw rate from the CAN bus: the car's steering-wheel angle through the
kinematic bicycle model, or the rear-wheel speed difference, as a rate measurement on the
gyro bias.

Measurement (one scalar per event): the vehicle's yaw rate about its own z axis (down,
vehicle frame forward-right-down, so a right turn is positive). The INS predicts it from
the compensated gyro rate::

    r_ins = e_z^T C_vb (w_ib^b - C_bn^T w_ie^n)

with the mounting ``C_vb`` of :func:`terranav.sensors.odometer.mount_dcm_s` (the mounting
pitch and yaw states when estimated, else the configured ones carried by the row). The
residual is ``y = r_ins - r_can`` and, with the error conventions of the odometer model
(``w_ins = w_true + db_g + ds_g w``, ``C_bn,ins = (I - [phi x]) C_bn,true``, mounting
"true minus estimate")::

    H_bg  = e_z^T C_vb                   H_sg = (e_z^T C_vb) * w_b   (element-wise)
    H_phi = e_z^T C_vb C_bn^T [w_ie^n x] (tiny)
    H_ma  = -d r_ins / d(pitch, yaw)

The transport rate (< 3e-6 rad/s at 20 m/s, a thousandth of the noise) and the position
derivative of the Earth rate are neglected.

The CAN yaw rate (:func:`can_yaw_rate`) is ``r = g (x - c v)`` with, for
``source = "steering"``, ``x = v delta`` (``delta`` the steering-wheel angle [rad], ``v``
the CAN speed) -- the bicycle model ``r = v tan(delta / N) / L`` linearised, ``g = 1/(N L)``
including the understeer at the speeds driven, ``c`` the steering-angle zero offset
[rad] -- and, for ``source = "wheels"``, ``x = v_rl - v_rr`` (rear axle, not steered),
``g = 1/track``, ``c`` the relative scale difference of the two rear wheels. The
geometry is calibrated from the run's own data (:func:`calibrate`, never from a
reference): the gain ``g`` and the time lag by a regression of ``x`` against the IMU's
vehicle-z rate with a free offset (the gyro bias only shifts the offset); the offset ``c``
cannot come from the IMU (it is confounded with the gyro bias: both give a constant rate
on a drive at near-constant speed), so it comes from the GNSS course over the fixes the
filter uses (outages excluded): ``course(t) = course_0 + integral of r dt`` per run of
fixes. The noise sigma is the RMS of the calibration residuals at the event epochs
against the IMU sample rate the filter compares with.

Event row: ``yaw rate [rad/s], sigma [rad/s], mounting pitch, yaw [rad]`` (the latter used
when the mounting is not a state). Samples slower than ``min_speed_mps`` carry no yaw-rate
information (a kinematic model of a creeping car) and give no row.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Literal

import numpy as np
from numba import njit

from ..core import earth
from ..core.validation import _nonneg, _pos, _sym
from ..core.errors import L_BG, L_MA, L_PHI, L_SG
from ._common import rows, skew_into_s
from .inputs import SensorSettings, SensorStream
from .odometer import mount_dcm_partials_s, mount_dcm_s
from .registry import CODE

NAME = "yaw_rate"
KIND = CODE[NAME]
OBSERVES = ("PHI", "BG", "SG", "MA")
DIM = 1
DATA_COLUMNS = ("yaw_rate_radps", "sigma_radps", "mount_pitch_rad", "mount_yaw_rad")
ED_RATE, ED_SIGMA, ED_MOUNT_PITCH, ED_MOUNT_YAW = range(4)
FORMATS = ("comma2k19", "csv")
SOURCES = ("steering", "wheels")

log = logging.getLogger(__name__)


class Settings(SensorSettings):
    """``[sensors.yaw_rate]``."""

    #: "steering" (steering-wheel angle, bicycle model) or "wheels" (rear-wheel speed
    #: difference)
    source: Literal["steering", "wheels"] = "steering"
    #: comma2k19: the steering file, beside ``path`` (can_speed.csv)
    steering_file: str = "can_steering.csv"
    #: events at most at this rate: block means of the ~83 Hz CAN samples [Hz]
    max_rate_hz: _pos(1000.0, "Hz") = 10.0
    #: no yaw-rate rows below this CAN speed [m/s]
    min_speed_mps: _nonneg(100.0, "m/s") = 3.0
    #: noise sigma [rad/s]; 0: the RMS of the calibration residuals (inflated, below)
    sigma_radps: _nonneg(1.0, "rad/s") = 0.0
    #: inflate the residual RMS by sqrt((1 + rho) / (1 - rho)), rho the lag-1
    #: autocorrelation of the residuals from one update to the next (correlated errors
    #: carry less information than white ones at the same rate)
    inflate_for_correlation: bool = True
    #: largest CAN-to-IMU lag searched by the calibration [s] (0: no lag)
    max_lag_s: _nonneg(1.0, "s") = 0.3
    #: gain g [rad/s per unit of x] instead of calibrating it (0: calibrate)
    gain: _sym(1e3) = 0.0
    #: offset c (steering zero [rad] or wheel scale difference) instead of the GNSS
    #: course calibration (used as well when there are no GNSS velocities)
    offset: _sym(1.0) | None = None
    #: wheelbase [m], only to report the effective steering ratio 1/(g L)
    wheelbase_m: _pos(20.0, "m") | None = None


# ---------------------------------------------------------------- compiled model
@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    if not data[ED_SIGMA] > 0.0:
        return 0
    A = lay[L_PHI]
    G = lay[L_BG]
    SG = lay[L_SG]
    MA = lay[L_MA]
    if MA >= 0:
        th, ps = est[MA], est[MA + 1]
    else:
        th, ps = data[ED_MOUNT_PITCH], data[ED_MOUNT_YAW]
    Cvb = np.empty((3, 3))
    dth = np.empty((3, 3))
    dps = np.empty((3, 3))
    mount_dcm_partials_s(th, ps, Cvb, dth, dps)
    lat = nav[0]
    wie_n = np.array([earth.OMEGA_IE * np.cos(lat), 0.0, -earth.OMEGA_IE * np.sin(lat)])
    w_nb = w_b - C.T @ wie_n
    r_ins = 0.0
    d_th = 0.0
    d_ps = 0.0
    for j in range(3):
        r_ins += Cvb[2, j] * w_nb[j]
        d_th += dth[2, j] * w_nb[j]
        d_ps += dps[2, j] * w_nb[j]
    y[0] = r_ins - data[ED_RATE]
    R[0, 0] = data[ED_SIGMA] * data[ED_SIGMA]
    Sw = np.zeros((3, 3))
    skew_into_s(wie_n, Sw, 0, 0, 1.0)
    CtS = C.T @ Sw
    for j in range(3):
        H[0, G + j] = Cvb[2, j]
        if SG >= 0:
            H[0, SG + j] = Cvb[2, j] * w_b[j]
        for k in range(3):
            H[0, A + j] += Cvb[2, k] * CtS[k, j]
    if MA >= 0:
        H[0, MA] = -d_th
        H[0, MA + 1] = -d_ps
    return 1


# ---------------------------------------------------------------- reading
_COMMA_SPEED = ("t_boot_s", "speed_mps", "wheel_rl_mps", "wheel_rr_mps")
_CSV = ("t_s", "speed_mps")


def _table(path: Path, need, what):
    from ..core.exceptions import InputError

    if not path.exists():
        raise InputError(f"{what}: no such file", source=str(path))
    try:
        a = np.genfromtxt(path, delimiter=",", names=True, dtype=float, encoding="utf-8")
    except ValueError as exc:
        raise InputError(f"{what}: not a CSV table with a header ({exc})", source=str(path)) from None
    names = a.dtype.names or ()
    for n in need:
        if n not in names:
            raise InputError(f"{what}: column {n!r} missing (has: {', '.join(names)})", source=str(path), field=n)
    a = np.atleast_1d(a)
    for n in names:
        bad = ~np.isfinite(a[n])
        if bad.any():
            raise InputError(f"{what}: non-finite value", source=str(path), line=int(np.argmax(bad)) + 2, field=n)
    t = a[need[0]]
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 3 if len(t) >= 2 else 2
        raise InputError(f"{what}: time must increase (at least 2 rows)", source=str(path), line=k, field=need[0])
    return a


def read(settings, path):
    """The CAN stream: ``(SensorStream, ReadReport)`` with ``speed_mps`` and, as the
    source needs, ``steering_angle_rad`` or ``wheel_rl_mps``/``wheel_rr_mps``.

    ``comma2k19``: ``path`` is can_speed.csv (t_boot_s, speed_mps, wheel_*_mps) and the
    steering comes from ``settings.steering_file`` in the same folder, interpolated to the
    speed stamps (the two CAN messages arrive within a few ms of each other).
    ``csv``: one table with ``t_s, speed_mps`` and ``steering_angle_deg`` or
    ``wheel_rl_mps, wheel_rr_mps``.
    """
    from ..io._common import ReadReport

    path = Path(path)
    rep = ReadReport(str(path))
    src = settings.source
    if settings.format == "comma2k19":
        a = _table(path, _COMMA_SPEED, "yaw_rate (comma2k19 can_speed)")
        t = a["t_boot_s"]
        vals = {"speed_mps": a["speed_mps"], "wheel_rl_mps": a["wheel_rl_mps"], "wheel_rr_mps": a["wheel_rr_mps"]}
        if src == "steering":
            sp = Path(settings.steering_file)
            sp = sp if sp.is_absolute() else path.parent / sp
            b = _table(sp, ("t_boot_s", "steering_angle_deg"), "yaw_rate (comma2k19 can_steering)")
            keep = (t >= b["t_boot_s"][0]) & (t <= b["t_boot_s"][-1])
            t = t[keep]
            vals = {k: v[keep] for k, v in vals.items()}
            vals["steering_angle_rad"] = np.radians(np.interp(t, b["t_boot_s"], b["steering_angle_deg"]))
            rep.note(f"steering from {sp.name}, interpolated to the speed stamps")
        tb = "comma2k19 device boot time t_boot_s [s]"
    else:
        need = _CSV + (("steering_angle_deg",) if src == "steering" else ("wheel_rl_mps", "wheel_rr_mps"))
        a = _table(path, need, "yaw_rate (csv)")
        t = a["t_s"]
        vals = {"speed_mps": a["speed_mps"]}
        if src == "steering":
            vals["steering_angle_rad"] = np.radians(a["steering_angle_deg"])
        else:
            vals["wheel_rl_mps"] = a["wheel_rl_mps"]
            vals["wheel_rr_mps"] = a["wheel_rr_mps"]
        tb = "t_s of the file"
    rep.n_read = len(a)
    rep.n_returned = len(t)
    rep.note(f"yaw rate from the {src}; time base: {tb}")
    return SensorStream(np.asarray(t, float), vals, str(path), tb), rep


# ---------------------------------------------------------------- calibration
def block_means(t, values: dict, max_rate_hz: float):
    """Consecutive blocks of ``ceil(rate / max_rate_hz)`` samples (as the odometer's
    ``max_rate``): ``(t_block, {name: block mean})``; blocks never span a gap longer than
    three median intervals."""
    t = np.asarray(t, float)
    if len(t) < 2:
        return t, dict(values)
    dt = float(np.median(np.diff(t)))
    k = max(1, int(np.ceil(1.0 / (max_rate_hz * dt) - 1e-9)))
    gap = np.concatenate([[False], np.diff(t) > 3.0 * dt])
    seg = np.cumsum(gap)
    pos = np.arange(len(t)) - np.searchsorted(seg, seg)
    blk = np.cumsum(np.concatenate([[0], (np.diff(seg) != 0) | (np.diff(pos // k) != 0)]))
    cnt = np.bincount(blk).astype(float)
    return np.bincount(blk, t) / cnt, {n: np.bincount(blk, v) / cnt for n, v in values.items()}


def regressor(source: str, v: dict) -> np.ndarray:
    """``x`` of ``r = g (x - c v)``: ``v delta`` (steering) or ``v_rl - v_rr`` (wheels)."""
    if source == "steering":
        return v["speed_mps"] * v["steering_angle_rad"]
    return v["wheel_rl_mps"] - v["wheel_rr_mps"]


def can_yaw_rate(x, speed, gain, offset):
    """``r = g (x - c v)`` [rad/s], vehicle z (down)."""
    return gain * (np.asarray(x) - offset * np.asarray(speed))


def imu_vehicle_z_rate(imu, mount_pitch_yaw=(0.0, 0.0)):
    """Per IMU sample: the rate over its interval (as the filter's ``w_b`` at an event)
    about the vehicle z axis of the given mounting [rad/s]."""
    from ..core.ins import increments

    dth, _ = increments(imu)
    dt = np.diff(imu.t, prepend=imu.t[0] - imu.dt_median)
    dt = np.where(dt > 0, dt, imu.dt_median)
    Cvb = np.empty((3, 3))
    mount_dcm_s(float(mount_pitch_yaw[0]), float(mount_pitch_yaw[1]), Cvb)
    return (dth / dt[:, None]) @ Cvb[2]


def _rate_at(t_imu, r_imu, t):
    """The IMU sample rate whose interval (t[k-1], t[k]] holds ``t``."""
    k = np.clip(np.searchsorted(t_imu, t, side="left"), 0, len(t_imu) - 1)
    return r_imu[k]


def _course_windows(gnss, mask, min_speed, t_lo, t_hi, max_gap_s=1.0, min_len_s=2.0):
    """Runs of used GNSS fixes with a meaningful course: (t, course [rad], window id)."""
    if gnss is None or gnss.vel_n is None or len(gnss) < 3:
        return None
    ok = np.ones(len(gnss), bool) if mask is None else np.asarray(mask, bool).copy()
    vn, ve = gnss.vel_n[:, 0], gnss.vel_n[:, 1]
    ok &= np.isfinite(vn) & np.isfinite(ve) & (np.hypot(vn, ve) > max(min_speed, 2.0))
    ok &= (gnss.t >= t_lo) & (gnss.t <= t_hi)
    t = gnss.t[ok]
    if len(t) < 3:
        return None
    psi = np.unwrap(np.arctan2(ve[ok], vn[ok]))
    # a mask gap (an outage) splits a window even when no fix is missing around it
    idx = np.flatnonzero(ok)
    wid = np.cumsum(np.concatenate([[0], (np.diff(t) > max_gap_s) | (np.diff(idx) > 1)]))
    keep = np.zeros(len(t), bool)
    for w in np.unique(wid):
        m = wid == w
        if t[m][-1] - t[m][0] >= min_len_s:
            keep |= m
    if keep.sum() < 3:
        return None
    return t[keep], psi[keep], np.unique(wid[keep], return_inverse=True)[1]


def calibrate(stream: SensorStream, imu, settings, gnss=None, gnss_mask=None, mount_pitch_yaw=(0.0, 0.0)) -> dict:
    """Calibrate ``r = g (x - c v)`` from the run's own data (never a reference).

    1. Block means at ``max_rate_hz``; only blocks at ``>= min_speed_mps``.
    2. Gain ``g`` and lag: least squares of the IMU vehicle-z rate (block mean) on
       ``[x, 1]`` for lags in ``[-max_lag_s, max_lag_s]`` (10 ms steps); the lag with the
       smallest residual. The offset of that fit is the gyro bias plus ``-g c v``: not
       used.
    3. Offset ``c`` from the GNSS course: ``course_i - g X(t_i) = course_0,w - g c V(t_i)``
       (``X``, ``V`` the integrals of ``x`` and ``v``), least squares over the used fixes
       with one ``course_0`` per run of fixes; else ``settings.offset`` (or 0).
    4. Sigma: RMS (about the mean) of ``r_imu - r_can`` at the event epochs, with
       ``r_imu`` the IMU sample rate the filter compares with, times
       ``sqrt((1 + rho) / (1 - rho))`` for the lag-1 autocorrelation ``rho`` of those
       residuals (``inflate_for_correlation``).

    Returns a dict with ``t`` (event epochs, lag applied), ``rate``, ``speed``, ``gain``,
    ``offset``, ``offset_std``, ``offset_source``, ``lag_s``, ``sigma``, ``residual_std_block``,
    ``residual_lag1_autocorr``, ``n``, ``imu_fit_offset`` and, for steering with
    ``wheelbase_m``, ``steering_ratio``.
    """
    src = settings.source
    tb, vb = block_means(stream.t, stream.values, settings.max_rate_hz)
    fast = vb["speed_mps"] >= settings.min_speed_mps
    tb = tb[fast]
    vb = {k: v[fast] for k, v in vb.items()}
    x = regressor(src, vb)
    v = vb["speed_mps"]
    out = {"source": src, "n": int(len(tb))}
    if len(tb) < 10:
        raise ValueError(f"[sensors.yaw_rate]: only {len(tb)} CAN blocks at >= {settings.min_speed_mps} m/s: "
                         "too few to calibrate")
    r_imu = imu_vehicle_z_rate(imu, mount_pitch_yaw)
    # IMU block means over the same blocks (cumulative-integral differences)
    cum = np.concatenate([[0.0], np.cumsum(r_imu[1:] * np.diff(imu.t))])
    half = 0.5 / settings.max_rate_hz

    def imu_block(tt):
        a = np.interp(tt - half, imu.t, cum)
        b = np.interp(tt + half, imu.t, cum)
        return (b - a) / (2 * half)

    inside = (tb - half - settings.max_lag_s >= imu.t[0]) & (tb + half + settings.max_lag_s <= imu.t[-1])
    if inside.sum() < 10:
        raise ValueError("[sensors.yaw_rate]: the CAN stream does not overlap the IMU record")
    lags = np.arange(-settings.max_lag_s, settings.max_lag_s + 1e-9, 0.01) if settings.max_lag_s > 0 else [0.0]
    best = None
    A = np.c_[x[inside], np.ones(inside.sum())]
    for lag in lags:
        rb = imu_block(tb[inside] + lag)
        coef, *_ = np.linalg.lstsq(A, rb, rcond=None)
        res = rb - A @ coef
        if best is None or res.std() < best[0]:
            best = (float(res.std()), float(lag), coef, res)
    res_std, lag, coef, res = best
    gain = float(settings.gain) if settings.gain else float(coef[0])
    out.update(lag_s=lag, gain=gain, gain_fit=float(coef[0]), imu_fit_offset=float(coef[1]),
               residual_std_block=res_std,
               residual_lag1_autocorr=float(np.corrcoef(res[:-1], res[1:])[0, 1]) if len(res) > 2 else 0.0)
    t_ev = tb + lag
    # offset from the GNSS course
    offset, offset_std, how = (settings.offset or 0.0), None, "configured" if settings.offset is not None else "none (0)"
    win = None if settings.offset is not None else _course_windows(gnss, gnss_mask, settings.min_speed_mps,
                                                                     t_ev[0], t_ev[-1])
    if win is not None:
        tg, psi, wid = win
        dtv = np.diff(t_ev)
        X = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * dtv)])
        V = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dtv)])
        nw = int(wid.max()) + 1
        M = np.zeros((len(tg), nw + 1))
        M[np.arange(len(tg)), wid] = 1.0
        M[:, nw] = -gain * np.interp(tg, t_ev, V)
        rhs = psi - gain * np.interp(tg, t_ev, X)
        if np.linalg.matrix_rank(M) == nw + 1:
            sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
            e = rhs - M @ sol
            cov = np.linalg.inv(M.T @ M) * (e @ e) / max(len(e) - nw - 1, 1)
            offset, offset_std = float(sol[nw]), float(np.sqrt(cov[nw, nw]))
            how = f"GNSS course ({len(tg)} fixes in {nw} runs; course residual {np.degrees(e.std()):.2f} deg)"
    rate = can_yaw_rate(x, v, gain, offset)
    # sigma: what the filter sees -- CAN block rate against the IMU sample rate at the epoch
    ok = (t_ev >= imu.t[0]) & (t_ev <= imu.t[-1])
    d = _rate_at(imu.t, r_imu, t_ev[ok]) - rate[ok]
    # the residuals are correlated from one update to the next (model error of the bicycle
    # model, CAN quantisation): n updates then carry the information of only
    # n (1 - rho) / (1 + rho) independent ones, so the white-noise sigma is inflated by
    # sqrt((1 + rho) / (1 - rho)) (AR(1) effective sample size; rho clipped to [0, 0.9])
    rho = float(np.corrcoef(d[:-1], d[1:])[0, 1]) if len(d) > 2 else 0.0
    rho = min(max(rho if np.isfinite(rho) else 0.0, 0.0), 0.9)
    inflation = float(np.sqrt((1.0 + rho) / (1.0 - rho))) if settings.inflate_for_correlation else 1.0
    sigma = float(settings.sigma_radps) if settings.sigma_radps else float(d.std()) * inflation
    out.update(t=t_ev, rate=rate, speed=v, offset=offset, offset_std=offset_std, offset_source=how,
               sigma=sigma, residual_std_sample=float(d.std()), residual_sample_lag1_autocorr=rho,
               sigma_inflation=inflation, imu_minus_can_mean=float(d.mean()))
    if src == "steering" and getattr(settings, "wheelbase_m", None):
        out["steering_ratio"] = float(1.0 / (abs(gain) * settings.wheelbase_m))
    if src == "wheels" and gain:
        out["track_m"] = float(1.0 / gain)
    return out


def summary(cal: dict) -> str:
    """One line describing a calibration."""
    s = (f"yaw_rate ({cal['source']}): gain {cal['gain']:.5g}, lag {cal['lag_s']:+.2f} s, offset "
         f"{cal['offset']:.4g}" + (f" +- {cal['offset_std']:.2g}" if cal.get("offset_std") else "")
         + f" from {cal['offset_source']}, sigma {cal['sigma']:.4f} rad/s (residual RMS x "
         f"{cal.get('sigma_inflation', 1.0):.2f} for their lag-1 autocorrelation "
         f"{cal.get('residual_sample_lag1_autocorr', 0.0):.2f}), {cal['n']} blocks")
    if "steering_ratio" in cal:
        s += f", effective steering ratio {cal['steering_ratio']:.1f}"
    if "track_m" in cal:
        s += f", track {cal['track_m']:.2f} m"
    return s


#: the calibration of the last run that built yaw-rate events (for reports and tests)
last_calibration: dict | None = None


def events(ctx):
    """One row per CAN block at ``>= min_speed_mps``, at the block's epoch plus the
    calibrated lag, with the calibrated rate and sigma and the configured mounting."""
    global last_calibration
    st = ctx.settings.get(NAME)
    stream = ctx.stream(NAME)
    if st is None or stream is None:
        return []
    cfg = ctx.cfg
    mount = np.asarray(cfg.mounting_pitch_yaw, float).reshape(2)
    cal = calibrate(stream, ctx.imu, st, ctx.stream("gnss"), ctx.gnss_mask, mount)
    last_calibration = cal
    log.info(summary(cal))
    d = rows(len(cal["t"]))
    d[:, ED_RATE] = cal["rate"]
    d[:, ED_SIGMA] = cal["sigma"]
    d[:, ED_MOUNT_PITCH] = mount[0]
    d[:, ED_MOUNT_YAW] = mount[1]
    return [(cal["t"], d)]


def example_row() -> np.ndarray:
    """A representative event row (documentation and the registry-wide tests): a gentle
    right-hand curve, 0.28 rad/s, sigma 3 mrad/s, the phone pitched 3.4 deg."""
    d = rows(1)[0]
    d[:4] = [0.28, 0.003, 0.06, -0.02]
    return d
