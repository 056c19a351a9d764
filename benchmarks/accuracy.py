"""Real-data GNSS/INS accuracy of terranav (issue #3): one table, one row per dataset and
configuration, every figure computed with :mod:`terranav.analysis.evaluate` (METRICS.md).

Every row is a configuration shipped in examples/ run through
:func:`terranav.pipeline.run_config` -- exactly what ``terranav run examples/X.toml`` does
(no output folder) -- or, for the KITTI rows, the run configuration ``terranav kitti`` builds
from examples/kitti_0042_highway.toml. A row that changes a key of its example names it in
its label (``with table.key = value``); no filter setting is written here.

Rows
----
* **bench** -- examples/bench_kfgins_hour.toml: the shared synthetic hour
  (../shared/bench, KF-GINS text formats, generated into benchmarks/.cache), 21 states
  with the noise settings FORMAT.md gives for the C++ reference run; targets within 2 % of
  its 0.59 m / 1.72 m / 0.19 deg.
* **comma2k19** -- real phone IMU (104 Hz), real u-blox fixes (10 Hz, position and
  speed/bearing velocity), reference = comma's post-processed *camera* pose. The u-blox
  fixes are stamped ``t_boot_s`` on arrival, 50-150 ms after the instant they describe,
  while the IMU and the reference share the same boot clock: at 17 m/s that latency is
  about a metre along the track. Rows: examples/comma2k19_gnss_ins.toml with
  ``filter.estimate_time_offset = false`` (the fixes as stamped: negative control) and as
  shipped (the latency a filter state, estimated from the data), and
  examples/comma2k19_highway.toml as shipped (CAN speed + NHC, one 30 s outage). Figures
  are also given after removing the constant north/east offset estimated over the first
  20 s (:func:`terranav.analysis.evaluate.remove_constant_offset`), because the reference is of the
  camera, not the antenna.
* **cpet** -- examples/cpet_rover.toml: real rover IMU (200 Hz) whose time stamps NaveGo
  rebuilt (start from the PROVENANCE's cross-correlation estimate), real rover GPS
  (20 Hz), reference pose ~2.2 Hz, solution of the antenna (no lever arm: see
  docs/accuracy.md). As shipped (loose NHC) and with ``odometer.nhc_without_odometer =
  false`` (GNSS/INS alone: negative control).
* **kitti** -- 2011_10_03_0042 extract, OXTS IMU at 100 Hz, GNSS *simulated* from the
  OXTS solution at 1 Hz with 3 m / 5 m white noise (seed 0); IMU-to-reference time
  offset by :mod:`terranav.estimation.timecal`. Reference-initialized, and self-initialized
  (:mod:`terranav.estimation.align`) scored from 10 s on; examples/kitti_0042_highway.toml as shipped.

Usage::

    python benchmarks/accuracy.py            # every row (about a minute or two)
    python benchmarks/accuracy.py --quick    # subset: 10-minute bench
    python benchmarks/accuracy.py --only comma2k19,cpet --json out.json

Exit status 0 when every row with a target meets it, 1 otherwise (the table says which).
Rows marked "(control)" are negative controls expected to miss (fixes as stamped on
comma2k19; GNSS/INS without NHC on CPET) and do not count.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _benchdata  # noqa: E402

from terranav.analysis import evaluate as ev  # noqa: E402
from terranav.core.types import GnssData  # noqa: E402

DATA = Path(os.environ.get("TERRANAV_SHARED", _benchdata.REPO.parent / "shared")) / "data"
RAD2DEG = 180.0 / np.pi

COMMA = "comma2k19_example_segment"
CPET = "cpet_planetary_rover_run3"
KITTI = "kitti_raw_2011_10_03_drive_0042_extract"

#: C++ reference (KF-GINS, 21 states) on the shared bench hour (FORMAT.md / issue #3)
BENCH_REFERENCE = {"rmse_m": 0.59, "max_m": 1.72, "yaw_rmse_deg": 0.19}
BENCH_TOLERANCE = 1.02


# --------------------------------------------------------------------------------------
# rows and scoring
# --------------------------------------------------------------------------------------
@dataclass
class Row:
    """One line of the accuracy table (SI; angles in degrees where the name says so)."""

    dataset: str
    configuration: str
    fwd_rmse_m: float
    fwd_max_m: float
    fwd_yaw_rmse_deg: float
    smooth_rmse_m: float
    gnss_rmse_m: float
    target: str
    met: bool | None              #: None: no target for this row (informative)
    offset_removed: dict = field(default_factory=dict)   #: fwd/smooth/gnss RMSE after offset removal
    info: dict = field(default_factory=dict)
    control: bool = False         #: a negative control: expected to miss the target (not counted)

    def to_dict(self) -> dict:
        return ev.to_jsonable(self.__dict__)


def _gnss_window(gnss: GnssData, t0: float, t1: float) -> GnssData:
    m = (gnss.t >= t0) & (gnss.t <= t1)
    sel = lambda a: None if a is None else a[m]  # noqa: E731
    return GnssData(gnss.t[m], gnss.lla[m], sel(gnss.std_ned), sel(gnss.vel_n), sel(gnss.vel_std),
                    source=gnss.source, time_base=gnss.time_base, simulated=gnss.simulated)


def score(sol, reference, gnss: GnssData, *, gnss_lever_arm_b=None, t_from: float | None = None,
          offset_window=None) -> dict:
    """METRICS.md figures of a filter run: forward (and smoothed, when present) solution
    and the GNSS input, all at the reference's epochs from ``t_from`` on.

    ``gnss_lever_arm_b`` is the antenna relative to the reference's point (removed from the
    fixes for the GNSS input RMSE). ``offset_window`` (t0, t1): also the figures after
    removing the mean north/east error over that window, each series its own offset.
    """
    ref = reference if t_from is None else reference.slice(reference.t >= t_from)
    out = {}
    trajs = {"fwd": sol.trajectory()}
    if sol.smoothed_nav is not None:
        trajs["smooth"] = sol.trajectory(smoothed=True)
    lla0 = None
    for key, tr in trajs.items():
        e = ev.compare(tr, ref, lla0=lla0)
        lla0 = e.lla0
        out[key] = {**ev.position_metrics(e), **ev.attitude_metrics(e)}
        if offset_window is not None:
            e2 = ev.remove_constant_offset(e, offset_window)
            out[key]["offset_removed_rmse_m"] = ev.position_metrics(e2)["horizontal_rmse_m"]
            out[key]["offset_ne_m"] = e2.offset_ne.tolist()
    span = (max(ref.t[0], sol.t[0]), min(ref.t[-1], sol.t[-1]))
    g = _gnss_window(gnss, *span)
    out["gnss"] = ev.gnss_metrics(g, ref, gnss_lever_arm_b, lla0=lla0)
    if offset_window is not None:
        eg = ev.remove_constant_offset(ev.compare_fixes(g, ref, gnss_lever_arm_b, lla0=lla0), offset_window)
        out["gnss"]["offset_removed_rmse_m"] = ev.position_metrics(eg)["horizontal_rmse_m"]
        out["gnss"]["offset_ne_m"] = eg.offset_ne.tolist()
    out["epochs"] = int(len(ref.t))
    out["updates"] = sol.updates.counts()
    return out


def _row(dataset, configuration, s, target, met, info=None, control=False) -> Row:
    sm = s.get("smooth", {})
    off = {}
    if "offset_removed_rmse_m" in s["fwd"]:
        off = {"fwd_rmse_m": s["fwd"]["offset_removed_rmse_m"],
               "smooth_rmse_m": sm.get("offset_removed_rmse_m", float("nan")),
               "gnss_rmse_m": s["gnss"]["offset_removed_rmse_m"],
               "fwd_offset_ne_m": s["fwd"]["offset_ne_m"], "gnss_offset_ne_m": s["gnss"]["offset_ne_m"]}
    return Row(dataset, configuration, s["fwd"]["horizontal_rmse_m"], s["fwd"]["horizontal_max_m"],
               s["fwd"].get("yaw_rmse_deg", float("nan")), sm.get("horizontal_rmse_m", float("nan")),
               s["gnss"]["gnss_horizontal_rmse_m"], target, met, off, dict(info or {}, scores=s), control)


# --------------------------------------------------------------------------------------
# the one path: examples/X.toml through terranav.pipeline.run_config
# --------------------------------------------------------------------------------------
EXAMPLES = _benchdata.REPO / "examples"


def with_keys(cfg, table_sets):
    """``cfg`` with further configuration keys ``{table: {key: value}}`` (validated as a
    file would be: :func:`terranav.config.parse_config`)."""
    from terranav.config import parse_config

    if not table_sets:
        return cfg
    d = cfg.model_dump(exclude_none=True)
    base = d.pop("base_dir")
    for table, kv in table_sets.items():
        d.setdefault(table, {}).update(kv)
    return parse_config(d, base_dir=base)


def example_run(name: str, table_sets=None):
    """``terranav run examples/NAME.toml`` (with ``table_sets``: the keys changed, see
    :func:`with_keys`), run without an output folder. Returns ``(RunResult, RunConfig)``."""
    from terranav.config import load_config
    from terranav.pipeline import run_config

    cfg = with_keys(load_config(EXAMPLES / f"{name}.toml"), table_sets)
    return run_config(cfg, None), cfg


def score_run(res, cfg, *, t_from=None, offset_window=None) -> dict:
    """:func:`score` of a pipeline run against its own reference and GNSS input (all
    fixes inside the solution's span, outages included; the configured antenna lever arm
    removed from them)."""
    arm = np.asarray(cfg.gnss.lever_arm_m, float)
    inp = res.inputs
    return score(res.filter_solution, inp.reference, inp.gnss, gnss_lever_arm_b=arm if arm.any() else None,
                 t_from=t_from, offset_window=offset_window)


def _keys_text(table_sets) -> str:
    return ", ".join(f"{t}.{k} = {json.dumps(v)}" for t, kv in (table_sets or {}).items() for k, v in kv.items())


def _cmd(name, table_sets=None) -> str:
    keys = _keys_text(table_sets)
    return f"[terranav run examples/{name}.toml{' with ' + keys if keys else ''}]"


# --------------------------------------------------------------------------------------
# shared bench (synthetic hour)
# --------------------------------------------------------------------------------------
def bench_rows(quick: bool = False) -> list[Row]:
    """``terranav run examples/bench_kfgins_hour.toml``: 21 states with FORMAT.md's settings
    for the C++ reference run, on the generated hour (benchmarks/.cache/d3600_r200, made
    here when missing). ``quick``: the first 10 minutes (``run.end_s = 600``), no target."""
    _benchdata.generate(3600)
    sets = {"run": {"end_s": 600.0}} if quick else None
    res, cfg = example_run("bench_kfgins_hour", sets)
    if res.inputs is None or res.inputs.reference is None:
        # the hour runs in blocks ([run] chunk_s, automatic above 32 MB of IMU text): nothing is
        # kept in memory, so the figures are the run's own metrics.json (the same METRICS.md
        # figures, tests/test_chunked.py: equal to the in-memory run's)
        m = res.metrics
        s = {"fwd": {k: m[k] for k in ("horizontal_rmse_m", "horizontal_max_m", "yaw_rmse_deg")},
             "gnss": {"gnss_horizontal_rmse_m": m.get("gnss_horizontal_rmse_m") or float("nan")}}
        if isinstance(m.get("smoothed"), dict):
            s["smooth"] = {"horizontal_rmse_m": m["smoothed"]["horizontal_rmse_m"]}
    else:
        s = score_run(res, cfg)
    f = s["fwd"]
    if quick:
        target, met = "(10-min subset: no target)", None
    else:
        lim = {k: v * BENCH_TOLERANCE for k, v in BENCH_REFERENCE.items()}
        target = (f"<= {lim['rmse_m']:.4f} m / {lim['max_m']:.4f} m / {lim['yaw_rmse_deg']:.4f} deg "
                  "(C++ ref 0.59/1.72/0.19 + 2 %)")
        met = bool(f["horizontal_rmse_m"] <= lim["rmse_m"] and f["horizontal_max_m"] <= lim["max_m"]
                   and f["yaw_rmse_deg"] <= lim["yaw_rmse_deg"])
    duration = (res.solution.t[-1] - res.solution.t[0] if res.solution is not None and len(res.solution.t)
                else float(res.metrics["duration_s"]))
    return [_row("bench (synthetic, GNSS simulated)", f"21 states, FORMAT.md reference-run noise, {duration:.0f} s "
                 + _cmd("bench_kfgins_hour", sets), s, target, met,
                 {"wall_s": res.summary["wall_time_s"], "imu_samples": res.summary["imu_samples"]})]


# --------------------------------------------------------------------------------------
# comma2k19
# --------------------------------------------------------------------------------------
def _comma_target(s):
    f, sm, g = s["fwd"]["horizontal_rmse_m"], s["smooth"]["horizontal_rmse_m"], s["gnss"]["gnss_horizontal_rmse_m"]
    return "fwd <= GNSS, smoother < GNSS", bool(f <= g and sm < g)


def _latency_state(sol) -> tuple[float, float]:
    """Final estimate and 1-sigma of the filter's GNSS time-offset state [s]."""
    i = sol.layout.TD_ID
    return float(sol.updates.estimates[-1][i]), float(sol.updates.std[-1][i])


def comma2k19_rows(quick: bool = False) -> list[Row]:
    """examples/comma2k19_gnss_ins.toml with its GNSS latency state off (negative control:
    the fixes as stamped on arrival) and as shipped, and examples/comma2k19_highway.toml as
    shipped (odometer + NHC, 30 s outage). Offset-removed figures over the first 20 s of
    each solution. ``quick`` changes nothing (each run takes about a second warm)."""
    rows = []
    runs = (("comma2k19_gnss_ins", {"filter": {"estimate_time_offset": False}}, True,
             "GNSS/INS, fixes as stamped (t_boot on arrival)"),
            ("comma2k19_gnss_ins", None, False, "GNSS/INS + GNSS time-offset state"),
            ("comma2k19_highway", None, False, "GNSS/INS/odometry (CAN speed) + NHC + GNSS time-offset state, "
             "one 30 s outage"))
    for name, sets, control, label in runs:
        res, cfg = example_run(name, sets)
        sol = res.filter_solution
        t0 = float(sol.t[0])
        s = score_run(res, cfg, offset_window=(t0, t0 + 20.0))
        info = {"outages": res.metrics["outages"]}
        if cfg.filter.estimate_time_offset:
            tau, tau_std = _latency_state(sol)
            info.update(gnss_latency_state_s=tau, gnss_latency_state_std_s=tau_std)
            label += f" (final {1e3 * tau:.0f} +- {1e3 * tau_std:.0f} ms latency)"
        rows.append(_row("comma2k19 (real)", f"{label} {_cmd(name, sets)}", s, *_comma_target(s), info,
                         control=control))
    return rows


# --------------------------------------------------------------------------------------
# CPET rover
# --------------------------------------------------------------------------------------
def cpet_rows(quick: bool = False) -> list[Row]:
    """examples/cpet_rover.toml without its non-holonomic constraints (negative control:
    heading is unobservable on the slow rover) and as shipped (NHC 0.1 m/s). The IMU start
    is the PROVENANCE's estimate (``t0_unix = "estimate"``); offset-removed figures over the
    whole run. ``quick`` changes nothing."""
    rows = []
    for sets, label in (({"odometer": {"nhc_without_odometer": False}}, "GNSS/INS (no NHC)"),
                        (None, "GNSS/INS + NHC 0.1 m/s")):
        res, cfg = example_run("cpet_rover", sets)
        ref = res.inputs.reference
        s = score_run(res, cfg, offset_window=(ref.t[0], ref.t[-1]))
        met = bool(s["fwd"]["horizontal_rmse_m"] < s["gnss"]["gnss_horizontal_rmse_m"])
        rows.append(_row("CPET run3 (real)", f"{label}, IMU start from PROVENANCE {_cmd('cpet_rover', sets)}", s,
                         "fwd < GPS", met, {"imu_time_base": res.inputs.imu.time_base}, control=sets is not None))
    return rows


# --------------------------------------------------------------------------------------
# KITTI
# --------------------------------------------------------------------------------------
KITTI_TARGET = "fwd <= 1.2 m and <= 0.35 GNSS, smoother <= 0.7 m, yaw <= 0.3 deg"


def _kitti_met(s) -> bool:
    f, sm, g = s["fwd"], s["smooth"]["horizontal_rmse_m"], s["gnss"]["gnss_horizontal_rmse_m"]
    return bool(f["horizontal_rmse_m"] <= min(1.2, 0.35 * g) and sm <= 0.7 and f["yaw_rmse_deg"] <= 0.3)


def kitti_run(folder=None, table_sets=None, **options):
    """One KITTI run through the pipeline of ``terranav run``: the run configuration
    ``terranav kitti DRIVE`` builds from examples/kitti_0042_highway.toml with ``options``
    (:func:`terranav.experiments.kitti.kitti_run_config`; ``table_sets``: further
    ``{table: {key: value}}`` configuration keys), run without an output folder. Returns
    the :class:`terranav.pipeline.RunResult`."""
    from terranav.experiments.kitti import kitti_run_config
    from terranav.pipeline import run_config

    return run_config(with_keys(kitti_run_config(folder or DATA / KITTI, **options), table_sets), None)


def _offset_text(to) -> str:
    return f"{1e3 * to['offset_s']:+.1f} +- {1e3 * to['std_s']:.1f} ms"


def kitti_rows(quick: bool = False, folder=None) -> list[Row]:
    """KITTI 0042 through the pipeline (``quick`` changes nothing here: one run is ~10 s).

    Rows: ``terranav kitti DRIVE --mode gnss-ins --smoother`` (reference init, IMU time
    offset estimated, the OXTS velocity re-timed with the IMU); the same self-initialized
    (``--init self``: :mod:`terranav.estimation.align`, the offset estimated after the alignment),
    without and with non-holonomic constraints (``odometer.nhc_without_odometer``), scored
    from 10 s; and ``terranav run examples/kitti_0042_highway.toml`` as shipped."""
    rows = []
    gnss_ins = dict(mode="gnss-ins", smoother=True, time_offset="estimate")
    res = kitti_run(folder, **gnss_ins)
    inp, to = res.inputs, res.metrics["time_offset"]
    s = score(res.filter_solution, inp.reference, inp.gnss)
    rows.append(_row("KITTI 0042 (GNSS simulated)", "GNSS/INS, reference init (velocity re-timed with the IMU), IMU "
                     f"offset by timecal ({_offset_text(to)}) [terranav kitti --mode gnss-ins --smoother]", s,
                     KITTI_TARGET, _kitti_met(s), {"timecal": to}))
    # self-initialized: nothing from the reference, not even the time offset (estimated after
    # the in-motion alignment, which consumes the opening turn that carries the timing
    # information, so it is weak)
    for label, sets in (("GNSS/INS", None),
                        ("GNSS/INS + NHC (0.5 / 0.2 m/s)", {"odometer": {"nhc_without_odometer": True}})):
        res = kitti_run(folder, table_sets=sets, init="self", **gnss_ins)
        inp, to, al = res.inputs, res.metrics["time_offset"], res.metrics["alignment"]
        s = score(res.filter_solution, inp.reference, inp.gnss, t_from=float(inp.imu.t[0]) + 10.0)
        rows.append(_row("KITTI 0042 (GNSS simulated)",
                         f"{label}, self-initialized (align: {al['method']}), IMU offset by timecal after the "
                         f"alignment ({_offset_text(to)}), scored from 10 s [terranav kitti --mode gnss-ins "
                         f"--init self --smoother{', odometer.nhc_without_odometer' if sets else ''}]",
                         s, KITTI_TARGET, _kitti_met(s), {"align": al, "timecal": to}))
    res, cfg = example_run("kitti_0042_highway")
    inp, to = res.inputs, res.metrics["time_offset"]
    s = score_run(res, cfg)
    rows.append(_row("KITTI 0042 (GNSS + odometer simulated)", "GNSS/INS/odometry + NHC, one 60 s outage, IMU "
                     f"offset by timecal ({_offset_text(to)}) [terranav run examples/kitti_0042_highway.toml]", s,
                     "(informative: the example as shipped)", None,
                     {"timecal": to, "outages": res.metrics["outages"]}))
    return rows


# --------------------------------------------------------------------------------------
# table
# --------------------------------------------------------------------------------------
SECTIONS = {"comma2k19": comma2k19_rows, "cpet": cpet_rows, "bench": bench_rows, "kitti": kitti_rows}


def format_table(rows: list[Row]) -> str:
    """Markdown table of the rows (plus the offset-removed figures where computed)."""
    head = ("| dataset | configuration | fwd RMSE [m] | fwd max [m] | yaw RMSE [deg] | smoother RMSE [m] "
            "| GNSS-input RMSE [m] | target | met? |")
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        met = "-" if r.met is None else ("yes" if r.met else "**no**")
        if r.control:
            met += " (control)"
        lines.append(f"| {r.dataset} | {r.configuration} | {r.fwd_rmse_m:.4f} | {r.fwd_max_m:.4f} | "
                     f"{r.fwd_yaw_rmse_deg:.4f} | {r.smooth_rmse_m:.4f} | {r.gnss_rmse_m:.4f} | {r.target} | {met} |")
    off = [r for r in rows if r.offset_removed]
    if off:
        lines += ["", "Constant north/east offset removed (each series its own offset over the stated window):", "",
                  "| dataset | configuration | fwd RMSE [m] | smoother RMSE [m] | GNSS-input RMSE [m] "
                  "| fwd offset N/E [m] | GNSS offset N/E [m] |", "|" + "---|" * 7]
        for r in off:
            o = r.offset_removed
            lines.append(f"| {r.dataset} | {r.configuration} | {o['fwd_rmse_m']:.4f} | {o['smooth_rmse_m']:.4f} | "
                         f"{o['gnss_rmse_m']:.4f} | {o['fwd_offset_ne_m'][0]:+.2f} / {o['fwd_offset_ne_m'][1]:+.2f} | "
                         f"{o['gnss_offset_ne_m'][0]:+.2f} / {o['gnss_offset_ne_m'][1]:+.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="subset: the 10-minute bench")
    p.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections of {list(SECTIONS)}")
    p.add_argument("--json", type=Path, help="also write every row (with all metrics) as JSON here")
    a = p.parse_args(argv)
    rows = []
    for name in [s.strip() for s in a.only.split(",") if s.strip()]:
        if name not in SECTIONS:
            p.error(f"unknown section {name!r}")
        w = time.perf_counter()
        try:
            new = SECTIONS[name](quick=a.quick)
        except ImportError as exc:       # a module another engineer is still writing
            print(f"[{name}] skipped: {exc}", file=sys.stderr)
            continue
        print(f"[{name}] {len(new)} rows in {time.perf_counter() - w:.1f} s", file=sys.stderr)
        rows += new
    print(format_table(rows))
    if a.json:
        ev.atomic_write(a.json, json.dumps([r.to_dict() for r in rows], indent=2, allow_nan=False) + "\n")
    return 0 if all(r.met is not False for r in rows if not r.control) else 1


if __name__ == "__main__":
    sys.exit(main())
