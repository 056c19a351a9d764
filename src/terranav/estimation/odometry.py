"""Wheel odometry: encoder ticks to speed, axle speed and yaw rate from the wheels, and
2-D dead reckoning with the differential-drive and bicycle (steered-wheel) models
(SEED-SPEC section 8).

Frames and signs. Positions are local north/east metres; the heading ``psi`` is the
yaw of the vehicle x axis, clockwise from north (NED, z down), so a right turn has a
positive yaw rate. The thesis writes the same models in an x/y plane with the angle
counter-clockwise; with ``x = north``, ``y = east`` and ``psi`` clockwise the equations
are the same (``x += u cos psi dt``, ``y += u sin psi dt``). Consequences for the wheel
models in NED: a faster *left* wheel turns the vehicle right, so the yaw rate is
``(v_L - v_R) / track_width``; a positive steering angle ``delta`` steers right.

Models
------
* Differential drive: ``u = (v_R + v_L) / 2``, ``w = (v_L - v_R) / b`` (``b`` = track
  width; the thesis' ``r (w_R - w_L) / (2 d)`` with ``d = b / 2``, counter-clockwise).
* Rear-wheel bicycle odometry (speed measured at the rear axle centre): ``x' = v cos
  psi``, ``y' = v sin psi``, ``psi' = v tan(delta) / L``.
* Front-wheel bicycle odometry (speed measured along the steered front wheel):
  ``x' = v cos(delta) cos psi``, ``y' = v cos(delta) sin psi``, ``psi' = v sin(delta) / L``
  (reference point: rear axle centre).
* Steering is limited to ``|delta| <= delta_max < pi/2``; the minimum turn radius is
  ``L / tan(delta_max)``.
* Heading may come from the IMU z gyro instead: ``psi_{k+1} = psi_k + w_z T`` (the
  gyro rotated to the local vertical with the roll and pitch of the start, Earth rate
  neglected).

Integration is the exact arc for piecewise-constant speed and yaw rate (midpoint
heading), which reduces to the thesis' Euler steps for small ``w T``.

References
----------
.. [1] SEED-SPEC section 8 (thesis section 1.3).
.. [2] S. Thrun, W. Burgard, D. Fox, *Probabilistic Robotics*, MIT Press, 2005, ch. 5.
.. [3] R. Siegwart, I. Nourbakhsh, *Introduction to Autonomous Mobile Robots*, MIT
       Press, 2004, section 3.2 (kinematic models).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import rotation
from ..core.earth import local_ne_to_lla
from ..core.exceptions import InputError
from ..core.types import ImuData, OdometerData, Trajectory

__all__ = ["meters_per_tick", "ticks_to_speed", "speed_from_poses", "axle_speed", "wheel_yaw_rate", "gyro_yaw_rate",
           "DeadReckoning", "dead_reckon", "differential_drive", "bicycle", "min_turn_radius",
           "odometry_navigator"]


def meters_per_tick(ticks_per_rev: float, wheel_radius_m: float) -> float:
    """Distance per encoder tick [m]: wheel perimeter ``2 pi r`` over the ticks per revolution."""
    if not (ticks_per_rev > 0 and wheel_radius_m > 0):
        raise InputError("ticks per revolution and wheel radius must be > 0", field="ticks_per_rev")
    return 2.0 * np.pi * float(wheel_radius_m) / float(ticks_per_rev)


def ticks_to_speed(t, ticks, meters_per_tick_m: float | None = None, *, ticks_per_rev=None,
                   wheel_radius_m=None, stamp: str = "end"):
    """Wheel speed from cumulative encoder counts: ``v = dticks * METERS_PER_TICK / T``.

    Parameters
    ----------
    t : (N,) increasing sample times [s].
    ticks : (N,) or (N, W) cumulative counts (one column per wheel; counter wrap-around
        must be removed before).
    meters_per_tick_m : float or (W,), optional
        Distance per tick [m]; otherwise from ``ticks_per_rev`` and ``wheel_radius_m``
        (scalars or one per wheel).
    stamp : "end" or "mid"
        Each speed is the mean over ``(t[k-1], t[k]]``; it is stamped at the interval end
        (as a wheel-speed sensor reports it; it then lags by ``T / 2``) or at its middle.

    Returns
    -------
    t_out : (N-1,), speed : (N-1,) or (N-1, W) [m/s]
    """
    t = np.asarray(t, float)
    k = np.asarray(ticks, float)
    if k.shape[0] != t.shape[0] or t.ndim != 1 or len(t) < 2:
        raise InputError(f"ticks ({k.shape}) must have one row per time stamp ({t.shape}), N >= 2",
                         field="ticks")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("time stamps must increase", field="t", line=int(np.argmax(dt <= 0)) + 2)
    if meters_per_tick_m is None:
        if ticks_per_rev is None or wheel_radius_m is None:
            raise InputError("give meters_per_tick_m or ticks_per_rev and wheel_radius_m", field="meters_per_tick")
        tpr = np.asarray(ticks_per_rev, float)
        r = np.asarray(wheel_radius_m, float)
        if np.any(tpr <= 0) or np.any(r <= 0):
            raise InputError("ticks per revolution and wheel radius must be > 0", field="ticks_per_rev")
        mpt = 2.0 * np.pi * r / tpr
    else:
        mpt = np.asarray(meters_per_tick_m, float)
        if np.any(mpt <= 0):
            raise InputError("meters per tick must be > 0", field="meters_per_tick")
    dk = np.diff(k, axis=0)
    v = dk * mpt / (dt if k.ndim == 1 else dt[:, None])
    if stamp == "end":
        to = t[1:]
    elif stamp == "mid":
        to = 0.5 * (t[1:] + t[:-1])
    else:
        raise InputError(f"stamp must be 'end' or 'mid', got {stamp!r}", field="stamp")
    return to, v


def speed_from_poses(t, x, y, yaw):
    """Forward speed from successive 2-D odometry poses (e.g. a wheel-odometry topic's
    integrated pose): the displacement between poses projected on the mid-interval
    heading, over the interval, stamped at the interval middle.

    Useful when an odometry message's twist is filtered (a rolling mean lags) while its
    pose is integrated at the sensor rate. ``x, y`` [m] in any planar frame with ``yaw``
    [rad] counter-clockwise from its x axis (ROS ``odom``); returns ``(t_mid, speed)``,
    length N-1, signed (negative when reversing).
    """
    t = np.asarray(t, float)
    x, y, yaw = (np.asarray(a, float) for a in (x, y, yaw))
    if not (len(t) == len(x) == len(y) == len(yaw)) or len(t) < 2:
        raise InputError("t, x, y, yaw must have the same length >= 2", field="poses")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("time stamps must increase", field="t", line=int(np.argmax(dt <= 0)) + 2)
    yu = np.unwrap(yaw)
    mid = yu[:-1] + 0.5 * np.diff(yu)
    v = (np.diff(x) * np.cos(mid) + np.diff(y) * np.sin(mid)) / dt
    return 0.5 * (t[1:] + t[:-1]), v


def axle_speed(v_left, v_right):
    """Speed of the axle centre: the mean of the left and right wheel speeds [m/s]."""
    return 0.5 * (np.asarray(v_left, float) + np.asarray(v_right, float))


def wheel_yaw_rate(v_left, v_right, track_width_m: float):
    """Yaw rate about the down axis [rad/s] from the wheel-speed difference,
    ``(v_L - v_R) / b`` (a faster left wheel turns right: positive in NED)."""
    if not track_width_m > 0:
        raise InputError("track width must be > 0", field="track_width")
    return (np.asarray(v_left, float) - np.asarray(v_right, float)) / float(track_width_m)


def gyro_yaw_rate(imu: ImuData, rpy0=None, C_vb=None) -> np.ndarray:
    """Yaw rate about the local vertical [rad/s] at the IMU epochs from the IMU gyros.

    The rates (``imu.gyro`` / dt for increments) are rotated into the vehicle frame
    (``C_vb``, default identity) and to the local level with the start roll and pitch
    ``rpy0`` (default level): the down component of ``C_bn0 w``. The Earth rate is
    neglected (it is below the bias of the gyros this is used with).
    """
    w = np.asarray(imu.gyro, float)
    if imu.kind == "increment":
        dt = np.diff(imu.t, prepend=imu.t[0] - imu.dt_median)
        dt[dt <= 0] = imu.dt_median
        w = w / dt[:, None]
    if C_vb is not None:
        w = w @ np.asarray(C_vb, float).T
    if rpy0 is not None:
        r = np.asarray(rpy0, float)
        C0 = rotation.euler_to_dcm([r[0], r[1], 0.0])
        w = w @ C0.T
    return w[:, 2]


@dataclass
class DeadReckoning:
    """A 2-D dead-reckoned path.

    Attributes
    ----------
    t : (N,) [s]; north, east : (N,) [m] of the reference point from the start;
    heading : (N,) [rad] clockwise from north; speed : (N,) forward speed [m/s];
    yaw_rate : (N,) [rad/s]; model : str.
    """

    t: np.ndarray
    north: np.ndarray
    east: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    model: str = ""

    def trajectory(self, lla0, time_base: str = "", source: str | None = None, h=None) -> Trajectory:
        """As a :class:`Trajectory` (start at ``lla0`` [rad, rad, m]; height held or ``h``;
        roll and pitch zero, yaw = heading; horizontal velocity from speed and heading)."""
        lla0 = np.asarray(lla0, float)
        ne = np.column_stack([self.north, self.east, np.zeros_like(self.north)])
        lla = local_ne_to_lla(ne, lla0)
        if h is not None:
            lla[:, 2] = h
        v = np.column_stack([self.speed * np.cos(self.heading), self.speed * np.sin(self.heading),
                             np.zeros_like(self.speed)])
        rpy = np.column_stack([np.zeros_like(self.heading), np.zeros_like(self.heading),
                               rotation.wrap_angle(self.heading)])
        return Trajectory(self.t, lla, v, rpy, source=source or f"odometry ({self.model})", time_base=time_base)


def dead_reckon(t, speed, yaw_rate, heading0: float = 0.0, north0: float = 0.0, east0: float = 0.0,
                model: str = "") -> DeadReckoning:
    """Integrate forward speed and yaw rate (both at the epochs ``t``, held constant over
    each interval at the mean of its end values) into a north/east path: exact arcs,
    ``psi_{k+1} = psi_k + w T``, displacement ``u T`` along the mid-interval heading
    scaled by ``sinc(w T / 2)``."""
    t = np.asarray(t, float)
    v = np.broadcast_to(np.asarray(speed, float), t.shape)
    w = np.broadcast_to(np.asarray(yaw_rate, float), t.shape)
    if t.ndim != 1 or len(t) < 2:
        raise InputError("dead reckoning needs at least two epochs", field="t")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InputError("time stamps must increase", field="t", line=int(np.argmax(dt <= 0)) + 2)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
        raise InputError("speed and yaw rate must be finite", field="speed")
    vm = 0.5 * (v[1:] + v[:-1])
    wm = 0.5 * (w[1:] + w[:-1])
    dpsi = wm * dt
    psi = heading0 + np.concatenate([[0.0], np.cumsum(dpsi)])
    mid = psi[:-1] + 0.5 * dpsi
    ds = vm * dt * np.sinc(dpsi / (2.0 * np.pi))  # np.sinc(x) = sin(pi x)/(pi x)
    n = north0 + np.concatenate([[0.0], np.cumsum(ds * np.cos(mid))])
    e = east0 + np.concatenate([[0.0], np.cumsum(ds * np.sin(mid))])
    return DeadReckoning(t, n, e, psi, np.array(v), np.array(w), model)


def differential_drive(t, v_left, v_right, track_width_m: float, heading0: float = 0.0, *,
                       yaw_rate=None) -> DeadReckoning:
    """Differential-drive dead reckoning from the left and right wheel speeds [m/s].

    ``yaw_rate`` [rad/s] at ``t`` (e.g. :func:`gyro_yaw_rate` interpolated) replaces the
    wheel yaw rate (heading from the IMU z gyro)."""
    u = axle_speed(v_left, v_right)
    w = wheel_yaw_rate(v_left, v_right, track_width_m) if yaw_rate is None else np.asarray(yaw_rate, float)
    return dead_reckon(t, u, w, heading0, model="differential drive" + (" + gyro heading" if yaw_rate is not None
                                                                         else ""))


def bicycle(t, speed, steering_rad, wheelbase_m: float, heading0: float = 0.0, *, odometry: str = "rear",
            max_steering_rad: float = np.radians(35.0), yaw_rate=None) -> DeadReckoning:
    """Bicycle-model dead reckoning (tricycle / car with a steered front wheel).

    Parameters
    ----------
    t : (N,) [s]
    speed : (N,) measured wheel speed [m/s]: of the rear axle (``odometry="rear"``) or of
        the steered front wheel along its own direction (``"front"``).
    steering_rad : (N,) steering angle of the front wheel [rad], positive right; clipped
        to ``+-max_steering_rad`` (the number clipped is in ``model``).
    wheelbase_m : L [m].
    yaw_rate : optional (N,) [rad/s] replacing the kinematic yaw rate (IMU heading).

    Returns
    -------
    DeadReckoning of the rear-axle centre.
    """
    if not wheelbase_m > 0:
        raise InputError("wheelbase must be > 0", field="wheelbase")
    if not 0 < max_steering_rad < np.pi / 2:
        raise InputError("max steering angle must be in (0, pi/2)", field="max_steering")
    d = np.asarray(steering_rad, float)
    n_clip = int(np.sum(np.abs(d) > max_steering_rad))
    d = np.clip(d, -max_steering_rad, max_steering_rad)
    v = np.asarray(speed, float)
    if odometry == "rear":
        u = v
        w = v * np.tan(d) / wheelbase_m
    elif odometry == "front":
        u = v * np.cos(d)
        w = v * np.sin(d) / wheelbase_m
    else:
        raise InputError(f"odometry must be 'rear' or 'front', got {odometry!r}", field="odometry")
    if yaw_rate is not None:
        w = np.asarray(yaw_rate, float)
    label = f"bicycle, {odometry}-wheel odometry" + (" + gyro heading" if yaw_rate is not None else "")
    if n_clip:
        label += f" ({n_clip} steering samples clipped to +-{np.degrees(max_steering_rad):.1f} deg)"
    return dead_reckon(t, u, w, heading0, model=label)


def min_turn_radius(wheelbase_m: float, max_steering_rad: float) -> float:
    """Minimum turn radius of the rear-axle centre, ``L / tan(delta_max)`` [m]."""
    return float(wheelbase_m) / np.tan(float(max_steering_rad))


def odometry_navigator(imu: ImuData, odometer: OdometerData, nav0, *, C_vb=None, gyro_bias_z: float = 0.0,
                       source: str = "odometry only (wheel speed + z-gyro heading)") -> Trajectory:
    """Standalone odometry navigator with the IMU z-gyro heading (the "odometry only"
    baseline): speed = odometer interpolated to the IMU epochs up to its end, yaw rate
    = :func:`gyro_yaw_rate` with the start roll/pitch of ``nav0`` (minus
    ``gyro_bias_z``), heading and position from ``nav0``; height held.

    ``nav0`` is the IMU's navigation state; with a mounting ``C_vb`` the start heading
    is that of the vehicle axis.
    """
    nav0 = np.asarray(nav0, float)
    rpy0 = rotation.quat_to_euler(nav0[6:10][None, :])[0]
    C_bn0 = rotation.euler_to_dcm(rpy0)
    C_vb_ = np.eye(3) if C_vb is None else np.asarray(C_vb, float)
    C_vn0 = C_bn0 @ C_vb_.T  # vehicle -> n
    rpy_v = rotation.dcm_to_euler(C_vn0)
    # from the start state at imu.t[0] (the speed before the first odometer sample is
    # that sample's) to the last odometer sample
    m = imu.t <= odometer.t[-1]
    if m.sum() < 2 or odometer.t[-1] < imu.t[0]:
        raise InputError("the odometer does not overlap the IMU record", odometer.source, field="time")
    w_all = (np.asarray(imu.gyro, float) if imu.kind == "rate" else
             imu.gyro / np.maximum(np.diff(imu.t, prepend=imu.t[0] - imu.dt_median), 1e-9)[:, None])
    w_n = w_all @ C_bn0.T  # rotated to the start's local level (yaw cancels for the down component)
    t = imu.t[m]
    w = w_n[m, 2] - gyro_bias_z
    v = np.interp(t, odometer.t, odometer.speed)
    dr = dead_reckon(t, v, w, heading0=float(rpy_v[2]), model="wheel speed + z-gyro heading")
    return dr.trajectory(nav0[0:3], time_base=imu.time_base, source=source)
