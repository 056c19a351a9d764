"""Scalar accuracy metrics of an :class:`~terranav.analysis.compare.ErrorSeries`
(METRICS.md): RMSE, max, CEP, attitude, the GNSS input, the KITTI-style relative
translation error, and :func:`metrics`, the one entry point that gathers them."""

from __future__ import annotations

import numpy as np

from ..core.types import GnssData, Trajectory
from ..core.units import RAD2DEG
from .compare import ErrorSeries, _max, _rms, compare_fixes, remove_constant_offset
from .nees_nis import _nees_metrics
from .outages import outage_metrics


#: KITTI odometry benchmark segment lengths [m]
KITTI_LENGTHS_M = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)


# --------------------------------------------------------------------------------------
# scalar metrics
# --------------------------------------------------------------------------------------
def position_metrics(errors: ErrorSeries) -> dict:
    """Horizontal and vertical position metrics.

    ``cep50_m`` / ``cep95_m`` are the 50th / 95th percentiles of ``e_h`` (numpy's default
    linear interpolation between order statistics).

    Returns
    -------
    dict
        ``horizontal_rmse_m``, ``horizontal_mean_m``, ``horizontal_max_m``, ``cep50_m``,
        ``cep95_m``, ``north_rmse_m``, ``east_rmse_m``, ``vertical_rmse_m``,
        ``vertical_max_m`` (max of ``|e_v|``), ``horizontal_error_final_m``.
    """
    e_h = errors.e_h
    return {
        "horizontal_rmse_m": _rms(e_h),
        "horizontal_mean_m": float(np.mean(e_h)),
        "horizontal_max_m": _max(e_h),
        "cep50_m": float(np.percentile(e_h, 50.0)),
        "cep95_m": float(np.percentile(e_h, 95.0)),
        "north_rmse_m": _rms(errors.ned[:, 0]),
        "east_rmse_m": _rms(errors.ned[:, 1]),
        "vertical_rmse_m": _rms(errors.e_v),
        "vertical_max_m": _max(np.abs(errors.e_v)),
        "horizontal_error_final_m": float(e_h[-1]),
    }


def attitude_metrics(errors: ErrorSeries) -> dict:
    """Velocity and attitude metrics (degrees in the keys that say so).

    Returns
    -------
    dict
        ``velocity_north/east/down_rmse_mps``, ``velocity_horizontal_rmse_mps``,
        ``roll/pitch/yaw_rmse_deg``, ``roll/pitch/yaw_max_deg`` (max of the absolute
        wrapped error). Empty when the series has no velocity or attitude.
    """
    out = {}
    if errors.vel is not None:
        for i, ax in enumerate(("north", "east", "down")):
            out[f"velocity_{ax}_rmse_mps"] = _rms(errors.vel[:, i])
        out["velocity_horizontal_rmse_mps"] = _rms(np.hypot(errors.vel[:, 0], errors.vel[:, 1]))
    if errors.att is not None:
        a = errors.att * RAD2DEG
        for i, ax in enumerate(("roll", "pitch", "yaw")):
            out[f"{ax}_rmse_deg"] = _rms(a[:, i])
        for i, ax in enumerate(("roll", "pitch", "yaw")):
            out[f"{ax}_max_deg"] = _max(np.abs(a[:, i]))
    return out


def gnss_metrics(gnss: GnssData, reference: Trajectory, lever_arm_b=None, lla0=None) -> dict:
    """The GNSS input accuracy: the same horizontal metrics for the fixes themselves.

    See :func:`compare_fixes` for the lever arm. Returns ``gnss_horizontal_rmse_m``,
    ``gnss_horizontal_max_m``, ``gnss_cep50_m``, ``gnss_cep95_m``, ``gnss_vertical_rmse_m``
    and ``gnss_fixes`` (number compared).
    """
    e = compare_fixes(gnss, reference, lever_arm_b, lla0=lla0)
    return {
        "gnss_horizontal_rmse_m": _rms(e.e_h),
        "gnss_horizontal_max_m": _max(e.e_h),
        "gnss_cep50_m": float(np.percentile(e.e_h, 50.0)),
        "gnss_cep95_m": float(np.percentile(e.e_h, 95.0)),
        "gnss_vertical_rmse_m": _rms(e.e_v),
        "gnss_fixes": int(len(e.t)),
    }


# --------------------------------------------------------------------------------------
# KITTI-style relative error
# --------------------------------------------------------------------------------------
def attitude_products(C_sol: np.ndarray, C_ref: np.ndarray) -> np.ndarray:
    """``M_k = C_sol,k C_ref,k^T`` per epoch (C = C_bn, (n, 3, 3)), written out (the relative
    errors of :func:`relative_translation_error` need only these, see there)."""
    M = np.empty_like(C_sol)
    for a in range(3):          # M[:, a, b] = sum_c C_sol[:, a, c] C_ref[:, b, c]
        M[:, a, :] = (C_sol[:, a, 0:1] * C_ref[:, :, 0] + C_sol[:, a, 1:2] * C_ref[:, :, 1]
                      + C_sol[:, a, 2:3] * C_ref[:, :, 2])
    return M


def segment_errors(ref_ned, sol_ned, M, Mf, i, j, L: float):
    """Translation error per metre and rotation error per metre [rad/m] of the segments
    ``(i, j)`` of length ``L`` from the positions and :func:`attitude_products` ``M``
    (``Mf``: ``M`` as (n, 9)); the method is explained in :func:`relative_translation_error`."""
    dr_ref = ref_ned[j] - ref_ned[i]
    dr_sol = sol_ned[j] - sol_ned[i]
    Mi = M[i]
    diff = dr_ref - (Mi[:, 0, :] * dr_sol[:, 0:1] + Mi[:, 1, :] * dr_sol[:, 1:2] + Mi[:, 2, :] * dr_sol[:, 2:3])
    te = np.sqrt(diff[:, 0] ** 2 + diff[:, 1] ** 2 + diff[:, 2] ** 2) / L
    Mj = M[j]

    def F(a, b):
        return Mi[:, a, 0] * Mj[:, b, 0] + Mi[:, a, 1] * Mj[:, b, 1] + Mi[:, a, 2] * Mj[:, b, 2]

    cos_a = (np.sum(Mf[i] * Mf[j], axis=1) - 1.0) / 2.0
    sx, sy, sz = F(2, 1) - F(1, 2), F(0, 2) - F(2, 0), F(1, 0) - F(0, 1)
    sin_a = 0.5 * np.sqrt(sx * sx + sy * sy + sz * sz)
    return te, np.arctan2(sin_a, cos_a) / L


def relative_translation_error(errors: ErrorSeries, lengths=KITTI_LENGTHS_M, step: int = 10) -> dict:
    """KITTI odometry-benchmark style relative translation (and rotation) error.

    Poses are those of the body (IMU) frame in the local tangent frame: rotation
    ``C_bn`` (from the attitude) and translation ``r_n`` (tangent-plane NED position),
    for the reference and for the solution interpolated to the reference's epochs.
    For every start frame ``i = 0, step, 2 step, ...`` and every segment length ``L``, the
    end frame ``j`` is the first epoch whose cumulative 3-D reference path length exceeds
    that of ``i`` by more than ``L`` (segments running past the end are skipped). The
    relative pose of a trajectory is ``T_i^-1 T_j``, i.e. rotation ``C_i^T C_j`` and
    translation ``dt = C_i^T (r_j - r_i)`` (expressed in the body frame at ``i``). The
    error pose ``(T_i^-1 T_j)_sol^-1 (T_i^-1 T_j)_ref`` has translation norm
    ``|dt_ref - dt_sol|`` and rotation angle ``angle(dC_sol^T dC_ref)``. Each segment
    contributes ``|dt_ref - dt_sol| / L``; the result is the mean over all segments.

    Parameters
    ----------
    errors : ErrorSeries
        From :func:`compare` (needs attitudes).
    lengths : sequence of float
        Segment lengths [m] (KITTI: 100..800).
    step : int
        Step between start frames (KITTI: 10).

    Returns
    -------
    dict
        ``relative_translation_error_percent`` (NaN when no segment fits),
        ``relative_rotation_error_deg_per_m``, ``relative_segments`` (count) and
        ``relative_translation_error_percent_by_length`` (``{length: percent}``, lengths
        with segments only).
    """
    if errors.q_sol is None or errors.q_ref is None:
        raise ValueError("relative error needs attitudes (an ErrorSeries from compare())")
    d = errors.path_length
    n = len(d)
    starts = np.arange(0, n, int(step))
    # Per epoch k, M_k = C_sol,k C_ref,k^T (C = C_bn). Then, for a segment (i, j),
    # |dt_ref - dt_sol| = |C_ref,i^T (dr_ref - M_i^T dr_sol)| = |dr_ref - M_i^T dr_sol|, and the
    # error rotation dC_sol^T dC_ref = C_sol,j^T (M_i M_j^T) C_sol,j is a conjugate of
    # F = M_i M_j^T: same angle (trace and |vee(F - F^T)| are invariant). One 3x3 product
    # per epoch and one per segment instead of five per segment.
    M = attitude_products(errors.C_bn_sol, errors.C_bn_ref)
    Mf = M.reshape(n, 9)
    t_err_all, r_err_all, by_len = [], [], {}
    for L in lengths:
        j = np.searchsorted(d, d[starts] + L, side="right")
        ok = j < n
        i = starts[ok]
        j = j[ok]
        if len(i) == 0:
            continue
        te, re = segment_errors(errors.ref_ned, errors.sol_ned, M, Mf, i, j, L)
        t_err_all.append(te)
        r_err_all.append(re)
        by_len[float(L)] = float(np.mean(te) * 100.0)
    if not t_err_all:
        return {"relative_translation_error_percent": float("nan"), "relative_rotation_error_deg_per_m": float("nan"),
                "relative_segments": 0, "relative_translation_error_percent_by_length": {}}
    te = np.concatenate(t_err_all)
    re = np.concatenate(r_err_all)
    return {"relative_translation_error_percent": float(np.mean(te) * 100.0),
            "relative_rotation_error_deg_per_m": float(np.mean(re) * RAD2DEG),
            "relative_segments": int(len(te)),
            "relative_translation_error_percent_by_length": by_len}


# --------------------------------------------------------------------------------------
# the one entry point
# --------------------------------------------------------------------------------------
def metrics(errors: ErrorSeries, *, outages=None, gnss: GnssData | None = None, reference: Trajectory | None = None,
            gnss_lever_arm_b=None, relative: bool = True, relative_lengths=KITTI_LENGTHS_M, relative_step: int = 10,
            offset_window=None, consistency: bool = True) -> dict:
    """All METRICS.md figures of one solution as a flat, JSON-ready dict.

    Parameters
    ----------
    errors : ErrorSeries
        From :func:`compare`.
    outages : sequence of (t0, t1), optional
        GNSS outages; adds ``outages`` and the outage summary keys (:func:`outage_metrics`).
    gnss, reference : optional
        Both given: adds the GNSS input metrics (:func:`gnss_metrics`, antenna lever arm
        ``gnss_lever_arm_b`` relative to the reference's point).
    relative : bool
        Add the KITTI-style relative error (:func:`relative_translation_error`).
    offset_window : (t0, t1), optional
        Add ``constant_offset_removed``: the position and outage metrics after removing the
        mean north/east error over this window (:func:`remove_constant_offset`).
    consistency : bool
        Add NEES statistics for the blocks with covariances (``nees_<block>_mean``, ``_dof``,
        ``_fraction_inside_95``: share of epochs inside the two-sided 95 % chi-square(3) bounds).

    Returns
    -------
    dict
        ``name``, ``epochs``, ``reference_epochs_dropped``, ``reference_epochs_outside``,
        ``solution_epochs_dropped``, ``t_start_s``, ``t_end_s``, ``duration_s``, ``distance_m``
        (3-D reference path length), ``horizontal_error_final_percent`` and the keys of
        :func:`position_metrics`, :func:`attitude_metrics` and the optional parts.
    """
    d = errors.path_length
    out = {"name": errors.name, "epochs": int(len(errors.t)),
           "reference_epochs_dropped": int(errors.n_reference_dropped),
           "reference_epochs_outside": int(errors.n_reference_outside),
           "solution_epochs_dropped": int(errors.n_solution_dropped),
           "t_start_s": float(errors.t[0]), "t_end_s": float(errors.t[-1]),
           "duration_s": float(errors.t[-1] - errors.t[0]), "distance_m": float(d[-1])}
    out.update(position_metrics(errors))
    out["horizontal_error_final_percent"] = (out["horizontal_error_final_m"] / d[-1] * 100.0 if d[-1] > 0
                                             else float("nan"))
    out.update(attitude_metrics(errors))
    if relative and errors.q_sol is not None:
        out.update(relative_translation_error(errors, relative_lengths, relative_step))
    if consistency:
        out.update(_nees_metrics(errors))
    if outages is not None:
        out.update(outage_metrics(errors, outages))
    if gnss is not None and reference is not None:
        out.update(gnss_metrics(gnss, reference, gnss_lever_arm_b, lla0=errors.lla0))
    if offset_window is not None:
        e2 = remove_constant_offset(errors, offset_window)
        sub = {"offset_north_m": float(e2.offset_ne[0]), "offset_east_m": float(e2.offset_ne[1]),
               "window_start_s": float(offset_window[0]), "window_end_s": float(offset_window[1])}
        pm = position_metrics(e2)
        for k in ("horizontal_rmse_m", "horizontal_max_m", "cep50_m", "cep95_m", "horizontal_error_final_m"):
            sub[k] = pm[k]
        if outages is not None:
            sub.update(outage_metrics(e2, outages))
        out["constant_offset_removed"] = sub
    return out
