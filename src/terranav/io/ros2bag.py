"""A solution as a ROS 2 bag (``nav_msgs/msg/Odometry`` + ``sensor_msgs/msg/NavSatFix``), written
with the :mod:`rosbags` package (no ROS installation needed).

One message of each type per solution epoch, ``header.stamp`` and the bag's receive time
both the epoch's time (UNIX seconds stay UNIX; another clock is written as is, from 0).

``/terranav/odometry`` (Odometry, REP 103): ``header.frame_id = "map"`` is the local ENU
frame (x east, y north, z up) of the solution's first epoch, ``child_frame_id =
"base_link"`` the vehicle (x forward, y left, z up: terranav's FRD body with y and z
negated). ``pose.pose`` is the position in ``map`` and the orientation ``q(map <- base_link)``
(x, y, z, w); ``twist.twist.linear`` the velocity in ``base_link``. Covariances (row-major
6x6, variables x, y, z, rotation about x, y, z) come from the solution's sigmas: position
(``std["pos_ned"]``) and attitude (``std["att"]``, the navigation-frame misalignment, or
``std["rpy"]``) as ENU diagonals, the velocity (``std["vel_ned"]``) rotated into
``base_link`` (a full 3x3 block). The angular twist is not part of a terranav solution: zero,
with variance :data:`UNKNOWN_VARIANCE`; a block whose sigmas the solution lacks is all zero.

``/terranav/fix`` (NavSatFix, REP 145): latitude / longitude [deg], ``altitude`` = the
solution's ellipsoidal height [m], ``position_covariance`` the ENU diagonal of the position
sigmas (``position_covariance_type = 2``, diagonal known; 0 without sigmas), ``status.status
= 0`` (fix), ``service = 1`` (GPS), ``header.frame_id = "base_link"``.

The bag folder is written beside its destination and moved into place at the end: a failed
write leaves no half bag.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from ..core import rotation
from ..core.earth import lla_to_ned
from ..core.exceptions import InputError
from ..core.types import Trajectory

ODOMETRY_TOPIC = "/terranav/odometry"
FIX_TOPIC = "/terranav/fix"
#: variance written for the angular twist, which a solution does not estimate [rad^2/s^2]
UNKNOWN_VARIANCE = 1e6

#: NED -> ENU and FRD -> FLU (each its own inverse)
_T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_T_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def _std(traj: Trajectory, *keys):
    for k in keys:
        if k in traj.std:
            a = np.asarray(traj.std[k], float)
            if a.ndim == 2 and a.shape[1] == 3:
                return a
    return None


def odometry_arrays(traj: Trajectory) -> dict:
    """The Odometry fields of every epoch as arrays (module docstring): ``p_map`` (N, 3),
    ``q_xyzw`` (N, 4), ``v_base`` (N, 3), ``pose_cov`` and ``twist_cov`` (N, 36)."""
    n = len(traj)
    p_map = lla_to_ned(traj.lla, traj.lla[0]) @ _T_ENU_NED.T
    C_bn = rotation.euler_to_dcm(traj.rpy)                       # FRD body -> NED
    C_map_base = _T_ENU_NED @ C_bn @ _T_FLU_FRD                  # FLU base_link -> ENU map
    q = rotation.dcm_to_quat(C_map_base)                          # scalar first
    v_base = np.einsum("nji,nj->ni", C_bn, traj.v_n) @ _T_FLU_FRD.T
    pose_cov = np.zeros((n, 6, 6))
    twist_cov = np.zeros((n, 6, 6))
    sp = _std(traj, "pos_ned", "pos")
    if sp is not None:
        pose_cov[:, [0, 1, 2], [0, 1, 2]] = sp[:, [1, 0, 2]] ** 2
    sa = _std(traj, "att", "rpy")
    if sa is not None:
        pose_cov[:, [3, 4, 5], [3, 4, 5]] = sa[:, [1, 0, 2]] ** 2
    sv = _std(traj, "vel_ned", "vel")
    if sv is not None:
        C_base_n = _T_FLU_FRD @ np.transpose(C_bn, (0, 2, 1))
        twist_cov[:, :3, :3] = np.einsum("nik,nk,njk->nij", C_base_n, sv ** 2, C_base_n)
    twist_cov[:, [3, 4, 5], [3, 4, 5]] = UNKNOWN_VARIANCE
    return {"p_map": p_map, "q_xyzw": q[:, [1, 2, 3, 0]], "v_base": v_base,
            "pose_cov": pose_cov.reshape(n, 36), "twist_cov": twist_cov.reshape(n, 36)}


def _stamps_ns(traj: Trajectory) -> np.ndarray:
    t = np.asarray(traj.t, float)
    if not np.all(np.isfinite(t)) or t[0] < 0:
        i = int(np.argmax(~np.isfinite(t) | (t < 0)))
        raise InputError("a ROS time stamp must be a finite time >= 0 s", traj.source, line=i + 1, field="time_s")
    ns = np.round(t * 1e9).astype(np.int64)
    bad = np.diff(ns) <= 0
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise InputError(f"time stamps {t[i - 1]!r} and {t[i]!r} are equal in nanoseconds", traj.source,
                         line=i + 1, field="time_s")
    return ns


def write_ros2_bag(path, traj: Trajectory, *, storage: str = "sqlite3") -> Path:
    """Write ``traj`` as a ROS 2 bag folder ``path`` (``storage`` "sqlite3" or "mcap"); an
    existing folder of that name is replaced only once the new bag is complete."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if storage not in ("sqlite3", "mcap"):
        raise InputError(f"ROS 2 bag storage must be 'sqlite3' or 'mcap', got {storage!r}", field="storage")
    if len(traj) == 0:
        raise InputError("an empty solution cannot be written", traj.source)
    bad = ~np.isfinite(np.column_stack([traj.lla, traj.v_n, traj.rpy])).all(axis=1)
    if bad.any():
        raise InputError("non-finite value cannot be written", traj.source, line=int(np.argmax(bad)) + 1,
                         field="lla/v_n/rpy")
    ns = _stamps_ns(traj)
    a = odometry_arrays(traj)
    sp = _std(traj, "pos_ned", "pos")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    path = Path(path)
    tmpdir = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    if tmpdir.exists():
        shutil.rmtree(tmpdir)
    tmpdir.mkdir(parents=True)
    tmp = tmpdir / path.name            # the storage file is named after the bag folder
    lat, lon, h = np.degrees(traj.lla[:, 0]), np.degrees(traj.lla[:, 1]), traj.lla[:, 2]
    fix_cov = np.zeros((len(traj), 9))
    if sp is not None:
        fix_cov[:, [0, 4, 8]] = sp[:, [1, 0, 2]] ** 2
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    try:
        with Writer(tmp, version=8, storage_plugin=plugin) as w:
            co = w.add_connection(ODOMETRY_TOPIC, "nav_msgs/msg/Odometry", typestore=ts)
            cf = w.add_connection(FIX_TOPIC, "sensor_msgs/msg/NavSatFix", typestore=ts)
            status = T["sensor_msgs/msg/NavSatStatus"](status=0, service=1)
            for k in range(len(traj)):
                stamp = T["builtin_interfaces/msg/Time"](sec=int(ns[k] // 1_000_000_000),
                                                         nanosec=int(ns[k] % 1_000_000_000))
                p, q, v = a["p_map"][k], a["q_xyzw"][k], a["v_base"][k]
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                                   w=float(q[3])))
                twist = T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2])),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
                odo = T["nav_msgs/msg/Odometry"](
                    header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=a["pose_cov"][k].copy()),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                                      covariance=a["twist_cov"][k].copy()))
                fix = T["sensor_msgs/msg/NavSatFix"](
                    header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link"), status=status,
                    latitude=float(lat[k]), longitude=float(lon[k]), altitude=float(h[k]),
                    position_covariance=fix_cov[k].copy(), position_covariance_type=2 if sp is not None else 0)
                w.write(co, int(ns[k]), ts.serialize_cdr(odo, "nav_msgs/msg/Odometry"))
                w.write(cf, int(ns[k]), ts.serialize_cdr(fix, "sensor_msgs/msg/NavSatFix"))
        if path.exists():
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return path
