"""Static IMU recordings for planning and testing a multi-position calibration
(:mod:`terranav.estimation.calibration`): sensor matrices from scale factors and
misalignments, orientation designs, raw static samples with noise."""

from __future__ import annotations

import math

import numpy as np


def sensor_matrix(scale, misalignment) -> np.ndarray:
    """Sensor matrix ``K = S T`` from scale factors ``s`` (3,) and misalignment angles
    ``alpha`` (3x3, rad; rows normalised so that ``asin(T[i, j]) = alpha[i, j]`` exactly)."""
    ang = np.asarray(misalignment, dtype=float)
    T = np.sin(ang)
    for i in range(3):
        rest = 1.0 - np.sum(np.delete(T[i], i) ** 2)
        T[i, i] = math.sqrt(rest)
    return np.asarray(scale, dtype=float)[:, None] * T


def random_orientations(n: int, rng) -> np.ndarray:
    """``n`` unit 'up' directions in the body frame spread over the sphere: the six axis
    directions first, then random ones (a good multi-position design)."""
    base = np.vstack([np.eye(3), -np.eye(3)])
    extra = rng.normal(size=(max(n - 6, 0), 3))
    extra /= np.linalg.norm(extra, axis=1)[:, None]
    return np.vstack([base, extra])[:n]


def simulate_static(up, duration_s, rate_hz, *, g, accel_bias, accel_K, accel_noise, gyro_bias=np.zeros(3),
                    gyro_K=np.eye(3), gyro_noise=0.0, omega_b=None, rng):
    """Raw static accelerometer and gyro samples for one orientation.

    ``up`` is the body-frame unit vector pointing up (the true specific force is ``g * up``);
    noise densities in m/s^2/sqrt(Hz) and rad/s/sqrt(Hz); ``omega_b`` the true angular rate in b.
    """
    n = int(round(duration_s * rate_hz))
    f = g * np.asarray(up, dtype=float)
    w = np.zeros(3) if omega_b is None else np.asarray(omega_b, dtype=float)
    sa = accel_noise * math.sqrt(rate_hz)
    sg = gyro_noise * math.sqrt(rate_hz)
    a = accel_K @ f + accel_bias + sa * rng.normal(size=(n, 3))
    gy = gyro_K @ w + gyro_bias + sg * rng.normal(size=(n, 3))
    return a, gy
