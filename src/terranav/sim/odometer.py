"""Wheel-encoder odometer simulated from an exact trajectory (SEED-SPEC section 8).

Two rear wheels at ``lever_arm_b +- [0, track_width / 2, 0]`` (body frame, relative
to the IMU; ``lever_arm_b`` is the rear-axle centre). The ground speed of a wheel
contact point ``p`` along the body x axis is ``(C_nb v^n + w_eb^b x p)_x``; its
path length is integrated with Simpson's rule on four sub-steps per output interval
(error < 1e-7 m per interval for road dynamics).

The encoder of each wheel counts ``floor(s_meas / meters_per_tick)`` with

    ds_meas = (1 + scale_error) * (1 + slip(t)) * ds_true,

a random initial fractional tick, and slip windows ``(t_begin, t_end, ratio)``
(``ratio > 0``: wheel spin, more ticks than distance; ``ratio < 0``: skid). The
speed output at ``t_k`` is, as in the thesis, the mean of the left and right
``Delta ticks * meters_per_tick / T`` over (t[k-1], t[k]], plus optional white
noise; it is the average speed of the interval (centred half an interval before
its time stamp).

References
----------
.. [1] SEED-SPEC section 8 (v = Delta ticks * METERS_PER_TICK / T, mean of the rear
       wheels).
.. [2] S. Thrun, W. Burgard, D. Fox, *Probabilistic Robotics*, MIT Press, 2005,
       section 5.4 (odometry motion model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.exceptions import InputError
from ..core.types import OdometerData
from .imu import make_rng
from .trajectory import SimTrajectory

#: default encoder resolution: 0.65 m wheel diameter, 96 ticks per revolution
#: (an ABS tone ring of 48 teeth read on both edges)
METERS_PER_TICK = np.pi * 0.65 / 96.0


def meters_per_tick(wheel_diameter: float, ticks_per_rev: int) -> float:
    """Distance per encoder tick [m] from the wheel diameter [m] and the resolution."""
    if wheel_diameter <= 0 or ticks_per_rev <= 0:
        raise InputError("wheel diameter and ticks per revolution must be > 0", field="ticks_per_rev")
    return np.pi * wheel_diameter / ticks_per_rev


@dataclass
class OdometerSimResult:
    """Output of :func:`simulate_odometer`.

    Attributes
    ----------
    data : OdometerData
        Speed [m/s] at the end of each interval (``simulated=True``); row 0 is 0 m/s
        (no interval before it) and its std is large.
    t : (N,) time stamps [s]
    ticks_left, ticks_right : (N,) int64
        Cumulative encoder counts.
    true_speed : (N,)
        True forward speed of the rear-axle centre averaged over each interval [m/s].
    true_distance_left, true_distance_right : (N,)
        True path length of each wheel since the start [m].
    meters_per_tick : float
    """

    data: OdometerData
    t: np.ndarray
    ticks_left: np.ndarray
    ticks_right: np.ndarray
    true_speed: np.ndarray
    true_distance_left: np.ndarray
    true_distance_right: np.ndarray
    meters_per_tick: float


def wheel_distances(traj: SimTrajectory, t, points_b, n_sub: int = 4) -> np.ndarray:
    """Path length along body x of body-fixed points ``points_b`` (P, 3) since
    ``t[0]``, at times ``t``; returns (N, P)."""
    t = np.asarray(t, dtype=float)
    pts = np.atleast_2d(np.asarray(points_b, dtype=float))
    n = len(t) - 1
    h = np.diff(t) / n_sub
    tf = (t[:-1, None] + h[:, None] * np.arange(n_sub + 1)[None, :]).reshape(-1)
    st = traj.evaluate(tf)
    v_b = np.einsum("nji,nj->ni", st.C_bn, st.v_n)
    w = st.omega_eb_b
    # (w x p)_x = w_y p_z - w_z p_y
    sp = v_b[:, 0:1] + w[:, 1:2] * pts[None, :, 2] - w[:, 2:3] * pts[None, :, 1]
    sp = sp.reshape(n, n_sub + 1, -1)
    wt = np.ones(n_sub + 1)
    wt[1:-1:2] = 4.0
    wt[2:-1:2] = 2.0
    inc = np.einsum("j,njp->np", wt, sp) * (h / 3.0)[:, None]
    return np.concatenate([np.zeros((1, pts.shape[0])), np.cumsum(inc, axis=0)])


def simulate_odometer(traj: SimTrajectory, rate_hz: float = 10.0, *, t_start: float | None = None,
                      t_end: float | None = None, meters_per_tick: float = METERS_PER_TICK,
                      track_width: float = 1.5, lever_arm_b=(0.0, 0.0, 0.0), scale_error=0.0,
                      slips=(), speed_noise_std: float = 0.0, seed=None,
                      source: str = "sim-odometer") -> OdometerSimResult:
    """Simulate rear-wheel encoder ticks and the odometer speed.

    Parameters
    ----------
    traj : SimTrajectory
    rate_hz : float
        Output rate (1/T) [Hz]; the thesis uses T = 0.1 s (and 25 ms on the Cybus).
    meters_per_tick : float
        Encoder resolution [m] (see :func:`meters_per_tick`).
    track_width : float
        Distance between the rear wheels [m].
    lever_arm_b : (3,) float
        Rear-axle centre in the body frame relative to the IMU [m].
    scale_error : float or (2,) float
        Relative distance error of the (left, right) wheel (wrong wheel radius), e.g.
        0.01 = 1 % more ticks than distance.
    slips : sequence of (t_begin, t_end, ratio) or (t_begin, t_end, ratio, wheel)
        Slip windows; ``wheel`` is "left", "right" or "both" (default).
    speed_noise_std : float
        White noise added to the speed output [m/s].
    seed : int, Generator or None

    Returns
    -------
    OdometerSimResult
    """
    rng = make_rng(seed)
    if meters_per_tick <= 0 or track_width < 0:
        raise InputError("meters_per_tick must be > 0 and track_width >= 0", source, field="meters_per_tick")
    t = traj.times(rate_hz, t_start, t_end)
    if len(t) < 2:
        raise InputError("time span shorter than one odometer interval", source, field="t_end")
    lev = np.asarray(lever_arm_b, dtype=float).reshape(3)
    pts = np.stack([lev + [0.0, -0.5 * track_width, 0.0], lev + [0.0, 0.5 * track_width, 0.0], lev])
    dist = wheel_distances(traj, t, pts)
    k = np.broadcast_to(np.asarray(scale_error, dtype=float), (2,))
    ds = np.diff(dist[:, :2], axis=0) * (1.0 + k)[None, :]
    mid = 0.5 * (t[1:] + t[:-1])
    for sl in slips:
        t0, t1, ratio = sl[:3]
        wheel = sl[3] if len(sl) > 3 else "both"
        cols = {"left": [0], "right": [1], "both": [0, 1]}.get(wheel)
        if cols is None:
            raise InputError(f"slip wheel must be left, right or both, got {wheel!r}", source, field="slips")
        m = (mid >= t0) & (mid < t1)
        ds[np.ix_(m, cols)] *= 1.0 + ratio
    phase = rng.uniform(0.0, 1.0, 2)
    s_meas = np.concatenate([np.zeros((1, 2)), np.cumsum(ds, axis=0)])
    ticks = np.floor(s_meas / meters_per_tick + phase[None, :]).astype(np.int64)
    ticks -= ticks[0]
    T = np.diff(t)
    v_lr = np.diff(ticks, axis=0) * meters_per_tick / T[:, None]
    speed = np.concatenate([[0.0], v_lr.mean(axis=1)])
    if speed_noise_std > 0:
        speed[1:] += speed_noise_std * rng.standard_normal(len(T))
    # quantization std of the mean of two wheels (each difference of two uniform
    # roundings, std mpt / (sqrt(6) T)) combined with the white noise
    q_std = meters_per_tick / T.mean() / np.sqrt(12.0)
    std = np.full(len(t), np.hypot(q_std, speed_noise_std))
    std[0] = 1e3
    true_speed = np.concatenate([[0.0], np.diff(dist[:, 2]) / T])
    data = OdometerData(t, speed, std=std, source=source, time_base="sim", simulated=True)
    return OdometerSimResult(data, t, ticks[:, 0], ticks[:, 1], true_speed, dist[:, 0], dist[:, 1],
                             float(meters_per_tick))
