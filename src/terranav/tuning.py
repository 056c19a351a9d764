"""Filter tuning from the data alone: maximum likelihood of the innovations.

A Kalman filter whose model is right turns the measurements into independent Gaussian
innovations ``nu_k`` with covariances ``S_k``. The log-likelihood of all measurements
given the model's parameters is then (prediction-error decomposition [1]_)::

    -2 log L(theta) = sum_k (nu_k^T S_k^-1 nu_k + ln det S_k) + const

(:func:`terranav.evaluate.innovation_neg2ll`). :func:`fit_noise` minimizes it over chosen
parameters of a :class:`~terranav.filter_config.FilterConfig`, each as a positive factor
on its current value (``log`` of the factor is the optimization variable, so the fit is
unit-free and vectors keep their axis ratios). No reference trajectory is used: this is
how a user tunes the filter on their own logs.

What the data can identify
--------------------------
Only what changes the innovations. With GNSS fixes at 1 Hz, the bias instabilities and
correlation times of a MEMS IMU are well determined, the white noise densities (ARW,
VRW) usually are not: their effect over one second is small beside the fixes' noise.
:class:`TuningResult` says so per parameter: ``factor_std`` is the 1-sigma of
``ln(factor)`` from the curvature of ``-2 log L`` (the inverse Fisher information);
``identified`` is False where it exceeds ``ln 2`` (the data cannot tell the value within
a factor of two) or the optimum sits at a bound. Unidentified parameters keep the value
the optimizer reached; treat them as unconstrained by the data, keep your datasheet
value, or add data with more excitation (turns, speed changes, standstills).

Measured on eight simulated 3-minute drives whose IMU errors follow the filter's model
exactly (``tests/test_tuning.py``), starting 3x / 0.4x / 4x off: accelerometer bias sigma
-8 %, gyro bias sigma +12 %, accelerometer correlation time -22 % (1.8 of its stated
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
from scipy.optimize import minimize

from .exceptions import InputError
from .filter_config import FilterConfig
from .navigator import Navigator
from .timecal import innovation_neg2ll
from .types import GnssData, ImuData, OdometerData

__all__ = ["TUNABLE", "TuningData", "TuningResult", "fit_noise", "neg2ll"]

#: tunable parameters: ``noise.<field>`` of :class:`~terranav.filter_config.ImuNoise` or a
#: :class:`~terranav.filter_config.FilterConfig` field; each is scaled by a positive factor
TUNABLE = ("noise.gyro_arw", "noise.accel_vrw", "noise.gyro_bias_sigma", "noise.accel_bias_sigma",
           "noise.gyro_bias_tau", "noise.accel_bias_tau", "noise.gyro_scale_sigma", "noise.accel_scale_sigma",
           "init_pos_std", "init_vel_std", "init_att_std", "gnss_sigma_ned", "gnss_vel_sigma",
           "odometer_sigma", "nhc_sigma_lateral", "nhc_sigma_vertical")

#: a parameter whose 1-sigma of ln(factor) exceeds this is reported as not identified
IDENTIFIED_MAX_LOG_STD = math.log(2.0)


@dataclass
class TuningData:
    """One log to tune on: the IMU record, the initial state at ``imu.t[0]`` and the aiding.

    ``gnss_mask`` selects the fixes to use (as :meth:`terranav.navigator.Navigator.run`).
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
    params : the tuned parameter names, in order.
    factor : {name: factor on the starting value}.
    value : {name: tuned value (SI; a list for vector parameters)}.
    factor_std : {name: 1-sigma of ln(factor)} from the curvature (inf where flat).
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
                "evaluations": self.evaluations, **self.info}

    def summary(self) -> str:
        lines = [f"-2 log L {self.neg2ll_start:.2f} -> {self.neg2ll:.2f} ({self.updates} innovations, "
                 f"{self.evaluations} runs per log)"]
        for p in self.params:
            sd = self.factor_std[p]
            spread = f"x/ {math.exp(sd):.2f}" if math.isfinite(sd) else "flat"
            flag = "" if self.identified[p] else "  NOT identified" + (" (at bound)" if self.at_bound[p] else "")
            lines.append(f"  {p}: factor {self.factor[p]:.3g} ({spread}){flag}")
        return "\n".join(lines)


def _get(cfg: FilterConfig, name: str):
    if name.startswith("noise."):
        return getattr(cfg.noise, name[6:])
    return getattr(cfg, name)


def _scaled(cfg: FilterConfig, base: FilterConfig, params: Sequence[str], log_f: np.ndarray) -> FilterConfig:
    noise_kw, cfg_kw = {}, {}
    for name, lf in zip(params, log_f):
        v = np.asarray(_get(base, name), dtype=float) * math.exp(float(lf))
        v = float(v) if v.ndim == 0 else v
        if name.startswith("noise."):
            noise_kw[name[6:]] = v
        else:
            cfg_kw[name] = v
    if noise_kw:
        cfg_kw["noise"] = replace(cfg.noise, **noise_kw)
    return replace(cfg, **cfg_kw)


def neg2ll(cfg: FilterConfig, data: Sequence[TuningData] | TuningData) -> tuple[float, int]:
    """-2 log L of the innovations of ``cfg`` summed over ``data`` (forward filter only).

    Returns (value, number of innovations).
    """
    runs = [data] if isinstance(data, TuningData) else list(data)
    nav = Navigator(replace(cfg, smoother=False))
    tot, n = 0.0, 0
    for d in runs:
        sol = nav.run(d.imu, d.nav0, gnss=d.gnss, odometer=d.odometer, gnss_mask=d.gnss_mask)
        v, k = innovation_neg2ll(sol.updates)
        tot += v
        n += k
    return tot, n


def fit_noise(data: Sequence[TuningData] | TuningData, config: FilterConfig, params: Sequence[str], *,
              max_factor: float = 100.0, max_evaluations: int = 300, xatol: float = 0.02,
              curvature_step: float = 0.25) -> TuningResult:
    """Maximum-likelihood factors for ``params`` of ``config`` from the innovations.

    Parameters
    ----------
    data : one or several :class:`TuningData` (their likelihoods are summed).
    config : the starting configuration (the smoother is off while tuning).
    params : names from :data:`TUNABLE`.
    max_factor : each factor is searched within ``[1 / max_factor, max_factor]``.
    max_evaluations : Nelder-Mead budget (each evaluation runs the filter over every log).
    xatol : convergence tolerance on ln(factor).
    curvature_step : step in ln(factor) of the central differences for ``factor_std``.

    Returns
    -------
    TuningResult
    """
    params = list(params)
    if not params:
        raise InputError("give at least one parameter to tune", field="params")
    for p in params:
        if p not in TUNABLE:
            raise InputError(f"cannot tune {p!r}; tunable: {', '.join(TUNABLE)}", field="params")
        v = np.asarray(_get(config, p), dtype=float)
        if not (np.all(np.isfinite(v)) and np.all(v > 0)):
            raise InputError(f"{p} = {v!r}: a tuned value must be positive and finite (a factor scales it)",
                             field=p)
    if len(set(params)) != len(params):
        raise InputError("a parameter is listed twice", field="params")
    if not (max_factor > 1.0 and math.isfinite(max_factor)):
        raise InputError(f"max_factor must be > 1, got {max_factor!r}", field="max_factor")
    base = replace(config, smoother=False)
    runs = [data] if isinstance(data, TuningData) else list(data)
    cache: dict[tuple, tuple[float, int]] = {}

    def f(x):
        key = tuple(np.round(np.asarray(x, float), 10))
        if key not in cache:
            cache[key] = neg2ll(_scaled(base, base, params, np.asarray(x)), runs)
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
    # curvature: central second differences per parameter (the diagonal of the Hessian;
    # the off-diagonal terms are left out -- factor_std is then a lower bound on the
    # marginal sigma when parameters are correlated)
    h = curvature_step
    std, at_bound = {}, {}
    for i, p in enumerate(params):
        at_bound[p] = bool(abs(x[i]) > lim - 2 * xatol)
        e = np.zeros(len(params))
        e[i] = h
        up, dn = f(np.clip(x + e, -lim, lim)), f(np.clip(x - e, -lim, lim))
        curv = (up - 2.0 * best + dn) / h**2
        std[p] = float(math.sqrt(2.0 / curv)) if curv > 0 else float("inf")
    ident = {p: bool(std[p] <= IDENTIFIED_MAX_LOG_STD and not at_bound[p]) for p in params}
    tuned = replace(_scaled(config, base, params, x), smoother=config.smoother)
    values = {}
    for p in params:
        v = np.asarray(_get(tuned, p), dtype=float)
        values[p] = float(v) if v.ndim == 0 else v.tolist()
    return TuningResult(tuned, params, {p: float(math.exp(x[i])) for i, p in enumerate(params)}, values, std,
                        ident, at_bound, float(best), float(start), int(cache[tuple(np.round(x, 10))][1]),
                        len(cache), info={"optimizer": "Nelder-Mead (bounded, ln factor)",
                                          "converged": bool(res.success), "message": str(res.message)})
