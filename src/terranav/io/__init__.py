"""Readers and writers, one module per format.

* :mod:`terranav.io.kitti`     -- KITTI raw OXTS (sync/extract, folder or zip); GNSS/odometer simulators
* :mod:`terranav.io.nmea`      -- NMEA 0183 logs (GGA/RMC/VTG/GST/GSA/ZDA) -> GNSS fixes
* :mod:`terranav.io.table`     -- any CSV/Parquet through a declared column mapping and units
* :mod:`terranav.io.rosbag`    -- ROS1/ROS2 bags (sensor_msgs/Imu, NavSatFix, nav_msgs/Odometry, TwistStamped)
* :mod:`terranav.io.kfgins`    -- KF-GINS text formats (IMU increments, GNSS, nav result, IMU errors)
* :mod:`terranav.io.comma2k19` -- comma2k19 converted CSVs; :func:`~terranav.io.comma2k19.load_demo`
* :mod:`terranav.io.cpet`      -- CPET planetary rover run 3 (NaveGo conversion)
* :mod:`terranav.io.writers`   -- solution writers: CSV, Parquet, KML, GeoJSON (atomic)

Every reader validates its input, raises :class:`~terranav.core.exceptions.InputError` naming the
file, line and field, and returns a :class:`ReadReport` of everything it repaired, dropped
or flagged. Formats, frames and sign conventions: ``docs/formats.md``.
"""

from ._common import ReadReport, atomic_open, atomic_path
from .writers import write_csv, write_geojson, write_kml, write_parquet, write_solution

__all__ = ["ReadReport", "atomic_open", "atomic_path", "write_csv", "write_geojson", "write_kml",
           "write_parquet", "write_solution"]
