"""Measurement models (terranav.measurements): the Jacobian H of every event type against
central finite differences of the residual w.r.t. the error state, and the residual of
the odometer/NHC models at a consistent true state."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import ins, rotation
from terranav.core.errors import StateLayout
from terranav.engine.filter_kernel import apply_correction_s
from terranav.measurements import (ED_FORM, ED_MOUNT_PITCH, ED_MOUNT_YAW, EVENT_DATA_COLS, FO_LEVER_GNSS,
                                   FO_LEVER_ODO, FOPTS_SIZE, FORM_NAV, GNSS_POS, GNSS_VEL, NHC, ODO, ZARU,
                                   ZUPT, build_measurement_s, mount_dcm_partials_s, mount_dcm_s)

LAY = StateLayout(scale_factors=True, time_offset=True, odometer_scale=True, mounting=True)


def _truth(seed=0):
    rng = np.random.default_rng(seed)
    nav = ins.nav_from([0.8, 0.15, 120.0], [12.0, -7.0, 0.4], np.radians([3.0, -2.0, 150.0]))
    est = np.zeros(LAY.n)
    est[LAY.BG_ID:] = rng.normal(0, 1e-3, LAY.n - LAY.BG_ID)
    est[LAY.OS_ID] = 0.01
    est[LAY.MA_ID:LAY.MA_ID + 2] = np.radians([0.6, -1.2])
    est[LAY.TD_ID] = 0.03
    w_b = np.array([0.05, -0.08, 0.3])
    a_n = np.array([0.5, -0.3, 0.1])
    fopts = np.zeros(FOPTS_SIZE)
    fopts[FO_LEVER_GNSS:FO_LEVER_GNSS + 3] = [0.8, -0.4, -1.5]
    fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3] = [-1.2, 0.3, 0.9]
    return nav, est, w_b, a_n, fopts


def _perturbed(nav, est, w_b, x):
    """INS state whose error (INS minus true / true minus estimate) is ``x``."""
    nav_i = nav.copy()
    apply_correction_s(nav_i, -x, LAY.to_array())
    est_i = est.copy()
    est_i[LAY.BG_ID:] -= x[LAY.BG_ID:]
    w_i = w_b + x[LAY.BG_ID:LAY.BG_ID + 3] + x[LAY.SG_ID:LAY.SG_ID + 3] * w_b
    return nav_i, est_i, w_i


def _residual(etype, data, nav, est, w_b, a_n, fopts, x):
    nav_i, est_i, w_i = _perturbed(nav, est, w_b, x)
    C = rotation.quat_to_dcm(nav_i[6:10])
    y = np.zeros(3)
    H = np.zeros((3, LAY.n))
    R = np.zeros((3, 3))
    m = build_measurement_s(etype, data, nav_i, est_i, LAY.to_array(), C, w_i, a_n, fopts, y, H, R)
    return m, y[:m].copy(), H[:m].copy(), R[:m, :m].copy()


def _fd_jacobian(etype, data, truth, h=1e-6):
    nav, est, w_b, a_n, fopts = truth
    m, y0, H, R = _residual(etype, data, nav, est, w_b, a_n, fopts, np.zeros(LAY.n))
    J = np.zeros((m, LAY.n))
    for j in range(LAY.n):
        # scale the step to the state's unit (positions in m, angles in rad, ...)
        step = h * (1e3 if j < 6 else 1.0)
        xp = np.zeros(LAY.n)
        xp[j] = step
        _, yp, _, _ = _residual(etype, data, nav, est, w_b, a_n, fopts, xp)
        _, ym, _, _ = _residual(etype, data, nav, est, w_b, a_n, fopts, -xp)
        J[:, j] = (yp - ym) / (2 * step)
    return H, J, R


def _row(**kv):
    d = np.zeros(EVENT_DATA_COLS)
    for k, v in kv.items():
        d[int(k[1:])] = v
    return d


CASES = {
    "gnss_pos": (GNSS_POS, _row(c0=0.8 + 1e-6, c1=0.15 - 2e-6, c2=118.0, c3=3.0, c4=3.0, c5=5.0)),
    "gnss_vel": (GNSS_VEL, _row(c0=12.1, c1=-7.05, c2=0.35, c3=0.1, c4=0.1, c5=0.1)),
    "odometer+nhc": (ODO, _row(c0=13.7, c1=0.05, c2=0.3, c3=0.2)),
    "odometer only": (ODO, _row(c0=13.7, c1=0.05)),
    "nhc": (NHC, _row(c2=0.3, c3=0.2)),
    "zupt": (ZUPT, _row(c0=0.02)),
    "zaru": (ZARU, _row(c0=0.01)),
}


def _consistent_speed(truth):
    """Odometer reading of the state ``truth`` (the scale column of H is evaluated at
    the predicted reading, which equals the measured one only at a consistent state)."""
    nav, est, w_b, _, fopts = truth
    C = rotation.quat_to_dcm(nav[6:10])
    v_pt = C.T @ nav[3:6] + np.cross(w_b, fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3])
    C_vb = rotation.euler_to_dcm([0.0, est[LAY.MA_ID], est[LAY.MA_ID + 1]]).T
    return (C_vb @ v_pt)[0] / (1.0 + est[LAY.OS_ID])


@pytest.mark.parametrize("name", list(CASES))
def test_jacobian_matches_finite_differences(name):
    etype, data = CASES[name]
    truth = _truth()
    data = data.copy()
    if etype == ODO:
        data[0] = _consistent_speed(truth)
    H, J, R = _fd_jacobian(etype, data, truth)
    assert H.shape == J.shape and H.shape[0] >= 1
    scale = np.maximum(np.abs(J), 1.0)
    np.testing.assert_allclose(H / scale, J / scale, atol=2e-6, err_msg=name)
    assert np.all(np.linalg.eigvalsh(R) > 0)


def test_jacobian_navigation_frame_form():
    """Thesis form: H = [0 I 0] (+ scale-factor and mounting columns); the attitude and
    lever-arm terms are neglected by construction, everything else matches."""
    truth = _truth(1)
    data = _row(c0=_consistent_speed(truth), c1=0.05, c2=0.3, c3=0.2)
    data[ED_FORM] = FORM_NAV
    H, J, R = _fd_jacobian(ODO, data, truth)
    assert H.shape == (3, LAY.n)
    V, OS, MA = LAY.V_ID, LAY.OS_ID, LAY.MA_ID
    np.testing.assert_allclose(H[:, V:V + 3], np.eye(3))
    np.testing.assert_allclose(H[:, V:V + 3], J[:, V:V + 3], atol=1e-6)
    np.testing.assert_allclose(H[:, OS], J[:, OS], atol=1e-6)
    np.testing.assert_allclose(H[:, MA:MA + 2], J[:, MA:MA + 2], atol=1e-5)
    assert np.all(H[:, LAY.PHI_ID:LAY.PHI_ID + 3] == 0) and np.abs(J[:, LAY.PHI_ID:LAY.PHI_ID + 3]).max() > 1.0
    # R^n = C_nv R^v C_nv^T: the vehicle-frame sigmas are its eigenvalues
    np.testing.assert_allclose(np.sort(np.sqrt(np.linalg.eigvalsh(R))), [0.05, 0.2, 0.3], rtol=1e-9)


def test_mount_dcm_and_partials():
    th, ps = np.radians([1.3, -2.1])
    C = np.empty((3, 3))
    mount_dcm_s(th, ps, C)
    C2, dth, dps = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    mount_dcm_partials_s(th, ps, C2, dth, dps)
    np.testing.assert_allclose(C, C2, atol=1e-15)
    # C_bv = Rz(ps) Ry(th) = euler_to_dcm(roll 0, pitch th, yaw ps)
    np.testing.assert_allclose(C.T, rotation.euler_to_dcm([0.0, th, ps]), atol=1e-15)
    h = 1e-7
    for k, d in ((0, dth), (1, dps)):
        a = np.array([th, ps])
        Cp, Cm = np.empty((3, 3)), np.empty((3, 3))
        a[k] += h
        mount_dcm_s(a[0], a[1], Cp)
        a[k] -= 2 * h
        mount_dcm_s(a[0], a[1], Cm)
        np.testing.assert_allclose(d, (Cp - Cm) / (2 * h), atol=1e-8)


@pytest.mark.parametrize("form", [0, FORM_NAV])
def test_vehicle_velocity_residual_zero_at_truth(form):
    """A vehicle moving along its own x axis at true speed v, IMU mounted with known
    pitch/yaw, odometer reading v / (1 + s): every residual row is zero."""
    nav, est, w_b, _, fopts = _truth(2)
    th, ps = est[LAY.MA_ID], est[LAY.MA_ID + 1]
    lever = fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3]
    C = rotation.quat_to_dcm(nav[6:10])
    C_bv = rotation.euler_to_dcm([0.0, th, ps])
    v = 14.2
    # choose v_n such that the odometer point moves at [v, 0, 0] in the vehicle frame
    nav[3:6] = C @ (C_bv @ np.array([v, 0.0, 0.0]) - np.cross(w_b, lever))
    data = _row(c0=v / (1.0 + est[LAY.OS_ID]), c1=0.05, c2=0.3, c3=0.2)
    data[ED_FORM] = form
    y, H, R = np.zeros(3), np.zeros((3, LAY.n)), np.zeros((3, 3))
    m = build_measurement_s(ODO, data, nav, est, LAY.to_array(), C, w_b, np.zeros(3), fopts, y, H, R)
    assert m == 3
    np.testing.assert_allclose(y, 0.0, atol=1e-10)


def test_configured_mounting_used_without_state():
    """Without a mounting state the event row's configured pitch/yaw apply."""
    lay = StateLayout()
    nav, _, w_b, _, fopts = _truth(3)
    fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3] = 0.0
    th, ps = np.radians([0.5, 1.0])
    C = rotation.quat_to_dcm(nav[6:10])
    nav[3:6] = C @ rotation.euler_to_dcm([0.0, th, ps]) @ np.array([20.0, 0.0, 0.0])
    out = []
    for mount in ((th, ps), (0.0, 0.0)):
        data = _row(c2=0.3, c3=0.2)
        data[ED_MOUNT_PITCH], data[ED_MOUNT_YAW] = mount
        y, H, R = np.zeros(3), np.zeros((3, lay.n)), np.zeros((3, 3))
        assert build_measurement_s(NHC, data, nav, np.zeros(lay.n), lay.to_array(), C, w_b, np.zeros(3),
                                   fopts, y, H, R) == 2
        out.append(y[:2].copy())
    np.testing.assert_allclose(out[0], 0.0, atol=1e-10)
    # unmodelled 1 deg yaw / 0.5 deg pitch: lateral ~ -20 sin(1 deg), vertical ~ +20 sin(0.5 deg)
    assert abs(out[1][0]) > 0.3 and abs(out[1][1]) > 0.15


# ---------------------------------------------------------------------------------------
# filter-level validation on a simulated drive with known truth
# ---------------------------------------------------------------------------------------
TH_TRUE, PS_TRUE = np.radians(0.5), np.radians(-1.0)     # IMU-to-vehicle mounting
SCALE_ERR = 0.005                                         # odometer counts 0.5 % too much
LEVER_V = np.array([-1.0, 0.0, 0.5])                      # rear-axle centre from the IMU, vehicle frame


@pytest.fixture(scope="module")
def sim_drive():
    from terranav.sim.imu import ideal_imu
    from terranav.sim.trajectory import TrajectoryBuilder
    from terranav.core.types import ImuData

    b = TrajectoryBuilder(np.array([np.radians(45.0), np.radians(7.0), 200.0]), yaw0=0.3)
    b.stand(20).accelerate(15, accel=1.5)
    for k in range(4):
        b.cruise(30).turn((-1) ** k * np.pi / 2, radius=60).climb(0.04 * (-1) ** k, distance=80)
        b.cruise(20).climb(0, distance=50)
    b.stop(decel=2, hold=10)
    traj = b.build()
    imu_v, truth = ideal_imu(traj, 100.0)
    C_bv = rotation.euler_to_dcm([0.0, TH_TRUE, PS_TRUE])
    # the IMU is mounted rotated by C_bv (vehicle -> IMU body) on the vehicle the simulator moves
    imu_b = ImuData(imu_v.t, imu_v.gyro @ C_bv.T, imu_v.accel @ C_bv.T, kind="increment", time_base="sim")
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], rotation.dcm_to_euler(rotation.euler_to_dcm(truth.rpy[0]) @ C_bv.T))
    return traj, imu_b, truth, C_bv, nav0


def _sim_run(sim_drive, seed, form="body", **kw):
    import dataclasses

    from terranav.core.imu import IMU_PRESETS
    from terranav.engine.navigator import FilterConfig, ImuNoise, Navigator
    from terranav.sim.gnss import simulate_gnss
    from terranav.sim.imu import corrupt_imu
    from terranav.sim.odometer import simulate_odometer

    traj, imu_b, truth, C_bv, nav0 = sim_drive
    # MEMS biases and noise; no triad misalignment / scale errors (a misaligned triad is
    # indistinguishable from a mounting rotation, and the 15-state filter does not model it)
    model = dataclasses.replace(IMU_PRESETS["mems"], gyro_misalignment_sigma=0.0, accel_misalignment_sigma=0.0,
                                gyro_nonorthogonality_sigma=0.0, accel_nonorthogonality_sigma=0.0,
                                gyro_scale_sigma=0.0, accel_scale_sigma=0.0)
    imu, _ = corrupt_imu(imu_b, model, seed=seed + 10)
    odo = simulate_odometer(traj, 10.0, lever_arm_b=LEVER_V, scale_error=SCALE_ERR, speed_noise_std=0.02,
                            seed=seed + 20, meters_per_tick=0.02)
    gnss = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), seed=seed + 30)
    cfg = FilterConfig(noise=ImuNoise.from_datasheet(0.2, 0.1, 2.0, accel_bias_mg=2.5, corr_time_s=300.0),
                       use_nhc=True, estimate_odometer_scale=True, estimate_mounting=True,
                       lever_arm_odo_b=C_bv @ LEVER_V, gnss_sigma_ned=np.array([1.0, 1.0, 2.0]),
                       use_gnss_velocity=False, init_att_std=np.radians([0.1, 0.1, 0.5]),
                       # the simulated speed is the mean over the previous 0.1 s interval
                       odometer_time_offset=0.05, nhc_form=form, **kw)
    sol = Navigator(cfg).run(imu, nav0, gnss=gnss.data, odometer=odo.data)
    u = sol.updates
    i = u.names.index("odo_scale")
    truth_vals = np.array([1.0 / (1.0 + SCALE_ERR) - 1.0, TH_TRUE, PS_TRUE])
    return u.estimates[-1, i:i + 3], u.std[-1, i:i + 3], truth_vals, u


def test_sim_odometer_scale_and_mounting_converge(sim_drive):
    """Body-frame form: odometer scale and mounting pitch/yaw end within 3 sigma of the
    truth on every seed, with a normalized squared error consistent with chi2(3)."""
    z = []
    for seed in range(3):
        est, std, true, u = _sim_run(sim_drive, seed)
        assert u.accepted.mean() > 0.98
        z.append((est - true) / std)
    z = np.array(z)
    assert np.all(np.abs(z) < 3.0), z
    assert np.mean(np.sum(z**2, axis=1)) < 3.0 * 2.5, z
    # and they are tight: scale to 0.05 %, mounting to 0.1 deg
    assert std[0] < 5e-4 and np.all(std[1:] < np.radians(0.1))


def test_sim_navigation_frame_form_scale(sim_drive):
    """Thesis' navigation-frame form: the odometer scale converges (the mounting is biased
    there because the attitude coupling is neglected -- documented, not asserted)."""
    est, std, true, u = _sim_run(sim_drive, 0, form="navigation")
    assert abs(est[0] - true[0]) < 3 * std[0]
    assert u.accepted.mean() > 0.95
