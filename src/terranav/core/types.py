"""Typed sensor streams and navigation time series (plain arrays, validated once).

All arrays are float64, SI units, radians; vectors are shape (N, 3). Every stream
carries the name of its source so that validation errors can point at it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .exceptions import InputError
from .timebase import as_seconds

IMU_KINDS = ("rate", "increment")


def _f64(a, shape_tail, name, source):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != tuple(shape_tail):
        raise InputError(f"expected shape (N{''.join(', ' + str(s) for s in shape_tail)}), got {a.shape}",
                         source, field=name)
    return a


def _time(obj) -> None:
    """Convert ``obj.t`` to float64 seconds (datetime64 / pandas time handled, numbers that
    are evidently not seconds refused) and fill an empty ``time_base`` from it."""
    t, tb = as_seconds(obj.t, "time", obj.source)
    obj.t = _f64(t, (), "time", obj.source)
    if tb and not obj.time_base:
        obj.time_base = tb


def check_finite(a, name, source=None, row_offset=1):
    """Raise :class:`InputError` naming the first row with a NaN or inf in ``a``."""
    bad = ~np.isfinite(a)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise InputError(f"non-finite value {a.reshape(len(a), -1)[row]}", source, line=row + row_offset,
                         field=name)


def check_time(t, name="time", source=None, strictly=True, row_offset=1):
    """Raise :class:`InputError` at the first non-increasing time stamp."""
    check_finite(t, name, source, row_offset)
    d = np.diff(t)
    bad = d <= 0 if strictly else d < 0
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise InputError(f"time not increasing: {t[i - 1]!r} then {t[i]!r}", source, line=i + row_offset,
                         field=name)


@dataclass
class ImuData:
    """IMU samples in the body frame b (x forward, y right, z down).

    ``kind == "rate"``: ``gyro`` is the angular rate w_ib^b [rad/s] and ``accel`` the
    specific force f^b [m/s^2] sampled at ``t``. ``kind == "increment"``: ``gyro`` is the
    angle increment and ``accel`` the velocity increment over (t[k-1], t[k]] [rad, m/s].
    """

    t: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    kind: str = "rate"
    source: str = "imu"
    time_base: str = ""

    def __post_init__(self):
        if self.kind not in IMU_KINDS:
            raise InputError(f"IMU kind must be one of {IMU_KINDS}, got {self.kind!r}", self.source, field="kind")
        _time(self)
        self.gyro = _f64(self.gyro, (3,), "gyro", self.source)
        self.accel = _f64(self.accel, (3,), "accel", self.source)
        n = len(self.t)
        if len(self.gyro) != n or len(self.accel) != n:
            raise InputError(f"time ({n}), gyro ({len(self.gyro)}) and accel ({len(self.accel)}) lengths differ",
                             self.source)
        if n < 2:
            raise InputError(f"need at least 2 IMU samples, got {n}", self.source)
        check_time(self.t, "time", self.source)
        check_finite(self.gyro, "gyro", self.source)
        check_finite(self.accel, "accel", self.source)
        self._check_units()

    def _check_units(self):
        """Detect degrees for radians, g for m/s^2, and rates given as increments (or the
        reverse) from the data's magnitudes; a land vehicle's median specific force is ~9.8."""
        dt = np.diff(self.t)
        dtm = float(np.median(dt))
        if self.kind == "rate":
            w = np.abs(self.gyro)
            f = np.linalg.norm(self.accel, axis=1)
        else:
            dtk = np.r_[dt[0], dt][:, None]
            w = np.abs(self.gyro) / dtk
            f = np.linalg.norm(self.accel, axis=1) / dtk[:, 0]
        gmax = float(np.max(w))
        if gmax > 35.0:  # 2000 deg/s is 34.9 rad/s: larger values are degrees
            row = int(np.argmax(w.max(axis=1)))
            raise InputError(f"angular rate up to {gmax:.1f} rad/s: looks like "
                             + ("deg/s, expected rad/s" if self.kind == "rate" else
                                "degree increments, expected rad"), self.source, line=row + 1, field="gyro")
        fmed = float(np.median(f))
        if fmed < 4.0 or fmed > 25.0:
            what = ("m/s^2 (about 9.8 on a land vehicle; is it in g, or increments?)" if self.kind == "rate"
                    else f"velocity increments (|dv|/dt about 9.8 m/s^2 with dt = {dtm:.4g} s): not a velocity "
                    "increment -- are these rates?")
            raise InputError(f"median specific force {fmed:.3g}: expected {what}", self.source, field="accel")

    def __len__(self):
        return len(self.t)

    @property
    def dt_median(self) -> float:
        return float(np.median(np.diff(self.t)))

    @classmethod
    def from_dataframe(cls, df, columns=None, units=None, *, time=None, kind="rate", source="DataFrame",
                       time_base="") -> "ImuData":
        """IMU samples from a pandas DataFrame (:func:`terranav.io.dataframes.imu_from_dataframe`)."""
        from ..io.dataframes import imu_from_dataframe

        return imu_from_dataframe(df, columns, units, time=time, kind=kind, source=source, time_base=time_base)

    def slice_time(self, t0=-np.inf, t1=np.inf) -> "ImuData":
        m = (self.t >= t0) & (self.t <= t1)
        return ImuData(self.t[m], self.gyro[m], self.accel[m], self.kind, self.source, self.time_base)


@dataclass
class GnssData:
    """GNSS fixes of the antenna: ``lla`` [rad, rad, m]; optional ``std_ned`` (1 sigma, m),
    ``vel_n`` [m/s] NED and ``vel_std`` (1 sigma, m/s)."""

    t: np.ndarray
    lla: np.ndarray
    std_ned: np.ndarray | None = None
    vel_n: np.ndarray | None = None
    vel_std: np.ndarray | None = None
    source: str = "gnss"
    time_base: str = ""
    simulated: bool = False

    def __post_init__(self):
        _time(self)
        self.lla = _f64(self.lla, (3,), "lla", self.source)
        check_time(self.t, "time", self.source)
        check_finite(self.lla, "lla", self.source)
        if np.any(np.abs(self.lla[:, 0]) > np.pi / 2 + 1e-12):
            raise InputError("latitude outside +-90 deg (degrees given where radians are expected?)",
                             self.source, field="lat")
        for name in ("std_ned", "vel_n", "vel_std"):
            v = getattr(self, name)
            if v is not None:
                v = _f64(v, (3,), name, self.source)
                if len(v) != len(self.t):
                    raise InputError(f"{name} has {len(v)} rows, time has {len(self.t)}", self.source, field=name)
                setattr(self, name, v)
        if self.std_ned is not None and np.any(~(self.std_ned > 0)):
            row = int(np.argmax(~(self.std_ned > 0).all(axis=1)))
            raise InputError("standard deviation must be positive", self.source, line=row + 1, field="std_ned")

    def __len__(self):
        return len(self.t)

    @classmethod
    def from_dataframe(cls, df, columns=None, units=None, *, time=None, source="DataFrame",
                       time_base="") -> "GnssData":
        """GNSS fixes from a pandas DataFrame (:func:`terranav.io.dataframes.gnss_from_dataframe`)."""
        from ..io.dataframes import gnss_from_dataframe

        return gnss_from_dataframe(df, columns, units, time=time, source=source, time_base=time_base)


@dataclass
class OdometerData:
    """Forward vehicle speed [m/s] (signed) at ``t``; optional 1-sigma ``std``."""

    t: np.ndarray
    speed: np.ndarray
    std: np.ndarray | None = None
    source: str = "odometer"
    time_base: str = ""
    simulated: bool = False

    def __post_init__(self):
        _time(self)
        self.speed = _f64(self.speed, (), "speed", self.source)
        check_time(self.t, "time", self.source)
        check_finite(self.speed, "speed", self.source)

    def __len__(self):
        return len(self.t)

    @classmethod
    def from_dataframe(cls, df, columns=None, units=None, *, time=None, source="DataFrame",
                       time_base="") -> "OdometerData":
        """Wheel speeds from a pandas DataFrame (:func:`terranav.io.dataframes.odometer_from_dataframe`)."""
        from ..io.dataframes import odometer_from_dataframe

        return odometer_from_dataframe(df, columns, units, time=time, source=source, time_base=time_base)


@dataclass
class Trajectory:
    """A navigation solution or reference: IMU position ``lla`` [rad, rad, m], velocity
    ``v_n`` [m/s] (NED), attitude ``rpy`` [rad] (C_bn = Rz Ry Rx) at times ``t``.
    Optional: ``std`` dict of 1-sigma arrays, ``extra`` dict of further columns."""

    t: np.ndarray
    lla: np.ndarray
    v_n: np.ndarray
    rpy: np.ndarray
    source: str = "trajectory"
    time_base: str = ""
    std: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        _time(self)
        self.lla = _f64(self.lla, (3,), "lla", self.source)
        self.v_n = _f64(self.v_n, (3,), "v_n", self.source)
        self.rpy = _f64(self.rpy, (3,), "rpy", self.source)
        n = len(self.t)
        for name in ("lla", "v_n", "rpy"):
            if len(getattr(self, name)) != n:
                raise InputError(f"{name} has {len(getattr(self, name))} rows, time has {n}", self.source,
                                 field=name)

    def __len__(self):
        return len(self.t)

    def to_dataframe(self, include_extra: bool = True):
        """The trajectory as a pandas DataFrame (:func:`terranav.io.dataframes.trajectory_to_dataframe`):
        the solution file's columns (degrees, sigmas), indexed by a UTC ``DatetimeIndex``
        when the time base is UNIX time (with GPS week / seconds of week columns), else by
        ``time_s``."""
        from ..io.dataframes import trajectory_to_dataframe

        return trajectory_to_dataframe(self, include_extra=include_extra)

    def slice(self, mask_or_slice) -> "Trajectory":
        return Trajectory(self.t[mask_or_slice], self.lla[mask_or_slice], self.v_n[mask_or_slice],
                          self.rpy[mask_or_slice], self.source, self.time_base,
                          {k: v[mask_or_slice] for k, v in self.std.items()},
                          {k: v[mask_or_slice] for k, v in self.extra.items()})
