"""The run configuration: one TOML file describes a run, validated before any work starts.

A file has these tables (every key is optional unless marked; :data:`EXAMPLE` is a
complete, commented example, printed by ``terranav config --example``)::

    [run]              name, title, mode, init, time_offset, smoother, seed, start_s, end_s
    [inputs.imu]       format, path, ...      (required unless mode = "gnss")
    [inputs.gnss]      format, path, ...      (or format = "simulate": from the reference)
    [inputs.odometer]  format, path, ...      (or format = "simulate")
    [inputs.reference] format, path, ...      (optional: metrics and error figures)
    [imu]              sensor model in datasheet units (deg/sqrt(h), m/s/sqrt(h), deg/h, mg, ppm, h)
    [gnss]             antenna lever arm, fix/velocity uncertainties
    [odometer]         lever arm, noise, non-holonomic constraints, scale factor, IMU mounting
    [filter]           loop, gating, initial uncertainties, standstill updates
    [outages]          GNSS outages (periodic schedule or explicit intervals)
    [output]           solution formats, report

Units are those of datasheets and of the key names (``_deg``, ``_m``, ``_mps``, ``_dph``,
``_mg``, ``_ppm``, ``_h``, ``_s``, ``_hz``); :meth:`RunConfig.filter_config` converts them
to the SI :class:`terranav.filter_config.FilterConfig` once, at load time.

Frames: the body frame is x forward, y right, z down (FRD). Lever arms are body-frame
vectors from the IMU to the antenna / odometer wheel / reference point [m].
``inputs.imu.rotation_deg`` rotates the sensor's axes into the body frame (roll, pitch,
yaw of the sensor frame relative to the body, z-y-x), e.g. for an IMU mounted on its side.

Errors: :func:`load_config` raises :class:`terranav.exceptions.ConfigError` with one line
naming the file, the key (``filter.gate_probability``) and what is expected.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .exceptions import ConfigError

__all__ = ["RunConfig", "load_config", "parse_config", "EXAMPLE", "MODES", "FORMATS", "config_error_message"]

MODES = ("ins", "odo", "gnss", "ins-odo", "gnss-ins", "gnss-ins-odo")
#: input formats per stream
FORMATS = {
    "imu": ("kitti", "comma2k19", "cpet", "kfgins", "table", "rosbag"),
    "gnss": ("simulate", "comma2k19", "cpet", "kfgins", "nmea", "table", "rosbag"),
    "odometer": ("simulate", "comma2k19", "table", "rosbag"),
    "reference": ("kitti", "comma2k19", "cpet", "kfgins", "table", "solution"),
}

Vec3 = tuple[float, float, float]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


def _finite(v, name):
    vals = v if isinstance(v, (tuple, list)) else [v]
    for x in vals:
        if x is not None and not math.isfinite(float(x)):
            raise ValueError(f"{name} must be finite")
    return v


class RunSection(_Model):
    """``[run]``: what to do."""

    name: str = "run"
    title: str | None = None
    mode: Literal["ins", "odo", "gnss", "ins-odo", "gnss-ins", "gnss-ins-odo"] = "gnss-ins"
    init: Literal["reference", "gnss", "self", "given", "local"] = "reference"
    #: init = "given": the initial position (the IMU's); init = "local": optional, the
    #: latitude/height then only set gravity and the Earth rate (terranav.local_start)
    init_lat_deg: float | None = Field(None, ge=-90.0, le=90.0)
    init_lon_deg: float | None = Field(None, ge=-180.0, le=360.0)
    init_height_m: float | None = Field(None, ge=-1000.0, le=10000.0)
    #: init = "given" / "local": initial heading (clockwise from north) and its 1-sigma;
    #: unset: unknown (sigma of a uniform heading, 104 deg; "local": the frame's x axis)
    init_heading_deg: float | None = Field(None, ge=-360.0, le=360.0)
    init_heading_std_deg: float | None = Field(None, gt=0.0, le=180.0)
    #: IMU latency [s] applied before the run, or "estimate" (terranav.timecal)
    time_offset: Union[float, Literal["estimate"]] = 0.0
    time_offset_search_s: tuple[float, float] = (-0.2, 0.2)
    smoother: bool = False
    seed: int = Field(0, ge=0)
    #: crop: seconds after the first IMU sample
    start_s: float | None = Field(None, ge=0)
    end_s: float | None = Field(None, gt=0)
    #: init = "gnss": speed above which the GNSS course gives the heading [m/s]
    init_min_speed_mps: float = Field(1.0, gt=0)
    #: init = "gnss": levelling window before the start [s]
    init_level_s: float = Field(1.0, gt=0)
    #: also run the thesis' baselines on the same inputs and compare them in the report:
    #: GNSS only (raw, smoothed), INS only, odometry only, INS/odometry, INS/GNSS,
    #: INS/GNSS/odometry centralized and decentralized (those the inputs allow)
    baselines: bool = False

    @field_validator("time_offset")
    @classmethod
    def _offset(cls, v):
        if isinstance(v, float) and not (math.isfinite(v) and abs(v) <= 10.0):
            raise ValueError("time_offset must be 'estimate' or a number of seconds within +-10")
        return v

    @model_validator(mode="after")
    def _span(self):
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError("run.end_s must be greater than run.start_s")
        if self.init == "given" and (self.init_lat_deg is None or self.init_lon_deg is None):
            raise ValueError("run.init = 'given' needs init_lat_deg and init_lon_deg (init = 'local' when the "
                             "absolute position is unknown)")
        for k in ("init_lat_deg", "init_lon_deg", "init_height_m", "init_heading_deg", "init_heading_std_deg"):
            v = getattr(self, k)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"run.{k} must be finite")
        return self


class InputSpec(_Model):
    """``[inputs.<stream>]``: where a stream comes from and how to read it."""

    format: str
    path: str | None = None
    #: kitti: drive folder, oxts folder or zip; others: file (relative to the config file)
    # --- imu
    rotation_deg: Vec3 | None = None
    t0_unix: Union[float, Literal["estimate"], None] = None   #: cpet IMU start time
    gyro: Literal["calibrated", "uncalibrated"] | None = None  #: comma2k19 gyro channel
    # --- reference: the clock of its velocity. "imu": the velocity shares the IMU's clock
    # (OXTS: it agrees with the accelerations at zero lag while position and attitude lead
    # them), so with run.init = "reference" the initial velocity is re-timed by the same
    # run.time_offset as the IMU (terranav.ins.nav_from_reference)
    velocity_clock: Literal["reference", "imu"] | None = None
    # --- gnss / odometer simulation from the reference
    rate_hz: float | None = Field(None, gt=0)
    sigma_h_m: float | None = Field(None, gt=0)
    sigma_v_m: float | None = Field(None, gt=0)
    scale_error: float | None = Field(None, gt=-0.5, lt=0.5)
    noise_mps: float | None = Field(None, ge=0)
    vel_sigma_mps: float | None = Field(None, gt=0)
    # --- comma2k19 odometer channel
    speed: Literal["can", "wheels"] | None = None
    # --- nmea
    sentences: list[str] | None = None
    # --- rosbag
    topic: str | None = None
    # --- table (CSV / Parquet with a column mapping; terranav.io.table.TableSpec)
    table: dict[str, Any] | None = None

    @field_validator("rotation_deg")
    @classmethod
    def _rot(cls, v):
        return _finite(v, "rotation_deg")


class InputsSection(_Model):
    imu: InputSpec | None = None
    gnss: InputSpec | None = None
    odometer: InputSpec | None = None
    reference: InputSpec | None = None


class ImuSection(_Model):
    """``[imu]``: sensor error model in datasheet units (a preset or explicit values)."""

    preset: str | None = None
    arw_deg_sqrth: float | Vec3 | None = None
    vrw_mps_sqrth: float | Vec3 | None = None
    gyro_bias_dph: float | Vec3 | None = None
    accel_bias_mg: float | Vec3 | None = None
    corr_time_h: float = Field(1.0, gt=0)
    scale_factors: bool = False
    gyro_scale_ppm: float = Field(1000.0, ge=0)
    accel_scale_ppm: float = Field(1000.0, ge=0)
    init_gyro_bias_dph: Vec3 = (0.0, 0.0, 0.0)
    init_accel_bias_mg: Vec3 = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _complete(self):
        explicit = [self.arw_deg_sqrth, self.vrw_mps_sqrth, self.gyro_bias_dph, self.accel_bias_mg]
        if self.preset is None and any(v is None for v in explicit):
            missing = [n for n, v in zip(("arw_deg_sqrth", "vrw_mps_sqrth", "gyro_bias_dph", "accel_bias_mg"),
                                         explicit) if v is None]
            raise ValueError(f"give imu.preset or all of arw_deg_sqrth, vrw_mps_sqrth, gyro_bias_dph, "
                             f"accel_bias_mg (missing: {', '.join(missing)})")
        if self.preset is not None and any(v is not None for v in explicit):
            raise ValueError("give either imu.preset or explicit noise values, not both")
        if self.preset is not None:
            from .imu import IMU_PRESETS
            if self.preset.strip().lower() not in IMU_PRESETS:
                raise ValueError(f"unknown preset {self.preset!r}; expected one of {', '.join(sorted(IMU_PRESETS))}")
        for v in explicit:
            if v is not None:
                vals = v if isinstance(v, tuple) else (v,)
                if any(not (math.isfinite(x) and x >= 0) for x in vals):
                    raise ValueError("noise values must be finite and >= 0")
        return self


class GnssSection(_Model):
    """``[gnss]``: antenna and fix uncertainties (filter side)."""

    lever_arm_m: Vec3 = (0.0, 0.0, 0.0)
    #: used when the input carries no accuracy (and for the default of readers without one)
    sigma_h_m: float | None = Field(None, gt=0)
    sigma_v_m: float | None = Field(None, gt=0)
    use_velocity: bool = True
    vel_sigma_mps: float = Field(0.1, gt=0)


class OdometerSection(_Model):
    """``[odometer]``: odometer and vehicle-motion constraints (filter side)."""

    lever_arm_m: Vec3 = (0.0, 0.0, 0.0)
    sigma_mps: float = Field(0.1, gt=0)
    nhc: bool = True
    nhc_sigma_lateral_mps: float = Field(0.5, gt=0)
    nhc_sigma_vertical_mps: float = Field(0.2, gt=0)
    nhc_rate_hz: float = Field(10.0, gt=0)
    #: average the odometer into blocks of at most this rate [Hz] (CAN speeds at 50-100 Hz
    #: are not independent samples: their errors are correlated over ~0.1 s)
    max_rate_hz: float | None = Field(None, gt=0, le=1000.0)
    #: also apply the constraints (at nhc_rate_hz) in modes without an odometer
    nhc_without_odometer: bool = False
    estimate_scale: bool = True
    scale_sigma: float = Field(0.02, gt=0)
    estimate_mounting: bool = True
    mounting_pitch_yaw_deg: tuple[float, float] = (0.0, 0.0)
    mounting_sigma_deg: float = Field(2.0, gt=0)


class FilterSection(_Model):
    """``[filter]``: the estimator."""

    closed_loop: bool = True
    cov_every: int = Field(1, ge=1)
    gate_probability: float = Field(0.9999, gt=0.5, le=1.0)
    force_first: int = Field(3, ge=0)
    init_pos_std_m: Vec3 = (1.0, 1.0, 2.0)
    init_vel_std_mps: Vec3 = (0.1, 0.1, 0.1)
    init_att_std_deg: Vec3 = (0.5, 0.5, 2.0)
    estimate_time_offset: bool = False
    time_offset_sigma_s: float = Field(0.1, gt=0)
    zupt: bool = True
    zupt_sigma_mps: float = Field(0.02, gt=0)
    zaru_sigma_dps: float = Field(0.5, gt=0)
    standstill_speed_mps: float = Field(0.05, ge=0)


class OutagesSection(_Model):
    """``[outages]``: GNSS outages, periodic (``every_s``, ``length_s``, ``first_s``) or
    explicit ``intervals = [[start_s, length_s], ...]`` (seconds after the first IMU sample)."""

    every_s: float | None = Field(None, gt=0)
    length_s: float | None = Field(None, gt=0)
    first_s: float | None = Field(None, ge=0)
    intervals: list[tuple[float, float]] | None = None

    @model_validator(mode="after")
    def _one_kind(self):
        periodic = any(v is not None for v in (self.every_s, self.length_s, self.first_s))
        if periodic and self.intervals is not None:
            raise ValueError("give either every_s/length_s/first_s or intervals, not both")
        if periodic and self.length_s is None:
            raise ValueError("outages.length_s is required for a periodic schedule")
        for s, length in self.intervals or []:
            if not (s >= 0 and length > 0):
                raise ValueError("each outage interval is [start_s >= 0, length_s > 0]")
        return self

    def spec(self):
        """As accepted by :func:`terranav.kitti_experiment.resolve_outages`."""
        if self.intervals is not None:
            return [tuple(p) for p in self.intervals]
        if self.length_s is None:
            return None
        d = {"length": self.length_s}
        if self.every_s is not None:
            d["every"] = self.every_s
        if self.first_s is not None:
            d["first"] = self.first_s
        return d


class OutputSection(_Model):
    """``[output]``: what to write into the output folder."""

    formats: list[Literal["csv", "parquet", "kml", "geojson"]] = ["csv"]
    report: bool = True
    smoothed: bool = True   #: write solution_smoothed.csv when the smoother ran


class RunConfig(_Model):
    """A validated run configuration (datasheet units; see the module docstring)."""

    run: RunSection = Field(default_factory=RunSection)
    inputs: InputsSection = Field(default_factory=InputsSection)
    imu: ImuSection | None = None
    gnss: GnssSection = Field(default_factory=GnssSection)
    odometer: OdometerSection = Field(default_factory=OdometerSection)
    filter: FilterSection = Field(default_factory=FilterSection)
    outages: OutagesSection = Field(default_factory=OutagesSection)
    output: OutputSection = Field(default_factory=OutputSection)
    #: folder against which relative input paths are resolved (the config file's folder)
    base_dir: str = "."

    @model_validator(mode="after")
    def _consistent(self):
        mode = self.run.mode
        inp = self.inputs
        needs_imu = mode != "gnss"
        needs_gnss = mode.startswith("gnss")
        needs_odo = mode in ("odo", "ins-odo", "gnss-ins-odo")
        if needs_imu and inp.imu is None:
            raise ValueError(f"mode '{mode}' needs [inputs.imu]")
        if needs_imu and self.imu is None:
            raise ValueError(f"mode '{mode}' needs the [imu] sensor model (preset or datasheet values)")
        if needs_gnss and inp.gnss is None:
            raise ValueError(f"mode '{mode}' needs [inputs.gnss]")
        if needs_odo and inp.odometer is None:
            raise ValueError(f"mode '{mode}' needs [inputs.odometer]")
        for stream in ("imu", "gnss", "odometer", "reference"):
            spec = getattr(inp, stream)
            if spec is None:
                continue
            if spec.format not in FORMATS[stream]:
                raise ValueError(f"inputs.{stream}.format: expected one of {', '.join(FORMATS[stream])}, "
                                 f"got {spec.format!r}")
            if spec.velocity_clock is not None and stream != "reference":
                raise ValueError(f"inputs.{stream}.velocity_clock: only [inputs.reference] has a velocity clock")
            if spec.format == "simulate":
                if inp.reference is None:
                    raise ValueError(f"inputs.{stream}.format = 'simulate' needs [inputs.reference]")
            elif spec.path is None:
                raise ValueError(f"inputs.{stream}.path is required for format '{spec.format}'")
            if spec.format == "table" and spec.table is None:
                raise ValueError(f"inputs.{stream}.table (the column mapping) is required for format 'table'")
            if spec.format == "rosbag" and spec.topic is None:
                raise ValueError(f"inputs.{stream}.topic is required for format 'rosbag'")
        if self.run.init == "reference" and mode != "gnss" and inp.reference is None:
            raise ValueError("run.init = 'reference' needs [inputs.reference] (or use init = 'gnss')")
        if self.run.init == "gnss" and mode != "gnss" and inp.gnss is None:
            raise ValueError("run.init = 'gnss' needs [inputs.gnss]")
        if self.run.time_offset == "estimate" and inp.gnss is None and inp.odometer is None:
            raise ValueError("run.time_offset = 'estimate' needs an aiding stream ([inputs.gnss] or "
                             "[inputs.odometer])")
        return self

    # ------------------------------------------------------------------ conversion
    def path_of(self, stream: str) -> Path | None:
        """Absolute path of an input (relative paths are relative to the config file)."""
        spec = getattr(self.inputs, stream)
        if spec is None or spec.path is None:
            return None
        p = Path(spec.path).expanduser()
        return p if p.is_absolute() else (Path(self.base_dir) / p)

    def imu_noise(self):
        """:class:`terranav.filter_config.ImuNoise` in SI from the [imu] section."""
        from .filter_config import ImuNoise
        from .imu import filter_noise, get_preset

        s = self.imu
        if s is None:
            return ImuNoise()
        if s.preset is not None:
            return filter_noise(get_preset(s.preset), scale_factors=s.scale_factors)
        return ImuNoise.from_datasheet(arw_deg_sqrth=s.arw_deg_sqrth, vrw_mps_sqrth=s.vrw_mps_sqrth,
                                       gyro_bias_dph=s.gyro_bias_dph, accel_bias_mg=s.accel_bias_mg,
                                       gyro_scale_ppm=s.gyro_scale_ppm, accel_scale_ppm=s.accel_scale_ppm,
                                       corr_time_h=s.corr_time_h)

    def filter_config(self):
        """The SI :class:`terranav.filter_config.FilterConfig` of this run."""
        from .filter_config import D2R, FilterConfig

        f, g, o, r = self.filter, self.gnss, self.odometer, self.run
        mode = r.mode
        odo = mode in ("ins-odo", "gnss-ins-odo")
        sh = g.sigma_h_m if g.sigma_h_m is not None else 3.0
        sv = g.sigma_v_m if g.sigma_v_m is not None else 5.0
        s_imu = self.imu
        return FilterConfig(
            noise=self.imu_noise(),
            scale_factors=bool(s_imu.scale_factors) if s_imu else False,
            estimate_time_offset=f.estimate_time_offset, time_offset_sigma=f.time_offset_sigma_s,
            closed_loop=f.closed_loop, cov_every=f.cov_every, smoother=r.smoother,
            gate_probability=f.gate_probability, force_first=f.force_first,
            lever_arm_gnss_b=np.array(g.lever_arm_m, float), lever_arm_odo_b=np.array(o.lever_arm_m, float),
            init_pos_std=np.array(f.init_pos_std_m, float), init_vel_std=np.array(f.init_vel_std_mps, float),
            init_att_std=np.radians(np.array(f.init_att_std_deg, float)),
            init_gyro_bias=np.array(s_imu.init_gyro_bias_dph if s_imu else (0, 0, 0), float) * D2R / 3600.0,
            init_accel_bias=np.array(s_imu.init_accel_bias_mg if s_imu else (0, 0, 0), float) * 9.80665e-3,
            gnss_sigma_ned=np.array([sh, sh, sv], float), gnss_vel_sigma=g.vel_sigma_mps,
            use_gnss_velocity=g.use_velocity,
            odometer_sigma=o.sigma_mps, nhc_sigma_lateral=o.nhc_sigma_lateral_mps,
            nhc_sigma_vertical=o.nhc_sigma_vertical_mps, nhc_rate=o.nhc_rate_hz,
            odometer_max_rate=o.max_rate_hz if odo else None,
            use_nhc=bool(o.nhc and (odo or (o.nhc_without_odometer and mode in ("ins", "gnss-ins")))), estimate_odometer_scale=bool(odo and o.estimate_scale),
            odometer_scale_sigma=o.scale_sigma, estimate_mounting=bool(odo and o.estimate_mounting),
            mounting_sigma=o.mounting_sigma_deg * D2R,
            mounting_pitch_yaw=np.radians(np.array(o.mounting_pitch_yaw_deg, float)),
            zupt=f.zupt, zupt_sigma=f.zupt_sigma_mps, zaru_sigma=f.zaru_sigma_dps * D2R,
            standstill_speed=f.standstill_speed_mps)


# ---------------------------------------------------------------------- loading
def config_error_message(exc: ValidationError, source: str = "config") -> str:
    """One line: the first validation error with its dotted key and what is expected."""
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err.get("loc", ()) if not isinstance(p, int) or True)
    typ = err.get("type", "")
    msg = err.get("msg", "invalid value")
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if typ == "extra_forbidden":
        parent = err["loc"][:-1]
        allowed = _allowed_keys(parent)
        msg = "unknown key" + (f" (expected one of: {', '.join(allowed)})" if allowed else "")
    elif typ == "missing":
        msg = "required key missing"
    elif typ in ("literal_error",):
        msg = msg.replace("Input should be", "expected")
    elif "input" in err and typ not in ("value_error", "assertion_error"):
        msg = f"{msg.replace('Input should be', 'expected')}, got {err['input']!r}"
    more = len(exc.errors()) - 1
    tail = f" (and {more} more error{'s' if more > 1 else ''})" if more > 0 else ""
    where = f"key '{loc}': " if loc else ""
    return f"{source}: {where}{msg}{tail}"


def _allowed_keys(parent) -> list[str]:
    model = RunConfig
    for p in parent:
        field = model.model_fields.get(str(p))
        if field is None:
            return []
        ann = field.annotation
        sub = _model_of(ann)
        if sub is None:
            return []
        model = sub
    return [k for k in model.model_fields if k != "base_dir"]


def _model_of(ann):
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in getattr(ann, "__args__", ()) or ():
        m = _model_of(a)
        if m is not None:
            return m
    return None


def parse_config(data: dict, base_dir=".", source: str = "config") -> RunConfig:
    """Validate a configuration dict (as read from TOML)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a TOML table at the top level")
    if "base_dir" in data:
        raise ConfigError(f"{source}: key 'base_dir': unknown key (paths are relative to the config file)")
    try:
        return RunConfig.model_validate({**data, "base_dir": str(base_dir)})
    except ValidationError as exc:
        raise ConfigError(config_error_message(exc, source)) from None


def load_config(path) -> RunConfig:
    """Read and validate a TOML run configuration; relative input paths are resolved
    against the file's folder. Raises :class:`ConfigError` (one line) on any problem."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: configuration file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, expected a TOML file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a UTF-8 text file") from None
    if not text.strip():
        raise ConfigError(f"{p}: empty configuration file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_config(data, base_dir=p.resolve().parent, source=str(p))


EXAMPLE = '''\
# terranav run configuration (TOML). Every key is optional unless marked "required".
# Units are in the key names: _deg, _m, _mps, _s, _hz, _dph (deg/h), _mg (milli-g),
# _ppm, _h (hours), arw_deg_sqrth (deg/sqrt(h)), vrw_mps_sqrth (m/s/sqrt(h)).
# Body frame: x forward, y right, z down (FRD). Relative paths are relative to this file.
# Check a file without running it:  terranav run --check this.toml

[run]
name = "kitti-0042"                 # label of the run
title = "KITTI 2011_10_03_drive_0042: GNSS/INS/odometry"
mode = "gnss-ins-odo"               # ins | odo | gnss | ins-odo | gnss-ins | gnss-ins-odo
init = "reference"                  # reference (state of the reference at the first IMU
                                    # epoch) | gnss (GNSS position/course, levelled IMU) | self
time_offset = 0.0                   # IMU latency [s] (positive: IMU lags), or "estimate"
smoother = true                     # also run the RTS smoother
baselines = false                   # also run the thesis' baselines (GNSS only raw/smoothed, INS only,
                                    # odometry only, INS/odometry, INS/GNSS, INS/GNSS/odometry centralized
                                    # and decentralized) on the same inputs; compared in the report
seed = 0                            # seed of simulated measurements
# start_s = 0.0                     # crop: seconds after the first IMU sample
# end_s = 120.0

[inputs.imu]                        # required unless mode = "gnss"
format = "kitti"                    # kitti | comma2k19 | cpet | kfgins | table | rosbag
path = "../../shared/data/kitti_raw_2011_10_03_drive_0042_extract"
# rotation_deg = [0, 0, 0]          # sensor axes -> body: roll, pitch, yaw of the sensor [deg]

[inputs.reference]                  # optional: enables metrics.json and the error figures
format = "kitti"                    # kitti | comma2k19 | cpet | kfgins | table | solution
path = "../../shared/data/kitti_raw_2011_10_03_drive_0042_extract"
velocity_clock = "imu"              # reference | imu: the reference velocity runs on the IMU's clock
                                    # (OXTS), so init = "reference" re-times it with time_offset

[inputs.gnss]
format = "simulate"                 # simulate (from the reference) | comma2k19 | cpet | kfgins |
                                    # nmea | table | rosbag
rate_hz = 1.0                       # simulate: fix rate
sigma_h_m = 3.0                     # simulate: 1 sigma per horizontal axis
sigma_v_m = 5.0                     # simulate: 1 sigma vertical

[inputs.odometer]
format = "simulate"                 # simulate | comma2k19 | table | rosbag
rate_hz = 10.0
scale_error = 0.005                 # +0.5 %
noise_mps = 0.05

[imu]                               # sensor model: a preset or all four noise values
arw_deg_sqrth = 0.3                 # angle random walk
vrw_mps_sqrth = 0.05                # velocity random walk
gyro_bias_dph = 5.0                 # gyro bias (1 sigma, Gauss-Markov)
accel_bias_mg = 2.0                 # accelerometer bias (1 sigma)
corr_time_h = 1.0                   # bias correlation time
# preset = "mems"                   # instead: navigation | tactical | mems | crossbow_imu440ca |
                                    # oxts_rt3003 | l3g4200d_lsm303dlm
scale_factors = false               # 21-state filter with gyro/accel scale factors
# gyro_scale_ppm = 1000.0
# accel_scale_ppm = 1000.0

[gnss]
lever_arm_m = [0.0, 0.0, 0.0]       # IMU -> antenna, body frame (FRD) [m]
sigma_h_m = 3.0                     # used when the input has no accuracy
sigma_v_m = 5.0
use_velocity = true                 # use GNSS velocity when the input has it
vel_sigma_mps = 0.1

[odometer]
lever_arm_m = [0.0, 0.0, 0.0]       # IMU -> measuring wheel, body frame [m]
sigma_mps = 0.1                     # odometer speed noise (1 sigma)
nhc = true                          # non-holonomic constraints (no lateral/vertical velocity)
nhc_sigma_lateral_mps = 0.5
nhc_sigma_vertical_mps = 0.2
# max_rate_hz = 10.0                # average the odometer into blocks of at most this rate
nhc_without_odometer = false        # also constrain in modes without an odometer (ins, gnss-ins)
estimate_scale = true               # odometer scale-factor state
scale_sigma = 0.02
estimate_mounting = true            # IMU-to-vehicle mounting pitch/yaw states
mounting_pitch_yaw_deg = [0.0, 0.0]
mounting_sigma_deg = 2.0

[filter]
closed_loop = true                  # feed estimated errors back (false: open loop)
cov_every = 1                       # propagate the covariance every N IMU samples
gate_probability = 0.9999           # chi-square innovation gate (1.0: no gating)
init_pos_std_m = [0.1, 0.1, 0.1]
init_vel_std_mps = [0.05, 0.05, 0.05]
init_att_std_deg = [0.1, 0.1, 0.3]
estimate_time_offset = false        # filter state for the aiding-vs-IMU time offset
zupt = true                         # zero-velocity updates at standstill (odometer)

[outages]                           # GNSS outages, seconds after the first IMU sample
every_s = 180.0                     # periodic: every_s, length_s, first_s
length_s = 60.0
first_s = 30.0
# intervals = [[30.0, 60.0]]        # or explicit [start_s, length_s] pairs

[output]
formats = ["csv", "kml"]            # csv (solution.csv) | parquet | kml | geojson
report = true                       # report.html and the figures as PNG
smoothed = true                     # also solution_smoothed.csv when the smoother ran
'''
