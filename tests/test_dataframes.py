"""pandas in and out, and the time bases at the edges (terranav.core.timebase, terranav.io.dataframes)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from terranav.core import timebase
from terranav.core.exceptions import InputError
from terranav.core.types import GnssData, ImuData, OdometerData, Trajectory

T0 = 1317652458.154412         # a KITTI 0042 time stamp, UNIX seconds


def _imu_frame(n=200, rate=100.0):
    t = T0 + np.arange(n) / rate
    return pd.DataFrame({"timestamp": t, "wx": np.full(n, 0.5), "wy": np.zeros(n), "wz": np.full(n, 1.0),
                         "ax": np.zeros(n), "ay": np.zeros(n), "az": np.full(n, -1.0)})


IMU_COLS = {"gyro_x": "wx", "gyro_y": "wy", "gyro_z": "wz", "accel_x": "ax", "accel_y": "ay", "accel_z": "az"}


def test_nanoseconds_taken_for_seconds_are_refused():
    df = _imu_frame()
    t_ns = pd.to_datetime(df.timestamp, unit="s").astype("int64").to_numpy()      # 1.3e18
    with pytest.raises(InputError, match="nanoseconds"):
        ImuData(t_ns.astype(float), np.zeros((len(df), 3)), np.tile([0, 0, -9.8], (len(df), 1)))
    with pytest.raises(InputError, match="milliseconds"):
        ImuData(t_ns / 1e6, np.zeros((len(df), 3)), np.tile([0, 0, -9.8], (len(df), 1)))


def test_datetimes_are_converted_not_misread():
    df = _imu_frame()
    when = pd.to_datetime(df.timestamp, unit="s")
    imu = ImuData(when, np.zeros((len(df), 3)), np.tile([0, 0, -9.8], (len(df), 1)))
    assert imu.t[0] == pytest.approx(T0, abs=1e-6)
    assert np.diff(imu.t) == pytest.approx(np.full(len(df) - 1, 0.01), abs=1e-6)
    assert "UNIX" in imu.time_base and "UTC" in imu.time_base
    # a time-zone aware index is converted to UTC (the same instants)
    local = pd.DatetimeIndex(when).tz_localize("UTC").tz_convert("Europe/Berlin")
    imu2 = ImuData(local, imu.gyro, imu.accel)
    np.testing.assert_allclose(imu2.t, imu.t, atol=1e-6)
    with pytest.raises(InputError, match="NaT"):
        ImuData(pd.DatetimeIndex([when[0], pd.NaT] + list(when[2:])), imu.gyro, imu.accel)


def test_imu_from_dataframe_with_units_and_a_datetime_index():
    df = _imu_frame()
    imu = ImuData.from_dataframe(df, IMU_COLS, {"gyro": "deg/s", "accel": "g"}, time="timestamp")
    np.testing.assert_allclose(imu.gyro[0], np.radians([0.5, 0.0, 1.0]))
    np.testing.assert_allclose(imu.accel[0], [0, 0, -9.80665])
    assert imu.t[0] == T0
    # the same data indexed by time, with per-axis units
    di = df.set_index(pd.to_datetime(df.timestamp, unit="s"))
    imu2 = ImuData.from_dataframe(di, IMU_COLS, {"gyro_x": "deg/s", "gyro_y": "deg/s", "gyro_z": "deg/s",
                                                 "accel": "g"})
    np.testing.assert_allclose(imu2.t, imu.t, atol=1e-6)
    np.testing.assert_allclose(imu2.gyro, imu.gyro)
    # numeric time in nanoseconds, declared as such
    dn = df.assign(timestamp=np.round(df.timestamp * 1e9))
    imu3 = ImuData.from_dataframe(dn, IMU_COLS, {"gyro": "deg/s", "accel": "g", "time": "ns"})
    np.testing.assert_allclose(imu3.t, imu.t, atol=1e-6)


def test_from_dataframe_errors_name_the_column_and_unit():
    df = _imu_frame()
    with pytest.raises(InputError, match="no column 'gyro_x'"):
        ImuData.from_dataframe(df)
    with pytest.raises(InputError, match="not a rate unit"):
        ImuData.from_dataframe(df, IMU_COLS, {"gyro": "m"})
    with pytest.raises(InputError, match="nanoseconds"):
        ImuData.from_dataframe(df.assign(timestamp=df.timestamp * 1e9), IMU_COLS, {"accel": "g"})
    g = pd.DataFrame({"time": [0.0, 1.0], "lat": [0.8, 0.8], "lon_deg": [8.0, 8.0], "height_m": [100.0, 100.0]})
    with pytest.raises(InputError, match="angles have no default"):
        GnssData.from_dataframe(g, {"lat": "lat"})


def test_gnss_and_odometer_from_dataframe():
    g = pd.DataFrame({"time": [0.0, 1.0, 2.0], "lat_deg": [49.0, 49.0001, 49.0002], "lon_deg": [8.4] * 3,
                      "height_m": [110.0] * 3, "sn": [300.0] * 3, "se": [300.0] * 3, "sd": [500.0] * 3})
    gn = GnssData.from_dataframe(g, {"std_n": "sn", "std_e": "se", "std_d": "sd"},
                                 {"std_n": "cm", "std_e": "cm", "std_d": "cm"})
    np.testing.assert_allclose(gn.lla[1], [np.radians(49.0001), np.radians(8.4), 110.0])
    np.testing.assert_allclose(gn.std_ned[0], [3.0, 3.0, 5.0])
    with pytest.raises(InputError, match="give all of"):
        GnssData.from_dataframe(g, {"std_n": "sn"}, {"std_n": "cm"})
    o = pd.DataFrame({"t": [0.0, 0.1, 0.2], "v": [36.0, 36.0, 37.0]})
    od = OdometerData.from_dataframe(o, {"speed": "v"}, {"speed": "km/h"})
    np.testing.assert_allclose(od.speed, [10.0, 10.0, 37 / 3.6])


def test_gps_time_with_leap_seconds():
    # 2011-10-03 12:34:18 UTC: GPS - UTC = 15 s; GPS week 1656 (independent: the GPS week of
    # 2011-10-03 is 1656, and 15 leap seconds were in force from 2009 to mid-2012)
    u = pd.Timestamp("2011-10-03 12:34:18", tz="UTC").timestamp()
    week, tow = timebase.unix_to_gps([u])
    assert week[0] == 1656
    assert tow[0] == pytest.approx(1 * 86400 + 12 * 3600 + 34 * 60 + 18 + 15)
    assert timebase.gps_to_unix(week, tow)[0] == pytest.approx(u)
    # the GPS epoch and a date after the last leap second (2017: 18 s)
    assert tuple(np.r_[timebase.unix_to_gps([timebase.GPS_EPOCH_UNIX])].ravel()) == (0, 0.0)
    u2 = pd.Timestamp("2024-01-01", tz="UTC").timestamp()
    assert timebase.gps_minus_utc([u2])[0] == 18
    w2, s2 = timebase.unix_to_gps([u2])
    assert timebase.gps_to_unix(w2, s2)[0] == pytest.approx(u2)
    assert timebase.iso8601_utc([u], digits=3)[0] == "2011-10-03T12:34:18.000Z"


def test_trajectory_to_dataframe():
    n = 50
    t = T0 + np.arange(n) * 0.1
    lla = np.column_stack([np.full(n, np.radians(49.0)), np.full(n, np.radians(8.4)), np.full(n, 110.0)])
    tr = Trajectory(t, lla, np.zeros((n, 3)), np.zeros((n, 3)), time_base="UNIX seconds (UTC)",
                    std={"pos_ned": np.ones((n, 3))}, extra={"q_bn": np.zeros((n, 4)), "flag": np.zeros(n)})
    df = tr.to_dataframe()
    assert isinstance(df.index, pd.DatetimeIndex) and str(df.index.tz) == "UTC"
    assert abs((df.index[3] - pd.Timestamp(t[3] * 1e9, unit="ns", tz="UTC")).total_seconds()) < 1e-6
    assert df.index[1] - df.index[0] == pd.Timedelta(milliseconds=100)
    assert {"lat_deg", "lon_deg", "std_pos_n_m", "gps_week", "gps_tow_s", "flag"} <= set(df.columns)
    assert "q_bn_0" not in df.columns
    assert df.lat_deg.iloc[0] == pytest.approx(49.0)
    # a non-UNIX clock: indexed by seconds
    tr2 = Trajectory(np.arange(n) * 0.1, lla, np.zeros((n, 3)), np.zeros((n, 3)), time_base="sim")
    d2 = tr2.to_dataframe()
    assert d2.index.name == "time_s" and "gps_week" not in d2.columns
