"""Filter tuning from the data alone: maximum likelihood of the innovations.

A Kalman filter whose model is right turns the measurements into independent Gaussian
innovations ``nu_k`` with covariances ``S_k``. The log-likelihood of all measurements
given the model's parameters is then (prediction-error decomposition [1]_)::

    -2 log L(theta) = sum_k (nu_k^T S_k^-1 nu_k + ln det S_k) + const

(:func:`terranav.analysis.evaluate.innovation_neg2ll`). :func:`fit_noise` minimizes it over chosen
parameters of a :class:`~terranav.core.filter_config.FilterConfig`, each as a positive factor
on its current value (``log`` of the factor is the optimization variable, so the fit is
unit-free and vectors keep their axis ratios). No reference trajectory is used: this is
how a user tunes the filter on their own logs.

Which innovations to score
--------------------------
The decomposition holds when every measurement error is white. Non-holonomic constraints
and odometer speeds at 10 Hz are not: a car's lateral slip and a CAN speed's errors are
correlated over seconds. Scored over all innovations, the fit then makes those
pseudo-measurements ever tighter, because each one, taken as independent, looks well
predicted. On the comma2k19 segment this drove the NHC sigma from 0.3 to 0.015 m/s, and
the forward error against the (unused) reference grew from 1.92 to 2.52 m.
``score = "gnss"`` (the default) scores only the GNSS innovations: how well the filter,
with all its aiding, predicts the next fix. That is a predictive criterion, not the full
likelihood, and it penalizes a constraint that is too tight. On the same segment it gave
1.71 m forward (2.06 m at the worst point of the 30 s outage, against 2.22 m), with the
fixes inside the outage left out of the fit (``tests/test_tuning.py``). ``score = "all"``
is right for GNSS-only aiding with white errors, e.g. simulations.

What the data can identify
--------------------------
Only what changes the innovations. With GNSS fixes at 1 Hz, the bias instabilities and
correlation times of a MEMS IMU are well determined, the white noise densities (ARW,
VRW) usually are not: their effect over one second is small beside the fixes' noise.
:class:`TuningResult` says so per parameter: ``factor_std`` is the marginal 1-sigma of
``ln(factor)`` from the Hessian of ``-2 log L`` (``2 H^-1``, the inverse Fisher
information); ``identified`` is False where it exceeds ``ln 2`` (the data cannot tell the
value within a factor of two) or the optimum sits at a bound. By default
(:func:`fit_noise` ``refit``) such parameters are put back to their starting values and
the others fitted again: a value the data cannot determine is not changed. On the KITTI
example (62 fixes after its 60 s outage) none of five keys is identified, and the
joint fit that changes them all anyway makes the run worse (forward 2.70 -> 4.19 m).

Measured on eight simulated 3-minute drives whose IMU errors follow the filter's model
exactly (``tests/test_tuning.py``), starting 3x / 0.4x / 4x off: accelerometer bias sigma
-8 %, gyro bias sigma +12 %, accelerometer correlation time -22 % (0.8 of its marginal
sigma; sigma and correlation time trade against each other through the driving PSD
``2 sigma^2 / tau``). ARW and VRW are flagged unidentified.

References
----------
.. [1] F. C. Schweppe, "Evaluation of likelihood functions for Gaussian signals",
       IEEE Trans. Information Theory 11(1), 61-70, 1965.
.. [2] R. K. Mehra, "Approaches to adaptive filtering", IEEE Trans. Automatic Control
       17(5), 693-698, 1972 (maximum-likelihood identification of Q and R).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ..core.exceptions import InputError
from ..core.filter_config import FilterConfig
from ..core.types import GnssData, ImuData, OdometerData

__all__ = ["TUNABLE", "CONFIG_PARAMS", "TuningData", "TuningResult", "fit_noise", "neg2ll", "tune_run_config"]

#: tunable parameters: ``noise.<field>`` of :class:`~terranav.core.filter_config.ImuNoise` or a
#: :class:`~terranav.core.filter_config.FilterConfig` field; each is scaled by a positive factor
TUNABLE = ("noise.gyro_arw", "noise.accel_vrw", "noise.gyro_bias_sigma", "noise.accel_bias_sigma",
           "noise.gyro_bias_tau", "noise.accel_bias_tau", "noise.gyro_scale_tau", "noise.accel_scale_tau",
           "noise.gyro_scale_sigma", "noise.accel_scale_sigma",
           "init_pos_std", "init_vel_std", "init_att_std", "gnss_sigma_ned", "gnss_vel_sigma",
           "odometer_sigma", "nhc_sigma_lateral", "nhc_sigma_vertical")

#: a parameter whose 1-sigma of ln(factor) exceeds this is reported as not identified
IDENTIFIED_MAX_LOG_STD = math.log(2.0)


@dataclass
class TuningData:
    """One log to tune on: the IMU record, the initial state at ``imu.t[0]`` and the aiding.

    ``gnss_mask`` selects the fixes to use (as :meth:`terranav.engine.navigator.Navigator.run`).
    """

    imu: ImuData
    nav0: np.ndarray
    gnss: GnssData | None = None
    odometer: OdometerData | None = None
    gnss_mask: np.ndarray | None = None


@dataclass
class TuningResult:
    """Outcome of :func:`fit_noise`.

    Attributes
    ----------
    config : the tuned FilterConfig (the input with every factor applied).
    params : the tuned parameter labels, in order (names; shared factors joined by "+").
    factor : {name: factor on the starting value}.
    value : {name: tuned value (SI; a list for vector parameters; the first field of a
        shared factor)}.
    factor_std : {name: marginal 1-sigma of ln(factor)} from the Hessian of -2 log L
        (``2 H^-1``; inf on a flat direction).
    identified : {name: bool} (module docstring).
    at_bound : {name: bool} the optimum lies on the search bound.
    neg2ll, neg2ll_start : -2 log L at the optimum and at the start (summed over the logs).
    updates : innovations in the likelihood.
    evaluations : filter runs (per log).
    """

    config: FilterConfig
    params: list
    factor: dict
    value: dict
    factor_std: dict
    identified: dict
    at_bound: dict
    neg2ll: float
    neg2ll_start: float
    updates: int
    evaluations: int
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {"params": list(self.params), "factor": dict(self.factor), "value": dict(self.value),
                "factor_std": {k: (None if not math.isfinite(v) else v) for k, v in self.factor_std.items()},
                "identified": dict(self.identified), "at_bound": dict(self.at_bound),
                "neg2ll": self.neg2ll, "neg2ll_start": self.neg2ll_start, "updates": self.updates,
                "evaluations": self.evaluations, **{k: v for k, v in self.info.items() if k != "configs"}}

    def summary(self) -> str:
        lines = [f"-2 log L {self.neg2ll_start:.2f} -> {self.neg2ll:.2f} ({self.updates} innovations, "
                 f"{self.evaluations} runs per log)"]
        for p in self.params:
            sd = self.factor_std[p]
            spread = f"x/ {math.exp(sd):.2f}" if math.isfinite(sd) and sd < math.log(100.0) else "flat"
            kept = p in self.info.get("kept_at_start", ())
            flag = "" if self.identified[p] else ("  NOT identified" + (" (at bound)" if self.at_bound[p] else "")
                                                  + ("; kept at its starting value" if kept else ""))
            lines.append(f"  {p}: factor {self.factor[p]:.3g} ({spread}){flag}")
        return "\n".join(lines)


def _fields(param) -> tuple:
    """A parameter is one field name or a tuple of names sharing one factor."""
    return tuple(param) if isinstance(param, (tuple, list)) else (param,)


def _label(param) -> str:
    return "+".join(_fields(param))


def _get(cfg: FilterConfig, name: str):
    if name.startswith("noise."):
        return getattr(cfg.noise, name[6:])
    return getattr(cfg, name)


def _scaled(cfg: FilterConfig, base: FilterConfig, params: Sequence, log_f: np.ndarray) -> FilterConfig:
    noise_kw, cfg_kw = {}, {}
    for param, lf in zip(params, log_f):
        for name in _fields(param):
            v = np.asarray(_get(base, name), dtype=float) * math.exp(float(lf))
            v = float(v) if v.ndim == 0 else v
            if name.startswith("noise."):
                noise_kw[name[6:]] = v
            else:
                cfg_kw[name] = v
    if noise_kw:
        cfg_kw["noise"] = replace(cfg.noise, **noise_kw)
    return replace(cfg, **cfg_kw)


#: ``score`` of :func:`fit_noise` -> the measurement types whose innovations are scored
#: (None: all)
SCORES = {"all": None, "gnss": ("gnss_pos", "gnss_vel")}


def _kinds(score: str):
    from ..sensors import EVENT_NAMES

    if score not in SCORES:
        raise InputError(f"score must be one of {', '.join(SCORES)}, got {score!r}", field="score")
    names = SCORES[score]
    return None if names is None else [EVENT_NAMES.index(n) for n in names]


def neg2ll(cfg: FilterConfig, data: Sequence[TuningData] | TuningData, score: str = "gnss") -> tuple[float, int]:
    """-2 log L of the innovations of ``cfg`` summed over ``data`` (forward filter only);
    ``score = "gnss"``: of the GNSS updates only (module docstring).

    Returns (value, number of innovations).
    """
    from ..engine.navigator import Navigator
    from .timecal import innovation_neg2ll

    kinds = _kinds(score)
    runs = [data] if isinstance(data, TuningData) else list(data)
    nav = Navigator(replace(cfg, smoother=False))
    tot, n = 0.0, 0
    for d in runs:
        sol = nav.run(d.imu, d.nav0, gnss=d.gnss, odometer=d.odometer, gnss_mask=d.gnss_mask)
        v, k = innovation_neg2ll(sol.updates, kinds)
        tot += v
        n += k
    return tot, n


def fit_noise(data: Sequence[TuningData] | TuningData, config: FilterConfig | Sequence[FilterConfig],
              params: Sequence[str], *, refit: bool = True, **kw) -> TuningResult:
    """Maximum-likelihood factors for ``params`` of ``config`` from the innovations.

    With ``refit`` (the default), parameters the data cannot identify (module docstring)
    are put back to their starting values and the others fitted again without them, until
    every remaining one is identified: a value the data cannot determine is not changed.
    The dropped parameters are reported with factor 1, ``identified`` False, the
    ``factor_std`` of the fit in which they were dropped, and listed in
    ``info["kept_at_start"]``. ``refit=False`` returns the single joint fit.

    The other keyword arguments and the result are those of the single fit (below).
    """
    norm = [tuple(p) if isinstance(p, (tuple, list)) else p for p in params]
    res = _fit_once(data, config, norm, **kw)
    if not refit:
        return res
    first = res
    dropped: dict = {}
    evaluations = res.evaluations
    while not all(res.identified.values()):
        for lab in res.params:
            if not res.identified[lab]:
                dropped[lab] = (res.factor_std[lab], res.at_bound[lab])
        keep = [p for p in norm if _label(p) not in dropped]
        if not keep:
            break
        res = _fit_once(data, config, keep, **kw)
        evaluations += res.evaluations
    if not dropped:
        return res
    labels = [_label(p) for p in norm]
    fitted = res if any(lab not in dropped for lab in labels) else None
    base_cfgs = [config] if isinstance(config, FilterConfig) else list(config)
    factor, value, std, ident, bound = {}, {}, {}, {}, {}
    for p, lab in zip(norm, labels):
        if lab in dropped:
            v = np.asarray(_get(base_cfgs[0], _fields(p)[0]), dtype=float)
            factor[lab], value[lab] = 1.0, (float(v) if v.ndim == 0 else v.tolist())
            std[lab], bound[lab] = dropped[lab]
            ident[lab] = False
        else:
            factor[lab], value[lab] = fitted.factor[lab], fitted.value[lab]
            std[lab], ident[lab], bound[lab] = fitted.factor_std[lab], fitted.identified[lab], fitted.at_bound[lab]
    if fitted is not None:
        cfg, best, n, info = fitted.config, fitted.neg2ll, fitted.updates, dict(fitted.info)
    else:
        configs = base_cfgs
        cfg, best, n, info = configs[0], first.neg2ll_start, first.updates, dict(first.info)
        info["configs"] = configs
    info["kept_at_start"] = [lab for lab in labels if lab in dropped]
    return TuningResult(cfg, labels, factor, value, std, ident, bound, float(best), first.neg2ll_start, n,
                        evaluations, info=info)


def _fit_once(data: Sequence[TuningData] | TuningData, config: FilterConfig | Sequence[FilterConfig],
              params: Sequence[str], *,
              max_factor: float = 100.0, max_evaluations: int = 300, xatol: float = 0.02,
              curvature_step: float = 0.25, score: str = "gnss", progress=None) -> TuningResult:
    """One joint maximum-likelihood fit of the factors for ``params`` of ``config`` (no refit).

    Parameters
    ----------
    data : one or several :class:`TuningData` (their likelihoods are summed).
    config : the starting configuration, or one per log of ``data`` (several logs of
        different set-ups: each keeps its own values, one factor scales them all). The
        smoother is off while tuning.
    params : names from :data:`TUNABLE`; a tuple of names shares one factor (e.g. both
        bias correlation times). Results are keyed by the name, or the names joined by "+".
    max_factor : each factor is searched within ``[1 / max_factor, max_factor]``.
    max_evaluations : Nelder-Mead budget (each evaluation runs the filter over every log).
    xatol : convergence tolerance on ln(factor).
    curvature_step : step in ln(factor) of the central differences of the Hessian that gives
        ``factor_std`` (``2 n^2`` more runs for ``n`` parameters).
    progress : callable ``progress(stage: str, fraction: float)``, optional, called after
        every filter run.
    score : ``"gnss"`` (default: the GNSS innovations only, how well the filter predicts
        the next fix) or ``"all"`` (every innovation: the likelihood of all measurements,
        valid only when every measurement error is white; module docstring).

    Returns
    -------
    TuningResult
        With several configurations, ``config`` is the first tuned one and
        ``info["configs"]`` holds them all; ``value`` is that of the first.
    """
    from scipy.optimize import minimize

    runs = [data] if isinstance(data, TuningData) else list(data)
    configs = [config] if isinstance(config, FilterConfig) else list(config)
    if not runs:
        raise InputError("no log to tune on", field="data")
    if len(configs) == 1:
        configs = configs * len(runs)
    if len(configs) != len(runs):
        raise InputError(f"{len(configs)} configurations for {len(runs)} logs: give one, or one per log",
                         field="config")

    params = [tuple(p) if isinstance(p, (tuple, list)) else p for p in params]
    if not params:
        raise InputError("give at least one parameter to tune", field="params")
    names = [n for p in params for n in _fields(p)]
    for p in names:
        if p not in TUNABLE:
            raise InputError(f"cannot tune {p!r}; tunable: {', '.join(TUNABLE)}", field="params")
        for c in configs:
            v = np.asarray(_get(c, p), dtype=float)
            if not (np.all(np.isfinite(v)) and np.all(v > 0)):
                raise InputError(f"{p} = {v!r}: a tuned value must be positive and finite (a factor scales it)",
                                 field=p)
    if len(set(names)) != len(names):
        raise InputError("a parameter is listed twice", field="params")
    _kinds(score)
    if not (max_factor > 1.0 and math.isfinite(max_factor)):
        raise InputError(f"max_factor must be > 1, got {max_factor!r}", field="max_factor")
    bases = [replace(c, smoother=False) for c in configs]
    cache: dict[tuple, tuple[float, int]] = {}

    budget = max_evaluations + 2 * len(params) ** 2 + 2

    def f(x):
        key = tuple(np.round(np.asarray(x, float), 10))
        if key not in cache:
            vals = [neg2ll(_scaled(b, b, params, np.asarray(x)), d, score) for b, d in zip(bases, runs)]
            cache[key] = (sum(v for v, _ in vals), sum(n for _, n in vals))
            if progress is not None:
                progress(f"tuning {len(params)} parameter(s): {len(cache)} runs, -2 log L {cache[key][0]:.1f}",
                         min(0.99, len(cache) / budget))
        return cache[key][0]

    lim = math.log(max_factor)
    x0 = np.zeros(len(params))
    start = f(x0)
    simplex = np.vstack([x0] + [x0 + 0.7 * np.eye(len(params))[i] for i in range(len(params))])
    res = minimize(f, x0, method="Nelder-Mead", bounds=[(-lim, lim)] * len(params),
                   options={"maxfev": max_evaluations, "xatol": xatol, "fatol": 0.01,
                            "initial_simplex": simplex})
    x = np.clip(np.asarray(res.x, float), -lim, lim)
    best = f(x)
    # curvature: the Hessian of -2 log L in ln(factor) by central differences (4 runs per
    # pair of parameters); the covariance of ln(factor) is 2 H^-1 (inverse Fisher
    # information), its diagonal the marginal variances. Where H is not positive definite
    # (a flat direction), the parameters on that direction get inf.
    h = curvature_step
    n = len(params)
    labels = [_label(p) for p in params]
    at_bound = {p: bool(abs(x[i]) > lim - 2 * xatol) for i, p in enumerate(labels)}

    def fx(d):
        return f(np.clip(x + d, -lim, lim))

    eye = np.eye(n) * h
    H = np.empty((n, n))
    for i in range(n):
        H[i, i] = (fx(eye[i]) - 2.0 * best + fx(-eye[i])) / h**2
        for j in range(i):
            H[i, j] = H[j, i] = (fx(eye[i] + eye[j]) - fx(eye[i] - eye[j]) - fx(eye[j] - eye[i])
                                 + fx(-eye[i] - eye[j])) / (4.0 * h**2)
    std = {}
    try:
        np.linalg.cholesky(H)
        cov = 2.0 * np.linalg.inv(H)
        for i, p in enumerate(labels):
            std[p] = float(math.sqrt(cov[i, i]))
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(H)
        flat = np.abs(V[:, w <= 0]).max(axis=1) > 0.1 if np.any(w <= 0) else np.zeros(n, bool)
        for i, p in enumerate(labels):
            std[p] = float("inf") if flat[i] or H[i, i] <= 0 else float(math.sqrt(2.0 / H[i, i]))
    ident = {p: bool(std[p] <= IDENTIFIED_MAX_LOG_STD and not at_bound[p]) for p in labels}
    tuned_all = [replace(_scaled(c, b, params, x), smoother=c.smoother) for c, b in zip(configs, bases)]
    tuned = tuned_all[0]
    values = {}
    for p, lab in zip(params, labels):
        v = np.asarray(_get(tuned, _fields(p)[0]), dtype=float)
        values[lab] = float(v) if v.ndim == 0 else v.tolist()
    return TuningResult(tuned, labels, {p: float(math.exp(x[i])) for i, p in enumerate(labels)}, values, std,
                        ident, at_bound, float(best), float(start), int(cache[tuple(np.round(x, 10))][1]),
                        len(cache), info={"optimizer": "Nelder-Mead (bounded, ln factor)", "score": score,
                                          "converged": bool(res.success), "message": str(res.message),
                                          "logs": len(runs), "configs": tuned_all})


# --------------------------------------------------------------------------------------
# run configurations (terranav tune)
# --------------------------------------------------------------------------------------
from ._tuning_params import CONFIG_PARAMS  # noqa: E402 (a light module: the CLI's help lists the keys)

from ..core.units import SETTINGS, canonical_key, from_si, same_setting  # noqa: E402

#: the [imu] keys of an explicit sensor model (replaced when a preset is expanded)
_IMU_KEYS = ("arw_deg_sqrth", "vrw_mps_sqrth", "gyro_bias_dph", "accel_bias_mg", "corr_time_s", "corr_time_h",
             "accel_corr_time_s", "gyro_scale_ppm", "accel_scale_ppm")
#: the ones written by :func:`_explicit_imu` (current names)
_EXPLICIT_IMU_KEYS = ("arw_deg_sqrth", "vrw_mps_sqrth", "gyro_bias_dph", "accel_bias_mg", "corr_time_s",
                      "gyro_scale_ppm", "accel_scale_ppm")


def _explicit_imu(noise) -> dict:
    """``[imu]`` datasheet values that give ``noise`` through ImuNoise.from_datasheet
    (converted back through :data:`terranav.core.units.SETTINGS`)."""
    def num(key):
        a = np.asarray(_get_noise(noise, SETTINGS[f"imu.{key}"].fields[0]), dtype=float)
        a = from_si(f"imu.{key}", a)
        return float(a) if a.ndim == 0 else [float(v) for v in a]

    out = {k: num(k) for k in _EXPLICIT_IMU_KEYS}
    # corr_time_s is the gyro's (it sets every tau); the accelerometer's own when it differs
    if not math.isclose(noise.gyro_bias_tau, noise.accel_bias_tau, rel_tol=1e-9):
        out["accel_corr_time_s"] = float(noise.accel_bias_tau)
    return out


def _get_noise(noise, field_name: str):
    return getattr(noise, field_name[len("noise."):])


def tune_run_config(cfg, keys: Sequence[str], *, source=None, progress=None, progress_fit=None, **fit_kw):
    """Tune the configuration keys ``keys`` (:data:`CONFIG_PARAMS`) of one run
    configuration, or jointly of several (one factor per key for all of them), by the
    likelihood of their innovations.

    The inputs of each configuration are prepared once
    (:func:`terranav.pipeline.prepare_run`: read, simulated, cropped, initialized,
    time-aligned with the starting configuration); the outages of ``[outages]`` are left
    out of the fixes as in the run.

    ``progress`` is passed to the preparation, ``progress_fit`` to :func:`fit_noise`.

    ``source`` is the configuration file's own content (its TOML tables; a list with
    several configurations); the tuned configuration keeps it and replaces only the tuned
    keys. Without it, every key of ``cfg`` is written.

    Returns
    -------
    (TuningResult, dict or list of dict)
        The fit (labels are the configuration keys) and the tuned configuration(s) as
        dicts of TOML tables (an ``[imu]`` preset is expanded into its datasheet values
        first); a list when ``cfg`` is a list.
    """
    import copy
    from ..pipeline import prepare_run

    many = isinstance(cfg, (list, tuple))
    cfgs = list(cfg) if many else [cfg]
    sources = (list(source) if many else [source]) if source is not None else [None] * len(cfgs)
    if not cfgs or len(sources) != len(cfgs):
        raise InputError("give one source per configuration", field="source")
    keys = list(keys)
    for k in keys:
        if k not in CONFIG_PARAMS:
            raise InputError(f"cannot tune {k!r}; tunable keys: {', '.join(CONFIG_PARAMS)}", field="params")
    if len({canonical_key(k) for k in keys}) != len(keys):
        raise InputError("a key is listed twice (or under its deprecated name too)", field="params")
    _kinds(fit_kw.get("score", "gnss"))
    for c in cfgs:
        name = f"{c.run.name}: "
        if c.run.mode in ("gnss", "odo"):
            raise InputError(f"{name}run.mode = {c.run.mode!r} runs no filter; nothing to tune", field="run.mode")
        if c.run.init != "reference" and any(k.startswith("filter.init_") for k in keys):
            raise InputError(f"{name}run.init = {c.run.init!r}: the initial sigmas come from the initialization, "
                             "not from [filter]; tune them only with init = 'reference'", field="params")
        if any(k.startswith("imu.") for k in keys) and c.imu is None:
            raise InputError(f"{name}tuning [imu] keys needs an [imu] section", field="imu")
        if (c.imu is not None and c.imu.preset is not None and c.imu.scale_factors
                and any(k.startswith("imu.") for k in keys)):
            raise InputError(f"{name}an [imu] preset with scale_factors = true cannot be written back as "
                             "datasheet values (the preset's scale factors keep a 10 h correlation time); give "
                             "explicit [imu] values before tuning", field="imu.preset")
    preps = [prepare_run(c, progress=progress) for c in cfgs]
    data = [TuningData(p.imu, p.nav0, gnss=p.gnss, odometer=p.odometer,
                       gnss_mask=p.gnss_mask if p.uses_gnss else None) for p in preps]
    res = fit_noise(data, [p.filter_config for p in preps], [CONFIG_PARAMS[k] for k in keys], progress=progress_fit,
                    **fit_kw)
    rename = {_label(CONFIG_PARAMS[k]): k for k in keys}
    for d in (res.factor, res.value, res.factor_std, res.identified, res.at_bound):
        for old, new in rename.items():
            d[new] = d.pop(old)
    res.params = keys
    if "kept_at_start" in res.info:
        res.info["kept_at_start"] = [rename.get(k, k) for k in res.info["kept_at_start"]]
    res.info["time_offset"] = [p.info.get("time_offset") for p in preps] if many else preps[0].info.get("time_offset")
    tuned = []
    for c, src0 in zip(cfgs, sources):
        # the tuned configuration in datasheet units: each key's value times its factor
        src = (copy.deepcopy(src0) if src0 is not None
               else c.model_dump(mode="python", exclude_none=True, exclude={"base_dir"}))
        if c.imu is not None and c.imu.preset is not None and any(k.startswith("imu.") for k in keys):
            imu = {k: v for k, v in src.get("imu", {}).items() if k not in ("preset",) + _IMU_KEYS}
            imu.update(_explicit_imu(c.imu_noise()))
            src["imu"] = imu
        for k in keys:
            sec = k.split(".", 1)[0]
            table = src.setdefault(sec, {})
            # the spelling the file uses for this setting (corr_time_s or the deprecated corr_time_h)
            present = [s.split(".", 1)[1] for s in same_setting(k) if s.split(".", 1)[1] in table]
            name = present[0] if present else k.split(".", 1)[1]
            v = table[name] if present else c.value_of(k)
            f = res.factor[k]
            table[name] = [float(x) * f for x in v] if isinstance(v, (list, tuple)) else float(v) * f
            # a key of the file that overrides some of the fields k scales (imu.accel_corr_time_s
            # within imu.corr_time_s's taus) was scaled by the fit too: write it scaled
            fields_k = set(SETTINGS[canonical_key(k)].fields)
            for other, st in SETTINGS.items():
                nm = other.split(".", 1)[1]
                if (st.section == sec and other not in same_setting(k) and nm in table and st.replaced_by is None
                        and set(st.fields) < fields_k):
                    w = table[nm]
                    table[nm] = [float(x) * f for x in w] if isinstance(w, (list, tuple)) else float(w) * f
        tuned.append(src)
    return res, (tuned if many else tuned[0])
