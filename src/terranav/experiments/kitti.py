"""The thesis' KITTI experiment in one call: :func:`run_kitti` (``terranav kitti``).

One orchestration path: :func:`kitti_run_config` builds a :class:`terranav.config.RunConfig`
from the shipped template (``examples/kitti_0042_highway.toml``, in the package as
``data/kitti_template.toml``) with the drive and the arguments in place of its fields, and
:func:`terranav.pipeline.run_config` runs it, as ``terranav run`` does. Every KITTI setting
(IMU noise, initial uncertainties, odometer model, time-offset fit) is in that TOML and
nowhere else; reference/self initialization, the time-offset estimate and the re-timing of
the OXTS velocity (``velocity_clock = "imu"``) are pipeline features of the configuration.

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

The result is scored against the full-rate OXTS solution with :mod:`terranav.analysis.evaluate`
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
(:func:`terranav.core.ins.nav_from_reference`), also for every candidate of the time-offset
profile. The GNSS innovations prefer this: over seeds 0-9, -2 log L 13228 against 13323
with the velocity at ``t0`` (IMU re-timed by 45 ms, initial velocity sigma 0.05 m/s).
``init="self"``: from the data themselves with :mod:`terranav.estimation.align` (in-motion
alignment; needs that module).

Determinism: for a given ``seed`` (and arguments) the result is the same on every run
(the simulators use ``numpy.random.default_rng``; the filter is deterministic).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..core import rotation
from ..config import MODES as _MODES
from ..analysis.evaluate import parse_outages, outage_intervals
from ..core.exceptions import ConfigError, InputError
from ..core.filter_config import FilterConfig
from ..io.kitti import read_oxts, simulate_gnss, simulate_odometer
from ..core.types import GnssData, ImuData, OdometerData, Trajectory

__all__ = ["MODES", "run_kitti", "kitti_filter_config", "kitti_run_config", "kitti_template_path",
           "resolve_outages", "gnss_only_solution", "odometry_dead_reckoning", "KittiRun", "prepare_kitti"]

#: the modes (one definition: :data:`terranav.config.MODES`)
MODES = _MODES

#: the KITTI experiment's run configuration: ``examples/kitti_0042_highway.toml``, shipped
#: in the package as ``terranav/data/kitti_template.toml`` (a link to the example); every
#: filter and simulation setting of ``terranav kitti`` and :func:`run_kitti` comes from it
TEMPLATE_NAME = "kitti_template.toml"

#: what the report says about the reference
REFERENCE_TEXT = ("OXTS RT3003 real-time RTK-aided GNSS/INS solution of the same unit whose IMU is used "
                  "(KITTI's ground truth; RTK about 0.01-0.1 m, roll/pitch 0.03 deg, yaw 0.1 deg per the "
                  "datasheet; not independent of the IMU; its pos_accuracy field is in the reference's std).")


def kitti_template_path() -> Path:
    """The KITTI run-configuration template: the package's ``data/kitti_template.toml``
    (installed) or, in a source tree whose link was not kept, ``examples/kitti_0042_highway.toml``."""
    p = Path(__file__).resolve().parents[1] / "data" / TEMPLATE_NAME
    if p.is_file():
        return p
    q = Path(__file__).resolve().parents[3] / "examples" / "kitti_0042_highway.toml"
    if q.is_file():
        return q
    raise ConfigError(f"the KITTI run-configuration template is missing ({p})")


_TEMPLATE_CACHE: dict = {}


def _template() -> dict:
    """The template's TOML tables (a fresh deep copy; parsed once per process and file version)."""
    import copy

    from ..config import toml_loads

    p = kitti_template_path()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    data = _TEMPLATE_CACHE.get(key)
    if data is None:
        data = toml_loads(p.read_text(encoding="utf-8"), str(p))
        _TEMPLATE_CACHE.clear()
        _TEMPLATE_CACHE[key] = data
    return copy.deepcopy(data)


def __getattr__(name):
    # former module constants, now read from the template (one place for the settings)
    if name == "KITTI_TIMECAL_FIT_RISE":
        return _template()["run"].get("time_offset_fit_rise")
    if name == "KITTI_GNSS_INS_ACCEL_TAU_S":
        return kitti_filter_config("gnss-ins").noise.accel_bias_tau
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _outages_table(outages) -> dict:
    """``outages`` as :func:`resolve_outages` takes them, as the ``[outages]`` table."""
    import inspect

    from ..analysis.evaluate import outage_schedule, split_outage_spec

    if outages is None:
        return {}
    if isinstance(outages, str):
        try:
            parsed = split_outage_spec(outages)
        except ValueError as exc:
            raise ConfigError(f"outages: {exc}") from None
        if parsed is None:
            return {}
        if isinstance(parsed, list):
            return {"intervals": [list(p) for p in parsed]}
        outages = parsed
    if isinstance(outages, dict):
        unknown = set(outages) - {"every", "length", "first"}
        if unknown:
            raise ConfigError(f"outages: unknown outage key(s) {sorted(unknown)} (expected every, length, first)")
        if not outages:
            return {}
        d = {f"{k}_s": float(v) for k, v in outages.items()}
        d.setdefault("length_s", float(inspect.signature(outage_schedule).parameters["length"].default))
        return d
    try:
        pairs = [[float(a), float(b)] for a, b in outages]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"outages: expected (start, length) pairs, got {outages!r} ({exc})") from None
    return {"intervals": pairs} if pairs else {}


def kitti_run_config(drive_dir, *, mode: str = "gnss-ins-odo", gnss_rate: float = 1.0, gnss_sigma: float = 3.0,
                     odometer_scale_error: float = 0.005, odometer_rate: float = 10.0,
                     odometer_noise: float = 0.05, outages=None, init: str = "reference", seed: int = 0,
                     smoother: bool = False, time_offset=None, write_report: bool = True):
    """The :class:`terranav.config.RunConfig` of the KITTI experiment on ``drive_dir``: the
    template (:func:`kitti_template_path`, the shipped example) with the drive as IMU and
    reference and these arguments in place of its fields (``terranav kitti``'s options):

    ``mode`` -> ``run.mode``; ``init`` -> ``run.init``; ``seed`` -> ``run.seed``;
    ``smoother`` -> ``run.smoother``; ``time_offset`` (None: 0, a number of seconds, or
    ``"estimate"``) -> ``run.time_offset``; ``gnss_rate`` -> ``inputs.gnss.rate_hz``;
    ``gnss_sigma`` -> ``inputs.gnss.sigma_h_m`` and ``gnss.sigma_h_m`` (vertical: 5/3 of it,
    simulated and in the filter); ``odometer_scale_error``, ``odometer_rate``,
    ``odometer_noise`` -> ``inputs.odometer``; ``outages`` (:func:`resolve_outages`'s forms)
    -> ``[outages]`` (None: no outage); ``write_report`` -> ``output.report``. Every other
    setting (IMU noise, initial uncertainties, odometer model, time-offset fit, output
    formats) is the template's. Raises ConfigError (one line) on an invalid value."""
    from ..config import parse_config

    if mode not in MODES:
        raise ConfigError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if init not in ("reference", "self"):
        raise ConfigError(f"init: expected 'reference' or 'self', got {init!r}")
    if time_offset is None:
        time_offset = 0.0
    elif time_offset != "estimate":
        try:
            time_offset = float(time_offset)
        except (TypeError, ValueError):
            raise ConfigError(f"time_offset: expected seconds or 'estimate', got {time_offset!r}") from None
    d = _template()
    drive = str(Path(drive_dir).expanduser().resolve())
    run = d.setdefault("run", {})
    run.update(name=f"kitti_{Path(drive).name}", title=f"KITTI {Path(drive).name}: {mode_title(mode)}", mode=mode,
               init=init, seed=int(seed), smoother=bool(smoother), time_offset=time_offset)
    inp = d.setdefault("inputs", {})
    inp.setdefault("imu", {}).update(format="kitti", path=drive)
    inp.setdefault("reference", {}).update(format="kitti", path=drive)
    sig_v = float(gnss_sigma) * 5.0 / 3.0
    inp.setdefault("gnss", {}).update(format="simulate", rate_hz=gnss_rate, sigma_h_m=gnss_sigma, sigma_v_m=sig_v)
    inp.setdefault("odometer", {}).update(format="simulate", rate_hz=odometer_rate, scale_error=odometer_scale_error,
                                          noise_mps=odometer_noise)
    d.setdefault("gnss", {}).update(sigma_h_m=gnss_sigma, sigma_v_m=sig_v)
    if "gnss" not in mode:
        # the template's 0.5 Hz odometer blocks and NHC vertical sigma were chosen on the GNSS
        # innovations' likelihood (issue #15); dead reckoning without GNSS keeps every 10 Hz
        # odometer update (as examples/kitti_0042_no_gnss.toml; measured on 0042, ins-odo:
        # 14.03 m RMSE with the blocks, 6.15 m without, 2026-12-21)
        for key in ("max_rate_hz", "nhc_sigma_vertical_mps"):
            d.setdefault("odometer", {}).pop(key, None)
    d["outages"] = _outages_table(outages)
    d.setdefault("output", {})["report"] = bool(write_report)
    return parse_config(d, base_dir=Path(drive).parent, source=f"terranav kitti {drive_dir}")


def kitti_filter_config(mode: str, gnss_sigma: float = 3.0, *, smoother: bool = False) -> FilterConfig:
    """The filter configuration of the KITTI experiment for ``mode`` (SI): the template's
    (:func:`kitti_run_config`; the settings and how they were chosen are documented there,
    in ``examples/kitti_0042_highway.toml``), with GNSS ``gnss_sigma`` per horizontal axis
    and ``5/3`` of it vertically."""
    return kitti_run_config(".", mode=mode, gnss_sigma=gnss_sigma, smoother=smoother).filter_config()


def resolve_outages(outages, t_start: float, t_end: float) -> list[tuple[float, float]]:
    """GNSS outages as absolute ``(t0, t1)`` intervals.

    Parameters
    ----------
    outages : None, str, dict or sequence of (start, length)
        ``None`` or ``""``: none. A string as :func:`terranav.analysis.evaluate.parse_outages`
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
            from ..analysis.evaluate import outage_schedule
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
    from ..core.earth import local_ne_to_lla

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


def mode_title(mode: str) -> str:
    """A mode's name in reports."""
    return {"ins": "INS only (free inertial)", "odo": "odometry only (dead reckoning)", "gnss": "GNSS only",
            "ins-odo": "INS/odometry + NHC", "gnss-ins": "GNSS/INS", "gnss-ins-odo": "GNSS/INS/odometry + NHC"}[mode]


_mode_title = mode_title


def run_kitti(drive_dir, out_dir=None, mode: str = "gnss-ins-odo", gnss_rate: float = 1.0, gnss_sigma: float = 3.0,
              odometer_scale_error: float = 0.005, outages=None, init: str = "reference", seed: int = 0,
              write_report: bool = True, *, odometer_rate: float = 10.0, odometer_noise: float = 0.05,
              smoother: bool = False, config: FilterConfig | None = None, prepared: KittiRun | None = None,
              time_offset=None) -> dict:
    """Run the KITTI experiment on one drive and return its metrics (the ``metrics.json`` content).

    The run goes through the one pipeline of ``terranav run``: :func:`kitti_run_config`
    builds the run configuration from the shipped template and these arguments, and
    :func:`terranav.pipeline.run_config` runs it. So ``terranav kitti DRIVE [options]`` and
    ``terranav run`` on the equivalent TOML give the same solution.

    Parameters
    ----------
    drive_dir : str or Path
        KITTI raw drive folder (with ``oxts/``), its ``oxts`` folder or a drive zip.
    out_dir : str or Path, optional
        Output folder: ``solution.csv`` (and the template's other formats), ``metrics.json``
        and (``write_report``) ``report.html`` plus the figures as PNG. ``None``: nothing
        is written.
    mode : str
        One of :data:`MODES` (module docstring).
    gnss_rate, gnss_sigma : float
        Simulated GNSS rate [Hz] and noise, 1 sigma per horizontal axis [m]; vertical 5/3 of it.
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
        Replaces the template's filter configuration (``smoother`` still switches the
        smoother on).
    prepared : KittiRun, optional
        Inputs from :func:`prepare_kitti`: its seed and simulation settings apply (the
        simulation is deterministic, and the drive read is cached per process, so the run
        draws the very same measurements).
    time_offset : None, float or "estimate"
        IMU latency removed before the run (:func:`terranav.estimation.timecal.apply_offset`);
        ``"estimate"``: estimated from the aiding first (filter modes with GNSS or
        odometer only). ``None``: none.

    Returns
    -------
    dict
        JSON-ready metrics (:func:`terranav.pipeline.run_config`'s ``metrics``): the
        METRICS.md figures of the forward solution (``horizontal_rmse_m``, ...,
        ``outages``), ``smoothed``, ``gnss_horizontal_rmse_m``, ``imu_samples``,
        ``wall_time_s``, ``time_offset``, ``consistency``, and the run settings (``mode``,
        ``seed``, ``init``, ``gnss_rate_hz``, ``gnss_sigma_h_m``, ...).

    Raises
    ------
    InputError
        ``out_dir`` is a file, holds the drive or files terranav did not write, or another
        process is writing it (:func:`terranav.io.publish.output_folder`).
    """
    from ..pipeline import run_config

    if prepared is not None:
        gnss_rate, gnss_sigma, seed = prepared.gnss_rate, prepared.gnss_sigma, prepared.seed
        odometer_scale_error, odometer_rate = prepared.odometer_scale_error, prepared.odometer_rate
        odometer_noise = prepared.odometer_noise
        outages = [(a - float(prepared.imu.t[0]), b - a) for a, b in prepared.outages]
    cfg = kitti_run_config(drive_dir, mode=mode, gnss_rate=gnss_rate, gnss_sigma=gnss_sigma,
                           odometer_scale_error=odometer_scale_error, odometer_rate=odometer_rate,
                           odometer_noise=odometer_noise, outages=outages, init=init, seed=seed, smoother=smoother,
                           time_offset=time_offset, write_report=write_report)
    fcfg = None
    if config is not None:
        fcfg = replace(config, smoother=True) if smoother and not config.smoother else config
    res = run_config(cfg, out_dir, filter_config=fcfg)
    m = dict(res.metrics)
    m["dataset"] = str(drive_dir)
    return m
