"""Solution writers: CSV, Parquet, KML and GeoJSON tracks of a :class:`~terranav.core.types.Trajectory`.

Every writer is atomic: the file is written to a temporary file in the target folder and
moved into place with ``os.replace``; on any error the temporary file is removed and an
existing file of the same name is left untouched (no half-written output ever appears).

Columns (CSV and Parquet), degrees at this edge::

    time_s, lat_deg, lon_deg, height_m, vn_mps, ve_mps, vd_mps, roll_deg, pitch_deg, yaw_deg,

then one column per standard deviation in ``traj.std`` (see :func:`std_columns`), then
the health columns of a filter solution when ``traj.extra`` has them (always written,
:data:`HEALTH_COLUMNS`: ``untrusted``, 1 for an epoch whose solution is not trusted, and
``flags``, the health bits ``terranav.engine.filter_kernel.FL_*``), then, with
``include_extra=True``, the other ``traj.extra`` columns under their own names. Yaw is
written in (-180, 180].
"""

from __future__ import annotations

import json
from xml.sax.saxutils import escape

import numpy as np

from ..core import rotation
from ..core.exceptions import InputError
from ..core.types import Trajectory
from ..core.units import RAD2DEG
from ._common import atomic_open, atomic_path, check_increasing, check_range, read_table
from ._numfmt import write_rows

#: ``traj.extra`` keys written with every solution (after the std columns); ``aligned`` (runs
#: with init = "self"): 1 once the heading is known, 0 before (a static MEMS start until motion)
HEALTH_COLUMNS = ("untrusted", "flags", "aligned")
#: local-frame columns (terranav.estimation.local_start.local_frame_columns), written when present:
#: runs started with init = "given" / "local"
FRAME_COLUMNS = ("x_enu_m", "y_enu_m", "z_enu_m", "x_odom_m", "y_odom_m", "z_odom_m", "yaw_odom_deg")

BASE_COLUMNS = ("time_s", "lat_deg", "lon_deg", "height_m", "vn_mps", "ve_mps", "vd_mps",
                "roll_deg", "pitch_deg", "yaw_deg")

#: known ``Trajectory.std`` keys -> (column names, factor from SI)
_STD_KNOWN = {
    "pos_ned": (("std_pos_n_m", "std_pos_e_m", "std_pos_d_m"), 1.0),
    "vel_ned": (("std_vn_mps", "std_ve_mps", "std_vd_mps"), 1.0),
    "rpy": (("std_roll_deg", "std_pitch_deg", "std_yaw_deg"), RAD2DEG),
    "att": (("std_phi_n_deg", "std_phi_e_deg", "std_phi_d_deg"), RAD2DEG),
    "pos_horizontal": (("std_pos_horizontal_m",), 1.0),
    "vel_horizontal": (("std_vel_horizontal_mps",), 1.0),
}


def std_columns(traj: Trajectory) -> list[tuple[str, np.ndarray]]:
    """(column name, values) of the standard deviations, converted for output.

    Known keys: ``pos_ned`` (m), ``vel_ned`` (m/s), ``rpy`` (rad -> deg), ``att`` (the
    filter's navigation-frame misalignment sigmas phi_N, phi_E, phi_D, rad -> deg; phi_D is
    the heading sigma), ``pos_horizontal``, ``vel_horizontal``; any other key ``k`` is written unconverted as ``std_k`` (1-D) or
    ``std_k_0..2`` ((N, 3)).
    """
    n = len(traj)
    out = []
    for key, val in traj.std.items():
        a = np.asarray(val, dtype=float)
        if a.shape[0] != n:
            raise InputError(f"std[{key!r}] has {a.shape[0]} rows, the trajectory {n}", traj.source, field=key)
        a2 = a.reshape(n, -1)
        if key in _STD_KNOWN and len(_STD_KNOWN[key][0]) == a2.shape[1]:
            names, fac = _STD_KNOWN[key]
        else:
            names = (f"std_{key}",) if a2.shape[1] == 1 else tuple(f"std_{key}_{i}" for i in range(a2.shape[1]))
            fac = 1.0
        out.extend((nm, a2[:, i] * fac) for i, nm in enumerate(names))
    return out


def solution_columns(traj: Trajectory, include_extra: bool = False) -> list[tuple[str, np.ndarray]]:
    """All output columns in order, degrees for angles."""
    if not isinstance(traj, Trajectory):
        raise InputError(f"expected a Trajectory, got {type(traj).__name__}")
    d = np.degrees
    cols = [("time_s", traj.t), ("lat_deg", d(traj.lla[:, 0])), ("lon_deg", d(traj.lla[:, 1])),
            ("height_m", traj.lla[:, 2]), ("vn_mps", traj.v_n[:, 0]), ("ve_mps", traj.v_n[:, 1]),
            ("vd_mps", traj.v_n[:, 2]), ("roll_deg", d(traj.rpy[:, 0])), ("pitch_deg", d(traj.rpy[:, 1])),
            ("yaw_deg", rotation.wrap_deg(d(traj.rpy[:, 2])))]
    cols += std_columns(traj)
    n = len(traj)
    for k in HEALTH_COLUMNS + FRAME_COLUMNS:
        if k in traj.extra:
            cols.append((k, np.asarray(traj.extra[k], dtype=float).reshape(n)))
    if include_extra:
        for k, v in traj.extra.items():
            if k in HEALTH_COLUMNS or k in FRAME_COLUMNS:
                continue
            a = np.asarray(v, dtype=float).reshape(n, -1)
            cols += [(k, a[:, 0])] if a.shape[1] == 1 else [(f"{k}_{i}", a[:, i]) for i in range(a.shape[1])]
    names = [c[0] for c in cols]
    if len(set(names)) != len(names):
        raise InputError(f"duplicate output column names: {names}", traj.source)
    return cols


def _check_core_finite(traj: Trajectory):
    for name, a in (("time", traj.t), ("lla", traj.lla)):
        bad = ~np.isfinite(np.asarray(a).reshape(len(traj), -1)).all(axis=1)
        if bad.any():
            raise InputError("non-finite value cannot be written", traj.source, line=int(np.argmax(bad)) + 1,
                             field=name)


def write_csv(path, traj: Trajectory, *, include_extra: bool = False, precision: int = 10) -> None:
    """CSV with a header row (columns in the module docstring); NaN written as ``nan``.

    Fields: ``time_s`` as ``%.9f``, ``lat_deg``/``lon_deg`` ``%.11f``, ``height_m`` ``%.4f``,
    every other column ``%.{precision}g``; the text is that of Python's ``%`` operator,
    formatted a block of rows at a time (:mod:`terranav.io._numfmt`)."""
    _check_core_finite(traj)
    cols = solution_columns(traj, include_extra)
    fmt = {"time_s": "%.9f", "lat_deg": "%.11f", "lon_deg": "%.11f", "height_m": "%.4f"}
    fmts = [fmt.get(nm, f"%.{precision}g") for nm, _ in cols]
    with atomic_open(path, "wb") as f:
        f.write((",".join(nm for nm, _ in cols) + "\n").encode("utf-8"))
        write_rows(f, [c[1] for c in cols], fmts, ",")


def read_csv(path) -> Trajectory:
    """Read a CSV written by :func:`write_csv` back into a Trajectory (std columns of the
    known keys are restored; other columns go to ``extra``).

    Checks: header starts with the base columns, no duplicate column, numeric fields (NaN
    only in the std/extra columns), strictly increasing ``time_s``, angles in degrees
    (lat [-90, 90], lon [-180, 360], roll [-180, 180], pitch [-90, 90], yaw [-180, 360];
    lon and yaw above 180 are wrapped), std columns not negative. Raises InputError naming
    the file, line and column."""
    from ._common import read_text

    names = _clean_header(path)
    if names is not None:
        # a plain header with the base columns: the table is read from the file (columnar
        # for a large one); it checks the whole text as read_text does
        v, first, src = read_table(path, names, sep=",", header=True, allow_nan=names[len(BASE_COLUMNS):])
        return _trajectory_from_columns(names, v, src, first)
    txt, src = read_text(path)
    first = txt.split("\n", 1)[0]
    names = [h.strip() for h in first.split(",")]
    _check_names(names, src, 1)
    v, first, src = read_table(path, names, sep=",", header=True, text=txt, allow_nan=names[len(BASE_COLUMNS):])
    return _trajectory_from_columns(names, v, src, first)


def _clean_header(path, max_bytes: int = 1 << 16):
    """The column names of a solution CSV's first line when it is plain (ASCII, no NUL, no
    byte-order mark, at most ``max_bytes``) and valid (:func:`_check_names`); else ``None``
    (:func:`read_csv` then reads the whole text first, as it always did, so a damaged file
    gives the error it gave)."""
    from ._common import open_regular

    f, _ = open_regular(path)
    try:
        line = f.readline(max_bytes)
    finally:
        f.close()
    if not line.endswith(b"\n") or b"\0" in line or line.startswith(b"\xef\xbb\xbf") or not line.isascii():
        return None
    names = [h.strip() for h in line[:-1].decode("ascii").split(",")]
    if len(line.decode("ascii").splitlines()) != 1:
        return None
    try:
        _check_names(names, str(path), 1)
    except InputError:
        return None
    return names


def _check_names(names, src, line):
    from ._common import EXCERPT_CHARS, excerpt

    if tuple(names[:len(BASE_COLUMNS)]) != BASE_COLUMNS:
        j = next(j for j, b in enumerate(BASE_COLUMNS) if j >= len(names) or names[j] != b)
        raise InputError(f"header must start with {', '.join(BASE_COLUMNS)} (column {j + 1} is not "
                         f"{BASE_COLUMNS[j]})", src, line=line, field=BASE_COLUMNS[j])
    if len(set(names)) != len(names):
        dup = next(nm for nm in names if names.count(nm) > 1)
        raise InputError(f"duplicate column {excerpt(dup)} in the header", src, line=line, field=dup[:EXCERPT_CHARS])


def _trajectory_from_columns(names, v, src, first) -> Trajectory:
    """The Trajectory of the solution columns ``v`` (N, len(names)) read from ``src``, whose
    row 0 is line (or row) ``first``: the checks and conversions of :func:`read_csv`."""
    col = {nm: v[:, i] for i, nm in enumerate(names)}
    check_increasing(col["time_s"], src, first, "time_s")
    for nm, lo, hi in (("lat_deg", -90.0, 90.0), ("lon_deg", -180.0, 360.0), ("roll_deg", -180.0, 180.0),
                       ("pitch_deg", -90.0, 90.0), ("yaw_deg", -180.0, 360.0)):
        check_range(col[nm], lo, hi, nm, src, first, "degrees")
    for nm in names[len(BASE_COLUMNS):]:
        if nm.startswith("std_"):
            bad = col[nm] < 0
            if bad.any():
                r = int(np.argmax(bad))
                raise InputError(f"negative standard deviation {col[nm][r]!r}", src, line=first + r, field=nm)
    r = np.radians
    std, extra = {}, {}
    rest = names[len(BASE_COLUMNS):]
    used = set()
    for key, (cnames, fac) in _STD_KNOWN.items():
        if all(c in col for c in cnames):
            a = np.column_stack([col[c] / fac for c in cnames])
            std[key] = a[:, 0] if a.shape[1] == 1 else a
            used.update(cnames)
    for nm in rest:
        if nm not in used:
            extra[nm] = col[nm]
    lon = np.where(col["lon_deg"] > 180.0, col["lon_deg"] - 360.0, col["lon_deg"])
    yaw = np.where(col["yaw_deg"] > 180.0, col["yaw_deg"] - 360.0, col["yaw_deg"])
    return Trajectory(col["time_s"], np.column_stack([r(col["lat_deg"]), r(lon), col["height_m"]]),
                      np.column_stack([col["vn_mps"], col["ve_mps"], col["vd_mps"]]),
                      np.column_stack([r(col["roll_deg"]), r(col["pitch_deg"]), r(yaw)]),
                      source=src, std=std, extra=extra)


def write_parquet(path, traj: Trajectory, *, include_extra: bool = False) -> None:
    """Parquet (pyarrow) with the same columns as the CSV; file metadata holds the
    trajectory's source and time base. When the time base is UNIX time (UTC) the file also
    carries ``time_utc`` (a UTC timestamp, whole microseconds), ``gps_week`` and ``gps_tow_s``
    (leap seconds applied), as :meth:`Trajectory.to_dataframe` does."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..core.timebase import is_unix_utc, unix_to_gps

    _check_core_finite(traj)
    cols = solution_columns(traj, include_extra)
    data = {nm: pa.array(np.asarray(a, dtype=np.float64)) for nm, a in cols}
    t = np.asarray(traj.t, dtype=np.float64)
    if is_unix_utc(traj.time_base, t):
        sec = np.floor(t)
        us = sec.astype(np.int64) * 1_000_000 + np.round((t - sec) * 1e6).astype(np.int64)
        week, tow = unix_to_gps(t)
        data["time_utc"] = pa.array(us, type=pa.timestamp("us", tz="UTC"))
        data["gps_week"] = pa.array(np.asarray(week, dtype=np.int32))
        data["gps_tow_s"] = pa.array(np.asarray(tow, dtype=np.float64))
    table = pa.table(data)
    table = table.replace_schema_metadata({"terranav.source": str(traj.source),
                                           "terranav.time_base": str(traj.time_base)})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def write_kml(path, traj: Trajectory, *, name: str = "terranav track", altitude_mode: str = "clampToGround",
              max_points: int | None = 20000, layers=None) -> None:
    """KML of the solution as a time-stamped ``gx:Track`` (:func:`terranav.io.geo.write_kml`);
    ``layers`` (a :class:`terranav.io.geo.MapLayers` of ``traj``) adds the reference, GNSS and outages."""
    from . import geo

    geo.write_kml(path, layers if layers is not None else geo.MapLayers(traj, name=name),
                  altitude_mode=altitude_mode, max_points=max_points)


def write_geojson(path, traj: Trajectory, *, name: str = "terranav track", max_points: int | None = 20000,
                  points: bool = False, layers=None) -> None:
    """GeoJSON (RFC 7946) of the solution (:func:`terranav.io.geo.write_geojson`): a LineString
    with per-point times; ``points=True`` adds a Point per epoch with time, error and attitude;
    ``layers`` adds the reference, GNSS and outages."""
    from . import geo

    geo.write_geojson(path, layers if layers is not None else geo.MapLayers(traj, name=name),
                      max_points=max_points, points=points)


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


WRITERS = {".csv": write_csv, ".parquet": write_parquet, ".kml": write_kml, ".geojson": write_geojson,
           ".json": write_geojson}


def write_solution(path, traj: Trajectory, **kw) -> None:
    """Dispatch on the file suffix (.csv, .parquet, .kml, .geojson/.json)."""
    from pathlib import Path

    suf = Path(path).suffix.lower()
    if suf not in WRITERS:
        raise InputError(f"unknown output format {suf!r}; expected one of {sorted(WRITERS)}", str(path))
    WRITERS[suf](path, traj, **kw)


def check_written_times(t, decimals: int, source, field: str = "time") -> None:
    """Raise InputError if the time stamps, rounded to the ``decimals`` a text format writes,
    are not strictly increasing (the file would be rejected by its reader)."""
    tw = np.round(np.asarray(t, dtype=float), decimals)
    bad = ~(np.diff(tw) > 0)
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise InputError(f"time stamps {t[i - 1]!r} and {t[i]!r} are equal at the format's {decimals} decimals: "
                         "the file could not be read back", source, line=i + 1, field=field)


def write_kfgins_imu(path, imu) -> None:
    """IMU increments in the KF-GINS text format (7 columns: time [s], angle increments
    x, y, z [rad], velocity increments x, y, z [m/s]; FRD), atomically. Rates are not
    accepted (convert them to increments first)."""
    if imu.kind != "increment":
        raise InputError("the KF-GINS IMU format holds increments; got rates", imu.source, field="kind")
    check_written_times(imu.t, 4, imu.source)
    cols = [imu.t, *np.asarray(imu.gyro, float).T, *np.asarray(imu.accel, float).T]
    with atomic_open(path, "wb") as f:
        write_rows(f, cols, ["%.4f"] + ["%.12e"] * 6, " ")


def write_kfgins_gnss(path, gnss) -> None:
    """GNSS fixes in the KF-GINS text format (7 columns: time [s], lat, lon [deg], height
    [m], std north, east, down [m]), atomically."""
    if gnss.std_ned is None:
        raise InputError("the KF-GINS GNSS format needs position sigmas (std_ned)", gnss.source, field="std_ned")
    check_written_times(gnss.t, 3, gnss.source)
    small = ~(np.round(gnss.std_ned, 4) > 0)
    if small.any():
        r = int(np.argmax(small.any(axis=1)))
        raise InputError(f"position sigma {gnss.std_ned[r].tolist()} m rounds to 0 at the format's 4 decimals",
                         gnss.source, line=r + 1, field="std_ned")
    lat, lon = np.degrees(gnss.lla[:, 0]), np.degrees(gnss.lla[:, 1])
    with atomic_open(path, "wb") as f:
        write_rows(f, [gnss.t, lat, lon, gnss.lla[:, 2], *np.asarray(gnss.std_ned, float).T],
                   ["%.3f", "%.10f", "%.10f"] + ["%.4f"] * 4, " ")
