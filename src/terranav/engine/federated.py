"""Decentralized (federated) fusion of local navigation filters by inverse-covariance
weighting (SEED-SPEC section 6, thesis equations 2.15-2.16).

Two identical local error-state filters run side by side on the same IMU -- INS/GNSS
and INS/odometry (odometer + non-holonomic constraints) -- each with its own
covariance. At every output epoch their position and velocity are combined, per
axis of the 3-axis position and 3-axis velocity, as

.. math:: P_g = (P_1^{-1} + P_2^{-1})^{-1}, \\qquad x_g = P_g (P_1^{-1} x_1 + P_2^{-1} x_2),

with the local 1-sigma values the filters report (their diagonal covariances). This
is the thesis' scheme without feedback ("no-reset" federated filter [1]_): the local
filters are not reset to the global estimate, so each stays statistically
self-contained, and the INS/odometry filter keeps the drift it accumulated since its
start.

Caveat (stated, not hidden): both local filters integrate the same IMU, so their
errors are correlated; the combination ignores the cross-covariance, so ``P_g`` is
optimistic (Carlson's federated filter divides the common process noise between the
local filters to bound this [1]_; the thesis' form does not).

Positions are combined on the local tangent plane of the first epoch (METRICS.md),
attitude is taken from the filter with the smaller summed attitude variance at each
epoch.

References
----------
.. [1] N. A. Carlson, "Federated square root filter for decentralized parallel
       processes", IEEE Trans. Aerospace and Electronic Systems 26(3), 1990.
.. [2] SEED-SPEC section 6 (thesis 2.15-2.16).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core import rotation
from ..core.earth import lla_to_local_ne, local_ne_to_lla
from ..core.exceptions import InputError
from ..core.types import Trajectory

__all__ = ["FederatedResult", "inverse_covariance_fusion", "federate"]


def inverse_covariance_fusion(x1, var1, x2, var2):
    """Per-component inverse-variance combination of two estimates.

    Parameters
    ----------
    x1, x2 : (..., k) estimates; var1, var2 : (..., k) their variances (> 0).

    Returns
    -------
    x_g, var_g : the fused estimate ``var_g (x1/var1 + x2/var2)`` and
    ``var_g = 1 / (1/var1 + 1/var2)``; the weight of estimate 1 is ``var_g / var1``.
    """
    x1 = np.asarray(x1, float)
    x2 = np.asarray(x2, float)
    v1 = np.asarray(var1, float)
    v2 = np.asarray(var2, float)
    if np.any(~(v1 > 0)) or np.any(~(v2 > 0)):
        raise InputError("variances must be positive and finite", field="var")
    i1 = 1.0 / v1
    i2 = 1.0 / v2
    vg = 1.0 / (i1 + i2)
    return vg * (i1 * x1 + i2 * x2), vg


@dataclass
class FederatedResult:
    """Global estimate and the weights used.

    Attributes
    ----------
    trajectory : Trajectory at the common epochs (``std`` keys ``pos_ned``, ``vel_ned``).
    weight_1 : (N, 6) weight of local filter 1 on N, E, D position and velocity.
    names : the two local filters' labels.
    """

    trajectory: Trajectory
    weight_1: np.ndarray
    names: tuple = ("local 1", "local 2")
    info: dict = field(default_factory=dict)


def _std(traj: Trajectory, key):
    s = traj.std.get(key) if traj.std else None
    if s is None:
        raise InputError(f"trajectory '{traj.source}' has no '{key}' sigmas (run the local filters with "
                         "the Navigator, whose trajectories carry them)", field=key)
    return np.asarray(s, float)


def federate(local_1: Trajectory, local_2: Trajectory, names=("INS/GNSS", "INS/odometry"),
             source: str = "INS/GNSS/odometry (decentralized)") -> FederatedResult:
    """Fuse two local filters' trajectories (same epochs) by inverse-covariance weighting
    of the 3-axis position and velocity (module docstring).

    ``local_*`` are :meth:`terranav.engine.navigator.Solution.trajectory` outputs (they carry
    ``std["pos_ned"]`` and ``std["vel_ned"]``).
    """
    if len(local_1.t) != len(local_2.t) or not np.allclose(local_1.t, local_2.t, rtol=0, atol=1e-9):
        raise InputError("local filters must share their output epochs", field="t")
    lla0 = local_1.lla[0]
    p1 = lla_to_local_ne(local_1.lla, lla0)
    p2 = lla_to_local_ne(local_2.lla, lla0)
    # lla_to_local_ne returns north, east, down
    sp1, sp2 = _std(local_1, "pos_ned"), _std(local_2, "pos_ned")
    sv1, sv2 = _std(local_1, "vel_ned"), _std(local_2, "vel_ned")
    tiny = 1e-12
    pg, vpg = inverse_covariance_fusion(p1, sp1**2 + tiny, p2, sp2**2 + tiny)
    vg, vvg = inverse_covariance_fusion(local_1.v_n, sv1**2 + tiny, local_2.v_n, sv2**2 + tiny)
    w1 = np.column_stack([vpg / (sp1**2 + tiny), vvg / (sv1**2 + tiny)])
    lla = local_ne_to_lla(pg, lla0)
    a1 = local_1.std.get("att") if local_1.std else None
    a2 = local_2.std.get("att") if local_2.std else None
    if a1 is not None and a2 is not None:
        use1 = np.sum(np.asarray(a1) ** 2, axis=1) <= np.sum(np.asarray(a2) ** 2, axis=1)
        q1 = rotation.euler_to_quat(local_1.rpy)
        q2 = rotation.euler_to_quat(local_2.rpy)
        rpy = rotation.quat_to_euler(np.where(use1[:, None], q1, q2))
        att = np.where(use1[:, None], a1, a2)
    else:
        rpy = local_1.rpy.copy()
        att = a1
    std = {"pos_ned": np.sqrt(vpg), "vel_ned": np.sqrt(vvg)}
    if att is not None:
        std["att"] = att
    tr = Trajectory(local_1.t.copy(), lla, vg, rpy, source=source, time_base=local_1.time_base, std=std)
    return FederatedResult(tr, w1, tuple(names), {"lla0": lla0})
