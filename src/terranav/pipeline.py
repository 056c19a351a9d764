"""One run from one configuration: :func:`run_config`.

Steps, in order (each reported to ``progress(stage, fraction)`` when given):

1. **read** every input with its format's reader (:func:`load_inputs`), the IMU rotated
   into the body frame (``inputs.imu.rotation_deg``); simulated GNSS/odometer streams are
   drawn from the reference (:mod:`terranav.io.kitti` simulators, seeds ``run.seed`` and
   ``run.seed + 1``);
2. **crop** to ``run.start_s``/``run.end_s`` (seconds after the first IMU sample);
3. **time-align**: ``run.time_offset`` seconds of IMU latency are removed with
   :func:`terranav.estimation.timecal.apply_offset` (``"estimate"``: estimated first with
   :func:`terranav.estimation.timecal.estimate_time_offset`); the IMU stamps, and so the solution's
   epochs, stay on the input's own time base;
4. **initialize** (``run.init``): from the reference at the first IMU epoch, from GNSS
   (position and course once moving; roll/pitch by levelling), or by
   :mod:`terranav.estimation.align`;
5. **run** the mode: the :class:`terranav.engine.navigator.Navigator` for the INS modes, the
   GNSS-only or odometry-only baselines (:mod:`terranav.experiments.kitti`) otherwise;
6. **evaluate** against the reference when there is one (:mod:`terranav.analysis.evaluate`, the
   METRICS.md definitions: the solution interpolated to the reference epochs);
7. **write** ``solution.csv`` (and the other formats asked for), ``metrics.json`` (with a
   reference), ``report.html`` and the figures as PNG into the output folder.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import __version__
from .core import rotation
from .config import RunConfig
from .core.filter_config import FilterConfig
from .core.exceptions import ConfigError, InputError
from .core.types import GnssData, ImuData, OdometerData, Trajectory

__all__ = ["RunResult", "Inputs", "run_config", "load_inputs", "initial_state_from_gnss", "rotate_imu"]


@dataclass
class Inputs:
    """The streams of a run after reading (all on their own time bases)."""

    imu: ImuData | None = None
    gnss: GnssData | None = None
    odometer: OdometerData | None = None
    reference: Trajectory | None = None
    reports: dict = field(default_factory=dict)   #: stream -> ReadReport (or list of notes)
    notes: list = field(default_factory=list)
    #: ``[sensors.<name>]`` streams: name -> :class:`terranav.sensors.inputs.SensorInput`
    aiding: dict = field(default_factory=dict)


@dataclass
class RunResult:
    """What :func:`run_config` produced.

    Attributes
    ----------
    solution : Trajectory
        The primary (forward) solution, one row per IMU sample.
    smoothed : Trajectory or None
    metrics : dict or None
        The ``metrics.json`` content (``None`` without a reference).
    files : dict of str -> Path
        Everything written.
    summary : dict
        Short JSON-ready summary (what the CLI prints with ``--json``).
    filter_solution : terranav.engine.navigator.Solution or None
    inputs : Inputs
    """

    solution: Trajectory
    smoothed: Trajectory | None
    metrics: dict | None
    files: dict
    summary: dict
    filter_solution: object = None
    inputs: Inputs | None = None


# ----------------------------------------------------------------------------- reading
def _first(res):
    """Readers return (data, report) or data."""
    if isinstance(res, tuple):
        return res[0], (res[1] if len(res) > 1 else None)
    return res, None


def rotate_imu(imu: ImuData, rotation_deg) -> ImuData:
    """The IMU with its axes rotated into the body frame: ``x_b = C_bs x_s`` with
    ``C_bs`` from the sensor's roll, pitch, yaw relative to the body (z-y-x, degrees)."""
    if rotation_deg is None or not np.any(np.asarray(rotation_deg, float)):
        return imu
    C_bs = rotation.euler_to_dcm(np.radians(np.asarray(rotation_deg, float)))
    return ImuData(imu.t, imu.gyro @ C_bs.T, imu.accel @ C_bs.T, kind=imu.kind, source=imu.source,
                   time_base=imu.time_base)


def _table(path, spec_dict, stream):
    from .io import table as _tab

    d = dict(spec_dict)
    d.setdefault("kind", stream)
    if d["kind"] != stream:
        raise ConfigError(f"inputs.{stream}.table.kind: must be {stream!r} for this input, got {d['kind']!r}")
    try:
        spec = _tab.TableSpec.from_dict(d, where=f"inputs.{stream}.table")
    except (InputError, ConfigError):
        raise
    except (ValueError, TypeError, KeyError) as exc:
        raise ConfigError(f"inputs.{stream}.table: {exc}") from None
    return _first(_tab.read_mapped(path, spec))


def _rosbag(path, topic, stream, bag_out=None):
    """One stream of a ROS1/ROS2 bag (:func:`terranav.io.rosbag.read_bag`); ``bag_out`` (a
    list) receives the whole :class:`~terranav.io.rosbag.BagStreams`."""
    from .io import rosbag as _bag

    kw = {"imu": "imu_topic", "gnss": "gnss_topic", "odometer": "odom_topic"}
    res = _bag.read_bag(path, streams=(stream,), **{kw[stream]: topic})
    data = getattr(res, stream, None)
    if data is None:
        raise InputError(f"topic {topic!r} not found or not convertible to {stream} (bag topics: "
                         f"{', '.join(str(a) for a in (res.available or []))})", str(path), field="topic")
    if bag_out is not None:
        bag_out.append(res)
    return data, res.reports.get(stream)


#: ROS base_link (x forward, y left, z up) -> terranav's body frame (x forward, y right, z down)
C_FRD_FLU = np.diag([1.0, -1.0, -1.0])


def imu_rotation_from_tf(imu_tf) -> np.ndarray:
    """``inputs.imu.rotation_deg`` (roll, pitch, yaw of the sensor in the FRD body, degrees) from
    a bag's ``base_link -> IMU`` transform (:attr:`terranav.io.rosbag.BagStreams.imu_tf`):
    ``C_bs = C_FRD_FLU C_base_imu``."""
    C_bs = C_FRD_FLU @ np.asarray(imu_tf[0], float)
    return np.degrees(rotation.dcm_to_euler(C_bs))


def load_inputs(cfg: RunConfig) -> Inputs:
    """Read every configured input (simulated streams are drawn later, after cropping)."""
    from .io import comma2k19, cpet, kfgins
    from .experiments.kitti import read_drive as kitti   # one read per drive and process (IMU + reference)

    inp = Inputs()

    spec = cfg.inputs.imu
    # mode "gnss" reads the IMU too when one is given: its epochs carry the GNSS-only solution
    if spec is not None:
        p = cfg.path_of("imu")
        if spec.format == "kitti":
            ox = kitti(p)
            imu, rep = ox.imu, ox.report
        elif spec.format == "comma2k19":
            imu, rep = comma2k19.read_imu(p, gyro=spec.gyro or "calibrated")
        elif spec.format == "cpet":
            imu, rep = cpet.read_imu(p, t0_unix=spec.t0_unix)
        elif spec.format == "kfgins":
            imu, rep = kfgins.read_imu(p)
        elif spec.format == "table":
            imu, rep = _table(p, spec.table, "imu")
        else:
            bag = []
            imu, rep = _rosbag(p, spec.topic, "imu", bag)
            tf = bag[0].imu_tf
            if tf is not None:
                rot_tf = imu_rotation_from_tf(tf)
                if spec.rotation_deg is None:
                    # the IMU's mounting from the bag's /tf_static (issue #19 point 4)
                    spec = spec.model_copy(update={"rotation_deg": tuple(float(x) for x in rot_tf)})
                    inp.notes.append(f"{tf[2]}: rotation_deg = [{', '.join(f'{round(x, 2) + 0.0:.2f}' for x in rot_tf)}] "
                                     f"(lever arm base_link -> IMU [{', '.join(f'{x:.3f}' for x in tf[1])}] m, FLU)")
                else:
                    C_cfg = rotation.euler_to_dcm(np.radians(np.asarray(spec.rotation_deg, float)))
                    C_tf = rotation.euler_to_dcm(np.radians(rot_tf))
                    ang = np.degrees(np.arccos(np.clip((np.trace(C_cfg.T @ C_tf) - 1.0) / 2.0, -1.0, 1.0)))
                    inp.notes.append(f"{tf[2]}: rotation_deg = [{', '.join(f'{round(x, 2) + 0.0:.2f}' for x in rot_tf)}], "
                                     f"{ang:.2f} deg from the configured inputs.imu.rotation_deg (used)")
        if not isinstance(imu, ImuData):
            raise ConfigError(f"inputs.imu: the {spec.format} reader did not return IMU data")
        cal_path = cfg.imu_calibration_path()
        if cal_path is not None:         # in the sensor's axes, before they are rotated
            from .estimation.calibration import apply_calibration, load_calibration

            cal = load_calibration(cal_path)
            imu = apply_calibration(imu, cal)
            inp.notes.append(
                f"IMU calibrated with {cal_path} ({cal.method or 'calibration'}): accel bias "
                f"[{', '.join(f'{x:.4g}' for x in cal.accel_bias)}] m/s^2, accel matrix diagonal "
                f"[{', '.join(f'{x:.6g}' for x in np.diag(cal.accel_matrix))}], gyro bias "
                f"[{', '.join(f'{x:.3g}' for x in np.degrees(cal.gyro_bias) * 3600.0)}] deg/h")
        inp.imu = rotate_imu(imu, spec.rotation_deg)
        if cfg.imu_noise_path() is not None:
            from .core.units import DEG_PER_SQRT_H, MPS_PER_SQRT_H

            n = cfg.imu_noise()
            inp.notes.append(f"IMU noise from {cfg.imu_noise_path()}: ARW "
                             f"[{', '.join(f'{x:.3g}' for x in np.atleast_1d(n.gyro_arw) / DEG_PER_SQRT_H)}] "
                             f"deg/sqrt(h), VRW [{', '.join(f'{x:.3g}' for x in np.atleast_1d(n.accel_vrw) / MPS_PER_SQRT_H)}]"
                             " m/s/sqrt(h)")
            from .core.units import DEG_PER_H, MG
            from .estimation.allan import gauss_markov_noise, load_noise_config

            gm = gauss_markov_noise(load_noise_config(cfg.imu_noise_path()))
            if gm:
                inp.notes.append("IMU bias (Gauss-Markov) from the noise file's resolved terms: gyro sigma "
                                 f"[{', '.join(f'{x:.3g}' for x in np.broadcast_to(n.gyro_bias_sigma, (3,)) / DEG_PER_H)}]"
                                 f" deg/h, tau {n.gyro_bias_tau:.4g} s; accel sigma "
                                 f"[{', '.join(f'{x:.3g}' for x in np.broadcast_to(n.accel_bias_sigma, (3,)) / MG)}]"
                                 f" mg, tau {n.accel_bias_tau:.4g} s")
        inp.reports["imu"] = rep

    spec = cfg.inputs.reference
    if spec is not None:
        p = cfg.path_of("reference")
        if spec.format == "kitti":
            ox = kitti(p)
            ref, rep = ox.reference, ox.report
        elif spec.format == "comma2k19":
            ref, rep = comma2k19.read_ground_truth(p)
        elif spec.format == "cpet":
            ref, rep = cpet.read_ground_truth(p)
        elif spec.format == "kfgins":
            ref, rep = kfgins.read_nav(p)
        elif spec.format == "solution":
            from .io.writers import read_csv
            ref, rep = read_csv(p), None
        else:
            ref, rep = _table(p, spec.table, "reference")
        if not isinstance(ref, Trajectory):
            raise ConfigError(f"inputs.reference: the {spec.format} reader did not return a trajectory")
        inp.reference = ref
        inp.reports["reference"] = rep

    g = cfg.gnss
    spec = cfg.inputs.gnss
    if spec is not None and spec.format != "simulate":
        p = cfg.path_of("gnss")
        kw = {}
        if g.sigma_h_m is not None:
            kw["sigma_h"] = g.sigma_h_m
        if g.sigma_v_m is not None:
            kw["sigma_v"] = g.sigma_v_m
        if spec.format == "comma2k19":
            gn, rep = comma2k19.read_gnss_fix(p, **kw)
        elif spec.format == "cpet":
            gn, rep = cpet.read_gps(p, **kw)
        elif spec.format == "kfgins":
            gn, rep = kfgins.read_gnss(p)
        elif spec.format == "nmea":
            from .io import nmea

            opts = {k: getattr(spec, k) for k in ("date", "uere_m", "accept_quality", "on_error",
                                                   "require_checksum") if getattr(spec, k) is not None}
            if "accept_quality" in opts:
                opts["accept_quality"] = tuple(opts["accept_quality"])
            res = nmea.read_nmea(p, **opts)
            gn, rep = res.gnss, res.report
        elif spec.format == "table":
            gn, rep = _table(p, spec.table, "gnss")
        else:
            gn, rep = _rosbag(p, spec.topic, "gnss")
        if not isinstance(gn, GnssData):
            raise ConfigError(f"inputs.gnss: the {spec.format} reader did not return GNSS fixes")
        if gn.std_ned is None:
            sh = g.sigma_h_m if g.sigma_h_m is not None else 3.0
            sv = g.sigma_v_m if g.sigma_v_m is not None else 5.0
            gn = replace(gn, std_ned=np.tile([sh, sh, sv], (len(gn), 1)).astype(float))
            inp.notes.append(f"GNSS input has no accuracy: sigma {sh} m horizontal, {sv} m vertical from the "
                             "configuration")
        inp.gnss = gn
        inp.reports["gnss"] = rep

    spec = cfg.inputs.odometer
    if spec is not None and spec.format != "simulate":
        p = cfg.path_of("odometer")
        if spec.format == "comma2k19":
            od, rep = comma2k19.read_can_speed(p, speed=spec.speed or "can")
        elif spec.format == "table":
            od, rep = _table(p, spec.table, "odometer")
        else:
            od, rep = _rosbag(p, spec.topic, "odometer")
        if not isinstance(od, OdometerData):
            raise ConfigError(f"inputs.odometer: the {spec.format} reader did not return odometer speeds")
        inp.odometer = od
        inp.reports["odometer"] = rep
    if cfg.sensors:
        from .sensors.inputs import load_streams

        inp.aiding, reps = load_streams(cfg.sensors, cfg.base_dir)
        inp.reports.update(reps)
    return inp


def _simulate(cfg: RunConfig, inp: Inputs, t0: float, t1: float) -> dict:
    """Draw the simulated streams of ``cfg`` from the reference over [t0, t1]; returns the
    simulation settings (for metrics.json: ``gnss_rate_hz``, ``gnss_sigma_h_m``, ...)."""
    from .io.kitti import simulate_gnss, simulate_odometer

    ref = inp.reference
    info = {}
    spec = cfg.inputs.gnss
    if spec is not None and spec.format == "simulate":
        sh = spec.sigma_h_m or 3.0
        sv = spec.sigma_v_m or sh * 5.0 / 3.0
        info.update(gnss_rate_hz=float(spec.rate_hz or 1.0), gnss_sigma_h_m=float(sh), gnss_sigma_v_m=float(sv),
                    gnss_seed=int(cfg.run.seed))
        inp.gnss = simulate_gnss(ref, spec.rate_hz or 1.0, sh, sv, cfg.run.seed, vel_sigma=spec.vel_sigma_mps,
                                 lever_arm_b=np.array(cfg.gnss.lever_arm_m) if any(cfg.gnss.lever_arm_m) else None,
                                 t_start=t0, t_end=t1)
        inp.notes.append(f"GNSS simulated from the reference: {spec.rate_hz or 1.0:g} Hz, {sh:g} m horizontal / "
                         f"{sv:g} m vertical (1 sigma), seed {cfg.run.seed}")
    spec = cfg.inputs.odometer
    if spec is not None and spec.format == "simulate":
        inp.odometer = simulate_odometer(ref, spec.rate_hz or 10.0, spec.scale_error or 0.0,
                                         0.05 if spec.noise_mps is None else spec.noise_mps, cfg.run.seed + 1,
                                         t_start=t0, t_end=t1)
        info.update(odometer_rate_hz=float(spec.rate_hz or 10.0), odometer_scale_error=float(spec.scale_error or 0.0),
                    odometer_noise_mps=float(0.05 if spec.noise_mps is None else spec.noise_mps),
                    odometer_seed=int(cfg.run.seed) + 1)
        inp.notes.append(f"odometer simulated from the reference: {spec.rate_hz or 10.0:g} Hz, scale error "
                         f"{spec.scale_error or 0.0:+g}, noise {0.05 if spec.noise_mps is None else spec.noise_mps:g} "
                         f"m/s, seed {cfg.run.seed + 1}")
    if info:
        info["simulated"] = True
    return info


def _crop_stream(x, t0, t1):
    if x is None:
        return None
    m = (x.t >= t0) & (x.t <= t1)
    if isinstance(x, ImuData):
        return x.slice_time(t0, t1)
    if isinstance(x, GnssData):
        sub = lambda a: None if a is None else a[m]  # noqa: E731
        return GnssData(x.t[m], x.lla[m], sub(x.std_ned), sub(x.vel_n), sub(x.vel_std), x.source, x.time_base,
                        x.simulated)
    if isinstance(x, OdometerData):
        return OdometerData(x.t[m], x.speed[m], None if x.std is None else x.std[m], x.source, x.time_base,
                            x.simulated)
    return x


# ----------------------------------------------------------------------------- init
def initial_state_from_gnss(imu: ImuData, gnss: GnssData, *, min_speed: float = 1.0, level_s: float = 1.0):
    """:func:`terranav.estimation.align.initial_state_from_gnss` (``run.init = "gnss"``; kept here
    for callers of the former location)."""
    from .estimation.align import initial_state_from_gnss as _init

    return _init(imu, gnss, min_speed=min_speed, level_s=level_s)


def _init_from_reference(imu, ref, velocity_offset_s=0.0):
    from .core.ins import nav_from_reference

    t0 = float(imu.t[0])
    try:
        nav0 = nav_from_reference(ref, t0, velocity_offset_s)
    except InputError as e:
        raise InputError(f"init = 'reference': {e.message}; use run.start_s or init = 'gnss'", e.source or ref.source,
                         e.line, e.field) from None
    return nav0, {"init": "reference", "init_time_s": t0, "init_velocity_offset_s": float(velocity_offset_s)}


# ----------------------------------------------------------------------------- run
@dataclass
class PreparedRun:
    """Everything a run configuration leads to before the filter runs (:func:`prepare_run`):
    the inputs read, simulated and cropped, the initial state (after the initialization
    and the time offset of ``[run]``), the filter configuration and the aiding as the
    filter will use it (``gnss``/``odometer`` are None when the mode does not use them;
    ``gnss_mask`` removes the outages and the fixes before the start)."""

    inputs: "Inputs"
    imu: ImuData | None
    nav0: np.ndarray | None
    filter_config: FilterConfig
    gnss: GnssData | None
    odometer: OdometerData | None
    gnss_mask: np.ndarray | None
    gnss_used: GnssData | None
    outages: list
    uses_gnss: bool
    uses_odo: bool
    info: dict
    t0: float
    t1: float


def prepare_run(cfg: RunConfig, progress=None, filter_config: FilterConfig | None = None) -> PreparedRun:
    """Read, simulate, crop, initialize and time-align the inputs of ``cfg`` (steps 1-4 of
    the module docstring), without running the filter. :func:`run_config` continues from
    here; ``terranav tune`` runs the filter on it many times.

    ``filter_config`` replaces ``cfg.filter_config()`` (the programmatic override of
    :func:`terranav.experiments.kitti.run_kitti` and of batch runs' ``filter`` tables); the
    initialization and the time-offset estimation then use it, as the run does."""
    from .experiments.kitti import resolve_outages

    def step(name, frac):
        if progress is not None:
            progress(name, frac)

    r = cfg.run
    mode = r.mode
    step("reading inputs", 0.0)
    inp = load_inputs(cfg)

    # time span and cropping
    if inp.imu is not None:
        span0, span1 = float(inp.imu.t[0]), float(inp.imu.t[-1])
    elif inp.gnss is not None:
        span0, span1 = float(inp.gnss.t[0]), float(inp.gnss.t[-1])
    elif inp.reference is not None:
        span0, span1 = float(inp.reference.t[0]), float(inp.reference.t[-1])
    else:
        raise ConfigError("no input to run on")
    t0 = span0 + (r.start_s or 0.0)
    t1 = min(span1, span0 + r.end_s) if r.end_s is not None else span1
    if t1 <= t0:
        raise ConfigError(f"run.start_s/end_s leave no data (record is {span1 - span0:.3f} s long)")
    step("simulating / cropping", 0.1)
    sim_info = _simulate(cfg, inp, t0, t1)
    inp.imu = _crop_stream(inp.imu, t0, t1)
    inp.gnss = _crop_stream(inp.gnss, t0 - 1e-9, t1 + 1e-9)
    inp.odometer = _crop_stream(inp.odometer, t0 - 1e-9, t1 + 1e-9)
    for a in inp.aiding.values():
        a.stream = a.stream.crop(t0 - 1e-9, t1 + 1e-9)
    if inp.imu is not None and len(inp.imu) < 2:
        raise ConfigError("run.start_s/end_s leave fewer than 2 IMU samples")
    if inp.gnss is not None and len(inp.gnss) == 0:
        raise InputError("no GNSS fix inside the run's time span (different time bases?)", inp.gnss.source,
                         field="time")

    outages = resolve_outages(cfg.outages.spec(), t0, t1)
    gnss_mask = None
    gnss_used = inp.gnss
    if inp.gnss is not None and outages:
        gnss_mask = np.ones(len(inp.gnss), bool)
        for a, b in outages:
            gnss_mask &= (inp.gnss.t < a) | (inp.gnss.t > b)
        if not gnss_mask.any() and mode.startswith("gnss"):
            raise ConfigError("outages: every GNSS fix falls inside an outage")
        gnss_used = _subset_gnss(inp.gnss, gnss_mask)

    fcfg = cfg.filter_config() if filter_config is None else filter_config
    if mode in ("ins", "odo", "gnss") and r.time_offset == "estimate":
        raise ConfigError(f"run.time_offset = 'estimate' needs a filter mode with aiding, not {mode!r}")
    uses_gnss = mode.startswith("gnss")
    uses_odo = mode in ("odo", "ins-odo", "gnss-ins-odo")
    gnss = inp.gnss if uses_gnss else None
    odo = inp.odometer if uses_odo else None
    info = dict(sim_info)
    nav0 = None
    imu = inp.imu
    if mode != "gnss":
        step("initializing", 0.2)
        if r.init == "reference":
            nav0, info0 = _init_from_reference(imu, inp.reference)
            info.update(info0)
        elif r.init == "gnss":
            ts, nav0, info0 = initial_state_from_gnss(imu, inp.gnss, min_speed=r.init_min_speed_mps,
                                                      level_s=r.init_level_s)
            info.update(info0)
            imu = imu.slice_time(ts, np.inf)
        elif r.init in ("given", "local"):
            from .estimation import local_start

            if r.init_position_from == "reference" or r.init_heading_from == "reference":
                ref_lla0, ref_yaw0 = local_start.reference_at(inp.reference, float(imu.t[0]))
            if r.init_position_from == "reference":
                lla0, note = ref_lla0, "origin from the reference at the first IMU sample"
            else:
                lla0, note = local_start.origin_from_config(r.init_lat_deg, r.init_lon_deg, r.init_height_m,
                                                            local=r.init == "local")
                if r.init == "local" and uses_gnss and r.init_lat_deg is None:
                    # GNSS arrives later (e.g. [outages] from the start): the start is tied to the
                    # first used fix by a position sigma of the distance driven until then
                    lla0, pos_std, note = local_start.origin_at_first_fix(imu, inp.odometer, gnss_used)
                    fcfg = replace(fcfg, init_pos_std=np.maximum(np.asarray(fcfg.init_pos_std, float), pos_std))
            heading = (np.radians(r.init_heading_deg) if r.init_heading_deg is not None
                       else (0.0 if r.init == "local" else None))
            hstd = np.radians(r.init_heading_std_deg) if r.init_heading_std_deg is not None else None
            if r.init == "local" and r.init_heading_deg is None and hstd is None and r.init_heading_from is None:
                hstd = np.radians(1e-3)        # the local frame is defined by the start heading
            bias = float(np.max(np.atleast_1d(fcfg.noise.accel_bias_sigma)))
            if r.init_heading_from == "reference":
                heading = ref_yaw0
                info["init_heading_from"] = "heading from the reference at the first IMU sample"
            if r.init_heading_from == "gnss":
                lev = local_start.level_at_start(imu, inp.odometer, level_s=r.init_level_s, accel_bias_sigma=bias,
                                                 standstill_speed=fcfg.standstill_speed)
                heading, hstd_c, info["init_heading_from"] = local_start.heading_from_course(
                    imu, inp.odometer, inp.gnss, window_s=r.init_heading_window_s, roll=lev["roll"],
                    pitch=lev["pitch"])
                hstd = hstd if hstd is not None else hstd_c
            nav0, att_std, info0 = local_start.initial_state(
                imu, inp.odometer, lla0, heading_rad=heading, heading_std_rad=hstd, level_s=r.init_level_s,
                accel_bias_sigma=bias, standstill_speed=fcfg.standstill_speed)
            # the initial velocity is the odometer's speed rotated by the uncertain attitude: its
            # error is correlated with the attitude's (local_start.velocity_attitude_cov)
            from .core.ins import QW, VN

            att_std = np.maximum(att_std, np.radians(0.05))
            cov_va = local_start.velocity_attitude_cov(nav0[VN:VN + 3], rotation.quat_to_dcm(nav0[QW:QW + 4]),
                                                       att_std, fcfg.init_vel_std)
            fcfg = replace(fcfg, init_att_std=att_std, init_vel_std=np.sqrt(np.diag(cov_va)[:3]),
                           init_vel_att_cov=cov_va)
            info.update(info0)
            info.update({"init": r.init, "origin": note, "origin_lla_deg": [float(np.degrees(lla0[0])),
                         float(np.degrees(lla0[1])), float(lla0[2])],
                         "local_heading0_deg": float(np.degrees(heading)) if heading is not None else None})
        else:
            from .estimation import align

            if inp.gnss is None:
                raise ConfigError("run.init = 'self' needs [inputs.gnss]")
            # the fixes the run uses (none from inside an outage) and the mode's odometer
            fcfg_run = fcfg
            res = align.initialize(imu, gnss=gnss_used, odometer=inp.odometer if uses_odo else None, config=fcfg,
                                   moving=r.align, bank={"yaw0": np.radians(r.align_yaw0_deg),
                                                         "n_headings": r.align_headings,
                                                         "window_s": r.align_window_s,
                                                         "speed_min": r.align_min_speed_mps})
            nav0 = res.nav0
            info.update({"init": "self", "alignment": res.to_dict()})
            imu = imu.slice_time(float(res.t0_s), np.inf)
            fcfg = res.apply(fcfg)
            m = res.gnss_mask(inp.gnss)
            gnss_mask = m if gnss_mask is None else (gnss_mask & m)
        # time offset
        if r.time_offset == "estimate" or (isinstance(r.time_offset, float) and r.time_offset != 0.0):
            from .estimation import timecal
            # a reference velocity on the IMU's clock moves with the candidate offset
            spec = cfg.inputs.reference
            vel_on_imu_clock = r.init == "reference" and spec is not None and spec.velocity_clock == "imu"
            imu_at_start = imu          # the stamps (so t0) stay the same after apply_offset
            bank_start = None
            if r.init == "self" and res.method == "heading-bank":
                # the bank's start re-fitted for the offset (every candidate of the estimate)
                from .estimation.heading_bank import start_for_offset

                bank_start = start_for_offset(imu_at_start, gnss_used, inp.odometer if uses_odo else None, fcfg_run,
                                              res)
            if r.time_offset == "estimate":
                step("estimating the IMU time offset", 0.3)
                nav0_of = ((lambda tau: _init_from_reference(imu_at_start, inp.reference, tau)[0])
                           if vel_on_imu_clock else nav0)
                nav0_of = bank_start or nav0_of
                est = timecal.estimate_time_offset(imu, gnss_used if uses_gnss else None, nav0_of, fcfg,
                                                   odometer=odo, search_s=r.time_offset_search_s,
                                                   fit_rise=r.time_offset_fit_rise)
                offset = float(est.offset_s)
                info["time_offset"] = est.to_dict()
            else:
                offset = float(r.time_offset)
                info["time_offset"] = {"offset_s": offset, "method": "configured"}
            if bank_start is not None:
                nav0 = bank_start(offset)
            imu = timecal.apply_offset(imu, offset)
            if vel_on_imu_clock:
                nav0, info0 = _init_from_reference(imu_at_start, inp.reference, offset)
                info.update(info0)
            if spec is not None and spec.velocity_clock == "imu" and offset != 0.0:
                # the reference velocity is scored on the clock of its position and attitude,
                # which the re-timed IMU now runs on (core.ins.velocity_on_position_clock)
                info["reference_velocity_offset_s"] = offset

    if imu is not None and mode != "gnss":
        # aiding before the (possibly later) start epoch is not used: the filter starts at imu.t[0]
        t_first = float(imu.t[0])
        if odo is not None and odo.t[0] <= t_first:
            odo = _crop_stream(odo, np.nextafter(t_first, np.inf), np.inf)
        if gnss is not None and gnss.t[0] <= t_first:
            m = gnss.t > t_first
            gnss_mask = m if gnss_mask is None else (gnss_mask & m)

    return PreparedRun(inp, imu, nav0, fcfg, gnss, odo, gnss_mask, gnss_used, outages, uses_gnss, uses_odo, info,
                       t0, t1)


def run_config(cfg: RunConfig, out_dir, progress=None, *, filter_config: FilterConfig | None = None) -> RunResult:
    """Run the configured experiment and write its outputs into ``out_dir``.

    The outputs are written into a staging folder beside ``out_dir`` and published as a
    whole when the run succeeds (:func:`terranav.io.publish.output_folder`): ``out_dir``
    holds either the complete previous output or the complete new one, never a mix, and
    a second run into the same folder while this one runs is refused.

    Parameters
    ----------
    cfg : RunConfig
        From :func:`terranav.config.load_config`.
    out_dir : str or Path or None
        Output folder (created; a previous terranav output there is replaced as a whole).
        ``None``: nothing is written (no report either); the metrics are still computed
        (Monte Carlo and sweep runs in process).
    progress : callable, optional
        ``progress(stage: str, fraction: float)``, called at the start of every step.
    filter_config : FilterConfig, optional
        Replaces ``cfg.filter_config()`` (:func:`prepare_run`).

    Returns
    -------
    RunResult
        ``files`` and ``summary["output"]`` name the published paths.

    Raises
    ------
    InputError
        ``out_dir`` is a file, holds an input of the run or files terranav did not write,
        or another process is writing it (see :mod:`terranav.io.publish`).
    """
    from .io.publish import output_folder

    if out_dir is None:
        return _run_into(cfg, None, progress, filter_config)
    inputs = [cfg.path_of(s) for s in ("imu", "gnss", "odometer", "reference")]
    if cfg.sensors:
        from .sensors.inputs import paths

        inputs += paths(cfg.sensors, cfg.base_dir)
    with output_folder(out_dir, command=f"terranav run {cfg.run.name}", protect=inputs) as stage:
        res = _run_into(cfg, stage.path, progress, filter_config)
    res.files = {k: stage.final(p) for k, p in res.files.items()}
    res.summary["output"] = str(out_dir)
    return res


def _run_into(cfg: RunConfig, out_dir, progress=None, filter_config=None) -> RunResult:
    """:func:`run_config`'s work, writing into ``out_dir`` (the staging folder; None:
    nothing is written)."""
    from . import pipeline_chunked

    if pipeline_chunked.wanted(cfg, filter_config):
        # a long log: in blocks, in bounded memory (the same outputs)
        return pipeline_chunked.run_into(cfg, out_dir, progress, filter_config)
    from .analysis.evaluate import FilterLog, compare, metrics as _metrics
    from .io import writers
    from .experiments.kitti import gnss_only_solution, odometry_dead_reckoning
    from .engine.navigator import Navigator

    def step(name, frac):
        if progress is not None:
            progress(name, frac)

    wall0 = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else None
    r = cfg.run
    mode = r.mode
    prep = prepare_run(cfg, progress=progress, filter_config=filter_config)
    inp, imu, nav0, fcfg, info = prep.inputs, prep.imu, prep.nav0, prep.filter_config, prep.info
    gnss, odo, gnss_mask, gnss_used = prep.gnss, prep.odometer, prep.gnss_mask, prep.gnss_used
    outages, uses_gnss = prep.outages, prep.uses_gnss

    compiled = ""
    if mode not in ("gnss", "odo") and progress is not None:
        from .engine.compile_stage import STAGE, compile_kernels, needs_compiling

        if needs_compiling():
            step(STAGE, 0.35)
            compiled = f" (kernels compiled in {compile_kernels(fcfg, imu, nav0, gnss, odo):.0f} s)"
    step("running the filter" + compiled, 0.4)
    sol = None
    t_run = time.perf_counter()
    if mode == "gnss":
        if inp.imu is not None:
            traj = gnss_only_solution(gnss_used, inp.imu.t, inp.imu.time_base, source="GNSS only")
        else:
            traj = _gnss_as_trajectory(gnss_used)
        solutions = {"GNSS only": traj}
    elif mode == "odo":
        traj = odometry_dead_reckoning(imu, odo, nav0, source="odometry only")
        solutions = {"odometry only": traj}
    else:
        sol = Navigator(fcfg).run(imu, nav0, gnss=gnss, odometer=odo, gnss_mask=gnss_mask if uses_gnss else None,
                                  aiding=inp.aiding)
        traj = sol.trajectory()
        label = {"ins": "INS only", "ins-odo": "INS/odometry", "gnss-ins": "GNSS/INS",
                 "gnss-ins-odo": "GNSS/INS/odometry"}[mode]
        solutions = {f"{label} forward": traj}
        if fcfg.smoother and sol.smoothed_nav is not None:
            solutions[f"{label} smoothed"] = sol.trajectory(smoothed=True)
        if info.get("init") == "self":
            # heading known (1) or not yet (0): a static MEMS start has none until the course of the
            # first fast fix (terranav.estimation.align); the smoother carries it back to the start
            t_h = float(info["alignment"].get("heading_known_from_s", traj.t[0]))
            for name, tr in solutions.items():
                tr.extra["aligned"] = (np.ones(len(tr.t)) if name.endswith("smoothed")
                                       else (tr.t >= t_h).astype(float))
    run_time = time.perf_counter() - t_run
    baseline_logs = {}
    if r.baselines and imu is not None and mode != "gnss" and mode != "odo":
        step("running the baselines", 0.55)
        from .experiments.baselines import run_baselines

        bl = run_baselines(imu, nav0, fcfg, gnss=gnss if uses_gnss else None, odometer=odo,
                           gnss_mask=gnss_mask if uses_gnss else None)
        for name, tr in bl.trajectories.items():
            solutions.setdefault(name, tr)
        baseline_logs = {name: FilterLog.from_update_log(s.updates, name=name) for name, s in bl.solutions.items()
                         if hasattr(s, "updates")}       # the decentralized result is a fusion, not a filter
    primary = next(iter(solutions))
    smoothed = next((v for k, v in solutions.items() if k.endswith("smoothed")), None)
    if info.get("init") in ("given", "local"):
        # the local ENU and REP-103 odom frames of the start (terranav.estimation.local_start)
        from .estimation.local_start import local_frame_columns

        lat0, lon0, h0 = info["origin_lla_deg"]
        origin = np.array([np.radians(lat0), np.radians(lon0), h0])
        head0 = np.radians(info.get("local_heading0_deg") or 0.0)
        for tr in solutions.values():
            tr.extra.update(local_frame_columns(tr, origin, head0))
        if info["init"] == "local" and inp.reference is not None and not uses_gnss:
            # scored (and drawn) with the start on the reference's: the absolute position of a
            # local run is unknown; solution.csv keeps the local origin
            from .estimation.local_start import anchor_to_reference

            solutions = {k: anchor_to_reference(tr, origin, inp.reference) for k, tr in solutions.items()}
            info["scored_from"] = "start put on the reference's position at the first sample"

    step("evaluating", 0.7)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    files = {}
    rep_errors = None
    ref = inp.reference
    if ref is not None and info.get("reference_velocity_offset_s"):
        from .core.ins import velocity_on_position_clock

        ref = velocity_on_position_clock(ref, info["reference_velocity_offset_s"])
    lever_ref = None
    lever_gnss = _gnss_lever_arm(cfg)
    logs = {primary: FilterLog.from_update_log(sol.updates, name=primary)} if sol is not None else {}
    logs.update({k: v for k, v in baseline_logs.items() if k in solutions})
    mets = {}
    gnss_for_metrics = gnss_used if uses_gnss else None
    title = r.title or f"terranav run '{r.name}': {mode}"
    details = {"mode": mode, "IMU samples": len(imu) if imu is not None else 0,
               "filter wall time [s]": round(run_time, 3)}
    if sol is not None:
        details["updates"] = sol.updates.counts()
    details.update({k: v for k, v in info.items() if not isinstance(v, dict)})
    if "time_offset" in info:
        details["IMU time offset [s]"] = info["time_offset"].get("offset_s")
    health = _health(inp, sol)
    repairs = input_repairs(inp)
    if repairs:
        details["input repairs"] = "; ".join(f"{stream}: " + ", ".join(f"{k} {c}" for k, c in counts.items())
                                             for stream, counts in repairs.items())
    fhealth = _filter_health(sol) if sol is not None else None
    from .analysis.plausibility import check_run as _plausibility

    # configuration mistakes the data give away (units, axes, mounting): summary, metrics.json, report
    plausibility = _plausibility(imu, gnss_used if gnss_used is not None else inp.gnss,
                                 traj if sol is not None else None, fhealth)
    if cfg.output.report and out is not None:
        from .analysis.report import RunInfo, write_report

        rinfo = RunInfo(title=title, reference=_reference_text(cfg, ref, info.get("reference_velocity_offset_s")),
                        simulated=_simulated_text(cfg, inp),
                        description=_description(cfg, inp), details=details, events=health,
                        warnings=[w.line() for w in plausibility],
                        untrusted_spans=[[a - float(sol.t[0]), b - float(sol.t[0])]
                                         for a, b in fhealth["untrusted_spans_s"]] if fhealth else [])
        rep = write_report(out / "report.html", rinfo, ref, solutions, gnss=gnss_used if gnss_used is not None
                           else None, logs=logs, outages=outages, lever_arm_b=lever_ref,
                           gnss_lever_arm_b=lever_gnss, geographic=info.get("init") != "local")
        files["report"] = rep.html
        rep_errors = rep.errors
        files.update({f"figure:{k}": v for k, v in rep.figures.items()})
        mets = rep.metrics
    elif ref is not None:
        for name, tr in solutions.items():
            e = compare(tr, ref, lever_ref, name=name)
            mets[name] = _metrics(e, outages=outages or None, gnss=gnss_for_metrics, reference=ref,
                                  gnss_lever_arm_b=lever_gnss)
    if ref is not None and mode in ("ins", "ins-odo") and primary in mets:
        # drift without GNSS in the filter (terranav.estimation.local_start.drift_metrics); a
        # local run is scored with its start put on the reference's (see above)
        from .estimation.local_start import drift_metrics

        for name, tr in solutions.items():
            if name in mets:
                mets[name]["drift"] = drift_metrics(tr, ref)

    step("writing outputs", 0.9)
    for fmt in (cfg.output.formats if out is not None else ()):
        ext = {"csv": ".csv", "parquet": ".parquet", "kml": ".kml", "geojson": ".geojson", "tum": ".tum",
               "kitti": ".kitti", "ros2": "_ros2"}[fmt]
        p = out / f"solution{ext}"
        if fmt == "ros2":
            from .io.ros2bag import write_ros2_bag     # a bag folder: Odometry + NavSatFix per epoch

            write_ros2_bag(p, traj)
        elif fmt in ("tum", "kitti"):
            from .io import posefiles

            (posefiles.write_tum if fmt == "tum" else posefiles.write_kitti_poses)(p, traj)
        elif fmt in ("kml", "geojson"):
            _write_map_file(p, fmt, traj, primary, ref, gnss_used, outages, lever_ref,
                            rep_errors.get(primary) if rep_errors else None)
        else:
            writers.write_solution(p, traj)
        files[f"solution_{fmt}"] = p
        if smoothed is not None and cfg.output.smoothed and fmt == "csv":
            p2 = out / "solution_smoothed.csv"
            writers.write_csv(p2, smoothed)
            files["solution_smoothed_csv"] = p2
    return _finish_run(cfg, out, wall0, mets=mets, primary=primary, n_imu=int(len(imu)) if imu is not None else 0,
                       run_time=run_time, time_base=traj.time_base, outages=outages, gnss_used=gnss_used,
                       uses_gnss=uses_gnss, health=health, repairs=repairs, info=info, sol=sol, fhealth=fhealth,
                       logs=logs, files=files, traj=traj, smoothed=smoothed, inp=inp, progress=progress,
                       has_reference=ref is not None, plausibility=plausibility)


def _gnss_lever_arm(cfg):
    """The antenna's lever arm ([gnss] lever_arm_m, body frame [m]) for the metrics, None when
    zero: the fixes are of the antenna, and METRICS.md's GNSS input RMSE removes it."""
    return np.array(cfg.gnss.lever_arm_m, float) if any(cfg.gnss.lever_arm_m) else None


def _finish_run(cfg, out, wall0, *, mets, primary, n_imu, run_time, time_base, outages, gnss_used, uses_gnss, health,
                repairs, info, sol, fhealth, logs, files, traj, smoothed, inp, progress=None,
                has_reference=False, plausibility=()) -> RunResult:
    """metrics.json, the summary and the :class:`RunResult` of a run (in memory or chunked,
    :mod:`terranav.pipeline_chunked`) from its metrics per solution (``mets``)."""
    from .analysis.evaluate import innovation_summary, to_jsonable, write_metrics_json

    r = cfg.run
    mode = r.mode

    def step(name, frac):
        if progress is not None:
            progress(name, frac)

    wall = time.perf_counter() - wall0
    metrics_out = None
    if has_reference and primary in mets:
        metrics_out = dict(mets[primary])
        metrics_out.setdefault("gnss_horizontal_rmse_m", None)
        metrics_out.setdefault("outages", [])
        for name, m in mets.items():
            if name != primary:
                metrics_out["smoothed" if name.endswith("smoothed") else name] = m
    run_info = {"run": r.name, "mode": mode, "imu_samples": n_imu,
                "wall_time_s": float(wall), "filter_wall_time_s": float(run_time),
                "time_base": time_base, "outage_intervals_s": [[a, b] for a, b in outages],
                "gnss_fixes_used": int(len(gnss_used)) if (gnss_used is not None and uses_gnss) else 0,
                "events": health, "input_repairs": repairs, "seed": int(r.seed),
                "plausibility": [w.to_dict() for w in plausibility],
                "terranav_version": __version__}
    run_info.update({k: v for k, v in info.items()})
    if sol is not None:
        run_info["updates"] = sol.updates.counts()
        run_info["filter_health"] = fhealth
        # the filter's self-assessment: needs no reference, so it is written for every run
        run_info["innovations"] = innovation_summary(logs[primary])
        if metrics_out is None:
            metrics_out = {"name": primary}
    if metrics_out is not None:
        from .analysis.consistency import assess

        metrics_out.update(run_info)
        metrics_out["consistency"] = assess(metrics_out)
        metrics_out = to_jsonable(metrics_out)
        if out is not None:
            files["metrics"] = write_metrics_json(out / "metrics.json", metrics_out)
    summary = {"run": r.name, "mode": mode, "output": str(out) if out is not None else None, "imu_samples": run_info["imu_samples"],
               "wall_time_s": round(wall, 3), "warnings": [w.line() for w in plausibility]}
    if metrics_out is not None:
        for k in ("horizontal_rmse_m", "horizontal_max_m", "vertical_rmse_m", "cep95_m", "yaw_rmse_deg",
                  "gnss_horizontal_rmse_m", "outage_horizontal_error_max_rms_m"):
            if metrics_out.get(k) is not None:
                summary[k] = metrics_out[k]
        if isinstance(metrics_out.get("smoothed"), dict):
            summary["smoothed_horizontal_rmse_m"] = metrics_out["smoothed"].get("horizontal_rmse_m")
        if isinstance(metrics_out.get("innovations"), dict):
            summary["innovation_neg2ll"] = metrics_out["innovations"]["neg2ll"]
            summary["innovation_neg2ll_gnss"] = metrics_out["innovations"]["neg2ll_gnss"]
        if isinstance(metrics_out.get("consistency"), dict):
            from .analysis.consistency import summary_line

            summary["consistency"] = summary_line(metrics_out["consistency"])
    if isinstance(info.get("time_offset"), dict):
        summary["time_offset"] = info["time_offset"]
    if sol is not None:
        fh = run_info["filter_health"]
        summary["reinit_gnss"] = fh["reinit_gnss"]
        summary["untrusted_epochs"] = fh["untrusted_epochs"]
    summary["files"] = sorted(p.name for p in files.values())
    step("done", 1.0)
    return RunResult(traj, smoothed, metrics_out, files, to_jsonable(summary), sol, inp)


def _filter_health(sol) -> dict:
    """Re-initializations and the other GNSS supervision counts, and the epochs whose
    solution is not trusted (count, fraction and time spans) for the summary and metrics."""
    from .engine.filter_kernel import FL_UNTRUSTED

    c = (sol.info or {}).get("health", {}).get("counters", {})
    out = {k: int(c.get(k, 0)) for k in ("reinit_gnss", "gnss_jump", "reinit_refused", "cov_inflated",
                                         "imu_gap", "state_restored")}
    u = np.zeros(len(sol.t), bool) if sol.flags is None else (np.asarray(sol.flags) & FL_UNTRUSTED) != 0
    out["untrusted_epochs"] = int(u.sum())
    out["untrusted_fraction"] = float(u.mean()) if len(u) else 0.0
    out["untrusted_spans_s"] = untrusted_spans(sol.t, u)
    return out


def untrusted_spans(t, untrusted, max_spans: int = 200) -> list:
    """[start, end] times [s] of the runs of untrusted epochs (at most ``max_spans``)."""
    u = np.asarray(untrusted, bool)
    if not u.any():
        return []
    d = np.diff(np.r_[0, u.astype(np.int8), 0])
    i0 = np.nonzero(d == 1)[0]
    i1 = np.nonzero(d == -1)[0] - 1
    return [[float(t[a]), float(t[b])] for a, b in zip(i0[:max_spans], i1[:max_spans])]


def _subset_gnss(g: GnssData, m) -> GnssData:
    sub = lambda a: None if a is None else a[m]  # noqa: E731
    return GnssData(g.t[m], g.lla[m], sub(g.std_ned), sub(g.vel_n), sub(g.vel_std), g.source, g.time_base, g.simulated)


def _gnss_as_trajectory(g: GnssData) -> Trajectory:
    v = g.vel_n if g.vel_n is not None else np.full((len(g), 3), np.nan)
    std = {"pos_ned": g.std_ned} if g.std_ned is not None else {}
    return Trajectory(g.t, g.lla, v, np.full((len(g), 3), np.nan), source="GNSS only", time_base=g.time_base,
                      std=std)


def input_repairs(inp: Inputs) -> dict:
    """What the readers repaired, dropped or flagged, counted per kind: ``{stream: {kind: n}}``
    (streams with a clean read are left out). metrics.json carries it as ``input_repairs``;
    the lines behind the counts are its ``events`` and the report's filter-health section."""
    out = {}
    for stream, rep in inp.reports.items():
        counts = getattr(rep, "counts", None)
        if counts:
            out[stream] = {k: int(v) for k, v in sorted(counts.items()) if v}
    return out


def _write_map_file(path, fmt, traj, name, ref, gnss, outages, lever_ref, errors) -> None:
    """solution.kml / solution.geojson with the map layers: reference, solution (with its
    horizontal error when a reference exists), GNSS fixes, outages (terranav.io.geo)."""
    from .analysis.evaluate import compare
    from .analysis.maps import map_layers
    from .io import geo

    if errors is None and ref is not None:
        try:
            errors = compare(traj, ref, lever_ref, name=name)
        except ValueError:
            errors = None        # not comparable (no overlap): the map without errors
    layers = map_layers(traj, ref, gnss, outages, errors, name=name)
    (geo.write_kml if fmt == "kml" else geo.write_geojson)(path, layers)


def _health(inp: Inputs, sol) -> list[str]:
    """Reader issues and filter events, one line each (the report's filter-health section)."""
    lines = []
    for stream, rep in inp.reports.items():
        if rep is None:
            continue
        for s in getattr(rep, "issues", []) or []:
            lines.append(f"{stream} reader: {s}")
    for s in inp.notes:
        lines.append(s)
    if sol is not None:
        from .core.timebase import event_time_text

        tb = inp.imu.time_base if inp.imu is not None else ""
        for kind, c in sol.updates.counts().items():
            if c.get("rejected"):
                lines.append(f"filter: {c['rejected']} of {c['processed']} {kind} updates rejected by the "
                             "innovation gate")
        for k, v in (sol.info or {}).items():
            if k == "updates":
                continue
            if isinstance(v, dict) and ("counts" in v or "events" in v):
                counts = v.get("counts") or {}
                if counts:
                    lines.append(f"filter {k}: " + ", ".join(f"{n} {c}" for n, c in counts.items()))
                evs = list(v.get("events") or [])
                for e in evs[:40]:
                    if isinstance(e, dict):
                        desc = ", ".join(event_time_text(b, sol.t[0], tb) if a == "t_s" and len(sol.t) else
                                         f"{a} {b:.6g}" if isinstance(b, float) else f"{a} {b}"
                                         for a, b in e.items())
                        lines.append(f"filter event: {desc}")
                    else:
                        lines.append(f"filter event: {e}")
                if len(evs) > 40:
                    lines.append(f"filter: {len(evs) - 40} further events (see metrics.json)")
            else:
                lines.append(f"filter {k}: {v}")
    return lines


def _reference_text(cfg, ref, velocity_offset_s=None):
    if ref is None:
        return "none: no reference was given, so no accuracy figure can be computed (the report shows the filter's " \
               "own uncertainty and its innovations only)."
    spec = cfg.inputs.reference
    known = {"kitti": "the OXTS RT3003's own RTK-aided GNSS/INS solution (same unit as the IMU; not independent)",
             "comma2k19": "comma's post-processed camera pose (not the IMU: decimetre offset, camera attitude)",
             "cpet": "CPET ground-truth pose of base_link (post-processed, ~2 Hz)",
             "kfgins": "the reference navigation file in KF-GINS format"}
    text = f"{known.get(spec.format, 'the file ' + str(cfg.path_of('reference')))} ({ref.source})."
    if velocity_offset_s:
        text += (f" Its velocity runs on the IMU's clock (velocity_clock = \"imu\"): it is scored "
                 f"{1e3 * velocity_offset_s:+.1f} ms later, with the IMU's time offset.")
    return text


def _simulated_text(cfg, inp):
    sim = [s for s in inp.notes if "simulated" in s]
    return ("; ".join(sim) + ".") if sim else "Nothing simulated: every measurement is read from the inputs."


def _description(cfg, inp):
    parts = []
    for stream in ("imu", "gnss", "odometer", "reference"):
        spec = getattr(cfg.inputs, stream)
        if spec is not None:
            parts.append(f"{stream}: {spec.format}" + (f" {cfg.path_of(stream)}" if spec.path else ""))
    return "Inputs: " + "; ".join(parts) + "."
