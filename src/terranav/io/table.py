"""Generic CSV / Parquet tables read through a declared column mapping and units.

A :class:`TableSpec` says which column holds which field, in which unit and frame; the
reader converts to terranav's SI/NED/FRD streams at load and validates every value
(file, line -- or 1-based row for Parquet -- and column named in each
:class:`~terranav.core.exceptions.InputError`). It is a plain dataclass; the TOML
configuration builds it with :meth:`TableSpec.from_dict`, which names the bad key.

Fields per kind (``columns = {field: column}``; a column is a header name, or a 0-based
index when ``header = false``):

=========== =========================================================================
kind        fields (required in bold in the docs; alternatives separated by "|")
=========== =========================================================================
imu         t, gyro_x, gyro_y, gyro_z, accel_x, accel_y, accel_z [, week]
gnss        t; lat, lon, h | ecef_x, ecef_y, ecef_z | utm_e, utm_n, h (with ``utm_zone``,
            ``utm_south``); optional std_n, std_e, std_d
            (std_u = std_d; std_h = std_n = std_e; std_v = std_d); velocity vel_n, vel_e
            [, vel_d | vel_u] | ecef_vx, ecef_vy, ecef_vz | speed, course [, vel_d | vel_u];
            vel_std_n, vel_std_e, vel_std_d | vel_std; status; week
odometer    t, speed (a list of columns is averaged, e.g. two rear wheels) [, std, status, week]
reference   t; position as gnss; optional velocity as gnss (absent: NaN, or differentiated
            with ``velocity_from_position``); optional attitude roll, pitch, yaw |
            q_w, q_x, q_y, q_z; status; week
=========== =========================================================================

Units (``units = {field: unit}``; defaults are SI; angles have no default and must be
declared because degrees and radians are both common):

* time: s, ms, us, ns, min, h, or ``iso8601`` (text date-times; naive ones are read as
  UTC); with ``week`` mapped, ``t = week * 604800 + t`` (GPS week + seconds of week);
  then ``time_offset_s`` is added.
* angle (lat, lon, roll, pitch, yaw, course; increments gyro_*): rad, deg, mrad
* angular rate (gyro_*): rad/s, deg/s, deg/h, mrad/s, rpm
* specific force (accel_*): m/s^2, g (9.80665 m/s^2), mg, ug, cm/s^2, gal, mgal; velocity
  increments: m/s, cm/s, mm/s
* length (h, ecef_*, utm_*, std_*): m, cm, mm, km, ft; variances m^2, cm^2, mm^2 (std = sqrt)
* speed (vel_*, speed, std of odometer, vel_std_*): m/s, km/h, kn, mph, cm/s, mm/s;
  variances m^2/s^2
* quaternions: 1

Frames
------
* IMU vectors: ``axes = "frd"`` (x forward, y right, z down; default) or ``"flu"`` (x
  forward, y left, z up: KITTI, ROS ``base_link``) -- FLU is converted with
  ``(x, -y, -z)``. ``mount_rpy_deg = [roll, pitch, yaw]`` first rotates sensor-frame
  vectors into that body frame: ``v_body = Rz(yaw) Ry(pitch) Rx(roll) v_sensor`` (the ROS
  ``static_transform_publisher x y z yaw pitch roll`` of the sensor in the body frame).
  Nothing is rotated unless declared.
* Attitude (reference): ``attitude_frame = "ned_frd"`` (terranav: C_bn, z-y-x Euler
  roll/pitch/yaw, yaw clockwise from north), ``"enu_flu"`` (KITTI/OXTS and ROS: body FLU
  in ENU, yaw counter-clockwise from east; converted with ``C_bn = T R S``, see
  :mod:`terranav.io.kitti`), ``"ecef_frd"`` (quaternion rotating FRD body vectors into
  ECEF, e.g. comma2k19; ``C_bn = C_en C_be``). ``yaw_reference = "utm_grid"`` with
  ``utm_zone`` removes the meridian convergence (:func:`terranav.core.utm.meridian_convergence`,
  ellipsoidal; about ``atan(tan(lon - lon0) sin lat)``) from a heading given relative to
  UTM grid north.
* Position: geodetic (WGS-84 latitude, longitude, ellipsoidal height), ECEF, or UTM
  easting/northing of the declared ``utm_zone`` and hemisphere (``utm_south``) with the
  height ``h`` (:mod:`terranav.core.utm`, Krueger series; taken as ellipsoidal, the report
  notes it).
* Velocity: vel_n/vel_e/vel_d are NED; vel_u is up (negated); ecef_v* are rotated to NED at
  each row's position; speed + course give ``(s cos c, s sin c)``. A missing vertical
  velocity is 0 with the down sigma ``vel_sigma_down`` (declared; NMEA-style fixes).

Rows
----
``on_bad_row = "raise"`` (default): a malformed row (wrong field count, text, empty, NaN
or inf in a mapped column, value out of its plausible range) raises. ``"drop"``: it is
dropped, counted (``bad_row_dropped``) and listed. ``on_time_error = "raise"`` (default):
time that does not increase raises; ``"drop"``: exact duplicate rows
(``duplicate_dropped``) and single rows out of sequence (``out_of_sequence_dropped``, the
row whose removal leaves both neighbours in order) are dropped and listed; anything else
still raises. Rows whose ``status`` is not in ``status_valid`` are dropped and counted
(``status_rejected``). Gaps longer than ``gap_factor`` times the median step are
reported, never filled.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pandas as pd

from ..core import earth, rotation, utm
from ..core.exceptions import ConfigError, InputError
from ..core.types import GnssData, ImuData, OdometerData, Trajectory
from ._common import (EXCERPT_CHARS, ReadReport, clip, enforce_increasing, excerpt, open_regular, read_text,
                      report_gaps)
from .kitti import S_FLU_FRD, T_NED_ENU
from ..core.units import D2R, G0, GAL, HOUR, KMH, KNOT, MG, MGAL, MINUTE, MPH, RPM, UG, DEG_PER_H

KINDS = ("imu", "gnss", "odometer", "reference")

# --- units ------------------------------------------------------------------------------
#: dimension -> {unit: factor to SI}; "var" dimensions are variances (std = sqrt(v * f))
UNITS = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "min": MINUTE, "h": HOUR},
    "angle": {"rad": 1.0, "deg": D2R, "mrad": 1e-3},
    "rate": {"rad/s": 1.0, "deg/s": D2R, "deg/h": DEG_PER_H, "mrad/s": 1e-3, "rpm": RPM},
    "accel": {"m/s^2": 1.0, "g": G0, "mg": MG, "ug": UG, "cm/s^2": 1e-2, "gal": GAL, "mgal": MGAL},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "km": 1e3, "ft": 0.3048},
    "length_var": {"m^2": 1.0, "cm^2": 1e-4, "mm^2": 1e-6},
    "speed": {"m/s": 1.0, "km/h": KMH, "kn": KNOT, "mph": MPH, "cm/s": 1e-2, "mm/s": 1e-3},
    "speed_var": {"m^2/s^2": 1.0},
    "one": {"1": 1.0},
}
_ALIASES = {
    "sec": "s", "second": "s", "seconds": "s", "msec": "ms", "millisecond": "ms", "milliseconds": "ms",
    "µs": "us", "microseconds": "us", "nanoseconds": "ns", "minutes": "min", "hour": "h", "hours": "h",
    "radian": "rad", "radians": "rad", "degree": "deg", "degrees": "deg", "°": "deg",
    "rad/sec": "rad/s", "radps": "rad/s", "rad s^-1": "rad/s", "deg/sec": "deg/s", "dps": "deg/s", "°/s": "deg/s",
    "degps": "deg/s", "deg/hr": "deg/h", "°/h": "deg/h",
    "m/s2": "m/s^2", "mps2": "m/s^2", "m s^-2": "m/s^2", "m/sec^2": "m/s^2", "gal": "gal", "milli-g": "mg",
    "µg": "ug", "cm/s2": "cm/s^2",
    "meter": "m", "meters": "m", "metre": "m", "metres": "m", "feet": "ft",
    "m2": "m^2", "cm2": "cm^2", "mm2": "mm^2",
    "mps": "m/s", "m/sec": "m/s", "kmh": "km/h", "kph": "km/h", "km/hr": "km/h", "knot": "kn", "knots": "kn",
    "kt": "kn", "m2/s2": "m^2/s^2", "(m/s)^2": "m^2/s^2", "mps^2": "m^2/s^2",
    "": "1", "-": "1", "none": "1",
}
_UNIT_DIM = {u: d for d, tab in UNITS.items() for u in tab}


def normalize_unit(unit: str) -> str:
    """Canonical spelling of a unit (``"deg/sec"`` -> ``"deg/s"``); unknown units unchanged."""
    u = str(unit).strip().lower().replace("**", "^").replace("²", "^2").replace(" per ", "/")
    return _ALIASES.get(u, u)


# --- fields -----------------------------------------------------------------------------
_POS = ("lat", "lon", "h", "ecef_x", "ecef_y", "ecef_z", "utm_e", "utm_n")
_VEL = ("vel_n", "vel_e", "vel_d", "vel_u", "ecef_vx", "ecef_vy", "ecef_vz", "speed", "course")
_ATT = ("roll", "pitch", "yaw", "q_w", "q_x", "q_y", "q_z")
_STD = ("std_n", "std_e", "std_d", "std_u", "std_h", "std_v")
_VSTD = ("vel_std_n", "vel_std_e", "vel_std_d", "vel_std")
FIELDS = {
    "imu": ("t", "week", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"),
    "gnss": ("t", "week", "status") + _POS + _STD + _VEL + _VSTD,
    "odometer": ("t", "week", "status", "speed", "std"),
    "reference": ("t", "week", "status") + _POS + _VEL + _ATT,
}


def _dims(kind: str, name: str, imu_kind: str) -> tuple[str, ...]:
    """Accepted unit dimensions of a field."""
    if name == "t":
        return ("time",)
    if name in ("week", "status") or name.startswith("q_"):
        return ("one",)
    if name in ("lat", "lon", "roll", "pitch", "yaw", "course"):
        return ("angle",)
    if name.startswith("gyro_"):
        return ("rate",) if imu_kind == "rate" else ("angle",)
    if name.startswith("accel_"):
        return ("accel",) if imu_kind == "rate" else ("speed",)
    if name in ("h", "utm_e", "utm_n") or name.startswith("ecef_") and not name.startswith("ecef_v"):
        return ("length",)
    if name.startswith("std_"):
        return ("length", "length_var")
    if name == "std":            # odometer speed std
        return ("speed", "speed_var")
    if name.startswith("vel_std"):
        return ("speed", "speed_var")
    return ("speed",)            # vel_*, ecef_v*, speed


_NO_DEFAULT_UNIT = ("lat", "lon", "roll", "pitch", "yaw", "course")
_DEFAULT_UNIT = {"time": "s", "angle": "rad", "rate": "rad/s", "accel": "m/s^2", "length": "m", "speed": "m/s",
                 "one": "1"}


def _cfg_error(key: str, message: str) -> ConfigError:
    e = ConfigError(f"{key}: {message}")
    e.key = key
    return e


@dataclass
class TableSpec:
    """Column mapping, units and conventions of one CSV/Parquet table (module docstring).

    Attributes
    ----------
    kind : "imu" | "gnss" | "odometer" | "reference"
    columns : {field: column name (or 0-based index without header); odometer ``speed`` may be a list}
    units : {field: unit}
    format : "auto" (by suffix: .parquet/.pq -> parquet, else csv) | "csv" | "parquet"
    delimiter : CSV separator; "whitespace" for runs of blanks/tabs
    comment : lines starting with this (after blanks) are skipped; None: no comments
    skip_rows : physical lines skipped before the header
    header : the first (non-skipped, non-comment) line names the columns
    time_offset_s : added to the converted time (e.g. 1536097406.15 for a relative time base)
    time_base : description of the resulting time base for reports (default derived)
    imu_kind : "rate" | "increment"
    axes : "frd" | "flu" -- body axes of the IMU vectors (after ``mount_rpy_deg``)
    mount_rpy_deg : sensor -> body rotation [roll, pitch, yaw] in degrees, or None
    attitude_frame : "ned_frd" | "enu_flu" | "ecef_frd"
    yaw_reference : "true" | "utm_grid" (needs ``utm_zone``)
    utm_zone : 1..60 -- of the UTM position columns and of ``yaw_reference = "utm_grid"``
    utm_south : the UTM northings are of the southern hemisphere (false northing 10 000 km)
    std_ned : default GNSS position sigmas [m] (N, E, D) when no std columns are mapped
    vel_std_ned : default GNSS velocity sigmas [m/s] when no vel_std columns are mapped
    vel_sigma_down : down sigma [m/s] of the 0 vertical velocity used when it is not given
    speed_std : default odometer speed sigma [m/s] when no std column is mapped
    status_valid : values of the ``status`` column that are kept (numbers or text)
    velocity_from_position : reference without velocity columns: differentiate positions
    on_bad_row : "raise" | "drop"
    on_time_error : "raise" | "drop"
    gap_factor : steps longer than this times the median are reported as gaps
    name : label used in messages (default: the file name)
    """

    kind: str
    columns: dict
    units: dict = field(default_factory=dict)
    format: str = "auto"
    delimiter: str = ","
    comment: str | None = "#"
    skip_rows: int = 0
    header: bool = True
    time_offset_s: float = 0.0
    time_base: str = ""
    imu_kind: str = "rate"
    axes: str = "frd"
    mount_rpy_deg: tuple | None = None
    attitude_frame: str = "ned_frd"
    yaw_reference: str = "true"
    utm_zone: int | None = None
    utm_south: bool = False
    std_ned: tuple | None = None
    vel_std_ned: tuple | None = None
    vel_sigma_down: float | None = None
    speed_std: float | None = None
    status_valid: tuple | None = None
    velocity_from_position: bool = False
    on_bad_row: str = "raise"
    on_time_error: str = "raise"
    gap_factor: float = 1.5
    name: str = ""

    def __post_init__(self):
        self.validate()

    # -- construction and validation -------------------------------------------------------
    @classmethod
    def from_dict(cls, d: dict, where: str = "table") -> "TableSpec":
        """Build from a plain dict (e.g. a TOML ``[inputs.imu]`` table without its ``path``).
        Raises :class:`~terranav.core.exceptions.ConfigError` naming ``<where>.<key>``."""
        if not isinstance(d, dict):
            raise _cfg_error(where, f"expected a table, got {type(d).__name__}")
        names = [f.name for f in fields(cls)]
        for k in d:
            if k not in names:
                raise _cfg_error(f"{where}.{k}", f"unknown key; expected one of {', '.join(names)}")
        for k in ("kind", "columns"):
            if k not in d:
                raise _cfg_error(f"{where}.{k}", "missing (required)")
        kwargs = dict(d)
        for k in ("columns", "units"):
            if isinstance(kwargs.get(k), dict):
                kwargs[k] = dict(kwargs[k])
        try:
            return cls(**kwargs)
        except ConfigError as e:
            key = getattr(e, "key", "table")
            raise _cfg_error(where + key[len("table"):], str(e).split(": ", 1)[1]) from None

    def validate(self, where: str = "table") -> None:
        """Check every key; normalise units and tuples in place."""
        k = where

        def choice(name, options):
            v = getattr(self, name)
            if v not in options:
                raise _cfg_error(f"{k}.{name}", f"must be one of {', '.join(map(repr, options))}, got {v!r}")

        choice("kind", KINDS)
        choice("format", ("auto", "csv", "parquet"))
        choice("imu_kind", ("rate", "increment"))
        choice("axes", ("frd", "flu"))
        choice("attitude_frame", ("ned_frd", "enu_flu", "ecef_frd"))
        choice("yaw_reference", ("true", "utm_grid"))
        choice("on_bad_row", ("raise", "drop"))
        choice("on_time_error", ("raise", "drop"))
        if not isinstance(self.delimiter, str) or not self.delimiter:
            raise _cfg_error(f"{k}.delimiter", "must be a non-empty string (or 'whitespace')")
        if self.delimiter != "whitespace" and len(self.delimiter) != 1 and self.delimiter != "\\t":
            raise _cfg_error(f"{k}.delimiter", f"must be one character or 'whitespace', got {self.delimiter!r}")
        if self.delimiter == "\\t":
            self.delimiter = "\t"
        if self.comment is not None and (not isinstance(self.comment, str) or not self.comment):
            raise _cfg_error(f"{k}.comment", "must be a non-empty string or absent")
        for name in ("skip_rows",):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise _cfg_error(f"{k}.{name}", f"must be an integer >= 0, got {v!r}")
        for name in ("header", "velocity_from_position"):
            if not isinstance(getattr(self, name), bool):
                raise _cfg_error(f"{k}.{name}", f"must be true or false, got {getattr(self, name)!r}")
        for name, positive in (("time_offset_s", False), ("gap_factor", True), ("vel_sigma_down", True),
                               ("speed_std", True)):
            v = getattr(self, name)
            if v is None and name in ("vel_sigma_down", "speed_std"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
                raise _cfg_error(f"{k}.{name}", f"must be a finite{' positive' if positive else ''} number, got {v!r}")
            setattr(self, name, float(v))
        for name, n, positive in (("mount_rpy_deg", 3, False), ("std_ned", 3, True), ("vel_std_ned", 3, True)):
            v = getattr(self, name)
            if v is None:
                continue
            try:
                t = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise _cfg_error(f"{k}.{name}", f"must be a list of {n} numbers, got {v!r}") from None
            if len(t) != n or not all(math.isfinite(x) and (x > 0 or not positive) for x in t):
                raise _cfg_error(f"{k}.{name}",
                                 f"must be {n} finite{' positive' if positive else ''} numbers, got {v!r}")
            setattr(self, name, t)
        utm_columns = isinstance(self.columns, dict) and ("utm_e" in self.columns or "utm_n" in self.columns)
        if self.yaw_reference == "utm_grid" or utm_columns:
            z = self.utm_zone
            why = "yaw_reference 'utm_grid'" if self.yaw_reference == "utm_grid" else "UTM position columns"
            if isinstance(z, bool) or not isinstance(z, int) or not 1 <= z <= 60:
                raise _cfg_error(f"{k}.utm_zone", f"{why} need an integer UTM zone 1..60, got {z!r}")
        elif self.utm_zone is not None:
            raise _cfg_error(f"{k}.utm_zone", "only used with UTM position columns or yaw_reference = 'utm_grid'")
        if not isinstance(self.utm_south, bool):
            raise _cfg_error(f"{k}.utm_south", f"must be true or false, got {self.utm_south!r}")
        if self.utm_south and not utm_columns:
            raise _cfg_error(f"{k}.utm_south", "only used with UTM position columns (utm_e, utm_n)")
        if not isinstance(self.columns, dict) or not self.columns:
            raise _cfg_error(f"{k}.columns", "must be a non-empty table {field = column}")
        allowed = FIELDS[self.kind]
        for f, col in self.columns.items():
            key = f"{k}.columns.{f}"
            if f not in allowed:
                raise _cfg_error(key, f"not a field of kind {self.kind!r}; fields: {', '.join(allowed)}")
            cols = col if (isinstance(col, list) and f == "speed" and self.kind == "odometer") else [col]
            if not cols:
                raise _cfg_error(key, "empty list of columns")
            for c in cols:
                if isinstance(c, bool) or not isinstance(c, (str, int)) or (isinstance(c, str) and not c.strip()):
                    raise _cfg_error(key, f"a column is a header name or a 0-based index, got {c!r}")
                if isinstance(c, int) and (self.header or c < 0):
                    raise _cfg_error(key, "integer column indexes need header = false and must be >= 0"
                                     if c >= 0 else "column index must be >= 0")
                if isinstance(c, str) and not self.header:
                    raise _cfg_error(key, "header = false: give the 0-based column index, not a name")
        if not isinstance(self.units, dict):
            raise _cfg_error(f"{k}.units", "must be a table {field = unit}")
        units = {}
        for f, u in self.units.items():
            key = f"{k}.units.{f}"
            if f not in self.columns:
                raise _cfg_error(key, "unit given for a field that is not mapped in columns")
            if not isinstance(u, str):
                raise _cfg_error(key, f"must be a unit string, got {u!r}")
            nu = normalize_unit(u)
            dims = _dims(self.kind, f, self.imu_kind)
            if f == "t" and nu in ("iso8601", "datetime"):
                units[f] = "iso8601"
                continue
            if f == "status":
                raise _cfg_error(key, "status has no unit")
            if nu not in _UNIT_DIM:
                known = sorted(u for d in dims for u in UNITS[d])
                raise _cfg_error(key, f"unknown unit {u!r}; {f} accepts {', '.join(known)}")
            if _UNIT_DIM[nu] not in dims:
                known = sorted(u for d in dims for u in UNITS[d])
                raise _cfg_error(key, f"unit {u!r} is a {_UNIT_DIM[nu]} unit; {f} accepts {', '.join(known)}")
            units[f] = nu
        for f in self.columns:
            if f not in units and f != "status":
                if f in _NO_DEFAULT_UNIT:
                    raise _cfg_error(f"{k}.units.{f}", "required: declare 'deg' or 'rad' (no default for angles)")
                units[f] = _DEFAULT_UNIT[_dims(self.kind, f, self.imu_kind)[0]]
        self.units = units
        self._check_field_sets(k)
        if self.status_valid is not None:
            sv = self.status_valid
            if isinstance(sv, (str, int, float)):
                sv = [sv]
            if not isinstance(sv, (list, tuple)) or not sv:
                raise _cfg_error(f"{k}.status_valid", f"must be a list of accepted values, got {self.status_valid!r}")
            self.status_valid = tuple(sv)
        if "status" in self.columns and self.status_valid is None:
            raise _cfg_error(f"{k}.status_valid", "status is mapped: list the accepted status values")
        if "status" not in self.columns and self.status_valid is not None:
            raise _cfg_error(f"{k}.status_valid", "given but no status column is mapped")
        if self.mount_rpy_deg is not None and self.kind != "imu":
            raise _cfg_error(f"{k}.mount_rpy_deg", "only for kind 'imu'")

    def _check_field_sets(self, k: str) -> None:
        c = self.columns
        has = lambda *names: all(n in c for n in names)   # noqa: E731
        anyof = lambda *names: any(n in c for n in names)  # noqa: E731

        def need(cond, key, msg):
            if not cond:
                raise _cfg_error(f"{k}.columns.{key}", msg)

        need("t" in c, "t", "missing: the time column is required")
        if self.kind == "imu":
            for f in FIELDS["imu"][2:]:
                need(f in c, f, "missing (imu needs gyro_x/y/z and accel_x/y/z)")
            return
        if self.kind == "odometer":
            need("speed" in c, "speed", "missing (odometer needs speed)")
            return
        horizontal = {"lat": ("lat", "lon"), "ecef_x": ("ecef_x", "ecef_y", "ecef_z"), "utm_e": ("utm_e", "utm_n")}
        used = [k for k, fs in horizontal.items() if any(f in c for f in fs)]
        ok = (len(used) == 1 and all(f in c for f in horizontal[used[0]])
              and (used[0] == "ecef_x" or "h" in c))
        need(ok, used[0] if len(used) == 1 else "lat",
             "position: map lat, lon and h, or ecef_x, ecef_y and ecef_z, or utm_e, utm_n and h "
             "(exactly one set, complete)")
        ned = anyof("vel_n", "vel_e", "vel_d", "vel_u")
        ev = anyof("ecef_vx", "ecef_vy", "ecef_vz")
        sc = anyof("speed", "course")
        need(ned + ev + sc <= 1 or (sc and not ev and not has("vel_n") and not has("vel_e")), "vel_n",
             "velocity: map one of vel_n/vel_e[/vel_d|vel_u], ecef_vx/vy/vz, or speed/course[/vel_d|vel_u]")
        need(not ("vel_d" in c and "vel_u" in c), "vel_u", "map vel_d or vel_u, not both")
        if ned and not sc:
            need(has("vel_n", "vel_e"), "vel_n", "velocity needs vel_n and vel_e")
        if sc:
            need(has("speed", "course"), "course", "velocity from speed needs speed and course")
        if ev:
            need(has("ecef_vx", "ecef_vy", "ecef_vz"), "ecef_vx", "ECEF velocity needs ecef_vx, ecef_vy, ecef_vz")
        if self.kind == "gnss":
            std = [n for n in _STD if n in c]
            if std:
                n_ok = "std_n" in c or "std_h" in c
                e_ok = "std_e" in c or "std_h" in c
                d_ok = sum(n in c for n in ("std_d", "std_u", "std_v")) == 1
                need(n_ok and e_ok and d_ok and not ("std_h" in c and ("std_n" in c or "std_e" in c)), std[0],
                     "position sigmas: map std_n, std_e and one of std_d/std_u/std_v (or std_h for both "
                     "horizontal axes)")
                if self.std_ned is not None:
                    raise _cfg_error(f"{k}.std_ned", "std columns are mapped: the default is not used")
            vstd = [n for n in _VSTD if n in c]
            if vstd:
                per_axis = [n for n in ("vel_std_n", "vel_std_e", "vel_std_d") if n in c]
                need(("vel_std" in c and not per_axis) or (len(per_axis) == 3 and "vel_std" not in c), vstd[0],
                     "velocity sigmas: map vel_std (all axes) or vel_std_n, vel_std_e and vel_std_d")
                need(ned or ev or sc, vstd[0], "velocity sigmas without a velocity")
            vertical_missing = (ned or sc) and not anyof("vel_d", "vel_u")
            if vertical_missing:
                need(self.vel_sigma_down is not None, "vel_n",
                     "no vertical velocity column: declare vel_sigma_down (the sigma of the v_D = 0 assumed)")
        if self.kind == "reference":
            eul, quat = has("roll", "pitch", "yaw"), has("q_w", "q_x", "q_y", "q_z")
            need(not (eul and quat), "q_w", "attitude: map roll/pitch/yaw or q_w/q_x/q_y/q_z, not both")
            if anyof("roll", "pitch", "yaw") and not eul:
                need(False, "yaw", "attitude needs roll, pitch and yaw")
            if anyof("q_w", "q_x", "q_y", "q_z") and not quat:
                need(False, "q_w", "quaternion needs q_w, q_x, q_y and q_z")
            if self.attitude_frame == "ecef_frd" and eul:
                raise _cfg_error(f"{k}.attitude_frame", "'ecef_frd' is for quaternions (q_*), not Euler angles")
            if self.velocity_from_position and (ned or ev or sc):
                raise _cfg_error(f"{k}.velocity_from_position", "velocity columns are mapped")

    def file_format(self, path) -> str:
        if self.format != "auto":
            return self.format
        return "parquet" if Path(str(path)).suffix.lower() in (".parquet", ".pq") else "csv"


# --- raw column access ------------------------------------------------------------------
def _split_line(line: str, delim: str) -> list[str]:
    if delim == "whitespace":
        return line.split()
    if '"' in line:
        return next(csv.reader([line], delimiter=delim))
    return line.split(delim)


def _header_hint(header_names: list[str], spec: TableSpec) -> str:
    """The header's columns for a message -- unless none of the mapped columns is among them:
    then the line is not this table's header (another file?) and its text is not echoed."""
    mapped = {c for col in spec.columns.values() for c in (col if isinstance(col, list) else [col])}
    if not mapped & set(header_names):
        return (f"none of the mapped columns is there: the line ({len(header_names)} fields) is not this table's "
                "header (wrong file, delimiter or skip_rows?)")
    shown = ", ".join(clip(h, 40) for h in header_names[:40])
    return f"columns: {shown}" + (f", ... ({len(header_names)} in all)" if len(header_names) > 40 else "")


def _read_csv(path, spec: TableSpec, text, bad: dict):
    txt, src = read_text(path, text)
    lines = txt.splitlines()
    i = spec.skip_rows
    if i > len(lines):
        raise InputError(f"skip_rows = {spec.skip_rows} but the file has {len(lines)} lines", src, line=len(lines))

    def is_comment(s):
        return spec.comment is not None and s.lstrip().startswith(spec.comment)

    while i < len(lines) and (is_comment(lines[i]) or not lines[i].strip()):
        i += 1
    if i >= len(lines):
        raise InputError("empty file: no header or data lines", src, line=max(len(lines), 1))
    header_names = None
    if spec.header:
        header_names = [h.strip().strip('"') for h in _split_line(lines[i], spec.delimiter)]
        header_line = i + 1
        i += 1
    data_idx = []
    for j in range(i, len(lines)):
        s = lines[j]
        if is_comment(s):
            continue
        data_idx.append(j)
    while data_idx and not lines[data_idx[-1]].strip():
        data_idx.pop()
    if not data_idx:
        raise InputError("empty file: header but no data rows", src, line=i)
    ncol = len(header_names) if header_names is not None else len(_split_line(lines[data_idx[0]], spec.delimiter))
    # column indexes of the mapped fields
    col_index = {}
    labels = {}
    for f, col in spec.columns.items():
        cols = col if isinstance(col, list) else [col]
        idx = []
        for c in cols:
            if isinstance(c, int):
                if c >= ncol:
                    raise InputError(f"column index {c} but the rows have {ncol} fields", src,
                                     line=data_idx[0] + 1, field=f)
                idx.append(c)
            else:
                if header_names.count(c) > 1:
                    raise InputError(f"column {excerpt(c)} appears {header_names.count(c)} times in the header", src,
                                     line=header_line, field=c[:EXCERPT_CHARS])
                if c not in header_names:
                    raise InputError(f"no column {excerpt(c)} (mapped to {f}) in the header; "
                                     + _header_hint(header_names, spec), src, line=header_line,
                                     field=c[:EXCERPT_CHARS])
                idx.append(header_names.index(c))
        col_index[f] = idx
        labels[f] = "+".join(str(header_names[j] if header_names else j) for j in idx)
    # field counts
    delim = spec.delimiter
    quoted = '"' in txt
    good = []
    for j in data_idx:
        s = lines[j]
        if not s.strip():
            bad.setdefault(j + 1, ("empty line inside the data", None))
            continue
        if delim == "whitespace":
            n = len(s.split())
        elif quoted:
            n = len(_split_line(s, delim))
        else:
            n = s.count(delim) + 1
        if n != ncol:
            fld = (header_names[n] if header_names and n < ncol else None)
            bad.setdefault(j + 1, (f"expected {ncol} fields, found {n}" + (" (truncated line?)" if n < ncol else ""),
                                   fld))
            continue
        good.append(j)
    if not good:
        first = min(bad)
        raise InputError(bad[first][0], src, line=first, field=bad[first][1])
    body = "\n".join(lines[j] for j in good)
    sep = r"\s+" if delim == "whitespace" else delim
    text_fields = {"status"} | ({"t"} if spec.units.get("t") in ("iso8601", "datetime") else set())
    use = sorted({j for idx in col_index.values() for j in idx})
    use_text = sorted({j for f in text_fields if f in col_index for j in col_index[f]})
    use_num = [j for j in use if j not in use_text]
    raw = {}
    if use_num:
        # fast path: the C parser straight to float64; any failure or non-finite value falls
        # back to the token path below, which names the line and the reason
        try:
            df = pd.read_csv(io.StringIO(body), sep=sep, header=None, usecols=use_num, dtype=np.float64,
                             engine="c", skip_blank_lines=False, quotechar='"')
            if len(df) == len(good):
                arr = df.to_numpy(dtype=np.float64)
                if np.isfinite(arr).all():
                    raw.update({j: df[j].to_numpy(dtype=np.float64) for j in use_num})
        except (ValueError, pd.errors.ParserError):
            pass
    slow = [j for j in use if j not in raw]
    if slow:
        try:
            df = pd.read_csv(io.StringIO(body), sep=sep, header=None, usecols=slow, dtype=str,
                             keep_default_na=False, na_filter=False, engine="c", skip_blank_lines=False,
                             quotechar='"')
        except (ValueError, pd.errors.ParserError) as e:
            raise InputError(f"CSV parse error: {excerpt(e, 200)}", src) from None
        if len(df) != len(good):
            raise InputError(f"{len(good)} data lines but {len(df)} rows parsed (quoted line breaks?)", src)
        raw.update({j: df[j].to_numpy(dtype=object) for j in slow})
    line_no = np.array(good, dtype=np.int64) + 1

    def get(f):
        return [raw[j] for j in col_index[f]]

    return src, line_no, labels, get


#: decoded Parquet values may take this many times the file's size ...
PARQUET_EXPANSION = 64
#: ... or at least this many bytes (a small file of constant columns compresses very well)
PARQUET_MIN_DECODED_BYTES = 64 << 20
#: estimated decoded bytes per value: numbers (float64) and texts (a Python str each)
_PQ_NUM_BYTES, _PQ_TEXT_BYTES = 8, 64
#: nanoseconds per unit of an Arrow timestamp
_TS_NS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
_I64 = int(np.iinfo(np.int64).max)


def _parquet_budget(pf, src: str, size: int, read_cols: list[str], schema) -> None:
    """Refuse a Parquet file whose metadata declare more rows/bytes than its size can hold.

    The decoded size of the mapped columns (float64 per number, a Python string per text,
    from the row count of every row group and the column chunks' uncompressed sizes) may be
    at most ``max(PARQUET_EXPANSION * file size, PARQUET_MIN_DECODED_BYTES)``; the row groups'
    counts must add up to the file's."""
    import pyarrow as pa

    md = pf.metadata
    limit = max(PARQUET_EXPANSION * size, PARQUET_MIN_DECODED_BYTES)
    text_cols = set()
    for c in read_cols:
        t = schema.field(c).type
        if not (pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_boolean(t)
                or pa.types.is_timestamp(t)):
            text_cols.add(c)
    total_rows = 0
    need = 0
    for g in range(md.num_row_groups):
        rg = md.row_group(g)
        if rg.num_rows < 0:
            raise InputError(f"row group {g} declares {rg.num_rows} rows", src)
        total_rows += rg.num_rows
        need += rg.num_rows * sum(_PQ_TEXT_BYTES if c in text_cols else _PQ_NUM_BYTES for c in read_cols)
        for j in range(rg.num_columns):
            cc = rg.column(j)
            if cc.path_in_schema in text_cols:
                need += max(int(cc.total_uncompressed_size), 0)
    if need > limit:
        raise InputError(f"the metadata declare {md.num_rows} rows ({need} bytes decoded for the mapped columns), "
                         f"more than the limit of {limit} bytes for a file of {size} bytes "
                         f"({PARQUET_EXPANSION} x its size, at least {PARQUET_MIN_DECODED_BYTES})", src)
    if total_rows != md.num_rows:
        raise InputError(f"the row groups hold {total_rows} rows but the file declares {md.num_rows}", src)


def _read_parquet(path, spec: TableSpec):
    import pyarrow as pa
    import pyarrow.parquet as pq

    src = str(path)
    fobj, size = open_regular(path, max_bytes=None)
    try:
        try:
            pf = pq.ParquetFile(fobj)
        except (pa.ArrowInvalid, pa.ArrowException, OSError) as e:
            raise InputError(f"not a Parquet file ({excerpt(e)})", src) from None
        names = pf.schema_arrow.names
        col_names = {}
        labels = {}
        for f, col in spec.columns.items():
            cols = col if isinstance(col, list) else [col]
            out = []
            for c in cols:
                if isinstance(c, int):
                    if c >= len(names):
                        raise InputError(f"column index {c} but the file has {len(names)} columns", src, field=f)
                    c = names[c]
                if c not in names:
                    shown = ", ".join(excerpt(nm, 40) for nm in names[:50]) + (", ..." if len(names) > 50 else "")
                    raise InputError(f"no column {excerpt(c)} (mapped to {f}); columns: {shown}", src,
                                     field=str(c)[:EXCERPT_CHARS])
                out.append(c)
            col_names[f] = out
            labels[f] = "+".join(out)
        read_cols = sorted({c for cs in col_names.values() for c in cs})
        _parquet_budget(pf, src, size, read_cols, pf.schema_arrow)
        parts = []
        try:
            for g in range(pf.metadata.num_row_groups):       # one row group at a time
                part = pf.read_row_group(g, columns=read_cols)
                declared = pf.metadata.row_group(g).num_rows
                if part.num_rows != declared:
                    raise InputError(f"row group {g} holds {part.num_rows} rows, declares {declared}", src)
                parts.append(part)
            table = pa.concat_tables(parts) if parts else pf.schema_arrow.empty_table().select(read_cols)
        except (pa.ArrowException, OSError) as e:
            raise InputError(f"cannot read the Parquet file ({excerpt(e)})", src) from None
    finally:
        fobj.close()
    n = table.num_rows
    if n == 0:
        raise InputError("empty file: no rows", src, line=1)
    cache = {}

    def column(c):
        if c in cache:
            return cache[c]
        arr = table.column(c).combine_chunks()
        typ = arr.type
        if pa.types.is_timestamp(typ):
            per = _TS_NS[typ.unit]
            raw = arr.cast(pa.int64()).to_numpy(zero_copy_only=False)
            nulls = np.asarray(arr.is_null().to_numpy(zero_copy_only=False))
            out = np.empty(len(raw), dtype=object)
            for k, (x, nl) in enumerate(zip(raw, nulls)):
                if nl:
                    out[k] = ""
                elif abs(int(x)) > _I64 // per:
                    out[k] = "@out"                  # outside the int64-nanosecond years 1678..2262
                else:
                    out[k] = "@ns" + str(int(x) * per)
        elif pa.types.is_integer(typ) or pa.types.is_floating(typ) or pa.types.is_boolean(typ):
            vals = arr.cast(pa.float64()).to_numpy(zero_copy_only=False)
            out = np.asarray(vals, dtype=np.float64)
        else:
            out = np.array(["" if x is None else str(x) for x in arr.to_pylist()], dtype=object)
        cache[c] = out
        return out

    def get(f):
        return [column(c) for c in col_names[f]]

    return src, np.arange(1, n + 1, dtype=np.int64), labels, get


_NAN_WORDS = ("nan", "na", "n/a", "null", "none", "-nan", "+nan")


def _to_float(vals, f, label, line_no, bad: dict, what="not a number"):
    """Token array (object) or float array -> float64; bad rows recorded as (line -> message, field)."""
    if vals.dtype != object:
        x = np.asarray(vals, dtype=np.float64)
        nf = ~np.isfinite(x)
        for r in np.nonzero(nf)[0]:
            bad.setdefault(int(line_no[r]), ("empty (null) value" if np.isnan(x[r]) else f"non-finite value {x[r]!r}",
                                             label))
        return x
    s = pd.Series(vals).str.strip()
    x = pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64)
    nf = ~np.isfinite(x)
    for r in np.nonzero(nf)[0]:
        tok = s.iloc[r]
        if tok == "":
            msg = "empty field"
        elif tok.lower() in _NAN_WORDS or tok.lower().lstrip("+-") in ("inf", "infinity"):
            msg = f"non-finite value {tok!r}"
        else:
            msg = f"{what}: {tok[:40]!r}"
        bad.setdefault(int(line_no[r]), (msg, label))
    return x


def _to_time_iso(vals, label, line_no, bad: dict) -> np.ndarray:
    """ISO 8601 texts (or Parquet timestamps '@ns<int>') -> UNIX seconds (naive = UTC)."""
    out = np.full(len(vals), np.nan)
    s = pd.Series(vals).astype(str).str.strip()
    is_out = s == "@out"
    for r in np.nonzero(is_out.to_numpy())[0]:
        bad.setdefault(int(line_no[r]), ("time stamp outside the years 1678..2262 (int64 nanoseconds)", label))
    is_ns = s.str.startswith("@ns")
    if is_ns.any():
        ns = s[is_ns].str[3:].astype(np.int64).to_numpy()
        out[is_ns.to_numpy()] = (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000) * 1e-9
    rest = ~(is_ns.to_numpy() | is_out.to_numpy())
    if rest.any():
        dt = pd.to_datetime(s[rest], utc=True, errors="coerce", format="ISO8601")
        ok = dt.notna().to_numpy()
        ns = dt.to_numpy(dtype="datetime64[ns]").astype(np.int64)
        vals_s = (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000) * 1e-9
        idx = np.nonzero(rest)[0]
        out[idx[ok]] = vals_s[ok]
        for r in idx[~ok]:
            bad.setdefault(int(line_no[r]), (f"not an ISO 8601 date-time: {s.iloc[r][:40]!r}", label))
    return out


# --- the reader -------------------------------------------------------------------------
#: plausible SI ranges per field (after unit conversion) and the hint shown when violated
_RANGES = {
    "t": (-1e12, 1e12, "s"),
    "week": (0, 1e5, "GPS week"),
    "gyro": (-35.0, 35.0, "rad/s: up to 2000 deg/s; larger values look like deg/s declared as rad/s"),
    "accel": (-160.0, 160.0, "m/s^2: up to 16 g; larger values look like a wrong unit"),
    "lat": (-math.pi / 2, math.pi / 2, "latitude within +-90 deg; wrong unit (deg/rad)?"),
    "lon": (-math.pi, 2 * math.pi, "longitude within -180..360 deg; wrong unit (deg/rad)?"),
    "h": (-1000.0, 1e5, "m"),
    "ecef": (-7e6, 7e6, "m (ECEF)"),
    "utm_e": (-3.4e6, 4.4e6, "m (UTM easting: 500 km at the central meridian); wrong unit or column?"),
    "utm_n": (-1e4, 1e7, "m (UTM northing: 0-10000 km); wrong unit or column?"),
    "std": (0.0, 1e5, "m, must be > 0"),
    "vel": (-500.0, 500.0, "m/s; km/h declared as m/s?"),
    "speed": (-150.0, 150.0, "m/s; km/h declared as m/s?"),
    "course": (-2 * math.pi, 2 * math.pi, "within +-360 deg; wrong unit (deg/rad)?"),
    "roll": (-math.pi - 1e-6, math.pi + 1e-6, "within +-180 deg; wrong unit (deg/rad)?"),
    "pitch": (-math.pi / 2 - 1e-6, math.pi / 2 + 1e-6, "within +-90 deg; wrong unit (deg/rad)?"),
    "yaw": (-2 * math.pi - 1e-6, 2 * math.pi + 1e-6, "within +-360 deg; wrong unit (deg/rad)?"),
    "q": (-1.0 - 1e-6, 1.0 + 1e-6, "quaternion component"),
    "vstd": (0.0, 1e3, "m/s, must be > 0"),
}


def _range_key(f: str) -> str:
    for p in ("gyro", "accel", "ecef_v", "ecef", "vel_std", "std_", "vel_", "q_"):
        if f.startswith(p):
            return {"ecef_v": "vel", "vel_std": "vstd", "std_": "std", "vel_": "vel", "q_": "q"}.get(p, p)
    if f == "std":
        return "vstd"
    return f


def read_mapped(path, spec: TableSpec, *, text=None):
    """Read one table through ``spec`` -> ``(stream, ReadReport)``.

    ``stream`` is :class:`~terranav.core.types.ImuData`, :class:`~terranav.core.types.GnssData`,
    :class:`~terranav.core.types.OdometerData` or :class:`~terranav.core.types.Trajectory` by
    ``spec.kind``. ``text`` (CSV only) overrides reading ``path`` (then only its name).

    Raises
    ------
    InputError
        Naming the file, line (CSV; 1-based, header and comments counted) or row (Parquet,
        1-based), and the column.
    """
    if not isinstance(spec, TableSpec):
        raise TypeError("spec must be a TableSpec (build it with TableSpec.from_dict)")
    fmt = spec.file_format(path)
    bad: dict = {}
    if fmt == "csv":
        src, line_no, labels, get = _read_csv(path, spec, text, bad)
    else:
        if text is not None:
            raise InputError("text= is only for CSV input", str(path))
        src, line_no, labels, get = _read_parquet(path, spec)
    if spec.name:
        src = f"{spec.name} ({src})"
    parsed = set(line_no.tolist())
    report = ReadReport(source=src, n_read=len(line_no) + sum(1 for ln in bad if ln not in parsed))
    n = len(line_no)
    u = spec.units
    vals: dict[str, np.ndarray] = {}
    status = None
    for f in spec.columns:
        cols = get(f)
        lab = labels[f]
        if f == "status":
            raw = cols[0]
            status = np.array([str(x).strip() if not isinstance(x, float) else repr(x) for x in raw], dtype=object) \
                if raw.dtype == object else raw
            continue
        if f == "t" and u.get("t") == "iso8601":
            vals[f] = _to_time_iso(cols[0], lab, line_no, bad)
            continue
        arrs = [_to_float(c, f, lab, line_no, bad) for c in cols]
        x = arrs[0] if len(arrs) == 1 else np.mean(np.column_stack(arrs), axis=1)
        unit = u[f]
        dim = _UNIT_DIM[unit]
        factor = UNITS[dim][unit]
        if dim.endswith("_var"):
            neg = x < 0
            for r in np.nonzero(neg)[0]:
                bad.setdefault(int(line_no[r]), (f"negative variance {x[r]!r}", lab))
            x = np.sqrt(np.abs(x) * factor)
        else:
            x = x * factor
        vals[f] = x
    # plausibility (rows)
    for f, x in vals.items():
        key = _range_key(f)
        if key not in _RANGES:
            continue
        lo, hi, hint = _RANGES[key]
        with np.errstate(invalid="ignore"):
            outside = (x < lo) | (x > hi)
            if key in ("std", "vstd"):
                outside |= x <= 0
        for r in np.nonzero(outside)[0]:
            bad.setdefault(int(line_no[r]), (f"value {x[r]:.6g} (SI, converted from {u.get(f)!r}) outside the "
                                             f"plausible range [{lo:.6g}, {hi:.6g}] ({hint})", labels[f]))
    # bad rows: raise or drop
    keep = np.ones(n, bool)
    if bad:
        pos = {int(ln): r for r, ln in enumerate(line_no)}
        if spec.on_bad_row == "raise":
            first = min(bad)
            msg, fld = bad[first]
            raise InputError(msg, src, line=first, field=fld)
        for k, ln in enumerate(sorted(bad)):
            msg, fld = bad[ln]
            if ln in pos:
                keep[pos[ln]] = False
            if k < 20:
                report.issues.append(f"bad_row_dropped: line {ln}" + (f", column {fld}" if fld else "") + f": {msg}")
        report.counts["bad_row_dropped"] += len(bad)
        if len(bad) > 20:
            report.issues.append(f"bad_row_dropped: ... and {len(bad) - 20} more")
    if status is not None:
        ok = np.array([_status_ok(s, spec.status_valid) for s in status])
        rej = keep & ~ok
        if rej.any():
            report.add("status_rejected", f"{int(rej.sum())} rows with {labels['status']} not in "
                                          f"{list(spec.status_valid)} (first at line {int(line_no[np.argmax(rej)])}); "
                                          "dropped", n=int(rej.sum()))
        keep &= ok
    if not keep.any():
        raise InputError("no usable rows left (all rejected; see the report)", src, line=int(line_no[0]))
    line_no = line_no[keep]
    vals = {f: x[keep] for f, x in vals.items()}
    # time
    t = vals["t"]
    if "week" in vals:
        wk = vals["week"]
        if np.any(wk != np.round(wk)):
            r = int(np.argmax(wk != np.round(wk)))
            raise InputError(f"GPS week must be an integer, got {wk[r]!r}", src, line=int(line_no[r]),
                             field=labels["week"])
        t = wk * 604800.0 + t
    t = t + spec.time_offset_s
    vals["t"] = t
    t, vals, line_no = enforce_increasing(t, vals, line_no, spec.on_time_error, src, labels["t"], report)
    report.n_returned = len(t)
    report_gaps(t, report, factor=spec.gap_factor, line_of=lambda i: int(line_no[i]))
    tb = spec.time_base or _describe_time(spec)
    report.note(f"time base: {tb}")
    report.note("units: " + ", ".join(f"{f}={labels[f]} [{u.get(f, '-')}]" for f in spec.columns))
    builder = {"imu": _build_imu, "gnss": _build_gnss, "odometer": _build_odometer, "reference": _build_reference}
    stream = builder[spec.kind](t, vals, spec, src, tb, report, line_no, labels)
    return stream, report


def _status_ok(s, valid) -> bool:
    for v in valid:
        if isinstance(v, str):
            if str(s).strip() == v:
                return True
        else:
            try:
                if float(s) == float(v):
                    return True
            except (TypeError, ValueError):
                pass
    return False


def _describe_time(spec: TableSpec) -> str:
    unit = spec.units.get("t", "s")
    s = "UNIX seconds from ISO 8601 date-times (naive read as UTC)" if unit == "iso8601" else \
        f"column {spec.columns['t']!r} [{unit}]"
    if "week" in spec.columns:
        s += " + 604800 * GPS week (seconds since the GPS epoch)"
    if spec.time_offset_s:
        s += f" + {spec.time_offset_s:.6f} s (time_offset_s)"
    return s


# --- stream builders ----------------------------------------------------------------------
def _mount_matrix(rpy_deg):
    return rotation.euler_to_dcm(np.radians(np.asarray(rpy_deg, float)))


def _build_imu(t, v, spec, src, tb, report, line_no, labels):
    gyro = np.column_stack([v["gyro_x"], v["gyro_y"], v["gyro_z"]])
    accel = np.column_stack([v["accel_x"], v["accel_y"], v["accel_z"]])
    if spec.mount_rpy_deg is not None:
        R = _mount_matrix(spec.mount_rpy_deg)
        gyro = gyro @ R.T
        accel = accel @ R.T
        report.note(f"sensor vectors rotated into the body frame by mount_rpy_deg = {list(spec.mount_rpy_deg)} "
                    f"(v_body = Rz Ry Rx v_sensor, body axes {spec.axes.upper()})")
    if spec.axes == "flu":
        gyro = gyro * np.array([1.0, -1.0, -1.0])
        accel = accel * np.array([1.0, -1.0, -1.0])
        report.note("body axes FLU converted to FRD (x, -y, -z)")
    if len(t) < 2:
        raise InputError(f"need at least 2 IMU samples, got {len(t)}", src, line=int(line_no[0]))
    # magnitude checks with the location of the evidence
    if spec.imu_kind == "rate":
        fmed = float(np.median(np.linalg.norm(accel, axis=1)))
        if not 4.0 < fmed < 25.0:
            raise InputError(f"median specific force {fmed:.3g} m/s^2 after conversion: expected about 9.8 "
                             f"(declared unit {spec.units['accel_x']!r}; is it g, or increments?)", src,
                             field=labels["accel_z"])
    else:
        dt = np.diff(t)
        dt = np.concatenate([[dt[0]], dt])
        fmed = float(np.median(np.linalg.norm(accel, axis=1) / dt))
        if not 4.0 < fmed < 25.0:
            raise InputError(f"median |dv|/dt {fmed:.3g} m/s^2: not velocity increments in "
                             f"{spec.units['accel_x']!r} (rates?)", src, field=labels["accel_z"])
    report.note(f"IMU kind {spec.imu_kind}; body frame FRD")
    return ImuData(t, gyro, accel, kind=spec.imu_kind, source=src, time_base=tb)


def _position(v, spec, report):
    if "lat" in v:
        lon = np.where(v["lon"] > math.pi, v["lon"] - 2 * math.pi, v["lon"])
        return np.column_stack([v["lat"], lon, v["h"]])
    if "utm_e" in v:
        lat, lon = utm.utm_to_geodetic(v["utm_e"], v["utm_n"], spec.utm_zone, spec.utm_south)
        report.note(f"position converted from UTM zone {spec.utm_zone}{'S' if spec.utm_south else 'N'} "
                    "(WGS-84); the height column is taken as the ellipsoidal height")
        return np.column_stack([lat, lon, v["h"]])
    r_e = np.column_stack([v["ecef_x"], v["ecef_y"], v["ecef_z"]])
    rad = np.linalg.norm(r_e, axis=1)
    report.note("position converted from ECEF (WGS-84)")
    if np.any((rad < 6.2e6) | (rad > 6.5e6)):
        return None
    return earth.ecef_to_lla(r_e)


def _velocity(v, lla, spec, report):
    """NED velocity (N, 3) or None; second value: True if the vertical was not given."""
    if "vel_n" in v:
        vd = v["vel_d"] if "vel_d" in v else (-v["vel_u"] if "vel_u" in v else np.zeros(len(lla)))
        return np.column_stack([v["vel_n"], v["vel_e"], vd]), not ("vel_d" in v or "vel_u" in v)
    if "ecef_vx" in v:
        C = earth.C_en(lla[:, 0], lla[:, 1])
        return np.einsum("nij,nj->ni", C, np.column_stack([v["ecef_vx"], v["ecef_vy"], v["ecef_vz"]])), False
    if "speed" in v and "course" in v:
        s, c = v["speed"], v["course"]
        vd = v["vel_d"] if "vel_d" in v else (-v["vel_u"] if "vel_u" in v else np.zeros(len(lla)))
        report.note("velocity from speed and course over ground: v_N = s cos(course), v_E = s sin(course)")
        return np.column_stack([s * np.cos(c), s * np.sin(c), vd]), not ("vel_d" in v or "vel_u" in v)
    return None, False


def _bad_position(src, line_no, labels, spec):
    return InputError("ECEF position not on the Earth's surface (|r| outside 6200..6500 km): wrong unit or "
                      "columns?", src, line=int(line_no[0]), field=labels.get("ecef_x"))


def _build_gnss(t, v, spec, src, tb, report, line_no, labels):
    lla = _position(v, spec, report)
    if lla is None:
        raise _bad_position(src, line_no, labels, spec)
    n = len(t)
    std = None
    if "std_n" in v or "std_h" in v:
        sn = v["std_h"] if "std_h" in v else v["std_n"]
        se = v["std_h"] if "std_h" in v else v["std_e"]
        sd = v.get("std_d", v.get("std_u", v.get("std_v")))
        std = np.column_stack([sn, se, sd])
        report.note("std_ned from the file's columns" + (" (variances -> sqrt)" if any(
            _UNIT_DIM[spec.units[f]] == "length_var" for f in spec.columns if f.startswith("std_")) else ""))
    elif spec.std_ned is not None:
        std = np.tile(spec.std_ned, (n, 1)).astype(float)
        report.note(f"no accuracy column: std_ned = {list(spec.std_ned)} m from the configuration")
    else:
        report.note("no accuracy column and no std_ned: the filter's gnss_sigma_ned will be used")
    vel, vertical_missing = _velocity(v, lla, spec, report)
    vstd = None
    if vel is not None:
        if "vel_std" in v:
            vstd = np.column_stack([v["vel_std"]] * 3)
        elif "vel_std_n" in v:
            vstd = np.column_stack([v["vel_std_n"], v["vel_std_e"], v["vel_std_d"]])
        elif spec.vel_std_ned is not None:
            vstd = np.tile(spec.vel_std_ned, (n, 1)).astype(float)
        if vertical_missing:
            if vstd is None:
                raise ConfigError("velocity without a vertical component needs vel_std_ned (or vel_std columns) "
                                  "for the horizontal sigmas")
            vstd[:, 2] = spec.vel_sigma_down
            report.note(f"no vertical velocity in the file: v_D = 0 with sigma {spec.vel_sigma_down:g} m/s "
                        "(vel_sigma_down)")
    return GnssData(t, lla, std, vel, vstd, source=src, time_base=tb)


def _build_odometer(t, v, spec, src, tb, report, line_no, labels):
    std = v.get("std")
    if std is None and spec.speed_std is not None:
        std = np.full(len(t), spec.speed_std)
        report.note(f"speed std {spec.speed_std:g} m/s from the configuration (not in the file)")
    cols = spec.columns["speed"]
    if isinstance(cols, list) and len(cols) > 1:
        report.note(f"speed = mean of {', '.join(map(str, cols))}")
    return OdometerData(t, v["speed"], std, source=src, time_base=tb)


def _build_reference(t, v, spec, src, tb, report, line_no, labels):
    lla = _position(v, spec, report)
    if lla is None:
        raise _bad_position(src, line_no, labels, spec)
    n = len(t)
    vel, vertical_missing = _velocity(v, lla, spec, report)
    if vel is None:
        if spec.velocity_from_position and n >= 3:
            ne = earth.lla_to_local_ne(lla, lla[0])
            vel = np.column_stack([np.gradient(ne[:, j], t) for j in range(3)])
            report.note("velocity differentiated from the positions (central differences): not measured")
        else:
            vel = np.full((n, 3), np.nan)
            report.note("no velocity columns: v_n is NaN (velocity metrics skipped)")
    elif vertical_missing:
        report.note("no vertical velocity column: v_D = 0 assumed")
    if "roll" in v:
        rpy = np.column_stack([v["roll"], v["pitch"], v["yaw"]])
        if spec.attitude_frame == "ned_frd":
            C = rotation.euler_to_dcm(rpy)
        else:                                  # enu_flu
            C = T_NED_ENU @ rotation.euler_to_dcm(rpy) @ S_FLU_FRD
    elif "q_w" in v:
        q = np.column_stack([v["q_w"], v["q_x"], v["q_y"], v["q_z"]])
        qn = np.linalg.norm(q, axis=1)
        off = np.abs(qn - 1.0) > 1e-3
        if off.any():
            r = int(np.argmax(off))
            raise InputError(f"quaternion norm {qn[r]:.6g}, expected 1 (wrong columns or component order?)", src,
                             line=int(line_no[r]), field=labels["q_w"])
        R = rotation.quat_to_dcm(q / qn[:, None])
        if spec.attitude_frame == "ned_frd":
            C = R
        elif spec.attitude_frame == "enu_flu":
            C = T_NED_ENU @ R @ S_FLU_FRD
        else:                                  # ecef_frd: C_bn = C_en C_be
            C = np.einsum("nij,njk->nik", earth.C_en(lla[:, 0], lla[:, 1]), R)
    else:
        C = None
    if C is not None and spec.yaw_reference == "utm_grid":
        gam = utm.meridian_convergence(lla[:, 0], lla[:, 1], spec.utm_zone)
        Rz = rotation.euler_to_dcm(np.column_stack([np.zeros_like(gam), np.zeros_like(gam), -gam]))   # Rz(-gamma)
        C = T_NED_ENU @ Rz @ T_NED_ENU.T @ C
        report.note(f"heading: UTM zone {spec.utm_zone} grid north -> true north (meridian convergence "
                    f"{np.degrees(gam.mean()):.3f} deg mean)")
    if C is not None:
        rpy = rotation.dcm_to_euler(C)
        report.note(f"attitude frame {spec.attitude_frame} converted to C_bn (NED, FRD body)")
    else:
        rpy = np.full((n, 3), np.nan)
        report.note("no attitude columns: rpy is NaN (attitude metrics skipped)")
    return Trajectory(t, lla, vel, rpy, source=src, time_base=tb, extra={"line": line_no.astype(float)})


#: bytes read from the head of a CSV file by :func:`check_columns`
_HEAD_BYTES = 1 << 20


def check_columns(path, spec: TableSpec) -> None:
    """Check that every column ``spec`` maps is in the file's header (CSV: the header
    line after ``skip_rows`` and comments, from the first MiB; Parquet: the schema), without
    reading the data -- what ``terranav run --check`` verifies. Raises InputError naming the
    file, the line and the missing column (with the header's columns)."""
    src = str(path)
    if spec.file_format(path) == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        fobj, _ = open_regular(path, max_bytes=None)
        try:
            names = pq.ParquetFile(fobj).schema_arrow.names
        except (pa.ArrowException, OSError) as e:
            raise InputError(f"not a Parquet file ({excerpt(e)})", src) from None
        finally:
            fobj.close()
        line = None
    else:
        fobj, _ = open_regular(path, max_bytes=None)
        try:
            head = fobj.read(_HEAD_BYTES).decode("utf-8", "replace").lstrip("\ufeff")
        finally:
            fobj.close()
        lines = head.splitlines()
        i = spec.skip_rows
        while i < len(lines) and (not lines[i].strip() or (spec.comment is not None
                                                             and lines[i].lstrip().startswith(spec.comment))):
            i += 1
        if i >= len(lines):
            raise InputError("no header or data line in the first MiB", src, line=max(len(lines), 1))
        fields_ = [h.strip().strip('"') for h in _split_line(lines[i], spec.delimiter)]
        names = fields_ if spec.header else list(range(len(fields_)))
        line = i + 1
    for f, col in spec.columns.items():
        for c in (col if isinstance(col, list) else [col]):
            if c not in names:
                if isinstance(c, int):
                    raise InputError(f"column index {c} (mapped to {f}) but the rows have {len(names)} fields",
                                     src, line=line, field=f)
                raise InputError(f"no column {excerpt(c)} (mapped to {f}) in the header; "
                                 + _header_hint([str(n) for n in names], spec), src, line=line,
                                 field=str(c)[:EXCERPT_CHARS])
