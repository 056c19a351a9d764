"""Decentralized fusion (terranav.engine.federated) and the baselines (terranav.experiments.baselines)."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import earth
from terranav.experiments.baselines import exponential_smoothing, gnss_only
from terranav.core.exceptions import InputError
from terranav.engine.federated import federate, inverse_covariance_fusion
from terranav.core.types import GnssData, Trajectory


def test_inverse_covariance_fusion_analytic():
    xg, vg = inverse_covariance_fusion([1.0, 10.0], [1.0, 4.0], [3.0, 0.0], [1.0, 1.0])
    np.testing.assert_allclose(xg, [2.0, 2.0])
    np.testing.assert_allclose(vg, [0.5, 0.8])
    with pytest.raises(InputError):
        inverse_covariance_fusion([0.0], [0.0], [1.0], [1.0])


def test_inverse_covariance_fusion_is_the_minimum_variance_combination():
    """Monte Carlo: independent unbiased estimates -> fused error variance = P_g."""
    rng = np.random.default_rng(0)
    s1, s2 = 2.0, 0.5
    truth = 3.0
    x1 = truth + s1 * rng.standard_normal(200000)
    x2 = truth + s2 * rng.standard_normal(200000)
    xg, vg = inverse_covariance_fusion(x1, np.full_like(x1, s1**2), x2, np.full_like(x2, s2**2))
    assert np.var(xg - truth) == pytest.approx(vg[0], rel=0.02)
    assert np.var(xg - truth) < min(s1, s2) ** 2


def _traj(ne, sig_p, sig_v, lla0):
    n = len(ne)
    lla = earth.local_ne_to_lla(np.column_stack([ne, np.zeros(n)]), lla0)
    t = np.arange(n, dtype=float)
    return Trajectory(t, lla, np.zeros((n, 3)), np.zeros((n, 3)), source="x",
                      std={"pos_ned": np.tile(sig_p, (n, 1)), "vel_ned": np.tile(sig_v, (n, 1)),
                           "att": np.full((n, 3), 0.01)})


def test_federate_weights_position_and_velocity():
    lla0 = np.array([0.8, 0.1, 50.0])
    ne1 = np.column_stack([np.linspace(0, 100, 11), np.zeros(11)])
    ne2 = ne1 + [4.0, -2.0]
    a = _traj(ne1, [1.0, 1.0, 2.0], [0.1, 0.1, 0.1], lla0)
    b = _traj(ne2, [1.0, 3.0, 2.0], [0.1, 0.1, 0.1], lla0)
    res = federate(a, b)
    ne = earth.lla_to_local_ne(res.trajectory.lla, lla0)
    np.testing.assert_allclose(ne[:, 0], ne1[:, 0] + 2.0, atol=1e-6)     # equal sigmas: midway
    np.testing.assert_allclose(ne[:, 1], -2.0 * 0.1, atol=1e-6)          # 1/9 vs 1: weight 0.9 on a
    np.testing.assert_allclose(res.weight_1[:, 1], 0.9)
    np.testing.assert_allclose(res.trajectory.std["pos_ned"][:, 1], np.sqrt(1 / (1 + 1 / 9)))
    with pytest.raises(InputError):
        federate(a, _traj(ne2[:5], [1, 1, 1], [1, 1, 1], lla0))


def test_gnss_only_holds_last_fix_and_smoothing_resets_after_gaps():
    lla0 = np.array([0.8, 0.1, 50.0])
    t = np.array([0.0, 1.0, 2.0, 3.0, 63.0, 64.0])
    ne = np.column_stack([10.0 * t, np.zeros(6), np.zeros(6)])
    g = GnssData(t, earth.local_ne_to_lla(ne, lla0), np.full((6, 3), 1.0))
    tr = gnss_only(g, np.array([2.5, 30.0, 63.5]))
    got = earth.lla_to_local_ne(tr.lla, lla0)[:, 0]
    np.testing.assert_allclose(got, [20.0, 30.0, 630.0], atol=1e-6)
    s = earth.lla_to_local_ne(exponential_smoothing(g, tau_s=1.0), lla0)[:, 0]
    a = 1 - np.exp(-1.0)
    assert s[1] == pytest.approx(a * 10.0)
    # after the 60 s gap the smoother has forgotten its past
    assert s[4] == pytest.approx(630.0, abs=1e-6)
    with pytest.raises(InputError):
        exponential_smoothing(g, 0.0)
