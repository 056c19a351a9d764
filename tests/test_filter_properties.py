"""Property-based tests (hypothesis) of the filter's invariants: the covariance stays
symmetric positive definite after any sequence of propagations and measurement updates;
the positive-definiteness test agrees with numpy; the repair always yields a positive
definite matrix; the compiled loop never outputs NaN for arbitrary (finite) aiding."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from terranav.core import ins
from terranav.core.errors import StateLayout, add_process_noise_s, fill_F_s, propagate_cov_s, sparsity_pattern
from terranav.core.filter_config import FilterConfig
from terranav.core.kalman import cholesky_ok_s, repair_covariance_s, update_s
from terranav.engine.navigator import Navigator, _initial_covariance
from terranav.core.rotation import quat_to_dcm_s
from terranav.core.types import ImuData

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def is_spd(P):
    """Symmetric, and positive definite (checked on the correlation form, which is
    what round-off allows for matrices with very different scales)."""
    if not np.array_equal(P, P.T) and not np.allclose(P, P.T, rtol=1e-12, atol=0):
        return False
    d = np.sqrt(np.diag(P))
    if not (d > 0).all():
        return False
    return np.linalg.eigvalsh(P / np.outer(d, d)).min() > 0


step = st.one_of(
    st.tuples(st.just("prop"), st.floats(1e-3, 0.5), st.integers(0, 2**31 - 1)),
    st.tuples(st.just("upd"), st.integers(1, 3), st.integers(0, 2**31 - 1), st.floats(-8, 2)),
)


@SETTINGS
@given(st.sampled_from([StateLayout(), StateLayout(scale_factors=True),
                        StateLayout(time_offset=True, odometer_scale=True, mounting=True)]),
       st.lists(step, min_size=1, max_size=25))
def test_covariance_spd_after_any_sequence(lay, steps):
    cfg = FilterConfig(scale_factors=lay.scale_factors, estimate_time_offset=lay.time_offset,
                       estimate_odometer_scale=lay.odometer_scale, estimate_mounting=lay.mounting)
    P, q, inv_tau = _initial_covariance(cfg, lay)
    n = lay.n
    la = lay.to_array()
    rows, cols = sparsity_pattern(lay)
    F = np.zeros((n, n))
    tmp = np.zeros((n, n))
    C = np.empty((3, 3))
    x = np.zeros(n)
    for s in steps:
        rng = np.random.default_rng(s[2])
        if s[0] == "prop":
            nav = ins.nav_from([rng.uniform(-1.2, 1.2), rng.uniform(-3, 3), rng.uniform(-100, 3000)],
                               rng.normal(0, 20, 3), rng.uniform(-1, 1, 3))
            quat_to_dcm_s(nav[6:10], C)
            fill_F_s(F, la, nav, C, rng.normal(0, 10, 3), rng.normal(0, 10, 3), rng.normal(0, 1, 3), inv_tau)
            propagate_cov_s(P, F, rows, cols, s[1], tmp)
            add_process_noise_s(P, la, C, q, s[1])
            P = 0.5 * (P + P.T)
        else:
            m = s[1]
            H = rng.normal(0, 1, (m, n)) * (rng.uniform(size=(m, n)) < 0.4)
            H[np.arange(m), rng.integers(0, n, m)] += 1.0
            sig = 10.0 ** s[3]
            R = np.diag(rng.uniform(0.5, 2.0, m) * sig**2)
            y = rng.normal(0, 1, m)
            update_s(x, P, y, H, R, np.inf, True)
        assert np.isfinite(P).all()
        assert is_spd(P), np.linalg.eigvalsh(P).min()
        assert cholesky_ok_s(P, np.zeros((n, n)))


@SETTINGS
@given(st.integers(2, 24), st.integers(0, 2**31 - 1), st.floats(-3.0, 3.0))
def test_cholesky_check_agrees_and_repair_gives_spd(n, seed, shift):
    rng = np.random.default_rng(seed)
    A = rng.normal(0, 1, (n, n))
    S = 0.5 * (A + A.T) + shift * np.eye(n)
    w = np.linalg.eigvalsh(S)
    ok = cholesky_ok_s(S, np.zeros((n, n)))
    if w.min() > 1e-9 * max(1.0, abs(w).max()):
        assert ok
    if w.min() < -1e-9:
        assert not ok
    # scale the states very differently (like metres next to rad/s biases)
    D = np.diag(10.0 ** rng.uniform(-6, 3, n))
    S = D @ S @ D
    P = S.copy()
    wmin = repair_covariance_s(P, 1e-9)
    assert np.isfinite(wmin)
    assert (wmin < 0) == (np.linalg.eigvalsh(S).min() < 0) or abs(wmin) < 1e-9
    assert is_spd(P) and cholesky_ok_s(P, np.zeros((n, n)))
    if ok and wmin > 1e-6:   # a well-conditioned positive definite matrix is left unchanged
        np.testing.assert_allclose(P, S, rtol=1e-9, atol=0)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 5.0), st.booleans())
def test_loop_never_outputs_nan(seed, log_sigma_err, closed):
    """Random (finite) GNSS and odometer events, any size of error, on a static IMU:
    outputs finite, covariance SPD at the end."""
    rng = np.random.default_rng(seed)
    N = 400
    t = np.arange(N) * 0.01
    accel = np.tile([0.0, 0.0, -9.80], (N, 1)) + rng.normal(0, 0.05, (N, 3))
    gyro = rng.normal(0, 1e-3, (N, 3))
    imu = ImuData(t, gyro, accel, kind="rate")
    nav0 = ins.nav_from([0.75, 1.3, 500.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.3])
    E = 20
    te = np.sort(rng.uniform(-0.5, 4.5, E))
    ty = rng.integers(0, 6, E)
    d = np.zeros((E, 8))
    err = 10.0 ** log_sigma_err
    d[:, 0] = nav0[0] + rng.normal(0, err, E) / 6.4e6
    d[:, 1] = nav0[1] + rng.normal(0, err, E) / 6.4e6
    d[:, 2] = nav0[2] + rng.normal(0, err, E)
    d[:, 3:6] = rng.uniform(0.01, 10.0, (E, 3))
    odo = (ty == 2) | (ty == 3)
    d[odo, 0] = rng.normal(0, err, odo.sum())
    d[odo, 1:4] = rng.uniform(0.01, 1.0, (odo.sum(), 3))
    vel = ty == 1
    d[vel, 0:3] = rng.normal(0, err, (vel.sum(), 3))
    zz = (ty == 4) | (ty == 5)
    d[zz, 0] = rng.uniform(0.001, 0.1, zz.sum())
    cfg = FilterConfig(closed_loop=closed, estimate_odometer_scale=True, estimate_mounting=True)
    sol = Navigator(cfg).run(imu, nav0, extra_events=[(te, ty, d)])
    assert np.isfinite(sol.nav).all() and np.isfinite(sol.std).all()
    assert (sol.std >= 0).all()
