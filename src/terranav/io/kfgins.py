"""Text formats of the C++ reference tool KF-GINS, as used in ``shared/bench`` (FORMAT.md).

All files are whitespace-separated ASCII, one record per line, no header; time is GPS
seconds of week. Angles in the files are degrees (converted to radians here), the body
frame is FRD and the navigation frame NED, as in terranav.

=======================  =====  ===================================================================
file                     cols   content
=======================  =====  ===================================================================
IMU (``imu.txt``)        7      t, angle increments x y z [rad], velocity increments x y z [m/s]
GNSS (``gnss.txt``)      7      t, lat [deg], lon [deg], h [m], std north, east, down [m]
nav (``truth.nav``,      11     GPS week, t, lat, lon [deg], h [m], vN, vE, vD [m/s],
``KF_GINS_Navresult``)          roll, pitch, yaw [deg]
IMU errors               12/13  [t,] gyro bias x y z [deg/h], accel bias [mGal], gyro scale [ppm],
(``KF_GINS_IMU_ERR``,           accel scale [ppm]; ``#`` comment lines allowed
``truth_imuerr.txt``)
=======================  =====  ===================================================================

Readers return ``(data, ReadReport)``. Writers are atomic (temporary file in the target
folder, then ``os.replace``).
"""

from __future__ import annotations

import numpy as np

from ..core.exceptions import InputError
from ..core.types import GnssData, ImuData, Trajectory
from ._common import ReadReport, atomic_open, check_increasing, check_range, read_table, report_gaps
from ..core.units import D2R, DEG_PER_H, MGAL, PPM  # noqa: F401  (unit constants, kept as kfgins.*)


TIME_BASE = "GPS seconds of week"

IMU_FIELDS = ("time", "dtheta_x", "dtheta_y", "dtheta_z", "dvel_x", "dvel_y", "dvel_z")
GNSS_FIELDS = ("time", "lat", "lon", "height", "std_north", "std_east", "std_down")
NAV_FIELDS = ("week", "time", "lat", "lon", "height", "vn", "ve", "vd", "roll", "pitch", "yaw")
IMUERR_FIELDS = ("gyro_bias_x", "gyro_bias_y", "gyro_bias_z", "accel_bias_x", "accel_bias_y", "accel_bias_z",
                 "gyro_scale_x", "gyro_scale_y", "gyro_scale_z", "accel_scale_x", "accel_scale_y", "accel_scale_z")


def _check_tow(t, src, first):
    check_range(t, 0.0, 7 * 86400.0 + 1.0, "time", src, first, "GPS seconds of week")
    check_increasing(t, src, first)


def read_imu(path, *, text=None) -> tuple[ImuData, ReadReport]:
    """KF-GINS IMU increments file -> ``ImuData(kind="increment")``.

    Checks: 7 numeric finite fields per line; time within a GPS week and strictly
    increasing; per-row increments plausible for the row's interval (|dtheta| <= 35 rad/s
    * dt, i.e. not degrees; |dv| <= 160 m/s^2 * dt, i.e. not m/s^2 rates); gaps reported.
    Row 0's increments cover the interval before the first time stamp (FORMAT.md).
    """
    v, first, src = read_table(path, IMU_FIELDS, sep=None, header=False, text=text, min_rows=2)
    return imu_from_table(v, first, src)


def imu_from_table(v, first: int, src: str) -> tuple[ImuData, ReadReport]:
    """:func:`read_imu` after parsing: the checks and the conversion of the values ``v``
    (N, 7) whose row 0 is line ``first`` of ``src`` (:mod:`terranav.io.blocks`)."""
    t = v[:, 0]
    _check_tow(t, src, first)
    dt = np.diff(t)
    dt = np.concatenate([[dt[0]], dt])
    for cols, lim, name, hint in (((1, 2, 3), 35.0, "dtheta", "rad per interval; degrees?"),
                                  ((4, 5, 6), 160.0, "dvel", "m/s per interval; a rate in m/s^2?")):
        mag = np.abs(v[:, cols]).max(axis=1)
        bad = mag > lim * dt
        if bad.any():
            r = int(np.argmax(bad))
            j = cols[int(np.argmax(np.abs(v[r, cols])))]
            raise InputError(f"increment {v[r, j]!r} too large for dt = {dt[r]:.4g} s ({hint})", src,
                             line=first + r, field=IMU_FIELDS[j])
    rep = ReadReport(src, n_read=len(t), n_returned=len(t))
    report_gaps(t, rep, first_line=first)
    rep.note(f"time base: {TIME_BASE}; increments over (t[k-1], t[k]]")
    imu = ImuData(t, v[:, 1:4], v[:, 4:7], kind="increment", source=src, time_base=TIME_BASE)
    return imu, rep


def read_gnss(path, *, text=None) -> tuple[GnssData, ReadReport]:
    """KF-GINS GNSS position file (7 columns) -> ``GnssData`` (lat/lon in rad, std_ned in m).

    Checks: 7 numeric finite fields; time within a week, strictly increasing; lat in
    [-90, 90] and lon in [-180, 360] degrees; height in [-1000, 1e5] m; std > 0 and < 1e5 m.
    """
    v, first, src = read_table(path, GNSS_FIELDS, sep=None, header=False, text=text, min_rows=1)
    return gnss_from_table(v, first, src)


def gnss_from_table(v, first: int, src: str) -> tuple[GnssData, ReadReport]:
    """:func:`read_gnss` after parsing: the checks and the conversion of the values ``v``
    (N, 7) whose row 0 is line ``first`` of ``src`` (:mod:`terranav.io.blocks`)."""
    _check_tow(v[:, 0], src, first)
    check_range(v[:, 1], -90.0, 90.0, "lat", src, first, "degrees")
    check_range(v[:, 2], -180.0, 360.0, "lon", src, first, "degrees")
    check_range(v[:, 3], -1000.0, 1e5, "height", src, first, "m")
    for j in (4, 5, 6):
        bad = ~(v[:, j] > 0) | (v[:, j] > 1e5)
        if bad.any():
            r = int(np.argmax(bad))
            raise InputError(f"standard deviation {v[r, j]!r} must be > 0 and < 1e5 m", src, line=first + r,
                             field=GNSS_FIELDS[j])
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    report_gaps(v[:, 0], rep, first_line=first)
    rep.note(f"time base: {TIME_BASE}; positions of the antenna")
    lla = np.column_stack([v[:, 1] * D2R, np.deg2rad(np.where(v[:, 2] > 180.0, v[:, 2] - 360.0, v[:, 2])), v[:, 3]])
    return GnssData(v[:, 0], lla, v[:, 4:7].copy(), source=src, time_base=TIME_BASE), rep


def read_nav(path, *, text=None) -> tuple[Trajectory, ReadReport]:
    """KF-GINS navigation result / ``truth.nav`` (11 columns) -> ``Trajectory``.

    Checks: 11 numeric finite fields; week >= 0 integer; time within a week, strictly
    increasing; lat/lon in degrees; |v| < 1000 m/s; roll in [-180, 180], pitch in
    [-90, 90], yaw in [-180, 360] degrees. ``extra["week"]`` keeps the week column.
    """
    v, first, src = read_table(path, NAV_FIELDS, sep=None, header=False, text=text, min_rows=1)
    return nav_from_table(v, first, src)


def nav_from_table(v, first: int, src: str) -> tuple[Trajectory, ReadReport]:
    """:func:`read_nav` after parsing: the checks and the conversion of the values ``v``
    (N, 11) whose row 0 is line ``first`` of ``src`` (:mod:`terranav.io.blocks`)."""
    check_range(v[:, 0], 0.0, 1e5, "week", src, first)
    if np.any(v[:, 0] != np.round(v[:, 0])):
        r = int(np.argmax(v[:, 0] != np.round(v[:, 0])))
        raise InputError(f"GPS week must be an integer, got {v[r, 0]!r}", src, line=first + r, field="week")
    _check_tow(v[:, 1], src, first)
    check_range(v[:, 2], -90.0, 90.0, "lat", src, first, "degrees")
    check_range(v[:, 3], -180.0, 360.0, "lon", src, first, "degrees")
    check_range(v[:, 4], -1000.0, 1e5, "height", src, first, "m")
    for j in (5, 6, 7):
        check_range(v[:, j], -1000.0, 1000.0, NAV_FIELDS[j], src, first, "m/s")
    check_range(v[:, 8], -180.0, 180.0, "roll", src, first, "degrees")
    check_range(v[:, 9], -90.0, 90.0, "pitch", src, first, "degrees")
    check_range(v[:, 10], -180.0, 360.0, "yaw", src, first, "degrees")
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    report_gaps(v[:, 1], rep, first_line=first)
    rep.note(f"time base: {TIME_BASE}")
    lon = np.where(v[:, 3] > 180.0, v[:, 3] - 360.0, v[:, 3])
    yaw = np.where(v[:, 10] > 180.0, v[:, 10] - 360.0, v[:, 10])
    traj = Trajectory(v[:, 1], np.column_stack([v[:, 2] * D2R, lon * D2R, v[:, 4]]), v[:, 5:8].copy(),
                      np.column_stack([v[:, 8], v[:, 9], yaw]) * D2R, source=src, time_base=TIME_BASE,
                      extra={"week": v[:, 0].copy()})
    return traj, rep


def write_nav(path, traj: Trajectory, week: int | None = None) -> None:
    """Write a Trajectory as an 11-column KF-GINS nav file (atomically).

    ``week`` overrides ``traj.extra["week"]`` (default 0, as KF-GINS writes). Without
    either, UNIX (UTC) time -- a ``time_base`` saying so, or, with no ``time_base``
    (solution.csv), stamps after 2000-01-01 -- is written as GPS week and seconds of
    week (leap seconds applied, :func:`terranav.core.timebase.unix_to_gps`); other stamps
    beyond one week are refused (they are no seconds of week). Yaw is written in
    [0, 360) degrees, the formats follow ``truth.nav``.
    """
    from ..core import timebase

    n = len(traj)
    t = np.asarray(traj.t, dtype=np.float64)
    if week is not None:
        wk = np.full(n, int(week))
    elif "week" in traj.extra:
        wk = np.asarray(traj.extra["week"]).astype(np.int64)
    elif n and np.all(np.isfinite(t)) and timebase.is_unix_utc(traj.time_base or "unix", t):
        wk, t = timebase.unix_to_gps(t)
    else:
        wk = np.zeros(n, dtype=np.int64)
        if n and np.nanmax(t) > 7 * 86400.0 + 1.0:
            raise InputError(f"time {float(np.nanmax(t))!r} s is no GPS second of week and not UNIX time "
                             f"(time base {traj.time_base or 'unknown'!r}); a KF-GINS .nav file needs GPS time",
                             traj.source, field="time")
    for name, a in (("time", traj.t), ("lla", traj.lla), ("v_n", traj.v_n), ("rpy", traj.rpy)):
        if not np.all(np.isfinite(a)):
            r = int(np.argmax(~np.isfinite(np.asarray(a).reshape(n, -1)).any(axis=1)))
            raise InputError("non-finite value cannot be written", traj.source, line=r + 1, field=name)
    from .writers import check_written_times

    check_written_times(t, 4, traj.source)
    yaw = np.mod(np.degrees(traj.rpy[:, 2]), 360.0)
    yaw = np.where(yaw >= 360.0, 0.0, yaw)
    lat, lon = np.degrees(traj.lla[:, 0]), np.degrees(traj.lla[:, 1])
    roll, pitch = np.degrees(traj.rpy[:, 0]), np.degrees(traj.rpy[:, 1])
    with atomic_open(path) as f:
        for k in range(n):
            f.write("%d %.4f %.11f %.11f %.4f %.6f %.6f %.6f %.8f %.8f %.8f\n" % (
                wk[k], t[k], lat[k], lon[k], traj.lla[k, 2], traj.v_n[k, 0], traj.v_n[k, 1], traj.v_n[k, 2],
                roll[k], pitch[k], yaw[k]))


def read_imu_errors(path, *, text=None) -> tuple[dict, ReadReport]:
    """KF-GINS IMU error file (``KF_GINS_IMU_ERR.txt``: 13 columns with time; or
    ``truth_imuerr.txt``: 12 columns without) -> dict of SI arrays.

    Returns ``{"t": (N,) or None, "gyro_bias": (N,3) rad/s, "accel_bias": (N,3) m/s^2,
    "gyro_scale": (N,3), "accel_scale": (N,3)}`` (scales as fractions). ``#`` lines are comments.
    """
    from ._common import read_text

    txt, src = read_text(path, text)
    data_lines = [ln for ln in txt.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not data_lines:
        raise InputError("empty file: no data lines", src, line=1)
    ncol = len(data_lines[0].split())
    if ncol not in (12, 13):
        first_data = next(i for i, ln in enumerate(txt.splitlines(), 1) if ln.strip() and not ln.lstrip().startswith("#"))
        raise InputError(f"expected 12 or 13 fields, found {ncol}", src, line=first_data)
    names = (("time",) if ncol == 13 else ()) + IMUERR_FIELDS
    v, first, src = read_table(path, names, sep=None, header=False, comment="#", text=txt)
    t = None
    if ncol == 13:
        t = v[:, 0]
        _check_tow(t, src, first)
        v = v[:, 1:]
    for j, (lim, hint) in enumerate([(1e5, "deg/h")] * 3 + [(1e6, "mGal")] * 3 + [(1e6, "ppm")] * 6):
        check_range(v[:, j], -lim, lim, IMUERR_FIELDS[j], src, first, hint)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    rep.note("converted from deg/h, mGal, ppm to rad/s, m/s^2 and fractions")
    return {"t": t, "gyro_bias": v[:, 0:3] * DEG_PER_H, "accel_bias": v[:, 3:6] * MGAL,
            "gyro_scale": v[:, 6:9] * PPM, "accel_scale": v[:, 9:12] * PPM}, rep
