"""Exact land-vehicle trajectories on the WGS-84 ellipsoid.

A trajectory is a sequence of segments (stand still, accelerate / decelerate, cruise,
turn, climb / descend, stop). Within a segment the speed ``V``, the heading ``psi``
and the pitch ``theta`` move from their start values by ``Delta * s(tau)`` with the
smooth step

    s(tau) = tau - sin(2 pi tau) / (2 pi),   tau = (t - t_i) / T_i in [0, 1],

whose derivative ``1 - cos(2 pi tau)`` (raised cosine) vanishes at both ends, so the
acceleration, the yaw rate and the pitch rate are continuous and start / end at zero
(and so is their first derivative). A turn may also bank the vehicle: the roll is
``bank * (1 - cos(2 pi tau)) / 2``.

The vehicle moves along its body x axis (no side slip, no vertical body velocity: the
non-holonomic constraints hold exactly), the pitch follows the road grade and the
heading is the yaw, so

    v^n = V [cos(theta) cos(psi), cos(theta) sin(psi), -sin(theta)],
    C_bn = Rz(psi) Ry(theta) Rx(phi).

Position follows from the exact WGS-84 position rates

    dlat/dt = v_N / (R_M + h),  dlon/dt = v_E / ((R_N + h) cos(lat)),  dh/dt = -v_D,

integrated by 5-point Gauss-Legendre quadrature on a grid that contains every segment
boundary (each cell lies inside one analytic segment), with the latitude feedback in
the radii resolved by fixed-point iteration; between grid points the position is
interpolated with cubic Hermite polynomials using the exact rates (error
< 1e-6 m for a 0.05 s grid). Velocity, attitude, angular rate and specific force are
analytic at any time:

    w_nb^b = [phi' - psi' sin(theta),
              theta' cos(phi) + psi' sin(phi) cos(theta),
              -theta' sin(phi) + psi' cos(phi) cos(theta)],
    w_ib^b = w_nb^b + C_nb (w_ie^n + w_en^n),
    f^b    = C_nb (dv^n/dt + (2 w_ie^n + w_en^n) x v^n - g^n),

with the normal gravity of :func:`terranav.core.earth.gravity_s` (the model of the
mechanization in :mod:`terranav.core.ins`).

References
----------
.. [1] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
       Navigation Systems*, 2nd ed., Artech House, 2013, eqs. 2.111, 5.44-5.56.
.. [2] D. H. Titterton, J. L. Weston, *Strapdown Inertial Navigation Technology*,
       2nd ed., IET, 2004, sections 3.4 and 3.5 (Euler-rate kinematics, navigation
       equation in the local-level frame).
.. [3] G. H. Golub, J. H. Welsch, "Calculation of Gauss quadrature rules",
       Math. Comp. 23, 1969.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..core import earth, rotation
from ..core.exceptions import InputError
from ..core.types import Trajectory

TWO_PI = 2.0 * np.pi
# 5-point Gauss-Legendre nodes and weights on [-1, 1]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)


@njit(cache=True)
def _gravity_array(lat, h, model, out):
    for i in range(lat.shape[0]):
        out[i] = earth.gravity_s(lat[i], h[i], model)
    return out


def gravity_array(lat, h, model: str = "somigliana") -> np.ndarray:
    """Normal gravity [m/s^2] for 1-D arrays ``lat``, ``h`` (compiled loop over
    :func:`terranav.core.earth.gravity_s`, the kernel the mechanization uses)."""
    lat = np.ascontiguousarray(lat, dtype=np.float64).reshape(-1)
    h = np.ascontiguousarray(h, dtype=np.float64).reshape(-1)
    if model not in earth.GRAVITY_MODELS:
        raise InputError(f"unknown gravity model {model!r}; expected one of {sorted(earth.GRAVITY_MODELS)}",
                         field="gravity_model")
    return _gravity_array(lat, h, earth.GRAVITY_MODELS[model], np.empty(lat.shape[0]))


@dataclass(frozen=True)
class Segment:
    """One trajectory segment: over ``duration`` [s] the speed changes by ``d_speed``
    [m/s], the heading by ``d_yaw`` [rad] (positive: to the right) and the pitch by
    ``d_pitch`` [rad] with the smooth step; the roll bumps to ``bank`` [rad] and back."""

    kind: str
    duration: float
    d_speed: float = 0.0
    d_yaw: float = 0.0
    d_pitch: float = 0.0
    bank: float = 0.0


@dataclass
class TruthState:
    """Exact kinematic state at times ``t`` (arrays of length N).

    Attributes
    ----------
    t : (N,) time [s]
    lla : (N, 3) geodetic position of the IMU [rad, rad, m]
    v_n : (N, 3) ground velocity in NED [m/s]
    a_n : (N, 3) time derivative of ``v_n`` [m/s^2]
    rpy : (N, 3) roll, pitch, yaw [rad], yaw wrapped to (-pi, pi]
    yaw_unwrapped : (N,) continuous heading [rad]
    C_bn : (N, 3, 3) body-to-NED rotation
    omega_nb_b, omega_eb_b, omega_ib_b : (N, 3) body rates w.r.t. n, e and i [rad/s]
    omega_ie_n, omega_en_n : (N, 3) Earth rate and transport rate in NED [rad/s]
    f_b : (N, 3) specific force in the body frame [m/s^2]
    gravity : (N,) normal gravity magnitude [m/s^2]
    speed : (N,) forward speed along body x [m/s]
    distance : (N,) path length travelled since the start [m]
    """

    t: np.ndarray
    lla: np.ndarray
    v_n: np.ndarray
    a_n: np.ndarray
    rpy: np.ndarray
    yaw_unwrapped: np.ndarray
    C_bn: np.ndarray
    omega_nb_b: np.ndarray
    omega_eb_b: np.ndarray
    omega_ib_b: np.ndarray
    omega_ie_n: np.ndarray
    omega_en_n: np.ndarray
    f_b: np.ndarray
    gravity: np.ndarray
    speed: np.ndarray
    distance: np.ndarray


def _hermite(tg, y, yd, t, idx):
    """Cubic Hermite interpolation of samples ``y`` with derivatives ``yd`` at ``tg``."""
    t0 = tg[idx]
    d = tg[idx + 1] - t0
    u = (t - t0) / d
    u2 = u * u
    u3 = u2 * u
    return ((2.0 * u3 - 3.0 * u2 + 1.0) * y[idx] + (u3 - 2.0 * u2 + u) * d * yd[idx]
            + (-2.0 * u3 + 3.0 * u2) * y[idx + 1] + (u3 - u2) * d * yd[idx + 1])


class SimTrajectory:
    """An exact trajectory built by :class:`TrajectoryBuilder` (see the module docstring).

    Parameters
    ----------
    lla0 : (3,) array_like
        Start position [rad, rad, m].
    segments : sequence of Segment
    speed0, yaw0, pitch0 : float
        Start speed [m/s], heading and pitch [rad].
    t0 : float
        Start time [s].
    gravity_model : str
        ``"somigliana"`` or ``"grs80_series"`` (match :class:`terranav.core.ins.InsOptions`).
    grid_step : float
        Largest step of the position quadrature grid [s].
    """

    def __init__(self, lla0, segments, speed0=0.0, yaw0=0.0, pitch0=0.0, t0=0.0,
                 gravity_model="somigliana", grid_step=0.05):
        lla0 = np.asarray(lla0, dtype=float).reshape(3)
        if not np.all(np.isfinite(lla0)) or abs(lla0[0]) > np.pi / 2 - 1e-3:
            raise InputError(f"start position {lla0} invalid (radians expected, |lat| < 89.9 deg)",
                             field="lla0")
        if not segments:
            raise InputError("a trajectory needs at least one segment", field="segments")
        if gravity_model not in earth.GRAVITY_MODELS:
            raise InputError(f"unknown gravity model {gravity_model!r}", field="gravity_model")
        self.lla0 = lla0
        self.segments = tuple(segments)
        self.gravity_model = gravity_model
        self.t_start = float(t0)
        dur = np.array([s.duration for s in self.segments], dtype=float)
        self._T = dur
        self._tb = self.t_start + np.concatenate([[0.0], np.cumsum(dur)])
        self.t_end = float(self._tb[-1])
        dv = np.array([s.d_speed for s in self.segments])
        dy = np.array([s.d_yaw for s in self.segments])
        dp = np.array([s.d_pitch for s in self.segments])
        self._dV, self._dpsi, self._dth = dv, dy, dp
        self._bank = np.array([s.bank for s in self.segments])
        self._V0 = speed0 + np.concatenate([[0.0], np.cumsum(dv)[:-1]])
        self._psi0 = yaw0 + np.concatenate([[0.0], np.cumsum(dy)[:-1]])
        self._th0 = pitch0 + np.concatenate([[0.0], np.cumsum(dp)[:-1]])
        self._build_grid(grid_step)

    # --- analytic profile ----------------------------------------------------------
    def _profile(self, t):
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self._tb, t, side="right") - 1, 0, len(self._T) - 1)
        T = self._T[i]
        tau = np.clip((t - self._tb[i]) / T, 0.0, 1.0)
        c = np.cos(TWO_PI * tau)
        s = tau - np.sin(TWO_PI * tau) / TWO_PI
        ds = (1.0 - c) / T
        V = self._V0[i] + self._dV[i] * s
        Vd = self._dV[i] * ds
        psi = self._psi0[i] + self._dpsi[i] * s
        psid = self._dpsi[i] * ds
        th = self._th0[i] + self._dth[i] * s
        thd = self._dth[i] * ds
        phi = self._bank[i] * 0.5 * (1.0 - c)
        phid = self._bank[i] * np.pi * np.sin(TWO_PI * tau) / T
        return V, Vd, psi, psid, th, thd, phi, phid

    @staticmethod
    def _vel(V, psi, th):
        ct = np.cos(th)
        return np.stack([V * ct * np.cos(psi), V * ct * np.sin(psi), -V * np.sin(th)], axis=-1)

    # --- position quadrature ----------------------------------------------------------
    def _build_grid(self, step):
        n = np.maximum(1, np.ceil(self._T / step - 1e-9)).astype(np.int64)
        seg = np.repeat(np.arange(len(self._T)), n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        tg = np.concatenate([self._tb[seg] + self._T[seg] * k / n[seg], [self.t_end]])
        a, b = tg[:-1], tg[1:]
        half = 0.5 * (b - a)
        tn = (0.5 * (a + b))[:, None] + half[:, None] * _GL_X[None, :]      # (M, 5)
        wn = half[:, None] * _GL_W[None, :]
        idx_n = np.repeat(np.arange(len(a)), 5).reshape(-1, 5)

        def cum(rate_n):
            return np.concatenate([[0.0], np.cumsum(np.sum(wn * rate_n, axis=1))])

        Vg, _, psig, _, thg, _, _, _ = self._profile(tg)
        Vn, _, psin, _, thn, _, _, _ = self._profile(tn)
        vg = self._vel(Vg, psig, thg)
        vn = self._vel(Vn, psin, thn)
        lat0, lon0, h0 = self.lla0
        # height and distance: no feedback
        hdg = -vg[:, 2]
        hg = h0 + cum(-vn[..., 2])
        hn = _hermite(tg, hg, hdg, tn, idx_n)
        sg = cum(Vn)
        # latitude: fixed point on the radius feedback
        latn = np.full(tn.shape, lat0)
        for _ in range(8):
            r_m, _ = earth.radii(latn)
            latg = lat0 + cum(vn[..., 0] / (r_m + hn))
            r_mg, _ = earth.radii(latg)
            latdg = vg[:, 0] / (r_mg + hg)
            new = _hermite(tg, latg, latdg, tn, idx_n)
            change = np.max(np.abs(new - latn))
            latn = new
            if change < 1e-16:
                break
        _, r_n = earth.radii(latn)
        long_ = lon0 + cum(vn[..., 1] / ((r_n + hn) * np.cos(latn)))
        _, r_ng = earth.radii(latg)
        londg = vg[:, 1] / ((r_ng + hg) * np.cos(latg))
        self._tg = tg
        self._pos = np.stack([latg, long_, hg, sg], axis=1)
        self._posd = np.stack([latdg, londg, hdg, Vg], axis=1)

    # --- public API ---------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Length of the trajectory [s]."""
        return self.t_end - self.t_start

    @property
    def boundaries(self) -> np.ndarray:
        """Segment boundary times, including start and end [s]."""
        return self._tb.copy()

    @property
    def total_distance(self) -> float:
        """Path length [m]."""
        return float(self._pos[-1, 3])

    def evaluate(self, t, clamp: bool = False) -> TruthState:
        """Exact state at times ``t`` (scalar or 1-D array) within the trajectory.

        Parameters
        ----------
        t : float or (N,) array_like
        clamp : bool
            If True, times outside ``[t_start, t_end]`` are clamped to the ends
            (rates there are those of the end points); otherwise they raise.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        eps = 1e-9 * max(1.0, abs(self.t_end))
        if clamp:
            t = np.clip(t, self.t_start, self.t_end)
        elif t.size and (t.min() < self.t_start - eps or t.max() > self.t_end + eps):
            raise InputError(f"time {t.min()!r}..{t.max()!r} outside the trajectory "
                             f"[{self.t_start}, {self.t_end}]", "SimTrajectory", field="t")
        tc = np.clip(t, self.t_start, self.t_end)
        V, Vd, psi, psid, th, thd, phi, phid = self._profile(tc)
        idx = np.clip(np.searchsorted(self._tg, tc, side="right") - 1, 0, len(self._tg) - 2)
        pos = np.stack([_hermite(self._tg, self._pos[:, j], self._posd[:, j], tc, idx) for j in range(4)],
                       axis=1)
        lat, h = pos[:, 0], pos[:, 2]
        ct, st = np.cos(th), np.sin(th)
        cp, sp = np.cos(psi), np.sin(psi)
        cr, sr = np.cos(phi), np.sin(phi)
        v_n = np.stack([V * ct * cp, V * ct * sp, -V * st], axis=1)
        a_n = np.stack([Vd * ct * cp + V * (-st * thd * cp - ct * sp * psid),
                        Vd * ct * sp + V * (-st * thd * sp + ct * cp * psid),
                        -Vd * st - V * ct * thd], axis=1)
        rpy = np.stack([phi, th, psi], axis=1)
        C_bn = rotation.euler_to_dcm(rpy)
        w_nb_b = np.stack([phid - psid * st,
                           thd * cr + psid * sr * ct,
                           -thd * sr + psid * cr * ct], axis=1)
        w_ie_n = earth.omega_ie_n(lat)
        w_en_n = earth.omega_en_n(lat, h, v_n)
        C_nb_x = lambda x: np.einsum("nji,nj->ni", C_bn, x)  # noqa: E731  C_bn^T x
        w_eb_b = w_nb_b + C_nb_x(w_en_n)
        w_ib_b = w_eb_b + C_nb_x(w_ie_n)
        g = gravity_array(lat, h, self.gravity_model)
        f_n = a_n + np.cross(2.0 * w_ie_n + w_en_n, v_n)
        f_n[:, 2] -= g
        f_b = C_nb_x(f_n)
        rpy_w = rpy.copy()
        rpy_w[:, 2] = rotation.wrap_angle(psi)
        return TruthState(t=t, lla=pos[:, :3].copy(), v_n=v_n, a_n=a_n, rpy=rpy_w, yaw_unwrapped=psi,
                          C_bn=C_bn, omega_nb_b=w_nb_b, omega_eb_b=w_eb_b, omega_ib_b=w_ib_b,
                          omega_ie_n=w_ie_n, omega_en_n=w_en_n, f_b=f_b, gravity=g, speed=V,
                          distance=pos[:, 3].copy())

    def times(self, rate_hz: float, t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
        """Regular epochs ``t_start + k / rate_hz`` within ``[t_start, t_end]``."""
        return regular_times(self, rate_hz, t_start, t_end)

    def sample(self, rate_hz: float | None = None, t=None, source: str = "truth") -> Trajectory:
        """The truth as a :class:`terranav.core.types.Trajectory` at ``t`` or at a regular rate.

        ``extra`` holds ``omega_ib_b``, ``f_b``, ``speed`` and ``distance``.
        """
        if t is None:
            if rate_hz is None:
                raise InputError("give rate_hz or t", field="rate_hz")
            t = self.times(rate_hz)
        return truth_to_trajectory(self.evaluate(t), source=source)


def regular_times(traj, rate_hz: float, t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
    """Regular epochs ``t_start + k / rate_hz`` within ``[t_start, t_end]`` (default: the
    span ``[traj.t_start, traj.t_end]`` of a trajectory)."""
    if not rate_hz > 0:
        raise InputError(f"rate must be > 0, got {rate_hz!r}", field="rate_hz")
    a = traj.t_start if t_start is None else float(t_start)
    b = traj.t_end if t_end is None else float(t_end)
    n = int(np.floor((b - a) * rate_hz + 1e-9))
    return a + np.arange(n + 1) / rate_hz


def truth_to_trajectory(st: TruthState, source: str = "truth") -> Trajectory:
    """Convert a :class:`TruthState` to a :class:`terranav.core.types.Trajectory`."""
    return Trajectory(st.t, st.lla, st.v_n, st.rpy, source=source, time_base="sim",
                      extra={"omega_ib_b": st.omega_ib_b, "f_b": st.f_b, "speed": st.speed,
                             "distance": st.distance})


class TrajectoryBuilder:
    """Build a land-vehicle trajectory segment by segment (methods chain).

    Parameters
    ----------
    lla0 : (3,) array_like
        Start position [rad, rad, m].
    yaw0 : float
        Start heading [rad] (0 = north, pi/2 = east).
    speed0 : float
        Start speed [m/s] (0: standing).
    pitch0 : float
        Start pitch [rad] (road grade ``tan(pitch0)``).
    t0 : float
        Start time [s].
    gravity_model : str
        Gravity model of the truth (match the mechanization's).

    Examples
    --------
    >>> import numpy as np
    >>> traj = (TrajectoryBuilder(np.radians([45.0, 7.0, 0.0]) * [1, 1, 0] + [0, 0, 250.0])
    ...         .stand(10).accelerate(15.0, 10).turn(np.pi / 2, radius=40)
    ...         .climb(0.05, 5).cruise(30).climb(0.0, 5).stop(10).build())
    """

    def __init__(self, lla0, yaw0: float = 0.0, speed0: float = 0.0, pitch0: float = 0.0, t0: float = 0.0,
                 gravity_model: str = "somigliana"):
        self.lla0 = np.asarray(lla0, dtype=float)
        self.t0 = float(t0)
        self.yaw0, self.speed0, self.pitch0 = float(yaw0), float(speed0), float(pitch0)
        self.gravity_model = gravity_model
        self.segments: list[Segment] = []
        self.speed, self.yaw, self.pitch = self.speed0, self.yaw0, self.pitch0

    # generic
    def segment(self, duration: float, d_speed: float = 0.0, d_yaw: float = 0.0, to_pitch: float | None = None,
                bank: float = 0.0, kind: str = "segment") -> "TrajectoryBuilder":
        """Append a general segment (speed, heading and pitch may change together)."""
        if not (np.isfinite(duration) and duration > 0):
            raise InputError(f"segment duration must be > 0, got {duration!r}", "TrajectoryBuilder",
                             line=len(self.segments) + 1, field="duration")
        d_pitch = 0.0 if to_pitch is None else float(to_pitch) - self.pitch
        new_speed = self.speed + d_speed
        if new_speed < -1e-12 or self.speed < -1e-12:
            raise InputError(f"speed would become negative ({new_speed:.3f} m/s)", "TrajectoryBuilder",
                             line=len(self.segments) + 1, field="speed")
        if abs(self.pitch + d_pitch) >= np.radians(45.0):
            raise InputError("pitch beyond 45 deg is not a road", "TrajectoryBuilder",
                             line=len(self.segments) + 1, field="pitch")
        if abs(bank) >= np.radians(45.0):
            raise InputError("bank beyond 45 deg is not a land vehicle", "TrajectoryBuilder",
                             line=len(self.segments) + 1, field="bank")
        self.segments.append(Segment(kind, float(duration), float(d_speed), float(d_yaw), d_pitch, float(bank)))
        self.speed = max(new_speed, 0.0)
        self.yaw += d_yaw
        self.pitch += d_pitch
        return self

    def stand(self, duration: float) -> "TrajectoryBuilder":
        """Stand still for ``duration`` [s] (speed must be zero)."""
        if self.speed != 0.0:
            raise InputError(f"cannot stand still at {self.speed} m/s; stop() first", "TrajectoryBuilder",
                             line=len(self.segments) + 1, field="speed")
        return self.segment(duration, kind="stand")

    def accelerate(self, to_speed: float, duration: float | None = None, accel: float | None = None
                   ) -> "TrajectoryBuilder":
        """Change speed to ``to_speed`` [m/s] over ``duration`` [s], or with a peak
        acceleration ``accel`` [m/s^2] (the raised-cosine peak is twice the mean)."""
        dv = float(to_speed) - self.speed
        if duration is None:
            if not accel or accel <= 0:
                raise InputError("give duration or a positive accel", "TrajectoryBuilder", field="accel")
            duration = 2.0 * abs(dv) / accel
        return self.segment(duration, d_speed=dv, kind="accelerate" if dv >= 0 else "decelerate")

    decelerate = accelerate

    def cruise(self, duration: float | None = None, distance: float | None = None) -> "TrajectoryBuilder":
        """Keep speed, heading and grade for ``duration`` [s] or ``distance`` [m]."""
        if duration is None:
            if distance is None or self.speed <= 0:
                raise InputError("give duration, or distance while moving", "TrajectoryBuilder",
                                 field="distance")
            duration = float(distance) / self.speed
        return self.segment(duration, kind="cruise")

    def turn(self, angle: float, radius: float | None = None, rate: float | None = None,
             duration: float | None = None, bank: float = 0.0) -> "TrajectoryBuilder":
        """Turn by ``angle`` [rad] (positive: right, clockwise seen from above) at
        constant speed.

        Give exactly one of ``radius`` [m] (the tightest radius, at the peak yaw rate
        ``V / radius``), ``rate`` (peak yaw rate [rad/s]) or ``duration`` [s]; with the
        raised-cosine yaw rate the duration is ``2 |angle| / peak rate``. ``bank`` is
        the peak roll [rad] reached mid-turn.
        """
        if sum(x is not None for x in (radius, rate, duration)) != 1:
            raise InputError("give exactly one of radius, rate, duration", "TrajectoryBuilder", field="turn")
        if radius is not None:
            if self.speed <= 0 or radius <= 0:
                raise InputError("a turn with a radius needs speed > 0 and radius > 0", "TrajectoryBuilder",
                                 field="radius")
            rate = self.speed / radius
        if duration is None:
            if rate <= 0:
                raise InputError("turn rate must be > 0", "TrajectoryBuilder", field="rate")
            duration = 2.0 * abs(angle) / rate
        return self.segment(duration, d_yaw=float(angle), bank=bank, kind="turn")

    def climb(self, grade: float, duration: float | None = None, distance: float | None = None
              ) -> "TrajectoryBuilder":
        """Change the road grade to ``grade`` (rise over run, e.g. 0.05; negative
        descends) over ``duration`` [s] or ``distance`` [m]; pitch = atan(grade)."""
        if duration is None:
            if distance is None or self.speed <= 0:
                raise InputError("give duration, or distance while moving", "TrajectoryBuilder",
                                 field="distance")
            duration = float(distance) / self.speed
        return self.segment(duration, to_pitch=float(np.arctan(grade)), kind="climb")

    def descend(self, grade: float, duration: float | None = None, distance: float | None = None
                ) -> "TrajectoryBuilder":
        """Like :meth:`climb` with the grade ``-|grade|``."""
        return self.climb(-abs(grade), duration, distance)

    def stop(self, duration: float | None = None, decel: float | None = None, hold: float = 0.0
             ) -> "TrajectoryBuilder":
        """Decelerate to standstill (over ``duration`` or with peak ``decel``), then
        stand still for ``hold`` seconds."""
        if self.speed > 0:
            self.accelerate(0.0, duration, decel)
        if hold > 0:
            self.stand(hold)
        return self

    def build(self, grid_step: float = 0.05) -> SimTrajectory:
        """The :class:`SimTrajectory` of the segments so far."""
        return SimTrajectory(self.lla0, self.segments, self.speed0, self.yaw0, self.pitch0, self.t0,
                             self.gravity_model, grid_step)


def demo_drive(duration: float = 3600.0, lla0=(np.radians(43.25), np.radians(76.95), 800.0),
               yaw0: float = 0.0, gravity_model: str = "somigliana") -> SimTrajectory:
    """A repeatable land-vehicle drive of about ``duration`` seconds: a stand-still
    start (for alignment), then blocks of acceleration, cruising, right and left turns
    (some banked), hills up and down, and short stops, ending at standstill.

    The default start is near Almaty (43.25 N, 76.95 E, 800 m). Speeds 8-22 m/s,
    turn radii 25-120 m, grades up to 6 %.
    """
    b = TrajectoryBuilder(lla0, yaw0=yaw0, gravity_model=gravity_model)
    b.stand(30.0)
    # one block (about 560 s), varied by the block number
    k = 0
    while b.t0 + sum(s.duration for s in b.segments) < duration - 700.0:
        v = (12.0, 18.0, 22.0, 9.0)[k % 4]
        sgn = 1.0 if k % 2 == 0 else -1.0
        b.accelerate(v, accel=1.5)
        b.cruise(40.0)
        b.turn(sgn * np.pi / 2, radius=(40.0, 80.0, 120.0, 25.0)[k % 4], bank=sgn * np.radians(2.0))
        b.climb(0.06 if k % 2 == 0 else 0.04, distance=60.0)
        b.cruise(50.0)
        b.climb(-0.03, distance=80.0)
        b.cruise(40.0)
        b.climb(0.0, distance=60.0)
        b.turn(-sgn * np.pi / 3, rate=0.15)
        b.cruise(30.0)
        b.accelerate(v * 0.5, accel=1.0)
        b.turn(-sgn * np.pi, radius=30.0)
        b.accelerate(v, accel=1.2)
        b.cruise(60.0)
        b.turn(sgn * np.radians(20.0), duration=8.0)
        b.cruise(20.0)
        b.stop(decel=2.0, hold=15.0)
        k += 1
    elapsed = sum(s.duration for s in b.segments)
    b.accelerate(15.0, accel=1.5)
    b.cruise(max(10.0, duration - elapsed - 60.0))
    b.turn(np.pi / 2, radius=60.0)
    b.stop(decel=2.0)
    elapsed = sum(s.duration for s in b.segments)
    if elapsed < duration:
        b.stand(duration - elapsed)
    return b.build()
