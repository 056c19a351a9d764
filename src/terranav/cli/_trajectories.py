"""The trajectory files ``terranav evaluate`` and ``terranav convert`` read: the format
told from the file (or given), one reader per format.

Formats: ``solution`` (solution.csv or solution.parquet, as terranav writes them),
``kitti`` (a KITTI raw drive), ``comma2k19`` and ``cpet`` ground-truth poses,
``kfgins`` (.nav), ``tum`` and ``kitti-poses`` (the pose files of
:mod:`terranav.io.posefiles`, with the origin terranav writes beside them). A solution Parquet file is read through the generic table reader
(:func:`terranav.io.table.read_mapped`, with its size budget and per-row checks) with the
columns terranav writes; its time base comes from the file's metadata.
"""

from __future__ import annotations

from pathlib import Path

#: formats of ``--format`` / ``--solution-format`` / ``--reference-format``
TRAJECTORY_FORMATS = ("auto", "solution", "kitti", "comma2k19", "cpet", "kfgins", "tum", "kitti-poses")

#: solution.parquet column -> table field (the columns of terranav.io.writers.BASE_COLUMNS)
_PARQUET_COLUMNS = {"t": "time_s", "lat": "lat_deg", "lon": "lon_deg", "h": "height_m", "vel_n": "vn_mps",
                    "vel_e": "ve_mps", "vel_d": "vd_mps", "roll": "roll_deg", "pitch": "pitch_deg",
                    "yaw": "yaw_deg"}


def read_solution_parquet(path):
    """A solution Parquet file written by terranav (:func:`terranav.io.writers.write_parquet`)
    -> :class:`~terranav.core.types.Trajectory` (time base from the file's metadata).
    Raises InputError (one line naming the file, row and column)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..core.exceptions import InputError
    from ..core.types import Trajectory
    from ..io import table
    from ..io._common import open_regular

    src = str(path)
    fobj, _ = open_regular(path, max_bytes=None)
    try:
        try:
            meta = pq.ParquetFile(fobj).schema_arrow.metadata or {}
        except (pa.ArrowException, OSError) as exc:
            raise InputError(f"not a Parquet file ({str(exc).splitlines()[0][:80]})", src) from None
    finally:
        fobj.close()
    time_base = meta.get(b"terranav.time_base", b"").decode("utf-8", "replace")[:200]
    source = meta.get(b"terranav.source", b"").decode("utf-8", "replace")[:200]
    spec = table.TableSpec(kind="reference", columns=dict(_PARQUET_COLUMNS), format="parquet",
                           units={"lat": "deg", "lon": "deg", "roll": "deg", "pitch": "deg", "yaw": "deg"},
                           time_base=time_base or "seconds (the solution's clock)")
    traj, _ = table.read_mapped(path, spec)
    return Trajectory(traj.t, traj.lla, traj.v_n, traj.rpy, source=source or src, time_base=time_base)


def _sniff_csv(p: Path) -> str:
    with p.open("rb") as fh:                  # a bounded look at the header line
        head = fh.readline(256).decode("utf-8", "replace").lstrip("\ufeff")
    if head.startswith("time_s,lat_deg"):
        return "solution"
    if head.startswith("t_boot_s,gps_week"):
        return "comma2k19"
    if head.startswith("t_unix_s,utm18t"):
        return "cpet"
    return "auto"


def read_trajectory(path, fmt: str = "auto"):
    """A solution or reference trajectory from a file in one of :data:`TRAJECTORY_FORMATS`."""
    from ..core.exceptions import InputError
    from ..io import comma2k19, cpet, kfgins, posefiles
    from ..io.kitti import read_oxts
    from ..io.writers import read_csv

    p = Path(path)
    suffix = p.suffix.lower()
    if not p.exists():
        raise InputError("file or folder not found", str(p))
    if fmt == "auto":
        if p.is_dir() or suffix == ".zip":
            fmt = "kitti"
        elif suffix == ".nav":
            fmt = "kfgins"
        elif suffix == ".tum":
            fmt = "tum"
        elif suffix == ".kitti":
            fmt = "kitti-poses"
        elif suffix in (".parquet", ".pq"):
            fmt = "solution"
        elif suffix == ".csv" and p.is_file():
            fmt = _sniff_csv(p)
        if fmt == "auto":
            raise InputError("cannot tell the format of this file; give --format "
                             f"({', '.join(TRAJECTORY_FORMATS[1:])})", str(p))
    if fmt == "solution":
        return read_solution_parquet(p) if suffix in (".parquet", ".pq") else read_csv(p)
    if fmt == "kitti":
        return read_oxts(p).reference
    if fmt == "comma2k19":
        return comma2k19.read_ground_truth(p)[0]
    if fmt == "cpet":
        return cpet.read_ground_truth(p)[0]
    if fmt == "kfgins":
        return kfgins.read_nav(p)[0]
    if fmt == "tum":
        return posefiles.read_tum(p)
    if fmt == "kitti-poses":
        return posefiles.read_kitti_poses(p)
    raise InputError(f"unknown format {fmt!r} (expected {', '.join(TRAJECTORY_FORMATS)})", str(p), field="format")


def _is_gps_week_time(traj) -> bool:
    return "week" in traj.extra and "gps" in (traj.time_base or "").lower()


def _is_unix_time(traj) -> bool:
    from ..core.timebase import is_unix_utc

    return len(traj) > 0 and is_unix_utc(traj.time_base or "unix", traj.t)


def on_common_clock(a, b):
    """``a`` and ``b`` with GPS week + seconds of week (a KF-GINS .nav) turned into UNIX
    (UTC) seconds when the other one counts UNIX time (a KITTI drive or its solution), so
    the two can be compared; otherwise unchanged."""
    import dataclasses

    from ..core.timebase import gps_to_unix

    def unix(traj):
        return dataclasses.replace(traj, t=gps_to_unix(traj.extra["week"], traj.t), time_base="UNIX seconds (UTC)")

    if _is_gps_week_time(a) and _is_unix_time(b):
        a = unix(a)
    elif _is_gps_week_time(b) and _is_unix_time(a):
        b = unix(b)
    return a, b
