"""Units: the one place for unit constants and for the datasheet-key -> SI table.

Every constant is the value of one unit in SI (multiply a datasheet number by it to get
SI, divide an SI value by it to get the datasheet number)::

    gyro_arw = 0.3 * DEG_PER_SQRT_H          # 0.3 deg/sqrt(h) in rad/sqrt(s)
    accel_bias_mg = accel_bias_sigma / MG    # m/s^2 -> mg

:data:`SETTINGS` maps the keys of the TOML run configuration that carry a unit in their
name (``imu.arw_deg_sqrth``, ``imu.accel_bias_mg``, ``imu.corr_time_s``,
``filter.init_att_std_deg``, ...) to the SI fields of
:class:`terranav.core.filter_config.FilterConfig` / :class:`~terranav.core.filter_config.ImuNoise`
they set and the factor between them. The run configuration (:mod:`terranav.config`),
the batch overrides (:mod:`terranav.batch`) and the tuner (:mod:`terranav.estimation.tuning`) all
resolve key names through it, so one setting has one name everywhere.

This module imports only the standard library (the CLI lists the keys in its help
without loading numpy).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

__all__ = ["DEG", "D2R", "RAD2DEG", "ARCMIN", "ARCSEC", "MINUTE", "HOUR", "DEG_PER_S", "DEG_PER_H", "DEG_PER_SQRT_H",
           "DEG_PER_H_SQRT_H", "MPS_PER_SQRT_H", "MPS_PER_H_SQRT_H", "G0", "MG", "UG", "GAL", "MGAL", "PPM", "KMH",
           "KNOT", "MPH", "RPM", "TESLA", "MICROTESLA", "NANOTESLA", "GAUSS", "Setting", "SETTINGS", "setting",
           "canonical_key", "same_setting", "to_si", "from_si", "tunable_keys"]

# --------------------------------------------------------------------------- angles
#: 1 degree in radians [rad]
DEG = math.pi / 180.0
#: the same as :data:`DEG` (degrees -> radians) [rad/deg]
D2R = DEG
#: 1 radian in degrees [deg/rad] (radians -> degrees)
RAD2DEG = 180.0 / math.pi
#: 1 arc minute in radians [rad]
ARCMIN = DEG / 60.0
#: 1 arc second in radians [rad]
ARCSEC = DEG / 3600.0

# --------------------------------------------------------------------------- time
#: 1 minute in seconds [s]
MINUTE = 60.0
#: 1 hour in seconds [s]
HOUR = 3600.0

# --------------------------------------------------------------------------- gyro units
#: 1 deg/s in rad/s
DEG_PER_S = DEG
#: 1 deg/h in rad/s (gyro bias)
DEG_PER_H = DEG / HOUR
#: 1 deg/sqrt(h) in rad/sqrt(s) (= rad/s/sqrt(Hz); gyro angle random walk)
DEG_PER_SQRT_H = DEG / math.sqrt(HOUR)
#: 1 deg/h/sqrt(h) in rad/s/sqrt(s) (gyro rate random walk)
DEG_PER_H_SQRT_H = DEG_PER_H / math.sqrt(HOUR)

# --------------------------------------------------------------------------- accelerometer units
#: 1 m/s/sqrt(h) in m/s/sqrt(s) (= m/s^2/sqrt(Hz); velocity random walk)
MPS_PER_SQRT_H = 1.0 / math.sqrt(HOUR)
#: 1 m/s/h/sqrt(h) in m/s^2/sqrt(s) (acceleration random walk)
MPS_PER_H_SQRT_H = 1.0 / HOUR / math.sqrt(HOUR)
#: standard gravity [m/s^2] (3rd CGPM, 1901): the unit "g" of datasheets, not local gravity
G0 = 9.80665
#: 1 milli-g in m/s^2
MG = 1e-3 * G0
#: 1 micro-g in m/s^2
UG = 1e-6 * G0
#: 1 gal (cm/s^2) in m/s^2
GAL = 1e-2
#: 1 milligal in m/s^2
MGAL = 1e-5

# --------------------------------------------------------------------------- dimensionless
#: 1 part per million [-] (scale-factor errors)
PPM = 1e-6

# --------------------------------------------------------------------------- speed, rotation rate
#: 1 km/h in m/s
KMH = 1000.0 / HOUR
#: 1 international knot (1852 m/h) in m/s
KNOT = 1852.0 / HOUR
#: 1 international mile per hour (1609.344 m/h) in m/s
MPH = 1609.344 / HOUR
#: 1 revolution per minute in rad/s
RPM = 2.0 * math.pi / MINUTE

# --------------------------------------------------------------------------- magnetic flux density
#: 1 tesla [T]
TESLA = 1.0
#: 1 microtesla in T
MICROTESLA = 1e-6
#: 1 nanotesla in T
NANOTESLA = 1e-9
#: 1 gauss in T
GAUSS = 1e-4


# =========================================================================== the key table
@dataclass(frozen=True)
class Setting:
    """One configuration key with a unit in its name.

    ``key`` is the dotted TOML key (``section.name``); ``fields`` the FilterConfig fields it
    sets (``noise.<f>`` for :class:`~terranav.core.filter_config.ImuNoise` fields), each to
    ``value * factor``; ``unit`` the key's unit and ``si_unit`` the fields'. A key with
    ``replaced_by`` is a deprecated spelling of that key (with its own unit) that is still
    accepted. ``tunable``: ``terranav tune`` may scale it.
    """

    key: str
    fields: tuple
    factor: float
    unit: str
    si_unit: str
    tunable: bool = False
    replaced_by: str | None = None

    @property
    def section(self) -> str:
        return self.key.split(".", 1)[0]

    @property
    def name(self) -> str:
        return self.key.split(".", 1)[1]


_TAUS = ("noise.gyro_bias_tau", "noise.accel_bias_tau", "noise.gyro_scale_tau", "noise.accel_scale_tau")

_TABLE = (
    # [imu]: explicit sensor model (an [imu] preset sets the noise fields instead)
    Setting("imu.arw_deg_sqrth", ("noise.gyro_arw",), DEG_PER_SQRT_H, "deg/sqrt(h)", "rad/sqrt(s)", True),
    Setting("imu.vrw_mps_sqrth", ("noise.accel_vrw",), MPS_PER_SQRT_H, "m/s/sqrt(h)", "m/s/sqrt(s)", True),
    Setting("imu.gyro_bias_dph", ("noise.gyro_bias_sigma",), DEG_PER_H, "deg/h", "rad/s", True),
    Setting("imu.accel_bias_mg", ("noise.accel_bias_sigma",), MG, "mg", "m/s^2", True),
    Setting("imu.corr_time_s", _TAUS, 1.0, "s", "s", True),
    Setting("imu.corr_time_h", _TAUS, HOUR, "h", "s", True, replaced_by="imu.corr_time_s"),
    Setting("imu.accel_corr_time_s", ("noise.accel_bias_tau",), 1.0, "s", "s"),
    Setting("imu.gyro_scale_ppm", ("noise.gyro_scale_sigma",), PPM, "ppm", "-"),
    Setting("imu.accel_scale_ppm", ("noise.accel_scale_sigma",), PPM, "ppm", "-"),
    Setting("imu.init_gyro_bias_dph", ("init_gyro_bias",), DEG_PER_H, "deg/h", "rad/s"),
    Setting("imu.init_accel_bias_mg", ("init_accel_bias",), MG, "mg", "m/s^2"),
    # [gnss]
    Setting("gnss.lever_arm_m", ("lever_arm_gnss_b",), 1.0, "m", "m"),
    Setting("gnss.vel_sigma_mps", ("gnss_vel_sigma",), 1.0, "m/s", "m/s", True),
    Setting("gnss.max_rate_hz", ("gnss_max_rate",), 1.0, "Hz", "Hz"),
    Setting("gnss.time_offset_s", ("time_offset",), 1.0, "s", "s"),
    # [odometer]
    Setting("odometer.lever_arm_m", ("lever_arm_odo_b",), 1.0, "m", "m"),
    Setting("odometer.sigma_mps", ("odometer_sigma",), 1.0, "m/s", "m/s", True),
    Setting("odometer.nhc_sigma_lateral_mps", ("nhc_sigma_lateral",), 1.0, "m/s", "m/s", True),
    Setting("odometer.nhc_sigma_vertical_mps", ("nhc_sigma_vertical",), 1.0, "m/s", "m/s", True),
    Setting("odometer.nhc_rate_hz", ("nhc_rate",), 1.0, "Hz", "Hz"),
    Setting("odometer.max_rate_hz", ("odometer_max_rate",), 1.0, "Hz", "Hz"),
    Setting("odometer.scale_sigma", ("odometer_scale_sigma",), 1.0, "-", "-"),
    Setting("odometer.mounting_sigma_deg", ("mounting_sigma",), DEG, "deg", "rad"),
    Setting("odometer.mounting_pitch_yaw_deg", ("mounting_pitch_yaw",), DEG, "deg", "rad"),
    # [filter]
    Setting("filter.gate_probability", ("gate_probability",), 1.0, "-", "-"),
    Setting("filter.init_pos_std_m", ("init_pos_std",), 1.0, "m", "m", True),
    Setting("filter.init_vel_std_mps", ("init_vel_std",), 1.0, "m/s", "m/s", True),
    Setting("filter.init_att_std_deg", ("init_att_std",), DEG, "deg", "rad", True),
    Setting("filter.time_offset_sigma_s", ("time_offset_sigma",), 1.0, "s", "s"),
    Setting("filter.zupt_sigma_mps", ("zupt_sigma",), 1.0, "m/s", "m/s"),
    Setting("filter.zaru_sigma_dps", ("zaru_sigma",), DEG_PER_S, "deg/s", "rad/s"),
    Setting("filter.standstill_speed_mps", ("standstill_speed",), 1.0, "m/s", "m/s"),
)

#: dotted configuration key -> :class:`Setting` (deprecated spellings included, with
#: ``replaced_by`` set)
SETTINGS: dict[str, Setting] = {s.key: s for s in _TABLE}


def setting(key: str) -> Setting:
    """The :class:`Setting` of a dotted key; KeyError (listing the keys) if it has none."""
    try:
        return SETTINGS[key]
    except KeyError:
        raise KeyError(f"{key!r} is not a configuration key with a unit (known: {', '.join(SETTINGS)})") from None


def canonical_key(key: str, *, warn: bool = False) -> str:
    """The current name of ``key`` (itself unless it is a deprecated spelling); ``warn``:
    a FutureWarning naming the replacement for a deprecated one."""
    s = setting(key)
    if s.replaced_by is None:
        return key
    if warn:
        warnings.warn(f"{key} is deprecated: use {s.replaced_by} [{SETTINGS[s.replaced_by].unit}]", FutureWarning,
                      stacklevel=3)
    return s.replaced_by


def same_setting(key: str) -> tuple:
    """Every key that names the same setting as ``key``: the current name first, then its
    deprecated spellings."""
    cur = canonical_key(key)
    return (cur,) + tuple(s.key for s in _TABLE if s.replaced_by == cur)


def _scale(value, factor: float):
    if isinstance(value, (list, tuple)):
        return [float(v) * factor for v in value]
    return value * factor


def to_si(key: str, value):
    """``value`` in the unit of ``key`` -> SI (lists stay lists of floats; numbers and
    numpy arrays are multiplied)."""
    return _scale(value, setting(key).factor)


def from_si(key: str, value):
    """SI ``value`` of the fields of ``key`` -> the unit of ``key``."""
    return _scale(value, 1.0 / setting(key).factor)


def tunable_keys(*, deprecated: bool = True) -> dict:
    """Tunable key -> the FilterConfig fields it sets (one factor scales them all)."""
    return {s.key: s.fields for s in _TABLE if s.tunable and (deprecated or s.replaced_by is None)}
