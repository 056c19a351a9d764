"""Bridging GNSS outages with INS + odometer + non-holonomic constraints on real data,
and the thesis' baselines side by side (issue #5).

Datasets (../shared/data, see each PROVENANCE.md):

* KITTI raw 2011_10_03_drive_0042 (OXTS RT3003 IMU, 100 Hz, highway). GNSS is
  SIMULATED from the OXTS reference (1 Hz, white noise 3 m horizontal / 5 m vertical,
  seed 0); the odometer is SIMULATED from the reference forward speed (0.5 % scale
  error, 0.05 m/s noise, 10 Hz quantized encoder ticks of 2.1 cm). Outages: 60 s from
  t0 + 30 s and 90 s from t0 + 20 s (separate runs). The IMU-to-aiding latency is
  estimated from the data with terranav.estimation.timecal (the run's own filter and aiding, the
  outage's fixes excluded); the unretimed result is printed beside it.
* comma2k19 example segment (phone IMU, real CAN speed, real u-blox fixes). The u-blox
  fixes are removed for 30 s in the middle. The reference is comma's post-processed
  camera pose (a constant offset from the IMU/antenna): errors are also given after
  removing the constant N/E offset estimated before the outage.
* robot_localization test1.bag (Clearpath Husky): real wheel odometry 10 Hz, IMU on its
  side, SBAS GPS. GPS for the first 60 s only, then IMU + wheel odometry + NHC alone
  (335 s); scored against the last GPS fixes (no other reference exists).

Usage: python benchmarks/accuracy_outages.py [kitti] [comma] [husky]   (default: all)
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from terranav.core import ins
from terranav.experiments.baselines import calibrate_latency, odometry_config, outage_table, run_baselines
from terranav.analysis.evaluate import compare, outage_metrics, remove_constant_offset
from terranav.core.filter_config import FilterConfig, ImuNoise
from terranav.engine.navigator import Navigator

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
KITTI = "kitti_raw_2011_10_03_drive_0042_extract"
COMMA = "comma2k19_example_segment"
HUSKY = "robot_localization_husky_test1"


def _states(sol, names=("odo_scale", "mount_pitch", "mount_yaw", "time_offset")):
    u = sol.updates
    out = {}
    for n in names:
        if n in u.names:
            i = u.names.index(n)
            out[n] = (float(u.estimates[-1, i]), float(u.std[-1, i]))
    return out


def _fmt_states(st):
    parts = []
    for n, (v, s) in st.items():
        if n.startswith("mount"):
            parts.append(f"{n} {np.degrees(v):+.3f}+-{np.degrees(s):.3f} deg")
        elif n == "time_offset":
            parts.append(f"{n} {1e3 * v:+.1f}+-{1e3 * s:.1f} ms")
        else:
            parts.append(f"{n} {v:+.5f}+-{s:.5f}")
    return ", ".join(parts)


# ---------------------------------------------------------------------------------------
# KITTI
# ---------------------------------------------------------------------------------------
def kitti_inputs(data_dir=DATA / KITTI):
    from terranav.io.kitti import read_oxts, simulate_gnss, simulate_odometer
    from terranav.sim.odometer import METERS_PER_TICK

    k = read_oxts(data_dir)
    imu, ref = k.imu, k.reference
    gnss = simulate_gnss(ref, 1.0, 3.0, 5.0, seed=0)
    odo = simulate_odometer(ref, 10.0, scale_error=0.005, noise_std=0.05, seed=1, tick_size=METERS_PER_TICK)
    nav0 = ins.nav_from(ref.lla[0], ref.v_n[0], ref.rpy[0])
    return imu, ref, gnss, odo, nav0


def kitti_config() -> FilterConfig:
    """GNSS/INS configuration for the OXTS IMU (looser than its datasheet, see
    terranav.experiments.kitti); the odometer speed is the mean over the previous 0.1 s
    interval, so it is stamped 50 ms late (``odometer_time_offset``)."""
    noise = ImuNoise.from_datasheet(arw_deg_sqrth=0.3, vrw_mps_sqrth=0.05, gyro_bias_dph=5.0, accel_bias_mg=2.0,
                                    corr_time_s=3600.0)
    return FilterConfig(noise=noise, init_pos_std=np.full(3, 0.1), init_vel_std=np.full(3, 0.05),
                        init_att_std=np.radians([0.1, 0.1, 0.3]), gnss_sigma_ned=np.array([3.0, 3.0, 5.0]),
                        use_gnss_velocity=False, odometer_time_offset=0.05,
                        nhc_sigma_lateral=0.5, nhc_sigma_vertical=0.2)


KITTI_OUTAGES = ((30.0, 60.0), (20.0, 90.0))   # (start after t0, length) [s]


def kitti_outage_runs(inputs=None, outages=KITTI_OUTAGES, latency: bool = True):
    """Per outage and configuration (INS+odometer+NHC, INS+NHC, INS only = GNSS/INS
    coasting): outage metrics, estimated states, latency. Returns a list of dicts."""
    imu, ref, gnss, odo, nav0 = inputs or kitti_inputs()
    base = kitti_config()
    variants = {"INS+odometer+NHC": (odometry_config(base), odo),
                "INS+NHC (no odometer)": (odometry_config(base, estimate_scale=False), None),
                "INS only": (base, None)}
    rows = []
    for start, length in outages:
        out = (imu.t[0] + start, imu.t[0] + start + length)
        keep = (gnss.t < out[0]) | (gnss.t > out[1])
        for name, (cfg, od) in variants.items():
            lat = None
            imu_run = imu
            if latency:
                imu_run, lat = calibrate_latency(imu, nav0, cfg, gnss, od, keep)
            sol = Navigator(cfg).run(imu_run, nav0, gnss=gnss, odometer=od, gnss_mask=keep)
            om = outage_metrics(compare(sol.trajectory(), ref), [out])["outages"][0]
            rows.append({"outage": (start, length), "config": name, **om, "states": _states(sol),
                         "latency_s": None if lat is None else lat.offset_s,
                         "latency_std_s": None if lat is None else lat.std_s})
    return rows


def kitti_baselines(inputs=None, outage=(30.0, 60.0)):
    """Every baseline on the KITTI drive with one outage (IMU re-timed by the latency of
    the centralized INS/GNSS/odometry configuration)."""
    imu, ref, gnss, odo, nav0 = inputs or kitti_inputs()
    cfg = kitti_config()
    out = (imu.t[0] + outage[0], imu.t[0] + outage[0] + outage[1])
    keep = (gnss.t < out[0]) | (gnss.t > out[1])
    imu_r, lat = calibrate_latency(imu, nav0, odometry_config(cfg), gnss, odo, keep)
    run = run_baselines(imu_r, nav0, cfg, gnss=gnss, odometer=odo, gnss_mask=keep)
    return outage_table(run, ref, [out]), run, lat


def _print_outage_rows(rows, title):
    print(f"\n{title}")
    print(f"{'outage':>9s}  {'configuration':24s} {'latency ms':>11s} {'dist m':>7s} {'end m':>7s} {'max m':>7s} "
          f"{'max %':>6s}  estimated states")
    for r in rows:
        lat = "-" if r["latency_s"] is None else f"{1e3 * r['latency_s']:+.1f}"
        print(f"{r['outage'][1]:4.0f}s@{r['outage'][0]:<3.0f} {r['config']:24s} {lat:>11s} {r['distance_m']:7.0f} "
              f"{r['horizontal_error_end_m']:7.2f} {r['horizontal_error_max_m']:7.2f} {r['percent']:6.2f}  "
              f"{_fmt_states(r['states'])}")


def _print_baselines(table, title, offset=False):
    print(f"\n{title}")
    hdr = f"{'configuration':36s} {'dist m':>7s} {'end m':>7s} {'max m':>7s} {'max %':>6s}"
    if offset:
        hdr += f" | {'end m*':>7s} {'max m*':>7s}"
    print(hdr)
    for r in table:
        o = r["outages"][0]
        line = (f"{r['name']:36s} {o['distance_m']:7.0f} {o['horizontal_error_end_m']:7.2f} "
                f"{o['horizontal_error_max_m']:7.2f} {o['percent']:6.2f}")
        if offset:
            o2 = r["offset_removed"][0]
            line += f" | {o2['horizontal_error_end_m']:7.2f} {o2['horizontal_error_max_m']:7.2f}"
        print(line)
    if offset:
        print("  * after removing the constant N/E offset estimated before the outage")


def kitti_main():
    print("=" * 100)
    print("KITTI 2011_10_03_0042: GNSS SIMULATED from the OXTS reference (1 Hz, 3 m / 5 m white, seed 0); "
          "odometer SIMULATED\nfrom the reference forward speed (+0.5 % scale, 0.05 m/s noise, 10 Hz ticks of "
          "2.13 cm); reference = OXTS RT3003 solution")
    inputs = kitti_inputs()
    w = time.perf_counter()
    rows = kitti_outage_runs(inputs)
    _print_outage_rows(rows, "Outage runs, IMU latency estimated by terranav.estimation.timecal (per configuration)")
    raw = kitti_outage_runs(inputs, latency=False)
    _print_outage_rows(raw, "The same without latency correction (sensitivity)")
    true_scale = 1.0 / 1.005 - 1.0
    print(f"  true odometer scale state (v_true = (1+s) v_meas): {true_scale:+.5f}; PROVENANCE: reference "
          "velocity in the IMU frame z/x -0.47 deg, y/x -0.34 deg")
    table, _, lat = kitti_baselines(inputs)
    _print_baselines(table, f"Baselines, 60 s outage from t0+30 s (IMU re-timed by {1e3 * lat.offset_s:+.1f} ms)")
    print(f"[KITTI wall time {time.perf_counter() - w:.1f} s]")
    return rows, raw, table


# ---------------------------------------------------------------------------------------
# comma2k19
# ---------------------------------------------------------------------------------------
def comma_inputs(data_dir=DATA / COMMA):
    from terranav.experiments.demo import initial_state
    from terranav.io.comma2k19 import load_segment

    seg = load_segment(data_dir)
    t0 = max(seg.imu.t[0], seg.reference.t[0])
    imu = seg.imu.slice_time(t0, seg.reference.t[-1])
    nav0, _ = initial_state(imu, seg.reference, 1.0)
    return imu, seg.reference, seg.gnss, seg.odometer, nav0


def comma_config() -> FilterConfig:
    """Phone-IMU configuration (as the comma2k19 demo) plus: a state for the GNSS-vs-IMU
    time offset (the u-blox stamps are not on the IMU's time, PROVENANCE), the CAN speed
    averaged into 10 Hz blocks (its 83 Hz samples are not independent), mounting sigma
    5 deg (the phone is pitched 3-4 deg)."""
    noise = ImuNoise.from_datasheet(arw_deg_sqrth=0.5, vrw_mps_sqrth=0.2, gyro_bias_dph=200.0, accel_bias_mg=20.0,
                                    corr_time_s=1800.0)
    return FilterConfig(noise=noise, init_pos_std=np.full(3, 2.0), init_vel_std=np.full(3, 0.3),
                        init_att_std=np.radians([1.0, 1.0, 3.0]), gnss_vel_sigma=0.3,
                        estimate_time_offset=True, odometer_sigma=0.1, odometer_max_rate=10.0,
                        mounting_sigma=np.radians(5.0), nhc_sigma_lateral=0.5, nhc_sigma_vertical=0.2)


def comma_runs(inputs=None, length: float = 30.0):
    """30 s u-blox outage in the middle of the segment: every baseline, metrics with and
    without the constant reference offset (estimated before the outage)."""
    imu, ref, gnss, odo, nav0 = inputs or comma_inputs()
    tm = 0.5 * (imu.t[0] + imu.t[-1])
    out = (tm - 0.5 * length, tm + 0.5 * length)
    keep = (gnss.t < out[0]) | (gnss.t > out[1])
    cfg = comma_config()
    run = run_baselines(imu, nav0, cfg, gnss=gnss, odometer=odo, gnss_mask=keep)
    table = outage_table(run, ref, [out], offset_window=(imu.t[0], out[0]))
    # INS + NHC without the odometer, beside
    sol_nhc = Navigator(odometry_config(cfg, estimate_scale=False)).run(imu, nav0, gnss=gnss, gnss_mask=keep)
    e = compare(sol_nhc.trajectory(), ref)
    om = outage_metrics(e, [out])["outages"][0]
    om2 = outage_metrics(remove_constant_offset(e, window=(imu.t[0], out[0])), [out])["outages"][0]
    table.append({"name": "INS/GNSS + NHC (no odometer)", "outages": [om], "offset_removed": [om2]})
    return table, run, out


def comma_main():
    print("=" * 100)
    print("comma2k19 example segment: real phone IMU, real CAN speed as the odometer, real u-blox fixes "
          "removed for 30 s in the middle;\nreference = comma's post-processed camera pose (offset from the "
          "IMU/antenna)")
    w = time.perf_counter()
    table, run, out = comma_runs()
    _print_baselines(table, f"30 s outage [{out[0]:.2f}, {out[1]:.2f}] (t_boot s)", offset=True)
    sol = run.solutions["INS/GNSS/odometry (centralized)"]
    print("  centralized filter estimates: " + _fmt_states(_states(sol)))
    print("  (CAN speed / reference speed over the segment 0.991 -> scale state about +0.009; phone pitch 3-4 deg)")
    print(f"[comma2k19 wall time {time.perf_counter() - w:.1f} s]")
    return table


# ---------------------------------------------------------------------------------------
# Husky (robot_localization test1.bag)
# ---------------------------------------------------------------------------------------
HUSKY_GPS_S = 60.0
#: the robotics package's EKF (odom + IMU) regression end point in its odom frame [m]
RL_END_ODOM = np.array([-40.0454, -76.9988])


def _rot_x(a):
    c, s_ = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]])


def _rot_z(a):
    c, s_ = np.cos(a), np.sin(a)
    return np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])


def _read_csv(path):
    """The PROVENANCE's one-CSV-per-topic conversion of test1.bag (terranav.io.rosbag is
    not in the tree yet; the CSV columns are the bag's message fields)."""
    return np.genfromtxt(path, delimiter=",", names=True)


def husky_inputs(data_dir=DATA / HUSKY, gps_seconds: float = HUSKY_GPS_S):
    """IMU rotated into the vehicle frame (FRD of base_link) with the extrinsic of the
    package's test launch file, odometer speed from the odometry pose increments, GPS,
    the initial state, and the odom-frame alignment (rotation fitted on the GPS of the
    first ``gps_seconds`` only)."""
    from terranav.core import earth
    from terranav.experiments.demo import level_from_specific_force
    from terranav.estimation.odometry import speed_from_poses
    from terranav.core.types import GnssData, ImuData, OdometerData

    ic = _read_csv(data_dir / "imu.csv")
    oc = _read_csv(data_dir / "wheel_odom.csv")
    gc = _read_csv(data_dir / "gps_fix.csv")
    # static_transform_publisher 0 -0.3 0.52 -pi/2 0 pi/2 base_link imu_link (x y z yaw pitch roll):
    # v_base(FLU) = Rz(yaw) Ry(pitch) Rx(roll) v_imu; FLU -> FRD flips y and z
    C_v_imu = np.diag([1.0, -1.0, -1.0]) @ _rot_z(-np.pi / 2) @ _rot_x(np.pi / 2)
    lever_imu_flu = np.array([0.0, -0.3, 0.52])
    lever_odo_b = np.diag([1.0, -1.0, -1.0]) @ (-lever_imu_flu)   # base_link origin from the IMU, FRD
    t = ic["t_header_s"]
    w = np.column_stack([ic["w_x_radps"], ic["w_y_radps"], ic["w_z_radps"]]) @ C_v_imu.T
    f = np.column_stack([ic["a_x_mps2"], ic["a_y_mps2"], ic["a_z_mps2"]]) @ C_v_imu.T
    imu = ImuData(t, w, f, kind="rate", source="husky /imu/data (rotated to base_link FRD)", time_base="unix")
    to, x, y = oc["t_header_s"], oc["x_m"], oc["y_m"]
    yaw_o = 2.0 * np.arctan2(oc["q_z"], oc["q_w"])
    t_mid, v = speed_from_poses(to, x, y, yaw_o)
    odo = OdometerData(t_mid, v, np.full(len(v), 0.05), source="husky odometry pose increments", time_base="unix")
    tg = gc["t_header_s"]
    lla = np.column_stack([np.radians(gc["lat_deg"]), np.radians(gc["lon_deg"]), gc["alt_m"]])
    # the fixes' errors are about 2 m and correlated over seconds (PROVENANCE): 1 Hz, 2 m
    one_hz = np.r_[True, np.diff(np.floor(tg - t[0])) > 0]
    gnss = GnssData(tg[one_hz], lla[one_hz], np.tile([2.0, 2.0, 4.0], (int(one_hz.sum()), 1)),
                    source="husky /fix (1 Hz)", time_base="unix")
    t0 = t[0]
    use = gnss.t < t0 + gps_seconds
    # odom frame -> local E/N: 2-D rotation fitted to the first gps_seconds of GPS
    ne_g = earth.lla_to_local_ne(gnss.lla, gnss.lla[0])
    m = use
    A = np.column_stack([np.interp(gnss.t[m], to, x), np.interp(gnss.t[m], to, y)])
    B = np.column_stack([ne_g[m, 1], ne_g[m, 0]])
    A0, B0 = A - A.mean(0), B - B.mean(0)
    H = A0.T @ B0
    th = float(np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1]))
    yaw_enu0 = float(np.interp(t0, to, np.unwrap(yaw_o))) + th
    psi0 = np.pi / 2 - yaw_enu0
    roll, pitch = level_from_specific_force(f[t < t0 + 1.0].mean(axis=0))
    lla0 = np.array([np.interp(t0, gnss.t[:5], gnss.lla[:5, j]) for j in range(3)])
    v0 = float(np.interp(t0, odo.t, odo.speed))
    nav0 = ins.nav_from(lla0, [v0 * np.cos(psi0), v0 * np.sin(psi0), 0.0], [roll, pitch, psi0])
    align = {"theta_odom_to_enu": th, "odom_xy0": np.array([np.interp(t0, to, x), np.interp(t0, to, y)]),
             "wheel_odom_end": np.array([x[-1], y[-1]]), "psi0": psi0}
    return imu, gnss, use, odo, nav0, lever_odo_b, align


def husky_config(imu, lever_odo_b) -> FilterConfig:
    """IMU white noise from the covariances in the IMU messages (0.02 rad/s, 0.098 m/s^2
    per 30 Hz sample); biases loose; odometer, NHC, scale and mounting; the 10 Hz
    pose-increment speeds jitter by about 0.2 m/s with alternating sign, so they are
    averaged into 2 Hz blocks."""
    fs = 1.0 / float(np.median(np.diff(imu.t)))
    noise = ImuNoise(gyro_arw=0.02 / np.sqrt(fs), accel_vrw=0.098 / np.sqrt(fs),
                     gyro_bias_sigma=np.radians(100.0 / 3600.0), accel_bias_sigma=0.05,
                     gyro_bias_tau=1800.0, accel_bias_tau=1800.0)
    return FilterConfig(noise=noise, init_pos_std=np.array([2.0, 2.0, 4.0]), init_vel_std=np.full(3, 0.05),
                        init_att_std=np.radians([1.0, 1.0, 10.0]), use_gnss_velocity=False,
                        gnss_sigma_ned=np.array([2.0, 2.0, 4.0]), use_nhc=True, estimate_odometer_scale=True,
                        estimate_mounting=True, mounting_sigma=np.radians(3.0), lever_arm_odo_b=lever_odo_b,
                        nhc_sigma_lateral=0.1, nhc_sigma_vertical=0.1, standstill_speed=0.01,
                        odometer_sigma=0.05, odometer_max_rate=2.0)


def _end_vs_gps(traj, gnss, window_s=10.0):
    """Horizontal error at the last GPS fix and over the fixes of the last ``window_s``;
    the solution's horizontal 1-sigma at the end."""
    from terranav.core import earth

    ne_s = earth.lla_to_local_ne(traj.lla, gnss.lla[0])
    ne_g = earth.lla_to_local_ne(gnss.lla, gnss.lla[0])
    late = gnss.t > gnss.t[-1] - window_s
    n = np.interp(gnss.t[late], traj.t, ne_s[:, 0])
    e = np.interp(gnss.t[late], traj.t, ne_s[:, 1])
    err = np.hypot(n - ne_g[late, 0], e - ne_g[late, 1])
    sig = float(np.hypot(*traj.std["pos_ned"][-1, :2])) if traj.std and "pos_ned" in traj.std else float("nan")
    return float(err[-1]), float(err.mean()), sig, ne_s[-1, :2]


def husky_runs(inputs=None):
    from terranav.core import earth

    imu, gnss, use, odo, nav0, lever, align = inputs or husky_inputs()
    cfg = husky_config(imu, lever)
    base = replace(cfg, use_nhc=False, estimate_odometer_scale=False, estimate_mounting=False)
    run = run_baselines(imu, nav0, base, gnss=gnss, odometer=odo, gnss_mask=use, odometry_cfg=cfg,
                        which=("INS only", "odometry only", "INS/odometry", "INS/GNSS",
                               "INS/GNSS/odometry (centralized)", "INS/GNSS/odometry (decentralized)"))
    m = odo.t > imu.t[0] + HUSKY_GPS_S
    dist = float(np.sum(np.abs(odo.speed[m]) * np.gradient(odo.t)[m]))
    ne_g = earth.lla_to_local_ne(gnss.lla, gnss.lla[0])
    ne0 = earth.lla_to_local_ne(nav0[None, 0:3], gnss.lla[0])[0]
    th = align["theta_odom_to_enu"]
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])

    def to_odom(ne):
        return align["odom_xy0"] + R.T @ (np.array([ne[1], ne[0]]) - np.array([ne0[1], ne0[0]]))

    rows = []
    for name, tr in run.trajectories.items():
        e_last, e_mean, sig, ne_end = _end_vs_gps(tr, gnss)
        rows.append({"name": name, "end_error_m": e_last, "end_error_mean10_m": e_mean, "sigma_h_m": sig,
                     "percent": 100.0 * e_last / dist, "end_odom_xy": to_odom(ne_end)})
    sol = run.solutions["INS/GNSS/odometry (centralized)"]
    return {"rows": rows, "distance_m": dist, "gps_end_odom_xy": to_odom(ne_g[-1, :2]),
            "rl_end_odom_xy": RL_END_ODOM, "wheel_odom_end": align["wheel_odom_end"],
            "states": _states(sol, ("odo_scale", "mount_pitch", "mount_yaw", "bg_z")),
            "theta_deg": float(np.degrees(th)), "run": run}


def husky_main():
    print("=" * 100)
    print(f"Husky (robot_localization test1.bag): real wheel odometry, IMU, SBAS GPS; GPS for the first "
          f"{HUSKY_GPS_S:.0f} s only,\nthen IMU + wheel odometry + NHC alone; scored against the last GPS fixes "
          "(no other reference; GPS error about 2 m)")
    w = time.perf_counter()
    r = husky_runs()
    d = r["distance_m"]
    print(f"distance driven without GPS (wheel odometry): {d:.1f} m; odom->ENU rotation fitted on the first "
          f"{HUSKY_GPS_S:.0f} s of GPS: {r['theta_deg']:.2f} deg")
    print(f"{'configuration':36s} {'end m':>7s} {'mean10 m':>9s} {'1sigma m':>9s} {'% dist':>7s}   end in odom frame")
    for row in r["rows"]:
        print(f"{row['name']:36s} {row['end_error_m']:7.2f} {row['end_error_mean10_m']:9.2f} {row['sigma_h_m']:9.2f} "
              f"{row['percent']:7.2f}   x {row['end_odom_xy'][0]:+7.2f} y {row['end_odom_xy'][1]:+7.2f}")
    g, rl, wo = r["gps_end_odom_xy"], r["rl_end_odom_xy"], r["wheel_odom_end"]
    print(f"last GPS fix in the odom frame: x {g[0]:+.2f} y {g[1]:+.2f}; wheel odometry alone ends at "
          f"x {wo[0]:+.2f} y {wo[1]:+.2f} ({np.hypot(*(wo - g)):.1f} m from the GPS)")
    print(f"robotics package EKF (odom + IMU with its magnetic yaw) ends at x {rl[0]:+.2f} y {rl[1]:+.2f}: "
          f"{np.hypot(*(rl - g)):.1f} m from the GPS")
    print("  centralized filter estimates: " + _fmt_states(r["states"]))
    print(f"[Husky wall time {time.perf_counter() - w:.1f} s]")
    return r


def main(argv) -> int:
    which = set(argv) or {"kitti", "comma", "husky"}
    if "kitti" in which:
        kitti_main()
    if "comma" in which:
        comma_main()
    if "husky" in which:
        husky_main()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
