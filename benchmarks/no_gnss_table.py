"""Every measured figure of docs/no-gnss.md: runs without GNSS (issue #19).

    python benchmarks/no_gnss_table.py [--work DIR] [--no-sim]

Runs the shipped examples through the one run path (``terranav.pipeline.run_config``, as
``terranav run`` does; the HTML report switched off) and prints, from each run's metrics
(``drift``: :func:`terranav.estimation.local_start.drift_metrics`, METRICS.md epochs and
horizontal error):

1. The Husky loop without GNSS (examples/husky_no_gps.toml, heading from the first 10 s of
   GPS course; examples/husky_no_gps_unknown_heading.toml): distance, end-point error and its
   percentage, the filter's stated horizontal 1-sigma at the end and the ratio, the shape
   error (RMS after aligning the start point and the initial heading) and the rotation that
   aligns them, the stated heading sigma at the start, after 10 s and at the end.
2. The end point against robot_localization's regression result on the same bag (its EKF,
   IMU + wheel odometry, ends at x = -40.0454, y = -76.9988 m in its odom frame, per
   ../shared/data/robot_localization_husky_test1/PROVENANCE.md; it uses the IMU's absolute
   yaw, so its odom frame is east-north by that IMU's yaw).
3. KITTI 0042 (simulated odometer) and the comma2k19 segment (CAN speed) with no GNSS at all,
   started from the reference's first sample (examples/kitti_0042_no_gnss.toml,
   examples/comma2k19_no_gnss.toml): drift per distance over the whole drive, with the stated
   sigma.
4. (unless --no-sim) The simulated indoor robot of tests/_sim_drives.indoor_runs (10 min at
   1 m/s, turns and stops, MEMS IMU, wheel encoders) with and without ZUPT/ZARU: drift per
   distance and the z-gyro bias estimate against the truth, seeds 0-2.
5. (unless --no-sim) The heading sigma of the INS/odometer filter on a simulated drive with an
   ideal IMU and a 10 deg initial heading error (sigma 10 deg): the error stays, the stated
   sigma shrinks (closed and open loop with the non-holonomic constraints; open loop without
   them it does not).
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: robot_localization's EKF regression end point on test1.bag, odom frame [m] (PROVENANCE.md)
RL_EKF_END_XY = (-40.0454, -76.9988)
HUSKY = ("husky_no_gps", "husky_no_gps_unknown_heading")
DRIVES = ("kitti_0042_no_gnss", "comma2k19_no_gnss")


def run_example(name: str, out: Path, **filter_keys):
    """The shipped example ``name`` (report off; ``filter_keys`` replace [filter] keys)."""
    from terranav.config import load_config
    from terranav.pipeline import run_config

    cfg = load_config(REPO / "examples" / f"{name}.toml")
    cfg = cfg.model_copy(update={"output": cfg.output.model_copy(update={"report": False}),
                                 "filter": cfg.filter.model_copy(update=filter_keys)})
    return run_config(cfg, out / name)


def heading_sigma_at(res, seconds) -> list[float]:
    tr = res.solution
    t = tr.t - tr.t[0]
    s = np.degrees(tr.std["att"][:, 2])
    return [float(np.interp(x, t, s)) for x in seconds]


def husky_tables(work: Path) -> None:
    runs = {n: run_example(n, work) for n in HUSKY}
    print("## Husky test1 without GNSS (GPS only scores)\n")
    print("| example | initial heading | distance [m] | end error [m] | end error [%] | stated 1-sigma at end [m] "
          "| error / sigma | shape RMS [m] | aligning rotation [deg] | heading sigma 0 s / 10 s / end [deg] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n, res in runs.items():
        m = res.metrics
        d = m["drift"]
        head = (f"{m['init_yaw_deg']:.1f} deg from the first 10 s of GPS course" if m.get("init_heading_from")
                else "unknown (0 deg, sigma 104 deg)")
        hs = heading_sigma_at(res, [0.0, 10.0, d["duration_s"]])
        print(f"| {n} | {head} | {d['distance_m']:.1f} | {d['end_error_m']:.2f} | {d['end_error_pct']:.2f} | "
              f"{d['end_sigma_m']:.2f} | {d['end_error_over_sigma']:.1f} | {d['shape_rms_m']:.2f} | "
              f"{d['shape_rotation_deg']:.1f} | {hs[0]:.1f} / {hs[1]:.1f} / {hs[2]:.1f} |")
    gated = run_example("husky_no_gps", work / "gated", gate_probability=0.9999).metrics
    d = gated["drift"]
    print(f"| husky_no_gps with the default innovation gate (0.9999) | as above | {d['distance_m']:.1f} | "
          f"{d['end_error_m']:.2f} | {d['end_error_pct']:.2f} | {d['end_sigma_m']:.2f} | "
          f"{d['end_error_over_sigma']:.1f} | {d['shape_rms_m']:.2f} | {d['shape_rotation_deg']:.1f} | |")
    ol = run_example("husky_no_gps", work / "open_loop", closed_loop=False)
    d = ol.metrics["drift"]
    hs = heading_sigma_at(ol, [0.0, 10.0, d["duration_s"]])
    print(f"| husky_no_gps in the open loop (filter.closed_loop = false) | as above | {d['distance_m']:.1f} | "
          f"{d['end_error_m']:.2f} | {d['end_error_pct']:.2f} | {d['end_sigma_m']:.2f} | "
          f"{d['end_error_over_sigma']:.1f} | {d['shape_rms_m']:.2f} | {d['shape_rotation_deg']:.1f} | "
          f"{hs[0]:.1f} / {hs[1]:.1f} / {hs[2]:.1f} |")
    print(f"\nopen loop: horizontal RMSE {d['horizontal_rmse_m']:.1f} m (closed loop "
          f"{runs['husky_no_gps'].metrics['drift']['horizontal_rmse_m']:.1f} m)")
    print(f"with the gate: odometer updates {gated['updates'].get('odometer')}")
    m = runs["husky_no_gps"].metrics
    print(f"heading source: {m['init_heading_from']}")
    print(f"levelling: {m['levelling']}")
    print(f"odometer updates: {m['updates'].get('odometer')}, zupt: {m['updates'].get('zupt')}")

    print("\n## End point against robot_localization's regression result (odom frame, m)\n")
    d = m["drift"]
    gx, gy = d["ref_end_x_enu_m"], d["ref_end_y_enu_m"]
    print("| end point | x (east) | y (north) | from the GPS end [m] |")
    print("|---|---|---|---|")
    print(f"| GPS (scoring only), from its first fix | {gx:.2f} | {gy:.2f} | 0 |")
    for n, res in runs.items():
        e = res.metrics["drift"]
        print(f"| terranav {n} (local ENU) | {e['end_x_enu_m']:.2f} | {e['end_y_enu_m']:.2f} | "
              f"{math.hypot(e['end_x_enu_m'] - gx, e['end_y_enu_m'] - gy):.2f} |")
    rx, ry = RL_EKF_END_XY
    print(f"| robot_localization EKF (IMU yaw + odometry), its odom frame | {rx:.2f} | {ry:.2f} | "
          f"{math.hypot(rx - gx, ry - gy):.2f} |")
    e = m["drift"]
    print(f"\nterranav husky_no_gps in its REP-103 odom frame (x along the start heading): "
          f"x = {e['end_x_odom_m']:.2f}, y = {e['end_y_odom_m']:.2f} m; its distance to the robot_localization end "
          f"point: {math.hypot(e['end_x_enu_m'] - rx, e['end_y_enu_m'] - ry):.2f} m")


def drive_table(work: Path) -> None:
    print("\n## Cars without GNSS, from the reference's first sample\n")
    print("| example | odometer | duration [s] | distance [m] | end error [m] | drift [% of distance] "
          "| stated 1-sigma at end [m] | error / sigma | horizontal RMSE [m] | shape RMS [m] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in DRIVES:
        d = run_example(n, work).metrics["drift"]
        odo = "simulated from the reference" if n.startswith("kitti") else "CAN speed (real)"
        print(f"| {n} | {odo} | {d['duration_s']:.1f} | {d['distance_m']:.1f} | {d['end_error_m']:.2f} | "
              f"{d['end_error_pct']:.3f} | {d['end_sigma_m']:.2f} | {d['end_error_over_sigma']:.2f} | "
              f"{d['horizontal_rmse_m']:.2f} | {d['shape_rms_m']:.2f} |")


def indoor_table(seeds=(0, 1, 2)) -> None:
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import INDOOR_IMU, indoor_runs

    print("\n## Simulated indoor robot, no GNSS, with and without ZUPT/ZARU at the stops\n")
    print(f"IMU (datasheet): {INDOOR_IMU}; wheel encoders 10 Hz, 0.5 % scale error, 0.02 m/s noise.\n")
    print("| seed | ZUPT/ZARU | distance [m] | end error [m] | drift [%] | stated 1-sigma [m] | horizontal RMSE [m] "
          "| gyro z bias est / true [deg/h] | its 1-sigma [deg/h] | error / sigma |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for seed in seeds:
        r = indoor_runs(seed)
        for zupt in (True, False):
            d = r[zupt]
            e = abs(d["bg_z_est_dph"] - d["bg_z_true_dph"]) / d["bg_z_sigma_dph"]
            print(f"| {seed} | {'yes' if zupt else 'no'} | {d['distance_m']:.1f} | {d['end_error_m']:.2f} | "
                  f"{d['end_error_pct']:.3f} | {d['end_sigma_m']:.2f} | {d['horizontal_rmse_m']:.2f} | "
                  f"{d['bg_z_est_dph']:.1f} / {d['bg_z_true_dph']:.1f} | {d['bg_z_sigma_dph']:.1f} | {e:.2f} |")


def sim_heading_sigma() -> None:
    """An ideal IMU and odometer, a 10 deg heading error (consistent velocity), the filter's
    INS/odometer configuration with NHC: the heading error and its stated sigma over time."""
    from dataclasses import replace

    from terranav.core import ins
    from terranav.core.filter_config import FilterConfig
    from terranav.core.rotation import euler_to_dcm
    from terranav.engine.navigator import Navigator
    from terranav.estimation.local_start import velocity_std
    from terranav.sim.imu import ideal_imu
    from terranav.sim.odometer import simulate_odometer
    from terranav.sim.trajectory import TrajectoryBuilder

    d2r = math.pi / 180
    lla0 = np.array([42.4 * d2r, -71.1 * d2r, 10.0])
    print("\n## Heading sigma without heading information (simulation, ideal IMU and odometer)\n")
    print("A 2 s cruise, 0.3 m/s^2 to +1 m/s, 20 s cruise, a 90 deg turn (radius 10 m), 20 s cruise; NHC and")
    print("odometer sigmas 0.1 / 0.05 m/s, no gate, the start velocity along the wrong heading (a simulated encoder's")
    print("first interval reads 0, which would be a ZUPT at 1 m/s: the starts in motion run without ZUPT).\n")
    print("| start | time [s] | heading error [deg] | stated heading sigma [deg] |")
    print("|---|---|---|---|")
    for speed0, closed, nhc, zupt in ((0.0, True, True, True), (0.0, False, True, True), (0.0, False, False, True),
                                      (0.0, False, False, False), (1.0, True, True, False), (1.0, False, True, False)):
        b = TrajectoryBuilder(lla0, yaw0=0.3, speed0=speed0).cruise(2.0).accelerate(speed0 + 1.0, accel=0.3)
        traj = b.cruise(20.0).turn(np.pi / 2, radius=10.0).cruise(20.0).build()
        imu, truth = ideal_imu(traj, 100.0)
        odo = simulate_odometer(traj, 10.0, speed_noise_std=0.02, seed=3).data
        # the initial velocity sigma carries the heading's (local_start.velocity_std)
        vel_std = velocity_std(np.full(3, 0.05), speed0, 10 * d2r)
        cfg = FilterConfig(init_att_std=np.array([0.5, 0.5, 10.0]) * d2r, init_pos_std=np.full(3, 0.01),
                           init_vel_std=vel_std, use_nhc=nhc, nhc_sigma_lateral=0.1,
                           nhc_sigma_vertical=0.1, odometer_sigma=0.05, gate_probability=1.0,
                           closed_loop=closed, zupt=zupt)
        rpy0 = truth.rpy[0].copy()
        rpy0[2] += 10 * d2r
        v0 = euler_to_dcm(rpy0) @ (euler_to_dcm(truth.rpy[0]).T @ truth.v_n[0])
        tr = Navigator(cfg).run(imu, ins.nav_from(truth.lla[0], v0, rpy=rpy0), odometer=odo).trajectory()
        if speed0 > 0 and closed:
            sv, sp = vel_std[0], 10 * d2r
            bound = sv * sp / math.hypot(sv, speed0 * sp)
            print(f"| (linear-model floor at {speed0:.0f} m/s cruise: velocity sigma {sv:.3f} m/s, "
                  f"s_v s_psi / sqrt(s_v^2 + v^2 s_psi^2)) | | | {math.degrees(bound):.2f} |")
        for ts in (0.0, 2.0, 5.0, 10.0, 20.0, 40.0):
            i = int(np.searchsorted(tr.t - tr.t[0], ts))
            err = (tr.rpy[i, 2] - truth.rpy[i, 2] + math.pi) % (2 * math.pi) - math.pi
            print(f"| {speed0:.0f} m/s, {'closed' if closed else 'open'} loop, {'NHC' if nhc else 'no NHC'}, "
                  f"{'ZUPT' if zupt else 'no ZUPT'} | {ts:.0f} | {math.degrees(err):.2f} | {math.degrees(tr.std['att'][i, 2]):.2f} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=None, help="keep the output folders here")
    ap.add_argument("--no-sim", action="store_true", help="skip the simulated tables")
    ap.add_argument("--sim-only", action="store_true", help="only the simulated heading-sigma table")
    a = ap.parse_args(argv)
    if a.sim_only:
        sim_heading_sigma()
        return
    with tempfile.TemporaryDirectory() as tmp:
        husky_tables(a.work or Path(tmp))
        drive_table(a.work or Path(tmp))
    if not a.no_sim:
        indoor_table()
        sim_heading_sigma()


if __name__ == "__main__":
    main()
