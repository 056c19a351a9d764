"""The demo on the packaged comma2k19 sample (real phone IMU, u-blox GNSS and CAN speed of
a Toyota RAV4 on a highway): INS-only drift (:func:`run_ins_demo`) and the full
GNSS/INS/odometry filter with a GNSS outage (:func:`run_fusion_demo`).

:func:`run_ins_demo` mechanizes the first ``seconds`` of the vendored IMU free-inertially
(no aiding at all) and compares the result with comma's post-processed reference pose.

Initial state, and why
----------------------
* Position and velocity: the reference (interpolated to the first IMU epoch). The
  reference is the *camera*'s pose; the IMU sits decimetres away (no extrinsics given),
  which is negligible next to free-inertial drift.
* Attitude: the reference attitude is the camera's, and the phone IMU is mounted
  differently (a few degrees of pitch), so using it would inject a tilt error of several
  degrees (gravity leaking into the horizontal channels). Instead roll and pitch come from
  *levelling the IMU itself*: the specific force averaged over the first ``level_window`` s
  minus the vehicle's own acceleration (forward: the derivative of the reference speed;
  lateral: speed times the measured yaw rate), assuming the IMU's x axis points along the
  car. Yaw is the reference course over ground (direction of the reference velocity), on
  the same assumption. Residual mounting yaw and the phone gyro/accelerometer biases are
  what make the solution drift.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..core import earth, rotation
from ..core.exceptions import InputError
from ..core.ins import InsOptions, mechanize, nav_from, nav_to_trajectory
from ..analysis.evaluate import FilterLog, write_metrics_json
from ..io._common import atomic_path
from ..io.comma2k19 import load_demo
from ..io.writers import write_csv
from ..engine.navigator import FilterConfig, ImuNoise, Navigator
from ..analysis.report import RunInfo, write_report


def _interp(t, tk, x):
    x = np.asarray(x, float)
    if x.ndim == 1:
        return np.interp(t, tk, x)
    return np.column_stack([np.interp(t, tk, x[:, j]) for j in range(x.shape[1])])


def level_from_specific_force(f_b_mean, a_b=np.zeros(3)):
    """Roll and pitch [rad] (NED/FRD, z-y-x) from a mean specific force and the known
    kinematic acceleration in body axes: ``f_b - a_b = C_nb [0, 0, -g]``
    (:func:`terranav.estimation.align.level` of ``f_b - a_b``)."""
    from ..estimation.align import level

    return level(np.asarray(f_b_mean, float) - np.asarray(a_b, float))


def initial_state(imu, ref, level_window: float = 1.0):
    """Initial nav vector at ``imu.t[0]`` as described in the module docstring; returns
    ``(nav0, info)``."""
    t0 = imu.t[0]
    if t0 < ref.t[0] or t0 > ref.t[-1]:
        raise InputError(f"first IMU epoch {t0} outside the reference span", ref.source, field="time")
    lla0 = _interp(np.array([t0]), ref.t, ref.lla)[0]
    v0 = _interp(np.array([t0]), ref.t, ref.v_n)[0]
    m = imu.t <= t0 + level_window
    f_mean = imu.accel[m].mean(axis=0)
    w_mean = imu.gyro[m].mean(axis=0)
    speed = np.hypot(ref.v_n[:, 0], ref.v_n[:, 1])
    t_mid = 0.5 * (t0 + imu.t[m][-1])
    s_mid = float(np.interp(t_mid, ref.t, speed))
    sel = (ref.t >= t0 - 0.5) & (ref.t <= t0 + level_window + 0.5)
    a_fwd = float(np.polyfit(ref.t[sel] - t0, speed[sel], 1)[0])
    a_b = np.array([a_fwd, s_mid * w_mean[2], 0.0])
    roll, pitch = level_from_specific_force(f_mean, a_b)
    yaw = float(np.arctan2(v0[1], v0[0]))
    nav0 = nav_from(lla0, v0, rpy=[roll, pitch, yaw])
    ref_rpy0 = rotation.quat_to_euler(rotation.slerp(np.array([t0]), ref.t, rotation.euler_to_quat(ref.rpy)))[0]
    info = {"roll0_deg": np.degrees(roll), "pitch0_deg": np.degrees(pitch), "yaw0_deg": np.degrees(yaw),
            "ref_camera_rpy0_deg": np.degrees(ref_rpy0).tolist(), "level_window_s": level_window,
            "accel_forward_removed_mps2": a_fwd, "accel_lateral_removed_mps2": float(a_b[1])}
    return nav0, info


def run_ins_demo(out_dir, seconds: float = 30.0, *, level_window: float = 1.0,
                 options: InsOptions | None = None) -> dict:
    """Free-inertial run over the first ``seconds`` of the packaged comma2k19 IMU.

    Writes ``ins_demo.png`` (trajectories in local north/east and horizontal drift vs time)
    and ``ins_demo_solution.csv`` into ``out_dir`` (atomically) and returns the numbers:
    horizontal drift at the end, maximum, at 10/20/30 s, distance travelled, drift as % of
    distance, the initial attitude used and the reference camera attitude.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not seconds > 0:
        raise InputError(f"seconds must be positive, got {seconds!r}", field="seconds")
    seg = load_demo()
    imu_all, ref = seg.imu, seg.reference
    t0 = max(imu_all.t[0], ref.t[0])
    imu = imu_all.slice_time(t0, min(t0 + seconds, ref.t[-1]))
    if len(imu) < 10:
        raise InputError("too few IMU samples in the requested span", imu.source, field="seconds")
    nav0, info = initial_state(imu, ref, level_window)
    nav = mechanize(imu, nav0, options)
    sol = nav_to_trajectory(imu.t, nav, source="terranav free-inertial (comma2k19 demo)", time_base=imu.time_base)
    ref_lla = _interp(imu.t, ref.t, ref.lla)
    origin = ref_lla[0]
    ne_ref = earth.lla_to_local_ne(ref_lla, origin)
    ne_ins = earth.lla_to_local_ne(sol.lla, origin)
    err = np.hypot(*(ne_ins[:, :2] - ne_ref[:, :2]).T)
    tr = imu.t - imu.t[0]
    dist = float(np.sum(np.hypot(*np.diff(ne_ref[:, :2], axis=0).T)))
    v_err = np.linalg.norm(sol.v_n - _interp(imu.t, ref.t, ref.v_n), axis=1)
    res = {"seconds": float(tr[-1]), "n_imu": len(imu), "imu_rate_hz": 1.0 / imu.dt_median,
           "final_horizontal_drift_m": float(err[-1]), "max_horizontal_drift_m": float(err.max()),
           "distance_m": dist, "drift_percent_of_distance": float(100.0 * err[-1] / dist) if dist > 0 else float("nan"),
           "final_velocity_error_mps": float(v_err[-1]),
           "final_height_error_m": float(sol.lla[-1, 2] - ref_lla[-1, 2])}
    for s in (10.0, 20.0, 30.0):
        if tr[-1] >= s - 0.05:
            res[f"drift_at_{int(s)}s_m"] = float(np.interp(s, tr, err))
    res.update(info)
    csv_path = out / "ins_demo_solution.csv"
    write_csv(csv_path, sol)
    png = out / "ins_demo.png"
    _plot(png, tr, ne_ref, ne_ins, err, res)
    res["png"] = str(png)
    res["solution_csv"] = str(csv_path)
    return res


def _plot(path, tr, ne_ref, ne_ins, err, res):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.8), dpi=110)
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(ne_ref[:, 1], ne_ref[:, 0], "k-", lw=2, label="reference (comma pose, camera)")
    ax1.plot(ne_ins[:, 1], ne_ins[:, 0], "r--", lw=1.5, label="INS only (phone IMU)")
    ax1.plot(ne_ref[0, 1], ne_ref[0, 0], "go", label="start")
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title("trajectories (local north/east)")
    ax2.plot(tr, err, "r-")
    ax2.set_xlabel("time since start [s]")
    ax2.set_ylabel("horizontal drift [m]")
    ax2.grid(True, alpha=0.3)
    ax2.set_title(f"free-inertial drift: {res['final_horizontal_drift_m']:.1f} m after {res['seconds']:.0f} s "
                  f"({res['drift_percent_of_distance']:.1f} % of {res['distance_m']:.0f} m)", fontsize=9)
    fig.suptitle("terranav demo: comma2k19 segment, INS without aiding", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def demo_filter_config(odometer: bool = True, smoother: bool = True) -> FilterConfig:
    """The demo's filter: phone-grade IMU noise (ARW 0.5 deg/sqrt(h), VRW 0.2 m/s/sqrt(h),
    gyro bias 200 deg/h, accelerometer bias 20 mg, 0.5 h correlation), u-blox fixes with
    the reader's default sigmas, and -- with ``odometer`` -- the CAN speed as odometer with
    non-holonomic constraints, the odometer scale factor and the IMU mounting (pitch, yaw)
    estimated (the phone is pitched 3-4 deg in the car; PROVENANCE). Two timing facts of
    the data are modelled, not hard-coded: the u-blox fixes are stamped on arrival, so
    their latency is a filter state (about 0.1 s here); the 83 Hz CAN speeds are not
    independent samples, so they enter as 10 Hz block means."""
    noise = ImuNoise.from_datasheet(arw_deg_sqrth=0.5, vrw_mps_sqrth=0.2, gyro_bias_dph=200.0,
                                    accel_bias_mg=20.0, corr_time_s=1800.0)
    return FilterConfig(noise=noise, smoother=smoother, init_pos_std=np.full(3, 2.0),
                        init_vel_std=np.full(3, 0.3), init_att_std=np.radians([1.0, 1.0, 3.0]),
                        gnss_vel_sigma=0.3, gate_probability=0.9999,
                        use_nhc=odometer, estimate_odometer_scale=odometer, estimate_mounting=odometer,
                        odometer_sigma=0.1, nhc_sigma_lateral=0.3, nhc_sigma_vertical=0.3,
                        mounting_sigma=np.radians(5.0), estimate_time_offset=True, time_offset_sigma=0.1,
                        odometer_max_rate=10.0 if odometer else None)


def cold_start(imu, gnss, odometer, cfg: FilterConfig, **bank):
    """The demo's start from its own sensors (issue #18): the heading bank of
    :mod:`terranav.estimation.heading_bank` over the first seconds of the phone IMU, the
    u-blox fixes and the CAN speed, with the demo's filter ``cfg`` (``bank``: its keyword
    arguments). Returns the :class:`terranav.estimation.align.Alignment` (state at the first
    IMU sample)."""
    from ..estimation.heading_bank import heading_bank

    return heading_bank(imu, gnss, odometer, cfg, **bank)


def run_fusion_demo(out_dir, *, outage=(25.0, 30.0), smoother: bool = True, odometer: bool = True,
                    init: str = "self") -> dict:
    """GNSS/INS/odometry on the packaged comma2k19 segment, with one GNSS outage.

    Real phone IMU (104 Hz), real u-blox fixes (10 Hz, position and course/speed
    velocity) and the car's CAN speed (83 Hz) as odometer with non-holonomic constraints
    (:func:`demo_filter_config`); ``odometer=False`` gives GNSS/INS only. The reference is
    comma's post-processed camera pose, about 1.45 m from the antenna (no extrinsics
    published), so the metrics are also given after removing the constant north/east
    offset estimated over the first 20 s with GNSS. The fixes in
    ``[t0 + outage[0], t0 + outage[0] + outage[1]]`` are withheld (the filter coasts on
    the IMU and the odometer there). ``init = "self"`` (default) starts from the demo's own
    sensors (:func:`cold_start`: the reference only scores); ``init = "reference"`` from the
    reference (:func:`initial_state`). Writes ``report.html``, PNG figures, ``solution.csv``
    and ``metrics.json`` into ``out_dir``; returns the metrics of every solution and
    ``alignment`` (the cold start's summary).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seg = load_demo()
    imu_all, ref, gnss, odo = seg.imu, seg.reference, seg.gnss, seg.odometer
    t0 = max(imu_all.t[0], ref.t[0])
    imu = imu_all.slice_time(t0, ref.t[-1])
    o0 = t0 + outage[0]
    o1 = o0 + outage[1]
    keep = (gnss.t < o0) | (gnss.t > o1)
    cfg = demo_filter_config(odometer, smoother)
    alignment = None
    if init == "self":
        g_used = gnss.__class__(gnss.t[keep], gnss.lla[keep], gnss.std_ned[keep],
                                None if gnss.vel_n is None else gnss.vel_n[keep],
                                None if gnss.vel_std is None else gnss.vel_std[keep], gnss.source, gnss.time_base)
        alignment = cold_start(imu, g_used, odo if odometer else None, cfg)
        nav0 = alignment.nav0
        cfg = alignment.apply(cfg)
    elif init == "reference":
        nav0, _ = initial_state(imu, ref, 1.0)
    else:
        raise InputError(f"init must be 'self' or 'reference', got {init!r}", field="init")
    wall = time.perf_counter()
    sol = Navigator(cfg).run(imu, nav0, gnss=gnss, odometer=odo if odometer else None, gnss_mask=keep)
    wall = time.perf_counter() - wall
    label = "GNSS/INS/odometry" if odometer else "GNSS/INS"
    solutions = {f"{label} forward": sol.trajectory()}
    if smoother and sol.smoothed_nav is not None:
        solutions[f"{label} smoothed"] = sol.trajectory(smoothed=True)
    events = [f"{name}: {c['accepted']} of {c['processed']} updates accepted, {c['rejected']} rejected by the gate"
              for name, c in sol.updates.counts().items()]
    events += [f"reader: {s}" for s in seg.report.issues]
    info = RunInfo(
        title=f"terranav demo: comma2k19 segment, {label} with a {outage[1]:.0f} s GNSS outage",
        reference=("comma2k19 global pose: comma's offline tightly coupled INS/GNSS/vision solution of the "
                   "camera (not the IMU or the antenna; about 1.45 m from the antenna, no extrinsics given)."),
        simulated=("Nothing simulated: real phone IMU, real u-blox fixes (position; velocity from speed and "
                   "bearing)" + (", real CAN speed as odometer" if odometer else "")
                   + ". The fixes inside the outage are withheld on purpose."),
        description=(f"{len(imu)} IMU samples, {int(keep.sum())} of {len(gnss)} u-blox fixes used"
                     + (f", {len(odo)} CAN speeds" if odometer else "")
                     + f"; outage {outage[1]:.0f} s from t0+{outage[0]:.0f} s. Closed-loop error-state filter with "
                     f"{sol.layout.n} states"
                     + (" (odometer scale factor and IMU mounting pitch/yaw estimated; non-holonomic constraints)"
                        if odometer else "") + ", RTS smoother."),
        details={"initial state": ("own sensors: heading bank, start re-linearized over the first "
                                   f"{alignment.info['bank_window_s'][1] - alignment.info['bank_window_s'][0]:.0f} s"
                                   if alignment is not None else "reference pose (levelled IMU)"),
                 "IMU samples": len(imu), "filter states": sol.layout.n, "wall time [s]": round(wall, 3),
                 "updates": sol.updates.counts()},
        events=events)
    primary = f"{label} forward"
    logs = {primary: FilterLog.from_update_log(sol.updates, name=primary)}
    res = write_report(out / "report.html", info, ref, solutions, gnss=gnss.__class__(
                           gnss.t[keep], gnss.lla[keep], gnss.std_ned[keep],
                           None if gnss.vel_n is None else gnss.vel_n[keep],
                           None if gnss.vel_std is None else gnss.vel_std[keep], gnss.source, gnss.time_base),
                       logs=logs, outages=[(o0, o1)], offset_window=(t0, t0 + 20.0),
                       extra_metrics={primary: {"imu_samples": len(imu), "wall_time_s": wall}})
    write_csv(out / "solution.csv", solutions[primary])
    metrics = res.metrics
    write_metrics_json(out / "metrics.json", metrics)
    return {"report": str(out / "report.html"), "metrics": metrics, "wall_time_s": wall,
            "updates": sol.updates.counts(), "alignment": None if alignment is None else alignment.to_dict(),
            "solution": sol}

