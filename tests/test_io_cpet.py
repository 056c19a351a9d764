"""CPET rover run 3 reader."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import rotation
from terranav.core.exceptions import InputError
from terranav.io import cpet

RUN = "cpet_planetary_rover_run3"


def test_imu_time_base_and_frame(shared_data):
    d = shared_data(RUN)
    imu, rep = cpet.read_imu(d / "imu.csv")
    assert len(imu) == 73453 and imu.t[0] == 0.0 and "absolute time unknown" in imu.time_base
    assert np.allclose(imu.accel[:400].mean(axis=0), [0.305, 0.156, -9.799], atol=0.02)
    imu2, _ = cpet.read_imu(d / "imu.csv", t0_unix="estimate")
    assert imu2.t[0] == pytest.approx(cpet.IMU_T0_UNIX_ESTIMATE)
    gps, _ = cpet.read_gps(d / "gps.csv")
    assert len(gps) == 7344 and gps.t[0] == pytest.approx(1536097405.947, abs=1e-3)


def test_ground_truth_heading_true_north(shared_data):
    ref, rep = cpet.read_ground_truth(shared_data(RUN) / "ground_truth_pose.csv")
    assert len(ref) == 800
    gam = np.degrees(ref.extra["convergence_rad"])
    assert gam.mean() == pytest.approx(1.146, abs=0.01)
    sp = np.hypot(ref.v_n[:, 0], ref.v_n[:, 1])
    m = sp > 0.3
    d = np.degrees(rotation.wrap_angle(ref.rpy[m, 2] - np.arctan2(ref.v_n[m, 1], ref.v_n[m, 0])))
    assert abs(np.median(d)) < 1.0           # skid steer drives where it points; the wrong sign gives ~2 deg
    assert any("differentiated" in n for n in rep.notes)


def test_malformed_gt(shared_data, tmp_path):
    p = tmp_path / "gt.csv"
    lines = (shared_data(RUN) / "ground_truth_pose.csv").read_text().splitlines()
    x = lines[10].split(",")
    x[12] = str(float(x[12]) + 5.0)      # yaw column inconsistent with the quaternion
    lines[10] = ",".join(x)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        cpet.read_ground_truth(p)
    assert e.value.line == 11 and e.value.field == "yaw_enu_deg"


def test_estimate_imu_start_from_imu_and_gps_only(shared_data):
    """The heading-vs-course match recovers the lost IMU start without the ground truth;
    PROVENANCE's value (from the ground-truth yaw rate) is independent of it."""
    d = shared_data(RUN)
    imu, _ = cpet.read_imu(d / "imu.csv")
    gps, _ = cpet.read_gps(d / "gps.csv")
    est = cpet.estimate_imu_start(imu, gps)
    assert abs(est.t0_unix - cpet.IMU_T0_UNIX_ESTIMATE) < 1.0
    assert est.score > 0.8 and est.score > 2.5 * np.nanmedian(est.scores)
    # a candidate 20 s away is clearly worse
    far = np.abs(est.grid_s - (est.t0_unix - gps.t[0] + 20.0)) < 0.13
    assert np.nanmax(est.scores[far]) < est.score - 0.1


def test_estimate_imu_start_needs_motion(shared_data):
    d = shared_data(RUN)
    imu, _ = cpet.read_imu(d / "imu.csv")
    gps, _ = cpet.read_gps(d / "gps.csv")
    with pytest.raises(InputError, match="course samples"):
        cpet.estimate_imu_start(imu, gps, min_speed=50.0)
