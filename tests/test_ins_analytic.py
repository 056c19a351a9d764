"""The strapdown mechanization against exact simulated motion and the classic
analytic INS error behaviour (Schuler oscillation, bias-induced drift).

Measured on the reference machine (recorded for the report):
* 1-hour 100 Hz drive (47.6 km, turns, hills, stops): 0.035 m horizontal,
  2e-6 deg attitude, 0.24 m vertical (free, unstable channel); the error scales as
  dt^2 (0.146 m at 50 Hz, 0.0085 m at 200 Hz), i.e. it is the mechanization's
  second-order algorithm error, not the truth's.
* Schuler period from a 1 mrad roll tilt at 45 deg: 84.30 min (theory 84.46 min).
* 0.1 mg accelerometer bias, 60 s: 1.79916 m vs 1/2 b t^2 = 1.8 m (-0.047 %, the
  Schuler term -(w_s t)^2/12); 2 deg/h gyro bias, 120 s: 27.351 m vs
  (1/6) g b t^3 = 27.381 m (-0.11 %, the Schuler term -(w_s t)^2/20).
"""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import earth, ins, rotation
from terranav.sim import TrajectoryBuilder, demo_drive, ideal_imu

LLA45 = np.array([np.radians(45.0), np.radians(7.0), 300.0])


def _errors(nav, truth):
    """Horizontal position error [m], vertical error [m] and attitude error [deg]."""
    ne = earth.lla_to_local_ne(nav[:, :3], truth.lla[0]) - earth.lla_to_local_ne(truth.lla, truth.lla[0])
    q_true = rotation.euler_to_quat(truth.rpy)
    dq = rotation.quat_mult(rotation.quat_conj(q_true), nav[:, 6:10])
    att = np.degrees(np.linalg.norm(rotation.quat_to_rotvec(dq), axis=1))
    return np.hypot(ne[:, 0], ne[:, 1]), ne[:, 2], att


def _stationary(duration, rate_hz, lla=LLA45, yaw=0.0):
    traj = TrajectoryBuilder(lla, yaw0=yaw).stand(duration).build(grid_step=10.0)
    return ideal_imu(traj, rate_hz)


def test_one_hour_drive_free_inertial_matches_truth():
    traj = demo_drive(3600.0)
    imu, truth = ideal_imu(traj, 100.0, 0.0, 3600.0)
    assert len(imu) == 360001
    # the drive really has turns and hills
    assert np.ptp(np.unwrap(truth.rpy[:, 2])) > np.pi
    assert np.degrees(np.abs(truth.rpy[:, 1]).max()) > 3.0
    assert traj.total_distance > 30e3
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    nav = ins.mechanize(imu, nav0)
    hor, _, att = _errors(nav, truth)
    assert hor.max() < 0.5, f"horizontal error {hor.max():.3f} m"
    assert att.max() < 0.005, f"attitude error {att.max():.2e} deg"
    # velocity agrees to mm/s
    assert np.abs(nav[:, 3:5] - truth.v_n[:, :2]).max() < 5e-3


def test_mechanization_error_is_second_order_in_step():
    """Over 10 min of the drive the error falls ~4x per halving of dt: the residual is
    the mechanization's algorithm error, so the truth is consistent beyond it."""
    traj = demo_drive(700.0)
    errs = []
    for rate in (50.0, 100.0):
        imu, truth = ideal_imu(traj, rate, 0.0, 600.0)
        nav = ins.mechanize(imu, ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0]))
        errs.append(_errors(nav, truth)[0].max())
    assert errs[1] < 0.05
    assert 2.5 < errs[0] / errs[1] < 6.0, errs


def _free_horizontal(imu, nav0, h0):
    """Mechanize step by step with the (unstable) vertical channel held at the truth
    (perfect height aiding); returns the NED velocity history."""
    nav = nav0.copy()
    mem = np.zeros(ins.MEM_SIZE)
    opts = ins.InsOptions().to_array()
    fn = np.empty(3)
    g, a, t = imu.gyro, imu.accel, imu.t
    v = np.zeros((len(t), 3))
    pos = np.zeros((len(t), 3))
    pos[0] = nav[:3]
    for k in range(1, len(t)):
        ins.ins_step_s(nav, mem, g[k], a[k], g[k - 1], a[k - 1], t[k] - t[k - 1], opts, fn)
        nav[2] = h0
        nav[5] = 0.0
        mem[2] = 0.0
        mem[5] = 0.0
        v[k] = nav[3:6]
        pos[k] = nav[:3]
    return v, pos


def test_schuler_period_from_initial_tilt():
    imu, truth = _stationary(4 * 3600.0, 10.0)
    tilt = 1e-3
    nav0 = ins.nav_from(LLA45, [0.0, 0.0, 0.0], [tilt, 0.0, 0.0])
    v, _ = _free_horizontal(imu, nav0, LLA45[2])
    ve = v[:, 1]
    t = imu.t
    # amplitude of the east-velocity oscillation: g * tilt / w_s
    r_m, r_n = earth.radii(LLA45[0])
    radius = np.sqrt(r_m * r_n) + LLA45[2]
    g = earth.gravity(LLA45[0], LLA45[2])
    w_s = np.sqrt(g / radius)
    assert np.abs(ve).max() == pytest.approx(g * tilt / w_s, rel=0.03)
    # zero crossings (linear interpolation); the oscillation starts from zero at t = 0
    s = np.sign(ve[1:])
    i = np.where(s[1:] * s[:-1] < 0)[0] + 1
    tc = t[i] - ve[i] * (t[i + 1] - t[i]) / (ve[i + 1] - ve[i])
    tc = np.concatenate([[0.0], tc])
    assert len(tc) >= 5
    # crossings in the same direction are one period apart (insensitive to slow offsets)
    period = np.mean(tc[2:] - tc[:-2]) / 60.0
    theory = 2.0 * np.pi / w_s / 60.0
    assert theory == pytest.approx(84.4, rel=1e-3)
    assert period == pytest.approx(84.4, rel=0.01), f"Schuler period {period:.2f} min"
    assert period == pytest.approx(theory, rel=0.01)


def test_accelerometer_bias_gives_half_b_t_squared():
    imu, truth = _stationary(60.0, 100.0)
    b = 1e-3  # m/s^2 (0.1 mg) on the forward (north) axis
    acc = imu.accel.copy()
    acc[:, 0] += b * np.diff(imu.t, prepend=imu.t[0] - 0.01)
    biased = type(imu)(imu.t, imu.gyro, acc, kind="increment")
    nav = ins.mechanize(biased, ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0]))
    ne = earth.lla_to_local_ne(nav[:, :3], truth.lla[0])
    tt = imu.t - imu.t[0]
    expected = 0.5 * b * tt**2
    sel = tt >= 10.0
    # 0.5 % covers the Schuler feedback (w_s t)^2 / 12 = 5e-4 at 60 s
    np.testing.assert_allclose(ne[sel, 0], expected[sel], rtol=5e-3)
    # the only cross-track term: Coriolis on v_N = b t deflects east by (w_ie sin(lat) / 3) b t^3
    coriolis_e = earth.OMEGA_IE * np.sin(LLA45[0]) / 3.0 * b * tt[-1] ** 3
    assert ne[-1, 1] == pytest.approx(coriolis_e, rel=0.02)
    assert ne[-1, 0] == pytest.approx(1.8, rel=5e-3)
    # and the small deficit is the Schuler feedback: 1/2 b t^2 (1 - (w_s t)^2 / 12 + ...)
    w_s2 = earth.gravity(LLA45[0], LLA45[2]) / (np.sqrt(np.prod(earth.radii(LLA45[0]))) + LLA45[2])
    assert ne[-1, 0] / expected[-1] - 1.0 == pytest.approx(-w_s2 * tt[-1] ** 2 / 12.0, abs=5e-5)


def test_gyro_bias_gives_one_sixth_g_b_t_cubed():
    imu, truth = _stationary(120.0, 100.0)
    b = np.radians(2.0) / 3600.0  # 2 deg/h on the roll (north) axis
    gyr = imu.gyro.copy()
    gyr[:, 0] += b * np.diff(imu.t, prepend=imu.t[0] - 0.01)
    biased = type(imu)(imu.t, gyr, imu.accel, kind="increment")
    nav = ins.mechanize(biased, ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0]))
    ne = earth.lla_to_local_ne(nav[:, :3], truth.lla[0])
    hor = np.hypot(ne[:, 0], ne[:, 1])
    tt = imu.t - imu.t[0]
    g = earth.gravity(LLA45[0], LLA45[2])
    expected = g * b * tt**3 / 6.0
    sel = tt >= 30.0
    # 1 %: Schuler feedback (w_s t)^2 / 20 = 1.1e-3 at 120 s, Earth-rate cross coupling
    np.testing.assert_allclose(hor[sel], expected[sel], rtol=1e-2)
    # the deficit is the Schuler feedback: (1/6) g b t^3 (1 - (w_s t)^2 / 20 + ...)
    w_s2 = g / (np.sqrt(np.prod(earth.radii(LLA45[0]))) + LLA45[2])
    assert hor[-1] / expected[-1] - 1.0 == pytest.approx(-w_s2 * tt[-1] ** 2 / 20.0, abs=2e-4)
    # a roll-axis (north) gyro bias tilts about north: the error is mostly east
    assert abs(ne[-1, 1]) > 0.99 * hor[-1]
    # and the roll error grows as b t
    rpy = rotation.quat_to_euler(nav[:, 6:10])
    assert rpy[-1, 0] == pytest.approx(b * tt[-1], rel=1e-2)
