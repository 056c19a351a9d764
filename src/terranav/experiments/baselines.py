"""The thesis' baselines side by side on one run (SEED-SPEC sections 6 and 10):
GNSS only (raw and exponentially smoothed), INS only, odometry only, INS/odometry,
INS/GNSS, and INS/GNSS/odometry both centralized (one filter, every measurement) and
decentralized (two local filters fused by inverse covariance, :mod:`terranav.engine.federated`).

:func:`run_baselines` runs every configuration the inputs allow with one filter
configuration (the INS/odometry variants add the odometer, the non-holonomic
constraints, the odometer scale-factor state and the mounting states to it) and
returns their trajectories; :func:`outage_table` scores them with
:func:`terranav.analysis.evaluate.outage_metrics` (METRICS.md definitions).

GNSS outages are applied to every GNSS-using configuration through ``gnss_mask``; the
GNSS-only baselines hold the last fix through a gap (what a GNSS-only user has).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..core.earth import lla_to_local_ne, local_ne_to_lla
from ..analysis.evaluate import compare, outage_metrics
from ..core.exceptions import InputError
from ..engine.federated import federate
from ..core.filter_config import FilterConfig
from ..core.ins import mechanize, nav_to_trajectory
from ..engine.navigator import Navigator
from ..estimation.odometry import odometry_navigator
from ..core.types import GnssData, ImuData, OdometerData, Trajectory

__all__ = ["BASELINES", "gnss_only", "exponential_smoothing", "odometry_config", "calibrate_latency",
           "BaselineRun", "run_baselines", "outage_table"]

#: names of the configurations, in the thesis' order
BASELINES = ("GNSS only", "GNSS only (smoothed)", "INS only", "odometry only", "INS/odometry", "INS/GNSS",
             "INS/GNSS/odometry (centralized)", "INS/GNSS/odometry (decentralized)")


def exponential_smoothing(gnss: GnssData, tau_s: float) -> np.ndarray:
    """Exponentially smoothed GNSS positions on the local tangent plane of the first fix:
    ``s_k = s_{k-1} + a_k (z_k - s_{k-1})`` with ``a_k = 1 - exp(-(t_k - t_{k-1}) / tau_s)``
    (the discrete form of a first-order low-pass of time constant ``tau_s``, so a gap
    in the fixes resets the smoother rather than dragging it). Returns (N, 3) lat, lon, h.

    At constant velocity ``v`` the smoothed track lags by about ``v tau_s``: the price of
    the lower noise.
    """
    if not tau_s > 0:
        raise InputError(f"smoothing time constant must be > 0, got {tau_s!r}", field="tau_s")
    p = lla_to_local_ne(gnss.lla, gnss.lla[0])
    a = 1.0 - np.exp(-np.diff(gnss.t) / tau_s)
    s = np.empty_like(p)
    s[0] = p[0]
    for k in range(1, len(p)):
        s[k] = s[k - 1] + a[k - 1] * (p[k] - s[k - 1])
    return local_ne_to_lla(s, gnss.lla[0])


def gnss_only(gnss: GnssData, t=None, *, tau_s: float | None = None, gnss_mask=None,
              source: str | None = None) -> Trajectory:
    """GNSS-only solution at the epochs ``t`` (default: the fix epochs) inside the fixes'
    span: the latest fix (optionally exponentially smoothed, :func:`exponential_smoothing`)
    held until the next one -- what a GNSS-only user has, also through an outage.
    Velocity and attitude are NaN (position metrics only)."""
    if gnss_mask is not None:
        m = np.asarray(gnss_mask, bool)
        gnss = GnssData(gnss.t[m], gnss.lla[m], None if gnss.std_ned is None else gnss.std_ned[m],
                        source=gnss.source, time_base=gnss.time_base, simulated=gnss.simulated)
    if len(gnss) < 2:
        raise InputError("GNSS-only baseline needs at least two fixes", gnss.source, field="t")
    lla_f = gnss.lla if tau_s is None else exponential_smoothing(gnss, tau_s)
    tt = gnss.t if t is None else np.asarray(t, float)
    tt = tt[(tt >= gnss.t[0]) & (tt <= gnss.t[-1])]
    idx = np.searchsorted(gnss.t, tt, side="right") - 1
    lla = lla_f[idx]
    nan3 = np.full((len(tt), 3), np.nan)
    label = source or ("GNSS only" if tau_s is None else f"GNSS only (smoothed, tau {tau_s:g} s)")
    return Trajectory(tt, lla, nan3, nan3.copy(), source=label, time_base=gnss.time_base)


def odometry_config(cfg: FilterConfig, *, estimate_scale: bool = True, estimate_mounting: bool = True
                    ) -> FilterConfig:
    """``cfg`` with the odometer, non-holonomic constraints, the odometer scale-factor
    and the mounting states switched on (the INS/odometry configurations)."""
    return replace(cfg, use_nhc=True, estimate_odometer_scale=estimate_scale, estimate_mounting=estimate_mounting)


def calibrate_latency(imu: ImuData, nav0, cfg: FilterConfig, gnss: GnssData | None,
                      odometer: OdometerData | None = None, gnss_mask=None, channels: str = "all", **kw):
    """IMU-to-aiding latency from the data (:func:`terranav.estimation.timecal.estimate_time_offset`,
    the run's own filter configuration and aiding, outage fixes excluded through
    ``gnss_mask``), and the IMU re-timed by it. Returns ``(imu_retimed, result)``."""
    from ..estimation.timecal import apply_offset, estimate_time_offset

    res = estimate_time_offset(imu, gnss, nav0, cfg, odometer=odometer, gnss_mask=gnss_mask, channels=channels, **kw)
    return apply_offset(imu, res.offset_s, channels), res


@dataclass
class BaselineRun:
    """Trajectories of every configuration run, and the filter solutions behind them."""

    trajectories: dict
    solutions: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)


def run_baselines(imu: ImuData, nav0, cfg: FilterConfig, *, gnss: GnssData | None = None,
                  odometer: OdometerData | None = None, gnss_mask=None, odometry_cfg: FilterConfig | None = None,
                  smoothing_tau_s: float = 1.0, which=BASELINES, C_vb=None) -> BaselineRun:
    """Run the baselines ``which`` (default all of :data:`BASELINES`) on one dataset.

    Parameters
    ----------
    imu, nav0 : IMU record and the initial navigation state at ``imu.t[0]``.
    cfg : configuration of the GNSS/INS filter (INS/GNSS, and the base of the others).
    gnss, odometer : aiding streams; configurations needing a missing stream are skipped.
    gnss_mask : fixes used (False inside outages) -- for every GNSS-using configuration.
    odometry_cfg : configuration of the filters with odometer (default
        :func:`odometry_config` of ``cfg``).
    smoothing_tau_s : time constant [s] of the smoothed GNSS-only baseline.
    C_vb : IMU-to-vehicle rotation of the odometry-only navigator (default identity).

    Returns
    -------
    BaselineRun: ``trajectories[name]`` (Trajectory) and ``solutions[name]`` (filter
    Solution, for the filter configurations).
    """
    ocfg = odometry_cfg or odometry_config(cfg)
    tr, sols = {}, {}
    has_g = gnss is not None and len(gnss) > 1
    has_o = odometer is not None and len(odometer) > 1

    def nav_run(name, c, g, o):
        s = Navigator(c).run(imu, nav0, gnss=g, odometer=o, gnss_mask=gnss_mask if g is not None else None)
        sols[name] = s
        t = s.trajectory()
        t.source = name
        tr[name] = t
        return s

    for name in which:
        if name not in BASELINES:
            raise InputError(f"unknown baseline {name!r}; expected one of {BASELINES}", field="which")
    if "GNSS only" in which and has_g:
        tr["GNSS only"] = gnss_only(gnss, imu.t, gnss_mask=gnss_mask, source="GNSS only")
    if "GNSS only (smoothed)" in which and has_g:
        tr["GNSS only (smoothed)"] = gnss_only(gnss, imu.t, tau_s=smoothing_tau_s, gnss_mask=gnss_mask,
                                               source="GNSS only (smoothed)")
    if "INS only" in which:
        tr["INS only"] = nav_to_trajectory(imu.t, mechanize(imu, nav0, cfg.ins), source="INS only",
                                           time_base=imu.time_base)
    if "odometry only" in which and has_o:
        tr["odometry only"] = odometry_navigator(imu, odometer, nav0, C_vb=C_vb, source="odometry only")
    if has_o and ("INS/odometry" in which or "INS/GNSS/odometry (decentralized)" in which):
        nav_run("INS/odometry", ocfg, None, odometer)
    if has_g and ("INS/GNSS" in which or "INS/GNSS/odometry (decentralized)" in which):
        nav_run("INS/GNSS", cfg, gnss, None)
    if has_g and has_o and "INS/GNSS/odometry (centralized)" in which:
        nav_run("INS/GNSS/odometry (centralized)", ocfg, gnss, odometer)
    if has_g and has_o and "INS/GNSS/odometry (decentralized)" in which:
        fed = federate(tr["INS/GNSS"], tr["INS/odometry"], names=("INS/GNSS", "INS/odometry"))
        tr["INS/GNSS/odometry (decentralized)"] = fed.trajectory
        sols["INS/GNSS/odometry (decentralized)"] = fed
    out = {k: tr[k] for k in BASELINES if k in tr and k in which}
    return BaselineRun(out, sols, {"gnss_fixes_used": None if gnss_mask is None or not has_g
                                   else int(np.sum(gnss_mask))})


def outage_table(run: BaselineRun | dict, reference: Trajectory, outages, lever_arm_b=None,
                 offset_window=None) -> list[dict]:
    """One row per configuration: per-outage metrics (distance, error at the end, maximum,
    percentage) and, with ``offset_window``, the same after removing the constant N/E
    offset estimated over that window (:func:`terranav.analysis.evaluate.remove_constant_offset`)."""
    from ..analysis.evaluate import remove_constant_offset

    trs = run.trajectories if isinstance(run, BaselineRun) else run
    rows = []
    for name, traj in trs.items():
        e = compare(traj, reference, lever_arm_b)
        om = outage_metrics(e, outages)
        row = {"name": name, "outages": om["outages"],
               "max_rms_m": om["outage_horizontal_error_max_rms_m"]}
        if offset_window is not None:
            eo = remove_constant_offset(e, window=offset_window)
            row["offset_removed"] = outage_metrics(eo, outages)["outages"]
            row["offset_ne_m"] = None if eo.offset_ne is None else np.asarray(eo.offset_ne).tolist()
        rows.append(row)
    return rows
