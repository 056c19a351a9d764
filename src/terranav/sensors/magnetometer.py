"""Magnetometer heading (``[sensors.magnetometer]``).

Event row: ``m_f, m_r, m_d`` [uT] (the body-frame field after the hard- and soft-iron
correction), ``offset`` [rad] (declination plus any residual heading offset of the mounting
and of the car's field), ``sigma`` [rad], ``centre, half-width`` [rad] (the headings the
offset is valid for), ``max_residual`` [rad] (larger residuals are dropped).

Measurement. With the INS attitude ``C_bn`` the field maps to ``m_n = C_bn m_b``; the
residual is INS minus measurement, ``y = wrap(atan2(m_n[E], m_n[N]) - offset)``: the
azimuth of the field seen through the INS attitude minus the azimuth the field has.
With the phi-angle error ``C_bn_ins = (I - [phi x]) C_bn_true`` one has
``d m_n / d phi = [m_n x]`` and, with ``h^2 = m_N^2 + m_E^2``,

    H_phi = [m_N m_D / h^2,  m_E m_D / h^2,  -1]

(the dip couples roll and pitch errors into the heading). A yaw error of the INS of
``+d`` (``phi_D = -d``) gives ``y = +d``.

Calibration (:func:`calibrate`, run by :func:`events` unless the settings fix it) uses the
data only: the GNSS course over ground of the fixes the filter may use
(``EventContext.gnss_mask``), levelling from the accelerometers (kinematic acceleration
from the GNSS velocity removed), samples of straight driving above a minimum speed. It
fits ``m_b = W C_nb m_n + b`` (:func:`fit_iron`: hard iron ``b``, soft iron ``W``, the
Earth's field ``m_n`` or a world-model value of it) by least squares with Gaussian priors
around the stream's own calibration, so that what the attitude changes of the drive do
not reveal stays there (and is reported as not observed); the offset is the mean azimuth
of the corrected field minus the GNSS course; the sigma is the scatter of the heading
residuals averaged over their correlation time, which is also the update interval.
Residuals beyond ``max_residual`` and headings outside the calibration's (plus
``valid_halfwidth_deg``) give no update; the filter's chi-square gate does the rest.
What it estimated is logged and kept in :data:`LAST_CALIBRATION`. See
docs/sensors/magnetometer.md.
"""

from __future__ import annotations

import logging
from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from ..core import rotation
from ..core.errors import L_PHI
from ._common import rows
from .inputs import SensorSettings, SensorStream
from .registry import CODE

NAME = "magnetometer"
KIND = CODE[NAME]
OBSERVES = ("PHI",)
DIM = 1
DATA_COLUMNS = ("m_f_uT", "m_r_uT", "m_d_uT", "offset_rad", "sigma_rad", "valid_centre_rad",
                "valid_halfwidth_rad", "max_residual_rad")
#: readers of ``read``
FORMATS = ("comma2k19", "table")
#: the Earth's surface field lies between about 22 and 67 uT everywhere (IGRF)
EARTH_FIELD_UT = (20.0, 70.0)
#: what the last :func:`events` call estimated (also logged)
LAST_CALIBRATION: dict = {}

_log = logging.getLogger(__name__)
_UNIT = {"uT": 1.0, "nT": 1e-3, "T": 1e6, "G": 100.0, "mG": 0.1}


class Settings(SensorSettings):
    """``[sensors.magnetometer]``."""

    #: comma2k19: which of the phone's fields to use ("auto": decided by measurement)
    field: Literal["calibrated", "uncalibrated", "auto"] = "auto"
    #: table format: the time column and the forward, right, down field columns
    time_column: str = "t"
    field_columns: tuple[str, str, str] = ("mag_f", "mag_r", "mag_d")
    field_unit: Literal["uT", "nT", "T", "G", "mG"] = "uT"
    #: fixed heading offset (declination + mounting) instead of the one calibrated from GNSS
    heading_offset_deg: float | None = Field(default=None, ge=-180.0, le=180.0)
    #: fixed residual hard-iron offset (subtracted from the field) instead of the fitted one
    hard_iron_uT: tuple[float, float, float] | None = None
    #: the Earth's field at the site, north, east, down [uT], from a world magnetic model
    #: (IGRF or WMM); with it the hard iron follows from a single attitude, vertical axis
    #: included (which keeps tilt changes out of the heading)
    earth_field_ned_uT: tuple[float, float, float] | None = None
    #: 1-sigma prior of the residual hard iron around the stream's own calibration
    hard_iron_prior_uT: float = Field(default=30.0, gt=0.0, le=1000.0)
    #: 1-sigma prior of each free soft-iron element (W = I + E, first two columns)
    soft_iron_prior: float = Field(default=0.1, gt=0.0, le=1.0)
    #: updates whose residual exceeds this are dropped before the filter's chi-square gate
    #: (which lets the first few updates of each kind through: FilterConfig.force_first)
    max_residual_deg: float = Field(default=20.0, gt=0.0, le=180.0)
    #: 1-sigma of one heading update; default: from the calibration residuals
    sigma_deg: float | None = Field(default=None, gt=0.0, le=90.0)
    #: interval of the updates (block means); default: the residuals' correlation time
    update_interval_s: float | None = Field(default=None, gt=0.0, le=600.0)
    #: calibration samples: straight driving above this speed, below this turn rate
    calibration_min_speed_mps: float = Field(default=5.0, ge=0.0, le=100.0)
    calibration_max_turn_dps: float = Field(default=3.0, gt=0.0, le=180.0)
    #: calibrate only on samples in this span [s after the first IMU sample] (default: the
    #: whole run; a span before an outage keeps the outage's forward solution causal)
    calibration_span_s: tuple[float, float] | None = None
    #: the offset holds within this of the calibration's headings (a residual hard iron
    #: makes it heading-dependent); 180 uses it at every heading
    valid_halfwidth_deg: float = Field(default=30.0, gt=0.0, le=180.0)


# ------------------------------------------------------------------------------ model
@njit(cache=True, inline="always")
def measure_s(data, nav, est, lay, C, w_b, a_n, fopts, y, H, R):
    A = lay[L_PHI]
    mn = np.empty(3)
    for i in range(3):
        mn[i] = C[i, 0] * data[0] + C[i, 1] * data[1] + C[i, 2] * data[2]
    h2 = mn[0] * mn[0] + mn[1] * mn[1]
    if not h2 > 1e-6 or not data[4] > 0.0:
        return 0
    if data[6] < np.pi:
        yaw = np.arctan2(C[1, 0], C[0, 0])
        dy = (yaw - data[5] + np.pi) % (2.0 * np.pi) - np.pi
        if abs(dy) > data[6]:
            return 0
    y[0] = (np.arctan2(mn[1], mn[0]) - data[3] + np.pi) % (2.0 * np.pi) - np.pi
    if data[7] > 0.0 and abs(y[0]) > data[7]:
        y[0] = 0.0
        return 0
    H[0, A] = mn[0] * mn[2] / h2
    H[0, A + 1] = mn[1] * mn[2] / h2
    H[0, A + 2] = -1.0
    R[0, 0] = data[4] * data[4]
    return 1


def example_row() -> np.ndarray:
    """A representative event row: the Earth's field at 37.7 deg N (about 23.6 uT north,
    5.6 uT east, 42 uT down: declination 13.3 deg, dip 60 deg) seen from a body at roll
    3 deg, pitch -2 deg, heading -27 deg (3 deg from the attitude tests/test_sensors.py
    evaluates it at, so the residual is not zero); 2 deg sigma, valid at every heading,
    residuals beyond 20 deg dropped."""
    d = rows(1)[0]
    d[:8] = [19.94, 17.85, 40.45, np.arctan2(5.6, 23.6), np.radians(2.0), 0.0, np.pi, np.radians(20.0)]
    return d


# ------------------------------------------------------------------------------ reading
def read(settings: Settings, path):
    """``(SensorStream, report)``: times [s] and ``field_uT`` (N, 3, forward-right-down);
    comma2k19 also ``field_uncal_uT``."""
    import pandas as pd

    from ..core.exceptions import InputError

    src = str(path)
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read magnetometer file: {exc}", src) from None
    if settings.format == "comma2k19":
        need = ["t_boot_s", "mag_f", "mag_r", "mag_d", "mag_uncal_f", "mag_uncal_r", "mag_uncal_d"]
        tcol, cols, scale = "t_boot_s", need[1:4], 1.0
    else:
        tcol, cols, scale = settings.time_column, list(settings.field_columns), _UNIT[settings.field_unit]
        need = [tcol, *cols]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)} (has {', '.join(map(str, df.columns))})", src,
                         field=missing[0])
    arr = df[need].to_numpy(float)
    ok = np.all(np.isfinite(arr), axis=1)
    arr = arr[ok]
    t = arr[:, 0]
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise InputError("time stamps must increase (at least 2 samples)", src, field=tcol)
    values = {"field_uT": arr[:, 1:4] * scale}
    if settings.format == "comma2k19":
        values["field_uncal_uT"] = arr[:, 4:7]
    rep = {"samples": int(len(t)), "dropped_nonfinite": int((~ok).sum()),
           "rate_hz": float(1.0 / np.median(np.diff(t))),
           "mean_field_norm_uT": float(np.linalg.norm(values["field_uT"], axis=1).mean())}
    return SensorStream(t, values, source=src, time_base="boot" if settings.format == "comma2k19" else ""), rep


# ------------------------------------------------------------------------------ calibration
def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _c_nb(roll, pitch, yaw):
    """(N, 3, 3) C_bn = Rz(yaw) Ry(pitch) Rx(roll), body -> NED."""
    return rotation.euler_to_dcm(np.column_stack([roll, pitch, yaw]))


def _window_mean(tq, t, x, w):
    """Mean of the rate ``x`` (N, k) over centred windows of ``w`` seconds at ``tq``."""
    dt = np.diff(t)
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(0.5 * (x[1:] + x[:-1]) * dt[:, None], axis=0)])
    lo = np.clip(tq - 0.5 * w, t[0], t[-1])
    hi = np.clip(tq + 0.5 * w, t[0], t[-1])
    span = np.maximum(hi - lo, 1e-9)
    return np.column_stack([(np.interp(hi, t, c[:, i]) - np.interp(lo, t, c[:, i])) / span
                            for i in range(x.shape[1])])


def attitude_from_gnss(t, imu_t, gyro, accel, gnss_t, vel_n, *, min_speed=5.0, max_turn_dps=3.0,
                       window_s=1.0, max_gap_s=0.3):
    """Roll, pitch (levelling: 1 s means of the specific force with the kinematic
    acceleration of the GNSS velocity removed) and yaw (GNSS course) at the epochs ``t``,
    and a bool per epoch: usable (bracketed by GNSS fixes at most ``max_gap_s`` apart,
    faster than ``min_speed``, turning slower than ``max_turn_dps``). The GNSS fixes given
    are the only ones used: pass the fixes the filter may use."""
    t = np.asarray(t, float)
    ok = np.zeros(len(t), bool)
    if len(gnss_t) < 3:
        return np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t)), ok
    k = np.clip(np.searchsorted(gnss_t, t), 1, len(gnss_t) - 1)
    ok = (t >= gnss_t[0]) & (t <= gnss_t[-1]) & (gnss_t[k] - gnss_t[k - 1] <= max_gap_s)
    v = np.column_stack([np.interp(t, gnss_t, vel_n[:, i]) for i in range(3)])
    # kinematic acceleration from the fixes (differences only between close fixes)
    dtg = np.diff(gnss_t)
    a_g = np.diff(vel_n, axis=0) / dtg[:, None]
    a_g[dtg > max_gap_s] = 0.0
    tm = 0.5 * (gnss_t[1:] + gnss_t[:-1])
    a_n = _window_mean(t, tm, a_g, window_s) if len(tm) > 1 else np.zeros((len(t), 3))
    speed = np.hypot(v[:, 0], v[:, 1])
    yaw = np.arctan2(v[:, 1], v[:, 0])
    f_b = _window_mean(t, imu_t, accel, window_s)
    w_b = _window_mean(t, imu_t, gyro, window_s)
    # a_b ~ Rz(yaw)^T a_n (tilt second order): f_b - a_b = -C_nb g
    a_h = np.column_stack([a_n[:, 0], a_n[:, 1], np.zeros(len(t))])
    a_b = np.einsum("nji,nj->ni", _c_nb(np.zeros(len(t)), np.zeros(len(t)), yaw), a_h)
    g = f_b - a_b
    roll = np.arctan2(-g[:, 1], -g[:, 2])
    pitch = np.arctan2(g[:, 0], np.hypot(g[:, 1], g[:, 2]))
    ok &= (speed > min_speed) & (np.abs(w_b[:, 2]) < np.radians(max_turn_dps))
    return roll, pitch, yaw, ok


def correlation_time(r, dt):
    """First lag [s] at which the autocorrelation of the (evenly sampled) residuals falls
    below 1/e (at least ``dt``)."""
    r = np.asarray(r, float) - np.mean(r)
    n = len(r)
    if n < 4 or not np.var(r) > 0:
        return dt
    acf = np.correlate(r, r, "full")[n - 1:] / (np.var(r) * np.arange(n, 0, -1))
    below = np.flatnonzero(acf[: n // 2] < np.exp(-1.0))
    return float((below[0] if len(below) else n // 2) * dt)


def _block_means(t, x, interval):
    """Means of ``x`` over consecutive blocks of ``interval`` seconds (``(t, x)``)."""
    b = np.floor((t - t[0]) / interval).astype(int)
    _, inv, cnt = np.unique(b, return_inverse=True, return_counts=True)
    tb = np.bincount(inv, t) / cnt
    xb = np.column_stack([np.bincount(inv, x[:, i]) / cnt for i in range(x.shape[1])]) if x.ndim == 2 \
        else np.bincount(inv, x) / cnt
    return tb, xb


def fit_iron(m_b, C_bn, *, earth_field=None, prior_uT=30.0, prior_soft=0.1, sample_dt=0.1):
    """Hard- and soft-iron fit ``m_b = W C_bn^T m_n + b`` by least squares.

    ``b`` [uT] is the residual hard iron (a field fixed to the car and phone), ``W`` the
    soft iron and scale/misalignment of the sensor, ``W = I + E`` with only its first two
    columns free (the responses to the body's forward and right axes). A car yaws about its
    body z axis and tilts by a few degrees: the third column of ``W`` times the vertical
    field is then a body-fixed vector, indistinguishable from hard iron, so it is held at
    ``e_z`` and ``b`` carries it. ``m_n`` (NED) is the world-model field when
    ``earth_field`` is given, else fitted too; then the horizontal scale of ``W`` and of
    ``m_n`` trade off exactly (the heading is blind to it), and ``det W[:2, :2] = 1`` is held.

    Gaussian priors keep what the drive does not reveal at the stream's own calibration:
    ``E ~ N(0, prior_soft^2)``, ``b ~ N(0, prior_uT^2)``. The noise is the fit's residual
    rms inflated by the square root of the residuals' correlation time in samples (slowly
    varying disturbances are not independent samples), re-estimated four times.

    Returns ``(W, b, m_n, W_std (3, 2), b_std, noise_uT)``.
    """
    from scipy.optimize import least_squares

    m_b = np.asarray(m_b, float)
    n = len(m_b)
    C_nb = np.transpose(C_bn, (0, 2, 1))
    fixed = earth_field is not None
    m0 = np.asarray(earth_field, float) if fixed else np.einsum("kij,kj->i", C_bn, m_b) / n

    def unpack(p):
        W = np.eye(3)
        W[:, :2] += p[:6].reshape(3, 2)
        return W, p[6:9], (m0 if fixed else p[9:12])

    def misfit(p):
        W, b, m_n = unpack(p)
        return np.einsum("ij,kj->ki", W, C_nb @ m_n) + b - m_b

    def resid(p, noise):
        W = unpack(p)[0]
        parts = [misfit(p).reshape(-1) / noise, p[:6] / prior_soft, p[6:9] / prior_uT]
        if not fixed:
            parts.append([100.0 * np.log(abs(np.linalg.det(W[:2, :2])) + 1e-300)])
        return np.concatenate(parts)

    p = np.zeros(9 if fixed else 12)
    if not fixed:
        p[9:] = m0
    d = np.diff(m_b, axis=0)
    noise = float(max(np.sqrt(np.mean(d ** 2) / 2.0), 0.05)) if n > 2 else 1.0
    for _ in range(4):
        p = least_squares(resid, p, args=(noise,), x_scale="jac").x
        res = misfit(p)
        k = max(np.mean([correlation_time(res[:, i], sample_dt) for i in range(3)]) / sample_dt, 1.0)
        noise = float(max(np.sqrt(np.mean(res ** 2)) * np.sqrt(k), 0.05))
    sol = least_squares(resid, p, args=(noise,), x_scale="jac")
    std = np.sqrt(np.diag(np.linalg.pinv(sol.jac.T @ sol.jac)))
    W, b, m_n = unpack(sol.x)
    return W, b, m_n, std[:6].reshape(3, 2), std[6:9], noise


def correct(m_b, W, b):
    """The calibrated field ``W^-1 (m_b - b)`` of body-frame samples (N, 3)."""
    return np.linalg.solve(W, (np.asarray(m_b, float) - b).T).T


def calibrate(t, m_b, roll, pitch, yaw, ok, *, prior_uT=30.0, prior_soft=0.1, hard_iron=None, fit=True,
              earth_field=None, offset=None, sigma=None, interval=None, sample_dt=None):
    """Calibrate from the usable samples (``ok``): hard and soft iron (hard iron given:
    that, no soft iron; else with ``fit`` :func:`fit_iron`, against the world-model field
    ``earth_field`` (NED, uT) when given; else none: the stream's own calibration),
    heading offset (unless given), update interval and sigma. Returns the calibration dict
    (angles in degrees) and the soft iron ``W`` (3, 3), hard iron [uT], offset [rad],
    sigma [rad], interval [s]; ``W`` and the rest are None when there are too few samples."""
    t = np.asarray(t, float)
    n_ok = int(ok.sum())
    sample_dt = sample_dt or (float(np.median(np.diff(t))) if len(t) > 1 else 0.1)
    cal = {"samples_used": n_ok}
    if n_ok < 20 and (offset is None or sigma is None):
        cal["status"] = "not enough calibration samples (straight driving with GNSS): no magnetometer updates"
        return cal, None, None, None, None, None
    C = _c_nb(roll[ok], pitch[ok], yaw[ok])
    mb = m_b[ok]
    W = np.eye(3)
    if hard_iron is not None:
        b = np.asarray(hard_iron, float)
        cal.update(hard_iron_uT=b.tolist(), hard_iron_source="configured")
    elif fit:
        W, b, _, W_std, b_std, noise = fit_iron(mb, C, earth_field=earth_field, prior_uT=prior_uT,
                                                 prior_soft=prior_soft, sample_dt=sample_dt)
        cal.update(hard_iron_uT=b.round(2).tolist(), hard_iron_std_uT=b_std.round(2).tolist(),
                   hard_iron_observed=[bool(s < 0.5 * prior_uT) for s in b_std],
                   soft_iron=W.round(4).tolist(), soft_iron_std=W_std.round(4).tolist(),
                   soft_iron_observed=bool(np.all(W_std[:2] < 0.5 * prior_soft)), field_noise_uT=round(noise, 3),
                   hard_iron_source="fitted against the world-model field" if earth_field is not None else "fitted")
    else:
        b = np.zeros(3)
        cal.update(hard_iron_uT=b.tolist(), hard_iron_source="none (the stream's own calibration)")
    mc = correct(mb, W, b)
    mn = np.einsum("kij,kj->ki", C, mc)
    az = np.arctan2(mn[:, 1], mn[:, 0])
    h = np.hypot(mn[:, 0], mn[:, 1])
    cal["field_norm_uT"] = round(float(np.linalg.norm(mc, axis=1).mean()), 2)
    cal["horizontal_uT"] = round(float(h.mean()), 2)
    cal["inclination_deg"] = round(float(np.degrees(np.arctan2(mn[:, 2].mean(), h.mean()))), 2)
    if offset is None:
        offset = float(np.arctan2(np.sin(az).mean(), np.cos(az).mean()))
        cal["offset_source"] = "GNSS course"
    else:
        cal["offset_source"] = "configured"
    cal["heading_offset_deg"] = round(float(np.degrees(offset)), 3)
    r = _wrap(az - offset)
    # residuals on the sample grid of the usable samples (gaps: separate runs)
    tau = correlation_time(r, sample_dt)
    cal["residual_std_deg"] = round(float(np.degrees(r.std())), 3)
    cal["correlation_time_s"] = round(tau, 2)
    if interval is None:
        interval = max(tau, sample_dt)
    tb, rb = _block_means(t[ok], r, interval)
    if sigma is None:
        # scatter of the update-interval means, plus the offset's own uncertainty
        s = float(rb.std()) if len(rb) > 1 else float(r.std())
        sigma = float(np.hypot(s, s / np.sqrt(max(len(rb), 1))))
        cal["sigma_source"] = "calibration residuals"
    else:
        cal["sigma_source"] = "configured"
    cal["update_interval_s"] = round(float(interval), 3)
    cal["sigma_deg"] = round(float(np.degrees(sigma)), 3)
    y0 = np.degrees(yaw[ok])
    cal["heading_span_deg"] = [round(float(y0.min()), 2), round(float(y0.max()), 2)]
    cal["time_span_s"] = [round(float(t[ok][0]), 3), round(float(t[ok][-1]), 3)]
    cal["status"] = "ok"
    return cal, W, b, offset, sigma, interval


# ------------------------------------------------------------------------------ events
def _gnss_allowed(ctx):
    g = ctx.stream("gnss")
    if g is None or g.vel_n is None:
        return None, None
    keep = np.ones(len(g), bool) if ctx.gnss_mask is None else np.asarray(ctx.gnss_mask, bool)
    if g.vel_std is not None:
        keep &= g.vel_std[:, 0] < 10.0          # fixes with a meaningless course
    return (g.t - ctx.cfg.time_offset)[keep], g.vel_n[keep]


def events(ctx):
    """Block means of the heading over the update interval, one row each (nothing
    without a ``[sensors.magnetometer]`` stream)."""
    LAST_CALIBRATION.clear()
    s = ctx.stream(NAME)
    st = ctx.settings.get(NAME)
    if s is None or st is None:
        return []
    from ..core.ins import increments

    imu = ctx.imu
    dth, dv = increments(imu)
    dt = np.diff(imu.t, prepend=imu.t[0] - imu.dt_median)
    dt = np.where(dt > 0, dt, imu.dt_median)
    gyro, accel = dth / dt[:, None], dv / dt[:, None]
    inside = (s.t >= imu.t[0]) & (s.t <= imu.t[-1])
    t = s.t[inside]
    if len(t) < 2:
        return []
    gt, gv = _gnss_allowed(ctx)
    if gt is not None:
        roll, pitch, yaw, ok = attitude_from_gnss(t, imu.t, gyro, accel, gt, gv,
                                                   min_speed=st.calibration_min_speed_mps,
                                                   max_turn_dps=st.calibration_max_turn_dps)
    else:
        roll = pitch = yaw = np.zeros(len(t))
        ok = np.zeros(len(t), bool)
    if st.calibration_span_s is not None:
        a, b_ = st.calibration_span_s
        ok &= (t >= imu.t[0] + a) & (t <= imu.t[0] + b_)
    fields = ["field_uT"]
    if "field_uncal_uT" in s.values:
        fields = {"calibrated": ["field_uT"], "uncalibrated": ["field_uncal_uT"],
                  "auto": ["field_uT", "field_uncal_uT"]}[st.field]
    fixed = dict(hard_iron=st.hard_iron_uT,
                 offset=None if st.heading_offset_deg is None else np.radians(st.heading_offset_deg),
                 sigma=None if st.sigma_deg is None else np.radians(st.sigma_deg),
                 interval=st.update_interval_s)
    modes = ["none"]
    if st.hard_iron_uT is None:
        modes += ["fit"] + (["model"] if st.earth_field_ned_uT is not None else [])
    results = {}
    for c in fields:
        for mode in modes:
            results[(c, mode)] = calibrate(t, s.values[c][inside], roll, pitch, yaw, ok,
                                           prior_uT=st.hard_iron_prior_uT, prior_soft=st.soft_iron_prior,
                                           fit=mode != "none",
                                           earth_field=st.earth_field_ned_uT if mode == "model" else None,
                                           **fixed)
    # decided by measurement: among the fields whose magnitude is an Earth field (a field
    # far above it is mostly the phone's and car's own, which does not turn with the car,
    # so its azimuth follows the heading only weakly), the smallest heading scatter against
    # the GNSS course
    good = [k for k, r in results.items() if r[0].get("status") == "ok"
            and EARTH_FIELD_UT[0] <= r[0]["field_norm_uT"] <= EARTH_FIELD_UT[1]]
    chosen = min(good, key=lambda k: results[k][0]["residual_std_deg"]) if good else next(iter(results))
    cal, W, b, offset, sigma, interval = results[chosen]
    LAST_CALIBRATION.update(cal, field=chosen[0], hard_iron_mode=chosen[1],
                            candidates={f"{c} + {m}": r[0] for (c, m), r in results.items()})
    if not good:
        LAST_CALIBRATION["status"] = "no candidate field has an Earth-like magnitude: no magnetometer updates"
        b = None
    _log.info("magnetometer calibration: %s", LAST_CALIBRATION)
    if b is None:
        return []
    mb = correct(s.values[chosen[0]][inside], W, b)
    tb, mbb = _block_means(t, mb, interval)
    d = rows(len(tb))
    d[:, 0:3] = mbb
    d[:, 3] = offset
    d[:, 4] = sigma
    d[:, 7] = np.radians(st.max_residual_deg)
    if st.valid_halfwidth_deg >= 180.0 or not ok.any():
        d[:, 5], d[:, 6] = 0.0, np.pi
    else:
        y0 = yaw[ok]
        centre = float(np.arctan2(np.sin(y0).mean(), np.cos(y0).mean()))
        half = float(np.max(np.abs(_wrap(y0 - centre))))
        d[:, 5] = centre
        d[:, 6] = min(half + np.radians(st.valid_halfwidth_deg), np.pi)
    LAST_CALIBRATION["updates"] = int(len(tb))
    g = ctx.stream("gnss")
    if g is not None and "inclination_deg" in cal:
        lat = float(np.degrees(np.median(g.lla[:, 0])))
        if abs(lat) > 25.0 and np.sign(cal["inclination_deg"]) != np.sign(lat):
            # the Earth's field dips down in the north, up in the south (beyond the tropics)
            LAST_CALIBRATION["warning"] = (f"inclination {cal['inclination_deg']:+.0f} deg has the wrong sign for "
                                           f"latitude {lat:+.1f} deg: the vertical field is dominated by a "
                                           "disturbance, so tilt changes enter the heading")
            _log.warning("magnetometer: %s", LAST_CALIBRATION["warning"])
    return [(tb, d)]
