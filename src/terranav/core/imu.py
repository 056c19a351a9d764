"""IMU error model and grade presets (SEED-SPEC sections 4 and 10).

:class:`ImuErrorModel` holds the 1-sigma parameters of the standard inertial sensor
error model, per sensor triad, in SI units:

* turn-on bias (constant over a run, random from run to run);
* in-run bias instability as a first-order Gauss-Markov process
  ``db/dt = -b / tau + w`` with stationary standard deviation ``sigma`` and
  correlation time ``tau`` (driving-noise PSD ``2 sigma^2 / tau``);
* optional rate (or acceleration) random walk ``db/dt = w``;
* white noise, given as a noise density (angle random walk ARW for the gyros,
  velocity random walk VRW for the accelerometers);
* scale-factor error per axis (``measured = (1 + s) * true``);
* misalignment of the triad (a small rotation of the sensor frame relative to the
  body frame) and non-orthogonality of the sensitive axes;
* quantization of the output (angle / velocity increment quantum, or rate LSB).

The measurement model used by :mod:`terranav.sim.imu` is, for each triad::

    y = (I + diag(s) + M) x + b + n          (rates:      x = w_ib^b or f^b)
    y = (I + diag(s) + M) x + b dt + n       (increments: x = dtheta or dv)

followed by quantization; ``M = -[theta x] + N`` (``theta``: triad misalignment
angles, ``N``: strictly lower-triangular non-orthogonality angles). This is the
convention of :func:`terranav.core.ins.compensate_s` (``true = (y - b dt) / (1 + s)``).

Building filter process noise from a model (continuous-time PSDs):

* gyro / accel white noise: ``gyro_arw**2`` [rad^2/s], ``accel_vrw**2`` [m^2/s^3];
* Gauss-Markov bias driving noise: :attr:`ImuErrorModel.gyro_bias_gm_psd`,
  :attr:`ImuErrorModel.accel_bias_gm_psd` (``2 sigma^2 / tau``);
* random walk: ``gyro_rrw**2``, ``accel_rrw**2``;
* the initial bias covariance is ``gyro_bias_sigma**2 + gyro_bias_instability**2``.

Datasheet units are converted with the constants of this module (``DEG_PER_H``,
``DEG_PER_SQRT_H``, ``MPS_PER_SQRT_H``, ``MG``, ``UG``, ``PPM``) or with
:meth:`ImuErrorModel.from_datasheet`.

References
----------
.. [1] IEEE Std 952-1997, *IEEE Standard Specification Format Guide and Test
       Procedure for Single-Axis Interferometric Fiber Optic Gyros*, annex C
       (Allan variance, ARW, bias instability, rate random walk, quantization).
.. [2] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
       Navigation Systems*, 2nd ed., Artech House, 2013, sections 4.4 and 14.2.
.. [3] A. Gelb (ed.), *Applied Optimal Estimation*, MIT Press, 1974, table 3.8-1
       (first-order Gauss-Markov process).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .exceptions import InputError
# unit constants: defined in terranav.core.units, re-exported here (``from terranav.core.imu import DEG_PER_H``)
from .units import (DEG, DEG_PER_H, DEG_PER_H_SQRT_H, DEG_PER_S, DEG_PER_SQRT_H, G0, MG,  # noqa: F401
                    MPS_PER_H_SQRT_H, MPS_PER_SQRT_H, PPM, UG)


@dataclass(frozen=True)
class ImuErrorModel:
    """One-sigma IMU error parameters in SI units (see the module docstring).

    Attributes
    ----------
    name : str
        Label used in reports.
    gyro_arw : float
        Gyro white-noise density (angle random walk) [rad/s/sqrt(Hz) = rad/sqrt(s)].
        Rate samples at interval dt get std ``gyro_arw / sqrt(dt)``; angle increments
        get std ``gyro_arw * sqrt(dt)``.
    gyro_bias_sigma : float
        Turn-on (run-to-run constant) gyro bias [rad/s].
    gyro_bias_instability : float
        Stationary std of the Gauss-Markov in-run gyro bias [rad/s]. Taken equal to
        the datasheet "bias stability" figure (see :meth:`from_datasheet`).
    gyro_bias_corr_time : float
        Correlation time of that Gauss-Markov process [s].
    gyro_rrw : float
        Gyro rate random walk [rad/s/sqrt(s)] (0: none).
    gyro_scale_sigma : float
        Per-axis gyro scale-factor error (dimensionless, 1e-6 = 1 ppm).
    gyro_misalignment_sigma : float
        Per-axis small-angle misalignment of the gyro triad [rad].
    gyro_nonorthogonality_sigma : float
        Non-orthogonality angle of each of the three axis pairs [rad].
    gyro_quant : float
        Angle-increment quantum [rad] (0: none).
    gyro_lsb : float
        Rate-output least significant bit [rad/s] (0: none).
    accel_vrw, accel_bias_sigma, accel_bias_instability, accel_bias_corr_time,
    accel_rrw, accel_scale_sigma, accel_misalignment_sigma,
    accel_nonorthogonality_sigma, accel_quant, accel_lsb
        The same for the accelerometers, in [m/s^2/sqrt(Hz)], [m/s^2], [m/s^2], [s],
        [m/s^2/sqrt(s)], [-], [rad], [rad], [m/s], [m/s^2].
    notes : str
        Sources and assumptions.

    Notes
    -----
    When only one of ``*_quant`` / ``*_lsb`` is given, the simulator derives the other
    from the sample interval (``lsb = quant / dt``).
    """

    name: str = "custom"
    gyro_arw: float = 0.0
    gyro_bias_sigma: float = 0.0
    gyro_bias_instability: float = 0.0
    gyro_bias_corr_time: float = 3600.0
    gyro_rrw: float = 0.0
    gyro_scale_sigma: float = 0.0
    gyro_misalignment_sigma: float = 0.0
    gyro_nonorthogonality_sigma: float = 0.0
    gyro_quant: float = 0.0
    gyro_lsb: float = 0.0
    accel_vrw: float = 0.0
    accel_bias_sigma: float = 0.0
    accel_bias_instability: float = 0.0
    accel_bias_corr_time: float = 3600.0
    accel_rrw: float = 0.0
    accel_scale_sigma: float = 0.0
    accel_misalignment_sigma: float = 0.0
    accel_nonorthogonality_sigma: float = 0.0
    accel_quant: float = 0.0
    accel_lsb: float = 0.0
    notes: str = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            if f.type in ("float", float):
                v = getattr(self, f.name)
                if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                    raise InputError(f"must be a finite number >= 0, got {v!r}", f"ImuErrorModel({self.name})",
                                     field=f.name)
        for f in ("gyro_bias_corr_time", "accel_bias_corr_time"):
            if getattr(self, f) <= 0.0:
                raise InputError("correlation time must be > 0", f"ImuErrorModel({self.name})", field=f)

    # --- derived quantities for filter tuning --------------------------------
    @property
    def gyro_bias_gm_psd(self) -> float:
        """PSD of the white noise driving the gyro Gauss-Markov bias, ``2 sigma^2/tau``
        [rad^2/s^3]."""
        return 2.0 * self.gyro_bias_instability**2 / self.gyro_bias_corr_time

    @property
    def accel_bias_gm_psd(self) -> float:
        """PSD of the white noise driving the accelerometer Gauss-Markov bias,
        ``2 sigma^2/tau`` [m^2/s^5]."""
        return 2.0 * self.accel_bias_instability**2 / self.accel_bias_corr_time

    @property
    def gyro_bias_total_sigma(self) -> float:
        """Std of the gyro bias at turn-on (turn-on and stationary Gauss-Markov parts)."""
        return math.hypot(self.gyro_bias_sigma, self.gyro_bias_instability)

    @property
    def accel_bias_total_sigma(self) -> float:
        """Std of the accelerometer bias at turn-on."""
        return math.hypot(self.accel_bias_sigma, self.accel_bias_instability)

    def replace(self, **changes) -> "ImuErrorModel":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def ideal(self) -> bool:
        """True when every error parameter is zero."""
        return all(getattr(self, f.name) == 0.0 for f in dataclasses.fields(self)
                   if f.type in ("float", float) and not f.name.endswith("corr_time"))

    # --- datasheet units ---------------------------------------------------------
    @classmethod
    def from_datasheet(cls, name: str = "custom", *, arw_deg_sqrth: float = 0.0, vrw_mps_sqrth: float = 0.0,
                       gyro_bias_dph: float = 0.0, accel_bias_mg: float = 0.0,
                       gyro_bias_instability_dph: float = 0.0, accel_bias_instability_mg: float = 0.0,
                       corr_time_s: float = 3600.0, gyro_corr_time_s: float | None = None,
                       accel_corr_time_s: float | None = None,
                       gyro_rrw_dph_sqrth: float = 0.0, accel_rrw_mps_h_sqrth: float = 0.0,
                       scale_ppm: float = 0.0, gyro_scale_ppm: float | None = None,
                       accel_scale_ppm: float | None = None,
                       misalign_deg: float = 0.0, nonorth_deg: float = 0.0,
                       gyro_quant_rad: float = 0.0, accel_quant_mps: float = 0.0,
                       gyro_lsb_dps: float = 0.0, accel_lsb_mg: float = 0.0,
                       notes: str = "") -> "ImuErrorModel":
        """Build a model from datasheet units (:mod:`terranav.core.units`).

        The shared keywords have the names and units of the run configuration's ``[imu]``
        keys and of :meth:`terranav.core.filter_config.ImuNoise.from_datasheet`; times are in
        seconds (``corr_time_s``).

        Parameters
        ----------
        arw_deg_sqrth : float
            Angle random walk [deg/sqrt(h)]. (A density in deg/s/sqrt(Hz) is 60x this.)
        vrw_mps_sqrth : float
            Velocity random walk [m/s/sqrt(h)]; 1 m/s/sqrt(h) = 1/60 m/s^2/sqrt(Hz)
            = 1.70 mg/sqrt(Hz).
        gyro_bias_dph, accel_bias_mg : float
            Turn-on bias [deg/h], [mg].
        gyro_bias_instability_dph, accel_bias_instability_mg : float
            In-run bias stability [deg/h], [mg], used directly as the stationary std of
            the Gauss-Markov bias. (The Allan-deviation floor of a Gauss-Markov process
            of std sigma is about 0.44 sigma [1]_, so this is conservative.)
        corr_time_s : float
            Gauss-Markov correlation time of both triads [s], unless
            ``gyro_corr_time_s`` / ``accel_corr_time_s`` are given.
        gyro_rrw_dph_sqrth : float
            Rate random walk [deg/h/sqrt(h)].
        accel_rrw_mps_h_sqrth : float
            Acceleration random walk [m/s/h/sqrt(h)].
        scale_ppm : float
            Scale-factor error of both triads [ppm], unless ``gyro_scale_ppm`` /
            ``accel_scale_ppm`` are given.
        misalign_deg, nonorth_deg : float
            Misalignment and non-orthogonality angles of both triads [deg].
        gyro_quant_rad, accel_quant_mps : float
            Increment quanta [rad], [m/s].
        gyro_lsb_dps, accel_lsb_mg : float
            Rate-output LSB [deg/s], [mg].

        References
        ----------
        .. [1] IEEE Std 952-1997, annex C.
        """
        g_tau = corr_time_s if gyro_corr_time_s is None else gyro_corr_time_s
        a_tau = corr_time_s if accel_corr_time_s is None else accel_corr_time_s
        g_sf = scale_ppm if gyro_scale_ppm is None else gyro_scale_ppm
        a_sf = scale_ppm if accel_scale_ppm is None else accel_scale_ppm
        return cls(
            name=name,
            gyro_arw=arw_deg_sqrth * DEG_PER_SQRT_H,
            gyro_bias_sigma=gyro_bias_dph * DEG_PER_H,
            gyro_bias_instability=gyro_bias_instability_dph * DEG_PER_H,
            gyro_bias_corr_time=g_tau,
            gyro_rrw=gyro_rrw_dph_sqrth * DEG_PER_H_SQRT_H,
            gyro_scale_sigma=g_sf * PPM,
            gyro_misalignment_sigma=misalign_deg * DEG,
            gyro_nonorthogonality_sigma=nonorth_deg * DEG,
            gyro_quant=gyro_quant_rad,
            gyro_lsb=gyro_lsb_dps * DEG,
            accel_vrw=vrw_mps_sqrth * MPS_PER_SQRT_H,
            accel_bias_sigma=accel_bias_mg * MG,
            accel_bias_instability=accel_bias_instability_mg * MG,
            accel_bias_corr_time=a_tau,
            accel_rrw=accel_rrw_mps_h_sqrth * MPS_PER_H_SQRT_H,
            accel_scale_sigma=a_sf * PPM,
            accel_misalignment_sigma=misalign_deg * DEG,
            accel_nonorthogonality_sigma=nonorth_deg * DEG,
            accel_quant=accel_quant_mps,
            accel_lsb=accel_lsb_mg * MG,
            notes=notes,
        )

    def datasheet(self) -> dict:
        """The main parameters back in datasheet units (for reports)."""
        return {
            "arw_deg_sqrth": self.gyro_arw / DEG_PER_SQRT_H,
            "vrw_mps_sqrth": self.accel_vrw / MPS_PER_SQRT_H,
            "gyro_bias_dph": self.gyro_bias_sigma / DEG_PER_H,
            "accel_bias_mg": self.accel_bias_sigma / MG,
            "gyro_bias_instability_dph": self.gyro_bias_instability / DEG_PER_H,
            "accel_bias_instability_mg": self.accel_bias_instability / MG,
            "gyro_corr_time_s": self.gyro_bias_corr_time,
            "accel_corr_time_s": self.accel_bias_corr_time,
            "gyro_scale_ppm": self.gyro_scale_sigma / PPM,
            "accel_scale_ppm": self.accel_scale_sigma / PPM,
            "gyro_misalign_deg": self.gyro_misalignment_sigma / DEG,
            "accel_misalign_deg": self.accel_misalignment_sigma / DEG,
        }


#: IMU grades of SEED-SPEC section 4 (thesis Table 3) and the sensors of section 10.
#:
#: The grade presets are chosen so that, with the turn-on biases at 1 sigma, the
#: free-inertial horizontal error roughly reproduces the thesis' Table 3: after 1 min
#: mostly ``0.5 * b_a * t^2``, after 1 h mostly the Schuler-modulated gyro-bias term
#: ``R b_g (t - sin(w_s t) / w_s)``:
#:
#: * ``navigation`` (high-end, > $750k): 0.003 deg/h, 25 ug -> 0.44 m / 1 min, 0.43 km / 1 h;
#: * ``tactical`` (medium, ~$100k): 0.01 deg/h, 100 ug -> 1.8 m / 1 min, 1.5 km / 1 h;
#: * ``mems`` (low, ~$10k): 2 deg/h, 2.5 mg -> 44 m / 1 min, 269 km / 1 h
#:
#: (forward gyro and accelerometer biases at +1 sigma, stationary, vertical channel
#: held; checked in ``tests/test_sim.py``).
#:
#: The thesis' grade boundaries are about one class higher than the usual industry
#: naming (what it calls "medium" is a navigation-grade unit in [2]); the keys follow
#: the thesis. Aliases ``high-end``, ``medium`` and ``low`` map to the same objects.
#:
#: Sensor presets: the values given in SEED-SPEC section 10 are used as stated; every
#: other value is an assumption recorded in the preset's ``notes``.
IMU_PRESETS: dict[str, ImuErrorModel] = {}

IMU_PRESETS["ideal"] = ImuErrorModel(name="ideal", notes="no errors")

IMU_PRESETS["navigation"] = ImuErrorModel.from_datasheet(
    "navigation", arw_deg_sqrth=0.002, vrw_mps_sqrth=0.012,
    gyro_bias_dph=0.003, accel_bias_mg=0.025,
    gyro_bias_instability_dph=0.001, accel_bias_instability_mg=0.01, corr_time_s=3600.0,
    scale_ppm=10.0, misalign_deg=0.001, nonorth_deg=0.001,
    notes="high-end grade of SEED-SPEC section 4 (ring-laser gyro class); values chosen to match "
          "thesis Table 3 (0.3-0.5 km after 1 h, 0.3-0.5 m after 1 min); noise densities typical "
          "of the class (Groves 2013, table 4.1)")

IMU_PRESETS["tactical"] = ImuErrorModel.from_datasheet(
    "tactical", arw_deg_sqrth=0.005, vrw_mps_sqrth=0.03,
    gyro_bias_dph=0.01, accel_bias_mg=0.1,
    gyro_bias_instability_dph=0.005, accel_bias_instability_mg=0.03, corr_time_s=3600.0,
    scale_ppm=100.0, misalign_deg=0.005, nonorth_deg=0.005,
    notes="medium grade of SEED-SPEC section 4 (FOG class); values chosen to match thesis Table 3 "
          "(1-3 km after 1 h, 0.5-3 m after 1 min)")

IMU_PRESETS["mems"] = ImuErrorModel.from_datasheet(
    "mems", arw_deg_sqrth=0.2, vrw_mps_sqrth=0.1,
    gyro_bias_dph=2.0, accel_bias_mg=2.5,
    gyro_bias_instability_dph=1.0, accel_bias_instability_mg=0.5, corr_time_s=300.0,
    scale_ppm=1000.0, misalign_deg=0.05, nonorth_deg=0.05,
    notes="low grade of SEED-SPEC section 4; values chosen to match thesis Table 3 "
          "(200-300 km after 1 h, 30-50 m after 1 min)")

IMU_PRESETS["crossbow_imu440ca"] = ImuErrorModel.from_datasheet(
    "crossbow_imu440ca", arw_deg_sqrth=4.5, vrw_mps_sqrth=1.0,
    gyro_bias_dph=10.0, accel_bias_mg=1.0,
    gyro_bias_instability_dph=10.0, accel_bias_instability_mg=1.0, corr_time_s=300.0,
    scale_ppm=1000.0, misalign_deg=0.1, nonorth_deg=0.05,
    notes="Crossbow IMU440CA (INRIA Cybus, SEED-SPEC section 10): gyro bias stability < 10 deg/h, "
          "ARW < 4.5 deg/sqrt(h), accel bias < 1 mg, used at their bounds. Assumed: the turn-on "
          "sigma equal to the stability figure, correlation time 300 s, VRW 1 m/s/sqrt(h), "
          "scale factor 0.1 %, misalignment 0.1 deg, non-orthogonality 0.05 deg")

IMU_PRESETS["oxts_rt3003"] = ImuErrorModel.from_datasheet(
    "oxts_rt3003", arw_deg_sqrth=0.2, vrw_mps_sqrth=0.005,
    gyro_bias_dph=2.0, accel_bias_mg=0.002,
    gyro_bias_instability_dph=2.0, accel_bias_instability_mg=0.002, corr_time_s=300.0,
    scale_ppm=100.0, misalign_deg=0.01, nonorth_deg=0.01,
    notes="OXTS RT3003 (KITTI, SEED-SPEC section 10): gyro bias stability 2 deg/h, accel 2 ug, "
          "used as turn-on and in-run sigma. Assumed: ARW 0.2 deg/sqrt(h), VRW 0.005 m/s/sqrt(h), "
          "correlation time 300 s, scale factor 100 ppm, misalignment and non-orthogonality 0.01 deg")

IMU_PRESETS["l3g4200d_lsm303dlm"] = ImuErrorModel.from_datasheet(
    "l3g4200d_lsm303dlm", arw_deg_sqrth=0.03 * 60.0, vrw_mps_sqrth=0.3e-3 * G0 * 60.0,
    gyro_bias_dph=10.0 * 3600.0, accel_bias_mg=60.0,
    gyro_bias_instability_dph=36.0, accel_bias_instability_mg=1.0, corr_time_s=100.0,
    gyro_scale_ppm=20000.0, accel_scale_ppm=10000.0, misalign_deg=1.0, nonorth_deg=0.5,
    gyro_lsb_dps=8.75e-3, accel_lsb_mg=1.0,
    notes="calibration bench (SEED-SPEC section 10): L3G4200D gyro noise 0.03 deg/s/sqrt(Hz) "
          "(= 1.8 deg/sqrt(h) ARW), LSM303DLM zero-g offset +-60 mg taken as 1 sigma. Assumed "
          "(typical datasheet figures, uncalibrated): zero-rate level 10 deg/s, 8.75 mdps/LSB "
          "(250 dps range), 1 mg/LSB (2 g range), gyro bias instability 36 deg/h and accel 1 mg with "
          "100 s correlation, accel noise 0.3 mg/sqrt(Hz), scale 2 % / 1 %, misalignment 1 deg, "
          "non-orthogonality 0.5 deg")

IMU_PRESETS["high-end"] = IMU_PRESETS["navigation"]
IMU_PRESETS["medium"] = IMU_PRESETS["tactical"]
IMU_PRESETS["low"] = IMU_PRESETS["mems"]


def get_preset(name: str) -> ImuErrorModel:
    """The preset ``name`` (case-insensitive); raises :class:`InputError` listing the choices."""
    key = name.strip().lower()
    if key not in IMU_PRESETS:
        raise InputError(f"unknown IMU preset {name!r}; choose one of {sorted(IMU_PRESETS)}", field="imu preset")
    return IMU_PRESETS[key]


#: correlation time given to the (run-constant) scale-factor errors in the filter [s]
SCALE_CORR_TIME_S = 36000.0


def filter_noise(preset_or_model, *, scale_factors: bool = True, include_turn_on: bool = True):
    """Filter process noise (:class:`terranav.core.filter_config.ImuNoise`) from a datasheet-level
    IMU error model, so that the filter's Q never has to be invented.

    Parameters
    ----------
    preset_or_model : str or ImuErrorModel
        A key of :data:`IMU_PRESETS` (case-insensitive) or a model (for example one built
        with :meth:`ImuErrorModel.from_datasheet`).
    scale_factors : bool
        Fill the scale-factor sigmas (used by the 21-state form) from the model; when the
        model has none, a floor of 1 ppm is used so that the states stay well conditioned.
    include_turn_on : bool
        Model the turn-on bias as part of the Gauss-Markov bias (see Notes). False uses the
        in-run instability alone (for data whose turn-on bias was calibrated out).

    Returns
    -------
    ImuNoise
        In SI units:

        ============================  ===================================  ==================
        ImuNoise field                from the model                        unit
        ============================  ===================================  ==================
        ``gyro_arw``                  ``gyro_arw`` (ARW deg/sqrt(h) / 60)   rad/sqrt(s)
        ``accel_vrw``                 ``accel_vrw`` (VRW m/s/sqrt(h) / 60)  m/s/sqrt(s)
        ``gyro_bias_sigma``           hypot(turn-on, instability)           rad/s
        ``accel_bias_sigma``          hypot(turn-on, instability)           m/s^2
        ``gyro/accel_bias_tau``       ``*_bias_corr_time``                  s
        ``gyro/accel_scale_sigma``    ``*_scale_sigma``                     -
        ``gyro/accel_scale_tau``      :data:`SCALE_CORR_TIME_S` (10 h)      s
        ============================  ===================================  ==================

        The filter then uses the white-noise PSDs ``arw^2``, ``vrw^2`` and the
        Gauss-Markov driving PSD ``2 sigma^2 / tau`` (:mod:`terranav.engine.navigator`).

    Notes
    -----
    A turn-on bias (constant over a run) plus an in-run Gauss-Markov bias is not itself a
    first-order Gauss-Markov process. Taking the stationary sigma as their root sum square
    with the in-run correlation time gives the right initial bias uncertainty and
    over-states the in-run drift (conservative) by the factor ``total / instability``.
    Scale factors are constant over a run in :class:`ImuErrorModel`; the filter models
    them as Gauss-Markov with the long correlation time :data:`SCALE_CORR_TIME_S`, i.e.
    nearly constant (a correlation time equal to the bias's would let the filter expect
    them to wander and make it conservative in turns).
    Errors the filter does not estimate -- axis misalignment, non-orthogonality,
    quantization and, for the 15-state form, scale factors -- are not represented; see
    ``docs/tuning.md`` for how to account for them.

    References
    ----------
    .. [1] IEEE Std 952-1997, annex C.
    .. [2] P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
           Navigation Systems*, 2nd ed., 2013, section 14.2.6 (system noise from IMU specs).
    """
    from .filter_config import ImuNoise

    if isinstance(preset_or_model, str):
        model = get_preset(preset_or_model)
    elif isinstance(preset_or_model, ImuErrorModel):
        model = preset_or_model
    else:
        raise InputError(f"expected a preset name or an ImuErrorModel, got {type(preset_or_model).__name__}",
                         field="imu preset")
    if include_turn_on:
        bg = model.gyro_bias_total_sigma
        ba = model.accel_bias_total_sigma
    else:
        bg = model.gyro_bias_instability
        ba = model.accel_bias_instability
    for name, v in (("gyro_arw", model.gyro_arw), ("accel_vrw", model.accel_vrw),
                    ("gyro bias", bg), ("accel bias", ba)):
        if not v > 0.0:
            raise InputError(f"{name} of IMU model {model.name!r} is zero: the filter needs a positive value",
                             f"ImuErrorModel({model.name})", field=name)
    default = ImuNoise()
    sg = max(model.gyro_scale_sigma, PPM) if scale_factors else default.gyro_scale_sigma
    sa = max(model.accel_scale_sigma, PPM) if scale_factors else default.accel_scale_sigma
    return ImuNoise(gyro_arw=model.gyro_arw, accel_vrw=model.accel_vrw,
                    gyro_bias_sigma=bg, accel_bias_sigma=ba,
                    gyro_bias_tau=model.gyro_bias_corr_time, accel_bias_tau=model.accel_bias_corr_time,
                    gyro_scale_sigma=sg, accel_scale_sigma=sa,
                    gyro_scale_tau=SCALE_CORR_TIME_S, accel_scale_tau=SCALE_CORR_TIME_S)
