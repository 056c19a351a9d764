"""SplineTrajectory (terranav.sim.from_trajectory): a sampled drive turned into an exactly
differentiable one. It reproduces an analytic drive, its ideal IMU mechanizes back onto
it, and on KITTI its synthesized IMU agrees with the real OXTS IMU."""

from __future__ import annotations

import numpy as np
import pytest
from _sim_drives import turning_drive

from terranav.core import earth, ins
from terranav.estimation import timecal
from terranav.core.exceptions import InputError
from terranav.sim.from_trajectory import SplineTrajectory
from terranav.sim.gnss import simulate_gnss
from terranav.sim.imu import ideal_imu
from terranav.core.types import Trajectory

D2R = np.pi / 180.0


@pytest.fixture(scope="module")
def drive():
    traj = turning_drive()
    return traj, SplineTrajectory(traj.sample(50.0), knot_spacing_s=0.25)


def test_reproduces_an_analytic_drive(drive):
    """Fitted to the 50 Hz samples of an analytic drive with six turns (measured: 15 um,
    0.35 mm/s, 0.0005 deg, specific force within 14 mm/s^2)."""
    traj, sp = drive
    t = traj.times(100.0)[5:-5]
    a, b = traj.evaluate(t), sp.evaluate(t)
    ne = earth.lla_to_local_ne(b.lla, a.lla[0]) - earth.lla_to_local_ne(a.lla, a.lla[0])
    assert np.abs(ne).max() < 1e-4 and sp.fit_residual["position_max_m"] < 1e-4
    assert np.abs(b.v_n - a.v_n).max() < 2e-3
    assert np.degrees(np.abs(b.rpy - a.rpy).max()) < 0.005
    assert np.abs(b.f_b - a.f_b).max() < 0.05
    assert np.sqrt(np.mean((b.omega_ib_b - a.omega_ib_b) ** 2)) < 1e-4
    assert sp.total_distance == pytest.approx(traj.total_distance, rel=1e-4)


def test_its_ideal_imu_mechanizes_back_onto_it(drive):
    """The specific force and rates are exact for the spline: free inertial from its own
    state stays on it (measured: 0.2 mm after 60 s, 11 mm after 176 s)."""
    _, sp = drive
    imu, truth = ideal_imu(sp, 100.0, kind="increment")
    nav = ins.mechanize(imu, ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0]))
    ne = earth.lla_to_local_ne(nav[:, :3], truth.lla[0]) - earth.lla_to_local_ne(truth.lla, truth.lla[0])
    k60 = np.searchsorted(imu.t, imu.t[0] + 60.0)
    assert np.hypot(*ne[k60, :2]) < 2e-3 and np.hypot(*ne[-1, :2]) < 0.05
    # and the GNSS simulator runs on it, lever arm included
    g = simulate_gnss(sp, 1.0, sigma_ned=(0.0, 0.0, 0.0), lever_arm_b=(1.0, 0.5, -1.2)).data
    st = sp.evaluate(g.t)
    d_e = earth.lla_to_ecef(g.lla) - earth.lla_to_ecef(st.lla)
    d_n = np.einsum("nij,nj->ni", earth.C_en(st.lla[:, 0], st.lla[:, 1]), d_e)
    np.testing.assert_allclose(d_n, np.einsum("nij,j->ni", st.C_bn, [1.0, 0.5, -1.2]), atol=1e-6)


@pytest.mark.slow
def test_kitti_reference_gives_the_oxts_imu(shared_data):
    """Along the OXTS solution of KITTI 0042 (0.5 s knots), the synthesized IMU agrees with
    the recorded one (re-timed by timecal's +52 ms). Measured: mean differences 3 mm/s^2 and
    0.004 deg/s; rms 0.10 / 0.14 / 0.32 m/s^2 (vibration the spline smooths) and a yaw-rate
    rms of 0.15 deg/s against a 7.1 deg/s signal; path 2601.2 m (PROVENANCE: 2602.6 m)."""
    from terranav.io import kitti

    ox = kitti.read_oxts(shared_data("kitti_raw_2011_10_03_drive_0042_extract"))
    sp = SplineTrajectory(ox.reference, knot_spacing_s=0.5)
    assert sp.total_distance == pytest.approx(2602.6, rel=2e-3)
    assert sp.fit_residual["position_rms_m"] < 0.02
    imu = timecal.apply_offset(ox.imu, 0.052)
    k = (imu.t > sp.t_start + 1.0) & (imu.t < sp.t_end - 1.0)
    st = sp.evaluate(imu.t[k])
    df, dw = imu.accel[k] - st.f_b, imu.gyro[k] - st.omega_ib_b
    assert np.abs(df.mean(axis=0)).max() < 0.02 and np.sqrt(np.mean(df[:, :2] ** 2)) < 0.25
    assert np.degrees(np.abs(dw.mean(axis=0)).max()) < 0.02
    assert np.degrees(np.sqrt(np.mean(dw[:, 2] ** 2))) < 0.3


def test_bad_input():
    t = np.arange(0.0, 10.0, 0.1)
    lla = np.c_[np.full_like(t, 0.8), 0.1 + 1e-6 * t, np.zeros_like(t)]
    ref = Trajectory(t, lla, np.zeros((len(t), 3)), np.zeros((len(t), 3)), source="ref.csv")
    with pytest.raises(InputError, match="at least 8 samples"):
        SplineTrajectory(ref, knot_spacing_s=5.0)
    with pytest.raises(InputError, match="positive"):
        SplineTrajectory(ref, knot_spacing_s=0.0)
    rpy = np.zeros((len(t), 3))
    rpy[::3] = np.nan                                       # rows without attitude are left out
    sp = SplineTrajectory(Trajectory(t, lla, np.zeros((len(t), 3)), rpy), knot_spacing_s=0.5)
    assert sp.t_start == 0.1 and sp.t_end == pytest.approx(9.8)
    with pytest.raises(InputError, match="outside"):
        sp.evaluate([20.0])
