"""Strapdown inertial navigation in the local-level NED frame (SEED-SPEC section 3).

The navigation state is a flat float64 vector ``nav`` of length ``NAV_SIZE``::

    nav[LAT], nav[LON], nav[H]     geodetic position of the IMU (rad, rad, m)
    nav[VN:VN+3]                   ground velocity in NED (m/s)
    nav[QW:QW+4]                   attitude quaternion q_bn (scalar first)

One step integrates one IMU interval (t[k-1], t[k]] given the angle increment
``dth_b`` and velocity increment ``dv_b`` (after sensor-error compensation), with

* two-sample coning correction of the body rotation vector,
  ``phi = dth + dth_prev x dth / 12`` [1]_;
* the rotation term and two-sample sculling correction of the velocity increment,
  ``dv_f = dv + dth x dv / 2 + (dth_prev x dv + dv_prev x dth) / 12`` [1]_ [2]_;
* the rotation of the navigation frame over the interval (Earth rate and transport
  rate), applied to the attitude and to the velocity increment;
* gravity and Coriolis acceleration at the interval's midpoint, whose position and
  velocity are extrapolated from the previous interval (second order);
* second-order (midpoint/trapezoidal) position integration with the radii of
  curvature at the midpoint.

Earth rate, transport rate, Coriolis, gravity and the coning/sculling corrections
can each be switched off (the thesis drops some of them for MEMS IMUs).

``ins_step_s`` is the compiled, allocation-free kernel; ``ins_step_numpy`` is an
independent plain-numpy implementation of the same equations used to test it.

References
----------
.. [1] P. G. Savage, "Strapdown inertial navigation integration algorithm design",
       JGCD 21(1) and 21(2), 1998.
.. [2] E.-H. Shin, "Accuracy improvement of low cost INS/GPS for land applications",
       MSc thesis, University of Calgary, 2001, ch. 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from . import earth, rotation
from .exceptions import InputError
from .types import ImuData, Trajectory

LAT, LON, H, VN, VE, VD, QW, QX, QY, QZ = range(10)
NAV_SIZE = 10
#: size of the per-step memory used for midpoint extrapolation: rates of (lat, lon, h) and v_n
MEM_SIZE = 6

# option flags (indices into the int64 ``opts`` vector)
OPT_EARTH_RATE, OPT_TRANSPORT_RATE, OPT_CORIOLIS, OPT_GRAVITY, OPT_CONING, OPT_GRAVITY_MODEL = range(6)
OPTS_SIZE = 6


@dataclass(frozen=True)
class InsOptions:
    """Which terms the mechanization includes (all on by default)."""

    earth_rate: bool = True
    transport_rate: bool = True
    coriolis: bool = True
    gravity: bool = True
    coning_sculling: bool = True
    gravity_model: str = "somigliana"

    def to_array(self) -> np.ndarray:
        if self.gravity_model not in earth.GRAVITY_MODELS:
            raise InputError(f"unknown gravity model {self.gravity_model!r}; expected one of "
                             f"{sorted(earth.GRAVITY_MODELS)}", field="gravity_model")
        return np.array([self.earth_rate, self.transport_rate, self.coriolis, self.gravity,
                         self.coning_sculling, earth.GRAVITY_MODELS[self.gravity_model]], dtype=np.int64)


def nav_from(lla, v_n, rpy=None, q_bn=None) -> np.ndarray:
    """Build a ``nav`` vector from position, velocity and attitude (Euler or quaternion)."""
    def arr(x, size, name):
        a = np.asarray(x, dtype=float)
        if a.shape != (size,):
            raise InputError(f"{name} must have {size} values, got shape {a.shape}", field=name)
        return a

    nav = np.empty(NAV_SIZE)
    nav[0:3] = arr(lla, 3, "lla")
    nav[3:6] = arr(v_n, 3, "v_n")
    if q_bn is None:
        if rpy is None:
            raise InputError("give the initial attitude as rpy (roll, pitch, yaw) or q_bn", field="rpy")
        rpy = arr(rpy, 3, "rpy")
        if np.all(np.isfinite(rpy)) and (abs(rpy[0]) > np.pi + 1e-9 or abs(rpy[1]) > np.pi / 2 + 1e-9
                                         or abs(rpy[2]) > 2 * np.pi + 1e-9):
            raise InputError(f"rpy = {rpy} is outside (+-pi, +-pi/2, +-2pi): degrees where radians are "
                             "expected?", field="rpy")
        q_bn = rotation.euler_to_quat(rpy)
    else:
        q_bn = arr(q_bn, 4, "q_bn")
        if np.all(np.isfinite(q_bn)) and abs(np.linalg.norm(q_bn) - 1.0) > 1e-3:
            raise InputError(f"q_bn = {q_bn} is not a unit quaternion (norm {np.linalg.norm(q_bn):.6g})",
                             field="q_bn")
    nav[6:10] = rotation.quat_normalize(q_bn) if np.all(np.isfinite(q_bn)) else q_bn
    if not np.all(np.isfinite(nav)):
        raise InputError(f"initial state is not finite: {nav}", field="initial state")
    validate_nav(nav)
    return nav


def nav_from_reference(ref: Trajectory, t0: float, velocity_offset_s: float = 0.0) -> np.ndarray:
    """The initial state taken from a reference trajectory at the IMU epoch ``t0``.

    Position and velocity are interpolated linearly, the attitude by slerp. A reference
    without velocity (NaN) gives zero velocity.

    Parameters
    ----------
    ref : Trajectory
        The reference, on the aiding time base.
    t0 : float
        The filter's first IMU epoch [s].
    velocity_offset_s : float
        The velocity is taken at ``t0 + velocity_offset_s``. Use it when the reference
        velocity runs on the IMU's clock rather than on the clock of its position and
        attitude: after the IMU is re-timed by an offset ``tau``
        (:func:`terranav.estimation.timecal.apply_offset`, IMU latency ``tau``), the velocity on the
        same clock is re-timed too, so pass ``velocity_offset_s = tau``. The OXTS
        RT3003 of KITTI behaves like this. Its velocity agrees with its accelerations at
        zero lag, and it lags the derivative of its own position by 47-55 ms (forward
        and lateral least squares on drive 0042). Its position and attitude lead the
        IMU by the same amount. Without this, the initial velocity inside a turn is off
        by ``|a| tau``, about 0.2 m/s at 4 m/s^2 and 50 ms. A velocity epoch outside the
        reference's span takes the value at its end (``|velocity_offset_s| <= 1 s``).

    Returns
    -------
    (NAV_SIZE,) ndarray
    """
    t0 = float(t0)
    if not (ref.t[0] <= t0 <= ref.t[-1]):
        raise InputError(f"initial state from the reference: the first IMU epoch {t0!r} is outside the "
                         f"reference's span [{float(ref.t[0])!r}, {float(ref.t[-1])!r}] (different time bases?)",
                         ref.source, field="time")
    if not (np.isfinite(velocity_offset_s) and abs(velocity_offset_s) <= 1.0):
        raise InputError(f"velocity_offset_s must be finite and within +-1 s, got {velocity_offset_s!r}",
                         field="velocity_offset_s")
    # a velocity epoch before the reference's first (or after its last) epoch takes the end value
    tv = min(max(t0 + float(velocity_offset_s), float(ref.t[0])), float(ref.t[-1]))
    if not np.isfinite(ref.rpy).all():
        raise InputError("an initial state from the reference needs its attitude, which it does not have",
                         ref.source, field="attitude")
    lla = np.array([np.interp(t0, ref.t, ref.lla[:, j]) for j in range(3)])
    v = np.array([np.interp(tv, ref.t, ref.v_n[:, j]) for j in range(3)])
    if not np.isfinite(v).all():
        v = np.zeros(3)
    q = rotation.slerp(np.array([t0]), ref.t, rotation.euler_to_quat(ref.rpy))[0]
    return nav_from(lla, v, q_bn=q)


def velocity_on_position_clock(ref: Trajectory, offset_s: float) -> Trajectory:
    """The reference with its velocity moved onto the clock of its position and attitude.

    A reference whose velocity runs on the IMU's clock (``[inputs.reference] velocity_clock
    = "imu"``: KITTI's OXTS RT3003, whose velocity agrees with its accelerations at zero lag
    and lags the derivative of its own position by 47-55 ms) describes at stamp ``t`` the
    velocity of ``t - offset_s`` once the IMU is re-timed by its latency ``offset_s``
    (:func:`terranav.estimation.timecal.apply_offset`). The velocity of the returned
    trajectory at ``t`` is the input's at ``t + offset_s`` (linear interpolation; held at the
    ends), the same re-timing :func:`nav_from_reference` gives the initial velocity, so the
    solution's velocity is compared with the reference velocity of the same instant
    (METRICS.md: errors of the same point at the same epoch). Position, attitude, sigmas
    and extra columns are unchanged.

    Parameters
    ----------
    ref : Trajectory
    offset_s : float
        The IMU latency the run applied [s], within +-1 s.

    Returns
    -------
    Trajectory
    """
    offset_s = float(offset_s)
    if not (np.isfinite(offset_s) and abs(offset_s) <= 1.0):
        raise InputError(f"velocity offset must be finite and within +-1 s, got {offset_s!r}",
                         ref.source, field="velocity_offset_s")
    if offset_s == 0.0:
        return ref
    tv = np.clip(ref.t + offset_s, ref.t[0], ref.t[-1])
    v = np.column_stack([np.interp(tv, ref.t, ref.v_n[:, j]) for j in range(3)])
    return Trajectory(ref.t, ref.lla, v, ref.rpy, ref.source, ref.time_base, dict(ref.std), dict(ref.extra))


def validate_nav(nav) -> np.ndarray:
    """Check a ``nav`` vector: shape, finite values, latitude in +-pi/2 and longitude
    in +-2 pi (radians, not degrees), unit quaternion. Returns it as float64."""
    nav = np.ascontiguousarray(nav, dtype=np.float64)
    if nav.shape != (NAV_SIZE,):
        raise InputError(f"initial state must have shape ({NAV_SIZE},), got {nav.shape}", field="nav0")
    if not np.all(np.isfinite(nav)):
        raise InputError(f"initial state is not finite: {nav}", field="initial state")
    if abs(nav[LAT]) > np.pi / 2:
        raise InputError(f"initial latitude {nav[LAT]!r} is outside +-pi/2: degrees where radians are expected?",
                         field="lat")
    if abs(nav[LON]) > 2 * np.pi:
        raise InputError(f"initial longitude {nav[LON]!r} is outside +-2 pi: degrees where radians are expected?",
                         field="lon")
    qn = np.linalg.norm(nav[QW:QW + 4])
    if abs(qn - 1.0) > 1e-6:
        raise InputError(f"initial attitude quaternion has norm {qn:.9g}, expected 1", field="q_bn")
    return nav


# --- the compiled kernel -------------------------------------------------------------
@njit(cache=True)
def ins_step_s(nav, mem, dth, dvb, dth_p, dv_p, dt, opts, fn_out):
    """Advance ``nav`` in place over one IMU interval of length ``dt``.

    Parameters
    ----------
    nav : (10,) float64
        Navigation state at t[k-1]; overwritten with the state at t[k].
    mem : (6,) float64
        Rates of change of position (lat, lon, h) and velocity over the previous
        interval, used to extrapolate midpoint values (so that intervals of unequal
        length, e.g. split at a measurement epoch, extrapolate correctly); updated in
        place. Zeros at start.
    dth, dvb : (3,) float64
        Compensated angle and velocity increments of this interval (body frame).
    dth_p, dv_p : (3,) float64
        Those of the previous interval (for coning/sculling).
    dt : float
        Interval length [s].
    opts : (6,) int64
        Flags, see ``InsOptions``.
    fn_out : (3,) float64
        Receives the specific-force increment in n, ``C_bn dv_f`` [m/s] (for the
        error-state dynamics).
    """
    lat0 = nav[LAT]
    lon0 = nav[LON]
    h0 = nav[H]
    vn0 = nav[VN]
    ve0 = nav[VE]
    vd0 = nav[VD]
    # extrapolated midpoint position and velocity
    hdt = 0.5 * dt
    latm = lat0 + hdt * mem[0]
    hm = h0 + hdt * mem[2]
    vnm = vn0 + hdt * mem[3]
    vem = ve0 + hdt * mem[4]
    vdm = vd0 + hdt * mem[5]
    sl = np.sin(latm)
    cl = np.cos(latm)
    w = 1.0 - earth.E2 * sl * sl
    sw = np.sqrt(w)
    r_n = earth.A / sw
    r_m = earth.A * (1.0 - earth.E2) / (w * sw)
    # Earth rate and transport rate at the midpoint
    wie_n = earth.OMEGA_IE * cl
    wie_d = -earth.OMEGA_IE * sl
    if opts[OPT_EARTH_RATE] == 0:
        wie_n = 0.0
        wie_d = 0.0
    wen_n = vem / (r_n + hm)
    wen_e = -vnm / (r_m + hm)
    wen_d = -vem * sl / cl / (r_n + hm)
    if opts[OPT_TRANSPORT_RATE] == 0:
        wen_n = 0.0
        wen_e = 0.0
        wen_d = 0.0
    # body-frame velocity increment with rotation and sculling terms
    fx = dvb[0]
    fy = dvb[1]
    fz = dvb[2]
    if opts[OPT_CONING] != 0:
        # dth x dv / 2
        fx += 0.5 * (dth[1] * dvb[2] - dth[2] * dvb[1])
        fy += 0.5 * (dth[2] * dvb[0] - dth[0] * dvb[2])
        fz += 0.5 * (dth[0] * dvb[1] - dth[1] * dvb[0])
        # (dth_p x dv + dv_p x dth) / 12
        fx += (dth_p[1] * dvb[2] - dth_p[2] * dvb[1] + dv_p[1] * dth[2] - dv_p[2] * dth[1]) / 12.0
        fy += (dth_p[2] * dvb[0] - dth_p[0] * dvb[2] + dv_p[2] * dth[0] - dv_p[0] * dth[2]) / 12.0
        fz += (dth_p[0] * dvb[1] - dth_p[1] * dvb[0] + dv_p[0] * dth[1] - dv_p[1] * dth[0]) / 12.0
    # C_bn at t[k-1]
    qw = nav[QW]
    qx = nav[QX]
    qy = nav[QY]
    qz = nav[QZ]
    c00 = qw * qw + qx * qx - qy * qy - qz * qz
    c01 = 2.0 * (qx * qy - qw * qz)
    c02 = 2.0 * (qx * qz + qw * qy)
    c10 = 2.0 * (qx * qy + qw * qz)
    c11 = qw * qw - qx * qx + qy * qy - qz * qz
    c12 = 2.0 * (qy * qz - qw * qx)
    c20 = 2.0 * (qx * qz - qw * qy)
    c21 = 2.0 * (qy * qz + qw * qx)
    c22 = qw * qw - qx * qx - qy * qy + qz * qz
    an = c00 * fx + c01 * fy + c02 * fz
    ae = c10 * fx + c11 * fy + c12 * fz
    ad = c20 * fx + c21 * fy + c22 * fz
    # rotation of n over the interval: (I - [zeta x]/2) applied to the increment
    zn = (wie_n + wen_n) * dt
    ze = wen_e * dt
    zd = (wie_d + wen_d) * dt
    dvn = an - 0.5 * (ze * ad - zd * ae)
    dve = ae - 0.5 * (zd * an - zn * ad)
    dvd = ad - 0.5 * (zn * ae - ze * an)
    fn_out[0] = dvn
    fn_out[1] = dve
    fn_out[2] = dvd
    # gravity and Coriolis at the midpoint
    if opts[OPT_GRAVITY] != 0:
        if opts[OPT_GRAVITY_MODEL] == 1:
            s2 = sl * sl
            s4 = s2 * s2
            g = 9.7803267715 * (1.0 + 0.0052790414 * s2 + 0.0000232718 * s4
                                + 0.0000001262 * s2 * s4 + 0.0000000007 * s4 * s4)
            g = g - (3.0877e-6 - 4.3e-9 * s2) * hm + 0.72e-12 * hm * hm
        else:
            g = earth.GAMMA_E * (1.0 + earth.K_SOMIGLIANA * sl * sl) / sw
            g = g * (1.0 - 2.0 / earth.A * (1.0 + earth.F + earth.M_GRAV - 2.0 * earth.F * sl * sl) * hm
                     + 3.0 * hm * hm / (earth.A * earth.A))
        dvd += g * dt
    if opts[OPT_CORIOLIS] != 0:
        # -(2 w_ie + w_en) x v
        cn = 2.0 * earth.OMEGA_IE * cl + wen_n if opts[OPT_EARTH_RATE] != 0 else wen_n
        ce = wen_e
        cd = -2.0 * earth.OMEGA_IE * sl + wen_d if opts[OPT_EARTH_RATE] != 0 else wen_d
        dvn -= (ce * vdm - cd * vem) * dt
        dve -= (cd * vnm - cn * vdm) * dt
        dvd -= (cn * vem - ce * vnm) * dt
    vn1 = vn0 + dvn
    ve1 = ve0 + dve
    vd1 = vd0 + dvd
    # position: midpoint velocity, radii at the midpoint
    vnb = 0.5 * (vn0 + vn1)
    veb = 0.5 * (ve0 + ve1)
    vdb = 0.5 * (vd0 + vd1)
    dh = -vdb * dt
    hb = h0 + 0.5 * dh
    dlat = vnb / (r_m + hb) * dt
    dlon = veb / ((r_n + hb) * cl) * dt
    nav[LAT] = lat0 + dlat
    nav[LON] = lon0 + dlon
    nav[H] = h0 + dh
    nav[VN] = vn1
    nav[VE] = ve1
    nav[VD] = vd1
    inv_dt = 1.0 / dt
    mem[0] = dlat * inv_dt
    mem[1] = dlon * inv_dt
    mem[2] = dh * inv_dt
    mem[3] = dvn * inv_dt
    mem[4] = dve * inv_dt
    mem[5] = dvd * inv_dt
    # attitude: q_bn(k) = q_nn * q_bn(k-1) * q_bb
    px = dth[0]
    py = dth[1]
    pz = dth[2]
    if opts[OPT_CONING] != 0:
        px += (dth_p[1] * dth[2] - dth_p[2] * dth[1]) / 12.0
        py += (dth_p[2] * dth[0] - dth_p[0] * dth[2]) / 12.0
        pz += (dth_p[0] * dth[1] - dth_p[1] * dth[0]) / 12.0
    bw, bx, by, bz = rotation.rotvec_to_quat_t(px, py, pz)
    nw, nx, ny, nz = rotation.rotvec_to_quat_t(-zn, -ze, -zd)
    # t = q_bn * q_bb (not normalised), then q = q_nn * t, normalised
    tw = qw * bw - qx * bx - qy * by - qz * bz
    tx = qw * bx + qx * bw + qy * bz - qz * by
    ty = qw * by - qx * bz + qy * bw + qz * bx
    tz = qw * bz + qx * by - qy * bx + qz * bw
    nav[QW], nav[QX], nav[QY], nav[QZ] = rotation.quat_mult_unit_t(nw, nx, ny, nz, tw, tx, ty, tz)


@njit(cache=True)
def compensate_s(raw_g, raw_a, dt, bg, ba, sg, sa, out_g, out_a):
    """Sensor-error compensation of one increment pair (in place into ``out_*``):
    ``dth = (dth~ - b_g dt) / (1 + s_g)``, ``dv = (dv~ - b_a dt) / (1 + s_a)``."""
    for i in range(3):
        out_g[i] = (raw_g[i] - bg[i] * dt) / (1.0 + sg[i])
        out_a[i] = (raw_a[i] - ba[i] * dt) / (1.0 + sa[i])


@njit(cache=True)
def mechanize_kernel(t, dth, dv, nav0, opts, bg, ba, sg, sa, dth_prev0, dv_prev0, out):
    """Mechanize every interval: ``out[k]`` is the state at ``t[k]``; ``out[0] = nav0``.

    Increment row k covers (t[k-1], t[k]]; ``dth_prev0``/``dv_prev0`` are the
    increments of the interval before row 1 (row 0's, when known).
    """
    n = t.shape[0]
    nav = nav0.copy()
    mem = np.zeros(MEM_SIZE)
    g_c = np.empty(3)
    a_c = np.empty(3)
    g_p = np.empty(3)
    a_p = np.empty(3)
    fn = np.empty(3)
    compensate_s(dth_prev0, dv_prev0, t[1] - t[0], bg, ba, sg, sa, g_p, a_p)
    for j in range(NAV_SIZE):
        out[0, j] = nav[j]
    for k in range(1, n):
        dt = t[k] - t[k - 1]
        compensate_s(dth[k], dv[k], dt, bg, ba, sg, sa, g_c, a_c)
        ins_step_s(nav, mem, g_c, a_c, g_p, a_p, dt, opts, fn)
        for j in range(NAV_SIZE):
            out[k, j] = nav[j]
        for j in range(3):
            g_p[j] = g_c[j]
            a_p[j] = a_c[j]
    return out


# --- increments from rates --------------------------------------------------------
def increments(imu: ImuData) -> tuple[np.ndarray, np.ndarray]:
    """Angle and velocity increments per row (row k over (t[k-1], t[k]]).

    For ``kind == "rate"`` the trapezoidal rule on consecutive samples is used; row 0
    gets the rates times the first interval (used only as the "previous" increment).
    """
    if imu.kind == "increment":
        return imu.gyro, imu.accel
    dt = np.diff(imu.t)
    dth = np.empty_like(imu.gyro)
    dv = np.empty_like(imu.accel)
    dth[1:] = 0.5 * (imu.gyro[1:] + imu.gyro[:-1]) * dt[:, None]
    dv[1:] = 0.5 * (imu.accel[1:] + imu.accel[:-1]) * dt[:, None]
    dth[0] = dth[1]
    dv[0] = dv[1]
    return dth, dv


def mechanize(imu: ImuData, nav0: np.ndarray, options: InsOptions | None = None,
              gyro_bias=None, accel_bias=None, gyro_scale=None, accel_scale=None,
              gyro_matrix=None, accel_matrix=None, out: np.ndarray | None = None) -> np.ndarray:
    """Free-inertial navigation over the whole IMU record.

    Parameters
    ----------
    imu : ImuData
        Rates or increments; the state ``nav0`` is at ``imu.t[0]``.
    nav0 : (10,) ndarray
        Initial navigation state (see :func:`nav_from`).
    options : InsOptions, optional
    gyro_bias, accel_bias : (3,) array_like, optional
        Constant biases [rad/s, m/s^2] removed before integration.
    gyro_scale, accel_scale : (3,) array_like, optional
        Scale-factor errors (measured = (1 + s) * true).
    gyro_matrix, accel_matrix : (3, 3) array_like, optional
        Compensation matrices for misalignment / non-orthogonality (and scale): the
        corrected sample is ``M @ (raw - bias)``, then divided by ``1 + scale``. With a
        calibration ``raw = T true + b``, pass ``M = inv(T)``.
    out : (N, 10) ndarray, optional
        Output buffer (to avoid an allocation).

    Returns
    -------
    (N, 10) ndarray
        ``nav`` at every IMU epoch (rows as ``NAV_SIZE`` layout).
    """
    options = options or InsOptions()
    if not isinstance(imu, ImuData):
        raise InputError(f"imu must be a terranav.core.types.ImuData, got {type(imu).__name__}", field="imu")
    nav0 = validate_nav(nav0)
    dth, dv = increments(imu)

    def vec(x, name):
        if x is None:
            return np.zeros(3)
        a = np.ascontiguousarray(x, dtype=np.float64)
        if a.shape != (3,):
            raise InputError(f"{name} must have 3 values, got shape {a.shape}", field=name)
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name} is not finite: {a}", field=name)
        if name.endswith("scale") and np.any(a <= -1.0):
            raise InputError(f"{name} = {a}: a scale-factor error must be > -1", field=name)
        return a

    bg, ba = vec(gyro_bias, "gyro_bias"), vec(accel_bias, "accel_bias")
    if gyro_matrix is not None or accel_matrix is not None:
        dt = np.diff(imu.t)
        dt = np.r_[dt[0], dt][:, None]
        for name, M in (("gyro_matrix", gyro_matrix), ("accel_matrix", accel_matrix)):
            if M is None:
                continue
            M = np.asarray(M, dtype=float)
            if M.shape != (3, 3) or not np.all(np.isfinite(M)) or abs(np.linalg.det(M)) < 1e-6:
                raise InputError(f"{name} must be a finite, invertible 3x3 matrix, got {M!r}", field=name)
            if name == "gyro_matrix":
                dth = (dth - bg * dt) @ M.T
                bg = np.zeros(3)
            else:
                dv = (dv - ba * dt) @ M.T
                ba = np.zeros(3)
        dth, dv = np.ascontiguousarray(dth), np.ascontiguousarray(dv)
    if out is None:
        out = np.empty((len(imu.t), NAV_SIZE))
    return mechanize_kernel(imu.t, dth, dv, nav0, options.to_array(), bg, ba, vec(gyro_scale, "gyro_scale"),
                            vec(accel_scale, "accel_scale"), dth[0].copy(), dv[0].copy(), out)


def nav_to_trajectory(t, nav: np.ndarray, source="ins", time_base="") -> Trajectory:
    """Convert rows of ``nav`` into a :class:`Trajectory` (Euler angles from q_bn)."""
    return Trajectory(t, nav[:, 0:3].copy(), nav[:, 3:6].copy(), rotation.quat_to_euler(nav[:, 6:10]),
                      source=source, time_base=time_base)


# --- independent plain-numpy version (for testing the kernel) --------------------
def ins_step_numpy(nav, mem, dth, dvb, dth_p, dv_p, dt, options: InsOptions | None = None):
    """The same step as :func:`ins_step_s`, written with numpy vector algebra.

    Returns ``(nav_new, mem_new)``; inputs are not modified.
    """
    o = options or InsOptions()
    nav = np.asarray(nav, dtype=float)
    mem = np.asarray(mem, dtype=float)
    lat, _, h = nav[0:3]
    v = nav[3:6]
    q = nav[6:10]
    lat_m = lat + 0.5 * dt * mem[0]
    h_m = h + 0.5 * dt * mem[2]
    v_m = v + 0.5 * dt * mem[3:6]
    w_ie = earth.omega_ie_n(lat_m) if o.earth_rate else np.zeros(3)
    w_en = earth.omega_en_n(lat_m, h_m, v_m) if o.transport_rate else np.zeros(3)
    if o.coning_sculling:
        dv_f = dvb + 0.5 * np.cross(dth, dvb) + (np.cross(dth_p, dvb) + np.cross(dv_p, dth)) / 12.0
        phi = dth + np.cross(dth_p, dth) / 12.0
    else:
        dv_f, phi = dvb.copy(), dth.copy()
    zeta = (w_ie + w_en) * dt
    C_bn = rotation.quat_to_dcm(q)
    dv_n = (np.eye(3) - 0.5 * rotation.skew(zeta)) @ C_bn @ dv_f
    if o.gravity:
        dv_n = dv_n + np.array([0.0, 0.0, earth.gravity(lat_m, h_m, o.gravity_model)]) * dt
    if o.coriolis:
        w_c = np.zeros(3)
        if o.earth_rate:
            w_c = w_c + 2.0 * earth.omega_ie_n(lat_m)
        if o.transport_rate:
            w_c = w_c + earth.omega_en_n(lat_m, h_m, v_m)
        dv_n = dv_n - np.cross(w_c, v_m) * dt
    v1 = v + dv_n
    v_bar = 0.5 * (v + v1)
    r_m, r_n = earth.radii(lat_m)
    dh = -v_bar[2] * dt
    h_bar = h + 0.5 * dh
    dlat = v_bar[0] / (r_m + h_bar) * dt
    dlon = v_bar[1] / ((r_n + h_bar) * np.cos(lat_m)) * dt
    q1 = rotation.quat_mult(rotation.rotvec_to_quat(-zeta), rotation.quat_mult(q, rotation.rotvec_to_quat(phi)))
    nav1 = np.concatenate([nav[0:3] + [dlat, dlon, dh], v1, rotation.quat_normalize(q1)])
    mem1 = np.concatenate([[dlat, dlon, dh], dv_n]) / dt
    return nav1, mem1
