"""Free-inertial (INS-only) horizontal error on the real KITTI drive 2011_10_03_0042
(OXTS IMU at 100 Hz, converted to front-right-down), started from the OXTS reference
state at the first epoch, after 10, 30 and 60 s.

Usage: python benchmarks/kitti_free_inertial.py [DRIVE_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from terranav.core import earth, ins, rotation
from terranav.io.kitti import read_oxts

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "kitti_raw_2011_10_03_drive_0042_extract"


def main() -> int:
    drive = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT
    k = read_oxts(drive)
    imu, ref = k.imu, k.reference
    print(f"{drive.name}: {len(imu)} IMU samples; read report: {k.report.summary()}")
    nav0 = ins.nav_from(ref.lla[0], ref.v_n[0], ref.rpy[0])
    nav = ins.mechanize(imu, nav0)
    ne = earth.lla_to_local_ne(nav[:, :3], ref.lla[0])
    ne_ref = earth.lla_to_local_ne(ref.lla, ref.lla[0])
    hor = np.hypot(*(ne[:, :2] - ne_ref[:, :2]).T)
    dyaw = rotation.wrap_deg(np.degrees(rotation.quat_to_euler(nav[:, 6:10])[:, 2] - ref.rpy[:, 2]))
    tr = imu.t - imu.t[0]
    print(f"{'after [s]':>10s} {'horizontal error [m]':>22s} {'yaw error [deg]':>16s}")
    for s in (10.0, 30.0, 60.0):
        i = int(np.searchsorted(tr, s))
        print(f"{s:10.0f} {hor[i]:22.2f} {dyaw[i]:16.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
