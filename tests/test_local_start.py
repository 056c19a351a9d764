"""Starting without GNSS (terranav.estimation.local_start): levelling at rest and in motion against
simulated truth, the given/local initial state, and the local/odom frame columns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from terranav.core import ins
from terranav.core.imu import IMU_PRESETS
from terranav.estimation.local_start import UNKNOWN_HEADING_STD_DEG, initial_state, level_at_start, local_frame_columns
from terranav.sim.imu import corrupt_imu, ideal_imu
from terranav.sim.odometer import simulate_odometer
from terranav.sim.trajectory import TrajectoryBuilder
from terranav.core.types import Trajectory

D2R = math.pi / 180.0
LLA0 = np.array([43.25 * D2R, 76.95 * D2R, 800.0])


def _drive(speed0, pitch0=0.03):
    b = TrajectoryBuilder(LLA0, yaw0=0.7, speed0=speed0, pitch0=pitch0)
    if speed0 == 0.0:
        b = b.cruise(5.0).accelerate(5.0, accel=1.0)
    else:
        # 1 m/s^2 mean over the first second (raised-cosine profile over 2 s)
        b = b.accelerate(speed0 + 2.0, duration=2.0).turn(np.pi / 2, radius=30.0)
    return b.cruise(5.0).build()


@pytest.mark.parametrize("speed0", [0.0, 8.0])
def test_levelling_at_rest_and_in_motion_is_within_its_sigma(speed0):
    traj = _drive(speed0)
    imu0, truth = ideal_imu(traj, 100.0)
    errs = []
    for seed in range(6):
        imu, _ = corrupt_imu(imu0, IMU_PRESETS["mems"], seed=seed)
        odo = simulate_odometer(traj, 10.0, speed_noise_std=0.02, seed=100 + seed).data
        lev = level_at_start(imu, odo, level_s=1.0, accel_bias_sigma=IMU_PRESETS["mems"].accel_bias_sigma)
        assert lev["moving"] == (speed0 > 0)
        errs.append([lev["roll"] - truth.rpy[0, 0], lev["pitch"] - truth.rpy[0, 1], lev["tilt_std"]])
    e = np.array(errs)
    # the tilt error of every draw within 3 sigma, and the sigma not absurdly large (< 2 deg)
    assert np.all(np.abs(e[:, :2]) < 3 * e[:, 2:3]), np.degrees(e)
    assert np.all(e[:, 2] < 2 * D2R)


def test_levelling_in_motion_needs_the_odometer():
    """Accelerating at 1 m/s^2 with no odometer: the window is taken as static and the pitch
    is off by about a/g (5.8 deg); with the odometer the acceleration is removed."""
    traj = _drive(8.0, pitch0=0.0)
    imu, truth = ideal_imu(traj, 100.0)
    odo = simulate_odometer(traj, 10.0, seed=1).data
    no = level_at_start(imu, None, level_s=1.0)
    yes = level_at_start(imu, odo, level_s=1.0)
    assert "assumed at rest" in no["method"]
    assert abs(no["pitch"] - truth.rpy[0, 1]) > 4 * D2R
    # the simulated odometer's interval means lag by half an interval (0.05 s): at this
    # profile's 2 m/s^3 of jerk the window's acceleration is 0.07 m/s^2 off (measured 0.42 deg)
    assert abs(yes["pitch"] - truth.rpy[0, 1]) < 0.7 * D2R
    assert abs(yes["roll"] - truth.rpy[0, 0]) < 0.3 * D2R


def test_initial_state_given_and_unknown_heading():
    traj = _drive(8.0)
    imu, truth = ideal_imu(traj, 100.0)
    odo = simulate_odometer(traj, 10.0, seed=2).data
    nav0, att_std, info = initial_state(imu, odo, LLA0, heading_rad=0.7, heading_std_rad=None)
    assert att_std[2] == pytest.approx(D2R)                 # a given heading: 1 deg by default
    np.testing.assert_allclose(nav0[3:6], truth.v_n[0], atol=0.15)
    assert info["init_heading_known"]
    nav1, att1, info1 = initial_state(imu, odo, LLA0, heading_rad=None, heading_std_rad=None)
    assert att1[2] == pytest.approx(UNKNOWN_HEADING_STD_DEG * D2R) and not info1["init_heading_known"]
    assert np.linalg.norm(nav1[3:5]) == pytest.approx(np.linalg.norm(truth.v_n[0, :2]), abs=0.15)


def test_local_and_odom_frames():
    """A drive north-east at heading 45 deg: 10 m forward is x_odom = 10, y_odom = 0; a point
    to the vehicle's left (north-west) has y_odom > 0; yaw counter-clockwise in odom."""
    h0 = 45 * D2R
    d = np.array([[0.0, 0.0, 0.0], [10 * math.cos(h0), 10 * math.sin(h0), 0.0], [5.0, -5.0, -2.0]])
    from terranav.core import earth

    lla = earth.ned_to_lla(d, LLA0)
    rpy = np.array([[0, 0, h0], [0, 0, h0 + 0.1], [0, 0, h0 - 0.2]])
    tr = Trajectory(np.arange(3.0), lla, np.zeros((3, 3)), rpy)
    c = local_frame_columns(tr, LLA0, h0)
    np.testing.assert_allclose(c["x_odom_m"], [0, 10, 0], atol=1e-6)
    np.testing.assert_allclose(c["y_odom_m"], [0, 0, 5 * math.sqrt(2)], atol=1e-6)
    np.testing.assert_allclose(c["z_odom_m"], [0, 0, 2.0], atol=1e-6)
    np.testing.assert_allclose(c["x_enu_m"], d[:, 1], atol=1e-6)
    np.testing.assert_allclose(c["y_enu_m"], d[:, 0], atol=1e-6)
    np.testing.assert_allclose(c["yaw_odom_deg"], [0.0, -0.1 / D2R, 0.2 / D2R], atol=1e-9)
