"""Standstill (static-interval) detection from the IMU alone.

A sample is static when the moving variance of the specific force (and of the angular
rate, when given) over a window stays below a threshold: either ``threshold_factor``
times the quietest variance seen in the record or an absolute cap (``accel_std_max``,
``gyro_std_max``), whichever is lower. Runs shorter than ``min_duration_s`` are dropped.
Used by the alignment (levelling windows), by ZUPT/ZARU (``sensors._common.EventContext``)
and by the multi-position calibration (:mod:`terranav.estimation.calibration`, with looser
caps for bench recordings).
"""

from __future__ import annotations

import numpy as np

from .exceptions import InputError


def moving_variance(x, n: int) -> np.ndarray:
    """Centred moving variance of each column of ``x`` over ``n`` samples.

    Parameters
    ----------
    x : (N,) or (N, k) array_like
    n : int
        Window length in samples (made odd; clipped to ``N``).

    Returns
    -------
    ndarray, same shape as ``x``
        Population variance in the window centred on each sample (shrinking at the ends).
    """
    x = np.asarray(x, dtype=float)
    one_d = x.ndim == 1
    if one_d:
        x = x[:, None]
    n_s = len(x)
    n = int(max(1, min(n, n_s)))
    half = n // 2
    xc = x - x.mean(axis=0)             # reduces cancellation in E[x^2] - E[x]^2
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xc, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xc * xc, axis=0)])
    i = np.arange(n_s)
    lo = np.clip(i - half, 0, n_s)
    hi = np.clip(i + half + 1, 0, n_s)
    cnt = (hi - lo)[:, None]
    m1 = (c1[hi] - c1[lo]) / cnt
    m2 = (c2[hi] - c2[lo]) / cnt
    v = np.maximum(m2 - m1 * m1, 0.0)
    return v[:, 0] if one_d else v




def _runs(mask: np.ndarray) -> np.ndarray:
    """Index bounds ``[[i0, i1), ...]`` of the runs of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return edges.reshape(-1, 2)


def detect_static_intervals(t, accel, gyro=None, *, window_s: float = 1.0, min_duration_s: float = 2.0,
                            threshold_factor: float = 4.0, accel_std_max: float = 0.05,
                            gyro_std_max: float = 0.02, accel_var_threshold: float | None = None,
                            gyro_var_threshold: float | None = None) -> np.ndarray:
    """Find the static intervals of a continuous IMU recording.

    A sample is static when the centred moving variance (window ``window_s``) of the
    accelerometer, summed over the three axes, is below a threshold -- and the same for the gyro
    when it is given. Runs of static samples at least ``min_duration_s`` long are returned.

    The threshold, unless given, is ``threshold_factor`` times the noise floor (the 10th
    percentile of the moving variance, i.e. the quietest windows of the recording), but never
    more than ``3 * accel_std_max**2`` (``3 * gyro_std_max**2``): a recording that never rests
    (a moving car) thus yields no interval instead of calling its quietest motion "static".

    Parameters
    ----------
    t : (N,) array_like
        Time [s], increasing.
    accel : (N, 3) array_like
        Specific force [m/s^2].
    gyro : (N, 3) array_like, optional
        Angular rate [rad/s].
    window_s, min_duration_s : float
        Moving-variance window and minimum interval duration [s].
    threshold_factor : float
        Threshold as a multiple of the noise-floor variance.
    accel_std_max, gyro_std_max : float
        Absolute caps on the per-axis rms standard deviation [m/s^2, rad/s] of a static window.
    accel_var_threshold, gyro_var_threshold : float, optional
        Explicit thresholds on the summed moving variance [(m/s^2)^2, (rad/s)^2].

    Returns
    -------
    ndarray of int, shape (K, 2)
        ``[i0, i1)`` sample bounds of each static interval, in time order.
    """
    t = np.asarray(t, dtype=float)
    accel = np.asarray(accel, dtype=float)
    if accel.ndim != 2 or accel.shape[1] != 3 or len(accel) != len(t):
        raise InputError(f"accel must be (N, 3) like time ({len(t)}), got {accel.shape}", field="accel")
    if len(t) < 3:
        raise InputError(f"need at least 3 samples to detect static intervals, got {len(t)}")
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise InputError("time stamps are not increasing", field="time")
    n = max(3, int(round(window_s / dt)))

    def quiet(x, thr, cap):
        v = moving_variance(x, n).sum(axis=1)
        if thr is None:
            floor = max(float(np.percentile(v, 10.0)), 1e-14)
            thr = min(threshold_factor * floor, 3.0 * cap * cap)
        return v <= thr

    mask = quiet(accel, accel_var_threshold, accel_std_max)
    if gyro is not None:
        gyro = np.asarray(gyro, dtype=float)
        if gyro.shape != accel.shape:
            raise InputError(f"gyro shape {gyro.shape} differs from accel {accel.shape}", field="gyro")
        mask &= quiet(gyro, gyro_var_threshold, gyro_std_max)
    runs = _runs(mask)
    keep = [(i0, i1) for i0, i1 in runs if t[i1 - 1] - t[i0] + dt >= min_duration_s]
    return np.array(keep, dtype=int).reshape(-1, 2)


# ----------------------------------------------------------------------------------------
# statistics of static segments
# ----------------------------------------------------------------------------------------
