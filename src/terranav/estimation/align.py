"""Initial alignment and standstill detection (SEED-SPEC section 7).

The filter needs an initial navigation state and its uncertainty. This module derives
both from the data alone -- no reference trajectory:

* **Standstill detection** (:func:`detect_standstill`): moving-variance windows of the
  accelerometers and gyros (the vehicle vibrates when it moves), plus a cap on the mean
  angular rate (a constant-rate turn has a small variance too).
* **Static leveling** (:func:`level`): at rest the specific force is the reaction to
  gravity, ``f^b = C_nb [0, 0, -g]``, so ``roll = atan2(-f_y, -f_z)``,
  ``pitch = atan2(f_x, hypot(f_y, f_z))`` (FRD body axes). An accelerometer bias ``b``
  tilts the solution by about ``b / g``.
* **Gyrocompassing** (:func:`gyrocompass`, high-grade IMUs only): at rest the gyros
  measure the Earth rate ``w_ib^b = C_nb [W cos L, 0, -W sin L]``. Levelled with the
  roll and pitch, its horizontal part points north: ``yaw = atan2(-w_y^h, w_x^h)``.
  A gyro bias ``b`` gives a heading error of about ``b / (W cos L)`` [1]_; with a MEMS
  gyro (bias >> W = 15 deg/h) it is meaningless, which :func:`gyrocompass` reports.
* **Heading from GNSS velocity**: ``yaw = atan2(v_E, v_N)`` once the speed exceeds a
  threshold (the vehicle moves along its body x axis), corrected for the heading change
  the gyros measured between the standstill and that fix.
* **In-motion alignment** (:func:`fit_in_motion`): when the vehicle never stands still
  (KITTI 2011_10_03_0042 starts at 10 m/s inside a turn) -- a coarse fit of the strapdown
  kinematics to the first seconds of GNSS fixes. Over a short window the gyros give the
  attitude relative to the window's start, ``C_b0b(t)``, and the accelerometers the
  velocity and position increments resolved in that start frame,
  ``V(t) = int C_b0b f^b dt`` and ``F(t) = int V dt``. With the unknown start attitude
  ``C0 = C_b0^n``, position ``p0`` and velocity ``v0``::

      v(t) = v0 + C0 V(t) + g t e_D,        p(t) = p0 + v0 t + C0 F(t) + g t^2 / 2 e_D

  plus the lever arm ``C0 C_b0b(t) l^b`` to the antenna, and a vertical specific-force
  error ``b_D`` added to ``g`` (the vertical accelerometer bias, which no tilt can absorb;
  soft prior ``accel_bias_sigma``). The 10 unknowns are fitted to the
  fixes (positions, and velocities when given) by nonlinear least squares from several
  start headings. Gravity makes the tilt observable (``g t^2 / 2`` per radian), the
  accelerations of turns and speed changes the heading; an optional soft
  non-holonomic constraint (no lateral/vertical body velocity) adds the course. Earth
  rate and Coriolis are neglected over the window (errors below ``W T`` rad and
  ``W v T^2`` m). The state is returned at the *end* of the window (so the filter does
  not reuse the fixes the fit consumed), with the covariance of the fit mapped there.

:func:`initialize` chooses among these; :class:`Alignment` holds the result and
:meth:`Alignment.apply` writes its uncertainty into a :class:`FilterConfig`.

References
----------
.. [1] D. H. Titterton, J. L. Weston, *Strapdown Inertial Navigation Technology*, 2nd ed.,
       IET, 2004, sections 10.2-10.3 (levelling, gyrocompassing, their error bounds).
.. [2] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
       Systems*, 2nd ed., 2013, sections 5.6 and 14.4 (initialization, in-motion alignment).
.. [3] E.-H. Shin, "Accuracy improvement of low cost INS/GPS for land applications",
       MSc thesis, University of Calgary, 2001, section 3.4 (ZUPT/ZARU).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.optimize import least_squares

from ..core import earth, rotation
from ..core.standstill import detect_static_intervals
from ..core.exceptions import InputError
from ..core.filter_config import FilterConfig, ImuNoise
from ..core.imu import ImuErrorModel, filter_noise
from ..core.ins import increments, nav_from
from ..sensors import EVENT_DATA_COLS, ZARU, ZUPT
from ..core.types import GnssData, ImuData, OdometerData
from ..core.units import D2R  # degree in radians; kept as align.D2R

__all__ = ["Alignment", "detect_standstill", "standstill_events", "level", "static_leveling", "gyrocompass",
           "heading_from_gnss", "fit_in_motion", "initialize", "gnss_speed", "initial_state_from_gnss"]


@dataclass
class Alignment:
    """An initial navigation state with its 1-sigma uncertainty.

    Attributes
    ----------
    t0_s : float
        Epoch of ``nav0`` (an IMU sample time); run the filter on ``imu.slice_time(t0_s)``.
    nav0 : (10,) ndarray
        lat, lon, h [rad, rad, m], v_n [m/s], q_bn (:func:`terranav.core.ins.nav_from`).
    std_att_rad : (3,) ndarray
        1-sigma of the attitude error phi (north, east, down) [rad], the filter's
        ``init_att_std``.
    std_pos_m, std_vel_mps : (3,) ndarray
        1-sigma of the NED position [m] and velocity [m/s] errors.
    method : str
        How the state was found, e.g. ``"static-level+gnss-course"``,
        ``"static-level+gyrocompass"``, ``"in-motion-fit"``.
    info : dict
        Details: standstill intervals, fit residuals, roll/pitch/yaw, predictions.
    """

    t0_s: float
    nav0: np.ndarray
    std_att_rad: np.ndarray
    std_pos_m: np.ndarray
    std_vel_mps: np.ndarray
    method: str
    info: dict = field(default_factory=dict)

    @property
    def t0(self) -> float:
        """Alias of ``t0_s``."""
        return self.t0_s

    @property
    def rpy(self) -> np.ndarray:
        """Roll, pitch, yaw of ``nav0`` [rad]."""
        return rotation.quat_to_euler(self.nav0[6:10][None, :])[0]

    def apply(self, config: FilterConfig | None = None) -> FilterConfig:
        """``config`` (default ``FilterConfig()``) with the initial position, velocity and
        attitude sigmas of this alignment."""
        cfg = config if config is not None else FilterConfig()
        return dataclasses.replace(cfg, init_pos_std=np.array(self.std_pos_m, float),
                                   init_vel_std=np.array(self.std_vel_mps, float),
                                   init_att_std=np.array(self.std_att_rad, float))

    def gnss_mask(self, gnss: GnssData) -> np.ndarray:
        """Fixes a filter started at ``t0_s`` should use: those after it (an in-motion fit
        stated at its window end has consumed the fix at ``t0_s``), or from it on."""
        t = np.asarray(gnss.t, float)
        return t > self.t0_s if self.info.get("state_at") == "end" else t >= self.t0_s

    def to_dict(self) -> dict:
        """JSON-ready summary (degrees where the key says so)."""
        lla = self.nav0[0:3]
        return {"method": self.method, "t0_s": float(self.t0_s),
                "lat_deg": float(lla[0] / D2R), "lon_deg": float(lla[1] / D2R), "h_m": float(lla[2]),
                "rpy_deg": [float(x) for x in self.rpy / D2R], "v_n_mps": [float(x) for x in self.nav0[3:6]],
                "std_att_deg": [float(x) for x in np.asarray(self.std_att_rad) / D2R],
                "std_pos_m": [float(x) for x in self.std_pos_m],
                "std_vel_mps": [float(x) for x in self.std_vel_mps],
                **{k: v for k, v in self.info.items() if isinstance(v, (int, float, str, bool, list))}}


def filter_init_std(alignment: Alignment) -> dict:
    """The FilterConfig keyword arguments of an alignment's uncertainty
    (``init_pos_std``, ``init_vel_std``, ``init_att_std``)."""
    return {"init_pos_std": np.array(alignment.std_pos_m, float),
            "init_vel_std": np.array(alignment.std_vel_mps, float),
            "init_att_std": np.array(alignment.std_att_rad, float)}


# --------------------------------------------------------------------------------------
# standstill
# --------------------------------------------------------------------------------------
def _rates(imu: ImuData):
    """Angular rate [rad/s] and specific force [m/s^2] per sample (increments / interval)."""
    if imu.kind == "rate":
        return imu.gyro, imu.accel
    dth, dv = increments(imu)
    dt = np.diff(imu.t, prepend=imu.t[0] - imu.dt_median)
    dt = np.where(dt > 0, dt, imu.dt_median)[:, None]
    return dth / dt, dv / dt


def detect_standstill(imu: ImuData, *, window_s: float = 1.0, min_duration_s: float = 2.0,
                      accel_std_max: float = 0.05, gyro_std_max: float = 0.02, gyro_rate_max: float = 0.2,
                      threshold_factor: float = 4.0, gnss: GnssData | None = None,
                      speed_max: float = 0.3) -> list[tuple[float, float]]:
    """Intervals where the vehicle stands still, from the IMU alone.

    A sample is static when, over a centred window of ``window_s``, the summed moving
    variance of the specific force is below ``threshold_factor`` times its noise floor
    (10th percentile over the record) but never above ``3 accel_std_max^2``, the same
    holds for the angular rate (``gyro_std_max``), and the window's mean angular rate is
    below ``gyro_rate_max`` (a steady turn has a small variance but a large mean).
    Runs shorter than ``min_duration_s`` are dropped. The windows make the detected
    intervals start and end up to ``window_s / 2`` inside the true standstill.

    Parameters
    ----------
    imu : ImuData
    window_s, min_duration_s : float
        Window and minimum duration [s].
    accel_std_max, gyro_std_max : float
        Caps on the per-axis rms standard deviation of a static window [m/s^2], [rad/s].
    gyro_rate_max : float
        Cap on the norm of the window-mean angular rate [rad/s] (must exceed the gyro
        bias of the sensor; 0.2 rad/s covers uncalibrated MEMS gyros).
    threshold_factor : float
    gnss : GnssData, optional
        Veto by GNSS: an interval is dropped when a fix inside it reports a speed above
        ``speed_max`` by more than 3 sigma, or (fixes without velocity) when its fixes
        moved by more than ``speed_max`` times the duration plus 3 sigma. An IMU alone
        cannot tell a perfectly smooth constant-velocity cruise from rest (no specific
        force or rate change); real vehicles vibrate when moving, simulated ones do not.
    speed_max : float
        [m/s].

    Returns
    -------
    list of (t_start, t_end)
        Static intervals [s] on the IMU time base, in time order.
    """
    if len(imu) < 3:
        return []
    w, f = _rates(imu)
    iv = detect_static_intervals(imu.t, f, w, window_s=window_s, min_duration_s=min_duration_s,
                                 threshold_factor=threshold_factor, accel_std_max=accel_std_max,
                                 gyro_std_max=gyro_std_max)
    n = max(3, int(round(window_s / imu.dt_median)))
    kern = np.ones(n) / n
    mean_rate = np.linalg.norm(np.column_stack([np.convolve(w[:, j], kern, mode="same") for j in range(3)]),
                               axis=1)
    out = []
    dt = imu.dt_median
    for i0, i1 in iv:
        ok = mean_rate[i0:i1] <= gyro_rate_max
        edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(np.int8), 0])).reshape(-1, 2)
        for a, b in edges:
            t_a, t_b = float(imu.t[i0 + a]), float(imu.t[i0 + b - 1])
            if t_b - t_a + dt >= min_duration_s and not _gnss_moving(gnss, t_a, t_b, speed_max):
                out.append((t_a, t_b))
    return out


def _gnss_moving(gnss: GnssData | None, t_a: float, t_b: float, speed_max: float) -> bool:
    """True when the GNSS fixes inside [t_a, t_b] show motion (see detect_standstill)."""
    if gnss is None or len(gnss) == 0:
        return False
    k = np.flatnonzero((gnss.t >= t_a) & (gnss.t <= t_b))
    if k.size == 0:
        return False
    if gnss.vel_n is not None:
        vs = gnss.vel_std[k] if gnss.vel_std is not None else np.full((k.size, 3), 0.1)
        sp = np.hypot(gnss.vel_n[k, 0], gnss.vel_n[k, 1])
        return bool(np.any(sp > speed_max + 3.0 * np.hypot(vs[:, 0], vs[:, 1])))
    if k.size < 2:
        return False
    ne = earth.lla_to_local_ne(gnss.lla[k], gnss.lla[k[0]])[:, :2]
    std = gnss.std_ned[k] if gnss.std_ned is not None else np.full((k.size, 3), 3.0)
    d = float(np.hypot(*(ne[-1] - ne[0])))
    tol = speed_max * (gnss.t[k[-1]] - gnss.t[k[0]]) + 3.0 * float(np.hypot(np.hypot(*std[0, :2]), np.hypot(*std[-1, :2])))
    return d > tol


def standstill_events(imu: ImuData, intervals, *, rate_hz: float = 10.0, zupt_sigma: float = 0.02,
                      zaru_sigma: float | None = None, zaru: bool = True, zaru_sigma_min: float = 1e-7):
    """ZUPT (and ZARU) event blocks for ``Navigator.run(extra_events=...)``.

    Parameters
    ----------
    imu : ImuData
    intervals : list of (t_start, t_end)
        From :func:`detect_standstill` (or known).
    rate_hz : float
        Update rate inside each interval (events at IMU sample times).
    zupt_sigma : float
        Zero-velocity sigma [m/s].
    zaru_sigma : float, optional
        Zero-angular-rate sigma [rad/s]; default the measured per-axis rms standard
        deviation of the rate inside each interval (noise plus vibration of one sample, the
        quantity the ZARU residual contains), at least ``zaru_sigma_min``.
    zaru : bool
        Also emit ZARU events.

    Returns
    -------
    list of (t, type, data)
        Event blocks (``data`` rows of the width the filter kernel expects, first column the
        sigma); empty when there is no interval.
    """
    if not rate_hz > 0:
        raise InputError(f"rate_hz must be > 0, got {rate_hz!r}", field="rate_hz")
    w, _ = _rates(imu)
    step = max(1, int(round(1.0 / (rate_hz * imu.dt_median))))
    blocks = []
    for t_a, t_b in intervals:
        k0, k1 = np.searchsorted(imu.t, [t_a, t_b])
        k1 = min(k1, len(imu.t) - 1)
        idx = np.arange(max(k0, 1), k1 + 1, step)
        if idx.size == 0:
            continue
        t = imu.t[idx]
        d = np.zeros((len(t), EVENT_DATA_COLS))
        d[:, 0] = zupt_sigma
        blocks.append((t, np.full(len(t), ZUPT), d))
        if zaru:
            s = zaru_sigma
            if s is None:
                s = max(float(np.sqrt(np.mean(np.var(w[k0:k1 + 1], axis=0)))), zaru_sigma_min)
            dz = np.zeros((len(t), EVENT_DATA_COLS))
            dz[:, 0] = s
            blocks.append((t, np.full(len(t), ZARU), dz))
    return blocks


# --------------------------------------------------------------------------------------
# static alignment
# --------------------------------------------------------------------------------------
def level(f_b) -> tuple[float, float]:
    """Roll and pitch [rad] from a static specific force ``f_b`` (3,) in FRD axes."""
    f = np.asarray(f_b, dtype=float).reshape(3)
    return float(np.arctan2(-f[1], -f[2])), float(np.arctan2(f[0], np.hypot(f[1], f[2])))


def initial_state_from_gnss(imu: ImuData, gnss: GnssData, *, min_speed: float = 1.0, level_s: float = 1.0):
    """Initial state from GNSS and the IMU itself (SEED-SPEC section 7; ``run.init = "gnss"``).

    The start is the first GNSS epoch at which the GNSS speed exceeds ``min_speed``
    (speed from the fix velocity, or from the displacement over the neighbouring fixes);
    position = that fix (the antenna; the lever arm is left to the filter's position
    uncertainty), velocity = the GNSS velocity, yaw = its course, roll and pitch by
    levelling the specific force averaged over the ``level_s`` seconds before the start
    (the vehicle's own acceleration is neglected: the initial attitude sigmas must allow
    for it). Returns ``(t_start, nav0, info)``.
    """
    from ..core.earth import lla_to_local_ne

    if len(gnss) < 3:
        raise InputError("init = 'gnss' needs at least 3 GNSS fixes", gnss.source)
    if gnss.vel_n is not None and np.isfinite(gnss.vel_n).all():
        v = gnss.vel_n.copy()
    else:
        ne = lla_to_local_ne(gnss.lla, gnss.lla[0])
        v = np.column_stack([np.gradient(ne[:, j], gnss.t) for j in range(3)])
    speed = np.hypot(v[:, 0], v[:, 1])
    ok = np.flatnonzero((speed > min_speed) & (gnss.t >= imu.t[0] + level_s) & (gnss.t < imu.t[-1]))
    if not len(ok):
        raise InputError(f"init = 'gnss': the GNSS speed never exceeds {min_speed} m/s inside the IMU record "
                         "(heading unobservable)", gnss.source, field="speed")
    k = int(ok[0])
    t_start = float(gnss.t[k])
    m = (imu.t >= t_start - level_s) & (imu.t <= t_start)
    if imu.kind == "rate":
        f = imu.accel[m].mean(axis=0)
    else:
        f = imu.accel[m].sum(axis=0) / max(imu.t[m][-1] - imu.t[m][0], 1e-9)
    roll, pitch = level(f)
    yaw = float(np.arctan2(v[k, 1], v[k, 0]))
    nav0 = nav_from(gnss.lla[k], v[k], rpy=[roll, pitch, yaw])
    info = {"init": "gnss", "init_time_s": t_start, "init_roll_deg": np.degrees(roll),
            "init_pitch_deg": np.degrees(pitch), "init_yaw_deg": np.degrees(yaw),
            "init_speed_mps": float(speed[k])}
    return t_start, nav0, info


def _interval_index(imu: ImuData, interval):
    k0, k1 = np.searchsorted(imu.t, [interval[0], interval[1]], side="left")
    k1 = min(int(np.searchsorted(imu.t, interval[1], side="right")), len(imu.t))
    if k1 - k0 < 2:
        raise InputError(f"standstill interval {interval} holds fewer than 2 IMU samples", imu.source, field="t")
    return int(k0), int(k1)


def static_leveling(imu: ImuData, interval, *, accel_bias_sigma: float = 0.0):
    """Roll, pitch and their 1-sigma from the mean specific force over ``interval``.

    Returns ``(roll, pitch, sigma_tilt, mean_f_b)``: ``sigma_tilt`` combines the standard
    error of the mean (from the sample scatter) and ``accel_bias_sigma / g``.
    """
    k0, k1 = _interval_index(imu, interval)
    _, f = _rates(imu)
    fs = f[k0:k1]
    m = fs.mean(axis=0)
    g = float(np.linalg.norm(m))
    se = float(np.sqrt(np.mean(fs.var(axis=0)) / len(fs)))
    roll, pitch = level(m)
    return roll, pitch, float(np.hypot(se, accel_bias_sigma) / g), m


def gyrocompass(imu: ImuData, interval, lat: float, roll: float, pitch: float, *, gyro_bias_sigma: float = 0.0,
                tilt_sigma: float = 0.0):
    """Heading [rad] from the Earth rate measured at rest, and its predicted 1-sigma.

    ``sigma = hypot(gyro_bias_sigma, se) / (W cos L)`` with ``se`` the standard error of
    the mean rate, plus the tilt error coupling ``tilt_sigma tan L``.

    Returns
    -------
    yaw, sigma_yaw : float
    """
    k0, k1 = _interval_index(imu, interval)
    w, _ = _rates(imu)
    ws = w[k0:k1]
    m = ws.mean(axis=0)
    se = float(np.sqrt(np.mean(ws.var(axis=0)) / len(ws)))
    C_h = rotation.euler_to_dcm(np.array([[roll, pitch, 0.0]]))[0]   # levelled frame: C_bn with yaw 0
    w_h = C_h @ m
    yaw = float(np.arctan2(-w_h[1], w_h[0]))
    horiz = earth.OMEGA_IE * np.cos(lat)
    sig = float(np.hypot(np.hypot(gyro_bias_sigma, se) / horiz, tilt_sigma * np.tan(abs(lat))))
    return yaw, sig


# --------------------------------------------------------------------------------------
# GNSS helpers
# --------------------------------------------------------------------------------------
def gnss_speed(gnss: GnssData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Horizontal NED velocity of every fix and its 1-sigma: the reported velocity when
    present, else central differences of the positions (one-sided at the ends).

    Returns ``(v_ne (K, 2), sigma (K,), from_positions: bool array)``.
    """
    if gnss.vel_n is not None:
        vs = gnss.vel_std if gnss.vel_std is not None else np.full((len(gnss), 3), 0.1)
        return gnss.vel_n[:, :2].copy(), np.hypot(vs[:, 0], vs[:, 1]) / np.sqrt(2.0), np.zeros(len(gnss), bool)
    if len(gnss) < 2:
        raise InputError("need at least two GNSS fixes for a velocity", gnss.source, field="t")
    ne = earth.lla_to_local_ne(gnss.lla, gnss.lla[0])[:, :2]
    v = np.gradient(ne, gnss.t, axis=0)
    std = gnss.std_ned if gnss.std_ned is not None else np.full((len(gnss), 3), 3.0)
    span = 2.0 * np.maximum(np.gradient(gnss.t), 1e-3)      # central difference over two intervals
    # per axis: sigma_p sqrt(2) / span; reported as the per-axis value of the horizontal pair
    return v, np.hypot(std[:, 0], std[:, 1]) / span, np.ones(len(gnss), bool)


def heading_from_gnss(gnss: GnssData, speed_min: float = 3.0, t_after: float = -np.inf):
    """The first fix after ``t_after`` whose horizontal speed exceeds ``speed_min``:
    ``(t, course = atan2(v_E, v_N), sigma_course)``, or None."""
    v, sig, _ = gnss_speed(gnss)
    sp = np.hypot(v[:, 0], v[:, 1])
    ok = np.flatnonzero((gnss.t > t_after) & (sp > speed_min))
    if ok.size == 0:
        return None
    k = int(ok[0])
    return float(gnss.t[k]), float(np.arctan2(v[k, 1], v[k, 0])), float(sig[k] / sp[k])


# --------------------------------------------------------------------------------------
# in-motion fit
# --------------------------------------------------------------------------------------
@njit(cache=True)
def _relative_integrals(dth, dv, dt):
    """Attitude relative to the first sample C_b0b (N, 3, 3), and the velocity and
    position increments resolved in b0, V (N, 3) and F (N, 3); row 0 is the start."""
    n = dth.shape[0]
    C = np.zeros((n, 3, 3))
    V = np.zeros((n, 3))
    F = np.zeros((n, 3))
    C[0, 0, 0] = 1.0
    C[0, 1, 1] = 1.0
    C[0, 2, 2] = 1.0
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(1, n):
        # velocity increment with the rotation term, resolved with the previous attitude
        a = dth[k]
        u = dv[k]
        du = np.empty(3)
        du[0] = u[0] + 0.5 * (a[1] * u[2] - a[2] * u[1])
        du[1] = u[1] + 0.5 * (a[2] * u[0] - a[0] * u[2])
        du[2] = u[2] + 0.5 * (a[0] * u[1] - a[1] * u[0])
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += C[k - 1, i, j] * du[j]
            V[k, i] = V[k - 1, i] + s
            F[k, i] = F[k - 1, i] + 0.5 * (V[k - 1, i] + V[k, i]) * dt[k]
        # q <- q * q(dth)
        ang = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        if ang < 1e-9:
            c = 1.0
            s = 0.5
        else:
            c = np.cos(0.5 * ang)
            s = np.sin(0.5 * ang) / ang
        pw, px, py, pz = c, s * a[0], s * a[1], s * a[2]
        qw = q[0] * pw - q[1] * px - q[2] * py - q[3] * pz
        qx = q[0] * px + q[1] * pw + q[2] * pz - q[3] * py
        qy = q[0] * py - q[1] * pz + q[2] * pw + q[3] * px
        qz = q[0] * pz + q[1] * py - q[2] * px + q[3] * pw
        nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        q[0], q[1], q[2], q[3] = qw / nq, qx / nq, qy / nq, qz / nq
        w, x, y, z = q[0], q[1], q[2], q[3]
        C[k, 0, 0] = w * w + x * x - y * y - z * z
        C[k, 0, 1] = 2.0 * (x * y - w * z)
        C[k, 0, 2] = 2.0 * (x * z + w * y)
        C[k, 1, 0] = 2.0 * (x * y + w * z)
        C[k, 1, 1] = w * w - x * x + y * y - z * z
        C[k, 1, 2] = 2.0 * (y * z - w * x)
        C[k, 2, 0] = 2.0 * (x * z - w * y)
        C[k, 2, 1] = 2.0 * (y * z + w * x)
        C[k, 2, 2] = w * w - x * x - y * y + z * z
    return C, V, F


class _MotionModel:
    """The kinematic model of the in-motion fit over one window (see the module docstring)."""

    def __init__(self, imu: ImuData, k0: int, k1: int, lla_ref, lever_arm_b):
        dth, dv = increments(imu)
        t = imu.t[k0:k1 + 1]
        dt = np.diff(t, prepend=t[0])
        self.t = t - t[0]
        self.t_abs0 = float(t[0])
        self.C, self.V, self.F = _relative_integrals(np.ascontiguousarray(dth[k0:k1 + 1]),
                                                     np.ascontiguousarray(dv[k0:k1 + 1]), dt)
        w, _ = _rates(imu)
        self.w = w[k0:k1 + 1]
        self.lla_ref = np.asarray(lla_ref, float)
        self.g = float(earth.gravity(self.lla_ref[0], self.lla_ref[2]))
        self.l = np.asarray(lever_arm_b, float).reshape(3)

    def at(self, tau):
        """V, F interpolated and C_b0b, w_b at the nearest sample, for relative times tau."""
        V = np.column_stack([np.interp(tau, self.t, self.V[:, j]) for j in range(3)])
        F = np.column_stack([np.interp(tau, self.t, self.F[:, j]) for j in range(3)])
        i = np.clip(np.searchsorted(self.t, tau), 0, len(self.t) - 1)
        return V, F, self.C[i], self.w[i]

    @staticmethod
    def unpack(x):
        return x[0:3], x[3:6], rotation.euler_to_dcm(x[6:9][None, :])[0]

    def state(self, x, tau, V, F, Cr, w):
        """Position (local NED), velocity and C_bn of the IMU, antenna position and velocity."""
        p0, v0, C0 = self.unpack(x)
        e_d = np.array([0.0, 0.0, 1.0])
        tau = np.asarray(tau, float)[:, None]
        g = self.g + x[9]
        v = v0 + V @ C0.T + g * tau * e_d
        p = p0 + v0 * tau + F @ C0.T + 0.5 * g * tau**2 * e_d
        Cbn = np.einsum("ij,njk->nik", C0, Cr)
        pa = p + Cbn @ self.l
        va = v + np.einsum("nij,nj->ni", Cbn, np.cross(w, self.l))
        return p, v, Cbn, pa, va


def fit_in_motion(imu: ImuData, gnss: GnssData, t_start: float, duration_s: float = 10.0, *,
                  lever_arm_b=(0.0, 0.0, 0.0), tilt_prior=None, v0_prior=None, nhc_sigma: float | None = 0.5,
                  accel_bias_sigma: float = 0.0, n_headings: int = 8, state_at: str = "end") -> Alignment:
    """Coarse in-motion alignment: fit the strapdown kinematics over
    ``[t_start, t_start + duration_s]`` to the GNSS fixes in it (module docstring).

    Parameters
    ----------
    imu : ImuData
    gnss : GnssData
        Fixes of the antenna (positions; velocities used when present).
    t_start, duration_s : float
        Window [s]; it must hold at least 4 fixes.
    lever_arm_b : (3,)
        Antenna position in the body frame [m].
    tilt_prior : (roll, pitch, sigma), optional
        E.g. from :func:`static_leveling` at a standstill just before the window [rad].
    v0_prior : (v_n (3,), sigma), optional
        Velocity at the window start (e.g. zero after a standstill).
    nhc_sigma : float or None
        Soft non-holonomic constraint on the body-frame lateral and vertical velocity at
        the window start [m/s]; None disables it (IMU axes not aligned with the vehicle).
    accel_bias_sigma : float
        Added to the tilt sigma as ``accel_bias_sigma / g`` (the fit cannot tell an
        accelerometer bias from a tilt).
    n_headings : int
        Start headings of the multi-start search.
    state_at : {"end", "start"}
        Return the state at the window end (default: a filter started there uses only
        fixes the fit has not consumed) or at its start (the filter then re-uses the
        window's fixes, which makes it slightly over-confident over the first seconds,
        but its solution covers the window).

    The fit needs about 10 fixes: on simulated 1 Hz, 3 m fixes of a vehicle turning at
    10 m/s the attitude errors matched the reported sigmas with a 10 s window (rms
    normalized error 0.7-1.0 per axis over 30 seeds) but were 2-9 times the sigmas with
    6 s (7 fixes), where the nonlinear fit is not yet well determined.

    Returns
    -------
    Alignment
        At the IMU sample closest to the window end (or start), ``method="in-motion-fit"``; ``info``
        holds the fit's rms normalized residual, chi2/dof, the fixes used and the rpy at the
        window start.
    """
    t_end = t_start + duration_s
    sel = np.flatnonzero((gnss.t >= t_start) & (gnss.t <= t_end))
    if sel.size < 4:
        raise InputError(f"in-motion alignment needs at least 4 GNSS fixes in [{t_start:.3f}, {t_end:.3f}] s, "
                         f"found {sel.size}", gnss.source, field="t")
    k0 = int(np.searchsorted(imu.t, t_start))
    k1 = int(min(np.searchsorted(imu.t, t_end), len(imu.t) - 1))
    if k1 - k0 < 10:
        raise InputError("in-motion alignment window holds fewer than 10 IMU samples", imu.source, field="t")
    lla_ref = gnss.lla[sel[0]]
    mm = _MotionModel(imu, k0, k1, lla_ref, lever_arm_b)
    tau = gnss.t[sel] - mm.t_abs0
    z = earth.lla_to_local_ne(gnss.lla[sel], lla_ref)
    std = gnss.std_ned[sel] if gnss.std_ned is not None else np.tile([3.0, 3.0, 5.0], (sel.size, 1))
    use_vel = gnss.vel_n is not None
    zv = gnss.vel_n[sel] if use_vel else None
    sv = (gnss.vel_std[sel] if gnss.vel_std is not None else np.full((sel.size, 3), 0.1)) if use_vel else None
    V, F, Cr, w = mm.at(tau)

    def resid(x):
        p, v, Cbn, pa, va = mm.state(x, tau, V, F, Cr, w)
        r = [((pa - z) / std).ravel()]
        if use_vel:
            r.append(((va - zv) / sv).ravel())
        if tilt_prior is not None:
            r.append(np.array([(x[6] - tilt_prior[0]) / tilt_prior[2], (x[7] - tilt_prior[1]) / tilt_prior[2]]))
        if v0_prior is not None:
            r.append((x[3:6] - np.asarray(v0_prior[0], float)) / v0_prior[1])
        if accel_bias_sigma > 0:
            r.append(np.array([x[9] / accel_bias_sigma]))
        if nhc_sigma is not None:
            C0 = rotation.euler_to_dcm(x[6:9][None, :])[0]
            vb = C0.T @ x[3:6]
            r.append(vb[1:3] / nhc_sigma)
        return np.concatenate(r)

    # starting values: tilt from the mean specific force of the first second, velocity and
    # position from the fixes, heading from a grid
    n1 = max(2, int(round(1.0 / imu.dt_median)))
    if tilt_prior is not None:
        r0, p0_ = tilt_prior[0], tilt_prior[1]
    else:
        r0, p0_ = level(mm.V[min(n1, len(mm.V) - 1)] / max(mm.t[min(n1, len(mm.t) - 1)], 1e-3))
    A = np.column_stack([np.ones_like(tau), tau])
    coef = np.linalg.lstsq(A, z, rcond=None)[0]
    v_init = coef[1] if v0_prior is None else np.asarray(v0_prior[0], float)
    best = None
    for psi in np.linspace(-np.pi, np.pi, n_headings, endpoint=False):
        x0 = np.r_[coef[0], v_init, r0, p0_, psi, 0.0]
        res = least_squares(resid, x0, method="lm",
                            x_scale=np.r_[np.full(3, 3.0), np.full(3, 1.0), 0.1, 0.1, 1.0, 0.01])
        if best is None or res.cost < best.cost:
            best = res
    x = best.x
    x[6:9] = rotation.wrap_angle(x[6:9])
    J = best.jac
    dof = max(1, J.shape[0] - J.shape[1])
    chi2_dof = 2.0 * best.cost / dof
    try:
        cov = np.linalg.inv(J.T @ J) * max(1.0, chi2_dof)
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(J.T @ J) * max(1.0, chi2_dof)
    if state_at not in ("end", "start"):
        raise InputError(f"state_at must be 'end' or 'start', got {state_at!r}", field="state_at")
    # map to the window end (or start)
    ke = len(mm.t) - 1 if state_at == "end" else 0
    tau_e = np.array([mm.t[ke]])
    Ve, Fe, Cre, we = mm.V[ke:ke + 1], mm.F[ke:ke + 1], mm.C[ke:ke + 1], mm.w[ke:ke + 1]

    def end_state(xx):
        p, v, Cbn, _, _ = mm.state(xx, tau_e, Ve, Fe, Cre, we)
        return p[0], v[0], Cbn[0]

    p_e, v_e, C_e = end_state(x)
    Jm = np.zeros((9, 10))
    for i in range(10):
        d = np.zeros(10)
        d[i] = 1e-6 if i >= 6 else 1e-4
        pp, vp, Cp = end_state(x + d)
        phi = rotation.dcm_to_rotvec((Cp @ C_e.T)[None])[0]
        Jm[:, i] = np.r_[pp - p_e, vp - v_e, phi] / d[i]
    cov_e = Jm @ cov @ Jm.T
    sd = np.sqrt(np.maximum(np.diag(cov_e), 0.0))
    std_att = sd[6:9].copy()
    if accel_bias_sigma > 0:
        std_att[:2] = np.hypot(std_att[:2], accel_bias_sigma / mm.g)
    lla_e = earth.local_ne_to_lla(p_e, lla_ref)
    nav0 = nav_from(lla_e, v_e, q_bn=rotation.dcm_to_quat(C_e[None])[0])
    info = {"fit_window_s": [float(t_start), float(imu.t[k1])], "fit_fixes": int(sel.size),
            "fit_uses_velocity": bool(use_vel), "fit_chi2_per_dof": float(chi2_dof), "state_at": state_at,
            "fit_vertical_accel_error_mps2": float(x[9]),
            "fit_rpy0_deg": [float(a) for a in x[6:9] / D2R],
            "fit_sigma_rpy0_deg": [float(s) for s in np.sqrt(np.diag(cov))[6:9] / D2R]}
    return Alignment(float(imu.t[k1] if state_at == "end" else imu.t[k0]), nav0, std_att, sd[0:3], sd[3:6],
                     "in-motion-fit", info)


# --------------------------------------------------------------------------------------
# the whole initialization
# --------------------------------------------------------------------------------------
def _noise_of(noise, config):
    if isinstance(noise, str) or isinstance(noise, ImuErrorModel):
        return filter_noise(noise)
    if isinstance(noise, ImuNoise):
        return noise
    if noise is None and config is not None:
        return config.noise
    return None


def _first_value(x):
    return float(np.max(np.atleast_1d(np.asarray(x, dtype=float))))


def initialize(imu: ImuData, gnss: GnssData | None = None, odometer: OdometerData | None = None,
               config: FilterConfig | None = None, *, lever_arm_b=None, noise=None, heading: str = "auto",
               speed_min: float = 3.0, fit_window_s: float = 10.0, standstill=None, start_within_s: float = 5.0,
               gyrocompass_max_sigma: float = 2.0 * D2R, nhc_sigma: float | None = 0.5,
               state_at: str = "end", moving: str = "fit", bank: dict | None = None) -> Alignment:
    """Self-initialization from the data: no reference state is used.

    1. The standstill at the start is found (:func:`detect_standstill`, or ``standstill``
       intervals given) -- one that begins within ``start_within_s`` of the first IMU
       sample.
    2. At a standstill: roll and pitch by leveling; heading by gyrocompassing when
       ``heading`` is "gyrocompass", or "auto" and the predicted sigma is below
       ``gyrocompass_max_sigma`` (high-grade IMUs only), else from the GNSS course of the
       first fix faster than ``speed_min`` (corrected by the heading change the gyros
       measured since the standstill), when the fixes carry velocities; with positions only,
       by :func:`fit_in_motion` starting at the end of the standstill with the leveling and
       zero velocity as priors. Position (and zero velocity) from the fixes during the
       standstill, lever arm removed.
    3. Moving start: :func:`fit_in_motion` over the first ``fit_window_s`` seconds of fixes.

    Parameters
    ----------
    imu : ImuData
    gnss : GnssData, optional
        Required except for a gyrocompass alignment with a known position (not supported:
        position comes from GNSS).
    odometer : OdometerData, optional
        Not used for the alignment itself (accepted for the pipeline's call signature).
    config : FilterConfig, optional
        Source of the lever arm and the IMU noise (bias sigmas enter the tilt/heading sigmas).
    lever_arm_b : (3,), optional
        Antenna lever arm (default ``config.lever_arm_gnss_b``).
    noise : ImuNoise, ImuErrorModel or preset name, optional
        IMU noise (default ``config.noise``).
    heading : {"auto", "gnss", "gyrocompass"}
    speed_min : float
        GNSS speed threshold for the course [m/s] (SEED-SPEC section 7).
    fit_window_s : float
        Window of the in-motion fit [s].
    standstill : list of (t0, t1), optional
        Known standstill intervals (skips the detection).
    start_within_s : float
    gyrocompass_max_sigma : float
        "auto" uses gyrocompassing only below this predicted heading sigma [rad].
    nhc_sigma : float or None
        Soft non-holonomic constraint of the in-motion fit [m/s].
    state_at : {"end", "start"}
        Of the in-motion fit (:func:`fit_in_motion`).
    moving : {"fit", "bank"}
        Moving start: :func:`fit_in_motion` (``state_at`` its epoch) or the heading bank
        (:func:`terranav.estimation.heading_bank.heading_bank`, state at the first IMU
        sample, with ``config``'s filter and ``odometer``; ``bank`` its keyword arguments).

    Run the filter from the alignment epoch and only with later fixes::

        al = initialize(imu, gnss, config=cfg)
        sol = Navigator(al.apply(cfg)).run(imu.slice_time(al.t0_s), al.nav0, gnss=gnss,
                                           gnss_mask=al.gnss_mask(gnss))

    (The navigator applies fixes stamped before its first IMU sample at that sample.)

    Returns
    -------
    Alignment
        ``info["standstill"]`` lists the detected intervals.
    """
    if moving not in ("fit", "bank"):
        raise InputError(f"moving must be 'fit' or 'bank', got {moving!r}", field="moving")
    if heading not in ("auto", "gnss", "gyrocompass"):
        raise InputError(f"heading must be 'auto', 'gnss' or 'gyrocompass', got {heading!r}", field="heading")
    if gnss is None or len(gnss) == 0:
        raise InputError("self-initialization needs GNSS fixes (position, and heading when moving)",
                         imu.source, field="gnss")
    nz = _noise_of(noise, config)
    l_b = np.asarray(lever_arm_b if lever_arm_b is not None
                     else (config.lever_arm_gnss_b if config is not None else np.zeros(3)), float).reshape(3)
    ba = _first_value(nz.accel_bias_sigma) if nz is not None else 0.0
    bg = _first_value(nz.gyro_bias_sigma) if nz is not None else 0.0
    intervals = list(standstill) if standstill is not None else detect_standstill(imu, gnss=gnss)
    info = {"standstill": [[float(a), float(b)] for a, b in intervals]}
    t_first = float(max(imu.t[0], gnss.t[0]))
    start = [iv for iv in intervals if iv[0] <= imu.t[0] + start_within_s and iv[1] > t_first]
    if not start:
        # moving start
        k_a = int(np.searchsorted(gnss.t, imu.t[0]))
        if k_a >= len(gnss):
            raise InputError("no GNSS fix after the first IMU sample", gnss.source, field="t")
        t_a = float(gnss.t[k_a])
        if moving == "bank":
            from .heading_bank import heading_bank

            al = heading_bank(imu, gnss, odometer, config, **(bank or {}))
        else:
            al = fit_in_motion(imu, gnss, t_a, fit_window_s, lever_arm_b=l_b, nhc_sigma=nhc_sigma,
                               accel_bias_sigma=ba, state_at=state_at)
        al.info.update(info)
        al.info["heading_known_from_s"] = float(al.t0_s)
        return al
    ts, te = float(max(start[0][0], imu.t[0])), float(start[0][1])
    roll, pitch, s_tilt, _ = static_leveling(imu, (ts, te), accel_bias_sigma=ba)
    info.update({"level_interval_s": [ts, te], "roll_deg": roll / D2R, "pitch_deg": pitch / D2R})
    g_in = np.flatnonzero((gnss.t >= ts - 0.5) & (gnss.t <= te + 0.5))
    if g_in.size == 0:
        g_in = np.array([int(np.argmin(np.abs(gnss.t - te)))])
    C_h = rotation.euler_to_dcm(np.array([[roll, pitch, 0.0]]))[0]
    std = gnss.std_ned[g_in] if gnss.std_ned is not None else np.tile([3.0, 3.0, 5.0], (g_in.size, 1))
    lat_est = float(np.mean(gnss.lla[g_in, 0]))

    yaw = None
    method = None
    if heading in ("auto", "gyrocompass"):
        yaw_gc, s_gc = gyrocompass(imu, (ts, te), lat_est, roll, pitch, gyro_bias_sigma=bg, tilt_sigma=s_tilt)
        info.update({"gyrocompass_yaw_deg": yaw_gc / D2R, "gyrocompass_sigma_deg": s_gc / D2R})
        if heading == "gyrocompass" or s_gc <= gyrocompass_max_sigma:
            yaw, s_yaw, method = yaw_gc, s_gc, "static-level+gyrocompass"
    if yaw is None:
        if gnss.vel_n is None:
            al = fit_in_motion(imu, gnss, te, fit_window_s, lever_arm_b=l_b, tilt_prior=(roll, pitch, s_tilt),
                               v0_prior=(np.zeros(3), 0.02), nhc_sigma=nhc_sigma, accel_bias_sigma=ba)
            al.method = "static-level+in-motion-fit"
            al.info.update(info)
            al.info["heading_known_from_s"] = float(al.t0_s)
            return al
        hc = heading_from_gnss(gnss, speed_min, t_after=te)
        if hc is None:
            raise InputError(f"no GNSS fix faster than {speed_min} m/s after the standstill: heading unknown "
                             "(use heading='gyrocompass' with a high-grade IMU)", gnss.source, field="vel_n")
        t_c, course, s_course = hc
        # heading change measured by the gyros from the standstill end to the course fix
        k_e = int(np.searchsorted(imu.t, te))
        k_c = int(min(np.searchsorted(imu.t, t_c), len(imu.t) - 1))
        dth, dv = increments(imu)
        C, _, _ = _relative_integrals(np.ascontiguousarray(dth[k_e:k_c + 1]), np.ascontiguousarray(dv[k_e:k_c + 1]),
                                      np.diff(imu.t[k_e:k_c + 1], prepend=imu.t[k_e]))
        C_c = C_h @ C[-1]                       # attitude at t_c in the yaw-0 levelled frame
        d_yaw = float(np.arctan2(C_c[1, 0], C_c[0, 0]))
        yaw = float(rotation.wrap_angle(course - d_yaw))
        s_yaw = float(np.hypot(s_course, 1.0 * D2R))   # + side slip / mounting of a land vehicle
        method = "static-level+gnss-course"
        info.update({"course_fix_t_s": t_c, "course_deg": course / D2R, "gyro_heading_change_deg": d_yaw / D2R,
                     "heading_known_from_s": float(t_c)})
    rpy = np.array([roll, pitch, yaw])
    C_bn = rotation.euler_to_dcm(rpy[None])[0]
    ne = earth.lla_to_local_ne(gnss.lla[g_in], gnss.lla[g_in[0]])
    p = ne.mean(axis=0) - C_bn @ l_b
    lla0 = earth.local_ne_to_lla(p, gnss.lla[g_in[0]])
    nav0 = nav_from(lla0, np.zeros(3), rpy=rpy)
    # attitude sigma in NED: tilt (isotropic) and heading
    std_att = np.array([s_tilt, s_tilt, s_yaw])
    # one fix's sigma, not the mean's: the filter starts at the standstill and uses these
    # fixes again, and GNSS errors are correlated over a standstill anyway
    std_pos = np.sqrt(np.mean(std**2, axis=0))
    info.update({"yaw_deg": yaw / D2R})
    k_s = int(np.searchsorted(imu.t, ts))
    info.setdefault("heading_known_from_s", float(imu.t[k_s]))      # gyrocompass: at the standstill
    return Alignment(float(imu.t[k_s]), nav0, std_att, std_pos, np.full(3, 0.02), method, info)
