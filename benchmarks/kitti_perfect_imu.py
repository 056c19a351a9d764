"""How much of KITTI 0042's GNSS/INS error is the real IMU's? The same filter
(terranav kitti --mode gnss-ins: reference init, timecal, the settings of examples/kitti_0042_highway.toml) on

* the real OXTS IMU, with GNSS simulated from the OXTS solution (1 Hz, 3 m / 5 m);
* a perfect IMU: the ideal IMU of a spline through the OXTS solution
  (terranav.sim.from_trajectory.SplineTrajectory, 0.5 s knots), with GNSS simulated from
  that spline with the same noise draws, scored against the spline.

Prints the forward and smoothed horizontal RMSE for seeds 0-9 (METRICS.md definitions).

Usage: python benchmarks/kitti_perfect_imu.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import accuracy as A  # noqa: E402

from terranav.core import ins  # noqa: E402
from terranav.estimation import timecal
from terranav.analysis.evaluate import compare  # noqa: E402
from terranav.io import kitti  # noqa: E402
from terranav.experiments.kitti import KITTI_TIMECAL_FIT_RISE, kitti_filter_config  # noqa: E402
from terranav.engine.navigator import Navigator  # noqa: E402
from terranav.sim.from_trajectory import SplineTrajectory  # noqa: E402
from terranav.sim.imu import ideal_imu  # noqa: E402


def rmse(sol, ref):
    f = compare(sol.trajectory(), ref).e_h
    s = compare(sol.trajectory(smoothed=True), ref).e_h
    return float(np.sqrt(np.mean(f ** 2))), float(np.sqrt(np.mean(s ** 2)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    a = ap.parse_args()
    ox = kitti.read_oxts(A.DATA / A.KITTI)
    ref = ox.reference
    cfg = kitti_filter_config("gnss-ins", smoother=True)   # what terranav kitti --mode gnss-ins --smoother runs
    t0 = float(ox.imu.t[0])
    sp = SplineTrajectory(ref, knot_spacing_s=0.5)
    imu_p, truth = ideal_imu(sp, 100.0, kind="rate")
    nav0_p = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    print(f"spline through the OXTS solution: fit rms {sp.fit_residual['position_rms_m']:.4f} m, "
          f"path {sp.total_distance:.1f} m")
    print("| seed | real IMU: offset [ms] | fwd [m] | smoother [m] | perfect IMU: fwd [m] | smoother [m] |")
    print("|---|---|---|---|---|---|")
    rows = []
    for s in range(a.seeds):
        g = kitti.simulate_gnss(ref, 1.0, 3.0, 5.0, s)
        est = timecal.estimate_time_offset(ox.imu, g, lambda tau: ins.nav_from_reference(ref, t0, tau), cfg,
                                           search_s=(-0.2, 0.2), fit_rise=KITTI_TIMECAL_FIT_RISE)
        imu_r = timecal.apply_offset(ox.imu, est.offset_s)
        real = rmse(Navigator(cfg).run(imu_r, ins.nav_from_reference(ref, t0, est.offset_s), gnss=g), ref)
        gp = kitti.simulate_gnss(truth, 1.0, 3.0, 5.0, s)
        perf = rmse(Navigator(cfg).run(imu_p, nav0_p, gnss=gp), truth)
        rows.append((est.offset_s, *real, *perf))
        print(f"| {s} | {1e3 * est.offset_s:+.1f} | {real[0]:.3f} | {real[1]:.3f} | {perf[0]:.3f} | {perf[1]:.3f} |")
    m = np.mean(np.array(rows), axis=0)
    print(f"| mean | {1e3 * m[0]:+.1f} | {m[1]:.3f} | {m[2]:.3f} | {m[3]:.3f} | {m[4]:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
