"""GNSS position (and velocity) fixes simulated from an exact trajectory.

Error model of the antenna position, per NED axis::

    r_meas(t_k) = r_ant(t_k - latency) + white_k + bias(t_k) + jump(t_k)

* ``white``: independent Gaussian noise, std ``sigma_ned``;
* ``bias``: first-order Gauss-Markov process (std ``bias_sigma_ned``, correlation
  time ``bias_corr_time``), the slowly varying error of a code receiver
  (atmosphere, orbit, slowly changing multipath);
* ``jump``: multipath / NLOS steps -- constant offsets over time windows, given
  explicitly or drawn at random (Poisson onsets); the reported ``std_ned`` does not
  know about them (they are faults for the filter's gating to catch);
* outages: no fixes inside the given windows (tunnels, trees);
* latency: the fix stamped ``t_k`` describes the antenna at ``t_k - latency``;
* lever arm: ``r_ant = r_IMU + C_bn l^b`` and ``v_ant = v_IMU + C_bn (w_eb^b x l^b)``
  (SEED-SPEC eqs. 2.18-2.19; the exact form uses w_eb = w_en + w_nb).

The NED errors are applied to the geodetic position with the local radii of
curvature (exact to ~(error)^2 / R, i.e. micrometres).

References
----------
.. [1] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
       Navigation Systems*, 2nd ed., Artech House, 2013, sections 9.4 and 14.2.
.. [2] E. D. Kaplan, C. J. Hegarty, *Understanding GPS/GNSS*, 3rd ed., 2017, ch. 10
       (error budget, multipath).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import earth
from ..core.exceptions import InputError
from ..core.types import GnssData
from ..core.units import HOUR
from .imu import gauss_markov, make_rng
from .trajectory import SimTrajectory


@dataclass
class GnssSimResult:
    """Output of :func:`simulate_gnss`.

    Attributes
    ----------
    data : GnssData
        The fixes (``simulated=True``), with ``std_ned`` and optionally ``vel_n``/``vel_std``.
    true_lla : (N, 3)
        True antenna position at the epoch the fix describes (``t - latency``).
    true_vel_n : (N, 3)
        True antenna velocity then.
    error_ned : (N, 3)
        Total position error, NED metres (= white + bias + jump).
    white_ned, bias_ned, jump_ned : (N, 3)
        Its components.
    vel_error : (N, 3) or None
        Velocity error (m/s).
    in_jump : (N,) bool
        Epochs affected by a multipath jump.
    jumps : list of (t_begin, t_end, (dN, dE, dD))
        All jump windows used (given and random).
    """

    data: GnssData
    true_lla: np.ndarray
    true_vel_n: np.ndarray
    error_ned: np.ndarray
    white_ned: np.ndarray
    bias_ned: np.ndarray
    jump_ned: np.ndarray
    vel_error: np.ndarray | None
    in_jump: np.ndarray
    jumps: list


def antenna_state(traj: SimTrajectory, t, lever_arm_b=(0.0, 0.0, 0.0)):
    """Exact antenna position (lla) and NED velocity for a lever arm ``l^b`` [m]."""
    st = traj.evaluate(t)
    l_b = np.asarray(lever_arm_b, dtype=float).reshape(3)
    d_n = st.C_bn @ l_b
    lla = st.lla.copy()
    if np.any(l_b != 0.0):
        # exactly, through ECEF: r_e(ant) = r_e(IMU) + C_ne C_bn l^b
        r_e = earth.lla_to_ecef(st.lla) + np.einsum("nji,nj->ni", earth.C_en(st.lla[:, 0], st.lla[:, 1]), d_n)
        lla = earth.ecef_to_lla(r_e)
    v_ant = st.v_n + np.einsum("nij,nj->ni", st.C_bn, np.cross(st.omega_eb_b, l_b))
    return lla, v_ant, st


def _offset_lla(lla, d_ned):
    r_m, r_n = earth.radii(lla[:, 0])
    out = lla.copy()
    out[:, 0] += d_ned[:, 0] / (r_m + lla[:, 2])
    out[:, 1] += d_ned[:, 1] / ((r_n + lla[:, 2]) * np.cos(lla[:, 0]))
    out[:, 2] -= d_ned[:, 2]
    return out


def simulate_gnss(traj: SimTrajectory, rate_hz: float = 1.0, *, t_start: float | None = None,
                  t_end: float | None = None, sigma_ned=(1.5, 1.5, 3.0), bias_sigma_ned=(0.0, 0.0, 0.0),
                  bias_corr_time: float = 300.0, outages=(), multipath=(), multipath_rate_per_h: float = 0.0,
                  multipath_sigma: float = 10.0, multipath_mean_duration: float = 10.0,
                  latency: float = 0.0, lever_arm_b=(0.0, 0.0, 0.0), velocity: bool = False,
                  vel_sigma=(0.05, 0.05, 0.1), report_std=None, seed=None,
                  source: str = "sim-gnss") -> GnssSimResult:
    """Simulate GNSS fixes of an antenna on ``traj``.

    Parameters
    ----------
    traj : SimTrajectory
    rate_hz : float
        Fix rate [Hz] (epochs ``t_start + latency + k / rate_hz``).
    t_start, t_end : float, optional
        Time span (default: the trajectory's).
    sigma_ned : (3,) float
        White-noise std per NED axis [m].
    bias_sigma_ned : (3,) float
        Gauss-Markov bias std per axis [m]; ``bias_corr_time`` its correlation time [s].
    outages : sequence of (t_begin, t_end)
        No fixes with ``t_begin <= t < t_end``.
    multipath : sequence of (t_begin, t_end, (dN, dE, dD))
        Deterministic position jumps [m] over ``[t_begin, t_end)``.
    multipath_rate_per_h : float
        Mean number of random jumps per hour (Poisson onsets); each lasts an
        exponential time of mean ``multipath_mean_duration`` [s] and offsets N and E
        by N(0, ``multipath_sigma``^2) and D by twice that.
    latency : float
        Age of each fix at its time stamp [s].
    lever_arm_b : (3,) float
        Antenna position in the body frame relative to the IMU [m].
    velocity : bool
        Also output antenna velocity with white noise ``vel_sigma`` [m/s].
    report_std : (3,) float, optional
        The ``std_ned`` written into the data (default: the true
        ``sqrt(sigma^2 + bias_sigma^2)`` per axis).
    seed : int, Generator or None

    Returns
    -------
    GnssSimResult
    """
    rng = make_rng(seed)
    sigma = np.broadcast_to(np.asarray(sigma_ned, dtype=float), (3,)).copy()
    bsig = np.broadcast_to(np.asarray(bias_sigma_ned, dtype=float), (3,)).copy()
    if np.any(sigma < 0) or np.any(bsig < 0) or latency < 0:
        raise InputError("sigmas and latency must be >= 0", source, field="sigma_ned")
    a = traj.t_start if t_start is None else float(t_start)
    b = traj.t_end if t_end is None else float(t_end)
    t_all = traj.times(rate_hz, a + latency, b)
    n = len(t_all)
    white = sigma * rng.standard_normal((n, 3))
    bias = np.zeros((n, 3))
    for j in range(3):
        if bsig[j] > 0:
            bias[:, j] = gauss_markov(t_all, bsig[j], bias_corr_time, rng)[:, 0]
    jumps = [(float(t0), float(t1), np.asarray(d, dtype=float).reshape(3)) for t0, t1, d in multipath]
    if multipath_rate_per_h > 0:
        span = t_all[-1] - t_all[0]
        n_ev = rng.poisson(multipath_rate_per_h * span / HOUR)
        onsets = np.sort(rng.uniform(t_all[0], t_all[-1], n_ev))
        durs = rng.exponential(multipath_mean_duration, n_ev)
        offs = rng.standard_normal((n_ev, 3)) * multipath_sigma * np.array([1.0, 1.0, 2.0])
        jumps += [(float(o), float(o + d), off) for o, d, off in zip(onsets, durs, offs)]
    jump = np.zeros((n, 3))
    in_jump = np.zeros(n, dtype=bool)
    for t0, t1, d in jumps:
        m = (t_all >= t0) & (t_all < t1)
        jump[m] += d
        in_jump |= m
    vel_noise = (np.asarray(vel_sigma, dtype=float) * rng.standard_normal((n, 3))) if velocity else None
    keep = np.ones(n, dtype=bool)
    for t0, t1 in outages:
        keep &= ~((t_all >= t0) & (t_all < t1))
    if keep.sum() < 1:
        raise InputError("no GNSS epoch left outside the outages", source, field="outages")
    t = t_all[keep]
    white, bias, jump, in_jump = white[keep], bias[keep], jump[keep], in_jump[keep]
    lla_true, v_true, _ = antenna_state(traj, t - latency, lever_arm_b)
    err = white + bias + jump
    lla = _offset_lla(lla_true, err)
    std = np.sqrt(sigma**2 + bsig**2) if report_std is None else np.asarray(report_std, dtype=float)
    if np.any(std <= 0):
        std = np.where(std > 0, std, 1e-3)
    std_ned = np.tile(std, (len(t), 1))
    vel = vel_std = vel_err = None
    if velocity:
        vel_err = vel_noise[keep]
        vel = v_true + vel_err
        vs = np.asarray(vel_sigma, dtype=float)
        vel_std = np.tile(np.where(vs > 0, vs, 1e-4), (len(t), 1))
    data = GnssData(t, lla, std_ned=std_ned, vel_n=vel, vel_std=vel_std, source=source, time_base="sim",
                    simulated=True)
    return GnssSimResult(data, lla_true, v_true, err, white, bias, jump, vel_err, in_jump, jumps)
