"""Real-data GNSS/INS accuracy of terranav (issue #3): one table, one row per dataset and
configuration, every figure computed with :mod:`terranav.evaluate` (METRICS.md).

Rows
----
* **bench** -- the shared synthetic hour (../shared/bench, KF-GINS text formats read with
  :mod:`terranav.io.kfgins`): 21 states with the noise settings FORMAT.md gives for the
  C++ reference run; targets within 2 % of its 0.59 m / 1.72 m / 0.19 deg.
* **comma2k19** -- real phone IMU (104 Hz), real u-blox fixes (10 Hz, position and
  speed/bearing velocity), reference = comma's post-processed *camera* pose. The u-blox
  fixes are stamped ``t_boot_s`` on arrival, about 60-85 ms after the instant they
  describe, while the IMU and the reference share the same boot clock: at 17 m/s that
  latency alone is 1-1.4 m along the track, i.e. most of the fixes' "constant offset" of
  1.47 m. The rows show the filter without and with the GNSS latency estimated from the
  data (no reference used): online as a filter state, and as a two-pass likelihood
  profile (:mod:`terranav.timecal`), the fixes re-timed onto the IMU clock. Figures are
  also given after removing the constant north/east offset estimated over the first 20 s
  (:func:`terranav.evaluate.remove_constant_offset`), because the reference is of the
  camera, not the antenna.
* **cpet** -- real rover IMU (200 Hz) whose time stamps NaveGo rebuilt (absolute start
  lost), real rover GPS (20 Hz), reference pose ~2.2 Hz. The IMU start is recovered from
  IMU + GPS only: coarse by matching the integrated yaw rate to the GPS course
  (:func:`terranav.io.cpet.estimate_imu_start`), fine by the innovation likelihood
  profile (:func:`terranav.timecal.estimate_time_offset`). The solution is of the antenna
  (no lever arm; NaveGo's IMU-to-antenna lever arm does not match this reference, see
  docs/accuracy.md), compared with the raw GPS the same way.
* **kitti** -- 2011_10_03_0042 extract, OXTS IMU at 100 Hz, GNSS *simulated* from the
  OXTS solution at 1 Hz with 3 m / 5 m white noise (seed 0); IMU-to-reference time
  offset by :mod:`terranav.timecal`. Reference-initialized, and self-initialized
  (:mod:`terranav.align`) scored from 10 s on.

Usage::

    python benchmarks/accuracy.py            # every row (about a minute or two)
    python benchmarks/accuracy.py --quick    # subset: 10-minute bench, coarser profiles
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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _benchdata  # noqa: E402

from terranav import evaluate as ev  # noqa: E402
from terranav import ins  # noqa: E402
from terranav.filter_config import FilterConfig, ImuNoise  # noqa: E402
from terranav.navigator import Navigator  # noqa: E402
from terranav.types import GnssData, ImuData  # noqa: E402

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
# shared bench (synthetic hour)
# --------------------------------------------------------------------------------------
def bench_rows(quick: bool = False) -> list[Row]:
    """The 21-state filter on the shared bench with FORMAT.md's reference-run settings
    (:func:`_benchdata.reference_run_config`). ``quick``: the 10-minute prefix, no target."""
    duration = 600 if quick else 3600
    imu, gnss, truth = _benchdata.load_kfgins(_benchdata.generate(duration))
    wall = time.perf_counter()
    sol = Navigator(_benchdata.reference_run_config(scale_factors=True)).run(imu, _benchdata.nav0_of(truth),
                                                                              gnss=gnss)
    wall = time.perf_counter() - wall
    s = score(sol, truth, gnss, gnss_lever_arm_b=_benchdata.LEVER_ARM_B)
    f = s["fwd"]
    if quick:
        target, met = "(10-min subset: no target)", None
    else:
        lim = {k: v * BENCH_TOLERANCE for k, v in BENCH_REFERENCE.items()}
        target = (f"<= {lim['rmse_m']:.4f} m / {lim['max_m']:.4f} m / {lim['yaw_rmse_deg']:.4f} deg "
                  "(C++ ref 0.59/1.72/0.19 + 2 %)")
        met = bool(f["horizontal_rmse_m"] <= lim["rmse_m"] and f["horizontal_max_m"] <= lim["max_m"]
                   and f["yaw_rmse_deg"] <= lim["yaw_rmse_deg"])
    return [_row("bench (synthetic, GNSS simulated)", f"21 states, FORMAT.md reference-run noise, {duration} s",
                 s, target, met, {"wall_s": wall, "imu_samples": len(imu)})]


# --------------------------------------------------------------------------------------
# comma2k19
# --------------------------------------------------------------------------------------
def comma2k19_config(**kw) -> FilterConfig:
    """Filter settings for the comma2k19 phone IMU: loose MEMS noise (ARW 0.5 deg/sqrt(h),
    VRW 0.2 m/s/sqrt(h), gyro bias 200 deg/h, accel bias 20 mg, 0.5 h), initial std 2 m,
    0.3 m/s, (1, 1, 3) deg; GNSS position std from the reader default (1.5 m horizontal: the
    file has no accuracy column), velocity from speed and bearing (0.2 m/s)."""
    noise = ImuNoise.from_datasheet(arw_deg_sqrth=0.5, vrw_mps_sqrth=0.2, gyro_bias_dph=200.0,
                                    accel_bias_mg=20.0, corr_time_s=1800.0)
    base = dict(noise=noise, smoother=True, init_pos_std=np.full(3, 2.0), init_vel_std=np.full(3, 0.3),
                init_att_std=np.radians([1.0, 1.0, 3.0]), gnss_vel_sigma=0.3, gate_probability=0.9999)
    base.update(kw)
    return FilterConfig(**base)


def _comma_target(s):
    f, sm, g = s["fwd"]["horizontal_rmse_m"], s["smooth"]["horizontal_rmse_m"], s["gnss"]["gnss_horizontal_rmse_m"]
    return "fwd <= GNSS, smoother < GNSS", bool(f <= g and sm < g)


def comma2k19_setup(folder=None):
    """``(imu, gnss, reference, nav0, t0)``: the IMU from the first reference epoch on;
    initial position/velocity from the reference, roll/pitch by levelling the IMU, yaw
    from the reference course (:func:`terranav.demo.initial_state`)."""
    from terranav.demo import initial_state
    from terranav.io import comma2k19 as c2k

    seg = c2k.load_segment(folder or DATA / COMMA)
    t0 = max(seg.imu.t[0], seg.reference.t[0])
    imu = seg.imu.slice_time(t0, seg.reference.t[-1])
    nav0, _ = initial_state(imu, seg.reference, 1.0)
    return imu, seg.gnss, seg.reference, nav0, float(t0)


def retime_gnss(gnss: GnssData, latency_s: float) -> GnssData:
    """Fixes re-stamped at the instant they describe: ``t - latency_s``."""
    return replace(gnss, t=gnss.t - latency_s)


def comma2k19_rows(quick: bool = False, folder=None) -> list[Row]:
    imu, gnss, ref, nav0, t0 = comma2k19_setup(folder)
    win = (t0, t0 + 20.0)
    rows = []
    cfg = comma2k19_config()
    sol = Navigator(cfg).run(imu, nav0, gnss=gnss)
    s = score(sol, ref, gnss, offset_window=win)
    rows.append(_row("comma2k19 (real)", "GNSS/INS, fixes as stamped (t_boot on arrival)", s, *_comma_target(s),
                     control=True))

    sol = Navigator(comma2k19_config(estimate_time_offset=True)).run(imu, nav0, gnss=gnss)
    lay = sol.layout
    tau, tau_std = float(sol.updates.estimates[-1][lay.TD_ID]), float(sol.updates.std[-1][lay.TD_ID])
    s = score(sol, ref, gnss, offset_window=win)
    rows.append(_row("comma2k19 (real)", f"GNSS/INS + GNSS time-offset state (final {1e3 * tau:.0f} "
                     f"+- {1e3 * tau_std:.0f} ms latency)", s, *_comma_target(s),
                     {"gnss_latency_state_s": tau, "gnss_latency_state_std_s": tau_std}))
    try:
        from terranav import timecal
    except ImportError:
        return rows
    from terranav.measurements import GNSS_POS, GNSS_VEL

    step = dict(coarse_step_s=0.02, fine_step_s=0.005) if quick else {}
    # The u-blox position and speed/bearing velocity have different latencies, so each is
    # estimated from its own innovations: positions from a position-only run, velocities
    # from the velocity innovations of the full run. ``offset_s`` is the IMU's latency
    # w.r.t. that stream; the reference shares the IMU's clock, so the stream is moved onto
    # the IMU clock instead (a fix stamped t describes t + offset_s).
    rp = timecal.estimate_time_offset(imu, gnss, nav0, comma2k19_config(use_gnss_velocity=False),
                                      search_s=(-0.3, 0.3), kinds=[GNSS_POS], **step)
    rv = timecal.estimate_time_offset(imu, gnss, nav0, cfg, search_s=(-0.3, 0.3), kinds=[GNSS_VEL], **step)
    g_pos, vel_events = split_gnss_latencies(gnss, -rp.offset_s, -rv.offset_s, GNSS_VEL)
    sol = Navigator(cfg).run(imu, nav0, gnss=g_pos, extra_events=vel_events)
    s = score(sol, ref, gnss, offset_window=win)
    rows.append(_row("comma2k19 (real)", f"GNSS/INS, fixes re-timed by timecal profiles (position "
                     f"{-1e3 * rp.offset_s:.0f} +- {1e3 * rp.std_s:.0f} ms, velocity {-1e3 * rv.offset_s:.0f} "
                     f"+- {1e3 * rv.std_s:.0f} ms latency)", s, *_comma_target(s),
                     {"timecal_position": rp.to_dict(), "timecal_velocity": rv.to_dict()}))
    return rows


def split_gnss_latencies(gnss: GnssData, pos_latency_s: float, vel_latency_s: float, vel_code: int):
    """Position fixes re-stamped ``t - pos_latency_s`` (velocity removed) and the velocity
    fixes as an extra event block re-stamped ``t - vel_latency_s`` (data columns as
    :func:`terranav.events.build_events` writes them: v_n, then its 1-sigma)."""
    g_pos = replace(retime_gnss(gnss, pos_latency_s), vel_n=None, vel_std=None)
    d = np.zeros((len(gnss), 6))
    d[:, 0:3] = gnss.vel_n
    d[:, 3:6] = gnss.vel_std
    return g_pos, [(gnss.t - vel_latency_s, np.full(len(gnss), vel_code, dtype=np.int64), d)]


# --------------------------------------------------------------------------------------
# CPET rover
# --------------------------------------------------------------------------------------
def cpet_config(nhc: bool, **kw) -> FilterConfig:
    """Rover settings: MEMS noise (ARW 0.5 deg/sqrt(h), VRW 0.2 m/s/sqrt(h), gyro bias
    100 deg/h, accel bias 10 mg, 0.5 h), GPS std from the reader default (1 m / 2 m: no
    accuracy column), no GNSS velocity; ``nhc``: non-holonomic constraints 0.1 m/s lateral
    and vertical at 10 Hz (PROVENANCE: loose NHC is what helps on this slow skid-steer rover)."""
    noise = ImuNoise.from_datasheet(arw_deg_sqrth=0.5, vrw_mps_sqrth=0.2, gyro_bias_dph=100.0,
                                    accel_bias_mg=10.0, corr_time_s=1800.0)
    base = dict(noise=noise, smoother=True, init_pos_std=np.full(3, 1.0), init_vel_std=np.full(3, 0.1),
                init_att_std=np.radians([1.0, 1.0, 5.0]), use_gnss_velocity=False, use_nhc=nhc,
                nhc_sigma_lateral=0.1, nhc_sigma_vertical=0.1, nhc_rate=10.0)
    base.update(kw)
    return FilterConfig(**base)


def cpet_initial_state(imu_unix: ImuData, ref, level_window_s: float = 2.0):
    """Initial state at the first reference epoch: position from the reference, zero
    velocity (the rover stands at the start), roll/pitch by levelling the IMU over its
    first ``level_window_s`` (standstill), yaw from the reference (heading is not
    observable from GPS at standstill; the IMU has no magnetometer)."""
    from terranav.demo import level_from_specific_force

    m = imu_unix.t <= imu_unix.t[0] + level_window_s
    roll, pitch = level_from_specific_force(imu_unix.accel[m].mean(axis=0))
    i0 = int(np.searchsorted(ref.t, imu_unix.t[0]))
    yaw = float(ref.rpy[min(i0, len(ref.t) - 1), 2])
    lla0 = np.array([np.interp(imu_unix.t[0], ref.t, ref.lla[:, j]) for j in range(3)])
    return ins.nav_from(lla0, np.zeros(3), [roll, pitch, yaw])


def cpet_setup(folder=None, quick: bool = False):
    """Read run 3, recover the IMU's UNIX start from IMU + GPS (coarse, then fine by the
    likelihood profile), return ``(imu, gps, reference, nav0, info)`` with the IMU from
    the first reference epoch on."""
    from terranav.io import cpet

    folder = Path(folder or DATA / CPET)
    imu_rel, _ = cpet.read_imu(folder / "imu.csv")
    gps, _ = cpet.read_gps(folder / "gps.csv")
    ref, _ = cpet.read_ground_truth(folder / "ground_truth_pose.csv")
    coarse = cpet.estimate_imu_start(imu_rel, gps)
    info = {"imu_start_coarse_unix": coarse.t0_unix, "coarse_score": coarse.score}
    t0 = coarse.t0_unix
    try:
        from terranav import timecal
    except ImportError:
        timecal = None
    if timecal is not None:
        imu_c = ImuData(imu_rel.t + t0, imu_rel.gyro, imu_rel.accel, kind="rate")
        imu_c = imu_c.slice_time(ref.t[0], ref.t[-1])
        nav0 = cpet_initial_state(imu_c, ref)
        steps = (0.25, 0.05) if quick else (0.1, 0.02)
        res = timecal.estimate_time_offset(imu_c, gps, nav0, cpet_config(True, cov_every=4),
                                           search_s=(-1.5, 1.5), coarse_step_s=steps[0], fine_step_s=steps[1])
        # a sample stamped t was measured at t - offset on the GPS clock
        t0 = t0 - res.offset_s
        info["timecal"] = res.to_dict()
    info["imu_start_unix"] = t0
    info["imu_start_minus_provenance_s"] = t0 - cpet.IMU_T0_UNIX_ESTIMATE
    imu = ImuData(imu_rel.t + t0, imu_rel.gyro, imu_rel.accel, kind="rate",
                  time_base=f"UNIX s = t_rel_s + {t0:.3f} (estimated from IMU + GPS)")
    imu = imu.slice_time(ref.t[0], ref.t[-1])
    return imu, gps, ref, cpet_initial_state(imu, ref), info


def cpet_rows(quick: bool = False, folder=None) -> list[Row]:
    imu, gps, ref, nav0, info = cpet_setup(folder, quick)
    rows = []
    for nhc, label in ((False, "GNSS/INS"), (True, "GNSS/INS + NHC 0.1 m/s")):
        sol = Navigator(cpet_config(nhc)).run(imu, nav0, gnss=gps)
        s = score(sol, ref, gps, offset_window=(ref.t[0], ref.t[-1]))
        met = bool(s["fwd"]["horizontal_rmse_m"] < s["gnss"]["gnss_horizontal_rmse_m"])
        rows.append(_row("CPET run3 (real)", f"{label}, IMU start from IMU+GPS "
                         f"({info['imu_start_minus_provenance_s']:+.2f} s vs PROVENANCE xcorr)", s,
                         "fwd < GPS", met, info, control=not nhc))
    return rows


# --------------------------------------------------------------------------------------
# KITTI
# --------------------------------------------------------------------------------------


EXAMPLES = _benchdata.REPO / "examples"
KITTI_TARGET = "fwd <= 1.2 m and <= 0.35 GNSS, smoother <= 0.7 m, yaw <= 0.3 deg"


def _kitti_met(s) -> bool:
    f, sm, g = s["fwd"], s["smooth"]["horizontal_rmse_m"], s["gnss"]["gnss_horizontal_rmse_m"]
    return bool(f["horizontal_rmse_m"] <= min(1.2, 0.35 * g) and sm <= 0.7 and f["yaw_rmse_deg"] <= 0.3)


def kitti_run(folder=None, table_sets=None, **options):
    """One KITTI run through the pipeline of ``terranav run``: the run configuration
    ``terranav kitti DRIVE`` builds from examples/kitti_0042_highway.toml with ``options``
    (:func:`terranav.kitti_experiment.kitti_run_config`; ``table_sets``: further
    ``{table: {key: value}}`` configuration keys), run without an output folder. Returns
    the :class:`terranav.pipeline.RunResult`."""
    from terranav.config import parse_config
    from terranav.kitti_experiment import kitti_run_config
    from terranav.pipeline import run_config

    cfg = kitti_run_config(folder or DATA / KITTI, **options)
    if table_sets:
        d = cfg.model_dump(exclude_none=True)
        base = d.pop("base_dir")
        for table, kv in table_sets.items():
            d.setdefault(table, {}).update(kv)
        cfg = parse_config(d, base_dir=base)
    return run_config(cfg, None)


def _offset_text(to) -> str:
    return f"{1e3 * to['offset_s']:+.1f} +- {1e3 * to['std_s']:.1f} ms"


def kitti_rows(quick: bool = False, folder=None) -> list[Row]:
    """KITTI 0042 through the pipeline (``quick`` changes nothing here: one run is ~10 s).

    Rows: ``terranav kitti DRIVE --mode gnss-ins --smoother`` (reference init, IMU time
    offset estimated, the OXTS velocity re-timed with the IMU); the same self-initialized
    (``--init self``: :mod:`terranav.align`, the offset estimated after the alignment),
    without and with non-holonomic constraints (``odometer.nhc_without_odometer``), scored
    from 10 s; and ``terranav run examples/kitti_0042_highway.toml`` as shipped."""
    from terranav.config import load_config
    from terranav.pipeline import run_config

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
    res = run_config(load_config(EXAMPLES / "kitti_0042_highway.toml"), None)
    inp, to = res.inputs, res.metrics["time_offset"]
    s = score(res.filter_solution, inp.reference, inp.gnss)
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
    p.add_argument("--quick", action="store_true", help="subset: 10-minute bench, coarser time-offset grids")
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
