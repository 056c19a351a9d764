"""comma2k19 segment reader (the converted CSVs of ``shared/data/comma2k19_example_segment``)
and the packaged demo copy (:func:`load_demo`).

Time base of every stream: ``t_boot_s``, the EON device's boot clock in seconds, shared by
all files (so the streams are mutually synchronised; it is not GPS or UNIX time).

* ``imu.csv`` -> ImuData, kind "rate", already front-right-down (specific force, rad/s).
  The Android bias-corrected gyro is used by default (``gyro="uncalibrated"`` for the raw one).
* ``can_speed.csv`` -> OdometerData from the car's CAN speed (or the mean of wheel speeds).
  CAN speed is unsigned; the segment is all forward driving.
* ``gnss_ublox_fix.csv`` (or ``gnss_qcom_fix.csv``) -> GnssData. **The files have no accuracy
  column**: ``std_ned`` is the configured default (``sigma_h`` per horizontal axis,
  ``sigma_v`` down), not a receiver estimate. Velocity is built from speed and bearing
  (``vN = s cos(bearing)``, ``vE = s sin(bearing)``, ``vD = 0`` with an uninformative
  ``vel_std_v``); below ``min_speed_for_course`` the bearing is meaningless and that fix's
  horizontal velocity std is set to 100 m/s (counted in the report).
* ``ground_truth_pose.csv`` -> Trajectory of the **camera frame** (comma's post-processed
  pose), computed here from the ECEF position, ECEF velocity and the camera->ECEF
  quaternion, and cross-checked against the file's derived lat/lon/h, NED velocity and
  Euler columns (an InputError names the first row that disagrees). It is not the IMU's
  pose: the phone IMU is mounted differently (a few degrees of pitch) and offset by
  decimetres.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..core import earth, rotation
from ..core.exceptions import InputError
from ..core.types import GnssData, ImuData, OdometerData, Trajectory
from ._common import ReadReport, check_imu_columns, check_increasing, check_range, read_table, report_gaps

TIME_BASE = "comma2k19 device boot time t_boot_s [s]"

IMU_COLUMNS = ("t_boot_s", "acc_f_mps2", "acc_r_mps2", "acc_d_mps2", "gyro_f_radps", "gyro_r_radps",
               "gyro_d_radps", "gyro_uncal_f_radps", "gyro_uncal_r_radps", "gyro_uncal_d_radps",
               "gyro_bias_f_radps", "gyro_bias_r_radps", "gyro_bias_d_radps")
CAN_COLUMNS = ("t_boot_s", "speed_mps", "wheel_fl_mps", "wheel_fr_mps", "wheel_rl_mps", "wheel_rr_mps")
FIX_COLUMNS = ("t_boot_s", "lat_deg", "lon_deg", "speed_mps", "utc_ms", "alt_m", "bearing_deg")
POSE_COLUMNS = ("t_boot_s", "gps_week", "gps_tow_s", "ecef_x_m", "ecef_y_m", "ecef_z_m", "ecef_vx_mps",
                "ecef_vy_mps", "ecef_vz_mps", "q_w", "q_x", "q_y", "q_z", "lat_deg", "lon_deg", "h_ellipsoid_m",
                "vn_mps", "ve_mps", "vd_mps", "roll_ned_deg", "pitch_ned_deg", "yaw_ned_deg")

#: default GNSS uncertainties (there is no accuracy column): metres, m/s
DEFAULT_SIGMA_H = 1.5
DEFAULT_SIGMA_V = 3.0
DEFAULT_VEL_SIGMA_H = 0.2
DEFAULT_VEL_SIGMA_V = 10.0

FILES = {"imu": "imu.csv", "can_speed": "can_speed.csv", "gnss": "gnss_ublox_fix.csv",
         "reference": "ground_truth_pose.csv"}


def _time(v, src, first, report, **gap_kw):
    t = v[:, 0]
    check_range(t, 0.0, 1e10, "t_boot_s", src, first, "seconds")
    check_increasing(t, src, first, "t_boot_s")
    report_gaps(t, report, first_line=first, **gap_kw)
    return t


def read_imu(path, *, gyro: str = "calibrated", text=None) -> tuple[ImuData, ReadReport]:
    """``imu.csv`` -> ImuData (FRD, rad/s, m/s^2).

    Checks: the exact header (names carry the units), 13 numeric finite fields per line,
    strictly increasing time, |gyro| <= 35 rad/s (else degrees), |accel| <= 160 m/s^2 and a
    median |accel| near gravity (else g units), gaps > 1.5 x median reported.
    """
    if gyro not in ("calibrated", "uncalibrated"):
        raise InputError(f"gyro must be 'calibrated' or 'uncalibrated', got {gyro!r}", field="gyro")
    v, first, src = read_table(path, IMU_COLUMNS, text=text, min_rows=2)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    t = _time(v, src, first, rep)
    check_imu_columns(v, range(1, 4), range(4, 13), IMU_COLUMNS, src, first, "acc_d_mps2")
    g = v[:, 4:7] if gyro == "calibrated" else v[:, 7:10]
    resid = float(np.max(np.abs(v[:, 4:7] - (v[:, 7:10] - v[:, 10:13]))))
    rep.note(f"time base: {TIME_BASE}; body frame forward-right-down as recorded; gyro: {gyro} "
             f"(max |gyro - (gyro_uncal - gyro_bias)| = {resid:.2e} rad/s)")
    return ImuData(t, g, v[:, 1:4], kind="rate", source=src, time_base=TIME_BASE), rep


def read_can_speed(path, *, speed: str = "can", speed_std: float | None = None,
                   text=None) -> tuple[OdometerData, ReadReport]:
    """``can_speed.csv`` -> OdometerData.

    ``speed``: "can" (the car's speed signal), "rear_wheels", "front_wheels" or "wheels"
    (mean of those wheel speeds). ``speed_std`` [m/s] fills ``OdometerData.std`` (the file
    has no uncertainty). Checks: header, finite, increasing time, 0 <= speed <= 90 m/s (a
    km/h file with a km/h header is rejected by the header check), gaps > 0.1 s.
    """
    v, first, src = read_table(path, CAN_COLUMNS, text=text, min_rows=2)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    t = _time(v, src, first, rep, factor=5.0, min_gap=0.1)
    for j in range(1, 6):
        check_range(v[:, j], 0.0, 90.0, CAN_COLUMNS[j], src, first, "m/s, CAN speeds are unsigned")
    sel = {"can": [1], "front_wheels": [2, 3], "rear_wheels": [4, 5], "wheels": [2, 3, 4, 5]}
    if speed not in sel:
        raise InputError(f"speed must be one of {sorted(sel)}, got {speed!r}", field="speed")
    s = v[:, sel[speed]].mean(axis=1)
    std = None if speed_std is None else np.full(len(t), float(speed_std))
    rep.note(f"time base: {TIME_BASE}; speed = {speed} (unsigned CAN speed)"
             + ("" if speed_std is None else f"; std {speed_std} m/s from configuration (not in the file)"))
    return OdometerData(t, s, std, source=src, time_base=TIME_BASE), rep


def read_gnss_fix(path, *, sigma_h: float = DEFAULT_SIGMA_H, sigma_v: float = DEFAULT_SIGMA_V,
                  vel_sigma_h: float = DEFAULT_VEL_SIGMA_H, vel_sigma_v: float = DEFAULT_VEL_SIGMA_V,
                  min_speed_for_course: float = 1.0, time: str = "boot", velocity: bool = True,
                  text=None) -> tuple[GnssData, ReadReport]:
    """``gnss_ublox_fix.csv`` / ``gnss_qcom_fix.csv`` -> GnssData (see the module docstring).

    ``time="boot"`` stamps fixes with ``t_boot_s`` (default; agrees better with the
    reference), ``"utc"`` with ``utc_ms / 1000`` (UNIX seconds; the u-blox UTC epochs sit
    about 0.2 s before t_boot_s). Checks: header, finite, increasing time, lat/lon in degrees,
    height, 0 <= speed <= 90 m/s, 0 <= bearing <= 360 deg, utc_ms plausible (2000..2100).
    """
    if time not in ("boot", "utc"):
        raise InputError(f"time must be 'boot' or 'utc', got {time!r}", field="time")
    v, first, src = read_table(path, FIX_COLUMNS, text=text, min_rows=1)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    check_range(v[:, 1], -90.0, 90.0, "lat_deg", src, first, "degrees")
    check_range(v[:, 2], -180.0, 180.0, "lon_deg", src, first, "degrees")
    check_range(v[:, 3], 0.0, 90.0, "speed_mps", src, first, "m/s")
    check_range(v[:, 4], 946684800e3, 4102444800e3, "utc_ms", src, first, "ms since 1970")
    check_range(v[:, 5], -1000.0, 1e4, "alt_m", src, first, "m")
    check_range(v[:, 6], 0.0, 360.0, "bearing_deg", src, first, "degrees clockwise from north")
    if time == "boot":
        t = _time(v, src, first, rep)
        tb = TIME_BASE
    else:
        _time(v, src, first, ReadReport(src))
        t = v[:, 4] * 1e-3
        check_increasing(t, src, first, "utc_ms")
        report_gaps(t, rep, first_line=first)
        tb = "UNIX seconds (UTC) from utc_ms"
    lla = np.column_stack([np.radians(v[:, 1]), np.radians(v[:, 2]), v[:, 5]])
    std = np.tile([sigma_h, sigma_h, sigma_v], (len(v), 1)).astype(float)
    vel = vstd = None
    if velocity:
        b = np.radians(v[:, 6])
        vel = np.column_stack([v[:, 3] * np.cos(b), v[:, 3] * np.sin(b), np.zeros(len(v))])
        vstd = np.tile([vel_sigma_h, vel_sigma_h, vel_sigma_v], (len(v), 1)).astype(float)
        slow = v[:, 3] < min_speed_for_course
        if slow.any():
            vstd[slow, :2] = 100.0
            rep.add("velocity_uninformative", f"{int(slow.sum())} fixes slower than {min_speed_for_course} m/s: "
                    "bearing meaningless, horizontal velocity std set to 100 m/s", n=int(slow.sum()))
    rep.note(f"time base: {tb}")
    rep.note(f"no accuracy column in the file: std_ned = ({sigma_h}, {sigma_h}, {sigma_v}) m is the configured "
             "default, not a receiver estimate")
    if velocity:
        rep.note(f"velocity from speed and bearing; vD = 0 with std {vel_sigma_v} m/s (not measured)")
    rep.note("alt_m datum not documented (close to the WGS-84 ellipsoidal height of the reference)")
    return GnssData(t, lla, std, vel, vstd, source=src, time_base=tb), rep


def read_ground_truth(path, *, text=None, check_derived: bool = True) -> tuple[Trajectory, ReadReport]:
    """``ground_truth_pose.csv`` -> Trajectory of the camera frame (NED, camera
    forward-right-down as body axes).

    Position, velocity and attitude are computed from the ECEF columns and the quaternion
    (Hamilton, scalar first, camera -> ECEF): ``C_bn = C_en C_ce``. With ``check_derived`` the
    file's lat/lon/h (1e-7 deg, 1 mm), NED velocity (1 mm/s) and Euler columns (1e-3 deg)
    must agree, else InputError at the first disagreeing row. ``extra`` holds gps_week and
    gps_tow_s.
    """
    v, first, src = read_table(path, POSE_COLUMNS, text=text, min_rows=2)
    rep = ReadReport(src, n_read=len(v), n_returned=len(v))
    t = _time(v, src, first, rep)
    r_e = v[:, 3:6]
    rn = np.linalg.norm(r_e, axis=1)
    check_range(rn, 6.3e6, 6.4e6 + 1e5, "ecef_x_m", src, first, "|r_ecef| must be an Earth radius in m")
    qn = np.linalg.norm(v[:, 9:13], axis=1)
    check_range(qn, 0.999, 1.001, "q_w", src, first, "quaternion norm")
    lla = earth.ecef_to_lla(r_e)
    C_en = earth.C_en(lla[:, 0], lla[:, 1])
    v_n = np.einsum("nij,nj->ni", C_en, v[:, 6:9])
    C_bn = C_en @ rotation.quat_to_dcm(v[:, 9:13] / qn[:, None])
    rpy = rotation.dcm_to_euler(C_bn)
    if check_derived:
        ddeg = np.degrees
        checks = [("lat_deg", np.abs(ddeg(lla[:, 0]) - v[:, 13]), 1e-7),
                  ("lon_deg", np.abs(ddeg(lla[:, 1]) - v[:, 14]), 1e-7),
                  ("h_ellipsoid_m", np.abs(lla[:, 2] - v[:, 15]), 1e-3),
                  ("vn_mps", np.abs(v_n[:, 0] - v[:, 16]), 1e-3), ("ve_mps", np.abs(v_n[:, 1] - v[:, 17]), 1e-3),
                  ("vd_mps", np.abs(v_n[:, 2] - v[:, 18]), 1e-3),
                  ("roll_ned_deg", np.abs(rotation.wrap_deg(ddeg(rpy[:, 0]) - v[:, 19])), 1e-3),
                  ("pitch_ned_deg", np.abs(ddeg(rpy[:, 1]) - v[:, 20]), 1e-3),
                  ("yaw_ned_deg", np.abs(rotation.wrap_deg(ddeg(rpy[:, 2]) - v[:, 21])), 1e-3)]
        for name, err, tol in checks:
            if np.any(err > tol):
                r = int(np.argmax(err > tol))
                raise InputError(f"derived column disagrees with the ECEF/quaternion columns by {err[r]:.3g} "
                                 f"(tolerance {tol:g})", src, line=first + r, field=name)
    rep.note(f"time base: {TIME_BASE}; the pose is of the camera (comma's post-processed estimate), not the IMU")
    traj = Trajectory(t, lla, v_n, rpy, source=src + " (camera frame)", time_base=TIME_BASE,
                      extra={"gps_week": v[:, 1].copy(), "gps_tow_s": v[:, 2].copy()})
    return traj, rep


@dataclass
class Comma2k19Segment:
    imu: ImuData
    odometer: OdometerData
    gnss: GnssData
    reference: Trajectory
    report: ReadReport
    reports: dict


def _load(getter, label: str, gnss_kw=None, odo_kw=None) -> Comma2k19Segment:
    """``getter(key) -> (path, text or None)``."""
    def call(fn, key, **kw):
        path, text = getter(key)
        return fn(path, text=text, **kw)

    imu, r_imu = call(read_imu, "imu")
    odo, r_odo = call(read_can_speed, "can_speed", **(odo_kw or {}))
    gnss, r_gnss = call(read_gnss_fix, "gnss", **(gnss_kw or {}))
    ref, r_ref = call(read_ground_truth, "reference")
    reports = {"imu": r_imu, "can_speed": r_odo, "gnss": r_gnss, "reference": r_ref}
    total = ReadReport(label, n_read=sum(r.n_read for r in reports.values()),
                       n_returned=sum(r.n_returned for r in reports.values()))
    for r in reports.values():
        total.merge(r)
    return Comma2k19Segment(imu, odo, gnss, ref, total, reports)


def load_segment(folder, *, gnss_kw=None, odo_kw=None) -> Comma2k19Segment:
    """All four streams of a converted comma2k19 segment folder (u-blox fixes, CAN speed)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("folder not found", str(folder))
    return _load(lambda key: (folder / FILES[key], None), str(folder), gnss_kw, odo_kw)


def demo_files():
    """Traversable of the packaged comma2k19 sample (``terranav/data/comma2k19``)."""
    return resources.files("terranav").joinpath("data", "comma2k19")


def load_demo(*, gnss_kw=None, odo_kw=None) -> Comma2k19Segment:
    """The packaged 60 s comma2k19 sample (MIT, comma.ai 2018), read through
    importlib.resources (so it also works from a wheel or a zip)."""
    base = demo_files()

    def getter(key):
        res = base.joinpath(FILES[key])
        name = f"terranav/data/comma2k19/{FILES[key]}"
        if not res.is_file():
            raise InputError("packaged demo file missing (broken installation?)", name)
        return name, res.read_bytes()

    return _load(getter, "terranav/data/comma2k19 (packaged demo)", gnss_kw, odo_kw)
