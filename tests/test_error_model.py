"""The linearized error model of ``errors.py`` against the mechanization it linearizes.

- every column of F equals the finite-difference derivative of the error between two
  mechanizations (``ins.ins_step_s``) started a small error apart (central differences in
  the error, Richardson extrapolation in the step length);
- :func:`errors.sparsity_pattern` holds every entry :func:`errors.fill_F_s` writes, and no
  entry outside it is ever non-zero;
- the kernel's covariance discretization (``(I + F dt) P (I + F dt)^T + G Qc G^T dt``)
  agrees with Van Loan's exact discretization to second order in ``dt``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from terranav.core import earth, errors, ins, rotation
from terranav.core.errors import StateLayout

LAY_FULL = StateLayout(scale_factors=True, time_offset=True, odometer_scale=True, mounting=True)


def _nav(lat_deg=45.0, h=250.0, v_n=(12.0, -7.0, 0.4), rpy_deg=(3.0, -2.0, 130.0)):
    return ins.nav_from(np.radians([lat_deg, 10.0, 0.0]) + np.array([0.0, 0.0, h]), np.array(v_n),
                        np.radians(rpy_deg))


def _C_bn(nav):
    C = np.empty((3, 3))
    rotation.quat_to_dcm_s(nav[6:10].copy(), C)
    return C


def _apply_error(nav_true, dx, lay):
    """INS state = truth + error ``dx`` in the layout's definitions (position in NED m,
    velocity in NED m/s, attitude phi with C_bn_ins = (I - [phi x]) C_bn_true)."""
    lat, lon, h = nav_true[0:3]
    rm, rn = earth.radii(lat)
    out = nav_true.copy()
    dr = dx[lay.P_ID:lay.P_ID + 3]
    out[0] = lat + dr[0] / (rm + h)
    out[1] = lon + dr[1] / ((rn + h) * np.cos(lat))
    out[2] = h - dr[2]
    out[3:6] = nav_true[3:6] + dx[lay.V_ID:lay.V_ID + 3]
    phi = dx[lay.PHI_ID:lay.PHI_ID + 3]
    C_ins = rotation.rotvec_to_dcm(-phi) @ _C_bn(nav_true)     # exact form of (I - [phi x]) C
    out[6:10] = rotation.dcm_to_quat(C_ins)
    return out


def _error_of(nav_ins, nav_true, lay, dx_sensor):
    """Inverse of :func:`_apply_error` (the sensor-error blocks are carried unchanged)."""
    lat, lon, h = nav_true[0:3]
    rm, rn = earth.radii(lat)
    dx = dx_sensor.copy()
    dx[lay.P_ID:lay.P_ID + 3] = [(nav_ins[0] - lat) * (rm + h), (nav_ins[1] - lon) * (rn + h) * np.cos(lat),
                                 -(nav_ins[2] - h)]
    dx[lay.V_ID:lay.V_ID + 3] = nav_ins[3:6] - nav_true[3:6]
    # C_ins C_true^T = exp(-[phi x])
    dx[lay.PHI_ID:lay.PHI_ID + 3] = -rotation.dcm_to_rotvec(_C_bn(nav_ins) @ _C_bn(nav_true).T)
    return dx


def _step(nav, w_b, f_b, dt):
    """One mechanization step with constant body rate and specific force."""
    nav = nav.copy()
    mem = np.zeros(ins.MEM_SIZE)
    dth = w_b * dt
    dvb = f_b * dt
    fn = np.zeros(3)
    ins.ins_step_s(nav, mem, dth, dvb, dth.copy(), dvb.copy(), dt, ins.InsOptions().to_array(), fn)
    return nav


def _finite_difference_F(nav_true, w_b, f_b, lay, eps, dt):
    """Columns of F from the mechanization: d(error)/dt per unit initial error."""
    n = lay.n
    F = np.zeros((n, n))
    truth1 = _step(nav_true, w_b, f_b, dt)
    for j in range(n):
        cols = []
        for s in (+1.0, -1.0):
            dx0 = np.zeros(n)
            dx0[j] = s * eps[j]
            # sensor errors: the INS sees the true rate/force plus the residual bias and
            # scale-factor errors (the filter's definition: compensated minus true)
            wi, fi = w_b.copy(), f_b.copy()
            wi = wi + dx0[lay.BG_ID:lay.BG_ID + 3]
            fi = fi + dx0[lay.BA_ID:lay.BA_ID + 3]
            if lay.SG_ID >= 0:
                wi = wi + dx0[lay.SG_ID:lay.SG_ID + 3] * w_b
                fi = fi + dx0[lay.SA_ID:lay.SA_ID + 3] * f_b
            ins1 = _step(_apply_error(nav_true, dx0, lay), wi, fi, dt)
            cols.append(_error_of(ins1, truth1, lay, dx0) - dx0)
        if eps[j] > 0:
            F[:, j] = (cols[0] - cols[1]) / (2.0 * eps[j] * dt)
    return F


def _analytic_F(nav, w_b, f_b, lay):
    F = np.zeros((lay.n, lay.n))
    C = _C_bn(nav)
    errors.fill_F_s(F, lay.to_array(), nav, C, C @ f_b, f_b, w_b, np.zeros(lay.n))
    return F


@pytest.mark.parametrize("lat_deg,v_n", [(45.0, (12.0, -7.0, 0.4)), (-33.0, (-20.0, 25.0, -1.0)),
                                         (70.0, (3.0, 30.0, 0.0))])
def test_F_matches_finite_differences_of_the_mechanization(lat_deg, v_n):
    lay = LAY_FULL
    nav = _nav(lat_deg=lat_deg, v_n=v_n)
    w_b = np.radians([2.0, -3.0, 15.0])
    f_b = np.array([0.8, -0.5, -9.7])
    eps = np.zeros(lay.n)
    eps[lay.P_ID:lay.P_ID + 3] = 100.0
    eps[lay.V_ID:lay.V_ID + 3] = 1.0
    eps[lay.PHI_ID:lay.PHI_ID + 3] = 1e-3
    eps[lay.BG_ID:lay.BG_ID + 3] = 1e-4
    eps[lay.BA_ID:lay.BA_ID + 3] = 1e-2
    eps[lay.SG_ID:lay.SG_ID + 3] = 1e-3
    eps[lay.SA_ID:lay.SA_ID + 3] = 1e-3
    nav_blocks = 15 + 6            # the mechanization sees position..scale factors
    dt = 1e-2
    # Richardson extrapolation removes the O(dt) term of the one-step difference
    F_fd = 2.0 * _finite_difference_F(nav, w_b, f_b, lay, eps, dt / 2) - _finite_difference_F(nav, w_b, f_b, lay,
                                                                                                eps, dt)
    # round-off of the state (latitude in radians: ~1e-9 m; velocity ~1e-14 m/s; attitude
    # ~1e-16 rad), divided by the perturbation and the step: the finite differences' noise
    quantum = np.r_[np.full(3, 2e-9), np.full(3, 1e-13), np.full(3, 1e-15)]
    F_an = _analytic_F(nav, w_b, f_b, lay)
    # rows of the navigation error (position, velocity, attitude); the sensor-error rows
    # are the Gauss-Markov model (checked below), not mechanization
    for i in range(9):
        for j in range(nav_blocks):
            a, b = F_an[i, j], F_fd[i, j]
            noise = 10.0 * quantum[i] / (eps[j] * dt / 2)
            if (i, j) == (lay.V_ID + 2, lay.P_ID):
                # the model leaves out the latitude gradient of normal gravity (as the
                # references do): d(vd)/dt per metre north differs by dg/dlat / (R_M + h),
                # a few 1e-9 s^-2 (1e-7 m/s^2 for a 100 m error)
                rm = earth.radii(nav[0])[0]
                dg_dlat = (earth.gravity(nav[0] + 1e-6, nav[2]) - earth.gravity(nav[0] - 1e-6, nav[2])) / 2e-6
                assert abs(b - a - dg_dlat / (rm + nav[2])) <= 0.05 * abs(dg_dlat / (rm + nav[2])) + noise
                continue
            assert abs(a - b) <= 1e-2 * max(abs(a), abs(b)) + noise, (i, j, a, b)


def test_F_sensor_rows_are_the_gauss_markov_model():
    lay = LAY_FULL
    inv_tau = -np.linspace(0.1, 1.0, lay.n)
    F = np.zeros((lay.n, lay.n))
    nav = _nav()
    C = _C_bn(nav)
    errors.fill_F_s(F, lay.to_array(), nav, C, C @ np.array([0, 0, -9.8]), np.array([0, 0, -9.8]), np.zeros(3),
                    inv_tau)
    for k in range(lay.BG_ID, lay.n):
        row = F[k].copy()
        assert row[k] == inv_tau[k]
        row[k] = 0.0
        assert not row.any(), k


@pytest.mark.parametrize("lay", [StateLayout(), LAY_FULL, StateLayout(time_offset=True),
                                 StateLayout(odometer_scale=True, mounting=True),
                                 StateLayout(scale_factors=True)])
def test_sparsity_pattern_covers_fill_F_s(lay):
    rows, cols = errors.sparsity_pattern(lay)
    mask = np.zeros((lay.n, lay.n), dtype=bool)
    mask[rows, cols] = True
    rng = np.random.default_rng(3)
    seen = np.zeros_like(mask)
    for _ in range(20):
        F = np.full((lay.n, lay.n), np.nan)           # untouched entries stay NaN
        F[mask] = 0.0
        nav = _nav(lat_deg=rng.uniform(-80, 80), v_n=rng.normal(0, 20, 3), rpy_deg=rng.uniform([-180, -80, -180], [180, 80, 180]))
        C = _C_bn(nav)
        f_b = rng.normal(0, 3, 3) + [0, 0, -9.8]
        w_b = rng.normal(0, 0.3, 3)
        errors.fill_F_s(F, lay.to_array(), nav, C, C @ f_b, f_b, w_b, -rng.uniform(0.01, 1, lay.n))
        # fill_F_s never writes outside the pattern (those entries are still NaN) ...
        assert np.isnan(F[~mask]).all()
        seen |= np.isfinite(F) & (F != 0.0)
    # ... and every pattern entry is non-zero for some generic state (no dead weight in
    # the sparse propagation); the diagonal of P's position block is structurally zero
    # in the vertical (dh/dt does not depend on position) and may stay zero
    unused = mask & ~seen
    allowed = np.zeros_like(mask)
    allowed[lay.P_ID + 2, lay.P_ID:lay.P_ID + 3] = True
    allowed[lay.P_ID:lay.P_ID + 3, lay.P_ID + 1] = True          # longitude error drives nothing
    allowed[lay.V_ID:lay.V_ID + 3, lay.P_ID + 1] = True
    allowed[lay.V_ID + 2, lay.V_ID + 2] = True
    for k in range(3):
        allowed[lay.V_ID + k, lay.PHI_ID + k] = True                 # [f x] has a zero diagonal
        allowed[lay.PHI_ID + k, lay.PHI_ID + k] = True               # -[w_in x] too
    allowed[lay.PHI_ID:lay.PHI_ID + 3, lay.P_ID + 1] = True
    allowed[lay.PHI_ID + 1, lay.P_ID] = True
    allowed[lay.PHI_ID:lay.PHI_ID + 3, lay.V_ID + 2] = True
    allowed[lay.PHI_ID, lay.V_ID] = True
    allowed[lay.PHI_ID + 1, lay.V_ID + 1] = True
    allowed[lay.PHI_ID + 2, lay.V_ID] = True
    allowed[lay.PHI_ID, lay.V_ID + 2] = True
    assert not (unused & ~allowed).any(), np.argwhere(unused & ~allowed)


def _van_loan(F, GQGt, dt):
    """Exact discretization (Phi, Qd) of x' = F x + w, E[w w^T] = GQG^T delta (van Loan,
    IEEE TAC 23(3), 1978): the reference the kernel's first-order form is checked against."""
    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = GQGt
    M[n:, n:] = F.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def test_covariance_discretization_agrees_with_van_loan():
    lay = StateLayout(scale_factors=True)
    n = lay.n
    nav = _nav()
    C = _C_bn(nav)
    f_b = np.array([0.5, 0.2, -9.8])
    w_b = np.radians([1.0, 2.0, 10.0])
    inv_tau = np.zeros(n)
    inv_tau[lay.BG_ID:] = -1.0 / 300.0
    F = np.zeros((n, n))
    errors.fill_F_s(F, lay.to_array(), nav, C, C @ f_b, f_b, w_b, inv_tau)
    rows, cols = errors.sparsity_pattern(lay)
    q = np.zeros(n)
    q[lay.V_ID:lay.V_ID + 3] = (0.05 / 60) ** 2 * 3600 / 3600      # VRW-like densities
    q[lay.PHI_ID:lay.PHI_ID + 3] = np.radians(0.2 / 60) ** 2
    q[lay.BG_ID:] = 1e-12
    GQGt = np.zeros((n, n))
    GQGt[lay.V_ID:lay.V_ID + 3, lay.V_ID:lay.V_ID + 3] = C @ np.diag(q[lay.V_ID:lay.V_ID + 3]) @ C.T
    GQGt[lay.PHI_ID:lay.PHI_ID + 3, lay.PHI_ID:lay.PHI_ID + 3] = C @ np.diag(q[lay.PHI_ID:lay.PHI_ID + 3]) @ C.T
    GQGt[np.arange(lay.BG_ID, n), np.arange(lay.BG_ID, n)] = q[lay.BG_ID:]
    rng = np.random.default_rng(0)
    A = rng.normal(size=(n, n)) * np.r_[np.full(3, 1.0), np.full(3, 0.1), np.full(3, 1e-3), np.full(3, 1e-5),
                                          np.full(3, 1e-3), np.full(6, 1e-4)]
    P0 = A @ A.T
    rel = {}
    for dt in (0.04, 0.02, 0.01):
        P = P0.copy()
        tmp = np.zeros((n, n))
        errors.propagate_cov_s(P, F, rows, cols, dt, tmp)
        errors.add_process_noise_s(P, lay.to_array(), C, q, dt)
        Phi, Qd = _van_loan(F, GQGt, dt)
        P_ref = Phi @ P0 @ Phi.T + Qd
        d = np.sqrt(np.outer(np.diag(P_ref), np.diag(P_ref)))
        rel[dt] = np.max(np.abs(P - P_ref) / d)
    # first-order discretization: at a 100 Hz step every entry agrees with the exact one to
    # 1 % of its scale (measured: 0.22 %), and the error falls as dt^2 (x4 per halving)
    assert rel[0.01] < 1e-2
    assert rel[0.04] > 1e-4            # the comparison sees the truncation at all
    assert rel[0.04] / rel[0.02] > 3.0 and rel[0.02] / rel[0.01] > 3.0, rel
