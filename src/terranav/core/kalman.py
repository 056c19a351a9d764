"""Kalman-filter primitives (SEED-SPEC section 5): a numerically safe measurement
update with chi-square innovation gating, and the Rauch-Tung-Striebel smoother for
an error-state filter with feedback.

The compiled update (:func:`update_s`) is used inside the navigation loop; the
numpy functions (:func:`predict`, :func:`update`) are the same algebra for users
and for tests.

References
----------
.. [1] R. G. Brown, P. Y. C. Hwang, *Introduction to Random Signals and Applied
       Kalman Filtering*, 4th ed., 2012 (Joseph form, ch. 4; RTS smoother, ch. 6).
.. [2] H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear
       dynamic systems", AIAA J. 3(8), 1965.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .chi2 import chi2_ppf


def chi2_thresholds(probability: float, max_dim: int = 6) -> np.ndarray:
    """Gate thresholds ``thr[m]`` for m-dimensional innovations (``thr[0]`` unused).

    ``probability`` is the probability that a consistent innovation passes (for
    example 0.999); ``inf`` disables gating.
    """
    thr = np.full(max_dim + 1, np.inf)
    if probability < 1.0:
        thr[1:] = chi2_ppf(probability, np.arange(1, max_dim + 1))
    return thr


@njit(cache=True)
def symmetrize_s(P):
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = s
            P[j, i] = s


@njit(cache=True, inline="always")
def update_s(x, P, y, H, R, thr, force):
    """Measurement update in place; returns ``(nis, accepted, s_diag)``.

    Parameters
    ----------
    x : (n,) error state (the innovation is ``y - H x``).
    P : (n, n) covariance.
    y : (m,) measurement residual (INS minus aiding).
    H : (m, n) observation matrix.
    R : (m, m) measurement covariance.
    thr : float
        Chi-square gate on the normalized innovation squared; updates whose NIS
        exceeds it are rejected (``inf`` accepts everything).
    force : bool
        Apply the update even when gated (used for the first fixes after start).

    The covariance update is the Joseph form
    ``P = (I - KH) P (I - KH)^T + K R K^T``, then symmetrized.
    """
    return update_consider_s(x, P, y, H, R, thr, force, -1)


@njit(cache=True, inline="always")
def update_consider_s(x, P, y, H, R, thr, force, k):
    """:func:`update_s` with state ``k`` a consider state (Schmidt-Kalman filter; ``k < 0``:
    none, the plain update): its gain row is zero, so the update never moves it while its
    uncertainty still enters the innovation covariance ``S = H P H^T + R`` and, through the
    Joseph form (exact for any gain), the other states' covariance. Returns
    ``(nis, accepted, s_diag)``.

    References
    ----------
    .. [1] S. F. Schmidt, "Application of state-space methods to navigation problems",
           *Advances in Control Systems* 3, 1966; D. Simon, *Optimal State Estimation*, Wiley,
           2006, section 7.5 (the consider / Schmidt-Kalman filter).
    """
    n = P.shape[0]
    m = y.shape[0]
    PHt = P @ H.T
    S = H @ PHt + R
    r = y - H @ x
    Sinv = np.linalg.inv(S)
    nis = r @ Sinv @ r
    s_diag = np.empty(m)
    for i in range(m):
        s_diag[i] = S[i, i]
    if not np.isfinite(nis) or (nis > thr and not force):
        return nis, False, s_diag
    K = PHt @ Sinv
    if k >= 0:
        for j in range(m):
            K[k, j] = 0.0
    x += K @ r
    IKH = -K @ H
    for i in range(n):
        IKH[i, i] += 1.0
    Pn = IKH @ P @ IKH.T + K @ R @ K.T
    for i in range(n):             # element copy: no array assignment (its shape-mismatch
        for j in range(n):         # message formatting would be compiled into the kernel)
            P[i, j] = Pn[i, j]
    symmetrize_s(P)
    return nis, True, s_diag


def predict(x, P, Phi, Qd):
    """Time update ``x = Phi x``, ``P = Phi P Phi^T + Qd``."""
    x = Phi @ x
    P = Phi @ P @ Phi.T + Qd
    return x, 0.5 * (P + P.T)


def update(x, P, z, H, R, gate: float = np.inf):
    """Joseph-form measurement update. Returns ``(x, P, nis, accepted)``."""
    x = np.array(x, dtype=float)
    P = np.array(P, dtype=float)
    H = np.atleast_2d(H)
    R = np.atleast_2d(R)
    xx, PP = x.copy(), P.copy()
    nis, ok, _ = update_s(xx, PP, np.atleast_1d(np.asarray(z, dtype=float)), H.astype(float),
                          R.astype(float), float(gate), False)
    return (xx, PP, float(nis), bool(ok)) if ok else (x, P, float(nis), False)


def rts_error_state(P_minus, P_plus, dx_plus, Phi, carry=None):
    """RTS smoother over the update epochs of a closed-loop error-state filter.

    Epoch ``k`` stores the covariance before (``P_minus[k]``) and after
    (``P_plus[k]``) its update, the correction ``dx_plus[k]`` that was fed back, and
    ``Phi[k]``, the transition from epoch ``k-1`` (after feedback) to ``k``. After
    feedback the filter's error state is zero, so the forward prediction at ``k+1``
    is zero relative to the propagated nominal trajectory and the backward pass
    reduces to::

        e_k   = dx_plus[k] + C_k e_{k+1},     C_k = P_plus[k] Phi[k+1]^T P_minus[k+1]^-1
        Ps_k  = P_plus[k] + C_k (Ps_{k+1} - P_minus[k+1]) C_k^T

    where ``e_k`` is the smoothed error of the nominal state *before* the update at
    ``k`` (the quantity to subtract from the stored pre-update nominal).

    ``carry`` = ``(P_minus, Phi, e_minus, Ps)`` of the epoch after the last one given
    continues a backward pass run a block of epochs at a time (the last block first):
    the result is that of one call over all epochs (:mod:`terranav.engine.chunked`).

    Returns
    -------
    e_minus : (K, n)  smoothed errors relative to the pre-update nominal at each epoch.
    e_plus : (K, n)   smoothed errors relative to the post-update nominal (``C_k e_{k+1}``).
    Ps : (K, n, n)    smoothed covariances.
    """
    K, n = dx_plus.shape
    e_minus = np.zeros((K, n))
    e_plus = np.zeros((K, n))
    Ps = np.zeros((K, n, n))

    def step(k, Pm, Phi_next, e_next, Ps_next):
        # C = P+ Phi^T Pm^-1, computed with a solve (Pm symmetric positive definite)
        try:
            L = np.linalg.cholesky(Pm)
            C = np.linalg.solve(L.T, np.linalg.solve(L, Phi_next @ P_plus[k])).T
        except np.linalg.LinAlgError:
            C = P_plus[k] @ Phi_next.T @ np.linalg.pinv(Pm)
        e_plus[k] = C @ e_next
        e_minus[k] = dx_plus[k] + e_plus[k]
        Pk = P_plus[k] + C @ (Ps_next - Pm) @ C.T
        Ps[k] = 0.5 * (Pk + Pk.T)

    if carry is None:
        e_minus[-1] = dx_plus[-1]
        Ps[-1] = P_plus[-1]
    else:
        step(K - 1, *carry)
    for k in range(K - 2, -1, -1):
        step(k, P_minus[k + 1], Phi[k + 1], e_minus[k + 1], Ps[k + 1])
    return e_minus, e_plus, Ps


@njit(cache=True, inline="always")
def cholesky_ok_s(P, L):
    """True when the symmetric ``P`` is finite and positive definite.

    Runs an in-place Cholesky factorization into the scratch matrix ``L`` (same
    shape as ``P``) and fails at the first non-positive or non-finite pivot; O(n^3/6),
    no allocation.
    """
    n = P.shape[0]
    for j in range(n):
        s = P[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not (s > 0.0) or not np.isfinite(s):
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = P[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return True


@njit(cache=True, inline="always")
def repair_covariance_s(P, min_eig):
    """Make a finite symmetric ``P`` positive definite in place.

    The repair works on the correlation form ``R = D^-1 P D^-1`` (``D`` = standard
    deviations from the diagonal, floored), so that states with very different
    variances (metres squared next to rad^2/s^2 biases) keep their scale: the
    eigenvalues of ``R`` are clipped to at least ``min_eig`` and ``P = D R D`` rebuilt.
    Returns the smallest eigenvalue of ``R`` before the repair (how indefinite it was).
    """
    symmetrize_s(P)
    n = P.shape[0]
    d = np.empty(n)
    dmax = 0.0
    for i in range(n):
        a = abs(P[i, i])
        if a > dmax:
            dmax = a
    for i in range(n):
        d[i] = np.sqrt(max(abs(P[i, i]), 1e-30 * max(dmax, 1e-300), 1e-300))
    Rc = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            Rc[i, j] = P[i, j] / (d[i] * d[j])
    w, V = np.linalg.eigh(Rc)
    wmin = w[0]
    floor = max(min_eig, 1e-12)
    for i in range(n):
        if w[i] < floor:
            w[i] = floor
    Rn = (V * w) @ V.T
    for i in range(n):
        for j in range(n):
            P[i, j] = Rn[i, j] * d[i] * d[j]
    symmetrize_s(P)
    return wmin
