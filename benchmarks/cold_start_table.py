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
on, smoothed horizontal RMSE over the whole drive (start included), the IMU time offset; times are
from the drive's first IMU sample (the in-motion fit's run starts at its window's end: "nan" before).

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


def yaw_error_deg(traj, reference, t_first: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Times since ``t_first`` (default the solution's start; the drive's first IMU sample for a
    run that starts later) [s] and |yaw error| [deg] at the reference epochs."""
    from terranav.analysis import evaluate as ev

    e = ev.compare(traj, reference)
    return e.t - float(traj.t[0] if t_first is None else t_first), np.degrees(np.abs(e.att[:, 2]))


def _at(x, tt, ey):
    """The error at ``x`` s, NaN before the solution starts."""
    return float(np.interp(x, tt, ey)) if x >= tt[0] else float("nan")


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
    tt, ey = yaw_error_deg(sol.trajectory(), inp.reference, t0)
    al = res.metrics.get("alignment", {})
    return {"mode": mode, "init": init, "align": al.get("method", "reference"), "yaw0_deg": float(yaw0_deg),
            "start_s": float(sol.t[0] - t0),
            "yaw_at_10s_deg": _at(10.0, tt, ey), "yaw_at_30s_deg": _at(30.0, tt, ey),
            "yaw_max_from_10s_deg": float(ey[tt >= 10.0].max()), "yaw_max_from_30s_deg": float(ey[tt >= 30.0].max()),
            "fwd_rmse_from_10s_m": s10["fwd"]["horizontal_rmse_m"], "fwd_rmse_m": s0["fwd"]["horizontal_rmse_m"],
            "smooth_rmse_m": s0["smooth"]["horizontal_rmse_m"], "yaw_rmse_from_10s_deg": s10["fwd"]["yaw_rmse_deg"],
            "offset_ms": 1e3 * res.metrics["time_offset"]["offset_s"],
            "bank_yaw_best_deg": al.get("bank_yaw_best_deg"), "bank_margin": al.get("bank_margin"), "alignment": al,
            "aligned_column": (None if "aligned" not in res.solution.extra
                               else float(np.mean(res.solution.extra["aligned"])))}


def known_position_gap(mode: str, bank_row_alignment: dict, folder=None) -> dict:
    """Diagnostic (not a CLI figure): the reference-initialized run of ``mode`` (time offset
    estimated) with its start *position* replaced by the cold start's (and that sigma). The
    reference start knows the position to 0.1 m, which the INS carries for a long time; no
    start from the fixes can. Returns the forward RMSE from 10 s and the smoothed RMSE."""
    import dataclasses

    from terranav.engine.navigator import Navigator
    from terranav.experiments.kitti import kitti_run_config
    from terranav.pipeline import prepare_run

    p = prepare_run(kitti_run_config(folder or A.DATA / A.KITTI, mode=mode, smoother=True, time_offset="estimate",
                                     init="reference"))
    nav0 = np.array(p.nav0, float)
    a = bank_row_alignment
    nav0[0:3] = [np.radians(a["lat_deg"]), np.radians(a["lon_deg"]), a["h_m"]]
    inp = p.inputs
    out = {}
    sig = {"init_pos_std": np.array(a["std_pos_m"], float), "init_vel_std": np.array(a["std_vel_mps"], float),
           "init_att_std": np.radians(np.array(a["std_att_deg"], float))}
    for key, start, kw in (("position", nav0, {"init_pos_std": sig["init_pos_std"]}),
                           ("sigmas", np.array(p.nav0, float), sig)):
        cfg = dataclasses.replace(p.filter_config, **kw)
        sol = Navigator(cfg).run(p.imu, start, gnss=p.gnss, odometer=p.odometer, gnss_mask=p.gnss_mask)
        s10 = A.score(sol, inp.reference, inp.gnss, t_from=float(inp.imu.t[0]) + 10.0)
        s0 = A.score(sol, inp.reference, inp.gnss)
        out[key] = {"fwd_rmse_from_10s_m": s10["fwd"]["horizontal_rmse_m"],
                    "smooth_rmse_m": s0["smooth"]["horizontal_rmse_m"]}
    from terranav.core import rotation

    rpy_ref = rotation.quat_to_euler(np.array(p.nav0[6:10], float)[None])[0]
    out["start_yaw_diff_deg"] = float(np.degrees(rotation.wrap_angle(np.radians(a["rpy_deg"][2]) - rpy_ref[2])))
    out["start_vel_diff_mps"] = float(np.linalg.norm(np.array(a["v_n_mps"]) - np.array(p.nav0[3:6])))
    return out


def demo_rows() -> dict:
    """``terranav demo``'s fusion part (comma2k19, real sensors, 30 s outage) from the
    reference (the former start) and from its own sensors (the heading bank, the default)."""
    from terranav.experiments.demo import run_fusion_demo
    from terranav.io.comma2k19 import load_demo
    import tempfile

    ref = load_demo().reference
    out = {}
    for init in ("reference", "self"):
        with tempfile.TemporaryDirectory() as d:
            r = run_fusion_demo(d, init=init)
        m = r["metrics"]
        fwd = next(v for k, v in m.items() if k.endswith("forward"))
        smo = next(v for k, v in m.items() if k.endswith("smoothed"))
        tt, ey = yaw_error_deg(r["solution"].trajectory(), ref)
        out[init] = {"fwd_rmse_m": fwd["horizontal_rmse_m"], "smooth_rmse_m": smo["horizontal_rmse_m"],
                     "outage_max_m": fwd.get("outage_horizontal_error_max_rms_m"),
                     "yaw_at_0s_deg": float(ey[0]), "yaw_at_10s_deg": float(np.interp(10.0, tt, ey)),
                     "yaw_max_from_10s_deg": float(ey[tt >= 10.0].max()), "alignment": r["alignment"]}
    return out


def format_demo(rows: dict) -> str:
    lines = ["", "terranav demo (comma2k19, phone IMU + u-blox + CAN speed, 30 s outage); yaw error against the "
             "reference camera pose", "",
             "| start | forward RMSE [m] | smoothed RMSE [m] | outage max [m] | yaw err @0 s [deg] | @10 s "
             "| max from 10 s |", "|" + "---|" * 7]
    for init, r in rows.items():
        lines.append(f"| {'reference pose (before)' if init == 'reference' else 'own sensors (heading bank)'} | "
                     f"{r['fwd_rmse_m']:.3f} | {r['smooth_rmse_m']:.3f} | {r['outage_max_m']:.3f} | "
                     f"{r['yaw_at_0s_deg']:.2f} | {r['yaw_at_10s_deg']:.2f} | {r['yaw_max_from_10s_deg']:.2f} |")
    ref, own = rows["reference"], rows["self"]
    lines.append("")
    lines.append("own start within 10 % of the reference start: forward "
                 f"{own['fwd_rmse_m'] <= RMSE_RATIO * ref['fwd_rmse_m']}, smoothed "
                 f"{own['smooth_rmse_m'] <= RMSE_RATIO * ref['smooth_rmse_m']}, outage max "
                 f"{own['outage_max_m'] <= RMSE_RATIO * ref['outage_max_m']}; heading within 2 deg from 10 s: "
                 f"{own['yaw_max_from_10s_deg'] < 2.0}")
    return "\n".join(lines)


STATIC_S = 300.0          #: the static start's length [s]
STATIC_LAT_DEG = 45.0


def static_rows(presets=("navigation", "tactical", "mems"), seeds=range(5)) -> dict:
    """A simulated 5-minute standstill (latitude 45 deg, yaw 130 deg, pitch 1 deg), then 20 s
    of acceleration and 30 s cruise; the IMU of each grade preset (errors drawn per seed),
    1 Hz GNSS positions and velocities (1 m / 0.1 m/s). :func:`terranav.estimation.align.initialize`
    with the preset's filter noise: levelling and gyrocompass errors against the truth next to
    their predicted sigmas, the method it chose and from when the heading counts as known."""
    from terranav.core import rotation
    from terranav.core.imu import get_preset
    from terranav.estimation import align
    from terranav.sim import TrajectoryBuilder, corrupt_imu, ideal_imu, simulate_gnss

    D2R = np.pi / 180.0
    b = TrajectoryBuilder([STATIC_LAT_DEG * D2R, 7.0 * D2R, 250.0], yaw0=130.0 * D2R, pitch0=1.0 * D2R)
    b.stand(STATIC_S).accelerate(15.0, 20.0).cruise(30.0)
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    out = {}
    for name in presets:
        rows = []
        for seed in seeds:
            imu, _ = corrupt_imu(imu0, get_preset(name), seed=100 + seed)
            g = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), velocity=True, vel_sigma=(0.1, 0.1, 0.2),
                              seed=200 + seed).data
            al = align.initialize(imu, g, noise=name)
            i = al.info
            tilt = np.degrees(np.array([np.radians(i["roll_deg"]), np.radians(i["pitch_deg"])]) - truth.rpy[0, :2])
            gc = np.degrees(rotation.wrap_angle(np.radians(i["gyrocompass_yaw_deg"]) - truth.rpy[0, 2]))
            yaw = np.degrees(rotation.wrap_angle(al.rpy[2] - truth.rpy[0, 2]))
            rows.append({"tilt_err_deg": tilt, "tilt_sigma_deg": float(np.degrees(al.std_att_rad[0])),
                         "gyrocompass_err_deg": float(gc), "gyrocompass_sigma_deg": float(i["gyrocompass_sigma_deg"]),
                         "method": al.method, "yaw_err_deg": float(yaw),
                         "yaw_sigma_deg": float(np.degrees(al.std_att_rad[2])),
                         "heading_known_from_s": float(i["heading_known_from_s"]) - float(imu.t[0]),
                         "standstill_s": [float(a) for a in i["level_interval_s"]]})
        out[name] = rows
    return out


def format_static(rows: dict) -> str:
    sec = 1.0 / np.cos(np.radians(STATIC_LAT_DEG))
    lines = ["", f"Static start, {STATIC_S:.0f} s at latitude {STATIC_LAT_DEG:.0f} deg (simulated), "
             f"{len(next(iter(rows.values())))} seeds per preset; rms over the seeds", "",
             "| preset | tilt err rms [deg] | tilt sigma [deg] | gyrocompass err rms [deg] | gyrocompass sigma [deg] "
             "| method chosen | heading known from [s] |", "|" + "---|" * 7]
    for name, rr in rows.items():
        te = np.sqrt(np.mean([r["tilt_err_deg"] ** 2 for r in rr]))
        ge = np.sqrt(np.mean([r["gyrocompass_err_deg"] ** 2 for r in rr]))
        lines.append(f"| {name} | {te:.4f} | {np.mean([r['tilt_sigma_deg'] for r in rr]):.4f} | {ge:.3f} | "
                     f"{np.mean([r['gyrocompass_sigma_deg'] for r in rr]):.3f} | "
                     f"{', '.join(sorted(set(r['method'] for r in rr)))} | "
                     f"{min(r['heading_known_from_s'] for r in rr):.1f} |")
    nav = rows.get("navigation")
    if nav:
        lines.append("")
        lines.append(f"navigation grade: gyrocompass sigma {np.mean([r['gyrocompass_sigma_deg'] for r in nav]):.3f} "
                     f"deg against the target 0.1 deg x sec(lat) = {0.1 * sec:.3f} deg")
    return "\n".join(lines)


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
        gap = known_position_gap(mode, bank[0]["alignment"], folder)
        out[mode] = {"reference": ref, "fit": fit, "bank": bank, "known_position": gap,
                     "wall_s": time.perf_counter() - w}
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
                  "diagnostic (not CLI figures; draw 1, the reference-initialized run's time offset): the reference "
                  f"start with the cold start's position and its sigma: forward from 10 s "
                  f"{r['known_position']['position']['fwd_rmse_from_10s_m']:.3f} m, smoothed "
                  f"{r['known_position']['position']['smooth_rmse_m']:.3f} m; the reference start with all the cold "
                  f"start's sigmas: {r['known_position']['sigmas']['fwd_rmse_from_10s_m']:.3f} m, smoothed "
                  f"{r['known_position']['sigmas']['smooth_rmse_m']:.3f} m; cold start - reference start: yaw "
                  f"{r['known_position']['start_yaw_diff_deg']:+.2f} deg, velocity "
                  f"{r['known_position']['start_vel_diff_mps']:.2f} m/s",
                  f"({r['wall_s']:.0f} s)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--draws", type=int, default=20)
    p.add_argument("--modes", default="gnss-ins,gnss-ins-odo", help="KITTI modes ('' for none)")
    p.add_argument("--demo", action="store_true", help="also the terranav demo rows")
    p.add_argument("--static", action="store_true", help="also the static starts per IMU grade preset")
    a = p.parse_args(argv)
    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    if modes:
        rows = kitti_rows(modes, a.draws)
        print(format_kitti(rows))
    if a.demo:
        print(format_demo(demo_rows()))
    if a.static:
        print(format_static(static_rows()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
