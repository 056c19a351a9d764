"""Temporal calibration (terranav.estimation.timecal): re-timing is exact on analytic signals, the
likelihood profile recovers a known IMU latency on a simulated drive, and it finds the
latency of the real KITTI 2011_10_03_0042 IMU (PROVENANCE: gyro lags the OXTS attitude
by about 55 ms by cross-correlation)."""

from __future__ import annotations

import numpy as np
import pytest
from _sim_drives import turning_drive

from terranav.core import ins
from terranav.estimation import timecal
from terranav.core.exceptions import InputError
from terranav.core.filter_config import FilterConfig, ImuNoise
from terranav.core.imu import get_preset
from terranav.sim.gnss import simulate_gnss
from terranav.sim.imu import corrupt_imu, ideal_imu
from terranav.sim.trajectory import TrajectoryBuilder
from terranav.core.types import ImuData

D2R = np.pi / 180.0


def test_retime_rates_is_exact_for_linear_signals():
    t = np.arange(0.0, 20.0, 0.01)
    gyro = np.c_[0.1 + 0.02 * t, -0.3 * t, np.full_like(t, 0.05)]
    accel = np.c_[1.0 + 0.5 * t, 0.2 * t, -9.8 + 0.0 * t]
    imu = ImuData(t, gyro, accel, kind="rate")
    out = timecal.apply_offset(imu, 0.055)
    inner = t < t[-1] - 0.06
    np.testing.assert_allclose(out.gyro[inner, 0], 0.1 + 0.02 * (t[inner] + 0.055), atol=1e-12)
    np.testing.assert_allclose(out.accel[inner, 1], 0.2 * (t[inner] + 0.055), atol=1e-12)
    np.testing.assert_array_equal(out.t, t)
    # gyro-only re-timing leaves the accelerometers untouched
    g_only = timecal.apply_offset(imu, 0.055, channels="gyro")
    np.testing.assert_array_equal(g_only.accel, accel)
    np.testing.assert_allclose(g_only.gyro[inner, 1], -0.3 * (t[inner] + 0.055), atol=1e-12)


def test_retime_increments_preserves_the_integral():
    dt = 0.005
    t = np.arange(0.0, 30.0 + dt / 2, dt)
    w = 2.0 * np.pi / 7.0

    def integral(a, b):           # of sin(w t)
        return (np.cos(w * a) - np.cos(w * b)) / w

    inc = np.zeros((len(t), 3))
    inc[1:, 0] = integral(t[:-1], t[1:])
    inc[0, 0] = np.sin(0.0) * dt
    inc[:, 1] = 0.01 * dt
    dv = np.zeros((len(t), 3))
    dv[:, 2] = -9.8 * dt
    imu = ImuData(t, inc, dv, kind="increment")
    tau = 0.0375                  # not a multiple of the step
    out = timecal.apply_offset(imu, tau)
    k = slice(2, len(t) - 20)
    expect = integral(t[:-1] + tau, t[1:] + tau)[k.start - 1:k.stop - 1]
    # linear interpolation of the cumulative integral: error O(dt^2 * max|w'|)
    assert np.max(np.abs(out.gyro[k, 0] - expect)) < 0.5 * dt**2 * w
    # the sum telescopes: the total angle errs only by the two end points' interpolation error
    assert abs(out.gyro[k, 0].sum() - expect.sum()) < dt**2 * w
    np.testing.assert_allclose(out.gyro[k, 1], 0.01 * dt, rtol=1e-9)


def test_bad_arguments_raise_input_error():
    t = np.arange(0.0, 1.0, 0.01)
    imu = ImuData(t, np.zeros((len(t), 3)), np.tile([0, 0, -9.8], (len(t), 1)), kind="rate")
    assert timecal.apply_offset(imu, 0.0) is imu
    with pytest.raises(InputError, match="channels"):
        timecal.apply_offset(imu, 0.01, channels="magnetometer")
    with pytest.raises(InputError, match="finite"):
        timecal.apply_offset(imu, float("nan"))
    with pytest.raises(InputError, match="aiding"):
        timecal.estimate_time_offset(imu, None, np.zeros(10))


@pytest.fixture(scope="module")
def sim_drive():
    """A 4-minute tactical-grade drive with turns and speed changes, 100 Hz, 1 Hz GNSS."""
    traj = turning_drive()
    imu_true, truth = ideal_imu(traj, 100.0, kind="increment")
    imu, _ = corrupt_imu(imu_true, get_preset("tactical"), seed=3)
    gnss = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), seed=4).data
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    # the filter tuned from the preset's datasheet values
    noise = ImuNoise.from_datasheet(0.005, 0.03, 0.01, accel_bias_mg=0.1, corr_time_s=3600.0)
    cfg = FilterConfig(noise=noise, gnss_sigma_ned=np.array([1.0, 1.0, 2.0]), use_gnss_velocity=False,
                       init_att_std=np.array([0.1, 0.1, 0.3]) * D2R)
    return imu, gnss, nav0, cfg


@pytest.mark.parametrize("true_offset", [0.0, 0.04, -0.025])
def test_profile_recovers_a_known_imu_latency(sim_drive, true_offset):
    imu, gnss, nav0, cfg = sim_drive
    # an IMU that lags by `true_offset`: every stamp late by that much (exact, no resampling);
    # nav0 is the truth at the true time of the first sample
    late = ImuData(imu.t + true_offset, imu.gyro, imu.accel, kind=imu.kind)
    res = timecal.estimate_time_offset(late, gnss, nav0, cfg, search_s=(-0.1, 0.1))
    err = res.offset_s - true_offset
    assert np.isfinite(res.std_s) and res.std_s < 0.01, res.summary()
    assert abs(err) < max(3.0 * res.std_s, 0.003), res.summary()
    assert not res.at_bound
    # the profile is convex around the answer: the far ends are clearly worse
    assert res.neg2ll[0] - res.neg2ll.min() > 4.0 and res.neg2ll[-1] - res.neg2ll.min() > 4.0


@pytest.mark.slow
def test_kitti_imu_latency_estimated_from_the_data(shared_data):
    from terranav.io.kitti import read_oxts, simulate_gnss as kitti_gnss

    k = read_oxts(shared_data("kitti_raw_2011_10_03_drive_0042_extract"))
    ref = k.reference
    gnss = kitti_gnss(ref, 1.0, 3.0, 5.0, seed=0)
    nav0 = ins.nav_from(ref.lla[0], ref.v_n[0], ref.rpy[0])
    noise = ImuNoise.from_datasheet(0.2, 0.05, 2.0, accel_bias_mg=0.1, corr_time_s=3600.0)
    cfg = FilterConfig(noise=noise, init_pos_std=np.full(3, 0.05), init_vel_std=np.full(3, 0.05),
                       init_att_std=np.array([0.03, 0.03, 0.1]) * D2R, use_gnss_velocity=False)
    res = timecal.estimate_time_offset(k.imu, gnss, nav0, cfg)
    # the PROVENANCE's cross-correlation against the reference attitude: 5-6 samples (50-60 ms)
    assert 0.045 < res.offset_s < 0.070, res.summary()
    assert res.std_s < 0.015 and res.gain > 20.0, res.summary()
    # once re-timed, no residual skew between the gyros and the accelerometers
    skew = timecal.estimate_time_offset(timecal.apply_offset(k.imu, res.offset_s), gnss, nav0, cfg,
                                        channels="gyro", search_s=(-0.05, 0.05))
    assert abs(skew.offset_s) < 0.015, skew.summary()


def test_time_offset_state_and_configured_offset_share_one_sign(sim_drive):
    """GNSS fixes stamped 80 ms late: the configured ``time_offset`` (+0.08) and the state
    (its estimate beyond the configured value) both mean latency = stamp - true time."""
    from dataclasses import replace

    from terranav.engine.navigator import Navigator
    from terranav.core.types import GnssData

    imu, gnss, nav0, cfg = sim_drive
    late = GnssData(gnss.t + 0.08, gnss.lla, std_ned=gnss.std_ned, simulated=True)
    for configured in (0.0, 0.05):
        c = replace(cfg, estimate_time_offset=True, time_offset=configured, time_offset_sigma=0.2)
        sol = Navigator(c).run(imu, nav0, gnss=late)
        i = sol.layout.TD_ID
        est, sd = sol.updates.estimates[-1, i], sol.updates.std[-1, i]
        total = configured + est
        assert abs(total - 0.08) < max(3 * sd, 0.005), (configured, est, sd)
    # the configured value alone removes the latency: as good as fixes stamped on time
    on_time = Navigator(cfg).run(imu, nav0, gnss=gnss)
    shifted = Navigator(replace(cfg, time_offset=0.08)).run(imu, nav0, gnss=late)
    # (to rounding: the event epochs differ by the last bit of t + 0.08 - 0.08)
    np.testing.assert_allclose(shifted.nav[:, :2], on_time.nav[:, :2], rtol=0, atol=1e-12)   # rad
    np.testing.assert_allclose(shifted.nav[:, 2], on_time.nav[:, 2], rtol=0, atol=1e-6)      # m



def test_reference_velocity_on_the_imu_clock_moves_with_the_candidate_offset():
    """A drive that starts inside a turn (like KITTI 0042): the reference position and
    attitude are on the aiding clock, its velocity on the IMU's clock (an OXTS-like unit),
    and the IMU lags by 50 ms. Taking the initial velocity at ``t0 + tau`` for every
    candidate ``tau`` (``nav0`` as a callable) recovers the latency, and at the estimate the
    data prefer that initial state to the velocity read at ``t0``, which is ``|a| * 50 ms``
    = 0.24 m/s stale."""
    from terranav.core.types import Trajectory

    lla0 = np.array([49.0 * D2R, 8.5 * D2R, 120.0])
    traj = (TrajectoryBuilder(lla0, yaw0=1.0, speed0=12.0)
            .turn(1.5 * np.pi, radius=30.0).cruise(10.0).accelerate(20.0, accel=1.0).turn(-np.pi / 2, radius=60.0)
            .cruise(10.0).turn(np.pi, radius=50.0).cruise(10.0).build())
    imu_true, truth = ideal_imu(traj, 100.0, kind="increment")
    imu, _ = corrupt_imu(imu_true, get_preset("tactical"), seed=5)
    a_h = np.hypot(truth.extra["f_b"][:, 0], truth.extra["f_b"][:, 1])
    imu = imu.slice_time(float(truth.t[np.argmax(a_h * (truth.t < 12.0))]))   # start at the turn's peak
    gnss = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), seed=6).data
    lag = 0.05
    late = ImuData(imu.t + lag, imu.gyro, imu.accel, kind=imu.kind)
    v_imu_clock = traj.evaluate(truth.t - lag, clamp=True).v_n
    ref = Trajectory(truth.t, truth.lla, v_imu_clock, truth.rpy, source="oxts-like")
    t0 = float(late.t[0])
    noise = ImuNoise.from_datasheet(0.005, 0.03, 0.01, accel_bias_mg=0.1, corr_time_s=3600.0)
    cfg = FilterConfig(noise=noise, gnss_sigma_ned=np.array([1.0, 1.0, 2.0]), use_gnss_velocity=False,
                       init_pos_std=np.full(3, 0.05), init_vel_std=np.full(3, 0.02),
                       init_att_std=np.array([0.05, 0.05, 0.1]) * D2R)

    def nav0_of(tau):
        return ins.nav_from_reference(ref, t0, tau)

    # the callable gives the true state at the first stamp for tau = lag
    n_true = ins.nav_from(traj.evaluate(t0).lla[0], traj.evaluate(t0).v_n[0], traj.evaluate(t0).rpy[0])
    np.testing.assert_allclose(nav0_of(lag)[3:6], n_true[3:6], atol=2e-3)
    assert np.linalg.norm(nav0_of(0.0)[3:6] - n_true[3:6]) > 0.2

    res = timecal.estimate_time_offset(late, gnss, nav0_of, cfg, search_s=(-0.1, 0.15))
    assert abs(res.offset_s - lag) < max(3.0 * res.std_s, 0.003), res.summary()
    assert np.isfinite(res.std_s) and res.std_s < 0.01 and not res.at_bound, res.summary()
    from terranav.engine.navigator import Navigator

    retimed = timecal.apply_offset(late, res.offset_s)
    ll_moving = timecal.innovation_neg2ll(Navigator(cfg).run(retimed, nav0_of(res.offset_s), gnss=gnss).updates)[0]
    ll_stale = timecal.innovation_neg2ll(Navigator(cfg).run(retimed, nav0_of(0.0), gnss=gnss).updates)[0]
    assert ll_stale - ll_moving > 9.0, (ll_stale, ll_moving)


def test_nav_from_reference_interpolates_and_clamps():
    from terranav.core.types import Trajectory

    t = np.arange(0.0, 10.01, 0.1)
    lla = np.c_[np.full_like(t, 0.8), 0.15 + 1e-6 * t, 100.0 + t]
    v = np.c_[1.0 + 0.5 * t, -2.0 * t, np.zeros_like(t)]
    rpy = np.c_[np.zeros_like(t), np.zeros_like(t), 0.1 * t]
    ref = Trajectory(t, lla, v, rpy)
    nav = ins.nav_from_reference(ref, 2.05, 0.05)
    np.testing.assert_allclose(nav[2], 102.05, atol=1e-9)               # position at t0
    np.testing.assert_allclose(nav[3:6], [1.0 + 0.5 * 2.1, -4.2, 0.0], atol=1e-9)   # velocity at t0 + 0.05
    from terranav.core import rotation
    np.testing.assert_allclose(rotation.quat_to_euler(nav[6:10])[2], 0.205, atol=1e-9)
    # a velocity epoch before the reference's start takes the first value
    np.testing.assert_allclose(ins.nav_from_reference(ref, 0.0, -0.2)[3:6], v[0], atol=1e-12)
    with pytest.raises(InputError, match="outside"):
        ins.nav_from_reference(ref, 10.5)
    with pytest.raises(InputError, match="velocity_offset_s"):
        ins.nav_from_reference(ref, 1.0, 2.0)
