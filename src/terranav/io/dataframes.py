"""pandas in and out: sensor streams from DataFrames, trajectories to DataFrames.

In: :func:`imu_from_dataframe`, :func:`gnss_from_dataframe`, :func:`odometer_from_dataframe`
(also as ``ImuData.from_dataframe`` etc.). A column mapping ``{field: column}`` and units
``{field: unit}`` say what the columns hold, with the unit names of the table reader
(:data:`terranav.io.table.UNITS`: ``deg/s``, ``g``, ``mg``, ``km/h``, ...). Time comes from
a ``DatetimeIndex`` (or a datetime64 column: UTC, nanoseconds kept), or from a numeric
column in the unit given for ``time`` (seconds by default); numbers that cannot be seconds
(UNIX nanoseconds taken for seconds) are refused with the unit they look like.

Out: :func:`trajectory_to_dataframe` (``Trajectory.to_dataframe()``,
``Solution.to_dataframe()``): the columns of ``solution.csv`` (degrees, NED velocity,
sigmas), indexed by a UTC ``DatetimeIndex`` named ``time_utc`` (whole microseconds) when the time base is UNIX
time, with ``gps_week`` and ``gps_tow_s`` columns (leap seconds applied); otherwise indexed
by ``time_s``.
"""

from __future__ import annotations

import numpy as np

from ..core.exceptions import InputError
from ..core.timebase import as_seconds, is_unix_utc, unix_to_gps
from ..core.types import GnssData, ImuData, OdometerData, Trajectory

#: default column of each field (terranav's own names; the unit follows from the suffix)
DEFAULT_COLUMNS = {
    "imu": {"gyro_x": "gyro_x", "gyro_y": "gyro_y", "gyro_z": "gyro_z",
            "accel_x": "accel_x", "accel_y": "accel_y", "accel_z": "accel_z"},
    "gnss": {"lat": "lat_deg", "lon": "lon_deg", "height": "height_m"},
    "odometer": {"speed": "speed_mps"},
}
_OPTIONAL = {
    "gnss": ("std_n", "std_e", "std_d", "vn", "ve", "vd", "std_vn", "std_ve", "std_vd"),
    "odometer": ("std",),
    "imu": (),
}
#: field -> unit dimension (see terranav.io.table.UNITS)
_DIM = {"gyro": "rate", "accel": "accel", "lat": "angle", "lon": "angle", "height": "length",
        "std": "length", "v": "speed", "std_v": "speed", "speed": "speed", "time": "time"}
_SUFFIX_UNIT = {"_deg": "deg", "_rad": "rad", "_m": "m", "_mps": "m/s", "_s": "s", "_dps": "deg/s",
                "_rps": "rad/s", "_mps2": "m/s^2"}
_TIME_COLUMNS = ("time", "time_s", "t", "timestamp", "stamp")


def _dim(field: str, imu_kind: str = "rate") -> str:
    if field.startswith(("gyro", "accel")):
        if imu_kind == "increment":                  # angle and velocity increments
            return "angle" if field.startswith("gyro") else "speed"
        return _DIM[field.split("_")[0]]
    if field in ("vn", "ve", "vd"):
        return "speed"
    if field.startswith("std_v"):
        return "speed"
    if field.startswith("std"):
        return "length" if field != "std" else "speed"
    return _DIM[field]


def _factor(field: str, column: str, units: dict, source: str, default: str | None,
            imu_kind: str = "rate") -> float:
    from .table import UNITS, normalize_unit

    dim = _dim(field, imu_kind)
    unit = units.get(field)
    if unit is None and field[:-2] in units and field[-2:] in ("_x", "_y", "_z"):
        unit = units[field[:-2]]                    # units={"gyro": "deg/s"} for all three axes
    if unit is None:
        for suf, u in _SUFFIX_UNIT.items():
            if column.endswith(suf) and u in UNITS[dim]:
                unit = u
                break
    if unit is None:
        unit = default
    if unit is None:
        raise InputError(f"declare the unit of column {column!r} in units={{'{field}': ...}} "
                         f"(one of {', '.join(UNITS[dim])}); angles have no default", source, field=field)
    nu = normalize_unit(str(unit))
    if nu not in UNITS[dim]:
        raise InputError(f"unit {unit!r} is not a {dim} unit: expected one of {', '.join(UNITS[dim])}", source,
                         field=field)
    return UNITS[dim][nu]


def _column(df, name: str, field: str, source: str) -> np.ndarray:
    if name not in df.columns:
        cols = ", ".join(map(str, list(df.columns)[:12]))
        raise InputError(f"no column {name!r} for {field} (columns: {cols})", source, field=field)
    a = df[name].to_numpy()
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"column {name!r} is not numeric ({df[name].dtype})", source, field=field) from None


def _time_of(df, time, units: dict, source: str) -> tuple[np.ndarray, str]:
    import pandas as pd

    if time is None:
        if isinstance(df.index, pd.DatetimeIndex):
            return as_seconds(df.index, "time", source)
        for c in _TIME_COLUMNS:
            if c in df.columns:
                time = c
                break
        else:
            raise InputError("no time: give time='column', or index the DataFrame by a DatetimeIndex "
                             f"(looked for {', '.join(_TIME_COLUMNS)})", source, field="time")
    if time not in df.columns:
        raise InputError(f"no time column {time!r}", source, field="time")
    col = df[time]
    if pd.api.types.is_datetime64_any_dtype(col) or pd.api.types.is_timedelta64_dtype(col):
        return as_seconds(col, "time", source)
    raw = _column(df, time, "time", source)
    fac = _factor("time", str(time), units, source, "s")
    return as_seconds(raw * fac, "time", source)


def _fields(kind: str, df, columns, units, source, imu_kind="rate"):
    cols = dict(DEFAULT_COLUMNS[kind])
    cols.update(columns or {})
    unknown = set(cols) - set(DEFAULT_COLUMNS[kind]) - set(_OPTIONAL[kind])
    if unknown:
        raise InputError(f"unknown field(s) {', '.join(sorted(unknown))}; {kind} fields: "
                         f"{', '.join(list(DEFAULT_COLUMNS[kind]) + list(_OPTIONAL[kind]))}", source)
    units = dict(units or {})
    out = {}
    for f, c in cols.items():
        default = {"rate": "rad/s", "accel": "m/s^2", "length": "m", "speed": "m/s"}.get(_dim(f, imu_kind))
        if kind == "imu" and imu_kind == "increment":
            default = "rad" if f.startswith("gyro") else "m/s"
        out[f] = _column(df, c, f, source) * _factor(f, str(c), units, source, default, imu_kind)
    return out


def imu_from_dataframe(df, columns=None, units=None, *, time=None, kind="rate", source="DataFrame",
                       time_base="") -> ImuData:
    """:class:`ImuData` from a DataFrame (see the module docstring).

    Parameters
    ----------
    df : pandas.DataFrame
    columns : {field: column}, optional
        Fields ``gyro_x..z``, ``accel_x..z`` (body frame x forward, y right, z down);
        default the field names themselves.
    units : {field: unit}, optional
        ``gyro`` / ``accel`` (all three axes) or per axis, and ``time`` for numeric time;
        default rad/s, m/s^2 and s (rad, m/s for ``kind="increment"``).
    time : str, optional
        Time column; default the DatetimeIndex, else a column named time/time_s/t/timestamp.
    """
    t, tb = _time_of(df, time, dict(units or {}), source)
    v = _fields("imu", df, columns, units, source, imu_kind=kind)
    gyro = np.column_stack([v["gyro_x"], v["gyro_y"], v["gyro_z"]])
    accel = np.column_stack([v["accel_x"], v["accel_y"], v["accel_z"]])
    return ImuData(t, gyro, accel, kind=kind, source=source, time_base=time_base or tb)


def gnss_from_dataframe(df, columns=None, units=None, *, time=None, source="DataFrame", time_base="") -> GnssData:
    """:class:`GnssData` from a DataFrame: fields ``lat``, ``lon`` (default columns
    ``lat_deg``/``lon_deg``), ``height`` [m], optional ``std_n/e/d`` [m], ``vn/ve/vd`` and
    ``std_vn/ve/vd`` [m/s]."""
    t, tb = _time_of(df, time, dict(units or {}), source)
    v = _fields("gnss", df, columns, units, source)
    lla = np.column_stack([v["lat"], v["lon"], v["height"]])

    def trio(names):
        have = [n in v for n in names]
        if any(have) and not all(have):
            raise InputError(f"give all of {', '.join(names)} or none", source, field=names[0])
        return np.column_stack([v[n] for n in names]) if all(have) else None

    return GnssData(t, lla, trio(("std_n", "std_e", "std_d")), trio(("vn", "ve", "vd")),
                    trio(("std_vn", "std_ve", "std_vd")), source=source, time_base=time_base or tb)


def odometer_from_dataframe(df, columns=None, units=None, *, time=None, source="DataFrame",
                            time_base="") -> OdometerData:
    """:class:`OdometerData` from a DataFrame: field ``speed`` (signed forward speed,
    default column ``speed_mps``), optional ``std``."""
    t, tb = _time_of(df, time, dict(units or {}), source)
    v = _fields("odometer", df, columns, units, source)
    return OdometerData(t, v["speed"], v.get("std"), source=source, time_base=time_base or tb)


def trajectory_to_dataframe(traj: Trajectory, include_extra: bool = True):
    """The trajectory as a DataFrame (module docstring); quaternion and covariance
    extras (``q_bn``, ``cov_*``) are left out, other extras kept when ``include_extra``."""
    import pandas as pd

    from .writers import solution_columns

    keep = {k: v for k, v in traj.extra.items() if k != "q_bn" and not k.startswith("cov_")}
    view = Trajectory(traj.t, traj.lla, traj.v_n, traj.rpy, traj.source, traj.time_base, dict(traj.std),
                      keep if include_extra else {})
    cols = solution_columns(view, include_extra=include_extra)
    data = {name: np.asarray(v) for name, v in cols}
    if is_unix_utc(traj.time_base, traj.t):
        week, tow = unix_to_gps(traj.t)
        data["gps_week"] = week
        data["gps_tow_s"] = tow
        # float64 UNIX seconds resolve ~0.24 us: the index is rounded to whole microseconds
        sec = np.floor(traj.t)
        us = sec.astype(np.int64) * 1_000_000 + np.round((traj.t - sec) * 1e6).astype(np.int64)
        idx = pd.DatetimeIndex(pd.to_datetime(us, unit="us", utc=True), name="time_utc")
        return pd.DataFrame(data, index=idx)
    df = pd.DataFrame(data)
    return df.set_index("time_s", drop=False)
