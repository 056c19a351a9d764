"""Plausibility of a run's inputs: the configuration mistakes that let a run finish with
exit 0 and a bad solution -- a gyro in deg/s mapped as rad/s, axes that are not x forward,
y right, z down, an IMU mounted backwards -- found from the data and reported with the
likely fix (issue #17 point 7). Every check needs no reference.

Checks (each returns ``None`` or a :class:`PlausibilityWarning`):

* :func:`check_gravity_axis` -- the mean specific force is gravity, about ``(0, 0, -9.8)``
  m/s^2 in FRD: on another axis or with the wrong sign the axes are not FRD; a magnitude far
  from 9.8 m/s^2 means the accelerometer unit is wrong;
* :func:`check_gyro_at_rest` -- at rest (static intervals of the accelerometer,
  :func:`terranav.core.standstill.detect_static_intervals`) a gyro reads the Earth rate plus
  its bias, at most about 1 deg/s for a MEMS part;
* :func:`check_turn_rates` -- the rate about the vertical, averaged over 1 s, stays within
  what a land vehicle turns (about 1 rad/s), and the heading change it integrates to agrees
  with the GNSS course change while moving (a factor 57.3 is degrees taken as radians);
* :func:`check_course` -- the solution's heading agrees with the GNSS course while moving
  faster than 3 m/s (else the IMU's x axis is not the vehicle's forward axis);
* :func:`check_reinits` -- repeated re-initializations from GNSS: the INS diverged.

References
----------
.. [1] Groves, P. D. (2013). Principles of GNSS, Inertial, and Multisensor Integrated
   Navigation Systems, 2nd ed., sections 4.1 (IMU axes and specific force) and 4.4
   (inertial sensor error magnitudes by grade).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..core import earth
from ..core.standstill import detect_static_intervals
from ..core.units import D2R, G0, RAD2DEG

__all__ = ["PlausibilityWarning", "check_gravity_axis", "check_gyro_at_rest", "check_turn_rates", "check_course",
           "check_reinits", "check_run", "imu_rates"]

#: largest gyro reading at rest [rad/s] that a bias explains (MEMS: up to ~1 deg/s)
MAX_REST_RATE = 3.0 * D2R
#: largest 1 s mean rate about the vertical of a land vehicle [rad/s] (a car at full lock and
#: walking pace turns at ~0.7 rad/s; skid-steer robots turn on the spot at ~1-2 rad/s)
MAX_TURN_RATE = 3.0
#: speed above which the GNSS course is the direction of travel [m/s]
MIN_COURSE_SPEED = 3.0
#: median heading - course difference [deg] above which the heading is wrong
MAX_COURSE_DIFF_DEG = 25.0
#: GNSS re-initializations from which the INS is said to diverge repeatedly
MAX_REINITS = 2


@dataclass
class PlausibilityWarning:
    """One finding: ``check`` (its name), ``message`` (what the data show), ``fix`` (the
    likely cause and what to change), ``value`` (the figure behind it)."""

    check: str
    message: str
    fix: str
    value: float

    def line(self) -> str:
        return f"{self.message}; likely fix: {self.fix}"

    def to_dict(self) -> dict:
        return asdict(self)


def imu_rates(imu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, gyro [rad/s], accel [m/s^2])`` of an :class:`~terranav.core.types.ImuData`
    (increments divided by their intervals)."""
    t = np.asarray(imu.t, dtype=float)
    g, a = np.asarray(imu.gyro, dtype=float), np.asarray(imu.accel, dtype=float)
    if imu.kind == "increment":
        dt = np.diff(t, prepend=t[0] - (t[1] - t[0]) if len(t) > 1 else t[0] - 0.01)
        dt = np.where(dt > 0, dt, np.nan)
        g, a = g / dt[:, None], a / dt[:, None]
    ok = np.isfinite(g).all(axis=1) & np.isfinite(a).all(axis=1)
    return t[ok], g[ok], a[ok]


_AXES = ("x", "y", "z")


def check_gravity_axis(accel: np.ndarray) -> PlausibilityWarning | None:
    """Mean specific force of the whole record against gravity on -z (FRD)."""
    if len(accel) == 0:
        return None
    m = np.nanmean(accel, axis=0)
    g = float(np.linalg.norm(m))
    if not 0.5 * G0 < g < 1.5 * G0:
        return PlausibilityWarning(
            "accel_magnitude", f"the mean specific force is {g:.3g} m/s^2, gravity is 9.81 m/s^2",
            "the accelerometer unit: declare it (units accel_* = \"g\" for values near 1, \"mg\" near 1000)", g)
    j = int(np.argmax(np.abs(m)))
    if j == 2 and m[2] < 0 and -m[2] > 0.8 * g:
        return None
    sign = "+" if m[j] > 0 else "-"
    return PlausibilityWarning(
        "gravity_axis", f"gravity is on the IMU's {sign}{_AXES[j]} axis (mean specific force "
                        f"[{m[0]:.2f}, {m[1]:.2f}, {m[2]:.2f}] m/s^2); in the body frame x forward, y right, z down "
                        "it is on -z",
        "the IMU axes: axes = \"flu\" for x forward, y left, z up, or inputs.imu.rotation_deg "
        "(mount_rpy_deg in a table) for a sensor mounted on its side", float(m[j]))


def check_gyro_at_rest(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> PlausibilityWarning | None:
    """Median gyro magnitude over the static intervals (none found: no verdict)."""
    if len(t) < 50:
        return None
    iv = detect_static_intervals(t, accel, window_s=1.0, min_duration_s=2.0)
    if len(iv) == 0:
        return None
    rates = np.concatenate([np.linalg.norm(gyro[a:b].mean(axis=0))[None] for a, b in iv])
    w = float(np.median(rates))
    if w <= MAX_REST_RATE:
        return None
    secs = float(sum(t[b - 1] - t[a] for a, b in iv))
    return PlausibilityWarning(
        "gyro_at_rest", f"the gyro reads {w:.3g} rad/s ({w * RAD2DEG:.3g} deg/s) at rest ({len(iv)} static "
                        f"intervals, {secs:.0f} s), more than any gyro bias (at most ~1 deg/s)",
        "the gyro unit: values in deg/s declared as rad/s? (units gyro_* = \"deg/s\")", w)


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    if len(x) < n or n < 2:
        return x
    c = np.cumsum(np.concatenate([[0.0], x]))
    return (c[n:] - c[:-n]) / n


#: a course from positions alone: fixes at least this far apart in time [s] ...
COURSE_BASELINE_S = 2.0
#: ... and displacements of at least this many position sigmas (else noise sets the course)
COURSE_MIN_SIGMAS = 5.0


def _course(gnss):
    """(t, course [rad], speed [m/s]) of the GNSS fixes: from their velocity, or from
    position differences over :data:`COURSE_BASELINE_S` (speed 0 where the displacement is
    below :data:`COURSE_MIN_SIGMAS` position sigmas, so noise never makes a course)."""
    if gnss is None or len(gnss) < 3:
        return None
    t = np.asarray(gnss.t, float)
    if gnss.vel_n is not None and np.isfinite(gnss.vel_n[:, :2]).all():
        vn, ve = gnss.vel_n[:, 0], gnss.vel_n[:, 1]
        return t, np.arctan2(ve, vn), np.hypot(vn, ve)
    keep = [0]
    for k in range(1, len(t)):
        if t[k] - t[keep[-1]] >= COURSE_BASELINE_S:
            keep.append(k)
    if len(keep) < 3:
        return None
    keep = np.asarray(keep)
    ne = earth.lla_to_local_ne(gnss.lla[keep], gnss.lla[0])
    d_n, d_e, dt = np.diff(ne[:, 0]), np.diff(ne[:, 1]), np.diff(t[keep])
    sig = 3.0
    if gnss.std_ned is not None and np.isfinite(gnss.std_ned[:, :2]).all():
        sig = float(np.median(np.hypot(gnss.std_ned[:, 0], gnss.std_ned[:, 1])))
    step = np.hypot(d_n, d_e)
    speed = np.where(step > COURSE_MIN_SIGMAS * sig, step / dt, 0.0)
    return 0.5 * (t[keep][1:] + t[keep][:-1]), np.arctan2(d_e, d_n), speed


def _turn_ratio(t, w_v, gnss, window_s: float = 5.0) -> float | None:
    """Least-squares slope of the gyro's heading change on the GNSS course change over
    ``window_s`` windows while moving (1 for a right gyro unit; ``None`` when the drive
    turns too little to tell)."""
    c = _course(gnss)
    if c is None:
        return None
    tg, course, speed = c
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (w_v[1:] + w_v[:-1]) * np.diff(t))])
    idx = np.flatnonzero((speed > MIN_COURSE_SPEED) & (tg >= t[0]) & (tg <= t[-1]))
    if len(idx) < 3:
        return None
    step = max(1, int(round(window_s / float(np.median(np.diff(tg))))))
    d_imu, d_course = [], []
    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        if len(run) <= step:
            continue
        cu = np.unwrap(course[run])
        ps = np.interp(tg[run], t, psi)
        d_imu.append(ps[step:] - ps[:-step])
        d_course.append(cu[step:] - cu[:-step])
    if not d_course:
        return None
    a, b = np.concatenate(d_imu), np.concatenate(d_course)
    if np.sum(np.abs(b)) < 4.0 * np.pi / 9.0 * step:      # less than ~80 deg of turning in all
        return None
    return float(np.sum(a * b) / np.sum(b * b))


def check_turn_rates(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray, gnss=None) -> PlausibilityWarning | None:
    """Rate about the vertical (the mean gravity direction): its 1 s means against
    :data:`MAX_TURN_RATE`, and its integral against the GNSS course change while moving."""
    if len(t) < 10:
        return None
    m = np.nanmean(accel, axis=0)
    down_b = -m / max(np.linalg.norm(m), 1e-9)
    w_v = gyro @ down_b
    dt = float(np.median(np.diff(t)))
    n = max(int(round(1.0 / dt)), 1) if dt > 0 else 1
    peak = float(np.max(np.abs(_moving_mean(w_v, n))))
    ratio = _turn_ratio(t, w_v, gnss)
    fix = "the gyro unit: values in deg/s declared as rad/s? (units gyro_* = \"deg/s\")"
    if ratio is not None and ratio > 5.0:
        return PlausibilityWarning(
            "turn_rate", f"the gyro turns {ratio:.3g} times as far as the GNSS course while moving "
                         f"(1 s peak {peak:.3g} rad/s about the vertical)", fix, ratio)
    if ratio is not None and ratio < -0.5:
        return PlausibilityWarning(
            "turn_rate", f"the gyro turns the other way than the GNSS course (ratio {ratio:.3g})",
            "the IMU axes: z up declared as down? (axes = \"flu\", or inputs.imu.rotation_deg)", ratio)
    if ratio is not None and abs(ratio) < 0.2:
        return PlausibilityWarning(
            "turn_rate", f"the gyro turns {ratio:.3g} times as far as the GNSS course while moving",
            "the gyro unit: values in rad/s declared as deg/s? (units gyro_* = \"rad/s\")", ratio)
    if peak > MAX_TURN_RATE:
        return PlausibilityWarning(
            "turn_rate", f"the rate about the vertical reaches {peak:.3g} rad/s ({peak * RAD2DEG:.0f} deg/s) over "
                         "1 s, more than a land vehicle turns (~1 rad/s)", fix, peak)
    return None


def check_course(solution, gnss) -> PlausibilityWarning | None:
    """Median |heading - GNSS course| at the fixes faster than :data:`MIN_COURSE_SPEED`
    (driving backwards counts as agreement)."""
    c = _course(gnss)
    if c is None or solution is None or len(solution) < 2:
        return None
    tg, course, speed = c
    sel = (speed > MIN_COURSE_SPEED) & (tg >= solution.t[0]) & (tg <= solution.t[-1])
    if sel.sum() < 5:
        return None
    yaw = np.interp(tg[sel], solution.t, np.unwrap(solution.rpy[:, 2]))
    d = np.abs(np.angle(np.exp(1j * (yaw - course[sel])))) * RAD2DEG
    d = np.minimum(d, 180.0 - d)          # reversing: heading and course 180 deg apart
    med = float(np.median(d))
    if med <= MAX_COURSE_DIFF_DEG:
        return None
    return PlausibilityWarning(
        "course", f"the solution's heading differs from the GNSS course by {med:.0f} deg (median over "
                  f"{int(sel.sum())} fixes above {MIN_COURSE_SPEED:g} m/s)",
        "the IMU's x axis is not the vehicle's forward axis: inputs.imu.rotation_deg (table: axes, "
        "mount_rpy_deg), or odometer.mounting_pitch_yaw_deg", med)


def check_reinits(filter_health: dict | None) -> PlausibilityWarning | None:
    """More than :data:`MAX_REINITS` re-initializations from GNSS."""
    n = int((filter_health or {}).get("reinit_gnss", 0))
    if n <= MAX_REINITS:
        return None
    return PlausibilityWarning(
        "reinit", f"the filter was re-initialized from GNSS {n} times: the INS diverged again and again",
        "the IMU data or model: the units and axes of the IMU (see the other warnings), or [imu] noise values "
        "far too small for the sensor", float(n))


def check_run(imu=None, gnss=None, solution=None, filter_health=None) -> list[PlausibilityWarning]:
    """Every check that the given streams allow, in the order of the module docstring."""
    out = []
    if imu is not None and len(imu) >= 2:
        t, g, a = imu_rates(imu)
        out += [check_gravity_axis(a), check_gyro_at_rest(t, g, a), check_turn_rates(t, g, a, gnss)]
    out += [check_course(solution, gnss), check_reinits(filter_health)]
    return [w for w in out if w is not None]
