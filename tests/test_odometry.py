"""Odometry models (terranav.estimation.odometry) against analytic cases and a simulated drive."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import ins, rotation
from terranav.core.exceptions import InputError
from terranav.estimation.odometry import (axle_speed, bicycle, dead_reckon, differential_drive, gyro_yaw_rate,
                               meters_per_tick, min_turn_radius, odometry_navigator, speed_from_poses,
                               ticks_to_speed, wheel_yaw_rate)


def test_ticks_to_speed_and_resolution():
    mpt = meters_per_tick(100, 0.3)
    assert mpt == pytest.approx(2 * np.pi * 0.3 / 100)
    t = np.arange(0.0, 1.01, 0.1)
    ticks = np.column_stack([np.arange(len(t)) * 50, np.arange(len(t)) * 55])
    to, v = ticks_to_speed(t, ticks, ticks_per_rev=100, wheel_radius_m=[0.3, 0.3])
    np.testing.assert_allclose(to, t[1:])
    np.testing.assert_allclose(v[:, 0], 50 * mpt / 0.1)
    np.testing.assert_allclose(v[:, 1], 55 * mpt / 0.1)
    tm, _ = ticks_to_speed(t, ticks[:, 0], mpt, stamp="mid")
    np.testing.assert_allclose(tm, t[1:] - 0.05)
    with pytest.raises(InputError):
        ticks_to_speed(t[::-1], ticks, mpt)
    with pytest.raises(InputError):
        ticks_to_speed(t, ticks)


def test_axle_speed_and_yaw_rate_signs():
    assert axle_speed(2.0, 4.0) == 3.0
    # faster left wheel turns right: positive yaw rate about down (NED)
    assert wheel_yaw_rate(4.0, 2.0, 1.0) == pytest.approx(2.0)
    assert wheel_yaw_rate(2.0, 4.0, 1.0) < 0
    with pytest.raises(InputError):
        wheel_yaw_rate(1.0, 1.0, 0.0)


def test_differential_drive_circle_exact():
    """Constant wheel speeds: a circle of radius u / w, closed after one period."""
    b, vl, vr = 1.5, 6.0, 4.0
    u, w = 5.0, (vl - vr) / b
    T = 2 * np.pi / w
    t = np.linspace(0.0, T, 200)           # coarse steps: the arc integration is exact
    dr = differential_drive(t, np.full_like(t, vl), np.full_like(t, vr), b, heading0=0.0)
    R = u / w
    # heading 0 (north), turning right: centre to the east
    np.testing.assert_allclose(np.hypot(dr.north, dr.east - R), R, atol=1e-9)
    assert abs(dr.north[-1]) < 1e-9 and abs(dr.east[-1]) < 1e-9
    np.testing.assert_allclose(dr.heading[-1], 2 * np.pi, atol=1e-12)
    # gyro heading replaces the wheel yaw rate
    dr2 = differential_drive(t, np.full_like(t, vl), np.full_like(t, vr), b, yaw_rate=np.zeros_like(t))
    np.testing.assert_allclose(dr2.east, 0.0, atol=1e-12)
    np.testing.assert_allclose(dr2.north[-1], u * T)


@pytest.mark.parametrize("odometry", ["rear", "front"])
def test_bicycle_turn_radius(odometry):
    L, delta, v = 2.7, np.radians(10.0), 8.0
    t = np.linspace(0.0, 20.0, 101)
    dr = bicycle(t, np.full_like(t, v), np.full_like(t, delta), L, odometry=odometry)
    R = L / np.tan(delta)    # rear-axle turn radius
    np.testing.assert_allclose(np.hypot(dr.north, dr.east - R), R, atol=1e-9)
    w = v * np.tan(delta) / L if odometry == "rear" else v * np.sin(delta) / L
    np.testing.assert_allclose(dr.yaw_rate, w)
    # steering beyond the maximum is clipped, and said
    d2 = bicycle(t, np.full_like(t, v), np.full_like(t, np.radians(60.0)), L, max_steering_rad=np.radians(30.0))
    assert "clipped" in d2.model
    np.testing.assert_allclose(np.hypot(d2.north, d2.east - min_turn_radius(L, np.radians(30.0))),
                               min_turn_radius(L, np.radians(30.0)), atol=1e-9)


def test_dead_reckon_rejects_bad_input():
    with pytest.raises(InputError):
        dead_reckon([0.0, 0.0], [1.0, 1.0], [0.0, 0.0])
    with pytest.raises(InputError):
        dead_reckon([0.0, 1.0], [1.0, np.nan], [0.0, 0.0])


def test_speed_from_poses():
    t = np.linspace(0, 10, 101)
    R, w = 20.0, 0.1
    yaw = w * t            # counter-clockwise circle in the odom frame
    x, y = R * np.sin(yaw), R * (1 - np.cos(yaw))
    tm, v = speed_from_poses(t, x, y, yaw)
    np.testing.assert_allclose(tm, 0.5 * (t[1:] + t[:-1]))
    # chord over arc: v R w sinc
    np.testing.assert_allclose(v, R * w * np.sinc(w * 0.1 / (2 * np.pi)), rtol=1e-9)
    _, vb = speed_from_poses(t, -x, -y, yaw)
    assert np.all(vb < 0)


def test_odometry_navigator_on_simulated_drive():
    """Exact wheel speed + exact gyro: the odometry navigator follows the truth to
    within the 2-D model error (no slope, no bank here: decimetres over 1.2 km)."""
    from terranav.core import earth
    from terranav.sim.imu import ideal_imu
    from terranav.sim.odometer import simulate_odometer
    from terranav.sim.trajectory import TrajectoryBuilder

    b = TrajectoryBuilder(np.array([np.radians(45.0), np.radians(7.0), 100.0]), yaw0=0.5, speed0=12.0)
    b.cruise(20).turn(np.pi / 2, radius=50).cruise(30).turn(-np.pi, radius=40).cruise(20)
    traj = b.build()
    imu, truth = ideal_imu(traj, 100.0, kind="rate")
    odo = simulate_odometer(traj, 50.0, meters_per_tick=0.002, seed=1)
    # the simulated speed is the previous interval's mean: stamp it at the middle
    from terranav.core.types import OdometerData
    o = OdometerData(odo.data.t[1:] - 0.01, odo.data.speed[1:])
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    # the ideal gyro senses the Earth rate too (down component -w_ie sin(lat)): remove it
    # as a known z bias
    tr = odometry_navigator(imu, o, nav0, gyro_bias_z=-earth.OMEGA_IE * np.sin(truth.lla[0, 0]))
    ne = earth.lla_to_local_ne(tr.lla, truth.lla[0])
    ne_t = earth.lla_to_local_ne(np.column_stack([np.interp(tr.t, truth.t, truth.lla[:, j]) for j in range(3)]),
                                 truth.lla[0])
    err = np.hypot(*(ne[:, :2] - ne_t[:, :2]).T)
    assert traj.total_distance > 1000 and err.max() < 0.3
    # the gyro yaw rate of a level drive is the truth's yaw rate
    r = gyro_yaw_rate(imu, truth.rpy[0])
    dpsi = np.gradient(np.unwrap(truth.rpy[:, 2]), truth.t)
    assert np.max(np.abs(r - dpsi)[5:-5]) < 1e-3 + earth.OMEGA_IE
    assert rotation.wrap_angle(tr.rpy[-1, 2] - truth.rpy[-1, 2]) == pytest.approx(0.0, abs=1e-3)
