"""The numpy rotations of terranav.core.rotation are scipy's Rotation / Slerp (issue #17
point 9); each must give the result of the hand-written formulas it replaced to 1e-12.

The former formulas live on as the numba scalar kernels (``*_s``, kept for the compiled loops:
numba cannot call scipy), so the kernels are the "old" side here; the former numpy slerp
(``q0 exp(u log(q0^-1 q1))`` on the shortest arc) and rotation-vector formulas are written
out below from their equations. Random inputs away from gimbal lock, every Shepperd branch,
the lock rule, NaN rows, shapes, and analytic cases.
"""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import rotation as rot

N = 500
TOL = 1e-12


def _rpy(rng, n, pitch_max_deg=89.9):
    pm = np.radians(pitch_max_deg)
    return np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-pm, pm, n), rng.uniform(-np.pi, np.pi, n)])


def _quats(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, :1] < 0, -q, q)


@pytest.fixture
def rng():
    return np.random.default_rng(1717)


def _kernel(fn, rows, out_shape):
    out = np.empty((len(rows),) + out_shape)
    for i, r in enumerate(rows):
        fn(r, out[i])
    return out


def test_euler_dcm_quaternion_equal_the_kernels(rng):
    rpy = _rpy(rng, N)
    C_old = np.empty((N, 3, 3))
    for i, (r, p, y) in enumerate(rpy):
        rot.euler_to_dcm_s(r, p, y, C_old[i])
    C_new = rot.euler_to_dcm(rpy)
    assert np.max(np.abs(C_new - C_old)) < TOL
    assert np.max(np.abs(rot.dcm_to_euler(C_old) - _kernel(rot.dcm_to_euler_s, C_old, (3,)))) < TOL
    q_old = _kernel(rot.dcm_to_quat_s, C_old, (4,))
    assert np.max(np.abs(rot.dcm_to_quat(C_old) - q_old)) < TOL
    assert np.max(np.abs(rot.euler_to_quat(rpy) - q_old)) < TOL          # the same sign (w >= 0)
    assert np.max(np.abs(rot.quat_to_dcm(q_old) - _kernel(rot.quat_to_dcm_s, q_old, (3, 3)))) < TOL
    assert np.max(np.abs(rot.quat_to_euler(q_old) - _kernel(rot.quat_to_euler_s, q_old, (3,)))) < TOL
    assert np.max(np.abs(rot.dcm_to_euler(C_new) - rpy)) < 1e-11          # round trip


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("angle_deg", [179.0, 180.0, -120.0, 3.0])
def test_dcm_to_quat_every_shepperd_branch(axis, angle_deg):
    phi = np.zeros(3)
    phi[axis] = np.radians(angle_deg)
    C = rot.rotvec_to_dcm(phi)
    q_old = np.empty(4)
    rot.dcm_to_quat_s(C, q_old)
    assert np.max(np.abs(rot.dcm_to_quat(C) - q_old)) < TOL


def test_gimbal_lock_keeps_the_terranav_rule():
    """At pitch = +-90 deg only yaw -+ roll is defined: terranav puts it all in yaw (roll = 0),
    as the kernels do, and the angles reproduce the rotation."""
    for pitch in (np.pi / 2, -np.pi / 2):
        C = rot.euler_to_dcm([0.3, pitch, 1.1])
        old = np.empty(3)
        rot.dcm_to_euler_s(C, old)
        new = rot.dcm_to_euler(C)
        assert new[0] == 0.0 and abs(new[1] - pitch) < 1e-7
        assert np.max(np.abs(new - old)) < TOL
        assert np.max(np.abs(rot.euler_to_dcm(new) - C)) < 1e-7      # arcsin(1 - eps): 3e-8 rad
        q = rot.dcm_to_quat(C)
        oq = np.empty(3)
        rot.quat_to_euler_s(q, oq)
        assert np.max(np.abs(rot.quat_to_euler(q) - oq)) < 1e-7          # pitch via arcsin at lock
        assert rot.quat_to_euler(q)[0] == 0.0


def test_analytic_rotations():
    # yaw 90 deg: body forward points east; pitch up 30 deg: body forward points up (-down)
    C = rot.euler_to_dcm([0.0, 0.0, np.pi / 2])
    assert np.max(np.abs(C @ [1, 0, 0] - [0, 1, 0])) < 1e-15
    C = rot.euler_to_dcm([0.0, np.radians(30), 0.0])
    assert np.max(np.abs(C @ [1, 0, 0] - [np.cos(np.radians(30)), 0, -0.5])) < 1e-15
    # a 90 deg roll about x: quaternion (cos 45, sin 45, 0, 0), rotation vector (pi/2, 0, 0)
    q = rot.euler_to_quat([np.pi / 2, 0.0, 0.0])
    assert np.max(np.abs(q - [np.sqrt(0.5), np.sqrt(0.5), 0, 0])) < 1e-15
    assert np.max(np.abs(rot.quat_to_rotvec(q) - [np.pi / 2, 0, 0])) < 1e-15
    # composition of two yaws of 20 and 30 deg is a yaw of 50 deg; its inverse is -50 deg
    q50 = rot.quat_mult(rot.euler_to_quat([0, 0, np.radians(20)]), rot.euler_to_quat([0, 0, np.radians(30)]))
    assert abs(rot.quat_to_euler(q50)[2] - np.radians(50)) < 1e-15
    assert abs(rot.quat_to_euler(rot.quat_conj(q50))[2] + np.radians(50)) < 1e-15
    # slerp a quarter of the way from yaw 10 deg to yaw 50 deg: yaw 20 deg
    qk = rot.euler_to_quat(np.radians([[0, 0, 10], [0, 0, 50]]))
    assert abs(rot.quat_to_euler(rot.slerp(np.array([0.25]), np.array([0.0, 1.0]), qk))[0, 2]
               - np.radians(20)) < 1e-15


def test_composition_inverse_and_rotate_equal_the_kernels(rng):
    p, q = _quats(rng, N), _quats(rng, N)
    old = _kernel(lambda a, out: rot.quat_mult_s(a[:4], a[4:], out), np.hstack([p, q]), (4,))
    assert np.max(np.abs(rot.quat_mult(p, q) - old)) < TOL                 # sign kept, as the product
    assert np.max(np.abs(rot.quat_mult(p[0], q) - rot.quat_mult(np.broadcast_to(p[0], q.shape), q))) == 0
    conj = p * [1, -1, -1, -1]
    assert np.max(np.abs(rot.quat_conj(p) - conj)) < TOL
    v = rng.normal(size=(N, 3))
    C = _kernel(rot.quat_to_dcm_s, p, (3, 3))
    assert np.max(np.abs(rot.quat_rotate(p, v) - np.einsum("nij,nj->ni", C, v))) < TOL
    assert np.max(np.abs(rot.quat_rotate(p[3], v) - v @ C[3].T)) < TOL


def _rotvec_to_quat_old(phi):
    a = np.linalg.norm(phi, axis=-1, keepdims=True)
    return np.concatenate([np.cos(0.5 * a), np.sinc(0.5 * a / np.pi) * 0.5 * phi], axis=-1)


def _quat_to_rotvec_old(q):
    q = np.where(q[..., :1] < 0, -q, q)
    sn = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    return 2.0 * np.arctan2(sn, q[..., :1]) / sn * q[..., 1:]


def test_rotation_vectors_equal_the_former_formulas(rng):
    axis = rng.normal(size=(N, 3))
    phi = axis / np.linalg.norm(axis, axis=1, keepdims=True) * np.exp(rng.uniform(np.log(1e-9), np.log(3.1), (N, 1)))
    old = _rotvec_to_quat_old(phi)
    assert np.max(np.abs(rot.rotvec_to_quat(phi) - old)) < TOL
    k = _kernel(rot.rotvec_to_quat_s, phi, (4,))
    assert np.max(np.abs(rot.rotvec_to_quat(phi) - k)) < TOL
    assert np.max(np.abs(rot.quat_to_rotvec(old) - phi)) < 1e-11
    assert np.max(np.abs(rot.quat_to_rotvec(old) - _quat_to_rotvec_old(old))) < TOL
    C = rot.rotvec_to_dcm(phi)
    assert np.max(np.abs(C - _kernel(rot.quat_to_dcm_s, old, (3, 3)))) < TOL
    assert np.max(np.abs(rot.dcm_to_rotvec(C) - phi)) < 1e-11
    big = np.array([0.0, 0.0, 4.0])                     # beyond pi: cos(2) < 0 kept, as the formula
    assert np.max(np.abs(rot.rotvec_to_quat(big) - _rotvec_to_quat_old(big))) < TOL


def _slerp_old(t, tk, qk):
    """The former numpy slerp, from its equation."""
    idx = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
    u = np.clip((t - tk[idx]) / (tk[idx + 1] - tk[idx]), 0.0, 1.0)
    out = np.empty((len(t), 4))
    for n in range(len(t)):
        q0, q1 = qk[idx[n]], qk[idx[n] + 1]
        dq = np.empty(4)
        rot.quat_mult_s(q0 * [1, -1, -1, -1], q1, dq)
        dq = dq if dq[0] >= 0 else -dq
        r = np.empty(4)
        rot.rotvec_to_quat_s(u[n] * _quat_to_rotvec_old(dq), r)
        rot.quat_mult_s(q0, r, out[n])
        rot.quat_normalize_s(out[n])
    return out


def test_slerp_equals_the_former_formula(rng):
    tk = np.cumsum(rng.uniform(0.01, 0.2, 60))
    qk = rot.euler_to_quat(np.cumsum(rng.normal(scale=0.2, size=(60, 3)), axis=0))
    t = np.concatenate([rng.uniform(tk[0] - 1, tk[-1] + 1, 400), tk])
    new = rot.slerp(t, tk, qk)
    assert np.max(np.abs(new - _slerp_old(t, tk, qk))) < TOL
    assert np.max(np.abs(new[-60:] - qk)) < TOL                             # knots are knots
    assert np.max(np.abs(rot.slerp(np.array([tk[0] - 5, tk[-1] + 5]), tk, qk) - qk[[0, -1]])) < TOL
    assert rot.slerp(np.array(tk[3]), tk, qk).shape == (4,)


def test_non_finite_rows_and_shapes():
    rpy = np.array([[0.1, 0.2, 0.3], [np.nan, 0.0, 0.0]])
    C = rot.euler_to_dcm(rpy)
    assert np.isfinite(C[0]).all() and np.isnan(C[1]).all()
    assert np.isnan(rot.dcm_to_euler(C)[1]).all() and np.isfinite(rot.dcm_to_euler(C)[0]).all()
    assert np.isnan(rot.dcm_to_quat(C)[1]).all() and np.isnan(rot.euler_to_quat(rpy)[1]).all()
    assert rot.euler_to_dcm(np.zeros((0, 3))).shape == (0, 3, 3)
    assert rot.dcm_to_euler(np.zeros((0, 3, 3))).shape == (0, 3)
    assert rot.euler_to_dcm(np.zeros((2, 5, 3))).shape == (2, 5, 3, 3)
    assert rot.dcm_to_quat(np.eye(3)).shape == (4,)
    assert np.all(rot.quat_to_dcm(np.array([1.0, 0, 0, 0])) == np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        rot.quat_to_dcm(np.zeros(3))


def test_compare_interpolates_the_attitude_as_slerp_on_every_solution_epoch(rng):
    """compare() converts only the solution epochs that bracket a reference epoch: the same
    quaternions as slerp over all of them (to 1e-12), and the Euler errors from them."""
    from terranav.analysis.compare import compare
    from terranav.core.types import Trajectory

    n = 3000
    t = np.arange(n) * 0.01
    lla = np.column_stack([0.8 + t * 1e-7, 0.14 + t * 1e-7, 100 + 0 * t])
    rpy = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0)
    rpy[:, 1] = np.clip(rpy[:, 1], -1.4, 1.4)
    rpy[:, 2] = rot.wrap_angle(rpy[:, 2])
    sol = Trajectory(t, lla, np.ones((n, 3)), rpy, source="sol")
    tr = np.sort(rng.uniform(0.0, t[-1], 400))
    ref = Trajectory(tr, np.column_stack([0.8 + tr * 1e-7, 0.14 + tr * 1e-7, 100 + 0 * tr]), np.ones((400, 3)),
                     np.zeros((400, 3)), source="ref")
    e = compare(sol, ref)
    full = rot.slerp(tr, t, rot.euler_to_quat(rpy))
    assert np.max(np.abs(e.q_sol - full)) < TOL
    assert np.max(np.abs(e.att - rot.wrap_angle(rot.quat_to_euler(full)))) < TOL


def test_slerp_with_nan_keys_gives_nan_where_they_bracket():
    """A reference without attitude (the Husky's GPS reference: NaN rpy) is interpolated to NaN
    rows, as the former formula did, not refused by scipy's zero-norm check."""
    t_key = np.arange(6.0)
    q = rot.euler_to_quat(np.column_stack([np.zeros(6), np.zeros(6), np.linspace(0.0, 1.0, 6)]))
    q[2] = np.nan
    t = np.array([0.5, 1.5, 2.0, 2.5, 3.5, 5.0, 7.0])
    out = rot.slerp(t, t_key, q)
    bad = np.isnan(out).any(axis=1)
    assert bad.tolist() == [False, True, True, True, False, False, False]
    good = ~bad
    full = rot.slerp(t[good], np.delete(t_key, 2), np.delete(q, 2, axis=0))
    assert np.allclose(out[good], full, atol=1e-12)
    allnan = rot.slerp(t, t_key, np.full((6, 4), np.nan))
    assert np.isnan(allnan).all()
