"""Trajectory files of the robotics evaluation tools: TUM and KITTI-odometry poses.

Both formats hold poses in a Cartesian frame, so terranav writes them in the local
east-north-up (ENU) tangent frame of an origin (default: the trajectory's first epoch; give
the reference's origin when the files are to be compared with a reference written by
terranav too), with the body axes of ROS (x forward, y left, z up: FLU):

* **TUM** (``.tum``): one line per epoch, ``timestamp tx ty tz qx qy qz qw`` (seconds, metres,
  the unit quaternion of the FLU body frame in ENU, scalar last), ``#`` comment lines first
  stating the origin. Read by evo (``evo_ape tum ref.tum est.tum``) and most SLAM tools.
* **KITTI odometry** (``.kitti``): one line per epoch, the 12 entries of the 3x4 pose matrix
  ``[R | t]`` row by row (R maps FLU body vectors to ENU); no time stamps, so a sidecar
  ``<name>.times.txt`` holds them (the benchmark's ``times.txt``) and the origin is in a
  ``<name>.origin.txt`` sidecar.

:func:`read_tum` and :func:`read_kitti_poses` turn such files back into a
:class:`~terranav.core.types.Trajectory` (geodetic, NED, FRD) given the origin (from the
comment or the sidecar when terranav wrote them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core import earth, rotation
from ..core.exceptions import InputError
from ..core.types import Trajectory
from ._common import atomic_open

#: FRD body axes -> FLU body axes (x kept, y and z negated); NED -> ENU (swap x/y, negate z)
_C_FLU_FRD = np.diag([1.0, -1.0, -1.0])
_C_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def enu_poses(traj: Trajectory, origin_lla=None):
    """Positions [m] in ENU of ``origin_lla`` (default the first epoch) and the rotation
    matrices ``C_enu_flu`` (N, 3, 3) of the trajectory; returns ``(p_enu, C, origin)``."""
    origin = np.asarray(traj.lla[0] if origin_lla is None else origin_lla, float).reshape(3)
    ned = earth.lla_to_ned(traj.lla, origin)
    p = ned @ _C_ENU_NED.T
    C_nb = rotation.euler_to_dcm(traj.rpy)                  # (N, 3, 3): FRD body -> NED
    C = _C_ENU_NED @ C_nb @ _C_FLU_FRD.T
    return p, C, origin


def _from_enu(t, p, C, origin, source, time_base="") -> Trajectory:
    ned = p @ _C_ENU_NED                                   # _C_ENU_NED is its own inverse
    lla = earth.ned_to_lla(ned, origin)
    C_nb = _C_ENU_NED.T @ C @ _C_FLU_FRD
    rpy = rotation.dcm_to_euler(C_nb)
    v = np.zeros_like(ned)
    if len(t) > 1:
        v = np.column_stack([np.gradient(ned[:, j], t) for j in range(3)])
    return Trajectory(t, lla, v, rpy, source=source, time_base=time_base)


def _origin_text(origin) -> str:
    return (f"origin lat_deg {np.degrees(origin[0]):.10f} lon_deg {np.degrees(origin[1]):.10f} "
            f"height_m {origin[2]:.4f}")


def _parse_origin(text: str, source) -> np.ndarray | None:
    toks = text.replace(",", " ").replace(";", " ").split()
    try:
        i = toks.index("lat_deg")
        return np.array([np.radians(float(toks[i + 1])), np.radians(float(toks[toks.index("lon_deg") + 1])),
                         float(toks[toks.index("height_m") + 1])])
    except (ValueError, IndexError):
        return None


def write_tum(path, traj: Trajectory, origin_lla=None, **_) -> None:
    """Write ``traj`` as a TUM trajectory (module docstring), atomically."""
    p, C, origin = enu_poses(traj, origin_lla)
    q = rotation.dcm_to_quat(C)                            # (w, x, y, z)
    if np.any(np.diff(np.round(traj.t, 9)) <= 0):
        raise InputError("time stamps not increasing at 1 ns: the file could not be read back", traj.source,
                         field="time")
    data = np.column_stack([traj.t, p, q[:, 1], q[:, 2], q[:, 3], q[:, 0]])
    with atomic_open(path, "w") as f:
        f.write("# terranav TUM trajectory: timestamp tx ty tz qx qy qz qw\n")
        f.write(f"# ENU metres from the {_origin_text(origin)}; body frame x forward, y left, z up\n")
        np.savetxt(f, data, fmt=["%.9f"] + ["%.6f"] * 3 + ["%.9f"] * 4)


def write_kitti_poses(path, traj: Trajectory, origin_lla=None, **_) -> None:
    """Write ``traj`` as KITTI-odometry poses plus ``.times.txt`` and ``.origin.txt`` sidecars."""
    path = Path(path)
    p, C, origin = enu_poses(traj, origin_lla)
    M = np.concatenate([C, p[:, :, None]], axis=2).reshape(len(p), 12)
    stem = path.with_suffix("")
    with atomic_open(str(stem) + ".times.txt", "w") as f:
        np.savetxt(f, traj.t, fmt="%.9f")
    with atomic_open(str(stem) + ".origin.txt", "w") as f:
        f.write(_origin_text(origin) + "\n")
    with atomic_open(path, "w") as f:
        np.savetxt(f, M, fmt="%.9e")


def _load_numbers(path, ncols, what):
    from ._common import read_text

    text, _ = read_text(path)
    rows, lines = [], []
    for k, ln in enumerate(text.splitlines(), 1):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != ncols:
            raise InputError(f"expected {ncols} numbers ({what}), got {len(parts)}", str(path), line=k)
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            bad = next(x for x in parts if not _is_float(x))
            raise InputError(f"not a number: {bad[:40]!r}", str(path), line=k) from None
        lines.append(k)
    if not rows:
        raise InputError(f"no poses ({what})", str(path))
    a = np.array(rows)
    if not np.isfinite(a).all():
        k = lines[int(np.argmax(~np.isfinite(a).all(axis=1)))]
        raise InputError("non-finite value", str(path), line=k)
    return a, text


def _load_text(path) -> str:
    from ._common import read_text

    return read_text(path)[0]


def _is_float(x):
    try:
        float(x)
        return True
    except ValueError:
        return False


def read_tum(path, origin_lla=None) -> Trajectory:
    """A TUM trajectory as a geodetic :class:`Trajectory`; the origin comes from
    ``origin_lla`` or from the comment terranav writes (otherwise an error says so)."""
    a, text = _load_numbers(path, 8, "timestamp tx ty tz qx qy qz qw")
    origin = origin_lla if origin_lla is not None else _parse_origin(text[:2000], path)
    if origin is None:
        raise InputError("the TUM file does not state its origin: give origin_lla (lat, lon, h)", str(path))
    q = np.column_stack([a[:, 7], a[:, 4], a[:, 5], a[:, 6]])
    nq = np.linalg.norm(q, axis=1)
    if np.any(np.abs(nq - 1.0) > 1e-3):
        k = int(np.argmax(np.abs(nq - 1.0) > 1e-3))
        raise InputError(f"quaternion of norm {nq[k]:.6g}, expected 1", str(path), line=k + 1, field="q")
    C = rotation.quat_to_dcm(q / nq[:, None])
    return _from_enu(a[:, 0], a[:, 1:4], C, np.asarray(origin, float), str(path), "TUM timestamps")


def read_kitti_poses(path, times=None, origin_lla=None) -> Trajectory:
    """KITTI-odometry poses with their ``.times.txt`` (or ``times``) and origin."""
    path = Path(path)
    a, _ = _load_numbers(path, 12, "3x4 pose row by row")
    stem = path.with_suffix("")
    if times is None:
        tp = Path(str(stem) + ".times.txt")
        if not tp.exists():
            raise InputError(f"KITTI poses have no time stamps: give times or {tp.name}", str(path))
        times = _load_numbers(tp, 1, "time stamp")[0][:, 0]
    times = np.asarray(times, float)
    if len(times) != len(a):
        raise InputError(f"{len(a)} poses but {len(times)} time stamps", str(path))
    if origin_lla is None:
        op = Path(str(stem) + ".origin.txt")
        origin_lla = _parse_origin(_load_text(op)[:2000], op) if op.exists() else None
        if origin_lla is None:
            raise InputError("the KITTI poses have no origin: give origin_lla (lat, lon, h)", str(path))
    M = a.reshape(-1, 3, 4)
    return _from_enu(times, M[:, :, 3], M[:, :, :3], np.asarray(origin_lla, float), str(path), "KITTI times")
