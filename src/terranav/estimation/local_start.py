"""Starting without GNSS: a given or local origin, levelling from the IMU and the odometer,
and the local and odom frames of the outputs.

Two initialisations for runs that have no GNSS at the start (an indoor or yard robot, a car
leaving a car park, a receiver that never got a fix):

* ``init = "given"``: the configuration gives the initial position (latitude, longitude,
  height) and optionally the heading (with its 1-sigma); the solution is geodetic.
* ``init = "local"``: the absolute position is unknown. The origin is the vehicle's
  position at the first sample; its latitude (default 45 deg) and height are used only for
  gravity and the Earth rate (a wrong latitude acts as a gyro bias below 15 deg/h, which the
  bias states absorb). The heading is given, or 0 (then the local frame *is* the vehicle's
  start frame: the odom frame of ROS). Outputs are in the local frame (:func:`local_frame_columns`).

Levelling (:func:`level_at_start`) uses the specific force over the first ``level_s``
seconds: at standstill (odometer speed below ``standstill_speed``) the specific force is
the reaction to gravity, ``f_b = -C_nb g_n``; in motion the vehicle's own acceleration in
body axes, ``a_b = [ds/dt, w_z s, -w_y s]`` for a forward speed ``s`` (no lateral or vertical
velocity: the non-holonomic assumption), is removed first: ``f_b - a_b = -C_nb g_n``. The
roll/pitch sigma is the accelerometer bias sigma over g (a bias ``b`` tilts the solution by
``b / g``), combined with the standard error of the mean specific force and, in motion, of
the odometer's acceleration.

Frames of the outputs (:func:`local_frame_columns`): the local tangent frame of the origin,
east-north-up (``x_enu_m, y_enu_m, z_enu_m``, the ROS REP-103 convention for fixed frames),
and the odom frame of REP-103 (``x_odom_m``: forward at the start, ``y_odom_m`` left,
``z_odom_m`` up, ``yaw_odom_deg`` counter-clockwise from the start heading).

References
----------
.. [1] D. H. Titterton, J. L. Weston, *Strapdown Inertial Navigation Technology*, 2nd ed.,
       IET, 2004, section 10.2 (levelling and its error bound b/g).
.. [2] ROS REP 103, "Standard Units of Measure and Coordinate Conventions", and REP 105,
       "Coordinate Frames for Mobile Platforms" (odom: x forward, y left, z up).
"""

from __future__ import annotations

import math

import numpy as np

from ..core import earth
from .align import _rates, level
from ..core.exceptions import ConfigError, InputError
from ..core.ins import nav_from
from ..core.types import ImuData, OdometerData, Trajectory

#: latitude used for gravity and the Earth rate when a local run gives none [deg]
DEFAULT_LOCAL_LAT_DEG = 45.0
#: 1-sigma of an unknown heading: that of a heading uniform in [-180, 180) deg
UNKNOWN_HEADING_STD_DEG = 360.0 / math.sqrt(12.0)


def level_at_start(imu: ImuData, odometer: OdometerData | None = None, *, level_s: float = 1.0,
                   accel_bias_sigma: float = 0.02, standstill_speed: float = 0.05) -> dict:
    """Roll and pitch at ``imu.t[0]`` from the IMU (and the odometer in motion).

    Parameters
    ----------
    imu : ImuData
    odometer : OdometerData, optional
        Forward speed; without it the vehicle is assumed at rest over the window (the
        result says so, and the sigma cannot cover an unseen acceleration).
    level_s : float
        Window [s] from the first sample.
    accel_bias_sigma : float
        Accelerometer bias 1-sigma [m/s^2] (the levelling error bound).
    standstill_speed : float
        Odometer speed [m/s] below which the window counts as standstill.

    Returns
    -------
    dict
        ``roll``, ``pitch`` [rad], ``tilt_std`` [rad], ``speed`` (mean odometer speed over the
        window, m/s, 0 without one), ``speed_start`` (at ``imu.t[0]``), ``moving`` (bool),
        ``method`` (text).
    """
    w, f = _rates(imu)
    m = imu.t <= imu.t[0] + level_s
    if m.sum() < 3:
        raise InputError(f"levelling window of {level_s} s holds fewer than 3 IMU samples", imu.source, field="time")
    f_mean = f[m].mean(axis=0)
    se_f = float(np.sqrt(np.mean(f[m].var(axis=0)) / m.sum()))
    a_b = np.zeros(3)
    speed = 0.0
    speed_start = 0.0
    moving = False
    se_a = 0.0
    method = "static levelling (no odometer: the vehicle is assumed at rest over the window)"
    if odometer is not None and len(odometer) >= 2:
        t0, t1 = float(imu.t[0]), float(imu.t[m][-1])
        mo = (odometer.t >= t0 - 0.5) & (odometer.t <= t1 + 0.5)
        speed_start = 0.0
        if mo.sum() >= 2:
            to, so = odometer.t[mo], odometer.speed[mo]
            moving = bool(np.max(np.abs(so)) > standstill_speed)
            speed = float(np.mean(so))
            if moving:
                # a local polynomial of the speed (quadratic with enough samples): its change
                # over the IMU window is the window's mean acceleration, its value at t0 the
                # initial speed; odd samples (an encoder's first interval) beyond 5 robust
                # sigmas are dropped and the fit repeated
                deg = 2 if len(to) >= 6 else 1
                coef = np.polyfit(to - t0, so, deg)
                r0 = so - np.polyval(coef, to - t0)
                mad = 1.4826 * float(np.median(np.abs(r0 - np.median(r0))))
                keep = np.abs(r0) <= max(5.0 * mad, 0.05)
                if keep.sum() > deg + 1 and not keep.all():
                    to, so = to[keep], so[keep]
                    coef = np.polyfit(to - t0, so, deg)
                resid = so - np.polyval(coef, to - t0)
                span = max(t1 - t0, 1e-3)
                s0, s1 = float(np.polyval(coef, 0.0)), float(np.polyval(coef, span))
                s_dot = (s1 - s0) / span
                speed_start = s0
                speed = 0.5 * (s0 + s1)
                w_mean = w[m].mean(axis=0)
                a_b = np.array([s_dot, w_mean[2] * speed, -w_mean[1] * speed])
                # standard error of the mean acceleration: two speed values of the fit
                se_a = float(np.std(resid) * math.sqrt(2.0 * 4.0 / max(len(to), 2)) / span)
                method = ("levelling in motion: specific force minus the odometer's acceleration "
                          f"(speed {s0:.2f} m/s at the start, mean acceleration {s_dot:.3f} m/s^2)")
            else:
                method = f"static levelling (odometer speed below {standstill_speed} m/s)"
    roll, pitch = level(f_mean - a_b)
    g = float(np.linalg.norm(f_mean - a_b))
    tilt_std = float(math.sqrt(accel_bias_sigma ** 2 + se_f ** 2 + se_a ** 2) / g)
    return {"roll": roll, "pitch": pitch, "tilt_std": tilt_std, "speed": speed, "speed_start": speed_start,
            "moving": moving, "method": method}


def initial_state(imu: ImuData, odometer: OdometerData | None, lla0, *, heading_rad: float | None,
                  heading_std_rad: float | None, level_s: float = 1.0, accel_bias_sigma: float = 0.02,
                  standstill_speed: float = 0.05):
    """Initial navigation state at ``imu.t[0]`` for ``init = "given"`` / ``"local"``.

    The velocity is the odometer's forward speed along the levelled body x axis (zero at
    rest or without an odometer; its error covariance, correlated with the attitude's, is
    :func:`velocity_attitude_cov`). Returns ``(nav0, att_std_rad (3,), info)``: the attitude
    sigmas are the levelling bound for roll and pitch and ``heading_std_rad`` for yaw
    (:data:`UNKNOWN_HEADING_STD_DEG` when the heading is not given).
    """
    lev = level_at_start(imu, odometer, level_s=level_s, accel_bias_sigma=accel_bias_sigma,
                         standstill_speed=standstill_speed)
    known = heading_rad is not None
    yaw = float(heading_rad) if known else 0.0
    if heading_std_rad is None:
        heading_std_rad = math.radians(1.0) if known else math.radians(UNKNOWN_HEADING_STD_DEG)
    from ..core.rotation import euler_to_dcm

    C_bn = euler_to_dcm(np.array([lev["roll"], lev["pitch"], yaw]))
    v_n = C_bn @ np.array([lev["speed_start"] if lev["moving"] else 0.0, 0.0, 0.0])
    nav0 = nav_from(np.asarray(lla0, float), v_n, rpy=[lev["roll"], lev["pitch"], yaw])
    att_std = np.array([lev["tilt_std"], lev["tilt_std"], float(heading_std_rad)])
    info = {"init_time_s": float(imu.t[0]), "init_roll_deg": math.degrees(lev["roll"]),
            "init_pitch_deg": math.degrees(lev["pitch"]), "init_yaw_deg": math.degrees(yaw),
            "init_heading_known": known, "init_heading_std_deg": math.degrees(heading_std_rad),
            "init_tilt_std_deg": math.degrees(lev["tilt_std"]), "init_speed_mps": float(v_n[0] ** 2 + v_n[1] ** 2)
            ** 0.5, "levelling": lev["method"]}
    return nav0, att_std, info


def reference_at(reference: Trajectory, t_s: float) -> tuple[np.ndarray, float]:
    """Position (rad, rad, m) and heading [rad] of ``reference`` at ``t_s`` (linear
    interpolation; the heading through its sine and cosine), for ``init = "given"`` from a
    reference (``run.init_position_from`` / ``init_heading_from = "reference"``)."""
    t = reference.t
    if not (t[0] <= t_s <= t[-1]):
        raise InputError(f"the reference does not cover the first IMU sample (t = {t_s:.3f} s)", reference.source,
                         field="time")
    lla = np.array([np.interp(t_s, t, reference.lla[:, i]) for i in range(3)])
    yaw = reference.rpy[:, 2]
    if not np.all(np.isfinite(yaw)):
        raise InputError("init_heading_from = 'reference': the reference has no heading", reference.source,
                         field="yaw")
    psi = math.atan2(np.interp(t_s, t, np.sin(yaw)), np.interp(t_s, t, np.cos(yaw)))
    return lla, psi


def velocity_attitude_cov(v_n, C_bn, att_std_rad, vel_std_b) -> np.ndarray:
    """Initial covariance of ``[dv_n, phi]`` of a start whose velocity is a body-frame
    velocity rotated by the uncertain attitude, ``v_n = C_bn v_b``.

    With the attitude error ``phi`` of :mod:`terranav.core.errors` (``C_bn_ins = (I - [phi x])
    C_bn``, errors INS minus truth) and ``dv_b`` the error of the body-frame velocity (the
    odometer's speed, no lateral or vertical motion), the first-order error of the initial
    NED velocity is ``dv_n = [v_n x] phi + C_bn dv_b``, so

    ``P_vv = [v_n x] P_pp [v_n x]^T + C_bn R_b C_bn^T``,  ``P_vp = [v_n x] P_pp``,

    with ``P_pp = diag(att_std^2)`` and ``R_b = diag(vel_std_b^2)``. Without the cross term
    the filter would treat the velocity prior and the heading prior as independent: a body-
    frame velocity measurement (odometer, non-holonomic constraints) then "observes" the
    heading, which nothing measures (docs/no-gnss.md, section 5) [1]_.

    Parameters
    ----------
    v_n : (3,) initial NED velocity [m/s]
    C_bn : (3, 3) initial body-to-NED rotation
    att_std_rad : (3,) attitude 1-sigma (roll, pitch, heading) [rad]
    vel_std_b : (3,) 1-sigma of the body-frame velocity [m/s]

    Returns
    -------
    (6, 6) ndarray
        ``FilterConfig.init_vel_att_cov``.

    References
    ----------
    .. [1] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
           Systems*, 2nd ed., 2013, ch. 14 (the attitude error and the velocity error it induces).
    """
    from ..core.rotation import skew

    V = skew(np.asarray(v_n, float))
    P_pp = np.diag(np.asarray(att_std_rad, float) ** 2)
    C = np.asarray(C_bn, float)
    P_vv = V @ P_pp @ V.T + C @ np.diag(np.asarray(vel_std_b, float) ** 2) @ C.T
    P_vp = V @ P_pp
    out = np.block([[P_vv, P_vp], [P_vp.T, P_pp]])
    return 0.5 * (out + out.T)


def origin_from_config(lat_deg, lon_deg, height_m, *, local: bool) -> tuple[np.ndarray, str]:
    """The origin (rad, rad, m) and a note on what it is."""
    if lat_deg is None or lon_deg is None:
        if not local:
            raise ConfigError("run.init = 'given' needs run.init_lat_deg and run.init_lon_deg "
                              "(or init = 'local' when the absolute position is unknown)")
        lat = DEFAULT_LOCAL_LAT_DEG if lat_deg is None else float(lat_deg)
        return (np.array([math.radians(lat), 0.0, float(height_m or 0.0)]),
                f"local origin (absolute position unknown; latitude {lat:g} deg used for gravity and Earth rate)")
    return (np.array([math.radians(float(lat_deg)), math.radians(float(lon_deg)), float(height_m or 0.0)]),
            "given origin")


def origin_at_first_fix(imu: ImuData, odometer: OdometerData | None, gnss) -> tuple[np.ndarray, np.ndarray, str]:
    """The start of a local run whose GNSS arrives later (issue #19 point 5): placed at the first
    fix the filter uses, with the horizontal 1-sigma of the distance driven until then.

    The vehicle's absolute position at the first IMU sample is unknown; it lies within the
    distance driven before the first fix (the odometer's ``sum |v| dt``) of that fix. Starting
    there with that sigma (plus the fix's) makes the first fix a linear position update of at
    most that size: the forward solution jumps to it consistently, the heading becomes
    observable from the following fixes, and the smoother carries the tie back to the start.

    Returns ``(lla0, std_ned_m, note)``: the origin (rad, rad, m), the initial position 1-sigma
    (N, E, D) and a note.
    """
    t0 = float(imu.t[0])
    k = np.flatnonzero(gnss.t >= t0)
    if len(k) == 0:
        raise ConfigError("run.init = 'local' with GNSS: no fix after the first IMU sample")
    k = int(k[0])
    t_fix = float(gnss.t[k])
    if odometer is not None and len(odometer) > 1:
        tt = np.linspace(t0, t_fix, max(2, int((t_fix - t0) * 50) + 1))
        driven = float(np.sum(np.abs(np.interp(tt, odometer.t, odometer.speed))) * (tt[1] - tt[0]))
    else:
        raise ConfigError("run.init = 'local' with GNSS arriving later needs [inputs.odometer] (the distance "
                          "driven before the first fix bounds the start)")
    s_fix = np.asarray(gnss.std_ned[k], float) if gnss.std_ned is not None else np.array([3.0, 3.0, 5.0])
    s_h = float(np.hypot(driven, max(s_fix[0], s_fix[1])))
    std = np.array([s_h, s_h, float(np.hypot(0.1 * driven, s_fix[2]))])
    note = (f"local start placed at the first used GNSS fix (+{t_fix - t0:.1f} s), absolute position unknown until "
            f"then: sigma {s_h:.1f} m per horizontal axis (the {driven:.1f} m driven before it)")
    return np.asarray(gnss.lla[k], float).copy(), std, note


def local_frame_columns(traj: Trajectory, origin_lla, heading0_rad: float = 0.0) -> dict:
    """Positions and heading of ``traj`` in the local ENU frame of ``origin_lla`` and in the
    REP-103 odom frame (x forward at the start heading ``heading0_rad``, y left, z up).

    Returns ``{column: (N,) array}``: ``x_enu_m, y_enu_m, z_enu_m, x_odom_m, y_odom_m,
    z_odom_m, yaw_odom_deg`` (counter-clockwise from the start heading, in (-180, 180]).
    """
    ned = earth.lla_to_ned(traj.lla, np.asarray(origin_lla, float))
    e, n, u = ned[:, 1], ned[:, 0], -ned[:, 2]
    c, s = math.cos(heading0_rad), math.sin(heading0_rad)
    # odom x along the start heading (clockwise from north), y 90 deg to its left
    x_odom = c * n + s * e
    y_odom = s * n - c * e
    yaw_odom = -(traj.rpy[:, 2] - heading0_rad)
    yaw_odom = (yaw_odom + np.pi) % (2 * np.pi) - np.pi
    yaw_odom = np.where(yaw_odom == -np.pi, np.pi, yaw_odom)
    return {"x_enu_m": e, "y_enu_m": n, "z_enu_m": u, "x_odom_m": x_odom, "y_odom_m": y_odom, "z_odom_m": u,
            "yaw_odom_deg": np.degrees(yaw_odom)}


def heading_from_course(imu: ImuData, odometer: OdometerData, gnss, *, window_s: float, roll: float,
                        pitch: float) -> tuple[float, float, str]:
    """Heading at ``imu.t[0]`` from the GNSS course over the first ``window_s`` seconds.

    The chord between the first and the last fix of the window, ``D_n``, is compared with the
    same chord dead-reckoned in the start frame from the odometer speed and the IMU's
    rate about the levelled vertical, ``D_0 = sum s [cos dpsi, sin dpsi] dt``: the heading at
    the start is ``course(D_n) - course(D_0)``, so turning inside the window does not bias it.
    Its 1-sigma is that of a chord between two fixes, ``sqrt(s_a^2 + s_b^2) / |D_n|`` with
    ``s`` the fixes' stated horizontal sigma across the chord (GNSS errors are correlated over
    seconds, so averaging the fixes in between would claim too much), scaled by the data's own
    scatter (:func:`course_track_fit`): every fix of the window is fitted to the dead-reckoned
    track by a 2-D similarity (offset, rotation, scale), and when the residuals' chi-square per
    degree of freedom, with the stated sigmas, exceeds 1 the stated sigmas understate the
    fixes' errors: the chord sigma is multiplied by ``sqrt(chi2 / dof)`` (never below the
    stated one) [1]_.

    Only the fixes inside the window are used: the run is still one without GNSS in the filter
    (``run.init_heading_from = "gnss"``, ``run.init_heading_window_s``).

    Returns ``(heading_rad, std_rad, note)``.

    References
    ----------
    .. [1] P. R. Bevington, D. K. Robinson, *Data Reduction and Error Analysis for the Physical
           Sciences*, 3rd ed., McGraw-Hill, 2003, section 6.5 (the reduced chi-square as the
           estimate of the measurement variance when the stated one is in doubt).
    """
    from ..core.rotation import euler_to_dcm

    t0 = float(imu.t[0])
    m = (gnss.t >= t0) & (gnss.t <= t0 + window_s)
    if m.sum() < 2:
        raise ConfigError(f"run.init_heading_from = 'gnss': fewer than 2 fixes in the first {window_s:g} s")
    ia, ib = np.flatnonzero(m)[[0, -1]]
    ned = earth.lla_to_ned(gnss.lla[[ia, ib]], gnss.lla[ia])
    d_n = ned[1, :2] - ned[0, :2]
    length = float(np.hypot(*d_n))
    # rate about the levelled vertical (down) and the odometer speed on the IMU's epochs
    w, _ = _rates(imu)
    C_bn = euler_to_dcm(np.array([roll, pitch, 0.0]))
    w_down = w @ C_bn[2, :]
    ta, tb = float(gnss.t[ia]), float(gnss.t[ib])
    k = (imu.t >= t0) & (imu.t <= tb)
    t = imu.t[k]
    dt = np.diff(t, append=t[-1])
    dpsi = np.cumsum(w_down[k] * dt) - w_down[k][0] * dt[0]
    s = np.interp(t, odometer.t, odometer.speed)
    j = t >= ta
    d_0 = np.array([np.sum((s * np.cos(dpsi) * dt)[j]), np.sum((s * np.sin(dpsi) * dt)[j])])
    if gnss.std_ned is not None:
        sig2 = 0.5 * (gnss.std_ned[[ia, ib], 0] ** 2 + gnss.std_ned[[ia, ib], 1] ** 2)
        sig_chord = float(np.sqrt(np.sum(sig2)))
    else:
        raise ConfigError("run.init_heading_from = 'gnss' needs fixes with a stated sigma "
                          "(or give run.init_heading_deg and run.init_heading_std_deg)")
    if length < 3.0 * sig_chord or np.hypot(*d_0) < 0.5 * length:
        raise ConfigError(f"run.init_heading_from = 'gnss': the first {window_s:g} s move {length:.1f} m by GNSS "
                          f"(chord sigma {sig_chord:.1f} m): too little for a heading; lengthen "
                          "run.init_heading_window_s")
    heading = math.atan2(d_n[1], d_n[0]) - math.atan2(d_0[1], d_0[0])
    heading = (heading + math.pi) % (2 * math.pi) - math.pi
    # the fixes' scatter about the dead-reckoned track: the chi-square per degree of freedom
    # of the fit scales the stated sigmas (never below them)
    idx = np.flatnonzero(m)
    ned_all = earth.lla_to_ned(gnss.lla[idx], gnss.lla[ia])[:, :2]
    cum = np.cumsum(np.c_[s * np.cos(dpsi) * dt, s * np.sin(dpsi) * dt], axis=0)
    dr = np.c_[np.interp(gnss.t[idx], t, cum[:, 0]), np.interp(gnss.t[idx], t, cum[:, 1])]
    sig_h = np.sqrt(0.5 * (gnss.std_ned[idx, 0] ** 2 + gnss.std_ned[idx, 1] ** 2))
    fit = course_track_fit(ned_all, dr, sig_h)
    k_scale = math.sqrt(max(1.0, fit["chi2_dof"])) if fit["dof"] > 0 else 1.0
    std = math.atan2(k_scale * sig_chord, length)
    note = (f"heading from the GNSS course of the first {window_s:g} s ({m.sum()} fixes over {length:.1f} m, "
            f"chord sigma {sig_chord:.2f} m from the stated sigmas, x {k_scale:.2f} by the fixes' scatter about "
            f"the dead-reckoned track (chi2/dof {fit['chi2_dof']:.2f}, {fit['dof']} dof, residual RMS "
            f"{fit['rms_m']:.2f} m); turn in the window {math.degrees(dpsi[-1]):.1f} deg removed); "
            "no GNSS in the filter")
    return heading, std, note


def course_track_fit(p_fix, p_dr, sigma_fix) -> dict:
    """Least-squares 2-D similarity between fixes and a dead-reckoned track, with the
    residuals' chi-square per degree of freedom.

    Fits ``p_fix ~ a + b p_dr`` in the complex plane (``a`` an offset, ``b`` a rotation and
    scale: four real parameters), weighted by ``1 / sigma_fix^2``; the chi-square is
    ``sum |r_i|^2 / sigma_i^2`` over both horizontal axes, with ``2 n - 4`` degrees of freedom.
    With fixes whose stated per-axis sigma is right and whose errors are independent,
    ``chi2 / dof`` is about 1; its square root estimates how much the stated sigmas understate
    the actual scatter [1]_.

    Parameters
    ----------
    p_fix : (n, 2) fix positions [m] (north, east), in any local frame
    p_dr : (n, 2) dead-reckoned positions at the fixes' epochs [m], in the start frame
    sigma_fix : (n,) the fixes' stated horizontal 1-sigma per axis [m]

    Returns
    -------
    dict
        ``chi2_dof``, ``dof``, ``rms_m`` (RMS of the residual per fix, both axes),
        ``rotation_rad`` (``arg b``), ``scale`` (``|b|``).

    References
    ----------
    .. [1] P. R. Bevington, D. K. Robinson, *Data Reduction and Error Analysis for the Physical
           Sciences*, 3rd ed., 2003, sections 6.5 and 11.1.
    """
    p_fix, p_dr = np.asarray(p_fix, float), np.asarray(p_dr, float)
    w = 1.0 / np.asarray(sigma_fix, float) ** 2
    zf = p_fix[:, 0] + 1j * p_fix[:, 1]
    zd = p_dr[:, 0] + 1j * p_dr[:, 1]
    n = len(zf)
    dof = 2 * n - 4
    if n < 3:
        return {"chi2_dof": 1.0, "dof": max(dof, 0), "rms_m": 0.0, "rotation_rad": 0.0, "scale": 1.0}
    # weighted complex linear least squares for (a, b)
    A = np.c_[np.ones(n), zd] * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(A, zf * np.sqrt(w), rcond=None)
    r = zf - (coef[0] + coef[1] * zd)
    chi2 = float(np.sum(w * np.abs(r) ** 2))
    return {"chi2_dof": chi2 / dof, "dof": dof, "rms_m": float(np.sqrt(np.mean(np.abs(r) ** 2))),
            "rotation_rad": float(np.angle(coef[1])), "scale": float(np.abs(coef[1]))}


def anchor_to_reference(traj: Trajectory, origin_lla, reference: Trajectory) -> Trajectory:
    """``traj`` (a local run about ``origin_lla``) moved so that its start lies on the
    reference's position at ``traj.t[0]`` (interpolated): for scoring only, the local frame's
    ENU offsets are kept. Sigmas and extra columns are carried over."""
    import dataclasses

    ref_ned = earth.lla_to_ned(reference.lla, reference.lla[0])
    p0 = np.array([np.interp(traj.t[0], reference.t, ref_ned[:, i]) for i in range(3)])
    start = earth.ned_to_lla(p0[None, :], reference.lla[0])[0]
    ned = earth.lla_to_ned(traj.lla, np.asarray(origin_lla, float))
    return dataclasses.replace(traj, lla=earth.ned_to_lla(ned, start))


def drift_metrics(solution: Trajectory, reference: Trajectory) -> dict:
    """Drift of a run without GNSS against a reference (the start is shared).

    Uses :func:`terranav.analysis.compare.compare` (METRICS.md epochs and horizontal error).

    Returns
    -------
    dict
        ``distance_m`` (reference path length over the solution's span, horizontal),
        ``end_error_m`` (horizontal error at the last reference epoch), ``end_error_pct``
        (of the distance), ``end_sigma_m`` (the filter's stated horizontal 1-sigma there,
        ``sqrt(s_N^2 + s_E^2)``), ``end_error_over_sigma``, ``shape_rms_m`` (horizontal RMS
        after aligning the start point and the initial heading: the solution rotated about
        the start by the angle that minimises the RMS, ``shape_rotation_deg``), and
        ``end_x_odom_m``, ``end_y_odom_m`` when the solution carries odom columns.
    """
    from ..analysis.compare import compare

    e = compare(solution, reference)
    ref_h, sol_h = e.ref_ned[:, :2], e.sol_ned[:, :2]
    distance = float(np.sum(np.hypot(*np.diff(ref_h, axis=0).T)))
    end_error = float(e.e_h[-1])
    out = {"distance_m": distance, "end_error_m": end_error,
           "end_error_pct": 100.0 * end_error / distance if distance > 0 else None,
           "duration_s": float(e.t[-1] - e.t[0])}
    pos_std = e.std.get("pos") if e.std else None
    if pos_std is not None:
        sig = float(np.hypot(pos_std[-1, 0], pos_std[-1, 1]))
        out.update({"end_sigma_m": sig, "end_error_over_sigma": end_error / sig if sig > 0 else None})
    # shape: both paths relative to the solution's start (shared with the reference), the
    # solution rotated about it by the least-squares angle
    p_r = ref_h - ref_h[0]
    p_s = sol_h - sol_h[0]
    zr, zs = p_r[:, 0] + 1j * p_r[:, 1], p_s[:, 0] + 1j * p_s[:, 1]
    theta = float(np.angle(np.sum(zr * np.conj(zs))))
    resid = np.abs(zs * np.exp(1j * theta) - zr)
    out.update({"shape_rms_m": float(np.sqrt(np.mean(resid ** 2))), "shape_rotation_deg": math.degrees(theta),
                "horizontal_rmse_m": float(np.sqrt(np.mean(e.e_h ** 2)))})
    for k in ("x_odom_m", "y_odom_m", "x_enu_m", "y_enu_m"):
        if k in solution.extra:
            out[f"end_{k}"] = float(solution.extra[k][-1])
    # the reference's end relative to its first epoch in the span, east/north
    out.update({"ref_end_x_enu_m": float(p_r[-1, 1]), "ref_end_y_enu_m": float(p_r[-1, 0])})
    return out
