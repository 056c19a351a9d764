"""Accuracy of a navigation solution against a reference, exactly as defined in METRICS.md.

The flow is two steps:

1. :func:`compare` puts a solution on the reference's epochs and returns an
   :class:`ErrorSeries` (position, velocity and attitude errors plus the interpolated
   solution sigmas and covariances);
2. :func:`metrics` reduces an :class:`ErrorSeries` to a flat, JSON-ready ``dict``
   (RMSE, max, CEP50/95, attitude RMSE, outage metrics, KITTI-style relative
   translation error, NEES, the GNSS input RMSE and the constant-offset-removed variant).

Everything inside is SI and radians; only the keys of the metrics dict that end in
``_deg`` (or ``_deg_per_m``) carry degrees.

Definitions (METRICS.md)
------------------------
Epochs
    The reference's epochs inside the solution's time span ``[t_sol[0], t_sol[-1]]``.
    A reference epoch is dropped (and counted) when its time stamp is not greater than
    every earlier stamp, or when a time or position is not finite. Solution epochs are
    cleaned the same way (counted separately) before interpolation.
Interpolation
    Solution positions are mapped to the local tangent plane of the first valid reference
    epoch (:func:`terranav.core.earth.lla_to_local_ne`: north and east metres from the radii of
    curvature at that epoch, down = minus the height difference) and interpolated
    linearly, as are velocities and sigmas; attitude is interpolated by quaternion slerp.
Errors
    ``solution - reference``: north/east/down on the tangent plane, ``e_h = hypot(dN, dE)``,
    vertical ``e_v = h_sol - h_ref`` (up positive), NED velocity, and roll/pitch/yaw
    differences wrapped to (-pi, pi].

Covariance conventions (what a solution may carry)
--------------------------------------------------
``Trajectory.std`` (1 sigma, shape (N, 3)):
    ``"pos"`` north/east/down [m]; ``"vel"`` NED [m/s]; ``"att"`` the navigation-frame
    misalignment angles phi_N, phi_E, phi_D [rad] (the error-state filter's attitude
    block, as :meth:`terranav.engine.navigator.Solution.trajectory` writes it); ``"rpy"``
    roll/pitch/yaw sigmas [rad] when a solution states Euler-angle sigmas instead.
    Aliases accepted: ``pos_ned``/``position``, ``vel_ned``/``v_n``/``velocity``,
    ``phi``/``misalignment`` for ``att`` and ``euler`` for ``rpy``.
``Trajectory.extra`` (full covariances, shape (N, 3, 3)):
    ``"cov_pos"`` NED [m^2]; ``"cov_vel"`` NED [(m/s)^2]; ``"cov_att"`` covariance of the
    misalignment vector ``phi`` [rad^2]. A full covariance takes precedence over sigmas.

The misalignment error computed here is ``att_n = rotvec(C_bn_sol C_bn_ref^T)``, i.e.
``C_bn_sol = exp([att_n x]) C_bn_ref``; with the filter's ``C_bn_ins = (I - [phi x]) C_bn_true``
it is ``-phi``, which does not change the NEES. When only misalignment sigmas are given,
the roll/pitch/yaw sigmas shown in the attitude figure are their first-order image
``J P_phi J^T`` with ``J = W(roll, pitch)^-1 C_bn^T`` (W maps Euler-angle rates to body rates).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy import stats

from ..core.earth import lla_to_local_ne
from ..io._common import atomic_path
from ..core.rotation import (euler_to_dcm, euler_to_quat, quat_conj, quat_mult, quat_to_dcm, quat_to_euler, quat_to_rotvec, slerp,
                       wrap_angle)
from ..core.types import GnssData, Trajectory
from ..core.units import RAD2DEG  # kept as evaluate.RAD2DEG

__all__ = [
    "ErrorSeries", "FilterLog", "FilterLogBuilder", "StateHistory", "STATE_GROUPS", "KITTI_LENGTHS_M",
    "compare", "compare_fixes", "metrics", "position_metrics", "attitude_metrics", "gnss_metrics",
    "outage_metrics", "outage_schedule", "outage_intervals", "parse_outages", "relative_translation_error",
    "remove_constant_offset", "misalignment_to_euler_jacobian", "nees", "nis", "nis_summary",
    "innovation_neg2ll", "innovation_summary", "chi2_bounds", "average_nees",
    "write_metrics_json", "atomic_write", "to_jsonable", "increasing_mask",
]

#: KITTI odometry benchmark segment lengths [m]
KITTI_LENGTHS_M = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)

_STD_ALIASES = {
    "pos": ("pos", "pos_ned", "position"),
    "vel": ("vel", "vel_ned", "v_n", "velocity"),
    "att": ("att", "phi", "misalignment"),
    "rpy": ("rpy", "euler"),
}
_COV_KEYS = {"pos": "cov_pos", "vel": "cov_vel", "att": "cov_att"}


# --------------------------------------------------------------------------------------
# error series
# --------------------------------------------------------------------------------------
@dataclass
class ErrorSeries:
    """Errors of a solution at the reference's epochs (all SI, radians).

    Attributes
    ----------
    t : ndarray (M,)
        Reference epochs used [s].
    ned : ndarray (M, 3)
        Position error ``solution - reference`` on the local tangent plane [m] (N, E, D).
    e_h : ndarray (M,)
        Horizontal error ``hypot(dN, dE)`` [m].
    e_v : ndarray (M,)
        Vertical error ``h_sol - h_ref`` [m] (up positive).
    ref_ned, sol_ned : ndarray (M, 3)
        Reference and (interpolated) solution positions on the tangent plane [m].
    lla0 : ndarray (3,)
        Origin of the tangent plane (first valid reference epoch) [rad, rad, m].
    vel : ndarray (M, 3) or None
        NED velocity error [m/s].
    att : ndarray (M, 3) or None
        Roll, pitch, yaw errors wrapped to (-pi, pi] [rad].
    att_n : ndarray (M, 3) or None
        Navigation-frame misalignment ``phi = rotvec(C_bn_sol C_bn_ref^T)`` [rad].
    q_ref, q_sol : ndarray (M, 4) or None
        Attitude quaternions ``q_bn`` (scalar first) of reference and solution.
    std : dict
        Interpolated solution sigmas, keys ``"pos"``, ``"vel"``, ``"att"`` (misalignment) and
        ``"rpy"`` (Euler; derived from the misalignment when not given) (M, 3), when present.
    cov : dict
        Interpolated full covariances, keys ``"pos"``, ``"vel"``, ``"att"`` (M, 3, 3), when present.
    n_reference_dropped : int
        Reference epochs dropped for a non-increasing stamp or a non-finite value.
    n_reference_outside : int
        Valid reference epochs outside the solution's span.
    n_solution_dropped : int
        Solution epochs dropped for a non-increasing stamp or a non-finite value.
    name : str
        Label of the solution.
    offset_ne : ndarray (2,) or None
        The constant north/east offset removed by :func:`remove_constant_offset`, if any.
    """

    t: np.ndarray
    ned: np.ndarray
    e_h: np.ndarray
    e_v: np.ndarray
    ref_ned: np.ndarray
    sol_ned: np.ndarray
    lla0: np.ndarray
    vel: np.ndarray | None = None
    att: np.ndarray | None = None
    att_n: np.ndarray | None = None
    q_ref: np.ndarray | None = None
    q_sol: np.ndarray | None = None
    std: dict = field(default_factory=dict)
    cov: dict = field(default_factory=dict)
    n_reference_dropped: int = 0
    n_reference_outside: int = 0
    n_solution_dropped: int = 0
    name: str = "solution"
    offset_ne: np.ndarray | None = None

    def __len__(self):
        return len(self.t)

    @property
    def path_length(self) -> np.ndarray:
        """Cumulative 3-D path length of the reference along the epochs [m], shape (M,)."""
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.ref_ned, axis=0), axis=1))])

    @property
    def path_length_horizontal(self) -> np.ndarray:
        """Cumulative horizontal path length of the reference along the epochs [m]."""
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.ref_ned[:, :2], axis=0), axis=1))])


def increasing_mask(t) -> np.ndarray:
    """Mask of epochs whose finite stamp is greater than every earlier stamp.

    Parameters
    ----------
    t : array_like (N,)
        Time stamps.

    Returns
    -------
    ndarray of bool (N,)
        ``True`` for kept epochs. Duplicates and backward steps (and everything after a
        backward step up to the previous maximum) are ``False``; NaN stamps are ``False``.
    """
    t = np.asarray(t, dtype=float)
    keep = np.isfinite(t)
    if len(t) == 0:
        return keep
    run_max = np.fmax.accumulate(np.where(keep, t, -np.inf))
    keep[1:] &= t[1:] > run_max[:-1]
    return keep


def _std_lookup(traj: Trajectory, key: str):
    for alias in _STD_ALIASES[key]:
        v = traj.std.get(alias)
        if v is not None:
            v = np.asarray(v, dtype=float)
            if v.shape == (len(traj.t), 3):
                return v
    return None


def _valid_rows(traj: Trajectory) -> np.ndarray:
    ok = increasing_mask(traj.t)
    ok &= np.isfinite(traj.lla).all(axis=1)
    return ok


def _unwrap_lon(lla, lon0):
    lla = np.array(lla, dtype=float)
    lla[..., 1] = lon0 + wrap_angle(lla[..., 1] - lon0)
    return lla


def _interp_cols(t, tk, y):
    """Linear interpolation of every column (and trailing dims) of ``y`` at ``t``."""
    y = np.asarray(y, dtype=float)
    flat = y.reshape(len(tk), -1)
    out = np.empty((len(t), flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(t, tk, flat[:, j])
    return out.reshape((len(t),) + y.shape[1:])


def misalignment_to_euler_jacobian(rpy) -> np.ndarray:
    """``J = d(roll, pitch, yaw) / d(phi)`` for ``C_bn' = exp([phi x]) C_bn``, shape (N, 3, 3).

    ``J = W^-1 C_bn^T`` with ``W = [[1, 0, -sin p], [0, cos r, sin r cos p], [0, -sin r, cos r cos p]]``
    (body rates from Euler-angle rates, z-y-x); singular at pitch = +-90 deg.
    """
    rpy = np.atleast_2d(np.asarray(rpy, dtype=float))
    r, p = rpy[:, 0], rpy[:, 1]
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    Winv = np.zeros((len(rpy), 3, 3))
    # inverse of W in closed form
    Winv[:, 0, 0] = 1.0
    Winv[:, 0, 1] = sr * sp / cp
    Winv[:, 0, 2] = cr * sp / cp
    Winv[:, 1, 1] = cr
    Winv[:, 1, 2] = -sr
    Winv[:, 2, 1] = sr / cp
    Winv[:, 2, 2] = cr / cp
    C = euler_to_dcm(rpy)
    return Winv @ np.swapaxes(C, 1, 2)


def compare(solution: Trajectory, reference: Trajectory, lever_arm_b=None, *, lla0=None,
            name: str | None = None) -> ErrorSeries:
    """Errors of ``solution`` at the epochs of ``reference`` (METRICS.md).

    Parameters
    ----------
    solution : Trajectory
        Navigation solution (IMU position unless ``lever_arm_b`` is given).
    reference : Trajectory
        Reference trajectory; its epochs inside the solution's span are the evaluation epochs.
    lever_arm_b : array_like (3,), optional
        Position of the reference's point relative to the solution's point (IMU), body
        frame [m]. The solution position is moved to that point with the interpolated
        solution attitude: ``r = r_sol + C_bn_sol @ lever_arm_b``. Velocities are not
        lever-arm corrected (a trajectory carries no angular rate).
    lla0 : array_like (3,), optional
        Tangent-plane origin; default the first valid reference epoch.
    name : str, optional
        Label stored in the result (default ``solution.source``).

    Returns
    -------
    ErrorSeries
        ``vel`` is ``None`` unless every velocity (solution and reference) is finite, and the
        attitude fields are ``None`` unless every attitude is finite -- a solution without
        attitude (e.g. GNSS only) sets ``rpy`` to NaN.

    Raises
    ------
    ValueError
        Fewer than two valid solution epochs, or no reference epoch inside the solution's span.
    """
    sol_ok = _valid_rows(solution)
    ref_ok = _valid_rows(reference)
    n_sol_drop = int((~sol_ok).sum())
    n_ref_drop = int((~ref_ok).sum())
    if sol_ok.sum() < 2:
        raise ValueError(f"solution '{solution.source}' has fewer than two valid epochs")
    if not ref_ok.any():
        raise ValueError(f"reference '{reference.source}' has no valid epoch")
    ts = solution.t[sol_ok]
    ref_idx = np.flatnonzero(ref_ok)
    if lla0 is None:
        lla0 = reference.lla[ref_idx[0]]
    lla0 = np.asarray(lla0, dtype=float)
    tr_all = reference.t[ref_idx]
    inside = (tr_all >= ts[0]) & (tr_all <= ts[-1])
    n_outside = int((~inside).sum())
    if not inside.any():
        raise ValueError(f"no reference epoch inside the solution's span [{ts[0]!r}, {ts[-1]!r}]")
    ri = ref_idx[inside]
    t = reference.t[ri]

    ref_ned = lla_to_local_ne(_unwrap_lon(reference.lla[ri], lla0[1]), lla0)
    sol_ned_k = lla_to_local_ne(_unwrap_lon(solution.lla[sol_ok], lla0[1]), lla0)
    sol_ned = _interp_cols(t, ts, sol_ned_k)

    has_att = bool(np.isfinite(solution.rpy[sol_ok]).all() and np.isfinite(reference.rpy[ri]).all())
    has_vel = bool(np.isfinite(solution.v_n[sol_ok]).all() and np.isfinite(reference.v_n[ri]).all())
    q_sol = slerp(t, ts, euler_to_quat(solution.rpy[sol_ok])) if has_att else None
    q_ref = euler_to_quat(reference.rpy[ri]) if has_att else None
    if lever_arm_b is not None:
        if not has_att:
            raise ValueError("a lever arm needs the solution's attitude, which is not finite")
        lb = np.asarray(lever_arm_b, dtype=float).reshape(3)
        sol_ned = sol_ned + quat_to_dcm(q_sol) @ lb

    ned = sol_ned - ref_ned
    e_h = np.hypot(ned[:, 0], ned[:, 1])
    e_v = -ned[:, 2]
    vel = _interp_cols(t, ts, solution.v_n[sol_ok]) - reference.v_n[ri] if has_vel else None
    att = att_n = sol_rpy = None
    if has_att:
        sol_rpy = quat_to_euler(q_sol)
        att = wrap_angle(sol_rpy - reference.rpy[ri])
        att_n = quat_to_rotvec(quat_mult(q_sol, quat_conj(q_ref)))

    std = {}
    for key in _STD_ALIASES:
        v = _std_lookup(solution, key)
        if v is not None:
            std[key] = _interp_cols(t, ts, v[sol_ok])
    cov = {}
    for key, ekey in _COV_KEYS.items():
        v = solution.extra.get(ekey)
        if v is not None:
            v = np.asarray(v, dtype=float)
            if v.shape == (len(solution.t), 3, 3):
                c = _interp_cols(t, ts, v[sol_ok])
                cov[key] = 0.5 * (c + np.swapaxes(c, 1, 2))
    if not has_att:
        std.pop("att", None)
        std.pop("rpy", None)
        cov.pop("att", None)
    if not has_vel:
        std.pop("vel", None)
        cov.pop("vel", None)
    if "rpy" not in std and ("att" in cov or "att" in std):
        J = misalignment_to_euler_jacobian(sol_rpy)
        if "att" in cov:
            var = np.einsum("kij,kjl,kil->ki", J, cov["att"], J)
        else:                   # diagonal P_phi: diag(J P J^T)_i = sum_j J_ij^2 sigma_j^2
            s2 = std["att"] ** 2
            var = (J[:, :, 0] ** 2) * s2[:, 0:1] + (J[:, :, 1] ** 2) * s2[:, 1:2] + (J[:, :, 2] ** 2) * s2[:, 2:3]
        std["rpy"] = np.sqrt(np.maximum(var, 0.0))
    return ErrorSeries(t=t, ned=ned, e_h=e_h, e_v=e_v, ref_ned=ref_ned, sol_ned=sol_ned, lla0=lla0, vel=vel,
                       att=att, att_n=att_n, q_ref=q_ref, q_sol=q_sol, std=std, cov=cov,
                       n_reference_dropped=n_ref_drop, n_reference_outside=n_outside,
                       n_solution_dropped=n_sol_drop, name=name or solution.source)


def compare_fixes(gnss: GnssData, reference: Trajectory, lever_arm_b=None, *, lla0=None,
                  name: str = "GNSS input") -> ErrorSeries:
    """Position errors of GNSS fixes against the reference interpolated to the fix epochs.

    Parameters
    ----------
    gnss : GnssData
        Antenna fixes.
    reference : Trajectory
        Reference of the IMU (or of the point the metrics are stated for).
    lever_arm_b : array_like (3,), optional
        Antenna position relative to the reference's point, body frame [m]; removed with
        the interpolated reference attitude: ``r = r_ant - C_bn_ref @ lever_arm_b``.
    lla0 : array_like (3,), optional
        Tangent-plane origin; default the first valid reference epoch.
    name : str
        Label stored in the result.

    Returns
    -------
    ErrorSeries
        Position fields only (``vel``, ``att`` are ``None``). ``n_reference_outside``
        counts the fixes outside the reference's span; ``n_solution_dropped`` the fixes
        with a non-increasing stamp.
    """
    ref_ok = _valid_rows(reference)
    if ref_ok.sum() < 2:
        raise ValueError(f"reference '{reference.source}' has fewer than two valid epochs")
    tr = reference.t[ref_ok]
    if lla0 is None:
        lla0 = reference.lla[ref_ok][0]
    lla0 = np.asarray(lla0, dtype=float)
    fix_ok = increasing_mask(gnss.t) & np.isfinite(gnss.lla).all(axis=1)
    inside = fix_ok & (gnss.t >= tr[0]) & (gnss.t <= tr[-1])
    if not inside.any():
        raise ValueError("no GNSS fix inside the reference's span")
    t = gnss.t[inside]
    # only the reference epochs that bracket a fix enter the interpolation: convert those
    # (the same knots, so the same interpolated values, as converting all of them)
    k = np.clip(np.searchsorted(tr, t, side="right") - 1, 0, len(tr) - 2)
    rows = np.flatnonzero(ref_ok)[np.unique(np.concatenate([k, k + 1]))]
    tr = reference.t[rows]
    ref_ned = _interp_cols(t, tr, lla_to_local_ne(_unwrap_lon(reference.lla[rows], lla0[1]), lla0))
    ant = lla_to_local_ne(_unwrap_lon(gnss.lla[inside], lla0[1]), lla0)
    q_ref = slerp(t, tr, euler_to_quat(reference.rpy[rows]))
    if lever_arm_b is not None:
        ant = ant - quat_to_dcm(q_ref) @ np.asarray(lever_arm_b, dtype=float).reshape(3)
    ned = ant - ref_ned
    std = {}
    if gnss.std_ned is not None:
        std["pos"] = gnss.std_ned[inside]
    return ErrorSeries(t=t, ned=ned, e_h=np.hypot(ned[:, 0], ned[:, 1]), e_v=-ned[:, 2], ref_ned=ref_ned,
                       sol_ned=ant, lla0=lla0, q_ref=q_ref, std=std,
                       n_reference_dropped=int((~ref_ok).sum()),
                       n_reference_outside=int((fix_ok & ~inside).sum()),
                       n_solution_dropped=int((~fix_ok).sum()), name=name)


def remove_constant_offset(errors: ErrorSeries, window=None, vertical: bool = False) -> ErrorSeries:
    """Remove the mean north/east position error over ``window`` from every epoch.

    Used when the reference describes another point at an unknown but (over the run)
    nearly constant horizontal offset, e.g. comma2k19 whose reference is the camera.

    Parameters
    ----------
    errors : ErrorSeries
    window : (float, float), optional
        ``[t0, t1]`` over which the mean is estimated (inclusive); default all epochs.
    vertical : bool
        Also remove the mean vertical error.

    Returns
    -------
    ErrorSeries
        A copy with ``ned``, ``e_h``, ``e_v`` and ``sol_ned`` corrected and ``offset_ne`` set.
    """
    m = np.ones(len(errors.t), bool) if window is None else (errors.t >= window[0]) & (errors.t <= window[1])
    if not m.any():
        raise ValueError(f"no epoch inside the offset window {window}")
    off = np.zeros(3)
    off[:2] = errors.ned[m, :2].mean(axis=0)
    if vertical:
        off[2] = errors.ned[m, 2].mean()
    ned = errors.ned - off
    return replace(errors, ned=ned, e_h=np.hypot(ned[:, 0], ned[:, 1]), e_v=-ned[:, 2],
                   sol_ned=errors.sol_ned - off, offset_ne=off[:2].copy())


# --------------------------------------------------------------------------------------
# scalar metrics
# --------------------------------------------------------------------------------------
def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _max(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.max(x)) if x.size else float("nan")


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
# outages
# --------------------------------------------------------------------------------------
def outage_schedule(t_start: float, t_end: float, every: float = 180.0, length: float = 60.0,
                    first: float = 30.0) -> list[tuple[float, float]]:
    """Periodic GNSS outages: ``[t_start + first + k*every, ... + length]``.

    Only complete outages (ending at or before ``t_end``) are returned.

    Parameters
    ----------
    t_start, t_end : float
        Span of the data [s] (absolute, on the data's time base).
    every : float
        Period between outage starts [s].
    length : float
        Outage length [s].
    first : float
        Start of the first outage after ``t_start`` [s].

    Returns
    -------
    list of (t0, t1)
    """
    if not (every > 0 and length > 0 and first >= 0):
        raise ValueError(f"outage schedule needs every > 0, length > 0, first >= 0; got every={every}, "
                         f"length={length}, first={first}")
    if length > every:
        raise ValueError(f"outage length {length} s exceeds the period {every} s")
    from ..config import MAX_OUTAGE_INTERVALS

    span = t_end - t_start - first - length
    count = math.floor(span / every) + 1 if span >= -1e-9 and math.isfinite(span) else 0
    if count > MAX_OUTAGE_INTERVALS:
        raise ValueError(f"every={every:g} s gives {count} outages over {t_end - t_start:.0f} s; at most "
                         f"{MAX_OUTAGE_INTERVALS} (a longer period)")
    out = []
    k = 0
    while True:
        t0 = t_start + first + k * every
        if t0 + length > t_end + 1e-9:
            break
        out.append((float(t0), float(t0 + length)))
        k += 1
    return out


def outage_intervals(intervals, t_start: float = 0.0) -> list[tuple[float, float]]:
    """Explicit outages given as ``(start, length)`` pairs relative to ``t_start``.

    Parameters
    ----------
    intervals : sequence of (float, float)
        ``(start offset [s], length [s])``, e.g. ``[(30, 60)]`` for a 60 s outage 30 s
        after the start of the data.
    t_start : float
        Time of the start of the data on its own time base.

    Returns
    -------
    list of (t0, t1), sorted; overlapping outages raise ``ValueError``.
    """
    from ..config import MAX_OUTAGE_INTERVALS

    intervals = list(intervals)
    if len(intervals) > MAX_OUTAGE_INTERVALS:
        raise ValueError(f"{len(intervals)} outages; at most {MAX_OUTAGE_INTERVALS}")
    out = []
    for item in intervals:
        s, length = (float(v) for v in item)
        if not (math.isfinite(s) and math.isfinite(length)):
            raise ValueError(f"outage start and length must be finite, got {s}:{length}")
        if not length > 0:
            raise ValueError(f"outage length must be positive, got {length}")
        out.append((t_start + s, t_start + s + length))
    out.sort()
    for (a0, a1), (b0, _) in zip(out, out[1:]):
        if b0 < a1:
            raise ValueError(f"outages overlap: [{a0}, {a1}] and one starting at {b0}")
    return out


def parse_outages(spec: str, t_start: float, t_end: float) -> list[tuple[float, float]]:
    """Parse an outage specification string.

    ``"every=180,length=60,first=30"`` (periodic, any key may be omitted and takes the
    :func:`outage_schedule` default) or ``"30:60,200:90"`` (``start:length`` pairs
    relative to ``t_start``); an empty string gives no outage.
    """
    parsed = split_outage_spec(spec)
    if parsed is None:
        return []
    if isinstance(parsed, dict):
        return outage_schedule(t_start, t_end, **parsed)
    return outage_intervals(parsed, t_start)


def split_outage_spec(spec: str):
    """The parts of an outage specification string (:func:`parse_outages`), without
    times: ``None`` (no outage: empty or ``"none"``), a dict of the periodic keys given
    (``every``, ``length``, ``first``, floats) or a list of ``(start, length)`` pairs.
    Raises ``ValueError`` naming the part that is wrong."""
    spec = spec.strip()
    if not spec or spec.lower() == "none":
        return None
    if "=" in spec:
        kw = {}
        for part in spec.split(","):
            key, _, val = part.partition("=")
            key = key.strip()
            if key not in ("every", "length", "first"):
                raise ValueError(f"unknown outage key '{key}' (expected every, length, first)")
            try:
                kw[key] = float(val)
            except ValueError:
                raise ValueError(f"outage {key}: '{val}' is not a number") from None
        return kw
    pairs = []
    for part in spec.split(","):
        a, sep, b = part.partition(":")
        if not sep:
            raise ValueError(f"outage '{part}': expected start:length")
        try:
            pairs.append((float(a), float(b)))
        except ValueError:
            raise ValueError(f"outage '{part}': start and length must be numbers") from None
    return pairs


def _interp_point(t, tk, y):
    return np.array([np.interp(t, tk, y[:, j]) for j in range(y.shape[1])])


def outage_metrics(errors: ErrorSeries, outages) -> dict:
    """Per-outage metrics and their RMS (METRICS.md).

    For each outage ``[t0, t1]`` (``t1 = t0 + L``):

    * ``distance_m``: horizontal reference path length over the outage, the reference
      interpolated linearly at ``t0`` and ``t1`` (the boundaries) when they fall between epochs;
    * ``horizontal_error_end_m``: ``e_h`` at the last epoch ``<= t1``;
    * ``horizontal_error_max_m``: max ``e_h`` over the epochs in ``[t0, t1]``;
    * ``percent``: max / distance * 100;
    * ``covered``: whether the compared epochs span the whole outage (else the figures are
      over the covered part only).

    Returns
    -------
    dict
        ``outages`` (list of dicts with ``start_s``, ``length_s``, ``end_s`` and the above),
        ``outage_horizontal_error_max_rms_m`` (RMS over outages of the per-outage maxima),
        ``outage_horizontal_error_end_rms_m``, ``outage_percent_mean`` and ``outage_percent_max``
        (NaN when no outage has an epoch).
    """
    t = errors.t
    rows = []
    for t0, t1 in outages:
        t0 = float(t0)
        t1 = float(t1)
        m = (t >= t0) & (t <= t1)
        row = {"start_s": t0, "length_s": t1 - t0, "end_s": t1}
        if not m.any():
            row.update(distance_m=float("nan"), horizontal_error_end_m=float("nan"),
                       horizontal_error_max_m=float("nan"), percent=float("nan"), covered=False)
            rows.append(row)
            continue
        pts = errors.ref_ned[m, :2]
        if t[0] < t0 < t[m][0]:
            pts = np.vstack([_interp_point(t0, t, errors.ref_ned[:, :2]), pts])
        if t[m][-1] < t1 < t[-1]:
            pts = np.vstack([pts, _interp_point(t1, t, errors.ref_ned[:, :2])])
        dist = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        eh = errors.e_h[m]
        emax = float(eh.max())
        row.update(distance_m=dist, horizontal_error_end_m=float(eh[-1]), horizontal_error_max_m=emax,
                   percent=emax / dist * 100.0 if dist > 0 else float("nan"),
                   covered=bool(t[0] <= t0 and t[-1] >= t1))
        rows.append(row)
    maxima = np.array([r["horizontal_error_max_m"] for r in rows], dtype=float)
    ends = np.array([r["horizontal_error_end_m"] for r in rows], dtype=float)
    pct = np.array([r["percent"] for r in rows], dtype=float)
    ok = np.isfinite(maxima)
    okp = np.isfinite(pct)
    return {
        "outages": rows,
        "outage_horizontal_error_max_rms_m": _rms(maxima[ok]),
        "outage_horizontal_error_end_rms_m": _rms(ends[ok]),
        "outage_percent_mean": float(np.mean(pct[okp])) if okp.any() else float("nan"),
        "outage_percent_max": float(np.max(pct[okp])) if okp.any() else float("nan"),
    }


# --------------------------------------------------------------------------------------
# KITTI-style relative error
# --------------------------------------------------------------------------------------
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
    C_sol, C_ref = quat_to_dcm(errors.q_sol), quat_to_dcm(errors.q_ref)
    M = np.empty_like(C_sol)
    for a in range(3):          # M[:, a, b] = sum_c C_sol[:, a, c] C_ref[:, b, c], written out
        M[:, a, :] = (C_sol[:, a, 0:1] * C_ref[:, :, 0] + C_sol[:, a, 1:2] * C_ref[:, :, 1]
                      + C_sol[:, a, 2:3] * C_ref[:, :, 2])
    Mf = M.reshape(n, 9)
    t_err_all, r_err_all, by_len = [], [], {}
    for L in lengths:
        j = np.searchsorted(d, d[starts] + L, side="right")
        ok = j < n
        i = starts[ok]
        j = j[ok]
        if len(i) == 0:
            continue
        dr_ref = errors.ref_ned[j] - errors.ref_ned[i]
        dr_sol = errors.sol_ned[j] - errors.sol_ned[i]
        Mi = M[i]
        diff = dr_ref - (Mi[:, 0, :] * dr_sol[:, 0:1] + Mi[:, 1, :] * dr_sol[:, 1:2] + Mi[:, 2, :] * dr_sol[:, 2:3])
        te = np.sqrt(diff[:, 0] ** 2 + diff[:, 1] ** 2 + diff[:, 2] ** 2) / L
        Mj = M[j]
        F = lambda a, b: (Mi[:, a, 0] * Mj[:, b, 0] + Mi[:, a, 1] * Mj[:, b, 1]  # noqa: E731
                          + Mi[:, a, 2] * Mj[:, b, 2])
        cos_a = (np.sum(Mf[i] * Mf[j], axis=1) - 1.0) / 2.0
        sx, sy, sz = F(2, 1) - F(1, 2), F(0, 2) - F(2, 0), F(1, 0) - F(0, 1)
        sin_a = 0.5 * np.sqrt(sx * sx + sy * sy + sz * sz)
        re = np.arctan2(sin_a, cos_a) / L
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
# consistency: NEES and NIS
# --------------------------------------------------------------------------------------
def chi2_bounds(dof: int, n: int = 1, alpha: float = 0.05) -> tuple[float, float]:
    """Two-sided ``1 - alpha`` bounds of the mean of ``n`` independent chi-square(``dof``) values.

    ``n * mean ~ chi2(n * dof)``, so the bounds are ``chi2.ppf([alpha/2, 1-alpha/2], n*dof) / n``.
    Use ``n`` = number of Monte Carlo runs for an ensemble-averaged NEES at one epoch.
    """
    lo, hi = stats.chi2.ppf([alpha / 2.0, 1.0 - alpha / 2.0], int(n) * int(dof))
    return float(lo) / n, float(hi) / n


def _quad_form(e, P=None, sigma=None):
    """``e^T P^-1 e`` per row with full ``P`` (K, m, m) or sigmas (K, m); NaN components ignored
    in the diagonal case."""
    e = np.asarray(e, dtype=float)
    if P is not None:
        P = np.asarray(P, dtype=float)
        x = np.linalg.solve(P, e[..., None])[..., 0]
        return np.einsum("ki,ki->k", e, x)
    s = np.asarray(sigma, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (e / s) ** 2
    return np.nansum(z, axis=1)


def nees(errors: ErrorSeries, block: str = "pos", diagonal: bool = False) -> np.ndarray:
    """Normalized estimation error squared per epoch for one 3-state block,
    ``e^T P^-1 e`` (METRICS.md).

    Parameters
    ----------
    errors : ErrorSeries
    block : {"pos", "vel", "att"}
        Position (NED error, ``cov_pos`` or ``std["pos"]``), velocity (NED, ``cov_vel`` or
        ``std["vel"]``) or attitude: with ``cov_att`` or misalignment sigmas ``std["att"]``
        the navigation-frame misalignment ``att_n`` is used, with only Euler sigmas
        ``std["rpy"]`` the wrapped Euler errors.
        The full 3x3 block ``P`` is used whenever the solution carried it (trajectory
        extras ``cov_pos``/``cov_vel``/``cov_att``: a :class:`terranav.engine.navigator.Solution`
        run with ``FilterConfig.output_cov_blocks``); otherwise the per-state sigmas
        (``sum_i (e_i / sigma_i)^2``, which ignores the correlations: same mean, larger
        spread when the components are correlated).
    diagonal : bool
        Use the sigmas even when the full block is present (for comparison).

    Returns
    -------
    ndarray (M,)

    Raises
    ------
    ValueError
        When the solution carried no covariance for the block.
    """
    if block == "pos":
        e, P, s = errors.ned, errors.cov.get("pos"), errors.std.get("pos")
    elif block == "vel":
        e, P, s = errors.vel, errors.cov.get("vel"), errors.std.get("vel")
    elif block == "att":
        if "att" in errors.cov:
            e, P, s = errors.att_n, errors.cov["att"], None
        elif "att" in errors.std:
            e, P, s = errors.att_n, None, errors.std["att"]
        else:
            e, P, s = errors.att, None, errors.std.get("rpy")
    else:
        raise ValueError(f"unknown NEES block '{block}' (expected pos, vel, att)")
    if diagonal and P is not None:
        s = errors.std.get(block)
        P = None
    if e is None or (P is None and s is None):
        raise ValueError(f"no covariance for NEES block '{block}'")
    return _quad_form(e, P, s)


def average_nees(runs) -> np.ndarray:
    """Ensemble average over Monte Carlo runs of per-epoch NEES arrays (same epochs), shape (M,).

    Compare with :func:`chi2_bounds` ``(dof, n=len(runs))``.
    """
    a = np.vstack([np.asarray(r, dtype=float) for r in runs])
    return a.mean(axis=0)


def _nees_metrics(errors: ErrorSeries, alpha: float = 0.05) -> dict:
    out = {}
    for block in ("pos", "vel", "att"):
        try:
            v = nees(errors, block)
        except ValueError:
            continue
        v = v[np.isfinite(v)]
        if not len(v):
            continue
        lo, hi = chi2_bounds(3, 1, alpha)
        out[f"nees_{block}_mean"] = float(np.mean(v))
        out[f"nees_{block}_dof"] = 3
        out[f"nees_{block}_fraction_inside_95"] = float(np.mean((v >= lo) & (v <= hi)))
    return out


def nis(innovation, S) -> np.ndarray:
    """Normalized innovation squared ``nu^T S^-1 nu`` per record.

    Parameters
    ----------
    innovation : array_like (K, m)
        Innovations (NaN-padded components are ignored when ``S`` is a diagonal).
    S : array_like (K, m) or (K, m, m)
        Innovation covariance diagonal or full matrices.
    """
    nu = np.atleast_2d(np.asarray(innovation, dtype=float))
    S = np.asarray(S, dtype=float)
    if S.ndim == 3:
        return _quad_form(nu, P=S)
    return _quad_form(nu, sigma=np.sqrt(np.atleast_2d(S)))


# --------------------------------------------------------------------------------------
# filter logs
# --------------------------------------------------------------------------------------
@dataclass
class StateHistory:
    """History of one estimated state group, e.g. gyro biases or the odometer scale factor.

    Attributes
    ----------
    t : ndarray (K,)
        Times [s].
    value : ndarray (K, n)
        Estimates in SI units (a 1-D array is taken as one component).
    std : ndarray (K, n) or None
        1-sigma.
    unit : str
        SI unit of ``value``: ``"rad/s"`` (displayed in deg/h), ``"m/s^2"`` (mg), ``"rad"``
        (deg), ``"1"`` (dimensionless, displayed in %), ``"m"``, ``"m/s"`` or anything else
        (shown as is).
    labels : list of str or None
        Component names, e.g. ``["x", "y", "z"]``.
    """

    t: np.ndarray
    value: np.ndarray
    std: np.ndarray | None = None
    unit: str = ""
    labels: list | None = None

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.value = np.asarray(self.value, dtype=float)
        if self.value.ndim == 1:
            self.value = self.value[:, None]
        if self.std is not None:
            self.std = np.asarray(self.std, dtype=float).reshape(self.value.shape)
        if len(self.value) != len(self.t):
            raise ValueError(f"state history: {len(self.value)} values for {len(self.t)} times")
        if self.labels is None:
            n = self.value.shape[1]
            self.labels = ["x", "y", "z"][:n] if n <= 3 and n > 1 else [str(k) for k in range(n)]


@dataclass
class FilterLog:
    """What a filter did: every measurement update and the history of its sensor-error states.

    Innovation records are flat arrays, one row per update (any measurement type):

    Attributes
    ----------
    t : ndarray (K,)
        Update times [s].
    kind : ndarray (K,) of str
        Measurement type, e.g. ``"gnss_pos"``, ``"gnss_vel"``, ``"odometer"``, ``"nhc"``, ``"zupt"``.
    innovation : ndarray (K, m)
        Innovation ``z - h(x)`` (SI); rows of types with fewer than ``m`` components are NaN-padded.
    innovation_var : ndarray (K, m)
        Diagonal of the innovation covariance ``S`` (same padding).
    nis : ndarray (K,)
        ``nu^T S^-1 nu`` with the full ``S`` (the filter's value; NaN when not computed).
    accepted : ndarray (K,) of bool
        ``False`` when the update was rejected (gating).
    labels : dict
        Optional component names per type, e.g. ``{"gnss_pos": ["N", "E", "D"]}``.
    states : dict of str -> StateHistory
        E.g. ``{"gyro_bias": ..., "accel_bias": ..., "odometer_scale": ..., "mounting": ...}``.
    name : str
        Label (the solution it belongs to).
    """

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=str))
    innovation: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))
    innovation_var: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))
    nis: np.ndarray = field(default_factory=lambda: np.zeros(0))
    accepted: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    labels: dict = field(default_factory=dict)
    states: dict = field(default_factory=dict)
    name: str = ""

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.kind = np.asarray(self.kind, dtype=str)
        self.innovation = np.asarray(self.innovation, dtype=float)
        self.innovation_var = np.asarray(self.innovation_var, dtype=float)
        if self.innovation.ndim == 1:
            self.innovation = self.innovation[:, None]
        if self.innovation_var.ndim == 1:
            self.innovation_var = self.innovation_var[:, None]
        self.nis = np.asarray(self.nis, dtype=float)
        self.accepted = np.asarray(self.accepted, dtype=bool)
        k = len(self.t)
        for name in ("kind", "innovation", "innovation_var", "nis", "accepted"):
            if len(getattr(self, name)) != k:
                raise ValueError(f"FilterLog.{name} has {len(getattr(self, name))} rows, t has {k}")
        if self.innovation.shape != self.innovation_var.shape:
            raise ValueError(f"FilterLog innovation {self.innovation.shape} and innovation_var "
                             f"{self.innovation_var.shape} differ")

    @classmethod
    def from_update_log(cls, updates, name: str = "", event_names=None, labels=None) -> "FilterLog":
        """Build a :class:`FilterLog` from the navigator's ``UpdateLog`` (duck-typed).

        Reads ``t``, ``kind`` (integer codes mapped through ``event_names``, default the
        filter's ``EVENT_NAMES``; strings are kept), ``innovation``, ``innovation_var``,
        ``nis``, ``accepted`` and, when present, ``estimates``/``std``/``names``: the
        non-navigation states are grouped by name prefix with :data:`STATE_GROUPS`
        (``bg_x`` -> ``gyro_bias`` component ``x`` in rad/s, ``odo_scale`` ->
        ``odometer_scale``, ``mount_pitch`` -> ``mounting`` ...); ``dr``/``dv``/``phi``
        (reset to zero in closed loop) are left out.
        """
        return _from_update_log(cls, updates, name, event_names, labels)

    @property
    def types(self) -> list[str]:
        """Measurement types in order of first appearance."""
        _, idx = np.unique(self.kind, return_index=True)
        return [str(self.kind[i]) for i in sorted(idx)]

    def of_type(self, kind: str) -> dict:
        """Records of one type: ``t``, ``innovation`` and ``innovation_var`` (K_type, dim),
        ``nis``, ``accepted``, ``dim``, ``labels``."""
        m = self.kind == kind
        nu = self.innovation[m]
        dim = int(np.max(np.sum(np.isfinite(nu), axis=1))) if m.any() else 0
        labels = self.labels.get(kind) or [str(i) for i in range(dim)]
        return {"t": self.t[m], "innovation": nu[:, :dim], "innovation_var": self.innovation_var[m][:, :dim],
                "nis": self.nis[m], "accepted": self.accepted[m], "dim": dim, "labels": list(labels)}


#: state-name prefix -> (group name, SI unit) for :meth:`FilterLog.from_update_log`
STATE_GROUPS = {
    "bg": ("gyro_bias", "rad/s"), "ba": ("accel_bias", "m/s^2"),
    "sg": ("gyro_scale", "1"), "sa": ("accel_scale", "1"),
    "time": ("time_offset", "s"), "odo": ("odometer_scale", "1"), "mount": ("mounting", "rad"),
}
_NAV_PREFIXES = ("dr", "dv", "phi")
_DEFAULT_LABELS = {"gnss_pos": ["N", "E", "D"], "gnss_vel": ["vN", "vE", "vD"]}


def _event_names():
    from ..sensors import EVENT_NAMES    # the registry alone: no numba

    return tuple(EVENT_NAMES)


def _from_update_log(cls, updates, name="", event_names=None, labels=None):
    kind = np.asarray(updates.kind)
    if kind.dtype.kind in "iu":
        names = tuple(event_names) if event_names is not None else _event_names()
        kind = np.array([names[int(k)] if 0 <= int(k) < len(names) else f"type{int(k)}" for k in kind], dtype=str)
    states = {}
    est = getattr(updates, "estimates", None)
    sd = getattr(updates, "std", None)
    state_names = list(getattr(updates, "names", []) or [])
    if est is not None and state_names:
        est = np.asarray(est, dtype=float)
        sd = None if sd is None else np.asarray(sd, dtype=float)
        groups = {}
        for j, sname in enumerate(state_names):
            prefix, _, suffix = sname.partition("_")
            if prefix in _NAV_PREFIXES or j >= est.shape[1]:
                continue
            gname, unit = STATE_GROUPS.get(prefix, (sname, ""))
            groups.setdefault(gname, (unit, [], []))[1].append(j)
            groups[gname][2].append(suffix or sname)
        t = np.asarray(updates.t, dtype=float)
        for gname, (unit, cols, labs) in groups.items():
            states[gname] = StateHistory(t, est[:, cols], None if sd is None else sd[:, cols], unit, labs)
    lab = dict(_DEFAULT_LABELS)
    lab.update(labels or {})
    return cls(t=updates.t, kind=kind, innovation=updates.innovation, innovation_var=updates.innovation_var,
               nis=updates.nis, accepted=updates.accepted, labels=lab, states=states, name=name)


class FilterLogBuilder:
    """Collects innovation records one update at a time and builds a :class:`FilterLog`.

    Examples
    --------
    >>> b = FilterLogBuilder()
    >>> b.add_innovation(1.0, "gnss_pos", [0.1, -0.2, 0.3], [1.0, 1.0, 4.0], nis=0.075, accepted=True)
    >>> log = b.build(states={})
    """

    def __init__(self, name: str = ""):
        self.name = name
        self._rows = []

    def add_innovation(self, t, kind, innovation, innovation_var, nis=float("nan"), accepted=True):
        """Record one update (``innovation_var`` is the diagonal of S; a full S may be passed)."""
        nu = np.atleast_1d(np.asarray(innovation, dtype=float))
        s = np.asarray(innovation_var, dtype=float)
        if s.ndim == 2:
            if not np.isfinite(nis):
                nis = float(nu @ np.linalg.solve(s, nu))
            s = np.diag(s)
        self._rows.append((float(t), str(kind), nu, np.atleast_1d(s), float(nis), bool(accepted)))

    def build(self, states=None, labels=None) -> FilterLog:
        """The collected records as a :class:`FilterLog` (NaN-padded to the widest type)."""
        k = len(self._rows)
        m = max((len(r[2]) for r in self._rows), default=1)
        nu = np.full((k, m), np.nan)
        s = np.full((k, m), np.nan)
        for i, r in enumerate(self._rows):
            nu[i, :len(r[2])] = r[2]
            s[i, :len(r[3])] = r[3]
        return FilterLog(t=np.array([r[0] for r in self._rows], dtype=float),
                         kind=np.array([r[1] for r in self._rows], dtype=str) if k else np.zeros(0, dtype=str),
                         innovation=nu, innovation_var=s, nis=np.array([r[4] for r in self._rows], dtype=float),
                         accepted=np.array([r[5] for r in self._rows], dtype=bool), labels=dict(labels or {}),
                         states=dict(states or {}), name=self.name)


def innovation_neg2ll(nis, innovation_var) -> tuple[float, int]:
    """-2 log-likelihood of a filter's innovations, without the constant:
    ``sum_k (NIS_k + ln det S_k)``, ``det S`` from the diagonal of ``S`` (the innovation
    covariance of position/velocity fixes is close to diagonal in NED).

    Rows with a non-finite NIS are left out; NaN-padded components count 1 in ``det S``.
    The innovations of a Kalman filter are independent Gaussians with covariance ``S``
    when its model is right, so this is the likelihood of the measurements given the
    filter's model (prediction-error decomposition): lower is better supported by the
    data, with no reference needed [1]_. Compare runs over the same measurements.

    Returns
    -------
    (value, number of rows used)

    References
    ----------
    .. [1] F. C. Schweppe, "Evaluation of likelihood functions for Gaussian signals",
           IEEE Trans. Information Theory 11(1), 61-70, 1965.
    """
    s = np.asarray(innovation_var, dtype=float)
    v = np.asarray(nis, dtype=float)
    if s.ndim == 1:
        s = s[:, None]
    logdet = np.nansum(np.log(np.where(np.isfinite(s) & (s > 0), s, 1.0)), axis=1)
    ok = np.isfinite(v)
    return float(np.sum(v[ok] + logdet[ok])), int(ok.sum())


def innovation_summary(log: FilterLog, alpha: float = 0.05) -> dict:
    """The filter's self-assessment from its innovations alone (no reference needed):
    ``{"neg2ll", "neg2ll_gnss", "updates", "by_type": nis_summary(log)}`` with the
    -2 log-likelihood of :func:`innovation_neg2ll` over every processed update, accepted
    or not, and over the GNSS updates only (the score ``terranav tune`` minimizes by
    default, :mod:`terranav.estimation.tuning`)."""
    val, n = innovation_neg2ll(log.nis, log.innovation_var)
    by_type = nis_summary(log, alpha)
    gnss = sum(by_type[k]["neg2ll"] for k in ("gnss_pos", "gnss_vel") if k in by_type)
    return {"neg2ll": val, "neg2ll_gnss": float(gnss), "updates": n, "by_type": by_type}


def nis_summary(log: FilterLog, alpha: float = 0.05) -> dict:
    """NIS statistics per measurement type.

    The NIS is the log's value, or recomputed from the innovation and the diagonal of S
    where the log has NaN. Means and the in-bounds fraction use accepted updates only;
    ``neg2ll`` (:func:`innovation_neg2ll`) uses every update of the type.

    Returns
    -------
    dict
        ``{kind: {"updates", "accepted", "rejected", "dof", "nis_mean", "nis_mean_expected",
        "fraction_inside_95", "neg2ll"}}``.
    """
    out = {}
    for kind in log.types:
        r = log.of_type(kind)
        v = r["nis"].copy()
        miss = ~np.isfinite(v)
        if miss.any() and r["dim"]:
            v[miss] = nis(r["innovation"][miss], r["innovation_var"][miss])
        acc = r["accepted"]
        va = v[acc]
        lo, hi = chi2_bounds(max(r["dim"], 1), 1, alpha)
        out[kind] = {"updates": int(len(v)), "accepted": int(acc.sum()), "rejected": int((~acc).sum()),
                     "dof": int(r["dim"]), "nis_mean": float(np.mean(va)) if len(va) else float("nan"),
                     "nis_mean_expected": float(r["dim"]),
                     "fraction_inside_95": float(np.mean((va >= lo) & (va <= hi))) if len(va) else float("nan"),
                     "neg2ll": innovation_neg2ll(v, r["innovation_var"])[0]}
    return out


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


# --------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------
def to_jsonable(obj):
    """Recursively convert numpy types to Python ones and non-finite floats to ``None``."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def atomic_write(path, data) -> Path:
    """Write ``data`` (``bytes`` or ``str``, UTF-8) to ``path`` atomically (temporary file
    in the same folder, then ``os.replace``; see :func:`terranav.io.atomic_path`); parent
    directories are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return path


def write_metrics_json(path, metrics_dict: dict) -> Path:
    """Write a metrics dict as strict JSON (NaN -> ``null``), atomically."""
    text = json.dumps(to_jsonable(metrics_dict), indent=2, allow_nan=False, sort_keys=False)
    return atomic_write(path, text + "\n")
