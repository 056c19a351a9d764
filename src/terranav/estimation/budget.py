"""Error budget by superposition: which error source limits the accuracy, on a simulated
drive with known truth.

The same filter (tuned for the whole IMU model) runs on data that carry one error source
at a time, and on data that carry all of them:

* each IMU source alone (:data:`IMU_SOURCES`: white noise, bias, scale factor and
  misalignment, quantization; gyros and accelerometers apart), with error-free GNSS;
* the GNSS noise alone, with an error-free IMU;
* the initial-state error alone: the filter starts from the truth perturbed by its own
  initial sigmas, on error-free data;
* everything together.

The filter's errors are close to linear in the sensor errors (closed-loop error-state
filter, small errors), so independent sources add in variance: the root sum of squares
of the per-source RMS errors should match the RMS error of the run with every source.
:class:`Budget` reports that ratio (``rss_over_total``); far from 1 means the errors
interact (large attitude errors, gating) and the budget is only indicative.

Each source's figure is the RMS over ``seeds`` realizations of the horizontal error,
over the whole run and, with GNSS outages, the largest error inside an outage. Every run
uses the same trajectory and the same seeds, so the differences are the sources'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ..core.exceptions import ConfigError
from ..core.filter_config import FilterConfig

__all__ = ["IMU_SOURCES", "Budget", "error_budget", "budget_inputs_of_config"]

#: IMU error sources: label -> the ImuErrorModel fields that make it up
IMU_SOURCES = {
    "gyro white noise (ARW)": ("gyro_arw",),
    "gyro bias (turn-on, in-run, rate random walk)": ("gyro_bias_sigma", "gyro_bias_instability", "gyro_rrw"),
    "gyro scale factor and misalignment": ("gyro_scale_sigma", "gyro_misalignment_sigma",
                                           "gyro_nonorthogonality_sigma"),
    "gyro quantization": ("gyro_quant", "gyro_lsb"),
    "accelerometer white noise (VRW)": ("accel_vrw",),
    "accelerometer bias (turn-on, in-run, rate random walk)": ("accel_bias_sigma", "accel_bias_instability",
                                                                "accel_rrw"),
    "accelerometer scale factor and misalignment": ("accel_scale_sigma", "accel_misalignment_sigma",
                                                    "accel_nonorthogonality_sigma"),
    "accelerometer quantization": ("accel_quant", "accel_lsb"),
}
_KEEP = ("name", "gyro_bias_corr_time", "accel_bias_corr_time", "notes")
GNSS_SOURCE = "GNSS noise"
INIT_SOURCE = "initial state error"
ALL = "all sources"


@dataclass
class Budget:
    """Outcome of :func:`error_budget`.

    Attributes
    ----------
    rows : list of dict, one per source (largest first, "all sources" last):
        ``source``, ``horizontal_rmse_m`` (RMS over seeds of each run's horizontal RMSE),
        ``variance_share`` (of the sum over sources), ``outage_max_m`` (RMS over seeds of
        the largest horizontal error inside an outage; None without outages).
    rss_over_total : root sum of squares of the sources' RMSE over the all-sources RMSE.
    predicted_horizontal_sigma_m : the filter's own horizontal 1-sigma (RMS over the run
        and the seeds) in the all-sources runs: near the all-sources RMSE when the filter's
        model of the sensors is right, smaller when the filter is over-confident.
    settings : the trajectory, IMU, GNSS and filter settings used.
    """

    rows: list
    rss_over_total: float
    settings: dict = field(default_factory=dict)
    predicted_horizontal_sigma_m: float = float("nan")

    def to_dict(self) -> dict:
        return {"rows": self.rows, "rss_over_total": self.rss_over_total,
                "predicted_horizontal_sigma_m": self.predicted_horizontal_sigma_m, "settings": self.settings}

    def table(self) -> str:
        """The budget as a Markdown table."""
        out = ["| source | horizontal RMSE [m] | share of variance | outage max [m] |", "|---|---|---|---|"]
        for r in self.rows:
            share = "" if r["source"] == ALL else f"{100 * r['variance_share']:.1f} %"
            om = "–" if r["outage_max_m"] is None else f"{r['outage_max_m']:.3f}"
            out.append(f"| {r['source']} | {r['horizontal_rmse_m']:.3f} | {share} | {om} |")
        out.append(f"\nroot sum of squares of the sources / all sources: {self.rss_over_total:.3f}")
        out.append(f"the filter's own horizontal 1-sigma (RMS, all sources): {self.predicted_horizontal_sigma_m:.3f} m")
        return "\n".join(out)


def _source_model(model, fields: Sequence[str]):
    from ..core.imu import ImuErrorModel

    kw = {f: getattr(model, f) for f in _KEEP if hasattr(model, f)}
    kw.update({f: getattr(model, f) for f in fields})
    return ImuErrorModel(**kw)


def _has(model, fields) -> bool:
    return any(float(np.max(np.abs(np.asarray(getattr(model, f), dtype=float)))) > 0.0 for f in fields)


def error_budget(model, *, duration_s: float = 600.0, imu_rate_hz: float = 100.0, gnss_rate_hz: float = 1.0,
                 gnss_sigma_ned=(1.5, 1.5, 3.0), outages: Sequence[tuple[float, float]] = (),
                 config: FilterConfig | None = None, seeds: Sequence[int] = range(5), trajectory=None,
                 gnss_velocity_sigma: float | None = None) -> Budget:
    """Error budget of a GNSS/INS filter on a simulated drive.

    Parameters
    ----------
    model : ImuErrorModel or preset name (:data:`terranav.core.imu.IMU_PRESETS`).
    duration_s, imu_rate_hz, gnss_rate_hz : the drive (:func:`terranav.sim.trajectory.demo_drive`)
        and the sensor rates.
    gnss_sigma_ned : GNSS position noise, 1 sigma N, E, D [m].
    gnss_velocity_sigma : with a value, the fixes also carry a velocity with this noise
        (1 sigma per axis [m/s]), and the default filter uses it.
    outages : GNSS outages as (start, length) [s] after the start of the drive.
    config : the filter; default: GNSS position updates, noise from the whole ``model``
        (:func:`terranav.core.imu.filter_noise`, 15 states), initial sigmas 0.1 m, 0.05 m/s,
        (0.1, 0.1, 0.5) deg.
    seeds : realizations per source.
    trajectory : a :class:`~terranav.sim.trajectory.SimTrajectory`, or a
        :class:`~terranav.sim.from_trajectory.SplineTrajectory` through a real drive (a
        reference or a solution), to use instead of the demo drive (``duration_s`` is then
        ignored).

    Returns
    -------
    Budget
    """
    from ..core import ins
    from ..analysis.evaluate import compare
    from ..core.imu import filter_noise, get_preset
    from ..engine.navigator import Navigator
    from ..sim.gnss import simulate_gnss
    from ..sim.imu import corrupt_imu, ideal_imu
    from ..sim.trajectory import demo_drive

    model = get_preset(model) if isinstance(model, str) else model
    seeds = list(seeds)
    if not seeds:
        raise ConfigError("error_budget: give at least one seed")
    if trajectory is None and not (math.isfinite(duration_s) and duration_s >= 60.0):
        raise ConfigError(f"duration_s: expected >= 60 s, got {duration_s!r}")
    traj = trajectory if trajectory is not None else demo_drive(duration_s)
    imu_true, truth = ideal_imu(traj, imu_rate_hz, kind="increment")
    t0 = float(imu_true.t[0])
    outs = [(t0 + float(a), t0 + float(a) + float(b)) for a, b in outages]
    for a, b in outs:
        if not (t0 < a < b <= float(imu_true.t[-1])):
            raise ConfigError(f"outage ({a - t0:g}, {b - a:g}) s lies outside the drive")
    sig = np.asarray(gnss_sigma_ned, dtype=float)
    vel = gnss_velocity_sigma is not None
    if vel and not (math.isfinite(gnss_velocity_sigma) and gnss_velocity_sigma > 0):
        raise ConfigError(f"gnss_velocity_sigma: expected a positive number of m/s, got {gnss_velocity_sigma!r}")
    if config is None:
        config = FilterConfig(noise=filter_noise(model, scale_factors=False), use_gnss_velocity=vel,
                              gnss_sigma_ned=sig, init_pos_std=np.full(3, 0.1), init_vel_std=np.full(3, 0.05),
                              init_att_std=np.radians([0.1, 0.1, 0.5]))
    cfg = replace(config, smoother=False)
    nav = Navigator(cfg)
    nav_true = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    ref = truth

    def gnss(noisy: bool, seed: int):
        vs = np.full(3, gnss_velocity_sigma if vel else 0.0)
        g = simulate_gnss(traj, gnss_rate_hz, sigma_ned=tuple(sig if noisy else np.zeros(3)), velocity=vel,
                          vel_sigma=tuple(vs if noisy else np.zeros(3)), seed=seed).data
        # the filter weighs every fix with the configured sigma, whatever the data's noise
        g.std_ned = np.tile(sig, (len(g), 1))
        if vel:
            g.vel_std = np.tile(vs, (len(g), 1))
        mask = np.ones(len(g), bool)
        for a, b in outs:
            mask &= (g.t < a) | (g.t > b)
        return g, mask

    def perturbed_start(seed: int):
        rng = np.random.default_rng(10_000 + seed)
        from ..core import earth, rotation

        lla = earth.ned_to_lla((rng.standard_normal(3) * cfg.init_pos_std)[None, :], truth.lla[0])[0]
        v = truth.v_n[0] + rng.standard_normal(3) * cfg.init_vel_std
        phi = rng.standard_normal(3) * cfg.init_att_std
        q = rotation.quat_mult(rotation.rotvec_to_quat(-phi), rotation.euler_to_quat(truth.rpy[0]))
        return ins.nav_from(lla, v, q_bn=rotation.quat_normalize(q))

    def score(sol):
        e = compare(sol.trajectory(), ref)
        rmse = float(np.sqrt(np.mean(e.e_h ** 2)))
        omax = None
        if outs:
            omax = max(float(np.max(e.e_h[(e.t >= a) & (e.t <= b)], initial=0.0)) for a, b in outs)
        return rmse, omax

    def predicted(sol):
        """RMS over the run of the filter's own horizontal 1-sigma, sqrt(P_NN + P_EE)."""
        return float(np.sqrt(np.mean(sol.std[:, 0] ** 2 + sol.std[:, 1] ** 2)))

    pred = []

    runs: dict[str, list] = {}
    sources = [(label, fields) for label, fields in IMU_SOURCES.items() if _has(model, fields)]
    for k, seed in enumerate(seeds):
        g_clean, m = gnss(False, 1000 + seed)
        for label, fields in sources:
            imu, _ = corrupt_imu(imu_true, _source_model(model, fields), seed=seed)
            runs.setdefault(label, []).append(score(nav.run(imu, nav_true, gnss=g_clean, gnss_mask=m)))
        g_noisy, m = gnss(True, 1000 + seed)
        runs.setdefault(GNSS_SOURCE, []).append(score(nav.run(imu_true, nav_true, gnss=g_noisy, gnss_mask=m)))
        start = perturbed_start(seed)
        runs.setdefault(INIT_SOURCE, []).append(score(nav.run(imu_true, start, gnss=g_clean, gnss_mask=m)))
        imu_all, _ = corrupt_imu(imu_true, model, seed=seed)
        sol_all = nav.run(imu_all, start, gnss=g_noisy, gnss_mask=m)
        runs.setdefault(ALL, []).append(score(sol_all))
        pred.append(predicted(sol_all))

    def rms(vals):
        return float(np.sqrt(np.mean(np.square(vals))))

    rows = []
    for label, res in runs.items():
        rows.append({"source": label, "horizontal_rmse_m": rms([r for r, _ in res]),
                     "outage_max_m": rms([o for _, o in res]) if outs else None})
    parts = [r for r in rows if r["source"] != ALL]
    total_var = sum(r["horizontal_rmse_m"] ** 2 for r in parts)
    for r in rows:
        r["variance_share"] = r["horizontal_rmse_m"] ** 2 / total_var if (r["source"] != ALL and total_var) else None
    parts.sort(key=lambda r: -r["horizontal_rmse_m"])
    all_row = next(r for r in rows if r["source"] == ALL)
    rss = math.sqrt(total_var)
    return Budget(parts + [all_row], rss / all_row["horizontal_rmse_m"] if all_row["horizontal_rmse_m"] else math.nan,
                  predicted_horizontal_sigma_m=float(np.sqrt(np.mean(np.square(pred)))),
                  settings={"imu": model.name, "duration_s": float(imu_true.t[-1] - t0), "imu_rate_hz": imu_rate_hz,
                            "gnss_rate_hz": gnss_rate_hz, "gnss_sigma_ned_m": sig.tolist(),
                            "outages_s": [[a - t0, b - a] for a, b in outs], "seeds": seeds,
                            "gnss_velocity_sigma_mps": gnss_velocity_sigma})


def budget_inputs_of_config(cfg, gnss_sigma_h: float = 1.5) -> dict:
    """The :func:`error_budget` arguments a run configuration implies: the IMU the filter
    believes it has, the filter itself, the GNSS noise and the outages.

    * IMU: an ``[imu]`` preset as is; explicit datasheet values as the filter models them
      (white noise densities; Gauss-Markov biases of the configured sigma and correlation
      time, started from their stationary distribution; scale factors with
      ``scale_factors = true``). Per-axis values become their RMS over the axes.
    * Filter: ``cfg.filter_config()`` as GNSS/INS: no odometer, NHC, odometer-scale or
      mounting states (the budget has no odometer sources).
    * GNSS: ``[gnss] sigma_h_m`` / ``sigma_v_m`` (default ``gnss_sigma_h`` and twice it);
      velocity with ``vel_sigma_mps`` when ``use_velocity``.
    * Outages: ``[outages]`` over the drive's length (resolved by the caller).
    """
    from ..core.imu import ImuErrorModel, get_preset

    if cfg.imu is None:
        raise ConfigError("a budget from a run configuration needs its [imu] section")
    if cfg.imu.preset is not None:
        model = get_preset(cfg.imu.preset)
    else:
        n = cfg.imu_noise()

        def rms(x):
            return float(np.sqrt(np.mean(np.square(np.asarray(x, dtype=float)))))

        sf = bool(cfg.imu.scale_factors)
        model = ImuErrorModel(name=f"{cfg.run.name} [imu]", gyro_arw=rms(n.gyro_arw), accel_vrw=rms(n.accel_vrw),
                              gyro_bias_instability=rms(n.gyro_bias_sigma), gyro_bias_corr_time=float(n.gyro_bias_tau),
                              accel_bias_instability=rms(n.accel_bias_sigma),
                              accel_bias_corr_time=float(n.accel_bias_tau),
                              gyro_scale_sigma=rms(n.gyro_scale_sigma) if sf else 0.0,
                              accel_scale_sigma=rms(n.accel_scale_sigma) if sf else 0.0)
    sh = cfg.gnss.sigma_h_m if cfg.gnss.sigma_h_m is not None else gnss_sigma_h
    sv = cfg.gnss.sigma_v_m if cfg.gnss.sigma_v_m is not None else 2.0 * sh
    vel = float(cfg.gnss.vel_sigma_mps) if cfg.gnss.use_velocity else None
    fc = replace(cfg.filter_config(), use_nhc=False, estimate_odometer_scale=False, estimate_mounting=False,
                 use_gnss_velocity=vel is not None, gnss_sigma_ned=np.array([sh, sh, sv], float))
    return {"model": model, "config": fc, "gnss_sigma_ned": (sh, sh, sv), "gnss_velocity_sigma": vel}
