"""Ideal IMU output from an exact trajectory, and IMU error injection.

:func:`ideal_imu` integrates the exact angular rate ``w_ib^b`` and specific force
``f^b`` of a :class:`~terranav.sim.trajectory.SimTrajectory` over each sample interval
(t[k-1], t[k]] with composite Simpson's rule on ``n_sub`` sub-steps, in the
instantaneous body frame -- i.e. what an ideal integrating IMU outputs
(``dtheta_k = int w_ib^b dt``, ``dv_k = int f^b dt``); coning and sculling are left to
the mechanization, as with a real IMU. Or it samples the rates themselves.

:func:`corrupt_imu` applies an :class:`~terranav.core.imu.ImuErrorModel` (see that module
for the measurement model) and returns the corrupted data with the true error values,
so that estimators can be checked against them.

References
----------
.. [1] P. G. Savage, *Strapdown Analytics*, Strapdown Associates, 2000, ch. 7
       (integrated rate and specific-force outputs).
.. [2] IEEE Std 952-1997, annex C (noise terms of a gyro output).
.. [3] A. Gelb (ed.), *Applied Optimal Estimation*, MIT Press, 1974, section 3.8
       (exact discretization of a first-order Gauss-Markov process).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..core.exceptions import InputError
from ..core.imu import ImuErrorModel
from ..core.types import ImuData, Trajectory
from .trajectory import SimTrajectory, truth_to_trajectory


def make_rng(seed) -> np.random.Generator:
    """``numpy.random.Generator`` from a seed (int, SeedSequence, Generator or None)."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


# --- ideal IMU -------------------------------------------------------------------------
def ideal_imu(traj: SimTrajectory, rate_hz: float, t_start: float | None = None, t_end: float | None = None,
              kind: str = "increment", n_sub: int = 2, source: str = "sim-imu") -> tuple[ImuData, Trajectory]:
    """Error-free IMU data of ``traj`` at ``rate_hz`` and the truth at the same epochs.

    Parameters
    ----------
    traj : SimTrajectory
    rate_hz : float
        Output rate [Hz]; epochs ``t_start + k / rate_hz``.
    t_start, t_end : float, optional
        Time span (default: the whole trajectory).
    kind : {"increment", "rate"}
        ``"increment"``: row k holds the angle and velocity increments over
        (t[k-1], t[k]]; row 0 holds the rates at t[0] times the interval (the
        "previous" increment the mechanization uses for its first coning/sculling
        correction; exact when the trajectory starts at rest). ``"rate"``: w_ib^b and
        f^b sampled at t[k].
    n_sub : int
        Even number of Simpson sub-steps per interval (2 is accurate to ~1e-12 for land
        vehicle dynamics at 100 Hz).

    Returns
    -------
    imu : ImuData
    truth : Trajectory
        Exact state at ``imu.t`` (``extra``: omega_ib_b, f_b, speed, distance).
    """
    if kind not in ("increment", "rate"):
        raise InputError(f"kind must be 'increment' or 'rate', got {kind!r}", field="kind")
    if n_sub < 2 or n_sub % 2:
        raise InputError(f"n_sub must be an even number >= 2, got {n_sub!r}", field="n_sub")
    t = traj.times(rate_hz, t_start, t_end)
    n = len(t) - 1
    if n < 1:
        raise InputError("time span shorter than one IMU interval", field="t_end")
    dt = 1.0 / rate_hz
    if kind == "rate":
        st = traj.evaluate(t)
        imu = ImuData(t, st.omega_ib_b, st.f_b, kind="rate", source=source, time_base="sim")
        return imu, truth_to_trajectory(st)
    tf = t[0] + np.arange(n * n_sub + 1) * (dt / n_sub)
    tf[::n_sub] = t
    st = traj.evaluate(tf)
    w = np.ones(n_sub + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    w *= (dt / n_sub) / 3.0
    dth = np.zeros((n + 1, 3))
    dv = np.zeros((n + 1, 3))
    for j in range(n_sub + 1):
        sl = slice(j, j + n * n_sub, n_sub)
        dth[1:] += w[j] * st.omega_ib_b[sl]
        dv[1:] += w[j] * st.f_b[sl]
    _fix_boundary_intervals(traj, t, dth, dv)
    dth[0] = st.omega_ib_b[0] * dt
    dv[0] = st.f_b[0] * dt
    imu = ImuData(t, dth, dv, kind="increment", source=source, time_base="sim")
    sel = slice(0, None, n_sub)
    truth = Trajectory(t, st.lla[sel], st.v_n[sel], st.rpy[sel], source="truth", time_base="sim",
                       extra={"omega_ib_b": st.omega_ib_b[sel], "f_b": st.f_b[sel], "speed": st.speed[sel],
                              "distance": st.distance[sel]})
    return imu, truth


_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)


def _fix_boundary_intervals(traj: SimTrajectory, t, dth, dv):
    """Re-integrate the intervals that contain a segment boundary, piece by piece.

    The motion is analytic inside a segment but its higher derivatives jump at the
    boundaries, where Simpson's rule loses orders (errors of ~1e-8 rad per boundary,
    enough to tilt a free INS by that much); 5-point Gauss-Legendre on each smooth
    piece is exact to rounding.
    """
    tb = traj.boundaries
    eps = 1e-9
    tb = tb[(tb > t[0] + eps) & (tb < t[-1] - eps)]
    if tb.size == 0:
        return
    i = np.searchsorted(t, tb)                      # t[i-1] < tb <= t[i]
    inside = (t[i] - tb > eps) & (tb - t[i - 1] > eps)
    rows = np.unique(i[inside])
    if rows.size == 0:
        return
    a_l, b_l, r_l = [], [], []
    for k in rows:
        e = np.concatenate([[t[k - 1]], tb[(tb > t[k - 1] + eps) & (tb < t[k] - eps)], [t[k]]])
        a_l.append(e[:-1])
        b_l.append(e[1:])
        r_l.append(np.full(len(e) - 1, k))
    a, b, r = np.concatenate(a_l), np.concatenate(b_l), np.concatenate(r_l)
    half = 0.5 * (b - a)
    nodes = (0.5 * (a + b))[:, None] + half[:, None] * _GL_X[None, :]
    st = traj.evaluate(nodes.reshape(-1))
    wts = (half[:, None] * _GL_W[None, :]).reshape(-1, 1)
    rr = np.repeat(r, len(_GL_X))
    dth[rows] = 0.0
    dv[rows] = 0.0
    np.add.at(dth, rr, wts * st.omega_ib_b)
    np.add.at(dv, rr, wts * st.f_b)


# --- error injection ---------------------------------------------------------------------
@njit(cache=True)
def _gauss_markov(phi, c, w, b0):
    """``b[k] = phi[k] b[k-1] + c[k] w[k]`` with ``b[0] = b0`` (rows of 3)."""
    n = w.shape[0]
    out = np.empty((n, 3))
    for j in range(3):
        out[0, j] = b0[j]
    for k in range(1, n):
        for j in range(3):
            out[k, j] = phi[k] * out[k - 1, j] + c[k] * w[k, j]
    return out


def gauss_markov(t, sigma: float, tau: float, rng, shape3: bool = True) -> np.ndarray:
    """First-order Gauss-Markov samples at times ``t`` (stationary start), exact
    discretization ``b_k = e^{-dt/tau} b_{k-1} + sigma sqrt(1 - e^{-2 dt/tau}) w_k``.

    Returns an (N, 3) array (three independent axes).
    """
    t = np.asarray(t, dtype=float)
    rng = make_rng(rng)
    if sigma == 0.0:
        return np.zeros((len(t), 3))
    dt = np.concatenate([[0.0], np.diff(t)])
    phi = np.exp(-dt / tau)
    c = sigma * np.sqrt(-np.expm1(-2.0 * dt / tau))
    w = rng.standard_normal((len(t), 3))
    return _gauss_markov(phi, c, w, sigma * rng.standard_normal(3))


def _misalignment_matrix(sig_mis, sig_no, rng):
    """``M = -[theta x] + N``: triad rotation (3 angles) plus lower-triangular
    non-orthogonality (3 angles: y axis toward x; z axis toward x and toward y)."""
    th = sig_mis * rng.standard_normal(3)
    M = np.array([[0.0, th[2], -th[1]],
                  [-th[2], 0.0, th[0]],
                  [th[1], -th[0], 0.0]])
    nn = sig_no * rng.standard_normal(3)
    M[1, 0] += nn[0]
    M[2, 0] += nn[1]
    M[2, 1] += nn[2]
    return M


@dataclass
class ImuErrors:
    """The true errors injected by :func:`corrupt_imu` (row k matches the IMU row k).

    Attributes
    ----------
    gyro_bias, accel_bias : (N, 3)
        Total bias at each sample (turn-on + Gauss-Markov + random walk) [rad/s], [m/s^2].
    gyro_turn_on_bias, accel_turn_on_bias : (3,)
        Constant parts of the biases.
    gyro_gm_bias, accel_gm_bias : (N, 3)
        Gauss-Markov parts.
    gyro_scale, accel_scale : (3,)
        Scale-factor errors ``s`` (measured = (1 + s) true on the diagonal).
    gyro_misalignment, accel_misalignment : (3, 3)
        Off-diagonal matrices ``M`` (misalignment + non-orthogonality).
    gyro_noise, accel_noise : (N, 3)
        White noise added to the output, in output units (rate or increment).
    gyro_quant_error, accel_quant_error : (N, 3)
        Quantized minus unquantized output.
    """

    gyro_bias: np.ndarray
    accel_bias: np.ndarray
    gyro_turn_on_bias: np.ndarray
    accel_turn_on_bias: np.ndarray
    gyro_gm_bias: np.ndarray
    accel_gm_bias: np.ndarray
    gyro_scale: np.ndarray
    accel_scale: np.ndarray
    gyro_misalignment: np.ndarray
    accel_misalignment: np.ndarray
    gyro_noise: np.ndarray
    accel_noise: np.ndarray
    gyro_quant_error: np.ndarray | None = None
    accel_quant_error: np.ndarray | None = None

    @property
    def gyro_matrix(self) -> np.ndarray:
        """``I + diag(s_g) + M_g`` mapping true to measured rate."""
        return np.eye(3) + np.diag(self.gyro_scale) + self.gyro_misalignment

    @property
    def accel_matrix(self) -> np.ndarray:
        """``I + diag(s_a) + M_a``."""
        return np.eye(3) + np.diag(self.accel_scale) + self.accel_misalignment


def _intervals(t):
    dt = np.diff(t)
    return np.concatenate([[dt[0]], dt])


def draw_imu_errors(model: ImuErrorModel, t, kind: str = "increment", seed=None) -> ImuErrors:
    """Draw one realization of the errors of ``model`` at the IMU epochs ``t``.

    The random numbers are drawn in a fixed order so that a seed reproduces the
    realization exactly.
    """
    rng = make_rng(seed)
    t = np.asarray(t, dtype=float)
    n = len(t)
    dt = _intervals(t)
    out = {}
    for s, noise_d in (("gyro", model.gyro_arw), ("accel", model.accel_vrw)):
        b0 = getattr(model, f"{s}_bias_sigma") * rng.standard_normal(3)
        gm = gauss_markov(t, getattr(model, f"{s}_bias_instability"), getattr(model, f"{s}_bias_corr_time"), rng)
        rrw = getattr(model, f"{s}_rrw")
        if rrw > 0:
            steps = rrw * np.sqrt(dt)[:, None] * rng.standard_normal((n, 3))
            steps[0] = 0.0
            rw = np.cumsum(steps, axis=0)
        else:
            rw = 0.0
        scale = getattr(model, f"{s}_scale_sigma") * rng.standard_normal(3)
        mis = _misalignment_matrix(getattr(model, f"{s}_misalignment_sigma"),
                                   getattr(model, f"{s}_nonorthogonality_sigma"), rng)
        wn = rng.standard_normal((n, 3))
        noise_std = noise_d / np.sqrt(dt) if kind == "rate" else noise_d * np.sqrt(dt)
        out[s] = dict(bias=b0 + gm + rw, b0=b0, gm=gm, scale=scale, mis=mis, noise=noise_std[:, None] * wn)
    g, a = out["gyro"], out["accel"]
    return ImuErrors(g["bias"], a["bias"], g["b0"], a["b0"], g["gm"], a["gm"], g["scale"], a["scale"],
                     g["mis"], a["mis"], g["noise"], a["noise"])


def quantize(y, step: float, carry: bool) -> np.ndarray:
    """Quantize ``y`` (N, 3) to multiples of ``step``.

    With ``carry`` (integrating outputs: angle / velocity increments) the residual is
    carried to the next sample, so the sum of the outputs is never off by more than
    ``step / 2``; without it each sample is rounded on its own (rate outputs).
    """
    if step <= 0:
        return np.array(y, dtype=float)
    if not carry:
        return step * np.round(y / step)
    c = np.round(np.cumsum(y, axis=0) / step)
    return step * np.diff(c, axis=0, prepend=0.0)


def apply_imu_errors(imu: ImuData, err: ImuErrors, model: ImuErrorModel | None = None) -> ImuData:
    """Apply drawn errors to ``imu`` (and the quantization of ``model`` if given);
    fills ``err.gyro_quant_error`` / ``err.accel_quant_error``."""
    if len(err.gyro_bias) != len(imu.t):
        raise InputError(f"errors drawn for {len(err.gyro_bias)} samples, data has {len(imu.t)}", imu.source)
    inc = imu.kind == "increment"
    dt = _intervals(imu.t)[:, None] if inc else 1.0
    outs = []
    for s, x, T in (("gyro", imu.gyro, err.gyro_matrix), ("accel", imu.accel, err.accel_matrix)):
        y = x @ T.T + getattr(err, f"{s}_bias") * dt + getattr(err, f"{s}_noise")
        yq = y
        if model is not None:
            quant = getattr(model, f"{s}_quant")
            lsb = getattr(model, f"{s}_lsb")
            d = float(np.median(_intervals(imu.t)))
            step = (quant if quant > 0 else lsb * d) if inc else (lsb if lsb > 0 else quant / d)
            yq = quantize(y, step, carry=inc)
        setattr(err, f"{s}_quant_error", yq - y)
        outs.append(yq)
    return ImuData(imu.t, outs[0], outs[1], imu.kind, source=imu.source + "+errors", time_base=imu.time_base)


def corrupt_imu(imu: ImuData, model: ImuErrorModel, seed=None) -> tuple[ImuData, ImuErrors]:
    """Corrupt ideal IMU data with one realization of ``model``.

    Parameters
    ----------
    imu : ImuData
        Ideal rates or increments.
    model : ImuErrorModel
    seed : int, Generator or None
        Random source; the same seed gives the same output.

    Returns
    -------
    data : ImuData
        Measured output.
    errors : ImuErrors
        The true error values.
    """
    err = draw_imu_errors(model, imu.t, imu.kind, seed)
    return apply_imu_errors(imu, err, model), err
