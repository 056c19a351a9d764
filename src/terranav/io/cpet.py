"""CPET planetary-analogue rover, Run 3 (``shared/data/cpet_planetary_rover_run3``; via NaveGo).

Read the folder's PROVENANCE.md first; the points that matter here:

* ``imu.csv`` (200 Hz): body x-forward, y-right, z-down (at rest f ~ [0.30, 0.16, -9.80]).
  **Its time base was rebuilt by NaveGo** as a uniform grid ``t_rel_s`` starting at 0 at the
  first sample; the true time stamps are lost and the absolute start is not in the files.
  :func:`read_imu` returns ``t_rel_s`` unless ``t0_unix`` is given. The cross-correlation
  estimate of the provenance, ``IMU_T0_UNIX_ESTIMATE = 1536097406.15`` (``t0_unix="estimate"``),
  puts the IMU on the UNIX time base of the GPS and ground truth. It is an estimate (about
  +-0.1 s), and the uniform grid cannot represent the real sampling jitter; the report says so.
* ``gps.csv`` (~20 Hz): the rover's own receiver, UNIX time. No accuracy column: ``std_ned``
  is a configured default.
* ``ground_truth_pose.csv`` (~2.2 Hz): pose of ``base_link`` (x-fwd, y-left, z-up, presumably)
  in the UTM zone 18T "world" frame (ENU-like, but its y axis is **grid** north). The
  quaternion is ROS order (x, y, z, w). Attitude is converted to NED/FRD with the meridian
  convergence ``gamma`` removed: ``C_bn = T_ned_enu Rz(-gamma) R_grid S_flu_frd`` with
  ``gamma`` of :func:`terranav.core.utm.meridian_convergence` (about 1.15 deg here; ignoring it would be a
  1.15 deg heading error). Velocity is not in the file; it is differentiated from the
  positions (central differences) and flagged as such. Height is ``z_up_m`` (datum not stated).

Recovering the IMU's time base from the data
--------------------------------------------
:func:`estimate_imu_start` puts the relative IMU stamps onto the GPS's UNIX time without
the ground truth: it matches the heading integrated from the z gyro with the GPS course
over ground (a skid-steer rover drives where it points). It is a coarse estimate (a few
tenths of a second); refine it with :func:`terranav.estimation.timecal.estimate_time_offset`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import earth, rotation, utm
from ..core.exceptions import InputError
from ..core.types import GnssData, ImuData, Trajectory
from ._common import ReadReport, check_imu_columns, check_increasing, check_range, read_table, report_gaps
from .kitti import S_FLU_FRD, T_NED_ENU

IMU_COLUMNS = ("t_rel_s", "f_x_mps2", "f_y_mps2", "f_z_mps2", "w_x_radps", "w_y_radps", "w_z_radps")
GPS_COLUMNS = ("t_unix_s", "lat_deg", "lon_deg", "alt_m", "utm18t_easting_m", "utm18t_northing_m")
GT_COLUMNS = ("t_unix_s", "utm18t_easting_m", "utm18t_northing_m", "z_up_m", "q_x", "q_y", "q_z", "q_w",
              "lat_deg", "lon_deg", "roll_deg", "pitch_deg", "yaw_enu_deg")

IMU_T0_UNIX_ESTIMATE = 1536097406.15
UTM_ZONE = 18
DEFAULT_SIGMA_H = 1.0
DEFAULT_SIGMA_V = 2.0
_UNIX_RANGE = (946684800.0, 4102444800.0)  # 2000 .. 2100


def read_imu(path, *, t0_unix=None, text=None) -> tuple[ImuData, ReadReport]:
    """``imu.csv`` -> ImuData (FRD, rate). ``t0_unix``: None (keep t_rel_s), a number, or
    ``"estimate"`` (:data:`IMU_T0_UNIX_ESTIMATE`). Checks: header, finite, strictly
    increasing time, |w| <= 35 rad/s, median |f| about gravity, gaps."""
    v, first, src = read_table(path, IMU_COLUMNS, text=text, min_rows=2)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    t = v[:, 0]
    check_range(t, 0.0, 1e6, "t_rel_s", src, first, "relative seconds")
    check_increasing(t, src, first, "t_rel_s")
    report_gaps(t, rep, first_line=first)
    check_imu_columns(v, range(1, 4), range(4, 7), IMU_COLUMNS, src, first, "f_z_mps2")
    if t0_unix is None:
        tb = "CPET IMU t_rel_s: uniform grid rebuilt by NaveGo, 0 = first sample, absolute time unknown"
    else:
        off = IMU_T0_UNIX_ESTIMATE if t0_unix == "estimate" else float(t0_unix)
        check_range(np.array([off]), *_UNIX_RANGE, "t0_unix", src, first, "UNIX seconds")
        t = t + off
        tb = f"UNIX seconds = t_rel_s + {off:.3f} ({'provenance cross-correlation estimate' if t0_unix == 'estimate' else 'given offset'})"
    rep.note(f"time base: {tb}")
    rep.note("the IMU time stamps are NaveGo's uniform rebuild (real sampling jitter lost); frame x-fwd, y-right, z-down")
    return ImuData(t, v[:, 4:7], v[:, 1:4], kind="rate", source=src, time_base=tb), rep


def read_gps(path, *, sigma_h: float = DEFAULT_SIGMA_H, sigma_v: float = DEFAULT_SIGMA_V,
             text=None) -> tuple[GnssData, ReadReport]:
    """``gps.csv`` -> GnssData (UNIX time; std from the defaults: no accuracy column)."""
    v, first, src = read_table(path, GPS_COLUMNS, text=text, min_rows=1)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    check_range(v[:, 0], *_UNIX_RANGE, "t_unix_s", src, first, "UNIX seconds")
    check_increasing(v[:, 0], src, first, "t_unix_s")
    report_gaps(v[:, 0], rep, first_line=first, factor=3.0)
    check_range(v[:, 1], -90.0, 90.0, "lat_deg", src, first, "degrees")
    check_range(v[:, 2], -180.0, 180.0, "lon_deg", src, first, "degrees")
    check_range(v[:, 3], -1000.0, 1e4, "alt_m", src, first, "m")
    rep.note("time base: UNIX seconds")
    rep.note(f"no accuracy column: std_ned = ({sigma_h}, {sigma_h}, {sigma_v}) m is the configured default")
    lla = np.column_stack([np.radians(v[:, 1]), np.radians(v[:, 2]), v[:, 3]])
    std = np.tile([sigma_h, sigma_h, sigma_v], (len(v), 1)).astype(float)
    return GnssData(v[:, 0], lla, std, source=src, time_base="UNIX seconds"), rep


def read_ground_truth(path, *, text=None) -> tuple[Trajectory, ReadReport]:
    """``ground_truth_pose.csv`` -> Trajectory of base_link (NED/FRD, true north)."""
    v, first, src = read_table(path, GT_COLUMNS, text=text, min_rows=3)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    t = v[:, 0]
    check_range(t, *_UNIX_RANGE, "t_unix_s", src, first, "UNIX seconds")
    check_increasing(t, src, first, "t_unix_s")
    report_gaps(t, rep, first_line=first, factor=3.0)
    check_range(v[:, 8], -90.0, 90.0, "lat_deg", src, first, "degrees")
    check_range(v[:, 9], -180.0, 180.0, "lon_deg", src, first, "degrees")
    q = v[:, [7, 4, 5, 6]]                 # ROS (x, y, z, w) -> scalar first
    qn = np.linalg.norm(q, axis=1)
    check_range(qn, 0.999, 1.001, "q_w", src, first, "quaternion norm")
    R_grid = rotation.quat_to_dcm(q / qn[:, None])
    rpy_grid = np.degrees(rotation.dcm_to_euler(R_grid))
    for j, name in enumerate(("roll_deg", "pitch_deg", "yaw_enu_deg")):
        err = np.abs(rotation.wrap_deg(rpy_grid[:, j] - v[:, 10 + j]))
        if np.any(err > 1e-3):
            r = int(np.argmax(err > 1e-3))
            raise InputError(f"Euler column disagrees with the quaternion by {err[r]:.3g} deg", src,
                             line=first + r, field=name)
    lat, lon = np.radians(v[:, 8]), np.radians(v[:, 9])
    gam = utm.meridian_convergence(lat, lon, UTM_ZONE)
    Rz = rotation.euler_to_dcm(np.column_stack([np.zeros_like(gam), np.zeros_like(gam), -gam]))   # Rz(-gamma)
    C_bn = T_NED_ENU @ Rz @ R_grid @ S_FLU_FRD
    rpy = rotation.dcm_to_euler(C_bn)
    lla = np.column_stack([lat, lon, v[:, 3]])
    ne = earth.lla_to_local_ne(lla, lla[0])
    v_n = np.column_stack([np.gradient(ne[:, j], t) for j in range(3)])
    rep.note("time base: UNIX seconds (posecov_gt_data.csv stamps; global-pose-utm.txt's are 0.04-0.21 s later)")
    rep.note(f"attitude: UTM grid -> true north by the meridian convergence ({np.degrees(gam.mean()):.3f} deg mean)")
    rep.note("velocity differentiated from the ~2.2 Hz positions (central differences): coarse, not measured")
    rep.note("height = z_up_m (datum not stated)")
    return Trajectory(t, lla, v_n, rpy, source=src + " (base_link)", time_base="UNIX seconds",
                      extra={"convergence_rad": gam, "utm_e": v[:, 1].copy(), "utm_n": v[:, 2].copy()}), rep


@dataclass
class ImuStartEstimate:
    """Outcome of :func:`estimate_imu_start`.

    Attributes
    ----------
    t0_unix : UNIX time of the IMU's ``t_rel_s = 0`` [s].
    score : resultant length (0..1) of ``exp(i (course - heading))`` at the optimum.
    grid_s, scores : candidate starts (relative to the first GPS stamp) and their scores.
    n_course : GPS course samples used (moving faster than ``min_speed``).
    """

    t0_unix: float
    score: float
    grid_s: np.ndarray
    scores: np.ndarray
    n_course: int


def estimate_imu_start(imu: ImuData, gps: GnssData, *, search_s: float = 60.0, step_s: float = 0.25,
                       fine_step_s: float = 0.02, min_speed: float = 0.3, smooth_s: float = 1.0,
                       sample_s: float = 0.1) -> ImuStartEstimate:
    """UNIX time of the first IMU sample of a record with relative stamps, from IMU + GPS.

    The heading change integrated from the z gyro (FRD, z down: heading rate about ``w_z``
    for a roughly level vehicle) is compared with the GPS course over ground (positions
    on the local tangent plane, resampled every ``sample_s``, averaged over ``smooth_s``,
    differenced over ``smooth_s``; only where the speed exceeds ``min_speed``). For a
    candidate start ``t0`` the score is the resultant length
    ``|mean(exp(i (course - heading(t - t0))))|`` -- 1 when course and heading differ by a
    constant (the unknown initial heading), near 0 for unrelated signals. The candidates
    are ``gps.t[0] + [-search_s, search_s]`` at ``step_s``, then ``fine_step_s`` around the
    best one.

    Raises
    ------
    InputError
        Fewer than 100 moving GPS course samples, or no candidate overlaps the GPS record.

    Notes
    -----
    Gyro bias makes the heading drift slowly; over a few minutes of a MEMS gyro this costs
    a few degrees, which lowers the score equally for every candidate. The score peak is
    broad (the course changes slowly), so the result is good to a few tenths of a second.
    """
    if imu.kind != "rate":
        raise InputError("estimate_imu_start needs rate-kind IMU data", imu.source, field="kind")
    ne = earth.lla_to_local_ne(gps.lla, gps.lla[0])
    tg = np.arange(gps.t[0], gps.t[-1], sample_s)
    k = max(1, int(round(smooth_s / sample_s)))
    ker = np.ones(k) / k
    n = np.convolve(np.interp(tg, gps.t, ne[:, 0]), ker, "valid")
    e = np.convolve(np.interp(tg, gps.t, ne[:, 1]), ker, "valid")
    tv = tg[k - 1:] - 0.5 * (k - 1) * sample_s
    dn, de = n[k:] - n[:-k], e[k:] - e[:-k]
    tc = 0.5 * (tv[k:] + tv[:-k])
    moving = np.hypot(dn, de) / (k * sample_s) > min_speed
    if moving.sum() < 100:
        raise InputError(f"only {int(moving.sum())} GPS course samples faster than {min_speed} m/s: "
                         "the IMU start cannot be recovered", gps.source, field="t")
    tc, course = tc[moving], np.arctan2(de[moving], dn[moving])
    wz = imu.gyro[:, 2]
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (wz[1:] + wz[:-1]) * np.diff(imu.t))])

    def score(off):
        p = np.interp(tc, imu.t + off, psi, left=np.nan, right=np.nan)
        m = np.isfinite(p)
        if m.sum() < 0.5 * len(tc):
            return np.nan
        return float(np.abs(np.mean(np.exp(1j * (course[m] - p[m])))))

    base = gps.t[0] - imu.t[0]
    grid = np.arange(-search_s, search_s + 0.5 * step_s, step_s)
    vals = np.array([score(base + g) for g in grid])
    if not np.isfinite(vals).any():
        raise InputError("no candidate IMU start overlaps the GPS record", imu.source, field="t")
    best = grid[int(np.nanargmax(vals))]
    fine = np.arange(best - step_s, best + step_s + 0.5 * fine_step_s, fine_step_s)
    fvals = np.array([score(base + g) for g in fine])
    j = int(np.nanargmax(fvals))
    allg = np.concatenate([grid, fine])
    alls = np.concatenate([vals, fvals])
    order = np.argsort(allg)
    return ImuStartEstimate(float(gps.t[0] + fine[j] - imu.t[0]), float(fvals[j]), allg[order],
                            alls[order], int(len(tc)))
