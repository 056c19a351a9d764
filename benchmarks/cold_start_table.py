"""Cold starts (issue #18): navigating without a reference state at the first sample.

KITTI 0042 (real OXTS IMU, GNSS simulated from the OXTS solution at 1 Hz / 3 m, seed 0;
odometer simulated in gnss-ins-odo) through the pipeline of ``terranav kitti DRIVE --mode M
--init self --smoother`` (IMU time offset estimated over the whole drive, after the start):
the heading bank (``run.align = "bank"``, :mod:`terranav.estimation.heading_bank`) with the
first heading hypothesis ``run.align_yaw0_deg`` drawn uniformly from [-180, 180) deg
(``--draws`` draws, numpy seed 18), today's in-motion fit (``run.align = "fit"``) and the
reference-initialized run (``--init reference``) it is measured against. Every figure is
:mod:`terranav.analysis.evaluate` (METRICS.md) at the reference epochs.

Columns: yaw error at 10 s and 30 s after the first sample (the vehicle moves from the first
sample on), its maximum from 10 s and from 30 s to the end, forward horizontal RMSE from 10 s
on, smoothed horizontal RMSE over the whole drive (start included), the IMU time offset.

Usage::

    python benchmarks/cold_start_table.py                 # both modes, 20 draws (~15 min)
    python benchmarks/cold_start_table.py --draws 3 --modes gnss-ins
    python benchmarks/cold_start_table.py --demo          # also the comma2k19 demo rows
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import accuracy as A  # noqa: E402

#: the issue's acceptance: yaw < 2 deg from 10 s, < 0.5 deg from 30 s; RMSE within 10 %
YAW_10S_DEG, YAW_30S_DEG, RMSE_RATIO = 2.0, 0.5, 1.10


def yaw_error_deg(traj, reference) -> tuple[np.ndarray, np.ndarray]:
    """Times since the solution's start [s] and |yaw error| [deg] at the reference epochs."""
    from terranav.analysis import evaluate as ev

    e = ev.compare(traj, reference)
    return e.t - float(traj.t[0]), np.degrees(np.abs(e.att[:, 2]))


def kitti_case(mode: str, init: str, align: str | None = None, yaw0_deg: float = 0.0, folder=None) -> dict:
    """One KITTI 0042 run (module docstring) and its figures."""
    sets = None
    if init == "self":
        sets = {"run": {"align": align or "bank", "align_yaw0_deg": float(yaw0_deg)}}
    res = A.kitti_run(folder, table_sets=sets, mode=mode, smoother=True, time_offset="estimate", init=init)
    inp, sol = res.inputs, res.filter_solution
    t0 = float(inp.imu.t[0])
    s10 = A.score(sol, inp.reference, inp.gnss, t_from=t0 + 10.0)
    s0 = A.score(sol, inp.reference, inp.gnss)
    tt, ey = yaw_error_deg(sol.trajectory(), inp.reference)
    al = res.metrics.get("alignment", {})
    return {"mode": mode, "init": init, "align": al.get("method", "reference"), "yaw0_deg": float(yaw0_deg),
            "start_s": float(sol.t[0] - t0),
            "yaw_at_10s_deg": float(np.interp(10.0, tt, ey)), "yaw_at_30s_deg": float(np.interp(30.0, tt, ey)),
            "yaw_max_from_10s_deg": float(ey[tt >= 10.0].max()), "yaw_max_from_30s_deg": float(ey[tt >= 30.0].max()),
            "fwd_rmse_from_10s_m": s10["fwd"]["horizontal_rmse_m"], "fwd_rmse_m": s0["fwd"]["horizontal_rmse_m"],
            "smooth_rmse_m": s0["smooth"]["horizontal_rmse_m"], "yaw_rmse_from_10s_deg": s10["fwd"]["yaw_rmse_deg"],
            "offset_ms": 1e3 * res.metrics["time_offset"]["offset_s"],
            "bank_yaw_best_deg": al.get("bank_yaw_best_deg"), "bank_margin": al.get("bank_margin")}


def kitti_rows(modes=("gnss-ins", "gnss-ins-odo"), draws: int = 20, folder=None, progress=print) -> dict:
    """``{mode: {"reference": row, "fit": row, "bank": [row per draw]}}``."""
    rng = np.random.default_rng(18)
    yaw0s = rng.uniform(-180.0, 180.0, draws)
    out = {}
    for mode in modes:
        w = time.perf_counter()
        ref = kitti_case(mode, "reference", folder=folder)
        fit = kitti_case(mode, "self", "fit", folder=folder)
        bank = []
        for y in yaw0s:
            bank.append(kitti_case(mode, "self", "bank", y, folder=folder))
            if progress:
                progress(f"  {mode} draw {len(bank)}/{draws}: yaw0 {y:+7.1f} deg -> yaw@10s "
                         f"{bank[-1]['yaw_at_10s_deg']:.2f} deg, fwd {bank[-1]['fwd_rmse_from_10s_m']:.3f} m")
        out[mode] = {"reference": ref, "fit": fit, "bank": bank, "wall_s": time.perf_counter() - w}
    return out


def _line(label, r):
    return (f"| {label} | {r['yaw_at_10s_deg']:.2f} | {r['yaw_max_from_10s_deg']:.2f} | {r['yaw_at_30s_deg']:.2f} | "
            f"{r['yaw_max_from_30s_deg']:.2f} | {r['fwd_rmse_from_10s_m']:.3f} | {r['smooth_rmse_m']:.3f} | "
            f"{r['offset_ms']:+.1f} |")


def format_kitti(rows: dict) -> str:
    head = ("| run | yaw err @10 s [deg] | max from 10 s | @30 s | max from 30 s | fwd RMSE from 10 s [m] "
            "| smoothed RMSE, whole drive [m] | IMU offset [ms] |")
    lines = []
    for mode, r in rows.items():
        ref, fit, bank = r["reference"], r["fit"], r["bank"]
        lines += ["", f"KITTI 0042, {mode}, GNSS simulated 1 Hz / 3 m (seed 0), init self, {len(bank)} draws "
                  "of the first heading hypothesis in [-180, 180) deg", "", head, "|" + "---|" * 8,
                  _line("reference init", ref), _line(f"align = fit ({fit['align']})", fit)]
        keys = ["yaw_at_10s_deg", "yaw_max_from_10s_deg", "yaw_at_30s_deg", "yaw_max_from_30s_deg",
                "fwd_rmse_from_10s_m", "smooth_rmse_m", "offset_ms"]
        worst = {k: max(b[k] for b in bank) for k in keys}
        worst["offset_ms"] = max((b["offset_ms"] for b in bank), key=abs)
        best = {k: min(b[k] for b in bank) for k in keys}
        lines += [_line("align = bank, best of the draws", best), _line("align = bank, worst of the draws", worst)]
        n10 = sum(b["yaw_max_from_10s_deg"] < YAW_10S_DEG for b in bank)
        n30 = sum(b["yaw_max_from_30s_deg"] < YAW_30S_DEG for b in bank)
        a10 = sum(b["yaw_at_10s_deg"] < YAW_10S_DEG for b in bank)
        a30 = sum(b["yaw_at_30s_deg"] < YAW_30S_DEG for b in bank)
        f_ok = sum(b["fwd_rmse_from_10s_m"] <= RMSE_RATIO * ref["fwd_rmse_from_10s_m"] for b in bank)
        s_ok = sum(b["smooth_rmse_m"] <= RMSE_RATIO * ref["smooth_rmse_m"] for b in bank)
        lines += ["", f"draws with yaw error < {YAW_10S_DEG} deg from 10 s on: {n10}/{len(bank)} (at 10 s: {a10}); "
                  f"< {YAW_30S_DEG} deg from 30 s on: {n30}/{len(bank)} (at 30 s: {a30}); reference init: max from "
                  f"10 s {ref['yaw_max_from_10s_deg']:.2f}, from 30 s {ref['yaw_max_from_30s_deg']:.2f} deg",
                  f"forward RMSE from 10 s within 10 % of the reference init ({ref['fwd_rmse_from_10s_m']:.3f} m): "
                  f"{f_ok}/{len(bank)}; smoothed within 10 % ({ref['smooth_rmse_m']:.3f} m): {s_ok}/{len(bank)}",
                  f"hypothesis selected (deg): "
                  + ", ".join(f"{b['bank_yaw_best_deg']:.0f}" for b in bank)
                  + f"; smallest -2 log L margin to a non-neighbour {min(b['bank_margin'] for b in bank):.1f}",
                  f"({r['wall_s']:.0f} s)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--draws", type=int, default=20)
    p.add_argument("--modes", default="gnss-ins,gnss-ins-odo")
    a = p.parse_args(argv)
    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    rows = kitti_rows(modes, a.draws)
    print(format_kitti(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
