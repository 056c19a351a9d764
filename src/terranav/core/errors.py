"""Linearized INS error dynamics in NED and the error-state layout (SEED-SPEC section 5).

The error state is defined once here, as named blocks; every other module indexes
through a :class:`StateLayout` (never through magic numbers)::

    P_ID   dr_n    position error, NED metres (INS minus true)
    V_ID   dv_n    velocity error, NED m/s
    PHI_ID phi     attitude error (phi angle, rad): C_bn_ins = (I - [phi x]) C_bn_true
    BG_ID  db_g    residual gyro bias, rad/s
    BA_ID  db_a    residual accelerometer bias, m/s^2
    SG_ID  ds_g    residual gyro scale factor (optional, 21-state form)
    SA_ID  ds_a    residual accelerometer scale factor (optional)
    TD_ID  tau     time offset of the aiding stamps w.r.t. the IMU clock, s (optional)
    OS_ID  ds_o    odometer scale-factor error (optional)
    MA_ID  dpsi_m  IMU-to-vehicle mounting angles (pitch, yaw), rad (optional)
    GB_ID  db_r    GNSS position error, NED metres: a first-order Gauss-Markov process
                   (time-correlated fix errors, Groves 2013 sec. 3.4.3), the residual
                   ``true minus estimated`` like the IMU biases (optional)

Biases and scale factors are first-order Gauss-Markov processes ``x' = -x/T + w`` with
``E[w^2] = 2 sigma^2 / T`` (steady-state sigma), or random walks when T is infinite.

The dynamics matrix F is that of the phi-angle error model with the position error
in NED metres [1]_ [2]_. Its sparsity pattern is fixed for a layout, and the
covariance propagation exploits it (see :func:`propagate_cov_s`).

References
----------
.. [1] E.-H. Shin, "Estimation techniques for low-cost inertial navigation",
       PhD thesis, University of Calgary, 2005, ch. 2-3.
.. [2] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
       Navigation Systems*, 2nd ed., 2013, ch. 14.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from . import earth

# indices into the integer layout vector handed to the compiled kernels
L_N, L_P, L_V, L_PHI, L_BG, L_BA, L_SG, L_SA, L_TD, L_OS, L_MA, L_GB = range(12)
LAYOUT_SIZE = 12


@dataclass(frozen=True)
class StateLayout:
    """Offsets of the named error-state blocks (-1 when a block is absent)."""

    scale_factors: bool = False
    time_offset: bool = False
    odometer_scale: bool = False
    mounting: bool = False
    gnss_bias: bool = False

    @property
    def P_ID(self) -> int:
        return 0

    @property
    def V_ID(self) -> int:
        return 3

    @property
    def PHI_ID(self) -> int:
        return 6

    @property
    def BG_ID(self) -> int:
        return 9

    @property
    def BA_ID(self) -> int:
        return 12

    def _offsets(self):
        n = 15
        sg = sa = td = os_ = ma = gb = -1
        if self.scale_factors:
            sg, sa = n, n + 3
            n += 6
        if self.time_offset:
            td = n
            n += 1
        if self.odometer_scale:
            os_ = n
            n += 1
        if self.mounting:
            ma = n
            n += 2
        if self.gnss_bias:
            gb = n
            n += 3
        return n, sg, sa, td, os_, ma, gb

    @property
    def n(self) -> int:
        return self._offsets()[0]

    @property
    def SG_ID(self) -> int:
        return self._offsets()[1]

    @property
    def SA_ID(self) -> int:
        return self._offsets()[2]

    @property
    def TD_ID(self) -> int:
        return self._offsets()[3]

    @property
    def OS_ID(self) -> int:
        return self._offsets()[4]

    @property
    def MA_ID(self) -> int:
        return self._offsets()[5]

    @property
    def GB_ID(self) -> int:
        return self._offsets()[6]

    def to_array(self) -> np.ndarray:
        n, sg, sa, td, os_, ma, gb = self._offsets()
        return np.array([n, 0, 3, 6, 9, 12, sg, sa, td, os_, ma, gb], dtype=np.int64)

    def names(self) -> list[str]:
        """Human-readable name of every state, in order."""
        out = [f"{b}_{a}" for b in ("dr", "dv") for a in "NED"]
        out += [f"phi_{a}" for a in "NED"]
        out += [f"bg_{a}" for a in "xyz"] + [f"ba_{a}" for a in "xyz"]
        if self.scale_factors:
            out += [f"sg_{a}" for a in "xyz"] + [f"sa_{a}" for a in "xyz"]
        if self.time_offset:
            out += ["time_offset"]
        if self.odometer_scale:
            out += ["odo_scale"]
        if self.mounting:
            out += ["mount_pitch", "mount_yaw"]
        if self.gnss_bias:
            out += [f"gnss_bias_{a}" for a in "NED"]
        return out


def sparsity_pattern(layout: StateLayout) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the (structurally) non-zero entries of F."""
    n = layout.n
    m = np.zeros((n, n), dtype=bool)
    P, V, A, G, B = layout.P_ID, layout.V_ID, layout.PHI_ID, layout.BG_ID, layout.BA_ID

    def blk(r, c, full=True):
        if full:
            m[r:r + 3, c:c + 3] = True
        else:
            m[r:r + 3, c:c + 3] |= np.eye(3, dtype=bool)

    blk(P, P)
    blk(P, V, full=False)
    blk(V, P)
    blk(V, V)
    blk(V, A)
    blk(V, B)
    blk(A, P)
    blk(A, V)
    blk(A, A)
    blk(A, G)
    blk(G, G, full=False)
    blk(B, B, full=False)
    if layout.scale_factors:
        blk(V, layout.SA_ID)
        blk(A, layout.SG_ID)
        blk(layout.SG_ID, layout.SG_ID, full=False)
        blk(layout.SA_ID, layout.SA_ID, full=False)
    for idx in (layout.TD_ID, layout.OS_ID):
        if idx >= 0:
            m[idx, idx] = True
    if layout.MA_ID >= 0:
        m[layout.MA_ID, layout.MA_ID] = True
        m[layout.MA_ID + 1, layout.MA_ID + 1] = True
    if layout.GB_ID >= 0:
        blk(layout.GB_ID, layout.GB_ID, full=False)
    rows, cols = np.nonzero(m)
    return rows.astype(np.int64), cols.astype(np.int64)


@njit(cache=True, inline="always")
def fill_F_s(F, lay, nav, C, f_n, f_b, w_b, inv_tau):
    """Write the continuous-time error dynamics into ``F`` (only the pattern entries).

    Parameters
    ----------
    F : (n, n) float64
        Output; entries outside :func:`sparsity_pattern` are left untouched (zero).
    lay : int64 layout vector (``StateLayout.to_array``).
    nav : (10,) navigation state.
    C : (3, 3) C_bn.
    f_n, f_b : (3,) specific force in n and b [m/s^2].
    w_b : (3,) angular rate w_ib^b [rad/s].
    inv_tau : (n,) float64
        -1/T for every Gauss-Markov state (0 for random walks / constants), used on the
        diagonal of the sensor-error and calibration blocks.
    """
    P = lay[L_P]
    V = lay[L_V]
    A = lay[L_PHI]
    G = lay[L_BG]
    B = lay[L_BA]
    lat = nav[0]
    h = nav[2]
    vn = nav[3]
    ve = nav[4]
    vd = nav[5]
    sl = np.sin(lat)
    cl = np.cos(lat)
    tl = sl / cl
    w = 1.0 - earth.E2 * sl * sl
    sw = np.sqrt(w)
    rn = earth.A / sw
    rm = earth.A * (1.0 - earth.E2) / (w * sw)
    rmh = rm + h
    rnh = rn + h
    wie = earth.OMEGA_IE
    g = earth.GAMMA_E * (1.0 + earth.K_SOMIGLIANA * sl * sl) / sw
    sec2 = 1.0 / (cl * cl)
    # position
    F[P + 0, P + 0] = -vd / rmh
    F[P + 0, P + 1] = 0.0
    F[P + 0, P + 2] = vn / rmh
    F[P + 1, P + 0] = ve * tl / rnh
    F[P + 1, P + 1] = -(vd + vn * tl) / rnh
    F[P + 1, P + 2] = ve / rnh
    F[P + 2, P + 0] = 0.0
    F[P + 2, P + 1] = 0.0
    F[P + 2, P + 2] = 0.0
    F[P + 0, V + 0] = 1.0
    F[P + 1, V + 1] = 1.0
    F[P + 2, V + 2] = 1.0
    # velocity
    F[V + 0, P + 0] = -2.0 * ve * wie * cl / rmh - ve * ve * sec2 / (rmh * rnh)
    F[V + 0, P + 1] = 0.0
    F[V + 0, P + 2] = vn * vd / (rmh * rmh) - ve * ve * tl / (rnh * rnh)
    F[V + 1, P + 0] = 2.0 * wie * (vn * cl - vd * sl) / rmh + vn * ve * sec2 / (rmh * rnh)
    F[V + 1, P + 1] = 0.0
    F[V + 1, P + 2] = (ve * vd + vn * ve * tl) / (rnh * rnh)
    F[V + 2, P + 0] = 2.0 * wie * ve * sl / rmh
    F[V + 2, P + 1] = 0.0
    F[V + 2, P + 2] = -ve * ve / (rnh * rnh) - vn * vn / (rmh * rmh) + 2.0 * g / (np.sqrt(rm * rn) + h)
    F[V + 0, V + 0] = vd / rmh
    F[V + 0, V + 1] = -2.0 * (wie * sl + ve * tl / rnh)
    F[V + 0, V + 2] = vn / rmh
    F[V + 1, V + 0] = 2.0 * wie * sl + ve * tl / rnh
    F[V + 1, V + 1] = (vd + vn * tl) / rnh
    F[V + 1, V + 2] = 2.0 * wie * cl + ve / rnh
    F[V + 2, V + 0] = -2.0 * vn / rmh
    F[V + 2, V + 1] = -2.0 * (wie * cl + ve / rnh)
    F[V + 2, V + 2] = 0.0
    # [f_n x]
    F[V + 0, A + 0] = 0.0
    F[V + 0, A + 1] = -f_n[2]
    F[V + 0, A + 2] = f_n[1]
    F[V + 1, A + 0] = f_n[2]
    F[V + 1, A + 1] = 0.0
    F[V + 1, A + 2] = -f_n[0]
    F[V + 2, A + 0] = -f_n[1]
    F[V + 2, A + 1] = f_n[0]
    F[V + 2, A + 2] = 0.0
    for i in range(3):
        for j in range(3):
            F[V + i, B + j] = C[i, j]
            F[A + i, G + j] = -C[i, j]
    # attitude
    F[A + 0, P + 0] = -wie * sl / rmh
    F[A + 0, P + 1] = 0.0
    F[A + 0, P + 2] = ve / (rnh * rnh)
    F[A + 1, P + 0] = 0.0
    F[A + 1, P + 1] = 0.0
    F[A + 1, P + 2] = -vn / (rmh * rmh)
    F[A + 2, P + 0] = -wie * cl / rmh - ve * sec2 / (rmh * rnh)
    F[A + 2, P + 1] = 0.0
    F[A + 2, P + 2] = -ve * tl / (rnh * rnh)
    F[A + 0, V + 0] = 0.0
    F[A + 0, V + 1] = 1.0 / rnh
    F[A + 0, V + 2] = 0.0
    F[A + 1, V + 0] = -1.0 / rmh
    F[A + 1, V + 1] = 0.0
    F[A + 1, V + 2] = 0.0
    F[A + 2, V + 0] = 0.0
    F[A + 2, V + 1] = -tl / rnh
    F[A + 2, V + 2] = 0.0
    # -[w_in x]
    win_n = wie * cl + ve / rnh
    win_e = -vn / rmh
    win_d = -wie * sl - ve * tl / rnh
    F[A + 0, A + 0] = 0.0
    F[A + 0, A + 1] = win_d
    F[A + 0, A + 2] = -win_e
    F[A + 1, A + 0] = -win_d
    F[A + 1, A + 1] = 0.0
    F[A + 1, A + 2] = win_n
    F[A + 2, A + 0] = win_e
    F[A + 2, A + 1] = -win_n
    F[A + 2, A + 2] = 0.0
    for i in range(3):
        F[G + i, G + i] = inv_tau[G + i]
        F[B + i, B + i] = inv_tau[B + i]
    SG = lay[L_SG]
    SA = lay[L_SA]
    if SG >= 0:
        for i in range(3):
            for j in range(3):
                F[V + i, SA + j] = C[i, j] * f_b[j]
                F[A + i, SG + j] = -C[i, j] * w_b[j]
            F[SG + i, SG + i] = inv_tau[SG + i]
            F[SA + i, SA + i] = inv_tau[SA + i]
    for blk in (L_TD, L_OS):
        k = lay[blk]
        if k >= 0:
            F[k, k] = inv_tau[k]
    k = lay[L_MA]
    if k >= 0:
        F[k, k] = inv_tau[k]
        F[k + 1, k + 1] = inv_tau[k + 1]
    k = lay[L_GB]
    if k >= 0:
        for i in range(3):
            F[k + i, k + i] = inv_tau[k + i]


@njit(cache=True, inline="always")
def propagate_cov_s(P, F, rows, cols, dt, tmp):
    """``P <- (I + F dt) P (I + F dt)^T`` using the sparsity pattern of F (no Q)."""
    n = P.shape[0]
    nnz = rows.shape[0]
    for i in range(n):
        for j in range(n):
            tmp[i, j] = P[i, j]
    for k in range(nnz):
        i = rows[k]
        j = cols[k]
        a = F[i, j] * dt
        if a != 0.0:
            for c in range(n):
                tmp[i, c] += a * P[j, c]
    for i in range(n):
        for j in range(n):
            P[i, j] = tmp[i, j]
    for k in range(nnz):
        i = rows[k]
        j = cols[k]
        a = F[i, j] * dt
        if a != 0.0:
            for r in range(n):
                P[r, i] += a * tmp[r, j]


@njit(cache=True)
def add_process_noise_s(P, lay, C, q_diag, dt):
    """``P += G Qc G^T dt``: velocity and attitude white noise rotated by C_bn, sensor
    error and calibration states with their own spectral densities ``q_diag``."""
    V = lay[L_V]
    A = lay[L_PHI]
    n = P.shape[0]
    for i in range(3):
        for j in range(3):
            sv = 0.0
            sa = 0.0
            for k in range(3):
                sv += C[i, k] * q_diag[V + k] * C[j, k]
                sa += C[i, k] * q_diag[A + k] * C[j, k]
            P[V + i, V + j] += sv * dt
            P[A + i, A + j] += sa * dt
    for i in range(lay[L_BG], n):
        P[i, i] += q_diag[i] * dt


@njit(cache=True, inline="always")
def propagate_state_s(x, F, rows, cols, dt, tmp):
    """``x <- (I + F dt) x`` (open-loop error-state propagation)."""
    n = x.shape[0]
    for i in range(n):
        tmp[i] = 0.0
    for k in range(rows.shape[0]):
        tmp[rows[k]] += F[rows[k], cols[k]] * x[cols[k]]
    for i in range(n):
        x[i] += tmp[i] * dt
