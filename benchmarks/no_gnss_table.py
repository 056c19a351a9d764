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
7. The Husky with GNSS arriving after 120 s (examples/husky_gps_after_120s.toml, issue #19
   point 5): errors and stated sigma before and after the first used fix, forward and smoothed.
6. The Husky cold start of issue #18 (examples/husky_gps_60s_cold.toml: heading bank from
   several first hypotheses, GPS for the first 60 s only; against the same example started
   from the GPS course): heading at 0/10/30 s and the end-of-outage error per distance.
(unless --no-sim) The course heading's sigma over 60 simulated draws of fixes that understate
   their noise (2 m reporting 0.9 m), against the actual heading errors.
5. (unless --no-sim) The heading sigma and NEES of the INS/odometer filter over 50 simulated
   straight drives with a heading error drawn from its 10 deg sigma: the diagonal initial
   covariance, the correlated one (local_start.velocity_attitude_cov), and that with
   filter.yaw_nullspace_reset; then over 30 stop-and-go drives with turns and ZUPT/ZARU at
   45 deg latitude, plain and with filter.yaw_nullspace_reset.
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


def run_example(name: str, out: Path, odometer_keys: dict | None = None, run_keys: dict | None = None,
                **filter_keys):
    """The shipped example ``name`` (report off; ``filter_keys`` replace [filter] keys,
    ``odometer_keys`` [odometer] keys, ``run_keys`` [run] keys)."""
    from terranav.config import load_config
    from terranav.pipeline import run_config

    cfg = load_config(REPO / "examples" / f"{name}.toml")
    upd = {"output": cfg.output.model_copy(update={"report": False}),
           "filter": cfg.filter.model_copy(update=filter_keys)}
    if odometer_keys:
        upd["odometer"] = cfg.odometer.model_copy(update=odometer_keys)
    if run_keys:
        upd["run"] = cfg.run.model_copy(update=run_keys)
    cfg = cfg.model_copy(update=upd)
    return run_config(cfg, out / name)


def husky_row(label: str, res) -> str:
    d = res.metrics["drift"]
    hs = heading_sigma_at(res, [0.0, 10.0, d["duration_s"]])
    return (f"| {label} | {d['distance_m']:.1f} | {d['end_error_m']:.2f} | {d['end_error_pct']:.2f} | "
            f"{d['end_sigma_m']:.2f} | {d['end_error_over_sigma']:.1f} | {d['shape_rms_m']:.2f} | "
            f"{d['shape_rotation_deg']:.1f} | {hs[0]:.1f} / {hs[1]:.1f} / {hs[2]:.1f} |")


def odometer_scale_check(res) -> str:
    """The filter's odometer-scale estimate and sigma at the end against the GPS: the GPS
    path length over 2 s steps divided by the odometer's over the same steps, minus one."""
    up = res.filter_solution.updates
    j = up.names.index("odo_scale")
    ref, odo = res.inputs.reference, res.inputs.odometer
    ref_ned = __import__("terranav.core.earth", fromlist=["x"]).lla_to_ned(ref.lla, ref.lla[0])
    t = np.arange(max(ref.t[0], odo.t[0]), min(ref.t[-1], odo.t[-1]), 2.0)
    d_gps = np.sum(np.hypot(*np.diff(np.c_[np.interp(t, ref.t, ref_ned[:, 0]),
                                          np.interp(t, ref.t, ref_ned[:, 1])], axis=0).T))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (odo.speed[1:] + odo.speed[:-1]) * np.diff(odo.t))])
    d_odo = float(np.interp(t[-1], odo.t, cum) - np.interp(t[0], odo.t, cum))
    return (f"odometer scale: estimate {100 * up.estimates[-1, j]:+.1f} % with sigma {100 * up.std[-1, j]:.1f} % "
            f"at the end (prior 10 %); GPS path over 2 s steps {d_gps:.1f} m against the odometer's {d_odo:.1f} m: "
            f"{100 * (d_gps / d_odo - 1):+.1f} %")


def scale_trace(res, seconds=(5, 10, 20, 40, 60, 100, 150, 200, 300, 390)) -> str:
    """The filter's odometer-scale estimate +- sigma [%] at ``seconds`` after the start."""
    up = res.filter_solution.updates
    j = up.names.index("odo_scale")
    t = up.t - up.t[0]
    idx = [min(int(np.searchsorted(t, x)), len(t) - 1) for x in seconds]
    return ", ".join(f"{x} s {100 * up.estimates[i, j]:+.1f} +- {100 * up.std[i, j]:.1f}" for x, i in zip(seconds, idx))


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
    variants = {}
    for name, keys, odo, label in (
            ("husky_no_gps", {"yaw_nullspace_reset": False}, None,
             "husky_no_gps without filter.yaw_nullspace_reset (the plain EKF) | as above"),
            ("husky_no_gps_unknown_heading", {"yaw_nullspace_reset": False}, None,
             "husky_no_gps_unknown_heading without filter.yaw_nullspace_reset | unknown"),
            ("husky_no_gps", {"zupt": False}, None, "husky_no_gps without ZUPT/ZARU | as above"),
            ("husky_no_gps", {}, {"estimate_scale": False}, "husky_no_gps, odometer scale not estimated | as above"),
            ("husky_no_gps", {}, {"scale_sigma": 0.02}, "husky_no_gps, odometer scale prior 2 % (not 10 %) | as above"),
            ("husky_no_gps", {}, {"scale_consider": True},
             "husky_no_gps, odometer scale a consider state (odometer.scale_consider, prior 10 %) | as above"),
            ("husky_no_gps", {}, {"scale_consider": True, "scale_sigma": 0.02},
             "husky_no_gps, odometer scale a consider state, prior 2 % | as above"),
            ("husky_no_gps", {"closed_loop": False, "yaw_nullspace_reset": False}, None,
             "husky_no_gps in the open loop (filter.closed_loop = false), plain EKF | as above")):
        tag = name + "_" + "_".join([*keys, *(odo or {})])
        rr = run_example(name, work / tag, odometer_keys=odo, **keys)
        variants[tag] = rr
        print(husky_row(label, rr))
    ol = variants["husky_no_gps_closed_loop_yaw_nullspace_reset"]
    d = ol.metrics["drift"]
    print(f"\nopen loop: horizontal RMSE {d['horizontal_rmse_m']:.1f} m (closed loop "
          f"{runs['husky_no_gps'].metrics['drift']['horizontal_rmse_m']:.1f} m)")
    print(f"with the gate: odometer updates {gated['updates'].get('odometer')}")
    m = runs["husky_no_gps"].metrics
    print(f"heading source: {m['init_heading_from']}")
    print(f"levelling: {m['levelling']}")
    print(f"odometer updates: {m['updates'].get('odometer')}, zupt: {m['updates'].get('zupt')}")
    print(odometer_scale_check(runs["husky_no_gps"]))
    print("without filter.yaw_nullspace_reset: " + odometer_scale_check(variants["husky_no_gps_yaw_nullspace_reset"]))
    print("with the scale prior 2 %: " + odometer_scale_check(variants["husky_no_gps_scale_sigma"]))
    print("without ZUPT/ZARU: " + odometer_scale_check(variants["husky_no_gps_zupt"]))
    for tag, label in (("husky_no_gps", "prior 10 %"), ("husky_no_gps_scale_sigma", "prior 2 %")):
        print(f"odometer scale over the run ({label}): " + scale_trace(runs.get(tag) or variants[tag]))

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


def husky_ablation_table(work: Path) -> None:
    """Where the plain EKF's heading information came from on the Husky (filter.yaw_nullspace_reset
    off): the states and constraints switched off one at a time, the heading sigma over time,
    and the yaw-variance decrease at each update summed per measurement type over the first
    10 s (the update log's posterior sigmas; the propagation between updates is not
    subtracted, so this slightly understates the decrease)."""
    print("\n## Husky, the plain EKF's heading information (filter.yaw_nullspace_reset = false)\n")
    print("| switched off | heading sigma 0 / 5 / 10 s / end [deg] | yaw-variance decrease in 0-10 s, as a sigma "
          "[deg]: odometer/NHC rows / ZUPT | the same over the run |")
    print("|---|---|---|---|")
    cases = (("nothing (husky_no_gps, plain)", {}, None),
             ("mounting states", {}, {"estimate_mounting": False}),
             ("odometer scale state", {}, {"estimate_scale": False}),
             ("odometer lever arm (set to 0)", {}, {"lever_arm_m": [0.0, 0.0, 0.0]}),
             ("non-holonomic constraints", {}, {"nhc": False}),
             ("ZUPT/ZARU", {"zupt": False}, None),
             ("mounting, scale, lever arm and ZUPT together", {"zupt": False},
              {"estimate_mounting": False, "estimate_scale": False, "lever_arm_m": [0.0, 0.0, 0.0]}))
    from terranav.engine.filter_kernel import EVENT_NAMES

    for label, fk, ok in cases:
        res = run_example("husky_no_gps", work / f"abl_{len(label)}", odometer_keys=ok, yaw_nullspace_reset=False,
                          **fk)
        d = res.metrics["drift"]
        hs = heading_sigma_at(res, [0.0, 5.0, 10.0, d["duration_s"]])
        up = res.filter_solution.updates
        k = up.names.index("phi_D")
        dv = np.diff(up.std[:, k] ** 2)
        kind = up.kind[1:]
        t = up.t[1:] - up.t[0]

        def dec(sel):
            return float(np.degrees(np.sqrt(max(-dv[sel & (dv < 0)].sum(), 0.0)))) + 0.0
        early = t < 10.0
        cols = [f"{dec(early & (kind == c)):.2f}" for c in (EVENT_NAMES.index("odometer"), EVENT_NAMES.index("zupt"))]
        allr = [f"{dec(kind == c):.2f}" for c in (EVENT_NAMES.index("odometer"), EVENT_NAMES.index("zupt"))]
        print(f"| {label} | {' / '.join(f'{x:.1f}' for x in hs)} | {' / '.join(cols)} | {' / '.join(allr)} |")


def husky_cold_table(work: Path, yaw0s=(0.0, 17.0, 43.0, -161.0)) -> None:
    """Issue #18's Husky bullet: examples/husky_gps_60s_cold.toml (heading bank, GPS for the
    first 60 s, then none to the end) from several first hypotheses, and the same example
    started from the GPS course (run.init = "gnss") instead: the start heading, the heading
    at 10 and 30 s, and the error at the end of the outage (horizontal, at the last GPS fix)
    per GPS path length in the outage (2 s steps)."""
    from terranav.analysis.compare import compare
    from terranav.core import earth

    print("\n## Husky cold start (issue #18): heading bank on GPS + wheels, GPS only for the first 60 s\n")
    print("| start | first hypothesis [deg] | heading at 0 / 10 / 30 s [deg] | its sigma at 30 s [deg] "
          "| GPS fixes used | error at the end of the outage [m] | distance in the outage [m] | [% of it] "
          "| stated 1-sigma at the end [m] |")
    print("|---|---|---|---|---|---|---|---|---|")
    yaw30 = []
    runs = [("bank", y, {"align_yaw0_deg": y}) for y in yaw0s]
    runs.append(("GPS course (init = gnss, 0.3 m/s)", None, {"init": "gnss", "init_min_speed_mps": 0.3}))
    for label, y0, keys in runs:
        res = run_example("husky_gps_60s_cold", work / f"cold_{label[:4]}_{y0}", run_keys=keys)
        tr, ref = res.solution, res.inputs.reference
        e = compare(tr, ref)
        sh = np.hypot(e.std["pos"][-1, 0], e.std["pos"][-1, 1])
        t = tr.t - tr.t[0]
        yaw = np.degrees(np.unwrap(tr.rpy[:, 2]))
        ys = [float(np.interp(x, t, yaw)) for x in (0.0, 10.0, 30.0)]
        if y0 is not None:
            yaw30.append(ys[2])
        s30 = float(np.degrees(np.interp(30.0, t, tr.std["att"][:, 2])))
        ned = earth.lla_to_ned(ref.lla, ref.lla[0])
        t_out = res.metrics["outage_intervals_s"][0][0]
        tt = np.arange(t_out, ref.t[-1], 2.0)
        dist = float(np.sum(np.hypot(np.diff(np.interp(tt, ref.t, ned[:, 0])), np.diff(np.interp(tt, ref.t, ned[:, 1])))))
        n_fix = res.metrics["updates"]["gnss_pos"]["accepted"]
        print(f"| {label} | {'' if y0 is None else f'{y0:.0f}'} | {ys[0]:.1f} / {ys[1]:.1f} / {ys[2]:.1f} | {s30:.2f} | "
              f"{n_fix} | {e.e_h[-1]:.2f} | {dist:.1f} | {100 * e.e_h[-1] / dist:.2f} | {sh:.2f} |")
    print(f"\nbank: spread of the heading at 30 s over the first hypotheses {max(yaw30) - min(yaw30):.2f} deg")


def husky_late_gnss_table(work: Path) -> None:
    """Issue #19 point 5: examples/husky_gps_after_120s.toml (no GNSS in the filter for the
    first 120 s, a local start tied to the first used fix; then GNSS/INS/odometry, smoothed):
    the horizontal error (against the GPS) and the stated sigma before the first used fix, just
    after it and over the rest, forward and smoothed."""
    from terranav.analysis.compare import compare

    res = run_example("husky_gps_after_120s", work)
    t_fix = res.metrics["outage_intervals_s"][0][1]
    print("\n## Husky, GNSS arriving after 120 s (local start tied to the first fix)\n")
    print(f"start: {res.metrics['origin']}\n")
    print("| solution | span | horizontal RMS [m] | max [m] | median stated 1-sigma [m] | max error / sigma |")
    print("|---|---|---|---|---|---|")
    for label, tr in (("forward", res.solution), ("smoothed", res.smoothed)):
        e = compare(tr, res.inputs.reference)
        sh = np.hypot(e.std["pos"][:, 0], e.std["pos"][:, 1])
        for span, m in (("before the first fix", e.t < t_fix), ("first 10 s after it", (e.t >= t_fix) & (e.t < t_fix + 10)),
                        ("from 10 s after it to the end", e.t >= t_fix + 10)):
            print(f"| {label} | {span} | {np.sqrt(np.mean(e.e_h[m] ** 2)):.2f} | {e.e_h[m].max():.2f} | "
                  f"{np.median(sh[m]):.2f} | {np.max(e.e_h[m] / sh[m]):.1f} |")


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
    print("\nThe odometer scale without GNSS, seed 0, encoders with a 3 % scale error (the filter's true scale "
          f"{100 * (1 / 1.03 - 1):+.2f} %), scale prior 5 %, ZUPT/ZARU on (tests/test_no_gnss.py):\n")
    print("| odometer scale | estimate [%] | its 1-sigma [%] | end error [m] | stated 1-sigma [m] | horizontal RMSE [m] |")
    print("|---|---|---|---|---|---|")
    for label, kw in (("estimated", {}), ("consider state (odometer.scale_consider)", {"odometer_scale_consider": True})):
        d = indoor_runs(0, odo_scale_error=0.03, zupt_cases=(True,), odometer_scale_sigma=0.05, **kw)[True]
        print(f"| {label} | {100 * d['odo_scale_est']:+.2f} | {100 * d['odo_scale_sigma']:.2f} | {d['end_error_m']:.2f} | "
              f"{d['end_sigma_m']:.2f} | {d['horizontal_rmse_m']:.2f} |")


def course_heading_sigma(n_runs: int = 60) -> None:
    """The course heading's sigma when the fixes understate their noise (2 m white noise
    reporting 0.9 m; a robot at 2 m/s over the 10 s window, as tests/test_no_gnss.py): the
    stated sigma (chord sigma x sqrt(chi2/dof) of the track fit) against the actual errors."""
    from terranav.core.imu import IMU_PRESETS
    from terranav.estimation.local_start import heading_from_course, level_at_start
    from terranav.sim.gnss import simulate_gnss
    from terranav.sim.imu import corrupt_imu, ideal_imu
    from terranav.sim.odometer import simulate_odometer
    from terranav.sim.trajectory import TrajectoryBuilder

    lla0 = np.array([math.radians(42.37), math.radians(-71.15), 10.0])
    print("\n## Course heading sigma from the fixes' scatter (simulation)\n")
    print(f"{n_runs} draws; fixes 2.5 Hz with 2 m white noise reporting 0.9 m; 2 m/s, 10 s window.\n")
    print("| turn in the window [rad] | sigma from the stated 0.9 m [deg] | stated sigma, RMS over the draws [deg] "
          "| actual heading error, RMS [deg] | heading NEES |")
    print("|---|---|---|---|---|")
    for turn in (0.0, 0.6):
        b = TrajectoryBuilder(lla0, yaw0=-0.6, speed0=2.0)
        b = b.turn(turn, radius=20.0 / max(turn, 1e-9)) if turn else b.cruise(10.0)
        traj = b.cruise(10.0).build()
        imu0, truth = ideal_imu(traj, 100.0)
        err, std = [], []
        for seed in range(n_runs):
            imu, _ = corrupt_imu(imu0, IMU_PRESETS["mems"], seed=seed)
            odo = simulate_odometer(traj, 10.0, speed_noise_std=0.02, seed=100 + seed).data
            g = simulate_gnss(traj, 2.5, sigma_ned=(2.0, 2.0, 4.0), report_std=(0.9, 0.9, 1.8), seed=300 + seed).data
            lev = level_at_start(imu, odo)
            h, s, _ = heading_from_course(imu, odo, g, window_s=10.0, roll=lev["roll"], pitch=lev["pitch"])
            err.append((h - truth.rpy[0, 2] + math.pi) % (2 * math.pi) - math.pi)
            std.append(s)
        err, std = np.array(err), np.array(std)
        chord = 20.0 * (math.sin(turn / 2) / (turn / 2) if turn else 1.0)
        print(f"| {turn:.1f} | {math.degrees(math.atan2(math.sqrt(2) * 0.9, chord)):.2f} | "
              f"{math.degrees(np.sqrt(np.mean(std ** 2))):.2f} | {math.degrees(np.sqrt(np.mean(err ** 2))):.2f} | "
              f"{np.mean((err / std) ** 2):.2f} |")


def sim_heading_sigma(n_runs: int = 50) -> None:
    """Monte Carlo of the heading without heading information (tests/_sim_drives.
    straight_heading_runs): the stated heading sigma and the heading NEES over time for the
    diagonal initial covariance, the correlated one, and the correlated one with the heading
    nullspace kept through the closed-loop corrections (filter.yaw_nullspace_reset)."""
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import straight_heading_runs

    print("\n## Heading sigma without heading information (simulation, Monte Carlo)\n")
    print(f"{n_runs} runs of a straight 60 s drive at 2 m/s (MEMS IMU of section 4, wheel encoders 10 Hz, "
          "odometer + NHC, no ZUPT, no GNSS), heading error drawn from N(0, 10 deg), tilt from N(0, 0.5 deg), "
          "the initial velocity the odometer's speed along the wrong heading.\n")
    print("| initial covariance | kernel | time [s] | mean stated heading sigma [deg] | RMS heading error [deg] "
          "| RMS heading change since 0 s [deg] | heading NEES |")
    print("|---|---|---|---|---|---|---|")
    for corr, reset in ((False, False), (True, False), (True, True)):
        r = straight_heading_runs(n_runs, correlated=corr, yaw_nullspace_reset=reset)
        e, s = r["err"], r["std"]
        for k, t in enumerate(r["t"]):
            print(f"| {'correlated (velocity_attitude_cov)' if corr else 'diagonal, speed x heading sigma'} | "
                  f"{'yaw_nullspace_reset' if reset else 'plain'} | {t:.0f} | {np.degrees(s[:, k].mean()):.2f} | "
                  f"{np.degrees(np.sqrt(np.mean(e[:, k] ** 2))):.2f} | "
                  f"{np.degrees(np.sqrt(np.mean((e[:, k] - e[:, 0]) ** 2))):.2f} | "
                  f"{np.mean((e[:, k] / s[:, k]) ** 2):.2f} |")
    n_sg = 30
    print(f"\n{n_sg} runs of a 3-minute stop-and-go drive at 1 m/s at 45 deg latitude (5 s legs, 90 deg turns of "
          "radius 3 m, a 6 s stop after every second leg, ZUPT/ZARU on; same IMU, odometer and draws), the correlated "
          "initial covariance:\n")
    print("| kernel | time [s] | mean stated heading sigma [deg] | RMS heading error [deg] | heading NEES |")
    print("|---|---|---|---|---|")
    for reset in (False, True):
        r = straight_heading_runs(n_sg, stops=True, duration_s=181.0, speed_mps=1.0, zupt=True, lat_deg=45.0,
                                  yaw_nullspace_reset=reset)
        e, s = r["err"], r["std"]
        for k, t in enumerate(r["t"]):
            print(f"| {'yaw_nullspace_reset' if reset else 'plain'} | {t:.0f} | {np.degrees(s[:, k].mean()):.2f} | "
                  f"{np.degrees(np.sqrt(np.mean(e[:, k] ** 2))):.2f} | {np.mean((e[:, k] / s[:, k]) ** 2):.2f} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=None, help="keep the output folders here")
    ap.add_argument("--no-sim", action="store_true", help="skip the simulated tables")
    ap.add_argument("--sim-only", action="store_true", help="only the simulated heading-sigma table")
    ap.add_argument("--course-only", action="store_true", help="only the course-heading sigma table")
    a = ap.parse_args(argv)
    if a.course_only:
        course_heading_sigma()
        return
    if a.sim_only:
        sim_heading_sigma()
        return
    with tempfile.TemporaryDirectory() as tmp:
        husky_tables(a.work or Path(tmp))
        husky_ablation_table(a.work or Path(tmp))
        husky_cold_table(a.work or Path(tmp))
        husky_late_gnss_table(a.work or Path(tmp))
        drive_table(a.work or Path(tmp))
    if not a.no_sim:
        course_heading_sigma()
        indoor_table()
        sim_heading_sigma()


if __name__ == "__main__":
    main()
