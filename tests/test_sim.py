"""Simulator tests: the exact trajectory checked independently (finite differences,
ECEF geometry), the ideal IMU, the error injection statistics, and the GNSS and
odometer simulators."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import earth, imu as imu_mod, ins, rotation
from terranav.core.exceptions import InputError
from terranav.core.imu import IMU_PRESETS, ImuErrorModel
from terranav.sim import (TrajectoryBuilder, antenna_state, corrupt_imu, demo_drive, draw_imu_errors, gauss_markov, ideal_imu,
                          quantize, simulate_gnss, simulate_odometer)
from terranav.core.types import ImuData

LLA0 = np.array([np.radians(43.25), np.radians(76.95), 800.0])


@pytest.fixture(scope="module")
def short_drive():
    """Accelerate, banked turn, hill, turn, stop: 150 s."""
    return (TrajectoryBuilder(LLA0, yaw0=np.radians(30.0))
            .stand(5.0).accelerate(15.0, accel=2.0).cruise(10.0)
            .turn(np.pi / 2, radius=40.0, bank=np.radians(3.0))
            .climb(0.08, duration=6.0).cruise(10.0).descend(0.05, duration=8.0).climb(0.0, duration=5.0)
            .turn(-np.pi / 3, rate=0.3).accelerate(8.0, duration=5.0).turn(np.pi, radius=20.0)
            .stop(decel=2.0, hold=5.0).build())


# --- the exact trajectory, checked independently -------------------------------------
def test_velocity_matches_ecef_finite_differences(short_drive):
    t = np.linspace(short_drive.t_start + 0.1, short_drive.t_end - 0.1, 2001)
    h = 1e-3
    r_p = earth.lla_to_ecef(short_drive.evaluate(t + h).lla)
    r_m = earth.lla_to_ecef(short_drive.evaluate(t - h).lla)
    st = short_drive.evaluate(t)
    v_e = (r_p - r_m) / (2 * h)
    v_n = np.einsum("nij,nj->ni", earth.C_en(st.lla[:, 0], st.lla[:, 1]), v_e)
    assert np.abs(v_n - st.v_n).max() < 1e-5
    assert np.abs(st.v_n).max() > 14.0


def test_acceleration_and_body_rate_match_finite_differences(short_drive):
    t = np.linspace(short_drive.t_start + 0.1, short_drive.t_end - 0.1, 2001)
    h = 1e-4
    sp, sm, st = short_drive.evaluate(t + h), short_drive.evaluate(t - h), short_drive.evaluate(t)
    np.testing.assert_allclose((sp.v_n - sm.v_n) / (2 * h), st.a_n, atol=1e-6)
    # C_bn^T dC_bn/dt = [w_nb^b x]
    dC = (sp.C_bn - sm.C_bn) / (2 * h)
    W = np.einsum("nji,njk->nik", st.C_bn, dC)
    w_fd = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    np.testing.assert_allclose(w_fd, st.omega_nb_b, atol=1e-7)
    assert np.abs(st.omega_nb_b[:, 2]).max() > 0.3
    assert np.abs(st.omega_nb_b[:, 0]).max() > 1e-3  # banking


def test_specific_force_and_rates_recomposed_independently(short_drive):
    t = np.linspace(short_drive.t_start, short_drive.t_end, 777)
    st = short_drive.evaluate(t)
    # a = C_bn f + g - (2 w_ie + w_en) x v, with the scalar kernels of earth.py
    for k in range(0, len(t), 37):
        lat, h = st.lla[k, 0], st.lla[k, 2]
        w_ie = np.empty(3)
        w_en = np.empty(3)
        earth.omega_ie_n_s(lat, w_ie)
        earth.omega_en_n_s(lat, h, st.v_n[k], w_en)
        g_n = np.array([0.0, 0.0, earth.gravity(lat, h)])
        a = st.C_bn[k] @ st.f_b[k] + g_n - np.cross(2 * w_ie + w_en, st.v_n[k])
        np.testing.assert_allclose(a, st.a_n[k], atol=1e-12)
        np.testing.assert_allclose(st.C_bn[k] @ (st.omega_ib_b[k] - st.omega_nb_b[k]), w_ie + w_en, atol=1e-15)


def test_non_holonomic_and_distance(short_drive):
    t = short_drive.times(20.0)
    st = short_drive.evaluate(t)
    v_b = np.einsum("nji,nj->ni", st.C_bn, st.v_n)
    np.testing.assert_allclose(v_b[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(v_b[:, 0], st.speed, atol=1e-12)
    # distance is the integral of speed (trapezoid at 20 Hz is good to ~1e-3 m here)
    trap = np.concatenate([[0.0], np.cumsum(0.5 * (st.speed[1:] + st.speed[:-1]) * np.diff(t))])
    assert np.abs(trap - st.distance).max() < 5e-3
    # pitch is the grade, heading the yaw, ends at rest and level
    assert np.tan(st.rpy[:, 1]).max() == pytest.approx(0.08, rel=1e-9)
    assert st.speed[-1] == 0.0 and abs(st.rpy[-1, 1]) < 1e-15


def test_turn_geometry():
    """A 360 deg turn at constant speed returns to the start heading; a 90 deg turn with
    radius R takes 2 (pi/2) R / V."""
    b = TrajectoryBuilder(LLA0, speed0=10.0).cruise(1.0).turn(np.pi / 2, radius=50.0)
    assert b.segments[-1].duration == pytest.approx(2 * (np.pi / 2) * 50.0 / 10.0)
    traj = b.turn(3 * np.pi / 2, rate=0.2).cruise(1.0).build()
    st = traj.evaluate([traj.t_start, traj.t_end - 1.0])
    assert rotation.wrap_angle(st.rpy[1, 2] - st.rpy[0, 2]) == pytest.approx(0.0, abs=1e-12)
    mid = traj.evaluate(traj.boundaries[1] + 0.5 * b.segments[1].duration)
    assert mid.omega_nb_b[0, 2] == pytest.approx(10.0 / 50.0, rel=1e-12)  # peak rate V / R


def test_builder_rejects_nonsense():
    with pytest.raises(InputError):
        TrajectoryBuilder(LLA0).accelerate(10.0, 5.0).stand(3.0)
    with pytest.raises(InputError):
        TrajectoryBuilder(LLA0).turn(1.0, radius=10.0)
    with pytest.raises(InputError):
        TrajectoryBuilder(LLA0).segment(-1.0)
    with pytest.raises(InputError):
        TrajectoryBuilder(LLA0).accelerate(-3.0, 2.0)
    traj = TrajectoryBuilder(LLA0).stand(10.0).build()
    with pytest.raises(InputError):
        traj.evaluate(11.0)
    with pytest.raises(InputError):
        TrajectoryBuilder(np.array([43.25, 76.95, 800.0])).stand(1.0).build()


# --- ideal IMU ------------------------------------------------------------------------
def test_ideal_imu_increments_converged_and_consistent(short_drive):
    a, truth = ideal_imu(short_drive, 100.0)
    b, _ = ideal_imu(short_drive, 100.0, n_sub=8)
    assert a.kind == "increment"
    assert np.abs(a.gyro - b.gyro).max() < 1e-13
    assert np.abs(a.accel - b.accel).max() < 1e-12
    # increments are integrals of the exact rates: the midpoint rule agrees to O(dt^3)
    st = short_drive.evaluate(0.5 * (a.t[1:] + a.t[:-1]))
    assert np.abs(a.gyro[1:] - st.omega_ib_b * 0.01).max() < 1e-6
    np.testing.assert_allclose(truth.extra["f_b"], short_drive.evaluate(a.t).f_b)
    r, _ = ideal_imu(short_drive, 100.0, kind="rate")
    assert r.kind == "rate"
    np.testing.assert_allclose(r.gyro, truth.extra["omega_ib_b"])


def test_ideal_imu_mechanizes_to_truth(short_drive):
    """Tight turns (20 m at 8 m/s): a few mm, falling as dt^2 (the mechanization's
    second-order algorithm error; measured 8.3, 2.1, 0.52, 0.13 mm at 50-400 Hz)."""
    err = []
    for rate in (100.0, 200.0):
        imu, truth = ideal_imu(short_drive, rate)
        nav = ins.mechanize(imu, ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0]))
        ne = earth.lla_to_local_ne(nav[:, :3], truth.lla[0]) - earth.lla_to_local_ne(truth.lla, truth.lla[0])
        err.append(np.abs(ne).max())
        assert np.abs(nav[:, 3:6] - truth.v_n).max() < 1e-4
    assert err[0] < 5e-3
    assert err[0] / err[1] == pytest.approx(4.0, rel=0.1)


def test_stationary_ideal_imu_senses_earth_rate_and_gravity():
    traj = TrajectoryBuilder(LLA0, yaw0=np.radians(60.0), pitch0=np.arctan(0.03)).stand(10.0).build()
    imu, truth = ideal_imu(traj, 50.0, kind="rate")
    assert np.linalg.norm(imu.gyro, axis=1) == pytest.approx(earth.OMEGA_IE, rel=1e-12)
    assert np.linalg.norm(imu.accel, axis=1) == pytest.approx(earth.gravity(LLA0[0], LLA0[2]), rel=1e-12)


# --- IMU error model ----------------------------------------------------------------------
def test_datasheet_conversions_and_presets():
    m = ImuErrorModel.from_datasheet(arw_deg_sqrth=1.0, vrw_mps_sqrth=1.0, gyro_bias_dph=3600.0,
                                     accel_bias_mg=1000.0, scale_ppm=1e6, misalign_deg=180.0,
                                     gyro_bias_instability_dph=1.0, corr_time_s=100.0)
    assert m.gyro_arw == pytest.approx(np.radians(1.0) / 60.0)
    assert m.accel_vrw == pytest.approx(1.0 / 60.0)
    assert m.gyro_bias_sigma == pytest.approx(np.radians(1.0))
    assert m.accel_bias_sigma == pytest.approx(9.80665)
    assert m.gyro_scale_sigma == pytest.approx(1.0) and m.accel_scale_sigma == pytest.approx(1.0)
    assert m.gyro_misalignment_sigma == pytest.approx(np.pi)
    assert m.gyro_bias_gm_psd == pytest.approx(2 * (np.radians(1.0) / 3600) ** 2 / 100.0)
    assert m.datasheet()["arw_deg_sqrth"] == pytest.approx(1.0)
    for key in ("navigation", "tactical", "mems", "crossbow_imu440ca", "oxts_rt3003", "l3g4200d_lsm303dlm",
                "high-end", "medium", "low"):
        assert key in IMU_PRESETS and IMU_PRESETS[key].notes
    # SEED-SPEC section 10 values used as given
    xb = IMU_PRESETS["crossbow_imu440ca"].datasheet()
    assert xb["gyro_bias_instability_dph"] == pytest.approx(10.0)
    assert xb["arw_deg_sqrth"] == pytest.approx(4.5)
    assert xb["accel_bias_mg"] == pytest.approx(1.0)
    ox = IMU_PRESETS["oxts_rt3003"]
    assert ox.gyro_bias_instability == pytest.approx(2.0 * imu_mod.DEG_PER_H)
    assert ox.accel_bias_instability == pytest.approx(2.0 * imu_mod.UG)
    l3 = IMU_PRESETS["l3g4200d_lsm303dlm"]
    assert l3.gyro_arw == pytest.approx(np.radians(0.03))  # 0.03 deg/s/sqrt(Hz)
    assert l3.accel_bias_sigma == pytest.approx(60.0 * imu_mod.MG)
    # grades ordered
    order = [IMU_PRESETS[k] for k in ("navigation", "tactical", "mems")]
    assert order[0].gyro_bias_sigma < order[1].gyro_bias_sigma < order[2].gyro_bias_sigma
    assert order[0].accel_bias_sigma < order[1].accel_bias_sigma < order[2].accel_bias_sigma
    assert imu_mod.get_preset("MEMS") is IMU_PRESETS["mems"]
    with pytest.raises(InputError):
        imu_mod.get_preset("nonexistent")
    with pytest.raises(InputError):
        ImuErrorModel(gyro_arw=-1.0)


@pytest.fixture(scope="module")
def static_hour():
    traj = TrajectoryBuilder(LLA0).stand(3600.0).build(grid_step=10.0)
    return ideal_imu(traj, 10.0)


@pytest.mark.parametrize("grade, one_min, one_hour", [("navigation", (0.3, 0.5), (300.0, 500.0)),
                                                      ("tactical", (0.5, 3.0), (1e3, 3e3)),
                                                      ("mems", (30.0, 50.0), (200e3, 300e3))])
def test_grade_presets_reproduce_table3(static_hour, grade, one_min, one_hour):
    """Thesis Table 3 (SEED-SPEC section 4): free-inertial horizontal error after 1 min
    and 1 h with the turn-on biases of the forward gyro and accelerometer at +1 sigma,
    vertical channel held (it is unstable and not part of the comparison)."""
    imu, truth = static_hour
    m = IMU_PRESETS[grade]
    dt = 0.1
    e_x = np.array([1.0, 0.0, 0.0])
    g = imu.gyro + m.gyro_bias_sigma * dt * e_x
    a = imu.accel + m.accel_bias_sigma * dt * e_x
    nav = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    mem = np.zeros(ins.MEM_SIZE)
    opts = ins.InsOptions().to_array()
    fn = np.empty(3)
    pos = np.empty((len(imu.t), 3))
    pos[0] = nav[:3]
    for k in range(1, len(imu.t)):
        ins.ins_step_s(nav, mem, g[k], a[k], g[k - 1], a[k - 1], dt, opts, fn)
        nav[2], nav[5], mem[2], mem[5] = truth.lla[0, 2], 0.0, 0.0, 0.0
        pos[k] = nav[:3]
    ne = earth.lla_to_local_ne(pos, truth.lla[0])
    hor = np.hypot(ne[:, 0], ne[:, 1])
    assert one_min[0] <= hor[600] <= one_min[1], hor[600]
    assert one_hour[0] <= hor[-1] <= one_hour[1], hor[-1]


def _allan(x, dt, m):
    """Non-overlapping Allan deviation of rate samples ``x`` at cluster size ``m``."""
    n = len(x) // m
    avg = x[: n * m].reshape(n, m).mean(axis=1)
    return np.sqrt(0.5 * np.mean(np.diff(avg) ** 2))


@pytest.fixture(scope="module")
def static_rate_data():
    n = 200_000
    t = np.arange(n) * 0.01
    return ImuData(t, np.zeros((n, 3)), np.tile([0.0, 0.0, -9.8], (n, 1)), kind="rate")


def test_white_noise_matches_arw_and_vrw(static_rate_data):
    m = ImuErrorModel.from_datasheet(arw_deg_sqrth=0.5, vrw_mps_sqrth=0.2)
    d, err = corrupt_imu(static_rate_data, m, seed=1)
    dt = 0.01
    # sample std N / sqrt(dt)
    assert np.std(d.gyro, axis=0) == pytest.approx(np.full(3, m.gyro_arw / np.sqrt(dt)), rel=0.01)
    assert np.std(d.accel[:, 2]) == pytest.approx(m.accel_vrw / np.sqrt(dt), rel=0.01)
    # Allan deviation of white noise: N / sqrt(tau)
    for mm, tol in ((100, 0.04), (1000, 0.12)):
        tau = mm * dt
        for j in range(3):
            assert _allan(d.gyro[:, j], dt, mm) == pytest.approx(m.gyro_arw / np.sqrt(tau), rel=tol)
            assert _allan(d.accel[:, j], dt, mm) == pytest.approx(m.accel_vrw / np.sqrt(tau), rel=tol)
    np.testing.assert_array_equal(d.gyro, err.gyro_noise)


def test_white_noise_on_increments():
    n = 100_000
    t = np.arange(n) * 0.005
    inc = ImuData(t, np.zeros((n, 3)), np.tile([0.0, 0.0, -9.8 * 0.005], (n, 1)), kind="increment")
    m = ImuErrorModel.from_datasheet(arw_deg_sqrth=0.5, vrw_mps_sqrth=0.2)
    d, _ = corrupt_imu(inc, m, seed=2)
    assert np.std(d.gyro, axis=0) == pytest.approx(np.full(3, m.gyro_arw * np.sqrt(0.005)), rel=0.01)
    # the summed angle random-walks as N sqrt(t): check over 100 independent 5 s windows
    walks = d.gyro[:, 0].reshape(100, 1000).sum(axis=1)
    assert np.std(walks) == pytest.approx(m.gyro_arw * np.sqrt(5.0), rel=0.2)


def test_gauss_markov_std_and_correlation():
    t = np.arange(400_000) * 0.1
    sigma, tau = 0.3, 20.0
    b = gauss_markov(t, sigma, tau, np.random.default_rng(3))
    assert np.std(b, axis=0) == pytest.approx(np.full(3, sigma), rel=0.05)
    lag = int(tau / 0.1)
    for j in range(3):
        x = b[:, j] - b[:, j].mean()
        rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
        assert rho == pytest.approx(np.exp(-1.0), abs=0.05)
        rho1 = np.dot(x[:-1], x[1:]) / np.dot(x, x)
        assert rho1 == pytest.approx(np.exp(-0.1 / tau), abs=2e-3)


def test_bias_components_and_model_recovery(static_rate_data):
    m = ImuErrorModel.from_datasheet(gyro_bias_dph=100.0, accel_bias_mg=5.0, gyro_bias_instability_dph=20.0,
                                     accel_bias_instability_mg=1.0, corr_time_s=50.0, scale_ppm=5000,
                                     misalign_deg=0.5, nonorth_deg=0.2)
    d, err = corrupt_imu(static_rate_data, m, seed=4)
    np.testing.assert_allclose(err.gyro_bias, err.gyro_turn_on_bias + err.gyro_gm_bias)
    # no noise configured: the output is exactly T x + b
    f = static_rate_data.accel
    np.testing.assert_allclose(d.accel, f @ err.accel_matrix.T + err.accel_bias, atol=1e-12)
    np.testing.assert_allclose(d.gyro, err.gyro_bias, atol=1e-15)
    assert np.all(np.diag(err.accel_misalignment) == 0.0)


def test_random_constants_have_the_model_sigmas():
    m = ImuErrorModel(gyro_bias_sigma=2.0, accel_scale_sigma=0.01, gyro_misalignment_sigma=0.003,
                      gyro_nonorthogonality_sigma=0.004)
    rng = np.random.default_rng(5)
    draws = [draw_imu_errors(m, [0.0, 0.01], "rate", rng) for _ in range(4000)]
    b0 = np.array([e.gyro_turn_on_bias for e in draws])
    sa = np.array([e.accel_scale for e in draws])
    M = np.array([e.gyro_misalignment for e in draws])
    assert np.std(b0, axis=0) == pytest.approx(np.full(3, 2.0), rel=0.05)
    assert np.std(sa, axis=0) == pytest.approx(np.full(3, 0.01), rel=0.05)
    upper = M[:, [0, 0, 1], [1, 2, 2]]
    lower = M[:, [1, 2, 2], [0, 0, 1]]
    assert np.std(upper, axis=0) == pytest.approx(np.full(3, 0.003), rel=0.06)
    assert np.std(lower, axis=0) == pytest.approx(np.full(3, np.hypot(0.003, 0.004)), rel=0.06)
    # misalignment part is a rotation: upper and lower share it with opposite sign
    corr = np.corrcoef(upper[:, 0], lower[:, 0])[0, 1]
    assert corr == pytest.approx(-0.003**2 / (0.003 * np.hypot(0.003, 0.004)), abs=0.05)


def test_quantization(short_drive):
    imu, _ = ideal_imu(short_drive, 100.0)
    q = 1e-6
    m = ImuErrorModel(gyro_quant=q, accel_quant=1e-4)
    d, err = corrupt_imu(imu, m, seed=6)
    k = d.gyro / q
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    # the residual is carried: the summed angle is never off by more than q / 2
    assert np.abs(np.cumsum(d.gyro - imu.gyro, axis=0)).max() <= 0.5 * q * (1 + 1e-6)
    assert np.abs(err.accel_quant_error).max() <= 1e-4 * (1 + 1e-6)
    # rate output: independent rounding to the LSB
    r, _ = ideal_imu(short_drive, 100.0, kind="rate")
    dr, err_r = corrupt_imu(r, ImuErrorModel(gyro_lsb=1e-4), seed=6)
    assert np.abs(err_r.gyro_quant_error).max() <= 0.5e-4 * (1 + 1e-9)
    np.testing.assert_allclose(dr.gyro / 1e-4, np.round(dr.gyro / 1e-4), atol=1e-6)
    # rounding noise of a varying signal is uniform: std q / sqrt(12)
    e = quantize(r.accel, 1e-3, carry=False) - r.accel
    assert np.std(e) == pytest.approx(1e-3 / np.sqrt(12), rel=0.05)


def test_compensating_the_true_errors_restores_the_ideal_solution(short_drive):
    imu, truth = ideal_imu(short_drive, 100.0)
    m = ImuErrorModel.from_datasheet(gyro_bias_dph=50.0, accel_bias_mg=3.0, scale_ppm=2000.0)
    d, err = corrupt_imu(imu, m, seed=7)
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    ideal = ins.mechanize(imu, nav0)
    raw = ins.mechanize(d, nav0)
    comp = ins.mechanize(d, nav0, gyro_bias=err.gyro_turn_on_bias, accel_bias=err.accel_turn_on_bias,
                         gyro_scale=err.gyro_scale, accel_scale=err.accel_scale)
    assert np.abs(raw[-1, :2] - ideal[-1, :2]).max() * earth.A > 1.0
    assert np.abs(comp[:, :2] - ideal[:, :2]).max() * earth.A < 1e-6
    assert np.abs(comp[:, 3:6] - ideal[:, 3:6]).max() < 1e-8


def test_error_injection_is_reproducible(short_drive):
    imu, _ = ideal_imu(short_drive, 100.0)
    m = IMU_PRESETS["mems"]
    a, ea = corrupt_imu(imu, m, seed=11)
    b, eb = corrupt_imu(imu, m, seed=11)
    c, _ = corrupt_imu(imu, m, seed=12)
    np.testing.assert_array_equal(a.gyro, b.gyro)
    np.testing.assert_array_equal(a.accel, b.accel)
    np.testing.assert_array_equal(ea.gyro_bias, eb.gyro_bias)
    assert np.abs(a.gyro - c.gyro).max() > 0.0
    g = np.random.default_rng(11)
    d, _ = corrupt_imu(imu, m, seed=g)
    np.testing.assert_array_equal(a.gyro, d.gyro)


# --- GNSS -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def long_drive():
    return demo_drive(3600.0)


def test_gnss_noise_bias_statistics(long_drive):
    res = simulate_gnss(long_drive, rate_hz=5.0, sigma_ned=(1.0, 2.0, 3.0), bias_sigma_ned=(0.5, 0.5, 1.0),
                        bias_corr_time=60.0, seed=21)
    d = res.data
    assert d.simulated and len(d) == 18001
    assert np.std(res.white_ned, axis=0) == pytest.approx([1.0, 2.0, 3.0], rel=0.03)
    assert np.std(res.bias_ned, axis=0) == pytest.approx([0.5, 0.5, 1.0], rel=0.2)
    np.testing.assert_allclose(d.std_ned[0], np.hypot([1.0, 2.0, 3.0], [0.5, 0.5, 1.0]))
    # the reported position is the truth displaced by the error (NED metres, local radii)
    r_m, r_n = earth.radii(res.true_lla[:, 0])
    dl = d.lla - res.true_lla
    ne = np.stack([dl[:, 0] * (r_m + res.true_lla[:, 2]),
                   dl[:, 1] * (r_n + res.true_lla[:, 2]) * np.cos(res.true_lla[:, 0]), -dl[:, 2]], axis=1)
    np.testing.assert_allclose(ne, res.error_ned, atol=1e-8)
    # bias is slow: consecutive differences are much smaller than its std
    assert np.std(np.diff(res.bias_ned[:, 0])) < 0.1 * 0.5


def test_gnss_outages_latency_lever_arm_velocity(long_drive):
    lever = np.array([0.5, -0.3, -1.4])
    res = simulate_gnss(long_drive, rate_hz=2.0, sigma_ned=(0.0, 0.0, 0.0), outages=[(100.0, 160.0)],
                        latency=0.15, lever_arm_b=lever, velocity=True, vel_sigma=(0.0, 0.0, 0.0), seed=3)
    t = res.data.t
    assert not np.any((t >= 100.0) & (t < 160.0))
    assert np.any((t >= 99.0) & (t < 100.0)) and np.any((t >= 160.0) & (t < 161.0))
    assert t[0] == pytest.approx(0.15)
    st = long_drive.evaluate(t - 0.15)
    d_ned = earth.lla_to_local_ne(res.data.lla, st.lla[0]) - earth.lla_to_local_ne(st.lla, st.lla[0])
    np.testing.assert_allclose(d_ned, st.C_bn @ lever, atol=2e-3)
    # antenna velocity = finite difference of the antenna position
    h = 1e-3
    lp, _, _ = antenna_state(long_drive, t[5:200] - 0.15 + h, lever)
    lm, _, _ = antenna_state(long_drive, t[5:200] - 0.15 - h, lever)
    ve = (earth.lla_to_ecef(lp) - earth.lla_to_ecef(lm)) / (2 * h)
    vn = np.einsum("nij,nj->ni", earth.C_en(st.lla[5:200, 0], st.lla[5:200, 1]), ve)
    np.testing.assert_allclose(res.data.vel_n[5:200], vn, atol=1e-4)
    # during turns the lever arm changes the velocity measurably
    assert np.abs(res.data.vel_n - st.v_n).max() > 0.1


def test_gnss_multipath_jumps_and_reproducibility(long_drive):
    jump = (200.0, 230.0, (8.0, -6.0, 15.0))
    res = simulate_gnss(long_drive, rate_hz=1.0, multipath=[jump], multipath_rate_per_h=20.0, seed=9)
    m = (res.data.t >= 200.0) & (res.data.t < 230.0)
    assert m.sum() == 30 and res.in_jump[m].all()
    assert len(res.jumps) > 1
    # alone, the given jump is exactly the offset inside its window and nothing outside
    only = simulate_gnss(long_drive, rate_hz=1.0, multipath=[jump], seed=9)
    np.testing.assert_allclose(only.jump_ned[m], np.tile([8.0, -6.0, 15.0], (30, 1)))
    assert not only.in_jump[~m].any()
    again = simulate_gnss(long_drive, rate_hz=1.0, multipath=[jump], multipath_rate_per_h=20.0, seed=9)
    np.testing.assert_array_equal(res.data.lla, again.data.lla)
    other = simulate_gnss(long_drive, rate_hz=1.0, multipath=[jump], multipath_rate_per_h=20.0, seed=10)
    assert np.abs(other.data.lla - res.data.lla).max() > 0


# --- odometer -----------------------------------------------------------------------------
def test_odometer_ticks_scale_and_quantization(long_drive):
    mpt = 0.02
    res = simulate_odometer(long_drive, rate_hz=10.0, meters_per_tick=mpt, scale_error=(0.01, 0.02),
                            track_width=1.6, seed=31)
    assert res.data.simulated and res.ticks_left.dtype == np.int64
    # cumulative ticks follow (1 + k) * true wheel distance to within one tick
    assert np.abs(res.ticks_left * mpt - 1.01 * res.true_distance_left).max() <= mpt
    assert np.abs(res.ticks_right * mpt - 1.02 * res.true_distance_right).max() <= mpt
    # the wheels differ in turns by track * heading change
    st = long_drive.evaluate(res.t)
    dpsi = st.yaw_unwrapped[-1] - st.yaw_unwrapped[0]
    ddist = res.true_distance_left[-1] - res.true_distance_right[-1]
    assert ddist == pytest.approx(1.6 * dpsi, rel=1e-3)
    # speed: mean error is the mean scale error, the scatter is the tick quantization
    moving = res.true_speed > 1.0
    err = res.data.speed - 1.015 * res.true_speed
    assert abs(np.mean(err[moving])) < 2e-3
    assert np.std(err[moving]) == pytest.approx(mpt / 0.1 / np.sqrt(12.0), rel=0.1)
    assert res.data.std[5] == pytest.approx(mpt / 0.1 / np.sqrt(12.0))


def test_odometer_slip_noise_and_reproducibility(long_drive):
    kw = dict(rate_hz=40.0, t_start=0.0, t_end=600.0, slips=[(300.0, 305.0, 0.3)], speed_noise_std=0.05)
    a = simulate_odometer(long_drive, seed=41, **kw)
    b = simulate_odometer(long_drive, seed=41, **kw)
    c = simulate_odometer(long_drive, seed=42, **kw)
    np.testing.assert_array_equal(a.data.speed, b.data.speed)
    np.testing.assert_array_equal(a.ticks_left, b.ticks_left)
    assert np.abs(a.data.speed - c.data.speed).max() > 0
    clean = simulate_odometer(long_drive, rate_hz=40.0, t_start=0.0, t_end=600.0, seed=41)
    ws = (a.t > 300.0) & (a.t <= 305.0)
    extra = (np.diff(a.ticks_left)[ws[1:]].sum() - np.diff(clean.ticks_left)[ws[1:]].sum()) * a.meters_per_tick
    true_d = np.interp(305.0, a.t, a.true_distance_left) - np.interp(300.0, a.t, a.true_distance_left)
    assert true_d > 10.0
    assert extra == pytest.approx(0.3 * true_d, abs=2 * a.meters_per_tick)
    # before the slip the ticks are identical, so the difference is the speed noise
    # (afterwards the tick phase has moved and the quantization pattern differs)
    before = a.t < 299.0
    noise = a.data.speed[before][1:] - clean.data.speed[before][1:]
    assert np.std(noise) == pytest.approx(0.05, rel=0.1)
