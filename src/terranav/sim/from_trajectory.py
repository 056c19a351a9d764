"""A smooth, exactly differentiable trajectory through a sampled one (a reference or a
solution), so that the simulators can produce IMU and GNSS data along a real drive.

:class:`SplineTrajectory` fits

* the ECEF position with a least-squares cubic B-spline, knots every ``knot_spacing_s``
  (:func:`scipy.interpolate.make_lsq_spline`): velocity and acceleration are its
  derivatives;
* the body-to-ECEF attitude with a cubic rotation spline through the attitude at the
  knots (:class:`scipy.spatial.transform.RotationSpline`): the body rate w.r.t. ECEF is
  its derivative, in the body frame.

From these it evaluates the same :class:`~terranav.sim.trajectory.TruthState` as
:class:`~terranav.sim.trajectory.SimTrajectory`, with

    f^n = C_ne (a^e + 2 w_ie^e x v^e) - g(lat, h) e_D,
    w_ib^b = w_eb^b + C_eb w_ie^e,

so :func:`terranav.sim.imu.ideal_imu` and :func:`terranav.sim.gnss.simulate_gnss` work
on it unchanged. The spline *is* the truth of such a simulation: the data are exactly
consistent with it, whatever the noise of the samples it was fitted to. The fit smooths
that noise (a spacing of 0.5 s keeps a car's manoeuvres and removes centimetre jitter,
which differentiated twice at 100 Hz would be metres per second squared), and
:attr:`fit_residual` says how far the samples are from the spline.

Between knots the motion is a cubic, so the IMU integration is exact to rounding there.
At the knots the third derivative jumps; :attr:`boundaries` lists them, and
:func:`~terranav.sim.imu.ideal_imu` integrates across them piecewise.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_lsq_spline
from scipy.spatial.transform import Rotation, RotationSpline

from ..core import earth, rotation
from ..core.exceptions import InputError
from ..core.types import Trajectory
from .trajectory import TruthState, gravity_array, regular_times, truth_to_trajectory

__all__ = ["SplineTrajectory"]


class SplineTrajectory:
    """A C2-smooth trajectory fitted to a sampled :class:`~terranav.core.types.Trajectory`.

    Parameters
    ----------
    ref : Trajectory
        Position and attitude samples (velocity is not used; rows with NaN are left out).
    knot_spacing_s : float
        Spline knot spacing [s] (module docstring).
    gravity_model : str
        Normal-gravity model of :func:`terranav.core.earth.gravity`.
    t_start, t_end : float, optional
        Span to fit (default: the samples' span).
    """

    def __init__(self, ref: Trajectory, knot_spacing_s: float = 0.5, gravity_model: str = "somigliana",
                 t_start: float | None = None, t_end: float | None = None):
        if not (np.isfinite(knot_spacing_s) and knot_spacing_s > 0):
            raise InputError(f"knot_spacing_s must be positive, got {knot_spacing_s!r}", field="knot_spacing_s")
        t = np.asarray(ref.t, dtype=float)
        ok = np.isfinite(t) & np.all(np.isfinite(ref.lla), axis=1) & np.all(np.isfinite(ref.rpy), axis=1)
        a = float(t[ok][0]) if t_start is None else float(t_start)
        b = float(t[ok][-1]) if t_end is None else float(t_end)
        ok &= (t >= a) & (t <= b)
        t = t[ok]
        if len(t) < 8 or b - a < 4.0 * knot_spacing_s:
            raise InputError(f"a spline trajectory needs at least 8 samples with position and attitude over "
                             f"{4 * knot_spacing_s:g} s or more; got {len(t)} over {b - a:.3g} s",
                             ref.source, field="t")
        if np.any(np.diff(t) <= 0):
            raise InputError("sample times must increase", ref.source, field="t")
        self.source = ref.source
        self.gravity_model = gravity_model
        self.t_start, self.t_end = float(t[0]), float(t[-1])
        n_int = max(1, int(np.floor((self.t_end - self.t_start) / knot_spacing_s)))
        inner = np.linspace(self.t_start, self.t_end, n_int + 1)
        # knots with samples between each pair (Schoenberg-Whitney): drop empty spans
        counts = np.histogram(t, bins=inner)[0]
        keep = np.r_[True, counts > 0]
        keep[-1] = True
        inner = inner[keep]
        knots = np.r_[[inner[0]] * 3, inner, [inner[-1]] * 3]
        r_e = earth.lla_to_ecef(ref.lla[ok])
        self._r0 = r_e[0].copy()
        self._pos = make_lsq_spline(t, r_e - self._r0, knots, k=3)
        self._vel = self._pos.derivative(1)
        self._acc = self._pos.derivative(2)
        # attitude: body -> ECEF at the knots (slerp of the samples), then a rotation spline
        lla = ref.lla[ok]
        C_be = np.einsum("nji,njk->nik", earth.C_en(lla[:, 0], lla[:, 1]), rotation.euler_to_dcm(ref.rpy[ok]))
        rot = Rotation.from_matrix(C_be)
        from scipy.spatial.transform import Slerp

        key_rot = Slerp(t, rot)(inner)
        self._att = RotationSpline(inner, key_rot)
        self.boundaries = inner[1:-1].copy()
        fit = self._pos(t) + self._r0 - r_e
        self.fit_residual = {"position_rms_m": float(np.sqrt(np.mean(np.sum(fit ** 2, axis=1)))),
                             "position_max_m": float(np.max(np.linalg.norm(fit, axis=1)))}
        # path length on a fine grid (for TruthState.distance)
        tg = np.linspace(self.t_start, self.t_end, max(2, int((self.t_end - self.t_start) * 20) + 1))
        sp = np.linalg.norm(self._vel(tg), axis=1)
        self._dist_t = tg
        self._dist = np.r_[0.0, np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(tg))]

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    @property
    def total_distance(self) -> float:
        return float(self._dist[-1])

    def times(self, rate_hz: float, t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
        """Regular epochs ``t_start + k / rate_hz`` within ``[t_start, t_end]``."""
        return regular_times(self, rate_hz, t_start, t_end)

    def evaluate(self, t, clamp: bool = False) -> TruthState:
        """The state at times ``t`` (scalar or 1-D array) within the span."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        eps = 1e-9 * max(1.0, abs(self.t_end))
        if clamp:
            t = np.clip(t, self.t_start, self.t_end)
        elif t.size and (t.min() < self.t_start - eps or t.max() > self.t_end + eps):
            raise InputError(f"time {t.min()!r}..{t.max()!r} outside the trajectory [{self.t_start}, {self.t_end}]",
                             "SplineTrajectory", field="t")
        tc = np.clip(t, self.t_start, self.t_end)
        r_e = self._pos(tc) + self._r0
        v_e = self._vel(tc)
        a_e = self._acc(tc)
        lla = earth.ecef_to_lla(r_e)
        lat, h = lla[:, 0], lla[:, 2]
        C_ne = earth.C_en(lat, lla[:, 1])                      # ECEF -> NED
        v_n = np.einsum("nij,nj->ni", C_ne, v_e)
        w_ie_e = np.array([0.0, 0.0, earth.OMEGA_IE])
        w_ie_n = earth.omega_ie_n(lat)
        w_en_n = earth.omega_en_n(lat, h, v_n)
        a_n = np.einsum("nij,nj->ni", C_ne, a_e) - np.cross(w_en_n, v_n)
        g = gravity_array(lat, h, self.gravity_model)
        f_n = np.einsum("nij,nj->ni", C_ne, a_e + 2.0 * np.cross(w_ie_e, v_e))
        f_n[:, 2] -= g
        R = self._att(tc)
        C_be = R.as_matrix()                                    # body -> ECEF
        w_eb_b = self._att(tc, 1)
        C_bn = np.einsum("nij,njk->nik", C_ne, C_be)            # body -> NED
        to_b = lambda x: np.einsum("nji,nj->ni", C_bn, x)        # noqa: E731  C_nb x
        f_b = to_b(f_n)
        w_ib_b = w_eb_b + np.einsum("nji,j->ni", C_be, w_ie_e)
        w_nb_b = w_ib_b - to_b(w_ie_n + w_en_n)
        rpy = rotation.dcm_to_euler(C_bn)
        yaw_u = np.unwrap(rpy[:, 2]) if len(tc) > 1 and np.all(np.diff(tc) >= 0) else rpy[:, 2].copy()
        speed = to_b(v_n)[:, 0]
        dist = np.interp(tc, self._dist_t, self._dist)
        return TruthState(t=t, lla=lla, v_n=v_n, a_n=a_n, rpy=rpy, yaw_unwrapped=yaw_u, C_bn=C_bn,
                          omega_nb_b=w_nb_b, omega_eb_b=w_eb_b, omega_ib_b=w_ib_b, omega_ie_n=w_ie_n,
                          omega_en_n=w_en_n, f_b=f_b, gravity=g, speed=speed, distance=dist)

    def sample(self, rate_hz: float | None = None, t=None, source: str = "spline truth") -> Trajectory:
        """The trajectory as a :class:`terranav.core.types.Trajectory` at ``t`` or at a rate."""
        if t is None:
            if rate_hz is None:
                raise InputError("give rate_hz or t", field="rate_hz")
            t = self.times(rate_hz)
        return truth_to_trajectory(self.evaluate(t), source=source)
