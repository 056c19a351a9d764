"""The thesis' KITTI experiment in one call: :func:`run_kitti`.

KITTI raw drives have an OXTS RT3003 GNSS/INS (IMU at ~100 Hz and its own RTK-aided
solution) but **no raw GNSS receiver and no wheel odometer**. As in the thesis (SEED-SPEC
section 10), the aiding measurements are therefore *simulated from the reference*:

* GNSS fixes at ``gnss_rate`` Hz on the multiples of ``1/gnss_rate`` s, the reference
  position (of the OXTS unit = the IMU, so no lever arm) plus white Gaussian noise of
  ``gnss_sigma`` m per horizontal axis and ``5/3 * gnss_sigma`` m vertically
  (:func:`terranav.io.kitti.simulate_gnss`, random stream ``seed``). Fixes inside a GNSS
  outage are withheld (the same fixes are drawn whatever the outages, so runs with and
  without outages share their noise).
* Odometer speeds at ``odometer_rate`` Hz: the reference forward speed times
  ``1 + odometer_scale_error`` plus white noise of ``odometer_noise`` m/s
  (:func:`terranav.io.kitti.simulate_odometer`, random stream ``seed + 1``).

The result is scored against the full-rate OXTS solution with :mod:`terranav.evaluate`
(METRICS.md). Every report says that the aiding is simulated.

Modes (SEED-SPEC section 6, "baselines the thesis shows")
---------------------------------------------------------
``ins``
    free inertial: the error-state filter without any aiding (its covariance shows the
    growth of the uncertainty).
``odo``
    odometry-only dead reckoning in 2-D (SEED-SPEC section 8, heading from the IMU
    z-gyro): heading ``psi += w_v dt`` with ``w_v`` the body rate about the local vertical
    (gyro rotated by the initial roll and pitch), position ``+= v_odo [cos psi, sin psi] dt``,
    height held at its initial value.
``gnss``
    GNSS only: the (used) fixes, linearly interpolated to the IMU epochs inside their span;
    no velocity or attitude.
``ins-odo``
    INS + odometer + non-holonomic constraints (no GNSS).
``gnss-ins``
    loosely coupled GNSS/INS (position fixes).
``gnss-ins-odo``
    GNSS/INS + odometer + non-holonomic constraints (the default).

Initialization
--------------
``init="reference"``: position, velocity and attitude of the reference at the first IMU
epoch (the IMU and the reference are the same unit, so they share epochs). The OXTS
velocity runs on the IMU's clock, not on that of its position and attitude: it agrees with
the accelerations at zero lag (PROVENANCE) and lags the derivative of the OXTS position by
47-55 ms (forward and lateral least squares). So when the IMU is re-timed by an offset
``tau`` (``time_offset``), the initial velocity is taken at ``t0 + tau``
(:func:`terranav.ins.nav_from_reference`), also for every candidate of the time-offset
profile. The GNSS innovations prefer this: over seeds 0-9, -2 log L 13228 against 13323
with the velocity at ``t0`` (IMU re-timed by 45 ms, initial velocity sigma 0.05 m/s).
``init="self"``: from the data themselves with :mod:`terranav.align` (in-motion
alignment; needs that module).

Determinism: for a given ``seed`` (and arguments) the result is the same on every run
(the simulators use ``numpy.random.default_rng``; the filter is deterministic).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import __version__, rotation
from .evaluate import FilterLog, compare, innovation_summary, metrics as _metrics, parse_outages, outage_intervals, write_metrics_json
from .exceptions import ConfigError, InputError
from .filter_config import FilterConfig, ImuNoise
from .ins import nav_from_reference
from .io.kitti import read_oxts, simulate_gnss, simulate_odometer
from .io.writers import write_csv
from .navigator import Navigator
from .types import GnssData, ImuData, OdometerData, Trajectory

__all__ = ["MODES", "run_kitti", "kitti_filter_config", "resolve_outages", "gnss_only_solution",
           "odometry_dead_reckoning", "KittiRun", "prepare_kitti"]

MODES = ("ins", "odo", "gnss", "ins-odo", "gnss-ins", "gnss-ins-odo")

#: correlation time of the accelerometer error in the ``gnss-ins`` configuration [s]
#: (:func:`kitti_filter_config`: innovation likelihood over seeds 0-9)
KITTI_GNSS_INS_ACCEL_TAU_S = 10.0

#: rise of -2 log L above its minimum that the time-offset parabola is fitted over
#: (:func:`terranav.timecal.estimate_time_offset`): with 1 Hz fixes the profile is flat and
#: bumpy within +-10 ms of its minimum, so the vertex comes from every node within 9 (about
#: +-3 sigma)
KITTI_TIMECAL_FIT_RISE = 9.0

#: what the report says about the reference
REFERENCE_TEXT = ("OXTS RT3003 real-time RTK-aided GNSS/INS solution of the same unit whose IMU is used "
                  "(KITTI's ground truth; RTK about 0.01-0.1 m, roll/pitch 0.03 deg, yaw 0.1 deg per the "
                  "datasheet; not independent of the IMU; its pos_accuracy field is in the reference's std).")


def kitti_filter_config(mode: str, gnss_sigma: float = 3.0, *, smoother: bool = False) -> FilterConfig:
    """The filter configuration of the KITTI experiment for ``mode`` (SI).

    IMU noise, ``"gnss-ins"``: chosen by the innovation likelihood of the data (IMU + the
    simulated fixes, never the reference error), summed over GNSS seeds 0-9 with the IMU
    re-timed by 45 ms (the mean :mod:`terranav.timecal` estimate): ARW 0.2 deg/sqrt(h) (the
    datasheet value; -2 log L 13286.9 against 13291.3 at 0.3 and 13285.5 at 0.15), VRW
    0.05 m/s/sqrt(h), gyro bias 2 deg/h (the RT3003 datasheet's bias stability), 1 h; the
    accelerometer error as a Gauss-Markov process of 0.25 mg with a 10 s correlation time
    (at ARW 0.3: -2 log L 13291 against 13401 for the former 2 mg / 1 h; 0.5 mg / 3 s gives
    13293, 1 mg / 3 s 13315, 0.5 mg / 30 s 13316): the OXTS accelerometers are bias-compensated,
    but their errors against the attitude change with the manoeuvre (PROVENANCE: about
    1.6 % cross-axis coupling, 0.1-0.16 m/s^2 along-track in turns). Initial velocity
    1-sigma 0.02 m/s: the likelihood over 0.005-0.2 m/s, with the velocity re-timed with
    the IMU (module docstring) and the IMU re-timed by 49 ms (the mean timecal estimate),
    is flat below 0.02 m/s (-2 log L 13219.0-13219.5) and rises to 13225.8 at 0.05 and
    13244.4 at 0.1. The OXTS reports 0.012 m/s. With the velocity taken at ``t0`` instead,
    the likelihood had chosen 0.1 m/s: inside the opening 23 deg/s turn that velocity is
    off by about 0.2 m/s. Other modes keep the former, not re-profiled,
    values (ARW 0.3 deg/sqrt(h), VRW 0.05 m/s/sqrt(h), gyro bias 5 deg/h, accelerometer
    bias 2 mg, 1 h correlation; initial velocity 0.05 m/s). GNSS: ``gnss_sigma`` per
    horizontal axis, ``5/3`` of it vertically (the simulated values). Odometer modes: the
    odometer scale factor and the IMU mounting (pitch, yaw) are estimated, with loose
    non-holonomic constraints (0.5 m/s lateral, 0.2 m/s vertical; PROVENANCE analysis notes).
    """
    if mode not in MODES:
        raise ConfigError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    odo = mode in ("ins-odo", "gnss-ins-odo")
    if mode == "gnss-ins":
        noise = replace(ImuNoise.from_datasheet(arw_deg_sqrth=0.2, vrw_mps_sqrth=0.05, gyro_bias_dph=2.0,
                                                accel_bias_mg=0.25, corr_time_h=1.0),
                        accel_bias_tau=KITTI_GNSS_INS_ACCEL_TAU_S)
        vel_std = 0.02
    else:
        noise = ImuNoise.from_datasheet(arw_deg_sqrth=0.3, vrw_mps_sqrth=0.05, gyro_bias_dph=5.0,
                                        accel_bias_mg=2.0, corr_time_h=1.0)
        vel_std = 0.05
    return FilterConfig(noise=noise, smoother=smoother,
                        init_pos_std=np.full(3, 0.1), init_vel_std=np.full(3, vel_std),
                        init_att_std=np.radians([0.1, 0.1, 0.3]),
                        gnss_sigma_ned=np.array([gnss_sigma, gnss_sigma, gnss_sigma * 5.0 / 3.0]),
                        use_gnss_velocity=False,
                        use_nhc=odo, estimate_odometer_scale=odo, estimate_mounting=odo,
                        odometer_sigma=0.1, nhc_sigma_lateral=0.5, nhc_sigma_vertical=0.2,
                        zupt=True)


def resolve_outages(outages, t_start: float, t_end: float) -> list[tuple[float, float]]:
    """GNSS outages as absolute ``(t0, t1)`` intervals.

    Parameters
    ----------
    outages : None, str, dict or sequence of (start, length)
        ``None`` or ``""``: none. A string as :func:`terranav.evaluate.parse_outages`
        (``"every=180,length=60,first=30"`` or ``"30:60,200:90"``); a dict with keys
        ``every``, ``length``, ``first`` (periodic schedule); or ``(start, length)`` pairs
        in seconds after ``t_start``.
    t_start, t_end : float
        Span of the data on its own time base.
    """
    try:
        if outages is None:
            return []
        if isinstance(outages, str):
            return parse_outages(outages, t_start, t_end)
        if isinstance(outages, dict):
            from .evaluate import outage_schedule
            unknown = set(outages) - {"every", "length", "first"}
            if unknown:
                raise ValueError(f"unknown outage key(s) {sorted(unknown)} (expected every, length, first)")
            return outage_schedule(t_start, t_end, **{k: float(v) for k, v in outages.items()})
        return outage_intervals(outages, t_start)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"outages: {exc}") from None


def gnss_only_solution(gnss: GnssData, t, time_base: str = "", source: str = "GNSS only") -> Trajectory:
    """GNSS-only baseline: fixes interpolated linearly to the epochs ``t`` inside their span
    (latitude, longitude, height; velocity and attitude NaN)."""
    t = np.asarray(t, dtype=float)
    m = (t >= gnss.t[0]) & (t <= gnss.t[-1])
    tt = t[m]
    lla = np.column_stack([np.interp(tt, gnss.t, gnss.lla[:, j]) for j in range(3)])
    nan3 = np.full((len(tt), 3), np.nan)
    std = {}
    if gnss.std_ned is not None:
        std["pos_ned"] = np.column_stack([np.interp(tt, gnss.t, gnss.std_ned[:, j]) for j in range(3)])
    return Trajectory(tt, lla, nan3, nan3.copy(), source=source, time_base=time_base, std=std)


def odometry_dead_reckoning(imu: ImuData, odometer: OdometerData, nav0, source: str = "odometry only") -> Trajectory:
    """2-D odometry dead reckoning with the IMU z-gyro heading (SEED-SPEC section 8).

    Heading ``psi_{k+1} = psi_k + w_v dt`` where ``w_v`` is the gyro rotated to the local
    vertical with the initial roll and pitch (down component of ``C_bn0 w_ib^b``, Earth
    rate neglected); speed = odometer interpolated to the IMU epochs; north/east advanced
    with the trapezoid rule, height held. Returns a trajectory at the IMU epochs inside
    the odometer's span, with velocity ``v [cos psi, sin psi, 0]`` and attitude
    ``(roll0, pitch0, psi)``.
    """
    from .earth import local_ne_to_lla

    nav0 = np.asarray(nav0, dtype=float)
    rpy0 = rotation.quat_to_euler(nav0[6:10][None, :])[0]
    C0 = rotation.euler_to_dcm(rpy0)
    m = (imu.t >= max(imu.t[0], odometer.t[0])) & (imu.t <= odometer.t[-1])
    t = imu.t[m]
    if len(t) < 2:
        raise InputError("the odometer does not overlap the IMU record", odometer.source, field="time")
    w_v = (imu.gyro[m] @ C0.T)[:, 2]
    dt = np.diff(t)
    psi = rpy0[2] + np.concatenate([[0.0], np.cumsum(0.5 * (w_v[1:] + w_v[:-1]) * dt)])
    v = np.interp(t, odometer.t, odometer.speed)
    vn, ve = v * np.cos(psi), v * np.sin(psi)
    n = np.concatenate([[0.0], np.cumsum(0.5 * (vn[1:] + vn[:-1]) * dt)])
    e = np.concatenate([[0.0], np.cumsum(0.5 * (ve[1:] + ve[:-1]) * dt)])
    lla0 = nav0[0:3]
    lla = local_ne_to_lla(np.column_stack([n, e, np.zeros_like(n)]), lla0)
    rpy = np.column_stack([np.full(len(t), rpy0[0]), np.full(len(t), rpy0[1]), rotation.wrap_angle(psi)])
    return Trajectory(t, lla, np.column_stack([vn, ve, np.zeros_like(vn)]), rpy, source=source,
                      time_base=imu.time_base)


class KittiRun:
    """The inputs of one KITTI experiment (read once, reusable across modes and seeds).

    Attributes: ``oxts`` (:class:`terranav.io.kitti.KittiOxts`), ``imu``, ``reference``,
    ``gnss_all`` (every simulated fix), ``gnss_mask`` (fixes used), ``gnss`` (used fixes),
    ``odometer``, ``outages`` (absolute intervals), ``nav0``, ``init_info``.
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)


def _initial_state(imu, ref, init, cfg, gnss, odometer):
    if init == "reference":
        i0 = int(np.searchsorted(ref.t, imu.t[0]))
        if i0 >= len(ref.t) or abs(ref.t[i0] - imu.t[0]) > 1e-6:
            raise InputError("the reference has no epoch at the first IMU sample", ref.source, field="time")
        nav0 = nav_from_reference(ref, float(imu.t[0]))
        return nav0, {"init": "reference", "init_time_s": float(imu.t[0]), "init_velocity_offset_s": 0.0}, None
    if init == "self":
        from . import align
        if gnss is None:
            raise ConfigError("init = 'self' needs GNSS (position and heading); use a mode with GNSS or "
                              "init = 'reference'")
        res = align.initialize(imu, gnss=gnss, odometer=odometer, config=cfg)
        return res.nav0, {"init": "self", "alignment": res.to_dict()}, res
    raise ConfigError(f"init: expected 'reference' or 'self', got {init!r}")


_OXTS_CACHE: dict = {}
_OXTS_CACHE_SIZE = 2


def _drive_key(drive_dir) -> tuple:
    """A cheap identity of a drive on disk: resolved path plus size and modification time
    of the folder's time-stamp and data entries (or of the zip)."""
    p = Path(drive_dir).resolve()
    if p.is_file():
        st = p.stat()
        return (str(p), st.st_size, st.st_mtime_ns)
    parts = [str(p)]
    for sub in (p, p / "oxts", p / "oxts" / "data", p / "oxts" / "timestamps.txt", p / "oxts.csv"):
        if sub.exists():
            st = sub.stat()
            parts.append((sub.name, st.st_size, st.st_mtime_ns))
    return tuple(parts)


def read_drive(drive_dir):
    """:func:`terranav.io.kitti.read_oxts`, memoized per process for the last two drives
    (Monte Carlo and sweep runs re-use the same drive; reading it is most of a run). The
    cache is keyed by path, size and modification times, so an edited drive is read again.
    The returned object is shared: treat it as read-only."""
    key = _drive_key(drive_dir)
    ox = _OXTS_CACHE.pop(key, None)
    if ox is None:
        ox = read_oxts(drive_dir)
    _OXTS_CACHE[key] = ox
    while len(_OXTS_CACHE) > _OXTS_CACHE_SIZE:
        _OXTS_CACHE.pop(next(iter(_OXTS_CACHE)))
    return ox


def prepare_kitti(drive_dir, *, gnss_rate: float = 1.0, gnss_sigma: float = 3.0,
                  odometer_scale_error: float = 0.005, odometer_rate: float = 10.0,
                  odometer_noise: float = 0.05, outages=None, seed: int = 0) -> KittiRun:
    """Read the drive and simulate the aiding (see the module docstring)."""
    if not (np.isfinite(gnss_rate) and gnss_rate > 0):
        raise ConfigError(f"gnss_rate: expected a positive rate in Hz, got {gnss_rate!r}")
    if not (np.isfinite(gnss_sigma) and gnss_sigma > 0):
        raise ConfigError(f"gnss_sigma: expected a positive 1-sigma in metres, got {gnss_sigma!r}")
    if not (np.isfinite(odometer_scale_error) and abs(odometer_scale_error) < 0.5):
        raise ConfigError(f"odometer_scale_error: expected a fraction such as 0.005, got {odometer_scale_error!r}")
    if not (np.isfinite(odometer_rate) and odometer_rate > 0):
        raise ConfigError(f"odometer_rate: expected a positive rate in Hz, got {odometer_rate!r}")
    seed = int(seed)
    if seed < 0:
        raise ConfigError(f"seed: expected a non-negative integer, got {seed}")
    ox = read_drive(drive_dir)
    imu, ref = ox.imu, ox.reference
    out = resolve_outages(outages, float(imu.t[0]), float(imu.t[-1]))
    g_all = simulate_gnss(ref, gnss_rate, gnss_sigma, gnss_sigma * 5.0 / 3.0, seed)
    keep = np.ones(len(g_all), bool)
    for a, b in out:
        keep &= (g_all.t < a) | (g_all.t > b)
    if not keep.any():
        raise ConfigError("outages: every GNSS fix falls inside an outage")
    g = GnssData(g_all.t[keep], g_all.lla[keep], g_all.std_ned[keep], source=g_all.source,
                 time_base=g_all.time_base, simulated=True)
    odo = simulate_odometer(ref, odometer_rate, odometer_scale_error, odometer_noise, seed + 1)
    return KittiRun(oxts=ox, imu=imu, reference=ref, gnss_all=g_all, gnss_mask=keep, gnss=g, odometer=odo,
                    outages=out, seed=seed, gnss_rate=float(gnss_rate), gnss_sigma=float(gnss_sigma),
                    odometer_scale_error=float(odometer_scale_error), odometer_rate=float(odometer_rate),
                    odometer_noise=float(odometer_noise))


def _mode_title(mode):
    return {"ins": "INS only (free inertial)", "odo": "odometry only (dead reckoning)", "gnss": "GNSS only",
            "ins-odo": "INS/odometry + NHC", "gnss-ins": "GNSS/INS", "gnss-ins-odo": "GNSS/INS/odometry + NHC"}[mode]


def run_kitti(drive_dir, out_dir=None, mode: str = "gnss-ins-odo", gnss_rate: float = 1.0, gnss_sigma: float = 3.0,
              odometer_scale_error: float = 0.005, outages=None, init: str = "reference", seed: int = 0,
              write_report: bool = True, *, odometer_rate: float = 10.0, odometer_noise: float = 0.05,
              smoother: bool = False, config: FilterConfig | None = None, prepared: KittiRun | None = None,
              time_offset=None) -> dict:
    """Run the KITTI experiment on one drive and return its metrics (the ``metrics.json`` content).

    Parameters
    ----------
    drive_dir : str or Path
        KITTI raw drive folder (with ``oxts/``), its ``oxts`` folder or a drive zip.
    out_dir : str or Path, optional
        Output folder: ``solution.csv``, ``metrics.json`` and (``write_report``) ``report.html``
        plus the figures as PNG. ``None``: nothing is written.
    mode : str
        One of :data:`MODES` (module docstring).
    gnss_rate : float
        Simulated GNSS rate [Hz].
    gnss_sigma : float
        Simulated GNSS noise, 1 sigma per horizontal axis [m]; vertical 5/3 of it.
    odometer_scale_error : float
        Scale error of the simulated odometer (0.005 = +0.5 %).
    outages : None, str, dict or sequence
        GNSS outages (:func:`resolve_outages`), e.g. ``"every=180,length=60,first=30"``.
    init : {"reference", "self"}
        Initial state from the reference at the first IMU epoch, or from the data.
    seed : int
        Seed of the simulated measurements (GNSS: ``seed``, odometer: ``seed + 1``).
    write_report : bool
        Write ``report.html`` and the PNG figures (when ``out_dir`` is given).
    odometer_rate, odometer_noise : float
        Simulated odometer rate [Hz] and white noise [m/s].
    smoother : bool
        Also run the RTS smoother (filter modes); its metrics go under ``"smoothed"``.
    config : FilterConfig, optional
        Override :func:`kitti_filter_config`.
    prepared : KittiRun, optional
        Inputs from :func:`prepare_kitti` (skips reading and simulating; its seed and
        simulation settings then apply).
    time_offset : None, float or "estimate"
        IMU latency removed before the run with :func:`terranav.timecal.apply_offset`
        (the recorded OXTS rates lag the attitude by about 55 ms); ``"estimate"``: estimated
        from the aiding first (:func:`terranav.timecal.estimate_time_offset`; filter modes
        with GNSS or odometer only). ``None``: none.

    Returns
    -------
    dict
        JSON-ready: the :func:`terranav.evaluate.metrics` keys of the solution
        (``horizontal_rmse_m``, ``vertical_rmse_m``, ``horizontal_max_m``, ``cep50_m``,
        ``cep95_m``, ``yaw_rmse_deg``, ``relative_translation_error_percent``, ``outages``...),
        ``gnss_horizontal_rmse_m`` (of the used GNSS input; ``None`` in modes without GNSS),
        ``imu_samples``, ``wall_time_s``, and the run settings (``mode``, ``seed``, ...).

    Raises
    ------
    InputError
        ``out_dir`` is a file, holds the drive or files terranav did not write, or another
        process is writing it. The outputs are published as a whole
        (:func:`terranav.io.publish.output_folder`): ``out_dir`` keeps its previous content
        until the new one is complete.
    """
    kw = dict(mode=mode, gnss_rate=gnss_rate, gnss_sigma=gnss_sigma, odometer_scale_error=odometer_scale_error,
              outages=outages, init=init, seed=seed, write_report=write_report, odometer_rate=odometer_rate,
              odometer_noise=odometer_noise, smoother=smoother, config=config, prepared=prepared,
              time_offset=time_offset)
    if out_dir is None:
        return _run_kitti(drive_dir, None, **kw)
    from .io.publish import output_folder

    with output_folder(out_dir, command=f"terranav kitti {drive_dir}", protect=[drive_dir]) as stage:
        return _run_kitti(drive_dir, stage.path, **kw)


def _run_kitti(drive_dir, out_dir, *, mode, gnss_rate, gnss_sigma, odometer_scale_error, outages, init, seed,
               write_report, odometer_rate, odometer_noise, smoother, config, prepared, time_offset) -> dict:
    """:func:`run_kitti`'s work, writing into ``out_dir`` (the staging folder, or None)."""
    if mode not in MODES:
        raise ConfigError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if init not in ("reference", "self"):
        raise ConfigError(f"init: expected 'reference' or 'self', got {init!r}")
    wall0 = time.perf_counter()
    run = prepared if prepared is not None else prepare_kitti(
        drive_dir, gnss_rate=gnss_rate, gnss_sigma=gnss_sigma, odometer_scale_error=odometer_scale_error,
        odometer_rate=odometer_rate, odometer_noise=odometer_noise, outages=outages, seed=seed)
    imu, ref = run.imu, run.reference
    cfg = config if config is not None else kitti_filter_config(mode, run.gnss_sigma, smoother=smoother)
    if config is not None and smoother and not cfg.smoother:
        cfg = replace(cfg, smoother=True)
    uses_gnss = mode in ("gnss", "gnss-ins", "gnss-ins-odo")
    uses_odo = mode in ("odo", "ins-odo", "gnss-ins-odo")
    gnss = run.gnss if uses_gnss else None
    odo = run.odometer if uses_odo else None
    nav0, init_info, al = _initial_state(imu, ref, init, cfg, gnss if gnss is not None else run.gnss, odo)
    if al is not None:                      # self-initialized: start at the alignment epoch
        imu = imu.slice_time(al.t0_s)
        cfg = al.apply(cfg)
        if odo is not None:
            k = odo.t > al.t0_s
            odo = OdometerData(odo.t[k], odo.speed[k], None if odo.std is None else odo.std[k], odo.source,
                               odo.time_base, odo.simulated)
        if gnss is not None:
            m = al.gnss_mask(gnss)
            gnss = GnssData(gnss.t[m], gnss.lla[m], gnss.std_ned[m], source=gnss.source, time_base=gnss.time_base,
                            simulated=True)
    offset_info = None
    settings_init_velocity_offset = 0.0
    if time_offset is not None and time_offset != 0.0:
        from . import timecal
        # the OXTS velocity shares the IMU's clock (module docstring): with init = "reference"
        # it is re-timed together with the IMU, also for every candidate offset of the profile
        imu_t0 = float(imu.t[0])
        ref_init = init == "reference"
        if time_offset == "estimate":
            if mode in ("ins", "odo", "gnss"):
                raise ConfigError(f"time_offset = 'estimate' needs a filter mode with aiding, not {mode!r}")
            nav0_of = (lambda tau: nav_from_reference(ref, imu_t0, tau)) if ref_init else nav0
            est = timecal.estimate_time_offset(imu, gnss, nav0_of, cfg, odometer=odo,
                                               fit_rise=KITTI_TIMECAL_FIT_RISE)
            offset_info = est.to_dict()
            off = float(est.offset_s)
        else:
            try:
                off = float(time_offset)
            except (TypeError, ValueError):
                raise ConfigError(f"time_offset: expected seconds or 'estimate', got {time_offset!r}") from None
            offset_info = {"offset_s": off, "method": "given"}
        imu = timecal.apply_offset(imu, off)
        if ref_init:
            nav0 = nav_from_reference(ref, imu_t0, off)
            settings_init_velocity_offset = off

    sol = None
    t_filter = time.perf_counter()
    if mode == "gnss":
        traj = gnss_only_solution(run.gnss, imu.t, imu.time_base, source="GNSS only (simulated fixes)")
        solutions = {_mode_title(mode): traj}
    elif mode == "odo":
        traj = odometry_dead_reckoning(imu, run.odometer, nav0, source="odometry only (simulated odometer)")
        solutions = {_mode_title(mode): traj}
    else:
        sol = Navigator(cfg).run(imu, nav0, gnss=gnss, odometer=odo)
        traj = sol.trajectory()
        solutions = {_mode_title(mode) + " forward": traj}
        if cfg.smoother and sol.smoothed_nav is not None:
            solutions[_mode_title(mode) + " smoothed"] = sol.trajectory(smoothed=True)
    filter_time = time.perf_counter() - t_filter
    primary = next(iter(solutions))
    out_dir = Path(out_dir) if out_dir is not None else None

    settings = {"dataset": str(drive_dir), "mode": mode, "seed": run.seed, "init": init,
                "gnss_rate_hz": run.gnss_rate, "gnss_sigma_h_m": run.gnss_sigma,
                "gnss_sigma_v_m": run.gnss_sigma * 5.0 / 3.0, "odometer_rate_hz": run.odometer_rate,
                "odometer_scale_error": run.odometer_scale_error, "odometer_noise_mps": run.odometer_noise,
                "outage_intervals_s": [[a, b] for a, b in run.outages], "gnss_fixes_used": int(run.gnss_mask.sum()),
                "gnss_fixes_simulated": int(len(run.gnss_mask)), "time_base": imu.time_base,
                "reference": REFERENCE_TEXT, "simulated": True, "terranav_version": __version__,
                "reader_issues": list(run.oxts.report.issues)}
    settings.update(init_info)
    if init == "reference":
        settings["init_velocity_offset_s"] = settings_init_velocity_offset
    settings["time_offset"] = offset_info
    logs = {primary: FilterLog.from_update_log(sol.updates, name=primary)} if sol is not None else {}
    if sol is not None:
        settings["updates"] = sol.updates.counts()
        settings["filter_states"] = sol.layout.n
        settings["innovations"] = innovation_summary(logs[primary])
    gnss_for_metrics = run.gnss if uses_gnss else None
    mets = {}
    report_res = None
    if out_dir is not None and write_report:
        from .report import RunInfo, write_report as _write_report

        info = RunInfo(
            title=f"KITTI {Path(str(drive_dir)).name}: {_mode_title(mode)}",
            reference=REFERENCE_TEXT,
            simulated=_simulated_text(run, uses_gnss, uses_odo),
            description=(f"{len(imu)} IMU samples (OXTS RT3003, {1.0 / imu.dt_median:.0f} Hz) on the time base: "
                         f"{imu.time_base}. Mode {mode}; initial state: {init}. "
                         + (f"{len(run.outages)} GNSS outage(s). " if run.outages else "No GNSS outage. ")
                         + ("Reader: " + "; ".join(run.oxts.report.issues) if run.oxts.report.issues else "")),
            details={"IMU samples": len(imu), "filter wall time [s]": round(filter_time, 3),
                     "seed": run.seed, "mode": mode,
                     **({"updates": sol.updates.counts()} if sol is not None else {})})
        report_res = _write_report(out_dir / "report.html", info, ref, solutions, gnss=gnss_for_metrics,
                                   logs=logs, outages=run.outages)
        mets = report_res.metrics
    else:
        for name, tr in solutions.items():
            e = compare(tr, ref, name=name)
            mets[name] = _metrics(e, outages=run.outages or None, gnss=gnss_for_metrics, reference=ref)
    wall = time.perf_counter() - wall0
    result = dict(mets[primary])
    result.setdefault("gnss_horizontal_rmse_m", None)
    result.setdefault("outages", [])
    result["imu_samples"] = int(len(imu))
    result["wall_time_s"] = float(wall)
    result["filter_wall_time_s"] = float(filter_time)
    result.update(settings)
    for name, m in mets.items():
        if name != primary:
            result["smoothed" if name.endswith("smoothed") else name] = m
    from .consistency import assess

    result["consistency"] = assess(result)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_csv(out_dir / "solution.csv", traj)
        result = _json_ready(result)
        write_metrics_json(out_dir / "metrics.json", result)
    return _json_ready(result)


def _json_ready(d):
    from .evaluate import to_jsonable
    return to_jsonable(d)


def _simulated_text(run, uses_gnss, uses_odo):
    parts = []
    if uses_gnss:
        parts.append(f"GNSS fixes simulated from the reference: {run.gnss_rate:g} Hz, white noise "
                     f"{run.gnss_sigma:g} m (1 sigma) per horizontal axis and {run.gnss_sigma * 5 / 3:.3g} m "
                     f"vertically, seed {run.seed}; {int(run.gnss_mask.sum())} of {len(run.gnss_mask)} fixes "
                     "used (the rest fall in outages).")
    if uses_odo:
        parts.append(f"Odometer simulated from the reference forward speed: {run.odometer_rate:g} Hz, scale error "
                     f"{run.odometer_scale_error:+.3%}, white noise {run.odometer_noise:g} m/s, seed {run.seed + 1}.")
    if not parts:
        parts.append("No aiding measurement is used (the IMU is the real OXTS IMU).")
    return " ".join(parts) + " KITTI has no raw GNSS and no wheel odometry."
