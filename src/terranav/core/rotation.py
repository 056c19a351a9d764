"""Attitude representations: quaternions (scalar first, Hamilton), direction cosine
matrices, Euler angles (z-y-x: yaw, pitch, roll) and rotation vectors.

Naming: ``C_bn`` is the DCM that maps body-frame vectors into the navigation frame
(``v_n = C_bn @ v_b``, SEED-SPEC's C_b^n); ``q_bn`` is the quaternion of the same
rotation (``v_n = q_bn * v_b * conj(q_bn)``). Euler angles ``rpy = [roll, pitch, yaw]``
in radians with ``C_bn = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

Every kernel exists twice: a numba scalar kernel (``*_s``, one rotation, 1-D arrays)
for compiled loops, hand-written because numba cannot call scipy, and a vectorised numpy
function for arrays of shape (..., 3), (..., 4) or (..., 3, 3) (also a single rotation). The
numpy functions are thin wrappers of ``scipy.spatial.transform.Rotation`` and ``Slerp`` that
map terranav's conventions onto scipy's: Euler z-y-x ``[roll, pitch, yaw]`` is scipy's
intrinsic ``"ZYX"`` with ``[yaw, pitch, roll]``; quaternions are scalar first with a
non-negative scalar part; ``C_bn`` is ``as_matrix()`` (active, ``v_n = C_bn v_b``). At gimbal
lock (``|sin pitch| > 1 - 1e-12``) the Euler angles keep terranav's rule (roll = 0, all of
``yaw -+ roll`` in yaw), which is the kernels'. Rows with a non-finite component give NaN (scipy
refuses them), as the formulas did. ``tests/test_rotation_scipy.py`` checks each function
against the scalar kernels (the former formulas) to 1e-12.

References
----------
.. [1] P. G. Savage, "Strapdown inertial navigation integration algorithm design
       part 1: attitude algorithms", JGCD 21(1), 1998.
.. [2] J. Sola, "Quaternion kinematics for the error-state Kalman filter", 2017.
"""

from __future__ import annotations

import warnings

import numpy as np
from numba import njit


# --- numba scalar kernels -----------------------------------------------------------
@njit(cache=True)
def skew_s(v):
    """Skew-symmetric matrix [v x] so that ``skew(v) @ u == cross(v, u)``."""
    m = np.zeros((3, 3))
    m[0, 1] = -v[2]
    m[0, 2] = v[1]
    m[1, 0] = v[2]
    m[1, 2] = -v[0]
    m[2, 0] = -v[1]
    m[2, 1] = v[0]
    return m


@njit(cache=True)
def quat_mult_s(p, q, out):
    """Hamilton product ``out = p * q`` (scalar first); ``out`` may not alias."""
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]


@njit(cache=True)
def quat_normalize_s(q):
    """Normalise ``q`` in place and make its scalar part non-negative."""
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    q[0] /= n
    q[1] /= n
    q[2] /= n
    q[3] /= n


@njit(cache=True)
def rotvec_to_quat_s(phi, out):
    """Quaternion of the rotation vector ``phi`` (series near zero for accuracy)."""
    a2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    if a2 < 1e-8:
        # cos(a/2), sin(a/2)/a by Taylor series to O(a^6)
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        s = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        a = np.sqrt(a2)
        c = np.cos(0.5 * a)
        s = np.sin(0.5 * a) / a
    out[0] = c
    out[1] = s * phi[0]
    out[2] = s * phi[1]
    out[3] = s * phi[2]


@njit(cache=True, inline="always")
def rotvec_to_quat_t(px, py, pz):
    """Quaternion ``(w, x, y, z)`` of the rotation vector ``(px, py, pz)`` as scalars
    (allocation-free, for hot loops); 4th-order series for angles below 0.01 rad."""
    a2 = px * px + py * py + pz * pz
    if a2 < 1e-4:
        c = 1.0 - a2 * (1.0 / 8.0) + a2 * a2 * (1.0 / 384.0)
        s = 0.5 - a2 * (1.0 / 48.0) + a2 * a2 * (1.0 / 3840.0)
    else:
        a = np.sqrt(a2)
        c = np.cos(0.5 * a)
        s = np.sin(0.5 * a) / a
    return c, s * px, s * py, s * pz


@njit(cache=True, inline="always")
def quat_mult_unit_t(pw, px, py, pz, qw, qx, qy, qz):
    """Hamilton product ``p * q`` of scalar quaternions, normalised with a non-negative
    scalar part (allocation-free, for hot loops)."""
    rw = pw * qw - px * qx - py * qy - pz * qz
    rx = pw * qx + px * qw + py * qz - pz * qy
    ry = pw * qy - px * qz + py * qw + pz * qx
    rz = pw * qz + px * qy - py * qx + pz * qw
    n = np.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    if rw < 0.0:
        n = -n
    return rw / n, rx / n, ry / n, rz / n


@njit(cache=True)
def quat_to_dcm_s(q, C):
    """DCM of the unit quaternion ``q`` written into ``C`` (3x3)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    C[0, 0] = w * w + x * x - y * y - z * z
    C[0, 1] = 2.0 * (x * y - w * z)
    C[0, 2] = 2.0 * (x * z + w * y)
    C[1, 0] = 2.0 * (x * y + w * z)
    C[1, 1] = w * w - x * x + y * y - z * z
    C[1, 2] = 2.0 * (y * z - w * x)
    C[2, 0] = 2.0 * (x * z - w * y)
    C[2, 1] = 2.0 * (y * z + w * x)
    C[2, 2] = w * w - x * x - y * y + z * z


@njit(cache=True)
def dcm_to_quat_s(C, q):
    """Quaternion of the DCM ``C`` (Shepperd's method, numerically robust)."""
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    if tr > C[0, 0] and tr > C[1, 1] and tr > C[2, 2]:
        s = 2.0 * np.sqrt(1.0 + tr)
        q[0] = 0.25 * s
        q[1] = (C[2, 1] - C[1, 2]) / s
        q[2] = (C[0, 2] - C[2, 0]) / s
        q[3] = (C[1, 0] - C[0, 1]) / s
    elif C[0, 0] > C[1, 1] and C[0, 0] > C[2, 2]:
        s = 2.0 * np.sqrt(1.0 + C[0, 0] - C[1, 1] - C[2, 2])
        q[0] = (C[2, 1] - C[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (C[0, 1] + C[1, 0]) / s
        q[3] = (C[0, 2] + C[2, 0]) / s
    elif C[1, 1] > C[2, 2]:
        s = 2.0 * np.sqrt(1.0 + C[1, 1] - C[0, 0] - C[2, 2])
        q[0] = (C[0, 2] - C[2, 0]) / s
        q[1] = (C[0, 1] + C[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (C[1, 2] + C[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + C[2, 2] - C[0, 0] - C[1, 1])
        q[0] = (C[1, 0] - C[0, 1]) / s
        q[1] = (C[0, 2] + C[2, 0]) / s
        q[2] = (C[1, 2] + C[2, 1]) / s
        q[3] = 0.25 * s
    quat_normalize_s(q)


@njit(cache=True)
def euler_to_dcm_s(roll, pitch, yaw, C):
    """``C_bn = Rz(yaw) Ry(pitch) Rx(roll)`` written into ``C``."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    C[0, 0] = cp * cy
    C[0, 1] = -cr * sy + sr * sp * cy
    C[0, 2] = sr * sy + cr * sp * cy
    C[1, 0] = cp * sy
    C[1, 1] = cr * cy + sr * sp * sy
    C[1, 2] = -sr * cy + cr * sp * sy
    C[2, 0] = -sp
    C[2, 1] = sr * cp
    C[2, 2] = cr * cp


@njit(cache=True)
def dcm_to_euler_s(C, out):
    """Roll, pitch, yaw of ``C_bn`` (yaw in (-pi, pi]); pitch clipped at +-pi/2."""
    s = -C[2, 0]
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    if abs(s) > 1.0 - 1e-12:
        # gimbal lock: only yaw -+ roll is defined; put it all in yaw (roll = 0)
        out[0] = 0.0
        out[1] = np.arcsin(s)
        out[2] = np.arctan2(-C[0, 1], C[1, 1])
        return
    out[0] = np.arctan2(C[2, 1], C[2, 2])
    out[1] = np.arcsin(s)
    out[2] = np.arctan2(C[1, 0], C[0, 0])


@njit(cache=True)
def quat_to_euler_s(q, out):
    """Roll, pitch, yaw of the quaternion ``q_bn`` without forming the full DCM."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    c21 = 2.0 * (y * z + w * x)
    c22 = w * w - x * x - y * y + z * z
    c20 = 2.0 * (x * z - w * y)
    c10 = 2.0 * (x * y + w * z)
    c00 = w * w + x * x - y * y - z * z
    s = -c20
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    if abs(s) > 1.0 - 1e-12:
        out[0] = 0.0
        out[1] = np.arcsin(s)
        out[2] = np.arctan2(-2.0 * (x * y - w * z), w * w - x * x + y * y - z * z)
        return
    out[0] = np.arctan2(c21, c22)
    out[1] = np.arcsin(s)
    out[2] = np.arctan2(c10, c00)


# --- vectorised numpy functions -----------------------------------------------------
def _as_vec3(v, name="v"):
    v = np.asarray(v, dtype=float)
    if v.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {v.shape}")
    return v


def _as_quat(q):
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"q must have shape (..., 4), got {q.shape}")
    return q


def _as_dcm(C):
    C = np.asarray(C, dtype=float)
    if C.shape[-2:] != (3, 3):
        raise ValueError(f"C must have shape (..., 3, 3), got {C.shape}")
    return C


def _rowwise(x, item_ndim: int, out_shape: tuple, fn):
    """Apply ``fn`` (flat finite rows -> flat results of ``out_shape``) to the rows of ``x``
    (trailing ``item_ndim`` dimensions per rotation); rows with a non-finite value give NaN."""
    lead = x.shape[:x.ndim - item_ndim]
    flat = x.reshape((-1,) + x.shape[x.ndim - item_ndim:])
    ok = np.isfinite(flat).reshape(len(flat), -1).all(axis=1) if len(flat) else np.zeros(0, bool)
    out = np.full((len(flat),) + out_shape, np.nan)
    if ok.all():
        if len(flat):
            out = np.asarray(fn(flat), dtype=float).reshape(out.shape)
    elif ok.any():
        out[ok] = fn(flat[ok])
    return out.reshape(lead + out_shape)


def _rotation():
    """scipy's Rotation, imported at the first use (scipy.spatial costs about 1.4 s to import,
    which ``terranav --help`` and ``run --check`` should not pay)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def _from_quat(q):
    return _rotation().from_quat(q, scalar_first=True)


def _from_euler(rpy):
    # scipy >= 1.17 takes N-D batches of rotations (its release notes); it runs its vectorised
    # array-API backend for a leading batch axis (ndim 3) and
    # its per-rotation Cython backend otherwise; for from_euler, products and as_rotvec the
    # former is 4-9x faster (the same results), for as_matrix and from_matrix the latter
    R3 = _rotation().from_euler("ZYX", rpy[None, :, ::-1])
    return _rotation().from_quat(R3.as_quat()[0])


def _batched(R):
    """``R`` (n rotations) with a leading batch axis: scipy's vectorised backend."""
    return _rotation().from_quat(R.as_quat()[None])


def _from_matrix(C):
    return _rotation().from_matrix(C)


def _from_rotvec(phi):
    return _rotation().from_rotvec(phi)


def _positive_scalar(q):
    """The sign of the quaternion with a non-negative scalar part (terranav's convention)."""
    return np.where(q[..., :1] < 0.0, -q, q)


def _euler_of(R, C) -> np.ndarray:
    """``[roll, pitch, yaw]`` of rotations ``R`` (DCMs ``C``, (n, 3, 3)) with terranav's
    gimbal-lock rule: where ``|C[2, 0]| > 1 - 1e-12`` roll = 0 and yaw = atan2(-C01, C11)."""
    s = np.clip(-C[:, 2, 0], -1.0, 1.0)
    lock = np.abs(s) > 1.0 - 1e-12
    with warnings.catch_warnings():                 # scipy warns at its own lock threshold
        warnings.simplefilter("ignore", UserWarning)
        ypr = R.as_euler("ZYX")
    out = ypr[:, ::-1].copy()
    if lock.any():
        out[lock, 0] = 0.0
        out[lock, 1] = np.arcsin(s[lock])
        out[lock, 2] = np.arctan2(-C[lock, 0, 1], C[lock, 1, 1])
    return out


def skew(v):
    """Skew-symmetric matrices of vectors, shape (..., 3, 3)."""
    v = _as_vec3(v)
    m = np.zeros(v.shape[:-1] + (3, 3))
    m[..., 0, 1] = -v[..., 2]
    m[..., 0, 2] = v[..., 1]
    m[..., 1, 0] = v[..., 2]
    m[..., 1, 2] = -v[..., 0]
    m[..., 2, 0] = -v[..., 1]
    m[..., 2, 1] = v[..., 0]
    return m


def quat_mult(p, q):
    """Composition of rotations as quaternions (scalar first), ``p * q`` (Hamilton product of
    the unit quaternions: ``Rotation(p) * Rotation(q)``), broadcasting over (..., 4).

    The inputs are normalised (scipy); the sign is the product's (not made positive).
    """
    p, q = np.broadcast_arrays(_as_quat(p), _as_quat(q))
    pq = np.concatenate([p, q], axis=-1)
    return _rowwise(pq, 1, (4,), lambda a: (_from_quat(a[None, :, :4]) * _from_quat(a[None, :, 4:]))
                    .as_quat(scalar_first=True)[0])


def quat_conj(q):
    """Inverse rotation of unit quaternions (the conjugate; scalar first, sign kept)."""
    q = _as_quat(q)
    return _rowwise(q, 1, (4,), lambda a: _from_quat(a).inv().as_quat(scalar_first=True))


def quat_normalize(q):
    """Unit quaternions with non-negative scalar part."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    q = q / n
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_rotate(q, v):
    """Rotate vectors ``v`` by quaternions ``q``: ``q * v * conj(q)`` (``Rotation.apply``)."""
    q, v = _as_quat(q), _as_vec3(v)
    lead = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
    qv = np.concatenate([np.broadcast_to(q, lead + (4,)), np.broadcast_to(v, lead + (3,))], axis=-1)
    return _rowwise(qv, 1, (3,), lambda a: _from_quat(a[:, :4]).apply(a[:, 4:]))


def quat_to_dcm(q):
    """DCMs ``C_bn`` of unit quaternions ``q_bn``, shape (..., 3, 3)."""
    q = _as_quat(q)
    return _rowwise(q, 1, (3, 3), lambda a: _from_quat(a).as_matrix())


def dcm_to_quat(C):
    """Quaternions of DCMs, shape (..., 4), scalar part >= 0."""
    C = _as_dcm(C)
    return _rowwise(C, 2, (4,), lambda a: _positive_scalar(_from_matrix(a).as_quat(scalar_first=True)))


def euler_to_dcm(rpy):
    """``C_bn = Rz(yaw) Ry(pitch) Rx(roll)`` from ``rpy = [roll, pitch, yaw]`` (rad)."""
    rpy = _as_vec3(rpy, "rpy")
    return _rowwise(rpy, 1, (3, 3), lambda a: _from_euler(a).as_matrix())


def dcm_to_euler(C):
    """``[roll, pitch, yaw]`` (rad, yaw in (-pi, pi]) of DCMs ``C_bn``."""
    C = _as_dcm(C)
    return _rowwise(C, 2, (3,), lambda a: _euler_of(_from_matrix(a), a))


def euler_to_quat(rpy):
    """Quaternions ``q_bn`` of Euler angles (z-y-x), scalar part >= 0."""
    rpy = _as_vec3(rpy, "rpy")
    return _rowwise(rpy, 1, (4,), lambda a: _positive_scalar(_from_euler(a).as_quat(scalar_first=True)))


def quat_to_euler(q):
    """Euler angles of quaternions ``q_bn``."""
    q = _as_quat(q)

    def f(a):
        R = _from_quat(a)
        return _euler_of(R, R.as_matrix())
    return _rowwise(q, 1, (3,), f)


def rotvec_to_quat(phi):
    """Quaternions of rotation vectors (angle * axis); the scalar part is ``cos(angle / 2)``
    (negative beyond pi, as the formula gives)."""
    phi = _as_vec3(phi, "phi")
    return _rowwise(phi, 1, (4,), lambda a: _from_rotvec(a).as_quat(scalar_first=True))


def quat_to_rotvec(q):
    """Rotation vectors of unit quaternions (angle in [0, pi])."""
    q = _as_quat(q)
    return _rowwise(q, 1, (3,), lambda a: _from_quat(a[None]).as_rotvec()[0])


def rotvec_to_dcm(phi):
    """DCMs of rotation vectors (Rodrigues)."""
    phi = _as_vec3(phi, "phi")
    return _rowwise(phi, 1, (3, 3), lambda a: _from_rotvec(a).as_matrix())


def dcm_to_rotvec(C):
    """Rotation vectors of DCMs (angle in [0, pi])."""
    C = _as_dcm(C)
    return _rowwise(C, 2, (3,), lambda a: _batched(_from_matrix(a)).as_rotvec()[0])


def small_angle_dcm(phi):
    """First-order DCM ``I + [phi x]`` for a small rotation vector (not orthonormal)."""
    phi = _as_vec3(phi, "phi")
    return np.eye(3) + skew(phi)


def orthonormalize(C):
    """Nearest rotation matrix (SVD) of possibly non-orthonormal 3x3 matrices."""
    C = np.asarray(C, dtype=float)
    u, _, vt = np.linalg.svd(C)
    R = u @ vt
    d = np.linalg.det(R)
    if np.any(d < 0):
        raise ValueError("matrix is closer to a reflection than to a rotation")
    return R


def wrap_angle(a):
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def wrap_deg(a):
    """Wrap angles in degrees to (-180, 180]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + 180.0, 360.0) - 180.0
    return np.where(w == -180.0, 180.0, w)


def slerp(t, t_key, q_key):
    """Spherical linear interpolation of quaternions ``q_key`` at times ``t_key`` to ``t``
    (``scipy.spatial.transform.Slerp``; ``t_key`` strictly increasing), scalar part >= 0.

    ``t`` outside ``[t_key[0], t_key[-1]]`` is clamped to the end rotations. A key that is not
    finite (a reference without attitude: NaN rows) makes the times it brackets NaN.
    """
    t = np.asarray(t, dtype=float)
    t_key = np.asarray(t_key, dtype=float)
    q_key = _as_quat(q_key)
    from scipy.spatial.transform import Slerp

    ok = np.all(np.isfinite(q_key), axis=-1) & (np.sum(q_key * q_key, axis=-1) > 0.0)
    q_use = q_key if ok.all() else np.where(ok[:, None], q_key, np.array([1.0, 0.0, 0.0, 0.0]))
    interp = Slerp(t_key, _from_quat(q_use))
    tc = np.clip(t, t_key[0], t_key[-1]).reshape(-1)
    out = _positive_scalar(interp(tc).as_quat(scalar_first=True))
    if not ok.all():
        k = np.clip(np.searchsorted(t_key, tc, side="right") - 1, 0, len(t_key) - 2)
        out[~(ok[k] & ok[k + 1])] = np.nan
    return out.reshape(t.shape + (4,))
