"""Configuration of the integration filter: IMU noise model and every filter option,
in SI units (angles in radians, times in seconds).

One :class:`FilterConfig` describes a run of :class:`terranav.engine.navigator.Navigator`;
the TOML run configuration (:mod:`terranav.config`) is converted into it at load time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import StateLayout
from .exceptions import ConfigError, InputError
from .ins import InsOptions
from .units import D2R, DEG_PER_H, DEG_PER_SQRT_H, HOUR, MPS_PER_SQRT_H, to_si
from .units import MGAL as _MGAL

__all__ = ["D2R", "ImuNoise", "FilterConfig"]


def _vec3(v, name):
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,):
        raise InputError(f"{name} must be a scalar or 3 values, got shape {a.shape}", field=name)
    return a


@dataclass
class ImuNoise:
    """Continuous-time IMU noise for the filter, SI units.

    Attributes
    ----------
    gyro_arw : angle random walk [rad/s/sqrt(Hz)] = [rad/sqrt(s)]
    accel_vrw : velocity random walk [m/s^2/sqrt(Hz)] = [m/s/sqrt(s)]
    gyro_bias_sigma, accel_bias_sigma : steady-state 1-sigma of the Gauss-Markov biases
        [rad/s], [m/s^2]
    gyro_bias_tau, accel_bias_tau : correlation times [s] (``inf``: random walk whose
        ``*_sigma`` is then the random-walk density per sqrt(s))
    gyro_scale_sigma, accel_scale_sigma, *_scale_tau : the same for scale factors
        (dimensionless)
    """

    gyro_arw: float | np.ndarray = 0.2 * DEG_PER_SQRT_H
    accel_vrw: float | np.ndarray = 0.2 * MPS_PER_SQRT_H
    gyro_bias_sigma: float | np.ndarray = 10.0 * DEG_PER_H
    accel_bias_sigma: float | np.ndarray = 200.0 * _MGAL
    gyro_bias_tau: float = HOUR
    accel_bias_tau: float = HOUR
    gyro_scale_sigma: float | np.ndarray = 300e-6
    accel_scale_sigma: float | np.ndarray = 300e-6
    gyro_scale_tau: float = HOUR
    accel_scale_tau: float = HOUR

    def __post_init__(self):
        self.validate()

    def validate(self, prefix: str = "noise") -> "ImuNoise":
        """Check every field: the densities and sigmas finite, >= 0, a number or 3 numbers;
        the correlation times in (0, 1e12] s or inf. ConfigError ``"<prefix>.<field>: ..."``
        otherwise. Run at construction (also by :func:`dataclasses.replace`)."""
        for name in _NOISE_SIGMAS:
            v = getattr(self, name)
            _check(f"{prefix}.{name}", v, 0.0, 1e6, False, 3 if np.ndim(v) else None)
        for name in _NOISE_TAUS:
            tau = getattr(self, name)
            if not (isinstance(tau, (int, float, np.number)) and not isinstance(tau, bool)
                    and (tau == np.inf or _check(f"{prefix}.{name}", tau, 0.0, 1e12, True, None))):
                raise ConfigError(f"{prefix}.{name}: expected a number in (0, 1e+12] s or inf, got {tau!r}")
        return self

    @classmethod
    def from_datasheet(cls, arw_deg_sqrth, vrw_mps_sqrth, gyro_bias_dph, accel_bias_mgal=None,
                       accel_bias_mg=None, gyro_scale_ppm=1000.0, accel_scale_ppm=1000.0,
                       corr_time_h=None, *, corr_time_s=None):
        """From datasheet units: ARW [deg/sqrt(h)], VRW [m/s/sqrt(h)], bias [deg/h],
        [mGal] or [mg], scale [ppm], bias and scale-factor correlation time
        ``corr_time_s`` [s] (default 3600 s).

        The keywords are the ``[imu]`` keys of the run configuration, converted with
        :data:`terranav.core.units.SETTINGS`; the same names and units as
        :meth:`terranav.core.imu.ImuErrorModel.from_datasheet`. ``corr_time_h`` [h] is the
        deprecated spelling of ``corr_time_s`` (DeprecationWarning)."""
        if accel_bias_mgal is None and accel_bias_mg is None:
            raise InputError("give accel_bias_mgal or accel_bias_mg", field="accel_bias")
        if accel_bias_mgal is not None and accel_bias_mg is not None:
            raise InputError("give accel_bias_mgal or accel_bias_mg, not both", field="accel_bias")
        if corr_time_h is not None:
            if corr_time_s is not None:
                raise InputError("give corr_time_s or (deprecated) corr_time_h, not both", field="corr_time_s")
            import warnings

            warnings.warn("ImuNoise.from_datasheet(corr_time_h=...) is deprecated: use corr_time_s [s]",
                          DeprecationWarning, stacklevel=2)
            tau = float(to_si("imu.corr_time_h", corr_time_h))
        else:
            tau = float(to_si("imu.corr_time_s", HOUR if corr_time_s is None else corr_time_s))

        def si(key, v):
            return to_si(key, np.asarray(v, dtype=float))

        ab = (np.asarray(accel_bias_mgal, dtype=float) * _MGAL if accel_bias_mgal is not None
              else si("imu.accel_bias_mg", accel_bias_mg))
        return cls(gyro_arw=si("imu.arw_deg_sqrth", arw_deg_sqrth), accel_vrw=si("imu.vrw_mps_sqrth", vrw_mps_sqrth),
                   gyro_bias_sigma=si("imu.gyro_bias_dph", gyro_bias_dph), accel_bias_sigma=ab,
                   gyro_bias_tau=tau, accel_bias_tau=tau,
                   gyro_scale_sigma=si("imu.gyro_scale_ppm", gyro_scale_ppm),
                   accel_scale_sigma=si("imu.accel_scale_ppm", accel_scale_ppm),
                   gyro_scale_tau=tau, accel_scale_tau=tau)


_NOISE_SIGMAS = ("gyro_arw", "accel_vrw", "gyro_bias_sigma", "accel_bias_sigma", "gyro_scale_sigma",
                 "accel_scale_sigma")
_NOISE_TAUS = ("gyro_bias_tau", "accel_bias_tau", "gyro_scale_tau", "accel_scale_tau")


def _check(name: str, v, lo: float, hi: float, lo_open: bool, size: int | None) -> bool:
    """``v`` (a number, or ``size`` numbers; None: a number or any 1-D array) finite and in
    [lo, hi] ((lo, hi] with ``lo_open``); ConfigError naming ``name`` and the range otherwise."""
    rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
    what = "a finite number" if size is None else f"{size} finite numbers"
    try:
        a = np.asarray(v, dtype=float)
        ok = (a.ndim <= 1 and a.size >= 1 and (size is None or a.shape == (size,)) and bool(np.isfinite(a).all())
              and bool((a > lo).all() if lo_open else (a >= lo).all()) and bool((a <= hi).all()))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        shown = v.tolist() if isinstance(v, np.ndarray) and v.size <= 9 else v
        raise ConfigError(f"{name}: expected {what} in {rng}, got {str(shown)[:80]}")
    return True


_PI = float(np.pi)
#: field -> (low, high, low excluded, vector size or None): the allowed range of every
#: number of :class:`FilterConfig` (SI units: m, m/s, rad, s, Hz)
_LIMITS = {
    "time_offset_sigma": (0.0, 10.0, True, None), "time_offset": (-10.0, 10.0, False, None),
    "gate_probability": (0.0, 1.0, True, None),
    "lever_arm_gnss_b": (-100.0, 100.0, False, 3), "lever_arm_odo_b": (-100.0, 100.0, False, 3),
    "init_pos_std": (0.0, 1e6, False, 3), "init_vel_std": (0.0, 1e3, False, 3),
    "init_att_std": (0.0, 2 * _PI, False, 3),
    "init_gyro_bias_std": (0.0, 1e3, False, 3), "init_accel_bias_std": (0.0, 1e3, False, 3),
    "init_gyro_scale_std": (0.0, 1.0, False, 3), "init_accel_scale_std": (0.0, 1.0, False, 3),
    "init_gyro_bias": (-1e3, 1e3, False, 3), "init_accel_bias": (-1e3, 1e3, False, 3),
    "gnss_sigma_ned": (0.0, 1e6, False, 3), "gnss_vel_sigma": (0.0, 1e3, False, None),
    "odometer_sigma": (0.0, 1e3, False, None), "odometer_sigma_min": (0.0, 1e3, False, None),
    "odometer_time_offset": (-10.0, 10.0, False, None), "odometer_max_rate": (0.0, 1e4, True, None),
    "gnss_max_rate": (0.0, 1e4, True, None),
    "gnss_bias_sigma": (0.0, 1e6, False, 3), "gnss_bias_tau": (0.0, 1e7, True, None),
    "nhc_sigma_lateral": (-1e3, 1e3, False, None), "nhc_sigma_vertical": (-1e3, 1e3, False, None),
    "nhc_rate": (0.0, 1000.0, True, None), "odometer_scale_sigma": (0.0, 1.0, False, None),
    "mounting_sigma": (0.0, _PI, False, None), "mounting_pitch_yaw": (-_PI, _PI, False, 2),
    "zupt_sigma": (0.0, 1e3, False, None), "zaru_sigma": (0.0, 1e3, False, None),
    "standstill_speed": (0.0, 10.0, False, None), "standstill_speed_imu_max": (0.0, 100.0, False, None),
    "zupt_rate": (0.0, 1000.0, True, None), "zupt_imu_window_s": (0.0, 3600.0, True, None),
    "zupt_imu_min_duration_s": (0.0, 86400.0, False, None), "zupt_imu_accel_std": (0.0, 1e3, False, None),
    "zupt_imu_gyro_std": (0.0, 1e3, False, None), "zaru_max_rate": (0.0, 1e3, False, None),
}
#: the on/off fields and the fields with a fixed set of values
_FLAGS = ("scale_factors", "estimate_time_offset", "closed_loop", "yaw_nullspace_reset", "smoother", "output_cov_blocks",
          "use_gnss_velocity", "use_nhc", "estimate_odometer_scale", "odometer_scale_consider", "estimate_mounting", "zupt")
_CHOICES = {"nhc_form": ("body", "navigation"), "zupt_source": ("odometer", "imu", "both")}
_OPTIONAL = {"init_gyro_bias_std", "init_accel_bias_std", "init_gyro_scale_std", "init_accel_scale_std",
             "odometer_max_rate", "gnss_max_rate", "gnss_bias_sigma"}


@dataclass
class FilterConfig:
    """Everything the integration filter needs besides the data (SI units).

    The defaults are the loosely coupled closed-loop 15-state GNSS/INS filter.
    """

    noise: ImuNoise = field(default_factory=ImuNoise)
    scale_factors: bool = False            #: 21-state form with gyro/accel scale factors
    estimate_time_offset: bool = False     #: state for the GNSS latency left after ``time_offset``
    time_offset_sigma: float = 0.1         #: its initial 1-sigma [s]
    time_offset: float = 0.0               #: GNSS latency [s]: fix stamp minus true (IMU) time; fixes are
    #: applied at ``stamp - time_offset``, and the state (if any) estimates the latency beyond it, so
    #: the total latency is ``time_offset + estimate`` (the same sign as ``odometer_time_offset``)
    closed_loop: bool = True
    #: observability-constrained heading for runs without heading information (docs/no-gnss.md):
    #: the covariance's unobservable heading direction moved with every closed-loop velocity
    #: correction (:func:`terranav.engine.filter_kernel.yaw_nullspace_reset_s`), removed from
    #: every measurement row but GNSS and magnetometer (``yaw_nullspace_project_s``: ZUPT
    #: while creeping, ZARU's Earth rate), and no tilt from a heading error through the Earth
    #: and transport rates in the propagation (gyrocompassing a MEMS gyro cannot do)
    yaw_nullspace_reset: bool = False
    cov_every: int = 1                     #: propagate the covariance every N IMU samples
    smoother: bool = False
    #: also output the full 3x3 covariance blocks of position (NED m^2), velocity (NED
    #: (m/s)^2) and attitude misalignment (rad^2) at every IMU epoch (``Solution.cov_blocks``
    #: (N, 3, 3, 3), and ``Solution.smoothed_cov_blocks`` with the smoother): 216 bytes per
    #: sample more; off by default (the per-state sigmas are always output). Batch runs only
    #: (:class:`terranav.engine.navigator.Navigator`); the streaming navigator ignores it.
    output_cov_blocks: bool = False
    gate_probability: float = 0.9999       #: chi-square gate; 1.0 disables gating
    force_first: int = 3                   #: never gate the first N updates of each type
    lever_arm_gnss_b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lever_arm_odo_b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    init_pos_std: np.ndarray = field(default_factory=lambda: np.full(3, 0.1))
    init_vel_std: np.ndarray = field(default_factory=lambda: np.full(3, 0.01))
    init_att_std: np.ndarray = field(default_factory=lambda: np.array([0.05, 0.05, 0.2]) * D2R)
    #: optional 6x6 initial covariance of ``[dv_n, phi]`` (NED (m/s)^2, rad^2, and their
    #: cross terms) replacing the diagonal ``init_vel_std`` / ``init_att_std`` blocks: a start
    #: whose velocity is a body-frame speed rotated by the uncertain attitude has correlated
    #: velocity and attitude errors (:func:`terranav.estimation.local_start.velocity_attitude_cov`)
    init_vel_att_cov: np.ndarray | None = None
    init_gyro_bias_std: np.ndarray | None = None   #: default: the steady-state sigma
    init_accel_bias_std: np.ndarray | None = None
    init_gyro_scale_std: np.ndarray | None = None
    init_accel_scale_std: np.ndarray | None = None
    init_gyro_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    init_accel_bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gnss_sigma_ned: np.ndarray = field(default_factory=lambda: np.array([3.0, 3.0, 5.0]))
    gnss_vel_sigma: float = 0.1
    use_gnss_velocity: bool = True
    #: use at most this many GNSS fixes per second [Hz] (None: all). Receiver fixes at
    #: 5-20 Hz have errors correlated over seconds; as white updates they make the filter
    #: overconfident (sensors.gnss_pos.thin_fixes)
    gnss_max_rate: float | None = None
    #: time-correlated GNSS position error as a Gauss-Markov state per NED axis
    #: (``core.errors.StateLayout.gnss_bias``): its steady-state sigma [m] (N, E, D; None:
    #: no such state, the fixes' errors are white) and correlation time [s]. The fix's
    #: own ``sigma`` (``gnss_sigma_ned`` or the reader's) is then the white part only.
    gnss_bias_sigma: np.ndarray | None = None
    gnss_bias_tau: float = 60.0
    ins: InsOptions = field(default_factory=InsOptions)
    # odometer / vehicle constraints (used by the INS/odometry configurations)
    odometer_sigma: float = 0.1            #: odometer speed sigma when the stream has none [m/s]
    odometer_sigma_min: float = 0.0        #: floor on the odometer sigma [m/s]
    odometer_time_offset: float = 0.0      #: odometer stamp minus true time (its lag) [s]
    odometer_max_rate: float | None = None  #: average the odometer into blocks of at most this rate [Hz]
    nhc_sigma_lateral: float = 0.5         #: lateral vehicle velocity sigma [m/s] (<= 0: not used)
    nhc_sigma_vertical: float = 0.2        #: vertical vehicle velocity sigma [m/s] (<= 0: not used)
    nhc_rate: float = 10.0                 #: NHC pseudo-measurement rate when no odometer [Hz]
    use_nhc: bool = False
    nhc_form: str = "body"                 #: "body" (attitude terms in H) or "navigation" (H = [0 I 0])
    estimate_odometer_scale: bool = False
    odometer_scale_sigma: float = 0.02
    #: the odometer scale a consider state (Schmidt-Kalman): in the covariance, never updated
    odometer_scale_consider: bool = False
    estimate_mounting: bool = False
    mounting_sigma: float = 2.0 * D2R
    mounting_pitch_yaw: np.ndarray = field(default_factory=lambda: np.zeros(2))  #: [rad], initial/fixed
    zupt_sigma: float = 0.02
    zaru_sigma: float = 0.01
    zupt: bool = True                      #: zero-velocity/angular-rate updates at detected standstill
    zupt_source: str = "odometer"          #: standstill from the "odometer", the "imu" or "both"
    standstill_speed: float = 0.05         #: odometer speed below which the vehicle stands [m/s]
    standstill_speed_imu_max: float = 0.5  #: IMU-detected standstill needs odometer speed below [m/s]
    zupt_rate: float = 10.0                #: ZUPT rate of IMU-detected standstill without odometer [Hz]
    zupt_imu_window_s: float = 1.0         #: IMU standstill detector window [s]
    zupt_imu_min_duration_s: float = 1.0   #: shortest IMU-detected standstill [s]
    zupt_imu_accel_std: float = 0.05       #: per-axis rms std of a static specific force [m/s^2]
    zupt_imu_gyro_std: float = 0.005       #: per-axis rms std of a static angular rate [rad/s]
    zaru_max_rate: float = 0.02            #: no ZARU where the 1 s mean |gyro| exceeds this [rad/s] (turning in place)

    def __post_init__(self):
        self.validate()

    def validate(self) -> "FilterConfig":
        """Check every number: finite, sign and range (:data:`_LIMITS`); ConfigError
        ``"filter.<field>: expected ... in [lo, hi], got ..."`` otherwise. Run at
        construction (also by :func:`dataclasses.replace`)."""
        for name, (lo, hi, lo_open, size) in _LIMITS.items():
            v = getattr(self, name)
            if v is None and name in _OPTIONAL:
                continue
            _check(f"filter.{name}", v, lo, hi, lo_open, size)
        if not isinstance(self.cov_every, (int, np.integer)) or not 1 <= self.cov_every <= 10_000:
            raise ConfigError(f"filter.cov_every: expected an integer in [1, 10000], got {self.cov_every!r}")
        if not isinstance(self.force_first, (int, np.integer)) or not 0 <= self.force_first <= 10**9:
            raise ConfigError(f"filter.force_first: expected an integer in [0, 1000000000], got {self.force_first!r}")
        for name in _FLAGS:
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ConfigError(f"filter.{name}: expected true or false, got {getattr(self, name)!r}")
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(f"filter.{name}: expected one of {', '.join(map(repr, allowed))}, "
                                  f"got {getattr(self, name)!r}")
        if self.init_vel_att_cov is not None:
            c = np.asarray(self.init_vel_att_cov, dtype=float)
            ok = c.shape == (6, 6) and bool(np.isfinite(c).all())
            if ok:
                scale = max(float(np.max(np.abs(np.diag(c)))), 1e-300)
                ok = (float(np.max(np.abs(c - c.T))) <= 1e-9 * scale
                      and float(np.linalg.eigvalsh(0.5 * (c + c.T)).min()) >= -1e-9 * scale)
            if not ok:
                raise ConfigError("filter.init_vel_att_cov: expected a finite symmetric positive semi-definite "
                                  f"6x6 matrix, got shape {c.shape}")
        if not isinstance(self.noise, ImuNoise):
            raise ConfigError(f"filter.noise: expected an ImuNoise, got {type(self.noise).__name__}")
        self.noise.validate("filter.noise")
        if not isinstance(self.ins, InsOptions):
            raise ConfigError(f"filter.ins: expected an InsOptions, got {type(self.ins).__name__}")
        return self

    def layout(self) -> StateLayout:
        return StateLayout(scale_factors=self.scale_factors, time_offset=self.estimate_time_offset,
                           odometer_scale=self.estimate_odometer_scale, mounting=self.estimate_mounting,
                           gnss_bias=self.gnss_bias_sigma is not None)
