"""Allan-deviation characterisation of static IMU recordings and export of the fitted noise
terms as a terranav IMU noise configuration.

The overlapping Allan deviation (ADEV) of each gyro and accelerometer axis is computed with
``allantools.oadev`` on rate data (rad/s, m/s^2). Its square is modelled as the sum of the
independent IEEE Std 952 noise terms [1]_ [2]_ ::

    sigma^2(tau) = 3 Q^2 / tau^2        quantization          (slope -1)
                 + N^2 / tau            angle / velocity random walk (slope -1/2)
                 + (2 ln2 / pi) B^2     bias instability (flicker; flat, 0.664 B)
                 + K^2 tau / 3          rate random walk      (slope +1/2)
                 + R^2 tau^2 / 2        rate ramp             (slope +1, optional)

with non-negative coefficients fitted by weighted linear least squares on ``sigma^2`` (scipy
``nnls``, relative weights). The classic slope-line readings -- ``N`` = the -1/2 line at
tau = 1 s, ``B`` = flat minimum / 0.664, ``K`` = the +1/2 line at tau = 3 s -- are reported
next to the fit as a cross-check.

What a record of length T can resolve
-------------------------------------
ADEV at ``tau`` averages about ``T/tau`` independent clusters; its relative 1-sigma error is
roughly ``1/sqrt(2 (T/tau - 1))`` [2]_. terranav uses taus up to ``T/9`` (at least nine
clusters, about 25 % error) and calls that the longest usable tau. A term is *resolved*
only if its signature lies inside that range:

a term counts as resolved when it carries at least half of the fitted Allan variance at three or
more usable taus spanning at least a factor of 3 in tau, *and* the measured ADEV has the term's
slope there (least-squares log-log slope within +-0.35 of -1/2, 0, +1/2): a fit alone does
not resolve a term. Otherwise only a bound is
reported:

* random walk (N): read at tau = 1 s on the fitted -1/2 line (an *extrapolation*, flagged, when
  ``T/9 < 1 s``); bound ``N <= min sigma(tau) sqrt(tau)`` over taus of 10 samples or more (an
  internal low-pass filter lowers the ADEV at the shortest taus, so they cannot bound N);
* bias instability (B): bound ``B <= min ADEV / 0.664`` when the flat part is not reached;
* rate random walk (K): bound ``K <= min sigma(tau) / sqrt(tau / 3)``.

Correlation time of a first-order Gauss-Markov bias equivalent to the bias instability
(heuristic of [3]_): the ADEV of a Gauss-Markov process peaks at tau = 1.89 T_c, so
``T_c ~ tau_min / 1.89`` with tau_min the location of the ADEV minimum. It counts as resolved
only when the curve rises again (rate random walk resolved) inside the usable range; otherwise
``T/9 / 1.89`` is given as a lower bound.

References
----------
.. [1] IEEE Std 952-1997 (R2008), *IEEE Standard Specification Format Guide and Test
       Procedure for Single-Axis Interferometric Fiber Optic Gyros*, Annex C.
.. [2] N. El-Sheimy, H. Hou, X. Niu, "Analysis and modeling of inertial sensors using Allan
       variance", IEEE Trans. Instrum. Meas. 57(1), 2008, pp. 140-149.
.. [3] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
       Systems*, 2nd ed., Artech House, 2013, sections 4.4.3 and 14.2.6.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import allantools
import numpy as np
from scipy.optimize import nnls

from ..core.exceptions import InputError
from ..core.types import ImuData
from ..core.units import DEG, DEG_PER_H, DEG_PER_H_SQRT_H, DEG_PER_SQRT_H, G0, MG, MPS_PER_H_SQRT_H, MPS_PER_SQRT_H  # noqa: F401


BI_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)   #: 0.664, flat ADEV of flicker noise / B
GM_PEAK_TAU = 1.89                                       #: ADEV of a Gauss-Markov peaks at 1.89 T_c
GM_PEAK_ADEV = 0.6174                                    #: ... at 0.6174 sigma (max of gauss_markov_adev)
MIN_CLUSTERS = 9                                         #: longest usable tau = T / MIN_CLUSTERS
MIN_SPAN = 3.0                                           #: a resolved term dominates over taus spanning 3x
TERMS = ("Q", "N", "B", "K", "R")
_BASIS = {"Q": lambda t: 3.0 / t**2, "N": lambda t: 1.0 / t, "B": lambda t: np.full_like(t, BI_FACTOR**2),
          "K": lambda t: t / 3.0, "R": lambda t: t**2 / 2.0}

# conversions SI -> datasheet units
_ARW_DS = 1.0 / DEG_PER_SQRT_H                # rad/sqrt(s) -> deg/sqrt(h)
_VRW_DS = 1.0 / MPS_PER_SQRT_H                # m/s/sqrt(s) -> m/s/sqrt(h)
_BIG_DS = 1.0 / DEG_PER_H                     # rad/s -> deg/h
_BIA_DS = 1.0 / MG                            # m/s^2 -> mg
_RRWG_DS = 1.0 / DEG_PER_H_SQRT_H             # rad/s/sqrt(s) -> deg/h/sqrt(h)
_RRWA_DS = 1.0 / MPS_PER_H_SQRT_H             # m/s^2/sqrt(s) -> m/s/h/sqrt(h)


@dataclass
class AxisNoise:
    """Allan deviation of one axis and its fitted noise terms (SI units).

    ``coef`` holds the fitted Q, N, B, K, R (Q: rad or m/s; N: rad/s/sqrt(Hz) = rad/sqrt(s) or
    m/s^2/sqrt(Hz); B: rad/s or m/s^2; K: rad/s/sqrt(s) or m/s^2/sqrt(s); R: per second).
    ``value`` holds the reported N, B, K (fit when resolved, else the bound) and ``status``
    per term ``"resolved"``, ``"extrapolated"`` (N read off the fitted line beyond the data)
    or ``"upper bound"``.
    """

    name: str
    taus: np.ndarray
    adev: np.ndarray
    adev_err: np.ndarray
    coef: dict
    line: dict
    value: dict
    status: dict
    tau_min: float
    adev_min: float
    corr_time: float
    corr_time_status: str

    def model(self, taus) -> np.ndarray:
        """Fitted ADEV at ``taus``."""
        taus = np.asarray(taus, dtype=float)
        return np.sqrt(sum(self.coef[k] ** 2 * _BASIS[k](taus) for k in TERMS))


@dataclass
class AllanResult:
    """Allan analysis of one static recording: per-axis :class:`AxisNoise` for the gyros
    (``gx, gy, gz``) and accelerometers (``ax, ay, az``)."""

    axes: dict
    rate_hz: float
    duration_s: float
    tau_max_usable: float
    source: str = ""
    segment_s: tuple = ()
    notes: list = field(default_factory=list)

    def summary(self) -> dict:
        """Per-sensor values in SI (mean over the three axes of each term) and their status."""
        out = {}
        for sens, keys in (("gyro", ("gx", "gy", "gz")), ("accel", ("ax", "ay", "az"))):
            ax = [self.axes[k] for k in keys if k in self.axes]
            if not ax:
                continue
            for term, name in (("N", "arw" if sens == "gyro" else "vrw"), ("B", "bias_instability"),
                               ("K", "rrw")):
                out[f"{sens}_{name}"] = [a.value[term] for a in ax]
                out[f"{sens}_{name}_status"] = [a.status[term] for a in ax]
            out[f"{sens}_bias_corr_time"] = [a.corr_time for a in ax]
            out[f"{sens}_bias_corr_time_status"] = [a.corr_time_status for a in ax]
        return out


def allan_deviation(x, rate_hz: float, taus=None, n_per_decade: int = 12, tau_max: float | None = None):
    """Overlapping Allan deviation of rate samples ``x`` (allantools ``oadev``, ``freq`` data).

    Parameters
    ----------
    x : (N,) array_like
        Rate samples (rad/s or m/s^2) at a constant rate.
    rate_hz : float
        Sampling rate [Hz].
    taus : array_like, optional
        Averaging times [s]; default log-spaced from 1/rate to ``tau_max`` (default T/4),
        ``n_per_decade`` per decade, rounded to whole samples.

    Returns
    -------
    taus, adev, adev_err, n : ndarray
        allantools' outputs (``adev_err = adev / sqrt(n)``).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or len(x) < 8:
        raise InputError(f"Allan deviation needs at least 8 samples, got {len(x)}")
    if not np.all(np.isfinite(x)):
        raise InputError("non-finite sample in Allan input", line=int(np.argmax(~np.isfinite(x))) + 1)
    T = len(x) / rate_hz
    if taus is None:
        tmax = tau_max if tau_max is not None else T / 4.0
        m = np.unique(np.round(np.logspace(0, math.log10(max(tmax * rate_hz, 1.0)),
                                           max(2, int(n_per_decade * math.log10(max(tmax * rate_hz, 10.0))) + 1))))
        taus = m[m >= 1] / rate_hz
    t, ad, ade, n = allantools.oadev(x, rate=rate_hz, data_type="freq", taus=np.asarray(taus, dtype=float))
    ok = np.isfinite(ad) & (ad > 0)
    return np.asarray(t)[ok], np.asarray(ad)[ok], np.asarray(ade)[ok], np.asarray(n)[ok]


def _local_slope(taus, adev):
    lt, la = np.log10(taus), np.log10(adev)
    return np.gradient(la, lt) if len(lt) > 2 else np.zeros_like(lt)


def fit_noise_terms(taus, adev, duration_s: float, terms=("Q", "N", "B", "K"), name: str = "") -> AxisNoise:
    """Fit the IEEE 952 noise model to an ADEV curve and decide what is resolved.

    Parameters
    ----------
    taus, adev : (M,) array_like
        ADEV curve (from :func:`allan_deviation`).
    duration_s : float
        Record length T [s]; taus above ``T/9`` are not used.
    terms : tuple of str
        Terms of the model (subset of ``"QNBKR"``).

    Returns
    -------
    AxisNoise
    """
    taus = np.asarray(taus, dtype=float)
    adev = np.asarray(adev, dtype=float)
    tmax = duration_s / MIN_CLUSTERS
    use = taus <= tmax * (1 + 1e-9)
    if use.sum() < 3:
        use = np.zeros_like(taus, dtype=bool)
        use[: min(3, len(taus))] = True
    t, a = taus[use], adev[use]
    # relative weights, capped so that the many short-tau points do not dominate
    w = np.sqrt(np.minimum(duration_s / t, 100.0)) / a**2
    A = np.column_stack([_BASIS[k](t) for k in terms]) * w[:, None]
    c, _ = nnls(A, a**2 * w)
    coef = {k: 0.0 for k in TERMS}
    for k, v in zip(terms, c):
        coef[k] = math.sqrt(max(v, 0.0))
    slope = _local_slope(t, a)
    i_min = int(np.argmin(a))
    tau_min, a_min = float(t[i_min]), float(a[i_min])
    # slope-line readings (cross-check)
    line = {}
    wn = np.abs(slope + 0.5) < 0.2
    line["N"] = float(np.median(a[wn] * np.sqrt(t[wn]))) if wn.any() else math.nan
    line["B"] = a_min / BI_FACTOR
    rr = (np.abs(slope - 0.5) < 0.2) & (t > tau_min)
    line["K"] = float(np.median(a[rr] / np.sqrt(t[rr] / 3.0))) if rr.any() else math.nan
    # a term is resolved when it dominates (>= half of the fitted variance) at >= 3 usable taus
    total = sum(coef[k] ** 2 * _BASIS[k](t) for k in TERMS)
    total = np.where(total > 0, total, np.inf)
    dom = {}
    for k, (lo, hi) in (("N", (-0.85, -0.15)), ("B", (-0.35, 0.35)), ("K", (0.15, 0.85))):
        m = coef[k] ** 2 * _BASIS[k](t) / total >= 0.5
        ok = m.sum() >= 3 and t[m].max() / t[m].min() >= MIN_SPAN
        if ok:   # the measured curve must show the term's slope there, not only the fit
            sl = float(np.polyfit(np.log10(t[m]), np.log10(a[m]), 1)[0])
            ok = lo <= sl <= hi
        dom[k] = int(m.sum()) if ok else 0
    value, status = {}, {}
    if dom["N"] >= 3:
        value["N"], status["N"] = coef["N"], ("resolved" if t[-1] >= 1.0 else "extrapolated")
    else:   # -1/2 slope not seen: sigma(tau) sqrt(tau) >= N bounds it, taken at taus of 10 samples
        # or more, beyond the time constant of an internal low-pass filter (which lowers short taus)
        far = t >= 10.0 * t[0]
        value["N"] = float(np.min((a * np.sqrt(t))[far] if far.any() else a[-1] * math.sqrt(t[-1])))
        status["N"] = "upper bound"
    if dom["B"] >= 3:
        value["B"], status["B"] = coef["B"], "resolved"
    else:
        value["B"], status["B"] = a_min / BI_FACTOR, "upper bound"
    if dom["K"] >= 3:
        value["K"], status["K"] = coef["K"], "resolved"
    else:
        value["K"], status["K"] = float(np.min(a / np.sqrt(t / 3.0))), "upper bound"
    if status["B"] == "resolved" and status["K"] == "resolved" and i_min < len(t) - 1:
        corr, corr_status = tau_min / GM_PEAK_TAU, "resolved"
    else:
        corr, corr_status = float(t[-1]) / GM_PEAK_TAU, "lower bound"
    return AxisNoise(name, taus, adev, adev / np.sqrt(np.maximum(duration_s / taus, 1.0)), coef, line, value,
                     status, tau_min, a_min, corr, corr_status)


def analyze(data, rate_hz: float | None = None, *, source: str = "", terms=("Q", "N", "B", "K"),
            n_per_decade: int = 12) -> AllanResult:
    """Allan analysis of a static recording, all six axes.

    Parameters
    ----------
    data : ImuData or dict
        Static IMU data (``kind="rate"``), or a dict ``{"gx": array, ..., "az": array}`` with
        any subset of the six axes.
    rate_hz : float, optional
        Sampling rate; default ``1 / median(dt)`` of the ImuData. The samples must be
        (nearly) uniformly spaced: gaps over 1.5 median intervals are rejected.

    Returns
    -------
    AllanResult
    """
    if isinstance(data, ImuData):
        if data.kind != "rate":
            raise InputError("Allan analysis expects rate data (rad/s, m/s^2)", data.source, field="kind")
        dt = np.diff(data.t)
        med = float(np.median(dt))
        bad = np.flatnonzero(dt > 1.5 * med)
        if len(bad) and len(bad) > 0.001 * len(dt):
            raise InputError(f"{len(bad)} gaps longer than 1.5 sample intervals (first at t = {data.t[bad[0]]:.3f} s):"
                             " Allan deviation needs uniform sampling", data.source, line=int(bad[0]) + 2,
                             field="time")
        rate_hz = rate_hz or 1.0 / med
        series = {f"g{c}": data.gyro[:, i] for i, c in enumerate("xyz")}
        series.update({f"a{c}": data.accel[:, i] for i, c in enumerate("xyz")})
        source = source or data.source
    else:
        if rate_hz is None:
            raise InputError("rate_hz is required for array input")
        series = {k: np.asarray(v, dtype=float) for k, v in data.items()}
    n = min(len(v) for v in series.values())
    T = n / rate_hz
    axes = {}
    for k, x in series.items():
        taus, ad, _, _ = allan_deviation(x, rate_hz, n_per_decade=n_per_decade)
        axes[k] = fit_noise_terms(taus, ad, T, terms=terms, name=k)
    res = AllanResult(axes, float(rate_hz), T, T / MIN_CLUSTERS, source)
    res.notes.append(f"record {T:.1f} s at {rate_hz:.1f} Hz: longest usable tau T/{MIN_CLUSTERS} = "
                     f"{T / MIN_CLUSTERS:.3g} s")
    if T / MIN_CLUSTERS < 1.0:
        res.notes.append("random walk read at tau = 1 s is an extrapolation along the -1/2 line")
    unresolved = sorted({f"{k}:{t}" for k, a in axes.items() for t, s in a.status.items() if s == "upper bound"})
    if unresolved:
        res.notes.append("not resolvable in this record (upper bounds only): " + ", ".join(unresolved))
    return res


def analyze_static_segment(imu: ImuData, *, segment: str = "first", t0=None, t1=None, min_duration_s: float = 1.0,
                           **kw) -> AllanResult:
    """Find a static interval of a recording (the ``"first"`` or the ``"longest"``, or
    ``t0..t1`` given) and run :func:`analyze` on it.

    Raises
    ------
    InputError
        When the recording has no static interval of ``min_duration_s`` (a vehicle that never
        stops): the noise of a moving vehicle is not the sensor noise.
    """
    from ..core.standstill import detect_static_intervals

    if t0 is not None or t1 is not None:
        seg = imu.slice_time(-np.inf if t0 is None else t0, np.inf if t1 is None else t1)
    else:
        iv = detect_static_intervals(imu.t, imu.accel, imu.gyro, window_s=min(1.0, min_duration_s / 2),
                                     min_duration_s=min_duration_s)
        if len(iv) == 0:
            raise InputError(f"no static interval of at least {min_duration_s} s (accelerometer rms std <= 0.05 "
                             "m/s^2, gyro <= 0.02 rad/s): the sensor never rests in this recording",
                             imu.source, field="accel")
        if segment == "longest":
            i0, i1 = max(iv, key=lambda r: r[1] - r[0])
        elif segment == "first":
            i0, i1 = iv[0]
        else:
            raise InputError(f"segment must be 'first' or 'longest', got {segment!r}", field="segment")
        seg = ImuData(imu.t[i0:i1], imu.gyro[i0:i1], imu.accel[i0:i1], "rate", imu.source, imu.time_base)
    res = analyze(seg, **kw)
    res.segment_s = (float(seg.t[0]), float(seg.t[-1]))
    return res


# ----------------------------------------------------------------------------------------
# noise configuration
# ----------------------------------------------------------------------------------------
def noise_config_toml(res: AllanResult) -> str:
    """The fitted noise as a terranav IMU noise configuration (TOML).

    ``[noise]`` holds per-axis SI values that :func:`load_noise_config` returns:
    ``gyro_arw`` [rad/s/sqrt(Hz)], ``accel_vrw`` [m/s^2/sqrt(Hz)],
    ``gyro_bias_instability`` [rad/s], ``accel_bias_instability`` [m/s^2], ``gyro_rrw``
    [rad/s/sqrt(s)], ``accel_rrw`` [m/s^2/sqrt(s)], ``gyro_bias_corr_time`` and
    ``accel_bias_corr_time`` [s]. ``[datasheet]`` repeats them in deg/sqrt(h), m/s/sqrt(h),
    deg/h, mg, deg/h/sqrt(h), m/s/h/sqrt(h); ``[status]`` says which are resolved and which are
    bounds.
    """
    s = res.summary()
    conv = {"gyro_arw": ("gyro_arw_deg_per_sqrt_h", _ARW_DS), "accel_vrw": ("accel_vrw_mps_per_sqrt_h", _VRW_DS),
            "gyro_bias_instability": ("gyro_bias_instability_deg_per_h", _BIG_DS),
            "accel_bias_instability": ("accel_bias_instability_mg", _BIA_DS),
            "gyro_rrw": ("gyro_rrw_deg_per_h_per_sqrt_h", _RRWG_DS),
            "accel_rrw": ("accel_rrw_mps_per_h_per_sqrt_h", _RRWA_DS),
            "gyro_bias_corr_time": ("gyro_bias_corr_time_s", 1.0),
            "accel_bias_corr_time": ("accel_bias_corr_time_s", 1.0)}
    from .calibration import _toml_str, _toml_val

    lines = ["# terranav IMU noise configuration (Allan-variance fit, per axis x, y, z)",
             "[meta]", 'format = "terranav-imu-noise"', "version = 1", f"source = {_toml_str(res.source)}",
             f"rate_hz = {_toml_val(res.rate_hz)}", f"duration_s = {_toml_val(res.duration_s)}",
             f"tau_max_usable_s = {_toml_val(res.tau_max_usable)}"]
    if res.segment_s:
        lines.append(f"segment_s = {_toml_val(list(res.segment_s))}")
    lines.append(f"notes = {_toml_val(list(res.notes))}")
    sec_si, sec_ds, sec_st = ["", "[noise]"], ["", "[datasheet]"], ["", "[status]"]
    for key, (dkey, fac) in conv.items():
        if key not in s:
            continue
        v = np.asarray(s[key], dtype=float)
        sec_si.append(f"{key} = {_toml_val(v)}")
        sec_ds.append(f"{dkey} = {_toml_val(v * fac)}")
        st_key = key + "_status"
        if st_key in s:
            sec_st.append(f"{key} = {_toml_val(list(s[st_key]))}")
    return "\n".join(lines + sec_si + sec_ds + sec_st) + "\n"


def write_noise_config(res: AllanResult, path) -> Path:
    """Write :func:`noise_config_toml` to ``path`` (atomically: a kill leaves the old file or
    the new one, never a truncated one)."""
    from ..io._common import atomic_open

    path = Path(path)
    text = noise_config_toml(res)
    with atomic_open(path) as f:
        f.write(text)
    return path


def load_noise_config(path) -> dict:
    """Read a noise configuration written by :func:`write_noise_config`.

    Returns
    -------
    dict
        SI values (``ndarray`` of 3 per key of :func:`noise_config_toml`), plus ``"status"``
        (dict of lists) and ``"meta"``.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("noise configuration not found", str(path)) from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML: {e}", str(path)) from None
    if doc.get("meta", {}).get("format") != "terranav-imu-noise" or "noise" not in doc:
        raise InputError("not a terranav IMU noise configuration ([meta] format / [noise] missing)", str(path))
    out = {}
    for k, v in doc["noise"].items():
        a = np.asarray(v, dtype=float)
        if a.shape != (3,) or np.any(~np.isfinite(a)) or np.any(a < 0):
            raise InputError(f"{k} must be three non-negative finite numbers", str(path), field=f"noise.{k}")
        out[k] = a
    out["status"] = doc.get("status", {})
    out["meta"] = doc["meta"]
    return out


def gauss_markov_noise(noise_file: dict) -> dict:
    """The filter's first-order Gauss-Markov bias model from a noise configuration's
    resolved bias instability and correlation time.

    A Gauss-Markov bias of stationary sigma ``s`` and correlation time ``T_c`` has its ADEV
    peak ``GM_PEAK_ADEV s = 0.6174 s`` at ``tau = 1.89 T_c`` (:func:`gauss_markov_adev`); the
    equivalent of a flat bias-instability floor ``0.664 B`` found at ``tau_min`` is
    ``s = 0.664 B / 0.6174 = 1.075 B`` and ``T_c = tau_min / 1.89`` (the file's
    ``*_bias_corr_time``) [3]_.

    Parameters
    ----------
    noise_file : dict
        :func:`load_noise_config`'s result.

    Returns
    -------
    dict
        ``ImuNoise`` fields set by the file: ``gyro_bias_sigma`` / ``accel_bias_sigma``
        (3 values, rad/s / m/s^2, NaN on an axis whose B is only an upper bound) and
        ``gyro_bias_tau`` / ``accel_bias_tau`` (s, the shortest of the axes whose correlation
        time is resolved: the most process noise). Terms the record did not resolve are left
        out.
    """
    st = noise_file.get("status", {})
    out = {}
    for sens in ("gyro", "accel"):
        B = noise_file.get(f"{sens}_bias_instability")
        if B is not None:
            ok = np.array([x == "resolved" for x in st.get(f"{sens}_bias_instability", [])] or [False] * 3)
            if ok.shape == (3,) and ok.any():
                out[f"{sens}_bias_sigma"] = np.where(ok, BI_FACTOR * np.asarray(B, float) / GM_PEAK_ADEV, np.nan)
        tc = noise_file.get(f"{sens}_bias_corr_time")
        if tc is not None:
            ok = np.array([x == "resolved" for x in st.get(f"{sens}_bias_corr_time", [])] or [False] * 3)
            if ok.shape == (3,) and ok.any():
                out[f"{sens}_bias_tau"] = float(np.min(np.asarray(tc, float)[ok]))
    return out


# ----------------------------------------------------------------------------------------
# plot
# ----------------------------------------------------------------------------------------
def plot_allan(res: AllanResult, path, title: str | None = None) -> Path:
    """Log-log ADEV of each axis with the fitted model and the slope lines (-1/2 at the random
    walk, flat at 0.664 B, +1/2 at the rate random walk) into a PNG file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(12, 5))
    for ax, sens, unit, keys in ((axs[0], "gyro", "rad/s", ("gx", "gy", "gz")),
                                 (axs[1], "accel", "m/s$^2$", ("ax", "ay", "az"))):
        for k, col in zip(keys, ("C0", "C1", "C2")):
            if k not in res.axes:
                continue
            a = res.axes[k]
            ax.loglog(a.taus, a.adev, "o", ms=3, color=col, label=f"{k} ADEV")
            tt = np.logspace(math.log10(a.taus[0]), math.log10(max(a.taus[-1], 3.0)), 100)
            ax.loglog(tt, a.model(tt), "-", color=col, lw=1, alpha=0.8)
            N, B, K = a.value["N"], a.value["B"], a.value["K"]
            ax.loglog(tt, N / np.sqrt(tt), ":", color=col, lw=1)
            ax.loglog([1.0], [N], "s", color=col, mfc="none", ms=8)
            ax.loglog(tt, np.full_like(tt, BI_FACTOR * B), "--", color=col, lw=0.8)
            if a.status["K"] == "resolved":
                ax.loglog(tt, K * np.sqrt(tt / 3.0), "-.", color=col, lw=0.8)
                ax.loglog([3.0], [K], "^", color=col, mfc="none", ms=8)
        ax.axvline(res.tau_max_usable, color="k", lw=0.8, ls="--")
        ax.text(res.tau_max_usable, ax.get_ylim()[1], " T/9", va="top", fontsize=8)
        ax.set_xlabel("tau [s]")
        ax.set_ylabel(f"Allan deviation [{unit}]")
        ax.set_title(f"{sens}: dots ADEV, solid fit, dotted -1/2 (N, square at 1 s), dashed 0.664 B", fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title or f"Allan deviation {res.source} ({res.duration_s:.1f} s at {res.rate_hz:.0f} Hz)")
    fig.tight_layout()
    from ..io._common import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:          # the PNG appears whole or not at all
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


# ----------------------------------------------------------------------------------------
# simulation helpers (tests, planning)
# ----------------------------------------------------------------------------------------
def simulate_flicker(n: int, rate_hz: float, B: float, rng) -> np.ndarray:
    """Flicker (1/f) rate noise with bias-instability coefficient ``B``: two-sided PSD
    ``B^2 / (2 pi f)`` [1]_ from 1/(n dt) to Nyquist, made by spectral shaping of white noise.
    Its ADEV is flat at about ``0.664 B`` for taus between a few samples and T/10."""
    f = np.fft.rfftfreq(n, d=1.0 / rate_hz)
    psd1 = np.zeros_like(f)
    psd1[1:] = 2.0 * B**2 / (2.0 * math.pi * f[1:])       # one-sided
    z = (rng.normal(size=len(f)) + 1j * rng.normal(size=len(f))) / math.sqrt(2.0)
    X = z * np.sqrt(psd1 * rate_hz * n / 2.0)
    X[0] = 0.0
    if n % 2 == 0:
        X[-1] = X[-1].real * math.sqrt(2.0)
    return np.fft.irfft(X, n=n)


def simulate_gauss_markov(n: int, rate_hz: float, sigma: float, tc: float, rng) -> np.ndarray:
    """First-order Gauss-Markov sequence, stationary std ``sigma``, correlation time ``tc``."""
    phi = math.exp(-1.0 / (rate_hz * tc))
    q = sigma * math.sqrt(1.0 - phi**2)
    w = rng.normal(size=n) * q
    from scipy.signal import lfilter

    zi = np.array([phi * sigma * rng.normal()])
    return lfilter([1.0], [1.0, -phi], w, zi=zi)[0]


def gauss_markov_adev(taus, sigma: float, tc: float) -> np.ndarray:
    """Theoretical ADEV of a first-order Gauss-Markov process [2]_:
    ``sigma^2_A = (2 sigma^2 tc / tau) [1 - tc/(2 tau) (3 - 4 e^-tau/tc + e^-2tau/tc)]``."""
    t = np.asarray(taus, dtype=float)
    r = tc / t
    return np.sqrt(2.0 * sigma**2 * r * (1.0 - 0.5 * r * (3.0 - 4.0 * np.exp(-1 / r) + np.exp(-2 / r))))
