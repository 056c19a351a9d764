"""Consistency statistics: chi-square bounds, NEES of an error series against the stated
covariance, NIS of innovations (METRICS.md)."""

from __future__ import annotations

import numpy as np

from ..core.kalman import chi2_ppf
from .compare import ErrorSeries


# --------------------------------------------------------------------------------------
# consistency: NEES and NIS
# --------------------------------------------------------------------------------------
def chi2_bounds(dof: int, n: int = 1, alpha: float = 0.05) -> tuple[float, float]:
    """Two-sided ``1 - alpha`` bounds of the mean of ``n`` independent chi-square(``dof``) values.

    ``n * mean ~ chi2(n * dof)``, so the bounds are ``chi2.ppf([alpha/2, 1-alpha/2], n*dof) / n``.
    Use ``n`` = number of Monte Carlo runs for an ensemble-averaged NEES at one epoch.
    """
    lo, hi = chi2_ppf([alpha / 2.0, 1.0 - alpha / 2.0], int(n) * int(dof))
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
