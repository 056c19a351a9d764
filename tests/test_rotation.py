"""Tests of terranav.core.rotation against scipy.spatial.transform.Rotation.

Conventions mapped to scipy:
* our Euler z-y-x ``C_bn = Rz(yaw) Ry(pitch) Rx(roll)`` is scipy's intrinsic ``'ZYX'`` with
  angles ``[yaw, pitch, roll]``;
* our quaternions are scalar first ``[w, x, y, z]``, scipy's ``as_quat()`` is scalar last;
* our DCM ``C_bn`` is scipy's ``as_matrix()`` of the same rotation (active, v_n = C v_b).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from terranav.core import rotation as rot

N = 2000
TOL = 1e-12  # measured agreement with scipy is ~1e-15 .. 1e-14 for every conversion below


def to_scipy_quat(q):
    """scalar-first -> scalar-last."""
    q = np.asarray(q)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def from_scipy_quat(q):
    """scalar-last -> scalar-first."""
    q = np.asarray(q)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def same_rotation(q1, q2):
    """Distance between unit quaternions modulo the sign: min(|q1 - q2|, |q1 + q2|)."""
    return np.minimum(np.linalg.norm(q1 - q2, axis=-1), np.linalg.norm(q1 + q2, axis=-1))


def random_rpy(rng, n, pitch_margin=1e-3):
    return np.column_stack([rng.uniform(-np.pi, np.pi, n),
                            rng.uniform(-np.pi / 2 + pitch_margin, np.pi / 2 - pitch_margin, n),
                            rng.uniform(-np.pi, np.pi, n)])


@pytest.fixture
def rng():
    return np.random.default_rng(20240601)


@pytest.fixture
def rots(rng):
    return Rotation.random(N, random_state=np.random.default_rng(7))


# --- Euler <-> DCM <-> quaternion -------------------------------------------------------
def test_euler_to_dcm_matches_scipy(rng):
    rpy = random_rpy(rng, N)
    ref = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_matrix()
    np.testing.assert_allclose(rot.euler_to_dcm(rpy), ref, rtol=0, atol=TOL)
    C = np.empty((3, 3))
    for i in range(0, N, 10):
        rot.euler_to_dcm_s(rpy[i, 0], rpy[i, 1], rpy[i, 2], C)
        np.testing.assert_allclose(C, ref[i], rtol=0, atol=TOL)


def test_euler_dcm_explicit_elementary_rotations():
    # C_bn = Rz(yaw) Ry(pitch) Rx(roll): a body x axis pitched up by 10 deg points up (-down)
    C = rot.euler_to_dcm([0.0, np.radians(10.0), 0.0])
    np.testing.assert_allclose(C @ [1, 0, 0], [np.cos(np.radians(10)), 0, -np.sin(np.radians(10))], atol=1e-15)
    # yaw 90 deg: body x (forward) points east
    np.testing.assert_allclose(rot.euler_to_dcm([0.0, 0.0, np.pi / 2]) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    # roll 90 deg: body y (right) points down
    np.testing.assert_allclose(rot.euler_to_dcm([np.pi / 2, 0.0, 0.0]) @ [0, 1, 0], [0, 0, 1], atol=1e-15)


def test_dcm_to_euler_matches_scipy(rng):
    rpy = random_rpy(rng, N)
    C = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_matrix()
    ours = rot.dcm_to_euler(C)
    np.testing.assert_allclose(ours, rpy, rtol=0, atol=1e-10)  # near +-90 deg pitch the conditioning drops
    ref = Rotation.from_matrix(C).as_euler("ZYX")[:, ::-1]
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-10)
    out = np.empty(3)
    for i in range(0, N, 10):
        rot.dcm_to_euler_s(C[i], out)
        np.testing.assert_allclose(out, ours[i], rtol=0, atol=TOL)   # kernel vs scipy (was the same formula: 1e-15)
    # yaw range (-pi, pi]
    assert np.all(ours[:, 2] > -np.pi) and np.all(ours[:, 2] <= np.pi)


def test_euler_round_trip_away_from_gimbal_lock(rng):
    rpy = random_rpy(rng, N, pitch_margin=0.05)
    np.testing.assert_allclose(rot.dcm_to_euler(rot.euler_to_dcm(rpy)), rpy, rtol=0, atol=1e-13)
    np.testing.assert_allclose(rot.quat_to_euler(rot.euler_to_quat(rpy)), rpy, rtol=0, atol=1e-13)


def test_euler_at_gimbal_lock_reproduces_the_rotation():
    """At pitch = +-90 deg roll and yaw are not separable; whatever angles come out must
    still describe the same rotation (DCM to 1e-6) when the DCM comes from a quaternion."""
    for pitch in (np.pi / 2, -np.pi / 2):
        for roll, yaw in [(0.3, 1.0), (-2.0, 0.5), (0.0, 0.0)]:
            q = rot.euler_to_quat([roll, pitch, yaw])
            C = rot.quat_to_dcm(q)
            back = rot.euler_to_dcm(rot.dcm_to_euler(C))
            np.testing.assert_allclose(back, C, rtol=0, atol=1e-6)
            assert abs(rot.dcm_to_euler(C)[1] - pitch) < 1e-6


def test_euler_to_quat_matches_scipy(rng):
    rpy = random_rpy(rng, N)
    ref = from_scipy_quat(Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat())
    ours = rot.euler_to_quat(rpy)
    assert same_rotation(ours, ref).max() < TOL
    assert np.all(ours[:, 0] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-15)


def test_quat_to_dcm_matches_scipy(rots):
    q = from_scipy_quat(rots.as_quat())
    np.testing.assert_allclose(rot.quat_to_dcm(q), rots.as_matrix(), rtol=0, atol=TOL)
    C = np.empty((3, 3))
    for i in range(0, N, 10):
        rot.quat_to_dcm_s(q[i], C)
        np.testing.assert_allclose(C, rots[i].as_matrix(), rtol=0, atol=TOL)
    # -q is the same rotation
    np.testing.assert_allclose(rot.quat_to_dcm(-q), rots.as_matrix(), rtol=0, atol=TOL)


def test_dcm_to_quat_matches_scipy(rots):
    C = rots.as_matrix()
    ref = from_scipy_quat(rots.as_quat())
    ours = rot.dcm_to_quat(C)
    assert same_rotation(ours, ref).max() < TOL
    assert np.all(ours[:, 0] >= 0.0)
    q = np.empty(4)
    for i in range(0, N, 10):
        rot.dcm_to_quat_s(C[i], q)
        np.testing.assert_allclose(q, ours[i], rtol=0, atol=TOL)   # kernel vs scipy (was the same formula: 1e-15)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("angle", [np.pi, np.pi - 1e-9, np.pi - 0.3, 0.0, 1e-9])
def test_dcm_to_quat_every_shepperd_branch(axis, angle):
    """Near-180-degree rotations about each axis take the x/y/z branches of Shepperd's
    method, small ones the trace branch."""
    rv = np.zeros(3)
    rv[axis] = angle
    r = Rotation.from_rotvec(rv) * Rotation.from_rotvec([1e-3, -2e-3, 1.5e-3])
    q = np.empty(4)
    rot.dcm_to_quat_s(r.as_matrix(), q)
    assert same_rotation(q, from_scipy_quat(r.as_quat())) < TOL
    assert q[0] >= 0.0


def test_quat_to_euler_scalar_kernel(rots):
    q = from_scipy_quat(rots.as_quat())
    ref = rots.as_euler("ZYX")[:, ::-1]
    ours = rot.quat_to_euler(q)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    out = np.empty(3)
    for i in range(0, N, 10):
        rot.quat_to_euler_s(q[i], out)
        np.testing.assert_allclose(out, ours[i], rtol=0, atol=1e-12)


# --- rotation vectors ---------------------------------------------------------------------
def test_rotvec_to_quat_matches_scipy(rng):
    # angles from 1e-12 to pi, including the series region (< 1e-4 rad)
    ang = np.r_[10.0 ** rng.uniform(-12, np.log10(np.pi), N), 0.0, 1e-4, 1e-4 * (1 + 1e-12), 1e-2, np.pi]
    axis = rng.normal(size=(len(ang), 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    phi = axis * ang[:, None]
    ref = from_scipy_quat(Rotation.from_rotvec(phi).as_quat())
    ours = rot.rotvec_to_quat(phi)
    assert same_rotation(ours, ref).max() < 1e-15 * 10
    np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(rot.rotvec_to_dcm(phi), Rotation.from_rotvec(phi).as_matrix(), rtol=0, atol=TOL)
    q = np.empty(4)
    for i in range(len(phi)):
        rot.rotvec_to_quat_s(phi[i], q)
        np.testing.assert_allclose(q, ours[i], rtol=0, atol=2e-16)


def test_quat_to_rotvec_matches_scipy(rots):
    q = from_scipy_quat(rots.as_quat())
    ref = rots.as_rotvec()  # angle in [0, pi]
    np.testing.assert_allclose(rot.quat_to_rotvec(q), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_rotvec(-q), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rot.dcm_to_rotvec(rots.as_matrix()), ref, rtol=0, atol=1e-12)
    assert np.linalg.norm(rot.quat_to_rotvec(q), axis=1).max() <= np.pi + 1e-15


def test_rotvec_small_angles_round_trip():
    phi = np.array([[1e-10, -2e-10, 3e-10], [1e-5, 0.0, 0.0], [0.0, 0.0, 0.0], [3e-9, 1e-9, -7e-9]])
    back = rot.quat_to_rotvec(rot.rotvec_to_quat(phi))
    np.testing.assert_allclose(back, phi, rtol=1e-12, atol=1e-24)
    np.testing.assert_allclose(back, Rotation.from_rotvec(phi).as_rotvec(), rtol=1e-12, atol=1e-24)


# --- products, conjugate, rotate, normalisation ---------------------------------------------
def test_quat_mult_is_composition(rots):
    a, b = rots[: N // 2], rots[N // 2:]
    qa, qb = from_scipy_quat(a.as_quat()), from_scipy_quat(b.as_quat())
    prod = rot.quat_mult(qa, qb)
    # p * q applies q first: R(p*q) = R(p) R(q)
    assert same_rotation(prod, from_scipy_quat((a * b).as_quat())).max() < TOL
    np.testing.assert_allclose(rot.quat_to_dcm(prod), a.as_matrix() @ b.as_matrix(), rtol=0, atol=TOL)
    # not commutative
    assert same_rotation(prod, rot.quat_mult(qb, qa)).min() > 1e-6
    out = np.empty(4)
    for i in range(0, N // 2, 10):
        rot.quat_mult_s(qa[i], qb[i], out)
        np.testing.assert_allclose(out, prod[i], rtol=0, atol=TOL)   # kernel vs scipy (was the same formula: 1e-15)


def test_quat_mult_broadcasts(rots):
    q = from_scipy_quat(rots.as_quat())
    one = q[0]
    np.testing.assert_allclose(rot.quat_mult(one, q[1:5]), np.array([rot.quat_mult(one, x) for x in q[1:5]]),
                               atol=1e-16)


def test_quat_conj_and_rotate(rots, rng):
    q = from_scipy_quat(rots.as_quat())
    v = rng.normal(size=(N, 3))
    np.testing.assert_allclose(rot.quat_rotate(q, v), rots.apply(v), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rot.quat_rotate(rot.quat_conj(q), v), rots.inv().apply(v), rtol=0, atol=1e-12)
    ident = rot.quat_mult(q, rot.quat_conj(q))
    np.testing.assert_allclose(ident, np.broadcast_to([1.0, 0, 0, 0], ident.shape), atol=1e-15)
    # conj does not modify its input
    q0 = q.copy()
    rot.quat_conj(q)
    np.testing.assert_array_equal(q, q0)


def test_quat_normalize(rng):
    q = rng.normal(size=(N, 4)) * rng.uniform(0.1, 10.0, (N, 1))
    nq = rot.quat_normalize(q)
    np.testing.assert_allclose(np.linalg.norm(nq, axis=1), 1.0, atol=1e-15)
    assert np.all(nq[:, 0] >= 0.0)
    ref = from_scipy_quat(Rotation.from_quat(to_scipy_quat(q)).as_quat())
    assert same_rotation(nq, ref).max() < 1e-15 * 10
    for i in range(0, N, 10):
        qs = q[i].copy()
        rot.quat_normalize_s(qs)
        np.testing.assert_allclose(qs, nq[i], rtol=0, atol=1e-15)


def test_skew(rng):
    v = rng.normal(size=(100, 3))
    u = rng.normal(size=(100, 3))
    S = rot.skew(v)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", S, u), np.cross(v, u), atol=1e-15)
    np.testing.assert_array_equal(S, -np.swapaxes(S, 1, 2))
    for i in range(10):
        np.testing.assert_array_equal(rot.skew_s(v[i]), S[i])


# --- small-angle helpers and orthonormalisation -----------------------------------------------
def test_small_angle_dcm(rng):
    for mag in (1e-3, 1e-5, 1e-7):
        phi = rng.normal(size=(200, 3))
        phi *= mag / np.linalg.norm(phi, axis=1, keepdims=True)
        approx = rot.small_angle_dcm(phi)
        exact = Rotation.from_rotvec(phi).as_matrix()
        # I + [phi x] is exact to first order: the error is |phi|^2 / 2 at most
        assert np.abs(approx - exact).max() <= 0.5 * mag**2 * (1 + 1e-6) + 1e-16
    np.testing.assert_array_equal(rot.small_angle_dcm([0.0, 0.0, 0.0]), np.eye(3))


def test_orthonormalize(rng, rots):
    R = rots.as_matrix()[:200]
    # polar decomposition: R @ P with P symmetric positive definite comes back to R
    A = rng.normal(size=(200, 3, 3)) * 1e-3
    P = np.eye(3) + 0.5 * (A + np.swapaxes(A, 1, 2))
    np.testing.assert_allclose(rot.orthonormalize(R @ P), R, rtol=0, atol=1e-14)
    # any perturbation: the result is a proper rotation close to the input
    M = R + rng.normal(size=(200, 3, 3)) * 1e-6
    O = rot.orthonormalize(M)
    np.testing.assert_allclose(O @ np.swapaxes(O, 1, 2), np.broadcast_to(np.eye(3), O.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(O), 1.0, atol=1e-14)
    assert np.abs(O - R).max() < 1e-5
    with pytest.raises(ValueError, match="reflection"):
        rot.orthonormalize(np.diag([1.0, 1.0, -1.0]))


# --- angle wrapping --------------------------------------------------------------------------
def test_wrap_angle():
    a = np.array([0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 2 * np.pi, 7.0, -7.0, 1e-17, -1e-17])
    w = rot.wrap_angle(a)
    np.testing.assert_allclose(w, [0.0, np.pi, np.pi, np.pi, np.pi, 0.0, 7.0 - 2 * np.pi, -7.0 + 2 * np.pi,
                                   1e-17, -1e-17], rtol=0, atol=1e-15)
    rng = np.random.default_rng(3)
    x = rng.uniform(-100, 100, 10_000)
    w = rot.wrap_angle(x)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(x), atol=1e-13)
    np.testing.assert_allclose(np.sin(w), np.sin(x), atol=1e-13)


def test_wrap_deg():
    np.testing.assert_allclose(rot.wrap_deg([0.0, 180.0, -180.0, 540.0, 359.0, -181.0, 45.0]),
                               [0.0, 180.0, 180.0, 180.0, -1.0, 179.0, 45.0], rtol=0, atol=1e-12)
    x = np.random.default_rng(4).uniform(-2000, 2000, 10_000)
    w = rot.wrap_deg(x)
    assert np.all(w > -180.0) and np.all(w <= 180.0)
    k = (x - w) / 360.0  # a whole number of turns removed
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-12)


# --- slerp --------------------------------------------------------------------------------
def test_slerp_matches_scipy(rng):
    t_key = np.cumsum(rng.uniform(0.1, 1.0, 50))
    # keys no more than ~100 deg apart (slerp takes the short way, as scipy does)
    keys = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.5, size=(50, 3)), axis=0))
    t = rng.uniform(t_key[0], t_key[-1], 1000)
    t = np.r_[t, t_key]  # exactly at the keys too
    ref = Slerp(t_key, keys)(t)
    ours = rot.slerp(t, t_key, from_scipy_quat(keys.as_quat()))
    assert same_rotation(ours, from_scipy_quat(ref.as_quat())).max() < 1e-12
    # sign of input keys does not matter
    flipped = from_scipy_quat(keys.as_quat()) * np.where(rng.random(50) < 0.5, -1.0, 1.0)[:, None]
    ours2 = rot.slerp(t, t_key, flipped)
    assert same_rotation(ours2, ours).max() < 1e-14


def test_slerp_clamps_outside_keys():
    t_key = np.array([0.0, 1.0])
    q_key = rot.euler_to_quat(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    q = rot.slerp(np.array([-1.0, 0.25, 2.0]), t_key, q_key)
    np.testing.assert_allclose(rot.quat_to_euler(q), [[0, 0, 0], [0, 0, 0.25], [0, 0, 1.0]], atol=1e-15)


def test_vector_shape_errors():
    with pytest.raises(ValueError, match="rpy"):
        rot.euler_to_dcm([1.0, 2.0])
    with pytest.raises(ValueError, match="phi"):
        rot.rotvec_to_quat(np.zeros((5, 4)))
