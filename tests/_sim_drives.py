"""Simulated drives shared by several test modules."""

from __future__ import annotations

import numpy as np

from terranav.sim.trajectory import TrajectoryBuilder

D2R = np.pi / 180.0


def turning_drive():
    """A ~3-minute land-vehicle drive from 8 m/s with six turns (radii 25-50 m) and three
    speed changes, at 43.25 N, 76.95 E, 800 m: excitation for biases and time offsets."""
    lla0 = np.array([43.25 * D2R, 76.95 * D2R, 800.0])
    return (TrajectoryBuilder(lla0, yaw0=0.3, speed0=8.0)
            .cruise(10.0).turn(np.pi / 2, radius=40.0).accelerate(15.0, accel=1.5).cruise(15.0)
            .turn(-np.pi, radius=30.0).cruise(10.0).turn(np.pi / 3, rate=0.2).accelerate(8.0, accel=1.0)
            .turn(-np.pi / 2, radius=25.0).cruise(10.0).turn(np.pi, radius=35.0).accelerate(14.0, accel=1.2)
            .turn(-np.pi / 2, radius=50.0).cruise(10.0).build())
