"""Solution against reference (METRICS.md: epochs, interpolation, errors): :func:`compare`
puts a solution on the reference's epochs and returns an :class:`ErrorSeries`.

See :mod:`terranav.analysis.evaluate` for the definitions and conventions."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from ..core.earth import lla_to_local_ne
from ..core.rotation import (euler_to_dcm, euler_to_quat, quat_conj, quat_mult, quat_to_dcm, quat_to_euler,
                             quat_to_rotvec, slerp, wrap_angle)
from ..core.types import GnssData, Trajectory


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

    @cached_property
    def C_bn_sol(self) -> np.ndarray | None:
        """DCMs ``C_bn`` of ``q_sol`` (M, 3, 3), computed once (None without attitude)."""
        return None if self.q_sol is None else quat_to_dcm(self.q_sol)

    @cached_property
    def C_bn_ref(self) -> np.ndarray | None:
        """DCMs ``C_bn`` of ``q_ref`` (M, 3, 3), computed once (None without attitude)."""
        return None if self.q_ref is None else quat_to_dcm(self.q_ref)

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


def misalignment_to_euler_jacobian(rpy, C_bn=None) -> np.ndarray:
    """``J = d(roll, pitch, yaw) / d(phi)`` for ``C_bn' = exp([phi x]) C_bn``, shape (N, 3, 3).

    ``J = W^-1 C_bn^T`` with ``W = [[1, 0, -sin p], [0, cos r, sin r cos p], [0, -sin r, cos r cos p]]``
    (body rates from Euler-angle rates, z-y-x); singular at pitch = +-90 deg. ``C_bn``
    (N, 3, 3): the DCMs of ``rpy`` when the caller has them (else computed from ``rpy``).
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
    C = euler_to_dcm(rpy) if C_bn is None else np.asarray(C_bn, dtype=float)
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
        raise ValueError(f"no reference epoch inside the solution's span [{float(ts[0])!r}, {float(ts[-1])!r}]")
    ri = ref_idx[inside]
    t = reference.t[ri]

    # the reference epochs are the solution's (a reference at every IMU epoch): interpolation
    # at a knot is the knot's value, so it is skipped (the same values; slerp to 1e-16)
    same = len(t) == len(ts) and bool(np.array_equal(t, ts))

    def at_ref(y):
        return np.asarray(y, dtype=float) if same else _interp_cols(t, ts, y)

    ref_ned = lla_to_local_ne(_unwrap_lon(reference.lla[ri], lla0[1]), lla0)
    sol_ned = at_ref(lla_to_local_ne(_unwrap_lon(solution.lla[sol_ok], lla0[1]), lla0))

    has_att = bool(np.isfinite(solution.rpy[sol_ok]).all() and np.isfinite(reference.rpy[ri]).all())
    has_vel = bool(np.isfinite(solution.v_n[sol_ok]).all() and np.isfinite(reference.v_n[ri]).all())
    q_sol = None
    if has_att:
        if same:
            q_sol = euler_to_quat(solution.rpy[sol_ok])
        else:
            # only the solution epochs that bracket a reference epoch enter the interpolation: the
            # same slerp on each interval, without converting every solution epoch (a 100 Hz
            # solution against a 10 Hz reference: a fifth of them)
            k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
            keys = np.unique(np.concatenate([k, k + 1]))
            q_sol = slerp(t, ts[keys], euler_to_quat(solution.rpy[sol_ok][keys]))
    q_ref = euler_to_quat(reference.rpy[ri]) if has_att else None
    C_sol = quat_to_dcm(q_sol) if has_att else None
    if lever_arm_b is not None:
        if not has_att:
            raise ValueError("a lever arm needs the solution's attitude, which is not finite")
        lb = np.asarray(lever_arm_b, dtype=float).reshape(3)
        sol_ned = sol_ned + C_sol @ lb

    ned = sol_ned - ref_ned
    e_h = np.hypot(ned[:, 0], ned[:, 1])
    e_v = -ned[:, 2]
    vel = at_ref(solution.v_n[sol_ok]) - reference.v_n[ri] if has_vel else None
    att = att_n = sol_rpy = None
    if has_att:
        sol_rpy = quat_to_euler(q_sol)                      # = dcm_to_euler(C_sol)
        att = wrap_angle(sol_rpy - reference.rpy[ri])
        att_n = quat_to_rotvec(quat_mult(q_sol, quat_conj(q_ref)))

    std = {}
    for key in _STD_ALIASES:
        v = _std_lookup(solution, key)
        if v is not None:
            std[key] = at_ref(v[sol_ok])
    cov = {}
    for key, ekey in _COV_KEYS.items():
        v = solution.extra.get(ekey)
        if v is not None:
            v = np.asarray(v, dtype=float)
            if v.shape == (len(solution.t), 3, 3):
                c = at_ref(v[sol_ok])
                cov[key] = 0.5 * (c + np.swapaxes(c, 1, 2))
    if not has_att:
        std.pop("att", None)
        std.pop("rpy", None)
        cov.pop("att", None)
    if not has_vel:
        std.pop("vel", None)
        cov.pop("vel", None)
    if "rpy" not in std and ("att" in cov or "att" in std):
        J = misalignment_to_euler_jacobian(sol_rpy, C_sol)
        if "att" in cov:
            var = np.sum((J @ cov["att"]) * J, axis=2)         # diag(J P J^T)
        else:                   # diagonal P_phi: diag(J P J^T)_i = sum_j J_ij^2 sigma_j^2
            s2 = std["att"] ** 2
            var = (J[:, :, 0] ** 2) * s2[:, 0:1] + (J[:, :, 1] ** 2) * s2[:, 1:2] + (J[:, :, 2] ** 2) * s2[:, 2:3]
        std["rpy"] = np.sqrt(np.maximum(var, 0.0))
    es = ErrorSeries(t=t, ned=ned, e_h=e_h, e_v=e_v, ref_ned=ref_ned, sol_ned=sol_ned, lla0=lla0, vel=vel,
                     att=att, att_n=att_n, q_ref=q_ref, q_sol=q_sol, std=std, cov=cov,
                     n_reference_dropped=n_ref_drop, n_reference_outside=n_outside,
                     n_solution_dropped=n_sol_drop, name=name or solution.source)
    if C_sol is not None:
        es.__dict__["C_bn_sol"] = C_sol                 # the cached_property's value, computed above
    return es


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


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _max(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.max(x)) if x.size else float("nan")
